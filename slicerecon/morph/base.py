"""What every 2D morph gives: a :class:`Morph` (a correspondence between two curves and a
trajectory for each corresponded pair), the :class:`MorphSpec` a registry entry holds,
sampled paths, and the input preparation the b-morphs and the baselines share.

Curves are ``(n, 2)`` float arrays of ``(x, y)`` mm; loops do not repeat their first point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..contours.curves import as_curve, curve_length, resample
from ..errors import CurveError
from ..tolerances import OVERLAP_REL
from .ballmap import BallMap
from .compatibility import Compatibility
from .paths import Path

__all__ = ['Morph', 'MorphSpec', 'SampledPaths', 'infer_closed', 'DEFAULT_MIN_SAMPLES']


#: Each curve is resampled with at least this many samples before the ball-map (default).
DEFAULT_MIN_SAMPLES = 128


class SampledPaths:
    """Trajectories given as polylines, travelled at uniform arc-length speed.

    For morphs whose trajectories are not one of the paths of section 4.2 (a baseline that
    tracks points through a field, say); it evaluates like :class:`slicerecon.morph.paths.Path`.

    Parameters
    ----------
    samples : (T, k, 2) array_like of float
        ``T >= 2`` points along each of ``k`` trajectories, from ``p`` (first) to ``q``
        (last).
    kind : str
        A name for the kind of path.
    """

    def __init__(self, samples, *, kind: str = "sampled"):
        x = np.asarray(samples, dtype=float)
        if x.ndim != 3 or x.shape[2] != 2 or x.shape[0] < 2:
            raise CurveError(f"samples must be (T, k, 2) float with T >= 2; got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise CurveError("samples hold NaN or infinite values")
        self.kind = kind
        self.samples = x
        seg = np.linalg.norm(np.diff(x, axis=0), axis=-1)           # (T-1, k)
        self.cum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(seg, axis=0)])
        self.length = self.cum[-1].copy()
        self.p, self.q = x[0], x[-1]

    def _locate(self, t):
        ta = np.asarray(t, dtype=float)
        if np.any((ta < 0) | (ta > 1)) or not np.all(np.isfinite(ta)):
            raise CurveError("t must lie in [0, 1]")
        tt = np.atleast_1d(ta)
        j, kk, w = self._locate_s(tt[:, None] * self.length[None, :])
        return ta.ndim == 0, j, kk, w

    def _locate_s(self, s):
        """Polyline edge ``j`` and weight ``w`` of arc lengths ``s`` ``(R, k)``, one column
        per trajectory: the point is ``samples[j, kk] + w (samples[j + 1, kk] - ...)``."""
        T = self.cum.shape[0]
        j = np.clip((self.cum[None, 1:, :] < s[:, None, :]).sum(axis=1), 0, T - 2)  # (R, k)
        kk = np.arange(self.cum.shape[1])[None, :]
        s0, s1 = self.cum[j, kk], self.cum[j + 1, kk]
        w = np.divide(s - s0, s1 - s0, out=np.zeros_like(s), where=s1 > s0)
        return j, kk, w

    def point(self, t):
        """Points at uniform arc-length parameter ``t``: (k, 2) or (T, k, 2)."""
        scalar, j, kk, w = self._locate(t)
        a, b = self.samples[j, kk], self.samples[j + 1, kk]
        out = a + w[..., None] * (b - a)
        return out[0] if scalar else out

    def direction(self, t):
        """Unit direction of the polyline edge at ``t`` (zero where a trajectory is a point)."""
        scalar, j, kk, _ = self._locate(t)
        d = self.samples[j + 1, kk] - self.samples[j, kk]
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        out = np.divide(d, n, out=np.zeros_like(d), where=n > 0)
        return out[0] if scalar else out


@dataclass(frozen=True, eq=False)
class Morph:
    """Corresponded pairs and their trajectories.

    Attributes
    ----------
    method : str
        Registry name of the morph.
    P, Q : (n, 2), (m, 2) float
        The curves as corresponded (after any resampling; ``Q`` possibly reversed).
    closed : bool
        Loops or strokes.
    p, q : (k, 2) float
        The pairs, ordered along both curves.
    path : Path or SampledPaths
        One trajectory per pair (any object with ``point(t)``, ``direction(t)`` and
        ``length`` shaped like :class:`slicerecon.morph.paths.Path`'s).
    path_kind : str
        The kind of path (``"circular"``, ...).
    compatibility : Compatibility or None
        The b-compatibility verdict of the correspondence, where the morph has one.
    ball : BallMap or None
        The ball-map, for the b-morphs (disk centres, radii, arc-length parameters, which
        vertex each pair comes from).
    resampled : bool
        Whether the input curves were resampled before the correspondence (``P`` and ``Q``
        here are then the resampled curves).
    """

    method: str
    P: np.ndarray
    Q: np.ndarray
    closed: bool
    p: np.ndarray
    q: np.ndarray
    path: Path | SampledPaths
    path_kind: str
    compatibility: Compatibility | None = None
    ball: BallMap | None = None
    resampled: bool = False

    def __len__(self):
        return len(self.p)

    def trajectory(self, t):
        """Points of all trajectories at time ``t``.

        Parameters
        ----------
        t : float or (T,) array_like of float in [0, 1]

        Returns
        -------
        (k, 2) float for a scalar ``t`` (the in-between curve), (T, k, 2) for an array.
        """
        return self.path.point(t)

    def tangent(self, t):
        """Unit direction of travel of every trajectory at ``t``; shapes as :meth:`trajectory`.

        For the circular and parabolic b-morphs this is the normal of ``P`` at ``t = 0`` and
        the normal of ``Q`` (towards the gap, negated) at ``t = 1``.
        """
        return self.path.direction(t)

    def frames(self, n: int) -> np.ndarray:
        """``n`` in-between curves at ``t = 0, 1/(n-1), ..., 1`` (both ends included).

        Returns
        -------
        (n, k, 2) float
        """
        n = int(n)
        if n < 2:
            raise CurveError(f"frames needs n >= 2; got {n}")
        return self.trajectory(np.linspace(0.0, 1.0, n))


@dataclass(frozen=True)
class MorphSpec:
    """A registered morph.

    Attributes
    ----------
    name : str
    correspond : callable
        ``correspond(P, Q, *, closed, samples, names) -> Morph`` on validated inputs.
    family : str
        ``"b-morph"`` or ``"baseline"``.
    description : str
        One line, with the paper section.
    """

    name: str
    correspond: Callable[..., Morph]
    family: str
    description: str


def infer_closed(P: np.ndarray, Q: np.ndarray):
    """Guess whether two curves are loops or strokes.

    A curve whose last point repeats its first is a loop (the repeat is dropped).  Otherwise
    the pair is a pair of strokes when their end points coincide (in either order) within
    ``OVERLAP_REL`` of the mean edge length, else a pair of loops.

    Returns
    -------
    P, Q : arrays (a repeated last point removed)
    closed : (bool, bool)
    """
    out, flags = [], []
    for c in (P, Q):
        h = float(np.linalg.norm(np.diff(c, axis=0), axis=1).mean()) if len(c) > 1 else 0.0
        if len(c) > 3 and np.linalg.norm(c[0] - c[-1]) <= OVERLAP_REL * h:
            out.append(c[:-1])
            flags.append(True)
        else:
            out.append(c)
            flags.append(None)
    P, Q = out
    if flags[0] is None and flags[1] is None:
        h = min(float(np.linalg.norm(np.diff(c, axis=0), axis=1).mean()) for c in (P, Q))
        tol = OVERLAP_REL * h
        same = max(np.linalg.norm(P[0] - Q[0]), np.linalg.norm(P[-1] - Q[-1]))
        swap = max(np.linalg.norm(P[0] - Q[-1]), np.linalg.norm(P[-1] - Q[0]))
        stroke = min(same, swap) <= tol
        return P, Q, (not stroke, not stroke)
    flags = [True if f else False for f in flags]
    if flags[0] != flags[1]:
        # one repeats its first point: the other is a loop too unless it is a stroke pairable
        # with nothing; let prepare_pair refuse a loop paired with a stroke with a clear message
        other = 1 if flags[0] else 0
        c = (P, Q)[other]
        flags[other] = True if len(c) >= 3 else False
    return P, Q, tuple(flags)


def _prepare(P, Q, closed, samples, names):
    """Validated curves and their closedness, resampled as ``samples`` says
    (:func:`_resample_pair`; ``False`` or ``0``: as given, without the closedness check)."""
    P = as_curve(P, name=names[0])
    Q = as_curve(Q, name=names[1])
    if closed is None:
        P, Q, closed = infer_closed(P, Q)
    elif isinstance(closed, (bool, np.bool_)):
        closed = (bool(closed), bool(closed))
    if samples is False or samples == 0:
        return P, Q, closed
    _check_closed(P, Q, closed, names)
    P, Q = _resample_pair(P, Q, closed, samples)
    return P, Q, closed


def _check_closed(P, Q, closed, names) -> None:
    """Each curve valid as the loop or stroke ``closed`` says (:func:`as_curve` raises)."""
    for name, c, cl in ((names[0], P, closed[0]), (names[1], Q, closed[1])):
        as_curve(c, name=name, closed=cl)


def _sample_count(L: float, h: float, closed: bool) -> int:
    """Samples of a curve of length ``L`` at spacing about ``h``: at least 3 on a loop, 2 on a stroke."""
    k = int(round(L / h))
    return max(3, k) if closed else max(2, k + 1)


def _resample_pair(P, Q, closed, samples, *, equal: bool = False):
    """``P`` and ``Q`` resampled uniformly in arc length, as every morph samples them.

    ``samples`` None: at the finer of the two input spacings, with at least
    ``DEFAULT_MIN_SAMPLES`` samples per curve; with ``equal``, the same count on both (the
    larger).  An int: that many samples on each.

    Raises
    ------
    CurveError
        An int ``samples`` below 3 for loops or 2 for strokes.
    """
    cp, cq = closed
    if samples is None:
        LP, LQ = curve_length(P, closed=cp), curve_length(Q, closed=cq)
        h = min(LP / max(len(P), DEFAULT_MIN_SAMPLES), LQ / max(len(Q), DEFAULT_MIN_SAMPLES))
        if not equal:
            return resample(P, spacing=h, closed=cp), resample(Q, spacing=h, closed=cq)
        n = max(_sample_count(LP, h, cp), _sample_count(LQ, h, cq))
    else:
        n = int(samples)
        if n < (3 if cp else 2):
            raise CurveError(f"samples must be >= 3 for loops and >= 2 for strokes; got {samples}")
    return resample(P, n=n, closed=cp), resample(Q, n=n, closed=cq)
