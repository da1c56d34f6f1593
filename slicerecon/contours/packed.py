"""The loops of one slice packed end to end in one array, so that work across loops (areas,
smoothing, crossing tests) is vectorised rather than a loop over loops."""

from __future__ import annotations

import numpy as np


class _Packed:
    """Loops of one slice packed into one array, for vectorised work across loops.

    Attributes
    ----------
    pts : (N, 2) float ndarray
        The loops' points, loop after loop.
    sizes, start : (L,) int ndarray
        Points per loop and the index in ``pts`` of each loop's first point.
    owner : (N,) int ndarray
        The loop of each point.
    nxt : (N,) int ndarray
        Index of the next point on the same loop (the last wraps to the first).
    """

    def __init__(self, loops: list[np.ndarray]):
        self.sizes = np.array([len(l) for l in loops], dtype=np.intp)
        self.start = np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.intp)
        self.pts = np.concatenate(loops) if loops else np.empty((0, 2))
        self.owner = np.repeat(np.arange(len(loops)), self.sizes)
        idx = np.arange(len(self.pts))
        last = idx - self.start[self.owner] + 1 == self.sizes[self.owner]
        self.nxt = np.where(last, self.start[self.owner], idx + 1)

    def signed_areas(self) -> np.ndarray:
        """``(L,)`` shoelace area of each loop."""
        p, q = self.pts, self.pts[self.nxt]
        return 0.5 * np.add.reduceat(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1], self.start)


def _signed_areas(loops: list[np.ndarray]) -> np.ndarray:
    """``(L,)`` shoelace area of each loop (positive when counter-clockwise); empty for no
    loops."""
    return _Packed(loops).signed_areas() if loops else np.empty(0)
