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
    cum_p = cumulative_length(bm.P, closed=bm.closed)
    cum_q = cumulative_length(bm.Q, closed=bm.closed)
    fails = _run_failures(~np.isfinite(bm.forward.r), cum_p, "P", "not onto", bm.closed)
    fails += _run_failures(~np.isfinite(bm.backward.r), cum_q, "Q", "not onto", bm.closed)
    if len(bm.s_p) >= 2:
        fails += _not_monotone(bm.s_q, bm.length_q, "Q", bm.closed)
        fails += _not_monotone(bm.s_p, bm.length_p, "P", bm.closed)
    fails += _run_failures(_in_own_disk(bm.forward, bm.backward, bm.P, bm.closed), cum_p, "P",
                           "disk not empty", bm.closed)
    fails += _run_failures(_in_own_disk(bm.backward, bm.forward, bm.Q, bm.closed), cum_q, "Q",
                           "disk not empty", bm.closed)
    return Compatibility(ok=not fails, failures=fails, ball_map=bm)


def _run_failures(mask, cum, curve, reason, closed):
    """One failure per run of flagged vertices.

    Parameters
    ----------
    mask : (n,) bool
        Flagged vertices of the curve.
    cum : float array
        Its cumulative length.
    curve, reason : str
        As in :class:`Failure`.
    closed : bool
        Whether runs wrap past vertex 0.

    Returns
    -------
    list of Failure
        From the arc length of each run's first vertex to that of its last.
    """
    return [Failure(curve, float(cum[a]), float(cum[b]), reason) for a, b in _runs(mask, closed)]


def _not_monotone(s, L, curve, closed):
    """Where the lacing's arc lengths on one curve go back, and whether a loop's wind once.

    Parameters
    ----------
    s : (k,) float
        Arc lengths of the pairs on the curve, in lacing order (``k >= 2``).
    L : float
        The curve's length.
    curve : str
        ``"P"`` or ``"Q"``.
    closed : bool

    Returns
    -------
    list of Failure
        A ``"not onto"`` failure over the whole loop when there is no backward step but the
        steps do not add up to one turn; a ``"not monotone"`` one per run of backward steps
        (by more than ``MONOTONE_REL`` of ``L``), from where it ends to where it starts.
    """
    fails = []
    if closed:
        d = np.diff(np.concatenate([s, s[:1]]))
        d = np.mod(d + 0.5 * L, L) - 0.5 * L
        bad = d < -MONOTONE_REL * L
        wind = d.sum() / L
        if not bad.any() and abs(wind - 1.0) > WINDING_ONE_ABS:
            fails.append(Failure(curve, 0.0, L, f"not onto (winds {wind:.3g} times)"))
    else:
        d = np.diff(s)
        bad = d < -MONOTONE_REL * L
    k = len(s)
    for a, b in _runs(bad, closed):
        # the run of backward steps goes from s[a] down to s[b + 1]
        fails.append(Failure(curve, float(s[(b + 1) % k]), float(s[a]), "not monotone"))
    return fails


def _in_own_disk(ow, other, own, closed):
    """The samples whose disk holds a vertex of their own curve.

    Parameters
    ----------
    ow : OneWay
        The map from the vertices of ``own``.
    other : OneWay
        The map the other way (its capsule hierarchy is of ``own``'s segments).
    own : (n, 2) float
        The samples' curve.
    closed : bool

    Returns
    -------
    (n,) bool
        The samples with a finite, positive radius and a vertex of ``own`` inside the disk
        shrunk by ``BALL_EMPTY_REL`` of its radius: every vertex tested against every disk on
        small curves, else the end points of the segments that reach into it.
    """
    fin = np.isfinite(ow.r) & (ow.r > 0)
    nown = len(own)
    bad = np.zeros(nown, dtype=bool)
    if not fin.any():
        return bad
    shrunk = np.where(fin, ow.r * (1.0 - BALL_EMPTY_REL) - ABS_ZERO, 0.0)
    fi = np.flatnonzero(fin)
    if len(fi) * nown <= disks._ALL_PAIRS:  # read at call time: one switch for both
        # every vertex against every disk (the vertices the capsules would find)
        d = own[None, :, :] - ow.m[fi, None, :]
        inside = np.sqrt(np.einsum("kij,kij->ki", d, d)) < shrunk[fi, None]
        bad[fi[inside.any(axis=1)]] = True
        return bad
    samp, seg = _own_tree(other, own, closed).segments_reaching(ow.m, shrunk, fi)
    for v in (seg, (seg + 1) % nown if closed else seg + 1):
        d = np.linalg.norm(own[v] - ow.m[samp], axis=1)
        inside = d < shrunk[samp]
        bad[samp[inside]] = True
    return bad


def _own_tree(other, own, closed):
    """The capsule hierarchy of ``own``: the one ``other`` was found with, else a new one.

    Parameters
    ----------
    other : OneWay
        A map onto ``own``.
    own : (n, 2) float
    closed : bool

    Returns
    -------
    CapsuleTree
    """
    tree = other.ctree
    if tree is None or tree.closed != closed or not np.array_equal(tree.curve, own):
        tree = CapsuleTree(own, closed=closed)
    return tree
