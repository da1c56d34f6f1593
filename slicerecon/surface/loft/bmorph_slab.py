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
    bm: object          # BallMap, on the contours' guides (Contour.guide)
    traj: object        # Trajectories
    at_lo: np.ndarray = None   # where along bm.P each point of the lower contour lies (mm)
    at_up: np.ndarray = None   # the same for the upper contour along bm.Q
    bend_lo: np.ndarray = None  # (n, 2) each lower point less the guide there
    bend_up: np.ndarray = None

    def __post_init__(self):
        # contours that are their own guides: their points are the guides' vertices
        if self.at_lo is None:
            self.at_lo = cumulative_length(self.bm.P, closed=True)[:-1]
        if self.at_up is None:
            self.at_up = cumulative_length(self.bm.Q, closed=True)[:-1]
        if self.bend_lo is None:
            self.bend_lo = np.zeros((len(self.at_lo), 2))
        if self.bend_up is None:
            self.bend_up = np.zeros((len(self.at_up), 2))

    def on_points(self, values, lower: bool) -> np.ndarray:
        """Values at the vertices of the lower (``lower``) or upper guide, at the points
        of that contour (interpolated along the guide by arc length; the same array where
        the contour is its own guide)."""
        curve, at = (self.bm.P, self.at_lo) if lower else (self.bm.Q, self.at_up)
        if len(at) == len(curve) and not (self.bend_lo if lower else self.bend_up).any():
            return values
        cum = cumulative_length(curve, closed=True)
        return np.interp(at, cum[:-1], values, period=cum[-1])


def _pair_lacing(A, B, local_repair):
    """A ``1-1`` pair's ``(ball-map, b-compatibility verdict, lacing)``, the cache entry
    ``("bm", k, i, j)`` of :func:`.assembly._loft_once`.  The lacing is None where the pair
    is b-compatible; else, where the loops share stretches, their lacing split there
    (appendix A.1, :func:`slicerecon.morph.overlaps.lacing_at_overlaps`) if its strokes are
    b-compatible, or that lacing re-laced where they are not; else the whole ball-map
    re-laced (:func:`slicerecon.morph.relace.repair_lacing`); None where none of these is
    found, or ``local_repair`` is off and the strokes are not b-compatible."""
    from ...morph.ballmap import ball_map
    from ...morph.compatibility import check_compatibility
    from ...morph.overlaps import lacing_at_overlaps
    from ...morph.relace import repair_lacing

    bm = ball_map(A, B)
    verdict = check_compatibility(A, B, ball=bm)
    if verdict.ok and not bm.q_reversed:
        return bm, verdict, None
    split = lacing_at_overlaps(A, B, ball=bm) if not bm.q_reversed else None
    if split is not None and split.verdict.ok:
        return bm, verdict, split
    if not local_repair:
        return bm, verdict, None
    if split is not None:
        fixed = repair_lacing(split.ball, split.verdict)
        if fixed is not None:
            return bm, verdict, _SplitRelaced(fixed, split)
    return bm, verdict, repair_lacing(bm, verdict)


@dataclass(frozen=True, eq=False)
class _SplitRelaced:
    """A lacing split at overlaps (:class:`~slicerecon.morph.overlaps.SplitLacing`) whose
    strokes were re-laced where they fail the check: its walls' and its re-laced pairs
    travel straight."""

    relaced: object   # RepairedLacing of split.ball
    split: object     # SplitLacing

    @property
    def ball(self):
        return self.relaced.ball

    @property
    def repaired(self):
        kept = self.relaced.kept
        return self.relaced.repaired | ((kept >= 0) & self.split.static[np.maximum(kept, 0)])


def _lacing_treatment(fixed) -> str:
    """The summary's name of the treatment of a b-morph slab laced by ``fixed`` (the third
    item of :func:`_pair_lacing`)."""
    from ...morph.overlaps import SplitLacing
    from .summary import RELACED, SPLIT, SPLIT_RELACED

    if fixed is None:
        return "b-morph"
    if isinstance(fixed, SplitLacing):
        return SPLIT
    return SPLIT_RELACED if isinstance(fixed, _SplitRelaced) else RELACED


def _b_morphed(bm, verdict, fixed) -> bool:
    """Whether a ``1-1`` pair with this :func:`_pair_lacing` is b-morphed (else shape-based)."""
    return fixed is not None or (verdict.ok and not bm.q_reversed)


def _make_slab(k, i, j, bm, fixed, method, *, straight=False, lower=None, upper=None) -> _Slab:
    """The b-morph slab of the pair ``(k, i, j)`` with this :func:`_pair_lacing` (``fixed``
    its re-lacing or None): trajectories along the paths of ``method``, straight for the
    re-laced pairs, or for every pair where the repair made the slab ``straight``.
    ``lower``, ``upper``: the two :class:`~slicerecon.contours.slices.Contour`, whose
    guides the ball-map was found on (None: their points were)."""
    lacing, repaired = (bm, None) if fixed is None else (fixed.ball, fixed.repaired)
    if straight:
        repaired = np.ones(len(lacing.p), dtype=bool)
    def end(c):  # where the points lie along the guide, and their offsets from it
        return (None, None) if c is None or c.smooth is None else (c.guide_at, c.guide_offsets)

    (at_lo, bend_lo), (at_up, bend_up) = end(lower), end(upper)
    return _Slab(k, i, j, lacing, _paths(lacing, method, repaired), at_lo=at_lo, at_up=at_up,
                 bend_lo=bend_lo, bend_up=bend_up)



#: A contour's offset from its guide (:attr:`~slicerecon.contours.slices.Contour.smooth`)
#: fades out over this fraction of the slab on its side: by mid-slab, where the rows of
#: the two contours' trajectories meet (:func:`_bmorph_slab_mesh`), the slab is the
#: guides' b-morph itself, embedded as before.
BEND_REACH = 0.5


def _interp_cyclic(s, s_vertices, values, period):
    return np.interp(s, s_vertices, values, period=period)


def _bends_at_pairs(slab, sP, sQ, u):
    """``(d_p, d_q, h_lo, h_up)``: each pair's ends' offsets from the guides
    (:func:`_bmorph_slab_mesh`), interpolated along them, and the fades of the lower and
    the upper one at the rows' heights ``u``: ``H(u / w)`` and ``H((1 - u) / w)``, ``H(x) =
    1 - 3x^2 + 2x^3`` up to ``x = 1`` and 0 beyond, over ``w`` = ``BEND_REACH`` of the
    slab."""
    bm = slab.bm
    d_p = np.column_stack([_interp_cyclic(bm.s_p, slab.at_lo, slab.bend_lo[:, c], sP[-1])
                           for c in (0, 1)])
    d_q = np.column_stack([_interp_cyclic(bm.s_q, slab.at_up, slab.bend_up[:, c], sQ[-1])
                           for c in (0, 1)])
    return d_p, d_q, _fade(u / BEND_REACH), _fade((1.0 - u) / BEND_REACH)


def _fade(x):
    """``1 - 3x^2 + 2x^3`` on ``[0, 1]``, 0 beyond: 1 with slope 0 at 0, 0 with slope 0 at 1."""
    x = np.clip(x, 0.0, 1.0)
    return 1.0 - 3.0 * x * x + 2.0 * x ** 3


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
    """Mesh a b-morph slab's rows between its contours' points ``ids_lo`` and ``ids_up``
    (speeds ``v_lo``, ``v_up`` at them).

    The ball-map is found on the contours' guides; where a contour's points leave its guide
    (:attr:`~slicerecon.contours.slices.Contour.smooth`), the rows carry the offset from
    that contour with the cubic ``1 - 3u^2 + 2u^3``, whose slope is zero at both slices, so
    the slab still meets each slice at right angles (C1 as before) and its zipper strips
    end on the contour's own points, placed along the guide where they lie.
    """
    bm, tr = slab.bm, slab.traj
    dz = z1 - z0
    sP = cumulative_length(bm.P, closed=True)
    sQ = cumulative_length(bm.Q, closed=True)
    vP = _interp_cyclic(bm.s_p, slab.at_lo, np.abs(v_lo), sP[-1])
    vQ = _interp_cyclic(bm.s_q, slab.at_up, np.abs(v_up), sQ[-1])
    u = np.arange(1, frames) / frames
    s = hermite_arclength(u, tr.length, vP * dz, vQ * dz)
    frac = np.divide(s, tr.length[:, None], out=np.zeros_like(s), where=tr.length[:, None] > 0)
    xy = tr.at(frac)  # (M, frames-1, 2)
    bent = slab.bend_lo.any() or slab.bend_up.any()
    if bent:
        d_p, d_q, h_lo, h_up = _bends_at_pairs(slab, sP, sQ, u)
        xy0 = xy
        xy = xy + d_p[:, None, :] * h_lo[None, :, None] + d_q[:, None, :] * h_up[None, :, None]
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
    t_lo, t_up = slab.at_lo / sP[-1], slab.at_up / sQ[-1]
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
        if bent:
            parts = _parts_at_points(slab, parts, xy0, (lower, upper), (t_p, t_q), (t_lo, t_up),
                                     (h_lo, h_up), half)
    _rows_mesh(builder, parts, ids_lo, t_lo, ids_up, t_up, tol=tol)


def _parts_at_points(slab, parts, xy0, sel, t_pq, t_ends, fades, half):
    """The two parts of a bent slab (:func:`_bmorph_slab_mesh`) with the rows of an end
    whose contour leaves its guide following trajectories at that contour's own points
    instead of at its guide's vertices: each blended from its two neighbours by their
    place along the guide, and carried from the point's own offset (the spliced detail of
    the contour, finer than the guide's vertices, reaches the rows).  Each offset is gone
    by mid-slab (``BEND_REACH``), so a part carries its own contour's alone."""
    (lower, upper), (t_p, t_q), (t_lo, t_up), (h_lo, h_up) = sel, t_pq, t_ends, fades
    out = list(parts)
    if slab.bend_lo.any():
        rows = (_rows_at(xy0[lower, :half], t_p[lower], t_lo)
                + slab.bend_lo[:, None, :] * h_lo[None, :half, None])
        out[0] = (rows.transpose(1, 0, 2), parts[0][1], t_lo, t_lo)
    if slab.bend_up.any():
        rows = (_rows_at(xy0[upper, half:], t_q[upper], t_up)
                + slab.bend_up[:, None, :] * h_up[None, half:, None])
        out[1] = (rows.transpose(1, 0, 2), parts[1][1], _cyclic_map(t_q[upper], t_p[upper], t_up),
                  t_up)
    return out


def _rows_at(rows, t, at):
    """``(n, R, 2)`` the trajectories' ``rows`` ``(k, R, 2)``, placed at cyclic fractions
    ``t``, interpolated at ``at``."""
    k, R, _ = rows.shape
    flat = rows.reshape(k, R * 2)
    return np.stack([np.interp(at, t, flat[:, c], period=1.0) for c in range(R * 2)],
                    axis=1).reshape(len(at), R, 2)


def _cyclic_map(t_from, t_to, at):
    """Where the fractions ``at`` of one loop fall on another, by the monotone cyclic map
    that takes ``t_from`` to ``t_to`` (both fractions of a turn, in the same cyclic order),
    interpolated linearly."""
    order = np.argsort(t_from, kind="stable")
    x, y = t_from[order], t_to[order]
    y = y[0] + np.concatenate([[0.0], np.cumsum(np.diff(y) % 1.0)])  # unwrapped, increasing
    x = np.concatenate([x - 1.0, x, x + 1.0])
    y = np.concatenate([y - 1.0, y, y + 1.0])
    return np.interp(at, x, y) % 1.0
