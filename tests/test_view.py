"""``slicerecon view``: loading meshes, scenes and stacks, and off-screen screenshots."""

import sys
from pathlib import Path

import numpy as np
import pytest

from slicerecon.cli import main as cli_main
from slicerecon.errors import InputFileError, LabelError, SliceReconError
from slicerecon.io.meshes import write_mesh
from slicerecon.reconstruct import METHODS, MethodSpec, reconstruct
from slicerecon.io.scene import label_color, write_scene
from slicerecon.data.stacks import make_stack, write_stack
from slicerecon.data.shapes import two_objects
from slicerecon.cli.view import BACKGROUND, camera_for, load_parts, render
from slicerecon.io.volume import Volume

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_dicom import circle, make_rtstruct  # noqa: E402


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
def main(capsys):
    """``slicerecon view ARGS`` through the command line's ``main``: (code, stdout, stderr)."""

    def call(*args):
        code = cli_main(["view", *map(str, args)])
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
    from slicerecon.io.volume import read_volume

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
    from slicerecon.io.rtstruct import read_rtstruct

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

@pytest.mark.realdata
def test_rtstruct_view_and_cli_loft_the_same_mesh(real_data, tmp_path, capsys):
    """``view`` lofts an RTSTRUCT ROI with the CLI's own function: the same vertices and
    faces, to the bit, as ``slicerecon FILE -o OUT --roi NAME`` writes (``.vtp`` keeps the
    float64 vertices)."""
    from slicerecon.io.meshes import read_mesh

    p = real_data / "ibsi_sts001" / "rtstruct.dcm"
    out = tmp_path / "gtv.vtp"
    assert cli_main([str(p), "-o", str(out), "--roi", "GTV_Mass_CT", "--method", "linear",
                     "-q"]) == 0
    V, F = read_mesh(out)
    (part,) = load_parts(p, method="linear")
    np.testing.assert_array_equal(part["faces"], F)
    np.testing.assert_array_equal(part["vertices"], V)


@pytest.fixture
def flat_and_tall(tmp_path):
    """ROI 3 'Tall': a disk r 5 on the planes z = 0, 3, 6; ROI 7 'Flat': one disk on z = 0."""
    tall = [("CLOSED_PLANAR", circle(5.0, n=64, z=z)) for z in (0.0, 3.0, 6.0)]
    return make_rtstruct(tmp_path / "two.dcm", [
        {"number": 3, "name": "Tall", "color": (0, 128, 255), "contours": tall},
        {"number": 7, "name": "Flat", "contours": [("CLOSED_PLANAR", circle(2.0, n=32, z=0.0))]}])


def test_rtstruct_rois_with_one_plane_are_left_out_alike(flat_and_tall, tmp_path, capsys):
    """An ROI with contours on one plane spans no surface: the CLI (``--all-labels``, and
    by default when one ROI is left) and ``view`` leave it out alike, and lofted the same
    ROI, the same way."""
    out = tmp_path / "s.ply"
    assert cli_main([str(flat_and_tall), "-o", str(out), "--all-labels",
                     "--method", "linear"]) == 0
    err = capsys.readouterr().err
    assert err == ("slicerecon: warning: two.dcm: ROI 7 ('Flat') has contours on one plane "
                   "only; no surface spans one plane: left out\n")
    # --quiet: nothing at all on success
    assert cli_main([str(flat_and_tall), "-o", str(out), "--all-labels", "-q",
                     "--method", "linear"]) == 0
    assert capsys.readouterr() == ("", "")
    written = sorted(x.name for x in tmp_path.glob("s_*.ply"))
    assert written == ["s_3_Tall.ply"]
    assert cli_main([str(flat_and_tall), "-o", str(out), "-q", "--method", "linear"]) == 0
    from slicerecon.io.meshes import read_mesh

    V, F = read_mesh(out)
    with pytest.warns(UserWarning, match="'Flat'"):
        parts = load_parts(flat_and_tall, method="linear")
    assert [(q["label"], q["name"], q["color"]) for q in parts] == [(3, "Tall", (0, 128, 255))]
    np.testing.assert_allclose(parts[0]["vertices"], V, atol=1e-5)  # .ply holds float32
    np.testing.assert_array_equal(parts[0]["faces"], F)


def test_rtstruct_bad_roi_choices(flat_and_tall, tmp_path, capsys):
    with pytest.raises(LabelError, match=r"no ROI number 7 with contours on two planes.*"
                                         r"'Tall' \(3\)"):
        load_parts(flat_and_tall, label=7, method="linear")
    with pytest.raises(SliceReconError, match="two.dcm: an RTSTRUCT holds contours, and method "
                                              "'mc' needs a voxel stack"):
        load_parts(flat_and_tall, method="mc")
    out = tmp_path / "x.ply"
    assert cli_main([str(flat_and_tall), "-o", str(out), "--roi", "Flat"]) == 2
    assert "closed planar contours on 1 plane" in capsys.readouterr().err
    assert not out.exists()


def test_rtstruct_rois_choice_rules(tmp_path):
    from slicerecon.cli.reconstruct import rtstruct_rois
    from slicerecon.io.rtstruct import read_rtstruct

    flat = read_rtstruct(make_rtstruct(tmp_path / "flat.dcm", [
        {"number": 1, "name": "F", "contours": [("CLOSED_PLANAR", circle(2.0, n=32, z=0.0))]}]))
    with pytest.raises(LabelError, match="flat.dcm: no ROI has closed planar contours on two"):
        rtstruct_rois(flat)
    two = read_rtstruct(make_rtstruct(tmp_path / "pair.dcm", [
        {"number": n, "name": f"R{n}", "contours": [("CLOSED_PLANAR", circle(2.0, n=32, z=z))
                                                   for z in (0.0, 2.0)]} for n in (1, 2)]))
    with pytest.raises(LabelError, match=r"pair.dcm: holds ROIs 'R1' \(1\), 'R2' \(2\); "
                                         "choose one"):
        rtstruct_rois(two)
    assert [r.number for r in rtstruct_rois(two, every=True)] == [1, 2]
    assert [r.number for r in rtstruct_rois(two, numbers=[2])] == [2]
    assert [r.number for r in rtstruct_rois(two, roi="r1")] == [1]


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
