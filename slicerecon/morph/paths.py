"""The five b-morph paths of section 4.2 and the average curves M, L, T, N, B.

Each ball-map pair gives an isosceles triangle ``(p, m, q)``: ``m`` is the centre of the disk
``D`` of radius ``r = |m - p| = |m - q|`` tangent to ``P`` at ``p`` and to ``Q`` at ``q``.
The paths from ``p`` to ``q`` are

* ``hat``: the broken line ``p -> m -> q``;
* ``linear``: the segment ``pq``;
* ``tangent``: the shorter arc of the boundary of ``D`` from ``p`` to ``q``;
* ``circular``: the arc through ``p`` and ``q`` orthogonal to ``D`` (so orthogonal to ``P`` at
  ``p`` and to ``Q`` at ``q``); its centre is where the tangents of ``P`` at ``p`` and of ``Q``
  at ``q`` meet, and it is the segment ``pq`` when they are parallel;
* ``parabolic``: the quadratic Bezier curve with control points ``p, m, q``.

Every path is parameterised by uniform arc length: ``point(t)`` for ``t`` in ``[0, 1]`` lies
at arc length ``t * length`` from ``p``.  Lines and arcs use closed forms; the Bezier inverts
its arc length with a table of Gauss-Legendre integrals and Newton steps, all vectorised
over the pairs.  All paths are symmetric: the path of ``(q, m, p)`` is the path of
``(p, m, q)`` run backwards.

Coordinates are in the units of the input (millimetres for slice contours).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CurveError, MethodError
from ..tolerances import ABS_ZERO, PARALLEL_ANGLE

__all__ = ["PATH_KINDS", "AVERAGE_KINDS", "Path", "make_path", "hat", "linear", "tangent",
           "circular", "parabolic", "average_curve"]

PATH_KINDS = ("hat", "linear", "tangent", "circular", "parabolic")

#: Average curves of section 4.2: the locus of ``m`` and of each path's midpoint.
AVERAGE_KINDS = {"M": None, "L": "linear", "T": "tangent", "N": "circular", "B": "parabolic"}

# Gauss-Legendre nodes on [0, 1] for the Bezier arc length
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W
_PANELS = 32


def _check_triangle(p, m, q, normal):
    arrs = []
    for name, a in (("p", p), ("m", m), ("q", q)):
        a = np.asarray(a, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2:
            raise CurveError(f"{name} must be (k, 2) float; got {a.shape}")
        arrs.append(a)
    if not (arrs[0].shape == arrs[1].shape == arrs[2].shape):
        raise CurveError(f"p, m, q must have the same shape; got {arrs[0].shape}, "
                         f"{arrs[1].shape}, {arrs[2].shape}")
    if not all(np.all(np.isfinite(a)) for a in arrs):
        raise CurveError("p, m, q hold NaN or infinite values")
    if normal is not None:
        normal = np.asarray(normal, dtype=float)
        if normal.shape != arrs[0].shape:
            raise CurveError(f"normal must be {arrs[0].shape} float; got {normal.shape}")
    return arrs[0], arrs[1], arrs[2], normal


def _unit(v, fallback):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.array(fallback, dtype=float, copy=True), where=n > ABS_ZERO)


def _perp(v):
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _t_array(t):
    t = np.asarray(t, dtype=float)
    if np.any((t < 0) | (t > 1)) or not np.all(np.isfinite(t)):
        raise CurveError("t must lie in [0, 1]")
    return t


@dataclass(frozen=True, eq=False)
class Path:
    """Paths from ``p`` to ``q``, one per pair, with a uniform arc-length parameter.

    Attributes
    ----------
    kind : str
        One of :data:`PATH_KINDS`.
    p, m, q : (k, 2) float
        The triangles.
    start_dir : (k, 2) float
        Unit direction at which the path leaves ``p``.
    length : (k,) float
        Arc length of each path.
    """

    kind: str
    p: np.ndarray
    m: np.ndarray
    q: np.ndarray
    start_dir: np.ndarray
    length: np.ndarray
    _arc: tuple = ()  # (curvature (k,)) for arcs
    _table: np.ndarray | None = None  # (k, PANELS + 1) cumulative Bezier arc length

    # -- evaluation -------------------------------------------------------------------
    def point(self, t):
        """Points at uniform arc-length parameter ``t``.

        Parameters
        ----------
        t : float or (T,) array_like of float in [0, 1]

        Returns
        -------
        (k, 2) float for scalar ``t``, (T, k, 2) float for an array.
        """
        return self._eval(t, want="point")

    def direction(self, t):
        """Unit tangent direction of travel at ``t``; same shapes as :meth:`point`.

        Where a path has zero length (``p == q``, the curves cross) it is ``start_dir``.
        """
        return self._eval(t, want="dir")

    def point_along(self, t):
        """Points at one parameter per path, or one row of parameters per path.

        Parameters
        ----------
        t : (k,) or (k, R) array_like of float in [0, 1]
            Uniform arc-length parameter of each path (a surface loft times each
            trajectory on its own).

        Returns
        -------
        (k, 2) float, or (k, R, 2) float.
        """
        ta = _t_array(t)
        if ta.ndim not in (1, 2) or ta.shape[0] != len(self.length):
            raise CurveError(f"t must be ({len(self.length)},) or ({len(self.length)}, R); "
                             f"got {ta.shape}")
        single = ta.ndim == 1
        tt = (ta[:, None] if single else ta).T  # (R, k)
        out = np.moveaxis(np.asarray(self._eval_s(tt * self.length[None, :], "point")), 0, 1)
        return out[:, 0] if single else out

    def _eval(self, t, want):
        ta = _t_array(t)
        scalar = ta.ndim == 0
        tt = np.atleast_1d(ta)[:, None]  # (T, 1)
        out = self._eval_s(tt * self.length[None, :], want)  # s: (T, k) arc length from p
        return out[0] if scalar else out

    def _eval_s(self, s, want):
        """Points (``want == "point"``) or unit directions at arc lengths ``s`` (T, k)."""
        k = self.kind
        if k == "linear":
            out = self._linear_at(s, want)
        elif k == "hat":
            out = self._hat_at(s, want)
        elif k in ("tangent", "circular"):
            out = self._arc_at(s, want)
        elif k == "parabolic":
            out = self._parabolic_at(s, want)
        else:  # pragma: no cover - kinds are checked at construction
            raise MethodError(k)
        return np.asarray(out)

    def _linear_at(self, s, want):
        """Straight from ``p`` along the start direction."""
        d = self.start_dir[None]
        if want == "point":
            return self.p[None] + s[..., None] * d
        return np.broadcast_to(d, s.shape + (2,))

    def _hat_at(self, s, want):
        """Straight to ``m`` along the start direction, then straight to ``q``."""
        p, m, q = self.p, self.m, self.q
        r = 0.5 * self.length[None, :]
        first = s <= r
        d1 = self.start_dir[None]
        d2 = _unit(q - m, self.start_dir)[None]
        if want == "point":
            return np.where(first[..., None], p[None] + s[..., None] * d1,
                            m[None] + (s - r)[..., None] * d2)
        second = (s >= r) & (self.length[None, :] > 0)
        return np.where(second[..., None], d2, d1)

    def _arc_at(self, s, want):
        """On the circle of curvature ``_arc[0]`` leaving ``p`` along the start direction."""
        kap = self._arc[0][None, :]
        d = self.start_dir[None]
        n = _perp(d)
        phi = kap * s
        if want == "point":
            # p + d sin(ks)/k + n (1 - cos(ks))/k, written without cancellation
            a = s * np.sinc(phi / np.pi)
            half = 0.5 * phi
            b = s * np.sin(half) * np.sinc(half / np.pi)
            return self.p[None] + a[..., None] * d + b[..., None] * n
        return np.cos(phi)[..., None] * d + np.sin(phi)[..., None] * n

    def _parabolic_at(self, s, want):
        """On the quadratic Bezier ``p, m, q``, at the parameter of arc length ``s``."""
        p, m, q = self.p, self.m, self.q
        u = self._bezier_u(s)
        if want == "point":
            w0 = (1 - u) ** 2
            w1 = 2 * u * (1 - u)
            w2 = u * u
            return w0[..., None] * p + w1[..., None] * m + w2[..., None] * q
        v = (1 - u)[..., None] * (m - p)[None] + u[..., None] * (q - m)[None]
        return _unit(v, np.broadcast_to(self.start_dir, v.shape))

    # -- Bezier arc length ---------------------------------------------------------------
    def _speed(self, u):
        """|B'(u)| for (T, k) u."""
        a = (self.m - self.p)[None]
        b = (self.q - self.m)[None]
        v = 2.0 * ((1 - u)[..., None] * a + u[..., None] * b)
        return np.linalg.norm(v, axis=-1)

    def _integral(self, u0, u1):
        """Arc length from u0 to u1 ((T, k) each) by 5-point Gauss-Legendre."""
        h = u1 - u0
        acc = np.zeros_like(h)
        for x, w in zip(_GL_X, _GL_W):
            acc += w * self._speed(u0 + x * h)
        return acc * h

    def _bezier_u(self, s):
        tab = self._table  # (k, P+1)
        nP = tab.shape[1] - 1
        # panel holding s: count table entries below it
        j = np.clip((tab[None, :, 1:] < s[..., None]).sum(axis=-1), 0, nP - 1)  # (T, k)
        kk = np.arange(tab.shape[0])[None, :]
        s0 = tab[kk, j]
        s1 = tab[kk, j + 1]
        u0 = j / nP
        width = np.where(s1 - s0 > 0, s1 - s0, 1.0)
        u = u0 + np.clip((s - s0) / width, 0.0, 1.0) / nP
        for _ in range(4):  # Newton on S(u) = s within the panel
            f = s0 + self._integral(u0, u) - s
            sp = self._speed(u)
            step = np.divide(f, sp, out=np.zeros_like(f), where=sp > ABS_ZERO)
            u = np.clip(u - step, u0, u0 + 1.0 / nP)
        return u

    def reversed(self) -> "Path":
        """The same paths from ``q`` to ``p``."""
        return make_path(self.kind, self.q, self.m, self.p, normal=-self.end_dir())

    def end_dir(self):
        """Unit direction of travel at ``q`` (``t = 1``)."""
        return self.direction(1.0)


def make_path(kind: str, p, m, q, *, normal=None) -> Path:
    """Paths of one kind for ``k`` triangles ``(p, m, q)`` (paper, section 4.2).

    Parameters
    ----------
    kind : str
        ``"hat"``, ``"linear"``, ``"tangent"``, ``"circular"`` or ``"parabolic"``.
    p, m, q : (k, 2) array_like of float
        Start point, disk centre and end point; ``|m - p| = |m - q|`` for ball-map pairs.
    normal : (k, 2) array_like of float, optional
        Unit normal of ``P`` at ``p`` towards the gap, used where the disk has radius 0
        (``p == m == q``, where the curves cross) as the direction of travel.  Elsewhere the
        normal is ``(m - p) / r``.

    Returns
    -------
    Path

    Raises
    ------
    MethodError
        For an unknown kind; the message lists the valid ones.
    CurveError
        For arrays of the wrong shape or with NaNs.

    Examples
    --------
    >>> path = make_path("circular", [[1.0, 0.0]], [[1.0, 1.0]], [[0.0, 1.0]])
    >>> np.round(path.point(0.5), 6)   # on the unit circle about (0, 0): orthogonal arc
    array([[0.707107, 0.707107]])
    """
    if kind not in PATH_KINDS:
        raise MethodError(f"unknown path {kind!r}; valid paths: {', '.join(PATH_KINDS)}")
    p, m, q, normal = _check_triangle(p, m, q, normal)
    fallback = normal if normal is not None else np.tile([1.0, 0.0], (len(p), 1))
    nrm = _unit(m - p, fallback)            # disk normal at p (into the gap)
    chord = q - p
    if kind == "linear":
        return Path(kind, p, m, q, _unit(chord, nrm), np.linalg.norm(chord, axis=1))
    if kind == "hat":
        r = np.linalg.norm(m - p, axis=1)
        return Path(kind, p, m, q, nrm, r + np.linalg.norm(q - m, axis=1))
    if kind in ("tangent", "circular"):
        return _arc_path(kind, p, m, q, nrm, chord)
    return _parabolic_path(p, m, q, _unit(m - p, _unit(chord, nrm)))


def _arc_path(kind, p, m, q, nrm, chord):
    """Circular arcs from ``p`` to ``q``, leaving ``p`` along the normal or the tangent.

    Parameters
    ----------
    kind : str
        ``"circular"`` (start along ``nrm``) or ``"tangent"`` (along ``P``'s tangent, the
        way of the chord).
    p, m, q : (k, 2) float
    nrm : (k, 2) float
        Unit normals at ``p``.
    chord : (k, 2) float
        ``q - p``.

    Returns
    -------
    Path
        With the arcs' lengths and curvatures (straight where the start direction is
        within ``PARALLEL_ANGLE`` of the chord, or the chord is empty).
    """
    c = np.linalg.norm(chord, axis=1)
    if kind == "circular":
        d = nrm
    else:
        tang = _perp(nrm)
        d = np.where((np.einsum("ij,ij->i", tang, chord) < 0)[:, None], -tang, tang)
    # signed angle phi from d to the chord; the arc turns by 2 phi over the chord
    cosang = np.einsum("ij,ij->i", d, chord)
    sinang = np.einsum("ij,ij->i", _perp(d), chord)
    phi = np.arctan2(sinang, cosang)
    straight = (np.abs(phi) < PARALLEL_ANGLE) | (c <= ABS_ZERO)
    sphi = np.sin(phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        length = np.where(straight, c, c * phi / sphi)
        kap = np.where(straight, 0.0, 2.0 * sphi / np.where(c > 0, c, 1.0))
    return Path(kind, p, m, q, d, length, _arc=(kap,))


def _parabolic_path(p, m, q, d):
    """Quadratic Bezier paths with control point ``m``, and their arc-length tables.

    Parameters
    ----------
    p, m, q : (k, 2) float
    d : (k, 2) float
        Unit start directions.

    Returns
    -------
    Path
        With the cumulative arc length at ``_PANELS`` equal steps of the Bezier parameter
        (5-point Gauss-Legendre on each), for the uniform arc-length parameter.
    """
    k = len(p)
    path = Path("parabolic", p, m, q, d, np.zeros(k))
    edges = np.linspace(0.0, 1.0, _PANELS + 1)
    u0 = np.broadcast_to(edges[:-1, None], (_PANELS, k))
    u1 = np.broadcast_to(edges[1:, None], (_PANELS, k))
    pieces = path._integral(u0, u1)  # (PANELS, k)
    table = np.concatenate([np.zeros((1, k)), np.cumsum(pieces, axis=0)], axis=0).T
    return Path("parabolic", p, m, q, d, table[:, -1].copy(), _table=np.ascontiguousarray(table))


def hat(p, m, q, *, normal=None) -> Path:
    """Hat paths ``p -> m -> q`` (section 4.2); see :func:`make_path`."""
    return make_path("hat", p, m, q, normal=normal)


def linear(p, m, q, *, normal=None) -> Path:
    """Linear paths, the segments ``pq`` (section 4.2); see :func:`make_path`."""
    return make_path("linear", p, m, q, normal=normal)


def tangent(p, m, q, *, normal=None) -> Path:
    """Tangent paths, the shorter arcs of the disk boundary (section 4.2); see :func:`make_path`."""
    return make_path("tangent", p, m, q, normal=normal)


def circular(p, m, q, *, normal=None) -> Path:
    """Circular paths, orthogonal to both curves (section 4.2); see :func:`make_path`."""
    return make_path("circular", p, m, q, normal=normal)


def parabolic(p, m, q, *, normal=None) -> Path:
    """Parabolic paths, quadratic Bezier ``p, m, q`` (section 4.2); see :func:`make_path`."""
    return make_path("parabolic", p, m, q, normal=normal)


def average_curve(kind: str, p, m, q, *, normal=None) -> np.ndarray:
    """An average curve of ``P`` and ``Q`` (section 4.2, figure 7).

    Parameters
    ----------
    kind : str
        ``"M"`` (the disk centres: the median), ``"L"`` (midpoints of the linear paths: the
        midpoint locus of Asada and Brady), ``"T"`` (of the tangent paths: the PISA),
        ``"N"`` (of the circular paths) or ``"B"`` (of the parabolic paths).
    p, m, q : (k, 2) array_like of float
        Ball-map triangles, in their order along the curves.
    normal : (k, 2) array_like of float, optional
        As for :func:`make_path`.

    Returns
    -------
    (k, 2) float
        The points of the average curve, in the order of the pairs.
    """
    if kind not in AVERAGE_KINDS:
        raise MethodError(f"unknown average curve {kind!r}; valid: {', '.join(AVERAGE_KINDS)}")
    if AVERAGE_KINDS[kind] is None:
        return _check_triangle(p, m, q, normal)[1].copy()
    return make_path(AVERAGE_KINDS[kind], p, m, q, normal=normal).point(0.5)
