"""The b-compatibility verdict (paper, section 3): whether the laced ball-map of two curves is
one-to-one and keeps the order along both, and where it fails (:class:`Failure` runs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..tolerances import WINDING_ONE_ABS
from ..contours.curves import cumulative_length
from ..tolerances import ABS_ZERO, BALL_EMPTY_REL, MONOTONE_REL
from .ballmap import BallMap, ball_map
from . import disks
from .disks import CapsuleTree

__all__ = ['Failure', 'Compatibility', 'check_compatibility']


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
                if not bad.any() and abs(wind - 1.0) > WINDING_ONE_ABS:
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
        if len(fi) * nown <= disks._ALL_PAIRS:  # read at call time: one switch for both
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
