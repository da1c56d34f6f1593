"""Measures of meshes and morphs: area, volume and curvature (libigl and pymeshlab both),
accuracy against a known surface, angles and creases, the whole-mesh report, and the seven
measures of the b-morph paper's section 5."""

from .accuracy import band_floor, surface_distance
from .angles import angle_figures, crease_angles, crease_figures, dihedral_angles, plane_section
from .geometry import (BACKENDS, area_igl, area_meshlab, gaussian_curvature_igl, gaussian_curvature_meshlab,
                       max_sq_mean_curvature, mean_curvature_igl, mean_curvature_meshlab,
                       mean_sq_mean_curvature, surface_area, vertex_areas, volume_meshlab)
from .report import mesh_report

__all__ = ["band_floor", "surface_distance", "angle_figures", "crease_angles", "crease_figures",
           "plane_section",
           "dihedral_angles", "BACKENDS", "area_igl", "area_meshlab", "gaussian_curvature_igl",
           "gaussian_curvature_meshlab", "max_sq_mean_curvature", "mean_curvature_igl",
           "mean_curvature_meshlab", "mean_sq_mean_curvature", "surface_area", "vertex_areas",
           "volume_meshlab", "mesh_report"]
