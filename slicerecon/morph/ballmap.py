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
    if isinstance(closed, (tuple, list)):
        cp, cq = (bool(c) for c in closed)
        if cp != cq:
            loop, stroke = (names[0], names[1]) if cp else (names[1], names[0])
            raise CompatibilityError(f"{loop} is a loop but {stroke} is a stroke; a b-morph pairs "
                                     "two loops or two strokes")
        closed = cp
    closed = bool(closed)
    P = _validate(P, names[0], closed)
    Q = _validate(Q, names[1], closed)
    reversed_ = False
    if closed:
        if np.sign(signed_area(P)) != np.sign(signed_area(Q)):
            Q = Q[::-1].copy()
            reversed_ = True
    else:
        h = min(segment_lengths(P, closed=False).mean(), segment_lengths(Q, closed=False).mean())
        tol = OVERLAP_REL * h
        same = max(np.linalg.norm(P[0] - Q[0]), np.linalg.norm(P[-1] - Q[-1]))
        swap = max(np.linalg.norm(P[0] - Q[-1]), np.linalg.norm(P[-1] - Q[0]))
        if swap < same:
            Q = Q[::-1].copy()
            reversed_ = True
            same = swap
        if same > tol:
            raise CompatibilityError(
                f"strokes {names[0]} and {names[1]} must share both end points; they are "
                f"{same:.6g} apart (tolerance {tol:.3g})")
        Q[0], Q[-1] = P[0], P[-1]
    return P, Q, closed, reversed_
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
    import shapely

    ring = np.vstack([P, P[:1]]) if closed else P
    line_p = shapely.LineString(ring)
    line_q = shapely.LineString(np.vstack([Q, Q[:1]]) if closed else Q)
    pts = shapely.get_coordinates(shapely.intersection(line_p, line_q))
    s_cross = np.sort(shapely.line_locate_point(line_p, shapely.points(pts))) if len(pts) else np.zeros(0)
    cum = cumulative_length(P, closed=closed)
    s = cum[:len(P)]
    tol = REL_LENGTH * max(float(s[-1]), ABS_ZERO)
    wrap = False
    if closed and len(s_cross):
        total = float(cum[-1])
        at_start = np.any((s_cross <= tol) | (s_cross >= total - tol))
        s_cross = s_cross[(s_cross > tol) & (s_cross < total - tol)]
        # the stretch that wraps past vertex 0 is one stretch, unless a crossing is there
        wrap = bool(len(s_cross)) and not at_start
    piece = np.searchsorted(s_cross, s, side="left")
    if wrap:
        piece[piece == len(s_cross)] = 0
    # representative of each stretch: its middle vertex in the order along P (the stretch
    # that wraps past vertex 0 is ordered from its part after the last crossing)
    nP = len(P)
    order = np.arange(nP)
    if wrap:
        tail = piece == 0
        order = np.concatenate([order[tail & (s > s_cross[-1])], order[~(tail & (s > s_cross[-1]))]])
    po = piece[order]
    ids, first, counts = np.unique(po, return_index=True, return_counts=True)
    # stretches are contiguous in `order` except for rounding at a crossing: take the middle
    # of each stretch's members
    starts = np.searchsorted(np.sort(po, kind="stable"), ids)
    members = order[np.argsort(po, kind="stable")]
    rep = members[starts + counts // 2]
    if closed:
        inward = 1.0 if signed_area(P) > 0 else -1.0
        inside_q = point_in_polygon(P[rep], Q)
        sign_rep = np.where(inside_q, -inward, inward)
    else:
        loop = np.vstack([P, Q[-2:0:-1]])
        seg = segment_lengths(P, closed=False)
        h = np.minimum(np.concatenate([[seg[0]], seg]), np.concatenate([seg, [seg[-1]]]))
        probe = P[rep] + GAP_PROBE_REL * h[rep, None] * n[rep]
        sign_rep = np.where(point_in_polygon(probe, loop), 1.0, -1.0)
    sign = sign_rep[np.searchsorted(ids, piece)]
    return n * sign[:, None]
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
    LP, LQ = float(cumP[-1]), float(cumQ[-1])
    iP = np.arange(len(P))
    iQ = np.arange(len(Q))
    okf = np.isfinite(fw.r)
    okb = np.isfinite(bw.r)
    sQ_f, vQ_f = _arc_param(Q, closed, fw.seg, fw.u, cumQ)
    sP_b, vP_b = _arc_param(P, closed, bw.seg, bw.u, cumP)
    sP_f = cumP[:len(P)]
    sQ_b = cumQ[:len(Q)]
    # a P vertex that lands on a Q vertex whose own image is that P vertex: one pair
    dup = np.zeros(len(Q), dtype=bool)
    hit = okf & (vQ_f >= 0)
    back_of_hit = vP_b[vQ_f[hit]]
    dup[vQ_f[hit][back_of_hit == iP[hit]]] = True
    keep_b = okb & ~dup
    s_p = np.concatenate([sP_f[okf], sP_b[keep_b]])
    s_q = np.concatenate([sQ_f[okf], sQ_b[keep_b]])
    vert_p = np.concatenate([iP[okf], vP_b[keep_b]])
    vert_q = np.concatenate([vQ_f[okf], iQ[keep_b]])
    source = np.concatenate([np.zeros(okf.sum(), np.intp), np.ones(keep_b.sum(), np.intp)])
    # a touching point at a segment's end is that vertex, exactly
    fq = np.where((vQ_f >= 0)[:, None], Q[np.maximum(vQ_f, 0)], fw.q)
    bq = np.where((vP_b >= 0)[:, None], P[np.maximum(vP_b, 0)], bw.q)
    p = np.concatenate([P[okf], bq[keep_b]])
    q = np.concatenate([fq[okf], Q[keep_b]])
    m = np.concatenate([fw.m[okf], bw.m[keep_b]])
    r = np.concatenate([fw.r[okf], bw.r[keep_b]])
    # normals of P at p and of Q at q, both towards m
    n_p_own = nP[okf]
    n_q_own = nQ[keep_b]

    def towards(m_, x_, fallback):
        d = m_ - x_
        nd = np.linalg.norm(d, axis=1, keepdims=True)
        return np.divide(d, nd, out=fallback.copy(), where=nd > ABS_ZERO * 1e3)

    normal_p = np.concatenate([n_p_own, towards(bw.m[keep_b], bw.q[keep_b], -n_q_own)])
    normal_q = np.concatenate([towards(fw.m[okf], fw.q[okf], -n_p_own), n_q_own])
    # lacing order: by s_p, ties along Q
    if closed and okf.sum() > 1:
        ref_s = sP_f[okf]
        ref_q = np.unwrap(sQ_f[okf], period=LQ)

        def tie_key(sp, sq):
            g = np.interp(sp, np.concatenate([ref_s, [ref_s[0] + LP]]),
                          np.concatenate([ref_q, [ref_q[0] + LQ]]))
            return np.mod(sq - g + 0.5 * LQ, LQ)
    else:
        def tie_key(sp, sq):
            return sq
    arrays = dict(p=p, q=q, m=m, r=r, normal_p=normal_p, normal_q=normal_q, s_p=s_p, s_q=s_q,
                  vertex_p=vert_p, vertex_q=vert_q, source=source)
    order = np.lexsort((tie_key(s_p, s_q), s_p))
    arrays = {k: v[order] for k, v in arrays.items()}
    arrays = _join_crossed_vertices(arrays, P, Q, nP, nQ, cumQ, closed, LP, LQ, tie_key)
    return BallMap(P=P, Q=Q, closed=closed, q_reversed=rev, forward=fw, backward=bw,
                   length_p=LP, length_q=LQ, **arrays)
def _join_crossed_vertices(A, P, Q, nP, nQ, cumQ, closed, LP, LQ, tie_key, passes=4):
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
    for _ in range(passes):
        sq = A["s_q"]
        k = len(sq)
        if k < 2:
            return A
        d = np.diff(np.concatenate([sq, sq[:1]])) if closed else np.diff(sq)
        if closed:
            d = np.mod(d + 0.5 * LQ, LQ) - 0.5 * LQ
        i0 = np.arange(len(d))
        i1 = (i0 + 1) % k
        src = A["source"]
        sp = A["s_p"]
        dp = np.diff(np.concatenate([sp, sp[:1] + (LP if closed else 0.0)]))[:len(d)]
        cand = (d < -MONOTONE_REL * LQ) & (d > -hq) & (dp <= hp) & (src[i0] != src[i1])
        if not cand.any():
            return A
        # keep non-overlapping inversions
        ks = np.flatnonzero(cand)
        ks = ks[np.concatenate([[True], np.diff(ks) > 1])] if ks.size > 1 else ks
        a = np.where(src[ks] == 0, ks, i1[ks])       # the pair from a vertex of P
        b = np.where(src[ks] == 0, i1[ks], ks)       # the pair from a vertex of Q
        vi = A["vertex_p"][a]
        vj = A["vertex_q"][b]
        p = P[vi]
        q = Q[vj]
        npv = A["normal_p"][a]
        nqv = A["normal_q"][b]
        dvec = q - p
        dd = np.einsum("ij,ij->i", dvec, dvec)
        # centres on the bisector of pq: of the disk tangent to P at p through q, and of the
        # disk tangent to Q at q through p; their midpoint keeps |m - p| = |m - q| and does
        # not depend on which curve is called P
        dp = np.einsum("ij,ij->i", dvec, npv)
        dq = -np.einsum("ij,ij->i", dvec, nqv)
        ok = (dp > 0) & (dq > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            rp = dd / (2 * np.where(ok, dp, 1.0))
            rq = dd / (2 * np.where(ok, dq, 1.0))
        mm = np.where(ok[:, None], 0.5 * (p + rp[:, None] * npv + q + rq[:, None] * nqv), 0.5 * (p + q))
        rr = np.linalg.norm(mm - p, axis=1)
        A["q"][a] = q
        A["m"][a] = mm
        A["r"][a] = rr
        A["normal_q"][a] = A["normal_q"][b]
        A["s_q"][a] = cumQ[vj]
        A["vertex_q"][a] = vj
        keep = np.ones(k, dtype=bool)
        keep[b] = False
        A = {key: v[keep] for key, v in A.items()}
        order = np.lexsort((tie_key(A["s_p"], A["s_q"]), A["s_p"]))
        A = {key: v[order] for key, v in A.items()}
    return A
