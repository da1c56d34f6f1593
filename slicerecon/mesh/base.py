"""The `Mesh` every reconstruction method returns, and plain functions on ``(V, F)``.

A mesh is ``V`` ``(n, 3)`` float (mm) and ``F`` ``(m, 3)`` int, faces counter-clockwise seen
from outside (outward normals, positive signed volume).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MeshError

__all__ = ["Mesh", "as_mesh_arrays", "signed_volume", "flip_faces", "merge_meshes", "polydata",
           "polydata_arrays"]


#: The two wordings of the validation messages of :func:`as_mesh_arrays`: ``"vertices, faces"``
#: (mesh files and scenes) and ``"V, F"`` (the measures of :mod:`slicerecon.measure`).
_MESSAGES = {
    "vertices, faces": {
        "v_ndim": "{name} vertices must be (n, 3) float; got {shape}",
        "v_shape": "{name} vertices must be (n, 3) float; got {shape}",
        "v_dtype": "{name} vertices must be (n, 3) float; got dtype {dtype}",
        "v_finite": "{name} vertices hold NaN or infinite values",
        "f_ndim": "{name} faces must be (m, 3) int; got {shape}",
        "f_shape": "{name} faces must be (m, 3) int; got {shape}",
        "f_few": "{name} faces must hold at least {min_faces} face(s); got {shape}",
        "f_dtype": "{name} faces must be integers; got {dtype}",
        "f_range": "{name} faces index vertices outside 0..{last}",
    },
    "V, F": {
        "v_ndim": "{name} V must be (n, 3) float; got an array with {ndim} dimension(s)",
        "v_shape": "{name} V must be (n, 3) float; got {shape}",
        "v_dtype": "{name} V must be (n, 3) float; got dtype {dtype}",
        "v_finite": "{name} V holds NaN or infinite values",
        "f_ndim": "{name} F must be (m, 3) int; got an array with {ndim} dimension(s)",
        "f_shape": "{name} F must be (m, 3) int; got {shape}",
        "f_few": "{name} F must hold at least one face; got {shape}",
        "f_dtype": "{name} F must be (m, 3) int; got dtype {dtype}",
        "f_range": "{name} F indices must lie in [0, {n}) for {n} vertices; got range [{lo}, {hi}]",
    },
}


def as_mesh_arrays(vertices, faces, *, name: str = "mesh", min_faces: int = 0,
                   float_faces: bool = False, wording: str = "vertices, faces"):
    """Validate a mesh and return it as C-contiguous ``float64`` / ``int64`` arrays.

    The one validation of a ``(V, F)`` pair in slicerecon; :func:`slicerecon.mesh.geometry.as_mesh`
    is this function with ``min_faces=1, float_faces=True, wording="V, F"``.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
        Vertex positions (mm), finite.
    faces : (m, 3) array_like of int
        Triangles as indices into ``vertices``, each in ``[0, n)``.
    name : str
        Name of the mesh in error messages.
    min_faces : int
        Fewest faces accepted (0 accepts an empty ``(0, 3)`` face array).
    float_faces : bool
        Accept a float ``faces`` array whose values are all integers.
    wording : {"vertices, faces", "V, F"}
        What the error messages call the two arrays (and their phrasing).

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray

    Raises
    ------
    MeshError
        If ``vertices`` is not ``(n, 3)``, numeric and finite, if ``faces`` is not ``(m, 3)``
        integer-valued with ``m >= min_faces``, or if an index of ``faces`` is outside
        ``[0, n)``.

    Examples
    --------
    >>> V, F = as_mesh_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> V.dtype, F.dtype, F.shape
    (dtype('float64'), dtype('int64'), (1, 3))
    >>> as_mesh_arrays([[0, 0, 0]], [[0, 1, 2]])
    Traceback (most recent call last):
    ...
    slicerecon.errors.MeshError: mesh faces index vertices outside 0..0
    >>> as_mesh_arrays([["a", "b", "c"]], [[0, 0, 0]], name="scan.ply")
    Traceback (most recent call last):
    ...
    slicerecon.errors.MeshError: scan.ply vertices must be (n, 3) float; got dtype <U1
    """
    msg = _MESSAGES[wording]

    def fail(key, **kw):
        return MeshError(msg[key].format(name=name, **kw))

    V = np.asarray(vertices)
    if V.ndim != 2:
        raise fail("v_ndim", ndim=V.ndim, shape=V.shape)
    if V.shape[1] != 3:
        raise fail("v_shape", shape=V.shape)
    try:
        V = np.ascontiguousarray(V, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise fail("v_dtype", dtype=V.dtype) from exc
    if not np.all(np.isfinite(V)):
        raise fail("v_finite")
    F = np.asarray(faces)
    if F.ndim != 2:
        raise fail("f_ndim", ndim=F.ndim, shape=F.shape)
    if F.shape[1] != 3:
        raise fail("f_shape", shape=F.shape)
    if F.shape[0] < min_faces:
        raise fail("f_few", min_faces=min_faces, shape=F.shape)
    if F.size and not np.issubdtype(F.dtype, np.integer):
        if not (float_faces and np.issubdtype(F.dtype, np.floating) and np.all(F == np.round(F))):
            raise fail("f_dtype", dtype=F.dtype)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if F.size:
        lo, hi = int(F.min()), int(F.max())
        if lo < 0 or hi >= len(V):
            raise fail("f_range", n=len(V), last=len(V) - 1, lo=lo, hi=hi)
    return V, F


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


def polydata(vertices, faces):
    """A ``pyvista.PolyData`` of a triangle mesh: vertices ``(n, 3)`` float64, faces ``(m, 3)``.

    The inverse of :func:`polydata_arrays`; faces keep their order and winding.

    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> poly = polydata(V, np.array([[0, 1, 2]]))
    >>> poly.n_points, poly.n_cells
    (3, 1)
    """
    import pyvista as pv

    return pv.PolyData.from_regular_faces(np.asarray(vertices, dtype=np.float64),
                                          np.asarray(faces, dtype=np.int64))


def polydata_arrays(poly):
    """``(V, F)`` of a ``pyvista.PolyData`` of triangles: ``(n, 3)`` float64, ``(m, 3)`` int.

    Triangulate a PolyData with other polygons first (``poly.triangulate()``).
    """
    return (np.asarray(poly.points, dtype=float),
            np.asarray(poly.faces).reshape(-1, 4)[:, 1:])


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
