"""Tests of slicerecon.data (shapes, stacks, pairs): exact measures, truth meshes, stacks, files, 2D pairs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.ndimage as ndi
from hypothesis import example, given, settings
from hypothesis import strategies as st

from slicerecon import data as syn
from slicerecon.data import shapes as shapes_mod
from slicerecon.data import stacks
from slicerecon.contours.curves import signed_area
from slicerecon.errors import (
    CurveError,
    InputFileError,
    LabelError,
    MethodError,
    SliceReconError,
    SpacingError,
    VolumeError,
)

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "data_synthetic"

#: Smallest principal curvature radius (mm) of each default shape's surface, which sets the
#: chord error of a mesh with vertices on the surface: relative volume and area errors of
#: such a mesh are at most C (edge / rho)^2 with C = 0.5 (measured: 0.03 to 0.38).
RHO = {
    "sphere": 20.0,
    "ellipsoid": 11.0 ** 2 / 24.0,
    "torus_lying": 6.0,
    "torus_standing": 8.0,
    "y_tube": 5.0,
    "hollow_shell": 8.0 ** 2 / 12.0,
    "two_objects": 8.0 ** 2 / 14.0,
    "twisted_ellipsoid": 9.0 ** 2 / 24.0,
}
CHORD_C = 0.5


def _trimesh(V, F):
    import trimesh

    return trimesh.Trimesh(V, F, process=False)


def _components(mask2d):
    return ndi.label(mask2d)[1]


def _holes(mask2d):
    """Background components not connected to the border (4-connected background)."""
    bg = np.pad(~np.asarray(mask2d, dtype=bool), 1, constant_values=True)
    return ndi.label(bg)[1] - 1


def _run_lengths(seq):
    """Collapse repeats: [0, 0, 1, 1, 2, 1] -> [0, 1, 2, 1]."""
    seq = list(seq)
    return [v for i, v in enumerate(seq) if i == 0 or v != seq[i - 1]]


@pytest.fixture(scope="module")
def shapes():
    return {name: syn.make_shape(name) for name in syn.SHAPES}


# ------------------------------------------------------------------ exact measures

def _legendre_area(a, b, c):
    """Ellipsoid area by Legendre's incomplete elliptic integrals (a >= b >= c)."""
    from scipy.special import ellipeinc, ellipkinc

    a, b, c = sorted((a, b, c), reverse=True)
    if a == c:
        return 4 * math.pi * a * a
    phi = math.acos(c / a)
    m = a * a * (b * b - c * c) / (b * b * (a * a - c * c))
    s = math.sin(phi)
    return 2 * math.pi * c * c + 2 * math.pi * a * b / s * (ellipeinc(phi, m) * s * s + ellipkinc(phi, m) * (1 - s * s))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.5, 50.0), min_size=3, max_size=3))
def test_ellipsoid_area_carlson_agrees_with_legendre(axes):
    a, b, c = axes
    assert syn.ellipsoid_area(a, b, c) == pytest.approx(_legendre_area(a, b, c), rel=1e-11)


def test_ellipsoid_area_closed_forms_of_spheroids():
    # oblate spheroid a = b > c: S = 2 pi a^2 + pi c^2 / e ln((1 + e) / (1 - e))
    a, c = 10.0, 6.0
    e = math.sqrt(1 - c * c / (a * a))
    oblate = 2 * math.pi * a * a + math.pi * c * c / e * math.log((1 + e) / (1 - e))
    assert syn.ellipsoid_area(a, a, c) == pytest.approx(oblate, rel=1e-13)
    # prolate a = b < c: S = 2 pi a^2 (1 + c / (a e) asin e)
    a, c = 6.0, 10.0
    e = math.sqrt(1 - a * a / (c * c))
    prolate = 2 * math.pi * a * a * (1 + c / (a * e) * math.asin(e))
    assert syn.ellipsoid_area(a, a, c) == pytest.approx(prolate, rel=1e-13)
    assert syn.ellipsoid_area(3, 3, 3) == pytest.approx(36 * math.pi, rel=1e-14)


def test_closed_form_values_of_the_default_shapes(shapes):
    assert shapes["sphere"].volume == pytest.approx(4 / 3 * math.pi * 20 ** 3, rel=1e-15)
    assert shapes["sphere"].area == pytest.approx(4 * math.pi * 20 ** 2, rel=1e-14)
    assert shapes["ellipsoid"].volume == pytest.approx(4 / 3 * math.pi * 24 * 16 * 11, rel=1e-15)
    t = shapes["torus_lying"]
    assert (t.volume, t.area) == pytest.approx((2 * math.pi ** 2 * 16 * 36, 4 * math.pi ** 2 * 16 * 6), rel=1e-15)
    sh = shapes["hollow_shell"]
    assert sh.volume == pytest.approx(4 / 3 * math.pi * (20 ** 3 - 12 * 9 * 8), rel=1e-14)
    assert sh.area == pytest.approx(4 * math.pi * 400 + syn.ellipsoid_area(12, 9, 8), rel=1e-14)
    two = syn.two_objects(label_map=True)
    assert two.volume_of(1) + two.volume_of(2) == pytest.approx(two.volume, rel=1e-15)
    assert two.volume_of(1) == pytest.approx(4 / 3 * math.pi * 12 ** 3, rel=1e-15)
    assert two.area_of(2) == pytest.approx(syn.ellipsoid_area(14, 9, 8), rel=1e-15)
    for name, s in shapes.items():
        if name not in ("y_tube", "twisted_ellipsoid"):
            assert s.volume_error == 0 and s.area_error == 0


# ------------------------------------------------------------------ truth meshes

@pytest.mark.parametrize("name", list(syn.SHAPES))
def test_truth_mesh_is_closed_oriented_and_converges_to_exact_measures(shapes, name):
    s = shapes[name]
    errs = []
    for edge in (1.0, 0.5):
        V, F = s.truth_mesh(edge=edge)
        m = _trimesh(V, F)
        assert m.is_watertight and m.is_winding_consistent
        assert m.volume > 0
        h = float(m.edges_unique_length.mean())
        assert h <= edge * 1.01
        tol = CHORD_C * (h / RHO[name]) ** 2
        ev, ea = m.volume / s.volume - 1, m.area / s.area - 1
        assert abs(ev) <= tol + s.volume_error / s.volume
        assert abs(ea) <= tol + s.area_error / s.area
        errs.append((ev, ea))
        # every vertex lies on the exact surface
        if name == "y_tube":
            assert np.abs(s.implicit(V)).max() < 1e-9
        elif name == "twisted_ellipsoid":
            assert np.abs(s.implicit(V)).max() < 1e-11
        else:
            assert np.abs(s.implicit(V)).max() < 1e-12
    # second order: halving the edge divides the error by about 4
    (v1, a1), (v2, a2) = errs
    assert 0.15 < v2 / v1 < 0.35
    if name not in ("y_tube", "twisted_ellipsoid"):  # their areas are extrapolated from such meshes
        assert 0.15 < a2 / a1 < 0.35


def test_truth_mesh_topology(shapes):
    euler = {"sphere": 2, "ellipsoid": 2, "torus_lying": 0, "torus_standing": 0, "y_tube": 2,
             "hollow_shell": 4, "two_objects": 4, "twisted_ellipsoid": 2}
    for name, chi in euler.items():
        m = _trimesh(*shapes[name].truth_mesh(edge=2.0))
        assert m.euler_number == chi, name
    # the cavity's faces are reversed: its own signed volume is negative
    sh = shapes["hollow_shell"]
    Vi, Fi = sh.inner.truth_mesh(edge=2.0)
    V, F = sh.truth_mesh(edge=2.0)
    inner = _trimesh(V, F[len(F) - len(Fi):])
    assert inner.volume < 0


def test_convex_truth_meshes_are_inscribed(shapes):
    """Vertices on a convex surface: the mesh is inscribed, so volume and area fall short."""
    for name in ("sphere", "ellipsoid"):
        m = _trimesh(*shapes[name].truth_mesh(edge=1.0))
        assert m.volume < shapes[name].volume and m.area < shapes[name].area


def test_label_map_truth_mesh_per_label():
    two = syn.two_objects(label_map=True)
    for lab in (1, 2):
        m = _trimesh(*two.truth_mesh(edge=1.0, label=lab))
        assert m.is_watertight and m.euler_number == 2
        assert m.volume == pytest.approx(two.volume_of(lab), rel=CHORD_C * (1.0 / RHO["two_objects"]) ** 2)
    with pytest.raises(LabelError, match="label 3"):
        two.truth_mesh(label=3)
    with pytest.raises(LabelError):
        two.volume_of(3)
    with pytest.raises(LabelError):
        syn.sphere().area_of(2)


def test_implicit_mesh_pipeline_recovers_a_sphere_within_its_stated_error():
    """The Y-tube's measures come from projected marching cubes + Richardson; on a sphere
    the same pipeline must land within its own error bound of the closed form."""
    r = 9.0
    ball = syn.CapsuleTree(np.array([[[0.0, 0, 0], [0.0, 0, 1e-9]]]), np.array([r]), 1.0, np.zeros(3))
    key = ball._key()
    vol, area, dv, da = shapes_mod._capsule_measures(key, 0.3)
    assert 0 < dv < 1e-3 * vol and 0 < da < 1e-3 * area
    assert abs(vol - 4 / 3 * math.pi * r ** 3) <= dv
    assert abs(area - 4 * math.pi * r ** 2) <= da


def test_y_tube_volume_by_randomly_shifted_point_sampling(shapes):
    """Point counts on a uniformly randomly shifted lattice are an unbiased volume estimate."""
    s = shapes["y_tube"]
    h = 0.5
    lo, _ = s.bounds
    rng = np.random.default_rng(0)
    vals = []
    for u in rng.random((8, 3)):
        lab, _ = syn.make_stack(s, spacing=(h, h, h), origin=lo - 2 * h + u * h)
        vals.append(np.count_nonzero(lab) * h ** 3)
    sem = np.std(vals, ddof=1) / math.sqrt(len(vals))
    assert sem < 2e-3 * s.volume
    assert abs(np.mean(vals) - s.volume) <= 4 * sem + s.volume_error
    assert s.volume_error < 1e-3 * s.volume and s.area_error < 1e-3 * s.area


# ------------------------------------------------------------------ stacks

#: Point sampling at 0.5 mm: relative volume error of voxel count x voxel volume.  On a
#: lattice aligned with the shape the error is a lattice-point-counting fluctuation (the
#: Gauss circle problem), measured 0.02-0.2 % for the ellipsoids and 0.7-1.7 % for the tubes.
VOXEL_TOL = {"sphere": 5e-3, "ellipsoid": 5e-3, "hollow_shell": 5e-3, "two_objects": 5e-3,
             "twisted_ellipsoid": 5e-3,
             "torus_lying": 3e-2, "torus_standing": 3e-2, "y_tube": 3e-2}


@pytest.mark.parametrize("name", list(syn.SHAPES))
def test_voxel_count_matches_volume_at_fine_spacing(shapes, name):
    s = shapes[name]
    lab, geo = syn.make_stack(s, spacing=(0.5, 0.5, 0.5))
    est = np.count_nonzero(lab) * geo.voxel_volume
    assert est == pytest.approx(s.volume, rel=VOXEL_TOL[name])


@settings(max_examples=15, deadline=None)
@given(dz=st.floats(0.8, 5.0), dy=st.floats(0.6, 2.5), dx=st.floats(0.6, 2.5),
       name=st.sampled_from(["ellipsoid", "torus_lying", "y_tube", "hollow_shell"]))
@example(dz=1.0, dy=0.8, dx=0.6, name="y_tube")  # centres (3.6, 4.8) on the radius-6 trunk
def test_stack_is_the_inside_test_at_voxel_centres(dz, dy, dx, name):
    s = syn.make_shape(name)
    lab, geo = syn.make_stack(s, spacing=(dz, dy, dx))
    assert geo.spacing == (dz, dy, dx) and geo.shape == lab.shape and lab.dtype == np.uint8
    x, y, z = geo.axis_positions()
    Z, Y, X = np.meshgrid(z, y, x, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    assert np.array_equal(lab.ravel(), s.inside(pts).astype(np.uint8))
    # default origin: voxel centres at integer multiples of the spacing
    for o, d in zip(geo.origin, (dx, dy, dz)):
        assert abs(o / d - round(o / d)) < 1e-9
    # one empty layer on each of the six sides, and the next layer occupied
    for axis in range(3):
        prof = lab.any(axis=tuple(a for a in range(3) if a != axis))
        assert not prof[0] and not prof[-1] and prof[1] and prof[-2]


def test_margin_and_touching_the_border(shapes):
    s = shapes["sphere"]
    for margin in (0, 2, 3):
        lab, _ = syn.make_stack(s, spacing=(2.0, 1.0, 1.0), margin=margin)
        for axis in range(3):
            prof = lab.any(axis=tuple(a for a in range(3) if a != axis))
            occ = np.flatnonzero(prof)
            assert occ[0] == margin and occ[-1] == len(prof) - 1 - margin
    full, geo = syn.make_stack(s, spacing=(2.0, 1.0, 1.0), margin=0)
    cut, geo_c = syn.make_stack(s, spacing=(2.0, 1.0, 1.0), margin=-2)
    assert np.array_equal(cut, full[2:-2, 2:-2, 2:-2])
    assert geo_c.origin == tuple(o + 2 * d for o, d in zip(geo.origin, (1.0, 1.0, 2.0)))
    # an explicit origin inside the shape's box: the shape is cut by the low borders
    lab, geo = syn.make_stack(s, spacing=(2.0, 1.0, 1.0), origin=(-5.0, -5.0, -5.0))
    assert geo.origin == (-5.0, -5.0, -5.0)
    assert lab[0].any() and lab[:, 0].any() and lab[:, :, 0].any()
    assert not lab[-1].any() and not lab[:, -1].any() and not lab[:, :, -1].any()
    lab, geo = syn.make_stack(s, spacing=(2.0, 1.0, 1.0), origin=(-5.0, -5.0, -5.0), size=(3, 4, 5))
    assert lab.shape == (3, 4, 5) and lab.all()


def test_translation_by_lattice_steps_leaves_labels_unchanged(shapes):
    for name in ("ellipsoid", "y_tube", "two_objects"):
        s = shapes[name]
        a, ga = syn.make_stack(s, spacing=(2.0, 1.0, 1.0))
        t = s.translated((3.0, -2.0, 4.0))
        b, gb = syn.make_stack(t, spacing=(2.0, 1.0, 1.0))
        assert np.array_equal(a, b)
        assert np.allclose(np.subtract(gb.origin, ga.origin), (3.0, -2.0, 4.0))


@pytest.mark.parametrize("name", list(syn.SHAPES))
def test_params_rebuild_the_shape_after_translation(shapes, name):
    s = shapes[name].translated((7.0, -3.0, 11.0))
    params = json.loads(json.dumps(s.params))
    r = syn.make_shape(s.name, **params)
    pts = np.random.default_rng(1).uniform(s.bounds[0] - 2, s.bounds[1] + 2, (5000, 3))
    assert np.array_equal(r.label_of(pts), s.label_of(pts))
    assert np.allclose(r.bounds, s.bounds)


def test_torus_lying_slices_go_one_two_one(shapes):
    s = shapes["torus_lying"]
    lab, geo = syn.make_stack(s, spacing=(0.5, 0.5, 0.5))
    counts = [_components(m) for m in lab]
    assert _run_lengths(counts) == [0, 1, 2, 1, 0]
    z = geo.axis_positions()[2]
    # two blobs exactly where |z| < R - r (away from the pinch, where pixels decide)
    far = np.abs(np.abs(z) - (16 - 6)) > 1.0
    occupied = np.abs(z) < 16 + 6 - 1.0
    expect = np.where(np.abs(z) < 10, 2, 1)
    assert np.array_equal(np.asarray(counts)[far & occupied], expect[far & occupied])


def test_torus_standing_slices_are_annuli(shapes):
    from skimage.measure import euler_number

    lab, _ = syn.make_stack(shapes["torus_standing"], spacing=(1.0, 0.5, 0.5))
    occupied = [m for m in lab if m.any()]
    assert len(occupied) >= 10
    for m in occupied:
        assert _components(m) == 1 and _holes(m) == 1
        assert euler_number(m, connectivity=1) == 0


def test_y_tube_slices_go_one_to_two(shapes):
    lab, geo = syn.make_stack(shapes["y_tube"], spacing=(1.0, 0.5, 0.5))
    counts = [_components(m) for m in lab]
    assert _run_lengths(counts) == [0, 1, 2, 0]
    assert counts.count(2) >= 10 and counts.count(1) >= 30


def test_hollow_shell_has_slices_with_a_cavity(shapes):
    s = shapes["hollow_shell"]
    lab, geo = syn.make_stack(s, spacing=(1.0, 0.5, 0.5))
    z = geo.axis_positions()[2]
    holes = np.array([_holes(m) for m in lab])
    comps = np.array([_components(m) for m in lab])
    assert _run_lengths(holes) == [0, 1, 0]
    assert np.all(comps[[m.any() for m in lab]] == 1)
    # the cavity (centre z = 2, semi-axis 8) is seen in the slices that cross it, and only there
    cz, c = 2.0, 8.0
    clear = np.abs(np.abs(z - cz) - c) > 0.5
    assert np.array_equal(holes[clear], (np.abs(z - cz) < c)[clear].astype(int))


def test_two_objects_binary_and_label_map(shapes):
    lab, _ = syn.make_stack(shapes["two_objects"], spacing=(2.0, 1.0, 1.0))
    assert set(np.unique(lab)) == {0, 1}
    assert ndi.label(lab)[1] == 2
    lab2, _ = syn.make_stack(syn.two_objects(label_map=True), spacing=(2.0, 1.0, 1.0))
    assert set(np.unique(lab2)) == {0, 1, 2}
    assert np.array_equal(lab2 > 0, lab > 0)
    for v in (1, 2):
        assert ndi.label(lab2 == v)[1] == 1


def test_ellipsoid_slices_are_rotated_and_shifting(shapes):
    """Slices of the tilted ellipsoid: centres move and principal axes are off the image axes."""
    lab, geo = syn.make_stack(shapes["ellipsoid"], spacing=(2.0, 0.5, 0.5))
    x, y, z = geo.axis_positions()
    cents, angles = [], []
    for m in lab:
        if m.sum() < 50:
            continue
        jj, ii = np.nonzero(m)
        px, py = x[ii], y[jj]
        cents.append((px.mean(), py.mean()))
        cov = np.cov(np.vstack([px, py]))
        w, v = np.linalg.eigh(cov)
        angles.append(math.degrees(math.atan2(v[1, 1], v[0, 1])) % 180)
    cents = np.array(cents)
    assert np.ptp(cents, axis=0).max() > 10.0  # centres shift by more than 10 mm
    a = np.array(angles)
    assert np.all(np.minimum(a % 90, 90 - a % 90) > 5.0)  # major axis not along x or y


def test_twisted_ellipsoid_slices_turn_and_stay_congruent(shapes):
    s = shapes["twisted_ellipsoid"]
    rate = s.params["rate_deg_per_mm"]
    a, b, c = s.params["semi_axes"]
    lab, geo = syn.make_stack(s, spacing=(4.0, 0.25, 0.25))
    x, y, z = geo.axis_positions()
    for k, m in enumerate(lab):
        if abs(z[k]) > 0.75 * c:
            continue
        jj, ii = np.nonzero(m)
        px, py = x[ii], y[jj]
        w, v = np.linalg.eigh(np.cov(np.vstack([px, py])))
        angle = math.degrees(math.atan2(v[1, 1], v[0, 1]))
        turn = (angle - rate * z[k] + 90) % 180 - 90
        assert abs(turn) < 1.0, z[k]  # major axis at rate * z degrees from x
        # area of the section: pi a b (1 - z^2 / c^2), as untwisted
        assert m.sum() * 0.25 ** 2 == pytest.approx(math.pi * a * b * (1 - z[k] ** 2 / c ** 2), rel=1e-2)
    assert s.volume == pytest.approx(4 / 3 * math.pi * a * b * c, rel=1e-15) and s.volume_error == 0
    assert 0 < s.area_error < 1e-4 * s.area
    assert s.area > syn.ellipsoid_area(a, b, c)  # twisting stretches the surface


# ------------------------------------------------------------------ files

def test_tiff_round_trip_of_spacing_and_labels(tmp_path):
    import tifffile

    lab, geo = syn.make_stack("torus_lying", spacing=(2.5, 0.7, 0.48828125))
    p = syn.write_stack(tmp_path / "t.tif", lab, geo.spacing)
    with tifffile.TiffFile(p) as tif:
        assert tif.is_imagej
        md = tif.imagej_metadata
        assert md["spacing"] == pytest.approx(2.5, rel=1e-12) and md["unit"] == "mm"
        xr = tif.pages[0].tags["XResolution"].value
        yr = tif.pages[0].tags["YResolution"].value
        assert xr[1] / xr[0] == pytest.approx(0.48828125, rel=1e-9)
        assert yr[1] / yr[0] == pytest.approx(0.7, rel=1e-9)
        assert tif.pages[0].compression == 8  # zlib / deflate
        back = tif.asarray()
    assert back.dtype == np.uint8 and np.array_equal(back, lab)
    assert not list(tmp_path.glob(".tmp-*"))


@pytest.mark.parametrize("suffix", [".nrrd", ".nii.gz", ".mha"])
def test_sitk_round_trip_with_origin(tmp_path, suffix):
    import SimpleITK as sitk

    lab, geo = syn.make_stack(syn.sphere(radius=6.0, center=(10.0, -6.0, 35.0)), spacing=(2.0, 0.5, 0.75))
    p = syn.write_stack(tmp_path / f"s{suffix}", lab, geo.spacing, geo.origin)
    img = sitk.ReadImage(str(p))
    assert img.GetSpacing() == pytest.approx((0.75, 0.5, 2.0), rel=1e-6)
    assert img.GetOrigin() == pytest.approx(geo.origin, abs=1e-5)
    assert np.array_equal(sitk.GetArrayFromImage(img), lab)
    assert geo.origin != (0.0, 0.0, 0.0)


def test_write_stack_errors(tmp_path):
    lab = np.zeros((2, 3, 4), np.uint8)
    with pytest.raises(InputFileError, match="cannot write"):
        syn.write_stack(tmp_path / "a.png", lab, (1, 1, 1))
    with pytest.raises(InputFileError, match="no origin"):
        syn.write_stack(tmp_path / "a.tif", lab, (1, 1, 1), (1.0, 0.0, 0.0))
    with pytest.raises(VolumeError, match=r"\(Z, Y, X\)"):
        syn.write_stack(tmp_path / "a.tif", lab[0], (1, 1, 1))
    with pytest.raises(VolumeError, match="integer"):
        syn.write_stack(tmp_path / "a.tif", lab.astype(float), (1, 1, 1))
    with pytest.raises(SpacingError):
        syn.write_stack(tmp_path / "a.nrrd", lab, (1, 0, 1))
    with pytest.raises(SpacingError):
        syn.write_stack(tmp_path / "a.nrrd", lab, (1, 1))
    assert list(tmp_path.iterdir()) == []


def _read(path):
    if path.suffix == ".tif":
        import tifffile

        with tifffile.TiffFile(path) as tif:
            xr = tif.pages[0].tags["XResolution"].value
            yr = tif.pages[0].tags["YResolution"].value
            spacing = (tif.imagej_metadata["spacing"], yr[1] / yr[0], xr[1] / xr[0])
            return tif.asarray(), spacing, (0.0, 0.0, 0.0)
    import SimpleITK as sitk

    img = sitk.ReadImage(str(path))
    return sitk.GetArrayFromImage(img), img.GetSpacing()[::-1], img.GetOrigin()


def test_truth_json_matches_the_shipped_files():
    truth = json.loads((SYNTHETIC / "truth.json").read_text())
    files = sorted(p.name for p in SYNTHETIC.iterdir() if p.suffix in (".tif", ".nrrd"))
    assert sorted(e["file"] for e in truth["stacks"]) == files
    assert sum((SYNTHETIC / f).stat().st_size for f in files) < 2_000_000
    for e in truth["stacks"]:
        arr, spacing, origin = _read(SYNTHETIC / e["file"])
        assert list(arr.shape) == e["size_zyx"]
        assert spacing == pytest.approx(e["spacing_zyx_mm"], rel=1e-9)
        assert origin == pytest.approx(e["origin_xyz_mm"], abs=1e-9)
        assert np.count_nonzero(arr) == e["voxels"]
        for lab, rec in e["labels"].items():
            assert np.count_nonzero(arr == int(lab)) == rec["voxels"]
        assert set(np.unique(arr[arr > 0]).tolist()) == {int(v) for v in e["labels"]}
        # the recipe re-creates the very same labels array
        shape = syn.make_shape(e["shape"], **e["params"])
        again, geo = syn.make_stack(shape, spacing=e["spacing_zyx_mm"], origin=e["origin_xyz_mm"],
                                    size=e["size_zyx"])
        assert np.array_equal(again, arr), e["file"]
        assert shape.volume == pytest.approx(e["volume_mm3"], rel=1e-12)
        assert shape.area == pytest.approx(e["area_mm2"], rel=1e-12)
        # masks close: an empty layer on every side
        for axis in range(3):
            prof = arr.any(axis=tuple(a for a in range(3) if a != axis))
            assert not prof[0] and not prof[-1]
        assert e["slice_components"] == [_components(m) for m in arr > 0]
        assert e["slice_holes"] == [_holes(m) for m in arr > 0]
        assert e["command"] == truth["command"]
    assert truth["command"] == "python pipelines/make_synthetic.py --out data_synthetic --dz 4 --dxy 1"


def test_shipped_files_read_back_through_slicerecon_volume():
    """The project's reader sees the spacing and origin that truth.json states."""
    from slicerecon.io.volume import read_volume

    truth = json.loads((SYNTHETIC / "truth.json").read_text())
    for e in truth["stacks"]:
        v = read_volume(SYNTHETIC / e["file"])
        assert v.spacing == pytest.approx(e["spacing_zyx_mm"], rel=1e-9)
        assert tuple(v.origin) == pytest.approx(e["origin_xyz_mm"], abs=1e-9)
        assert np.allclose(v.direction, np.eye(3))
        assert list(v.labels.shape) == e["size_zyx"]
        assert int(np.count_nonzero(v.labels)) == e["voxels"]


def test_odd_spacing_reads_back_through_slicerecon_volume(tmp_path):
    from slicerecon.io.volume import read_volume

    lab, geo = syn.make_stack("y_tube", spacing=(2.5, 0.7, 0.48828125))
    v = read_volume(syn.write_stack(tmp_path / "y.tif", lab, geo.spacing))
    assert v.spacing == pytest.approx((2.5, 0.7, 0.48828125), rel=1e-9)
    assert np.array_equal(v.labels, lab)
    v = read_volume(syn.write_stack(tmp_path / "y.nrrd", lab, geo.spacing, geo.origin))
    assert tuple(v.origin) == pytest.approx(geo.origin, abs=1e-9)


def test_pipeline_main_writes_what_is_shipped(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_synthetic", ROOT / "pipelines" / "make_synthetic.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--dz", "4", "--dxy", "1"]) == 0
    new = json.loads((tmp_path / "truth.json").read_text())
    old = json.loads((SYNTHETIC / "truth.json").read_text())
    for a, b in zip(new["stacks"], old["stacks"]):
        a.pop("command"), b.pop("command")
        assert a == b
        assert np.array_equal(_read(tmp_path / a["file"])[0], _read(SYNTHETIC / b["file"])[0])
    assert (tmp_path / "README.md").read_text().count(".tif` |") == 9  # a table row each
    # the truth mesh shipped for compare --truth, the very bytes
    (shipped,) = [e["truth_mesh"] for e in old["stacks"] if e.get("truth_mesh")]
    assert (tmp_path / shipped).read_bytes() == (SYNTHETIC / shipped).read_bytes()


# ------------------------------------------------------------------ 2D pairs

def _chords(C, closed):
    D = np.vstack([C, C[:1]]) if closed else C
    return np.linalg.norm(np.diff(D, axis=0), axis=1)


def test_offset_circles_cross_at_two_points():
    import shapely

    P, Q = syn.offset_circles(n=256, radius=10.0, offset=6.0)
    assert P.shape == Q.shape == (256, 2)
    assert signed_area(P) > 0 and signed_area(Q) > 0
    inter = shapely.LinearRing(P).intersection(shapely.LinearRing(Q))
    pts = np.array(sorted((g.x, g.y) for g in inter.geoms))
    assert len(pts) == 2
    sagitta = 10.0 * (1 - math.cos(math.pi / 256))
    assert np.allclose(pts, [[3.0, -math.sqrt(91)], [3.0, math.sqrt(91)]], atol=4 * sagitta)
    assert np.allclose(np.linalg.norm(P, axis=1), 10.0, rtol=1e-14)
    assert np.ptp(_chords(P, True)) < 1e-12


def test_s_strokes_share_end_points_are_mirror_images_and_cross_in_the_middle():
    import shapely

    P, Q = syn.s_strokes(n=201, length=20.0, amplitude=5.0)
    assert P.shape == Q.shape == (201, 2)
    assert np.array_equal(P[0], Q[0]) and np.array_equal(P[-1], Q[-1])
    assert np.array_equal(P[0], [0.0, -10.0]) and np.array_equal(P[-1], [0.0, 10.0])
    # mirror images in the line through the end points (the y axis)
    assert np.allclose(Q, P * [-1.0, 1.0], atol=0, rtol=0)
    a, b = shapely.LineString(P), shapely.LineString(Q)
    assert a.is_simple and b.is_simple
    inner = a.intersection(b).difference(shapely.MultiPoint([P[0], P[-1]]))
    assert inner.geom_type == "Point"
    assert abs(inner.x) < 1e-9 and abs(inner.y) < 1e-2
    # an S: the stroke's x changes sign once in the middle, bulging both ways
    assert P[:, 0].max() == pytest.approx(5.0, rel=1e-3) and P[:, 0].min() == pytest.approx(-5.0, rel=1e-3)
    # points on the analytic curve x = a sin(2 pi (y / L + 1/2))
    assert np.allclose(P[:, 0], 5.0 * np.sin(2 * np.pi * (P[:, 1] / 20.0 + 0.5)), atol=1e-12)
    assert np.ptp(_chords(P, False)) / _chords(P, False).mean() < 2e-3


def test_apple_pear_are_simple_overlapping_ccw_loops_of_equal_area():
    import shapely

    P, Q = syn.apple_pear(n=300)
    for C in (P, Q):
        ring = shapely.LinearRing(C)
        assert ring.is_simple and ring.is_ccw and signed_area(C) > 0
        ch = _chords(C, True)
        assert np.ptp(ch) / ch.mean() < 2e-3  # uniform in arc length (chord vs arc effect)
    assert signed_area(P) == pytest.approx(signed_area(Q), rel=1e-3)
    a, b = shapely.Polygon(P), shapely.Polygon(Q)
    inter = a.intersection(b).area
    assert 0.4 * a.area < inter < 0.95 * a.area  # they overlap, neither holds the other
    # the apple is wider than tall with a dimple on top; the pear is taller than wide
    w, h = np.ptp(P, axis=0)
    assert w > h
    top = P[np.abs(P[:, 0]) < 0.5, 1].max()
    assert top < P[:, 1].max() - 0.5
    w, h = np.ptp(Q, axis=0)
    assert h > 1.3 * w


@settings(max_examples=25, deadline=None)
@given(n=st.integers(8, 400))
def test_pairs_have_n_samples_uniform_in_arc_length(n):
    for f, closed in ((syn.offset_circles, True), (syn.s_strokes, False), (syn.apple_pear, True)):
        P, Q = f(n=n)
        assert P.shape == (n, 2) and Q.shape == (n, 2)
        for C in (P, Q):
            ch = _chords(C, closed)
            # equal arcs; chords of equal arcs s differ by at most ~ (s kappa)^2 / 24 relatively
            kappa = 1.5  # 1/mm, above the largest curvature of the three pairs
            s = ch.max()
            assert np.ptp(ch) / ch.max() < (s * kappa) ** 2 / 24 + 1e-4


def test_pair_errors():
    with pytest.raises(CurveError, match="n must be"):
        syn.offset_circles(n=2)
    with pytest.raises(CurveError, match="n must be"):
        syn.s_strokes(n=1)
    with pytest.raises(CurveError, match="n must be"):
        syn.apple_pear(n=10.5)
    with pytest.raises(CurveError, match="offset must be < 2"):
        syn.offset_circles(radius=1.0, offset=2.0)
    with pytest.raises(SliceReconError, match="radius"):
        syn.offset_circles(radius=-1.0)


# ------------------------------------------------------------------ the steps of make_stack

def test_paint_grid_is_the_inside_test_at_the_centres():
    s = syn.two_objects(label_map=True)
    org, d, n = np.array([-31.0, -12.5, -9.0]), np.array([1.5, 1.25, 3.0]), np.array([43, 21, 7])
    lab = stacks._paint_grid(s, org, d, n)
    xs, ys, zs = (org[a] + d[a] * np.arange(n[a]) for a in range(3))
    zz, yy, xx = np.meshgrid(zs, ys, xs, indexing="ij")
    pts = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
    assert lab.shape == (7, 21, 43) and lab.dtype == np.uint8
    assert np.array_equal(lab, s.label_of(pts).reshape(lab.shape))
    assert set(np.unique(lab)) == {0, 1, 2}


def test_stack_on_lattice_is_a_multiple_of_the_spacing_with_margin_layers(shapes):
    d = np.array([1.0, 0.5, 3.0])
    for m in (0, 2):
        lab, org = stacks._stack_on_lattice(shapes["ellipsoid"], d, m)
        assert lab.flags.c_contiguous
        steps = np.divide(org, d)
        assert np.array_equal(steps, np.round(steps))
        for axis in range(3):
            occ = np.flatnonzero(lab.any(axis=tuple(a for a in range(3) if a != axis)))
            assert occ[0] == m and occ[-1] == lab.shape[axis] - 1 - m


def test_stack_from_origin_keeps_the_low_sides_and_crops_past_the_shape(shapes):
    s, d = shapes["sphere"], np.array([1.0, 1.0, 2.0])
    lab, org = stacks._stack_from_origin(s, (-30.0, -30.0, -30.0), None, d, 1)
    assert org == (-30.0, -30.0, -30.0) and lab.flags.c_contiguous
    for axis in range(3):
        occ = np.flatnonzero(lab.any(axis=tuple(a for a in range(3) if a != axis)))
        assert occ[0] > 1 and occ[-1] == lab.shape[axis] - 2  # one empty layer past the end
    lab, _ = stacks._stack_from_origin(s, (-30.0, -30.0, -30.0), (2, 3, 4), d, 1)
    assert lab.shape == (2, 3, 4) and not lab.any()  # exactly size, whatever it holds


def test_crop_slices_widen_or_cut_the_occupied_ranges(shapes):
    occ = [(3, 5), (0, 9), (4, 4)]
    assert stacks._crop_slices(occ, 1, shapes["sphere"]) == [slice(2, 7), slice(-1, 11), slice(3, 6)]
    assert stacks._crop_slices(occ[:2], -1, shapes["sphere"]) == [slice(4, 5), slice(1, 9)]
    with pytest.raises(VolumeError, match="margin -1 cuts away every voxel of shape 'sphere'"):
        stacks._crop_slices(occ, -1, shapes["sphere"])  # the single layer along x


def test_grid_size_margin_and_shape_checks(shapes):
    assert stacks._grid_size((5, 6.0, 7)).tolist() == [7, 6, 5]  # (Z, Y, X) in, (X, Y, Z) out
    for bad in ((5, 6.5, 7), (5, 0, 7), (5, 6)):
        with pytest.raises(SliceReconError, match="size"):
            stacks._grid_size(bad)
    assert stacks._int_margin(-2.0) == -2 and type(stacks._int_margin(-2.0)) is int
    with pytest.raises(SliceReconError, match="margin"):
        stacks._int_margin(0.5)
    assert stacks._as_shape(shapes["torus_lying"]) is shapes["torus_lying"]
    assert stacks._as_shape("torus_lying").name == "torus_lying"
    with pytest.raises(SliceReconError, match="Shape or one of sphere"):
        stacks._as_shape(None)


# ------------------------------------------------------------------ errors

def test_shape_and_stack_errors(shapes):
    with pytest.raises(MethodError, match="sphere, ellipsoid"):
        syn.make_shape("cube")
    with pytest.raises(SliceReconError, match=r"\(n, 3\)"):
        shapes["sphere"].inside(np.zeros((4, 2)))
    with pytest.raises(SliceReconError, match="dimension"):
        shapes["sphere"].inside(np.zeros(3))
    with pytest.raises(SliceReconError, match="radius"):
        syn.sphere(radius=0.0)
    with pytest.raises(SliceReconError, match="center"):
        syn.sphere(center=(0, 0))
    with pytest.raises(SliceReconError, match="semi_axes"):
        syn.ellipsoid(semi_axes=(1, -1, 1))
    with pytest.raises(SliceReconError, match="r < R"):
        syn.torus_lying(R=5.0, r=5.0)
    with pytest.raises(SliceReconError, match="axis"):
        syn.torus_standing(axis=(0, 0, 0))
    with pytest.raises(SliceReconError, match="branch_to"):
        syn.y_tube(branch_to=(0.0, 0.0, 10.0))
    with pytest.raises(SliceReconError, match="strictly inside"):
        syn.hollow_shell(radius=10.0)
    with pytest.raises(SliceReconError, match="overlap"):
        syn.two_objects(separation=20.0)
    with pytest.raises(SliceReconError, match="rate_deg_per_mm"):
        syn.twisted_ellipsoid(rate_deg_per_mm=float("nan"))
    with pytest.raises(SliceReconError, match="edge"):
        shapes["torus_lying"].truth_mesh(edge=0.0)
    with pytest.raises(SpacingError, match="spacing"):
        syn.make_stack("sphere", spacing=(1.0, -1.0, 1.0))
    with pytest.raises(SpacingError, match="spacing"):
        syn.make_stack("sphere", spacing=(1.0, 1.0))
    with pytest.raises(SliceReconError, match="margin"):
        syn.make_stack("sphere", margin=1.5)
    with pytest.raises(SliceReconError, match="size"):
        syn.make_stack("sphere", size=(3, 3, 3))
    with pytest.raises(SliceReconError, match="size"):
        syn.make_stack("sphere", origin=(0, 0, 0), size=(3, 0, 3))
    with pytest.raises(SliceReconError, match="Shape"):
        syn.make_stack(42)
    with pytest.raises(VolumeError, match="cuts away"):
        syn.make_stack(syn.sphere(radius=3.0), spacing=(1.0, 1.0, 1.0), margin=-4)
    with pytest.raises(VolumeError, match="no voxel centre"):
        syn.make_stack(syn.sphere(radius=0.3, center=(0.5, 0.5, 0.5)), spacing=(1.0, 1.0, 1.0))
    with pytest.raises(VolumeError, match="no voxel centre"):
        syn.make_stack("sphere", origin=(100.0, 100.0, 100.0))
