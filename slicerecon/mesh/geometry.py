"""Elementary geometry of triangle meshes ``(V, F)``: validation, face areas, area, volume, corner angles.

``V`` is ``(n, 3)`` float mm, ``F`` ``(m, 3)`` int, each face counter-clockwise seen from
outside.  Plain numpy (libigl for the corner angles); the checks (:mod:`slicerecon.mesh.checks`)
and the measures (:mod:`slicerecon.measure`) build on these.
"""

from __future__ import annotations

import numpy as np
from ..errors import MeshError
from .base import as_mesh_arrays

__all__ = ['as_mesh', 'face_areas', 'area', 'volume', 'corner_angles']


def as_mesh(V, F, *, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Validate and return a mesh as C-contiguous ``float64`` / ``int64`` arrays.

    :func:`slicerecon.mesh.base.as_mesh_arrays` with at least one face, integral float faces
    accepted, and the arrays called ``V`` and ``F`` in messages.

    Parameters
    ----------
    V : (n, 3) array_like of float
        Vertex positions (mm).
    F : (m, 3) array_like of int
        Triangles as indices into ``V``; at least one.
    name : str
        Name of the mesh in error messages (the arrays are called ``{name} V`` and
        ``{name} F``).

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray

    Raises
    ------
    MeshError
        If ``V`` is not ``(n, 3)`` and finite, if ``F`` is not ``(m, 3)`` integer-valued with
        ``m >= 1``, or if an index of ``F`` is outside ``[0, n)``.

    Examples
    --------
    >>> V, F = as_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> V.dtype, F.dtype, F.shape
    (dtype('float64'), dtype('int64'), (1, 3))
    """
    return as_mesh_arrays(V, F, name=name, min_faces=1, float_faces=True, wording="V, F")


def _face_cross(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    a = V[F[:, 0]]
    return np.cross(V[F[:, 1]] - a, V[F[:, 2]] - a)


def face_areas(V, F) -> np.ndarray:
    """Area of each triangle, ``(m,)`` float, mm^2.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Examples
    --------
    >>> face_areas([[0, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    array([1.])
    """
    V, F = as_mesh(V, F)
    return 0.5 * np.linalg.norm(_face_cross(V, F), axis=1)


def area(V, F) -> float:
    """Total surface area, mm^2: the sum of the triangle areas (computed in numpy).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Returns
    -------
    float
        ``sum_f |(b - a) x (c - a)| / 2``.

    See Also
    --------
    area_meshlab : the same figure from pymeshlab, as an independent check.

    Examples
    --------
    >>> area([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    2.3660254037844384
    """
    return float(face_areas(V, F).sum())


def volume(V, F) -> float:
    """Signed enclosed volume, mm^3, by the divergence theorem.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.

    Returns
    -------
    float
        ``sum_f a . (b x c) / 6`` with the vertices taken about their centroid: positive
        for a closed mesh with outward normals, negative when every face is turned inward.
        For a closed mesh the origin does not matter; for an open one the figure is the
        cone volume from the vertex centroid (0 for a flat patch).

    Examples
    --------
    >>> volume([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    0.16666666666666666
    """
    V, F = as_mesh(V, F)
    # Shift to the centroid first: the same value for a closed mesh, less cancellation.
    V = V - V.mean(axis=0)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _row_norm(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` for a last axis of 3, bit for bit (the squares summed
    left to right), without the strided reduction; raveled."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2).ravel()


def _cross_rows(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``np.cross(u, w)`` of two ``(m, 3)`` arrays, by components (``np.cross`` copies its
    operands, which costs more than the products on a mesh of millions of faces)."""
    return np.column_stack([u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1],
                            u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2],
                            u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]])


def _as_points(points, name: str) -> np.ndarray:
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2:
        raise MeshError(f"{name} must be (k, 3) float; got an array with {P.ndim} dimension(s)")
    if P.shape[1] != 3:
        raise MeshError(f"{name} must be (k, 3) float; got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise MeshError(f"{name} holds NaN or infinite values")
    return np.ascontiguousarray(P)


#: A triangle with a corner over this many degrees is counted as a sliver by
#: :func:`mesh_report` (its third corner lies nearly on the opposite edge).
SLIVER_DEG = 170.0


def corner_angles(V, F) -> np.ndarray:
    """The three corner angles of each triangle, degrees, ``(m, 3)``: column ``k`` at
    corner ``F[:, k]``; libigl's ``internal_angles``.  Each row sums to 180; a face with a
    repeated or coincident corner gives NaN.

    >>> corner_angles([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).round(6).tolist()
    [[90.0, 45.0, 45.0]]
    """
    import igl

    V, F = as_mesh(V, F)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.degrees(igl.internal_angles(np.ascontiguousarray(V, dtype=np.float64),
                                              np.ascontiguousarray(F, dtype=np.int64)))
