"""Morphological contour interpolation (ITK): the fine grid, the fill, the mesh, the registry."""

import importlib
import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from slicerecon.surface import mci
from slicerecon.errors import SpacingError, VolumeError
from slicerecon.mesh.checks import check_mesh
from slicerecon.reconstruct import METHODS, reconstruct
from slicerecon.io.volume import Volume, read_volume
from slicerecon.surface.volumetric import marching_cubes_mesh

from conftest import ROOT, SYNTHETIC

needs_itk = pytest.mark.skipif(not mci.available(),
                               reason="itk-morphologicalcontourinterpolation is not installed")
#: ITK loads in many seconds on its first call (once per process, in the itk_warm fixture)
itk_slow = pytest.mark.slow


@pytest.fixture(scope="module")
def itk_warm():
    """Load ITK once for the module (its first call takes many seconds)."""
    if not mci.available():
        pytest.skip("itk-morphologicalcontourinterpolation is not installed")
    m = np.zeros((2, 6, 6), bool)
    m[:, 1:5, 1:5] = True
    mci.fill_between_slices(m, (2.0, 1.0, 1.0))
    return True


def _truth(file):
    stacks = json.loads((SYNTHETIC / "truth.json").read_text())["stacks"]
    return next(s for s in stacks if s["file"] == file)


def _disk(shape, centre, radius):
    y, x = np.indices(shape)
    return (x - centre[0]) ** 2 + (y - centre[1]) ** 2 <= radius ** 2


# --------------------------------------------------------------------------------------
# the fine grid
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dz, fine_dz, n", [(4.0, 1.0, 4), (4.0 * (1 + 1e-12), 1.0, 4),
                                            (5.0, 0.78, 7), (2.5, 1.0, 3), (1.0, 2.0, 1),
                                            (3.0, 3.0, 1), (0.3, 0.1, 3)])
def test_fine_steps(dz, fine_dz, n):
    """``dz / n`` is ``fine_dz`` when it divides ``dz`` (up to round-off), else just below it."""
    assert mci.fine_steps(dz, fine_dz) == n
    if n > 1:
        assert dz / n <= fine_dz * (1 + 1e-9)
        assert dz / (n - 1) > fine_dz


# --------------------------------------------------------------------------------------
# the fill
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("file", ["sphere_dz4.tif", "ellipsoid_dz4.tif", "torus_lying_dz4.tif",
                                  "two_objects_dz4.tif", "y_tube_dz4.tif"])
@itk_slow
def test_original_slices_kept_exactly(itk_warm, file):
    vol = read_volume(SYNTHETIC / file)
    m = vol.mask(1)
    fine, dz_fine = mci.fill_between_slices(m, vol.spacing)
    n = round(vol.spacing[0] / dz_fine)
    assert n == 4 and dz_fine == 1.0  # 4 mm slices, 1 mm pixels
    assert fine.shape == ((m.shape[0] - 1) * n + 1,) + m.shape[1:]
    np.testing.assert_array_equal(fine[::n], m)
    # nothing before the first non-empty slice or after the last: no extrapolation
    ks = np.flatnonzero(m.any(axis=(1, 2)))
    assert not fine[:ks[0] * n].any() and not fine[ks[-1] * n + 1:].any()
    # every slice between is filled with something
    assert fine[ks[0] * n:ks[-1] * n + 1].any(axis=(1, 2)).all()


@itk_slow
def test_cylinder_fills_to_the_exact_extrusion(itk_warm):
    """Identical slices fill to the same slice at every fine z, and to nothing beyond."""
    Z, Y, X = 9, 30, 34
    disk = _disk((Y, X), (16, 14), 9.5)
    m = np.zeros((Z, Y, X), bool)
    m[2:7] = disk
    spacing = (3.0, 0.5, 0.5)
    fine, dz_fine = mci.fill_between_slices(m, spacing)
    assert dz_fine == 0.5  # the in-plane pixel: 6 fine steps per slice gap
    want = np.zeros((8 * 6 + 1, Y, X), bool)
    want[2 * 6:6 * 6 + 1] = disk
    np.testing.assert_array_equal(fine, want)
    # the mesh is marching cubes of that extrusion, ending half a fine step beyond the slices
    V, F = mci.morphological_contour_interpolation(m, spacing)
    V2, F2 = marching_cubes_mesh(want, (dz_fine, 0.5, 0.5))
    np.testing.assert_allclose(V, V2, atol=1e-12)
    np.testing.assert_array_equal(F, F2)
    assert V[:, 2].min() == pytest.approx(2 * 3.0 - 0.25)
    assert V[:, 2].max() == pytest.approx(6 * 3.0 + 0.25)


@itk_slow
def test_non_integer_ratio_keeps_the_slices_on_the_grid(itk_warm):
    """dz = 2.5 mm with 1 mm pixels: 3 fine steps of 5/6 mm, the slices at fine 3 k."""
    m = np.zeros((4, 24, 24), bool)
    for k, r in enumerate([4.0, 7.0, 9.0, 5.0]):
        m[k] = _disk((24, 24), (11.5, 12), r)
    fine, dz_fine = mci.fill_between_slices(m, (2.5, 1.0, 1.0))
    assert dz_fine == pytest.approx(2.5 / 3)
    assert fine.shape[0] == 10
    np.testing.assert_array_equal(fine[::3], m)
    # between nested disks the fill lies between them
    for k in range(3):
        lo, hi = np.minimum(m[k], m[k + 1]), np.maximum(m[k], m[k + 1])
        for s in fine[3 * k + 1:3 * k + 3]:
            assert not (lo & ~s).any() and not (s & ~hi).any()


@itk_slow
def test_empty_slice_between_two_objects_stays_empty(itk_warm):
    """An object ends at its last slice: an empty slice between two is not bridged."""
    m = np.zeros((5, 20, 20), bool)
    m[0:2, 5:15, 5:15] = True
    m[3:5, 6:14, 6:14] = True
    fine, dz_fine = mci.fill_between_slices(m, (4.0, 1.0, 1.0))
    np.testing.assert_array_equal(fine[::4], m)
    assert not fine[5:12].any()  # strictly between slices 1 and 3
    assert (fine[:5] == m[0]).all() and (fine[12:] == m[4]).all()


@itk_slow
def test_shift_in_plane_shifts_the_fill(itk_warm):
    """Working on the bounding box is invisible: a shifted stack gives the shifted fill."""
    vol = read_volume(SYNTHETIC / "twisted_ellipsoid_dz4.tif")
    m = vol.mask(1)
    a, _ = mci.fill_between_slices(m, vol.spacing)
    shifted = np.pad(m, ((0, 0), (3, 0), (0, 5)))
    b, _ = mci.fill_between_slices(shifted, vol.spacing)
    np.testing.assert_array_equal(b[:, 3:, :-5], a)
    assert not b[:, :3].any() and not b[:, :, -5:].any()


# --------------------------------------------------------------------------------------
# the mesh
# --------------------------------------------------------------------------------------


@needs_itk
@itk_slow
def test_sphere_mesh_valid_and_volume(itk_warm):
    s = _truth("sphere_dz4.tif")
    vol = read_volume(SYNTHETIC / s["file"])
    mesh = reconstruct(vol, label=1, method="mci")
    c = check_mesh(mesh.vertices, mesh.faces)
    assert c.ok, c.problems()
    assert c.n_components == 1 and c.genus == 0
    # the object ends half a fine step (0.5 mm) beyond its first and last slices (z = 4, 36):
    # the truth cut there, pi * int (r^2 - u^2) du over |u| <= 16.5
    r, h = s["params"]["radius"], 16.5
    cut = np.pi * (2 * r * r * h - 2 * h ** 3 / 3)
    assert s["volume_mm3"] > cut
    # between slices, the fill follows the slices' areas about linearly where the sphere's
    # are concave in z, and marching cubes cuts pixel corners: within 5 % below the cut truth
    assert 0.95 * cut < c.signed_volume < cut
    np.testing.assert_allclose(mesh.vertices[:, 2].min(), 4.0 - 0.5, atol=1e-9)
    np.testing.assert_allclose(mesh.vertices[:, 2].max(), 36.0 + 0.5, atol=1e-9)
    assert mesh.info["mci_dz_fine"] == 1.0


def _rotated_volume():
    """The shipped NRRD sphere given a rotation with a reflection (det -1) and its origin."""
    vol = read_volume(SYNTHETIC / "sphere_dz2.nrrd")
    c, s = np.cos(0.4), np.sin(0.4)
    direction = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, -1.0]])
    return Volume.from_array(vol.labels, spacing=vol.spacing, origin=vol.origin,
                             direction=direction)


@needs_itk
@itk_slow
def test_reconstruct_maps_to_the_physical_frame(itk_warm):
    vol = _rotated_volume()
    dz, dy, dx = vol.spacing
    # with a fine grid as coarse as the slices there is nothing to fill: exactly mc
    coarse = reconstruct(vol, label=1, method="mci", fine_dz=dz)
    mc = reconstruct(vol, label=1, method="mc")
    np.testing.assert_allclose(coarse.vertices, mc.vertices, atol=1e-9)
    np.testing.assert_array_equal(coarse.faces, mc.faces)
    # the default: outward in the physical frame, the same voxels' frame box in x and y as
    # mc, and ending half a fine step beyond the first and last slices in z
    mesh = reconstruct(vol, label=1, method="mci")
    c = check_mesh(mesh.vertices, mesh.faces)
    assert c.ok and c.signed_volume > 0, c.problems()
    fr = vol.to_frame(mesh.vertices)
    fr_mc = vol.to_frame(mc.vertices)
    np.testing.assert_allclose(fr[:, :2].min(0), fr_mc[:, :2].min(0), atol=1e-9)
    np.testing.assert_allclose(fr[:, :2].max(0), fr_mc[:, :2].max(0), atol=1e-9)
    ks = np.flatnonzero(vol.mask(1).any(axis=(1, 2)))
    z0 = vol.frame_origin[2]
    half = 0.5 * mesh.info["mci_dz_fine"]
    np.testing.assert_allclose(fr[:, 2].min(), z0 + ks[0] * dz - half, atol=1e-9)
    np.testing.assert_allclose(fr[:, 2].max(), z0 + ks[-1] * dz + half, atol=1e-9)


# --------------------------------------------------------------------------------------
# the registry and the optional dependency
# --------------------------------------------------------------------------------------


def test_registered_exactly_when_installed():
    assert ("mci" in METHODS) == mci.available()
    assert mci.available() == (importlib.util.find_spec("itk") is not None
                               and (importlib.util.find_spec("itk.MorphologicalContourInterpolationPython")
                                    is not None))


def test_absent_package_leaves_the_registry_without_mci(monkeypatch):
    from slicerecon.surface import methods

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name.split(".")[0] == "itk" else real(name, *a))
    before = dict(METHODS)
    METHODS.pop("mci", None)
    try:
        assert not mci.available()
        methods._register_mci()
        assert "mci" not in METHODS
        m = np.zeros((3, 6, 6), bool)
        m[:, 1:5, 1:5] = True
        with pytest.raises(ModuleNotFoundError, match="itk-morphologicalcontourinterpolation"):
            mci.fill_between_slices(m, (2.0, 1.0, 1.0))
        # nothing to fill needs no ITK: one fine step per slice gap
        fine, dz_fine = mci.fill_between_slices(m, (2.0, 1.0, 1.0), fine_dz=2.0)
        np.testing.assert_array_equal(fine, m)
    finally:
        monkeypatch.undo()
        methods._register_mci()
        assert ("mci" in METHODS) == ("mci" in before)
        METHODS.clear()
        METHODS.update(before)  # the registry as it was, in its order


def test_import_does_not_load_itk():
    code = "import sys, slicerecon.surface.mci, slicerecon.reconstruct; print('itk' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("func", [mci.fill_between_slices, mci.morphological_contour_interpolation])
def test_bad_input(func):
    m = np.zeros((3, 6, 6), bool)
    m[1, 2:4, 2:4] = True
    with pytest.raises(VolumeError, match=r"mask must be \(Z, Y, X\); got 2"):
        func(m[0], (2.0, 1.0, 1.0))
    with pytest.raises(VolumeError, match="empty"):
        func(np.zeros((3, 6, 6)), (2.0, 1.0, 1.0))
    with pytest.raises(SpacingError, match="spacing"):
        func(m, (2.0, 0.0, 1.0))
    with pytest.raises(SpacingError, match="spacing"):
        func(m, (2.0, 1.0))
    for bad in (0.0, -1.0, float("nan"), float("inf"), "fine"):
        with pytest.raises(SpacingError, match="fine_dz must be a number of mm > 0"):
            func(m, (2.0, 1.0, 1.0), fine_dz=bad)
