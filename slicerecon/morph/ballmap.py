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

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..contours.curves import (as_curve, cumulative_length, normals, point_in_polygon, roll_rows,
                     segment_lengths, signed_area)
from ..errors import CompatibilityError, CurveError
from ..tolerances import (ABS_ZERO, BALL_EMPTY_REL, BALL_REACH_REL, BALL_SHRINK_REL, BALL_SNAP_U,
                         DISK_RADIUS_CAP, GAP_PROBE_REL, MONOTONE_REL, OVERLAP_REL, REL_LENGTH)

__all__ = [
    "BallMap",
    "RepairedLacing",
    "repair_lacing",
    "OneWay",
    "CapsuleTree",
    "Failure",
    "Compatibility",
    "StaticStretch",
    "StrokePiece",
    "Overlaps",
    "prepare_pair",
    "gap_normals",
    "disk_radius_to_segments",
    "one_way",
    "ball_map",
    "check_compatibility",
    "split_at_overlaps",
]


# --------------------------------------------------------------------------------------------
# validation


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


# --------------------------------------------------------------------------------------------
# normals into the gap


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


# --------------------------------------------------------------------------------------------
# the exact kernel


def _radius_through(dd, dn):
    """Radius of the disk tangent to a curve at ``p`` (inner normal ``N``) whose circle
    passes through a point ``x``, from ``dd = |x - p|^2`` and ``dn = (x - p) . N``:
    ``dd / (2 dn)`` where ``x`` is in front (``dn > 0``), at most ``DISK_RADIUS_CAP``, and
    ``inf`` where it is not."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.where(dn > 0, np.minimum(dd / (2.0 * dn), DISK_RADIUS_CAP), np.inf)


def disk_radius_to_segments(p, N, a, b):
    """Smallest disk tangent at ``p`` along ``N`` that touches each segment ``[a, b]``.

    Parameters
    ----------
    p, N : (..., 2) float
        Points and unit normals; broadcast against ``a`` and ``b``.
    a, b : (..., 2) float
        Segment end points.

    Returns
    -------
    r : (...) float
        Radius of the first disk ``|x - (p + r N)| <= r`` to touch the segment (``inf`` when
        none does, ``0`` when ``p`` lies on the segment).  Either the disk tangent to the
        segment's line, ``r = d / (1 - N . n)`` with ``d`` the distance from ``p`` to the line
        and ``n`` its unit normal on ``p``'s side, when that tangency falls on the segment, or
        the smaller of ``r(a)``, ``r(b)`` (paper, appendix A.2 and figure 17, centre).
    x : (..., 2) float
        The touching point.
    u : (...) float
        Its parameter on the segment, ``x = a + u (b - a)``, in ``[0, 1]``.
    """
    p = np.asarray(p, float)
    N = np.asarray(N, float)
    e = b - a
    ee = np.einsum("...i,...i->...", e, e)

    def r_point(x):
        d = x - p
        dd = np.einsum("...i,...i->...", d, d)
        dn = np.einsum("...i,...i->...", d, N)
        r = _radius_through(dd, dn)
        return np.where(dd <= ABS_ZERO * ABS_ZERO, 0.0, r)

    ra, rb = r_point(a), r_point(b)
    r = np.where(ra <= rb, ra, rb)
    u = np.where(ra <= rb, 0.0, 1.0)
    # tangency with the supporting line
    len_e = np.sqrt(ee)
    ok_e = len_e > ABS_ZERO
    safe = np.where(ok_e, len_e, 1.0)
    nl = np.stack([-e[..., 1], e[..., 0]], axis=-1) / safe[..., None]
    d0 = np.einsum("...i,...i->...", p - a, nl)
    sgn = np.where(d0 < 0, -1.0, 1.0)
    nl = nl * sgn[..., None]
    d0 = d0 * sgn
    k = np.einsum("...i,...i->...", nl, N)
    den = 1.0 - k
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rl = np.where(den > ABS_ZERO, np.minimum(d0 / den, DISK_RADIUS_CAP), np.inf)
    rl_f = np.where(np.isfinite(rl), rl, 0.0)
    xl = p + rl_f[..., None] * (N - nl)
    ul = np.einsum("...i,...i->...", xl - a, e) / np.where(ok_e, ee, 1.0)
    take = ok_e & np.isfinite(rl) & (ul >= 0.0) & (ul <= 1.0) & (rl < r)
    r = np.where(take, rl, r)
    u = np.where(take, ul, u)
    x = a + u[..., None] * e
    return r, x, u


@dataclass(frozen=True, eq=False)
class OneWay:
    """Ball-map from the vertices of one curve to another (see :func:`one_way`)."""

    p: np.ndarray       #: (n, 2) samples
    normal: np.ndarray  #: (n, 2) unit normals into the gap
    r: np.ndarray       #: (n,) disk radii (inf where no disk touches)
    m: np.ndarray       #: (n, 2) disk centres
    q: np.ndarray       #: (n, 2) touching points on the other curve
    seg: np.ndarray     #: (n,) index of the other curve's segment holding q (-1 if none)
    u: np.ndarray       #: (n,) parameter of q on that segment
    iterations: int     #: shrinking-ball iterations used
    #: the capsule hierarchy of the other curve's segments that the map was found with
    #: (:func:`check_compatibility` reuses it for the map the other way)
    ctree: "CapsuleTree | None" = field(default=None, repr=False)


def _segments(Q: np.ndarray, closed: bool):
    a = Q if closed else Q[:-1]
    b = roll_rows(Q, -1) if closed else Q[1:]
    return a, b


#: Densely sampled curves are first mapped at every COARSE-th sample, to guess the rest.
_COARSE = 8

#: Samples times segments up to which :func:`one_way` tests every sample against every
#: segment (:func:`_one_way_all`) instead of using the trees: on small curves the trees'
#: many small steps cost more than the whole table (two loops of 40 vertices: 0.6 ms
#: against 2.1 ms per map; of 80, 1.5 against 2.1; of 160, 6.1 against 2.8).
_ALL_PAIRS = 6400


def _first_radius(p, N, Q, tree, diam, r_of_all, idx):
    """Upper bounds r(x) for samples without a guess: the nearest vertices, a far probe along
    N, and as a last resort every vertex."""
    nq = len(Q)
    kk = min(2, nq)
    _, j_near = tree.query(p, k=kk)
    j_near = j_near.reshape(len(p), kk)
    r = np.full(len(p), np.inf)
    for c in range(kk):
        r = np.minimum(r, r_of_all(Q[j_near[:, c]], idx))
    far = np.flatnonzero(~np.isfinite(r))
    if far.size:
        # a KD-tree query far from the data is slow, hence only for these samples
        _, j0 = tree.query(p[far] + (1e3 * diam) * N[far])
        r[far] = r_of_all(Q[j0], idx[far])
    miss = np.flatnonzero(~np.isfinite(r))
    for s in range(0, miss.size, 256):  # no vertex in front of the far probe (rare)
        sel = miss[s:s + 256]
        d = Q[None, :, :] - p[sel, None, :]
        dd = np.einsum("kij,kij->ki", d, d)
        dn = np.einsum("kij,kj->ki", d, N[sel])
        rr = _radius_through(dd, dn)
        r[sel] = rr.min(axis=1)
    return r


def _shrink(p, N, Q, tree, r, active, r_of, max_iter):
    """Shrinking-ball iteration on the vertices of Q (Ma, Bae and Choi 2012), in place on
    ``r[active]``: ends at the exact minimum of r(x) over the vertices."""
    active = active[np.isfinite(r[active]) & (r[active] > 0)]
    it = 0
    while active.size and it < max_iter:
        it += 1
        m = p[active] + r[active, None] * N[active]
        d, j = tree.query(m)
        inside = d < r[active] * (1.0 - BALL_SHRINK_REL)
        if not inside.any():
            break
        idx = active[inside]
        rn = r_of(Q[j[inside]], idx)
        shrink = rn < r[idx]
        r[idx[shrink]] = rn[shrink]
        active = idx[shrink]
    return it


def _point_segment_distance(x, a, b):
    e = b - a
    ee = np.einsum("...i,...i->...", e, e)
    u = np.clip(np.einsum("...i,...i->...", x - a, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
    d = x - a - u[..., None] * e
    return np.sqrt(np.einsum("...i,...i->...", d, d))


class CapsuleTree:
    """A hierarchy of capsules along a polyline, for exact disk-against-segments queries.

    Level 0 holds the segments themselves; the node ``i`` of level ``l + 1`` covers nodes
    ``2i`` and ``2i + 1`` of level ``l``: a capsule around the chord from the first vertex of
    its segments to the last, wide enough to hold its children's capsules.  The capsules
    follow the curve, so near a touching point only the few nodes holding it reach into a
    disk (a KD-tree's axis-aligned boxes there reach into it along a stretch of the curve
    that grows with the disk's radius over the sample spacing).

    Parameters
    ----------
    Q : (n, 2) float
        The polyline.
    closed : bool
        Whether its last vertex joins its first.
    """

    def __init__(self, Q: np.ndarray, *, closed: bool):
        a, b = _segments(Q, closed)
        self.curve, self.closed = Q, bool(closed)
        self.a, self.b = a, b
        # the chords of every level first (node i of a level joins the first vertex of
        # child 2i to the last of child 2i + 1), then the distances of all children's end
        # points to their parent's chord in one call, then the radii level by level
        chords, kids = [(a, b)], []
        while len(chords[-1][0]) > 1:
            ca, cb = chords[-1]
            first = np.arange(0, len(ca), 2)
            last = np.minimum(first + 1, len(ca) - 1)
            kids.append((first, last))
            chords.append((ca[first], cb[last]))
        ends, As, Bs = [], [], []
        for (ca, cb), (A, B), (first, last) in zip(chords, chords[1:], kids):
            ends += [ca[first], cb[first], ca[last], cb[last]]
            As += [A] * 4
            Bs += [B] * 4
        d_all = (_point_segment_distance(np.concatenate(ends), np.concatenate(As),
                                         np.concatenate(Bs)) if kids else np.zeros(0))
        rads, pos = [np.zeros(len(a))], 0
        for first, last in kids:
            h = len(first)
            d = d_all[pos:pos + 4 * h].reshape(4, h)
            pos += 4 * h
            cr = rads[-1]
            rad = np.maximum(np.maximum(d[0], d[1]) + cr[first], 0.0)
            rad = np.maximum(rad, np.maximum(d[2], d[3]) + cr[last])
            rads.append(rad * (1 + 1e-12))
        # per level, root first, as columns: chord start (x, y), chord vector (x, y),
        # 1 / |chord|^2, radius; all levels computed together, each a slice
        A = np.concatenate([c[0] for c in chords[::-1]])
        e = np.concatenate([c[1] for c in chords[::-1]]) - A
        ee = np.einsum("ij,ij->i", e, e)
        inv = np.divide(1.0, ee, out=np.zeros_like(ee), where=ee > 0)
        ax, ay = A[:, 0].copy(), A[:, 1].copy()
        ex, ey = e[:, 0].copy(), e[:, 1].copy()
        self.levels = []
        pos = 0
        for (ca, _), rad in zip(chords[::-1], rads[::-1]):
            sl = slice(pos, pos + len(ca))
            pos += len(ca)
            self.levels.append((ax[sl], ay[sl], ex[sl], ey[sl], inv[sl], rad))

    def segments_reaching(self, m: np.ndarray, r: np.ndarray, idx: np.ndarray):
        """Pairs (sample, segment) whose segment comes within ``r`` of the centre ``m``.

        Parameters
        ----------
        m : (k, 2) float
            Disk centres.
        r : (k,) float
            Radii.
        idx : (j,) int
            The samples to query.

        Returns
        -------
        sample, segment : (h,) int
            Every segment that reaches into a disk, and possibly a few that come within a
            relative ``BALL_REACH_REL`` of it.
        """
        samp = np.asarray(idx, dtype=np.intp)
        node = np.zeros(len(samp), dtype=np.intp)
        mx, my = m[:, 0], m[:, 1]
        reach = r + r * BALL_REACH_REL + ABS_ZERO
        for li, (ax, ay, ex, ey, inv, rad) in enumerate(self.levels):
            if li:
                # children of the nodes kept at the level above
                c1 = 2 * node + 1
                has1 = c1 < len(ax)
                samp = np.concatenate([samp, samp[has1]])
                node = np.concatenate([2 * node, c1[has1]])
            dx = mx[samp] - ax[node]
            dy = my[samp] - ay[node]
            u = np.clip((dx * ex[node] + dy * ey[node]) * inv[node], 0.0, 1.0)
            dx -= u * ex[node]
            dy -= u * ey[node]
            lim = reach[samp] + rad[node]
            keep = dx * dx + dy * dy <= lim * lim
            samp, node = samp[keep], node[keep]
        return samp, node


def _refine(p, N, r, todo, best, ctree: CapsuleTree):
    """Exact minimum of the disk radius over the segments of Q that reach into the disk of
    radius ``r`` at ``p + r N`` (the disks are nested, so the smallest disk touching Q
    touches one of them).  Fills ``best`` for ``todo``."""
    best_r, best_x, best_s, best_u = best
    if not todo.size:
        return
    rf = np.where(np.isfinite(r), r, 0.0)
    m = p + rf[:, None] * N
    samp, seg = ctree.segments_reaching(m, rf, todo)
    rr, xx, uu = disk_radius_to_segments(p[samp], N[samp], ctree.a[seg], ctree.b[seg])
    order = np.lexsort((rr, samp))
    samp, seg, rr, xx, uu = samp[order], seg[order], rr[order], xx[order], uu[order]
    first = np.concatenate([[True], samp[1:] != samp[:-1]]) if samp.size else np.zeros(0, bool)
    s0 = samp[first]
    best_r[s0] = rr[first]
    best_x[s0] = xx[first]
    best_s[s0] = seg[first]
    best_u[s0] = uu[first]


def one_way(p, normal, Q, *, closed=True, tree: cKDTree | None = None,
            ctree: CapsuleTree | None = None, max_iter: int = 500) -> OneWay:
    """Ball-map of samples ``p`` (with their gap normals) onto the polyline ``Q``.

    Parameters
    ----------
    p : (k, 2) float
        Samples (usually the vertices of ``P``).
    normal : (k, 2) float
        Unit normals at ``p`` pointing into the gap (:func:`gap_normals`).
    Q : (n, 2) float
        The other curve.
    closed : bool
        Whether ``Q`` is a loop.
    tree : cKDTree, optional
        A KD-tree of ``Q``'s vertices, if one is at hand.
    ctree : CapsuleTree, optional
        The capsule hierarchy of ``Q``'s segments, if one is at hand.

    Returns
    -------
    OneWay
        ``r``, ``m = p + r N``, the touching point ``q``, and its segment ``seg`` and
        parameter ``u`` on ``Q``; exact against ``Q``'s segments up to round-off.

    Notes
    -----
    Cost: ``O(log n)`` capsule tests per sample (a node or two per level near the touching
    point), the closed form on the few segments within reach, and the same again for the
    coarse levels (an eighth as many samples each); KD-tree queries and shrinking-ball
    iterations only for samples without a guess.  Loops run over levels and iterations,
    never over samples.
    """
    p = np.asarray(p, float)
    N = np.asarray(normal, float)
    Q = np.asarray(Q, float)
    nq = len(Q)
    if len(p) * nq <= _ALL_PAIRS:
        return _one_way_all(p, N, Q, closed, ctree)
    if tree is None:
        tree = cKDTree(Q, balanced_tree=False, compact_nodes=False)
    k = len(p)
    lo = np.minimum(p.min(axis=0), Q.min(axis=0))
    hi = np.maximum(p.max(axis=0), Q.max(axis=0))
    diam = float(np.linalg.norm(hi - lo))

    def r_of(x, idx):
        d = x - p[idx]
        dd = np.einsum("ij,ij->i", d, d)
        dn = np.einsum("ij,ij->i", d, N[idx])
        r = _radius_through(dd, dn)
        return np.where(dd <= ABS_ZERO * ABS_ZERO, 0.0, r)

    # step 0: a first disk through some vertex in front of p: any vertex x with
    # N.(x - p) > 0 gives a valid upper bound r(x).  Densely sampled curves get their guess
    # from the map of every COARSE-th sample (its touching vertex, interpolated along the
    # samples), which is usually within a vertex or two of the answer.
    everyone = np.arange(k)
    r = np.full(k, np.inf)
    if k >= 4 * _COARSE and nq >= 8:
        sub = np.arange(0, k, _COARSE)
        if ctree is None:
            ctree = CapsuleTree(Q, closed=closed)
        cw = one_way(p[sub], N[sub], Q, closed=closed, tree=tree, ctree=ctree, max_iter=max_iter)
        okc = np.isfinite(cw.r)
        if okc.sum() >= 2:
            jc = (cw.seg + np.round(cw.u).astype(np.intp))[okc].astype(float)
            if closed:
                jc = np.unwrap(jc, period=nq)
            guess = np.round(np.interp(everyone, sub[okc], jc)).astype(np.intp)
            for off in (-2, -1, 0, 1, 2):
                j = guess + off
                j = np.mod(j, nq) if closed else np.clip(j, 0, nq - 1)
                r = np.minimum(r, r_of(Q[j], everyone))
    nofit = np.flatnonzero(~np.isfinite(r))
    if nofit.size:
        r[nofit] = _first_radius(p[nofit], N[nofit], Q, tree, diam, r_of, nofit)
    # p on a vertex of Q: r = 0 at once
    d_self, _ = tree.query(p, distance_upper_bound=ABS_ZERO * max(1.0, diam))
    r = np.where(np.isfinite(d_self), 0.0, r)
    # steps 1 and 2: exact minimum over the segments that reach into the disk (found with the
    # capsule hierarchy); samples that had no guess first shrink their disk on the vertices
    it = _shrink(p, N, Q, tree, r, nofit, r_of, max_iter) if nofit.size else 0
    if ctree is None:
        ctree = CapsuleTree(Q, closed=closed)
    best = (np.full(k, np.inf), np.zeros((k, 2)), np.full(k, -1, dtype=np.intp), np.zeros(k))
    _refine(p, N, r, np.flatnonzero(np.isfinite(r)), best, ctree)
    best_r, best_x, best_s, best_u = best
    # the vertex found in step 1 is an end point of the segments examined, so best_r <= r
    zero = best_r <= 0.0
    best_r[zero] = 0.0
    m = p + np.where(np.isfinite(best_r), best_r, 0.0)[:, None] * N
    q = np.where(np.isfinite(best_r)[:, None], best_x, np.nan)
    return OneWay(p=p, normal=N, r=best_r, m=m, q=q, seg=best_s, u=best_u, iterations=it,
                  ctree=ctree)


def _one_way_all(p, N, Q, closed, ctree=None) -> OneWay:
    """:func:`one_way` by the closed form of every sample against every segment of ``Q``
    (the same minimum, exact on the segments; of equal radii the first segment)."""
    a, b = _segments(Q, closed)
    k = len(p)
    if not len(a):
        r = np.full(k, np.inf)
        return OneWay(p=p, normal=N, r=r, m=p.copy(), q=np.full((k, 2), np.nan),
                      seg=np.full(k, -1, dtype=np.intp), u=np.zeros(k), iterations=0, ctree=ctree)
    rr, xx, uu = disk_radius_to_segments(p[:, None, :], N[:, None, :], a[None], b[None])
    j = np.argmin(rr, axis=1)
    i = np.arange(k)
    r = rr[i, j]
    found = np.isfinite(r)
    r = np.where(r <= 0.0, 0.0, r)
    m = p + np.where(found, r, 0.0)[:, None] * N
    q = np.where(found[:, None], xx[i, j], np.nan)
    seg = np.where(found, j, -1).astype(np.intp)
    u = np.where(found, uu[i, j], 0.0)
    return OneWay(p=p, normal=N, r=r, m=m, q=q, seg=seg, u=u, iterations=0, ctree=ctree)


# --------------------------------------------------------------------------------------------
# the two-way map and its lacing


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


# --------------------------------------------------------------------------------------------
# b-compatibility verdict


@dataclass(frozen=True)
class Failure:
    """One place where b-compatibility fails.

    Attributes
    ----------
    curve : str
        ``"P"`` or ``"Q"``.
    start, end : float
        Arc-length interval on that curve (for a loop ``end < start`` means it wraps).
    reason : str
        ``"not monotone"``, ``"not onto"`` or ``"disk not empty"``.
    """

    curve: str
    start: float
    end: float
    reason: str

    def __str__(self):
        return f"{self.curve} [{self.start:.6g}, {self.end:.6g}]: {self.reason}"


@dataclass(frozen=True, eq=False)
class Compatibility:
    """Verdict of :func:`check_compatibility`.

    Attributes
    ----------
    ok : bool
        True when no failure was found.
    failures : list of Failure
        Where and why b-compatibility fails, as arc-length intervals on ``P`` and ``Q``.
    ball_map : BallMap
        The map the verdict was made on.
    """

    ok: bool
    failures: list = field(default_factory=list)
    ball_map: BallMap | None = None

    def __bool__(self):
        return self.ok

    def summary(self) -> str:
        """One line: ``b-compatible`` or the failures."""
        if self.ok:
            return "b-compatible"
        groups: dict = {}
        for f in self.failures:
            groups.setdefault((f.reason, f.curve), []).append(f)
        parts = []
        for (reason, curve), fs in groups.items():
            f = fs[0]
            more = f" (and {len(fs) - 1} more)" if len(fs) > 1 else ""
            parts.append(f"{reason} on {curve} at [{f.start:.6g}, {f.end:.6g}]{more}")
        return "not b-compatible: " + "; ".join(parts)


def _runs(mask: np.ndarray, cyclic: bool):
    """Start and end indices (inclusive) of runs of True."""
    if not mask.any():
        return []
    if mask.all():
        return [(0, len(mask) - 1)]
    d = np.diff(mask.astype(np.int8))
    starts = list(np.flatnonzero(d == 1) + 1)
    ends = list(np.flatnonzero(d == -1))
    if mask[0]:
        starts.insert(0, 0)
    if mask[-1]:
        ends.append(len(mask) - 1)
    runs = list(zip(starts, ends))
    if cyclic and len(runs) > 1 and mask[0] and mask[-1]:
        runs = [(runs[-1][0], runs[0][1])] + runs[1:-1]
    return runs


def check_compatibility(P, Q=None, *, closed=True, names=("P", "Q"), ball=None) -> Compatibility:
    """Is the sampled ball-map between ``P`` and ``Q`` a b-compatible correspondence?

    Definition 1 of the paper, made operational on the samples:

    * **monotone**: along the lacing (pairs ordered by arc length on ``P``), the arc length on
      ``Q`` never goes back by more than ``REL_LENGTH`` times its length, and for loops it goes
      round ``Q`` exactly once;
    * **onto**: every sample's disk touches the other curve (no infinite radius);
    * **one touch, empty disk**: no vertex of the sample's own curve lies inside its disk by more
      than ``BALL_EMPTY_REL`` of the radius (a disk that the own curve enters is not maximal:
      the medial axis branches, or the curve bends more tightly than the disk).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        The curves (ignored when ``ball`` is given).
    closed, names
        As for :func:`ball_map`.
    ball : BallMap, optional
        A map already computed.

    Returns
    -------
    Compatibility
        ``ok`` and the failing arc-length intervals with their reason.
    """
    bm = ball if ball is not None else ball_map(P, Q, closed=closed, names=names)
    fails: list[Failure] = []
    LP, LQ = bm.length_p, bm.length_q
    cum_of = {"P": cumulative_length(bm.P, closed=bm.closed),
              "Q": cumulative_length(bm.Q, closed=bm.closed)}
    # onto: samples whose disk touches nothing
    for ow, cname in ((bm.forward, "P"), (bm.backward, "Q")):
        cum = cum_of[cname]
        for a, b in _runs(~np.isfinite(ow.r), bm.closed):
            fails.append(Failure(cname, float(cum[a]), float(cum[b]), "not onto"))
    # monotone along both curves
    k = len(bm.s_p)
    if k >= 2:
        for s, L, cname in ((bm.s_q, LQ, "Q"), (bm.s_p, LP, "P")):
            if bm.closed:
                d = np.diff(np.concatenate([s, s[:1]]))
                d = np.mod(d + 0.5 * L, L) - 0.5 * L
                bad = d < -MONOTONE_REL * L
                wind = d.sum() / L
                if not bad.any() and abs(wind - 1.0) > 1e-6:
                    fails.append(Failure(cname, 0.0, L, f"not onto (winds {wind:.3g} times)"))
            else:
                d = np.diff(s)
                bad = d < -MONOTONE_REL * L
            for a, b in _runs(bad, bm.closed):
                # the run of backward steps goes from s[a] down to s[b + 1]
                fails.append(Failure(cname, float(s[(b + 1) % k]), float(s[a]), "not monotone"))
    # empty disks with respect to the own curve
    for ow, other, own, cname in ((bm.forward, bm.backward, bm.P, "P"),
                                  (bm.backward, bm.forward, bm.Q, "Q")):
        fin = np.isfinite(ow.r) & (ow.r > 0)
        if not fin.any():
            continue
        # vertices of the own curve inside the disk: end points of the segments that reach
        # into the slightly shrunk disk (found with the capsule hierarchy of the own curve,
        # the one the map the other way was found with), or on small curves every vertex
        # tested against every disk
        shrunk = np.where(fin, ow.r * (1.0 - BALL_EMPTY_REL) - ABS_ZERO, 0.0)
        nown = len(own)
        bad = np.zeros(nown, dtype=bool)
        fi = np.flatnonzero(fin)
        if len(fi) * nown <= _ALL_PAIRS:
            # every vertex against every disk (the vertices the capsules would find)
            d = own[None, :, :] - ow.m[fi, None, :]
            inside = np.sqrt(np.einsum("kij,kij->ki", d, d)) < shrunk[fi, None]
            bad[fi[inside.any(axis=1)]] = True
        else:
            tree = other.ctree
            if tree is None or tree.closed != bm.closed or not np.array_equal(tree.curve, own):
                tree = CapsuleTree(own, closed=bm.closed)
            samp, seg = tree.segments_reaching(ow.m, shrunk, fi)
            for v in (seg, (seg + 1) % nown if bm.closed else seg + 1):
                d = np.linalg.norm(own[v] - ow.m[samp], axis=1)
                inside = d < shrunk[samp]
                bad[samp[inside]] = True
        cum = cum_of[cname]
        for a, b in _runs(bad, bm.closed):
            fails.append(Failure(cname, float(cum[a]), float(cum[b]), "disk not empty"))
    return Compatibility(ok=not fails, failures=fails, ball_map=bm)


# --------------------------------------------------------------------------------------------
# split at overlaps (appendix A.1)


@dataclass(frozen=True)
class StaticStretch:
    """A stretch shared by both curves: it does not move during the morph.

    ``p_index`` and ``q_index`` are the vertex indices, in order along each curve (a loop's
    stretch may wrap past index 0); ``points`` are ``P``'s vertices there.
    """

    p_index: np.ndarray
    q_index: np.ndarray
    points: np.ndarray


@dataclass(frozen=True)
class StrokePiece:
    """A stroke of ``P`` and a stroke of ``Q`` between two shared stretches, same end points.

    ``P`` and ``Q`` are the ``(a, 2)`` and ``(b, 2)`` strokes; ``p_index``/``q_index`` are the
    vertex indices they are made of.  The two end points are vertices of ``P`` (the last of
    the shared stretch before, the first of the one after); ``Q``'s stroke uses them exactly,
    and its ``q_index`` is -1 there (its other points are the vertices of ``Q`` between the
    projections of those two end points).
    """

    P: np.ndarray
    Q: np.ndarray
    p_index: np.ndarray
    q_index: np.ndarray


@dataclass(frozen=True)
class Overlaps:
    """Result of :func:`split_at_overlaps`.

    Attributes
    ----------
    static : list of StaticStretch
        Shared stretches, in order along ``P``.
    strokes : list of StrokePiece
        Stroke pairs between them, in order along ``P``.
    whole : bool
        True when the curves share no stretch (nothing to split: morph them whole).
    q_reversed : bool
        Whether ``Q`` was reversed (indices refer to the reversed ``Q``).
    """

    static: list
    strokes: list
    whole: bool
    q_reversed: bool


def _project(A, B, closed):
    """Distance from each vertex of ``A`` to the polyline ``B`` and the arc length of the
    closest point on ``B`` (among the segments at the four nearest vertices of ``B``)."""
    tree = cKDTree(B)
    kk = min(4, len(B))
    _, j = tree.query(A, k=kk)
    j = j.reshape(len(A), kk)
    n = len(B)
    a_all, b_all = _segments(B, closed)
    nseg = len(a_all)
    prev = (j - 1) % n if closed else np.clip(j - 1, 0, nseg - 1)
    segs = np.concatenate([prev, np.clip(j, 0, nseg - 1)], axis=1)
    a, b = a_all[segs], b_all[segs]
    e = b - a
    ee = np.einsum("kij,kij->ki", e, e)
    u = np.clip(np.einsum("kij,kij->ki", A[:, None, :] - a, e) / np.where(ee > 0, ee, 1), 0, 1)
    f = a + u[..., None] * e
    d = np.linalg.norm(A[:, None, :] - f, axis=2)
    c = np.argmin(d, axis=1)
    row = np.arange(len(A))
    cum = cumulative_length(B, closed=closed)
    sg = segs[row, c]
    return d[row, c], cum[sg] + u[row, c] * (cum[sg + 1] - cum[sg])


def _between(s, lo, hi, L, closed, open_=True):
    """Indices of the arc lengths ``s`` (sorted vertex positions) within (lo, hi), cyclic."""
    if closed:
        rel = np.mod(s - lo, L)
        span = np.mod(hi - lo, L)
        sel = (rel > 0) & (rel < span) if open_ else (rel <= span)
        idx = np.flatnonzero(sel)
        return idx[np.argsort(rel[idx], kind="stable")]
    sel = (s > lo) & (s < hi) if open_ else (s >= lo) & (s <= hi)
    return np.flatnonzero(sel)


def split_at_overlaps(P, Q, *, closed=True, tol=None, names=("P", "Q")) -> Overlaps:
    """Cut two curves where they share a stretch (paper, appendix A.1).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with shared end points.
    closed : bool or (bool, bool)
        As for :func:`prepare_pair`.
    tol : float, optional
        Distance below which a vertex of ``P`` counts as lying on ``Q``; default
        ``OVERLAP_REL`` times the smaller mean edge length.
    names : (str, str)
        Names used in error messages.

    Returns
    -------
    Overlaps
        The shared stretches (at least two consecutive vertices of ``P`` on ``Q``; they are
        static during the morph) and the stroke pairs between them, each to be b-morphed as
        strokes.  A single vertex of ``P`` on ``Q`` (the curves touch or cross there) is not
        a stretch.  The stretches are found on ``P``'s vertices and located on ``Q`` by
        projection, so ``Q`` may be sampled differently along them.

    Raises
    ------
    CompatibilityError
        When the shared stretches do not come in the same order along both curves.

    Notes
    -----
    The ball-map itself copes with shared stretches (the disks there have radius 0 and the
    pairs stay put); splitting lets a loft treat them as static and b-morph only the
    strokes between them.
    """
    P, Q, closed, rev = prepare_pair(P, Q, closed=closed, names=names)
    if tol is None:
        tol = OVERLAP_REL * min(segment_lengths(P, closed=closed).mean(),
                                segment_lengths(Q, closed=closed).mean())
    nP, nQ = len(P), len(Q)
    dist, sproj = _project(P, Q, closed)
    shared = dist <= tol
    cumQ = cumulative_length(Q, closed=closed)
    LQ = float(cumQ[-1])
    sQ = cumQ[:nQ]
    if not closed:
        shared[[0, -1]] = True
        sproj[0], sproj[-1] = 0.0, LQ
        runs = [(a, b) for a, b in _runs(shared, False) if b > a or a in (0, nP - 1)]
    else:
        if shared.all():
            return Overlaps(static=[StaticStretch(np.arange(nP), np.arange(nQ), P.copy())],
                            strokes=[], whole=False, q_reversed=rev)
        runs = [(a, b) for a, b in _runs(shared, True) if (b - a) % nP >= 1]
    if (closed and not runs) or (not closed and len(runs) == 2 and runs[0] == (0, 0)
                                 and runs[-1] == (nP - 1, nP - 1)):
        return Overlaps(static=[], strokes=[], whole=True, q_reversed=rev)
    if closed:
        # start from the run that comes first along Q, and check the order along Q
        first = int(np.argmin([sproj[a] for a, _ in runs]))
        runs = runs[first:] + runs[:first]
        starts = np.array([sproj[a] for a, _ in runs])
        if np.any(np.diff(np.mod(starts - starts[0], LQ)) < 0):
            raise CompatibilityError(f"the stretches shared by {names[0]} and {names[1]} come in "
                                     "a different order along the two curves")
    else:
        starts = np.array([sproj[a] for a, _ in runs])
        if np.any(np.diff(starts) < 0):
            raise CompatibilityError(f"the stretches shared by {names[0]} and {names[1]} come in "
                                     "a different order along the two curves")
    static, strokes = [], []
    count = len(runs)
    for i in range(count):
        a, b = runs[i]
        pidx = np.arange(a, a + ((b - a) % nP) + 1) % nP
        if len(pidx) > 1:
            qidx = _between(sQ, sproj[a], sproj[b], LQ, closed, open_=False)
            static.append(StaticStretch(pidx, qidx, P[pidx]))
        if not closed and i == count - 1:
            break
        a2, _ = runs[(i + 1) % count]
        span = (a2 - b) % nP if closed else a2 - b
        if closed and count == 1:
            span = (a - b) % nP
            a2 = a
        pi = np.arange(b, b + span + 1) % nP
        qi = _between(sQ, sproj[b], sproj[a2], LQ, closed)
        if len(pi) == 2 and len(qi) == 0:
            continue  # a single shared edge on both curves: nothing moves
        Pp = P[pi]
        Qp = np.vstack([P[b], Q[qi], P[a2]])
        strokes.append(StrokePiece(P=Pp, Q=Qp, p_index=pi,
                                   q_index=np.concatenate([[-1], qi, [-1]]).astype(np.intp)))
    return Overlaps(static=static, strokes=strokes, whole=False, q_reversed=rev)


# --------------------------------------------------------------------------------------------
# local repair of a lacing that fails the check on short stretches


@dataclass(frozen=True, eq=False)
class RepairedLacing:
    """A ball-map lacing whose failing stretches were re-laced monotonically.

    Attributes
    ----------
    ball : BallMap
        The lacing: the ball-map's own pairs where it passed, new pairs in the stretches.
    repaired : (k,) bool
        Which pairs are new (their trajectories are to be straight: they have no disk).
    n_stretches : int
        How many stretches were re-laced.
    fraction : float
        Their share of the length of ``P``.
    """

    ball: BallMap
    repaired: np.ndarray
    n_stretches: int
    fraction: float


def _on_intervals(s, intervals, L):
    """Which parameters ``s`` fall in any of the cyclic arc-length ``intervals`` of period ``L``.

    An interval that holds no parameter (a failure at one vertex that no pair of the map
    reaches, as where the merged map skips a vertex whose own disk is not empty) marks the
    two parameters on either side of it, the pairs between which the failure lies.
    """
    s = np.asarray(s, dtype=float)
    hit = np.zeros(len(s), dtype=bool)
    for a, b in intervals:
        if b >= a:
            here = (s >= a) & (s <= b)
        else:  # wraps round the start
            here = (s >= a) | (s <= b)
        if not here.any() and len(s):
            here[int(np.argmin(np.mod(a - s, L)))] = True  # the last before it
            here[int(np.argmin(np.mod(s - b, L)))] = True  # the first after it
        hit |= here
    return hit


def repair_lacing(bm: BallMap, verdict: "Compatibility", *, max_fraction: float = 0.25,
                  margin: int = 3) -> RepairedLacing | None:
    """Re-lace the stretches of a loop pair where b-compatibility fails.

    Where the ball-map of two loops fails the check only on short stretches (a pixel step,
    two nearly coincident runs of the curves crossing each other a few times), the pairs
    in each stretch (and ``margin`` pairs either side) are replaced: between the last good
    pair before it, ``(p_a, q_a)``, and the first after, ``(p_b, q_b)``, every vertex of
    ``P`` and of ``Q`` inside the stretch is paired with the point of the other curve at
    the same fraction of arc length, so the new pairs are ordered along both curves (the
    correspondence of linear interpolation, on the stretch alone).  The good pairs keep
    their disks; the new pairs have none and travel straight.

    Parameters
    ----------
    bm : BallMap
        A ball-map of two loops (``closed``), not reversed.
    verdict : Compatibility
        Its check (:func:`check_compatibility`).
    max_fraction : float
        No repair when the failing stretches (with their margins) cover more than this
        share of ``P``'s length, or of ``Q``'s.
    margin : int
        Pairs added to each stretch on either side.

    Returns
    -------
    RepairedLacing or None
        None when the pair is b-compatible, when the stretches are too long, or when the
        good pairs between them are not themselves in order along both curves.
    """
    if verdict.ok or not bm.closed or bm.q_reversed:
        return None
    k = len(bm.p)
    Lp, Lq = bm.length_p, bm.length_q
    bad = _on_intervals(bm.s_p, [(f.start, f.end) for f in verdict.failures if f.curve == "P"], Lp)
    bad |= _on_intervals(bm.s_q, [(f.start, f.end) for f in verdict.failures if f.curve == "Q"], Lq)
    if not bad.any():
        return None
    for _ in range(int(margin)):
        bad = bad | roll_rows(bad, 1) | roll_rows(bad, -1)
    if bad.all():
        return None
    # start the cyclic walk at a good pair
    start = int(np.flatnonzero(~bad)[0])
    order = roll_rows(np.arange(k), -start)
    good = order[~bad[order]]
    # the good pairs must be in order along both curves (one turn each)
    for s, L in ((bm.s_p, Lp), (bm.s_q, Lq)):
        steps = np.diff(s[good], append=s[good[0]] + L) % L
        steps[np.abs(steps - L) < 1e-12 * L] = 0.0
        if steps.sum() > L * (1 + 1e-6):  # a step backwards counts as almost a whole turn
            return None
    cum_p = cumulative_length(bm.P, closed=True)
    cum_q = cumulative_length(bm.Q, closed=True)

    def at(curve, cum, s):
        s = np.mod(s, cum[-1])
        ext = np.vstack([curve, curve[:1]])
        return np.column_stack([np.interp(s, cum, ext[:, 0]), np.interp(s, cum, ext[:, 1])])

    # runs of bad pairs in walk order
    b = bad[order]
    edges = np.flatnonzero(np.diff(b.astype(int)))
    runs = [(edges[i] + 1, edges[i + 1]) for i in range(0, len(edges) - 1, 2)]
    if len(edges) % 2:  # a run reaching the end of the walk
        runs.append((edges[-1] + 1, k - 1))
    pieces = []  # (position in walk where the run starts, arrays of new pairs)
    covered_p = covered_q = 0.0
    for r0, r1 in runs:
        a, z = order[r0 - 1], order[(r1 + 1) % k]
        dp = (bm.s_p[z] - bm.s_p[a]) % Lp
        dq = (bm.s_q[z] - bm.s_q[a]) % Lq
        covered_p += dp
        covered_q += dq
        # P's and Q's vertices strictly inside the stretch, by fraction along it
        fp = ((cum_p[:-1] - bm.s_p[a]) % Lp) / dp if dp > 0 else np.full(len(bm.P), 2.0)
        fq = ((cum_q[:-1] - bm.s_q[a]) % Lq) / dq if dq > 0 else np.full(len(bm.Q), 2.0)
        ip = np.flatnonzero((fp > 0) & (fp < 1))
        iq = np.flatnonzero((fq > 0) & (fq < 1))
        t = np.concatenate([fp[ip], fq[iq]])
        src = np.concatenate([np.zeros(len(ip), int), np.ones(len(iq), int)])
        vp = np.concatenate([ip, np.full(len(iq), -1)])
        vq = np.concatenate([np.full(len(ip), -1), iq])
        o = np.lexsort((src, t))
        t, src, vp, vq = t[o], src[o], vp[o], vq[o]
        if len(t) == 0:  # nothing inside: one pair half way keeps the run's place
            t, src, vp, vq = np.array([0.5]), np.array([0]), np.array([-1]), np.array([-1])
        sp = np.mod(bm.s_p[a] + t * dp, Lp)
        sq = np.mod(bm.s_q[a] + t * dq, Lq)
        pieces.append((r0, r1, sp, sq, src, vp, vq))
    if covered_p > max_fraction * Lp or covered_q > max_fraction * Lq:
        return None
    # assemble the new lacing in walk order
    keep = ~bad[order]
    cols = {name: [] for name in ("sp", "sq", "src", "vp", "vq", "rep", "old")}
    pos = 0
    for r0, r1, sp, sq, src, vp, vq in pieces:
        seg = order[pos:r0]
        cols["old"].append(seg)
        for name, arr in (("sp", bm.s_p[seg]), ("sq", bm.s_q[seg]), ("src", bm.source[seg]),
                          ("vp", bm.vertex_p[seg]), ("vq", bm.vertex_q[seg]),
                          ("rep", np.zeros(len(seg), bool))):
            cols[name].append(arr)
        cols["old"].append(np.full(len(sp), -1))
        for name, arr in (("sp", sp), ("sq", sq), ("src", src), ("vp", vp), ("vq", vq),
                          ("rep", np.ones(len(sp), bool))):
            cols[name].append(arr)
        pos = r1 + 1
    seg = order[pos:]
    seg = seg[keep[pos:]]
    cols["old"].append(seg)
    for name, arr in (("sp", bm.s_p[seg]), ("sq", bm.s_q[seg]), ("src", bm.source[seg]),
                      ("vp", bm.vertex_p[seg]), ("vq", bm.vertex_q[seg]),
                      ("rep", np.zeros(len(seg), bool))):
        cols[name].append(arr)
    c = {name: np.concatenate(v) for name, v in cols.items()}
    old, rep = c["old"], c["rep"]
    p = np.where(rep[:, None], at(bm.P, cum_p, c["sp"]), bm.p[np.maximum(old, 0)])
    q = np.where(rep[:, None], at(bm.Q, cum_q, c["sq"]), bm.q[np.maximum(old, 0)])
    chord = q - p
    clen = np.linalg.norm(chord, axis=1)
    nP = normals(bm.P, closed=True)
    # a new pair's "normal" is its direction of travel (or P's normal where it stays put)
    fallback = nP[np.clip(c["vp"], 0, len(bm.P) - 1)]
    direction = np.where(clen[:, None] > 0, chord / np.maximum(clen, 1e-300)[:, None], fallback)
    m = np.where(rep[:, None], 0.5 * (p + q), bm.m[np.maximum(old, 0)])
    r = np.where(rep, 0.5 * clen, bm.r[np.maximum(old, 0)])
    normal_p = np.where(rep[:, None], direction, bm.normal_p[np.maximum(old, 0)])
    normal_q = np.where(rep[:, None], -direction, bm.normal_q[np.maximum(old, 0)])
    from dataclasses import replace

    new = replace(bm, p=p, q=q, m=m, r=r, normal_p=normal_p, normal_q=normal_q, s_p=c["sp"],
                  s_q=c["sq"], vertex_p=c["vp"].astype(bm.vertex_p.dtype),
                  vertex_q=c["vq"].astype(bm.vertex_q.dtype), source=c["src"])
    return RepairedLacing(new, rep, len(pieces), float(covered_p / Lp))
