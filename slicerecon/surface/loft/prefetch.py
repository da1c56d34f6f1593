"""The first round's independent pieces, made ahead in the worker pool: the ball-maps of the
``1-1`` pairs, the shape-based pieces and their level-set speeds, and the caps' medial
targets, each stored under the key and made by the function the loft itself would use, so
that the loft is the same, bit for bit, whatever the number of workers."""

from __future__ import annotations

import numpy as np

from ..pairing import pair_stack
from .bmorph_slab import _b_morphed, _pair_lacing
from .builder import MeshBuilder
from .cache import _group_key, _medial_key, _speeds_key
from .caps import _ends, _regions_that_end
from .errors import _FallbackError
from .medial import _region_medial
from .sampling import _default_frames, _grid_spacing, _sample_spacing
from .shape_based import _shape_based_slab
from .timing import _piece_speeds


def _ball_maps_job(pairs, local_repair):
    """:func:`.bmorph_slab._pair_lacing` of a few pairs ``(A, B)`` at a time (one round trip
    for them all)."""
    return [_pair_lacing(A, B, local_repair) for A, B in pairs]


def _level_set_job(n_before, lo_loops, lo_ids, up_loops, up_ids, z0, z1, kwargs):
    """A shape-based piece made on its own, and the level-set speeds at its contours.

    The piece is the cache entry of :func:`.cache._replayed` (its own vertices from 0, the
    ``n_before`` contour vertices as ``-(id + 1)``), or None where it cannot be made (the
    loft then meets the failure itself); the speeds the entry ``("level-set speeds", ...)``
    of :func:`.assembly._loft_once`.
    """
    speeds = _piece_speeds(lo_loops, up_loops, z1 - z0, kwargs["is_hole"])
    builder = MeshBuilder()
    builder.n = n_before  # the contour vertices come first, with these ids, in every round
    mark = builder.mark()
    try:
        out = _shape_based_slab(builder, lo_loops, lo_ids, up_loops, up_ids, z0, z1, **kwargs)
    except _FallbackError:
        return None, speeds
    return (builder.since(mark), out), speeds


def _medials_job(regions):
    """:func:`.medial._region_medial` of each region's loops."""
    return [_region_medial(rl) for rl in regions]


#: Ball-maps (and medial targets) per task of :func:`_prefetch`: each task costs a round trip
#: to a worker, about a millisecond, and a ball-map a few.
_PREFETCH_BATCH = 16


def _contour_ids(loops):
    """``(ids, n)``: per slice, the builder ids of each loop's vertices, as the loft adds
    them (first, slice by slice), and how many there are."""
    ids, start = [], 0
    for row_loops in loops:
        row = []
        for lp in row_loops:
            row.append(np.arange(start, start + len(lp)))
            start += len(lp)
        ids.append(row)
    return ids, start


class _Ahead:
    """The tasks of one :func:`_prefetch` (future -> what it brings back), and how each kind
    is submitted to ``pool``."""

    def __init__(self, stack, pool, *, frames, fine_grids):
        self.pool = pool
        self.z = np.asarray(stack.z, dtype=float)
        self.loops = [[c.points for c in stack[k]] for k in range(len(stack))]
        self.guides = [[c.guide for c in stack[k]] for k in range(len(stack))]
        self.ids, self.n_before = _contour_ids(self.loops)
        h = _sample_spacing(stack)
        self.grid = _grid_spacing(stack, h)
        self.frames = _default_frames(float(stack.spacing[0]), h) if frames is None else int(frames)
        self.fine_grids = fine_grids
        self.tasks: dict = {}

    def level_set(self, k, g):
        """Submit the shape-based piece of the group ``g`` of gap ``k`` and its speeds."""
        loops, ids, z = self.loops, self.ids, self.z
        f = self.pool.submit(_level_set_job, self.n_before, [loops[k][i] for i in g.lower],
                             [ids[k][i] for i in g.lower], [loops[k + 1][j] for j in g.upper],
                             [ids[k + 1][j] for j in g.upper], z[k], z[k + 1],
                             dict(is_hole=g.is_hole, h=self.grid, frames=self.frames,
                                  fine_first=self.fine_grids, skip=0, near=False))
        self.tasks[f] = ("level set", k, g)
        return f

    def ball_maps(self, pairs, local_repair) -> None:
        """Submit the ball-maps of the ``1-1`` pairs ``(k, group)``, a batch per task."""
        loops = self.guides  # the correspondence is found on the smoothed twins
        for b in range(0, len(pairs), _PREFETCH_BATCH):
            batch = pairs[b:b + _PREFETCH_BATCH]
            f = self.pool.submit(_ball_maps_job, [(loops[k][g.lower[0]], loops[k + 1][g.upper[0]])
                                                  for k, g in batch], local_repair)
            self.tasks[f] = ("ball maps", batch)

    def medials(self, keys) -> None:
        """Submit the medial targets of the regions of :func:`.cache._medial_key` ``keys``."""
        for b in range(0, len(keys), _PREFETCH_BATCH):
            batch = keys[b:b + _PREFETCH_BATCH]
            f = self.pool.submit(_medials_job, [[self.loops[k][i] for i in region]
                                                for _, k, region in batch])
            self.tasks[f] = ("medials", batch)


def _prefetch(stack, pool, cache, *, frames, cap, fine_grids, local_repair, progress=False):
    """Fill ``cache`` with the first round's independent pieces, made in ``pool``.

    The ball-maps of every ``1-1`` pair; the shape-based pieces and their level-set speeds,
    of the groups that are not ``1-1`` at once and of the pairs that are not b-compatible
    (nor re-laced) as their ball-maps come back; and the medial targets of the regions that
    end.  Each entry is the one :func:`.assembly._loft_once` would compute under the same
    key, by the same function, so the loft is the same; a piece that fails in a worker is
    left out, and the loft meets the failure itself.
    """
    if stack.n_contours == 0:
        return
    ahead = _Ahead(stack, pool, frames=frames, fine_grids=fine_grids)
    if "groups" not in cache:
        cache["groups"] = pair_stack(stack)
    groups = cache["groups"]
    pairs = []
    for k, gs in enumerate(groups):
        for g in gs:
            if g.event == "1-1":
                pairs.append((k, g))
            elif g.event not in ("1-0", "0-1"):
                ahead.level_set(k, g)
    ahead.ball_maps(pairs, local_repair)
    if cap == "smooth":
        ends_top, ends_bot = _ends(groups, ahead.loops)
        ahead.medials(list(dict.fromkeys(_medial_key(k, region) for k in range(len(stack))
                                         for ends in (ends_top[k], ends_bot[k])
                                         for region in _regions_that_end(stack[k], ends))))
    _collect(ahead, cache, progress=progress)


def _collect(ahead, cache, *, progress=False) -> None:
    """Store in ``cache`` what ``ahead``'s tasks bring back, as they come; a pair that is not
    b-morphed sends its shape-based piece to the pool."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from tqdm import tqdm

    pending = set(ahead.tasks)
    with tqdm(total=len(pending), desc="pieces", unit="task", disable=not progress) as bar:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                bar.update(1)
                what = ahead.tasks.pop(f)
                out = f.result()
                if what[0] == "ball maps":
                    for (k, g), lacing in zip(what[1], out):
                        cache["bm", k, g.lower[0], g.upper[0]] = lacing
                        if not _b_morphed(*lacing):
                            pending.add(ahead.level_set(k, g))  # lofted shape-based
                            bar.total += 1
                elif what[0] == "medials":
                    for key, medial in zip(what[1], out):
                        cache[key] = medial
                else:
                    _, k, g = what
                    piece, speeds = out
                    if piece is not None:
                        cache[_group_key(k, g.lower, g.upper), 0, False] = piece
                    cache[_speeds_key(k, g.lower, g.upper, g.is_hole)] = speeds
