"""Re-lacing a pair that fails the b-compatibility check on short stretches only: the
ball-map's pairs are kept where it passes, and each failing stretch is laced in order
along both curves by arc-length fraction (those pairs travel straight).
"""

from __future__ import annotations

from dataclasses import dataclass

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
        steps[np.abs(steps - L) < NUDGE_REL * L] = 0.0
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
