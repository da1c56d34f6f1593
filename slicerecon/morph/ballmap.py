"""Ball-map correspondence between two planar curves (paper, sections 3, 4.1 and appendix A).

For a sample ``p`` of a curve ``P`` with unit normal ``N`` pointing into the *gap* (the
symmetric difference of the interiors of two loops; for two strokes with shared end points,
the region between them), the ball-map disk is tangent to ``P`` at ``p``, has centre
``m = p + r N`` and the smallest radius ``r > 0`` at which it touches the other curve ``Q``;
``q`` is the touching point.  For a point ``x`` the disk through ``x`` has radius

    r(x) = |x - p|^2 / (2 N . (x - p)),   over the x with N . (x - p) > 0,

and, since the disks tangent at ``p`` along ``N`` are nested, ``r`` is the minimum of ``r(x)``
over ``Q``.  Any vertex ``x`` in front of ``p`` gives an upper bound ``r(x)``, and the exact
value is the smallest tangency radius over the segments of ``Q`` that reach into the disk of
such a bound; on a segment it has a closed form (the disk tangent to the segment's line, or
one end point).  All steps are vectorised over the samples:

1. a guess: the map of every ``_COARSE``-th sample (recursively) gives, by interpolation along
   the samples, a vertex of ``Q`` near each touching point, hence a tight upper bound;
   samples without one start from their nearest vertices in a KD-tree and shrink their disk
   with the shrinking-ball iteration of Ma, Bae and Choi (2012);
2. the segments that reach into each disk, from a hierarchy of capsules along ``Q``
   (:class:`CapsuleTree`, one level per halving), and the exact minimum over them;
3. both directions (``P -> Q`` and ``Q -> P``) merged into one list of pairs ordered along
   both curves: the paper's *lacing* (appendix A.2).

All coordinates are in the units of the input arrays (millimetres for slice contours);
curves are ``(n, 2)`` arrays of ``(x, y)``; a loop does not repeat its first point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..contours.curves import (
    as_curve,
    cumulative_length,
    normals,
    point_in_polygon,
    segment_lengths,
    signed_area,
)
from ..errors import CompatibilityError, CurveError
from ..tolerances import (
    ABS_ZERO,
    BALL_SNAP_U,
    GAP_PROBE_REL,
    MONOTONE_REL,
    OVERLAP_REL,
    REL_LENGTH,
)
from .disks import OneWay, one_way

__all__ = ['BallMap', 'prepare_pair', 'gap_normals', 'ball_map']


def _validate(curve, name: str, closed: bool) -> np.ndarray:
    arr = as_curve(curve, name=name, closed=closed)
    seg = segment_lengths(arr, closed=closed)
    scale = max(float(np.ptp(arr, axis=0).max()), ABS_ZERO)
    bad = np.flatnonzero(seg <= REL_LENGTH * scale)
    if bad.size:
        raise CurveError(f"{name} repeats a point: vertices {bad[0]} and "
                         f"{(bad[0] + 1) % len(arr)} coincide")
    import shapely

    geom = shapely.LinearRing(arr) if closed else shapely.LineString(arr)
    if not geom.is_simple:
        raise CurveError(f"{name} intersects itself")
    return arr


def prepare_pair(P, Q, *, closed=True, names=("P", "Q")):
    """Validate two curves and bring them into a common orientation.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        The two curves, ``(x, y)``.
    closed : bool or (bool, bool)
        Whether the curves are loops (``True``) or strokes; a pair ``(closed_P, closed_Q)``
        lets a caller state each curve's nature, and a loop paired with a stroke is refused.
    names : (str, str)
        Names of the curves in error messages (file names in the CLI).

    Returns
    -------
    P, Q : (n, 2), (m, 2) float
        Validated copies.  ``Q`` is reversed when needed so that both loops turn the same way
        or both strokes start at the same end point; a stroke ``Q``'s end points are set
        exactly to ``P``'s.
    closed : bool
    q_reversed : bool
        Whether ``Q`` was reversed.

    Raises
    ------
    CurveError
        Too few points, NaNs, a repeated point, or a curve that intersects itself.
    CompatibilityError
        A loop paired with a stroke, or strokes whose end points differ.
    """
    closed = _one_nature(closed, names)
    P = _validate(P, names[0], closed)
    Q = _validate(Q, names[1], closed)
    if closed:
        reversed_ = bool(np.sign(signed_area(P)) != np.sign(signed_area(Q)))
        return P, (Q[::-1].copy() if reversed_ else Q), closed, reversed_
    Q, reversed_ = _stroke_to_ends(P, Q, names)
    return P, Q, closed, reversed_


def _one_nature(closed, names):
    """Loops or strokes, from one flag or a flag per curve.

    Parameters
    ----------
    closed : bool or (bool, bool)
    names : (str, str)

    Returns
    -------
    bool

    Raises
    ------
    CompatibilityError
        For a loop and a stroke.
    """
    if isinstance(closed, (tuple, list)):
        cp, cq = (bool(c) for c in closed)
        if cp != cq:
            loop, stroke = (names[0], names[1]) if cp else (names[1], names[0])
            raise CompatibilityError(f"{loop} is a loop but {stroke} is a stroke; a b-morph pairs "
                                     "two loops or two strokes")
        closed = cp
    return bool(closed)


def _stroke_to_ends(P, Q, names):
    """The stroke ``Q`` from ``P``'s first end point to its last, ending there exactly.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
        Validated strokes.
    names : (str, str)

    Returns
    -------
    Q : (m, 2) float
        Reversed if its ends are nearer ``P``'s the other way round; its end points set to
        ``P``'s.
    reversed : bool

    Raises
    ------
    CompatibilityError
        When the end points are further apart than ``OVERLAP_REL`` times the smaller mean
        edge length.
    """
    h = min(segment_lengths(P, closed=False).mean(), segment_lengths(Q, closed=False).mean())
    tol = OVERLAP_REL * h
    same = max(np.linalg.norm(P[0] - Q[0]), np.linalg.norm(P[-1] - Q[-1]))
    swap = max(np.linalg.norm(P[0] - Q[-1]), np.linalg.norm(P[-1] - Q[0]))
    reversed_ = False
    if swap < same:
        Q = Q[::-1].copy()
        reversed_ = True
        same = swap
    if same > tol:
        raise CompatibilityError(
            f"strokes {names[0]} and {names[1]} must share both end points; they are "
            f"{same:.6g} apart (tolerance {tol:.3g})")
    Q[0], Q[-1] = P[0], P[-1]
    return Q, reversed_


def gap_normals(P: np.ndarray, Q: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Unit normals of ``P`` at its vertices, pointing into the gap between ``P`` and ``Q``.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
        Validated curves (see :func:`prepare_pair`).
    closed : bool
        Loops or strokes.

    Returns
    -------
    (n, 2) float
        For loops: into ``P``'s interior where the vertex lies outside ``Q``, out of it where
        the vertex lies inside ``Q`` (the gap is the symmetric difference of the interiors).
        For strokes: towards the region bounded by ``P`` and ``Q`` (the loop ``P`` followed by
        ``Q`` reversed), which flips side where the strokes cross.  The normal is the
        central-difference normal of :func:`slicerecon.contours.curves.normals`.
    """
    n = normals(P, closed=closed)
    # The side of the gap is constant between consecutive crossings of P and Q, so one
    # representative vertex per stretch between crossings is tested (point-in-polygon costs
    # O(len(Q)) per point; the crossings come from GEOS, which indexes the segments).
    cum = cumulative_length(P, closed=closed)
    s = cum[:len(P)]
    s_cross, piece, wrap = _stretches(_crossings_along(P, Q, closed), s, float(cum[-1]), closed)
    ids, rep = _stretch_middles(piece, s, s_cross, wrap)
    sign = _gap_side(P, Q, n, rep, closed)[np.searchsorted(ids, piece)]
    return n * sign[:, None]


def _crossings_along(P, Q, closed):
    """Arc lengths on ``P`` of the points where ``P`` and ``Q`` meet, sorted.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    closed : bool

    Returns
    -------
    (c,) float
    """
    import shapely

    ring = np.vstack([P, P[:1]]) if closed else P
    line_p = shapely.LineString(ring)
    line_q = shapely.LineString(np.vstack([Q, Q[:1]]) if closed else Q)
    pts = shapely.get_coordinates(shapely.intersection(line_p, line_q))
    if not len(pts):
        return np.zeros(0)
    return np.sort(shapely.line_locate_point(line_p, shapely.points(pts)))


def _stretches(s_cross, s, L, closed):
    """The stretch between crossings that holds each vertex of ``P``.

    Parameters
    ----------
    s_cross : (c,) float
        Sorted arc lengths of the crossings (:func:`_crossings_along`).
    s : (n,) float
        Arc lengths of ``P``'s vertices.
    L : float
        ``P``'s length.
    closed : bool

    Returns
    -------
    s_cross : (c',) float
        For a loop, the crossings not at vertex 0.
    piece : (n,) int
        Each vertex's stretch: the number of crossings before it; the stretch that wraps
        past vertex 0 of a loop is one (0) unless a crossing is there.
    wrap : bool
        Whether a stretch wraps.
    """
    tol = REL_LENGTH * max(float(s[-1]), ABS_ZERO)
    wrap = False
    if closed and len(s_cross):
        at_start = np.any((s_cross <= tol) | (s_cross >= L - tol))
        s_cross = s_cross[(s_cross > tol) & (s_cross < L - tol)]
        wrap = bool(len(s_cross)) and not at_start
    piece = np.searchsorted(s_cross, s, side="left")
    if wrap:
        piece[piece == len(s_cross)] = 0
    return s_cross, piece, wrap


def _stretch_middles(piece, s, s_cross, wrap):
    """A representative vertex of each stretch: its middle one in the order along ``P``.

    Parameters
    ----------
    piece : (n,) int
        Each vertex's stretch (:func:`_stretches`).
    s : (n,) float
        Arc lengths of the vertices.
    s_cross : (c,) float
    wrap : bool
        As :func:`_stretches` returns them.

    Returns
    -------
    ids : (j,) int
        The stretches, sorted.
    rep : (j,) int
        Their representatives (the stretch that wraps past vertex 0 is ordered from its
        part after the last crossing; stretches are contiguous in that order except for
        rounding at a crossing, so the middle of its members is taken).
    """
    order = np.arange(len(piece))
    if wrap:
        tail = piece == 0
        after_last = tail & (s > s_cross[-1])
        order = np.concatenate([order[after_last], order[~after_last]])
    po = piece[order]
    ids, counts = np.unique(po, return_counts=True)
    starts = np.searchsorted(np.sort(po, kind="stable"), ids)
    members = order[np.argsort(po, kind="stable")]
    return ids, members[starts + counts // 2]


def _gap_side(P, Q, n, rep, closed):
    """Whether the normals at the vertices ``rep`` point into the gap (+1) or away (-1).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    n : (n, 2) float
        ``P``'s normals.
    rep : (j,) int
        The vertices tested.
    closed : bool

    Returns
    -------
    (j,) float
        Loops: inwards where the vertex is outside ``Q``, outwards where it is inside.
        Strokes: +1 where a short probe along the normal lies in the loop ``P`` then ``Q``
        reversed.
    """
    if closed:
        inward = 1.0 if signed_area(P) > 0 else -1.0
        inside_q = point_in_polygon(P[rep], Q)
        return np.where(inside_q, -inward, inward)
    loop = np.vstack([P, Q[-2:0:-1]])
    seg = segment_lengths(P, closed=False)
    h = np.minimum(np.concatenate([[seg[0]], seg]), np.concatenate([seg, [seg[-1]]]))
    probe = P[rep] + GAP_PROBE_REL * h[rep, None] * n[rep]
    return np.where(point_in_polygon(probe, loop), 1.0, -1.0)


@dataclass(frozen=True, eq=False)
class BallMap:
    """The ball-map between two curves, both ways, and its merged, ordered list of pairs.

    Attributes
    ----------
    P, Q : (n, 2), (m, 2) float
        The curves as used (``Q`` possibly reversed, see ``q_reversed``).
    closed : bool
        Loops or strokes.
    q_reversed : bool
        Whether ``Q`` was reversed to match ``P``'s orientation or start point.
    forward, backward : OneWay
        The map from ``P``'s vertices onto ``Q`` and from ``Q``'s vertices onto ``P``.
    p, q : (k, 2) float
        Corresponded pairs, ordered along both curves (the lacing).
    m : (k, 2) float
        Centres of the disks; ``|m - p| = |m - q| = r``.
    r : (k,) float
        Radii (0 where the curves cross or touch).
    normal_p, normal_q : (k, 2) float
        Unit normals of ``P`` at ``p`` and of ``Q`` at ``q``, each pointing into the gap
        (towards ``m``).
    s_p, s_q : (k,) float
        Arc-length parameters of ``p`` on ``P`` and of ``q`` on ``Q``, in ``[0, L)`` for
        loops (nondecreasing cyclically when the curves are b-compatible) and ``[0, L]`` for
        strokes.
    vertex_p, vertex_q : (k,) int
        Index of the vertex of ``P`` (of ``Q``) that ``p`` (``q``) is, or -1 if it lies inside
        an edge.  Every vertex of both curves appears in the lacing (unless its disk
        touches nothing; see :class:`Compatibility`), several times where the map fans out
        at a vertex; it is the source of one pair.
    source : (k,) int
        0 if the pair came from a sample of ``P``, 1 from a sample of ``Q``.
    length_p, length_q : float
        Lengths of the curves.
    """

    P: np.ndarray
    Q: np.ndarray
    closed: bool
    q_reversed: bool
    forward: OneWay
    backward: OneWay
    p: np.ndarray
    q: np.ndarray
    m: np.ndarray
    r: np.ndarray
    normal_p: np.ndarray
    normal_q: np.ndarray
    s_p: np.ndarray
    s_q: np.ndarray
    vertex_p: np.ndarray
    vertex_q: np.ndarray
    source: np.ndarray
    length_p: float
    length_q: float

    @property
    def pairs(self) -> np.ndarray:
        """(k, 2, 2) float: ``pairs[i] = (p_i, q_i)``."""
        return np.stack([self.p, self.q], axis=1)

    def swapped(self) -> "BallMap":
        """The same map seen from ``Q`` (``P`` and ``Q`` exchanged)."""
        return BallMap(P=self.Q, Q=self.P, closed=self.closed, q_reversed=self.q_reversed,
                       forward=self.backward, backward=self.forward, p=self.q, q=self.p, m=self.m,
                       r=self.r, normal_p=self.normal_q, normal_q=self.normal_p, s_p=self.s_q,
                       s_q=self.s_p, vertex_p=self.vertex_q, vertex_q=self.vertex_p,
                       source=1 - self.source, length_p=self.length_q, length_q=self.length_p)


def _arc_param(curve, closed, seg, u, cum):
    """Arc length of the point ``u`` along segment ``seg``, and the vertex it sits on (or -1);
    ``cum`` is the curve's :func:`~slicerecon.contours.curves.cumulative_length`."""
    n = len(curve)
    lens = np.diff(cum)
    segc = np.clip(seg, 0, len(lens) - 1)
    s = cum[segc] + u * lens[segc]
    snap = BALL_SNAP_U
    at0 = u <= snap
    at1 = u >= 1.0 - snap
    vert = np.full(len(seg), -1, dtype=np.intp)
    vert[at0] = segc[at0]
    vert[at1] = (segc[at1] + 1) % n if closed else segc[at1] + 1
    s = np.where(at0, cum[segc], s)
    s = np.where(at1, cum[(segc + 1)], s)
    if closed:
        s = np.where(vert == 0, 0.0, s)
        s = np.mod(s, cum[-1])
    return s, vert


def ball_map(P, Q, *, closed=True, names=("P", "Q")) -> BallMap:
    """Ball-map correspondence between two curves, both ways, laced into one ordered list.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with the same two end points, in the same units.  The
        vertices are the samples: pass densely, uniformly resampled smooth curves (on a
        polygon the map fans out at convex vertices and collapses at reflex ones, paper
        section 4).
    closed : bool or (bool, bool)
        Loops (default) or strokes; see :func:`prepare_pair`.
    names : (str, str)
        Names used in error messages.

    Returns
    -------
    BallMap
        Every vertex of ``P`` and of ``Q`` with its partner on the other curve, merged and
        ordered by arc length on ``P`` (ties ordered along ``Q``); a vertex of one curve that
        lands on a vertex of the other gives a single pair.

    Raises
    ------
    CurveError, CompatibilityError
        See :func:`prepare_pair`.

    Notes
    -----
    Paper section 4.1 (ball-map), appendix A.2 (exact tangency against edges, lacing).
    Orientation: loops are used as given if they turn the same way, else ``Q`` is reversed.
    The one-way maps (``forward``, ``backward``) are exact on the polygons: each disk touches
    the other curve at ``q`` and holds none of its points.  In the lacing, where the maps of
    a vertex of ``P`` and a vertex of ``Q`` cross by less than an edge (the polygon's medial
    axis branches at a convex corner of the gap, where a disk touches both edges there), the
    two pairs are replaced by the pair of the two vertices, with a disk centre on their
    bisector chosen symmetrically (see ``_join_crossed_vertices``).  The map is symmetric: ``ball_map(Q, P)`` holds
    the same pairs, swapped.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    >>> circle = np.column_stack([np.cos(t), np.sin(t)])
    >>> bm = ball_map(2 * circle, circle)
    >>> bool(np.allclose(bm.r, 0.5, atol=1e-3))
    True
    """
    P, Q, closed, rev = prepare_pair(P, Q, closed=closed, names=names)
    nP = gap_normals(P, Q, closed=closed)
    nQ = gap_normals(Q, P, closed=closed)
    fw = one_way(P, nP, Q, closed=closed)
    bw = one_way(Q, nQ, P, closed=closed)
    cumP = cumulative_length(P, closed=closed)
    cumQ = cumulative_length(Q, closed=closed)
    arrays = _merged_pairs(P, Q, nP, nQ, fw, bw, cumP, cumQ, closed)
    tie_key = _tie_key(arrays, closed, float(cumP[-1]), float(cumQ[-1]))
    arrays = _join_crossed_vertices(_laced(arrays, tie_key), P, Q, cumQ, closed, tie_key)
    return BallMap(P=P, Q=Q, closed=closed, q_reversed=rev, forward=fw, backward=bw,
                   length_p=float(cumP[-1]), length_q=float(cumQ[-1]), **arrays)


def _landings(ow, other, cum_other, closed):
    """Where the one-way map's touching points land on the other curve.

    Parameters
    ----------
    ow : OneWay
        The map onto ``other``.
    other : (m, 2) float
        The curve it maps onto.
    cum_other : (m + 1,) or (m,) float
        Its cumulative length.
    closed : bool

    Returns
    -------
    s : (n,) float
        Arc length of each touching point on ``other`` (:func:`_arc_param`).
    vertex : (n,) int
        The vertex of ``other`` it is, or -1.
    x : (n, 2) float
        The touching point, exactly that vertex where it is one.
    """
    s, vertex = _arc_param(other, closed, ow.seg, ow.u, cum_other)
    x = np.where((vertex >= 0)[:, None], other[np.maximum(vertex, 0)], ow.q)
    return s, vertex, x


def _unit_towards(m, x, fallback):
    """Unit vectors from ``x`` to ``m``, ``fallback`` where they (almost) coincide.

    Parameters
    ----------
    m, x, fallback : (k, 2) float

    Returns
    -------
    (k, 2) float
    """
    d = m - x
    nd = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, nd, out=fallback.copy(), where=nd > ABS_ZERO * 1e3)


def _one_way_pairs(ow, own, n_own, cum_own, landing, sel):
    """The pairs of the samples ``sel`` of a one-way map, seen from the curve mapped.

    Parameters
    ----------
    ow : OneWay
        The map from the vertices of ``own``.
    own : (n, 2) float
        The curve mapped.
    n_own : (n, 2) float
        Its gap normals.
    cum_own : (n + 1,) or (n,) float
        Its cumulative length.
    landing : tuple
        :func:`_landings` of ``ow``.
    sel : (n,) bool
        The samples kept.

    Returns
    -------
    dict of arrays
        The columns of :class:`BallMap` (``p``, ``q``, ``m``, ``r``, ``normal_p``,
        ``normal_q``, ``s_p``, ``s_q``, ``vertex_p``, ``vertex_q``) with ``own`` in the
        place of ``P``; the normal at the touching point points towards the disk's centre.
    """
    s_other, v_other, x_other = landing
    n = n_own[sel]
    return dict(p=own[sel], q=x_other[sel], m=ow.m[sel], r=ow.r[sel], normal_p=n,
                normal_q=_unit_towards(ow.m[sel], ow.q[sel], -n), s_p=cum_own[:len(own)][sel],
                s_q=s_other[sel], vertex_p=np.arange(len(own))[sel], vertex_q=v_other[sel])


_SWAP = dict(p="q", q="p", m="m", r="r", normal_p="normal_q", normal_q="normal_p", s_p="s_q",
             s_q="s_p", vertex_p="vertex_q", vertex_q="vertex_p")


def _merged_pairs(P, Q, nP, nQ, fw, bw, cumP, cumQ, closed):
    """The pairs of both one-way maps, those from ``P`` first, each once.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    nP, nQ : (n, 2), (m, 2) float
        Their gap normals.
    fw, bw : OneWay
        The maps ``P -> Q`` and ``Q -> P``.
    cumP, cumQ : float arrays
        Cumulative lengths.
    closed : bool

    Returns
    -------
    dict of arrays
        The columns of :class:`BallMap` and ``source``.  Samples whose disk touches nothing
        are left out, and so is the pair of a vertex of ``Q`` that lands on a vertex of ``P``
        whose own pair lands on it (the two are one pair).
    """
    landing_f = _landings(fw, Q, cumQ, closed)
    landing_b = _landings(bw, P, cumP, closed)
    okf = np.isfinite(fw.r)
    keep_b = np.isfinite(bw.r) & ~_same_vertex_pair(landing_f[1], landing_b[1], okf)
    f = _one_way_pairs(fw, P, nP, cumP, landing_f, okf)
    b = _one_way_pairs(bw, Q, nQ, cumQ, landing_b, keep_b)
    merged = {key: np.concatenate([f[key], b[_SWAP[key]]]) for key in f}
    merged["source"] = np.concatenate([np.zeros(okf.sum(), np.intp),
                                       np.ones(keep_b.sum(), np.intp)])
    return merged


def _same_vertex_pair(vQ_f, vP_b, okf):
    """The vertices of ``Q`` that land on a vertex of ``P`` whose own image is them.

    Parameters
    ----------
    vQ_f : (n,) int
        The vertex of ``Q`` each vertex of ``P`` lands on, or -1.
    vP_b : (m,) int
        The vertex of ``P`` each vertex of ``Q`` lands on, or -1.
    okf : (n,) bool
        The vertices of ``P`` whose disk touches ``Q``.

    Returns
    -------
    (m,) bool
    """
    dup = np.zeros(len(vP_b), dtype=bool)
    hit = okf & (vQ_f >= 0)
    back_of_hit = vP_b[vQ_f[hit]]
    dup[vQ_f[hit][back_of_hit == np.flatnonzero(hit)]] = True
    return dup


def _tie_key(arrays, closed, LP, LQ):
    """The key that orders pairs of equal ``s_p`` along ``Q``.

    Parameters
    ----------
    arrays : dict of arrays
        The merged pairs (:func:`_merged_pairs`).
    closed : bool
    LP, LQ : float
        The curves' lengths.

    Returns
    -------
    callable
        ``tie_key(s_p, s_q) -> (k,) float``: for loops the arc length on ``Q`` relative to
        the one that the pairs from ``P`` give by interpolation at ``s_p``, half a turn
        either way; for strokes ``s_q``.
    """
    fwd = arrays["source"] == 0
    if not (closed and fwd.sum() > 1):
        return lambda sp, sq: sq
    ref_s = arrays["s_p"][fwd]
    ref_q = np.unwrap(arrays["s_q"][fwd], period=LQ)

    def tie_key(sp, sq):
        g = np.interp(sp, np.concatenate([ref_s, [ref_s[0] + LP]]),
                      np.concatenate([ref_q, [ref_q[0] + LQ]]))
        return np.mod(sq - g + 0.5 * LQ, LQ)

    return tie_key


def _laced(A, tie_key):
    """The pairs ordered by ``s_p``, ties by ``tie_key`` (:func:`_tie_key`).

    Parameters
    ----------
    A : dict of (k, ...) arrays
    tie_key : callable

    Returns
    -------
    dict of (k, ...) arrays
    """
    order = np.lexsort((tie_key(A["s_p"], A["s_q"]), A["s_p"]))
    return {key: v[order] for key, v in A.items()}


def _join_crossed_vertices(A, P, Q, cumQ, closed, tie_key, passes=4):
    """Where the one-way maps of a vertex of P and a vertex of Q cross, pair the two vertices.

    At a vertex that is a convex corner of the gap the polygon's medial axis branches: a disk
    from the other curve touches both edges there, and the two one-way maps can cross by
    less than an edge.  Such a crossing (consecutive pairs, one from each curve, whose order
    along ``Q`` disagrees with their order along ``P``) is replaced by the pair of the two
    vertices; its disk centre is the midpoint of the centres of the disk tangent to ``P`` at
    its vertex through ``Q``'s and of the disk tangent to ``Q`` at its vertex through
    ``P``'s (both on the bisector of the two vertices).
    """
    hq = float(segment_lengths(Q, closed=closed).max())
    hp = float(segment_lengths(P, closed=closed).max())
    LP = float(cumulative_length(P, closed=closed)[-1])
    for _ in range(passes):
        if len(A["s_q"]) < 2:
            return A
        a, b = _crossed_vertex_pairs(A, closed, LP, float(cumQ[-1]), hp, hq)
        if not a.size:
            return A
        A = _laced(_pair_the_vertices(A, a, b, P, Q, cumQ), tie_key)
    return A


def _crossed_vertex_pairs(A, closed, LP, LQ, hp, hq):
    """Consecutive pairs of the lacing, one from each curve, that cross by less than an edge.

    Parameters
    ----------
    A : dict of (k, ...) arrays
        The laced pairs (``k >= 2``).
    closed : bool
    LP, LQ : float
        The curves' lengths.
    hp, hq : float
        Their longest edges.

    Returns
    -------
    a, b : (j,) int
        Of each crossing (none overlapping another), the pair from a vertex of ``P`` and
        the pair from a vertex of ``Q``.
    """
    sq = A["s_q"]
    k = len(sq)
    d = np.diff(np.concatenate([sq, sq[:1]])) if closed else np.diff(sq)
    if closed:
        d = np.mod(d + 0.5 * LQ, LQ) - 0.5 * LQ
    i0 = np.arange(len(d))
    i1 = (i0 + 1) % k
    src = A["source"]
    sp = A["s_p"]
    dp = np.diff(np.concatenate([sp, sp[:1] + (LP if closed else 0.0)]))[:len(d)]
    cand = (d < -MONOTONE_REL * LQ) & (d > -hq) & (dp <= hp) & (src[i0] != src[i1])
    # keep non-overlapping inversions
    ks = np.flatnonzero(cand)
    ks = ks[np.concatenate([[True], np.diff(ks) > 1])] if ks.size > 1 else ks
    a = np.where(src[ks] == 0, ks, i1[ks])       # the pair from a vertex of P
    b = np.where(src[ks] == 0, i1[ks], ks)       # the pair from a vertex of Q
    return a, b


def _vertex_pair_disks(p, q, npv, nqv):
    """Disks through two vertices ``p`` and ``q``, centred on their bisector.

    Parameters
    ----------
    p, q : (j, 2) float
        Vertices of ``P`` and of ``Q``.
    npv, nqv : (j, 2) float
        Their normals into the gap.

    Returns
    -------
    m : (j, 2) float
        The midpoint of the centres of the disk tangent to ``P`` at ``p`` through ``q`` and
        of the disk tangent to ``Q`` at ``q`` through ``p`` (it keeps ``|m - p| = |m - q|``
        and does not depend on which curve is called ``P``); the midpoint of ``pq`` where
        either vertex is behind the other's normal.
    r : (j,) float
        ``|m - p|``.
    """
    dvec = q - p
    dd = np.einsum("ij,ij->i", dvec, dvec)
    dp = np.einsum("ij,ij->i", dvec, npv)
    dq = -np.einsum("ij,ij->i", dvec, nqv)
    ok = (dp > 0) & (dq > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rp = dd / (2 * np.where(ok, dp, 1.0))
        rq = dd / (2 * np.where(ok, dq, 1.0))
    mm = np.where(ok[:, None], 0.5 * (p + rp[:, None] * npv + q + rq[:, None] * nqv), 0.5 * (p + q))
    return mm, np.linalg.norm(mm - p, axis=1)


def _pair_the_vertices(A, a, b, P, Q, cumQ):
    """The lacing with each crossing ``(a, b)`` replaced by the pair of its two vertices.

    Parameters
    ----------
    A : dict of (k, ...) arrays
        The laced pairs; the rows ``a`` are overwritten.
    a, b : (j,) int
        The crossings (:func:`_crossed_vertex_pairs`).
    P, Q : (n, 2), (m, 2) float
    cumQ : float array
        ``Q``'s cumulative length.

    Returns
    -------
    dict of (k - j, ...) arrays
        The pair ``a`` now joins its vertex of ``P`` to ``b``'s vertex of ``Q``, with the
        disk of :func:`_vertex_pair_disks`; the pairs ``b`` are gone.
    """
    vj = A["vertex_q"][b]
    q = Q[vj]
    mm, rr = _vertex_pair_disks(P[A["vertex_p"][a]], q, A["normal_p"][a], A["normal_q"][b])
    A["q"][a] = q
    A["m"][a] = mm
    A["r"][a] = rr
    A["normal_q"][a] = A["normal_q"][b]
    A["s_q"][a] = cumQ[vj]
    A["vertex_q"][a] = vj
    keep = np.ones(len(A["s_q"]), dtype=bool)
    keep[b] = False
    return {key: v[keep] for key, v in A.items()}
