"""The 2D curve pairs of the b-morph paper's figures 11, 12 and 13: :func:`offset_circles`,
:func:`s_strokes` and :func:`apple_pear`.

Curves are ``(n, 2)`` float arrays of ``(x, y)`` mm, loops counter-clockwise seen from +z,
not repeating their first point.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import (
    CurveError,
)
from .shapes import _positive

__all__ = ['offset_circles', 's_strokes', 'apple_pear']


def _check_n(n, need: int) -> int:
    if int(n) != n or n < need:
        raise CurveError(f"n must be an integer >= {need}; got {n!r}")
    return int(n)


def _uniform(fn, n: int, *, closed: bool, dense: int = 20001) -> np.ndarray:
    """``n`` points of the parametric curve ``fn(t)``, ``t`` in [0, 1], equally spaced in arc length.

    Arc length is integrated on ``dense`` chords and inverted by interpolation; every
    returned point lies exactly on the curve.
    """
    t = np.linspace(0.0, 1.0, dense)
    pts = fn(t)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    target = s[-1] * (np.arange(n) / n if closed else np.linspace(0.0, 1.0, n))
    return fn(np.interp(target, s, t))


def _polar(radius_fn, center):
    def fn(t):
        th = 2 * np.pi * t
        r = radius_fn(th)
        return np.column_stack([center[0] + r * np.cos(th), center[1] + r * np.sin(th)])
    return fn


def offset_circles(*, n: int = 128, radius: float = 10.0, offset: float = 6.0):
    """Two equal circles whose centres are ``offset`` apart along x (paper figure 11).

    Returns
    -------
    P, Q : (n, 2) float
        CCW loops, uniform in arc length, P centred at the origin and Q at ``(offset, 0)``;
        for ``0 < offset < 2 radius`` they cross at exactly two points
        ``(offset / 2, +-sqrt(radius^2 - offset^2 / 4))``.
    """
    n = _check_n(n, 3)
    r = _positive(radius, "radius")
    d = _positive(offset, "offset")
    if not d < 2 * r:
        raise CurveError(f"offset must be < 2 * radius for the circles to cross; got offset={d}, radius={r}")
    th = 2 * np.pi * np.arange(n) / n
    P = np.column_stack([r * np.cos(th), r * np.sin(th)])
    return P, P + [d, 0.0]


def s_strokes(*, n: int = 101, length: float = 20.0, amplitude: float = 2.5):
    """Two S-shaped strokes with shared end points, mirror images of each other (figure 12).

    ``P(t) = (amplitude sin(2 pi t), length (t - 1/2))`` for ``t`` in [0, 1] runs from
    ``(0, -length/2)`` to ``(0, length/2)``; ``Q`` is ``P`` mirrored in the line through the
    end points (the y axis), ``(x, y) -> (-x, y)``.  They cross at the origin, in the middle.
    The pair is b-compatible only while ``amplitude <= length / (2 pi)`` (beyond it the disk
    at the middle of each lobe touches the other stroke twice); the default 2.5 for a length
    of 20 is inside that bound, as the paper's figure 12 pair is.

    Returns
    -------
    P, Q : (n, 2) float
        Strokes uniform in arc length, both from ``(0, -length/2)`` to ``(0, length/2)``.
    """
    n = _check_n(n, 2)
    L = _positive(length, "length")
    a = _positive(amplitude, "amplitude")
    P = _uniform(lambda t: np.column_stack([a * np.sin(2 * np.pi * t), L * (t - 0.5)]), n, closed=False)
    P[0] = (0.0, -L / 2)
    P[-1] = (0.0, L / 2)
    return P, P * [-1.0, 1.0]


def _bump(th, at, kappa):
    """Smooth periodic bump (von Mises shape), 1 at angle ``at``."""
    return np.exp(kappa * (np.cos(th - at) - 1.0))


def _apple_r(th):
    return 10.0 * (1.0 + 0.04 * np.cos(2 * th) - 0.2 * _bump(th, np.pi / 2, 10.0)
                   - 0.05 * _bump(th, -np.pi / 2, 8.0))


def _pear_r(th):
    return 7.0 * (1.0 + 1.3 * _bump(th, np.pi / 2, 7.0) + 0.1 * np.cos(2 * th))


def apple_pear(*, n: int = 200):
    """An apple-shaped loop and a pear-shaped loop of equal area, overlapping (figure 13).

    Both are smooth star-shaped polar curves ``r(theta) (cos theta, sin theta)`` with
    ``r > 0`` (so simple): the apple is a round, slightly wide loop with a dimple at the top
    and a shallower one at the bottom; the pear is a round bulb with a narrower neck and top.  The pear is
    scaled to the apple's area and placed so the two overlap.

    Returns
    -------
    P, Q : (n, 2) float
        CCW loops, uniform in arc length (mm): ``P`` the apple about the origin, ``Q`` the
        pear about ``(2, -4)``.
    """
    n = _check_n(n, 3)
    th = np.linspace(0, 2 * np.pi, 4097)[:-1]
    area_a = 0.5 * np.mean(_apple_r(th) ** 2) * 2 * np.pi
    area_p = 0.5 * np.mean(_pear_r(th) ** 2) * 2 * np.pi
    k = math.sqrt(area_a / area_p)
    P = _uniform(_polar(_apple_r, (0.0, 0.0)), n, closed=True)
    Q = _uniform(_polar(lambda t: k * _pear_r(t), (2.0, -4.0)), n, closed=True)
    return P, Q
