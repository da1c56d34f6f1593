"""Stacks whose truth is known: analytic shapes sampled on voxel grids with their exact
surfaces (:mod:`.synthetic`), and closed meshes sliced into stacks (:mod:`.voxelize`)."""

from .synthetic import SHAPES, make_shape, make_stack
from .voxelize import mesh_to_stack

__all__ = ["SHAPES", "make_shape", "make_stack", "mesh_to_stack"]
