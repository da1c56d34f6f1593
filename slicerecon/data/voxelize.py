"""Slice a closed triangle surface into a label stack: the inverse of reconstruction.

A known surface (a bone from a surface atlas, an analytic shape's truth mesh) sliced into a
mask stack at any spacing is an input whose ground truth is exact, so every reconstruction
method can be scored against it (``pipelines/bench_accuracy.py``).

Conventions (``docs/conventions.md``): the stack is indexed ``(z, y, x)`` with spacing
``(dz, dy, dx)`` mm; the origin ``(x, y, z)`` mm is the centre of voxel ``(0, 0, 0)``, so
voxel ``(k, j, i)`` has its centre at ``origin + (i dx, j dy, k dz)``; the mesh ``(V, F)`` is
in the same mm frame.
"""

from __future__ import annotations

import numpy as np

from ..errors import SliceReconError, SpacingError
from ..tolerances import NUDGE_REL, WINDING_INSIDE

__all__ = ["mesh_to_stack", "winding_inside"]

#: Query points per call of the winding-number kernel: bounds the temporary memory to some
#: 100 MB whatever the grid size.
_CHUNK = 1 << 21


def _closed_mesh(V, F) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``(V, F)`` and require it closed (watertight, consistently oriented)."""
    from ..errors import MeshError
    from ..mesh.checks import check_mesh
    from ..mesh.geometry import as_mesh

    V, F = as_mesh(V, F)
    c = check_mesh(V, F, self_intersections=False)
    bad = []
    if not c.watertight:
        bad.append(f"{c.n_boundary_edges} boundary edge(s), "
                   f"{c.n_nonmanifold_edges} edge(s) with more than two faces")
    if not c.oriented:
        bad.append(f"{c.n_misoriented_edges} edge(s) whose faces disagree on orientation")
    if bad:
        raise MeshError("mesh must be closed (watertight and consistently oriented) to have "
                        "an inside; got " + "; ".join(bad))
    return V, F


def winding_inside(V, F, points) -> np.ndarray:
    """Which points lie inside a closed mesh, by the generalised winding number.

    Parameters
    ----------
    V : (n, 3) float
        Vertices of a closed mesh (mm).
    F : (m, 3) int
        Its triangles, consistently oriented (outward or inward: the sign of the winding
        number is ignored).
    points : (q, 3) float
        Query points (mm), in the mesh's frame.

    Returns
    -------
    (q,) bool
        ``|w(p)| > WINDING_INSIDE`` (0.5), where ``w`` is libigl's fast winding number
        (Barill et al., "Fast winding numbers for soups and clouds", 2018): 1 inside a
        closed outward mesh, 0 outside, 0.5 on it.

    Raises
    ------
    MeshError
        If ``(V, F)`` is malformed or not closed.
    SliceReconError
        If ``points`` is not ``(q, 3)`` finite.

    Notes
    -----
    Queried in chunks of ``2**21`` points, so memory stays bounded.  The fast winding number
    is exact near the surface (its near field is summed triangle by triangle) and accurate
    to some 1e-2 far from it, well clear of the 0.5 threshold everywhere but within round-off
    of the surface itself, where inside and outside are a matter of convention.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    >>> winding_inside(s.vertices, s.faces, [[0, 0, 0], [0, 0, 0.9], [0, 0, 1.1]]).tolist()
    [True, True, False]
    """
    V, F = _closed_mesh(V, F)
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise SliceReconError(f"points must be (q, 3) float; got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise SliceReconError("points hold NaN or infinite values")
    return _inside(V, F, P)


def _inside(V: np.ndarray, F: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``(q,) bool``, ``|w| > WINDING_INSIDE`` at the ``(q, 3)`` points, in chunks of ``_CHUNK``."""
    import igl

    out = np.empty(len(P), dtype=bool)
    for s in range(0, len(P), _CHUNK):
        w = igl.fast_winding_number(V, F, np.ascontiguousarray(P[s:s + _CHUNK]))
        out[s:s + _CHUNK] = np.abs(w) > WINDING_INSIDE
    return out


def _spacing(spacing) -> np.ndarray:
    try:
        sp = np.asarray(spacing, dtype=float)
    except (TypeError, ValueError):
        raise SpacingError(f"spacing must be (dz, dy, dx) mm, 3 numbers; got {spacing!r}") from None
    if sp.shape != (3,):
        raise SpacingError(f"spacing must be (dz, dy, dx) mm, 3 numbers; got {spacing!r}")
    if not np.all(np.isfinite(sp)) or np.any(sp <= 0):
        raise SpacingError(f"spacing must be positive and finite; got {spacing!r}")
    return sp


def mesh_to_stack(V, F, *, spacing=(1.0, 1.0, 1.0), origin=None, margin: int = 1,
                  size=None, label: int = 1) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Sample the inside of a closed mesh at voxel centres: a label stack.

    Parameters
    ----------
    V : (n, 3) float
        Vertices (mm) of a closed, consistently oriented mesh (watertight; outward or
        inward faces both work).
    F : (m, 3) int
        Its triangles.
    spacing : (dz, dy, dx) float, mm
        Distance between slice centres, rows and columns.
    origin : (x, y, z) float, mm, optional
        Centre of voxel ``(0, 0, 0)``.  By default every voxel centre is a whole multiple of
        the spacing along each axis (so stacks at different slice spacings share their
        in-plane pixel positions, and the slices of a coarse stack are slices of a fine one
        whose spacing divides it), and the grid spans the mesh's bounding box plus
        ``margin`` voxel layers strictly outside it on each of the six sides.  When given,
        voxel ``(0, 0, 0)`` sits exactly there and the grid runs to ``margin`` layers past
        the bounding box's upper corner (or is exactly ``size``).
    margin : int
        Empty layers (>= 0) beyond the bounding box; the default 1 closes every slice mask.
    size : (Z, Y, X) int, optional
        Grid size; only together with ``origin``.
    label : int
        Value (1..255) of the inside voxels.

    Returns
    -------
    labels : (Z, Y, X) uint8
        ``label`` where the voxel centre is inside the mesh, else 0.
    origin : (x, y, z) float tuple, mm
        Centre of voxel ``(0, 0, 0)``; pass it with ``spacing`` to
        :meth:`slicerecon.io.volume.Volume.from_array`.

    Raises
    ------
    MeshError
        If ``(V, F)`` is not ``(n, 3)`` / ``(m, 3)``, not finite, or not closed.
    SpacingError
        If ``spacing`` is not three positive finite numbers.
    SliceReconError
        If ``origin``, ``size``, ``margin`` or ``label`` is malformed.

    Notes
    -----
    A voxel is inside iff ``|w| > 0.5`` at its centre, ``w`` being the winding number of
    the mesh (:func:`winding_inside`): point sampling, no partial-volume averaging, so
    ``count * dz * dy * dx`` estimates the volume to first order in the spacing, as the
    stacks of :func:`slicerecon.data.stacks.make_stack` do for analytic shapes.  Voxel
    ``(k, j, i)`` has its centre at ``origin + (i dx, j dy, k dz)``; slices are planes of
    constant ``z``.  The query runs in bounded chunks.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box(extents=(4.0, 2.0, 2.0))
    >>> labels, org = mesh_to_stack(box.vertices + 0.5, box.faces, spacing=(1, 1, 1), margin=0)
    >>> labels.shape, org, int(labels.sum())
    ((2, 2, 4), (-1.0, 0.0, 0.0), 16)
    """
    V, F = _closed_mesh(V, F)
    d = _spacing(spacing)[::-1]  # (dx, dy, dz)
    m = _margin(margin)
    _check_label(label)
    lo, hi = V.min(axis=0), V.max(axis=0)
    if origin is None:
        if size is not None:
            raise SliceReconError("size is only taken together with origin")
        org, n = _snapped_grid(lo, hi, d, m)
    else:
        org, n = _grid_from_origin(origin, size, hi, d, m)
    nx, ny, nz = _grid_counts(n)
    labels = np.zeros((nz, ny, nx), dtype=np.uint8)
    _paint_inside(labels, V, F, _axis_centres(org, d, (nx, ny, nz)), lo, hi, label)
    return labels, tuple(float(v) + 0.0 for v in org)  # + 0.0: no -0.0


def _margin(margin) -> int:
    """``margin`` as an ``int``, which must be an integer >= 0 (``bool`` refused)."""
    if isinstance(margin, bool) or int(margin) != margin or margin < 0:
        raise SliceReconError(f"margin must be an integer >= 0; got {margin!r}")
    return int(margin)


def _check_label(label) -> None:
    """Refuse a ``label`` that is not an integer in 1..255 (``bool`` refused)."""
    if isinstance(label, bool) or int(label) != label or not 1 <= label <= 255:
        raise SliceReconError(f"label must be an integer in 1..255; got {label!r}")


def _snapped_grid(lo: np.ndarray, hi: np.ndarray, d: np.ndarray,
                  m: int) -> tuple[np.ndarray, np.ndarray]:
    """The default grid: centres at whole multiples of the spacing, ``m`` layers outside.

    Parameters
    ----------
    lo, hi : (3,) float
        The mesh's bounding box ``(x, y, z)`` mm.
    d : (3,) float
        Spacing ``(dx, dy, dz)`` mm.
    m : int
        Voxel layers (>= 0) strictly outside the box on each side.

    Returns
    -------
    origin : (3,) float
        Centre of voxel ``(0, 0, 0)``, ``(x, y, z)`` mm.
    n : (3,) int64
        Voxels along ``(x, y, z)``.

    Raises
    ------
    SliceReconError
        If the grid is empty along an axis (``m == 0`` and no centre within the box).
    """
    # indices below ceil(lo / d) have centres strictly below the box
    i0 = np.ceil(lo / d - NUDGE_REL).astype(np.int64) - m
    i1 = np.floor(hi / d + NUDGE_REL).astype(np.int64) + m
    org = d * i0
    n = i1 - i0 + 1
    if np.any(n < 1):
        raise SliceReconError("with margin 0 the mesh lies between two voxel centres along "
                              f"axis {'xyz'[int(np.argmin(n))]}: an empty grid; use margin >= 1")
    return org, n


def _grid_from_origin(origin, size, hi: np.ndarray, d: np.ndarray,
                      m: int) -> tuple[np.ndarray, np.ndarray]:
    """A grid whose voxel ``(0, 0, 0)`` is at ``origin``: ``size``, or up to ``m`` layers past ``hi``.

    Parameters
    ----------
    origin : (x, y, z) float, mm
        As given to :func:`mesh_to_stack`; validated here.
    size : (Z, Y, X) int or None
        As given to :func:`mesh_to_stack`; validated here.
    hi : (3,) float
        The bounding box's upper corner ``(x, y, z)`` mm.
    d : (3,) float
        Spacing ``(dx, dy, dz)`` mm.
    m : int
        Voxel layers (>= 0) past ``hi`` when ``size`` is None.

    Returns
    -------
    origin : (3,) float
        ``origin`` as an array, ``(x, y, z)`` mm.
    n : (3,) int64
        Voxels along ``(x, y, z)``.

    Raises
    ------
    SliceReconError
        If ``origin`` or ``size`` is malformed, or the grid is empty.
    """
    try:
        org = np.asarray(origin, dtype=float)
    except (TypeError, ValueError):
        org = np.empty(0)
    if org.shape != (3,) or not np.all(np.isfinite(org)):
        raise SliceReconError(f"origin must be (x, y, z) mm, 3 finite numbers; got {origin!r}")
    if size is None:
        n = np.floor((hi - org) / d + NUDGE_REL).astype(np.int64) + m + 1
    else:
        sz = np.asarray(size)
        if (sz.shape != (3,) or not np.issubdtype(sz.dtype, np.integer) or np.any(sz < 1)):
            raise SliceReconError(f"size must be (Z, Y, X), 3 positive integers; got {size!r}")
        n = sz[::-1].astype(np.int64)
    if np.any(n < 1):
        raise SliceReconError(f"origin {tuple(org.tolist())} lies beyond the mesh's "
                              f"bounding box upper corner {tuple(hi.tolist())}: empty grid")
    return org, n


def _grid_counts(n: np.ndarray) -> tuple[int, int, int]:
    """``(nx, ny, nz)`` as ints; a grid of more than 2e9 voxels raises ``SliceReconError``."""
    nx, ny, nz = (int(v) for v in n)
    if nx * ny * nz > 2_000_000_000:
        raise SliceReconError(f"grid of {nz} x {ny} x {nx} voxels is too large; use a coarser spacing")
    return nx, ny, nz


def _axis_centres(org: np.ndarray, d: np.ndarray,
                  counts: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel-centre coordinates ``xs (X,), ys (Y,), zs (Z,)`` mm: ``org + d * arange(count)``."""
    nx, ny, nz = counts
    xs = org[0] + d[0] * np.arange(nx)
    ys = org[1] + d[1] * np.arange(ny)
    zs = org[2] + d[2] * np.arange(nz)
    return xs, ys, zs


def _paint_inside(labels: np.ndarray, V: np.ndarray, F: np.ndarray, centres,
                  lo: np.ndarray, hi: np.ndarray, label) -> None:
    """Set ``labels[k, j, i] = label`` where centre ``(xs[i], ys[j], zs[k])`` is inside.

    Parameters
    ----------
    labels : (Z, Y, X) uint8
        Zeros on entry; written in place.
    V : (n, 3) float
        Vertices of the closed mesh (mm).
    F : (m, 3) int
        Its triangles.
    centres : tuple of (X,), (Y,), (Z,) float
        Voxel-centre coordinates ``xs, ys, zs`` (mm) along each axis.
    lo, hi : (3,) float
        The mesh's bounding box ``(x, y, z)`` mm: only centres within it are queried.
    label : int
        Value of the inside voxels.
    """
    xs, ys, zs = centres
    # only voxel centres inside the bounding box can be inside the mesh
    ix = _in_range(xs, lo[0], hi[0])
    iy = _in_range(ys, lo[1], hi[1])
    iz = _in_range(zs, lo[2], hi[2])
    if not (ix.size and iy.size and iz.size):
        return
    plane = _plane_points(xs[ix], ys[iy])
    per_chunk = max(1, _CHUNK // len(plane))
    sub = labels[iz[0]:iz[-1] + 1, iy[0]:iy[-1] + 1, ix[0]:ix[-1] + 1]
    for s in range(0, iz.size, per_chunk):  # a few slices at a time
        kz = iz[s:s + per_chunk]
        inside = _inside(V, F, _slab_points(plane, zs[kz])).reshape(len(kz), iy.size, ix.size)
        sub[kz - iz[0]] = inside.astype(np.uint8) * np.uint8(label)


def _in_range(c: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Indices of the coordinates ``c`` with ``lo <= c <= hi``."""
    return np.flatnonzero((c >= lo) & (c <= hi))


def _plane_points(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``(Y * X, 2)`` points ``(x, y)`` of the grid ``xs`` by ``ys``, row by row (y slowest)."""
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def _slab_points(plane: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """``(len(zs) * p, 3)`` query points: the ``(p, 2)`` plane at each ``z`` of ``zs`` in turn."""
    Q = np.empty((len(zs) * len(plane), 3))
    Q[:, :2] = np.tile(plane, (len(zs), 1))
    Q[:, 2] = np.repeat(zs, len(plane))
    return Q
