"""The ``b-morph`` treatment: a ``1-1`` pair's ball-map and verdict, and the slab swept by
its trajectories, timed by the speeds at both contours (cubic Hermite in arc length), its
lower rows following the lower contour's vertices and its upper rows the upper's."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...contours.curves import cumulative_length, roll_rows
from .rows import _rows_mesh, _same_pair_tol
from .timing import hermite_arclength
from .trajectories import _paths


@dataclass
class _Slab:
    """A b-morph slab: between contour ``lo`` of slice ``k`` and contour ``up`` of slice
    ``k + 1``, its lacing and the trajectories of its pairs."""

    k: int
    lo: int
    up: int
    bm: object          # BallMap
    traj: object        # Trajectories


def _pair_lacing(A, B, local_repair):
    """A ``1-1`` pair's ``(ball-map, b-compatibility verdict, local re-lacing)``, the cache
    entry ``("bm", k, i, j)`` of :func:`.assembly._loft_once`; the re-lacing is None where
    the pair is b-compatible, where ``local_repair`` is off, or where it cannot be re-laced."""
    from ...morph.ballmap import ball_map
    from ...morph.compatibility import check_compatibility
    from ...morph.relace import repair_lacing

    bm = ball_map(A, B)
    verdict = check_compatibility(A, B, ball=bm)
    return bm, verdict, (repair_lacing(bm, verdict) if not verdict.ok and local_repair else None)


def _b_morphed(bm, verdict, fixed) -> bool:
    """Whether a ``1-1`` pair with this :func:`_pair_lacing` is b-morphed (else shape-based)."""
    return fixed is not None or (verdict.ok and not bm.q_reversed)


def _make_slab(k, i, j, bm, fixed, method, *, straight=False) -> _Slab:
    """The b-morph slab of the pair ``(k, i, j)`` with this :func:`_pair_lacing` (``fixed``
    its re-lacing or None): trajectories along the paths of ``method``, straight for the
    re-laced pairs, or for every pair where the repair made the slab ``straight``."""
    lacing, repaired = (bm, None) if fixed is None else (fixed.ball, fixed.repaired)
    if straight:
        repaired = np.ones(len(lacing.p), dtype=bool)
    return _Slab(k, i, j, lacing, _paths(lacing, method, repaired))


def _interp_cyclic(s, s_vertices, values, period):
    return np.interp(s, s_vertices, values, period=period)


def _vertex_pairs(vertex, keep):
    """``(k,)`` bool: of the kept pairs whose end on one contour is a vertex of it
    (``vertex >= 0``), one per vertex: the middle of the run of pairs that fan out from it."""
    v = np.where(keep, np.asarray(vertex), -1)
    idx = np.flatnonzero(v >= 0)
    out = np.zeros(len(v), dtype=bool)
    if not idx.size:
        return out
    vals = v[idx]
    start = np.flatnonzero(np.concatenate([[True], vals[1:] != vals[:-1]]))
    end = np.concatenate([start[1:], [len(vals)]])
    out[idx[(start + end - 1) // 2]] = True
    return out


def _bmorph_slab_mesh(builder, slab, ids_lo, ids_up, z0, z1, v_lo, v_up, frames):
    bm, tr = slab.bm, slab.traj
    dz = z1 - z0
    sP = cumulative_length(bm.P, closed=True)
    sQ = cumulative_length(bm.Q, closed=True)
    vP = _interp_cyclic(bm.s_p, sP[:-1], np.abs(v_lo), sP[-1])
    vQ = _interp_cyclic(bm.s_q, sQ[:-1], np.abs(v_up), sQ[-1])
    u = np.arange(1, frames) / frames
    s = hermite_arclength(u, tr.length, vP * dz, vQ * dz)
    frac = np.divide(s, tr.length[:, None], out=np.zeros_like(s), where=tr.length[:, None] > 0)
    xy = tr.at(frac)  # (M, frames-1, 2)
    # pairs that repeat their neighbour (both curves' points the same, as where the one-way
    # maps meet at a crossing, or as good as the same once written) would give zero-area
    # triangles: keep one of each run
    tol = _same_pair_tol(bm.P, bm.Q, z0, z1)
    same = (np.linalg.norm(bm.p - roll_rows(bm.p, 1), axis=1) <= tol) & \
           (np.linalg.norm(bm.q - roll_rows(bm.q, 1), axis=1) <= tol)
    keep = ~same
    if not keep.any():
        keep[0] = True
    heights = z0 + u * dz
    t_lo, t_up = sP[:-1] / sP[-1], sQ[:-1] / sQ[-1]
    t_p, t_q = bm.s_p / sP[-1], bm.s_q / sQ[-1]
    half = len(u) // 2
    lower, upper = _vertex_pairs(bm.vertex_p, keep), _vertex_pairs(bm.vertex_q, keep)
    if half == 0 or min(lower.sum(), upper.sum()) < 3:
        parts = [(xy[keep].transpose(1, 0, 2), heights, t_p[keep], t_q[keep])]
    else:
        # the lower rows follow the trajectories of the lower contour's vertices, the upper
        # rows those of the upper contour's, zipped together at mid-slab (by their positions
        # along P, which both sets keep in order)
        parts = [(xy[lower, :half].transpose(1, 0, 2), heights[:half], t_p[lower], t_p[lower]),
                 (xy[upper, half:].transpose(1, 0, 2), heights[half:], t_p[upper], t_q[upper])]
    _rows_mesh(builder, parts, ids_lo, t_lo, ids_up, t_up, tol=tol)
