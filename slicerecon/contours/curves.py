"""Polyline primitives on ``(n, 2)`` arrays.

A *curve* is an ``(n, 2)`` float array of ``(x, y)`` points.  A *loop* is closed: its last
point is joined back to its first, and the first point is **not** repeated at the end.  A
*stroke* is open.  Loops are oriented counter-clockwise (positive signed area) seen from +z
unless a docstring says otherwise.

Nothing here knows about slices, volumes or millimetres: the functions work in whatever
units the points are in.
"""

from __future__ import annotations

import numpy as np

from ..errors import CurveError
from ..tolerances import ABS_ZERO, ROUND_OFF_REL

__all__ = [
    "as_curve",
    "segment_lengths",
    "cumulative_length",
    "curve_length",
    "loop_at",
    "resample",
    "signed_area",
    "orientation",
    "tangents",
    "normals",
    "roll_rows",
    "point_in_polygon",
    "closest_points",
    "distance_to_loops",
]


def as_curve(curve, *, name: str = "curve", closed: bool | None = None) -> np.ndarray:
    """Validate and return ``curve`` as a C-contiguous ``(n, 2)`` float64 array.

    Parameters
    ----------
    curve : (n, 2) array_like
        Points ``(x, y)``.
    name : str
        Name of the parameter, used in error messages.
    closed : bool, optional
        If given, require at least 3 points for a loop and 2 for a stroke.

    Raises
    ------
    CurveError
        If the array is not 2-dimensional with 2 columns, holds non-finite values, or has
        too few points.

    Examples
    --------
    >>> as_curve([[0, 0], [1, 0], [0, 1]]).shape
    (3, 2)
    """
    arr = np.asarray(curve, dtype=float)
    if arr.ndim != 2:
        raise CurveError(f"{name} must be (n, 2) float; got an array with {arr.ndim} dimension(s)")
    if arr.shape[1] != 2:
        raise CurveError(f"{name} must be (n, 2) float; got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CurveError(f"{name} holds NaN or infinite values")
    need = 2 if closed is None else (3 if closed else 2)
    if arr.shape[0] < need:
        kind = "loop" if closed else "curve"
        raise CurveError(f"{name} must have at least {need} points for a {kind}; got {arr.shape[0]}")
    return np.ascontiguousarray(arr)


def roll_rows(a: np.ndarray, shift: int) -> np.ndarray:
    """``np.roll(a, shift, axis=0)``, element for element, by one concatenation.

    The loft rolls hundreds of thousands of short rows (a loop's vertices, a strip's ids);
    ``np.roll``'s general path (axis normalisation, slice tuples, ``empty_like`` and two
    copies) costs several times the copy itself there.

    >>> roll_rows(np.arange(5), -1).tolist()
    [1, 2, 3, 4, 0]
    """
    a = np.asarray(a)
    n = len(a)
    s = int(shift) % n if n else 0
    if s == 0:
        return a.copy()
    return np.concatenate((a[n - s:], a[:n - s]))


def _edges(curve: np.ndarray, closed: bool) -> np.ndarray:
    nxt = roll_rows(curve, -1) if closed else curve[1:]
    return nxt - (curve if closed else curve[:-1])


def segment_lengths(curve: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Lengths of the edges, ``(n,)`` for a loop (last edge closes it), ``(n-1,)`` for a stroke.

    >>> segment_lengths(np.array([[0., 0.], [3., 0.], [3., 4.]]), closed=True)
    array([3., 4., 5.])
    """
    return np.linalg.norm(_edges(curve, closed), axis=1)


def cumulative_length(curve: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Arc length at each vertex, starting at 0; a loop has one more entry: its total length.

    Returns ``(n + 1,)`` for a loop (the last entry is the perimeter) and ``(n,)`` for a stroke.
    """
    return np.concatenate([[0.0], np.cumsum(segment_lengths(curve, closed=closed))])


def loop_at(loop: np.ndarray, params: np.ndarray, at) -> np.ndarray:
    """``(m, 2)`` the points of a loop at parameters ``at``, along its chords.

    ``params`` ``(n + 1,)`` is the parameter of each vertex, increasing, and last of the
    closing return to the first (an arc length from :func:`cumulative_length`, or the
    fractions a loop's samples were taken at); ``at`` lies in ``[params[0], params[-1]]``.

    >>> sq = np.array([[0., 0.], [1., 0.], [1., 1.], [0., 1.]])
    >>> loop_at(sq, cumulative_length(sq), [0.5, 3.5])
    array([[0.5, 0. ],
           [0. , 0.5]])
    """
    ring = np.vstack([loop, loop[:1]])
    return np.column_stack([np.interp(at, params, ring[:, 0]), np.interp(at, params, ring[:, 1])])


def curve_length(curve: np.ndarray, *, closed: bool = True) -> float:
    """Total length (the perimeter of a loop)."""
    return float(segment_lengths(curve, closed=closed).sum())


def resample(curve: np.ndarray, *, spacing: float | None = None, n: int | None = None,
             closed: bool = True, start: float = 0.0) -> np.ndarray:
    """Points uniformly spaced in arc length along a polyline.

    Parameters
    ----------
    curve : (m, 2) float
    spacing : float, optional
        Target distance along the curve between samples; the count is
        ``max(3, round(length / spacing))`` for a loop (``+1`` for a stroke, both end points
        kept) so the spacing is as close to the target as an integer count allows.
    n : int, optional
        Number of samples instead of ``spacing``.
    closed : bool
        Loop (default) or stroke.
    start : float
        Arc length of the first sample on a loop (wraps around).

    Returns
    -------
    (k, 2) float
        Samples on the polyline; a stroke keeps both end points exactly.

    Examples
    --------
    >>> sq = np.array([[0., 0.], [1., 0.], [1., 1.], [0., 1.]])
    >>> resample(sq, n=8)[:3]
    array([[0. , 0. ],
           [0.5, 0. ],
           [1. , 0. ]])
    """
    if (spacing is None) == (n is None):
        raise CurveError("resample takes exactly one of spacing or n")
    s = cumulative_length(curve, closed=closed)
    total = s[-1]
    if total <= ABS_ZERO:
        raise CurveError("cannot resample a curve of zero length")
    if n is None:
        if not spacing > 0:
            raise CurveError(f"spacing must be > 0; got {spacing}")
        k = int(round(total / spacing))
        n = max(3, k) if closed else max(2, k + 1)
    if closed:
        if n < 3:
            raise CurveError(f"a loop needs n >= 3 samples; got {n}")
        t = (start + total * np.arange(n) / n) % total
        pts = np.vstack([curve, curve[:1]])
    else:
        if n < 2:
            raise CurveError(f"a stroke needs n >= 2 samples; got {n}")
        t = np.linspace(0.0, total, n)
        pts = curve
    x = np.interp(t, s, pts[:, 0])
    y = np.interp(t, s, pts[:, 1])
    out = np.column_stack([x, y])
    if not closed:
        out[0], out[-1] = curve[0], curve[-1]
    return out


def signed_area(curve: np.ndarray) -> float:
    """Signed area of a loop by the shoelace formula: positive when counter-clockwise.

    >>> signed_area(np.array([[0., 0.], [2., 0.], [2., 1.], [0., 1.]]))
    2.0
    """
    x, y = curve[:, 0], curve[:, 1]
    return 0.5 * float(np.dot(x, roll_rows(y, -1)) - np.dot(roll_rows(x, -1), y))


def orientation(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Twice the signed area of each triangle ``p q r`` of ``(k, 2)`` corner arrays: positive
    where it turns counter-clockwise, zero where the three are collinear.

    >>> orientation(np.array([[0., 0.]]), np.array([[2., 0.]]), np.array([[0., 1.]]))
    array([2.])
    """
    return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])


def tangents(curve: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Unit tangents at the vertices, ``(n, 2)``: the normalised central difference.

    A stroke uses one-sided differences at its two end points.  Where two neighbours
    coincide the tangent of the nearest non-degenerate edge is not sought: the result is
    the zero vector there, so callers see degenerate input rather than a made-up direction.
    """
    if closed:
        d = roll_rows(curve, -1) - roll_rows(curve, 1)
    else:
        d = np.empty_like(curve)
        d[1:-1] = curve[2:] - curve[:-2]
        d[0] = curve[1] - curve[0]
        d[-1] = curve[-1] - curve[-2]
    nrm = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, nrm, out=np.zeros_like(d), where=nrm > ABS_ZERO)


def normals(curve: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Unit left normals at the vertices, ``(n, 2)``: the tangent turned +90 degrees.

    For a counter-clockwise loop the left normal points into the interior.
    """
    t = tangents(curve, closed=closed)
    return np.column_stack([-t[:, 1], t[:, 0]])


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Whether each point lies strictly inside a loop (even-odd rule), ``(k,)`` bool.

    Points on the boundary may go either way.
    """
    from matplotlib.path import Path  # C implementation of the crossing test

    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return Path(polygon, closed=False).contains_points(pts)


def closest_points(points: np.ndarray, curve: np.ndarray, *, closed: bool = True,
                   chunk: int = 2048):
    """Exact closest point on a polyline for each query point.

    Parameters
    ----------
    points : (k, 2) float
    curve : (n, 2) float
    closed : bool
        Whether ``curve`` is a loop.

    Returns
    -------
    foot : (k, 2) float
        Closest point on the curve.
    dist : (k,) float
        Distance to it.
    seg : (k,) int
        Index ``i`` of the edge ``(curve[i], curve[i+1])`` that holds it.
    u : (k,) float
        Position of the foot on that edge, in ``[0, 1]``.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    a = curve if closed else curve[:-1]
    e = _edges(curve, closed)
    ee = np.einsum("ij,ij->i", e, e)
    ee_safe = np.where(ee > ABS_ZERO, ee, 1.0)
    k = len(pts)
    if k * len(a) > _PRUNE_PAIRS:
        return _closest_pruned(pts, curve, a, e, ee, ee_safe, closed)
    foot = np.empty((k, 2))
    dist = np.empty(k)
    seg = np.empty(k, dtype=np.intp)
    uu = np.empty(k)
    for s in range(0, k, chunk):
        p = pts[s:s + chunk]
        d = p[:, None, :] - a[None, :, :]
        u = np.clip(np.einsum("kij,ij->ki", d, e) / ee_safe, 0.0, 1.0)
        f = a[None] + u[..., None] * e[None]
        d2 = np.einsum("kij,kij->ki", p[:, None, :] - f, p[:, None, :] - f)
        j = np.argmin(d2, axis=1)
        r = np.arange(len(p))
        foot[s:s + chunk] = f[r, j]
        dist[s:s + chunk] = np.sqrt(d2[r, j])
        seg[s:s + chunk] = j
        uu[s:s + chunk] = u[r, j]
    return foot, dist, seg, uu


#: Above this many (point, edge) pairs :func:`closest_points` tests only the edges near each
#: point instead of all of them.
_PRUNE_PAIRS = 20000


def _closest_pruned(pts, curve, a, e, ee, ee_safe, closed):
    """:func:`closest_points` over the candidate edges of each point only; the same result.

    The candidates are those of :func:`_near_pairs`.  Each pair is computed as in the full
    test, and ties go to the lowest edge index as ``argmin`` gives them.
    """
    n_seg = len(a)
    idx = np.arange(len(curve))
    # vertex j starts edge j and ends edge j - 1 (on a stroke, only those that exist)
    starts = np.where(idx < n_seg, idx, -1)
    ends = (idx - 1) % n_seg if closed else idx - 1
    q, seg = _near_pairs(pts, curve, ee, starts, ends)
    f, u, d2 = _pair_feet(pts, q, seg, a, e, ee_safe)
    order = np.lexsort((seg, d2, q))
    first = order[np.concatenate([[True], np.diff(q[order]) > 0])]
    return f[first], np.sqrt(d2[first]), seg[first], u[first]


def _near_pairs(pts, verts, ee, starts, ends):
    """``(q, seg)``: each point ``q`` with the edges ``seg`` that may hold its closest point.

    The nearest vertex, at distance ``dv``, bounds the distance to the polyline, and an edge
    with a point within ``dv`` has an end within ``dv + L / 2`` (``L`` the longest edge):
    the edges that start (``starts[j]``) or end (``ends[j]``) at those vertices ``j`` are
    the candidates (``-1``: no such edge); each pair once, sorted by point then edge.
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(verts)
    dv = tree.query(pts)[0]
    radius = (dv + 0.5 * float(np.sqrt(ee.max()))) * (1.0 + ROUND_OFF_REL) + ABS_ZERO
    near = tree.query_ball_point(pts, radius, return_sorted=False)
    counts = np.fromiter((len(v) for v in near), dtype=np.intp, count=len(near))
    vert = np.fromiter((j for v in near for j in v), dtype=np.intp, count=int(counts.sum()))
    q = np.repeat(np.arange(len(pts)), counts)
    q = np.concatenate([q, q])
    seg = np.concatenate([starts[vert], ends[vert]])
    ok = seg >= 0
    n_seg = len(ee)
    key = np.unique(q[ok] * n_seg + seg[ok])
    return key // n_seg, key % n_seg


def _pair_feet(pts, q, seg, a, e, ee_safe):
    """Foot ``f``, position ``u`` and squared distance of point ``q`` on edge ``seg``."""
    p = pts[q]
    d = p - a[seg]
    u = np.clip(np.einsum("ij,ij->i", d, e[seg]) / ee_safe[seg], 0.0, 1.0)
    f = a[seg] + u[:, None] * e[seg]
    return f, u, np.einsum("ij,ij->i", p - f, p - f)


def distance_to_loops(points: np.ndarray, loops) -> np.ndarray:
    """Exact distance from each point to the nearest of several closed polylines, ``(k,)``.

    The same numbers, bit for bit, as the smallest :func:`closest_points` distance over the
    loops one at a time, in one pass: the edges of every loop are tested together (those
    with an end within the nearest vertex's distance plus half the longest edge, as in the
    pruned search), each pair as :func:`closest_points` computes it.

    >>> sq = np.array([[0., 0.], [1., 0.], [1., 1.], [0., 1.]])
    >>> distance_to_loops([[0.5, -2.0], [3.0, 0.5]], [sq, sq + [5.0, 0.0]]).tolist()
    [2.0, 2.0]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    loops = [np.asarray(lp, dtype=float) for lp in loops if len(lp)]
    if not loops or not len(pts):
        return np.full(len(pts), np.inf)
    a = np.vstack(loops)
    e = np.vstack([_edges(lp, True) for lp in loops])
    ee = np.einsum("ij,ij->i", e, e)
    ee_safe = np.where(ee > ABS_ZERO, ee, 1.0)
    # vertex j starts edge j and ends its loop's previous edge
    base = np.concatenate([[0], np.cumsum([len(lp) for lp in loops])])
    owner = np.repeat(np.arange(len(loops)), np.diff(base))
    idx = np.arange(len(a))
    q, seg = _near_pairs(pts, a, ee, idx, np.where(idx > base[owner], idx - 1, base[owner + 1] - 1))
    d2 = np.full(len(pts), np.inf)
    np.minimum.at(d2, q, _pair_feet(pts, q, seg, a, e, ee_safe)[2])
    return np.sqrt(d2)
