"""CP, closest projection (paper, section 2): each sample of P to its closest point on Q,
straight paths; its verdict says where Q is not reached (a tear).
"""

from __future__ import annotations

import numpy as np

from ...contours.curves import (
    closest_points,
    cumulative_length,
)
from ...tolerances import (
    CP_JUMP_RATIO,
    MONOTONE_REL,
    WINDING_ONE_ABS,
)
from ..base import (
    Morph,
)
from ..compatibility import Compatibility, Failure, _runs
from .common import _inputs, _straight

__all__ = ['closest_projection']


def _cp_verdict(P, Q, closed, p, q, seg, u):
    """Monotone and onto checks of a closest-projection map, as a Compatibility."""
    cumQ = cumulative_length(Q, closed=closed)
    LQ = float(cumQ[-1])
    sq = cumQ[seg] + u * (cumQ[seg + 1] - cumQ[seg])
    cumP = cumulative_length(P, closed=closed)
    fails = []
    if closed:
        d = np.mod(np.diff(np.concatenate([sq, sq[:1]])) + 0.5 * LQ, LQ) - 0.5 * LQ
    else:
        d = np.diff(sq)
    back = d < -MONOTONE_REL * LQ
    k = len(p)
    for a, b in _runs(back, closed):
        fails.append(Failure("P", float(cumP[a]), float(cumP[(b + 1) % k]), "not monotone"))
    # a jump of the foot much longer than the step on P tears Q: the stretch between is missed
    dp = np.linalg.norm(np.diff(np.vstack([p, p[:1]]) if closed else p, axis=0), axis=1)
    dq = np.linalg.norm(np.diff(np.vstack([q, q[:1]]) if closed else q, axis=0), axis=1)
    jump = np.flatnonzero((dq > CP_JUMP_RATIO * dp) & (np.abs(d) > 0))
    for i in jump:
        a, b = sq[i], sq[(i + 1) % k]
        lo, hi = (a, b) if d[i] >= 0 else (b, a)
        fails.append(Failure("Q", float(lo), float(hi), "not onto"))
    if closed and not back.any():
        wind = d.sum() / LQ
        if abs(wind - 1.0) > WINDING_ONE_ABS:
            fails.append(Failure("Q", 0.0, LQ, f"not onto (winds {wind:.3g} times)"))
    return Compatibility(ok=not fails, failures=fails, ball_map=None)


def closest_projection(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Closest Projection (CP, paper section 2): each sample of ``P`` to its closest point on ``Q``.

    Parameters
    ----------
    P, Q, closed, samples, names
        As for :func:`slicerecon.morph.morphs.correspond` (``samples=None``: a common spacing).

    Returns
    -------
    Morph
        One pair per sample of ``P``, in order along ``P``; ``q`` the exact closest point on the
        polyline ``Q`` (:func:`slicerecon.contours.curves.closest_points`); straight trajectories.
        ``compatibility`` says where the map is not monotone along ``Q`` (it folds back:
        ``P`` crosses the medial axis of the gap side of ``Q``) and where it tears ``Q`` (a
        foot jumps more than ``CP_JUMP_RATIO`` times the step on ``P``: the stretch of ``Q``
        between is reached by no sample, the map is not onto).  The map is not symmetric.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = closest_projection(2 * c, c, samples=False)   # radially onto the vertices
    >>> bool(np.allclose(mo.q, c, atol=1e-12)), mo.compatibility.summary()
    (True, 'b-compatible')
    """
    P, Q, closed, resampled = _inputs(P, Q, closed, samples, names, equal=False)
    q, _, seg, u = closest_points(P, Q, closed=closed)
    if not closed:
        q[0], q[-1] = Q[0], Q[-1]
        seg[0], u[0] = 0, 0.0
        seg[-1], u[-1] = len(Q) - 2, 1.0
    verdict = _cp_verdict(P, Q, closed, P, q, seg, u)
    return _straight("cp", P, Q, closed, P.copy(), q, resampled, verdict)
