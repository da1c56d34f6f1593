"""``slicerecon view``: loading meshes, scenes and stacks, and off-screen screenshots."""

import numpy as np
import pytest

from slicerecon import cli
from slicerecon.errors import InputFileError, LabelError, SliceReconError
from slicerecon.meshio import write_mesh
from slicerecon.reconstruct import METHODS, MethodSpec, reconstruct
from slicerecon.scene import label_color, write_scene
from slicerecon.synthetic import make_stack, two_objects, write_stack
from slicerecon.view_cli import BACKGROUND, camera_for, load_parts, render
from slicerecon.volume import Volume


@pytest.fixture(scope="module")
def stack_file(tmp_path_factory):
    labels, geo = make_stack(two_objects(label_map=True), spacing=(3.0, 1.0, 1.0))
    return write_stack(tmp_path_factory.mktemp("view") / "two.nii.gz", labels, geo.spacing,
                       geo.origin)


@pytest.fixture(scope="module")
def meshes():
    labels, geo = make_stack(two_objects(label_map=True), spacing=(3.0, 1.0, 1.0))
    vol = Volume.from_array(labels, spacing=geo.spacing, origin=geo.origin)
    return [reconstruct(vol, label=lab, method="mc") for lab in (1, 2)]


@pytest.fixture
def main(monkeypatch, capsys):
    """The CLI with ``view`` wired in, as the lead's ``_OPTIONAL_SUBCOMMANDS`` will do."""
    monkeypatch.setitem(cli._OPTIONAL_SUBCOMMANDS, "view", "view_cli")

    def call(*args):
        code = cli.main(["view", *map(str, args)])
        out, err = capsys.readouterr()
        return code, out, err
    return call


def read_png(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def assert_picture(img, w, h):
    """Non-blank, of the requested size, background in the corners and a scene in the middle."""
    assert img.shape == (h, w, 3)
    assert img.std() > 20
    bg = np.round(np.array(BACKGROUND) * 255)
    k = max(2, min(w, h) // 40)
    for corner in (img[:k, :k], img[:k, -k:], img[-k:, -k:]):  # lower-left holds the title
        assert np.all(corner == bg)
    centre = img[h // 3: 2 * h // 3, w // 4: w // 2]
    assert np.mean(np.any(centre != bg, axis=-1)) > 0.05


def has_colour(img, rgb, tol=3):
    return bool(np.any(np.all(np.abs(img.astype(int) - rgb) <= tol, axis=-1)))


# ---------------------------------------------------------------- screenshots


def test_screenshot_of_a_stack(tmp_path, stack_file, main):
    png = tmp_path / "stack.png"
    code, out, err = main(stack_file, "--screenshot", png, "--window", 320, 240)
    assert code == 0, err
    assert "2 surface(s)" in out
    img = read_png(png)
    assert_picture(img, 320, 240)
    # the legend squares carry the palette colours of labels 1 and 2, unshaded
    assert has_colour(img, label_color(1)) and has_colour(img, label_color(2))
    assert [p.name for p in tmp_path.iterdir()] == ["stack.png"]


def test_screenshot_of_a_vtm_with_names(tmp_path, meshes, main):
    scene = write_scene(meshes, tmp_path / "s.vtm", names=["left", "right"],
                        colors={1: (200, 30, 30), 2: (30, 30, 200)})
    png = tmp_path / "s.png"
    code, _, err = main(scene, "--screenshot", png, "--window", 400, 300)
    assert code == 0, err
    img = read_png(png)
    assert_picture(img, 400, 300)
    assert has_colour(img, (200, 30, 30)) and has_colour(img, (30, 30, 200))
    assert not has_colour(img, label_color(1), tol=0)


def test_screenshot_of_one_label_has_no_stray_label(tmp_path, meshes, main):
    scene = write_scene(meshes, tmp_path / "s.vtp", colors={1: (200, 30, 30), 2: (30, 30, 200)})
    png = tmp_path / "one.png"
    code, _, err = main(scene, "--label", 2, "--screenshot", png, "--window", 200, 160)
    assert code == 0, err
    img = read_png(png)
    assert_picture(img, 200, 160)
    # the one surface, of the unnamed label 2: no legend, and shading only ever darkens or
    # lightens blue, never towards label 1's red
    assert not has_colour(img, (200, 30, 30), tol=40)


def test_render_returns_the_written_image(tmp_path, meshes):
    parts = load_parts(write_scene(meshes, tmp_path / "s.vtp"))
    img = render(parts, screenshot=tmp_path / "r.png", window=(160, 120), legend=False)
    np.testing.assert_array_equal(img[..., :3], read_png(tmp_path / "r.png"))


# ---------------------------------------------------------------- loading


def test_load_parts_of_plain_mesh_and_scene(tmp_path, meshes):
    ply = write_mesh(meshes[0].vertices, meshes[0].faces, tmp_path / "kidney.ply")
    (part,) = load_parts(ply)
    assert part["label"] == 1 and part["name"] == "kidney" and part["color"] == label_color(1)
    np.testing.assert_allclose(part["vertices"], meshes[0].vertices, atol=1e-5)
    parts = load_parts(write_scene(meshes, tmp_path / "s.vtm"), names={2: "right"})
    assert [(p["label"], p["name"]) for p in parts] == [(1, "label_1"), (2, "right")]
    with pytest.raises(LabelError, match="no label 7"):
        load_parts(tmp_path / "s.vtm", label=7)
    assert [p["label"] for p in load_parts(tmp_path / "s.vtm", label=[2])] == [2]
    with pytest.raises(InputFileError, match="no such file"):
        load_parts(tmp_path / "missing.ply")


def test_load_parts_of_a_stack_reconstructs_each_label(stack_file):
    parts = load_parts(stack_file, method="mc")
    assert [p["label"] for p in parts] == [1, 2]
    # the surfaces are those reconstruct makes, one per label
    from slicerecon.volume import read_volume

    vol = read_volume(stack_file)
    for p in parts:
        m = reconstruct(vol, label=p["label"], method="mc")
        np.testing.assert_array_equal(p["vertices"], m.vertices)
    (only,) = load_parts(stack_file, label=2, method="mc")
    assert only["label"] == 2
    assert [p["label"] for p in load_parts(stack_file, label=[2, 1], method="mc")] == [1, 2]
    with pytest.raises(LabelError, match="label 3 is not in the volume"):
        load_parts(stack_file, label=[1, 3], method="mc")


def test_a_label_the_method_fails_on_is_skipped_with_a_warning(stack_file, monkeypatch):
    def flaky(volume, label):
        if label == 2:
            raise RuntimeError("gave up")
        return METHODS["mc"].func(volume, label)

    monkeypatch.setitem(METHODS, "flaky", MethodSpec("flaky", "volumetric", "test", flaky))
    with pytest.warns(UserWarning, match="label 2: flaky failed"):
        parts = load_parts(stack_file, method="flaky")
    assert [p["label"] for p in parts] == [1]
    with pytest.raises(SliceReconError, match="label 2: flaky failed"):
        load_parts(stack_file, method="flaky", label=2)


@pytest.mark.realdata
def test_rtstruct_rois_are_lofted_with_their_colours(real_data):
    from slicerecon.dicom import read_rtstruct

    p = real_data / "ibsi_sts001" / "rtstruct.dcm"
    rois = {r.number: r for r in read_rtstruct(p).rois if r.n_planes >= 2}
    num = min(rois)
    (part,) = load_parts(p, label=num, method="linear")
    assert part["name"] == rois[num].name
    if rois[num].color is not None:
        assert part["color"] == tuple(rois[num].color)
    # patient mm: the surface spans the ROI's planes, its smooth caps within half a gap
    z, half = rois[num].z, 0.5 * float(np.max(rois[num].gaps)) + 1e-6
    assert z.min() - half <= part["vertices"][:, 2].min() <= z.min() + 1e-6
    assert z.max() - 1e-6 <= part["vertices"][:, 2].max() <= z.max() + half

# ---------------------------------------------------------------- camera and bad input


def test_camera_looks_along_the_thinnest_axis_from_its_negative_side():
    pos, focal, up = (np.array(v) for v in camera_for((0, 10, -2, 2, 0, 30)))
    d = (pos - focal) / np.linalg.norm(pos - focal)
    np.testing.assert_allclose(focal, (5, 0, 15))
    assert np.argmax(np.abs(d)) == 1 and d[1] < 0  # thinnest is y: seen from -y (anterior)
    np.testing.assert_array_equal(up, (0, 0, 1))  # longest is z: up
    assert d[2] > 0 and d[0] > 0  # tipped and turned for depth


@pytest.mark.parametrize("args, match", [
    (["--window", "10", "10"], "from 16 to 8192"),
    (["--label", "x", "--screenshot", "x.png"], "--label takes a label number"),
    (["--label", "9", "--screenshot", "x.png"], "no label 9"),
    (["--screenshot", "x.jpg"], r"\.png"),
    (["--screenshot", "nodir/x.png"], "does not exist"),
    (["--method", "nope", "--screenshot", "x.png"], "unknown method"),
    (["--names", "missing.csv", "--screenshot", "x.png"], "no such file"),
])
def test_bad_options_are_one_line_errors(tmp_path, meshes, main, monkeypatch, args, match):
    monkeypatch.chdir(tmp_path)
    scene = write_scene(meshes, tmp_path / "s.vtp")
    if args[0] == "--window":
        args = args + ["--screenshot", "x.png"]
    code, _, err = main(scene, *args)
    assert code == 2
    assert err.startswith("slicerecon: error:") and err.count("\n") == 1
    assert match.replace("\\", "") in err or __import__("re").search(match, err)
    assert not (tmp_path / "x.png").exists()


def test_no_display_without_screenshot_is_an_error(tmp_path, meshes, main, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, _, err = main(write_scene(meshes, tmp_path / "s.vtp"))
    assert code == 2 and "--screenshot" in err


def test_corrupt_and_missing_inputs(tmp_path, main):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat nonsense\n")
    code, _, err = main(bad, "--screenshot", tmp_path / "x.png")
    assert code == 2 and "bad.ply" in err
    code, _, err = main(tmp_path / "none.nii.gz", "--screenshot", tmp_path / "x.png")
    assert code == 2 and "none.nii.gz" in err
    assert not (tmp_path / "x.png").exists()
