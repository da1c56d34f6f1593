"""The baseline morphs of the paper's section 2: LI, CP, CI, LB and HP.

Each is registered in :data:`slicerecon.morph.morphs.MORPHS` with the signature of the b-morphs,
``correspond(P, Q, *, closed, samples, names) -> Morph``, and works on two loops or on two
strokes with shared end points:

========  ====================================================================================
``li``    Linear Interpolation: the same number of uniform arc-length samples on both curves
          (for loops the cyclic start that minimises the summed squared distance), straight
          trajectories ``v_i = p_i + t (q_i - p_i)``.
``cp``    Closest Projection: each sample of ``P`` goes to its closest point on ``Q``, straight
          trajectories.  Not symmetric; many-to-one and not monotone where ``P`` crosses the
          medial axis of ``Q`` (the paper calls it incompatible for its figures 11-13); the
          Morph carries a :class:`~slicerecon.morph.compatibility.Compatibility` verdict saying where.
``ci``    Curvature Interpolation: edge lengths and turning angles of the uniformly corresponded
          polygons interpolated linearly, the polygon rebuilt by integration, closed by the least
          relative change of lengths (loops) or fitted to the end points by a similarity
          (strokes).
``lb``    Laplace Blending: neighbour-relative coordinates blended linearly, the curve that fits
          them best in least squares with the end constraints.
``hp``    Heat Propagation: steady heat ``u`` in the gap (``0`` on ``P``, ``1`` on ``Q``), the
          trajectories follow ``grad u``, the frames are the level sets ``u = t``.
========  ====================================================================================

Crossings.  The paper, for its offset circles: "to accommodate their limitations, we have split
the curves at their intersections and performed morphs independently on corresponding strokes".
Here two loops that cross (at two or more points) are cut at the crossings into stroke pairs
(:func:`split_at_crossings`) for ``li``, ``ci``, ``lb`` and ``hp``, each pair is morphed as
strokes and the pairs are concatenated in order, so the result is one Morph over the whole
loops.  ``hp`` also cuts crossing strokes (its field lives in the lunes between them); ``li``,
``ci`` and ``lb`` morph strokes whole (the S-strokes of figure 12 are morphed whole in the
paper) and ``cp`` never cuts (the closest point is defined on the whole curve).

Timing.  Every Morph's ``path`` is travelled at uniform arc-length speed, as for the b-morphs
(``Morph.trajectory(t)``, ``Morph.frames``); the ``ci``, ``lb`` and ``hp`` paths
(:class:`FramePaths`) also keep the method's own frames, at its own time ``t`` (for ``hp`` the
level sets ``u = t``), through :meth:`FramePaths.at_time`.

Verdicts.  ``cp`` returns where its map folds or tears; ``li``, ``ci``, ``lb`` and ``hp`` have no
b-compatibility verdict (``Morph.compatibility`` is ``None``) and no ball-map (``Morph.ball``).

Coordinates are in the units of the input curves (mm for slice contours), ``(x, y)``; both
loops of a pair turn the same way (``Q`` is reversed if needed).
"""

from __future__ import annotations

import numpy as np

from ..contours.curves import (
    as_curve,
    closest_points,
    cumulative_length,
    curve_length,
    normals,
    point_in_polygon,
    resample,
)
from ..errors import CompatibilityError, CurveError
from ..tolerances import (
    ABS_ZERO,
    CP_JUMP_RATIO,
    HP_MIN_LINK,
    MONOTONE_REL,
    OVERLAP_REL,
    ROUND_OFF_REL,
    WINDING_ONE_ABS,
)
from .ballmap import prepare_pair
from .base import (
    Morph,
    MorphSpec,
    SampledPaths,
    _check_closed,
    _prepare,
    _resample_pair,
    _sample_count,
)
from .compatibility import Compatibility, Failure, _runs
from .paths import make_path

__all__ = [
    "FramePaths",
    "best_cyclic_shift",
    "split_at_crossings",
    "ci_frames",
    "lb_frames",
    "heat_field",
    "linear_interpolation",
    "closest_projection",
    "curvature_interpolation",
    "laplace_blending",
    "heat_propagation",
    "TIME_SAMPLES",
    "HP_GRID_DIVISIONS",
]

#: Frames (time samples, both ends included) kept for the trajectories of ``ci``, ``lb``, ``hp``.
TIME_SAMPLES = 33

#: Heat Propagation grid spacing: the mean length of the two curves over this.
HP_GRID_DIVISIONS = 400

#: Heat Propagation: RK4 sub-steps per level step ``1 / (TIME_SAMPLES - 1)``.
HP_SUBSTEPS = 4


# --------------------------------------------------------------------------------------------
# trajectories given as frames


class FramePaths(SampledPaths):
    """Trajectories through a morph's own frames, travelled at uniform arc-length speed.

    ``point(t)``, ``direction(t)`` and ``length`` are those of
    :class:`slicerecon.morph.morphs.SampledPaths` (uniform arc-length parameter, like every path of
    the registry); :meth:`point_along` takes one parameter per path as
    :meth:`slicerecon.morph.paths.Path.point_along`; :meth:`at_time` gives the method's own frame at
    its own time (``samples[j]`` is the frame at ``t = j / (T - 1)``).

    Parameters
    ----------
    samples : (T, k, 2) array_like of float
        Frame ``j`` at time ``j / (T - 1)``, ``T >= 2``.
    kind : str
        A name for the kind of path.
    """

    def point_along(self, t):
        """Points at one uniform arc-length parameter per path, or one row per path.

        Parameters
        ----------
        t : (k,) or (k, R) array_like of float in [0, 1]

        Returns
        -------
        (k, 2) float, or (k, R, 2) float.
        """
        ta = np.asarray(t, dtype=float)
        k = self.samples.shape[1]
        if ta.ndim not in (1, 2) or ta.shape[0] != k:
            raise CurveError(f"t must be ({k},) or ({k}, R); got {ta.shape}")
        if np.any((ta < 0) | (ta > 1)) or not np.all(np.isfinite(ta)):
            raise CurveError("t must lie in [0, 1]")
        single = ta.ndim == 1
        tt = ta[:, None] if single else ta                          # (k, R)
        j, kk, w = self._locate_s((tt * self.length[:, None]).T)   # (R, k) each
        a, b = self.samples[j, kk], self.samples[j + 1, kk]         # (R, k, 2)
        out = np.swapaxes(a + w[..., None] * (b - a), 0, 1)         # (k, R, 2)
        return out[:, 0] if single else out

    def end_dir(self):
        """Unit direction of travel at ``q`` (``t = 1``)."""
        return self.direction(1.0)

    def at_time(self, t):
        """The method's own frame at time ``t`` (linear between the stored frames).

        Parameters
        ----------
        t : float or (R,) array_like of float in [0, 1]

        Returns
        -------
        (k, 2) float, or (R, k, 2) float.
        """
        ta = np.asarray(t, dtype=float)
        if np.any((ta < 0) | (ta > 1)) or not np.all(np.isfinite(ta)):
            raise CurveError("t must lie in [0, 1]")
        T = self.samples.shape[0]
        x = np.atleast_1d(ta) * (T - 1)
        j = np.clip(np.floor(x).astype(int), 0, T - 2)
        w = (x - j)[:, None, None]
        out = (1 - w) * self.samples[j] + w * self.samples[j + 1]
        return out[0] if ta.ndim == 0 else out


# --------------------------------------------------------------------------------------------
# inputs


def _inputs(P, Q, closed, samples, names, *, equal):
    """Validated, resampled, commonly oriented curves.

    ``equal``: the same number of uniform arc-length samples on both curves (LI, CI, LB);
    otherwise a common spacing (CP, HP), as for the b-morphs (:func:`slicerecon.morph.base._resample_pair`).
    """
    P, Q, closed = _prepare(P, Q, closed, False, names)
    _check_closed(P, Q, closed, names)
    if closed[0] != closed[1]:
        prepare_pair(P, Q, closed=closed, names=names)  # raises: a loop with a stroke
    resampled = not (samples is False or samples == 0)
    if resampled:
        P, Q = _resample_pair(P, Q, closed, samples, equal=equal)
    elif equal and len(P) != len(Q):
        n = max(len(P), len(Q))
        P, Q = resample(P, n=n, closed=closed[0]), resample(Q, n=n, closed=closed[0])
        resampled = True
    P, Q, closed, _ = prepare_pair(P, Q, closed=closed[0], names=names)
    return P, Q, closed, resampled


def _spacing(P, Q, closed):
    return min(curve_length(P, closed=closed) / len(P if closed else P[1:]),
               curve_length(Q, closed=closed) / len(Q if closed else Q[1:]))


# --------------------------------------------------------------------------------------------
# best cyclic start and the split at crossings


def best_cyclic_shift(P: np.ndarray, Q: np.ndarray) -> int:
    """The cyclic shift ``s`` that minimises ``sum_i |P_i - Q_(i+s mod n)|^2``.

    Parameters
    ----------
    P, Q : (n, 2) float
        Two loops with the same number of points, turning the same way.

    Returns
    -------
    int
        ``s`` in ``[0, n)``: pair ``P[i]`` with ``np.roll(Q, -s, axis=0)[i]``.

    Notes
    -----
    The sum is ``|P|^2 + |Q|^2 - 2 c(s)`` with the cross-correlation
    ``c(s) = sum_i P_i . Q_(i+s)``, computed for all ``s`` at once by FFT (Linear Interpolation,
    paper section 2).

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> best_cyclic_shift(c, np.roll(c, -7, axis=0) + [3.0, 0.0])
    43
    """
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2 or P.shape != Q.shape:
        raise CurveError(f"P and Q must be (n, 2) float of the same shape; got {P.shape} and {Q.shape}")
    zp = P[:, 0] + 1j * P[:, 1]
    zq = Q[:, 0] + 1j * Q[:, 1]
    # sum_i Re(conj(zp_i) zq_(i+s)) = Re(ifft(conj(fft(zp)) fft(zq)))[s]
    c = np.real(np.fft.ifft(np.conj(np.fft.fft(zp)) * np.fft.fft(zq)))
    return int(np.argmax(c))


def _cut(curve, L, closed, s0, s1, x0, x1):
    """The stroke of ``curve`` from arc length ``s0`` to ``s1`` (wrapping on a loop), with its
    end points replaced by ``x0`` and ``x1``."""
    cum = cumulative_length(curve, closed=closed)[: len(curve)]
    if closed and s1 <= s0:
        rel = np.mod(cum - s0, L)
        span = s1 - s0 + L
    else:
        rel = cum - s0
        span = s1 - s0
    eps = OVERLAP_REL * L / len(curve)
    idx = np.flatnonzero((rel > eps) & (rel < span - eps))
    idx = idx[np.argsort(rel[idx], kind="stable")]
    return np.vstack([x0, curve[idx], x1])


def split_at_crossings(P, Q, *, closed: bool = True):
    """Cut two curves at the points where they cross into stroke pairs (paper, section 6).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
        Two loops turning the same way, or two strokes with the same end points (as
        :func:`slicerecon.morph.ballmap.prepare_pair` returns them).
    closed : bool
        Loops or strokes.

    Returns
    -------
    list of (P_i, Q_i) or None
        Stroke pairs in order along both curves, each ``P_i`` and ``Q_i`` from one crossing to
        the next (strokes: from an end point or a crossing to the next), sharing their end points
        exactly.  ``None`` when there is nothing to cut: loops that meet at fewer than two points,
        strokes that meet only at their end points.

    Raises
    ------
    CompatibilityError
        When the crossings do not come in the same order along both curves.

    Notes
    -----
    The crossings (and touching points, and the ends of shared stretches) are the intersection
    of the two polylines, found with shapely, and located on each curve by arc length.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    >>> c = 10 * np.column_stack([np.cos(t), np.sin(t)])
    >>> pieces = split_at_crossings(c, c + [6.0, 0.0])
    >>> len(pieces), [bool(np.allclose(a[[0, -1]], b[[0, -1]])) for a, b in pieces]
    (2, [True, True])
    """
    import shapely

    gP = shapely.LinearRing(P) if closed else shapely.LineString(P)
    gQ = shapely.LinearRing(Q) if closed else shapely.LineString(Q)
    LP, LQ = curve_length(P, closed=closed), curve_length(Q, closed=closed)
    X = _crossings(gP, gQ, P, closed, OVERLAP_REL * min(LP / len(P), LQ / len(Q)))
    if X is None or (closed and len(X) < 2) or (not closed and len(X) == 0):
        return None
    sP = np.array([gP.project(shapely.Point(x)) for x in X])
    sQ = np.array([gQ.project(shapely.Point(x)) for x in X])
    order = np.argsort(sP, kind="stable")
    X, sP, sQ = X[order], sP[order], sQ[order]
    _check_same_order(sQ, closed)
    if closed:  # from each crossing to the next, the last to the first
        steps = [(i, (i + 1) % len(X)) for i in range(len(X))]
    else:  # from an end point or a crossing to the next
        X = np.vstack([P[:1], X, P[-1:]])
        sP, sQ = np.concatenate([[0.0], sP, [LP]]), np.concatenate([[0.0], sQ, [LQ]])
        steps = [(i, i + 1) for i in range(len(X) - 1)]
    return [(_cut(P, LP, closed, sP[i], sP[j], X[i], X[j]),
             _cut(Q, LQ, closed, sQ[i], sQ[j], X[i], X[j])) for i, j in steps]


def _crossings(gP, gQ, P, closed, tol):
    """The points where two curves meet, each once.

    Parameters
    ----------
    gP, gQ : shapely geometries
        The curves (rings for loops).
    P : (n, 2) float
        The first curve's vertices.
    closed : bool
    tol : float
        Points closer than this are one; a stroke's end points are not crossings.

    Returns
    -------
    (c, 2) float or None
        The crossings, touching points and ends of shared stretches; None when the curves
        do not meet.
    """
    import shapely

    pts = []
    for g in shapely.get_parts(gP.intersection(gQ)):
        c = np.asarray(g.coords)
        if len(c):
            pts.append(c if g.geom_type == "Point" else c[[0, -1]])
    if not pts:
        return None
    X = np.vstack(pts)
    if not closed:
        far = np.minimum(np.linalg.norm(X - P[0], axis=1), np.linalg.norm(X - P[-1], axis=1)) > tol
        X = X[far]
    keep = []
    for i in range(len(X)):
        if all(np.linalg.norm(X[i] - X[j]) > tol for j in keep):
            keep.append(i)
    return X[keep]


def _check_same_order(sQ, closed):
    """Raise unless the crossings, in order along ``P``, come in the same order along ``Q``.

    Parameters
    ----------
    sQ : (c,) float
        Their arc lengths on ``Q``, in order along ``P``.
    closed : bool
        Loops: the same cyclic order.

    Raises
    ------
    CompatibilityError
    """
    if closed:
        rank = np.argsort(np.argsort(sQ, kind="stable"), kind="stable")
        step = np.mod(np.diff(np.concatenate([rank, rank[:1]])), len(rank))
        same = np.all(step == 1)
    else:
        same = not np.any(np.diff(sQ) <= 0)
    if not same:
        kind = "loops" if closed else "strokes"
        raise CompatibilityError(f"the crossings of the two {kind} come in a different order "
                                 "along each; they cannot be cut into stroke pairs")


def _join(parts, closed):
    """Concatenate per-piece arrays along the pairs axis (the last one), dropping each piece's
    last pair (the next piece's first) except, for strokes, the final piece's."""
    out = []
    for i, a in enumerate(parts):
        last = (not closed) and i == len(parts) - 1
        out.append(a if last else a[..., :-1, :])
    return np.concatenate(out, axis=-2)


def _resampled_pieces(pieces, h, *, equal):
    """Each stroke pair resampled at spacing about ``h``, sharing its end points exactly.

    Parameters
    ----------
    pieces : list of ((a, 2), (b, 2)) float
        Stroke pairs (:func:`split_at_crossings`).
    h : float
        Spacing.
    equal : bool
        The same count on both strokes of a pair (the larger of the two).

    Returns
    -------
    list of ((a', 2), (b', 2)) float
    """
    out = []
    for a, b in pieces:
        na = _sample_count(curve_length(a, closed=False), h, False)
        nb = _sample_count(curve_length(b, closed=False), h, False)
        if equal:
            na = nb = max(na, nb)
        ra, rb = resample(a, n=na, closed=False), resample(b, n=nb, closed=False)
        rb[0], rb[-1] = ra[0], ra[-1]
        out.append((ra, rb))
    return out


def _straight(method, P, Q, closed, p, q, resampled, compatibility=None):
    nrm = normals(P, closed=closed) if len(p) == len(P) else np.tile([1.0, 0.0], (len(p), 1))
    path = make_path("linear", p, p, q, normal=nrm)
    return Morph(method=method, P=P, Q=Q, closed=closed, p=p, q=q, path=path, path_kind="linear",
                 compatibility=compatibility, resampled=resampled)


# --------------------------------------------------------------------------------------------
# LI


def _li_pairs(P, Q, closed):
    if closed:
        Q = np.roll(Q, -best_cyclic_shift(P, Q), axis=0)
    return P, Q


def linear_interpolation(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Linear Interpolation (LI, paper section 2): ``v_i(t) = p_i + t (q_i - p_i)``.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with the same end points.
    closed, samples, names
        As for :func:`slicerecon.morph.morphs.correspond`; ``samples=None`` puts the same number of
        uniform arc-length samples on both curves, at about the b-morphs' spacing; ``False``
        keeps the vertices when both curves have as many (else both are resampled to the
        larger count).

    Returns
    -------
    Morph
        Pairs ``P_i -> Q_(i+s)`` with the best cyclic start ``s`` (:func:`best_cyclic_shift`)
        for loops that do not cross, index-wise for strokes; crossing loops are cut into stroke
        pairs (:func:`split_at_crossings`).  Straight trajectories.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = linear_interpolation(c, np.roll(c, 5, axis=0) + [5.0, 0.0], samples=False)
    >>> bool(np.allclose(mo.q - mo.p, [5.0, 0.0]))
    True
    """
    P, Q, closed, resampled = _inputs(P, Q, closed, samples, names, equal=True)
    pieces = split_at_crossings(P, Q, closed=True) if closed else None
    if pieces is None:
        p, q = _li_pairs(P, Q, closed)
        return _straight("li", p, q, closed, p, q, resampled)
    pieces = _resampled_pieces(pieces, _spacing(P, Q, closed), equal=True)
    p = _join([a for a, _ in pieces], closed)
    q = _join([b for _, b in pieces], closed)
    return _straight("li", p, q, closed, p, q, True)


# --------------------------------------------------------------------------------------------
# CP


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


# --------------------------------------------------------------------------------------------
# CI


def _frames_t(t):
    ta = np.atleast_1d(np.asarray(t, dtype=float))
    if ta.ndim != 1 or np.any((ta < 0) | (ta > 1)) or not np.all(np.isfinite(ta)):
        raise CurveError("t must be a float or (T,) floats in [0, 1]")
    return ta


def _pair_arrays(P, Q, closed):
    P = as_curve(P, name="P", closed=closed)
    Q = as_curve(Q, name="Q", closed=closed)
    if P.shape != Q.shape:
        raise CurveError(f"P and Q must have the same number of points; got {P.shape} and {Q.shape}")
    return P, Q


def ci_frames(P, Q, t, *, closed: bool) -> np.ndarray:
    """Curvature Interpolation frames between two corresponded polygons (paper, section 2).

    Parameters
    ----------
    P, Q : (n, 2) array_like of float
        Corresponded polygons (``P[i]`` with ``Q[i]``), loops turning the same way or strokes
        with the same end points.
    t : float or (T,) array_like of float in [0, 1]
    closed : bool

    Returns
    -------
    (n, 2) float, or (T, n, 2) for an array ``t``: ``P`` at ``t = 0`` and ``Q`` at ``t = 1``.

    Notes
    -----
    Edge ``i`` has length ``l_i(t) = (1 - t) l_i^P + t l_i^Q`` and direction
    ``theta_i(t) = theta_0(t) + sum_(j < i) a_j(t)``, with the first direction
    ``theta_0(t)`` and the turning angles ``a_j(t)`` (each in ``(-pi, pi]``) interpolated
    linearly.  A loop is closed by the least relative change of lengths: ``l_i (1 + e_i)``
    with ``sum e_i^2`` minimal subject to ``sum l_i (1 + e_i) u_i = 0`` (``u_i`` the unit
    directions), a 2 x 2 solve per frame, and its vertex centroid is placed on the linear
    interpolation of the centroids.  A stroke is built from ``P[0]`` and mapped onto the end
    points by the similarity (rotation, uniform scale, translation) that takes its first and
    last points there.

    Examples
    --------
    >>> sq = np.array([[0., 0.], [1., 0.], [1., 1.], [0., 1.]])
    >>> np.round(ci_frames(sq, 3 * sq, 0.5, closed=True), 12)   # half way: twice the square
    array([[0., 0.],
           [2., 0.],
           [2., 2.],
           [0., 2.]])
    """
    P, Q = _pair_arrays(P, Q, closed)
    ta = _frames_t(t)
    scalar = np.ndim(t) == 0
    eP = np.roll(P, -1, axis=0) - P if closed else np.diff(P, axis=0)
    eQ = np.roll(Q, -1, axis=0) - Q if closed else np.diff(Q, axis=0)
    lP, lQ = np.linalg.norm(eP, axis=1), np.linalg.norm(eQ, axis=1)
    thP, thQ = np.arctan2(eP[:, 1], eP[:, 0]), np.arctan2(eQ[:, 1], eQ[:, 0])
    aP = np.angle(np.exp(1j * np.diff(thP)))                        # turning angles (m-1,)
    aQ = np.angle(np.exp(1j * np.diff(thQ)))
    d0 = np.angle(np.exp(1j * (thQ[0] - thP[0])))
    tt = ta[:, None]
    th = thP[0] + tt * d0 + np.concatenate(
        [np.zeros((len(ta), 1)), np.cumsum((1 - tt) * aP + tt * aQ, axis=1)], axis=1)   # (T, m)
    ell = (1 - tt) * lP + tt * lQ                                   # (T, m)
    U = np.stack([np.cos(th), np.sin(th)], axis=-1)                 # (T, m, 2)
    V = _ci_close_loop(ell, U, P, Q, tt) if closed else _ci_fit_stroke(ell, U, P, lP)
    return V[0] if scalar else V


def _ci_close_loop(ell, U, P, Q, tt):
    """Loop frames from edge lengths and directions, closed by the least change of lengths.

    Parameters
    ----------
    ell : (T, m) float
        Edge lengths of each frame.
    U : (T, m, 2) float
        Their unit directions.
    P, Q : (m, 2) float
        The end loops.
    tt : (T, 1) float
        The frames' times.

    Returns
    -------
    (T, m, 2) float
        The vertices: lengths ``l_i (1 + e_i)`` with the least-norm ``e`` that closes each
        loop (a 2 x 2 solve per frame), the vertex centroid on the interpolated centroid.
    """
    A = ell[..., None] * U                                          # (T, m, 2): columns l_i u_i
    g = A.sum(axis=1)                                               # (T, 2) closing gap
    M = np.einsum("tmi,tmj->tij", A, A)                             # (T, 2, 2)
    lam = np.linalg.solve(M, -g[..., None])[..., 0]                 # (T, 2)
    eps = np.einsum("tmi,ti->tm", A, lam)                           # least-norm e
    E = (ell * (1 + eps))[..., None] * U
    V = np.concatenate([np.zeros((len(tt), 1, 2)), np.cumsum(E[:, :-1], axis=1)], axis=1)
    c = (1 - tt) * P.mean(axis=0) + tt * Q.mean(axis=0)
    return V - V.mean(axis=1, keepdims=True) + c[:, None, :]


def _ci_fit_stroke(ell, U, P, lP):
    """Stroke frames from edge lengths and directions, fitted to ``P``'s end points.

    Parameters
    ----------
    ell : (T, m) float
        Edge lengths of each frame.
    U : (T, m, 2) float
        Their unit directions.
    P : (m + 1, 2) float
        The first stroke (its end points are every frame's).
    lP : (m,) float
        Its edge lengths (for the scale of the degeneracy test).

    Returns
    -------
    (T, m + 1, 2) float
        Each stroke built from the origin and mapped by the similarity that takes its first
        and last points to ``P``'s.

    Raises
    ------
    CurveError
        When a rebuilt stroke closes on itself.
    """
    E = ell[..., None] * U
    W = np.concatenate([np.zeros((len(ell), 1, 2)), np.cumsum(E, axis=1)], axis=1)
    z = W[..., 0] + 1j * W[..., 1]
    A0, B0 = complex(*P[0]), complex(*P[-1])
    chord = z[:, -1] - z[:, 0]
    if np.any(np.abs(chord) <= ABS_ZERO * max(1.0, float(lP.sum()))):
        raise CurveError("ci: a rebuilt stroke closes on itself; its end points cannot be fitted")
    w = A0 + (z - z[:, :1]) * ((B0 - A0) / chord)[:, None]
    V = np.stack([w.real, w.imag], axis=-1)
    V[:, 0], V[:, -1] = P[0], P[-1]
    return V


def _frames_morph(method, P, Q, closed, frames, resampled):
    path = FramePaths(frames, kind=method)
    return Morph(method=method, P=P, Q=Q, closed=closed, p=frames[0].copy(), q=frames[-1].copy(),
                 path=path, path_kind=method, resampled=resampled)


def _corresponded_frames(method, fn, P, Q, closed, samples, names):
    P, Q, closed, resampled = _inputs(P, Q, closed, samples, names, equal=True)
    t = np.linspace(0.0, 1.0, TIME_SAMPLES)
    pieces = split_at_crossings(P, Q, closed=True) if closed else None
    if pieces is None:
        p, q = _li_pairs(P, Q, closed)
        frames = fn(p, q, t, closed=closed)
        frames[0], frames[-1] = p, q
        return _frames_morph(method, p, q, closed, frames, resampled)
    pieces = _resampled_pieces(pieces, _spacing(P, Q, closed), equal=True)
    fr = []
    for a, b in pieces:
        f = fn(a, b, t, closed=False)
        f[0], f[-1] = a, b
        fr.append(f)
    frames = _join(fr, closed)
    return _frames_morph(method, frames[0].copy(), frames[-1].copy(), closed, frames, True)


def curvature_interpolation(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Curvature Interpolation (CI, paper section 2) on a uniform arc-length correspondence.

    Parameters
    ----------
    P, Q, closed, samples, names
        As for :func:`linear_interpolation`.

    Returns
    -------
    Morph
        The pairs of :func:`linear_interpolation` (crossing loops cut into stroke pairs, each
        morphed as strokes); trajectories through ``TIME_SAMPLES`` frames of :func:`ci_frames`
        (:class:`FramePaths`).

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = curvature_interpolation(c, 3 * c, samples=False)
    >>> r = np.linalg.norm(mo.path.at_time(0.5), axis=1)
    >>> bool(np.allclose(r, 2.0))
    True
    """
    return _corresponded_frames("ci", ci_frames, P, Q, closed, samples, names)


# --------------------------------------------------------------------------------------------
# LB


def _lb_weights(C, closed):
    """Complex neighbour-relative coordinates ``w_i = (v_i - v_(i-1)) / (v_(i+1) - v_(i-1))``."""
    z = C[:, 0] + 1j * C[:, 1]
    if closed:
        a, b = np.roll(z, 1), np.roll(z, -1)
        zz = z
    else:
        a, b, zz = z[:-2], z[2:], z[1:-1]
    e = b - a
    if np.any(np.abs(e) <= ABS_ZERO):
        raise CurveError("lb: two neighbours of a vertex coincide; its relative coordinates are "
                         "undefined")
    return (zz - a) / e


def lb_frames(P, Q, t, *, closed: bool) -> np.ndarray:
    """Laplace Blending frames between two corresponded polygons (paper, section 2).

    Parameters
    ----------
    P, Q : (n, 2) array_like of float
        Corresponded polygons, loops turning the same way or strokes with the same end points.
    t : float or (T,) array_like of float in [0, 1]
    closed : bool

    Returns
    -------
    (n, 2) float, or (T, n, 2) for an array ``t``: ``P`` at ``t = 0``, ``Q`` at ``t = 1``.

    Notes
    -----
    Each vertex is written in the frame of the edge joining its two neighbours,
    ``v_i = v_(i-1) + w_i (v_(i+1) - v_(i-1))`` with a complex ``w_i`` (its real part is the
    tangential and its imaginary part the normal component, both over the edge length): these
    coordinates are invariant under rotation, scaling and translation.  They are blended,
    ``w_i(t) = (1 - t) w_i^P + t w_i^Q``, and the frame is the curve that fits them best in
    least squares: ``min sum_i |v_i - v_(i-1) - w_i(t) (v_(i+1) - v_(i-1))|^2``, a sparse
    linear system per frame (all frames in one block-diagonal solve).  A stroke keeps its two
    end points fixed.  A loop has the similarity gauge free (any similarity image of a fit fits
    as well): two vertices are pinned to solve for the shape, and the shape is then placed by
    the similarity that best fits the Linear Interpolation frame ``(1 - t) P + t Q`` in least
    squares (centroid on its centroid, rotation and scale by a complex least-squares factor).

    Blending absolute Laplacian (differential) coordinates ``d_i = v_i - (v_(i-1) + v_(i+1))/2``
    instead would be linear in the positions: ``(1 - t) L P + t L Q = L((1 - t) P + t Q)``, so
    the least-squares curve with linearly blended end constraints is the LI frame itself.  The
    relative coordinates used here are what makes LB differ from LI.

    Examples
    --------
    >>> s = np.linspace(0, 1, 21)
    >>> P = np.column_stack([s, np.sin(np.pi * s) / 4])
    >>> bool(np.allclose(lb_frames(P, P, 0.5, closed=False), P))
    True
    """
    P, Q = _pair_arrays(P, Q, closed)
    ta = _frames_t(t)
    scalar = np.ndim(t) == 0
    wP, wQ = _lb_weights(P, closed), _lb_weights(Q, closed)
    w = (1 - ta[:, None]) * wP + ta[:, None] * wQ                  # (T, rows)
    cols, pins, pin_val = _lb_stencil(P, closed)
    z = _lb_solve(w, cols, pins, pin_val, len(P))
    if closed:
        z = _lb_place(z, P, Q, ta)
    V = np.stack([z.real, z.imag], axis=-1)
    if not closed:
        V[:, 0], V[:, -1] = P[0], P[-1]
    return V[0] if scalar else V


def _lb_stencil(P, closed):
    """The vertices each row of the Laplace Blending system joins, and the pinned vertices.

    Parameters
    ----------
    P : (n, 2) float
    closed : bool

    Returns
    -------
    cols : (rows, 3) int
        Previous vertex, vertex, next vertex: every vertex of a loop, the inner ones of a
        stroke.
    pins : (2,) int
        A loop's vertices 0 and ``n // 2``, a stroke's end points.
    pin_val : (2,) complex
        Their positions: 0 and 1 for a loop (its gauge), ``P``'s end points for a stroke.
    """
    n = len(P)
    if closed:
        i = np.arange(n)
        cols = np.stack([(i - 1) % n, i, (i + 1) % n], axis=1)      # (rows, 3)
        pins = np.array([0, n // 2])
        pin_val = np.array([0.0, 1.0], dtype=complex)
    else:
        i = np.arange(1, n - 1)
        cols = np.stack([i - 1, i, i + 1], axis=1)
        pins = np.array([0, n - 1])
        pin_val = np.array([complex(*P[0]), complex(*P[-1])])
    return cols, pins, pin_val


def _lb_solve(w, cols, pins, pin_val, n):
    """The least-squares curves of the relative coordinates ``w``, all frames in one solve.

    Parameters
    ----------
    w : (T, rows) complex
        Relative coordinates of each frame.
    cols : (rows, 3) int
    pins : (2,) int
    pin_val : (2,) complex
        :func:`_lb_stencil`.
    n : int
        Vertex count.

    Returns
    -------
    (T, n) complex
        The vertices of each frame, ``min sum_i |v_i - v_(i-1) - w_i (v_(i+1) - v_(i-1))|^2``
        with the pins held (normal equations of the block-diagonal system).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    T = len(w)
    rows = cols.shape[0]
    coef = np.stack([-(1 - w), np.ones_like(w), -w], axis=-1)      # (T, rows, 3)
    free = np.ones(n, dtype=bool)
    free[pins] = False
    unk = np.full(n, -1)
    unk[free] = np.arange(free.sum())
    nf = int(free.sum())
    pin_of = np.full(n, -1)
    pin_of[pins] = np.arange(len(pins))
    fr = np.broadcast_to(np.arange(T)[:, None, None], coef.shape)
    rr = np.broadcast_to(np.arange(rows)[None, :, None], coef.shape)
    cc = np.broadcast_to(cols[None], coef.shape)
    isfree = free[cc]
    # right-hand side: the pinned columns moved over
    b = -np.sum(np.where(~isfree, coef * pin_val[np.clip(pin_of[cc], 0, None)], 0), axis=-1)
    A = coo_matrix((coef[isfree], ((fr * rows + rr)[isfree], (fr * nf + unk[cc])[isfree])),
                   shape=(T * rows, T * nf)).tocsr()
    AH = A.conj().T.tocsr()
    x = spsolve((AH @ A).tocsc(), AH @ b.reshape(-1))
    z = np.empty((T, n), dtype=complex)
    z[:, free] = np.asarray(x).reshape(T, nf)
    z[:, pins] = pin_val
    return z


def _lb_place(z, P, Q, ta):
    """Loop frames placed by the similarity that best fits the Linear Interpolation frames.

    Parameters
    ----------
    z : (T, n) complex
        The frames' shapes (:func:`_lb_solve`).
    P, Q : (n, 2) float
    ta : (T,) float
        Their times.

    Returns
    -------
    (T, n) complex
        Each shape with its centroid on that of ``(1 - t) P + t Q`` and rotated and scaled
        by the complex least-squares factor.
    """
    g = (1 - ta[:, None]) * (P[:, 0] + 1j * P[:, 1]) + ta[:, None] * (Q[:, 0] + 1j * Q[:, 1])
    f0 = z - z.mean(axis=1, keepdims=True)
    g0 = g - g.mean(axis=1, keepdims=True)
    beta = np.sum(np.conj(f0) * g0, axis=1) / np.sum(np.abs(f0) ** 2, axis=1)
    return g.mean(axis=1, keepdims=True) + beta[:, None] * f0


def laplace_blending(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Laplace Blending (LB, paper section 2) on a uniform arc-length correspondence.

    Parameters
    ----------
    P, Q, closed, samples, names
        As for :func:`linear_interpolation`.

    Returns
    -------
    Morph
        The pairs of :func:`linear_interpolation` (crossing loops cut into stroke pairs);
        trajectories through ``TIME_SAMPLES`` frames of :func:`lb_frames` (see there why the
        blended coordinates are relative, not absolute Laplacian ones).

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = laplace_blending(c, 3 * c, samples=False)
    >>> r = np.linalg.norm(mo.path.at_time(0.5), axis=1)
    >>> bool(np.allclose(r, 2.0))
    True
    """
    return _corresponded_frames("lb", lb_frames, P, Q, closed, samples, names)


# --------------------------------------------------------------------------------------------
# HP


def _axis_hits(x0, y0, sign, axis, h, A, B):
    """Parameter in (0, 1] of the first crossing of the axis-aligned links from ``(x0, y0)``
    (length ``h`` along ``axis``, direction ``sign``) with the segments ``A -> B``; ``inf`` if
    none.  Returns ``(theta, which)`` with ``which`` the index of the segment hit."""
    L = len(x0)
    theta = np.full(L, np.inf)
    which = np.full(L, -1)
    along, across = (0, 1) if axis == 0 else (1, 0)
    o_al = x0 if axis == 0 else y0
    o_ac = y0 if axis == 0 else x0
    a_ac, b_ac = A[:, across], B[:, across]
    a_al, b_al = A[:, along], B[:, along]
    den = b_ac - a_ac
    for s in range(0, L, 1024):
        oc = o_ac[s:s + 1024, None]
        oa = o_al[s:s + 1024, None]
        straddle = ((a_ac - oc) * (b_ac - oc) <= 0) & (den != 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(straddle, (oc - a_ac) / np.where(den != 0, den, 1.0), np.nan)
            cross = a_al + f * (b_al - a_al)
            th = (cross - oa) * sign[s:s + 1024, None] / h
        ok = straddle & (th >= -ROUND_OFF_REL) & (th <= 1 + ROUND_OFF_REL)
        th = np.where(ok, th, np.inf)
        j = np.argmin(th, axis=1)
        r = np.arange(len(j))
        theta[s:s + 1024] = th[r, j]
        which[s:s + 1024] = j
    return theta, which


def heat_field(boundaries, values, inside, *, spacing: float):
    """Steady heat (Laplace's equation) in a planar region, by Shortley-Weller differences.

    Parameters
    ----------
    boundaries : list of (n_j, 2) float
        Polylines (strokes; repeat a loop's first point at its end) bounding the region.
    values : list of float
        The temperature on each polyline (Dirichlet).
    inside : callable
        ``inside(points (k, 2)) -> (k,) bool``, the region.
    spacing : float
        Grid spacing.

    Returns
    -------
    xs, ys : (nx,), (ny,) float
        Grid node coordinates.
    u : (ny, nx) float
        The temperature at the nodes in the region, NaN elsewhere.
    grad : (ny, nx, 2) float
        Its gradient ``(du/dx, du/dy)`` at the nodes in the region (second-order one-sided
        at the boundary), elsewhere the value of the nearest node in the region.

    Notes
    -----
    At a node next to the boundary, each grid link that leaves the region is cut where it
    crosses a boundary polyline (at a fraction ``theta`` of the spacing, at least
    ``HP_MIN_LINK``) and the boundary value is used there: the five-point Laplacian on the
    uneven stencil (Shortley and Weller 1938), second-order accurate in the temperature.
    """
    h = float(spacing)
    xs, ys, ins = _heat_grid(boundaries, inside, h)
    jj, ii = np.nonzero(ins)
    if len(jj) == 0:
        raise CompatibilityError("hp: the gap between the curves holds no grid node")
    theta, nb, bval = _links(boundaries, values, xs, ys, ins, jj, ii, h)
    hh = theta * h
    sol = _solve_shortley_weller(hh, nb, bval)
    u = np.full(ins.shape, np.nan)
    u[jj, ii] = sol
    return xs, ys, u, _nearest_filled(ins, jj, ii, _gradient(sol, hh, nb, bval))


#: The four grid links of a node: (dj, di, axis, sign); +x, -x, +y, -y.
_LINKS = ((0, 1, 0, 1.0), (0, -1, 0, -1.0), (1, 0, 1, 1.0), (-1, 0, 1, -1.0))


def _heat_grid(boundaries, inside, h):
    """The grid over the boundaries (2.5 spacings beyond them) and its nodes in the region.

    Parameters
    ----------
    boundaries : list of (n_j, 2) float
    inside : callable
        The region's test.
    h : float
        Spacing.

    Returns
    -------
    xs, ys : (nx,), (ny,) float
        Node coordinates.
    ins : (ny, nx) bool
        Nodes in the region (never on the grid's border).
    """
    allpts = np.vstack(boundaries)
    lo = allpts.min(axis=0) - 2.5 * h
    hi = allpts.max(axis=0) + 2.5 * h
    xs = lo[0] + h * np.arange(int(np.ceil((hi[0] - lo[0]) / h)) + 1)
    ys = lo[1] + h * np.arange(int(np.ceil((hi[1] - lo[1]) / h)) + 1)
    X, Y = np.meshgrid(xs, ys)
    ins = inside(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
    ins[[0, -1], :] = False
    ins[:, [0, -1]] = False
    return xs, ys, ins


def _links(boundaries, values, xs, ys, ins, jj, ii, h):
    """Each region node's four links: their length and the value at their far end.

    Parameters
    ----------
    boundaries : list of (n_j, 2) float
    values : list of float
    xs, ys : (nx,), (ny,) float
        Node coordinates.
    ins : (ny, nx) bool
        Nodes in the region.
    jj, ii : (N,) int
        Their rows and columns.
    h : float
        Spacing.

    Returns
    -------
    theta : (4, N) float
        Link length over ``h`` (in the order of ``_LINKS``): 1 to a node in the region, the
        fraction at which the link crosses a boundary (at least ``HP_MIN_LINK``) otherwise.
    nb : (4, N) int
        The unknown at the far end, or -1 where it is a boundary.
    bval : (4, N) float
        The boundary value there.
    """
    A = np.vstack([b[:-1] for b in boundaries])
    B = np.vstack([b[1:] for b in boundaries])
    val = np.concatenate([np.full(len(b) - 1, float(v)) for b, v in zip(boundaries, values)])
    N = len(jj)
    idx = np.full(ins.shape, -1)
    idx[jj, ii] = np.arange(N)
    theta = np.ones((4, N))
    nb = np.full((4, N), -1)
    bval = np.zeros((4, N))
    for d, (dj, di, axis, sg) in enumerate(_LINKS):
        inner = ins[jj + dj, ii + di]
        nb[d, inner] = idx[jj[inner] + dj, ii[inner] + di]
        out = np.flatnonzero(~inner)
        if out.size:
            x0, y0 = xs[ii[out]], ys[jj[out]]
            th, wh = _boundary_hits(x0, y0, axis, sg, h, A, B)
            theta[d, out] = np.clip(th, HP_MIN_LINK, 1.0)
            bval[d, out] = val[wh]
    return theta, nb, bval


def _boundary_hits(x0, y0, axis, sg, h, A, B):
    """Where links leaving the region from ``(x0, y0)`` cross the boundary segments.

    Parameters
    ----------
    x0, y0 : (L,) float
        The nodes.
    axis : int
        0 for links along x, 1 along y.
    sg : float
        Their direction, +1 or -1.
    h : float
        Their length.
    A, B : (s, 2) float
        The boundary segments.

    Returns
    -------
    theta : (L,) float
        :func:`_axis_hits`; 1 where the link crosses no segment (the polygon test and the
        crossing test disagree, a grazing link).
    which : (L,) int
        The segment hit, for a grazing link the segment nearest the link's midpoint.
    """
    th, wh = _axis_hits(x0, y0, np.full(len(x0), sg), axis, h, A, B)
    miss = ~np.isfinite(th)
    if miss.any():  # the polygon test and the crossing test disagree (grazing): nearest
        mid = np.column_stack([x0, y0])[miss]
        mid[:, axis] += 0.5 * sg * h
        _, _, seg, _ = closest_points(mid, np.vstack([A, B[-1:]]), closed=False)
        wh[miss] = np.clip(seg, 0, len(A) - 1)
        th[miss] = 1.0
    return th, wh


def _solve_shortley_weller(hh, nb, bval):
    """Solve the five-point Laplacian on the uneven stencil.

    Parameters
    ----------
    hh : (4, N) float
        Link lengths, in the order of ``_LINKS``.
    nb : (4, N) int
        Unknown at each link's far end, or -1.
    bval : (4, N) float
        Boundary value there.

    Returns
    -------
    (N,) float
        The temperature at the nodes.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    N = hh.shape[1]
    rows, cols, data = [np.arange(N)], [np.arange(N)], []
    diag = np.zeros(N)
    rhs = np.zeros(N)
    for (dp, dm) in ((0, 1), (2, 3)):
        hp_, hm = hh[dp], hh[dm]
        cp_ = 2.0 / (hp_ * (hp_ + hm))
        cm = 2.0 / (hm * (hp_ + hm))
        diag -= cp_ + cm
        for d, c in ((dp, cp_), (dm, cm)):
            inner = nb[d] >= 0
            rows.append(np.flatnonzero(inner))
            cols.append(nb[d][inner])
            data.append(c[inner])
            rhs[~inner] -= c[~inner] * bval[d][~inner]
    data = [diag] + data
    M = coo_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(N, N)).tocsc()
    return spsolve(M, rhs)


def _gradient(sol, hh, nb, bval):
    """The temperature's gradient at the nodes, second order on the uneven stencil.

    Parameters
    ----------
    sol : (N,) float
        Temperatures.
    hh : (4, N) float
        Link lengths.
    nb, bval : (4, N) int, (4, N) float
        Unknown at each link's far end, or -1 and the boundary value there.

    Returns
    -------
    (N, 2) float
        ``(du/dx, du/dy)``.
    """
    nbval = np.where(nb >= 0, sol[np.clip(nb, 0, None)], bval)      # (4, N)
    g = np.zeros((len(sol), 2))
    for axis, (dp, dm) in enumerate(((0, 1), (2, 3))):
        hp_, hm = hh[dp], hh[dm]
        g[:, axis] = (hm ** 2 * (nbval[dp] - sol) + hp_ ** 2 * (sol - nbval[dm])) / (hp_ * hm * (hp_ + hm))
    return g


def _nearest_filled(ins, jj, ii, g):
    """Node values on the whole grid, outside the region those of the nearest node in it.

    Parameters
    ----------
    ins : (ny, nx) bool
    jj, ii : (N,) int
        The region's nodes.
    g : (N, 2) float
        Their values.

    Returns
    -------
    (ny, nx, 2) float
    """
    from scipy.ndimage import distance_transform_edt

    _, (nj, ni) = distance_transform_edt(~ins, return_indices=True)
    grad = np.zeros(ins.shape + (2,))
    grad[jj, ii] = g
    return grad[nj, ni]


def _region(P, Q, closed):
    """Boundary polylines and the inside test of the gap between ``P`` (0) and ``Q`` (1)."""
    if closed:
        inP = bool(point_in_polygon(Q, P).mean() > 0.5)    # Q inside P (a touch may put a
        inQ = bool(point_in_polygon(P, Q).mean() > 0.5)    # point on the other curve)
        if not (inP or inQ):
            raise CompatibilityError("hp: the loops neither cross nor nest; there is no gap "
                                     "between them to carry heat")
        outer, inner = (P, Q) if inP else (Q, P)

        def inside(x):
            return point_in_polygon(x, outer) & ~point_in_polygon(x, inner)

        return [np.vstack([P, P[:1]]), np.vstack([Q, Q[:1]])], inside
    poly = np.vstack([P, Q[::-1][1:-1]])

    def inside(x):
        return point_in_polygon(x, poly)

    return [P, Q], inside


def _trace_piece(P, Q, closed, spacing):
    """Heat trajectories from the samples of ``P`` to ``Q``: (TIME_SAMPLES, len(P), 2)."""
    bounds, inside = _region(P, Q, closed)
    span = float(np.ptp(np.vstack([P, Q]), axis=0).max())
    on_q, to_q = closest_points(P, Q, closed=closed)[:2]   # each sample's foot on Q, distance
    if not closed and np.max(to_q) <= OVERLAP_REL * spacing:
        return np.broadcast_to(P, (TIME_SAMPLES,) + P.shape).copy()   # a shared stretch: static
    try:
        xs, ys, _, grad = heat_field(bounds, [0.0, 1.0], inside, spacing=spacing)
    except CompatibilityError:  # a lune thinner than the grid: closest points, straight
        foot = on_q
        w = np.linspace(0.0, 1.0, TIME_SAMPLES)[:, None, None]
        return (1 - w) * P[None] + w * foot[None]
    du = 1.0 / ((TIME_SAMPLES - 1) * HP_SUBSTEPS)
    # no sub-step longer than a quarter of the pair's size
    velocity = _heat_velocity(xs, ys, grad, spacing, 0.25 * span / du)
    S = _end_on_q(_integrate_levels(velocity, P, du), inside, Q, closed)   # (T, k, 2)
    # pairs on both curves (crossings, shared end points) do not move
    still = to_q <= OVERLAP_REL * spacing
    S[:, still] = P[still]
    return S


def _heat_velocity(xs, ys, grad, spacing, cap):
    """The velocity ``dx/du = grad u / |grad u|^2`` of the level sets, from the grid.

    Parameters
    ----------
    xs, ys : (nx,), (ny,) float
    grad : (ny, nx, 2) float
        :func:`heat_field`.
    spacing : float
        Grid spacing (the floor of ``|grad u|^2`` is ``ABS_ZERO / spacing^2``).
    cap : float
        The highest speed.

    Returns
    -------
    callable
        ``velocity(x (k, 2)) -> (k, 2)``, the gradient interpolated bilinearly at the
        points clipped to the grid.
    """
    from scipy.interpolate import RegularGridInterpolator

    gi = [RegularGridInterpolator((ys, xs), grad[..., c], bounds_error=False, fill_value=None)
          for c in (0, 1)]
    lo = np.array([xs[0], ys[0]])
    hi = np.array([xs[-1], ys[-1]])

    def f(x):
        x = np.clip(x, lo, hi)
        yx = x[:, ::-1]
        g = np.column_stack([gi[0](yx), gi[1](yx)])
        g2 = np.maximum(np.einsum("ij,ij->i", g, g), ABS_ZERO / spacing ** 2)
        v = g / g2[:, None]
        sp = np.linalg.norm(v, axis=1, keepdims=True)
        return v * np.minimum(1.0, cap / np.maximum(sp, ABS_ZERO))

    return f


def _integrate_levels(f, P, du):
    """RK4 in ``u`` from ``P`` (``u = 0``), ``HP_SUBSTEPS`` per level step.

    Parameters
    ----------
    f : callable
        :func:`_heat_velocity`.
    P : (k, 2) float
    du : float
        The sub-step, ``1 / ((TIME_SAMPLES - 1) HP_SUBSTEPS)``.

    Returns
    -------
    (TIME_SAMPLES, k, 2) float
        The points at ``u = j / (TIME_SAMPLES - 1)``.
    """
    steps = (TIME_SAMPLES - 1) * HP_SUBSTEPS
    x = P.copy()
    out = [x.copy()]
    for s in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * du * k1)
        k3 = f(x + 0.5 * du * k2)
        k4 = f(x + du * k3)
        x = x + du / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (s + 1) % HP_SUBSTEPS == 0:
            out.append(x.copy())
    return np.stack(out)


def _end_on_q(S, inside, Q, closed):
    """Trajectories ended where they first leave the gap (they reached ``Q``), at their foot.

    Parameters
    ----------
    S : (T, k, 2) float
        Points of the trajectories at the level steps.
    inside : callable
        The gap's test.
    Q : (m, 2) float
    closed : bool

    Returns
    -------
    (T, k, 2) float
        From the first step outside the gap on (the last step if none), the closest point
        on ``Q`` to the point there.
    """
    T, k = S.shape[:2]
    ins = inside(S[1:].reshape(-1, 2)).reshape(T - 1, k)
    left = ~ins
    first = np.where(left.any(axis=0), np.argmax(left, axis=0) + 1, T - 1)   # (k,)
    end = S[first, np.arange(k)]
    foot = closest_points(end, Q, closed=closed)[0]
    later = np.arange(T)[:, None] >= first[None, :]
    return np.where(later[..., None], foot[None], S)


def heat_propagation(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Heat Propagation (HP, paper section 2): trajectories along the gradient of steady heat.

    Parameters
    ----------
    P, Q, closed, samples, names
        As for :func:`slicerecon.morph.morphs.correspond` (``samples=None``: a common spacing).

    Returns
    -------
    Morph
        One pair per sample of ``P``; its trajectory follows ``grad u`` of the steady heat
        ``u`` in the gap (``u = 0`` on ``P``, ``1`` on ``Q``; :func:`heat_field` on a grid of
        spacing the mean curve length over ``HP_GRID_DIVISIONS``), integrated by RK4 in ``u``
        (``dx/du = grad u / |grad u|^2``, so the point at ``u = t`` is on the level set
        ``u = t``) and ended on ``Q``: ``q`` is where it lands.  ``path.at_time(t)`` gives the
        level sets, ``trajectory(t)`` the points at uniform arc length.  Crossing curves (loops
        or strokes) are cut into stroke pairs, one lune each.

    Raises
    ------
    CompatibilityError
        Loops that neither cross nor nest (no gap between them).

    Notes
    -----
    Between concentric circles of radii ``r1`` (``P``) and ``r2`` (``Q``) the steady heat is
    ``u = log(r / r1) / log(r2 / r1)``: the trajectories are radial and the level set
    ``u = t`` is the circle of radius ``r1 (r2 / r1)^t``.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = heat_propagation(c, 2 * c, samples=False)
    >>> r = np.linalg.norm(mo.path.at_time(0.5), axis=1)
    >>> bool(np.abs(r - np.sqrt(2)).max() < 0.02)
    True
    """
    P, Q, closed, resampled = _inputs(P, Q, closed, samples, names, equal=False)
    LP, LQ = curve_length(P, closed=closed), curve_length(Q, closed=closed)
    grid = 0.5 * (LP + LQ) / HP_GRID_DIVISIONS
    h = _spacing(P, Q, closed)
    pieces = split_at_crossings(P, Q, closed=closed)
    if pieces is None:
        S = _trace_piece(P, Q, closed, grid)
        Pm, Qm = P, Q
    else:
        pieces = _resampled_pieces(pieces, h, equal=False)
        S = _join([_trace_piece(a, b, False, grid) for a, b in pieces], closed)
        Pm, Qm = _join([a for a, _ in pieces], closed), _join([b for _, b in pieces], closed)
        resampled = True
    return _frames_morph("hp", Pm, Qm, closed, S, resampled)


# --------------------------------------------------------------------------------------------
# registry

#: The baselines of section 2, in the order the paper gives them.
BASELINES = [MorphSpec(_name, _fn, "baseline", _desc) for _name, _fn, _desc in (
        ("li", linear_interpolation,
         "Linear Interpolation: uniform arc-length pairs, best cyclic start, straight paths (section 2)"),
        ("cp", closest_projection,
         "Closest Projection: each sample of P to its closest point on Q, straight paths (section 2)"),
        ("ci", curvature_interpolation,
         "Curvature Interpolation: edge lengths and turning angles interpolated, closed by least "
         "change of lengths (section 2)"),
        ("lb", laplace_blending,
         "Laplace Blending: neighbour-relative coordinates blended, least-squares curve (section 2)"),
        ("hp", heat_propagation,
         "Heat Propagation: gradient of steady heat in the gap, level sets as frames (section 2)"))]
