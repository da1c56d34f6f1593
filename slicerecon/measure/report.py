"""One mesh measured whole: checks, area, volume, curvature, angles and, given a truth,
accuracy (``slicerecon measure``, ``slicerecon compare``).
"""

from __future__ import annotations

from ..errors import MeshError
from .accuracy import surface_distance
from .angles import angle_figures, dihedral_angles
from .geometry import area_igl, area_meshlab, max_sq_mean_curvature, mean_sq_mean_curvature, volume_meshlab
from ..mesh.checks import check_mesh
from ..mesh.geometry import as_mesh, volume

__all__ = ['mesh_report']


def mesh_report(V, F, *, truth=None, self_intersections: bool = True, density: float = 4.0,
                seed: int = 0) -> dict:
    """Every measure of one mesh in one JSON-serialisable dict.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    truth : tuple of ((n', 3) float, (m', 3) int), optional
        A ground-truth mesh ``(V_true, F_true)``; adds ``"accuracy"`` from
        :func:`surface_distance`.
    self_intersections : bool
        Passed to :func:`check_mesh`.
    density, seed
        Passed to :func:`surface_distance`.

    Returns
    -------
    dict
        ``"check"``: :meth:`MeshCheck.as_dict` and ``"problems"``; ``"area"`` (libigl) and
        ``"area_meshlab"`` (pymeshlab), mm^2; ``"volume"`` (the divergence theorem in numpy:
        libigl has no surface volume) and ``"volume_meshlab"`` (mm^3, ``None`` when the
        mesh is not watertight); ``"mean_sq_mean_curvature"`` and
        ``"max_sq_mean_curvature"`` (1/mm^2) with libigl and with pymeshlab
        (``"..._meshlab"``); ``"dihedral_max"`` (radians, largest bending angle);
        ``"angle_min"`` and ``"angle_max"`` (degrees, the least and largest corner angle
        of the faces, :func:`corner_angles`, faces with coincident corners left out) and
        ``"n_sliver_faces"`` (faces with a corner over ``SLIVER_DEG`` = 170 degrees), as
        :func:`angle_figures`;
        ``"accuracy"`` when ``truth`` is given.  Values are plain Python ``float``, ``int``,
        ``bool``, ``str``, ``list`` or ``None``.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> r = mesh_report(V, F)
    >>> r["check"]["ok"], round(r["volume"], 6), round(r["volume_meshlab"], 6)
    (True, 0.166667, 0.166667)
    """
    V, F = as_mesh(V, F)
    chk = check_mesh(V, F, self_intersections=self_intersections)
    out: dict = {"check": chk.as_dict(), "problems": chk.problems()}
    out["area"] = area_igl(V, F)
    out["area_meshlab"] = area_meshlab(V, F)
    out["volume"] = volume(V, F)
    try:
        out["volume_meshlab"] = volume_meshlab(V, F)
    except MeshError:
        out["volume_meshlab"] = None
    for b, suffix in (("igl", ""), ("meshlab", "_meshlab")):
        out["mean_sq_mean_curvature" + suffix] = mean_sq_mean_curvature(V, F, backend=b)
        out["max_sq_mean_curvature" + suffix] = max_sq_mean_curvature(V, F, backend=b)
    _, ang = dihedral_angles(V, F)
    out["dihedral_max"] = float(ang.max()) if ang.size else None
    out.update(angle_figures(V, F))
    if truth is not None:
        try:
            V_true, F_true = truth
        except (TypeError, ValueError) as exc:
            raise MeshError("truth must be a pair (V_true, F_true)") from exc
        out["accuracy"] = surface_distance(V, F, V_true, F_true, density=density, seed=seed)
    return out
