"""Smooth caps: the medial dome, whose level rows run from each contour vertex towards its
medial target along the cap profile, leaving the contour at the slab's speed; the tests that
its rows nest and its strips do not fold; its mesh and lid."""

from __future__ import annotations

import numpy as np

from ...contours.curves import orientation, signed_area
from ...tolerances import NUDGE_REL, ROUND_OFF_REL
from .cap_profile import CapProfile
from .lids import _lid
from .medial import _region_medial
from .strips import quad_strip

#: A dome whose rows cross when it leaves its contour at the full speed of the slab on the
#: other side tries these fractions of it before the eroded cap.
_DOME_LEADS = (0.5, 0.25)


def _dome(loops, *, height, v_loops, spacing, medial=None):
    """The rows of the dome that closes ``loops`` (:func:`_dome_rows`), or None where every
    try crosses or folds.  The dome leaves the contour at the speed of the slab on the other
    side (``v_loops``); where its rows cross, at a fraction of it (``_DOME_LEADS``).
    ``medial``: :func:`.medial._region_medial` of ``loops`` when known."""
    moving = any(np.any(v) for v in v_loops)
    for lead in (1.0, *_DOME_LEADS) if moving else (1.0,):
        tried = _dome_rows(loops, height=height, v_loops=[lead * v for v in v_loops],
                           spacing=spacing, medial=medial)
        if _rows_nested(loops, tried) and _strips_unfolded(loops, tried):
            return tried
    return None


def _dome_mesh(builder, loops, loop_ids, z, rows, *, top, facing_up):
    """Add a dome's ``rows`` (:func:`_dome`) above (``top``) or below the loops at height
    ``z``: each row joined to the one before by a quad strip, and the lid on the last."""
    sgn = 1.0 if top else -1.0
    last_ids, last_xy = [], []
    for lp, ids, (xys, rises) in zip(loops, loop_ids, rows):
        prev, prev_pts = ids, np.column_stack([lp, np.full(len(lp), z)])
        for xy, rise in zip(xys, rises):
            pts = np.column_stack([xy, np.full(len(lp), z + sgn * rise)])
            row = builder.add(pts)
            if top:
                builder.faces(quad_strip(prev, row, prev_pts, pts))
            else:
                builder.faces(quad_strip(row, prev, pts, prev_pts))
            prev, prev_pts = row, pts
        last_ids.append(prev)
        last_xy.append(prev_pts[:, :2])
    # the rows are level, one height for every loop: the last row's is the lid's
    _lid(builder, last_xy, last_ids, facing_up=facing_up, z=float(prev_pts[0, 2]))


def _dome_rows(loops, *, height, v_loops, spacing, medial=None):
    """Rows of a medial dome: per loop, a list of ``(n, 2)`` row positions and their rises.
    ``medial``: :func:`.medial._region_medial` of ``loops`` when known."""
    med = _region_medial(loops) if medial is None else medial
    reach_all = np.concatenate([np.linalg.norm(t - lp, axis=1) for (t, _), lp in zip(med, loops)])
    rows_n = int(np.clip(np.ceil(max(height, np.percentile(reach_all, 90)) / spacing), 2, 32))
    tau_max = 0.92
    tau = tau_max * np.arange(1, rows_n + 1) / rows_n
    out = []
    reaches = [np.linalg.norm(target - lp, axis=1) for lp, (target, _) in zip(loops, med)]
    # one set of heights for every loop of the region: its rows and its lid are level
    sizes = np.cumsum([len(lp) for lp in loops])[:-1]
    travels, rise = _level_rows(tau, np.concatenate(reaches), height,
                                np.concatenate([np.abs(v) for v in v_loops]) * height)
    for lp, (target, inward), reach, travel in zip(loops, med, reaches,
                                                   np.split(travels, sizes)):
        # in the plane: the quadratic Bezier that leaves the vertex along its own normal
        # and ends at its target, at parameter travel / reach
        ctrl = lp + inward * (0.5 * reach)[:, None]
        w = np.divide(travel, reach[:, None], out=np.zeros_like(travel), where=reach[:, None] > 0)
        xys = [(1 - w[:, r:r + 1]) ** 2 * lp + 2 * w[:, r:r + 1] * (1 - w[:, r:r + 1]) * ctrl
               + w[:, r:r + 1] ** 2 * target for r in range(travel.shape[1])]
        out.append((xys, rise))
    return out


def _level_rows(tau, reach, height, lead):
    """Travel ``(k, r')`` and common heights ``(r',)`` of a dome's horizontal rows, ``r' <= r``.

    Row ``r`` lies at the least of the vertices' :func:`.cap_profile.cap_profile` rises at
    ``tau[r]``, and each vertex's point on it is where its own profile reaches that height
    (:func:`.cap_profile.cap_travel_at_rise`), so every vertex leaves its contour at its own slab's
    speed.  (With one vertex's heights for all, the others' first rows left at the wrong
    slope: on the tilted ellipsoid at 4 mm the bottom slice bent 2.7 times its
    neighbouring rows.)  Being the least, that height is one each profile reaches by
    ``tau[r]``, so a vertex's points move inward row by row and never pass its own point at
    ``tau[r]``, short of the medial axis where rows pinch.  The rows end with the first one
    at ``height``, through the ends of the fillets; the lid closes the flat runs inside it.
    (Rows on the flat runs, each vertex at its own ``tau[r]``, jumped there from the rows
    just below in one nearly flat strip, which folded on the talus at 8 mm.)
    """
    profile = CapProfile(reach, height, lead)
    travel, rise = profile.at(tau)
    heights = rise.min(axis=0)
    flat = heights >= height * (1.0 - NUDGE_REL)
    keep = int(np.argmax(flat)) + 1 if flat.any() else len(tau)
    heights = heights[:keep]
    heights[flat[:keep]] = height
    return np.minimum(profile.travel_at_rise(heights), travel[:, :keep]), heights


def _rows_nested(loops, rows) -> bool:
    """Whether every row of a dome bounds a valid region inside the one before it."""
    from shapely.geometry import Polygon

    def region(level):
        outer = Polygon(level[0])
        if not outer.is_valid:
            return None
        holes = [Polygon(x) for x in level[1:]]
        if any(not h.is_valid or not outer.contains(h) for h in holes):
            return None
        for i in range(len(holes)):
            for j in range(i + 1, len(holes)):
                if holes[i].intersects(holes[j]):
                    return None
        out = outer
        for h in holes:
            out = out.difference(h)
        return out

    prev = region(list(loops))
    if prev is None:
        return False
    n_rows = len(rows[0][0])
    for r in range(n_rows):
        cur = region([xys[r] for xys, _ in rows])
        if cur is None or cur.is_empty:
            return False
        if not prev.buffer(ROUND_OFF_REL * max(1.0, np.sqrt(prev.area))).contains(cur):
            return False
        prev = cur
    return True


def _strips_unfolded(loops, rows) -> bool:
    """Whether every triangle of a dome's strips, as :func:`.strips.quad_strip` will split
    them, turns the loop's way seen from above.  Rows that nest can still have a vertex's path cross its
    neighbour's between them; where the rows are nearly level (under the top) that strip
    folds onto itself with no region test seeing it (5 faces on an irregular contour).
    The region lies left of its loops where the outer one runs counter-clockwise (an
    object's end), right of them where it runs clockwise (a hole's end)."""
    way = 1.0 if signed_area(loops[0]) > 0 else -1.0
    for lp, (xys, rises) in zip(loops, rows):
        n = len(lp)
        ids = np.arange(n)
        lo, z_lo = np.asarray(lp, float), 0.0
        for xy, z in zip(xys, rises):
            T = quad_strip(ids, ids + n, np.column_stack([lo, np.full(n, z_lo)]),
                           np.column_stack([xy, np.full(n, z)]))
            P = np.vstack([lo, xy])
            if not np.all(way * orientation(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]) > 0):
                return False
            lo, z_lo = xy, z
    return True
