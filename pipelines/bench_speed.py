"""Speed benchmark: a whole label map end to end, every method, and the growth with resolution.

Every label (default 1-15) of the VTK frog tissue map (``../shared/data_real/frogtissue/
frogtissue.mhd``, 500 x 470 x 136 voxels, 1 x 1 x 1.5 mm) is reconstructed end to end: the
volume is read, each label is cut to its bounding box (plus one empty voxel each side, the
box ``mc`` and ``mc-smooth`` crop to internally anyway, so every method sees the same
array), reconstructed, and written as PLY to a temporary directory.  The default method
(:data:`slicerecon.reconstruct.DEFAULT_METHOD`), the linear loft, ``sbi``, ``mci``,
``mc-smooth`` and ``mc`` are measured in the same run (``--methods``), interleaved, with
every ratio to ``mc-smooth`` (``--reference``), each method in a fresh subprocess so that its peak resident memory
(``getrusage(RUSAGE_SELF).ru_maxrss``, which counts numpy's and the C libraries'
allocations, unlike tracemalloc) is its own.  Then the stack is upsampled 2x in-plane
(``np.repeat`` on the row and column axes, in-plane spacing halved, origin moved so that the
new pixels tile the old ones) and the whole is measured again: the time ratio shows how the
cost grows with in-plane resolution (target: at most 2.3x for 4x the pixels).  Last, on the
original stack, each method's outputs are read back and tested once by the exact
self-intersection test the loft keeps its contract with (outside the timings and the memory
figures): the loft cannot be faster than that test of a mesh of its output's size.

Run from the repository root::

    python pipelines/bench_speed.py                          # writes docs/speed.md
    python pipelines/bench_speed.py --labels 2 6 --methods circular sbi --out /tmp/speed.md

Order is fixed (methods in the given order, then the upsampled stack in the same order),
nothing is random.  This is a benchmark, not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _bench import git_revision, machine_line  # noqa: E402  (pipelines/, the script's folder)

ROOT = Path(__file__).resolve().parents[1]
FROG = ROOT.parent / "shared" / "data_real" / "frogtissue" / "frogtissue.mhd"
FROG_NAMES = {1: "blood", 2: "brain", 3: "duodenum", 4: "eye_retina", 5: "eye_white", 6: "heart",
              7: "ileum", 8: "kidney", 9: "l_intestine", 10: "liver", 11: "lung", 12: "nerve",
              13: "skeleton", 14: "spleen", 15: "stomach"}
REFERENCE = "mc-smooth"
GROWTH_TARGET = 2.3


def default_methods(default: str) -> list[str]:
    """The methods measured by default: the default loft, the linear one, the users'
    alternatives between thick slices (shape-based interpolation and ITK's morphological
    contour interpolation, 3D Slicer's), and what a viewer shows (smoothed and plain
    marching cubes)."""
    return list(dict.fromkeys([default, "linear", "sbi", "mci", REFERENCE, "mc"]))


def _maxrss_mib() -> float:
    """Peak resident set size of this process so far, MiB (Linux reports KiB)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib / (1024.0 * 1024.0) if sys.platform == "darwin" else kib / 1024.0


def upsample_inplane(vol, factor: int):
    """``vol`` with each pixel repeated ``factor`` times along rows and columns.

    The in-plane spacing is divided by ``factor`` and the origin moved by
    ``-(factor - 1) / (2 factor)`` of an old pixel along rows and columns (in the volume's
    direction), so the new pixel centres tile the old pixels.
    """
    from slicerecon.io.volume import Volume

    if factor == 1:
        return vol
    lab = np.repeat(np.repeat(vol.labels, factor, axis=1), factor, axis=2)
    dz, dy, dx = vol.spacing
    shift = -(factor - 1) / (2.0 * factor)
    offset = np.asarray(vol.direction, float) @ np.array([shift * dx, shift * dy, 0.0])
    return Volume.from_array(lab, spacing=(dz, dy / factor, dx / factor),
                             origin=tuple(np.asarray(vol.origin, float) + offset),
                             direction=vol.direction, label_names=vol.label_names, path=vol.path)


def crop(vol, box, margin: int = 1):
    """The sub-volume of the index box ``box`` (three slices) grown by ``margin`` voxels."""
    from slicerecon.io.volume import Volume

    sl = tuple(slice(max(s.start - margin, 0), min(s.stop + margin, n))
               for s, n in zip(box, vol.labels.shape))
    dz, dy, dx = vol.spacing
    k0, j0, i0 = (s.start for s in sl)
    origin = np.asarray(vol.origin, float) + np.asarray(vol.direction, float) @ np.array(
        [i0 * dx, j0 * dy, k0 * dz])
    return Volume.from_array(vol.labels[sl], spacing=vol.spacing, origin=tuple(origin),
                             direction=vol.direction, label_names=vol.label_names, path=vol.path)


def worker(path: Path, method: str, labels: list[int], factor: int, fmt: str) -> dict:
    """One method over all labels in this process; returns times (s) and peak memory (MiB)."""
    from scipy import ndimage

    from slicerecon.io.meshes import read_mesh, write_mesh
    from slicerecon.mesh.checks import self_intersecting_faces
    from slicerecon.reconstruct import reconstruct
    from slicerecon.io.volume import read_volume

    from slicerecon.io.volume import Volume

    # warm-up: the first call loads the method's and the writer's libraries (vtk, trimesh, ...)
    t0 = time.perf_counter()
    warm = np.zeros((5, 9, 9), np.uint8)
    warm[1:4, 2:7, 2:7] = 1
    try:
        m = reconstruct(Volume.from_array(warm, spacing=(2.0, 1.0, 1.0)), label=1, method=method)
        with tempfile.TemporaryDirectory(prefix="slicerecon_warm_") as tmp:
            write_mesh(m.vertices, m.faces, Path(tmp) / f"warm.{fmt}")  # loads the writer too
        self_intersecting_faces(m.vertices, m.faces)  # and libigl's exact test
    except Exception:  # the timed run records the failure
        pass
    t_warm = time.perf_counter() - t0
    rss_import = _maxrss_mib()
    t0 = time.perf_counter()
    vol = read_volume(path)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    vol = upsample_inplane(vol, factor)
    t_up = time.perf_counter() - t0
    t0 = time.perf_counter()
    boxes = ndimage.find_objects(vol.labels, max_label=max(labels))
    t_boxes = time.perf_counter() - t0
    rss_ready = _maxrss_mib()
    rows = []
    with tempfile.TemporaryDirectory(prefix="slicerecon_speed_") as tmp:
        for lab in labels:
            box = boxes[lab - 1]
            row = {"label": lab, "name": FROG_NAMES.get(lab, "")}
            if box is None:
                row.update(status="absent")
                rows.append(row)
                continue
            t0 = time.perf_counter()
            try:
                sub = crop(vol, box)
                t1 = time.perf_counter()
                # mc-smooth as the viewers show it: the smoothing alone, not checked
                opts = {"check": False} if method == "mc-smooth" else {}
                mesh = reconstruct(sub, label=lab, method=method, **opts)
                t2 = time.perf_counter()
                write_mesh(mesh.vertices, mesh.faces, Path(tmp) / f"label{lab}.{fmt}")
                t3 = time.perf_counter()
            except Exception as exc:  # recorded, the run goes on
                msg = (str(exc).strip().splitlines() or [""])[0]
                row.update(status="failed", error=f"{type(exc).__name__}: {msg}"[:200],
                           seconds=time.perf_counter() - t0)
                rows.append(row)
                continue
            row.update(status="ok", box=list(sub.labels.shape), crop_s=t1 - t0,
                       reconstruct_s=t2 - t1, write_s=t3 - t2, seconds=t3 - t0,
                       n_faces=int(len(mesh.faces)),
                       # the loft's own checking of its surface, inside reconstruct_s
                       verify_s=mesh.info.get("check_seconds"))
            rows.append(row)
        rss_peak = _maxrss_mib()
        if factor == 1:
            # not in the method's time nor its memory: what one exact self-intersection test
            # of each output, as written, costs (the loft runs it on a mesh of about this
            # size to keep its contract; the viewers' mc-smooth does not)
            for row in rows:
                if row["status"] == "ok":
                    V, F = read_mesh(Path(tmp) / f"label{row['label']}.{fmt}")
                    t0 = time.perf_counter()
                    self_intersecting_faces(V, F)
                    row["check_s"] = time.perf_counter() - t0
    total_labels = sum(r["seconds"] for r in rows if r["status"] == "ok")
    return {"method": method, "factor": factor, "shape": list(vol.labels.shape),
            "spacing": list(vol.spacing), "warmup_s": t_warm, "read_s": t_read, "upsample_s": t_up,
            "boxes_s": t_boxes, "labels_s": total_labels,
            "end_to_end_s": t_read + t_boxes + total_labels,
            "rss_import_mib": rss_import, "rss_ready_mib": rss_ready,
            "rss_peak_mib": rss_peak, "rows": rows}


def run_worker(path: Path, method: str, labels: list[int], factor: int, fmt: str) -> dict:
    """Run :func:`worker` in a fresh interpreter and return its result."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", method, "--input", str(path),
           "--factor", str(factor), "--format", fmt, "--labels", *map(str, labels)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"method": method, "factor": factor, "failed": tail, "process_s": wall, "rows": []}
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    res["process_s"] = wall
    return res


def merge_repeats(runs: list[dict]) -> dict:
    """One result from repeated runs of a worker: per label the fastest run, memory the largest.

    The minimum over repeats is the time least disturbed by other work on the machine; a
    label counts as failed if it failed in any run.
    """
    good = [r for r in runs if "failed" not in r]
    if not good:
        return runs[0]
    out = dict(good[0])
    for key in ("warmup_s", "read_s", "upsample_s", "boxes_s"):
        out[key] = min(r[key] for r in good)
    for key in ("rss_import_mib", "rss_ready_mib", "rss_peak_mib"):
        out[key] = max(r[key] for r in good)
    rows = []
    for i, row in enumerate(good[0]["rows"]):
        alts = [r["rows"][i] for r in good]
        bad = [a for a in alts if a.get("status") != "ok"]
        if bad:
            rows.append(bad[0])
        else:
            best = dict(min(alts, key=lambda a: a["seconds"]))
            best["seconds_all"] = [a["seconds"] for a in alts]
            checks = [a["check_s"] for a in alts if a.get("check_s") is not None]
            best["check_s"] = min(checks) if checks else None
            rows.append(best)
    out["rows"] = rows
    out["labels_s"] = sum(r["seconds"] for r in rows if r.get("status") == "ok")
    out["repeats"] = len(good)
    return out


def _f(v, fmt=".2f"):
    return "-" if v is None else format(v, fmt)


def _ratio(a, b):
    return a / b if (a is not None and b) else None


def _ok_times(result: dict) -> dict[int, float]:
    """label -> seconds of the labels that succeeded in one worker result."""
    return {r["label"]: r["seconds"] for r in result.get("rows", []) if r.get("status") == "ok"}


def _sum_or_none(values):
    values = list(values)
    return None if not values or any(v is None for v in values) else float(sum(values))


def report(results: dict, methods: list[str], labels: list[int], factor: int,
           reference: str | None = None) -> tuple[list[str], dict]:
    """Markdown lines and the summary figures.

    ``methods`` in the order measured; the first is the method under test, ``reference``
    (default the last) the one every ratio divides by.  Sums and ratios are taken over the
    labels that every method reconstructed on every stack measured (the common labels), so
    a failed label never flatters a total.
    """
    factors = [1, factor] if factor > 1 else [1]
    ref = reference if reference is not None else methods[-1]
    first = methods[0]
    ok = {(m, f): _ok_times(results[(m, f)]) for m in methods for f in factors}
    common = [lab for lab in labels if all(lab in ok[k] for k in ok)]
    summary: dict = {"methods": methods, "reference": ref, "labels": labels,
                     "common_labels": common}
    byl = {m: {r["label"]: r for r in results[(m, 1)].get("rows", [])} for m in methods}
    others = [m for m in methods if m != ref]
    lines = ["## Per label, original stack", "",
             "Wall time of crop + reconstruct + write per label, seconds, and each method's "
             f"ratio to {ref} (measured in the same run).", "",
             "| label | name | box (Z, Y, X) | " + " | ".join(f"{m} s" for m in methods)
             + " | " + " | ".join(f"{m} / {ref}" for m in others) + " |",
             "|---|---|---|" + "---|" * (len(methods) + len(others))]
    for lab in labels:
        rs = [byl[m].get(lab, {}) for m in methods]
        box = next((r["box"] for r in rs if "box" in r), None)
        cells = [(_f(r.get("seconds"), ".3f") if r.get("status") == "ok"
                  else (r.get("status", "-") + (f" ({r['error']})" if r.get("error") else "")).replace("|", "/"))
                 for r in rs]
        ratios = [_f(_ratio(ok[(m, 1)].get(lab), ok[(ref, 1)].get(lab))) for m in others]
        lines.append(f"| {lab} | {FROG_NAMES.get(lab, '')} | {tuple(box) if box else '-'} | "
                     + " | ".join(cells) + " | " + " | ".join(ratios) + " |")
    lines += ["", "Faces written per label:", "",
              "| label | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for lab in labels:
        lines.append(f"| {lab} | " + " | ".join(str(byl[m].get(lab, {}).get("n_faces", "-"))
                                             for m in methods) + " |")
    lines.append("")

    lines += ["## Totals and memory", "",
              f"Sums over the {len(common)} common labels (reconstructed by every method on every "
              f"stack: {', '.join(map(str, common)) or 'none'}). End to end = read + label boxes + "
              "those labels' crop, reconstruct and write; *of which verification* is the time a "
              "loft spent checking its own surface (`info[\"check_seconds\"]`: the exact "
              "self-intersection and manifold tests of every repair round and of the surface "
              "handed on), part of its total, not beside it. Peak memory is the subprocess's "
              "peak resident set (ru_maxrss), MiB, after importing and warming up the method, "
              "after reading (and upsampling) the volume, and at the end.", "",
              f"| stack | method | end to end s | of which verification s | ratio to {ref} | "
              "faces | failed labels | read s | upsample s | peak MiB after import | "
              "after read | at end |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    tot: dict = {}
    for f in factors:
        for m in methods:
            r = results[(m, f)]
            if "failed" in r:
                continue
            lab_s = sum(ok[(m, f)][lab] for lab in common)
            rows = {x["label"]: x for x in r["rows"]}
            verify = _sum_or_none(rows[lab].get("verify_s") for lab in common)
            faces = sum(int(rows[lab]["n_faces"]) for lab in common)
            tot[(m, f)] = {"labels_s": lab_s, "end_to_end_s": r["read_s"] + r["boxes_s"] + lab_s,
                           "verify_s": verify, "faces": faces,
                           "peak_mib": r["rss_peak_mib"]}
    for f in factors:
        for m in methods:
            r = results[(m, f)]
            stack = "original" if f == 1 else f"{f}x in-plane"
            if "failed" in r:
                lines.append(f"| {stack} | {m} | process failed: {r['failed']} |"
                             + " |" * 9)
                continue
            t = tot[(m, f)]
            rr = _ratio(t["end_to_end_s"], tot.get((ref, f), {}).get("end_to_end_s"))
            failed = [x["label"] for x in r["rows"] if x.get("status") == "failed"]
            lines.append(f"| {stack} {tuple(r['shape'])} | {m} | {_f(t['end_to_end_s'])} | "
                         f"{_f(t['verify_s'])} | **{_f(rr)}x** | {t['faces']} | "
                         f"{', '.join(map(str, failed)) or 'none'} | {_f(r['read_s'])} | "
                         f"{_f(r['upsample_s'])} | {_f(r['rss_import_mib'], '.0f')} | "
                         f"{_f(r['rss_ready_mib'], '.0f')} | {_f(r['rss_peak_mib'], '.0f')} |")
    lines.append("")
    summary["totals"] = {f"{m} x{f}": v for (m, f), v in tot.items()}
    summary["ratios"] = {m: _ratio(tot[(m, 1)]["end_to_end_s"], tot[(ref, 1)]["end_to_end_s"])
                         for m in methods if (m, 1) in tot and (ref, 1) in tot and common}
    if common and (first, 1) in tot and (ref, 1) in tot and first != ref:
        summary["ratio_end_to_end"] = _ratio(tot[(first, 1)]["end_to_end_s"], tot[(ref, 1)]["end_to_end_s"])
        summary["ratio_labels"] = _ratio(tot[(first, 1)]["labels_s"], tot[(ref, 1)]["labels_s"])
        lines += [f"**Ratio {first} / {ref} on the original stack: end to end "
                  f"{_f(summary['ratio_end_to_end'])}x, common labels only "
                  f"{_f(summary['ratio_labels'])}x"
                  + (f", of which its verification {_f(_ratio(tot[(first, 1)]['verify_s'], tot[(ref, 1)]['end_to_end_s']))}x"
                     if tot[(first, 1)]["verify_s"] is not None else "") + ".**", ""]
        faster = [m for m in others if m != first and (m, 1) in tot
                  and tot[(first, 1)]["end_to_end_s"] < tot[(m, 1)]["end_to_end_s"]]
        slower = [m for m in others if m != first and (m, 1) in tot and m not in faster]
        summary["faster_than"], summary["slower_than"] = faster, slower
        lines += [f"{first} is faster end to end than: {', '.join(faster) or 'none'}; "
                  f"slower than: {', '.join(slower) or 'none'}.", ""]
    checks = {m: [byl[m][lab].get("check_s") for lab in common] for m in methods}
    if common and (ref, 1) in tot and all(c is not None for c in checks[first]):
        chk = {m: sum(checks[m]) if all(c is not None for c in checks[m]) else None
               for m in methods}
        floor = _ratio(chk[first], tot[(ref, 1)]["end_to_end_s"])
        summary["exact_check_s"] = chk
        summary["ratio_floor_of_the_check"] = floor
        lines += ["## What the exact self-intersection test costs", "",
                  "After every label is written and the memory read, each output, read back "
                  "from its file, is tested by "
                  "`slicerecon.mesh.checks.self_intersecting_faces` (libigl's exact test, in boxes); "
                  "this time is not in the figures above. The loft runs this test on its own "
                  "first mesh, of about the output's size, and on the pieces each repair round "
                  "changes, to keep the contract of DESIGN.md (no self-intersection); the "
                  f"viewers' {ref} does not test its output.", "",
                  "| method | exact test of the common labels' outputs s | faces |",
                  "|---|---|---|"]
        for m in methods:
            nf = sum(byl[m][lab]["n_faces"] for lab in common)
            lines.append(f"| {m} | {_f(chk[m])} | {nf} |")
        lines += ["", f"**The test of the {first} outputs alone takes {_f(floor)}x the "
                  f"{ref} run end to end: a loft that verifies its output with it cannot "
                  f"reach a ratio below that, whatever the rest costs.**", ""]
    if factor > 1:
        lines += [f"## Growth with {factor}x in-plane upsampling ({factor**2}x the pixels)", "",
                  f"Target: at most {GROWTH_TARGET:g}x the time (common labels).", "",
                  "| method | common labels s, original | upsampled | growth (labels) | "
                  "end to end growth | meets target |", "|---|---|---|---|---|---|"]
        summary["growth"] = {}
        for m in methods:
            a, b = tot.get((m, 1)), tot.get((m, factor))
            if a is None or b is None:
                lines.append(f"| {m} | - | - | - | - | - |")
                continue
            g = _ratio(b["labels_s"], a["labels_s"]) if common else None
            ge = _ratio(b["end_to_end_s"], a["end_to_end_s"]) if common else None
            summary["growth"][m] = {"labels": g, "end_to_end": ge}
            verdict = "-" if g is None else ("yes" if g <= GROWTH_TARGET else "no")
            lines.append(f"| {m} | {_f(a['labels_s'])} | {_f(b['labels_s'])} | **{_f(g)}x** | "
                         f"{_f(ge)}x | {verdict} |")
        lines += ["", "Per label growth (upsampled / original, crop + reconstruct + write):", "",
                  "| label | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
        for lab in labels:
            cells = [(_f(_ratio(ok[(m, factor)].get(lab), ok[(m, 1)].get(lab))) + "x")
                     if lab in ok[(m, factor)] and lab in ok[(m, 1)] else "-" for m in methods]
            lines.append(f"| {lab} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines, summary


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    from slicerecon.reconstruct import DEFAULT_METHOD, METHODS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", nargs="+", default=None, metavar="METHOD",
                    help=f"the methods, in order, the first the one under test (default "
                         f"{' '.join(default_methods(DEFAULT_METHOD))})")
    ap.add_argument("--reference", default=REFERENCE,
                    help=f"the method every ratio divides by, measured too (default {REFERENCE})")
    ap.add_argument("--labels", nargs="+", type=int, default=list(range(1, 16)),
                    help="labels to reconstruct (default 1-15)")
    ap.add_argument("--input", type=Path, default=FROG, help="label map (default the frog)")
    ap.add_argument("--upsample", type=int, default=2,
                    help="in-plane upsampling factor for the growth measurement (1: skip)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run every measurement this many times, interleaved, and keep each "
                         "label's fastest (default 1)")
    ap.add_argument("--format", default="ply", help="mesh format written (default ply)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "speed.md", help="markdown report")
    ap.add_argument("--json", type=Path, default=None, help="also write every figure to this JSON file")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--factor", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything

    if args.worker:
        res = worker(args.input, args.worker, args.labels, args.factor, args.format)
        print(json.dumps(res, default=float))
        return 0

    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    if args.upsample < 1:
        ap.error("--upsample must be >= 1")
    if any(lab < 1 for lab in args.labels):
        ap.error("labels must be >= 1")
    methods = list(dict.fromkeys(args.methods or default_methods(DEFAULT_METHOD)))
    if args.reference not in methods:
        methods.append(args.reference)
    missing = [m for m in methods if m not in METHODS]
    for m in missing:
        print(f"note: method {m!r} is not registered; skipped (registered: {', '.join(METHODS)})")
    methods = [m for m in methods if m in METHODS]
    if args.reference not in methods:
        ap.error(f"the reference {args.reference!r} is not registered")
    command = "python pipelines/bench_speed.py" + (" " + shlex.join(argv) if argv else "")

    factors = [1, args.upsample] if args.upsample > 1 else [1]
    runs: dict = {(m, f): [] for f in factors for m in methods}
    for rep in range(args.repeat):
        for f in factors:
            for m in methods:
                print(f"[{rep + 1}/{args.repeat}] {m} on the "
                      f"{'original' if f == 1 else f'{f}x in-plane'} stack ...", flush=True)
                r = run_worker(args.input, m, args.labels, f, args.format)
                runs[(m, f)].append(r)
                if "failed" in r:
                    print(f"  process failed: {r['failed']}")
                    continue
                for row in r["rows"]:
                    print(f"  label {row['label']:3d} {row.get('name', ''):12s} {row['status']:7s} "
                          f"{_f(row.get('seconds'), '.3f')} s  faces {row.get('n_faces', '-')}"
                          + (f"  [{row['error']}]" if row.get("error") else ""))
                print(f"  warm-up {r['warmup_s']:.2f} s, read {r['read_s']:.2f} s, labels (ok) "
                      f"{r['labels_s']:.2f} s, peak {r['rss_peak_mib']:.0f} MiB", flush=True)
    results = {k: merge_repeats(v) for k, v in runs.items()}

    body, summary = report(results, methods, args.labels, args.upsample, args.reference)
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    head = [f"# Speed of {methods[0]} and the alternatives against {args.reference}, end to end", "",
            "Written by `pipelines/bench_speed.py`; do not edit by hand.", "",
            f"    {command}", "",
            f"Code: git {git_revision()}. "
            f"Date: {date}. {machine_line()}; the cores were shared with other work, so times "
            "are indicative and the ratios (measured in the same run) are the figures to read.", "",
            f"Input: `{args.input.name}` (VTK frog tissue labels, VTKData copyright), labels "
            f"{', '.join(map(str, args.labels))}; each label cut to its bounding box plus one "
            f"voxel, reconstructed and written as {args.format.upper()} to a temporary directory. "
            f"Methods: {', '.join(methods)}"
            + (f" (not registered, skipped: {', '.join(missing)})" if missing else "")
            + f"; each method in its own fresh subprocess, {args.repeat} run(s) each, interleaved, "
            "each label's fastest run kept.", ""]
    text = "\n".join(head + body)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    if args.json:
        args.json.write_text(json.dumps(
            {"command": command, "git": git_revision(), "date": date, "cores": os.cpu_count(), "summary": summary,
             "results": [results[k] for k in results]}, indent=1, default=float))
    print()
    print("\n".join(body[-40:]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
