"""The grid ladder of a level-set piece (shape-based slab or eroded cap): the grid spacings
it tries, coarse to fine, and the walk down them that keeps the first that meshes it (or,
for a repair, the one after)."""

from __future__ import annotations

import numpy as np

from ...contours.curves import signed_area


def _on_ladder(builder, ladder, skip, make):
    """Make a level-set piece on the grids of ``ladder`` in turn (``make(g)`` adds it to
    ``builder`` and returns something true, or adds nothing and returns something false):
    what the first grid that meshes it returns, or, for a repair (``skip``), the grid after
    the first ``skip`` that mesh it, whose pieces are rolled back; false when none does."""
    passed = 0
    for g in ladder:
        mark = builder.mark()
        made = make(g)
        if made:
            if passed == skip:
                return made
            builder.rollback(mark)  # a repair: a grid finer than the one that worked
            passed += 1
    return 0


def _grid_ladder(loops, h, fine_first=False, skip=0):
    """Grid spacings to try for a level-set piece, coarse to fine: the stack's grid ``h``,
    then grids halving towards the one fine enough to resolve the smallest loop (half its
    equivalent radius) and the narrowest gap between two loops, then that one and half of
    it, never finer than a quarter of ``h``.  A piece whose loops are all sampled coarser
    than ``h`` tries first a grid of its own sample spacing (the finest of its loops', each
    loop's median), up to ``2 h``.  With ``skip`` (the repair of a piece that met its
    neighbours badly) the ladder gets one more grid, half its finest: the callers pass over
    the first ``skip`` grids that mesh the piece and take the next one."""
    from scipy.spatial import cKDTree

    from ...contours.curves import segment_lengths

    need = min(np.sqrt(abs(signed_area(lp)) / np.pi) for lp in loops) * 0.5
    if len(loops) > 1:
        pts = np.vstack(loops)
        owner = np.concatenate([np.full(len(lp), i) for i, lp in enumerate(loops)])
        d, j = cKDTree(pts).query(pts, k=min(8, len(pts)))
        other = owner[j] != owner[:, None]
        if other.any():
            need = min(need, 0.5 * float(d[other].min()))
    fine = float(np.clip(need, h / 4.0, h))
    # the sample spacing first (as many faces as marching cubes would make), finer only
    # where the level set at that grid does not match the contours
    ladder = [h]
    for g in (fine, fine / 2.0):
        g = max(g, h / 4.0)
        if g < ladder[-1] * 0.999:
            ladder.append(g)
    if fine_first:
        ladder = ladder[1:] + ladder[:1]
    else:
        # between the stack's grid and the fine one, grids halving towards it (each at
        # least 1.5 times it): a piece that fails on the stack's grid only where two loops
        # nearly touch mostly meshes at half of it (the frog skeleton's groups: 63 of 69
        # such pieces, 0.52 M faces where the fine grid gave 1.21 M)
        halves = []
        g = h / 2.0
        while len(ladder) > 1 and g >= ladder[1] * 1.5:
            halves.append(g)
            g /= 2.0
        ladder = ladder[:1] + halves + ladder[1:]
        # loops are sampled by their size (contours._loop_spacings: one to two pixels), so
        # a piece whose loops are all large starts on a grid of up to two pixels
        seg = min(float(np.median(segment_lengths(lp, closed=True))) for lp in loops)
        if seg > h * 1.001:
            # the piece's own coarser grid first; where it fails, the ladder as above (in
            # its place, the finer rungs gave the frog skeleton's groups up to 10x the faces)
            ladder = [min(seg, 2.0 * h)] + ladder
    if skip:
        ladder.append(max(min(ladder) / 2.0, h / 8.0))
    return ladder
