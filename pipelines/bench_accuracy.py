"""Accuracy benchmark: every reconstruction method against exact surfaces, at thick slices.

Each case is a closed surface whose truth is known exactly, sliced into a mask stack at
each slice spacing, reconstructed by each method and scored against the truth surface:

* the shipped synthetic shapes (``data_synthetic/truth.json``), re-made with
  :func:`slicerecon.data.stacks.make_stack` at 1 mm pixels and each slice spacing, scored
  against ``make_shape(shape, **params).truth_mesh()``;
* three bones of the Visible Human Female (``../shared/data_real/vhf_meshes/``: talus,
  patella, fibula; CC BY 4.0, Andreassen et al., Sci Data 2022), sliced with
  :func:`slicerecon.data.voxelize.mesh_to_stack` at 0.5 mm pixels, scored against the STL.

For each (case, spacing, method) it records the mesh invariants (failures are recorded, the
run goes on), the mean symmetric surface distance, HD95, Hausdorff distance, volume error and
the reconstruction's wall time (:func:`slicerecon.measure.accuracy.surface_distance`, seeded), then
the ratio of the circular b-morph's mean distance and HD95 to the best other method's, and
whether the target holds: at 4 and 8 mm the circular b-morph has the lowest mean distance
and HD95 of all methods on every case; at 2 mm it is within 10 % of the best.  It also
prints the HD95 floor of each (case, spacing): the least HD95 any surface inside the band
half a slice spacing beyond the first and last slices can have
(:func:`slicerecon.measure.accuracy.band_floor`), and how far each mesh leaves that band.

Run from the repository root (a full run takes some minutes on 2 cores)::

    python pipelines/bench_accuracy.py                       # writes docs/accuracy.md, .json, figure
    python pipelines/bench_accuracy.py --quick               # smoke run, writes to /tmp
    python pipelines/bench_accuracy.py --cases talus sphere --spacings 4 --methods mc sbi

This is a benchmark, not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from slicerecon import data as syn  # noqa: E402
from slicerecon.mesh.geometry import SLIVER_DEG  # noqa: E402
from slicerecon.measure.angles import angle_figures  # noqa: E402
from slicerecon.measure.accuracy import band_floor, surface_distance  # noqa: E402
from slicerecon.mesh.checks import check_mesh  # noqa: E402
from slicerecon.reconstruct import METHODS, reconstruct  # noqa: E402
from slicerecon.io.volume import Volume  # noqa: E402
from slicerecon.data.voxelize import mesh_to_stack  # noqa: E402

from _bench import git_revision, machine_line  # noqa: E402  (pipelines/, the script's folder)

ROOT = Path(__file__).resolve().parents[1]
BONES_DIR = ROOT.parent / "shared" / "data_real" / "vhf_meshes"
TRUTH_JSON = ROOT / "data_synthetic" / "truth.json"

#: The method whose accuracy the target is about, and the methods run by default.
REFERENCE = "circular"
#: mci runs when its optional package is installed (else it is skipped with a note); the
#: warm-up call in main() keeps ITK's first load out of its time.
DEFAULT_METHODS = ("circular", "mc", "mc-smooth", "sbi", "mci")
#: Bone name -> STL file in BONES_DIR.
BONES = {"talus": "VHF_Left_Bone_Talus_smooth.stl",
         "patella": "VHF_Left_Bone_Patella_smooth.stl",
         "fibula": "VHF_Left_Bone_Fibula_smooth.stl"}
#: Pixel size (dy = dx, mm) of the stacks: synthetic, bones.
PIXEL_SYNTHETIC = 1.0
PIXEL_BONE = 0.5
#: At spacings of at least this (mm) the target asks for the lowest distances; below it,
#: for distances within TARGET_SLACK of the best.
TARGET_STRICT_FROM = 4.0
TARGET_SLACK = 1.10
QUICK_CASES = ("sphere", "torus_lying", "talus")
QUICK_SPACINGS = (4.0,)
FIGURE_CASE, FIGURE_DZ = "talus", 4.0


# --------------------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------------------


def synthetic_cases() -> dict[str, dict]:
    """Shape name -> ``{"shape": name, "params": {...}}``, one per shipped shape.

    Taken from ``truth.json`` in file order; the label-map variant of ``two_objects`` (the
    same surface) and the second sphere (the NRRD stack, moved) are left out.
    """
    stacks = json.loads(TRUTH_JSON.read_text())["stacks"]
    out: dict[str, dict] = {}
    for s in stacks:
        if s["shape"] in out or s["params"].get("label_map"):
            continue
        out[s["shape"]] = {"shape": s["shape"], "params": s["params"]}
    return out


def all_case_names() -> list[str]:
    return list(synthetic_cases()) + list(BONES)


#: Truth meshes already loaded or built, by case.
_TRUTH: dict = {}


def load_case(name: str, dz: float):
    """``(volume, V_true, F_true, kind)`` of one case at slice spacing ``dz`` mm."""
    _cache = _TRUTH
    if name in BONES:
        if ("bone", name) not in _cache:
            import trimesh

            m = trimesh.load(BONES_DIR / BONES[name], force="mesh")
            _cache[("bone", name)] = (np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))
        Vt, Ft = _cache[("bone", name)]
        spacing = (float(dz), PIXEL_BONE, PIXEL_BONE)
        labels, origin = mesh_to_stack(Vt, Ft, spacing=spacing)
        kind = "bone"
    else:
        spec = synthetic_cases()[name]
        shape = syn.make_shape(spec["shape"], **spec["params"])
        if ("syn", name) not in _cache:
            _cache[("syn", name)] = shape.truth_mesh()
        Vt, Ft = _cache[("syn", name)]
        spacing = (float(dz), PIXEL_SYNTHETIC, PIXEL_SYNTHETIC)
        labels, geo = syn.make_stack(shape, spacing=spacing)
        origin = geo.origin
        kind = "synthetic"
    vol = Volume.from_array(labels, spacing=spacing, origin=origin, path=f"{name}_dz{dz:g}")
    return vol, Vt, Ft, kind


# --------------------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------------------


def _first_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}"[:200]


def data_band(vol) -> tuple[float, float, np.ndarray]:
    """``(lo, hi, normal)``: the band a surface closed within half a slice spacing of the
    first and last slices holding label 1 lies in, along the slice normal (physical)."""
    dz = float(vol.spacing[0])
    ks = np.flatnonzero(vol.mask(1).reshape(vol.shape[0], -1).any(axis=1))
    z0 = float(vol.frame_origin[2])
    normal = np.asarray(vol.direction, float)[:, 2]
    return z0 + ks[0] * dz - 0.5 * dz, z0 + ks[-1] * dz + 0.5 * dz, normal


def beyond_band(V, band) -> float:
    """How far (mm) the vertices ``V`` reach outside the band, 0 when inside."""
    lo, hi, normal = band
    h = np.asarray(V, float) @ normal
    return float(max(0.0, lo - h.min(), h.max() - hi))


def made_by_method(info: dict) -> dict:
    """What made a surface, from its ``Mesh.info``: ``made_by`` (the method whose surface it
    is: a loft's fallback ``sbi`` or ``mc`` where the loft failed), ``loft_failed`` (why,
    when it did), and for a loft its ``treatments`` (slabs and caps by treatment)."""
    out = {"made_by": info["method"]}
    if "loft_failed" in info:
        out["loft_failed"] = info["loft_failed"]
    if "loft" in info:
        out["treatments"] = dict(info["loft"]["treatments"])
    return out


def run_one(vol, Vt, Ft, method: str, *, seed: int, density: float, band=None):
    """Reconstruct, check and score one (stack, method); returns ``(record, mesh or None)``.
    ``band``: :func:`data_band` of ``vol``, to record how far the mesh leaves it."""
    rec: dict = {"method": method}
    t0 = time.perf_counter()
    try:
        mesh = reconstruct(vol, label=1, method=method)
    except Exception as exc:  # recorded, the benchmark goes on
        rec.update(status="failed", error=_first_line(exc), seconds=time.perf_counter() - t0)
        return rec, None
    rec["seconds"] = time.perf_counter() - t0
    rec.update(made_by_method(mesh.info))
    V, F = mesh.vertices, mesh.faces
    rec.update(n_vertices=int(len(V)), n_faces=int(len(F)))
    if band is not None:
        rec["beyond_band"] = beyond_band(V, band)
    angles = angle_figures(V, F)
    rec.update(angle_max=angles["angle_max"], n_sliver_faces=angles["n_sliver_faces"])
    try:
        c = check_mesh(V, F)
        rec["check"] = c.as_dict()
        rec["problems"] = c.problems()
    except Exception as exc:
        rec["problems"] = [f"check failed: {_first_line(exc)}"]
    try:
        d = surface_distance(V, F, Vt, Ft, density=density, seed=seed)
    except Exception as exc:
        rec.update(status="unscored", error=_first_line(exc))
        return rec, (V, F)
    rec.update(status="ok" if not rec["problems"] else "invalid mesh",
               mean=d["mean"], hd95=d["hd95"], hausdorff=d["hausdorff"],
               volume=d["volume"], volume_true=d["volume_true"],
               volume_error_pct=100.0 * d["rel_volume_error"],
               n_samples=d["n_samples"], n_samples_true=d["n_samples_true"])
    return rec, (V, F)


def compare(records: list[dict], methods: list[str]) -> list[dict]:
    """Per (case, spacing): circular / best-other ratios of mean and HD95 and the verdict."""
    out = []
    keys = list(dict.fromkeys((r["case"], r["dz"]) for r in records))
    for case, dz in keys:
        rows = {r["method"]: r for r in records if r["case"] == case and r["dz"] == dz}
        row: dict = {"case": case, "dz": dz}
        others = {m: rows[m] for m in methods if m != REFERENCE and m in rows and "mean" in rows[m]}
        ref = rows.get(REFERENCE)
        for q in ("mean", "hd95"):
            if others:
                best = min(others, key=lambda m: others[m][q])
                row[f"best_other_{q}"] = best
                row[f"best_other_{q}_value"] = others[best][q]
            if ref is not None and "mean" in ref and others:
                row[f"ratio_{q}"] = ref[q] / others[row[f"best_other_{q}"]][q]
        floor = ref.get("hd95_floor") if ref is not None else None
        if floor is not None:
            row["hd95_floor"] = floor
        if ref is None:
            row["meets"] = None  # circular not run
        elif "ratio_mean" not in row:
            row["meets"] = False  # circular failed (or no other method to compare)
        else:
            limit = 1.0 if dz >= TARGET_STRICT_FROM else TARGET_SLACK
            strict = dz >= TARGET_STRICT_FROM
            passes = {q: (row[f"ratio_{q}"] < limit) if strict else (row[f"ratio_{q}"] <= limit)
                      for q in ("mean", "hd95")}
            ok = all(passes.values())
            row["meets"] = bool(ok and ref.get("status") == "ok")
            # a tie for the lowest HD95 where no surface within half a slice spacing of the
            # data can be lower (the circular b-morph is at the band's floor)
            row["tie_at_floor"] = bool(
                not row["meets"] and passes["mean"] and ref.get("status") == "ok"
                and floor is not None
                and row["ratio_hd95"] <= 1.0 and ref["hd95"] <= floor * (1 + 1e-9) + 1e-12)
            if ok and ref.get("status") != "ok":
                row["reason"] = f"{REFERENCE} mesh: {ref.get('status')}"
        if ref is not None and "mean" not in ref:
            row["reason"] = f"{REFERENCE} {ref.get('status')}"
        out.append(row)
    return out


def summarise(comparison: list[dict]) -> dict:
    rated = [c for c in comparison if c["meets"] is not None]
    def every_pair(verdict) -> dict[str, bool]:  # case -> whether all its pairs pass
        out: dict[str, bool] = {}
        for c in rated:
            out[c["case"]] = out.get(c["case"], True) and bool(verdict(c))
        return out

    by_case = every_pair(lambda c: c["meets"])
    with_ties = every_pair(lambda c: c["meets"] or c.get("tie_at_floor"))
    return {"pairs_rated": len(rated), "pairs_meeting": sum(bool(c["meets"]) for c in rated),
            "cases_rated": len(by_case), "cases_meeting": sum(by_case.values()),
            "cases_failing": [k for k, v in by_case.items() if not v],
            "pairs_tied_at_floor": sum(bool(c.get("tie_at_floor")) for c in rated),
            "cases_meeting_with_ties": sum(with_ties.values()),
            "cases_failing_with_ties": [k for k, v in with_ties.items() if not v]}


# --------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------


def _f(v, fmt=".3f"):
    return "-" if v is None else format(v, fmt)


def result_table(records: list[dict]) -> list[str]:
    lines = ["| case | dz mm | method | status | mean mm | HD95 mm | Hausdorff mm | volume error % "
             "| beyond band mm | time s | faces | largest angle deg | "
             f"faces over {SLIVER_DEG:g} deg |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        status = r["status"]
        if r.get("error"):
            status += f": {r['error']}"
        elif r.get("problems"):
            status += ": " + "; ".join(r["problems"])
        if r.get("made_by", r["method"]) != r["method"]:
            status += f" (made by {r['made_by']}: {r.get('loft_failed', 'the loft failed')})"
        lines.append(f"| {r['case']} | {r['dz']:g} | {r['method']} | {status.replace('|', '/')} | "
                     f"{_f(r.get('mean'))} | {_f(r.get('hd95'))} | {_f(r.get('hausdorff'))} | "
                     f"{_f(r.get('volume_error_pct'), '+.2f')} | {_f(r.get('beyond_band'), '.2f')} | "
                     f"{_f(r.get('seconds'), '.2f')} | "
                     f"{r.get('n_faces', '-')} | {_f(r.get('angle_max'), '.1f')} | "
                     f"{r.get('n_sliver_faces', '-')} |")
    return lines


def quality_table(records: list[dict], methods: list[str]) -> list[str]:
    """Per method over every case and spacing: faces, faces with a corner over
    ``SLIVER_DEG`` and the largest corner angle."""
    lines = [f"| method | meshes | faces | faces over {SLIVER_DEG:g} deg | share | "
             "largest angle deg |",
             "|---|---|---|---|---|---|"]
    for m in methods:
        rs = [r for r in records if r["method"] == m and r.get("angle_max") is not None]
        if not rs:
            continue
        n = sum(r["n_faces"] for r in rs)
        bad = sum(r["n_sliver_faces"] for r in rs)
        lines.append(f"| {m} | {len(rs)} | {n} | {bad} | {100.0 * bad / max(n, 1):.3f} % | "
                     f"{max(r['angle_max'] for r in rs):.1f} |")
    return lines


def ratio_table(comparison: list[dict]) -> list[str]:
    lines = [f"| case | dz mm | {REFERENCE} / best other, mean | best other (mean) | "
             f"{REFERENCE} / best other, HD95 | best other (HD95) | HD95 floor mm | target met |",
             "|---|---|---|---|---|---|---|---|"]
    for c in comparison:
        meets = {None: "not run", True: "yes", False: "no"}[c["meets"]]
        if c.get("tie_at_floor"):
            meets = "no: a tie at the floor"
        if c["meets"] is False and c.get("reason"):
            meets += f" ({c['reason']})"
        lines.append(f"| {c['case']} | {c['dz']:g} | {_f(c.get('ratio_mean'))} | "
                     f"{c.get('best_other_mean', '-')} | {_f(c.get('ratio_hd95'))} | "
                     f"{c.get('best_other_hd95', '-')} | {_f(c.get('hd95_floor'))} | {meets} |")
    return lines


def summary_line(summary: dict, ran_reference: bool) -> str:
    if not ran_reference:
        return (f"Target not assessed: the {REFERENCE} b-morph was not run (not registered "
                "or not selected).")
    failing = ", ".join(summary["cases_failing"]) or "none"
    line = (f"Target met on {summary['cases_meeting']} of {summary['cases_rated']} cases "
            f"({summary['pairs_meeting']} of {summary['pairs_rated']} (case, spacing) pairs); "
            f"cases short of it: {failing}.")
    ties = summary.get("pairs_tied_at_floor", 0)
    if ties:
        line += (f" {ties} more pair{'s' if ties > 1 else ''} tie{'' if ties > 1 else 's'} for the "
                 "lowest HD95 at the floor no surface within half a slice spacing of the data can "
                 f"go below; counting those, {summary['pairs_meeting'] + ties} of "
                 f"{summary['pairs_rated']} pairs and {summary['cases_meeting_with_ties']} of "
                 f"{summary['cases_rated']} cases.")
    return line


def render(meshes: dict, truth, out: Path, *, title: str, scores: dict) -> None:
    """Truth and each method's mesh side by side (pyvista off-screen) to ``out`` (PNG)."""
    import pyvista as pv

    def poly(V, F):
        return pv.PolyData(np.asarray(V, float),
                           np.column_stack([np.full(len(F), 3), F]).astype(np.int64).ravel())

    panels = [("truth", truth)] + list(meshes.items())
    n = len(panels)
    p = pv.Plotter(off_screen=True, shape=(1, n), window_size=(320 * n, 420), border=False)
    Vt = np.asarray(truth[0])
    centre = 0.5 * (Vt.min(0) + Vt.max(0))
    extent = float(np.linalg.norm(Vt.max(0) - Vt.min(0)))
    # one fixed camera for every panel: looking from the front-left, a little from above
    view = np.array([np.cos(np.radians(35)), np.sin(np.radians(35)), 0.3])
    camera = [tuple(view / np.linalg.norm(view) * 2.5 * extent), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)]
    for i, (name, (V, F)) in enumerate(panels):
        p.subplot(0, i)
        p.add_mesh(poly(np.asarray(V) - centre, F), color="lightgray" if name == "truth" else "wheat",
                   smooth_shading=False, specular=0.2)
        label = name if name == "truth" else (
            f"{name}\nmean {scores[name]['mean']:.2f}  HD95 {scores[name]['hd95']:.2f} mm"
            if "mean" in scores.get(name, {}) else name)
        p.add_text(label, font_size=9, position="upper_left")
        p.enable_parallel_projection()
        p.camera_position = camera
        p.camera.parallel_scale = 0.55 * extent
    p.add_text(title, font_size=8, position="lower_right")
    out.parent.mkdir(parents=True, exist_ok=True)
    p.screenshot(str(out))
    p.close()


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=None,
                    help=f"cases to run (default all: {', '.join(all_case_names())})")
    ap.add_argument("--spacings", nargs="+", type=float, default=None,
                    help="slice spacings dz in mm (default 2 4 8)")
    ap.add_argument("--methods", nargs="+", default=None,
                    help=f"methods (default those of {','.join(DEFAULT_METHODS)} that are registered)")
    ap.add_argument("--out", type=Path, default=None,
                    help="markdown report (default docs/accuracy.md; with --quick a file in /tmp); "
                         "the JSON goes beside it")
    ap.add_argument("--figure", type=Path, default=None,
                    help=f"PNG of {FIGURE_CASE} at {FIGURE_DZ:g} mm (default docs/img/"
                         f"accuracy_{FIGURE_CASE}_dz{FIGURE_DZ:g}.png on a full run)")
    ap.add_argument("--no-figure", action="store_true", help="do not render the figure")
    ap.add_argument("--quick", action="store_true",
                    help=f"smoke run: cases {' '.join(QUICK_CASES)}, spacing "
                         f"{' '.join(f'{s:g}' for s in QUICK_SPACINGS)}, sample density 1 / mm^2")
    ap.add_argument("--density", type=float, default=None,
                    help="surface samples per mm^2 for the distances (default 4; 1 with --quick)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the surface sampling")
    args = ap.parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything

    known = all_case_names()
    cases = args.cases or (list(QUICK_CASES) if args.quick else known)
    bad = [c for c in cases if c not in known]
    if bad:
        ap.error(f"unknown case(s) {', '.join(bad)}; choose from {', '.join(known)}")
    spacings = args.spacings or (list(QUICK_SPACINGS) if args.quick else [2.0, 4.0, 8.0])
    if any(not (s > 0) for s in spacings):
        ap.error("spacings must be positive")
    wanted = args.methods or list(DEFAULT_METHODS)
    methods = [m for m in wanted if m in METHODS]
    skipped = [m for m in wanted if m not in METHODS]
    for m in skipped:
        print(f"note: method {m!r} is not registered yet; skipped "
              f"(registered: {', '.join(METHODS)})")
    if not methods:
        ap.error("no registered method to run")
    density = args.density or (1.0 if args.quick else 4.0)
    out = args.out or (Path("/tmp/slicerecon_accuracy_quick.md") if args.quick
                       else ROOT / "docs" / "accuracy.md")
    figure = None if args.no_figure else (
        args.figure or (None if args.quick else ROOT / "docs" / "img" / f"accuracy_{FIGURE_CASE}_dz{FIGURE_DZ:g}.png"))
    command = "python pipelines/bench_accuracy.py" + (" " + shlex.join(argv) if argv else "")

    # warm-up: the first call of a method loads its libraries (vtk, pymeshlab, ...); keep
    # that out of the timings
    warm = Volume.from_array(syn.make_stack("sphere", spacing=(4.0, 1.0, 1.0))[0], spacing=(4.0, 1.0, 1.0))
    for method in methods:
        try:
            reconstruct(warm, label=1, method=method)
        except Exception:  # the real run records the failure
            pass

    records: list[dict] = []
    fig_meshes: dict = {}
    fig_truth = None
    t_start = time.perf_counter()
    for case in cases:
        for dz in spacings:
            vol, Vt, Ft, kind = load_case(case, dz)
            band = data_band(vol)
            floor = band_floor(Vt, Ft, band[0], band[1], normal=band[2], density=density,
                               seed=args.seed)
            keep = figure is not None and case == FIGURE_CASE and dz == FIGURE_DZ
            if keep:
                fig_truth = (Vt, Ft)
            for method in methods:
                rec, mesh = run_one(vol, Vt, Ft, method, seed=args.seed, density=density,
                                    band=band)
                rec = {"case": case, "kind": kind, "dz": float(dz),
                       "stack_shape": list(vol.labels.shape), "hd95_floor": floor["hd95_floor"],
                       "band_mm": [band[0], band[1]], **rec}
                records.append(rec)
                if keep and mesh is not None:
                    fig_meshes[method] = mesh
                print(f"{case:18s} dz {dz:4g}  {method:10s} {rec['status']:12s} "
                      f"mean {_f(rec.get('mean'))}  hd95 {_f(rec.get('hd95'))}  "
                      f"haus {_f(rec.get('hausdorff'))}  dV {_f(rec.get('volume_error_pct'), '+.2f')} %  "
                      f"{rec['seconds']:.2f} s" + (f"  [{rec['error']}]" if rec.get("error") else "")
                      + (f"  [{'; '.join(rec['problems'])}]" if rec.get("problems") else ""),
                      flush=True)
    total = time.perf_counter() - t_start

    comparison = compare(records, methods)
    summary = summarise(comparison)
    ran_ref = REFERENCE in methods
    line = summary_line(summary, ran_ref)
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cores = os.cpu_count()

    md = [
        "# Accuracy of the reconstruction methods against exact surfaces",
        "",
        "Written by `pipelines/bench_accuracy.py`; do not edit by hand.",
        "",
        f"    {command}",
        "",
        f"Code: git {git_revision()}. "
        f"Date: {date}. {machine_line()}. "
        f"Total run time {total:.0f} s.",
        "",
        f"Methods run: {', '.join(methods)}."
        + (f" Not registered, skipped: {', '.join(skipped)}." if skipped else ""),
        "",
        "Cases: the shipped synthetic shapes (`data_synthetic/truth.json`) re-made with "
        f"`make_stack` at {PIXEL_SYNTHETIC:g} mm pixels and scored against `shape.truth_mesh()`; "
        "the Visible Human Female left talus, patella and fibula (`../shared/data_real/vhf_meshes/`, "
        "CC BY 4.0, Andreassen et al., Sci Data 2022) sliced with `slicerecon.data.voxelize.mesh_to_stack` "
        f"at {PIXEL_BONE:g} mm pixels and scored against the STL. A voxel is inside iff its centre is. "
        f"Distances by `slicerecon.measure.accuracy.surface_distance` ({density:g} samples per mm^2 on each "
        f"surface, seed {args.seed}): mean = mean symmetric surface distance, HD95 = the larger "
        "directed 95th percentile, Hausdorff over samples and vertices; volume error = "
        "(V - V_true) / V_true. Time is the wall time of `reconstruct` alone. Status `ok` means "
        "`check_mesh` found no problem (watertight, manifold, outward, no self-intersection, "
        "no degenerate face).",
        "",
        "## Target",
        "",
        f"At {TARGET_STRICT_FROM:g} mm slices and thicker, the {REFERENCE} b-morph has the lowest mean "
        "distance and the lowest HD95 of all methods on every case; at thinner slices, within "
        f"{100 * (TARGET_SLACK - 1):.0f} % of the best.",
        "",
        f"**{line}**",
        "",
        "**HD95 floor.** Marching cubes on the raw stack closes an object half a slice "
        "spacing beyond its first and last contours, so it lies in the band from half a slice "
        "below the first slice holding the label to half a slice above the last (*beyond "
        "band* in the results says how far each mesh leaves it; the b-morph's caps, whose "
        "height comes from the data, reach anywhere within one spacing). A true sample "
        "outside the band is at least its distance to the band from any surface inside it, so "
        "the 95th percentile of those distances over the truth's samples "
        "(`slicerecon.measure.accuracy.band_floor`, the same samples as the distances) is a "
        "lower bound of the HD95 of every surface in the band. Where the b-morph's HD95 equals "
        "it and no other method is lower, the pair is marked *a tie at the floor*: the strict "
        "target (lowest) is missed, and no surface in the band could meet it.",
        "",
        "## Ratio of the circular b-morph to the best other method",
        "",
        *ratio_table(comparison),
        "",
        "## Triangle quality",
        "",
        "Corner angles by `slicerecon.mesh.geometry.corner_angles` (libigl's `internal_angles`); a "
        f"face with a corner over {SLIVER_DEG:g} degrees is a sliver (its third corner lies "
        "nearly on the opposite edge), where curvature estimates and finite elements suffer.",
        "",
        *quality_table(records, methods),
        "",
        "## All results",
        "",
        *result_table(records),
        "",
    ]
    if figure is not None and fig_truth is not None and fig_meshes:
        rel = os.path.relpath(figure, out.parent)
        md[-1:-1] = ["## Figure", "",
                     f"![{FIGURE_CASE} at {FIGURE_DZ:g} mm: truth and each method]({rel})", "",
                     f"{FIGURE_CASE} at {FIGURE_DZ:g} mm slices: the truth surface, then each method.", ""]
    text = "\n".join(md)
    print()
    print("\n".join(ratio_table(comparison)))
    print()
    print(line)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    js = out.with_suffix(".json")
    js.write_text(json.dumps({
        "command": command, "git": git_revision(), "date": date, "cores": cores, "total_seconds": total,
        "methods": methods, "skipped_methods": skipped, "cases": cases, "spacings": spacings,
        "density": density, "seed": args.seed, "target": {
            "reference": REFERENCE, "strict_from_mm": TARGET_STRICT_FROM, "slack": TARGET_SLACK},
        "summary": summary, "summary_line": line, "comparison": comparison, "records": records,
    }, indent=1, default=float))
    print(f"wrote {out} and {js}")
    if figure is not None and fig_truth is not None and fig_meshes:
        scores = {r["method"]: r for r in records if r["case"] == FIGURE_CASE and r["dz"] == FIGURE_DZ}
        render(fig_meshes, fig_truth, figure, title=f"{FIGURE_CASE}, dz {FIGURE_DZ:g} mm",
               scores=scores)
        print(f"wrote {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
