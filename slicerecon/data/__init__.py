"""Stacks whose truth is known: analytic shapes with their exact surfaces
(:mod:`.shapes`), sampled into stacks and written to files (:mod:`.stacks`), closed meshes
sliced into stacks (:mod:`.voxelize`), and the 2D curve pairs of the paper's figures 11-13
(:mod:`.pairs`), and a seeded whole-body label map of organs, bones, vessels and glands
(:mod:`.body`)."""

from .body import BodyObject, body_label_map, first_labels
from .pairs import apple_pear, offset_circles, s_strokes
from .shapes import (
    SHAPES,
    CapsuleTree,
    Disjoint,
    Ellipsoid,
    Shape,
    Shell,
    Torus,
    Twisted,
    ellipsoid,
    ellipsoid_area,
    hollow_shell,
    make_shape,
    sphere,
    torus_lying,
    torus_standing,
    twisted_ellipsoid,
    two_objects,
    y_tube,
)
from .stacks import StackGeometry, make_stack, write_stack
from .voxelize import mesh_to_stack, winding_inside

__all__ = [
    "Shape", "Ellipsoid", "Torus", "CapsuleTree", "Shell", "Disjoint", "Twisted", "SHAPES",
    "make_shape", "sphere", "ellipsoid", "torus_lying", "torus_standing", "y_tube",
    "hollow_shell", "two_objects", "twisted_ellipsoid", "ellipsoid_area", "StackGeometry",
    "make_stack", "write_stack", "offset_circles", "s_strokes", "apple_pear", "mesh_to_stack",
    "winding_inside", "BodyObject", "body_label_map", "first_labels",
]
