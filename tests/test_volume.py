"""Tests of slicerecon.io.volume: the Volume type, its validation and every reader."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk
import tifffile
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from slicerecon.errors import InputFileError, LabelError, SliceReconError, SpacingError, VolumeError
from slicerecon.io.volume import SpacingWarning, Volume, read_volume, validate_spacing

DATA_REAL = Path(__file__).resolve().parents[2] / "shared" / "data_real"


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def labels_zyx(shape=(5, 6, 7), dtype=np.uint8) -> np.ndarray:
    """A label map whose every voxel value differs with position along each axis, so any
    axis swap or flip on reading changes the array."""
    z, y, x = np.indices(shape)
    lab = np.zeros(shape, dtype=dtype)
    lab[(x + 2 * y + 3 * z) % 4 == 0] = 1
    lab[1:3, 2:5, 1:3] = 2
    lab[-1, -1, -1] = 3
    return lab


def check_message(exc_info, name: str, *fragments: str) -> str:
    """The message is one line, starts with ``name:`` and holds every fragment."""
    msg = str(exc_info.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"{name}:"), msg
    for frag in fragments:
        assert frag in msg, (frag, msg)
    assert "Traceback" not in msg and ".cxx" not in msg and "0x" not in msg, msg
    return msg


def rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@contextlib.contextmanager
def no_warnings():
    """Any warning inside the block fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


# --------------------------------------------------------------------------------------
# Volume.from_array and the shared validation
# --------------------------------------------------------------------------------------


def test_from_array_geometry_and_helpers():
    lab = labels_zyx()
    d = rotation([1, 2, 3], 0.7)
    vol = Volume.from_array(lab, spacing=(2.5, 0.5, 0.25), origin=(10, -20, 30), direction=d, path="/x/y/a.nii")
    assert vol.shape == (5, 6, 7)
    assert vol.spacing == (2.5, 0.5, 0.25) and all(type(v) is float for v in vol.spacing)
    assert vol.origin == (10.0, -20.0, 30.0)
    np.testing.assert_array_equal(vol.labels, lab)
    np.testing.assert_allclose(vol.frame_origin, d.T @ [10, -20, 30], rtol=0, atol=1e-12)
    # two independent counts: per-slice bincount inside the volume, np.unique here
    values, counts = np.unique(lab[lab > 0], return_counts=True)
    np.testing.assert_array_equal(vol.labels_present(), values)
    assert vol.labels_present().dtype.kind == "i"
    assert vol.voxel_counts() == dict(zip(values.tolist(), counts.tolist()))
    m = vol.mask(2)
    assert m.dtype == bool and m.shape == lab.shape and m.sum() == counts[1]
    np.testing.assert_array_equal(m, lab == 2)
    # physical position of voxel (k, j, i) = origin + D @ (i dx, j dy, k dz)
    k, j, i = 4, 5, 6
    frame = vol.frame_origin + np.array([i * 0.25, j * 0.5, k * 2.5])
    want = np.array([10, -20, 30]) + d @ [i * 0.25, j * 0.5, k * 2.5]
    np.testing.assert_allclose(vol.to_physical(frame[None]), want[None], rtol=0, atol=1e-12)
    np.testing.assert_allclose(vol.to_frame(vol.to_physical(frame[None])), frame[None], atol=1e-12)


def test_volume_is_read_only_and_with_spacing_copies():
    lab = labels_zyx()
    vol = Volume.from_array(lab, spacing=(2, 1, 1))
    with pytest.raises(ValueError):
        vol.labels[0, 0, 0] = 7
    with pytest.raises(ValueError):
        vol.direction[0, 0] = 2.0
    with pytest.raises(AttributeError):
        vol.spacing = (1, 1, 1)
    lab[0, 0, 0] = 9  # the caller's array stays writable
    other = vol.with_spacing((5, 0.5, 0.5))
    assert other is not vol and other.spacing == (5.0, 0.5, 0.5) and vol.spacing == (2.0, 1.0, 1.0)
    assert other.origin == vol.origin and other.path == vol.path
    np.testing.assert_array_equal(other.labels, vol.labels)
    with pytest.raises(SpacingError):
        vol.with_spacing((0, 1, 1))


def test_bool_becomes_label_one_and_float_integral_is_cast():
    lab = labels_zyx()
    vb = Volume.from_array(lab > 0)
    assert vb.labels.dtype == np.uint8 and vb.labels_present().tolist() == [1]
    vf = Volume.from_array(lab.astype(np.float32))
    assert vf.labels.dtype.kind == "u"
    np.testing.assert_array_equal(vf.labels, lab)
    big = np.zeros((2, 2, 2), float)
    big[0, 0, 0] = 70000.0
    vbig = Volume.from_array(big)
    assert vbig.labels.dtype == np.uint32 and vbig.voxel_counts() == {70000: 1}


def test_uint8_0_255_rule():
    lab = np.zeros((3, 4, 5), np.uint8)
    lab[1, 1:3, 1:4] = 255
    vol = Volume.from_array(lab, label_names={255: "mask"})
    assert vol.voxel_counts() == {1: 6} and vol.label_names == {1: "mask"}
    # other label maps keep their labels
    assert Volume.from_array(lab.astype(np.uint16)).voxel_counts() == {255: 6}
    lab[0, 0, 0] = 1
    assert Volume.from_array(lab).voxel_counts() == {1: 1, 255: 6}


@pytest.mark.parametrize(
    "bad, fragments",
    [
        (np.ones((5, 6), np.uint8), ["a single 2D image of shape (5, 6); slicerecon needs a stack of slices (Z, Y, X)"]),
        (np.ones(5, np.uint8), ["1D array"]),
        (np.ones((2, 3, 4, 5), np.uint8), ["4D array"]),
        (np.ones((2, 3, 4, 3), np.uint8), ["colour (RGB/RGBA)"]),
        (np.zeros((0, 3, 4), np.uint8), ["empty"]),
        (np.zeros((2, 3, 4), np.uint8), ["no foreground"]),
        (np.where(np.arange(24).reshape(2, 3, 4) == 5, np.nan, 1.0), ["1 voxel(s) hold NaN or infinite"]),
        (np.where(np.arange(24).reshape(2, 3, 4) < 2, np.inf, 1.0), ["2 voxel(s) hold NaN or infinite"]),
        (np.where(np.arange(24).reshape(2, 3, 4) < 3, 0.5, 1.0), ["3 voxel(s) hold fractional values (e.g. 0.5)"]),
        (np.where(np.arange(24).reshape(2, 3, 4) < 4, -1, 1).astype(np.int16), ["4 voxel(s) hold negative labels"]),
        (np.full((2, 2, 2), "a"), ["dtype <U1"]),
        (np.ones((2, 2, 2), complex), ["dtype complex128"]),
    ],
)
def test_bad_labels_raise_volume_error(bad, fragments):
    with pytest.raises(VolumeError) as exc:
        Volume.from_array(bad, path="/data/stack.tif")
    check_message(exc, "stack.tif", *fragments)
    with pytest.raises(VolumeError) as exc:
        Volume.from_array(bad)
    check_message(exc, "labels", *fragments)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"origin": (1, 2)}, "origin must be 3 numbers"),
        ({"origin": (1, np.nan, 2)}, "origin holds NaN"),
        ({"origin": "abc"}, "origin must be 3 numbers"),
        ({"direction": np.eye(2)}, "direction must be a (3, 3)"),
        ({"direction": np.diag([1.0, 1.0, np.nan])}, "direction holds NaN"),
        ({"direction": np.diag([1.0, 2.0, 1.0])}, "orthonormal"),
        ({"direction": [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]}, "orthonormal"),
        ({"label_names": {"liver": "x"}}, "label_names keys"),
    ],
)
def test_bad_geometry_raises_volume_error(kwargs, fragment):
    with pytest.raises(VolumeError) as exc:
        Volume.from_array(labels_zyx(), path="a.nrrd", **kwargs)
    check_message(exc, "a.nrrd", fragment)


def test_nearly_orthonormal_direction_is_snapped():
    d = rotation([0, 1, 1], 0.3)
    noisy = d + 1e-6 * np.array([[1, -2, 0], [0, 1, 3], [2, 0, -1]])
    vol = Volume.from_array(labels_zyx(), direction=noisy, origin=(5, 6, 7))
    np.testing.assert_allclose(vol.direction.T @ vol.direction, np.eye(3), rtol=0, atol=1e-14)
    np.testing.assert_allclose(vol.direction, d, rtol=0, atol=1e-5)
    np.testing.assert_allclose(vol.to_physical(vol.frame_origin[None])[0], (5, 6, 7), rtol=0, atol=1e-12)


def test_flat_direction_and_improper_direction_are_accepted():
    d = np.diag([1.0, -1.0, 1.0])
    vol = Volume.from_array(labels_zyx(), direction=d.ravel())
    np.testing.assert_array_equal(vol.direction, d)
    np.testing.assert_array_equal(Volume.from_array(labels_zyx()).direction, np.eye(3))


@pytest.mark.parametrize("label", [0, 4, 1.0, True, "1"])
def test_mask_of_absent_label_raises(label):
    vol = Volume.from_array(labels_zyx(), path="x/lab.mha")
    with pytest.raises(LabelError) as exc:
        vol.mask(label)
    check_message(exc, "lab.mha", "labels present: 1, 2, 3")


@pytest.mark.parametrize("points", [np.zeros(3), np.zeros((4, 2)), np.zeros((2, 3, 3))])
def test_to_physical_checks_shape(points):
    vol = Volume.from_array(labels_zyx())
    with pytest.raises(VolumeError, match=r"points must be \(n, 3\)"):
        vol.to_physical(points)


@settings(max_examples=40, deadline=None)
@given(
    lab=arrays(np.int32, st.tuples(st.integers(1, 4), st.integers(1, 5), st.integers(1, 5)),
               elements=st.sampled_from([0, 0, 1, 2, 7, 70000])),
)
def test_counts_agree_with_unique(lab):
    if not lab.any():
        with pytest.raises(VolumeError):
            Volume.from_array(lab)
        return
    vol = Volume.from_array(lab)
    values, counts = np.unique(lab[lab > 0], return_counts=True)
    assert vol.voxel_counts() == dict(zip(values.tolist(), counts.tolist()))
    assert sum(vol.voxel_counts().values()) == np.count_nonzero(lab)


@settings(max_examples=30, deadline=None)
@given(
    axis=st.tuples(*[st.floats(-1, 1) for _ in range(3)]).filter(lambda a: np.linalg.norm(a) > 0.1),
    angle=st.floats(-np.pi, np.pi),
    flip=st.booleans(),
    pts=arrays(np.float64, (5, 3), elements=st.floats(-500, 500)),
)
def test_to_physical_inverts_to_frame(axis, angle, flip, pts):
    d = rotation(axis, angle) @ np.diag([1.0, 1.0, -1.0 if flip else 1.0])
    vol = Volume.from_array(labels_zyx(), direction=d, origin=(3, -4, 5))
    phys = vol.to_physical(pts)
    np.testing.assert_allclose(np.linalg.norm(phys, axis=1), np.linalg.norm(pts, axis=1), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(vol.to_frame(phys), pts, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------
# spacing
# --------------------------------------------------------------------------------------


def test_validate_spacing_good():
    assert validate_spacing([6.5, 0.78, 0.78]) == (6.5, 0.78, 0.78)
    assert validate_spacing(np.array([1, 2, 3])) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize(
    "bad",
    [(0, 1, 1), (1, -1, 1), (1, 1, np.nan), (np.inf, 1, 1), (1, 1), (1, 1, 1, 1), 2.0, "1 1 1",
     ("a", 1, 1), None, [[1, 1, 1]]],
)
def test_validate_spacing_bad(bad):
    with pytest.raises(SpacingError) as exc:
        validate_spacing(bad, name="--spacing")
    msg = str(exc.value)
    assert msg.startswith("--spacing must be 3 numbers (dz, dy, dx) in mm") and "\n" not in msg


def test_spacing_error_is_a_slicerecon_value_error():
    with pytest.raises(ValueError):
        validate_spacing((0, 0, 0))
    assert issubclass(SpacingError, SliceReconError)


# --------------------------------------------------------------------------------------
# TIFF
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "unit, mm",
    [("um", 1e-3), ("micron", 1e-3), ("\\u00B5m", 1e-3), ("cm", 10.0), ("mm", 1.0), ("nm", 1e-6)],
)
def test_tiff_imagej_spacing(tmp_path, unit, mm):
    lab = labels_zyx()
    f = tmp_path / "stack.tif"
    # pixels per unit: 1/0.5 = 2 and 1/0.25 = 4 are exact rationals in the tags
    tifffile.imwrite(f, lab, imagej=True, resolution=(1 / 0.25, 1 / 0.5),
                     metadata={"axes": "ZYX", "spacing": 2.5, "unit": unit})
    with no_warnings():
        vol = read_volume(f)
    np.testing.assert_array_equal(vol.labels, lab)
    assert vol.spacing == pytest.approx((2.5 * mm, 0.5 * mm, 0.25 * mm), rel=1e-12)
    assert vol.origin == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(vol.direction, np.eye(3))
    assert vol.path == str(f)


def test_tiff_imagej_without_spacing_key_is_one_unit_deep(tmp_path):
    # ImageJ leaves `spacing` out of the description when the voxel depth is 1 unit
    f = tmp_path / "stack.tiff"
    tifffile.imwrite(f, labels_zyx(), imagej=True, resolution=(2.0, 2.0), metadata={"axes": "ZYX", "unit": "micron"})
    with no_warnings():
        vol = read_volume(f)
    assert vol.spacing == pytest.approx((1e-3, 0.5e-3, 0.5e-3), rel=1e-12)


def test_tiff_imagej_default_lone_axis_is_read_as_slices(tmp_path):
    # tifffile calls a plain 3D ImageJ stack "CYX"; it is still a stack of slices
    lab = labels_zyx((10, 6, 7))
    f = tmp_path / "stack.tif"
    tifffile.imwrite(f, lab, imagej=True)
    with pytest.warns(SpacingWarning):
        vol = read_volume(f)
    np.testing.assert_array_equal(vol.labels, lab)


def test_tiff_resolution_tags_in_cm(tmp_path):
    lab = labels_zyx()
    f = tmp_path / "cm.tif"
    tifffile.imwrite(f, lab, photometric="minisblack", resolution=(100.0, 50.0), resolutionunit="CENTIMETER")
    with pytest.warns(SpacingWarning, match=r"cm.tif: no slice spacing in the file; assumed dz = dx = 0.1 mm"):
        vol = read_volume(f)
    # 100 px/cm -> 0.1 mm columns, 50 px/cm -> 0.2 mm rows
    assert vol.spacing == pytest.approx((0.1, 0.2, 0.1), rel=1e-12)
    np.testing.assert_array_equal(vol.labels, lab)


def test_tiff_resolution_tags_in_inch_and_placeholder_dpi(tmp_path):
    f = tmp_path / "inch.tif"
    tifffile.imwrite(f, labels_zyx(), photometric="minisblack", resolution=(254.0, 127.0), resolutionunit="INCH")
    with pytest.warns(SpacingWarning):
        assert read_volume(f).spacing == pytest.approx((0.1, 0.2, 0.1), rel=1e-12)
    g = tmp_path / "dpi72.tif"
    tifffile.imwrite(g, labels_zyx(), photometric="minisblack", resolution=(72.0, 72.0), resolutionunit="INCH")
    with pytest.warns(SpacingWarning, match="placeholder"):
        assert read_volume(g).spacing == (1.0, 1.0, 1.0)


def test_tiff_without_metadata_warns_and_assumes_1mm(tmp_path):
    lab = labels_zyx()
    f = tmp_path / "plain.tif"
    tifffile.imwrite(f, lab, photometric="minisblack")
    with pytest.warns(SpacingWarning) as rec:
        vol = read_volume(f)
    assert len(rec) == 1
    msg = str(rec[0].message)
    assert msg.startswith("plain.tif: no voxel spacing") and "--spacing DZ DY DX" in msg
    assert vol.spacing == (1.0, 1.0, 1.0)
    np.testing.assert_array_equal(vol.labels, lab)


def test_tiff_pages_written_one_by_one(tmp_path):
    lab = labels_zyx()
    f = tmp_path / "pages.tif"
    with tifffile.TiffWriter(f) as w:
        for plane in lab:
            w.write(plane, photometric="minisblack")
    with pytest.warns(SpacingWarning):
        np.testing.assert_array_equal(read_volume(f).labels, lab)


def test_tiff_unknown_unit_warns(tmp_path):
    f = tmp_path / "furlong.tif"
    tifffile.imwrite(f, labels_zyx(), imagej=True, resolution=(2.0, 2.0), metadata={"axes": "ZYX", "unit": "furlong"})
    with pytest.warns(SpacingWarning, match="unknown length unit 'furlong'"):
        assert read_volume(f).spacing == (1.0, 1.0, 1.0)


def test_tiff_with_bad_spacing_raises_unless_overridden(tmp_path):
    f = tmp_path / "neg.tif"
    tifffile.imwrite(f, labels_zyx(), imagej=True, resolution=(2.0, 2.0), metadata={"axes": "ZYX", "spacing": -2.5, "unit": "mm"})
    with pytest.raises(SpacingError) as exc:
        read_volume(f)
    check_message(exc, "neg.tif", "spacing", "--spacing DZ DY DX")
    assert read_volume(f, spacing=(2.5, 0.5, 0.5)).spacing == (2.5, 0.5, 0.5)


def test_tiff_single_page_is_2d(tmp_path):
    f = tmp_path / "one.tif"
    tifffile.imwrite(f, labels_zyx()[0], photometric="minisblack")
    with pytest.raises(VolumeError) as exc:
        read_volume(f)
    check_message(exc, "one.tif", "a single 2D image of shape (6, 7); slicerecon needs a stack of slices (Z, Y, X)")


def test_tiff_rgb_and_multichannel_are_errors(tmp_path):
    rgb = tmp_path / "rgb.tif"
    tifffile.imwrite(rgb, np.zeros((4, 6, 7, 3), np.uint8), photometric="rgb")
    with pytest.raises(VolumeError) as exc:
        read_volume(rgb)
    check_message(exc, "rgb.tif", "3 samples per pixel")
    zc = tmp_path / "zc.tif"
    tifffile.imwrite(zc, np.ones((4, 2, 6, 7), np.uint8), imagej=True, metadata={"axes": "ZCYX"})
    with pytest.raises(VolumeError) as exc:
        read_volume(zc)
    check_message(exc, "zc.tif", "multichannel", "ZCYX")


def test_tiff_truncated_or_fake_is_input_error(tmp_path):
    good = tmp_path / "good.tif"
    tifffile.imwrite(good, labels_zyx((6, 30, 40)), photometric="minisblack")
    trunc = tmp_path / "trunc.tif"
    trunc.write_bytes(good.read_bytes()[:400])
    fake = tmp_path / "fake.tiff"
    fake.write_text("not an image\n")
    for f, said in ((trunc, "truncated or damaged TIFF"), (fake, "cannot read this TIFF")):
        with pytest.raises(InputFileError) as exc:
            read_volume(f)
        check_message(exc, f.name, said)


# --------------------------------------------------------------------------------------
# folder of slices, PNG
# --------------------------------------------------------------------------------------


def write_png_slices(folder: Path, stack: np.ndarray, stem="slice", start=1):
    folder.mkdir(exist_ok=True)
    for k, plane in enumerate(stack):
        Image.fromarray(plane).save(folder / f"{stem}{k + start}.png")


def test_folder_of_pngs_in_natural_order(tmp_path):
    # slice k holds the value k + 1 in a pixel that moves with k: order is checked by content
    stack = np.zeros((10, 8, 12), np.uint8)
    for k in range(10):
        stack[k, k % 8, k] = k + 1
    folder = tmp_path / "slices"
    write_png_slices(folder, stack)
    (folder / "notes.txt").write_text("ignored")
    (folder / ".hidden.png").write_bytes(b"ignored")
    with pytest.warns(SpacingWarning, match=r"^slices: no voxel spacing in PNG slices"):
        vol = read_volume(folder)
    np.testing.assert_array_equal(vol.labels, stack)
    assert vol.spacing == (1.0, 1.0, 1.0)
    assert read_volume(str(folder) + "/", spacing=(3, 1, 1)).spacing == (3.0, 1.0, 1.0)


def test_folder_png_0_255_masks_become_label_one(tmp_path):
    stack = np.zeros((3, 5, 6), np.uint8)
    stack[:, 1:4, 2:5] = 255
    write_png_slices(tmp_path / "m", stack)
    vol = read_volume(tmp_path / "m", spacing=(2, 1, 1))
    assert vol.voxel_counts() == {1: 27}


def test_folder_one_bit_and_palette_pngs(tmp_path):
    folder = tmp_path / "p"
    folder.mkdir()
    mask = np.zeros((5, 6), bool)
    mask[1:3, 1:4] = True
    Image.fromarray(mask).save(folder / "s1.png")  # mode "1"
    pal = Image.fromarray((mask * 1).astype(np.uint8), mode="L").convert("P")
    pal.save(folder / "s2.png")
    vol = read_volume(folder, spacing=(1, 1, 1))
    assert vol.shape == (2, 5, 6)
    np.testing.assert_array_equal(vol.labels[0] > 0, mask)


def test_folder_of_tiffs_takes_spacing_from_first(tmp_path):
    folder = tmp_path / "t"
    folder.mkdir()
    lab = labels_zyx()
    for k, plane in enumerate(lab):
        tifffile.imwrite(folder / f"img_{k}.tif", plane, imagej=True, resolution=(4.0, 2.0),
                         metadata={"unit": "mm", "spacing": 3.0})
    with no_warnings():
        vol = read_volume(folder)
    np.testing.assert_array_equal(vol.labels, lab)
    assert vol.spacing == pytest.approx((3.0, 0.5, 0.25), rel=1e-12)


def test_folder_errors(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "a.txt").write_text("x")
    with pytest.raises(InputFileError) as exc:
        read_volume(empty)
    check_message(exc, "empty", "no .tif, .tiff or .png slices")

    odd = tmp_path / "odd"
    write_png_slices(odd, np.ones((3, 5, 6), np.uint8))
    Image.fromarray(np.ones((5, 7), np.uint8)).save(odd / "slice10.png")
    with pytest.raises(VolumeError) as exc:
        read_volume(odd)
    check_message(exc, "odd", "slice10.png has shape (5, 7), but slice1.png has (5, 6)")

    rgb = tmp_path / "rgb"
    write_png_slices(rgb, np.ones((2, 5, 6), np.uint8))
    Image.fromarray(np.ones((5, 6, 3), np.uint8)).save(rgb / "slice3.png")
    with pytest.raises(VolumeError) as exc:
        read_volume(rgb)
    check_message(exc, "rgb", "slice3.png", "colour")

    multi = tmp_path / "multi"
    multi.mkdir()
    tifffile.imwrite(multi / "a.tif", labels_zyx(), photometric="minisblack")
    with pytest.raises(VolumeError) as exc:
        read_volume(multi)
    check_message(exc, "multi", "a.tif: holds 5 pages")

    broken = tmp_path / "broken"
    write_png_slices(broken, np.ones((2, 5, 6), np.uint8))
    (broken / "slice3.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(InputFileError) as exc:
        read_volume(broken)
    check_message(exc, "broken", "slice3.png", "cannot read this PNG")


def test_single_png_is_2d(tmp_path):
    f = tmp_path / "mask.png"
    Image.fromarray(np.ones((5, 6), np.uint8)).save(f)
    with pytest.raises(VolumeError) as exc:
        read_volume(f)
    check_message(exc, "mask.png", "a single 2D image of shape (5, 6)")


# --------------------------------------------------------------------------------------
# NIfTI, NRRD, MetaImage through SimpleITK
# --------------------------------------------------------------------------------------

ITK_EXTENSIONS = [".nii", ".nii.gz", ".nrrd", ".nhdr", ".mha", ".mhd"]


@pytest.mark.parametrize("ext", ITK_EXTENSIONS)
@pytest.mark.parametrize("flip", [False, True], ids=["proper", "improper"])
def test_itk_formats_round_trip_geometry(tmp_path, ext, flip):
    lab = labels_zyx((5, 6, 7), np.int16)
    img = sitk.GetImageFromArray(lab)
    spacing_xyz = (0.7, 0.8, 2.5)
    origin = (10.25, -20.5, 30.75)
    d = rotation([1, 2, 3], 0.7) @ np.diag([1.0, 1.0, -1.0 if flip else 1.0])
    img.SetSpacing(spacing_xyz)
    img.SetOrigin(origin)
    img.SetDirection(d.ravel().tolist())
    f = tmp_path / f"vol{ext}"
    sitk.WriteImage(img, str(f))

    with no_warnings():
        vol = read_volume(f)
    np.testing.assert_array_equal(vol.labels, lab)
    # NIfTI keeps its header in single precision
    tol = 1e-5 if ext.startswith(".nii") else 1e-12
    assert vol.spacing == pytest.approx(spacing_xyz[::-1], rel=tol)
    np.testing.assert_allclose(vol.origin, origin, rtol=0, atol=tol * 100)
    np.testing.assert_allclose(vol.direction, d, rtol=0, atol=tol)
    # the frame contract against SimpleITK's own index -> physical map (NIfTI's single
    # precision rotation is snapped to the nearest orthonormal one: ~1e-7 mm apart here)
    back = sitk.ReadImage(str(f))
    ijk = np.array([(0, 0, 0), (6, 0, 0), (0, 5, 0), (0, 0, 4), (3, 2, 1), (6, 5, 4)])
    dz, dy, dx = vol.spacing
    frame = vol.frame_origin + ijk * np.array([dx, dy, dz])
    want = np.array([back.TransformIndexToPhysicalPoint(tuple(int(v) for v in p)) for p in ijk])
    np.testing.assert_allclose(vol.to_physical(frame), want, rtol=0, atol=1e-6 if ext.startswith(".nii") else 1e-9)
    np.testing.assert_allclose(vol.direction.T @ vol.direction, np.eye(3), rtol=0, atol=1e-14)


def test_nrrd_segment_names(tmp_path):
    lab = labels_zyx()
    img = sitk.GetImageFromArray(lab)
    img.SetMetaData("Segment0_Name", "liver")
    img.SetMetaData("Segment0_LabelValue", "1")
    img.SetMetaData("Segment1_Name", "tumour")
    img.SetMetaData("Segment1_LabelValue", "2")
    img.SetMetaData("Segment2_Name", "no value key")
    f = tmp_path / "seg.nrrd"
    sitk.WriteImage(img, str(f))
    vol = read_volume(f)
    assert vol.label_names == {1: "liver", 2: "tumour"}
    g = tmp_path / "plain.nii.gz"
    sitk.WriteImage(sitk.GetImageFromArray(lab), str(g))
    assert read_volume(g).label_names == {}


def test_itk_float_labels_are_cast(tmp_path):
    lab = labels_zyx()
    f = tmp_path / "float.mha"
    sitk.WriteImage(sitk.GetImageFromArray(lab.astype(np.float32)), str(f))
    vol = read_volume(f)
    assert vol.labels.dtype.kind == "u"
    np.testing.assert_array_equal(vol.labels, lab)
    g = tmp_path / "frac.mha"
    sitk.WriteImage(sitk.GetImageFromArray(lab.astype(np.float32) * 0.5), str(g))
    with pytest.raises(VolumeError) as exc:
        read_volume(g)
    check_message(exc, "frac.mha", "voxel(s) hold fractional values")


def test_itk_dimension_and_component_errors(tmp_path):
    two = tmp_path / "two.nii.gz"
    sitk.WriteImage(sitk.GetImageFromArray(np.ones((5, 6), np.uint8)), str(two))
    with pytest.raises(VolumeError) as exc:
        read_volume(two)
    check_message(exc, "two.nii.gz", "a single 2D image of shape (5, 6)")

    vec = tmp_path / "vec.nrrd"
    sitk.WriteImage(sitk.GetImageFromArray(np.ones((3, 4, 5, 3), np.uint8), isVector=True), str(vec))
    with pytest.raises(VolumeError) as exc:
        read_volume(vec)
    check_message(exc, "vec.nrrd", "3 values per voxel")

    frames = [sitk.GetImageFromArray(labels_zyx())] * 2
    four = tmp_path / "four.nii.gz"
    sitk.WriteImage(sitk.JoinSeries(frames), str(four))
    with pytest.raises(VolumeError) as exc:
        read_volume(four)
    check_message(exc, "four.nii.gz", "4D image")

    one = tmp_path / "one_t.nii.gz"
    sitk.WriteImage(sitk.JoinSeries(frames[:1]), str(one))
    np.testing.assert_array_equal(read_volume(one).labels, labels_zyx())


@pytest.mark.parametrize("name", ["text.nii.gz", "text.nrrd", "text.mha", "text.nii"])
def test_itk_corrupt_is_input_error(tmp_path, name):
    f = tmp_path / name
    f.write_text("this is not an image\n")
    with pytest.raises(InputFileError) as exc:
        read_volume(f)
    check_message(exc, name, "cannot read this file")


def test_mhd_missing_data_file(tmp_path):
    f = tmp_path / "head.mhd"
    f.write_text("ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = gone.raw\n")
    with pytest.raises(InputFileError) as exc:
        read_volume(f)
    check_message(exc, "head.mhd", "cannot read this file")


# --------------------------------------------------------------------------------------
# .npy, paths, override
# --------------------------------------------------------------------------------------


def test_npy(tmp_path):
    lab = labels_zyx()
    f = tmp_path / "lab.npy"
    np.save(f, lab)
    with pytest.warns(SpacingWarning, match=r"^lab.npy: no voxel spacing"):
        vol = read_volume(f)
    np.testing.assert_array_equal(vol.labels, lab)
    assert vol.spacing == (1.0, 1.0, 1.0) and vol.origin == (0.0, 0.0, 0.0)
    with no_warnings():
        assert read_volume(f, spacing=[4, 0.5, 0.5]).spacing == (4.0, 0.5, 0.5)


def test_npy_errors(tmp_path):
    obj = tmp_path / "obj.npy"
    np.save(obj, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    fake = tmp_path / "fake.npy"
    fake.write_text("hello")
    for f, frag in ((obj, "cannot read this .npy file"), (fake, "not a .npy file")):
        with pytest.raises(InputFileError) as exc:
            read_volume(f)
        check_message(exc, f.name, frag)
    flat = tmp_path / "flat.npy"
    np.save(flat, np.ones((5, 6), np.uint8))
    with pytest.raises(VolumeError) as exc:
        read_volume(flat, spacing=(1, 1, 1))
    check_message(exc, "flat.npy", "a single 2D image of shape (5, 6)")


def test_missing_and_unsupported(tmp_path):
    with pytest.raises(InputFileError) as exc:
        read_volume(tmp_path / "nope.nii.gz")
    assert str(exc.value) == "nope.nii.gz: no such file or directory"
    for name in ("scan.jpg", "README"):
        f = tmp_path / name
        f.write_text("x")
        with pytest.raises(InputFileError) as exc:
            read_volume(f)
        check_message(exc, name, "unsupported file type", ".tif", ".nii.gz", ".nrrd", ".mha", ".npy", "folder")


def test_uppercase_extension(tmp_path):
    f = tmp_path / "STACK.TIF"
    tifffile.imwrite(f, labels_zyx(), photometric="minisblack")
    assert read_volume(f, spacing=(1, 1, 1)).shape == (5, 6, 7)


@pytest.mark.parametrize("bad", [(0, 1, 1), (-1, 1, 1), (np.nan, 1, 1), (1, 1)])
def test_spacing_override_is_validated(tmp_path, bad):
    f = tmp_path / "lab.npy"
    np.save(f, labels_zyx())
    with pytest.raises(SpacingError, match="^spacing must be 3 numbers"):
        read_volume(f, spacing=bad)


def test_spacing_override_replaces_file_spacing(tmp_path):
    img = sitk.GetImageFromArray(labels_zyx())
    img.SetSpacing((0.7, 0.8, 2.5))
    img.SetOrigin((1, 2, 3))
    f = tmp_path / "v.nrrd"
    sitk.WriteImage(img, str(f))
    vol = read_volume(f, spacing=(5, 0.5, 0.25))
    assert vol.spacing == (5.0, 0.5, 0.25) and vol.origin == (1.0, 2.0, 3.0)


# --------------------------------------------------------------------------------------
# real data (read-only, ../shared/data_real)
# --------------------------------------------------------------------------------------


def real(rel: str) -> Path:
    p = DATA_REAL / rel
    if not p.exists():
        pytest.skip(f"{p} is not available")
    return p


@pytest.fixture(scope="module")
def frog():
    """The frog, read in a fresh process, as the CLI reads it (see
    tests/test_native_memory.py for the header fix that makes in-process reads exact)."""
    import json
    import subprocess
    import sys

    script = ("import json, sys\n"
              "from slicerecon.io.volume import read_volume\n"
              "v = read_volume(sys.argv[1])\n"
              "print(json.dumps({'shape': list(v.shape), 'dtype': str(v.labels.dtype),"
              " 'spacing': list(v.spacing), 'counts': {str(k): int(c) for k, c in"
              " v.voxel_counts().items()}}))\n")
    r = subprocess.run([sys.executable, "-c", script, str(real("frogtissue/frogtissue.mhd"))],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.realdata
def test_real_frog(frog):
    assert tuple(frog["shape"]) == (136, 470, 500)
    assert frog["dtype"] == "uint8"
    assert tuple(frog["spacing"]) == (1.5, 1.0, 1.0)
    counts = {int(k): v for k, v in frog["counts"].items()}
    present = np.array(sorted(counts))
    # the 15 tissues, and stray labels 16..29 of at most 252 voxels each
    assert set(range(1, 16)) <= set(present.tolist()) and present.max() <= 29
    assert all(counts[v] <= 252 for v in present if v >= 16)
    assert all(counts[v] > 252 for v in range(1, 16))


@pytest.mark.realdata
def test_real_brain1():
    vol = read_volume(real("pyradiomics_labels/brain1_label.nrrd"))
    assert vol.shape == (25, 256, 256)
    assert vol.spacing == pytest.approx((6.5, 0.78125, 0.78125), rel=1e-9)
    np.testing.assert_allclose(vol.direction, np.diag([1.0, -1.0, 1.0]))
    assert vol.labels_present().tolist() == [1]
    assert np.count_nonzero(vol.mask(1).any(axis=(1, 2))) == 7  # "7 labelled slices"


@pytest.mark.realdata
def test_real_liver_nrrd_and_names():
    p = real("dicomseg_liver/liver_seg_dcmqi.nrrd")
    vol = read_volume(p)
    assert vol.voxel_counts() == {1: 107098}
    assert vol.spacing == pytest.approx((1.0, 0.810547, 0.810547), rel=1e-9)
    header = p.read_bytes().split(b"\n\n", 1)[0]
    if b"Segment0_Name" in header:
        assert vol.label_names
    else:
        assert vol.label_names == {}


@pytest.mark.realdata
def test_real_ibsi_masks():
    phantom = read_volume(real("ibsi_digital_phantom/mask.nii.gz"))
    assert phantom.voxel_counts() == {1: 74} and phantom.spacing == (2.0, 2.0, 2.0)
    # voxel-counting volume from the IBSI consensus: 592 mm^3
    assert 74 * np.prod(phantom.spacing) == 592.0
    sts = read_volume(real("ibsi_sts001/CT_mask.nii.gz"))
    assert sts.shape == (59, 202, 198)
    assert sts.spacing == pytest.approx((3.27, 0.976562, 0.976562), rel=1e-6)


# ---- MetaImage with a wrong CompressedDataSize -----------------------------------------


@pytest.mark.parametrize("detached", [False, True])
def test_metaimage_compressed_size_repair_and_no_temp_folder_otherwise(tmp_path, monkeypatch,
                                                                       detached):
    """A header that understates ``CompressedDataSize`` (as the frog tissue file does) is
    read through a corrected copy in a temporary folder and gives the labels written; a
    right header is read as it is, with no temporary folder; one that overstates it (the
    data is cut short) is a one-line error."""
    import re
    import tempfile

    made = []
    real = tempfile.TemporaryDirectory

    def counting(*a, **k):
        made.append(1)
        return real(*a, **k)

    monkeypatch.setattr(tempfile, "TemporaryDirectory", counting)
    labels = (np.random.default_rng(1).random((5, 16, 16)) * 4).astype(np.uint8)
    labels[0, 0, 0] = 1
    path = tmp_path / ("a.mhd" if detached else "a.mha")
    sitk.WriteImage(sitk.GetImageFromArray(labels), str(path), useCompression=True)
    np.testing.assert_array_equal(read_volume(path).labels, labels)
    assert made == [], "a right header needs no temporary folder"
    head = path.read_bytes()
    size = int(re.search(rb"CompressedDataSize = (\d+)", head).group(1))
    for declared, ok in ((size - 7, True), (size + 7, False)):
        edited = head.replace(b"CompressedDataSize = %d" % size,
                              b"CompressedDataSize = %d" % declared)
        path.write_bytes(edited)
        made.clear()
        if ok:
            np.testing.assert_array_equal(read_volume(path).labels, labels)
            assert made == [1]
        else:
            with pytest.raises(InputFileError, match=rf"{path.name}: the header declares "
                                                     rf"CompressedDataSize = {declared}"):
                read_volume(path)
            assert made == []
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["a.mhd", "a.zraw"] if detached else ["a.mha"])


# --------------------------------------------------------------------------------------
# where the names live
# --------------------------------------------------------------------------------------


def test_volume_is_one_type_wherever_it_is_imported_from():
    """The type lives in io.labelmap, which imports no reader; the readers' modules and the
    io package hand out that same object."""
    import slicerecon.io as io
    from slicerecon.io import labelmap, seg, volume

    assert volume.Volume is labelmap.Volume is io.Volume is Volume
    assert volume.SpacingWarning is labelmap.SpacingWarning is SpacingWarning
    assert volume.validate_spacing is labelmap.validate_spacing is validate_spacing
    assert io.read_volume is volume.read_volume and io.read_dicom_seg is seg.read_dicom_seg
    assert Volume.__module__ == "slicerecon.io.labelmap"


def test_importing_io_loads_no_heavy_library():
    """``import slicerecon.io`` (every reader and writer) loads numpy, not the libraries the
    readers use; those load inside the functions."""
    import subprocess
    import sys

    heavy = ["SimpleITK", "pydicom", "pyvista", "vtk", "trimesh", "tifffile", "PIL", "scipy"]
    script = (f"import sys, slicerecon.io\n"
              f"print([m for m in {heavy!r} if m in sys.modules])\n")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
