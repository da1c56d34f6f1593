"""Strips of triangles between two rows of a loft, and the positions on a loop that place them.

Rows are cyclic sequences of vertex ids; every strip is oriented by one rule: with the
*lower* row (smaller z) and the *upper* row both traversed in their loop's own orientation
(outer boundaries counter-clockwise seen from +z, holes clockwise), the triangles
``(lo_i, lo_i+1, up_j)`` and ``(lo_i, up_j+1, up_j)`` face out of the solid.
"""

from __future__ import annotations

import numpy as np

from ...contours.curves import cumulative_length, roll_rows

__all__ = ["loop_params", "project_params", "zipper_strip", "quad_strip"]


def loop_params(loop: np.ndarray) -> np.ndarray:
    """Arc-length position of each vertex of a loop as a fraction of its length, ``(n,)`` in ``[0, 1)``."""
    s = cumulative_length(loop, closed=True)
    return s[:-1] / s[-1]


def project_params(points: np.ndarray, loop: np.ndarray, *, loop_t: np.ndarray | None = None):
    """Arc-length fraction on ``loop`` of the closest point to each of ``points``, ``(k,)``."""
    from ...contours.curves import closest_points

    if loop_t is None:
        loop_t = loop_params(loop)
    _, _, seg, u = closest_points(points, loop, closed=True)
    nxt = np.append(loop_t[1:], 1.0)
    return (loop_t[seg] + u * (nxt[seg] - loop_t[seg])) % 1.0


def _unwrap(t: np.ndarray, start: float) -> np.ndarray:
    """Cyclic fractions made non-decreasing from ``start``; backward steps count as zero."""
    d = np.diff(np.concatenate([[start], t]))
    d = (d + 0.5) % 1.0 - 0.5
    d = np.maximum(d, 0.0)
    return start + np.cumsum(d)


def zipper_strip(lo_ids, lo_t, up_ids, up_t) -> np.ndarray:
    """Triangles between two cyclic rows whose vertices carry positions on a common cycle.

    Parameters
    ----------
    lo_ids, up_ids : (n,), (m,) int
        Vertex ids of the lower and the upper row, in loop order.
    lo_t, up_t : (n,), (m,) float
        Their positions on a common cycle of period 1 (e.g. arc-length fractions of the
        same loop), increasing along the rows up to wrap-around.

    Returns
    -------
    (n + m, 3) int
        Triangles, oriented as the module notes say.  Each step advances the row whose next
        vertex comes first on the cycle, so every vertex of both rows is used and the strip
        closes on itself.
    """
    lo_ids = np.asarray(lo_ids)
    up_ids = np.asarray(up_ids)
    n, m = len(lo_ids), len(up_ids)
    lo_t = np.asarray(lo_t, dtype=float) % 1.0
    up_t = np.asarray(up_t, dtype=float) % 1.0
    # rotate the upper row to start at the vertex nearest (cyclically) to the lower start
    j0 = int(np.argmin(np.abs((up_t - lo_t[0] + 0.5) % 1.0 - 0.5)))
    up_ids = roll_rows(up_ids, -j0)
    up_t = roll_rows(up_t, -j0)
    lo_u = _unwrap(lo_t, lo_t[0])
    up_u = _unwrap(up_t, lo_t[0] + ((up_t[0] - lo_t[0] + 0.5) % 1.0 - 0.5))
    lo_next = np.append(lo_u[1:], lo_u[0] + 1.0)
    up_next = np.append(up_u[1:], up_u[0] + 1.0)
    # merge the two lists of "next" positions; ties: advance the lower row first
    keys = np.concatenate([lo_next, up_next])
    tag = np.concatenate([np.zeros(n, int), np.ones(m, int)])
    order = np.lexsort((tag, keys))
    tag = tag[order]
    i = np.concatenate([[0], np.cumsum(tag == 0)[:-1]])  # lower index before each step
    j = np.concatenate([[0], np.cumsum(tag == 1)[:-1]])
    lo_ext = np.append(lo_ids, lo_ids[0])
    up_ext = np.append(up_ids, up_ids[0])
    tri = np.empty((n + m, 3), dtype=np.intp)
    adv_lo = tag == 0
    tri[adv_lo] = np.column_stack([lo_ext[i[adv_lo]], lo_ext[i[adv_lo] + 1], up_ext[j[adv_lo]]])
    adv_up = ~adv_lo
    tri[adv_up] = np.column_stack([lo_ext[i[adv_up]], up_ext[j[adv_up] + 1], up_ext[j[adv_up]]])
    return tri


def quad_strip(lo_ids, up_ids, lo_pts: np.ndarray, up_pts: np.ndarray) -> np.ndarray:
    """Triangles between two cyclic rows of equal length, vertex ``j`` above vertex ``j``.

    Each quad ``(lo_j, lo_j+1, up_j+1, up_j)`` is split along its shorter diagonal;
    ``lo_pts`` and ``up_pts`` (``(n, 3)``) are the rows' positions, to measure them.
    """
    lo = np.asarray(lo_ids)
    up = np.asarray(up_ids)
    lo1, up1 = roll_rows(lo, -1), roll_rows(up, -1)
    d1 = np.linalg.norm(roll_rows(lo_pts, -1) - up_pts, axis=1)  # lo_j+1 -- up_j
    d2 = np.linalg.norm(lo_pts - roll_rows(up_pts, -1), axis=1)  # lo_j -- up_j+1
    a = d1 <= d2
    t1 = np.where(a[:, None], np.column_stack([lo, lo1, up]), np.column_stack([lo, lo1, up1]))
    t2 = np.where(a[:, None], np.column_stack([lo1, up1, up]), np.column_stack([lo, up1, up]))
    return np.vstack([t1, t2])
