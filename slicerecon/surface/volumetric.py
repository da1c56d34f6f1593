"""Volumetric reconstructions: surfaces straight from the voxel stack.

These are the anchors the b-morph loft is measured against: what a user gets from a viewer
without slicerecon.  Each returns a mesh in the *frame* (see ``docs/conventions.md``):
``(x, y, z)`` mm with voxel ``(0, 0, 0)`` at the origin; :func:`slicerecon.reconstruct.reconstruct`
moves it to the physical frame.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import VolumeError
from ..mesh.base import signed_volume, flip_faces
from ..tolerances import FINE_GRID_REL

__all__ = ["fine_steps", "push_off_zero", "marching_cubes_mesh", "label_bbox",
           "smooth_windowed_sinc", "unfold_smoothing", "shape_based_interpolation",
           "drop_cancelling_faces"]


def fine_steps(dz: float, fine_dz: float) -> int:
    """Number ``n`` of fine slices per slice gap: the fine spacing is ``dz / n``.

    Parameters
    ----------
    dz : float
        Distance between the original slice centres, mm.
    fine_dz : float
        Wanted spacing of the fine grid, mm.

    Returns
    -------
    int
        ``round(dz / fine_dz)`` when ``dz`` is an integer multiple of ``fine_dz`` (up to
        ``FINE_GRID_REL``), else ``ceil(dz / fine_dz)``; at least 1.  So the fine spacing
        ``dz / n`` is ``fine_dz`` itself when it divides ``dz``, and otherwise the largest
        spacing below ``fine_dz`` that does, which keeps every original slice on the fine grid.

    Examples
    --------
    >>> fine_steps(4.0, 1.0), fine_steps(5.0, 0.78), fine_steps(1.0, 2.0)
    (4, 7, 1)
    """
    ratio = float(dz) / float(fine_dz)
    n = round(ratio)
    if abs(ratio - n) > FINE_GRID_REL * ratio:
        n = math.ceil(ratio)
    return max(1, int(n))


def push_off_zero(field, eps):
    """Move values within ``eps`` of the level 0 to ``+-eps`` (in place).

    A level crossing that lands almost on a grid node makes marching cubes emit slivers
    (triangles with edges of 1e-6 mm); pushing the values off zero moves the surface by at
    most ``eps / |grad|`` and keeps every triangle's edges at least about ``eps`` long; a
    value exactly 0 would lose its degenerate triangles and leave a hole.  Used by the
    loft's level-set pieces and by :func:`shape_based_interpolation`.
    """
    near = np.abs(field) < eps
    field[near] = np.where(field[near] < 0, -eps, eps)


def label_bbox(mask: np.ndarray):
    """Bounding box of the True voxels of a ``(Z, Y, X)`` mask as a tuple of slices.

    Returns ``None`` when the mask is empty.
    """
    idx = [np.flatnonzero(mask.any(axis=tuple(a for a in range(3) if a != ax))) for ax in range(3)]
    if any(len(i) == 0 for i in idx):
        return None
    return tuple(slice(int(i[0]), int(i[-1]) + 1) for i in idx)


def marching_cubes_mesh(mask: np.ndarray, spacing, *, level: float = 0.5, pad: bool = True,
                        crop: bool = True):
    """Marching cubes (Lewiner) on a binary mask, as a closed outward mesh.

    Parameters
    ----------
    mask : (Z, Y, X) bool or float
        Inside where the value is above ``level``.
    spacing : (dz, dy, dx) float
        Voxel spacing in mm.
    level : float
        Iso-level; 0.5 for a binary mask.
    pad : bool
        Zero-pad by one voxel on every side first, so the surface closes where the mask
        touches the edge of the grid.
    crop : bool
        Work on the mask's bounding box only (same result, less work).

    Returns
    -------
    V : (n, 3) float
        Vertices ``(x, y, z)`` in mm, voxel ``(0, 0, 0)`` at ``(0, 0, 0)``.
    F : (m, 3) int
        Faces, counter-clockwise seen from outside.

    Notes
    -----
    ``skimage.measure.marching_cubes`` returns ``(z, y, x)`` vertices; the axis reversal is an
    odd permutation, so the face winding is reversed with it.  The orientation is then checked
    with the signed volume (positive for outward faces).

    Examples
    --------
    >>> m = np.zeros((3, 3, 3), bool); m[1, 1, 1] = True
    >>> V, F = marching_cubes_mesh(m, (1.0, 1.0, 1.0))
    >>> V.shape[1], F.shape[1]
    (3, 3)
    """
    from skimage.measure import marching_cubes

    arr = np.asarray(mask)
    if arr.ndim != 3:
        raise VolumeError(f"mask must be (Z, Y, X); got {arr.ndim} dimension(s)")
    offset = np.zeros(3)
    if crop:
        box = label_bbox(arr > level)
        if box is None:
            raise VolumeError("mask is empty: nothing to reconstruct")
        arr = arr[box]
        offset = np.array([s.start for s in box], dtype=float)
    arr = arr.astype(np.float32)
    if pad:
        arr = np.pad(arr, 1)
        offset = offset - 1.0
    dz, dy, dx = (float(s) for s in spacing)
    verts, faces, _, _ = marching_cubes(arr, level=level, spacing=(dz, dy, dx),
                                        allow_degenerate=False)
    verts = verts + offset * np.array([dz, dy, dx])
    return _zyx_to_outward_mesh(verts, faces)


def _zyx_to_outward_mesh(verts: np.ndarray, faces: np.ndarray):
    """scikit-image's ``(z, y, x)`` marching-cubes output as an outward ``(x, y, z)`` mesh.

    The axis reversal is an odd permutation, so the winding is reversed with it; fins are
    dropped and the orientation is then checked by the signed volume.
    """
    V = np.ascontiguousarray(verts[:, ::-1])
    F = flip_faces(faces.astype(np.intp))
    V, F = drop_cancelling_faces(V, F)
    if signed_volume(V, F) < 0:
        F = flip_faces(F)
    return V, F


def drop_cancelling_faces(V: np.ndarray, F: np.ndarray):
    """Remove pairs of faces on the same three vertices with opposite winding.

    scikit-image's marching cubes emits such a pair, a zero-volume fin, in some
    configurations of a binary mask; the fin makes its edges carry three or four faces.
    Removing both faces of each pair leaves the surface around them closed.  Vertices
    no face uses any more are dropped and the faces renumbered.

    >>> V = np.zeros((4, 3)); F = np.array([[0, 1, 2], [2, 1, 0], [0, 1, 3]])
    >>> drop_cancelling_faces(V, F)[1]
    array([[0, 1, 2]])
    """
    srt = np.sort(F, axis=1).astype(np.int64)
    n = np.int64(max(len(V), 1))
    if n < 2_000_000:  # one integer per face: a 1D unique is several times faster
        key = (srt[:, 0] * n + srt[:, 1]) * n + srt[:, 2]
        _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    else:
        _, inv, cnt = np.unique(srt, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    dup = cnt[inv] > 1
    if not dup.any():
        return V, F
    # the winding of each face relative to its sorted key: even or odd permutation
    rank = np.argsort(np.argsort(F, axis=1), axis=1)
    parity = (rank[:, 0] > rank[:, 1]).astype(int) + (rank[:, 0] > rank[:, 2]) + (rank[:, 1] > rank[:, 2])
    parity %= 2
    drop = np.zeros(len(F), dtype=bool)
    for g in np.unique(inv[dup]):
        members = np.flatnonzero(inv == g)
        even = members[parity[members] == 0].tolist()
        odd = members[parity[members] == 1].tolist()
        for a, b in zip(even, odd):
            drop[a] = drop[b] = True
    F = F[~drop]
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    return np.ascontiguousarray(V[used]), remap[F]


def smooth_windowed_sinc(V: np.ndarray, F: np.ndarray, *, iterations: int = 20,
                         pass_band: float = 0.01):
    """Windowed-sinc smoothing (VTK), as 3D Slicer smooths a segmentation's closed surface.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    iterations : int
        Number of filter iterations (3D Slicer: 20).
    pass_band : float
        Pass band of the filter; 3D Slicer's smoothing factor ``s`` maps to
        ``10 ** (-4 s)``, so its default ``s = 0.5`` is ``0.01``.

    Returns
    -------
    (n, 3) float, (m, 3) int
        Smoothed vertices (same connectivity) and the faces.
    """
    from ..mesh.base import polydata

    poly = polydata(V, F)
    out = poly.smooth_taubin(n_iter=iterations, pass_band=pass_band, normalize_coordinates=True,
                             non_manifold_smoothing=True, boundary_smoothing=False,
                             feature_smoothing=False)
    return np.asarray(out.points, dtype=float), F


#: Rings of neighbours around the self-intersecting faces of a smoothed mesh that
#: :func:`unfold_smoothing` moves back to their unsmoothed places, tried in turn.
_UNFOLD_RINGS = (1, 2, 4, 8)


def unfold_smoothing(V_raw: np.ndarray, V_smooth: np.ndarray, F: np.ndarray):
    """Undo a smoothing where it folded the surface onto itself.

    Windowed-sinc smoothing moves each vertex by a filter of its neighbourhood and checks
    nothing; on noisy masks (thin walls, pinched necks) it can push one sheet of the
    surface through another.  The vertices of the faces that cross another face
    (:func:`slicerecon.mesh.checks.self_intersecting_faces`) and their neighbours within
    ``_UNFOLD_RINGS`` rings go back to their places in ``V_raw`` (same connectivity), the
    ring widened until no face crosses another; the rest of the mesh keeps its smoothing.
    ``V_raw`` itself is the last resort.

    Returns
    -------
    V : (n, 3) float
        The vertices, ``V_smooth`` itself when nothing crosses.
    n_restored : int
        How many vertices went back (0: none).
    """
    from scipy import sparse

    from ..mesh.checks import self_intersecting_faces

    bad = self_intersecting_faces(V_smooth, F)
    if bad.size == 0:
        return V_smooth, 0
    n = len(V_smooth)
    rows = np.repeat(np.arange(len(F)), 3)
    incidence = sparse.csr_matrix((np.ones(rows.size), (rows, F.ravel())), shape=(len(F), n))
    adjacency = (incidence.T @ incidence).tocsr()  # vertices that share a face
    for rings in _UNFOLD_RINGS:
        region = np.zeros(n, dtype=bool)
        region[F[bad].ravel()] = True
        for _ in range(rings):
            region |= (adjacency @ region.astype(np.float64)) > 0
        V = np.array(V_smooth, dtype=float)
        V[region] = V_raw[region]
        more = self_intersecting_faces(V, F)
        if more.size == 0:
            return V, int(region.sum())
        bad = np.union1d(bad, more)
    return np.array(V_raw, dtype=float), n


def shape_based_interpolation(mask: np.ndarray, spacing, *, dz_out: float | None = None):
    """Shape-based interpolation: per-slice signed distance, linear in z, marching cubes.

    Parameters
    ----------
    mask : (Z, Y, X) bool
    spacing : (dz, dy, dx) float, mm
    dz_out : float, optional
        Wanted spacing of the interpolated slices, mm; default the smaller in-plane
        spacing.  The spacing used is ``dz / n`` with ``n = fine_steps(dz, dz_out)``, so
        that every original slice lies on the fine grid.

    Returns
    -------
    V : (n, 3) float, F : (m, 3) int
        Frame mesh (voxel ``(0, 0, 0)`` at the origin), outward faces.

    Notes
    -----
    Each slice's signed distance (mm, positive inside, from ``scipy.ndimage``'s exact
    Euclidean distance transform with the in-plane spacing, measured to the pixel-edge
    boundary by subtracting half a pixel) is interpolated linearly in z between slice
    centres; an empty slice is added beyond each end, so an object ends halfway between
    its last slice and the next.  The zero level set is extracted by marching cubes.
    """
    from scipy.ndimage import distance_transform_edt

    m = np.asarray(mask, dtype=bool)
    box = label_bbox(m)
    if box is None:
        raise VolumeError("mask is empty: nothing to reconstruct")
    # one empty slice beyond each end in z, two pixels of margin in-plane
    m = np.pad(m[box], ((1, 1), (2, 2), (2, 2)))
    start = np.array([box[0].start - 1, box[1].start - 2, box[2].start - 2], dtype=float)
    dz, dy, dx = (float(s) for s in spacing)
    half = 0.5 * min(dx, dy)
    sdf = np.empty(m.shape, dtype=np.float32)
    for k in range(m.shape[0]):
        sl = m[k]
        if sl.any():
            inside = distance_transform_edt(sl, sampling=(dy, dx))
            outside = distance_transform_edt(~sl, sampling=(dy, dx))
            sdf[k] = np.where(sl, inside - half, half - outside)
        else:
            sdf[k] = -1e3
    n = fine_steps(dz, float(dz_out) if dz_out else min(dx, dy))
    # n fine steps per slice gap: slice k is fine slice k n, weight 0 on it
    zq = np.arange((m.shape[0] - 1) * n + 1)
    k0 = np.minimum(zq // n, m.shape[0] - 2)
    w = ((zq - k0 * n) / n).astype(np.float32)[:, None, None]
    fine = (1 - w) * sdf[k0] + w * sdf[k0 + 1]
    fine = np.pad(fine, ((1, 1), (0, 0), (0, 0)), constant_values=-1e3)
    # a blend of +-half pixel distances is exactly 0 on grid nodes (halfway between a pixel
    # just inside and one just outside); marching cubes then drops the degenerate triangles
    # there and leaves a hole, so such values move off the level by a hair
    push_off_zero(fine, np.float32(1e-4 * min(dx, dy)))
    from skimage.measure import marching_cubes

    dz_fine = dz / n
    verts, faces, _, _ = marching_cubes(fine, level=0.0, spacing=(dz_fine, dy, dx),
                                        allow_degenerate=False)
    verts[:, 0] -= dz_fine  # the z pad
    verts += start * np.array([dz, dy, dx])
    return _zyx_to_outward_mesh(verts, faces)
