"""One loft of a stack with a given set of treatments (one round of :mod:`.rounds`).

The contours' vertices go into a new builder first, in the same order every round; then
each slice gap's groups get their treatments (:func:`_choose_treatments`); the speeds every
piece imposes at its contours are gathered and combined (:func:`_speeds`, C1 timing), the
caps planned with them; and the pieces are meshed in turn, each under its piece key: the
b-morph slabs, the baseline slabs, the level-set pieces, the caps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..pairing import pair_stack
from .baseline_slab import _baseline_slab_mesh
from .bmorph_slab import (_b_morphed, _bmorph_slab_mesh, _lacing_treatment, _make_slab,
                          _pair_lacing)
from .cache import _group_key, _Pieces, _speeds_key
from .caps import _cap_mesh, _ends, _plan_caps
from .errors import LoftError, _FallbackError, _PieceFailed
from .modes import BMORPHS, _check_modes
from .sampling import _default_frames, _grid_spacing, _sample_spacing, _slab_frames
from .shape_based import _shape_based_slab
from .summary import BMORPH_TREATMENTS, LoftSummary
from .timing import _bmorph_speeds, _combined_speeds, _piece_speeds, outward_normals


def _loft_once(stack, *, method, frames, cap, cap_height, progress, fine_grids, overrides,
               cache, local_repair=True, made_by=None):
    """One loft with the treatments of ``overrides``; see :func:`.stack.loft_stack`.

    Returns ``V, F, summary, keys, owner``: ``owner[f]`` indexes ``keys``, the pieces
    (``("slab", k, i, j)``, ``("group", k, lower, upper)`` or ``("cap", k, i, top)``).
    """
    r = _start(stack, method=method, frames=frames, cap=cap, cap_height=cap_height,
               progress=progress, fine_grids=fine_grids, overrides=overrides, cache=cache,
               made_by=made_by)
    groups = _groups(r)
    gaps = sorted(k for k in overrides.gap if r.loops[k] and r.loops[k + 1])
    slabs, shape, swept = _choose_treatments(r, groups, gaps, local_repair=local_repair)
    # the speeds the pieces impose at their contours: the b-morph slabs', then with the
    # level-set pieces' too; the caps' (speeds first: they enter the C1 matching)
    bmorph = _bmorph_sides(r, slabs)
    sides = _level_set_sides(r, bmorph, slabs, shape, gaps)
    caps = _plan_caps(r.stack, r.loops, *_ends(groups, r.loops, skip=gaps), cap=r.cap,
                      height=r.cap_height, cache=r.cache, groups=groups, frames=r.frames)
    speeds = _combined_speeds(*sides, slabs, caps)
    # the b-morph sides alone, for the slabs the repair times by them
    own_speeds = _combined_speeds(*bmorph, slabs, caps) if overrides.own else speeds
    _mesh_bmorph_slabs(r, slabs, speeds, own_speeds)
    shape += _mesh_baseline_slabs(r, swept)
    _mesh_level_set_pieces(r, shape, gaps)
    _mesh_caps(r, caps.caps, speeds)
    V, F = r.pieces.builder.result()
    return V, F, r.summary, r.pieces.keys, r.pieces.builder.face_owner()


@dataclass
class _Round:
    """What the steps of one loft share: the contours, the options, and what is made."""

    stack: object
    z: np.ndarray        # (Z,) the slices' heights (mm)
    loops: list          # per slice, its loops (n, 2)
    guides: list         # per slice, each loop's smoothed twin (Contour.guide)
    ids: list            # per slice, the builder's ids of each loop's vertices
    pieces: _Pieces      # the builder, the piece keys, the cache
    summary: LoftSummary
    overrides: object    # the repair's treatments (.repair._Overrides)
    method: str          # a b-morph path or a baseline morph
    frames: int          # steps of a piece (of a b-morph slab unless ``adapt``)
    adapt: bool          # b-morph slabs take their own steps (.sampling._slab_frames)
    h: float             # the contours' sample spacing (mm)
    grid: float          # the level-set pieces' grid (mm)
    cap: str
    cap_height: float | None  # mm, or None: each cap's own from the data (.caps.cap_height)
    fine_grids: bool
    progress: bool

    @property
    def cache(self) -> dict:
        return self.pieces.cache


def _bar(r: "_Round", items, desc: str, unit: str):
    """``items`` with a tqdm bar on stderr while ``r.progress``; no bar over no items (a
    bar that says ``0 slab`` while other work goes on tells nothing)."""
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit=unit, leave=False,
                disable=not r.progress or not len(items))


def _start(stack, *, method, frames, cap, cap_height, progress, fine_grids, overrides, cache,
           made_by) -> _Round:
    """The options checked, and a round whose builder holds the contours' vertices (first,
    slice by slice, so that every round gives them the same ids)."""
    from ...errors import MethodError

    _check_modes(method, cap)
    if stack.n_contours == 0:
        raise LoftError("no contour to loft (every loop is below the speck size of "
                        "slice_contours)")
    dz = float(stack.spacing[0])
    h = _sample_spacing(stack)
    adapt = frames is None
    frames = int(_default_frames(dz, h) if frames is None else frames)
    if frames < 2:
        raise MethodError(f"frames must be >= 2; got {frames}")
    pieces = _Pieces(cache, made_by)
    z = np.asarray(stack.z, dtype=float)
    loops = [[c.points for c in stack[k]] for k in range(len(stack))]
    guides = [[c.guide for c in stack[k]] for k in range(len(stack))]
    ids = [[pieces.builder.add(np.column_stack([lp, np.full(len(lp), z[k])])) for lp in loops[k]]
           for k in range(len(stack))]
    return _Round(stack=stack, z=z, loops=loops, guides=guides, ids=ids, pieces=pieces,
                  summary=LoftSummary(),
                  overrides=overrides, method=method, frames=frames, adapt=adapt, h=h,
                  grid=_grid_spacing(stack, h), cap=cap,
                  cap_height=None if cap_height is None else float(cap_height),
                  fine_grids=fine_grids, progress=progress)


def _groups(r: _Round) -> list:
    """The stack's pairing (:func:`slicerecon.surface.pairing.pair_stack`; cached, it depends
    on the contours alone), with its events counted in the summary."""
    if "groups" not in r.cache:
        r.cache["groups"] = pair_stack(r.stack)
    groups = r.cache["groups"]
    for gs in groups:
        for g in gs:
            r.summary.events[g.event] = r.summary.events.get(g.event, 0) + 1
    return groups


def _choose_treatments(r: _Round, groups, gaps, *, local_repair):
    """``(slabs, shape, swept)``: the b-morph slabs (:class:`.bmorph_slab._Slab`), the groups
    lofted shape-based and the ``1-1`` pairs a baseline morph sweeps (``(k, group)`` each),
    gap by gap.  The groups of a region that ends are capped (:func:`.caps._ends`), and the
    gaps in ``gaps`` lofted whole, shape-based, by the repair."""
    baseline = r.method not in BMORPHS
    slabs, shape, swept = [], [], []
    for k, gs in enumerate(_bar(r, groups, "pairing", "gap")):
        if k in gaps:
            continue  # one shape-based slab of every loop on both slices (repair)
        for g in gs:
            if g.event in ("1-0", "0-1"):
                continue  # a region that ends: a cap (ends_top, ends_bot)
            elif g.event == "1-1" and (k, g.lower[0], g.upper[0]) in r.overrides.shape:
                shape.append((k, g))
            elif g.event == "1-1" and baseline:
                swept.append((k, g))
            elif g.event == "1-1":
                slab = _pair_slab(r, k, g, local_repair=local_repair)
                if slab is None:
                    shape.append((k, g))
                else:
                    slabs.append(slab)
            else:
                shape.append((k, g))
    return slabs, shape, swept


def _pair_slab(r: _Round, k, g, *, local_repair):
    """The b-morph slab of a ``1-1`` group, or None where the pair goes shape-based (not
    b-compatible, nor re-laced); the pairs that fail the check are listed in the summary."""
    i, j = g.lower[0], g.upper[0]
    if ("bm", k, i, j) not in r.cache:
        r.cache["bm", k, i, j] = _pair_lacing(r.guides[k][i], r.guides[k + 1][j], local_repair)
    bm, verdict, fixed = r.cache["bm", k, i, j]
    if not _b_morphed(bm, verdict, fixed):
        r.summary.incompatible.append((k, i, j, verdict.summary()))
        return None
    if fixed is not None:
        r.summary.incompatible.append((k, i, j, verdict.summary()))
        r.summary.count(_lacing_treatment(fixed), 1)
    return _make_slab(k, i, j, bm, fixed, r.method, straight=(k, i, j) in r.overrides.straight,
                      lower=r.stack[k][i], upper=r.stack[k + 1][j])


def _bmorph_sides(r: _Round, slabs):
    """``(below, above)``: per slice and loop, the secant speeds of the b-morph slab below and
    above each contour (:func:`.timing._bmorph_speeds`), NaN where there is none."""
    below = [[np.full(len(lp), np.nan) for lp in row] for row in r.loops]
    above = [[np.full(len(lp), np.nan) for lp in row] for row in r.loops]
    for slab in slabs:
        k, i, j = slab.k, slab.lo, slab.up
        above[k][i], below[k + 1][j] = _bmorph_speeds(
            slab, r.z[k + 1] - r.z[k], outward_normals(r.guides[k][i]),
            outward_normals(r.guides[k + 1][j]))
    return below, above


def _level_set_sides(r: _Round, bmorph, slabs, shape, gaps):
    """``(below, above)``: the b-morph sides ``bmorph`` (:func:`_bmorph_sides`) with the
    speeds of the level-set pieces (the shape-based groups and the gaps lofted whole) at
    their contours (:func:`.timing._piece_speeds`, cached), so that a b-morph slab or a cap
    on a contour's other side meets the piece tangent to it (C1 as between two b-morph
    slabs) instead of standing vertical there.  The slabs so timed on either side are
    recorded in the cache (``"level-set timed"``, for :func:`.repair._escalate`)."""
    loops, z = r.loops, r.z
    below, above = ([[v.copy() for v in row] for row in side] for side in bmorph)
    level_sets = [(k, g.lower, g.upper, g.is_hole) for k, g in shape]
    level_sets += [(k, range(len(loops[k])), range(len(loops[k + 1])), False) for k in gaps]
    timed = set()  # contours that a level-set piece gave a speed
    for k, lower, upper, hole in level_sets:
        key = _speeds_key(k, lower, upper, hole)
        if key not in r.cache:
            r.cache[key] = _piece_speeds([loops[k][i] for i in lower],
                                         [loops[k + 1][j] for j in upper], z[k + 1] - z[k], hole)
        for i, v in zip(lower, r.cache[key][0]):
            above[k][i] = v
            timed.add((k, i))
        for j, v in zip(upper, r.cache[key][1]):
            below[k + 1][j] = v
            timed.add((k + 1, j))
    r.cache["level-set timed"] = {(sl.k, sl.lo, sl.up) for sl in slabs
                                  if (sl.k, sl.lo) in timed or (sl.k + 1, sl.up) in timed}
    return below, above


def _mesh_bmorph_slabs(r: _Round, slabs, speeds, own_speeds) -> None:
    """Mesh the b-morph slabs, each leaving its contours at their speeds (``own_speeds`` for
    the slabs the repair times by their b-morph sides alone), and count the plain ones."""
    builder, ids, z = r.pieces.builder, r.ids, r.z
    for slab in _bar(r, slabs, "b-morph slabs", "slab"):
        k = slab.k
        r.pieces.own(("slab", k, slab.lo, slab.up))
        by = own_speeds if (k, slab.lo, slab.up) in r.overrides.own else speeds
        v_lo, v_up = by[k][slab.lo], by[k + 1][slab.up]
        straight = (k, slab.lo, slab.up) in r.overrides.straight
        # a slab's mesh depends on its lacing and paths (fixed per pair and straightness)
        # and the speeds at both contours
        r.pieces.replayed(
            (("slab", k, slab.lo, slab.up), straight, v_lo.tobytes(), v_up.tobytes()),
            lambda: _bmorph_slab_mesh(builder, slab, ids[k][slab.lo], ids[k + 1][slab.up],
                                      z[k], z[k + 1], v_lo, v_up,
                                      _slab_frames(slab, z[k + 1] - z[k], r.h) if r.adapt
                                      else r.frames))
    n_plain = len(slabs) - sum(r.summary.treatments.get(t, 0) for t in BMORPH_TREATMENTS[1:])
    if n_plain:
        r.summary.count("b-morph", n_plain)


def _mesh_baseline_slabs(r: _Round, swept) -> list:
    """Mesh the slabs a baseline morph sweeps; returns the pairs it cannot sweep
    (``(k, group)``, listed in the summary), which go shape-based."""
    failed = []
    for k, g in _bar(r, swept, f"{r.method} slabs", "slab"):
        i, j = g.lower[0], g.upper[0]
        r.pieces.own(("slab", k, i, j))
        try:
            _baseline_slab_mesh(r.pieces.builder, r.method, r.loops[k][i], r.loops[k + 1][j],
                                r.ids[k][i], r.ids[k + 1][j], r.z[k], r.z[k + 1], r.frames)
            r.summary.count(r.method, 1)
        except _FallbackError as exc:
            r.summary.incompatible.append((k, i, j, str(exc)))
            failed.append((k, g))
    return failed


def _mesh_level_set_pieces(r: _Round, shape, gaps) -> None:
    """Mesh the level-set pieces: the shape-based groups, then the slice gaps the repair
    lofts whole (one shape-based slab of every loop on both slices)."""
    pieces = [(_group_key(k, g.lower, g.upper), k, g.lower, g.upper, g.is_hole,
               f"{g.event} group", "shape-based") for k, g in shape]
    pieces += [(("gap", k), k, range(len(r.loops[k])), range(len(r.loops[k + 1])), False,
                "the whole gap", "shape-based gap") for k in gaps]
    builder, loops, ids, z = r.pieces.builder, r.loops, r.ids, r.z
    for key, k, lower, upper, is_hole, what, treatment in _bar(r, pieces, "shape-based pieces",
                                                                 "piece"):
        r.pieces.own(key)
        skip, near = r.overrides.skip.get(key, 0), key in r.overrides.near
        try:
            r.pieces.replayed((key, skip, near), lambda: _shape_based_slab(
                builder, [loops[k][i] for i in lower], [ids[k][i] for i in lower],
                [loops[k + 1][j] for j in upper], [ids[k + 1][j] for j in upper],
                z[k], z[k + 1], is_hole=is_hole, h=r.grid, frames=r.frames,
                fine_first=r.fine_grids, skip=skip, near=near))
        except _FallbackError as exc:
            raise _PieceFailed(key, f"slices {k}-{k + 1}: {what}: {exc}") from None
        r.summary.count(treatment, 1)


def _mesh_caps(r: _Round, caps, speeds) -> None:
    """Mesh the caps ``(k, region, top, medial, height)`` of :func:`.caps._plan_caps`, each
    leaving its contours at their speeds, in the mode the repair chose (else the loft's)."""
    builder, loops, ids, z = r.pieces.builder, r.loops, r.ids, r.z
    # a region on one slice alone is capped on both sides: flat, it is its pixels' slab,
    # the contours extruded half the slice spacing each way (the volume its voxels have)
    both = {(k, tuple(region)) for k, region, top, _, _ in caps if top} & {
        (k, tuple(region)) for k, region, top, _, _ in caps if not top}
    half = 0.5 * float(r.stack.spacing[0])
    for k, region, top, medial, height in _bar(r, caps, "caps", "cap"):
        key = ("cap", k, region[0], top)
        r.pieces.own(key)
        mode, skip = r.overrides.cap.get(key, r.cap), r.overrides.skip.get(key, 0)
        v_loops = [speeds[k][i] for i in region]
        try:
            # a cap depends on its loops, its mode and rung, and the speeds it leaves with
            made = r.pieces.replayed(
                (key, mode, skip, *(v.tobytes() for v in v_loops)),
                lambda: _cap_mesh(builder, [loops[k][i] for i in region],
                                  [ids[k][i] for i in region], z[k], top=top,
                                  height=height, v_loops=v_loops, mode=mode, spacing=r.h,
                                  grid=r.grid, frames=max(2, r.frames // 2),
                                  fine_first=r.fine_grids, skip=skip, medial=medial,
                                  contours=[r.stack[k][i] for i in region],
                                  lens_gap=half if (k, tuple(region)) in both else None))
        except _FallbackError as exc:
            raise _PieceFailed(key, f"slice {k}: {'top' if top else 'bottom'} cap: {exc}") from None
        r.summary.count(f"{made} cap", 1)
