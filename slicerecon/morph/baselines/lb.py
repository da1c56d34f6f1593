"""LB, Laplace blending (paper, section 2): the curves' neighbour-relative (Laplacian)
coordinates blended, each frame the least-squares curve that has them.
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

__all__ = ['lb_frames', 'laplace_blending']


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
