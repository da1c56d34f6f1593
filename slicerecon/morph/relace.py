"""Re-lacing a pair that fails the b-compatibility check on short stretches only: the
ball-map's pairs are kept where it passes, and each failing stretch is laced in order
along both curves by arc-length fraction (those pairs travel straight).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..tolerances import NUDGE_REL
from ..contours.curves import cumulative_length, normals, roll_rows
from .ballmap import BallMap
from .compatibility import Compatibility

__all__ = ['RepairedLacing', 'repair_lacing']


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
    kept : (k,) int
        The index of each pair in the lacing that was re-laced, -1 for the new pairs.
    """

    ball: BallMap
    repaired: np.ndarray
    n_stretches: int
    fraction: float
    kept: np.ndarray | None = None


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
    bad = _failing_pairs(bm, verdict, margin)
    if not bad.any() or bad.all():
        return None
    order = _walk_from_good(bad)
    good = order[~bad[order]]  # must be in order along both curves, one turn each
    if not (_one_turn(bm.s_p[good], bm.length_p) and _one_turn(bm.s_q[good], bm.length_q)):
        return None
    cum_p = cumulative_length(bm.P, closed=True)
    cum_q = cumulative_length(bm.Q, closed=True)
    runs = _bad_runs(bad[order])
    pieces = [_stretch_pairs(bm, order[r0 - 1], order[(r1 + 1) % len(order)], cum_p, cum_q)
              for r0, r1 in runs]
    covered_p, covered_q = _covered(pieces)
    if covered_p > max_fraction * bm.length_p or covered_q > max_fraction * bm.length_q:
        return None
    cols = _walk_columns(bm, order, runs, pieces)
    return RepairedLacing(_relaced(bm, cols, cum_p, cum_q), cols["rep"], len(pieces),
                          float(covered_p / bm.length_p),
                          np.where(cols["rep"], -1, cols["old"]).astype(np.intp))


def _failing_pairs(bm, verdict, margin):
    """Which pairs of the lacing fall in a failure of the verdict, widened by ``margin``.

    Parameters
    ----------
    bm : BallMap
    verdict : Compatibility
    margin : int
        Pairs added on either side of each failing stretch (cyclically).

    Returns
    -------
    (k,) bool
    """
    bad = _on_intervals(bm.s_p, [(f.start, f.end) for f in verdict.failures if f.curve == "P"],
                        bm.length_p)
    bad |= _on_intervals(bm.s_q, [(f.start, f.end) for f in verdict.failures if f.curve == "Q"],
                         bm.length_q)
    for _ in range(int(margin)):
        bad = bad | roll_rows(bad, 1) | roll_rows(bad, -1)
    return bad


def _walk_from_good(bad):
    """The pairs in cyclic order, starting at the first good one.

    Parameters
    ----------
    bad : (k,) bool
        Not all True.

    Returns
    -------
    (k,) int
        Pair indices; ``bad[order[0]]`` is False.
    """
    start = int(np.flatnonzero(~bad)[0])
    return roll_rows(np.arange(len(bad)), -start)


def _one_turn(s, L):
    """Whether the arc lengths ``s`` go once round a loop of length ``L``, never back.

    Parameters
    ----------
    s : (j,) float
        Arc-length parameters in walk order.
    L : float
        The loop's length.

    Returns
    -------
    bool
        False when the cyclic steps add up to more than one turn (a step backwards counts
        as almost a whole turn).
    """
    steps = np.diff(s, append=s[0] + L) % L
    steps[np.abs(steps - L) < NUDGE_REL * L] = 0.0
    return not steps.sum() > L * (1 + 1e-6)


def _bad_runs(b):
    """The runs of bad pairs along the walk.

    Parameters
    ----------
    b : (k,) bool
        Bad pairs in walk order; ``b[0]`` is False.

    Returns
    -------
    list of (int, int)
        First and last walk position (inclusive) of each run.
    """
    edges = np.flatnonzero(np.diff(b.astype(int)))
    runs = [(edges[i] + 1, edges[i + 1]) for i in range(0, len(edges) - 1, 2)]
    if len(edges) % 2:  # a run reaching the end of the walk
        runs.append((edges[-1] + 1, len(b) - 1))
    return runs


def _fractions_inside(cum, s0, d, L):
    """Fraction along a stretch of each vertex of a loop (2 for all when the stretch is empty).

    Parameters
    ----------
    cum : (n + 1,) float
        The loop's cumulative length.
    s0, d : float
        The stretch's start and its length.
    L : float
        The loop's length.

    Returns
    -------
    (n,) float
        ``((s - s0) mod L) / d`` for each vertex's arc length ``s``.
    """
    return ((cum[:-1] - s0) % L) / d if d > 0 else np.full(len(cum) - 1, 2.0)


def _stretch_pairs(bm, a, z, cum_p, cum_q):
    """New pairs for the stretch between the good pairs ``a`` and ``z``, by arc-length fraction.

    Parameters
    ----------
    bm : BallMap
    a, z : int
        The last good pair before the stretch and the first after it.
    cum_p, cum_q : (n + 1,), (m + 1,) float
        Cumulative lengths of ``bm.P`` and ``bm.Q``.

    Returns
    -------
    dp, dq : float
        The stretch's length on ``P`` and on ``Q``.
    sp, sq : (j,) float
        Arc lengths of the new pairs on ``P`` and ``Q``, at the same fractions of the stretch
        on both: those of the vertices of ``P`` and of ``Q`` strictly inside it, in order
        (one pair half way when no vertex is inside).
    src, vp, vq : (j,) int
        Source curve (0 for ``P``, 1 for ``Q``) and vertex on ``P`` and ``Q`` (-1 if none).
    """
    Lp, Lq = bm.length_p, bm.length_q
    dp = (bm.s_p[z] - bm.s_p[a]) % Lp
    dq = (bm.s_q[z] - bm.s_q[a]) % Lq
    fp = _fractions_inside(cum_p, bm.s_p[a], dp, Lp)
    fq = _fractions_inside(cum_q, bm.s_q[a], dq, Lq)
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
    return dp, dq, sp, sq, src, vp, vq


def _covered(pieces):
    """Total length of the re-laced stretches on ``P`` and on ``Q``, added in walk order.

    Parameters
    ----------
    pieces : list of tuple
        :func:`_stretch_pairs` of each stretch.

    Returns
    -------
    covered_p, covered_q : float
    """
    covered_p = covered_q = 0.0
    for dp, dq, *_ in pieces:
        covered_p += dp
        covered_q += dq
    return covered_p, covered_q


_COLUMNS = ("sp", "sq", "src", "vp", "vq", "rep", "old")


def _kept_columns(bm, seg):
    """The columns of the ball-map's own pairs ``seg``.

    Parameters
    ----------
    bm : BallMap
    seg : (j,) int
        Pair indices.

    Returns
    -------
    dict of (j,) arrays
        ``sp``, ``sq``, ``src``, ``vp``, ``vq`` of the pairs, ``rep`` False, ``old`` the indices.
    """
    return dict(sp=bm.s_p[seg], sq=bm.s_q[seg], src=bm.source[seg], vp=bm.vertex_p[seg],
                vq=bm.vertex_q[seg], rep=np.zeros(len(seg), bool), old=seg)


def _new_columns(piece):
    """The columns of a stretch's new pairs (:func:`_stretch_pairs`).

    Parameters
    ----------
    piece : tuple

    Returns
    -------
    dict of (j,) arrays
        ``sp``, ``sq``, ``src``, ``vp``, ``vq`` of the new pairs, ``rep`` True, ``old`` -1.
    """
    _, _, sp, sq, src, vp, vq = piece
    return dict(sp=sp, sq=sq, src=src, vp=vp, vq=vq, rep=np.ones(len(sp), bool),
                old=np.full(len(sp), -1))


def _walk_columns(bm, order, runs, pieces):
    """The new lacing in walk order: the good pairs, and each run replaced by its new pairs.

    Parameters
    ----------
    bm : BallMap
    order : (k,) int
        The walk (:func:`_walk_from_good`).
    runs : list of (int, int)
        The runs of bad pairs (:func:`_bad_runs`).
    pieces : list of tuple
        Their new pairs (:func:`_stretch_pairs`).

    Returns
    -------
    dict of (j,) arrays
        The columns of :func:`_kept_columns` and :func:`_new_columns`, concatenated.
    """
    parts, pos = [], 0
    for (r0, r1), piece in zip(runs, pieces):
        parts += [_kept_columns(bm, order[pos:r0]), _new_columns(piece)]
        pos = r1 + 1
    parts.append(_kept_columns(bm, order[pos:]))
    return {name: np.concatenate([part[name] for part in parts]) for name in _COLUMNS}


def _point_at(curve, cum, s):
    """Points of a loop at arc lengths ``s``.

    Parameters
    ----------
    curve : (n, 2) float
    cum : (n + 1,) float
        Its cumulative length.
    s : (j,) float

    Returns
    -------
    (j, 2) float
    """
    s = np.mod(s, cum[-1])
    ext = np.vstack([curve, curve[:1]])
    return np.column_stack([np.interp(s, cum, ext[:, 0]), np.interp(s, cum, ext[:, 1])])


def _relaced(bm, c, cum_p, cum_q):
    """The ball-map with the lacing of the columns ``c`` (:func:`_walk_columns`).

    Parameters
    ----------
    bm : BallMap
    c : dict of (j,) arrays
    cum_p, cum_q : (n + 1,), (m + 1,) float
        Cumulative lengths of ``bm.P`` and ``bm.Q``.

    Returns
    -------
    BallMap
        The kept pairs with their own points, disks and normals; the new pairs at their arc
        lengths, with the disk of their chord's midpoint and as "normals" their direction of
        travel (or ``P``'s normal where they stay put).
    """
    old, rep = c["old"], c["rep"]
    p = np.where(rep[:, None], _point_at(bm.P, cum_p, c["sp"]), bm.p[np.maximum(old, 0)])
    q = np.where(rep[:, None], _point_at(bm.Q, cum_q, c["sq"]), bm.q[np.maximum(old, 0)])
    chord = q - p
    clen = np.linalg.norm(chord, axis=1)
    nP = normals(bm.P, closed=True)
    fallback = nP[np.clip(c["vp"], 0, len(bm.P) - 1)]
    direction = np.where(clen[:, None] > 0, chord / np.maximum(clen, 1e-300)[:, None], fallback)
    m = np.where(rep[:, None], 0.5 * (p + q), bm.m[np.maximum(old, 0)])
    r = np.where(rep, 0.5 * clen, bm.r[np.maximum(old, 0)])
    normal_p = np.where(rep[:, None], direction, bm.normal_p[np.maximum(old, 0)])
    normal_q = np.where(rep[:, None], -direction, bm.normal_q[np.maximum(old, 0)])
    return replace(bm, p=p, q=q, m=m, r=r, normal_p=normal_p, normal_q=normal_q, s_p=c["sp"],
                   s_q=c["sq"], vertex_p=c["vp"].astype(bm.vertex_p.dtype),
                   vertex_q=c["vq"].astype(bm.vertex_q.dtype), source=c["src"])
