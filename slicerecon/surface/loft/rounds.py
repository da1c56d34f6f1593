"""The loft's rounds of lofting and checking: each round lofts the stack with the repair's
treatments, checks the surface (in float64 and as a float32 file holds it; after the first
round only the pieces that moved), and moves the pieces that hold a problem down their
ladder, until the surface passes or nothing more can change."""

from __future__ import annotations

import time
from concurrent.futures import BrokenExecutor

import numpy as np

from .assembly import _loft_once
from .errors import _PieceFailed
from .float32 import _as_written, _risky_in_float32
from .modes import BMORPHS
from .pool import _pool_broke
from .prefetch import _prefetch
from .repair import _Overrides, _escalate, _escalate_failed, _repair_counts


def _loft_rounds(stack, *, method, frames, cap, cap_height, progress, fine_grids, repair,
                 max_rounds, relace, pool, as_written=None):
    """:func:`.stack.loft_stack`'s rounds of lofting and checking; ``pool`` an executor or None."""
    overrides = _Overrides()
    cache: dict = {}  # what does not change between repair rounds: ball-maps, level-set pieces
    if pool is not None and method in BMORPHS:
        try:
            _prefetch(stack, pool, cache, frames=frames, cap=cap, fine_grids=fine_grids,
                      local_repair=relace, progress=progress)
        except BrokenExecutor as exc:
            pool = _pool_broke(exc)  # what came back is in the cache; the rest is made here
    last = previous = None
    was_bad: set = set()
    rounds = max(1, int(max_rounds)) if repair else 1
    round_ = tries = 0
    checking = 0.0  # seconds spent checking, over the rounds (LoftSummary.check_seconds)
    while round_ < rounds:
        tries += 1
        made_by: dict = {}
        try:
            V, F, summary, keys, owner = _loft_once(
                stack, method=method, frames=frames, cap=cap, cap_height=cap_height,
                progress=progress, fine_grids=fine_grids, overrides=overrides,
                cache=cache, local_repair=relace, made_by=made_by)
        except _PieceFailed as exc:
            # a piece that cannot be meshed its way at all: the next treatment on its ladder,
            # without spending a round of checking (bounded: each piece's ladder is short)
            if repair and tries < 4 * rounds and _escalate_failed(exc.key, overrides, cap=cap,
                                                                  n_slices=len(stack)):
                continue
            if last is None:
                raise
            V, F, summary = last  # a repair that cannot be made: keep what the last round made
            break
        round_ += 1
        last = (V, F, summary)
        summary.repairs = {k: v for k, v in _repair_counts(overrides).items() if v}
        if not repair:
            return V, F, summary
        # after the first round only the pieces that moved can cross anything new
        signature = _piece_signatures(V, F, owner, keys, made_by)
        moved = None if previous is None else _moved_faces(keys, owner, signature, previous,
                                                           was_bad)
        previous = signature
        t0 = time.perf_counter()
        bad, in_file, pool = _check(V, F, cap=cap, moved=moved, pool=pool,
                                    as_written=as_written, progress=progress)
        checking += time.perf_counter() - t0
        summary.check_seconds = checking
        if in_file and bad.any() and rounds < 2 * max(1, int(max_rounds)):
            rounds += 1  # its repairs get rounds of their own (on the frog upsampled 2x
            # in-plane, the stomach's 51 such faces took four more)
        was_bad = {keys[i] for i in np.unique(owner[bad]) if i >= 0}
        if not bad.any():
            summary.problems = []
            return V, F, summary
        if not _escalate(sorted(was_bad), overrides, cap=cap, n_slices=len(stack),
                         curved=method in ("circular", "parabolic"),
                         timed=cache.get("level-set timed", frozenset())):
            break
    t0 = time.perf_counter()
    summary.problems = _problems_left(V, F, cap=cap, as_written=as_written)
    summary.check_seconds = checking + time.perf_counter() - t0
    return V, F, summary


def _moved_faces(keys, owner, signature, previous, was_bad) -> np.ndarray:
    """``(m,)`` bool: the faces of the pieces that moved since the last round (their
    :func:`_piece_signatures` differ) and of those that held a problem last round (one that
    could not be changed still crosses what it crossed), and the faces of no piece.  The
    rest was checked clean, so only pairs with a face of these can cross."""
    moved = [i for i, key in enumerate(keys)
             if previous.get(key) != signature[key] or key in was_bad]
    return np.isin(owner, moved) | (owner < 0)


def _check(V, F, *, cap, moved, pool, as_written=None, progress=False):
    """``(bad, in_file, pool)``: the faces that fail the check
    (:func:`slicerecon.mesh.checks.problem_faces`, testing only pairs with a face in
    ``moved`` where given, and faces at a vertex whose position another has), whether they
    were found only as a float32 file holds the frame's vertices, and the pool to go on
    with (None once it broke: the same test then runs in this process).

    The surface is checked in the frame's float64 (the surface
    :func:`slicerecon.reconstruct.reconstruct` returns, through every contour vertex) and,
    with ``as_written`` (the vertices as the output file will hold them: in the input's
    physical frame, in float32), that way too, whole: rounding there can make faces cross
    that no thin face predicts (on ``primitives_oblique`` large faces at the slice planes,
    633 of them).  Without ``as_written``, the faces that rounding to float32 can change
    are checked again as a float32 file of the frame holds them.  ``progress``: a bar over
    the self-intersection test's boxes."""
    from ...mesh.checks import problem_faces

    check = dict(boundary=cap != "none", changed=moved, moved=moved, progress=progress)
    try:
        bad = problem_faces(V, F, **check, pool=pool)
        if as_written is not None:
            # and as written, every round (so that a later round's test of the moved
            # pieces alone covers every pair there too)
            Vw = as_written(V)
            bad |= problem_faces(Vw, F, **check, pool=pool) | _at_coincident(Vw, F)
    except BrokenExecutor as exc:  # the same test in this process
        pool = _pool_broke(exc)
        bad = problem_faces(V, F, **check)
        if as_written is not None:
            Vw = as_written(V)
            bad |= problem_faces(Vw, F, **check) | _at_coincident(Vw, F)
    if bad.any() or as_written is not None:
        return bad, False, pool
    Vw = _as_written(V)
    risky = _risky_in_float32(Vw, F) | _at_coincident(Vw, F)
    if not risky.any():
        return bad, False, pool
    return problem_faces(Vw, F, boundary=cap != "none", candidates=risky,
                         moved=risky) | _at_coincident(Vw, F), True, pool


def _at_coincident(V, F) -> np.ndarray:
    """``(m,)`` bool: the faces at a vertex whose position another vertex has (rounding to
    float32 can make two distinct vertices one point)."""
    order = np.lexsort((V[:, 2], V[:, 1], V[:, 0]))
    same = np.all(V[order[1:]] == V[order[:-1]], axis=1)
    at = np.zeros(len(V), dtype=bool)
    at[order[1:][same]] = True
    at[order[:-1][same]] = True
    return at[F].any(axis=1)


def _problems_left(V, F, *, cap, as_written=None) -> list:
    """What the check finds in the surface the rounds end with: as written where
    ``as_written`` is given, else in float64 or else as a float32 file holds it (an open
    surface is no problem with ``cap="none"``)."""
    from ...mesh.checks import check_mesh

    closed = cap != "none"
    if as_written is not None:
        Fw = as_written.faces(F) if hasattr(as_written, "faces") else F
        return check_mesh(V, F, closed=closed).problems() or [
            f"{p} (as the file holds it: float32, in the input's physical frame)"
            for p in check_mesh(as_written(V), Fw, closed=closed).problems()]
    return check_mesh(V, F, closed=closed).problems() or [
        f"{p} (in float32, as PLY and STL files hold it)"
        for p in check_mesh(_as_written(V), F, closed=closed).problems()]


def _piece_signatures(V, F, owner, keys, made_by=None) -> dict:
    """What each piece's triangles are, by piece key: the cache key it was made or replayed
    under where ``made_by`` (piece key -> cache key) has one (the same cache key gives the
    same triangles), else a hash of its triangles' corner positions."""
    made_by = made_by or {}
    out = {key: made_by[key] for key in keys if key in made_by}
    rest = [i for i, key in enumerate(keys) if key not in out]
    if rest:
        sel = np.flatnonzero(np.isin(owner, rest))
        order = sel[np.argsort(owner[sel], kind="stable")]
        bounds = np.searchsorted(owner[order], np.arange(len(keys) + 1))
        corners = V[F[order]]
        out.update({keys[i]: hash(corners[bounds[i]:bounds[i + 1]].tobytes()) for i in rest})
    return out
