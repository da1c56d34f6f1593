"""The repair's ladder of treatments: what each piece becomes when the check finds a problem
in it (:func:`_escalate`) or when it cannot be meshed at all (:func:`_escalate_failed`),
recorded in :class:`_Overrides`, and the counts the summary reports."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class _Overrides:
    """The treatments the repair chose, by piece (see :func:`_escalate`); empty at first."""

    shape: set = field(default_factory=set)     # (k, i, j): 1-1 pairs lofted shape-based
    straight: set = field(default_factory=set)  # (k, i, j): b-morph slabs made straight
    own: set = field(default_factory=set)       # (k, i, j): slabs timed by b-morph sides only
    skip: dict = field(default_factory=dict)    # level-set piece key -> grid rungs skipped
    near: set = field(default_factory=set)      # shape-based pieces with near rings
    cap: dict = field(default_factory=dict)     # cap key -> mode
    gap: set = field(default_factory=set)       # slice gaps lofted whole, shape-based
    nogap: set = field(default_factory=set)     # slice gaps that cannot be lofted whole


def _repair_counts(overrides) -> dict:
    return {"b-morph slab made straight": len(overrides.straight),
            "b-morph slab timed without its level-set neighbour": len(overrides.own),
            "slab to shape-based": len(overrides.shape),
            "level-set piece on a finer grid": sum(1 for v in overrides.skip.values() if v),
            "shape-based piece with its rings near the contours": len(overrides.near),
            "cap re-made": len(overrides.cap),
            "slice gap lofted whole, shape-based": len(overrides.gap)}


#: A level-set piece moves at most this many rungs down its grid ladder in repair.
_MAX_SKIP = 1


def _escalate(pieces, overrides, *, cap, n_slices, curved=False, timed=frozenset()) -> bool:
    """Change the treatment of every piece in ``pieces``; False when none can change.

    The ladder of a piece: a curved b-morph slab is made straight (the linear b-morph of the
    same lacing); then, if a level-set piece next to it gave its contour a speed (``timed``:
    the slab leaves that contour at the mean of both sides' secants), it is timed by its own
    secant there instead; then it goes shape-based.  A shape-based piece takes its first and
    last levels near the contours (``near`` of :func:`.shape_based._shape_based_slab`), then
    moves down its grid ladder (the costlier rung: a grid half as fine has four times the faces); a
    smooth cap becomes eroded, then moves down its grid ladder, then becomes flat.  A piece
    at the end of its ladder hands its whole slice gap to one shape-based slab of every loop
    on both slices (any nesting and any change of topology between them; the regions that
    end there close inside it), which moves down its own grid ladder in turn.  ``curved``:
    the slabs are circular or parabolic b-morphs (a baseline's slabs and linear ones are
    straight already).
    """
    changed = False

    def whole_gap(k):
        nonlocal changed
        if 0 <= k < n_slices - 1 and k not in overrides.gap and k not in overrides.nogap:
            overrides.gap.add(k)
            changed = True

    def finer(key):
        nonlocal changed
        n = overrides.skip.get(key, 0)
        if n < _MAX_SKIP:
            overrides.skip[key] = n + 1
            changed = True
            return True
        return False

    def nearer(key):
        nonlocal changed
        near = overrides.near
        if key not in near:
            near.add(key)
            changed = True
            return True
        return False

    for key in pieces:
        kind = key[0]
        if kind == "slab":
            straight = overrides.straight
            if key[1:] in overrides.shape:
                continue
            if key[1:] not in straight and curved:
                straight.add(key[1:])  # the same lacing, every trajectory straight
            elif key[1:] in timed and key[1:] not in overrides.own:
                overrides.own.add(key[1:])
            else:
                overrides.shape.add(key[1:])
            changed = True
        elif kind == "group":
            # near rings first: they keep the piece's grid, a finer grid makes up to 16
            # times its faces (on the frog's stomach upsampled 2x in-plane, one group went
            # from 39 000 faces to 286 000 and crossed its neighbours more, not less)
            if not nearer(key) and not finer(key):
                whole_gap(key[1])
        elif kind == "gap":
            if not nearer(key):
                finer(key)
        elif kind == "cap" and cap != "none":
            mode = overrides.cap.get(key, cap)
            if mode == "smooth":
                overrides.cap[key] = "eroded"
                changed = True
            elif mode == "eroded" and not finer(key):
                overrides.cap[key] = "flat"
                changed = True
            elif mode == "flat":
                whole_gap(key[1] if key[3] else key[1] - 1)
    return changed


def _escalate_failed(key, overrides, *, cap, n_slices) -> bool:
    """The treatment after one that could not mesh ``key`` at all; False when none is left.

    A shape-based group whose level set matches its contours on no grid hands its slice
    gap to one shape-based slab; an eroded cap that matches on no grid becomes flat.
    """
    kind = key[0]
    nogap = overrides.nogap
    if (kind == "group" and 0 <= key[1] < n_slices - 1 and key[1] not in overrides.gap
            and key[1] not in nogap):
        overrides.gap.add(key[1])
        return True
    if kind == "gap":  # the gap cannot be lofted whole: its pieces keep their treatments
        overrides.gap.discard(key[1])
        nogap.add(key[1])
        return True
    if kind == "cap" and cap != "none" and overrides.cap.get(key, cap) != "flat":
        overrides.cap[key] = "flat"
        return True
    return False
