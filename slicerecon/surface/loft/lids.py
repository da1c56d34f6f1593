"""Flat lids: the constrained Delaunay triangulation of a planar region (ear clipping, then
Lawson's flips), and the lid of a cap, fanned from its centroid where that does better."""

from __future__ import annotations

import numpy as np

from ...contours.curves import orientation, roll_rows, signed_area
from ...tolerances import NUDGE_REL

__all__ = ["triangulate_lid", "region_triangles", "delaunay_flips"]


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
    tol = NUDGE_REL * span**4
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


def _lid(builder, loops_xy, loop_ids, *, facing_up, z):
    """Flat triangulation, at height ``z``, of a region bounded by an outer loop and loops
    inside it.

    Ear clipping (``manifold3d.triangulate``) on the loops' own corners, then Lawson's
    flips to the region's constrained Delaunay triangulation (:func:`.lofting.delaunay_flips`); a
    region of one loop that is star-shaped from its centroid is instead fanned from a new
    vertex there when that gives the smaller largest angle.  Ear clipping alone left
    slivers wherever the loop runs nearly straight through close corners (an ear of three
    of them), as a dome's last row does where it pinches towards the medial axis: the
    lids of the synthetic shapes at 4 mm had up to 82 faces with an angle over 170 degrees
    (the standing torus's annuli), at which vertex pymeshlab's mixed area (so its
    curvature) parted from libigl's.  The flips leave none over 170 in those lids, at
    2, 4 and 8 mm; a fan still does better on a disk of bunched corners (the sphere's).
    """
    polys, ids, tri = region_triangles(loops_xy, loop_ids)
    corners = np.vstack(polys)
    allids = np.concatenate(ids)[tri]  # counter-clockwise from +z: normal up
    if len(polys) == 1:
        fan, centre = _fan(polys[0])
        pts = np.vstack([polys[0], centre[None]])
        if fan is not None and _largest_angle(pts, fan) < _largest_angle(corners, tri):
            c = builder.add(np.array([[centre[0], centre[1], z]]))
            allids = np.concatenate([ids[0], c])[fan]
    builder.faces(allids if facing_up else allids[:, ::-1])


def _fan(poly):
    """``(triangles, centre)``: the fan of a counter-clockwise loop from its area centroid
    (index ``len(poly)``), or ``(None, centre)`` where a triangle of it would not be
    counter-clockwise (the loop is not star-shaped from there), as for a loop of no area
    (whose centroid is undefined: ``centre`` is then its vertices' mean)."""
    p, q = poly, roll_rows(poly, -1)
    w = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    twice_area = np.sum(w)
    if not twice_area > 0.0:
        return None, np.mean(poly, axis=0)
    centre = np.array([np.sum((p[:, 0] + q[:, 0]) * w), np.sum((p[:, 1] + q[:, 1]) * w)]) / (
        3.0 * twice_area)
    if not np.all(orientation(centre[None], p, q) > 0.0):
        return None, centre
    n = len(poly)
    i = np.arange(n)
    return np.column_stack([i, (i + 1) % n, np.full(n, n)]), centre


def _largest_angle(pts, tri) -> float:
    """The largest corner angle (degrees) of the 2D triangles ``tri`` of ``pts``
    (:func:`slicerecon.mesh.geometry.corner_angles`, faces with coincident corners left out)."""
    from ...mesh.geometry import corner_angles

    return float(np.nanmax(corner_angles(np.column_stack([pts, np.zeros(len(pts))]), tri)))
