"""The seven measures of a 2D morph (paper, section 5), sampled both ways as in section 5.1.

Four measures describe the motion: **travel distance**, **distortion**, **stretch** and
**local acceleration** (unsteadiness).  Three describe "the surface created by linearly
interpolating the morph curves along the z-axis" (section 5.3, figures 11-13): its **surface
area** and its **average** and **maximal squared mean curvature**.  Every function takes a
:class:`slicerecon.morph.morphs.Morph` (any registered method: b-morphs and baselines alike) and
makes the same choices for every method; :func:`measure_pair` corresponds two curves first.

Sampling (section 5.1), the same for every measure and every method
--------------------------------------------------------------------
A morph is a list of pairs ``(p_k, q_k)`` ordered along both curves, with one trajectory
``X_k(t)`` per pair; its in-between curve at time ``t`` is the polyline through the
``X_k(t)``.  Its pairs are wherever the method put them (the ball-map laces samples of both
curves; LI pairs equal counts of uniform samples), so the measures do not use them
directly:

1. **From P.**  Each pair gets its arc-length parameter ``s_k`` on ``P`` (the foot of
   ``p_k`` on the polyline ``P``).  For a loop the ``s_k`` are unwrapped cyclically (each step
   taken in ``(-L/2, L/2]``); where they step back (a correspondence that is not monotone
   along ``P``) they are replaced by their running maximum, and the number of such pairs is
   reported as ``back_steps``.  ``P`` is sampled uniformly at geodesic spacing ``u``: a
   loop at ``n = ceil(L_P / u)`` samples ``s_0 + i L_P / n`` from the first pair's parameter,
   a stroke at ``n = ceil(L_P / u) + 1`` samples from end to end.  A sample at ``s`` between
   the consecutive pairs ``k`` and ``k + 1`` (``s_k <= s < s_{k+1}``) moves along
   ``(1 - a) X_k(t) + a X_{k+1}(t)``, ``a = (s - s_k) / (s_{k+1} - s_k)``: the point that
   divides the edge ``k, k+1`` of the in-between polyline in the same ratio at every time.
   Pairs with equal ``s`` (a fan of the ball-map at a vertex of ``P``) have no width in
   this sampling; the sample after them moves with the last of them.
2. **Weights.**  Sample ``i`` with image ``q_i = X_i(1)`` weighs
   ``w_i = (|p_{i-1} p_i| + |q_{i-1} q_i| + |p_i p_{i+1}| + |q_i q_{i+1}|) / 4``; at the ends of
   a stroke the missing neighbour's terms are 0.
3. **From Q.**  The same morph seen from ``Q`` (pairs swapped, time reversed): ``Q`` sampled
   at the same ``u``, each sample moved by the interpolated trajectories run backwards.
4. Each measure reports the **mean of the two** one-way values.

Time is sampled at ``t = j epsilon``, ``j = 0 .. T``, ``epsilon = 1 / T`` (``steps = T``,
default :data:`DEFAULT_STEPS`); a trajectory is the polyline through its ``T + 1`` points.
The default ``u`` is ``min(L_P, L_Q) / DEFAULT_SAMPLES``; pass the same ``spacing`` to
compare methods on one pair (:func:`measure_pair` and ``slicerecon compare`` do).

Units: lengths in the units of the curves (mm for slice contours), curvatures in 1/unit^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..contours.curves import closest_points, cumulative_length, curve_length
from ..errors import SliceReconError
from ..tolerances import (
    ABS_ZERO,
    DISTORTION_CAP,
    MEASURE_DEGENERATE_REL,
    NUDGE_REL,
    ROUND_OFF_REL,
)

__all__ = [
    "MeasureError",
    "MEASURES",
    "MORPH_MEASURES",
    "MESH_MEASURES",
    "DEFAULT_SAMPLES",
    "common_spacing",
    "DEFAULT_STEPS",
    "DEFAULT_SURFACE_FRAMES",
    "DEFAULT_SURFACE_SAMPLES",
    "Sampling",
    "sample_morph",
    "travel_distance",
    "distortion",
    "stretch",
    "acceleration",
    "stacked_surface",
    "surface_area",
    "average_curvature",
    "maximal_curvature",
    "curve_diameter",
    "morph_measures",
    "measure_pair",
]

#: Default number of samples on the shorter curve: ``u = min(L_P, L_Q) / DEFAULT_SAMPLES``.
DEFAULT_SAMPLES = 512

#: Default number of time steps ``T``: ``epsilon = 1 / T``.
DEFAULT_STEPS = 128

#: Default number of columns of the stacked surface (samples of its departure curve): no more
#: than the registered morphs' pairs per curve at their default sampling (at least 128), so
#: that the surface's vertices are not mostly points on straight chords between pairs (whose
#: cotangent mean curvature alternates between 0 and twice the true value).
DEFAULT_SURFACE_SAMPLES = 128

#: Default number of frames (in-between curves, both ends included) of the stacked surface.
DEFAULT_SURFACE_FRAMES = 65

#: The four motion measures of section 5.2, in the paper's order.
MORPH_MEASURES = ("travel", "distortion", "stretch", "acceleration")

#: The three mesh measures of section 5.3.
MESH_MEASURES = ("area", "mean_sq_curvature", "max_sq_curvature")

#: All seven.
MEASURES = MORPH_MEASURES + MESH_MEASURES


class MeasureError(SliceReconError):
    """A morph that cannot be measured, or a measure option out of range."""


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------

def _check_morph(morph):
    for attr in ("P", "Q", "p", "q", "closed", "trajectory"):
        if not hasattr(morph, attr):
            raise MeasureError(f"morph must be a slicerecon.morph.morphs.Morph; got {type(morph).__name__}")
    if len(morph.p) < 2:
        raise MeasureError(f"morph must have at least 2 pairs; got {len(morph.p)}")
    return morph


def common_spacing(P, Q, *, closed: bool, samples: int = DEFAULT_SAMPLES) -> float:
    """The geodesic spacing ``u`` a pair's morphs are measured at, mm.

    ``u = min(L_P, L_Q) / samples`` from the input curves' lengths, so that every morph of
    one pair (and every slice pair of a comparison) shares it (section 5.1).

    >>> t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    >>> round(common_spacing(np.c_[np.cos(t), np.sin(t)], 2 * np.c_[np.cos(t), np.sin(t)],
    ...                      closed=True) * 512 / (2 * np.pi), 4)
    1.0
    """
    return min(curve_length(P, closed=closed), curve_length(Q, closed=closed)) / samples


def _check_spacing(spacing, morph, default: int = DEFAULT_SAMPLES) -> float:
    if spacing is None:
        return common_spacing(morph.P, morph.Q, closed=morph.closed, samples=default)
    try:
        u = float(spacing)
    except (TypeError, ValueError):
        raise MeasureError(f"spacing must be a positive length; got {spacing!r}") from None
    if not (math.isfinite(u) and u > 0):
        raise MeasureError(f"spacing must be a positive length; got {spacing!r}")
    return u


def _check_int(value, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise MeasureError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def _check_height(height) -> float | None:
    if height is None:
        return None
    try:
        h = float(height)
    except (TypeError, ValueError):
        raise MeasureError(f"height must be a positive length; got {height!r}") from None
    if not (math.isfinite(h) and h > 0):
        raise MeasureError(f"height must be a positive length; got {height!r}")
    return h


# --------------------------------------------------------------------------------------
# section 5.1: the two-way sampling
# --------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Sampling:
    """One way of section 5.1: uniform samples of the departure curve and their trajectories.

    Attributes
    ----------
    side : str
        ``"P"`` (departure ``P``, time as in the morph) or ``"Q"`` (departure ``Q``, time
        reversed).
    X : (T + 1, n, 2) float
        ``X[j, i]`` is sample ``i`` at time ``j / T``; ``X[0]`` lies on the departure curve,
        ``X[-1]`` on the arrival curve.
    closed : bool
        Loops (sample ``n - 1`` neighbours sample 0) or strokes.
    spacing : float
        The geodesic spacing of the samples on the departure curve (``L / n`` for a loop,
        ``L / (n - 1)`` for a stroke; at most the requested ``u``).
    weights : (n,) float
        The weights ``w_i`` of section 5.1.
    back_steps : int
        Pairs whose parameter on the departure curve stepped back and was raised to the
        running maximum (0 for a correspondence monotone along that curve).
    """

    side: str
    X: np.ndarray
    closed: bool
    spacing: float
    weights: np.ndarray
    back_steps: int

    @property
    def n(self) -> int:
        return self.X.shape[1]


def _arc_parameters(points: np.ndarray, curve: np.ndarray, closed: bool) -> np.ndarray:
    """Arc length of the foot of each point on the polyline ``curve``."""
    _, _, seg, u = closest_points(points, curve, closed=closed, chunk=256)
    cum = cumulative_length(curve, closed=closed)
    lens = np.diff(cum)
    return cum[seg] + u * lens[seg]


def _times(steps: int) -> np.ndarray:
    return np.linspace(0.0, 1.0, steps + 1)


def sample_morph(morph, *, side: str = "P", spacing=None, steps: int = DEFAULT_STEPS,
                 times=None) -> Sampling:
    """Uniform samples of one curve of a morph and their trajectories (section 5.1).

    Parameters
    ----------
    morph : Morph
        Any registered morph.
    side : {"P", "Q"}
        The departure curve.  ``"Q"`` samples ``Q`` and runs every trajectory backwards.
    spacing : float, optional
        Geodesic sample spacing ``u``; default ``min(L_P, L_Q) / DEFAULT_SAMPLES``.
    steps : int
        Time steps ``T >= 1`` (``epsilon = 1 / T``).
    times : (T + 1,) array_like of float in [0, 1], optional
        Explicit increasing times instead of ``steps`` (the stacked surface uses its own).

    Returns
    -------
    Sampling

    Notes
    -----
    The construction (arc-length parameters of the pairs, their monotone envelope, the
    linear interpolation of neighbouring trajectories) is given in the module notes.

    Examples
    --------
    >>> from slicerecon.morph.morphs import correspond
    >>> t = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> s = sample_morph(correspond(c, 2 * c, method="linear", samples=False), spacing=0.05)
    >>> s.X.shape[0], bool(np.allclose(np.linalg.norm(s.X[-1], axis=1), 2, atol=1e-3))
    (129, True)
    """
    morph = _check_morph(morph)
    if side not in ("P", "Q"):
        raise MeasureError(f"side must be 'P' or 'Q'; got {side!r}")
    u = _check_spacing(spacing, morph)
    if times is None:
        tt = _times(_check_int(steps, "steps", 1))
    else:
        tt = np.asarray(times, dtype=float)
        if tt.ndim != 1 or tt.size < 2 or np.any(np.diff(tt) <= 0) or tt[0] < 0 or tt[-1] > 1:
            raise MeasureError("times must be an increasing (T + 1,) array in [0, 1] with T >= 1")
    closed = bool(morph.closed)
    curve, pts = (morph.P, morph.p) if side == "P" else (morph.Q, morph.q)
    L = curve_length(curve, closed=closed)
    if L <= ABS_ZERO:
        raise MeasureError(f"curve {side} has zero length")
    s = _arc_parameters(np.asarray(pts, dtype=float), curve, closed)
    K = len(s)
    if closed:
        d = np.diff(s)
        d = np.mod(d + 0.5 * L, L) - 0.5 * L
        s = s[0] + np.concatenate([[0.0], np.cumsum(d)])
    env = np.maximum.accumulate(s)
    back = int(np.count_nonzero(env > s + NUDGE_REL * L))
    if closed:
        env = np.minimum(env, env[0] + L)
        knots = np.concatenate([env, [env[0] + L]])
        nxt = np.concatenate([np.arange(1, K), [0]])
        n = max(3, int(math.ceil(L / u - ROUND_OFF_REL)))
        samp = env[0] + L * np.arange(n) / n
        h = L / n
    else:
        knots = env
        nxt = np.arange(1, K + 1)
        n = max(2, int(math.ceil(L / u - ROUND_OFF_REL)) + 1)
        samp = np.linspace(0.0, L, n)
        h = L / (n - 1)
    k = np.clip(np.searchsorted(knots, samp, side="right") - 1, 0, len(knots) - 2)
    lo, hi = knots[k], knots[k + 1]
    a = np.clip(np.divide(samp - lo, hi - lo, out=np.zeros_like(samp), where=hi > lo), 0.0, 1.0)
    i0 = k
    i1 = nxt[k]
    traj = np.asarray(morph.trajectory(tt if side == "P" else 1.0 - tt[::-1]), dtype=float)
    if side == "Q":
        traj = traj[::-1]
    X = (1.0 - a)[None, :, None] * traj[:, i0] + a[None, :, None] * traj[:, i1]
    return Sampling(side, X, closed, h, _weights(X[0], X[-1], closed), back)


def _weights(p: np.ndarray, q: np.ndarray, closed: bool) -> np.ndarray:
    """``w_i`` of section 5.1 (missing neighbours of stroke ends count 0)."""
    dp = np.linalg.norm(np.diff(p, axis=0), axis=1)
    dq = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if closed:
        dp = np.append(dp, np.linalg.norm(p[0] - p[-1]))
        dq = np.append(dq, np.linalg.norm(q[0] - q[-1]))
        e = dp + dq  # edge i joins samples i and i + 1
        return 0.25 * (e + np.roll(e, 1))
    e = dp + dq
    w = np.zeros(len(p))
    w[:-1] += e
    w[1:] += e
    return 0.25 * w


def _mean(values: np.ndarray, weights: np.ndarray) -> float:
    W = weights.sum()
    if not W > 0:
        return 0.0
    return float(np.dot(values, weights) / W)


def _both(morph, spacing, steps):
    u = _check_spacing(spacing, _check_morph(morph))
    return (sample_morph(morph, side="P", spacing=u, steps=steps),
            sample_morph(morph, side="Q", spacing=u, steps=steps))


def _segment_ends(X: np.ndarray, closed: bool):
    """The two ends of every segment between consecutive samples: (T+1, s, 2) each."""
    if closed:
        return X, np.roll(X, -1, axis=1)
    return X[:, :-1], X[:, 1:]


def _per_sample(seg_values: np.ndarray, closed: bool) -> np.ndarray:
    """Mean of the values of the one or two segments at each sample."""
    if closed:
        return 0.5 * (seg_values + np.roll(seg_values, 1))
    out = np.empty(len(seg_values) + 1)
    out[0], out[-1] = seg_values[0], seg_values[-1]
    out[1:-1] = 0.5 * (seg_values[:-1] + seg_values[1:])
    return out


# --------------------------------------------------------------------------------------
# section 5.2: the four motion measures, per sample
# --------------------------------------------------------------------------------------

def _travel_per_sample(S: Sampling) -> np.ndarray:
    return np.linalg.norm(np.diff(S.X, axis=0), axis=-1).sum(axis=0)


def _cross(u, v):
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _quad_area(a0, b0, b1, a1):
    """Area of the quads ``a0 b0 b1 a1`` swept by the segment ``a0 b0`` moving to ``a1 b1``.

    ``|(b1 - a0) x (a1 - b0)| / 2`` (the shoelace formula) where the two segments do not
    cross; where they cross (the segment turns about a point inside it, as at a crossing of
    ``P`` and ``Q``) the quad is a bow-tie and its area is that of its two lobes.
    """
    area = 0.5 * np.abs(_cross(b1 - a0, a1 - b0))
    e0, e1 = b0 - a0, b1 - a1
    den = _cross(e0, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = _cross(a1 - a0, e1) / den
        mu = _cross(a1 - a0, e0) / den
    tie = (np.abs(den) > ABS_ZERO) & (lam > 0) & (lam < 1) & (mu > 0) & (mu < 1)
    if np.any(tie):
        x = a0[tie] + lam[tie][:, None] * e0[tie]
        area[tie] = 0.5 * (np.abs(_cross(a0[tie] - x, a1[tie] - x))
                           + np.abs(_cross(b0[tie] - x, b1[tie] - x)))
    return area


def _distortion_per_sample(S: Sampling) -> np.ndarray:
    A, B = _segment_ends(S.X, S.closed)            # p_t, p'_t over all t
    L = np.linalg.norm(B - A, axis=-1)              # (T+1, s)
    Vp = np.linalg.norm(np.diff(A, axis=0), axis=-1)  # (T, s)
    Vq = np.linalg.norm(np.diff(B, axis=0), axis=-1)
    num = 0.25 * (L[:-1] + L[1:]) * (Vp + Vq)
    area = _quad_area(A[:-1], B[:-1], B[1:], A[1:])
    scale = S.spacing * max(float(np.mean(Vp)), ABS_ZERO)
    moving = num > ABS_ZERO * scale
    ratio = np.ones_like(num)
    ratio[moving] = num[moving] / np.maximum(area[moving], num[moving] / DISTORTION_CAP)
    return _per_sample((ratio - 1.0).mean(axis=0), S.closed)


def _stretch_total(S: Sampling) -> float:
    A, B = _segment_ends(S.X, S.closed)
    L = np.linalg.norm(B - A, axis=-1)
    return float(np.abs(np.diff(L, axis=0)).sum())


def _barycentric(a, b, c, x):
    """Barycentric coordinates (..., 3) of x in triangles (a, b, c) and a degeneracy mask.

    Degenerate: the height of ``c`` over the line ``ab`` is at most ``MEASURE_DEGENERATE_REL``
    times the longer of the steps ``a -> x`` and ``b -> c``.
    """
    e1, e2, v = b - a, c - a, x - a
    det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    step = np.maximum(np.linalg.norm(v, axis=-1), np.linalg.norm(c - b, axis=-1))
    bad = np.abs(det) <= MEASURE_DEGENERATE_REL * np.linalg.norm(e1, axis=-1) * step
    safe = np.where(bad, 1.0, det)
    l1 = (v[..., 0] * e2[..., 1] - v[..., 1] * e2[..., 0]) / safe
    l2 = (e1[..., 0] * v[..., 1] - e1[..., 1] * v[..., 0]) / safe
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1), bad


def _acceleration_per_sample(S: Sampling):
    X = S.X
    left = np.roll(X, 1, axis=1)
    right = np.roll(X, -1, axis=1)
    a, head = X[:-1], X[1:]                         # velocity p_t -> p_{t+e}
    BL, badL = _barycentric(a, left[:-1], left[1:], head)
    BR, badR = _barycentric(a, right[:-1], right[1:], head)
    G = np.linalg.norm(BL - BR, axis=-1)            # (T, n)
    v = head - a
    against = ((np.einsum("tij,tij->ti", v, left[1:] - left[:-1]) < 0)
               | (np.einsum("tij,tij->ti", v, right[1:] - right[:-1]) < 0))
    bad = badL | badR | against
    G[bad] = 0.0
    g = 0.5 * (G[:-1] + G[1:])                      # g_t at the interior times
    m = g.sum(axis=0) / (X.shape[0] - 1)
    weights = S.weights.copy()
    if not S.closed:
        weights[[0, -1]] = 0.0                      # stroke ends have one neighbour only
        bad[:, [0, -1]] = False
    return m, weights, int(np.count_nonzero(bad))


def travel_distance(morph, *, spacing=None, steps: int = DEFAULT_STEPS) -> float:
    """Average travel distance of the morph (section 5.2), two-way weighted.

    Parameters
    ----------
    morph : Morph
    spacing : float, optional
        Geodesic sample spacing ``u`` (default ``min(L_P, L_Q) / DEFAULT_SAMPLES``).
    steps : int
        Time steps ``T``.

    Returns
    -------
    float
        ``m_i = sum_j |X_i((j+1) e) - X_i(j e)|``, the arc length of the sample's trajectory
        as the polyline through its ``T + 1`` points (exact for straight paths, short by
        about ``phi^2 / (24 T^2)`` of an arc turning by ``phi``), averaged with the weights
        ``w_i`` from ``P`` and from ``Q`` and the two averages averaged.  Curve units.

    Examples
    --------
    >>> from slicerecon.morph.morphs import correspond
    >>> t = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> round(travel_distance(correspond(c, 2 * c, method="linear", samples=False)), 3)
    1.0
    """
    SP, SQ = _both(morph, spacing, steps)
    return 0.5 * (_mean(_travel_per_sample(SP), SP.weights) + _mean(_travel_per_sample(SQ), SQ.weights))


def distortion(morph, *, spacing=None, steps: int = DEFAULT_STEPS) -> float:
    """Average distortion ``1 / cos(theta) - 1`` of the morph (section 5.2), two-way weighted.

    Parameters
    ----------
    morph : Morph
    spacing, steps
        As for :func:`travel_distance`.

    Returns
    -------
    float
        Dimensionless; 0 when every sample moves along the normal of the evolving curve.

    Notes
    -----
    For consecutive samples ``p, p'`` and a time step ``t -> t + e`` the paper's ratio is

    ``r = (L(p, t) + L(p, t + e)) / 2 * (V(p, t) + V(p', t)) / 2 / Area(p_t p'_t p'_{t+e} p_{t+e})``

    with ``L`` the length of ``p_t p'_t``, ``V`` that of ``p_t p_{t+e}`` and the quad's area
    from its diagonals, ``|(p'_{t+e} - p_t) x (p_{t+e} - p'_t)| / 2``; where the segments
    ``p_t p'_t`` and ``p_{t+e} p'_{t+e}`` cross (the segment turns about a point inside it,
    which happens at a crossing of ``P`` and ``Q``) the quad is a bow-tie and its area is the
    sum of its two lobes, so that such a segment scores at most ``r = 2`` instead of a
    near-zero area.  For a parallelogram
    swept at angle ``theta`` from the normal ``r = 1 / cos(theta)``; a trapezoid swept along
    the normal (a uniform scaling) gives ``r = 1``.  The paper sums ``r`` over the time
    steps; here each segment scores the time average ``e sum_t (r - 1)``, so that a
    distortion-free morph scores 0 and the number of steps does not scale the value.  A
    sample scores the mean of its one or two segments.  Choices for degenerate quads: a
    quad whose numerator is below ``ABS_ZERO`` times ``u`` times the mean step length (the
    two samples do not move, or the segment has collapsed) has ``r = 1``; otherwise ``r`` is
    capped at ``DISTORTION_CAP`` (motion along the curve, a quad of zero area).
    """
    SP, SQ = _both(morph, spacing, steps)
    return 0.5 * (_mean(_distortion_per_sample(SP), SP.weights)
                  + _mean(_distortion_per_sample(SQ), SQ.weights))


def stretch(morph, *, spacing=None, steps: int = DEFAULT_STEPS) -> float:
    """Stretch ``S(P, Q)`` of the morph (section 5.2): total variation of the segment lengths.

    Parameters
    ----------
    morph : Morph
    spacing, steps
        As for :func:`travel_distance`.

    Returns
    -------
    float
        Curve units.  From ``P``: ``S_P = sum_t sum_p |L(p, t + e) - L(p, t)|`` over the
        segments ``p p'`` between consecutive samples of ``P``; from ``Q`` the same,
        ``S_Q``.  The paper's formula adds the two; this returns their mean
        ``(S_P + S_Q) / 2``, so that a uniform scaling of a loop by a factor ``k`` (linear
        b-morph between concentric circles) gives the perimeter change ``(k - 1) L_P``.
        Unlike the other motion measures this one is a sum over the curve, as the paper
        writes it (its segment lengths are the integration element), not a weighted mean.

    Examples
    --------
    >>> from slicerecon.morph.morphs import correspond
    >>> t = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> round(stretch(correspond(c, 2 * c, method="linear", samples=False)) / (2 * np.pi), 4)
    1.0
    """
    SP, SQ = _both(morph, spacing, steps)
    return 0.5 * (_stretch_total(SP) + _stretch_total(SQ))


def acceleration(morph, *, spacing=None, steps: int = DEFAULT_STEPS) -> float:
    """Local acceleration (unsteadiness) of the morph (section 5.2, figure 8), two-way weighted.

    Parameters
    ----------
    morph : Morph
    spacing, steps
        As for :func:`travel_distance`.

    Returns
    -------
    float
        Dimensionless; 0 for a rigid translation and for motions mirror-symmetric about
        each sample's trajectory (concentric circles).

    Notes
    -----
    The construction, made precise.  For sample ``p`` with left and right neighbours
    ``p-`` and ``p+`` (the previous and next samples along the departure curve), and a time
    step ``t -> t + e``, the velocity is the vector from ``p_t`` to ``p_{t+e}``.  Its left
    triangle is ``L_t = (p_t, p-_t, p-_{t+e})`` and its right triangle
    ``R_t = (p_t, p+_t, p+_{t+e})``: the corner of the space-time quad on each side of the
    trajectory edge that does not hold that edge (figure 8).  ``B_L`` and ``B_R`` are the
    barycentric coordinates (three numbers summing to 1) of the velocity's head
    ``p_{t+e}`` in ``L_t`` and in ``R_t``; both are ``(1, -1, 1)`` when the neighbours move
    by the same vector as ``p``.  With ``G_t = |B_L - B_R|`` (Euclidean norm),
    ``g_t = (G_{t-e} + G_t) / 2`` at the interior times, and the sample scores the time
    average ``m = e sum_t g_t`` (the paper sums ``g_t``; the factor ``e`` keeps the number
    of steps from scaling the value).  A step where either triangle is degenerate (the
    height of ``p-_{t+e}`` over the line ``p_t p-_t`` at most ``MEASURE_DEGENERATE_REL``
    times the longer of the steps of ``p`` and ``p-``: a neighbour that hardly moves while
    ``p`` does, or that moves along the segment, where the coordinates grow without bound)
    contributes ``G_t = 0``, and so does a step where a neighbour moves against ``p``
    (negative dot product of the two steps: a crossing of ``P`` and ``Q`` lies between
    them, where the trajectories shrink to points and turn round, and the coordinates
    relative to the far side would score the sign change, not unsteadiness);
    :func:`morph_measures` counts these steps.  The two end samples of a stroke have one neighbour and get weight 0.
    The coordinates are a first difference across neighbours: for a smooth non-rigid
    motion the value shrinks with the sample spacing ``u``, so methods are compared at one
    ``u`` (as this module's defaults and ``slicerecon compare`` do), not across spacings.
    """
    SP, SQ = _both(morph, spacing, steps)
    out = []
    for S in (SP, SQ):
        m, w, _ = _acceleration_per_sample(S)
        out.append(_mean(m, w))
    return 0.5 * (out[0] + out[1])


# --------------------------------------------------------------------------------------
# section 5.3: the stacked surface and its three measures
# --------------------------------------------------------------------------------------

def curve_diameter(curve) -> float:
    """Largest distance between two points of a curve, in its units.

    Parameters
    ----------
    curve : (n, 2) array_like of float

    Examples
    --------
    >>> curve_diameter([[0, 0], [3, 0], [3, 4], [0, 4]])
    5.0
    """
    from scipy.spatial import ConvexHull, QhullError
    from scipy.spatial.distance import pdist

    c = np.asarray(curve, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
        raise MeasureError(f"curve must be (n, 2) float with n >= 2; got {c.shape}")
    try:
        pts = c[ConvexHull(c).vertices]
    except (QhullError, ValueError):
        # collinear points: the extremes along the principal direction
        x = c - c.mean(axis=0)
        d = np.linalg.svd(x, full_matrices=False)[2][0]
        proj = x @ d
        pts = c[[int(np.argmin(proj)), int(np.argmax(proj))]]
    return float(pdist(pts).max())


def _default_height(morph) -> float:
    return 0.5 * (curve_diameter(morph.P) + curve_diameter(morph.Q))


def stacked_surface(morph, *, side: str = "P", columns: int = DEFAULT_SURFACE_SAMPLES,
                    frames: int = DEFAULT_SURFACE_FRAMES, height=None):
    """The surface that stacks the morph curves along z (section 5.3, figures 11-13).

    Parameters
    ----------
    morph : Morph
    side : {"P", "Q"}
        Whose uniform samples (section 5.1) are the columns of the surface.
    columns : int
        Samples of the departure curve (section 5.1's uniform sampling, at spacing
        ``L / columns`` on a loop, ``L / (columns - 1)`` on a stroke): the same count on
        ``P`` and on ``Q``, so that neither side samples its curve more finely than the
        morph's pairs do (between two pairs the in-between curve is a straight chord, and
        the cotangent mean curvature of vertices on chords alternates between 0 and twice
        the curvature of the vertices at pairs).
    frames : int
        In-between curves stacked, both ends included (``>= 3``), at
        ``t = j / (frames - 1)``.
    height : float, optional
        The distance in z from ``P`` to ``Q``; default the mean of the two curves'
        diameters (:func:`curve_diameter`), so the surface has the proportions of the
        paper's figures.

    Returns
    -------
    V : (frames * n, 3) float
        Vertex ``j * n + i`` is sample ``i`` at time ``t_j``, at ``z = t_j * height`` on the
        side of ``P`` (``side="P"``) and at ``z = (1 - t_j) * height`` on the side of ``Q``,
        so both sides give the same surface with ``P`` at ``z = 0``.
    F : (m, 3) int
        Each quad between consecutive samples and consecutive frames split along the
        diagonal from sample ``i`` at ``t_j`` to sample ``i + 1`` at ``t_{j+1}``; for loops
        of ``P`` turning counter-clockwise the normals point away from the inside.
    interior : (frames * n,) bool
        Vertices off the surface's boundary (not on the first or last frame, nor an end
        column of a stroke): where the mean curvature is a curvature.
    """
    morph = _check_morph(morph)
    frames = _check_int(frames, "frames", 3)
    h = _check_height(height)
    if h is None:
        h = _default_height(morph)
    columns = _check_int(columns, "columns", 3)
    closed = bool(morph.closed)
    L = curve_length(morph.P if side == "P" else morph.Q, closed=closed)
    tt = _times(frames - 1)
    S = sample_morph(morph, side=side, spacing=L / (columns if closed else columns - 1), times=tt)
    X = S.X
    n = X.shape[1]
    z = (tt if side == "P" else 1.0 - tt) * h
    V = np.concatenate([X, np.broadcast_to(z[:, None, None], (frames, n, 1))], axis=2).reshape(-1, 3)
    i = np.arange(n if S.closed else n - 1)
    i1 = (i + 1) % n
    j = np.arange(frames - 1)[:, None]
    a, b = j * n + i, j * n + i1
    c, d = (j + 1) * n + i1, (j + 1) * n + i
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    if side == "Q":
        F = F[:, ::-1]     # z runs the other way: keep the normals on the same side
    interior = np.zeros((frames, n), dtype=bool)
    interior[1:-1] = True
    if not S.closed:
        interior[:, [0, -1]] = False
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int64), interior.ravel()


def _surface_measures(morph, side, columns, frames, height, backend) -> dict:
    from . import geometry

    V, F, interior = stacked_surface(morph, side=side, columns=columns, frames=frames, height=height)
    H = geometry._mean_curvature(V, F, backend)
    A = geometry.vertex_areas(V, F)
    ok = interior & (A > 0) & np.isfinite(H)
    H2 = H[ok] ** 2
    return {"area": geometry.surface_area(V, F, backend=backend),
            "mean_sq_curvature": float(np.dot(A[ok], H2) / A[ok].sum()) if ok.any() else float("nan"),
            "max_sq_curvature": float(H2.max()) if ok.any() else float("nan"),
            "n_skipped": int(np.count_nonzero(interior & ~ok))}


def _mesh_two_way(morph, key, columns, frames, height, backend) -> float:
    _check_morph(morph)
    h = _check_height(height) or _default_height(morph)
    vals = [_surface_measures(morph, s, columns, frames, h, backend)[key] for s in ("P", "Q")]
    return 0.5 * (vals[0] + vals[1])


_MESH_DOC = """
    Parameters
    ----------
    morph : Morph
    columns, frames, height
        As for :func:`stacked_surface`.
    backend : {{"igl", "meshlab"}}
        Which library computes the area and mean curvature (:mod:`slicerecon.measure.geometry`).

    Returns
    -------
    float
        {what}, the mean of the surfaces built on the samples of ``P`` and of ``Q``.
    """


def surface_area(morph, *, columns: int = DEFAULT_SURFACE_SAMPLES,
                 frames: int = DEFAULT_SURFACE_FRAMES, height=None, backend: str = "igl") -> float:
    return _mesh_two_way(morph, "area", columns, frames, height, backend)


def average_curvature(morph, *, columns: int = DEFAULT_SURFACE_SAMPLES,
                      frames: int = DEFAULT_SURFACE_FRAMES, height=None, backend: str = "igl") -> float:
    return _mesh_two_way(morph, "mean_sq_curvature", columns, frames, height, backend)


def maximal_curvature(morph, *, columns: int = DEFAULT_SURFACE_SAMPLES,
                      frames: int = DEFAULT_SURFACE_FRAMES, height=None, backend: str = "igl") -> float:
    return _mesh_two_way(morph, "max_sq_curvature", columns, frames, height, backend)


surface_area.__doc__ = ("Surface area of the stacked surface (section 5.3), area units.\n"
                        + _MESH_DOC.format(what="Its area"))
average_curvature.__doc__ = (
    "Average squared mean curvature of the stacked surface (section 5.3), 1/unit^2.\n"
    + _MESH_DOC.format(what="``sum A_i H_i^2 / sum A_i`` over the interior vertices (mixed "
                            "Voronoi areas ``A_i``; boundary vertices excluded, where the "
                            "cotangent formula is not a curvature)"))
maximal_curvature.__doc__ = (
    "Maximal squared mean curvature of the stacked surface (section 5.3), 1/unit^2.\n"
    + _MESH_DOC.format(what="The largest ``H_i^2`` over the interior vertices"))


# --------------------------------------------------------------------------------------
# all seven
# --------------------------------------------------------------------------------------

def morph_measures(morph, *, spacing=None, steps: int = DEFAULT_STEPS,
                   columns: int = DEFAULT_SURFACE_SAMPLES, frames: int = DEFAULT_SURFACE_FRAMES,
                   height=None, backend: str = "igl") -> dict:
    """All seven measures of one morph, with the one-way values and the sampling used.

    Parameters
    ----------
    morph : Morph
    spacing, steps
        As for :func:`travel_distance`.
    columns, frames, height, backend
        As for :func:`surface_area`.

    Returns
    -------
    dict
        JSON-ready: ``"travel"``, ``"distortion"``, ``"stretch"``, ``"acceleration"``,
        ``"area"``, ``"mean_sq_curvature"``, ``"max_sq_curvature"`` (the two-way values the
        single functions return); ``"from_P"`` and ``"from_Q"`` with the one-way values;
        ``"sampling"``: ``spacing`` (requested ``u``), ``columns``, ``steps``, ``frames``, ``height``,
        ``n_P``, ``n_Q`` (samples), ``back_steps_P``, ``back_steps_Q``,
        ``degenerate_steps`` (acceleration steps skipped) and ``skipped_vertices``
        (interior surface vertices with no finite curvature).
    """
    morph = _check_morph(morph)
    u = _check_spacing(spacing, morph)
    columns = _check_int(columns, "columns", 3)
    steps = _check_int(steps, "steps", 1)
    frames = _check_int(frames, "frames", 3)
    h = _check_height(height) or _default_height(morph)
    one = {}
    degenerate = skipped = 0
    samplings = {}
    for side in ("P", "Q"):
        S = sample_morph(morph, side=side, spacing=u, steps=steps)
        samplings[side] = S
        acc, w_acc, nbad = _acceleration_per_sample(S)
        degenerate += nbad
        surf = _surface_measures(morph, side, columns, frames, h, backend)
        skipped += surf.pop("n_skipped")
        one[side] = {"travel": _mean(_travel_per_sample(S), S.weights),
                     "distortion": _mean(_distortion_per_sample(S), S.weights),
                     "stretch": _stretch_total(S),
                     "acceleration": _mean(acc, w_acc), **surf}
    out = {k: 0.5 * (one["P"][k] + one["Q"][k]) for k in MEASURES}
    out["from_P"], out["from_Q"] = one["P"], one["Q"]
    out["sampling"] = {"spacing": u, "columns": columns, "steps": steps, "frames": frames, "height": h,
                       "n_P": samplings["P"].n, "n_Q": samplings["Q"].n,
                       "back_steps_P": samplings["P"].back_steps,
                       "back_steps_Q": samplings["Q"].back_steps,
                       "degenerate_steps": degenerate, "skipped_vertices": skipped,
                       "backend": backend}
    return out


def measure_pair(P, Q, *, method: str = "circular", closed=None, samples=None, **options) -> dict:
    """Correspond two curves with a registered morph and return :func:`morph_measures`.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with shared end points.
    method, closed, samples
        As for :func:`slicerecon.morph.morphs.correspond`.
    **options
        ``spacing``, ``steps``, ``columns``, ``frames``, ``height``, ``backend`` of
        :func:`morph_measures`.  The default spacing comes from the input curves, so that
        every method is sampled alike.

    Returns
    -------
    dict
        As :func:`morph_measures`, with ``"method"``.
    """
    from ..contours.curves import as_curve
    from ..morph.morphs import correspond

    mo = correspond(P, Q, method=method, closed=closed, samples=samples)
    Pa, Qa = as_curve(P, name="P"), as_curve(Q, name="Q")
    L = min(curve_length(Pa, closed=mo.closed), curve_length(Qa, closed=mo.closed))
    if options.get("spacing") is None:
        options["spacing"] = L / DEFAULT_SAMPLES
    out = morph_measures(mo, **options)
    out["method"] = method
    return out
