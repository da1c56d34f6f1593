"""The split at overlaps (paper, appendix A.1): two curves that share stretches (pixel edges
that stay put between slices) are cut there; each shared stretch is a vertical wall, and
the sub-curves between them are morphed as strokes with shared end points.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from ..contours.curves import cumulative_length, segment_lengths
from ..errors import CompatibilityError
from ..tolerances import OVERLAP_REL
from .ballmap import prepare_pair
from .compatibility import Compatibility, Failure, _not_monotone, _runs
from .disks import _segments

__all__ = ['StaticStretch', 'StrokePiece', 'Overlaps', 'split_at_overlaps', 'SplitLacing',
           'lacing_at_overlaps']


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
    cumQ = cumulative_length(Q, closed=closed)
    LQ, sQ = float(cumQ[-1]), cumQ[:len(Q)]
    shared, sproj = _on_other(P, Q, closed, tol, LQ)
    if closed and shared.all():
        return Overlaps(static=[StaticStretch(np.arange(len(P)), np.arange(len(Q)), P.copy())],
                        strokes=[], whole=False, q_reversed=rev)
    runs = _shared_runs(shared, closed)
    if not runs:
        return Overlaps(static=[], strokes=[], whole=True, q_reversed=rev)
    runs = _in_order_along_q(runs, sproj, LQ, closed, names)
    static = [_static_stretch(P, sQ, sproj, a, b, LQ, closed) for a, b in runs]
    strokes = [_stroke_between(P, Q, sQ, sproj, b, a2, LQ, closed)
               for (_, b), (a2, _) in _consecutive(runs, closed)]
    return Overlaps(static=[x for x in static if x is not None],
                    strokes=[x for x in strokes if x is not None], whole=False, q_reversed=rev)


def _on_other(P, Q, closed, tol, LQ):
    """Which vertices of ``P`` lie on ``Q``, and where they project on it.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    closed : bool
    tol : float
        Distance below which a vertex lies on ``Q``.
    LQ : float
        ``Q``'s length.

    Returns
    -------
    shared : (n,) bool
        Strokes' end points always.
    sproj : (n,) float
        Arc length on ``Q`` of each vertex's closest point (strokes' end points at 0 and
        ``LQ``).
    """
    dist, sproj = _project(P, Q, closed)
    shared = dist <= tol
    if not closed:
        shared[[0, -1]] = True
        sproj[0], sproj[-1] = 0.0, LQ
    return shared, sproj


def _shared_runs(shared, closed):
    """The runs of vertices of ``P`` on ``Q`` that split the curves.

    Parameters
    ----------
    shared : (n,) bool
        :func:`_on_other`.
    closed : bool

    Returns
    -------
    list of (int, int)
        First and last vertex of each run, in order along ``P``: for loops the runs of two
        vertices or more; for strokes also the end points, each a run of its own.  Empty
        when there is nothing to split (no stretch is shared).
    """
    nP = len(shared)
    if closed:
        return [(a, b) for a, b in _runs(shared, True) if (b - a) % nP >= 1]
    runs = [(a, b) for a, b in _runs(shared, False) if b > a or a in (0, nP - 1)]
    if len(runs) == 2 and runs[0] == (0, 0) and runs[-1] == (nP - 1, nP - 1):
        return []
    return runs


def _in_order_along_q(runs, sproj, LQ, closed, names):
    """The runs, a loop's starting with the one that comes first along ``Q``.

    Parameters
    ----------
    runs : list of (int, int)
        :func:`_shared_runs`.
    sproj : (n,) float
        Arc lengths on ``Q`` of the vertices of ``P``.
    LQ : float
        ``Q``'s length.
    closed : bool
    names : (str, str)

    Returns
    -------
    list of (int, int)

    Raises
    ------
    CompatibilityError
        When the runs do not come in the same order along ``Q`` as along ``P``.
    """
    if closed:
        first = int(np.argmin([sproj[a] for a, _ in runs]))
        runs = runs[first:] + runs[:first]
    starts = np.array([sproj[a] for a, _ in runs])
    steps = np.diff(np.mod(starts - starts[0], LQ)) if closed else np.diff(starts)
    if np.any(steps < 0):
        raise CompatibilityError(f"the stretches shared by {names[0]} and {names[1]} come in "
                                 "a different order along the two curves")
    return runs


def _consecutive(runs, closed):
    """The pairs of consecutive runs (for loops also the last with the first).

    Parameters
    ----------
    runs : list of (int, int)
    closed : bool

    Returns
    -------
    list of ((int, int), (int, int))
    """
    return list(zip(runs, runs[1:] + runs[:1])) if closed else list(zip(runs, runs[1:]))


def _static_stretch(P, sQ, sproj, a, b, LQ, closed):
    """The shared stretch of ``P``'s vertices ``a`` to ``b``, if it has two vertices or more.

    Parameters
    ----------
    P : (n, 2) float
    sQ : (m,) float
        Arc lengths of ``Q``'s vertices.
    sproj : (n,) float
        Arc lengths on ``Q`` of the vertices of ``P``.
    a, b : int
        First and last vertex of the run (``b < a`` wraps on a loop).
    LQ : float
    closed : bool

    Returns
    -------
    StaticStretch or None
        With the vertices of ``Q`` between the projections of ``a`` and ``b``.
    """
    nP = len(P)
    pidx = np.arange(a, a + ((b - a) % nP) + 1) % nP
    if len(pidx) < 2:
        return None
    qidx = _between(sQ, sproj[a], sproj[b], LQ, closed, open_=False)
    return StaticStretch(pidx, qidx, P[pidx])


def _stroke_between(P, Q, sQ, sproj, b, a2, LQ, closed):
    """The stroke pair from the end ``b`` of one shared run to the start ``a2`` of the next.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    sQ : (m,) float
        Arc lengths of ``Q``'s vertices.
    sproj : (n,) float
        Arc lengths on ``Q`` of the vertices of ``P``.
    b, a2 : int
        Vertices of ``P`` (``a2 <= b`` wraps on a loop; ``a2 == b`` goes round it).
    LQ : float
    closed : bool

    Returns
    -------
    StrokePiece or None
        None for a single shared edge (two vertices of ``P``, none of ``Q`` between): nothing
        moves there.
    """
    nP = len(P)
    pi = np.arange(b, b + (a2 - b) % nP + 1) % nP
    qi = _between(sQ, sproj[b], sproj[a2], LQ, closed)
    if len(pi) == 2 and len(qi) == 0:
        return None
    return StrokePiece(P=P[pi], Q=np.vstack([P[b], Q[qi], P[a2]]), p_index=pi,
                       q_index=np.concatenate([[-1], qi, [-1]]).astype(np.intp))


@dataclass(frozen=True, eq=False)
class SplitLacing:
    """Two loops' lacing split at their shared stretches (appendix A.1).

    Attributes
    ----------
    ball : BallMap
        The lacing of the whole loops: on each shared stretch every vertex of both curves
        paired with its projection on the other (a vertical wall: the pair stays put), and
        between the stretches the pairs of the strokes' own ball-maps, at the loops' arc
        lengths.  Its one-way maps are the whole loops' (``ball_map(P, Q)``).
    static : (k,) bool
        Which pairs lie on a shared stretch (they travel straight, and nowhere).
    verdict : Compatibility
        The strokes' own checks (:func:`~slicerecon.morph.compatibility.check_compatibility`
        on each stroke pair), their failures moved to the loops' arc lengths, and the order
        of the whole lacing along both loops.
    n_static, n_strokes : int
        How many shared stretches and stroke pairs.
    """

    ball: object
    static: np.ndarray
    verdict: object
    n_static: int
    n_strokes: int

    @property
    def repaired(self) -> np.ndarray:
        """The pairs that travel straight (:func:`slicerecon.surface.loft` trajectories)."""
        return self.static


def lacing_at_overlaps(P, Q, *, ball=None, tol=None) -> SplitLacing | None:
    """The lacing of two loops split at the stretches they share (paper, appendix A.1).

    The shared stretches (:func:`split_at_overlaps`) stay put; the stroke pairs between
    them are corresponded by their own ball-maps, each a b-morph of two strokes with
    shared end points.  Marching-squares contours of two slices share every stretch of
    pixel edges the mask keeps from one slice to the next; there the whole loops' ball-map
    is degenerate (disks of radius 0 along a stretch, the order of the pairs decided by
    rounding), while the split's is exact.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops turning the same way.
    ball : BallMap, optional
        Their whole ball-map (``ball_map(P, Q)``), if already computed.
    tol : float, optional
        Distance below which a vertex of one curve lies on the other (as for
        :func:`split_at_overlaps`).

    Returns
    -------
    SplitLacing or None
        None when the loops share no stretch, turn opposite ways, share their stretches in
        a different order, or a stroke cannot be mapped (too short, or touching itself).

    Examples
    --------
    A circle, and a loop that shares its lower half and bulges on the upper one:

    >>> t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    >>> a = 2 * np.column_stack([np.cos(t), np.sin(t)])
    >>> r = 2 + 0.5 * np.where(t < np.pi, np.sin(t) ** 2, 0)
    >>> split = lacing_at_overlaps(a, r[:, None] * np.column_stack([np.cos(t), np.sin(t)]))
    >>> split.n_static, split.n_strokes, bool(split.verdict.ok)
    (1, 1, True)
    >>> bool(np.all(split.ball.p[split.static, 1] <= 1e-9))  # the wall: the lower half
    True
    """
    from ..errors import CurveError
    from .ballmap import ball_map

    try:
        ov = split_at_overlaps(P, Q, closed=True, tol=tol)
    except CompatibilityError:
        return None
    if ov.whole or ov.q_reversed or not ov.static:
        return None
    P, Q, _, _ = prepare_pair(P, Q, closed=True)
    bm = ball if ball is not None else ball_map(P, Q)
    cumP, cumQ = cumulative_length(P, closed=True), cumulative_length(Q, closed=True)
    LP, LQ = float(cumP[-1]), float(cumQ[-1])
    if tol is None:
        tol = OVERLAP_REL * min(segment_lengths(P, closed=True).mean(),
                                segment_lengths(Q, closed=True).mean())
    parts, fails = [_wall_pairs(P, Q, st, cumP, cumQ, tol) for st in ov.static], []
    for piece in ov.strokes:
        try:
            stroke = ball_map(piece.P, piece.Q, closed=False)
        except (CurveError, CompatibilityError):
            return None
        arrays, failures = _stroke_pairs(stroke, piece, cumP, Q, cumQ)
        parts.append(arrays)
        fails += failures
    pairs = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    s0p, s0q = cumP[ov.static[0].p_index[0]], pairs["s_q"][0]
    order = np.lexsort((np.mod(pairs["s_q"] - s0q, LQ), np.mod(pairs["s_p"] - s0p, LP)))
    pairs = {key: v[order] for key, v in pairs.items()}
    static = pairs.pop("static")
    fails += _not_monotone(pairs["s_q"], LQ, "Q", True) + _not_monotone(pairs["s_p"], LP, "P", True)
    laced = replace(bm, **pairs)
    return SplitLacing(ball=laced, static=static,
                       verdict=Compatibility(ok=not fails, failures=fails, ball_map=laced),
                       n_static=len(ov.static), n_strokes=len(ov.strokes))


def _pair_arrays(p, q, s_p, s_q, vertex_p, vertex_q, source, normal_p, static):
    """The fields of a run of lacing pairs (:class:`~slicerecon.morph.ballmap.BallMap`'s
    ``p`` to ``source``, and whether each is static)."""
    n = len(p)
    return {"p": p, "q": q, "m": 0.5 * (p + q), "r": 0.5 * np.linalg.norm(q - p, axis=1),
            "normal_p": normal_p, "normal_q": -normal_p, "s_p": s_p, "s_q": s_q,
            "vertex_p": np.asarray(vertex_p, dtype=np.intp),
            "vertex_q": np.asarray(vertex_q, dtype=np.intp),
            "source": np.asarray(source, dtype=np.intp), "static": np.full(n, static)}


def _wall_pairs(P, Q, st, cumP, cumQ, tol):
    """The pairs of a shared stretch: each vertex of either curve on it with its closest
    point on the other (a pair that stays put, up to the sharing tolerance ``tol``); a
    vertex of ``Q`` that a vertex of ``P`` lands on is that pair's, not a pair of its own."""
    from ..contours.curves import loop_at, normals

    LP, LQ = float(cumP[-1]), float(cumQ[-1])
    _, sq = _project(P[st.p_index], Q, True)
    sq = np.mod(sq, LQ)
    q = loop_at(Q, cumQ, sq)
    qi = st.q_index
    # the vertex of Q on the stretch nearest each landing, if it is there
    near = (np.argmin(np.linalg.norm(q[:, None, :] - Q[qi][None, :, :], axis=2), axis=1)
            if len(qi) else np.zeros(len(q), dtype=np.intp))
    hit = (np.linalg.norm(q - Q[qi][near], axis=1) <= tol) if len(qi) else np.zeros(len(q), bool)
    vq = np.where(hit, qi[near] if len(qi) else -1, -1)
    q = np.where(hit[:, None], Q[qi][near] if len(qi) else q, q)
    sq = np.where(hit, cumQ[vq], sq)
    own = np.setdiff1d(qi, vq[hit])  # Q's vertices no vertex of P lands on
    _, sp = _project(Q[own], P, True)
    sp = np.mod(sp, LP)
    nP = normals(P, closed=True)
    nearest = np.argmin(np.abs(np.mod(cumP[:-1][None, :] - sp[:, None] + 0.5 * LP, LP)
                               - 0.5 * LP), axis=1)
    return _pair_arrays(np.vstack([P[st.p_index], loop_at(P, cumP, sp)]), np.vstack([q, Q[own]]),
                        np.concatenate([cumP[st.p_index], sp]),
                        np.concatenate([sq, cumQ[own]]),
                        np.concatenate([st.p_index, np.full(len(sp), -1)]),
                        np.concatenate([vq, own]),
                        np.concatenate([np.zeros(len(sq)), np.ones(len(sp))]),
                        np.vstack([nP[st.p_index], nP[nearest]]), True)


def _stroke_pairs(stroke, piece, cumP, Q, cumQ):
    """A stroke pair's ball-map at the loops' arc lengths: its pairs
    (:func:`_pair_arrays`) and its check's failures there."""
    from .compatibility import check_compatibility

    LP, LQ = float(cumP[-1]), float(cumQ[-1])
    s0p = cumP[piece.p_index[0]]
    _, s0q = _project(piece.P[:1], Q, True)
    s0q = float(s0q[0])
    arrays = _pair_arrays(
        stroke.p, stroke.q, np.mod(s0p + stroke.s_p, LP), np.mod(s0q + stroke.s_q, LQ),
        np.where(stroke.vertex_p >= 0, piece.p_index[np.maximum(stroke.vertex_p, 0)], -1),
        np.where(stroke.vertex_q >= 0, piece.q_index[np.maximum(stroke.vertex_q, 0)], -1),
        stroke.source, stroke.normal_p, False)
    arrays.update(m=stroke.m, r=stroke.r, normal_q=stroke.normal_q)
    inner = ~(((stroke.s_p <= 0) & (stroke.s_q <= 0))
              | ((stroke.s_p >= stroke.length_p) & (stroke.s_q >= stroke.length_q)))
    arrays = {key: v[inner] for key, v in arrays.items()}
    verdict = check_compatibility(None, ball=stroke)
    offset = {"P": (s0p, LP), "Q": (s0q, LQ)}
    failures = [Failure(f.curve, float(np.mod(offset[f.curve][0] + f.start, offset[f.curve][1])),
                        float(np.mod(offset[f.curve][0] + f.end, offset[f.curve][1])), f.reason)
                for f in verdict.failures]
    return arrays, failures
