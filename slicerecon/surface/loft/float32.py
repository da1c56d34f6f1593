"""The surface as a float32 file holds it (PLY and STL): the vertices rounded, and the faces
thin enough that rounding can change their verdicts, which the check tests again."""

from __future__ import annotations

import numpy as np


def _as_written(V) -> np.ndarray:
    """The vertices as a float32 mesh file holds them (PLY and STL), back in float64."""
    return np.asarray(V, dtype=np.float32).astype(np.float64)


class PhysicalFloat32:
    """The frame's vertices as a PLY or STL file holds them: moved into the input's
    physical frame (``V @ direction.T``, as :meth:`slicerecon.io.labelmap.Volume.to_physical`
    and :func:`slicerecon.reconstruct.reconstruct` move them) and rounded to float32.  The
    rounding there is not the rounding in the frame: a surface sound in the frame's float32
    crossed itself in the file on an oblique stack (``primitives_oblique``, 633 faces)."""

    def __init__(self, direction):
        self.direction = np.array(direction, dtype=np.float64)

    def __call__(self, V) -> np.ndarray:
        P = np.asarray(V, dtype=np.float64) @ self.direction.T
        return P.astype(np.float32).astype(np.float64)

    def faces(self, F) -> np.ndarray:
        """The faces as written: their winding reversed where the direction is a reflection
        (``det < 0``), as :func:`slicerecon.reconstruct.reconstruct` reverses it."""
        F = np.asarray(F)
        return F[:, ::-1] if np.linalg.det(self.direction) < 0 else F


#: Faces thinner than this many float32 steps (at the mesh's largest coordinate) are checked
#: again as written; rounding moves a vertex by half a step along each axis at most.
_FLOAT32_RISK_STEPS = 10.0


def _risky_in_float32(V, F) -> np.ndarray:
    """``(m,)`` bool: the faces at a vertex of a face whose height (twice its area over its
    longest edge) is under ``_FLOAT32_RISK_STEPS`` float32 steps, the only faces whose
    verdicts rounding to float32 can change (a face that thin can flip or flatten, and
    then cross or coincide with its neighbours)."""
    from ...mesh.geometry import _cross_rows, _row_norm

    V = np.asarray(V, dtype=np.float64)
    step = float(np.spacing(np.float32(np.abs(V).max())))
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    u, w = b - a, c - a
    longest = np.maximum(np.maximum(_row_norm(u), _row_norm(c - b)), _row_norm(w))
    # twice the area against the longest edge times the steps
    thin = _row_norm(_cross_rows(u, w)) <= _FLOAT32_RISK_STEPS * step * longest
    if not thin.any():
        return thin
    at = np.zeros(len(V), dtype=bool)
    at[F[thin]] = True
    return at[F].any(axis=1)
