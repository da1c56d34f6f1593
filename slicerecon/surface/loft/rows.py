"""The mesh of a slab from its rows: rows of the same trajectories joined by quad strips,
zipper strips to the contours and between parts, and the tolerance under which two pairs
or two vertices of a row count as one (float32 files)."""

from __future__ import annotations

import numpy as np

from ...tolerances import ABS_ZERO, ROUND_OFF_REL
from .strips import quad_strip, zipper_strip

#: Two pairs of a slab closer than this many float32 steps (at the slab's largest
#: coordinate) at both ends are one: written to PLY or STL, which hold float32, their rows'
#: vertices would round onto each other (on the frog's skeleton upsampled 2x in-plane, the
#: one-way maps' pairs 1e-5 mm apart made needles whose repairs took three more rounds).
_SAME_PAIR_STEPS = 16.0


def _same_pair_tol(P, Q, z0, z1) -> float:
    """The distance (mm) at or under which two pairs of a slab between ``P`` at ``z0`` and
    ``Q`` at ``z1`` count as one: ``_SAME_PAIR_STEPS`` float32 steps at the largest
    coordinate, or a relative 1e-9 of ``P``'s extent if that is larger."""
    scale = max(float(np.ptp(P, axis=0).max()), ABS_ZERO)
    big = max(float(np.abs(P).max()), float(np.abs(Q).max()), abs(float(z0)), abs(float(z1)))
    return max(ROUND_OFF_REL * scale, _SAME_PAIR_STEPS * float(np.spacing(np.float32(big))))


def _part_close(xy, tol):
    """The rows ``xy (R, k, 2)`` with each two neighbours of a row closer than ``tol`` moved
    apart along the row, each by half the shortfall, to ``tol`` (two trajectories that pass
    that close at one row, their ends further apart: written as float32 they would meet).
    A copy when anything moves."""
    if xy.shape[1] < 3:
        return xy
    nxt = np.roll(xy, -1, axis=1)
    d = np.linalg.norm(nxt - xy, axis=2)
    close = d < tol
    if not close.any():
        return xy
    xy = xy.copy()
    # apart along the pair's own direction, or where the two coincide, along the row there
    # (from the vertex before the pair to the one after it)
    r, i = np.nonzero(close)
    k = xy.shape[1]
    t = nxt[r, i] - xy[r, i]
    row = xy[r, (i + 2) % k] - xy[r, (i - 1) % k]
    flat = d[r, i] <= 1e-3 * tol
    t[flat] = row[flat]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    push = 0.5 * (tol - d[r, i])[:, None] * t
    xy[r, i] -= push
    xy[r, (i + 1) % k] += push
    return xy


def _rows_mesh(builder, parts, ids_lo, t_lo, ids_up, t_up, *, tol):
    """The mesh of one slab from its rows, bottom to top, in ``parts``: each
    ``(xy (R, k, 2), heights (R,), t_below, t_above)``, rows of the same ``k`` trajectories
    joined by quad strips; a zipper strip joins the lower contour to the first part's first
    row, each part's last row to the next part's first, and the last row to the upper
    contour.

    ``t_lo``/``t_up`` are the contours' vertices' arc-length fractions; ``t_below`` and
    ``t_above`` the part's trajectories' cyclic positions for the zipper strips below and
    above it: the first part's ``t_below`` on the lower contour, the last part's
    ``t_above`` on the upper, and between two parts one parameter along both rows.  Two
    neighbours of a row closer than ``tol`` (:func:`_same_pair_tol`) move apart to it
    (:func:`_part_close`).
    """
    below_ids, below_t = ids_lo, t_lo
    for xy, heights, t_below, t_above in parts:
        xy = _part_close(xy, tol)
        rows, pts = [], []
        for r in range(len(heights)):
            pts.append(np.column_stack([xy[r], np.full(xy.shape[1], heights[r])]))
            rows.append(builder.add(pts[-1]))
        for r in range(len(heights) - 1):
            builder.faces(quad_strip(rows[r], rows[r + 1], pts[r], pts[r + 1]))
        builder.faces(zipper_strip(below_ids, below_t, rows[0], t_below))
        below_ids, below_t = rows[-1], t_above
    builder.faces(zipper_strip(below_ids, below_t, ids_up, t_up))
