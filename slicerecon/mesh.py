"""The `Mesh` every reconstruction method returns, and plain functions on ``(V, F)``.

A mesh is ``V`` ``(n, 3)`` float (mm) and ``F`` ``(m, 3)`` int, faces counter-clockwise seen
from outside (outward normals, positive signed volume).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SliceReconError

__all__ = ["Mesh", "as_mesh_arrays", "signed_volume", "flip_faces", "merge_meshes"]


def as_mesh_arrays(vertices, faces, *, name: str = "mesh"):
    """Validate ``(V, F)`` and return them as float64 ``(n, 3)`` and intp ``(m, 3)`` arrays."""
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3:
        raise SliceReconError(f"{name} vertices must be (n, 3) float; got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise SliceReconError(f"{name} faces must be (m, 3) int; got {F.shape}")
    if F.size and not np.issubdtype(F.dtype, np.integer):
        raise SliceReconError(f"{name} faces must be integers; got {F.dtype}")
    F = F.astype(np.intp, copy=False)
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise SliceReconError(f"{name} faces index vertices outside 0..{len(V) - 1}")
    if not np.all(np.isfinite(V)):
        raise SliceReconError(f"{name} vertices hold NaN or infinite values")
    return np.ascontiguousarray(V), np.ascontiguousarray(F)


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Signed volume by the divergence theorem; positive for an outward-oriented closed mesh.

    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> round(signed_volume(V, F), 12)
    0.166666666667
    """
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def flip_faces(F: np.ndarray) -> np.ndarray:
    """Reverse the winding of every face."""
    return np.ascontiguousarray(F[:, ::-1])


def merge_meshes(meshes):
    """Concatenate ``(V, F)`` pairs into one ``(V, F)`` (no vertex welding)."""
    Vs, Fs, off = [], [], 0
    for V, F in meshes:
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    if not Vs:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.intp)
    return np.vstack(Vs), np.vstack(Fs)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle surface in millimetres, with what made it.

    Attributes
    ----------
    vertices : (n, 3) float
        Positions in mm, ``(x, y, z)``, in the physical frame of the input.
    faces : (m, 3) int
        Counter-clockwise seen from outside.
    info : dict
        What made it: method, label, options, timings, notes (JSON-serialisable values).
    """

    vertices: np.ndarray
    faces: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def volume(self) -> float:
        """Signed volume, mm^3."""
        return signed_volume(self.vertices, self.faces)
