"""The exact kernel of the ball-map (paper, appendix A.2): for samples ``p`` with normals
``N``, the smallest disk tangent at ``p`` that touches a polyline ``Q``, found against
``Q``'s segments in closed form, after a first guess from the nearest vertices (the
shrinking-ball iteration of Ma, Bae and Choi 2012) and a hierarchy of capsules along ``Q``
that brings only the segments within reach.  One direction: :func:`one_way`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..tolerances import NUDGE_REL
from ..contours.curves import roll_rows
from ..tolerances import ABS_ZERO, BALL_REACH_REL, BALL_SHRINK_REL, DISK_RADIUS_CAP

__all__ = ['OneWay', 'CapsuleTree', 'disk_radius_to_segments', 'one_way']


def _radius_through(dd, dn):
    """Radius of the disk tangent to a curve at ``p`` (inner normal ``N``) whose circle
    passes through a point ``x``, from ``dd = |x - p|^2`` and ``dn = (x - p) . N``:
    ``dd / (2 dn)`` where ``x`` is in front (``dn > 0``), at most ``DISK_RADIUS_CAP``, and
    ``inf`` where it is not."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.where(dn > 0, np.minimum(dd / (2.0 * dn), DISK_RADIUS_CAP), np.inf)


def _radius_to_point(p, N, x):
    """Radius of the disk tangent at ``p`` along ``N`` whose circle passes through ``x``.

    Parameters
    ----------
    p, N, x : (..., 2) float
        Points, unit normals and the points passed through, broadcast together.

    Returns
    -------
    (...) float
        :func:`_radius_through`, and 0 where ``x`` is ``p``.
    """
    d = x - p
    dd = np.einsum("...i,...i->...", d, d)
    dn = np.einsum("...i,...i->...", d, N)
    r = _radius_through(dd, dn)
    return np.where(dd <= ABS_ZERO * ABS_ZERO, 0.0, r)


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

    ra, rb = _radius_to_point(p, N, a), _radius_to_point(p, N, b)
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
        chords, kids = _capsule_chords(a, b)
        self.levels = _capsule_levels(chords, _capsule_radii(chords, kids, len(a)))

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


def _capsule_chords(a, b):
    """The chords of every level of a capsule hierarchy, leaves first.

    Parameters
    ----------
    a, b : (s, 2) float
        The segments (level 0).

    Returns
    -------
    chords : list of ((j, 2), (j, 2)) float
        Per level, the chords' start and end points: node ``i`` of a level joins the first
        vertex of child ``2i`` to the last of child ``2i + 1``.
    kids : list of ((j,), (j,)) int
        Per level above 0, the first and last child of each node.
    """
    chords, kids = [(a, b)], []
    while len(chords[-1][0]) > 1:
        ca, cb = chords[-1]
        first = np.arange(0, len(ca), 2)
        last = np.minimum(first + 1, len(ca) - 1)
        kids.append((first, last))
        chords.append((ca[first], cb[last]))
    return chords, kids


def _capsule_radii(chords, kids, n):
    """The capsules' radii, level by level from the leaves.

    Parameters
    ----------
    chords, kids : list
        :func:`_capsule_chords`.
    n : int
        Segment count.

    Returns
    -------
    list of (j,) float
        Per level, leaves first (radius 0): wide enough to hold the children's capsules
        (the distances of all children's end points to their parent's chord in one call),
        widened by ``NUDGE_REL``.
    """
    ends, As, Bs = [], [], []
    for (ca, cb), (A, B), (first, last) in zip(chords, chords[1:], kids):
        ends += [ca[first], cb[first], ca[last], cb[last]]
        As += [A] * 4
        Bs += [B] * 4
    d_all = (_point_segment_distance(np.concatenate(ends), np.concatenate(As),
                                     np.concatenate(Bs)) if kids else np.zeros(0))
    rads, pos = [np.zeros(n)], 0
    for first, last in kids:
        h = len(first)
        d = d_all[pos:pos + 4 * h].reshape(4, h)
        pos += 4 * h
        cr = rads[-1]
        rad = np.maximum(np.maximum(d[0], d[1]) + cr[first], 0.0)
        rad = np.maximum(rad, np.maximum(d[2], d[3]) + cr[last])
        rads.append(rad * (1 + NUDGE_REL))
    return rads


def _capsule_levels(chords, rads):
    """The levels as :meth:`CapsuleTree.segments_reaching` reads them, root first.

    Parameters
    ----------
    chords : list
        :func:`_capsule_chords`.
    rads : list of (j,) float
        :func:`_capsule_radii`.

    Returns
    -------
    list of tuple
        Per level: chord start ``x``, ``y``, chord vector ``x``, ``y``, ``1 / |chord|^2``
        (0 for an empty chord) and radius, each ``(j,)``; all levels computed together,
        each a slice.
    """
    A = np.concatenate([c[0] for c in chords[::-1]])
    e = np.concatenate([c[1] for c in chords[::-1]]) - A
    ee = np.einsum("ij,ij->i", e, e)
    inv = np.divide(1.0, ee, out=np.zeros_like(ee), where=ee > 0)
    ax, ay = A[:, 0].copy(), A[:, 1].copy()
    ex, ey = e[:, 0].copy(), e[:, 1].copy()
    levels = []
    pos = 0
    for (ca, _), rad in zip(chords[::-1], rads[::-1]):
        sl = slice(pos, pos + len(ca))
        pos += len(ca)
        levels.append((ax[sl], ay[sl], ex[sl], ey[sl], inv[sl], rad))
    return levels


def _refine(p, N, r, ctree: CapsuleTree):
    """Exact minimum of the disk radius over the segments of Q that reach into the disk of
    radius ``r`` at ``p + r N`` (the disks are nested, so the smallest disk touching Q
    touches one of them).

    Parameters
    ----------
    p, N : (k, 2) float
        Samples and normals.
    r : (k,) float
        Upper bounds of the radii (``inf``: no bound, the sample is skipped).
    ctree : CapsuleTree
        Of ``Q``.

    Returns
    -------
    r, x, seg, u : (k,) float, (k, 2) float, (k,) int, (k,) float
        Radius, touching point, its segment and parameter (``inf``, 0, -1, 0 where skipped).
    """
    k = len(p)
    best_r, best_x = np.full(k, np.inf), np.zeros((k, 2))
    best_s, best_u = np.full(k, -1, dtype=np.intp), np.zeros(k)
    todo = np.flatnonzero(np.isfinite(r))
    if not todo.size:
        return best_r, best_x, best_s, best_u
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
    return best_r, best_x, best_s, best_u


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
    if len(p) * len(Q) <= _ALL_PAIRS:
        return _one_way_all(p, N, Q, closed, ctree)
    if tree is None:
        tree = cKDTree(Q, balanced_tree=False, compact_nodes=False)
    if ctree is None:
        ctree = CapsuleTree(Q, closed=closed)

    def r_of(x, idx):
        return _radius_to_point(p[idx], N[idx], x)

    # step 0: a first disk through some vertex in front of p (an upper bound r(x))
    r, nofit = _upper_bounds(p, N, Q, closed, tree, ctree, max_iter, r_of)
    # steps 1 and 2: exact minimum over the segments that reach into the disk (found with the
    # capsule hierarchy); samples that had no guess first shrink their disk on the vertices
    it = _shrink(p, N, Q, tree, r, nofit, r_of, max_iter) if nofit.size else 0
    best_r, best_x, best_s, best_u = _refine(p, N, r, ctree)
    # the vertex found in step 1 is an end point of the segments examined, so best_r <= r
    return _one_way_of(p, N, best_r, best_x, best_s, best_u, it, ctree)


def _upper_bounds(p, N, Q, closed, tree, ctree, max_iter, r_of):
    """A first disk for each sample: through a vertex of ``Q`` in front of it.

    Parameters
    ----------
    p, N : (k, 2) float
        Samples and their gap normals.
    Q : (n, 2) float
    closed : bool
    tree, ctree : cKDTree, CapsuleTree
        Of ``Q``.
    max_iter : int
    r_of : callable
        ``r_of(x, idx)``: :func:`_radius_to_point` of the samples ``idx``.

    Returns
    -------
    r : (k,) float
        Upper bounds of the radii: from the coarse map (:func:`_coarse_guess`), else from
        the nearest vertices (:func:`_first_radius`); 0 where ``p`` is a vertex of ``Q``.
    nofit : (j,) int
        The samples the coarse map gave no bound.
    """
    diam = _diameter(p, Q)
    r = _coarse_guess(p, N, Q, closed, tree, ctree, max_iter, r_of)
    nofit = np.flatnonzero(~np.isfinite(r))
    if nofit.size:
        r[nofit] = _first_radius(p[nofit], N[nofit], Q, tree, diam, r_of, nofit)
    d_self, _ = tree.query(p, distance_upper_bound=ABS_ZERO * max(1.0, diam))
    return np.where(np.isfinite(d_self), 0.0, r), nofit


def _diameter(p, Q):
    """Diagonal of the bounding box of the samples and the curve.

    Parameters
    ----------
    p, Q : (k, 2), (n, 2) float

    Returns
    -------
    float
    """
    lo = np.minimum(p.min(axis=0), Q.min(axis=0))
    hi = np.maximum(p.max(axis=0), Q.max(axis=0))
    return float(np.linalg.norm(hi - lo))


def _coarse_guess(p, N, Q, closed, tree, ctree, max_iter, r_of):
    """Upper bounds of the radii from the map of every ``_COARSE``-th sample.

    Densely sampled curves get their guess from the coarse map's touching vertex,
    interpolated along the samples, which is usually within a vertex or two of the answer;
    the bound is the smallest ``r(x)`` over the five vertices around it.

    Parameters
    ----------
    p, N : (k, 2) float
        Samples and their gap normals.
    Q : (n, 2) float
    closed : bool
    tree, ctree : cKDTree, CapsuleTree
        Of ``Q``.
    max_iter : int
    r_of : callable
        ``r_of(x, idx)``: :func:`_radius_to_point` of the samples ``idx``.

    Returns
    -------
    (k,) float
        The bounds, ``inf`` where there is none (few samples, or the coarse map touched
        nothing).
    """
    k, nq = len(p), len(Q)
    everyone = np.arange(k)
    r = np.full(k, np.inf)
    if k >= 4 * _COARSE and nq >= 8:
        sub = np.arange(0, k, _COARSE)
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
    return r


def _one_way_of(p, N, r, x, seg, u, iterations, ctree):
    """The :class:`OneWay` of the smallest disks found.

    Parameters
    ----------
    p, N : (k, 2) float
        Samples and normals.
    r : (k,) float
        Radii (``inf`` where no disk touches; round-off below 0 is set to 0).
    x : (k, 2) float
        Touching points.
    seg, u : (k,) int, (k,) float
        Their segments and parameters.
    iterations : int
    ctree : CapsuleTree or None

    Returns
    -------
    OneWay
        With the centres ``p + r N`` (``p`` where ``r`` is infinite) and ``q`` NaN there.
    """
    found = np.isfinite(r)
    r = np.where(r <= 0.0, 0.0, r)
    m = p + np.where(found, r, 0.0)[:, None] * N
    q = np.where(found[:, None], x, np.nan)
    return OneWay(p=p, normal=N, r=r, m=m, q=q, seg=seg, u=u, iterations=iterations,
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
    seg = np.where(found, j, -1).astype(np.intp)
    u = np.where(found, uu[i, j], 0.0)
    return _one_way_of(p, N, r, xx[i, j], seg, u, 0, ctree)
