"""The ``shape-based`` treatment: the zero level set of the linear blend of the two slices'
clipped signed distances, extracted by marching cubes strictly inside the slab and joined to
the contours' own vertices; it handles any change of topology (branching, and the pairs
that are not b-compatible)."""

from __future__ import annotations

import numpy as np

from ...tolerances import ROUND_OFF_REL
from .errors import _FallbackError
from .grid import _band, _grid_around, _inside_even_odd, _push_off_nodes, _sdf
from .ladder import _grid_ladder, _on_ladder
from .rings import _boundary_loops, _join_ring, _match_rings

#: The shape-based pieces blend the two slices' signed distances clipped to plus or minus
#: this many slice spacings.  Unclipped (the textbook shape-based interpolation), a region
#: present on one slice only is drawn out along a ramp whose height grows with the distance
#: from the other slice's contour, up to the far slice at its far edge; clipped, every point
#: farther than two slice spacings from both contours changes sides half-way up the slab,
#: as the nearer slice would say.  Surfaces steeper than that (in-plane travel under two
#: slice spacings per slab) keep the linear blend.  Measured (docs/accuracy.md): the talus,
#: whose lobe grows between two slices, HD95 1.384 -> 1.231 mm at 4 mm slices and
#: 0.392 -> 0.374 mm at 2 mm; no other case changed.  One slice spacing did more on the
#: talus (1.123 mm) but cost the patella's dome 14 % of HD95.
LEVEL_SET_CLIP = 2.0


#: Heights (in steps of the slab) of a level-set piece's first and last levels, tried in
#: turn until its rings match the contours: one step, then closer and closer.
_RING_DELTAS = (1.0, 0.25, 0.05, 0.01)


_NEAR_RING_DELTAS = (0.05, 0.01)


#: A level-set piece's first and last levels stand at least this fraction of a step off
#: the slices, whatever delta (:data:`_RING_DELTAS`) gave their shapes.  The marching-cubes
#: mesh is mapped to z level by level, affinely between two levels (each face lies between
#: two), so it stays embedded, and a ring a hundredth of a step above its contour, nearly
#: on it, made the strip that joins them of slivers: its triangles' third corners lay
#: almost on their contour edges (on the frog, 15 199 of the stomach's 15 662 faces with an
#: angle over 170 degrees, and 6029 of the duodenum's 6096).
_RING_LIFT = 0.5


def _shape_based_slab(builder, lo_loops, lo_ids, up_loops, up_ids, z0, z1, *, is_hole, h,
                      frames, fine_first=False, skip=0, near=False):
    """Shape-based slab between two sets of loops, joined to their vertices; see module notes.

    ``near``: the first and last levels sit at 5 % of a step from the contours (then 1 %)
    instead of one step, so the strips that join them to the contours are thin and the
    level set does the change of shape (the repair of a slab whose strips fold, as between
    two thin slits that slide along each other).
    """
    deltas = _NEAR_RING_DELTAS if near else _RING_DELTAS
    made = _on_ladder(builder, _grid_ladder(lo_loops + up_loops, h, fine_first, skip=skip), skip,
                      lambda g: _shape_based_slab_on_grid(builder, lo_loops, lo_ids, up_loops,
                                                          up_ids, z0, z1, is_hole=is_hole, h=g,
                                                          frames=frames, deltas=deltas))
    if not made:
        raise _FallbackError("shape-based slab: the level set does not match the contours")
    return made


def _shape_based_slab_on_grid(builder, lo_loops, lo_ids, up_loops, up_ids, z0, z1, *,
                              is_hole, h, frames, deltas=_RING_DELTAS):
    """The piece on a grid of step ``h``; returns its steps, or 0 when its rings do not
    match the contours (nothing is added).

    A piece of one loop to one loop whose footprints share less than half the smaller one
    is blended in the frame that moves by their best overlap (:func:`_best_shift`,
    :func:`_moving_blend`): one region going to one region has one motion, and where the
    two share less than they do not, the region has moved more than it has changed shape
    (a thread crossing the slices obliquely), and keeps its cross-section instead of
    pinching where the two do not overlap.  Else (a region that changes shape in place,
    as a lobe that grows; every branching piece, which has no one motion), and where the
    moving frame's rings do not match the contours, the blend of the two fields as they
    lie."""
    xs, ys, X, Y = _grid_around(lo_loops + up_loops, h)
    m0, m1 = _inside_even_odd(lo_loops, xs, ys), _inside_even_odd(up_loops, xs, ys)
    moved = (len(lo_loops) == 1 and len(up_loops) == 1
             and 2 * np.count_nonzero(m0 & m1) < min(np.count_nonzero(m0), np.count_nonzero(m1)))
    shift = _best_shift(m0, m1) if moved else np.zeros(2, dtype=int)
    # a moving frame samples the fields off the grid points, so it needs them everywhere
    where = None if shift.any() else _band(m0, m1)
    f0 = _sdf(lo_loops, X, Y, h, inside=m0, where=where)
    f1 = _sdf(up_loops, X, Y, h, inside=m1, where=where)
    # clipped to LEVEL_SET_CLIP slice spacings: the sign of each field, hence the band, is
    # unchanged
    clip = LEVEL_SET_CLIP * abs(z1 - z0)
    f0, f1 = np.clip(f0, -clip, clip), np.clip(f1, -clip, clip)
    for s in ([shift, np.zeros(2, dtype=int)] if shift.any() else [shift]):
        made = _level_set_piece(builder, f0, f1, s, xs, ys, lo_loops, lo_ids, up_loops, up_ids,
                                z0, z1, is_hole=is_hole, h=h, frames=frames, deltas=deltas)
        if made:
            return made
    return 0


def _level_set_piece(builder, f0, f1, shift, xs, ys, lo_loops, lo_ids, up_loops, up_ids, z0,
                     z1, *, is_hole, h, frames, deltas):
    """The zero level set of the blend of ``f0`` and ``f1`` in the frame moving by ``shift``
    (:func:`_moving_blend`), meshed between the slices and joined to the contours; its
    steps, or 0 where its rings do not match the contours on any of ``deltas``."""
    from skimage.measure import marching_cubes

    dz = z1 - z0
    nf = max(3, frames)
    # the first and last levels close to the contours, so that a small contour still has
    # its own ring there before the blend closes it; tried nearer and nearer
    for delta in (d / nf for d in deltas):
        u = np.concatenate([[delta], np.arange(1, nf) / nf, [1.0 - delta]])
        u = np.unique(u[(u >= delta) & (u <= 1.0 - delta)])
        # drop levels that repeat a neighbour up to round-off (1 - 1/nf against
        # (nf - 1)/nf): two levels an ulp apart give coincident vertices
        u = u[np.concatenate([[True], np.diff(u) > ROUND_OFF_REL])]
        field = _moving_blend(f0, f1, u, shift)
        _push_off_nodes(field, h)
        if not field.min() < 0.0 < field.max():
            continue  # loops too small for this grid: no level set at all
        verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(1.0, h, h),
                                            allow_degenerate=False)
        # the end levels have the shapes of the blend at u[0] and u[-1] but stand at least
        # _RING_LIFT of a step off the slices (see there)
        w = u.copy()
        w[0], w[-1] = max(u[0], _RING_LIFT / nf), min(u[-1], 1.0 - _RING_LIFT / nf)
        zv = z0 + dz * np.interp(verts[:, 0], np.arange(len(u)), w)
        V = np.column_stack([verts[:, 2] + xs[0], verts[:, 1] + ys[0], zv])
        # with the vertices' axes reversed to (x, y, z), scikit-image's winding faces towards
        # lower field: out of the loops' interiors (tests check the winding of every piece)
        F = faces.astype(np.intp)
        try:
            loops = _boundary_loops(F)
        except _FallbackError:
            continue
        zb, zt = z0 + dz * w[0], z0 + dz * w[-1]
        bot = [lp for lp in loops if abs(V[lp[0], 2] - zb) < ROUND_OFF_REL * max(dz, 1)]
        top = [lp for lp in loops if abs(V[lp[0], 2] - zt) < ROUND_OFF_REL * max(dz, 1)]
        if len(bot) + len(top) != len(loops):
            continue
        mb = _match_rings(V, bot, lo_loops, tol=2.0 * h)
        mt = _match_rings(V, top, up_loops, tol=2.0 * h)
        if mb is None or mt is None:
            continue
        if is_hole:
            F = F[:, ::-1]
        base = builder.add(V)[0]
        builder.faces(F + base)
        for ring, c in zip(bot, mb):
            _join_ring(builder, V[ring], ring + base, lo_loops[c], lo_ids[c], ring_above=True)
        for ring, c in zip(top, mt):
            _join_ring(builder, V[ring], ring + base, up_loops[c], up_ids[c], ring_above=False)
        return nf
    return 0


def _best_shift(m0, m1) -> np.ndarray:
    """``(dy, dx)`` grid steps: the translation that carries the lower footprint ``m0``
    onto the upper one ``m1`` with the most overlap (the peak of their cross-correlation,
    counted in grid cells); of the translations that overlap them as much, the shortest,
    so 0 wherever one footprint holds the other or they overlap best as they lie."""
    from scipy.signal import correlate

    if not m0.any() or not m1.any():
        return np.zeros(2, dtype=int)
    c = correlate(m1.astype(float), m0.astype(float), mode="full", method="fft")
    # counts of cells: the peak and every tie within round-off of the FFT
    best = np.argwhere(c >= c.max() - 0.5) - (np.array(m0.shape) - 1)
    return best[np.argmin((best ** 2).sum(axis=1))].astype(int)


def _moving_blend(f0, f1, u, shift) -> np.ndarray:
    """``(len(u), ny, nx)``: the linear blend of the two slices' signed distances in a frame
    moving by ``shift`` (grid steps) from the lower slice to the upper: at height ``u`` the
    lower field carried ``u`` of the way and the upper one brought back ``1 - u`` of it,
    ``(1 - u) f0(x - u s) + u f1(x + (1 - u) s)`` (bilinear between the grid points; beyond
    the grid the nearest edge value, outside every loop).  With ``shift`` 0 it is the blend
    of the two fields as they lie."""
    u = np.asarray(u, dtype=float)
    if not np.any(shift):
        return (1 - u)[:, None, None] * f0[None] + u[:, None, None] * f1[None]
    from scipy.ndimage import map_coordinates

    ny, nx = f0.shape
    gy, gx = np.mgrid[0:ny, 0:nx].astype(float)
    out = np.empty((len(u), ny, nx))
    for i, t in enumerate(u):
        a = map_coordinates(f0, [gy - t * shift[0], gx - t * shift[1]], order=1, mode="nearest")
        b = map_coordinates(f1, [gy + (1 - t) * shift[0], gx + (1 - t) * shift[1]], order=1,
                            mode="nearest")
        out[i] = (1 - t) * a + t * b
    return out
