"""Triangle meshes ``(V, F)``: the :class:`Mesh` every method returns, its elementary
geometry and the checks of the contract every output keeps (closed, 2-manifold, outward,
free of self-intersections and of degenerate faces)."""

from .base import Mesh, as_mesh_arrays, flip_faces, merge_meshes, signed_volume
from .checks import MeshCheck, check_mesh, points_on_mesh, problem_faces, self_intersecting_faces
from .geometry import SLIVER_DEG, area, as_mesh, corner_angles, face_areas, volume

__all__ = ["Mesh", "as_mesh_arrays", "flip_faces", "merge_meshes", "signed_volume",
           "MeshCheck", "check_mesh", "points_on_mesh", "problem_faces",
           "self_intersecting_faces", "SLIVER_DEG", "area", "as_mesh", "corner_angles",
           "face_areas", "volume"]
