"""Volumetric anchors: marching cubes, smoothed marching cubes, shape-based interpolation."""

import numpy as np
import pytest
import trimesh

from slicerecon.errors import VolumeError
from slicerecon.mesh.base import signed_volume
from slicerecon.surface.volumetric import (label_bbox, marching_cubes_mesh, shape_based_interpolation,
                                   smooth_windowed_sinc)


def _sphere_mask(radius, spacing, shape, centre):
    dz, dy, dx = spacing
    z, y, x = np.indices(shape, dtype=float)
    return ((x * dx - centre[0]) ** 2 + (y * dy - centre[1]) ** 2
            + (z * dz - centre[2]) ** 2) <= radius ** 2


def _closed_outward(V, F):
    t = trimesh.Trimesh(V, F, process=False)
    return t.is_watertight and t.is_winding_consistent and signed_volume(V, F) > 0


def test_single_voxel_octahedron():
    """Marching cubes at 0.5 on one voxel is the octahedron with vertices half a voxel out."""
    m = np.zeros((3, 3, 3), bool)
    m[1, 1, 1] = True
    V, F = marching_cubes_mesh(m, (2.0, 1.0, 1.0))
    assert len(V) == 6 and len(F) == 8
    # half-extents dx/2, dy/2, dz/2 about the voxel centre (1, 1, 2) in (x, y, z)
    np.testing.assert_allclose(V.min(0), [0.5, 0.5, 1.0])
    np.testing.assert_allclose(V.max(0), [1.5, 1.5, 3.0])
    # octahedron volume (4/3) a b c with half-axes 0.5, 0.5, 1
    assert signed_volume(V, F) == pytest.approx(4 / 3 * 0.5 * 0.5 * 1.0, rel=1e-12)


def test_mask_touching_border_closes():
    m = np.ones((4, 5, 6), bool)
    V, F = marching_cubes_mesh(m, (1.0, 1.0, 1.0))
    assert _closed_outward(V, F)
    # the box of voxel centres 0..5 x 0..4 x 0..3 grown by half a voxel, minus chamfered edges
    np.testing.assert_allclose(V.min(0), [-0.5, -0.5, -0.5])
    np.testing.assert_allclose(V.max(0), [5.5, 4.5, 3.5])


def test_crop_does_not_change_the_result():
    m = _sphere_mask(6, (1.0, 1.0, 1.0), (30, 30, 30), (12, 14, 16))
    V1, F1 = marching_cubes_mesh(m, (1.0, 1.0, 1.0), crop=True)
    V2, F2 = marching_cubes_mesh(m, (1.0, 1.0, 1.0), crop=False)
    assert signed_volume(V1, F1) == pytest.approx(signed_volume(V2, F2), rel=1e-12)
    np.testing.assert_allclose(V1.mean(0), V2.mean(0), atol=1e-12)


@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (3.0, 0.5, 0.75)])
def test_sphere_volume_anisotropic(spacing):
    r = 12.0
    shape = tuple(int(np.ceil(30 / s)) for s in spacing)
    m = _sphere_mask(r, spacing, shape, (15, 15, 15))
    V, F = marching_cubes_mesh(m, spacing)
    assert _closed_outward(V, F)
    exact = 4 / 3 * np.pi * r ** 3
    # marching cubes on a point-sampled mask: a few voxel-volumes per unit area of error
    assert signed_volume(V, F) == pytest.approx(exact, rel=0.06)
    np.testing.assert_allclose(V.mean(0), [15, 15, 15], atol=max(spacing))


def test_smoothing_keeps_volume_and_closes():
    m = _sphere_mask(10, (1.0, 1.0, 1.0), (26, 26, 26), (12.5, 12.5, 12.5))
    V, F = marching_cubes_mesh(m, (1.0, 1.0, 1.0))
    Vs, Fs = smooth_windowed_sinc(V, F)
    assert Fs is F and Vs.shape == V.shape
    assert _closed_outward(Vs, Fs)
    assert signed_volume(Vs, Fs) == pytest.approx(signed_volume(V, F), rel=0.03)
    # smoothing brings the vertices closer to the sphere than the raw staircase
    dev = lambda W: np.abs(np.linalg.norm(W - 12.5, axis=1) - 10).mean()
    assert dev(Vs) < dev(V)


def test_sbi_sphere_thick_slices():
    spacing = (4.0, 1.0, 1.0)
    m = _sphere_mask(16, spacing, (12, 44, 44), (22, 22, 22))
    V, F = shape_based_interpolation(m, spacing)
    assert _closed_outward(V, F)
    assert signed_volume(V, F) == pytest.approx(4 / 3 * np.pi * 16 ** 3, rel=0.1)
    # interpolated in z, it reaches beyond the voxel centres of the end slices
    zc = np.flatnonzero(m.any(axis=(1, 2))) * 4.0
    assert V[:, 2].min() < zc[0] and V[:, 2].max() > zc[-1]


def test_sbi_fine_grid_holds_every_original_slice():
    """SBI's fine grid is ``dz / n`` with ``n = fine_steps(dz, dz_out)`` per gap, the grid
    ``mci`` uses: every slice is a fine plane, so the surface crosses each slice plane on
    that slice's own distance map.  (At 5 mm slices and 0.78 mm pixels a grid of
    ``ceil(13 * 5 / 0.78) = 84`` steps over the 13 gaps had only the end slices on it.)
    Widths that change from slice to slice (a cone): on each slice plane, the surface's
    vertices lie on that slice's circle, within a pixel."""
    from slicerecon.surface.mci import fine_steps as mci_fine_steps
    from slicerecon.surface.volumetric import fine_steps

    assert mci_fine_steps is fine_steps
    dz, d = 5.0, 0.78
    z, y, x = np.mgrid[:12, :90, :90]
    radius = 6.0 + 1.5 * z  # mm, per slice, at most 22.5 of the 34.3 to the image's edge
    c = 45 * d  # the centre, on a pixel centre
    m = np.hypot(x * d - c, y * d - c) <= radius
    V, F = shape_based_interpolation(m, (dz, d, d))
    assert _closed_outward(V, F)
    for k in range(12):
        on = np.abs(V[:, 2] - k * dz) < 1e-4  # marching cubes gives float32 vertices
        assert on.sum() > 20, k
        r = np.hypot(V[on, 0] - c, V[on, 1] - c)
        assert np.all(np.abs(r - radius[k, 0, 0]) < d), (k, np.abs(r - radius[k, 0, 0]).max())


def test_empty_mask_errors():
    with pytest.raises(VolumeError, match="empty"):
        marching_cubes_mesh(np.zeros((3, 3, 3), bool), (1, 1, 1))
    with pytest.raises(VolumeError, match="empty"):
        shape_based_interpolation(np.zeros((3, 3, 3), bool), (1, 1, 1))
    with pytest.raises(VolumeError, match="dimension"):
        marching_cubes_mesh(np.zeros((3, 3), bool), (1, 1, 1))


def test_label_bbox():
    m = np.zeros((5, 6, 7), bool)
    m[1:3, 2, 4:7] = True
    assert label_bbox(m) == (slice(1, 3), slice(2, 3), slice(4, 7))
    assert label_bbox(np.zeros((2, 2, 2), bool)) is None


def test_cancelling_fins_are_removed():
    """A 3x3x3 configuration (from the frog's spleen) where marching cubes emits a fin of
    two opposite faces on the same vertices; the mesh must come out manifold."""
    from skimage.measure import marching_cubes

    from slicerecon.mesh.checks import check_mesh

    m = np.zeros((3, 3, 3), bool)
    for k, j, i in [(0, 1, 2), (1, 0, 1), (1, 0, 2), (1, 1, 1), (1, 2, 2), (2, 0, 1), (2, 0, 2),
                    (2, 1, 2)]:
        m[k, j, i] = True
    _, raw, _, _ = marching_cubes(np.pad(m, 1).astype(np.float32), 0.5, allow_degenerate=False)
    _, counts = np.unique(np.sort(raw, axis=1), axis=0, return_counts=True)
    assert counts.max() <= 2  # scikit-image 0.26 emits one fin here (two faces, twice each)
    V, F = marching_cubes_mesh(m, (1.5, 1.0, 1.0))
    check = check_mesh(V, F)
    assert check.ok, check.problems()


def test_sbi_stays_closed_where_the_blend_is_exactly_zero_on_grid_nodes():
    """At 1.5 mm slices and 1 mm pixels the fine grid has a plane halfway between slices,
    where a pixel just inside one slice (+0.5) and just outside the next (-0.5) blend to
    exactly 0; marching cubes dropped the degenerate triangles there and left holes (blob
    22 of this seed: 3 boundary edges and a non-manifold vertex)."""
    from scipy import ndimage

    from slicerecon.mesh.checks import check_mesh

    rng = np.random.default_rng(0)
    for trial in range(30):
        m = ndimage.gaussian_filter(rng.random((6, 40, 40)), 3) > 0.5
        V, F = shape_based_interpolation(m, (1.5, 1.0, 1.0))[:2]
        check = check_mesh(V, F, self_intersections=False)
        assert check.ok, (trial, check.problems())


@pytest.mark.parametrize("seed", [301, 318])
def test_mc_smooth_puts_back_the_vertices_where_smoothing_folded_the_surface(seed, noise_stack):
    """On these noisy stacks windowed-sinc smoothing pushes one sheet through another (4
    and 8 crossing faces); mc-smooth then moves the vertices around the crossing faces
    back to their marching-cubes places, and only those: a valid surface, smoothed
    everywhere else."""
    from slicerecon.mesh.checks import check_mesh, self_intersecting_faces
    from slicerecon.reconstruct import reconstruct

    vol = noise_stack(seed)  # as in the loft's robustness sweep (docs/methods.md)
    raw = reconstruct(vol, label=1, method="mc")
    folded = reconstruct(vol, label=1, method="mc-smooth", check=False)
    assert self_intersecting_faces(folded.vertices, folded.faces).size > 0
    fixed = reconstruct(vol, label=1, method="mc-smooth")
    assert check_mesh(fixed.vertices, fixed.faces).ok
    np.testing.assert_array_equal(fixed.faces, folded.faces)
    moved = np.any(fixed.vertices != folded.vertices, axis=1)
    assert 0 < moved.sum() == fixed.info["unsmoothed_vertices"] < 0.02 * len(moved)
    np.testing.assert_array_equal(fixed.vertices[moved], raw.vertices[moved])


def test_unfold_smoothing_leaves_a_clean_mesh_alone():
    from slicerecon.surface.volumetric import unfold_smoothing

    m = _sphere_mask(10, (1.0, 1.0, 1.0), (26, 26, 26), (12.5, 12.5, 12.5))
    V, F = marching_cubes_mesh(m, (1.0, 1.0, 1.0))
    Vs, _ = smooth_windowed_sinc(V, F)
    out, n = unfold_smoothing(V, Vs, F)
    assert out is Vs and n == 0
