"""Crease benchmark: how much the lofted surfaces bend at the slices, on every shipped shape.

For each shipped synthetic stack (``data_synthetic/truth.json``) and each loft method, the
surface is lofted (:func:`slicerecon.surface.loft.loft_stack`, default options) and its dihedral
angles measured (:func:`slicerecon.measure.angles.crease_figures`).  Three figures per surface:

``crease``
    The mean dihedral angle across the edges that lie on a slice plane (the contours' own
    edges) over the mean across all other edges: the figure of the target (at most 1.5 on
    the sphere and the tilted ellipsoid at 4 mm slices).
``vs rows``
    The same numerator over the mean across the other horizontal edges (the in-between rows
    of the slabs): it compares like with like, since an edge's dihedral angle scales with
    the width of the triangles across it and the rows and the contours run the same way.
``rows / others``
    Other horizontal edges over the non-horizontal ones: what the triangulation alone
    gives (a surface with no crease at all has ``crease`` close to this).
``worst slice``
    The largest, over the slices, of the mean dihedral angle across a slice's edges over
    the mean across the nearest rows of horizontal edges just below and above it: the
    crease where it is, with the rest of the surface out of the comparison (1 or less:
    the slice bends no more than its neighbourhood).

Two reference rows loft exact contours (no pixels, no smoothing): circles of a sphere of
radius 20 mm at 4 mm slices, and the sections of the tilted ellipsoid's true surface at
the slices of ``ellipsoid_dz4.tif``, so that what the data add can be told from what the
method and the shape do.

    python pipelines/bench_crease.py            # writes docs/crease.md

This is a benchmark, not a test: nothing here asserts (``tests/test_loft.py`` holds the
target on the sphere and the tilted ellipsoid, and the per-slice bound on both).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slicerecon.contours.slices import Contour, StackContours, stack_contours  # noqa: E402
from slicerecon.contours.curves import signed_area  # noqa: E402
from slicerecon.surface.loft import loft_stack  # noqa: E402
from slicerecon.surface.loft.sampling import _sample_spacing  # noqa: E402
from slicerecon.mesh.checks import check_mesh
from slicerecon.measure.angles import crease_figures  # noqa: E402
from slicerecon.io.volume import read_volume  # noqa: E402

from _bench import git_revision, machine_line  # noqa: E402  (pipelines/, the script's folder)

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "data_synthetic"
LOFTS = ("circular", "parabolic", "linear", "li")
TARGET = 1.5
TARGET_STACKS = ("sphere_dz4.tif", "ellipsoid_dz4.tif")


def sphere_circles(radius=20.0, dz=4.0, h=1.0) -> StackContours:
    zs = np.arange(-radius + dz / 2, radius, dz)
    slices = []
    for z in zs:
        r = np.sqrt(radius**2 - z**2)
        n = max(12, int(round(2 * np.pi * r / h)))
        t = 2 * np.pi * np.arange(n) / n
        P = np.column_stack([r * np.cos(t), r * np.sin(t)])
        slices.append([Contour(P, 0, -1, signed_area(P))])
    return StackContours(1, zs, slices, (dz, h, h))


def ellipsoid_sections(file="ellipsoid_dz4.tif") -> StackContours:
    """The true surface of a shipped shape cut at its stack's slices, resampled at the
    pixel contours' sample spacing: one exact contour per slice (outer loops only)."""
    import trimesh

    from slicerecon.contours.curves import resample
    from slicerecon.data.shapes import make_shape

    entry = next(e for e in json.loads((SYNTHETIC / "truth.json").read_text())["stacks"]
                 if e["file"] == file)
    pixel = stack_contours(read_volume(SYNTHETIC / file), 1)
    h = _sample_spacing(pixel)  # the loft's own sample spacing of the pixel contours
    truth = trimesh.Trimesh(*make_shape(entry["shape"], **entry["params"]).truth_mesh())
    zs = np.asarray(pixel.z)[pixel.nonempty()]
    slices = []
    for z in zs:
        P = truth.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0]).discrete[0][:, :2]
        P = P[:-1] if np.allclose(P[0], P[-1]) else P
        P = P if signed_area(P) > 0 else P[::-1]
        P = resample(P, spacing=h, closed=True)
        slices.append([Contour(P, 0, -1, signed_area(P))])
    return StackContours(1, zs, slices, pixel.spacing)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", nargs="+", default=list(LOFTS))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "crease.md")
    args = ap.parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything
    truth = json.loads((SYNTHETIC / "truth.json").read_text())["stacks"]
    cases = [("exact circles of a sphere, r 20, dz 4 (reference)", "circles", 1),
             ("exact sections of the tilted ellipsoid, dz 4 (reference)", "sections", 1)]
    for entry in truth:
        for label in entry["labels"]:
            cases.append((f"{entry['file']} label {label}", entry["file"], int(label)))
    rows = []
    t0 = time.perf_counter()
    for name, file, label in cases:
        if file == "circles":
            stack = sphere_circles()
        elif file == "sections":
            stack = ellipsoid_sections()
        else:
            stack = stack_contours(read_volume(SYNTHETIC / file), label)
        z = np.asarray(stack.z)[stack.nonempty()]
        for m in args.methods:
            V, F, summary = loft_stack(stack, method=m)
            d = crease_figures(V, F, z)
            c, vr, ro, ws = d["crease"], d["vs_rows"], d["rows_over_others"], d["worst_slice"]
            ok = check_mesh(V, F, self_intersections=False).ok
            rows.append({"case": name, "file": file, "method": m, "crease": c, "vs_rows": vr,
                         "rows_over_others": ro, "worst_slice": ws, "treatments": summary.line(), "closed": ok})
            print(f"{name:45s} {m:9s} crease {c:5.2f}  vs rows {vr:5.2f}  rows/others {ro:5.2f}  worst slice {ws:5.2f}  "
                  f"{summary.line()}", flush=True)
    total = time.perf_counter() - t0
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = ["# Creases at the slices", "",
             "Written by `pipelines/bench_crease.py`; do not edit by hand.", "",
             "    python pipelines/bench_crease.py", "",
             f"Code: git {git_revision()}. Date: {date}. {machine_line()}. "
             f"Run time {total:.0f} s.", "",
             "Figures (see the script's notes): **crease** = mean dihedral angle across the edges on "
             "slice planes / mean across all other edges (the target: at most "
             f"{TARGET} on the sphere and the tilted ellipsoid at 4 mm); **vs rows** = the same over "
             "the other horizontal edges (the slabs' rows); **rows / others** = those rows over the "
             "non-horizontal edges, what the triangulation alone gives; **worst slice** = the largest, "
             "over the slices, of a slice's mean dihedral angle over that of the rows just below "
             "and above it (the crease where it is).", ""]
    for t in TARGET_STACKS:
        for r in rows:
            if r["file"] == t and r["method"] == "circular":
                met = "meets" if r["crease"] <= TARGET else "misses"
                lines.append(f"- **{t}, circular: crease {r['crease']:.2f}** ({met} the target {TARGET}).")
    lines += ["", "| case | method | crease | vs rows | rows / others | worst slice | treatments |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['method']} | {r['crease']:.2f} | {r['vs_rows']:.2f} | "
                     f"{r['rows_over_others']:.2f} | {r['worst_slice']:.2f} | {r['treatments']} |")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
