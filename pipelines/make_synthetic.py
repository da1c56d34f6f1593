"""Write the shipped synthetic stacks and their ground truth (``data_synthetic/``).

Deterministic: the shapes are analytic and sampled at voxel centres, so the same arguments
give the same label arrays on every machine.  Run from the repository root::

    python pipelines/make_synthetic.py --out data_synthetic --dz 4 --dxy 1

It writes one zlib-compressed ImageJ TIFF per shape (``<shape>_dz<dz>.tif``; the shape is
moved so that voxel ``(0, 0, 0)`` sits at the physical origin, because ImageJ TIFFs carry no
origin), the two-object stack also as a label map, one gzip NRRD with a non-zero origin at
``--nrrd-dz`` mm slices, ``truth.json`` (per stack: file, shape and parameters, spacing,
origin, size, exact volume and area with their error bounds, labels, voxel counts and the
command) and ``README.md``.  ``--render DIR`` also draws each truth mesh with the slice
contours of its stack to PNG.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slicerecon import data as syn  # noqa: E402

#: (file stem, shape name, shape parameters) of the TIFF stacks.
TIFF_STACKS = [
    ("sphere", "sphere", {}),
    ("ellipsoid", "ellipsoid", {}),
    ("torus_lying", "torus_lying", {}),
    # centred between two slice planes: four annular slices at 4 mm, none on a tangent plane
    ("torus_standing", "torus_standing", {"center": [0.0, 0.0, 2.0]}),
    ("y_tube", "y_tube", {}),
    ("hollow_shell", "hollow_shell", {}),
    ("two_objects", "two_objects", {}),
    ("two_objects_labels", "two_objects", {"label_map": True}),
    ("twisted_ellipsoid", "twisted_ellipsoid", {}),
]

#: The NRRD stack: a sphere away from the origin, so the file's origin is not zero.
NRRD_STACK = ("sphere", "sphere", {"center": [10.0, -6.0, 35.0]})


def _count(mask2d) -> int:
    """4-connected components of a 2D mask."""
    from scipy import ndimage

    return int(ndimage.label(mask2d)[1])


def _holes_mask(mask2d):
    """Background pixels not 4-connected to the border (the holes of the mask)."""
    from scipy import ndimage

    return ndimage.binary_fill_holes(mask2d) & ~mask2d


def _fmt(v: float) -> str:
    return f"{v:g}"


#: Shapes whose truth surface ships beside the stack, ``<stack stem>_truth.ply``, so that
#: ``slicerecon compare STACK --truth MESH`` runs on the shipped data alone.
TRUTH_MESHES = ("ellipsoid",)


def build(out: Path, *, dz: float, dxy: float, nrrd_dz: float, command: str) -> dict:
    """Write every stack into ``out``; return the truth record (also written as truth.json)."""
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    jobs = [(f"{stem}_dz{_fmt(dz)}.tif", name, params, (dz, dxy, dxy), True)
            for stem, name, params in TIFF_STACKS]
    stem, name, params = NRRD_STACK
    jobs.append((f"{stem}_dz{_fmt(nrrd_dz)}.nrrd", name, params, (nrrd_dz, dxy, dxy), False))
    for fname, name, params, spacing, zero_origin in jobs:
        shape = syn.make_shape(name, **params)
        labels, geo = syn.make_stack(shape, spacing=spacing)
        if zero_origin:
            # move the shape by the grid origin (a multiple of the spacing) and sample again
            # with voxel (0, 0, 0) at (0, 0, 0): the TIFF's implicit origin is then the truth
            shape = shape.translated(-np.asarray(geo.origin))
            labels, geo = syn.make_stack(shape, spacing=spacing, origin=(0.0, 0.0, 0.0),
                                         size=labels.shape)
        syn.write_stack(out / fname, labels, geo.spacing, geo.origin)
        truth_mesh = None
        if name in TRUTH_MESHES and fname.endswith(".tif"):
            from slicerecon.io.meshes import write_mesh

            truth_mesh = Path(fname).stem + "_truth.ply"
            write_mesh(*shape.truth_mesh(), out / truth_mesh)
        per_label = {
            str(lab): {
                "volume_mm3": shape.volume_of(lab),
                "area_mm2": shape.area_of(lab),
                "voxels": int(np.count_nonzero(labels == lab)),
            }
            for lab in shape.labels
        }
        entries.append({
            "file": fname,
            "format": "ImageJ TIFF (zlib), no origin" if fname.endswith(".tif") else "NRRD (gzip)",
            "shape": shape.name,
            "params": shape.params,
            "spacing_zyx_mm": list(geo.spacing),
            "origin_xyz_mm": list(geo.origin),
            "size_zyx": list(geo.shape),
            "volume_mm3": shape.volume,
            "volume_error_mm3": shape.volume_error,
            "area_mm2": shape.area,
            "area_error_mm2": shape.area_error,
            "labels": per_label,
            "voxels": int(np.count_nonzero(labels)),
            "voxel_volume_mm3": geo.voxel_volume,
            "slice_components": [_count(m) for m in labels > 0],
            "slice_holes": [_count(_holes_mask(m)) for m in labels > 0],
            "recreate": ("make_stack(make_shape(shape, **params), spacing=spacing_zyx_mm, "
                         "origin=origin_xyz_mm, size=size_zyx)"),
            "command": command,
        })
        if truth_mesh:
            entries[-1]["truth_mesh"] = truth_mesh
    truth = {
        "about": ("Ground truth of the synthetic stacks. Coordinates in mm; spacing (dz, dy, dx); "
                  "origin (x, y, z) is the centre of voxel (0, 0, 0). A voxel carries a label iff "
                  "its centre is strictly inside the shape. slice_components and slice_holes "
                  "count, per slice from k = 0, the 4-connected components of the mask and of "
                  "its holes. Volumes and areas are exact "
                  "(closed forms) where the error is 0, else numerically converged within the "
                  "stated absolute error. The truth surface of each stack is "
                  "slicerecon.data.shapes.make_shape(shape, **params).truth_mesh()."),
        "command": command,
        "stacks": entries,
    }
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    (out / "README.md").write_text(_readme(truth))
    return truth


def _readme(truth: dict) -> str:
    lines = [
        "# Synthetic stacks with ground truth",
        "",
        "Made by `" + truth["command"] + "` (deterministic; `slicerecon.data`).",
        "Each voxel carries a label iff its centre lies strictly inside the analytic shape.",
        "Spacing is `(dz, dy, dx)` mm; origin `(x, y, z)` mm is the centre of voxel `(0, 0, 0)`.",
        "ImageJ TIFFs carry no origin: their shapes were moved so that the origin is zero.",
        "The exact surface for scoring is `make_shape(shape, **params).truth_mesh()` with",
        "`shape` and `params` from `truth.json`, in the same mm frame as the stack.",
        *[f"`{e['truth_mesh']}` is that surface for `{e['file']}`, shipped (binary PLY, "
          "float32, mean edge about 1 mm) for `slicerecon compare "
          f"data_synthetic/{e['file']} --truth data_synthetic/{e['truth_mesh']}`."
          for e in truth["stacks"] if e.get("truth_mesh")],
        "",
        "| file | shape | size (Z, Y, X) | spacing (dz, dy, dx) mm | origin (x, y, z) mm "
        "| labels | volume mm^3 | area mm^2 | voxels x voxel volume mm^3 | components per slice |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in truth["stacks"]:
        vol = f"{e['volume_mm3']:.2f}" + (f" ± {e['volume_error_mm3']:.2f}" if e["volume_error_mm3"] else "")
        area = f"{e['area_mm2']:.2f}" + (f" ± {e['area_error_mm2']:.2f}" if e["area_error_mm2"] else "")
        lines.append(
            f"| `{e['file']}` | {e['shape']} | {tuple(e['size_zyx'])} | {tuple(e['spacing_zyx_mm'])} "
            f"| {tuple(e['origin_xyz_mm'])} | {', '.join(e['labels'])} | {vol} | {area} "
            f"| {e['voxels'] * e['voxel_volume_mm3']:.0f} "
            f"| {_runs(e['slice_components'], e['slice_holes'])} |")
    lines += [
        "",
        "Volumes and areas are closed forms (sphere, ellipsoid by Carlson's R_G, torus",
        "2 pi^2 R r^2 and 4 pi^2 R r, shell = difference / sum, two objects = sums) except the",
        "Y-tube's, which are Richardson-extrapolated from two projected marching-cubes meshes",
        "(0.4 and 0.2 mm) with the stated error bound, and the twisted ellipsoid's area",
        "(its volume is exact: a twist keeps every slice's area), extrapolated likewise from",
        "two twisted icosphere meshes.  The twisted ellipsoid's slices turn by 2.5 degrees per",
        "mm of z; a plain ellipsoid's parallel slices never turn (they are homothetic).",
        "`two_objects` paints both objects with label 1; `two_objects_labels` paints the",
        "ellipsoid with label 2.  `slice_components` and `slice_holes` in truth.json count the",
        "4-connected components of each slice's mask and of its holes.",
        "",
    ]
    return "\n".join(lines)


def _runs(comps, holes) -> str:
    """Run-length summary of a per-slice count: '1 -> 2 -> 1', holes in brackets."""
    keys = [(c, h) for c, h in zip(comps, holes) if c]
    runs = [k for i, k in enumerate(keys) if i == 0 or k != keys[i - 1]]
    return " -> ".join(f"{c}" + (f" ({h} hole{'s' if h > 1 else ''})" if h else "") for c, h in runs)


def render(truth: dict, data: Path, out: Path) -> list[Path]:
    """Draw each stack's truth mesh with its slice contours lifted to their z, to PNG."""
    import pyvista as pv
    from skimage.measure import find_contours

    pv.OFF_SCREEN = True
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for e in truth["stacks"]:
        shape = syn.make_shape(e["shape"], **e["params"])
        labels, geo = syn.make_stack(shape, spacing=e["spacing_zyx_mm"], origin=e["origin_xyz_mm"],
                                     size=e["size_zyx"])
        V, F = shape.truth_mesh(edge=1.0)
        mesh = pv.PolyData(V, np.column_stack([np.full(len(F), 3), F]).ravel())
        pl = pv.Plotter(off_screen=True, window_size=(900, 700))
        pl.add_mesh(mesh, color="lightsteelblue", opacity=0.55, smooth_shading=True)
        dz, dy, dx = geo.spacing
        ox, oy, oz = geo.origin
        for k in range(labels.shape[0]):
            mask = np.pad(labels[k] > 0, 1)
            for c in find_contours(mask.astype(float), 0.5):
                pts = np.column_stack([ox + (c[:, 1] - 1) * dx, oy + (c[:, 0] - 1) * dy,
                                       np.full(len(c), oz + k * dz)])
                pl.add_mesh(pv.lines_from_points(pts), color="crimson", line_width=2)
        pl.add_text(f"{e['file']}  ({e['shape']})", font_size=10)
        pl.camera_position = "iso"
        p = out / (Path(e["file"]).stem + ".png")
        pl.screenshot(str(p))
        pl.close()
        paths.append(p)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="data_synthetic", help="output folder (default data_synthetic)")
    ap.add_argument("--dz", type=float, default=4.0, help="slice spacing of the TIFF stacks, mm")
    ap.add_argument("--dxy", type=float, default=1.0, help="in-plane pixel size, mm")
    ap.add_argument("--nrrd-dz", type=float, default=2.0, help="slice spacing of the NRRD stack, mm")
    ap.add_argument("--render", metavar="DIR", help="also render truth meshes and contours to DIR")
    args = ap.parse_args(argv)
    cmd = ["python", "pipelines/make_synthetic.py", "--out", args.out, "--dz", _fmt(args.dz),
           "--dxy", _fmt(args.dxy)]
    if args.nrrd_dz != 2.0:
        cmd += ["--nrrd-dz", _fmt(args.nrrd_dz)]
    truth = build(Path(args.out), dz=args.dz, dxy=args.dxy, nrrd_dz=args.nrrd_dz,
                  command=shlex.join(cmd))
    for e in truth["stacks"]:
        print(f"{e['file']:32s} {str(tuple(e['size_zyx'])):16s} V={e['volume_mm3']:10.2f} "
              f"voxels*dV={e['voxels'] * e['voxel_volume_mm3']:10.2f}")
    if args.render:
        for p in render(truth, Path(args.out), Path(args.render)):
            print("rendered", p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
