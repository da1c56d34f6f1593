"""The ``li``, ``cp``, ``ci``, ``lb`` and ``hp`` treatments: a ``1-1`` slab swept by a
baseline morph of section 2, its in-between curves stacked linearly in z."""

from __future__ import annotations

import numpy as np

from ...contours.curves import signed_area
from .errors import _FallbackError
from .rows import _rows_mesh, _same_pair_tol
from .strips import loop_params, project_params


def _baseline_slab_mesh(builder, method, P, Q, ids_lo, ids_up, z0, z1, frames):
    """A slab swept by a baseline morph (section 2): its in-between curves stacked linearly in z.

    The morph's curve at time ``t`` is placed at height ``z0 + t (z1 - z0)`` ("the surface
    created by linearly interpolating the morph curves along the z-axis"), at the same
    ``frames - 1`` inner rows as a b-morph slab; the morph's pairs are joined to the
    contours' own vertices by zipper strips at their arc-length positions on each contour.
    Not C1 across slices: the baselines have no speed to match.

    Raises
    ------
    _FallbackError
        The morph fails on this pair (the caller lofts it shape-based instead).
    """
    from ...errors import SliceReconError
    from ...morph.morphs import correspond

    try:
        mo = correspond(P, Q, method=method, closed=True)
    except (SliceReconError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise _FallbackError(f"{method} morph failed ({exc})") from None
    u = np.arange(1, frames) / frames
    xy = np.asarray(mo.trajectory(u), dtype=float)             # (frames-1, k, 2)
    if not np.all(np.isfinite(xy)) or xy.shape[1] < 3:
        raise _FallbackError(f"{method} morph gave no usable in-between curves")
    # the morph may have turned both curves to run counter-clockwise: follow the contours'
    # own order
    pts_p, pts_q = mo.p, mo.q
    if np.sign(signed_area(mo.P)) != np.sign(signed_area(P)):
        xy, pts_p, pts_q = xy[:, ::-1], pts_p[::-1], pts_q[::-1]
    # pairs that repeat their neighbour at both ends give zero-area triangles: keep one
    tol = _same_pair_tol(P, Q, z0, z1)
    same = np.all(np.linalg.norm(xy - np.roll(xy, 1, axis=1), axis=2) <= tol, axis=0)
    keep = ~same
    if not keep.any():
        keep[0] = True
    _rows_mesh(builder, [(xy[:, keep], z0 + u * (z1 - z0), project_params(pts_p[keep], P),
                          project_params(pts_q[keep], Q))],
               ids_lo, loop_params(P), ids_up, loop_params(Q), tol=tol)
