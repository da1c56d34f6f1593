"""The loops of a level-set piece on a grid: the grid around them, the even-odd inside test,
the signed distance on the band where marching cubes needs it, and the push that keeps a
field off zero at the nodes."""

from __future__ import annotations

import numpy as np

from ...contours.curves import roll_rows
from ..volumetric import push_off_zero


def _grid_around(loops, h):
    """A grid of spacing ``h`` over the loops' bounding box grown by three cells:
    ``xs (nx,), ys (ny,)`` and their ``(ny, nx)`` meshgrid ``X, Y``."""
    allp = np.vstack(loops)
    lo, hi = allp.min(0) - 3 * h, allp.max(0) + 3 * h
    xs = np.arange(lo[0], hi[0] + h, h)
    ys = np.arange(lo[1], hi[1] + h, h)
    X, Y = np.meshgrid(xs, ys)
    return xs, ys, X, Y


def _sdf(loops, X, Y, h, *, inside=None, where=None):
    """Signed distance (positive inside any loop, even-odd) on the grid points.

    The distance is exact to the loops' edges next to each grid point's nearest vertex
    (a KD-tree on the vertices, then the two adjacent edges), which is the distance to the
    polyline wherever the nearest edge touches the nearest vertex.  ``h`` is unused but
    kept for the callers' symmetry.  ``inside`` (the grid's even-odd inside test, computed
    here if not given) and ``where``, a ``(ny, nx)`` bool mask: the distance is computed only
    there, and elsewhere the field is plus or minus the grid's diagonal (more than any
    distance on it) by the side (see :func:`_band`).
    """
    from scipy.spatial import cKDTree

    if inside is None:
        inside = _inside_even_odd(loops, X[0], Y[:, 0])
    far = float(np.hypot(np.ptp(X), np.ptp(Y))) + 1.0
    out = np.where(inside, far, -far)
    sel = np.ones(X.shape, dtype=bool) if where is None else where
    pts = np.column_stack([X[sel], Y[sel]])
    verts = np.vstack(loops)
    base = np.concatenate([[0], np.cumsum([len(lp) for lp in loops])])
    owner = np.concatenate([np.full(len(lp), i) for i, lp in enumerate(loops)])
    idx = np.arange(len(verts))
    nxt = np.where(idx + 1 < base[owner + 1], idx + 1, base[owner])
    prv = np.where(idx - 1 >= base[owner], idx - 1, base[owner + 1] - 1)
    _, j = cKDTree(verts).query(pts)
    ex, ey = verts[nxt, 0] - verts[:, 0], verts[nxt, 1] - verts[:, 1]  # edge i -> nxt[i]
    ee = np.maximum(ex * ex + ey * ey, 1e-300)
    px, py = pts[:, 0], pts[:, 1]
    best = None
    for a in (j, prv[j]):  # the edges leaving the nearest vertex and arriving at it
        ax, ay, bx, by = verts[a, 0], verts[a, 1], ex[a], ey[a]
        rx, ry = px - ax, py - ay
        t = np.clip((rx * bx + ry * by) / ee[a], 0.0, 1.0)
        d = np.hypot(rx - t * bx, ry - t * by)
        best = d if best is None else np.minimum(best, d)
    out[sel] = np.where(inside[sel], best, -best)
    return out


def _band(m0, m1):
    """``(ny, nx)`` bool: the grid points where a blend of the two slices' signed distances
    can take part in marching cubes.

    A cube edge of the blended field changes sign only between two points on either side of
    one slice's boundary (4-neighbours with different inside tests) or at a point inside one
    slice and outside the other; every corner of a cube that holds such an edge lies within
    one step (8-neighbours) of it.  Elsewhere every cube has one sign at all its corners and
    only the sign of the field matters, so the distances are needed on this band alone.
    """
    from scipy import ndimage

    edge = np.zeros(m0.shape, dtype=bool)
    for m in (m0, m1):
        dx = m[:, 1:] != m[:, :-1]
        dy = m[1:, :] != m[:-1, :]
        edge[:, 1:] |= dx
        edge[:, :-1] |= dx
        edge[1:, :] |= dy
        edge[:-1, :] |= dy
    return ndimage.binary_dilation(edge | (m0 != m1), structure=np.ones((3, 3), dtype=bool))


def _inside_even_odd(loops, xs, ys) -> np.ndarray:
    """``(ny, nx)`` bool: which points of the grid ``xs`` x ``ys`` lie inside an odd number
    of the loops (the region they bound, holes and all), by one scanline pass.

    Every loop edge is crossed with every grid row it spans (half-open in y, so a vertex on
    a row counts once); a point is inside when an odd number of crossings on its row lie
    strictly to its left.  ``O((grid + crossings) log crossings)`` with no loop over rows.
    """
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    A = np.vstack(loops)
    B = np.vstack([roll_rows(lp, -1) for lp in loops])
    ylo, yhi = np.minimum(A[:, 1], B[:, 1]), np.maximum(A[:, 1], B[:, 1])
    # rows j with ylo <= ys[j] < yhi: a contiguous run per edge (ys is increasing)
    j0 = np.searchsorted(ys, ylo, side="left")
    j1 = np.searchsorted(ys, yhi, side="left")
    n = np.maximum(j1 - j0, 0)
    if n.sum() == 0:
        return np.zeros((len(ys), len(xs)), dtype=bool)
    edge = np.repeat(np.arange(len(A)), n)
    row = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(j0, n)
    a, b = A[edge], B[edge]
    t = (ys[row] - a[:, 1]) / (b[:, 1] - a[:, 1])
    xc = a[:, 0] + t * (b[:, 0] - a[:, 0])
    # crossings sorted by (row, x); a grid point's count is a search on the same key
    span = float(max(xs[-1] - xs[0], 0.0) + 4.0 * max(np.ptp(A[:, 0]), 1.0) + 1.0)
    base = min(float(xs[0]), float(A[:, 0].min())) - 1.0
    key = row * span + (xc - base)
    key.sort()
    gk = np.arange(len(ys))[:, None] * span + (xs[None, :] - base)
    before_row = np.searchsorted(key, np.arange(len(ys)) * span, side="left")
    count = np.searchsorted(key, gk, side="left") - before_row[:, None]
    return (count % 2).astype(bool)


#: A level-set piece's field (and an eroded cap's) is kept this fraction of a grid step off
#: zero at every node before marching cubes
#: (:func:`slicerecon.surface.volumetric.push_off_zero`, by :func:`_push_off_nodes`), which
#: moves its surface by at most that much in the plane.  A crossing nearly on a node puts
#: several marching-cubes vertices next to it, and their triangles are needles and
#: slivers: at 1e-4 of a step, on the frog's stomach, duodenum and nerve, 30 796 faces had
#: an angle under 5 degrees and 1 103 one over 170; at 0.15, 3 034 and 173.  Over the
#: accuracy cases the circular loft's faces over 170 degrees went from 101 to 6, its mean
#: distance moved by less than 0.002 mm and its HD95 by -0.019 to +0.003 mm.
_LEVEL_SET_PUSH = 0.15


def _push_off_nodes(field, h) -> None:
    """Keep ``field`` (on a grid of step ``h``) ``_LEVEL_SET_PUSH`` of a step off zero at
    every node, in place (:func:`slicerecon.surface.volumetric.push_off_zero`)."""
    push_off_zero(field, _LEVEL_SET_PUSH * h)
