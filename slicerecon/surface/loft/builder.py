"""The mesh a loft builds piece by piece: :class:`MeshBuilder` holds the vertices and
faces, the piece each face belongs to, and the marks that let a piece be rolled back,
recorded and replayed."""

from __future__ import annotations

import numpy as np

__all__ = ["MeshBuilder"]


class MeshBuilder:
    """Accumulates vertices and faces; ``add`` returns the ids of the new vertices."""

    def __init__(self):
        self._V: list[np.ndarray] = []
        self._F: list[np.ndarray] = []
        self._own: list[np.ndarray] = []
        self.n = 0
        #: The piece the next faces belong to (any int; see :meth:`face_owner`).
        self.owner = -1

    def add(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        ids = np.arange(self.n, self.n + len(pts))
        self._V.append(pts)
        self.n += len(pts)
        return ids

    def faces(self, faces: np.ndarray) -> None:
        f = np.asarray(faces, dtype=np.intp).reshape(-1, 3)
        if len(f):
            self._F.append(f)
            self._own.append(np.full(len(f), self.owner, dtype=np.intp))

    def mark(self):
        """A point in the building, for :meth:`since`."""
        return self.n, len(self._V), len(self._F)

    def rollback(self, mark) -> None:
        """Drop everything added after ``mark`` (a piece made and then not wanted)."""
        n0, v0, f0 = mark
        del self._V[v0:], self._F[f0:], self._own[f0:]
        self.n = n0

    def since(self, mark):
        """What was added after ``mark``: ``(V, F)`` with the new vertices numbered from 0
        and the vertices from before ``mark`` as ``-(id + 1)``, for :meth:`replay`."""
        n0, v0, f0 = mark
        V = np.vstack(self._V[v0:]) if len(self._V) > v0 else np.zeros((0, 3))
        F = np.vstack(self._F[f0:]) if len(self._F) > f0 else np.zeros((0, 3), np.intp)
        return V, np.where(F >= n0, F - n0, -(F + 1))

    def replay(self, piece) -> None:
        """Add a piece recorded by :meth:`since` again (its old vertices must be the same ids)."""
        V, F = piece
        base = self.n
        if len(V):
            self.add(V)
        self.faces(np.where(F >= 0, F + base, -F - 1))

    def face_owner(self) -> np.ndarray:
        """``(m,)`` int: the :attr:`owner` that was set when each face of :meth:`result` was added."""
        return np.concatenate(self._own) if self._own else np.zeros(0, dtype=np.intp)

    def result(self):
        V = np.vstack(self._V) if self._V else np.zeros((0, 3))
        F = np.vstack(self._F) if self._F else np.zeros((0, 3), dtype=np.intp)
        return V, F
