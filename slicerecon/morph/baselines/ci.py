"""CI, curvature interpolation (paper, section 2): edge lengths and turning angles
interpolated, loops closed by the least change of lengths, strokes fitted to their ends.
"""

from __future__ import annotations

import numpy as np

from ...errors import CurveError
from ...tolerances import (
    ABS_ZERO,
)
from ..base import (
    Morph,
)
from .common import _corresponded_frames, _frames_t, _pair_arrays

__all__ = ['ci_frames', 'curvature_interpolation']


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
