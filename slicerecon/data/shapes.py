"""Analytic 3D shapes with their exact surfaces, the truth that reconstructions are scored against.

Every shape is defined in physical millimetres by an implicit function on ``(n, 3)`` points
``(x, y, z)`` (negative strictly inside), and knows its exact volume and surface area
(closed forms where they exist, else a numerically converged value with its stated error),
its bounding box, and a fine triangle mesh of its surface for scoring reconstructions.
The named shapes (:data:`SHAPES`, :func:`make_shape`) are a sphere, a tilted ellipsoid, a
torus lying on its side (slices 1 -> 2 -> 1 blobs), a standing torus (annular slices), a
Y-tube (1 -> 2), a hollow shell (a nested cavity), two disjoint objects (binary or label
map) and a twisted ellipsoid (slices that turn).

Conventions (``docs/conventions.md``): points are ``(x, y, z)`` mm; meshes ``(V, F)`` have
outward normals.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..errors import (
    LabelError,
    MethodError,
    SliceReconError,
    SpacingError,
)
from ..tolerances import (
    ABS_ZERO,
    SYNTH_GRADIENT_STEP,
    SYNTH_INSIDE_ABS,
    SYNTH_PROJECT_ABS,
)

__all__ = ['Shape', 'Ellipsoid', 'Torus', 'CapsuleTree', 'Shell', 'Disjoint', 'Twisted', 'SHAPES', 'make_shape', 'sphere', 'ellipsoid', 'torus_lying', 'torus_standing', 'y_tube', 'hollow_shell', 'two_objects', 'twisted_ellipsoid', 'ellipsoid_area']


def _as_points(points, name: str = "points") -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2:
        raise SliceReconError(f"{name} must be (n, 3) float; got an array with {arr.ndim} dimension(s)")
    if arr.shape[1] != 3:
        raise SliceReconError(f"{name} must be (n, 3) float; got {arr.shape}")
    return arr


def _vec3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise SliceReconError(f"{name} must be 3 finite numbers; got {value!r}")
    return arr


def _positive(value, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise SliceReconError(f"{name} must be a positive finite number; got {value!r}")
    return v


def _spacing3(spacing) -> tuple[float, float, float]:
    arr = np.asarray(spacing, dtype=float)
    if arr.shape != (3,):
        raise SpacingError(f"spacing must be (dz, dy, dx) mm, 3 numbers; got {spacing!r}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SpacingError(f"spacing must be positive and finite; got {spacing!r}")
    return tuple(float(v) for v in arr)


def _rotation(angles_deg) -> np.ndarray:
    """Rotation matrix of extrinsic rotations about x, then y, then z (degrees)."""
    from scipy.spatial.transform import Rotation

    a = _vec3(angles_deg, "angles_deg")
    return Rotation.from_euler("xyz", a, degrees=True).as_matrix()


def ellipsoid_area(a: float, b: float, c: float) -> float:
    """Exact surface area of an ellipsoid with semi-axes ``a, b, c`` (mm -> mm^2).

    Uses Carlson's symmetric integral (DLMF 19.33.1): ``S = 4 pi a b c R_G(a^-2, b^-2, c^-2)``
    evaluated by :func:`scipy.special.elliprg` to double precision.

    >>> round(ellipsoid_area(1.0, 1.0, 1.0) / math.pi, 12)
    4.0
    """
    from scipy.special import elliprg

    a, b, c = (_positive(v, "semi-axis") for v in (a, b, c))
    return float(4.0 * math.pi * a * b * c * elliprg(a ** -2, b ** -2, c ** -2))


class Shape:
    """A closed solid in physical mm with its exact measures and a truth surface.

    Subclasses define :meth:`implicit` (negative strictly inside), :attr:`volume`,
    :attr:`area`, :attr:`bounds` and :meth:`truth_mesh`.

    Attributes
    ----------
    name : str
        The registry name that made the shape (``"sphere"``, ``"y_tube"``, ...).
    params : dict
        The keyword arguments of :func:`make_shape` that rebuild it (JSON-serialisable).
    volume_error, area_error : float
        Absolute error bound of :attr:`volume` (mm^3) and :attr:`area` (mm^2); 0 where the
        value is a closed form evaluated to double precision.
    """

    name: str = "shape"
    params: dict = {}
    volume_error: float = 0.0
    area_error: float = 0.0

    def implicit(self, points: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """Implicit value ``(n,)`` at ``(n, 3)`` points: < 0 inside, > 0 outside."""
        raise NotImplementedError

    def inside(self, points) -> np.ndarray:
        """Whether each of the ``(n, 3)`` mm points lies strictly inside, ``(n,)`` bool.

        Points exactly on the surface count as outside.
        """
        return self.implicit(_as_points(points)) < 0

    def label_of(self, points) -> np.ndarray:
        """Label ``(n,)`` uint8 of each ``(n, 3)`` point: 0 outside, the part's label inside."""
        return self.inside(points).astype(np.uint8)

    @property
    def labels(self) -> tuple[int, ...]:
        """Labels the shape paints (sorted)."""
        return (1,)

    def volume_of(self, label: int) -> float:
        """Exact volume (mm^3) of the part carrying ``label``."""
        self._check_label(label)
        return self.volume

    def area_of(self, label: int) -> float:
        """Exact surface area (mm^2) of the part carrying ``label``."""
        self._check_label(label)
        return self.area

    def _check_label(self, label) -> None:
        if label not in self.labels:
            raise LabelError(f"label {label!r} is not in shape {self.name!r}; it has {list(self.labels)}")

    def translated(self, offset) -> "Shape":
        """The same shape moved by ``offset`` (3,) mm."""
        raise NotImplementedError  # pragma: no cover - abstract

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, params={self.params!r})"


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Ellipsoid(Shape):
    """Solid ellipsoid ``|R^T (p - center) / semi_axes| < 1``.

    Parameters
    ----------
    semi_axes : (3,) float
        Semi-axes ``(a, b, c)`` mm along the body axes.
    rotation : (3, 3) float
        Columns are the body axes in the physical frame.
    center : (3,) float
        Centre ``(x, y, z)`` mm.

    Notes
    -----
    Volume ``4/3 pi a b c`` and area by :func:`ellipsoid_area` are exact.  The truth mesh is a
    subdivided icosahedron mapped affinely onto the surface, so every vertex lies on it to
    round-off; the faces are chords, so the mesh volume and area fall short of the exact
    values by a relative ``O((edge / min curvature radius)^2)``.  All planar sections of an
    ellipsoid by parallel planes are homothetic: slice contours of a tilted ellipsoid are
    ellipses rotated off the image axes whose centres shift and whose sizes change from
    slice to slice, but which do not turn.
    """

    semi_axes: np.ndarray
    rotation: np.ndarray
    center: np.ndarray
    name: str = "ellipsoid"
    params: dict = dataclasses.field(default_factory=dict)

    def implicit(self, points):
        q = (np.asarray(points, dtype=float) - self.center) @ self.rotation / self.semi_axes
        return np.einsum("ij,ij->i", q, q) - 1.0

    @property
    def volume(self) -> float:
        a, b, c = self.semi_axes
        return float(4.0 / 3.0 * math.pi * a * b * c)

    @property
    def area(self) -> float:
        return ellipsoid_area(*self.semi_axes)

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` tight box ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` mm."""
        half = np.sqrt(((self.rotation * self.semi_axes) ** 2).sum(axis=1))
        return np.array([self.center - half, self.center + half])

    def truth_mesh(self, *, edge: float = 1.0):
        """Triangle mesh ``(V (n, 3) float mm, F (m, 3) int)`` of the surface, outward normals.

        ``edge`` is an upper bound (mm) on the mean edge length.
        """
        import trimesh

        edge = _positive(edge, "edge")
        # icosphere mean edge at subdivision s is about 1.21 / 2**s on the unit sphere
        s = max(1, math.ceil(math.log2(1.21 * float(self.semi_axes.max()) / edge)))
        ico = trimesh.creation.icosphere(subdivisions=min(s, 8), radius=1.0)
        v = np.asarray(ico.vertices)
        v = v / np.linalg.norm(v, axis=1, keepdims=True)
        V = (v * self.semi_axes) @ self.rotation.T + self.center
        return V, np.asarray(ico.faces, dtype=np.int64)

    def translated(self, offset):
        c = self.center + _vec3(offset, "offset")
        p = dict(self.params)
        if "center" in p:
            p["center"] = c.tolist()
        return dataclasses.replace(self, center=c, params=p)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Torus(Shape):
    """Solid ring torus with major radius ``R``, tube radius ``r < R``, axis ``axis``.

    Notes
    -----
    Volume ``2 pi^2 R r^2`` and area ``4 pi^2 R r`` are exact.  The truth mesh is the
    ``(u, v)`` parametric grid, vertices on the surface to round-off.
    """

    R: float
    r: float
    axis: np.ndarray
    center: np.ndarray
    name: str = "torus"
    params: dict = dataclasses.field(default_factory=dict)

    def _frame(self):
        n = self.axis
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(n, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        return e1, e2, n

    def implicit(self, points):
        d = np.asarray(points, dtype=float) - self.center
        h = d @ self.axis
        rho = np.sqrt(np.maximum(np.einsum("ij,ij->i", d, d) - h * h, 0.0))
        return (rho - self.R) ** 2 + h * h - self.r ** 2

    @property
    def volume(self) -> float:
        return float(2.0 * math.pi ** 2 * self.R * self.r ** 2)

    @property
    def area(self) -> float:
        return float(4.0 * math.pi ** 2 * self.R * self.r)

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` tight box mm: half-extent ``R sqrt(1 - n_i^2) + r`` along axis ``i``."""
        half = self.R * np.sqrt(np.clip(1.0 - self.axis ** 2, 0.0, 1.0)) + self.r
        return np.array([self.center - half, self.center + half])

    def truth_mesh(self, *, edge: float = 1.0):
        """Parametric grid mesh ``(V, F)``, outward normals, mean edge about ``edge`` mm."""
        edge = _positive(edge, "edge")
        nu = max(8, math.ceil(2 * math.pi * (self.R + self.r) / edge))
        nv = max(6, math.ceil(2 * math.pi * self.r / edge))
        u = 2 * math.pi * np.arange(nu) / nu
        v = 2 * math.pi * np.arange(nv) / nv
        uu, vv = np.meshgrid(u, v, indexing="ij")
        e1, e2, n = self._frame()
        rad = self.R + self.r * np.cos(vv)
        P = (rad * np.cos(uu))[..., None] * e1 + (rad * np.sin(uu))[..., None] * e2 \
            + (self.r * np.sin(vv))[..., None] * n
        V = P.reshape(-1, 3) + self.center
        i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
        a = i * nv + j
        b = ((i + 1) % nu) * nv + j
        c = ((i + 1) % nu) * nv + (j + 1) % nv
        d = i * nv + (j + 1) % nv
        F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
        return V, _orient_outward(V, F)

    def translated(self, offset):
        c = self.center + _vec3(offset, "offset")
        p = dict(self.params)
        if "center" in p:
            p["center"] = c.tolist()
        return dataclasses.replace(self, center=c, params=p)


def _capsule_sdf(p: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    foot = a + t[:, None] * ab
    return np.linalg.norm(p - foot, axis=1) - radius


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (C1); equals ``min(a, b)`` where ``|a - b| >= k``."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k / 4.0


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class CapsuleTree(Shape):
    """Smooth union of capsules: a branching tube (the Y-tube).

    ``implicit`` is the capsules' exact signed distances joined, in order, by the polynomial
    smooth minimum with blend width ``blend`` mm; it equals the true signed distance except
    within the blend, where it stays within ``blend / 4`` of the plain union's distance.

    Notes
    -----
    No closed form exists for the volume or area.  They are measured on two truth meshes
    (marching cubes of the implicit field with vertices projected onto the surface by
    Newton steps) at ``edge = h`` and ``h / 2`` and extrapolated (Richardson, second
    order); :attr:`volume_error` and :attr:`area_error` are the size of that extrapolation
    step, ``|m(h/2) - m(h)| / 3``, a conservative bound for a second-order error.
    """

    segments: np.ndarray   # (s, 2, 3) end points mm
    radii: np.ndarray      # (s,)
    blend: float
    center: np.ndarray
    name: str = "capsule_tree"
    params: dict = dataclasses.field(default_factory=dict)

    #: edge (mm) of the finer of the two meshes that measure volume and area
    measure_edge: float = 0.2

    def implicit(self, points):
        p = np.asarray(points, dtype=float) - self.center
        f = _capsule_sdf(p, self.segments[0, 0], self.segments[0, 1], self.radii[0])
        for (a, b), rad in zip(self.segments[1:], self.radii[1:]):
            f = _smin(f, _capsule_sdf(p, a, b, rad), self.blend)
        return f

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` box mm that contains the shape (capsule boxes grown by ``blend / 4``)."""
        ends = self.segments.reshape(-1, 3)
        rr = np.repeat(self.radii, 2)[:, None] + self.blend / 4.0
        return np.array([(ends - rr).min(0), (ends + rr).max(0)]) + self.center

    def truth_mesh(self, *, edge: float = 0.5):
        """Marching-cubes mesh ``(V, F)`` on an ``edge`` mm grid, vertices projected on the surface.

        Every vertex has ``|implicit| < SYNTH_PROJECT_ABS``; face interiors are chords at a
        distance ``O(edge^2 / curvature radius)`` from the surface.
        """
        edge = _positive(edge, "edge")
        lo, hi = self.bounds
        return _implicit_mesh(self.implicit, lo, hi, edge)

    def _measures(self):
        return _capsule_measures(self._key(), self.measure_edge)

    def _key(self):
        return (tuple(self.segments.ravel().tolist()), tuple(self.radii.tolist()), self.blend)

    @property
    def volume(self) -> float:
        return self._measures()[0]

    @property
    def area(self) -> float:
        return self._measures()[1]

    @property
    def volume_error(self) -> float:
        return self._measures()[2]

    @property
    def area_error(self) -> float:
        return self._measures()[3]

    def translated(self, offset):
        c = self.center + _vec3(offset, "offset")
        p = dict(self.params)
        if "center" in p:
            p["center"] = c.tolist()
        return dataclasses.replace(self, center=c, params=p)


@functools.lru_cache(maxsize=8)
def _capsule_measures(key, h):
    seg = np.asarray(key[0], dtype=float).reshape(-1, 2, 3)
    tree = CapsuleTree(seg, np.asarray(key[1], dtype=float), key[2], np.zeros(3))
    lo, hi = tree.bounds
    out = []
    for e in (2 * h, h):
        V, F = _implicit_mesh(tree.implicit, lo, hi, e)
        out.append((_mesh_volume(V, F), _mesh_area(V, F)))
    (v2, a2), (v1, a1) = out
    dv, da = (v1 - v2) / 3.0, (a1 - a2) / 3.0
    return v1 + dv, a1 + da, abs(dv), abs(da)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Shell(Shape):
    """The solid between an outer shape and an inner cavity strictly inside it.

    ``implicit = max(outer, -inner)``; volume is the difference, area the sum; the truth
    mesh is the outer surface plus the inner one with its faces reversed (normals point into
    the cavity, i.e. out of the solid).
    """

    outer: Shape
    inner: Shape
    name: str = "shell"
    params: dict = dataclasses.field(default_factory=dict)

    def implicit(self, points):
        return np.maximum(self.outer.implicit(points), -self.inner.implicit(points))

    @property
    def volume(self):
        return self.outer.volume - self.inner.volume

    @property
    def area(self):
        return self.outer.area + self.inner.area

    @property
    def volume_error(self):
        return self.outer.volume_error + self.inner.volume_error

    @property
    def area_error(self):
        return self.outer.area_error + self.inner.area_error

    @property
    def bounds(self):
        return self.outer.bounds

    def truth_mesh(self, *, edge: float = 1.0):
        """``(V, F)``: outer surface, then the cavity's surface with reversed faces."""
        Vo, Fo = self.outer.truth_mesh(edge=edge)
        Vi, Fi = self.inner.truth_mesh(edge=edge)
        return np.vstack([Vo, Vi]), np.vstack([Fo, Fi[:, ::-1] + len(Vo)])

    def translated(self, offset):
        p = dict(self.params)
        if "center" in p:
            p["center"] = (np.asarray(p["center"], float) + _vec3(offset, "offset")).tolist()
        return dataclasses.replace(self, outer=self.outer.translated(offset),
                                   inner=self.inner.translated(offset), params=p)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Twisted(Shape):
    """A shape twisted about the vertical line through its centre: slice contours that turn.

    The point ``p`` is inside iff ``T^-1(p)`` is inside ``base``, where ``T`` turns each
    plane of constant ``z`` rigidly about ``(cx, cy)`` by ``rate * (z - cz)`` degrees.

    Notes
    -----
    ``T`` maps each slice rigidly, so it preserves volume: the volume is the base's, exact.
    The area has no closed form: it is measured on the base's truth mesh mapped by ``T``
    (vertices exactly on the surface) at two edge lengths and Richardson-extrapolated, with
    :attr:`area_error` the size of that step (a bound for a second-order error).
    """

    base: Shape
    rate: float            # degrees per mm of z
    name: str = "twisted"
    params: dict = dataclasses.field(default_factory=dict)

    #: edge (mm) of the finer of the two meshes that measure the area
    measure_edge: float = 0.5

    @property
    def center(self):
        lo, hi = self.base.bounds
        return 0.5 * (lo + hi)

    def _turn(self, points, sign):
        c = self.center
        d = np.asarray(points, dtype=float) - c
        a = sign * np.radians(self.rate) * d[:, 2]
        ca, sa = np.cos(a), np.sin(a)
        return np.column_stack([ca * d[:, 0] - sa * d[:, 1], sa * d[:, 0] + ca * d[:, 1], d[:, 2]]) + c

    def implicit(self, points):
        return self.base.implicit(self._turn(points, -1.0))

    @property
    def volume(self):
        return self.base.volume

    @property
    def volume_error(self):
        return self.base.volume_error

    def _measures(self):
        out = []
        for e in (2 * self.measure_edge, self.measure_edge):
            V, F = self.truth_mesh(edge=e)
            out.append(_mesh_area(V, F))
        step = (out[1] - out[0]) / 3.0
        return out[1] + step, abs(step) + self.base.area_error

    @functools.cached_property
    def _area_pair(self):
        return self._measures()

    @property
    def area(self):
        return self._area_pair[0]

    @property
    def area_error(self):
        return self._area_pair[1]

    @property
    def bounds(self):
        """``(2, 3)`` box mm that contains the shape (the base's box turned through all angles)."""
        lo, hi = self.base.bounds
        c = self.center
        rad = float(np.hypot(*(np.maximum(np.abs(lo - c), np.abs(hi - c))[:2])))
        return np.array([[c[0] - rad, c[1] - rad, lo[2]], [c[0] + rad, c[1] + rad, hi[2]]])

    def truth_mesh(self, *, edge: float = 1.0):
        """The base's truth mesh mapped by the twist ``(V, F)``; vertices on the surface.

        The twist stretches edges by up to ``sqrt(1 + (rate rho)^2)`` at distance ``rho``
        from the axis, so the base mesh is made finer by that factor.
        """
        edge = _positive(edge, "edge")
        lo, hi = self.base.bounds
        rho = float(np.hypot(*(np.maximum(np.abs(lo - self.center), np.abs(hi - self.center))[:2])))
        stretch = math.sqrt(1.0 + (np.radians(self.rate) * rho) ** 2)
        V, F = self.base.truth_mesh(edge=edge / stretch)
        return self._turn(V, 1.0), F

    def translated(self, offset):
        p = dict(self.params)
        if "center" in p:
            p["center"] = (np.asarray(p["center"], float) + _vec3(offset, "offset")).tolist()
        return dataclasses.replace(self, base=self.base.translated(offset), params=p)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Disjoint(Shape):
    """Several disjoint shapes in one stack, each painted with its own label.

    With equal labels the result is a binary mask holding several objects; with distinct
    labels it is a label map.  Volumes and areas add.
    """

    parts: tuple
    part_labels: tuple
    name: str = "disjoint"
    params: dict = dataclasses.field(default_factory=dict)

    def implicit(self, points):
        return np.minimum.reduce([s.implicit(points) for s in self.parts])

    def label_of(self, points):
        pts = _as_points(points)
        out = np.zeros(len(pts), dtype=np.uint8)
        for s, lab in zip(self.parts, self.part_labels):
            out[s.implicit(pts) < 0] = lab
        return out

    @property
    def labels(self):
        return tuple(sorted(set(int(v) for v in self.part_labels)))

    def _sum(self, attr, label=None):
        return float(sum(getattr(s, attr) for s, lab in zip(self.parts, self.part_labels)
                         if label is None or lab == label))

    @property
    def volume(self):
        return self._sum("volume")

    @property
    def area(self):
        return self._sum("area")

    @property
    def volume_error(self):
        return self._sum("volume_error")

    @property
    def area_error(self):
        return self._sum("area_error")

    def volume_of(self, label):
        self._check_label(label)
        return self._sum("volume", label)

    def area_of(self, label):
        self._check_label(label)
        return self._sum("area", label)

    @property
    def bounds(self):
        b = np.array([s.bounds for s in self.parts])
        return np.array([b[:, 0].min(0), b[:, 1].max(0)])

    def truth_mesh(self, *, edge: float = 1.0, label: int | None = None):
        """``(V, F)`` of all parts, or of the parts carrying ``label``."""
        if label is not None:
            self._check_label(label)
        Vs, Fs, n = [], [], 0
        for s, lab in zip(self.parts, self.part_labels):
            if label is not None and lab != label:
                continue
            V, F = s.truth_mesh(edge=edge)
            Vs.append(V)
            Fs.append(F + n)
            n += len(V)
        return np.vstack(Vs), np.vstack(Fs)

    def translated(self, offset):
        p = dict(self.params)
        if "center" in p:
            p["center"] = (np.asarray(p["center"], float) + _vec3(offset, "offset")).tolist()
        return dataclasses.replace(self, parts=tuple(s.translated(offset) for s in self.parts), params=p)


def _mesh_volume(V, F) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _mesh_area(V, F) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def _orient_outward(V, F):
    return F if _mesh_volume(V, F) > 0 else F[:, ::-1].copy()


def _gradient(f, p, eps=SYNTH_GRADIENT_STEP):
    g = np.empty_like(p)
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        g[:, i] = (f(p + d) - f(p - d)) / (2 * eps)
    return g


def _project(f, V, *, iters: int = 20):
    """Newton-project points onto the zero set of ``f`` along its gradient."""
    V = V.copy()
    for _ in range(iters):
        val = f(V)
        if np.max(np.abs(val)) < SYNTH_PROJECT_ABS:
            break
        g = _gradient(f, V)
        V -= (val / np.maximum(np.einsum("ij,ij->i", g, g), ABS_ZERO))[:, None] * g
    return V


def _implicit_mesh(f, lo, hi, h):
    """Closed mesh ``(V, F)`` of ``{f = 0}`` inside the box ``lo..hi``, grid step ``h`` mm."""
    from skimage.measure import marching_cubes

    lo = np.asarray(lo, float) - 2 * h
    hi = np.asarray(hi, float) + 2 * h
    n = np.ceil((hi - lo) / h).astype(int) + 1
    xs, ys, zs = (lo[i] + h * np.arange(n[i]) for i in range(3))
    field = np.empty((n[0], n[1], n[2]))
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    for k, z in enumerate(zs):  # one plane at a time keeps memory small
        pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
        field[:, :, k] = f(pts).reshape(gx.shape)
    V, F, _, _ = marching_cubes(field, level=0.0, spacing=(h, h, h), allow_degenerate=False)
    V = _project(f, V.astype(float) + lo)
    return V, _orient_outward(V, F.astype(np.int64))


def sphere(*, radius: float = 20.0, center=(0.0, 0.0, 0.0)) -> Ellipsoid:
    """Solid sphere of ``radius`` mm about ``center`` ``(x, y, z)`` mm.

    >>> s = sphere(radius=2.0)
    >>> round(s.volume, 6), s.inside([[0, 0, 1.9], [0, 0, 2.1]]).tolist()
    (33.510322, [True, False])
    """
    r = _positive(radius, "radius")
    c = _vec3(center, "center")
    return Ellipsoid(np.array([r, r, r]), np.eye(3), c, name="sphere",
                     params={"radius": r, "center": c.tolist()})


def ellipsoid(*, semi_axes=(24.0, 16.0, 11.0), angles_deg=(30.0, 20.0, 0.0),
              center=(0.0, 0.0, 0.0)) -> Ellipsoid:
    """Ellipsoid with ``semi_axes`` mm, tilted by extrinsic rotations ``angles_deg`` about x, y, z.

    The default is tilted out of the slice plane about two axes, so its slices are ellipses
    rotated off the image axes whose centres shift from slice to slice (parallel sections of
    an ellipsoid are homothetic, so they do not turn).
    """
    ax = _vec3(semi_axes, "semi_axes")
    if np.any(ax <= 0):
        raise SliceReconError(f"semi_axes must be positive; got {semi_axes!r}")
    c = _vec3(center, "center")
    ang = _vec3(angles_deg, "angles_deg")
    return Ellipsoid(ax, _rotation(ang), c, name="ellipsoid",
                     params={"semi_axes": ax.tolist(), "angles_deg": ang.tolist(), "center": c.tolist()})


def _torus(name, R, r, axis, center):
    R = _positive(R, "R")
    r = _positive(r, "r")
    if not r < R:
        raise SliceReconError(f"a ring torus needs r < R; got R={R}, r={r}")
    n = _vec3(axis, "axis")
    if np.linalg.norm(n) == 0:
        raise SliceReconError("axis must be a non-zero vector")
    n = n / np.linalg.norm(n)
    c = _vec3(center, "center")
    return Torus(R, r, n, c, name=name,
                 params={"R": R, "r": r, "axis": n.tolist(), "center": c.tolist()})


def torus_lying(*, R: float = 16.0, r: float = 6.0, axis=(0.0, 1.0, 0.0),
                center=(0.0, 0.0, 0.0)) -> Torus:
    """Torus whose axis lies in the slice plane (default along y).

    Slices of constant z cut it in one blob for ``R - r < |z - cz| < R + r`` and in two
    blobs for ``|z - cz| < R - r``: going up the stack, 1 -> 2 -> 1 components.
    """
    return _torus("torus_lying", R, r, axis, center)


def torus_standing(*, R: float = 16.0, r: float = 8.0, axis=(0.0, 0.0, 1.0),
                   center=(0.0, 0.0, 0.0)) -> Torus:
    """Torus whose axis is along z: every slice through it is an annulus (a disk with a hole)."""
    return _torus("torus_standing", R, r, axis, center)


def y_tube(*, trunk_length: float = 28.0, trunk_radius: float = 6.0, branch_to=(16.0, 0.0, 22.0),
           branch_radius: float = 5.0, blend: float = 3.0, center=(0.0, 0.0, 0.0)) -> CapsuleTree:
    """A Y-shaped branching tube: a trunk along z splitting into two branches.

    The trunk is a capsule from ``(0, 0, -trunk_length)`` to the fork at the origin; the
    branches are capsules from the fork to ``branch_to`` and to its mirror image in x
    (``(-x, y, z)``).  All three are joined by a smooth union of width ``blend`` mm and the
    whole is moved by ``center``.  Slices go 1 -> 2 components up the stack.
    """
    L = _positive(trunk_length, "trunk_length")
    rt = _positive(trunk_radius, "trunk_radius")
    rb = _positive(branch_radius, "branch_radius")
    k = _positive(blend, "blend")
    tip = _vec3(branch_to, "branch_to")
    if not tip[2] > 0 or tip[0] == 0:
        raise SliceReconError(f"branch_to must have x != 0 and z > 0; got {branch_to!r}")
    mirror = tip * np.array([-1.0, 1.0, 1.0])
    o = np.zeros(3)
    seg = np.array([[[0.0, 0.0, -L], o], [o, tip], [o, mirror]])
    c = _vec3(center, "center")
    return CapsuleTree(seg, np.array([rt, rb, rb]), k, c, name="y_tube",
                       params={"trunk_length": L, "trunk_radius": rt, "branch_to": tip.tolist(),
                               "branch_radius": rb, "blend": k, "center": c.tolist()})


def hollow_shell(*, radius: float = 20.0, cavity_axes=(12.0, 9.0, 8.0),
                 cavity_offset=(3.0, 0.0, 2.0), center=(0.0, 0.0, 0.0)) -> Shell:
    """A sphere of ``radius`` mm with an ellipsoidal cavity (axis-aligned ``cavity_axes``).

    The cavity's centre is ``center + cavity_offset``; it must lie strictly inside.  Slices
    through the cavity hold a contour nested inside another; the cavity's contours begin and
    end inside the object.
    """
    c = _vec3(center, "center")
    outer = sphere(radius=radius, center=c)
    inner = ellipsoid(semi_axes=cavity_axes, angles_deg=(0, 0, 0),
                      center=c + _vec3(cavity_offset, "cavity_offset"))
    V, _ = inner.truth_mesh(edge=2.0)
    if np.any(outer.implicit(V) >= -SYNTH_INSIDE_ABS):
        raise SliceReconError("the cavity must lie strictly inside the sphere; "
                              f"got radius={radius}, cavity_axes={cavity_axes}, cavity_offset={cavity_offset}")
    return Shell(outer, inner, name="hollow_shell",
                 params={"radius": float(radius), "cavity_axes": list(map(float, cavity_axes)),
                         "cavity_offset": list(map(float, cavity_offset)), "center": c.tolist()})


def two_objects(*, label_map: bool = False, separation: float = 36.0,
                center=(0.0, 0.0, 0.0)) -> Disjoint:
    """Two disjoint objects side by side along x: a sphere (r 12 mm) and a tilted ellipsoid.

    The sphere sits at ``center - (separation / 2, 0, 0)``, the ellipsoid (semi-axes 14, 9, 8
    mm, tilted 25 deg about y and 15 deg about z) at ``center + (separation / 2, 0, 2)``.
    Both carry label 1 (a binary mask holding two objects) unless ``label_map`` is true,
    in which case the ellipsoid carries label 2.
    """
    c = _vec3(center, "center")
    s = _positive(separation, "separation")
    a = sphere(radius=12.0, center=c - [s / 2, 0, 0])
    b = ellipsoid(semi_axes=(14.0, 9.0, 8.0), angles_deg=(0.0, 25.0, 15.0), center=c + [s / 2, 0, 2])
    if not (a.bounds[1, 0] < b.bounds[0, 0]):
        raise SliceReconError(f"separation {s} mm is too small: the two objects overlap")
    return Disjoint((a, b), (1, 2 if label_map else 1), name="two_objects",
                    params={"label_map": bool(label_map), "separation": s, "center": c.tolist()})


def twisted_ellipsoid(*, semi_axes=(18.0, 9.0, 24.0), rate_deg_per_mm: float = 2.5,
                      center=(0.0, 0.0, 0.0)) -> Twisted:
    """An upright ellipsoid twisted about its vertical axis: slices are ellipses that turn.

    The axis-aligned ellipsoid with ``semi_axes`` (the long one along z by default) is
    twisted by ``rate_deg_per_mm`` degrees per mm of height about the vertical line through
    ``center``; its slices are congruent to the untwisted ones but turn by ``rate * dz``
    from slice to slice (120 degrees from bottom to top by default).  Volume exact (a twist
    keeps each slice's area); area converged numerically, see :class:`Twisted`.
    """
    rate = float(rate_deg_per_mm)
    if not math.isfinite(rate):
        raise SliceReconError(f"rate_deg_per_mm must be finite; got {rate_deg_per_mm!r}")
    base = ellipsoid(semi_axes=semi_axes, angles_deg=(0.0, 0.0, 0.0), center=center)
    return Twisted(base, rate, name="twisted_ellipsoid",
                   params={"semi_axes": base.params["semi_axes"], "rate_deg_per_mm": rate,
                           "center": base.params["center"]})


#: Named shapes: ``make_shape(name, **params)`` calls ``SHAPES[name](**params)``.
SHAPES = {
    "sphere": sphere,
    "ellipsoid": ellipsoid,
    "torus_lying": torus_lying,
    "torus_standing": torus_standing,
    "y_tube": y_tube,
    "hollow_shell": hollow_shell,
    "two_objects": two_objects,
    "twisted_ellipsoid": twisted_ellipsoid,
}


def make_shape(name: str, **params) -> Shape:
    """The named shape (see :data:`SHAPES`) with keyword ``params``.

    ``make_shape(s.name, **s.params)`` rebuilds any shape ``s``; ``truth.json`` stores both.

    >>> make_shape("torus_standing").area == 4 * math.pi ** 2 * 16 * 8
    True
    """
    if name not in SHAPES:
        raise MethodError(f"unknown shape {name!r}; valid names: {', '.join(SHAPES)}")
    return SHAPES[name](**params)
