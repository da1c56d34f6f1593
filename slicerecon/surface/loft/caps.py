"""The ``cap`` treatment: where an object or a hole starts or ends, the region closes by a
smooth medial dome (:mod:`.domes`), by erosion where the dome's rows would cross (the level
sets of its eroding signed distance), or flat (:mod:`.lids`).  Which regions close where,
and the speeds their domes ask of the contours, are planned before any piece is meshed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...contours.curves import cumulative_length, loop_at, signed_area
from .cache import _medial_key
from .domes import _dome, _dome_mesh, _rows_nested, _strips_unfolded
from .errors import _FallbackError
from .grid import _grid_around, _push_off_nodes, _sdf
from .ladder import _grid_ladder, _on_ladder
from .lids import _lid
from .medial import _region_medial
from .rings import _boundary_loops, _join_ring, _match_rings


def _regions_that_end(contours, ending: set):
    """Group ending contours of one slice into regions: a loop with its ending children.

    Returns a list of lists of contour indices, the first being the region's outer loop.
    """
    regions = []
    for i, c in enumerate(contours):
        if i not in ending:
            continue
        if c.parent >= 0 and c.parent in ending:
            continue  # it belongs to its parent's region
        kids = [j for j, d in enumerate(contours) if d.parent == i and j in ending]
        regions.append([i, *kids])
    return regions


def _ends(groups, loops, skip=()):
    """``(ends_top, ends_bot)``: per slice, the loops where a region ends above or below
    (the first and last slices', and the ``1-0`` and ``0-1`` events of the slice gaps not
    in ``skip``)."""
    Z = len(loops)
    ends_top = [set() for _ in range(Z)]
    ends_bot = [set() for _ in range(Z)]
    ends_bot[0].update(range(len(loops[0])))
    ends_top[Z - 1].update(range(len(loops[Z - 1])))
    for k, gs in enumerate(groups):
        if k in skip:
            continue
        for g in gs:
            if g.event == "1-0":
                ends_top[k].add(g.lower[0])
            elif g.event == "0-1":
                ends_bot[k + 1].add(g.upper[0])
    return ends_top, ends_bot


@dataclass
class _CapPlan:
    """The caps of one loft, and what they ask of the speeds at their contours."""

    caps: list   # (k, region, top, medial): the regions that close, in the order they are meshed
    above: list  # per slice and loop: the signed speed of a smooth cap above it (NaN: none)
    below: list  # the same, of a smooth cap below it
    limit: list  # per slice and loop: the largest speed its caps allow (reach over height)


#: The volume of a cap over a region of area ``A`` rising ``H``, over ``A H``: 2/3, the
#: half-ellipsoid's, whose profile the caps follow (a quarter ellipse, vertical at the
#: contour and level at the top; :mod:`.cap_profile`, :func:`_eroded_cap`).
CAP_FILL = 2.0 / 3.0


def cap_height(stack, groups, k, region, top, *, frames) -> float:
    """How far (mm) beyond slice ``k`` the region ``region`` (an outer loop and its ending
    children) closes, from the data: the end of an object lies anywhere within one slice
    spacing ``dz`` beyond its last slice, and there it is placed by the region's trend.

    * A region on this slice alone (capped on both sides): a lens, each cap rising
      ``dz / (2 CAP_FILL)`` = 3/4 ``dz``, so that the two hold its area times ``dz``, the
      volume its pixels stand for.
    * Else the areas ``A0``, ``A1``, ``A2`` of the region here and of what it joins one and
      two slices before: the cross-section of a smooth end is, to second order, a
      parabola in the distance (a sphere's or an ellipsoid's exactly), so the tip lies at
      the first zero beyond ``k`` of the parabola through the three, or with two slices
      only, of the line through the two (the parabola's first order).  Where that zero is
      not within ``dz`` (the area does not shrink, or too slowly), the end is abrupt
      somewhere in the gap and the cap stands half way, where the error is least whatever
      the end.

    The height is kept one step of the loft (``dz / frames``) inside the gap at both ends.
    """
    dz = float(stack.spacing[0])
    step = dz / max(2, int(frames))
    areas = _areas_before(stack, groups, k, region[0], top, n=2)
    if len(areas) == 1:  # a lens: capped on the other side too
        h = 0.5 * dz / CAP_FILL
    else:
        h = _first_zero(areas, dz)
        h = 0.5 * dz if h is None or not 0.0 < h < dz else h
    return float(np.clip(h, step, dz - step))


def _first_zero(areas, dz):
    """The least positive ``x`` where the parabola (the line, for two) through
    ``(0, areas[0])``, ``(-dz, areas[1])``, ``(-2 dz, areas[2])`` is zero; where the
    parabola has none, the line's; None if neither has."""
    a0, a1 = areas[0], areas[1]
    line = dz * a0 / (a1 - a0) if a1 > a0 else None
    if len(areas) == 2:
        return line
    c = (a0 - 2.0 * a1 + areas[2]) / (2.0 * dz * dz)
    b = (a0 - a1) / dz + c * dz
    roots = np.roots([c, b, a0])  # a first coefficient of 0 is dropped: the line's root
    roots = roots[np.isreal(roots)].real
    roots = roots[roots > 0]
    return float(roots.min()) if len(roots) else line


def _areas_before(stack, groups, k, i, top, n):
    """``[A0, A1, ...]``: the area (mm^2) of loop ``i`` of slice ``k`` and of the loops it
    joins on the ``n`` slices before its end (below it for a top cap, above for a bottom
    one), as far as they go."""
    areas = [abs(float(stack[k][i].area))]
    mine, sl = {i}, k
    for _ in range(n):
        gap = sl - 1 if top else sl
        if not 0 <= gap < len(groups):
            break
        nxt = set()
        for g in groups[gap]:
            here, there = (g.upper, g.lower) if top else (g.lower, g.upper)
            if mine & set(here):
                nxt.update(there)
        sl = gap if top else gap + 1
        if not nxt:
            break
        areas.append(float(sum(abs(stack[sl][j].area) for j in nxt)))
        mine = nxt
    return areas


def _plan_caps(stack, loops, ends_top, ends_bot, *, cap, height, cache, groups=None,
               frames=8) -> _CapPlan:
    """The regions that close on each slice, above (``ends_top``) and below (``ends_bot``),
    with the speeds their smooth domes leave the contours at (they enter the C1 matching:
    speeds first, meshes after).  ``cache`` holds the medial targets
    (:func:`.medial._region_medial`) under :func:`.cache._medial_key`.  ``height``: the
    caps' height (mm), or None for each its own from the data (:func:`cap_height`, with
    the stack's pairing ``groups`` and the loft's ``frames``)."""
    Z = len(loops)
    plan = _CapPlan(caps=[],
                    above=[[np.full(len(lp), np.nan) for lp in loops[k]] for k in range(Z)],
                    below=[[np.full(len(lp), np.nan) for lp in loops[k]] for k in range(Z)],
                    limit=[[np.full(len(lp), np.inf) for lp in loops[k]] for k in range(Z)])
    if cap == "none":
        return plan
    for k in range(Z):
        for top, ends in ((True, ends_top[k]), (False, ends_bot[k])):
            for region in _regions_that_end(stack[k], ends):
                rl = [loops[k][i] for i in region]
                medial = None
                h = (cap_height(stack, groups, k, region, top, frames=frames)
                     if height is None else height)
                if cap == "smooth":
                    # every vertex of a solid region moves into the solid (against its
                    # outward normal) as the cap rises; a cavity's the other way
                    solid = signed_area(rl[0]) > 0
                    d = (-1.0 if solid else 1.0) * (1.0 if top else -1.0)
                    mkey = _medial_key(k, region)
                    if mkey not in cache:
                        cache[mkey] = _region_medial(rl)
                    medial = cache[mkey]
                    for i, (target, _) in zip(region, medial):
                        reach = np.linalg.norm(target - loops[k][i], axis=1)
                        (plan.above if top else plan.below)[k][i] = d * reach / h
                        plan.limit[k][i] = np.minimum(plan.limit[k][i], reach / h)
                plan.caps.append((k, region, top, medial, h))
    return plan


def _cap_mesh(builder, loops, loop_ids, z, *, top, height, v_loops, mode, spacing, frames,
              fine_first=False, skip=0, medial=None, grid=None, contours=None, lens_gap=None):
    """Close a region (outer loop + ending children) above (``top``) or below a slice.

    Returns the kind of cap made: ``"smooth"`` (medial dome), ``"flat"``, or ``"eroded"``
    where the dome's rows would cross (an irregular contour) and the region closes instead
    by the level sets of its eroding signed distance.

    ``lens_gap`` (mm), for a region on this slice alone (capped on both sides): a flat cap
    is a vertical wall from the contours to their copies ``lens_gap`` above (below), and
    the lid on the copies (:func:`_flat_lens_wall`), so that the two caps enclose the
    region extruded ``lens_gap`` each way instead of two lids lying on each other.
    """
    outer_is_hole = signed_area(loops[0]) < 0
    facing_up = top != outer_is_hole
    if mode == "flat":
        if lens_gap is not None:
            loop_ids, z = _flat_lens_wall(builder, loops, loop_ids, z, top=top, gap=lens_gap)
        _lid(builder, loops, loop_ids, facing_up=facing_up, z=z)
        return "flat"
    # the dome leaves the contour at the speed of the slab on the other side; where its
    # rows cross, at a fraction of it, and then the eroded cap
    if mode == "eroded":
        rows = None
    elif contours is not None and any(c.smooth is not None for c in contours):
        rows = _dome_on_guides(loops, contours, height=height, v_loops=v_loops,
                               spacing=spacing)
    else:
        rows = _dome(loops, height=height, v_loops=v_loops, spacing=spacing, medial=medial)
    if rows is None:
        _eroded_cap(builder, loops, loop_ids, z, top=top, height=height,
                    h=spacing if grid is None else grid,
                    fine_first=fine_first, frames=frames, skip=skip)
        return "eroded"
    _dome_mesh(builder, loops, loop_ids, z, rows, top=top, facing_up=facing_up)
    return "smooth"


def _flat_lens_wall(builder, loops, loop_ids, z, *, top, gap):
    """The vertical wall of a flat cap over a region on one slice alone: each loop copied
    ``gap`` above (``top``) or below ``z`` and joined to its copy by a quad strip, outward
    (the loops run outer counter-clockwise and holes clockwise, seen from +z, so the same
    strip faces away from the solid on both).  Returns the copies' ids and their height,
    where the lid goes."""
    from .strips import quad_strip

    zc = z + gap if top else z - gap
    rings = []
    for lp, ids in zip(loops, loop_ids):
        lp = np.asarray(lp, dtype=float)
        ring = builder.add(np.column_stack([lp, np.full(len(lp), zc)]))
        at = np.column_stack([lp, np.full(len(lp), z)])
        up = np.column_stack([lp, np.full(len(lp), zc)])
        if top:
            builder.faces(quad_strip(ids, ring, at, up))
        else:
            builder.faces(quad_strip(ring, ids, up, at))
        rings.append(ring)
    return rings, zc


def _dome_on_guides(loops, contours, *, height, v_loops, spacing):
    """The rows of the dome over contours held true to their pixels
    (:attr:`~slicerecon.contours.slices.Contour.smooth`), at their own points: the dome is
    made on the smoothed guides (whose rows nest where the points' kinks would make them
    cross), each row then placed at the points by where they lie along the guide, carrying
    the points' offsets from it with the fade of the b-morph slabs over the dome's lower
    half (:func:`.bmorph_slab._fade`).  None where the dome on the guides, or its rows so
    placed, would cross or fold."""
    from .bmorph_slab import BEND_REACH, _fade

    guides = [c.guide for c in contours]
    ats = [c.guide_at for c in contours]
    cums = [cumulative_length(g, closed=True) for g in guides]
    # the speeds at the points, at the guides' vertices
    v_guides = [np.interp(cum[:-1], at, v, period=cum[-1])
                for cum, at, v in zip(cums, ats, v_loops)]
    rows = _dome(guides, height=height, v_loops=v_guides, spacing=spacing)
    if rows is None:
        return None
    placed = []
    for c, cum, at, (xys, rises) in zip(contours, cums, ats, rows):
        bend = c.guide_offsets
        fade = _fade(np.asarray(rises) / (BEND_REACH * height))
        # each row's vertex i sits where the guide's vertex i does, along the guide
        out = [loop_at(xy, cum, at) + f * bend for xy, f in zip(xys, fade)]
        placed.append((out, rises))
    if _rows_nested(loops, placed) and _strips_unfolded(loops, placed):
        return placed
    return None


def _eroded_cap(builder, loops, loop_ids, z, *, top, height, h, frames, fine_first=False,
                skip=0):
    """Cap by erosion: the level sets of the region's signed distance less a growing offset.

    At height ``u * height`` the cap's cross-section is the region eroded by
    ``d(u) = D (1 - sqrt(1 - u^2))`` (``D`` the region's largest inscribed radius): the
    profile of a quarter ellipse, vertical at the contour and flat at the top.  Marching
    cubes extracts it, so it is embedded whatever the contour's shape; the ring one frame
    above the contour is joined to the contour's own vertices.
    """
    def on_grid(g):
        return any(_eroded_cap_on_grid(builder, loops, loop_ids, z, top=top, height=height,
                                       h=g, nf=nf) for nf in (max(4, frames), max(16, 4 * frames)))

    if not _on_ladder(builder, _grid_ladder(loops, h, fine_first, skip=skip), skip, on_grid):
        raise _FallbackError("eroded cap: the level sets do not match the contours")


def _eroded_cap_on_grid(builder, loops, loop_ids, z, *, top, height, h, nf):
    from skimage.measure import marching_cubes

    xs, ys, X, Y = _grid_around(loops, h)
    f0 = _sdf(loops, X, Y, h)
    D = float(f0.max())
    u = np.arange(1, nf + 1) / nf
    d = D * (1.0 - np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0)))
    field = f0[None] - d[:, None, None]
    field[-1] = np.minimum(field[-1], -h)  # closed at the top
    _push_off_nodes(field, h)
    if not (field[0] > 0).any():
        return False
    verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(height / nf, h, h),
                                        allow_degenerate=False)
    dzs = verts[:, 0] + height / nf
    V = np.column_stack([verts[:, 2] + xs[0], verts[:, 1] + ys[0],
                         z + dzs if top else z - dzs])
    F = faces.astype(np.intp)
    if not top:
        F = F[:, ::-1]  # mirrored in z
    if signed_area(loops[0]) < 0:
        F = F[:, ::-1]  # a cavity: the solid is outside the loops
    try:
        rings = _boundary_loops(F)
    except _FallbackError:
        return False
    match = _match_rings(V, rings, loops)
    if match is None:
        return False
    base = builder.add(V)[0]
    builder.faces(F + base)
    for ring, c in zip(rings, match):
        _join_ring(builder, V[ring], ring + base, loops[c], loop_ids[c], ring_above=top)
    return True
