"""Mesh pieces of a loft: strips between rows, timing of trajectories, caps, fallback slabs.

These are the building blocks :mod:`slicerecon.surface.loft` assembles into one closed surface.
Rows are cyclic sequences of vertex ids; every strip is oriented by one rule: with the
*lower* row (smaller z) and the *upper* row both traversed in their loop's own orientation
(outer boundaries counter-clockwise seen from +z, holes clockwise), the triangles
``(lo_i, lo_i+1, up_j)`` and ``(lo_i, up_j+1, up_j)`` face out of the solid.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..contours.curves import cumulative_length, normals, roll_rows, signed_area

__all__ = [
    "MeshBuilder",
    "hermite_arclength",
    "quad_strip",
    "zipper_strip",
    "loop_params",
    "project_params",
    "combine_speeds",
    "shrink_balls",
    "medial_balls",
    "outward_normals",
    "cap_profile",
    "cap_travel_at_rise",
    "CapProfile",
    "triangulate_lid",
    "region_triangles",
    "delaunay_flips",
]


class MeshBuilder:
    """Accumulates vertices and faces; ``add`` returns the ids of the new vertices."""

    def __init__(self):
        self._V: list[np.ndarray] = []
        self._F: list[np.ndarray] = []
        self._own: list[np.ndarray] = []
        self.n = 0
        #: The piece the next faces belong to (any int; see :meth:`face_owner`).
        self.owner = -1

    def add(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        ids = np.arange(self.n, self.n + len(pts))
        self._V.append(pts)
        self.n += len(pts)
        return ids

    def faces(self, faces: np.ndarray) -> None:
        f = np.asarray(faces, dtype=np.intp).reshape(-1, 3)
        if len(f):
            self._F.append(f)
            self._own.append(np.full(len(f), self.owner, dtype=np.intp))

    def mark(self):
        """A point in the building, for :meth:`since`."""
        return self.n, len(self._V), len(self._F)

    def rollback(self, mark) -> None:
        """Drop everything added after ``mark`` (a piece made and then not wanted)."""
        n0, v0, f0 = mark
        del self._V[v0:], self._F[f0:], self._own[f0:]
        self.n = n0

    def since(self, mark):
        """What was added after ``mark``: ``(V, F)`` with the new vertices numbered from 0
        and the vertices from before ``mark`` as ``-(id + 1)``, for :meth:`replay`."""
        n0, v0, f0 = mark
        V = np.vstack(self._V[v0:]) if len(self._V) > v0 else np.zeros((0, 3))
        F = np.vstack(self._F[f0:]) if len(self._F) > f0 else np.zeros((0, 3), np.intp)
        return V, np.where(F >= n0, F - n0, -(F + 1))

    def replay(self, piece) -> None:
        """Add a piece recorded by :meth:`since` again (its old vertices must be the same ids)."""
        V, F = piece
        base = self.n
        if len(V):
            self.add(V)
        self.faces(np.where(F >= 0, F + base, -F - 1))

    def face_owner(self) -> np.ndarray:
        """``(m,)`` int: the :attr:`owner` that was set when each face of :meth:`result` was added."""
        return np.concatenate(self._own) if self._own else np.zeros(0, dtype=np.intp)

    def result(self):
        V = np.vstack(self._V) if self._V else np.zeros((0, 3))
        F = np.vstack(self._F) if self._F else np.zeros((0, 3), dtype=np.intp)
        return V, F


# ------------------------------------------------------------------------------ timing

def hermite_arclength(u: np.ndarray, length: np.ndarray, m0: np.ndarray, m1: np.ndarray):
    """Arc length travelled at heights ``u`` by cubic Hermite timing, ``(k, r)``.

    Parameters
    ----------
    u : (r,) float
        Heights as fractions of the slab, in ``[0, 1]``.
    length : (k,) float
        Length of each trajectory.
    m0, m1 : (k,) float
        Derivative of arc length with respect to ``u`` at ``u = 0`` and ``u = 1``
        (in-plane speed per unit height times the slab height).  Clipped to
        ``[0, 3 * length]``, the Fritsch-Carlson bound that keeps the timing monotone.

    Returns
    -------
    (k, r) float
        ``s(u)`` with ``s(0) = 0``, ``s(1) = length``, ``s'(0) = m0``, ``s'(1) = m1``.

    Examples
    --------
    >>> hermite_arclength(np.array([0.0, 0.5, 1.0]), np.array([2.0]), np.array([2.0]), np.array([2.0]))
    array([[0., 1., 2.]])
    """
    u = np.asarray(u, dtype=float)[None, :]
    L = np.asarray(length, dtype=float)[:, None]
    a = np.clip(np.asarray(m0, dtype=float)[:, None], 0.0, 3.0 * L)
    b = np.clip(np.asarray(m1, dtype=float)[:, None], 0.0, 3.0 * L)
    u2, u3 = u * u, u * u * u
    s = L * (3 * u2 - 2 * u3) + a * (u3 - 2 * u2 + u) + b * (u3 - u2)
    return np.clip(s, 0.0, L)


def combine_speeds(below: np.ndarray, above: np.ndarray, *, rule: str = "mean") -> np.ndarray:
    """One signed in-plane speed per unit height at each vertex, from its two sides.

    Parameters
    ----------
    below, above : (n,) float
        Secant speeds (in-plane travel per unit height; positive when the surface moves
        out of the solid as z grows) of the trajectory arriving from below and of the one
        leaving upwards; NaN where that side imposes nothing.

    rule : {"mean", "harmonic"}
        Where both sides move the same way: their mean (the Catmull-Rom tangent, the slope
        of the parabola through the three slices when the slices are evenly spaced),
        clipped to three times the smaller secant so both Hermite timings stay monotone;
        or their harmonic mean (Fritsch-Butland), which is biased to the slower side.

    Returns
    -------
    (n,) float
        The combined speed where both sides move the same way, 0 where they move opposite
        ways or either is static (the surface stands vertical there), the one given side
        where the other is NaN.
    """
    b = np.asarray(below, dtype=float)
    a = np.asarray(above, dtype=float)
    out = np.zeros(np.broadcast(b, a).shape)
    both = np.isfinite(b) & np.isfinite(a)
    same = both & (b * a > 0)
    if rule == "harmonic":
        out[same] = 2.0 * b[same] * a[same] / (b[same] + a[same])
    else:  # the Catmull-Rom tangent, clipped to the Fritsch-Carlson bound of both sides
        mean = 0.5 * (b[same] + a[same])
        bound = 3.0 * np.minimum(np.abs(b[same]), np.abs(a[same]))
        out[same] = np.sign(mean) * np.minimum(np.abs(mean), bound)
    only_b = np.isfinite(b) & ~np.isfinite(a)
    only_a = np.isfinite(a) & ~np.isfinite(b)
    out[only_b] = b[only_b]
    out[only_a] = a[only_a]
    out[~np.isfinite(b) & ~np.isfinite(a)] = np.nan
    return out


# ------------------------------------------------------------------------------ strips

def loop_params(loop: np.ndarray) -> np.ndarray:
    """Arc-length position of each vertex of a loop as a fraction of its length, ``(n,)`` in ``[0, 1)``."""
    s = cumulative_length(loop, closed=True)
    return s[:-1] / s[-1]


def project_params(points: np.ndarray, loop: np.ndarray, *, loop_t: np.ndarray | None = None):
    """Arc-length fraction on ``loop`` of the closest point to each of ``points``, ``(k,)``."""
    from ..contours.curves import closest_points

    if loop_t is None:
        loop_t = loop_params(loop)
    _, _, seg, u = closest_points(points, loop, closed=True)
    nxt = np.append(loop_t[1:], 1.0)
    return (loop_t[seg] + u * (nxt[seg] - loop_t[seg])) % 1.0


def _unwrap(t: np.ndarray, start: float) -> np.ndarray:
    """Cyclic fractions made non-decreasing from ``start``; backward steps count as zero."""
    d = np.diff(np.concatenate([[start], t]))
    d = (d + 0.5) % 1.0 - 0.5
    d = np.maximum(d, 0.0)
    return start + np.cumsum(d)


def zipper_strip(lo_ids, lo_t, up_ids, up_t) -> np.ndarray:
    """Triangles between two cyclic rows whose vertices carry positions on a common cycle.

    Parameters
    ----------
    lo_ids, up_ids : (n,), (m,) int
        Vertex ids of the lower and the upper row, in loop order.
    lo_t, up_t : (n,), (m,) float
        Their positions on a common cycle of period 1 (e.g. arc-length fractions of the
        same loop), increasing along the rows up to wrap-around.

    Returns
    -------
    (n + m, 3) int
        Triangles, oriented as the module notes say.  Each step advances the row whose next
        vertex comes first on the cycle, so every vertex of both rows is used and the strip
        closes on itself.
    """
    lo_ids = np.asarray(lo_ids)
    up_ids = np.asarray(up_ids)
    n, m = len(lo_ids), len(up_ids)
    lo_t = np.asarray(lo_t, dtype=float) % 1.0
    up_t = np.asarray(up_t, dtype=float) % 1.0
    # rotate the upper row to start at the vertex nearest (cyclically) to the lower start
    j0 = int(np.argmin(np.abs((up_t - lo_t[0] + 0.5) % 1.0 - 0.5)))
    up_ids = roll_rows(up_ids, -j0)
    up_t = roll_rows(up_t, -j0)
    lo_u = _unwrap(lo_t, lo_t[0])
    up_u = _unwrap(up_t, lo_t[0] + ((up_t[0] - lo_t[0] + 0.5) % 1.0 - 0.5))
    lo_next = np.append(lo_u[1:], lo_u[0] + 1.0)
    up_next = np.append(up_u[1:], up_u[0] + 1.0)
    # merge the two lists of "next" positions; ties: advance the lower row first
    keys = np.concatenate([lo_next, up_next])
    tag = np.concatenate([np.zeros(n, int), np.ones(m, int)])
    order = np.lexsort((tag, keys))
    tag = tag[order]
    i = np.concatenate([[0], np.cumsum(tag == 0)[:-1]])  # lower index before each step
    j = np.concatenate([[0], np.cumsum(tag == 1)[:-1]])
    lo_ext = np.append(lo_ids, lo_ids[0])
    up_ext = np.append(up_ids, up_ids[0])
    tri = np.empty((n + m, 3), dtype=np.intp)
    adv_lo = tag == 0
    tri[adv_lo] = np.column_stack([lo_ext[i[adv_lo]], lo_ext[i[adv_lo] + 1], up_ext[j[adv_lo]]])
    adv_up = ~adv_lo
    tri[adv_up] = np.column_stack([lo_ext[i[adv_up]], up_ext[j[adv_up] + 1], up_ext[j[adv_up]]])
    return tri


def quad_strip(lo_ids, up_ids, lo_pts: np.ndarray, up_pts: np.ndarray) -> np.ndarray:
    """Triangles between two cyclic rows of equal length, vertex ``j`` above vertex ``j``.

    Each quad ``(lo_j, lo_j+1, up_j+1, up_j)`` is split along its shorter diagonal;
    ``lo_pts`` and ``up_pts`` (``(n, 3)``) are the rows' positions, to measure them.
    """
    lo = np.asarray(lo_ids)
    up = np.asarray(up_ids)
    lo1, up1 = roll_rows(lo, -1), roll_rows(up, -1)
    d1 = np.linalg.norm(roll_rows(lo_pts, -1) - up_pts, axis=1)  # lo_j+1 -- up_j
    d2 = np.linalg.norm(lo_pts - roll_rows(up_pts, -1), axis=1)  # lo_j -- up_j+1
    a = d1 <= d2
    t1 = np.where(a[:, None], np.column_stack([lo, lo1, up]), np.column_stack([lo, lo1, up1]))
    t2 = np.where(a[:, None], np.column_stack([lo1, up1, up]), np.column_stack([lo, up1, up]))
    return np.vstack([t1, t2])


# ------------------------------------------------------------------------------ caps

def outward_normals(loop: np.ndarray) -> np.ndarray:
    """Unit normals pointing out of the solid, ``(n, 2)``.

    With slicerecon's orientation (outer boundaries CCW, holes CW) this is the right
    normal of the loop for both: out of an object, and into a hole.
    """
    return -normals(loop, closed=True)


def shrink_balls(points: np.ndarray, inward: np.ndarray, *, max_iter: int = 60) -> np.ndarray:
    """Radius of the largest disk tangent at each point that holds no other point.

    Parameters
    ----------
    points : (n, 2) float
        Samples of one or several loops.
    inward : (n, 2) float
        Unit normal at each sample, on the side where its disk lies.

    Returns
    -------
    (n,) float
        The radii, by the shrinking-ball iteration (Ma, Bae, Choi 2012): start from a disk
        larger than the samples, find the sample nearest its centre with a KD-tree, and
        shrink the disk so that sample lies on its boundary, ``r = |x - p|^2 / (2 N.(x - p))``,
        until none lies inside; all samples are iterated together.
    """
    P = np.asarray(points, dtype=float)
    tree = cKDTree(P)
    r = np.full(len(P), float(np.linalg.norm(P.max(0) - P.min(0))))
    idx = np.arange(len(P))
    active = np.ones(len(P), dtype=bool)
    for _ in range(max_iter):
        if not active.any():
            break
        a = np.flatnonzero(active)
        d, j = tree.query(P[a] + r[a, None] * inward[a])
        inside = (d < r[a] * (1 - 1e-9)) & (j != idx[a])
        ai = a[inside]
        x = P[j[inside]] - P[ai]
        denom = 2.0 * np.einsum("ij,ij->i", inward[ai], x)
        new_r = np.einsum("ij,ij->i", x, x) / np.maximum(denom, 1e-300)
        shrink = new_r < r[ai]
        r[ai[shrink]] = new_r[shrink]
        active[:] = False
        active[ai[shrink]] = True
    return r


def medial_balls(loop: np.ndarray, *, max_iter: int = 60):
    """Largest disk inside the loop's own interior tangent at each vertex (shrinking ball).

    Parameters
    ----------
    loop : (n, 2) float
        A simple loop, either orientation, densely sampled (the disks are found against the
        loop's vertices).

    Returns
    -------
    centre : (n, 2) float
        Centre of each maximal disk: a point of the loop's medial axis.
    radius : (n,) float
        Its radius.
    inward : (n, 2) float
        Unit normal at each vertex into the region the loop encloses.

    Notes
    -----
    The shrinking-ball iteration (Ma, Bae, Choi 2012): start from a disk larger than the
    loop, find the loop vertex nearest its centre with a KD-tree, and shrink the disk so
    that vertex lies on its boundary, ``r = |x - p|^2 / (2 N.(x - p))``, until no vertex
    lies inside.  All vertices are iterated together.
    """
    P = np.asarray(loop, dtype=float)
    inward = normals(P, closed=True) * np.sign(signed_area(P))
    r = shrink_balls(P, inward, max_iter=max_iter)
    return P + r[:, None] * inward, r, inward


#: Nodes of the fillet's tabulated angle integral (trapezoid rule, linear in between):
#: positions to about 1e-6 of the fillet length, directions to 1.5 alpha / 1024.
_FILLET_NODES = 1025


def cap_profile(tau: np.ndarray, reach: np.ndarray, height: float, lead: np.ndarray):
    """In-plane travel and rise of cap trajectories at profile parameters ``tau``, ``(k, r)`` each.

    The profile in the (travel, rise) plane leaves the contour with in-plane speed
    ``v = lead / height`` per unit rise (matching the slab on the other side of the
    contour), turns until it is horizontal at ``rise = height``, and runs flat to
    ``travel = reach``: a fillet and a plateau.  The fillet's angle above the horizontal
    falls from its start ``alpha`` (``tan alpha = height / lead``) as
    ``alpha (1 - 3x^2 + 2x^3)`` of its arc-length fraction ``x``, so its curvature
    ``6 alpha x (1 - x) / S`` is zero where it leaves the contour and where it meets the
    plateau: the cap continues the slab's direction with no bend at the contour (the slab's
    own curvature there is small), and bends most halfway up.  Where the fillet would need
    more travel than ``reach`` (a nearly flat start on a small region) the profile is the
    cubic Bezier with control points ``(0, 0)``, ``(lead, height)`` twice and
    ``(reach, height)``: monotone in both travel and rise, and also with no curvature at
    either end.
    ``tau`` is the fraction of the profile's arc length.

    Parameters
    ----------
    tau : (r,) float in [0, 1]
    reach : (k,) float
        Distance from each contour vertex to the point it closes to.
    height : float
        Height of the cap (mm).
    lead : (k,) float
        ``v * height``, clipped to ``[0, reach]``.
    """
    return _profile_at(_fillet_tables(reach, height, lead), tau)


def cap_travel_at_rise(rise, reach: np.ndarray, height: float, lead: np.ndarray) -> np.ndarray:
    """In-plane travel of the :func:`cap_profile` curves where they reach heights ``rise``.

    The inverse that horizontal rows need: a row at one height crosses each vertex's
    profile where that profile has risen so far, so each vertex keeps its own start
    direction (the slab's) however its fillet differs from its neighbours'.

    Parameters
    ----------
    rise : (r,) float in [0, height)
        Heights of the rows above the contour (mm).
    reach, height, lead
        As :func:`cap_profile`.

    Returns
    -------
    (k, r) float
        The travel of each vertex's profile at each height: on the fillet, or on the cubic
        Bezier where the fillet does not fit; the profile rises strictly until ``height``,
        so the travel is unique.
    """
    return _travel_at_rise(_fillet_tables(reach, height, lead), rise)


class CapProfile:
    """The :func:`cap_profile` curves of ``k`` vertices with their fillets tabulated once:
    :meth:`at` is :func:`cap_profile`, :meth:`travel_at_rise` is :func:`cap_travel_at_rise`
    (a dome's rows need both, the second at heights the first gives)."""

    def __init__(self, reach: np.ndarray, height: float, lead: np.ndarray):
        self._tables = _fillet_tables(reach, height, lead)

    def at(self, tau):
        """Travel and rise ``(k, r)`` at the profile parameters ``tau``."""
        return _profile_at(self._tables, tau)

    def travel_at_rise(self, rise):
        """Travel ``(k, r)`` where the profiles reach the heights ``rise``."""
        return _travel_at_rise(self._tables, rise)


def _profile_at(tables, tau):
    t = np.asarray(tau, dtype=float)[None, :]
    R, c, H, gx, gy, S, ext, fillet = tables
    total = S + np.maximum(R - ext, 0.0)
    sarc = t * total
    # the fillet's tabulated positions at arc-length fraction min(sarc / S, 1)
    q = np.clip(sarc / S, 0.0, 1.0) * (_FILLET_NODES - 1)
    travel_f, rise_f = _tabulated(gx, gy, S, q)
    travel_f = travel_f + np.maximum(sarc - S, 0.0)
    # where the fillet does not fit: the cubic Bezier through (0, 0), (lead, height) twice
    # and (reach, height), whose curvature is zero at both ends too
    travel_q = 3 * t * (1 - t) * c + t ** 3 * R
    rise_q = H * (1 - (1 - t) ** 3) + 0.0 * R
    travel = np.where(fillet, travel_f, travel_q)
    rise = np.where(fillet, np.minimum(rise_f, H), rise_q)
    return travel, rise


def _travel_at_rise(tables, rise):
    y = np.clip(np.asarray(rise, dtype=float)[None, :], 0.0, None)
    R, c, H, gx, gy, S, ext, fillet = tables
    yy = np.minimum(y, H)
    # fillet: the node interval of each vertex's tabulated rise S gy that holds the height
    target = yy / S                                                  # (k, r) per unit length
    # one sorted search for all vertices: each vertex's table shifted by its own offset
    # (its rises per unit length lie in [0, 1], so an offset of 2 per vertex keeps them apart)
    offset = 2.0 * np.arange(len(gy))[:, None]
    j = np.searchsorted((gy + offset).ravel(), (target + offset).ravel(), side="left")
    j = j.reshape(target.shape) - _FILLET_NODES * np.arange(len(gy))[:, None]
    j = np.clip(j, 1, _FILLET_NODES - 1)
    g0, g1 = np.take_along_axis(gy, j - 1, 1), np.take_along_axis(gy, j, 1)
    w = np.clip(np.divide(target - g0, g1 - g0, out=np.zeros_like(target), where=g1 > g0), 0, 1)
    travel_f = S * ((1 - w) * np.take_along_axis(gx, j - 1, 1) + w * np.take_along_axis(gx, j, 1))
    # Bezier: rise = H (1 - (1 - t)^3) inverted
    t = 1.0 - np.cbrt(np.clip(1.0 - yy / H, 0.0, 1.0))
    travel_q = 3 * t * (1 - t) * c + t ** 3 * R
    return np.where(fillet, travel_f, travel_q)


def _fillet_tables(reach, height, lead):
    """The cap profile's fillet per vertex: ``(R, c, H, gx, gy, S, ext, fillet)``: reach and
    lead as columns, the height, the fillet's tabulated travel and rise per unit length
    ``(k, _FILLET_NODES)``, its length and travel ``(k, 1)``, and where it fits."""
    R = np.asarray(reach, dtype=float)[:, None]
    c = np.clip(np.asarray(lead, dtype=float)[:, None], 0.0, R)
    H = float(height)
    alpha = np.arctan2(H, c)  # (k, 1), start angle above the horizontal
    x = np.linspace(0.0, 1.0, _FILLET_NODES)[None, :]
    theta = alpha * (1.0 - x * x * (3.0 - 2.0 * x))
    from scipy.integrate import cumulative_trapezoid

    dx = x[0, 1] - x[0, 0]
    gx, gy = (cumulative_trapezoid(g, dx=dx, axis=1, initial=0.0)  # per unit fillet length
              for g in (np.cos(theta), np.sin(theta)))
    S = H / np.maximum(gy[:, -1:], 1e-300)                      # fillet length
    ext = S * gx[:, -1:]                                       # its travel
    return R, c, H, gx, gy, S, ext, ext <= R


def _tabulated(gx, gy, S, q):
    """Travel and rise of the tabulated fillets at fractional node positions ``q``."""
    j = np.minimum(np.floor(q).astype(np.intp), _FILLET_NODES - 2)
    w = q - j
    travel = S * ((1 - w) * np.take_along_axis(gx, j, 1) + w * np.take_along_axis(gx, j + 1, 1))
    rise = S * ((1 - w) * np.take_along_axis(gy, j, 1) + w * np.take_along_axis(gy, j + 1, 1))
    return travel, rise


def triangulate_lid(ids: np.ndarray, points2d: np.ndarray, *, facing_up: bool) -> np.ndarray:
    """Triangles filling a planar loop of vertices, facing +z or -z: ear clipping
    (``manifold3d.triangulate``), then :func:`delaunay_flips`.

    Parameters
    ----------
    ids : (n,) int
        Vertex ids of the loop, in order.
    points2d : (n, 2) float
        Their ``(x, y)``.
    facing_up : bool
        Whether the lid's normal should point to +z.
    """
    _, loop_ids, tri = region_triangles([points2d], [ids])
    tri = loop_ids[0][tri]  # counter-clockwise seen from +z: normal up
    return tri if facing_up else tri[:, ::-1]


def region_triangles(loops_xy, loop_ids):
    """The constrained Delaunay triangulation of a planar region: ear clipping
    (``manifold3d.triangulate``), then :func:`delaunay_flips`.

    ``loops_xy``: the region's outer loop first, then the loops of its holes, each
    ``(n_i, 2)``, either way round; ``loop_ids`` their vertex ids.  Returns ``(polys, ids,
    tri)``: the loops turned outer counter-clockwise and holes clockwise, their ids in the
    same order, and ``(m, 3)`` counter-clockwise triangles indexing the loops' corners
    stacked in that order (``np.vstack(polys)``).

    Examples
    --------
    A square of side 4 with a square hole of side 2 (given counter-clockwise, turned):
    eight triangles, of the annulus' area.

    >>> outer = [[0, 0], [4, 0], [4, 4], [0, 4]]
    >>> hole = [[1, 1], [3, 1], [3, 3], [1, 3]]
    >>> polys, ids, tri = region_triangles([outer, hole], [[0, 1, 2, 3], [4, 5, 6, 7]])
    >>> ids[1].tolist(), len(tri)
    ([7, 6, 5, 4], 8)
    >>> t = np.vstack(polys)[tri]  # (8, 3, 2): each triangle's corners
    >>> u, w = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    >>> twice = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
    >>> bool(np.all(twice > 0)), float(twice.sum() / 2)
    (True, 12.0)
    """
    import manifold3d

    polys, ids = [], []
    for i, (xy, lid) in enumerate(zip(loops_xy, loop_ids)):
        xy, lid = np.asarray(xy, dtype=float), np.asarray(lid)
        if (signed_area(xy) > 0) != (i == 0):  # manifold3d: outer CCW, holes CW
            xy, lid = xy[::-1], lid[::-1]
        polys.append(xy)
        ids.append(lid)
    ear = np.asarray(manifold3d.triangulate(polys), dtype=np.intp)
    return polys, ids, delaunay_flips(np.vstack(polys), ear)


def delaunay_flips(pts, tri) -> np.ndarray:
    """The constrained Delaunay triangulation of a triangulated planar region, by Lawson's
    flips.

    ``pts`` ``(n, 2)``; ``tri`` ``(m, 3)`` counter-clockwise triangles of them that tile a
    region (a polygon, with holes or not).  An edge of two triangles ``(a, b, c)`` and
    ``(b, a, d)`` is flipped to ``(c, d)`` while ``d`` lies inside the circle through ``a, b,
    c`` (by more than a relative ``1e-12`` of the incircle determinant's scale) and both
    new triangles turn counter-clockwise; edges of one triangle (the region's boundary)
    stay.  Each flip raises the sorted list of angles, so the flips end, at the
    triangulation of the same corners and boundary in which every inner edge is locally
    Delaunay: the constrained Delaunay triangulation, which has the largest least angle of
    all (for corners in convex position, the Delaunay triangulation of the corners).
    Returns the new ``(m, 3)`` triangles, counter-clockwise, in no set order.

    >>> square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    >>> sorted(sorted(t) for t in delaunay_flips(square, [[0, 1, 2], [0, 2, 3]]).tolist())
    [[0, 1, 2], [0, 2, 3]]
    >>> kite = np.array([[0.0, 0.0], [1.0, -0.2], [2.0, 0.0], [1.0, 3.0]])
    >>> sorted(sorted(t) for t in delaunay_flips(kite, [[0, 1, 2], [0, 2, 3]]).tolist())
    [[0, 1, 3], [1, 2, 3]]
    """
    T = [[int(i) for i in t] for t in tri]
    if len(T) < 2:
        return np.asarray(tri, dtype=np.intp).reshape(-1, 3)
    X, Y = (np.asarray(pts, dtype=float)[:, k].tolist() for k in (0, 1))
    span = max(max(X) - min(X), max(Y) - min(Y), 1e-300)
    tol = 1e-12 * span**4
    E = {}  # directed edge -> the triangle that runs it
    for t, (a, b, c) in enumerate(T):
        E[a, b] = E[b, c] = E[c, a] = t
    stack = [e for e in E if e[0] < e[1] and (e[1], e[0]) in E]
    budget = 4 * len(T) ** 2 + 16  # more than any sequence of flips can take
    while stack and budget:
        a, b = stack.pop()
        t1, t2 = E.get((a, b)), E.get((b, a))
        if t1 is None or t2 is None:
            continue  # a boundary edge, or one flipped away since it was stacked
        c = sum(T[t1]) - a - b
        d = sum(T[t2]) - a - b
        ax, ay, bx, by = X[a] - X[d], Y[a] - Y[d], X[b] - X[d], Y[b] - Y[d]
        cx, cy = X[c] - X[d], Y[c] - Y[d]
        incircle = ((ax * ax + ay * ay) * (bx * cy - cx * by)
                    - (bx * bx + by * by) * (ax * cy - cx * ay)
                    + (cx * cx + cy * cy) * (ax * by - bx * ay))
        if incircle <= tol:
            continue
        if ((X[d] - X[a]) * (Y[c] - Y[a]) - (Y[d] - Y[a]) * (X[c] - X[a]) <= 0.0
                or (X[b] - X[d]) * (Y[c] - Y[d]) - (Y[b] - Y[d]) * (X[c] - X[d]) <= 0.0):
            continue
        for e in ((a, b), (b, c), (c, a), (b, a), (a, d), (d, b)):
            del E[e]
        T[t1], T[t2] = [a, d, c], [d, b, c]
        E[a, d] = E[d, c] = E[c, a] = t1
        E[d, b] = E[b, c] = E[c, d] = t2
        stack.extend(((a, d), (d, b), (b, c), (c, a)))
        budget -= 1
    return np.asarray(T, dtype=np.intp)
