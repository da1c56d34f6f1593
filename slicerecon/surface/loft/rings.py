"""Joining a marching-cubes piece to the contours: its boundary loops (rings), the loop each
ring runs along, and the zipper strip from a ring to its contour's own vertices."""

from __future__ import annotations

import numpy as np

from ...contours.curves import signed_area
from .errors import _FallbackError
from .strips import loop_params, project_params, zipper_strip


def _boundary_loops(F):
    """Directed boundary loops of an oriented mesh with manifold boundary: list of vertex-id arrays."""
    from ...mesh.checks import _edge_table

    F = np.asarray(F)
    m = len(F)
    he, eid, _, count = _edge_table(F, int(F.max()) + 1 if m else 1)
    h = np.flatnonzero(count[eid] == 1)  # half-edge 3 f + k: corner k -> k + 1 of face f
    b = he[h[np.argsort((h % 3) * m + h // 3, kind="stable")]]  # by corner, then face
    if len(np.unique(b[:, 0])) != len(b):
        raise _FallbackError("boundary of the shape-based slab is not manifold")
    nxt = dict(zip(b[:, 0].tolist(), b[:, 1].tolist()))
    loops, seen = [], set()
    for start in b[:, 0].tolist():
        if start in seen:
            continue
        lp = [start]
        seen.add(start)
        cur = nxt[start]
        while cur != start:
            lp.append(cur)
            seen.add(cur)
            cur = nxt[cur]
        loops.append(np.array(lp))
    return loops


def _match_rings(V, rings, loops, *, tol=np.inf):
    """Assign each ring to the loop it runs along (a bijection), or None.

    None also when a ring lies further than ``tol`` (mean distance of its vertices to the
    loop's polyline) from its loop: a ring that belongs to another part of the level set, as
    where one loop has already closed at this level and another has split, would be zipped
    across the region.  The rings are assigned by their mean distance to the loops'
    vertices (a KD-tree each), which is never less; on loops sampled two pixels apart it is
    up to a pixel more, so it would turn away a ring that runs along its loop on a grid of
    a quarter pixel (tol half a pixel).
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    from ...contours.curves import closest_points

    if len(rings) != len(loops):
        return None
    # every ring's vertices against each loop's tree in one query (the same distances as
    # ring by ring, and the same means: each ring's own slice); a whole slice gap with
    # tens of loops took thousands of small queries
    pts = V[np.concatenate(rings), :2]
    cuts = np.cumsum([len(ring) for ring in rings])[:-1]
    cost = np.empty((len(rings), len(loops)))
    for c, lp in enumerate(loops):
        cost[:, c] = [d.mean() for d in np.split(cKDTree(lp).query(pts)[0], cuts)]
    r, c = linear_sum_assignment(cost)
    far = cost[r, c] > tol  # to the vertices: the polyline may still be near enough
    if any(closest_points(V[rings[i], :2], loops[j])[1].mean() > tol
           for i, j in zip(r[far], c[far])):
        return None
    out = np.empty(len(rings), dtype=int)
    out[r] = c
    return out


def _join_ring(builder, V, ring_ids, loop, loop_ids, *, ring_above):
    """Zipper strip between a marching-cubes ring and a contour's own vertices; ``V`` is
    ``(k, 3)``: the ring's own positions, in ring order."""
    pts = V[:, :2]
    if (signed_area(pts) > 0) != (signed_area(loop) > 0):
        ring_ids, pts = ring_ids[::-1], pts[::-1]
    t_loop = loop_params(loop)
    t_ring = project_params(pts, loop, loop_t=t_loop)
    if ring_above:
        builder.faces(zipper_strip(loop_ids, t_loop, ring_ids, t_ring))
    else:
        builder.faces(zipper_strip(ring_ids, t_ring, loop_ids, t_loop))
