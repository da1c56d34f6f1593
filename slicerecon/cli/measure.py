"""``slicerecon measure MESH [--truth MESH] [--json]``: the checks and measures of one mesh.

:func:`slicerecon.measure.report.mesh_report` as text (:func:`measure_text`) or as one JSON
object.  Units: mm, mm^2, mm^3, 1/mm^2.
"""

from __future__ import annotations

import argparse

from ..errors import SliceReconError
from .common import EXIT_OK, print_error
from .report import jsonable

__all__ = ["add_parser", "run", "measure_text"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``measure`` subparser to an ``argparse`` subparsers object and return it."""
    p = subparsers.add_parser(
        "measure", prog="slicerecon measure", help="checks and measures of one mesh",
        description="Print the checks (watertight, manifold, oriented, self-intersections, "
                    "Euler number) and measures (area, volume, mean and max squared mean "
                    "curvature with libigl and pymeshlab, triangle corner angles) of a mesh, "
                    "and with --truth its accuracy (mean symmetric distance, HD95, Hausdorff, "
                    "volume error).")
    p.add_argument("mesh", metavar="MESH",
                   help="mesh file (.ply .stl .obj .off .vtp .vtk), or a .vtm scene: each "
                        "block measured")
    p.add_argument("--truth", default=None, metavar="MESH", help="ground-truth mesh, same frame")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``slicerecon measure``; return the exit code (0 ok, 2 bad input).

    A ``.vtm`` scene (``slicerecon INPUT -o scene.vtm --all-labels``) is measured block by
    block, each report headed by its label (and name); ``--truth`` is for one mesh.
    """
    import json
    from pathlib import Path

    from ..io.meshes import read_mesh
    from ..measure.report import mesh_report

    try:
        if Path(args.mesh).suffix.lower() == ".vtm":
            return _run_scene(args)
        V, F = read_mesh(args.mesh)
        truth = read_mesh(args.truth) if args.truth is not None else None
        rep = jsonable(mesh_report(V, F, truth=truth))
    except SliceReconError as exc:
        return print_error(exc)
    rep = {"mesh": str(args.mesh), **rep}
    print(json.dumps(rep, indent=2) if args.json else measure_text(rep))
    return EXIT_OK


def _run_scene(args) -> int:
    """Each block of a ``.vtm`` scene measured as one mesh (:func:`measure_text` each, or
    one JSON object with a report per block)."""
    import json

    from ..io.scene import read_scene
    from ..measure.report import mesh_report

    meshes = read_scene(args.mesh)
    if args.truth is not None:
        raise SliceReconError(f"{args.mesh}: --truth scores one mesh; this scene holds "
                              f"{len(meshes)} (measure a block's own file against it)")
    reps = []
    for m in meshes:
        name = m.info.get("label_name")
        head = f"{args.mesh} label {m.info['label']}" + (f" ({name})" if name else "")
        reps.append({"mesh": head, "label": m.info["label"], "label_name": name,
                     **jsonable(mesh_report(m.vertices, m.faces))})
    if args.json:
        print(json.dumps({"scene": str(args.mesh), "blocks": reps}, indent=2))
    else:
        print("\n".join(measure_text(r) for r in reps))
    return EXIT_OK


def measure_text(rep: dict) -> str:
    """The lines ``slicerecon measure`` prints for a report of
    :func:`slicerecon.measure.report.mesh_report` (made plain by
    :func:`slicerecon.cli.report.jsonable`, with ``"mesh"`` its file)."""
    from .report import format_value as f

    c = rep["check"]
    lines = [
        f"{rep['mesh']}: {c['n_vertices']} vertices, {c['n_faces']} faces, "
        f"{c['n_components']} component(s)",
        f"  area            {f(rep['area'])} mm^2 (libigl), {f(rep['area_meshlab'])} mm^2 (pymeshlab)",
        f"  volume          {f(rep['volume'])} mm^3 (numpy), {f(rep['volume_meshlab'])} mm^3 (pymeshlab)",
        f"  mean H^2        {f(rep['mean_sq_mean_curvature'])} 1/mm^2 (libigl), "
        f"{f(rep['mean_sq_mean_curvature_meshlab'])} 1/mm^2 (pymeshlab)",
        f"  max H^2         {f(rep['max_sq_mean_curvature'])} 1/mm^2 (libigl), "
        f"{f(rep['max_sq_mean_curvature_meshlab'])} 1/mm^2 (pymeshlab)",
        f"  Euler number    {c['euler_characteristic']}, genus {f(c['genus'])}",
        f"  watertight      {f(c['watertight'])}",
        f"  manifold        {f(c['edge_manifold'] and c['vertex_manifold'])} (edges "
        f"{f(c['edge_manifold'])}, vertices "
        f"{f(c['vertex_manifold'])})",
        f"  oriented        {f(c['oriented'])}, outward {f(c['outward'])}",
        f"  self-intersections {f(c['n_self_intersecting_faces'])} face(s)",
        f"  degenerate      {c['n_degenerate_faces']} face(s), {c['n_duplicate_faces']} duplicate(s), "
        f"{c['n_unreferenced_vertices']} unreferenced vertex(es)",
    ]
    if rep.get("angle_max") is not None:
        from ..mesh.geometry import SLIVER_DEG

        lines.append(f"  triangles       corner angles {rep['angle_min']:.1f} to "
                     f"{rep['angle_max']:.1f} deg, {rep['n_sliver_faces']} face(s) with one "
                     f"over {SLIVER_DEG:g} deg")
    lines.append("  verdict         " + ("passes every check" if c["ok"] else "; ".join(rep["problems"])))
    if "accuracy" in rep:
        lines += _accuracy_lines(rep["accuracy"])
    return "\n".join(lines)


def _accuracy_lines(a: dict) -> list[str]:
    from .report import format_value as f

    return [
        "  accuracy against the truth (both directions, "
        f"{f(a['density_used'])} and {f(a['density_used_true'])} samples/mm^2):",
        f"    mean symmetric distance {f(a['mean'])} mm",
        f"    HD95                    {f(a['hd95'])} mm",
        f"    Hausdorff               {f(a['hausdorff'])} mm",
        f"    volume error            {f(a['volume_error'])} mm^3 "
        f"({f(None if a['rel_volume_error'] is None else 100 * a['rel_volume_error'])} %)",
    ]
