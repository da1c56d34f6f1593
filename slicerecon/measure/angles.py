"""Angles of a mesh: dihedral angles across edges, the corner-angle figures (least and
largest angle, slivers) and the crease figures across the slice planes (``docs/crease.md``).
"""

from __future__ import annotations

import numpy as np

from ..mesh.checks import _edge_table
from ..mesh.geometry import SLIVER_DEG, _face_cross, as_mesh, corner_angles
from ..tolerances import ABS_ZERO, SLICE_PLANE_ABS

__all__ = ["dihedral_angles", "angle_figures", "crease_figures", "plane_section", "crease_angles"]


def dihedral_angles(V, F, *, signed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Angle between the normals of the two faces of each interior edge, radians.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, consistently oriented.
    signed : bool
        Give concave edges (the surface folds towards its outside, as inside a dent) a
        negative angle; convex edges stay positive.

    Returns
    -------
    edges : (E, 2) int64 ndarray
        The edges used by exactly two faces, as sorted vertex pairs ``(i, j)``, ``i < j``,
        in increasing order.
    angles : (E,) float ndarray
        ``atan2(|n1 x n2|, n1 . n2)`` in ``[0, pi]`` (``[-pi, pi]`` when ``signed``): 0 for
        two coplanar faces, ``pi/2`` across a cube edge.  This is the exterior (bending)
        angle, ``pi`` minus the interior dihedral angle.  Edges with a degenerate face get
        an angle computed from a zero normal (0).

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> e, a = dihedral_angles(V, F)
    >>> e[0].tolist(), round(float(a[0]), 6)
    ([0, 1], 1.570796)
    """
    V, F = as_mesh(V, F)
    n = V.shape[0]
    he, eid, edges, count = _edge_table(F, n)
    interior = count == 2
    order = np.argsort(eid, kind="stable")
    # The two half-edges of each interior edge are consecutive in ``order``.
    sel = interior[eid[order]]
    pairs = order[sel].reshape(-1, 2)
    cross = _face_cross(V, F)
    norm = np.linalg.norm(cross, axis=1, keepdims=True)
    N = np.divide(cross, norm, out=np.zeros_like(cross), where=norm > 0)
    n1, n2 = N[pairs[:, 0] // 3], N[pairs[:, 1] // 3]
    c = np.cross(n1, n2)
    ang = np.arctan2(np.linalg.norm(c, axis=1), np.einsum("ij,ij->i", n1, n2))
    if signed:
        h = he[pairs[:, 0]]
        e_dir = V[h[:, 1]] - V[h[:, 0]]
        # For the half-edge a -> b in face 1, n1 x n2 points along a -> b when convex.
        ang = np.where(np.einsum("ij,ij->i", c, e_dir) < 0.0, -ang, ang)
    return edges[interior], ang


def angle_figures(V, F) -> dict:
    """``{"angle_min", "angle_max", "n_sliver_faces"}``: the least and largest corner angle
    (degrees, :func:`corner_angles`) and the faces with a corner over :data:`SLIVER_DEG`,
    faces with coincident corners left out (the angles ``None`` when no face is left).

    >>> angle_figures([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    {'angle_min': 45.0, 'angle_max': 90.0, 'n_sliver_faces': 0}
    """
    corners = corner_angles(V, F)
    sound = corners[~np.isnan(corners).any(axis=1)]
    return {"angle_min": float(sound.min()) if len(sound) else None,
            "angle_max": float(sound.max()) if len(sound) else None,
            "n_sliver_faces": int(np.sum(sound.max(axis=1) > SLIVER_DEG)) if len(sound) else 0}


def crease_figures(V, F, z_slices, *, tol: float = SLICE_PLANE_ABS) -> dict:
    """How much a lofted surface bends at its slices, from its dihedral angles.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm), slices at constant ``z``.
    F : (m, 3) int
        Triangles, consistently oriented.
    z_slices : (s,) float
        Heights of the slice planes (mm).
    tol : float
        Two heights within ``tol`` mm are the same.

    Returns
    -------
    dict
        ``crease``: the mean :func:`dihedral_angles` angle across the edges that lie on a
        slice plane over the mean across all other edges (issue 4's figure: at most 1.5).
        ``vs_rows``: the same numerator over the mean across the other horizontal edges.
        ``rows_over_others``: those horizontal edges over the non-horizontal ones (what the
        triangulation alone gives).  ``per_slice``: ``(s,)`` each slice's mean angle over
        that of the nearest rows of horizontal edges just below and above it (NaN for a
        slice with no horizontal edge or between straight walls, ``inf`` for a bend there);
        ``worst_slice``: their largest finite-or-infinite value (the crease where it is).

    Examples
    --------
    >>> import trimesh
    >>> m = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=32)
    >>> d = crease_figures(m.vertices, m.faces, [-1.0, 1.0])
    >>> round(d["crease"], 3) > 1.0  # the rims of a cylinder are creases
    True
    """
    V, F = as_mesh(V, F)
    zs = np.asarray(z_slices, dtype=float).ravel()
    edges, ang = dihedral_angles(V, F)
    z = V[edges, 2]
    flat = np.abs(z[:, 0] - z[:, 1]) < tol
    on = flat & (np.min(np.abs(z[:, :1] - zs[None, :]), axis=1) < tol)
    rows = flat & ~on
    out = {"crease": float(ang[on].mean() / ang[~on].mean()),
           "vs_rows": float(ang[on].mean() / ang[rows].mean()) if rows.any() else float("nan"),
           "rows_over_others": (float(ang[rows].mean() / ang[~flat].mean()) if rows.any()
                                else float("nan"))}
    zl, a = z[flat, 0], ang[flat]
    levels = np.unique(np.round(zl, 9))
    per = np.full(len(zs), np.nan)
    for i, zk in enumerate(zs):
        here = np.abs(zl - zk) < tol
        j = int(np.argmin(np.abs(levels - zk))) if len(levels) else 0
        nb = [levels[q] for q in (j - 1, j + 1) if 0 <= q < len(levels)]
        if not here.any() or not nb:
            continue
        near = float(np.mean([a[np.abs(zl - lv) < tol].mean() for lv in nb]))
        bend = float(a[here].mean())
        if near > 0:
            per[i] = bend / near
        elif bend > 1e-12:  # a bend between straight walls
            per[i] = np.inf
    out["per_slice"] = per
    out["worst_slice"] = float("nan") if np.isnan(per).all() else float(np.nanmax(per))
    return out


def plane_section(V, F, z):
    """Segments ``(m, 2, 2)`` ``(x, y)`` where the plane of height ``z`` cuts the faces.

    A vertex counts as below the plane or not (half-open), so that a plane through a row of
    vertices gives that row's own edges: a face is cut where it has corners on both sides,
    and an edge crosses where its ends differ.
    """
    d = V[F, 2] - z
    below = d < 0
    cut = below.any(axis=1) & ~below.all(axis=1)
    T, dt, bt = V[F[cut]], d[cut], below[cut]
    ends = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        cross = bt[:, a] != bt[:, b]
        w = np.where(cross, dt[:, a] / np.where(cross, dt[:, a] - dt[:, b], 1.0), 0.0)
        P = T[:, a, :2] + w[:, None] * (T[:, b, :2] - T[:, a, :2])
        ends.append(np.where(cross[:, None], P, np.nan))
    ends = np.stack(ends, axis=1)  # two of the three edges of each cut face are crossed
    order = np.argsort(np.isnan(ends[..., 0]), axis=1, kind="stable")[:, :2]
    return np.take_along_axis(ends, order[..., None], axis=1)


def _normal_offsets(p, n, segs):
    """Signed distance ``s`` along each line ``p + s n`` to its nearest crossing with the
    segments (NaN where it crosses none)."""
    a, e = segs[:, 0], segs[:, 1] - segs[:, 0]
    w = a[None] - p[:, None]

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    den = cross(n[:, None], e[None])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = cross(w, e[None]) / den
        t = cross(w, n[:, None]) / den
    s = np.where((np.abs(den) > ABS_ZERO) & (t >= 0) & (t <= 1), s, np.inf)
    best = s[np.arange(len(p)), np.argmin(np.abs(s), axis=1)]
    return np.where(np.isfinite(best), best, np.nan)


def crease_angles(V, F, z, delta):
    """Crease angle (degrees) of the surface at each of its vertices on the plane of height
    ``z``: the angle between the tangent planes from below and from above.

    A sharper measure of C1 at the slices than :func:`crease_figures`, whose mean dihedral
    angles are dominated by the bending every path shares (``tests/test_c1.py`` tells the
    linear loft from the circular one with it: 15.8 against 0.25 degrees at a slice where
    the linear path's chords leave the contour obliquely).  It compares every vertex with
    every cut segment of each section, so its memory grows as their product: meant for
    test and benchmark stacks, not for whole organs.

    The outward offset ``f(h)`` of the surface at height ``z + h`` along the vertex's
    horizontal outward normal gives the slopes ``f'(0+)`` and ``f'(0-)`` by the third-order
    one-sided differences over ``h = +-delta, +-2 delta, +-3 delta``
    (``(18 f1 - 9 f2 + 2 f3) / (6 delta)``, exact for cubics: the loft times each path by a
    cubic in height), and the crease is ``|atan f'(0+) - atan f'(0-)|``.  Only the normal part
    of the slopes tilts the tangent plane, so the contour's own tangential sliding does not
    enter.  ``delta`` should be a whole number of rows, so that the six sections fall on
    rows of vertices, where the mesh is the loft's surface rather than a chord between rows.
    """
    on = np.abs(V[:, 2] - z) < SLICE_PLANE_ABS
    N = _face_cross(V, F)  # twice each face's area along its normal: area weights
    vn = np.zeros_like(V)
    for c in range(3):
        np.add.at(vn, F[:, c], N)
    p, n = V[on, :2], vn[on, :2]
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    f = {j: _normal_offsets(p, n, plane_section(V, F, z + j * delta)) for j in (1, 2, 3, -1, -2, -3)}
    up = (18 * f[1] - 9 * f[2] + 2 * f[3]) / (6 * delta)
    down = -(18 * f[-1] - 9 * f[-2] + 2 * f[-3]) / (6 * delta)
    return np.degrees(np.abs(np.arctan(up) - np.arctan(down)))
