"""Tests of slicerecon.data.voxelize: closed meshes sliced into label stacks, against closed forms."""

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from slicerecon import data as syn
from slicerecon.data import voxelize as vox
from slicerecon.errors import SliceReconError, SpacingError
from slicerecon.errors import MeshError
from slicerecon.io.volume import Volume
from slicerecon.data.voxelize import mesh_to_stack, winding_inside


def _centres(labels, origin, spacing):
    """Voxel-centre coordinates ``(x, y, z)`` of a stack, each ``(Z, Y, X)``."""
    dz, dy, dx = spacing
    Z, Y, X = labels.shape
    z = origin[2] + dz * np.arange(Z)
    y = origin[1] + dy * np.arange(Y)
    x = origin[0] + dx * np.arange(X)
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    return xx, yy, zz


# --------------------------------------------------------------------------------------
# sphere: volume and voxel-for-voxel agreement with the analytic inside test
# --------------------------------------------------------------------------------------

R = 10.0
C = np.array([0.123, 0.456, 0.789])  # off the grid's symmetry planes
N_SEG = 64


@pytest.fixture(scope="module")
def uv_sphere():
    s = trimesh.creation.uv_sphere(radius=R, count=[N_SEG, N_SEG])
    return np.asarray(s.vertices) + C, np.asarray(s.faces)


@pytest.mark.parametrize("spacing", [(0.5, 0.5, 0.5), (1.0, 0.4, 0.5)])
def test_sphere_volume_and_voxels_match_analytic(uv_sphere, spacing):
    V, F = uv_sphere
    labels, origin = mesh_to_stack(V, F, spacing=spacing)
    assert labels.dtype == np.uint8 and set(np.unique(labels)) == {0, 1}
    # voxel-count volume: the UV mesh is inscribed (0.10 % short of the ball) and point
    # sampling at r / h = 20 adds some 0.1 %; 0.3 % bounds both
    vol = labels.sum() * np.prod(spacing)
    assert vol == pytest.approx(4.0 / 3.0 * np.pi * R**3, rel=3e-3)
    xx, yy, zz = _centres(labels, origin, spacing)
    rho = np.sqrt((xx - C[0]) ** 2 + (yy - C[1]) ** 2 + (zz - C[2]) ** 2)
    differ = (labels > 0) != (rho < R)
    # The mesh lies between radius R cos^2(pi / 64) (its faces' closest approach) and R, so
    # the two tests can differ only in that shell, far thinner than one voxel; no voxel
    # outside the ball is labelled.
    assert not np.any(labels[rho >= R])
    assert np.all(rho[differ] >= R * np.cos(np.pi / N_SEG) ** 2)
    shell = 4.0 / 3.0 * np.pi * R**3 * (1.0 - np.cos(np.pi / N_SEG) ** 6)  # that shell's volume
    assert np.count_nonzero(differ) <= shell / np.prod(spacing)
    # margin: one empty layer on each of the six sides, and no more than the box needs
    for axis in range(3):
        other = tuple(a for a in range(3) if a != axis)
        occupied = np.flatnonzero(labels.any(axis=other))
        assert occupied[0] == 1 and occupied[-1] == labels.shape[axis] - 2


def test_sphere_origin_is_a_multiple_of_spacing(uv_sphere):
    V, F = uv_sphere
    spacing = (1.5, 0.4, 0.7)
    _, origin = mesh_to_stack(V, F, spacing=spacing)
    for o, d in zip(origin, spacing[::-1]):
        assert o / d == pytest.approx(round(o / d), abs=1e-9)


def test_slice_spacings_share_pixels(uv_sphere):
    """Stacks at 2 and 4 mm with the default origin: every 4 mm slice is a 2 mm slice."""
    V, F = uv_sphere
    l2, o2 = mesh_to_stack(V, F, spacing=(2.0, 0.5, 0.5))
    l4, o4 = mesh_to_stack(V, F, spacing=(4.0, 0.5, 0.5))
    assert o2[:2] == o4[:2] and l2.shape[1:] == l4.shape[1:]
    z2 = o2[2] + 2.0 * np.arange(l2.shape[0])
    for k, z in enumerate(o4[2] + 4.0 * np.arange(l4.shape[0])):
        hit = np.flatnonzero(np.isclose(z2, z))
        if hit.size:
            np.testing.assert_array_equal(l4[k], l2[hit[0]])
        else:  # a margin slice past the 2 mm stack's end
            assert not l4[k].any()


def test_inward_faces_give_the_same_stack(uv_sphere):
    V, F = uv_sphere
    a, oa = mesh_to_stack(V, F, spacing=(1.0, 1.0, 1.0))
    b, ob = mesh_to_stack(V, F[:, ::-1], spacing=(1.0, 1.0, 1.0))
    assert oa == ob
    np.testing.assert_array_equal(a, b)


def test_winding_inside_points(uv_sphere):
    V, F = uv_sphere
    P = C + np.array([[0, 0, 0], [0, 0, 9.9], [0, 0, 10.1], [30, 0, 0], [-7, 7, 0]])
    np.testing.assert_array_equal(winding_inside(V, F, P), [True, True, False, False, True])


def test_stack_reads_into_volume(uv_sphere):
    V, F = uv_sphere
    spacing = (2.0, 1.0, 1.0)
    labels, origin = mesh_to_stack(V, F, spacing=spacing, label=3)
    vol = Volume.from_array(labels, spacing=spacing, origin=origin)
    assert vol.labels_present().tolist() == [3]
    assert tuple(vol.origin) == origin


# --------------------------------------------------------------------------------------
# boxes: exact counts
# --------------------------------------------------------------------------------------


def test_cube_exact_counts_and_positions():
    # faces at half-voxel offsets: x in [-1.25, 3.25] (dx 0.5: 9 centres), y in [2.5, 6.5]
    # (dy 1: 4 centres), z in [-3, 5] (dz 2: -2, 0, 2, 4)
    spacing = (2.0, 1.0, 0.5)
    box = trimesh.creation.box(bounds=[[-1.25, 2.5, -3.0], [3.25, 6.5, 5.0]])
    labels, origin = mesh_to_stack(box.vertices, box.faces, spacing=spacing, margin=2)
    assert origin == (-2.0, 1.0, -6.0)  # two centres below -1.25, 3, -2 (multiples of the spacing)
    assert labels.shape == (4 + 4, 4 + 4, 9 + 4)
    expected = np.zeros_like(labels)
    expected[2:-2, 2:-2, 2:-2] = 1
    np.testing.assert_array_equal(labels, expected)


def test_cube_given_origin_and_size():
    box = trimesh.creation.box(bounds=[[0.3, 0.3, 0.3], [2.7, 1.7, 3.7]])
    labels, origin = mesh_to_stack(box.vertices, box.faces, spacing=(1, 1, 1),
                                   origin=(0.0, 0.0, 0.0), size=(6, 5, 4))
    assert origin == (0.0, 0.0, 0.0) and labels.shape == (6, 5, 4)
    expected = np.zeros((6, 5, 4), np.uint8)
    expected[1:4, 1:2, 1:3] = 1  # z 1..3, y 1, x 1..2
    np.testing.assert_array_equal(labels, expected)
    # origin without size: runs to one layer past the box's upper corner
    labels, _ = mesh_to_stack(box.vertices, box.faces, spacing=(1, 1, 1), origin=(0, 0, 0))
    assert labels.shape == (5, 3, 4)
    np.testing.assert_array_equal(labels, expected[:5, :3, :4])


@settings(max_examples=40, deadline=None)
@given(lo=st.tuples(*[st.floats(-20, 20)] * 3),
       ext=st.tuples(*[st.floats(0.3, 15)] * 3),
       sp=st.tuples(st.floats(0.5, 5), st.floats(0.2, 2), st.floats(0.2, 2)))
def test_box_count_is_lattice_count(lo, ext, sp):
    """Voxels inside an axis-aligned box = product of the lattice points on each axis."""
    lo, hi = np.array(lo), np.array(lo) + np.array(ext)
    d = np.array(sp[::-1])
    # lattice centres k d strictly inside (lo, hi); skip draws with a centre within 1e-6 of a face
    k_lo, k_hi = np.floor(lo / d) + 1, np.ceil(hi / d) - 1
    near = np.minimum(np.abs(lo / d - np.round(lo / d)), np.abs(hi / d - np.round(hi / d))) * d
    if np.any(near < 1e-6):
        return
    per_axis = np.maximum(k_hi - k_lo + 1, 0).astype(int)
    box = trimesh.creation.box(bounds=[lo, hi])
    if np.any(per_axis == 0):
        with pytest.raises(SliceReconError, match="between two voxel centres"):
            mesh_to_stack(box.vertices, box.faces, spacing=sp, margin=0)
        return
    labels, origin = mesh_to_stack(box.vertices, box.faces, spacing=sp, margin=0)
    # margin 0: the grid is exactly the lattice inside the box, and all of it is inside
    assert labels.shape == tuple(per_axis[::-1])
    assert np.all(labels == 1)
    np.testing.assert_allclose(origin, k_lo * d, atol=1e-9)


# --------------------------------------------------------------------------------------
# tori: slice topology
# --------------------------------------------------------------------------------------


def _components(mask2d):
    return ndimage.label(mask2d)[1]


def _holes(mask2d):
    return _components(ndimage.binary_fill_holes(mask2d) & ~mask2d)


def test_torus_lying_slice_topology():
    Rt, rt = 16.0, 6.0
    rot = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])  # axis z -> y
    t = trimesh.creation.torus(Rt, rt, major_sections=96, minor_sections=48, transform=rot)
    spacing = (1.0, 0.5, 0.5)
    labels, origin = mesh_to_stack(t.vertices, t.faces, spacing=spacing)
    z = origin[2] + spacing[0] * np.arange(labels.shape[0])
    for k, zk in enumerate(z):
        n = _components(labels[k])
        assert _holes(labels[k]) == 0
        if abs(zk) < Rt - rt - 0.5:      # two blobs, the two sides of the ring
            assert n == 2, zk
        elif Rt - rt + 0.5 < abs(zk) < Rt + rt - 0.5:  # one blob across the top / bottom
            assert n == 1, zk
        elif abs(zk) > Rt + rt:
            assert n == 0, zk


def test_torus_standing_slice_topology_and_area():
    Rt, rt = 16.0, 6.0
    t = trimesh.creation.torus(Rt, rt, major_sections=128, minor_sections=64)
    spacing = (2.0, 0.5, 0.5)
    labels, origin = mesh_to_stack(t.vertices, t.faces, spacing=spacing)
    z = origin[2] + spacing[0] * np.arange(labels.shape[0])
    for k, zk in enumerate(z):
        if abs(zk) < rt - 0.5:  # an annulus of radii R -+ sqrt(r^2 - z^2)
            assert _components(labels[k]) == 1 and _holes(labels[k]) == 1, zk
            w = np.sqrt(rt**2 - zk**2)
            exact = np.pi * ((Rt + w) ** 2 - (Rt - w) ** 2)
            assert labels[k].sum() * 0.25 == pytest.approx(exact, rel=0.01), zk
        elif abs(zk) > rt:
            assert not labels[k].any()


# --------------------------------------------------------------------------------------
# agreement with the analytic stacks of slicerecon.data.stacks
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["torus_lying", "hollow_shell", "two_objects", "y_tube"])
def test_truth_mesh_stack_matches_make_stack(name):
    """The truth mesh voxelized = the analytic stack, but for centres within 0.1 mm of the surface."""
    shape = syn.make_shape(name)
    V, F = shape.truth_mesh()
    ref, geo = syn.make_stack(shape, spacing=(2.0, 1.0, 1.0))
    labels, origin = mesh_to_stack(V, F, spacing=(2.0, 1.0, 1.0), origin=geo.origin, size=ref.shape)
    assert origin == tuple(geo.origin)
    xx, yy, zz = _centres(ref, origin, geo.spacing)
    f = shape.implicit(np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])).reshape(ref.shape)
    differ = (labels > 0) != (ref > 0)
    assert np.all(np.abs(f[differ]) < 0.1)
    assert np.count_nonzero(differ) < 0.01 * np.count_nonzero(ref)


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def box():
    b = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    return np.asarray(b.vertices), np.asarray(b.faces)


def test_open_mesh_is_refused(box):
    V, F = box
    with pytest.raises(MeshError, match="closed.*boundary edge"):
        mesh_to_stack(V, F[1:])


def test_misoriented_mesh_is_refused(box):
    V, F = box
    F = F.copy()
    F[0] = F[0, ::-1]
    with pytest.raises(MeshError, match="disagree on orientation"):
        mesh_to_stack(V, F)


@pytest.mark.parametrize("V, F, match", [
    (np.zeros((4, 2)), [[0, 1, 2]], r"V must be \(n, 3\)"),
    (np.zeros(12), [[0, 1, 2]], r"V must be \(n, 3\)"),
    (np.zeros((4, 3)), [[0, 1]], r"F must be \(m, 3\)"),
    (np.zeros((4, 3)), [[0, 1, 7]], r"indices must lie in"),
    (np.full((4, 3), np.nan), [[0, 1, 2]], r"NaN"),
])
def test_malformed_mesh_is_refused(V, F, match):
    with pytest.raises(MeshError, match=match):
        mesh_to_stack(V, F)


@pytest.mark.parametrize("spacing", [(1.0, 1.0), (1.0, 0.0, 1.0), (1.0, -1.0, 1.0),
                                     (1.0, np.inf, 1.0), "abc"])
def test_bad_spacing(box, spacing):
    with pytest.raises(SpacingError, match="spacing"):
        mesh_to_stack(*box, spacing=spacing)


@pytest.mark.parametrize("kwargs, match", [
    ({"margin": -1}, "margin"),
    ({"margin": 1.5}, "margin"),
    ({"label": 0}, "label"),
    ({"label": 256}, "label"),
    ({"origin": (0.0, 0.0)}, "origin"),
    ({"origin": (0.0, np.nan, 0.0)}, "origin"),
    ({"size": (3, 3, 3)}, "size is only taken together with origin"),
    ({"origin": (0, 0, 0), "size": (3, 3)}, "size"),
    ({"origin": (0, 0, 0), "size": (3, 0, 3)}, "size"),
    ({"origin": (5.0, 0.0, 0.0)}, "beyond the mesh's bounding box"),
])
def test_bad_options(box, kwargs, match):
    with pytest.raises(SliceReconError, match=match):
        mesh_to_stack(*box, **kwargs)


def test_bad_points(box):
    with pytest.raises(SliceReconError, match=r"points must be \(q, 3\)"):
        winding_inside(*box, np.zeros((3, 2)))
    with pytest.raises(SliceReconError, match="NaN"):
        winding_inside(*box, [[0.0, np.nan, 0.0]])


# --------------------------------------------------------------------------------------
# the steps of mesh_to_stack
# --------------------------------------------------------------------------------------


def test_snapped_grid_is_on_the_lattice_with_margin_layers_outside_the_box():
    """Box x in [0.3, 2.7], y in [-1, 1], z in [2, 5.5] at d = (1, 0.5, 2): the lattice
    centres within it run x 1..2, y -2..2, z 1..2 (a centre on the box's face is within);
    one margin layer each side gives origin (0, -1.5, 0) and (4, 7, 4) voxels."""
    lo, hi, d = np.array([0.3, -1.0, 2.0]), np.array([2.7, 1.0, 5.5]), np.array([1.0, 0.5, 2.0])
    org, n = vox._snapped_grid(lo, hi, d, 1)
    assert org.tolist() == [0.0, -1.5, 0.0] and n.tolist() == [4, 7, 4]
    org2, n2 = vox._snapped_grid(lo, hi, d, 3)
    assert (org2 == org - 2 * d).all() and (n2 == n + 4).all()
    with pytest.raises(SliceReconError, match="between two voxel centres along axis x"):
        vox._snapped_grid(np.array([0.2, 0, 0]), np.array([0.8, 1, 1]), np.ones(3), 0)


def test_grid_from_origin_runs_margin_layers_past_the_box_or_is_size():
    hi, d = np.array([2.0, 1.0, 3.0]), np.ones(3)
    org, n = vox._grid_from_origin((0.25, 0.0, 0.0), None, hi, d, 2)
    # last centres within the box: x 1.25, y 1, z 3; then two layers
    assert org.tolist() == [0.25, 0.0, 0.0] and n.tolist() == [4, 4, 6]
    _, n = vox._grid_from_origin((0.25, 0.0, 0.0), (5, 6, 7), hi, d, 2)
    assert n.tolist() == [7, 6, 5]  # (Z, Y, X) in, (x, y, z) out
    with pytest.raises(SliceReconError, match="size"):
        vox._grid_from_origin((0, 0, 0), (5.0, 6, 7), hi, d, 2)


def test_grid_counts_refuses_huge_grids():
    assert vox._grid_counts(np.array([3, 4, 5])) == (3, 4, 5)
    with pytest.raises(SliceReconError, match="too large"):
        vox._grid_counts(np.array([2000, 2000, 501]))


def test_margin_and_label_checks_refuse_bools():
    assert vox._margin(2.0) == 2 and type(vox._margin(2.0)) is int
    for bad in (True, -1, 0.5):
        with pytest.raises(SliceReconError, match="margin"):
            vox._margin(bad)
    vox._check_label(255)
    for bad in (True, 0, 256, 1.5):
        with pytest.raises(SliceReconError, match="label"):
            vox._check_label(bad)


def test_axis_centres_and_in_range():
    xs, ys, zs = vox._axis_centres(np.array([-1.0, 0.5, 2.0]), np.array([0.5, 1.0, 3.0]), (3, 2, 2))
    assert xs.tolist() == [-1.0, -0.5, 0.0] and ys.tolist() == [0.5, 1.5] and zs.tolist() == [2.0, 5.0]
    assert vox._in_range(xs, -0.5, 0.0).tolist() == [1, 2]  # both ends included
    assert vox._in_range(xs, 0.1, 0.2).size == 0


def test_slab_points_are_in_stack_order():
    """The queries of a slab reshape to ``(z, y, x)``: slice, then row, then column."""
    xs, ys, zs = np.array([0.0, 1.0, 2.0]), np.array([10.0, 20.0]), np.array([-1.0, -2.0])
    Q = vox._slab_points(vox._plane_points(xs, ys), zs).reshape(2, 2, 3, 3)
    zz, yy, xx = np.meshgrid(zs, ys, xs, indexing="ij")
    assert np.array_equal(Q, np.stack([xx, yy, zz], -1))


def test_chunking_does_not_change_the_stack(uv_sphere, monkeypatch):
    """Slabs of one slice, of several, and winding queries cut inside a slice: one stack."""
    ref, org = mesh_to_stack(*uv_sphere, spacing=(2.0, 0.8, 0.8))
    for chunk in (300, 1000, 5000):
        monkeypatch.setattr(vox, "_CHUNK", chunk)
        lab, o = mesh_to_stack(*uv_sphere, spacing=(2.0, 0.8, 0.8))
        assert o == org and np.array_equal(lab, ref)
