"""What the baseline morphs share: trajectories given as frames (:class:`FramePaths`), the
inputs resampled alike, the best cyclic start and the split at crossings (the paper's
section 2: "split the curves at their intersections and performed morphs independently on
corresponding strokes"), and the Morph records of straight or framed trajectories.
"""

from __future__ import annotations

import numpy as np

from ...contours.curves import (
    as_curve,
    cumulative_length,
    curve_length,
    normals,
    resample,
)
from ...errors import CompatibilityError, CurveError
from ...tolerances import (
    OVERLAP_REL,
)
from ..ballmap import prepare_pair
from ..base import (
    Morph,
    SampledPaths,
    _check_closed,
    _prepare,
    _resample_pair,
    _sample_count,
)
from ..paths import make_path

__all__ = ['FramePaths', 'best_cyclic_shift', 'split_at_crossings', 'TIME_SAMPLES']


#: Frames (time samples, both ends included) kept for the trajectories of ``ci``, ``lb``, ``hp``.
TIME_SAMPLES = 33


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


def _li_pairs(P, Q, closed):
    """LI's pairs: ``Q`` rolled to the best cyclic start on ``P`` (loops), as given (strokes)."""
    if closed:
        Q = np.roll(Q, -best_cyclic_shift(P, Q), axis=0)
    return P, Q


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
