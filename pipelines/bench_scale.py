"""Scale benchmark: a whole-body label map through the command line, as a user runs it.

A seeded label map of the size of a whole-body CT segmentation
(:func:`slicerecon.data.body.body_label_map`: 300 x 512 x 512 voxels at 3 x 0.8 x 0.8 mm,
about a hundred organs, long bones, vessels and small glands, no two overlapping) is written
as NIfTI (``.nii.gz``, with its spacing) to a temporary folder, once per label count: the map
holding the first 25, 50 and 100 labels (nested: the first 25 are among the first 50).  Each
map is reconstructed by ``python -m slicerecon MAP --all-labels -o DIR/out.ply
[--method M]`` in a fresh subprocess with this process's environment (and ``PYTHONPATH`` set
to this checkout), for the default method and ``mc-smooth``, interleaved (counts in order,
methods in order within each).

Measured per run: the wall time of the subprocess; its peak resident memory as
``ru_maxrss`` of the ``rusage`` that ``os.wait4`` returns for that child (the largest resident
set of the CLI process or of any process it started and reaped; Linux takes the maximum,
not the sum); and the peak of the *sum* of resident sets over the child's whole process tree,
polled with psutil every 0.2 s (it can miss a peak shorter than that).  After each run,
outside its time, every written file is read back and checked by
:func:`slicerecon.mesh.checks.check_mesh` (the contract: watertight, 2-manifold, outward, no
self-intersection, no degenerate face); identical files (same sha256) are checked once.

Then the map of ``--batch-labels`` labels (default: the largest count) goes through
``python -m slicerecon batch MAP --out DIR --method M`` on a local Dask cluster
(``--batch-workers`` processes), for each method, and every output is compared by sha256
with the file the main command wrote for the same label.

Run from the repository root::

    python pipelines/bench_scale.py                      # writes docs/scale.md, docs/scale.json
    python pipelines/bench_scale.py --size 60 128 128 --labels 4 8 --out /tmp/scale.md

The md and the JSON are rewritten after every run, so a run stopped midway leaves the figures
of what finished (marked partial).  This is a benchmark, not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

# this checkout, not an installed copy: the subprocesses get it first on PYTHONPATH too
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _bench import git_revision, machine_line  # noqa: E402  (pipelines/, the script's folder)

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = "mc-smooth"
#: Targets of the issue: peak resident memory, and the speed issue's ratio to mc-smooth.
MEMORY_TARGET_MIB = 4096.0
RATIO_TARGET = 3.0
#: Time per label at the largest count over that at the smallest: "at most linear".
LINEAR_SLACK = 1.10
_POLL_S = 0.2
_LABEL_LINE = re.compile(r"label (\d+), (\d+) vertices, (\d+) faces, .* in ([0-9.]+) s$")
_OUT_NAME = re.compile(r"_(\d+)\.[a-z]+$")


# ---------------------------------------------------------------- the maps


def write_maps(folder, *, counts, seed: int, shape, spacing) -> tuple[dict, list]:
    """Generate the map of ``max(counts)`` labels and write the map of the first ``n``
    labels as ``folder/body_<n>.nii.gz`` for each ``n``; returns ``({n: path}, objects)``."""
    from slicerecon.data.body import body_label_map, first_labels
    from slicerecon.data.stacks import write_stack

    labels, objects = body_label_map(shape=shape, spacing=spacing, n_labels=max(counts),
                                     seed=seed)
    paths = {}
    for n in sorted(set(counts)):
        paths[n] = write_stack(Path(folder) / f"body_{n}.nii.gz", first_labels(labels, n),
                               spacing)
    return paths, objects


KIND_COLOURS = {"organ": "#c0504d", "bone": "#d9d9c3", "vessel": "#4f81bd", "gland": "#9bbb59"}


def map_figure(labels, objects, path, spacing) -> Path:
    """Two projections of the map (front: max over y; side: max over x), coloured by kind,
    to physical scale; written as PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import ListedColormap

    kind_of = np.zeros(256, np.uint8)  # 0 background, 1.. kinds
    kinds = list(KIND_COLOURS)
    for o in objects:
        kind_of[o.label] = 1 + kinds.index(o.kind)
    # the label nearest the viewer along each ray (front: smallest y; side: smallest x)
    views = []
    for axis in (1, 2):
        hit = labels != 0
        first = np.argmax(hit, axis=axis)
        lab = np.take_along_axis(labels, np.expand_dims(first, axis), axis).squeeze(axis)
        views.append(kind_of[lab])
    dz, dy, dx = spacing
    cmap = ListedColormap(["white"] + [KIND_COLOURS[k] for k in kinds])
    fig, axes = plt.subplots(1, 2, figsize=(8, 7.5),
                             gridspec_kw={"width_ratios": [labels.shape[2] * dx,
                                                           labels.shape[1] * dy]})
    for ax, img, (w, title) in zip(axes, views, ((labels.shape[2] * dx, "front (x, z)"),
                                                 (labels.shape[1] * dy, "side (y, z)"))):
        ax.imshow(img, cmap=cmap, vmin=0, vmax=len(kinds), origin="lower",
                  extent=(0, w, 0, labels.shape[0] * dz), interpolation="nearest")
        ax.set_title(title)
        ax.set_xlabel("mm")
    axes[0].set_ylabel("z, mm")
    handles = [plt.Rectangle((0, 0), 1, 1, color=KIND_COLOURS[k]) for k in kinds]
    fig.legend(handles, [f"{k} ({sum(o.kind == k for o in objects)})" for k in kinds],
               loc="lower center", ncol=4, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- one measured subprocess


def _tree_rss(proc) -> int:
    """Sum of the resident sets of ``proc`` and all its descendants, bytes (0 if gone; a
    process that ends while being read counts 0)."""
    import psutil

    try:
        procs = [proc] + proc.children(recursive=True)
    except psutil.Error:
        return 0
    total = 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            continue
    return total


#: The launcher each measured command runs under: a small fresh process that starts the
#: command, waits for it with ``os.wait4`` and writes its figures as JSON.  A child started
#: by ``vfork`` (what :mod:`subprocess` uses) takes its parent's high-water resident set into
#: its own ``ru_maxrss`` when it ``exec``s; started by this launcher, that floor is the
#: launcher's few MiB, not the benchmark's own peak.
_LAUNCHER = r"""
import json, os, subprocess, sys, time
cmd, report = json.loads(sys.argv[1]), sys.argv[2]
t0 = time.perf_counter()
p = subprocess.Popen(cmd)
_, status, ru = os.wait4(p.pid, 0)
seconds = time.perf_counter() - t0
code = os.waitstatus_to_exitcode(status)
with open(report, "w") as f:
    json.dump({"returncode": code, "seconds": seconds, "cpu_s": ru.ru_utime + ru.ru_stime,
               "maxrss_kib": ru.ru_maxrss}, f)
sys.exit(min(max(code, 0), 255) if code >= 0 else 1)
"""


def run_measured(cmd, *, env=None, cwd=None) -> dict:
    """Run ``cmd`` in a fresh child; its wall time, exit code, output and peak memory.

    Returns ``{"cmd", "returncode", "seconds", "cpu_s", "maxrss_mib", "tree_peak_mib",
    "stdout", "stderr"}``.  ``cmd`` runs under a small launcher process
    (:data:`_LAUNCHER`), which times it and takes ``cpu_s`` (user + system time) and
    ``maxrss_mib`` from the ``rusage`` that ``os.wait4`` returns for it: the command's own
    peak resident set or that of a process it reaped, whichever is larger (not their sum),
    with no part of this process's memory in it.  ``tree_peak_mib`` is the largest sum of
    resident sets over the command's process tree (the launcher left out), polled every
    0.2 s.
    """
    import psutil

    with tempfile.TemporaryDirectory(prefix="slicerecon-measure-") as tmp, \
            open(Path(tmp) / "out", "w+b") as out, open(Path(tmp) / "err", "w+b") as err:
        report = Path(tmp) / "rusage.json"
        launcher = subprocess.Popen([sys.executable, "-c", _LAUNCHER,
                                     json.dumps([str(c) for c in cmd]), str(report)],
                                    stdout=out, stderr=err, env=env, cwd=cwd)
        peak = [0]
        done = threading.Event()

        def poll():
            try:
                ps = psutil.Process(launcher.pid)
            except psutil.Error:
                return
            while not done.is_set():
                try:
                    kids = ps.children()
                except psutil.Error:
                    break
                peak[0] = max(peak[0], sum(_tree_rss(k) for k in kids))
                done.wait(_POLL_S)

        th = threading.Thread(target=poll, daemon=True)
        th.start()
        launcher.wait()
        done.set()
        th.join()
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(errors="replace"), err.read().decode(errors="replace")
        try:
            fig = json.loads(report.read_text())
        except (OSError, ValueError):  # the launcher itself failed
            fig = {"returncode": launcher.returncode, "seconds": float("nan"),
                   "cpu_s": float("nan"), "maxrss_kib": 0}
        return {"cmd": [str(c) for c in cmd], "returncode": fig["returncode"],
                "seconds": fig["seconds"], "cpu_s": fig["cpu_s"],
                "maxrss_mib": fig["maxrss_kib"] / 1024.0, "tree_peak_mib": peak[0] / 2 ** 20,
                "stdout": stdout, "stderr": stderr}


def cli_env() -> dict:
    """This process's environment with this checkout first on ``PYTHONPATH``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in
                                                     env.get("PYTHONPATH", "").split(os.pathsep)
                                                     if p])
    return env


def cli_command(map_path, out_dir, method) -> list:
    """``python -m slicerecon MAP --all-labels -o OUT_DIR/out.ply --method M``."""
    return [sys.executable, "-m", "slicerecon", str(map_path), "--all-labels",
            "-o", str(Path(out_dir) / "out.ply"), "--method", method]


def batch_command(map_path, out_dir, method, workers: int) -> list:
    """``python -m slicerecon batch MAP --out OUT_DIR --method M --workers N -q``."""
    return [sys.executable, "-m", "slicerecon", "batch", str(map_path), "--out", str(out_dir),
            "--method", method, "--workers", str(int(workers)), "-q"]


def outputs_by_label(folder) -> dict:
    """``{label: path}`` of the mesh files ``*_<label>.<ext>`` in ``folder``."""
    out = {}
    for p in sorted(Path(folder).iterdir()):
        m = _OUT_NAME.search(p.name)
        if m and p.suffix != ".csv" and not p.name.startswith("."):
            out[int(m[1])] = p
    return out


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def label_lines(stdout: str) -> dict:
    """``{label: (faces, seconds)}`` from the main command's result lines."""
    out = {}
    for line in stdout.splitlines():
        m = _LABEL_LINE.search(line.strip())
        if m:
            out[int(m[1])] = (int(m[3]), float(m[4]))
    return out


def check_files(files: dict, cache: dict) -> dict:
    """``{label: {"ok", "problems", "faces", "sha256"}}`` by :func:`check_mesh` on each file
    as read back; ``cache`` (sha256 -> result) spares identical files a second check."""
    from slicerecon.io.meshes import read_mesh
    from slicerecon.mesh.checks import check_mesh

    out = {}
    for lab, path in files.items():
        digest = sha256(path)
        if digest not in cache:
            t0 = time.perf_counter()
            try:
                V, F = read_mesh(path)
                chk = check_mesh(V, F)
                cache[digest] = {"ok": bool(chk.ok), "problems": list(chk.problems()),
                                 "faces": int(len(F)),
                                 "check_s": time.perf_counter() - t0}
            except Exception as exc:  # an unreadable file is an invalid output
                cache[digest] = {"ok": False, "problems": [f"unreadable: {exc}"], "faces": 0,
                                 "check_s": time.perf_counter() - t0}
        out[lab] = dict(cache[digest], sha256=digest)
    return out


# ---------------------------------------------------------------- the benchmark


def run_benchmark(*, counts=(25, 50, 100), seed: int = 0, shape=None, spacing=None,
                  methods=None, batch: bool = True, batch_labels: int | None = None,
                  batch_methods=None, batch_workers: int = 2, repeat: int = 1,
                  workdir=None, on_step=None) -> dict:
    """Generate, write and reconstruct the maps; returns everything measured.

    Parameters
    ----------
    counts : sequence of int
        Label counts: the map of the first ``n`` labels for each ``n``.
    seed : int
    shape, spacing : (Z, Y, X) int and (dz, dy, dx) mm, optional
        Default :data:`~slicerecon.data.body.BODY_SHAPE`,
        :data:`~slicerecon.data.body.BODY_SPACING`.
    methods : list of str, optional
        Default: the default method and ``mc-smooth``.
    batch : bool
        Also run the map of ``batch_labels`` labels (default ``max(counts)``) through
        ``slicerecon batch`` on ``batch_workers`` local Dask workers, for each method, right
        after the main command's runs of that map.
    batch_methods : list of str, optional
        The methods run through batch (default ``methods``).
    repeat : int
        Runs of the main command per (count, method), interleaved; the fastest wall time and
        the least CPU time are kept, the largest memory, and whether every repeat wrote the
        same files (sha256).
    workdir : path, optional
        Where maps and outputs go (default a temporary folder, removed at the end).
    on_step : callable, optional
        Called with the result so far and the run just made, after each run (to save
        partial figures).

    Returns
    -------
    dict
        ``{"config", "objects", "runs", "batch", "finished"}``; ``runs`` has one entry per
        (count, method) with the measured subprocess, its files' checks and sha256.
    """
    from slicerecon.data.body import BODY_SHAPE, BODY_SPACING
    from slicerecon.reconstruct import DEFAULT_METHOD

    shape = tuple(BODY_SHAPE if shape is None else shape)
    spacing = tuple(BODY_SPACING if spacing is None else spacing)
    counts = sorted(int(n) for n in counts)
    methods = list(dict.fromkeys(methods or [DEFAULT_METHOD, REFERENCE]))
    batch_labels = max(counts) if batch_labels is None else int(batch_labels)
    batch_methods = list(methods if batch_methods is None else batch_methods)
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="slicerecon-scale-")
        workdir = tmp.name
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    result = {"config": {"counts": counts, "seed": seed, "shape": list(shape),
                         "spacing": list(spacing), "methods": methods, "batch": batch,
                         "batch_labels": batch_labels, "batch_methods": batch_methods,
                         "batch_workers": batch_workers, "repeat": int(repeat),
                         "default_method": DEFAULT_METHOD, "reference": REFERENCE},
              "runs": [], "batch": [], "finished": False}
    try:
        t0 = time.perf_counter()
        paths, objects = write_maps(work, counts=counts + ([batch_labels] if batch else []),
                                    seed=seed, shape=shape, spacing=spacing)
        result["generate_write_s"] = time.perf_counter() - t0
        result["objects"] = [{"label": o.label, "kind": o.kind, "variant": o.variant,
                              "box": [list(b) for b in o.box], "voxels": o.voxels}
                             for o in objects]
        env = cli_env()
        cache: dict = {}
        for n in counts:
            for rep in range(int(repeat)):  # repeats interleaved: methods in turn, again
                for m in methods:
                    out = work / f"cli_{n}_{m}" / f"run{rep}"
                    out.mkdir(parents=True)
                    run = run_measured(cli_command(paths[n], out, m), env=env, cwd=work)
                    files = outputs_by_label(out)
                    if rep == 0:
                        run.update(labels=n, method=m, lines=label_lines(run["stdout"]),
                                   checks=check_files(files, cache), seconds_all=[],
                                   cpu_all=[], repeats_identical=True)
                        result["runs"].append(run)
                        best = run
                    else:  # the fastest run's figures; every repeat's files the same
                        best = _run(result, n, m)
                        same = {lab: sha256(f) for lab, f in files.items()} == \
                            {lab: c["sha256"] for lab, c in best["checks"].items()}
                        best["repeats_identical"] &= same
                        best["returncode"] = best["returncode"] or run["returncode"]
                        for k in ("maxrss_mib", "tree_peak_mib"):
                            best[k] = max(best[k], run[k])
                    best["seconds_all"].append(run["seconds"])
                    best["cpu_all"].append(run["cpu_s"])
                    best["seconds"] = min(best["seconds_all"])
                    best["cpu_s"] = min(best["cpu_all"])
                    if on_step:
                        on_step(result, run | {"labels": n, "method": m})
            if batch and n == batch_labels:  # right after the main command's runs of n
                _run_batch(result, paths[n], work, n, batch_methods, batch_workers, env,
                           on_step)
        if batch and batch_labels not in counts:
            _run_batch(result, paths[batch_labels], work, batch_labels, batch_methods,
                       batch_workers, env, on_step)
        result["finished"] = True
        return result
    finally:
        if tmp is not None:
            tmp.cleanup()


def _run_batch(result, map_path, work, n, methods, workers, env, on_step) -> None:
    """``slicerecon batch`` on the map of ``n`` labels for each method; the sha256 of each
    output in ``result["batch"]``."""
    for m in methods:
        out = work / f"batch_{n}_{m}"
        run = run_measured(batch_command(map_path, out, m, workers), env=env, cwd=work)
        run.update(labels=n, method=m,
                   sha256={lab: sha256(p) for lab, p in outputs_by_label(out).items()})
        result["batch"].append(run)
        if on_step:
            on_step(result, run)


# ---------------------------------------------------------------- the report


def _run(result, n, m):
    for r in result["runs"]:
        if r["labels"] == n and r["method"] == m:
            return r
    return None


def summarize(result) -> dict:
    """The figures the report states: per run, ratios, growth, validity and batch identity."""
    cfg = result["config"]
    methods, ref = cfg["methods"], cfg["reference"]
    objs = {o["label"]: o for o in result.get("objects", [])}
    rows = []
    for r in result["runs"]:
        n, m = r["labels"], r["method"]
        checks = r["checks"]
        rows.append({
            "labels": n, "method": m, "returncode": r["returncode"], "seconds": r["seconds"],
            "per_label_s": r["seconds"] / n, "cpu_s": r.get("cpu_s"),
            "per_label_cpu_s": None if r.get("cpu_s") is None else r["cpu_s"] / n,
            "repeats": len(r.get("seconds_all") or [r["seconds"]]),
            "repeats_identical": r.get("repeats_identical", True),
            "maxrss_mib": r["maxrss_mib"],
            "tree_peak_mib": r["tree_peak_mib"], "files": len(checks),
            "valid": sum(c["ok"] for c in checks.values()),
            "invalid": sorted(lab for lab, c in checks.items() if not c["ok"]),
            "missing": sorted(set(range(1, n + 1)) - set(checks)),
            "faces": sum(c["faces"] for c in checks.values()),
            "label_seconds": sum(s for _, s in r["lines"].values()),
            "largest_box": max((box_voxels_d(objs[lab]) for lab in range(1, n + 1)
                                if lab in objs), default=0)})
    ratios, ratios_cpu = {}, {}
    for n in cfg["counts"]:
        ref_run = _run(result, n, ref)
        for m in methods:
            run = _run(result, n, m)
            if m != ref and run and ref_run:
                ratios.setdefault(m, {})[n] = run["seconds"] / ref_run["seconds"]
                if run.get("cpu_s") and ref_run.get("cpu_s"):
                    ratios_cpu.setdefault(m, {})[n] = run["cpu_s"] / ref_run["cpu_s"]
    growth, growth_cpu = {}, {}
    for m in methods:
        done = [row for row in rows if row["method"] == m]
        if len(done) >= 2:
            first = done[0]
            growth[m] = {row["labels"]: row["per_label_s"] / first["per_label_s"]
                         for row in done}
            if all(row["per_label_cpu_s"] for row in done):
                growth_cpu[m] = {row["labels"]: row["per_label_cpu_s"]
                                 / first["per_label_cpu_s"] for row in done}
    # nested maps: the first labels' files at a larger count against those at a smaller
    nested = {}
    for m in methods:
        done = [r for r in result["runs"] if r["method"] == m]
        same = differ = 0
        for small, big in zip(done, done[1:]):
            for lab, c in small["checks"].items():
                other = big["checks"].get(lab)
                if other is not None:
                    same += other["sha256"] == c["sha256"]
                    differ += other["sha256"] != c["sha256"]
        nested[m] = {"identical": same, "different": differ}
    batch = []
    for b in result.get("batch", []):
        cli = _run(result, b["labels"], b["method"])
        cli_sha = {lab: c["sha256"] for lab, c in cli["checks"].items()} if cli else {}
        labs = sorted(set(cli_sha) | set(b["sha256"]))
        batch.append({"labels": b["labels"], "method": b["method"],
                      "returncode": b["returncode"], "seconds": b["seconds"],
                      "to_cli": b["seconds"] / cli["seconds"] if cli else None,
                      "cpu_s": b.get("cpu_s"), "maxrss_mib": b["maxrss_mib"],
                      "tree_peak_mib": b["tree_peak_mib"],
                      "files": len(b["sha256"]),
                      "identical": sum(cli_sha.get(lab) == b["sha256"].get(lab) for lab in labs),
                      "different": sorted(lab for lab in labs
                                          if cli_sha.get(lab) != b["sha256"].get(lab))})
    # where the time goes: the command's own per-label times, summed by kind, largest count
    by_kind = {}
    kind_of = {lab: o["kind"] for lab, o in objs.items()}
    top = max((r["labels"] for r in result["runs"]), default=None)
    for r in result["runs"]:
        if r["labels"] != top:
            continue
        for lab, (faces, sec) in r["lines"].items():
            cell = by_kind.setdefault(kind_of.get(lab, "?"), {}).setdefault(
                r["method"], {"labels": 0, "seconds": 0.0, "faces": 0})
            cell["labels"] += 1
            cell["seconds"] += sec
            cell["faces"] += faces
    return {"rows": rows, "ratios": ratios, "ratios_cpu": ratios_cpu, "growth": growth,
            "growth_cpu": growth_cpu, "nested": nested, "batch": batch,
            "by_kind": {"labels": top, "kinds": by_kind}}


def box_voxels_d(obj: dict) -> int:
    """Voxels of an object's bounding box (an object of the result's ``objects``)."""
    out = 1
    for a, b in obj["box"]:
        out *= b - a
    return out


def _kinds_table(result, counts) -> list[str]:
    objs = result.get("objects", [])
    kinds = ["organ", "bone", "vessel", "gland"]
    lines = ["| labels | " + " | ".join(kinds) + " | voxels labelled | largest box (Z, Y, X) |",
             "|---" * (len(kinds) + 3) + "|"]
    for n in counts:
        sub = [o for o in objs if o["label"] <= n]
        if not sub:
            continue
        big = max(sub, key=box_voxels_d)
        dims = tuple(b - a for a, b in big["box"])
        cells = [str(sum(o["kind"] == k for o in sub)) for k in kinds]
        lines.append(f"| {n} | " + " | ".join(cells)
                     + f" | {sum(o['voxels'] for o in sub)} | {dims} ({big['kind']} "
                       f"{big['label']}) |")
    return lines


def report(result, *, command: str, revision: str, date: str,
           figure: str | None = None) -> list[str]:
    """The markdown page (lines) of a result; ``figure``: the map's PNG, relative to the
    page."""
    cfg = result["config"]
    s = summarize(result)
    methods, ref = cfg["methods"], cfg["reference"]
    Z, Y, X = cfg["shape"]
    dz, dy, dx = cfg["spacing"]
    lines = ["# A whole-body label map on one machine", "",
             "Written by `pipelines/bench_scale.py`; do not edit by hand.", "",
             f"    {command}", "",
             f"Code: git {revision}. Date: {date}. {machine_line()}; the cores were shared "
             "with other work (the runs were niced), so times are indicative and the ratios "
             "(measured in the same run, interleaved) are the figures to read.", ""]
    if not result.get("finished"):
        lines += ["**Partial: the run had not finished when this page was written; the "
                  "figures are those of the runs that did.**", ""]
    lines += [f"Input: `slicerecon.data.body.body_label_map(seed={cfg['seed']})`, "
              f"{Z} x {Y} x {X} voxels at {dz:g} x {dy:g} x {dx:g} mm (dz x dy x dx), written as "
              "NIfTI (`.nii.gz`); the maps of the first "
              + ", ".join(str(n) for n in cfg["counts"])
              + " labels (nested subsets of one map; kinds interleaved in label order). "
              "Organs are unions of ellipsoids, one in three with a closed cavity and one in "
              "three with a tunnel along z; long bones are tubes along z, every other one "
              "hollow; vessels are curved tubes 1 to 3 voxels in radius, every third "
              "branching; glands are small ellipsoids of one to six slices. The objects are "
              "scattered at random where they meet no other, not at anatomical places: the "
              "map has a whole-body CT segmentation's size and variety of shapes, not its "
              "anatomy.", ""]
    if figure:
        lines += [f"![The map's labels, front and side, coloured by kind]({figure})", ""]
    lines += _kinds_table(result, cfg["counts"]) + [""]
    lines += ["Each run is `python -m slicerecon MAP --all-labels -o DIR/out.ply --method M` in "
              "a fresh subprocess, started by a small launcher process. Time: its wall time "
              "(start-up, reading, every label, writing). Peak RSS: `ru_maxrss` of the "
              "`rusage` `os.wait4` returns to the launcher for the command (the largest "
              "resident set of the command or a process it reaped; the launcher keeps the "
              "benchmark's own memory out of it, which a child started straight from the "
              "benchmark by vfork would inherit as a floor); tree peak: the largest sum of "
              "resident sets over the command's process tree, polled by psutil every 0.2 s. "
              "Valid: `slicerecon.mesh.checks.check_mesh` passes on the file "
              "read back (watertight, 2-manifold, outward, no self-intersection, no "
              "degenerate face).", "",
              "| labels | method | exit | wall s | CPU s | wall s per label | CPU s per label "
              "| growth per label, wall / CPU | peak RSS MiB | tree peak MiB | files | valid "
              "| faces | sum of label s |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in s["rows"]:
        g = s["growth"].get(row["method"], {}).get(row["labels"])
        gc = s["growth_cpu"].get(row["method"], {}).get(row["labels"])
        cpu, cpl = row["cpu_s"], row["per_label_cpu_s"]
        lines.append(f"| {row['labels']} | {row['method']} | {row['returncode']} | "
                     f"{row['seconds']:.1f} | {'' if cpu is None else f'{cpu:.1f}'} | "
                     f"{row['per_label_s']:.2f} | {'' if cpl is None else f'{cpl:.2f}'} | "
                     f"{'' if g is None else f'{g:.2f}x'}"
                     f"{'' if gc is None else f' / {gc:.2f}x'} | {row['maxrss_mib']:.0f} | "
                     f"{row['tree_peak_mib']:.0f} | {row['files']} | {row['valid']} | "
                     f"{row['faces']} | {row['label_seconds']:.1f} |")
    reps = cfg.get("repeat", 1)
    lines += ["", f"Wall s and CPU s: the least of {reps} run(s) of each count and method "
              "(repeats interleaved); CPU s is user + system time from the same `rusage` (of "
              "the command and the processes it reaped), which other work on shared cores "
              "disturbs less than wall time. Memory: the largest over the repeats. Sum of "
              "label s: the per-label times the command prints."]
    if reps > 1:
        same = all(row["repeats_identical"] for row in s["rows"])
        lines[-1] += (" Every repeat wrote byte-identical files." if same else
                      " **Some repeats wrote different files.**")
    kinds = s["by_kind"]["kinds"]
    if kinds:
        others = [m for m in methods if m != ref]
        head = " | ".join(f"{m} s | {m} faces" for m in methods)
        lines += ["", f"Where the time goes at {s['by_kind']['labels']} labels: the per-label "
                  "times the command prints, summed by kind.", "",
                  "| kind | labels | " + head
                  + "".join(f" | {m} / {ref}" for m in others) + " |",
                  "|---|---|" + "---|---|" * len(methods) + "---|" * len(others)]
        for k in ("organ", "bone", "vessel", "gland"):
            if k not in kinds:
                continue
            c = kinds[k]
            n = max(v["labels"] for v in c.values())
            cells = " | ".join(f"{c[m]['seconds']:.1f} | {c[m]['faces']}" if m in c else " | "
                               for m in methods)
            ratio = "".join(f" | {c[m]['seconds'] / c[ref]['seconds']:.2f}x"
                            if m in c and ref in c and c[ref]["seconds"] > 0 else " | "
                            for m in others)
            lines.append(f"| {k} | {n} | {cells}{ratio} |")
    lines += ["", "## Against the targets", ""]
    for m, by_n in s["ratios"].items():
        cells = ", ".join(f"{n} labels {r:.2f}x" for n, r in by_n.items())
        cpu = s["ratios_cpu"].get(m, {})
        cpu_cells = ", ".join(f"{n} labels {r:.2f}x" for n, r in cpu.items())
        lines.append(f"- **Time {m} / {ref}** (same run), wall: {cells}"
                     + (f"; CPU: {cpu_cells}" if cpu_cells else "")
                     + f"; the speed issue's target is at most {RATIO_TARGET:g}x.")
    peak = max((row["maxrss_mib"] for row in s["rows"]), default=0.0)
    tree = max((row["tree_peak_mib"] for row in s["rows"]), default=0.0)
    lines.append(f"- **Peak memory**: largest peak RSS {peak:.0f} MiB, largest tree peak "
                 f"{tree:.0f} MiB, against a target of {MEMORY_TARGET_MIB:.0f} MiB "
                 f"({'met' if max(peak, tree) < MEMORY_TARGET_MIB else 'missed'}).")
    for m in methods:
        done = [row for row in s["rows"] if row["method"] == m]
        if len(done) >= 2:
            a, b = done[0], done[-1]
            lines.append(f"- **Memory with the labels, {m}**: peak RSS {a['maxrss_mib']:.0f} "
                         f"MiB at {a['labels']} labels, {b['maxrss_mib']:.0f} MiB at "
                         f"{b['labels']} ({b['maxrss_mib'] / a['maxrss_mib']:.2f}x for "
                         f"{b['labels'] / a['labels']:.0f}x the labels; largest label box "
                         f"{a['largest_box']} and {b['largest_box']} voxels).")
    for m, g in s["growth"].items():
        last = max(g)
        gc = s["growth_cpu"].get(m, {}).get(last)
        worst = max(g[last], gc or 0.0)
        lines.append(f"- **Growth, {m}**: seconds per label at {last} labels are "
                     f"{g[last]:.2f}x those at {min(g)} (wall)"
                     + (f", {gc:.2f}x (CPU)" if gc is not None else "")
                     + f" ({'at most linear' if worst <= LINEAR_SLACK else 'more than linear'}"
                     f", taking {LINEAR_SLACK:.2f}x as the slack of a linear cost).")
    n_files = sum(row["files"] for row in s["rows"])
    n_valid = sum(row["valid"] for row in s["rows"])
    missing = sum(len(row["missing"]) for row in s["rows"])
    lines.append(f"- **Valid outputs**: {n_valid} of {n_files} files pass `check_mesh`; "
                 f"{missing} label(s) without a file.")
    for row in s["rows"]:
        if row["invalid"] or row["missing"]:
            lines.append(f"  - {row['labels']} labels, {row['method']}: invalid "
                         f"{row['invalid'] or 'none'}, missing {row['missing'] or 'none'}")
    for m, nst in s["nested"].items():
        if nst["identical"] + nst["different"]:
            lines.append(f"- **Nested maps, {m}**: a label's file from a map of more labels "
                         f"is byte-identical to its file from the smaller map in "
                         f"{nst['identical']} of {nst['identical'] + nst['different']} cases.")
    if not cfg["batch"]:
        lines.append("- **Batch**: not run (`--no-batch`).")
    elif not s["batch"]:
        lines.append("- **Batch**: not reached.")
    for b in s["batch"]:
        lines.append(f"- **Batch, {b['labels']} labels, {b['method']}** "
                     f"(`slicerecon batch MAP --out DIR --method {b['method']} --workers "
                     f"{cfg['batch_workers']}`, local Dask cluster): exit {b['returncode']}, "
                     f"{b['seconds']:.1f} s wall"
                     + ("" if b["to_cli"] is None else
                        f" ({b['to_cli']:.2f}x the main command's)")
                     + ("" if b.get("cpu_s") is None else f", {b['cpu_s']:.1f} s CPU (the "
                        "client; workers the cluster closes may be left out)")
                     + f", peak RSS {b['maxrss_mib']:.0f} MiB, tree peak "
                     f"{b['tree_peak_mib']:.0f} MiB; {b['identical']} of {b['files']} files "
                     f"byte-identical (sha256) to the main command's"
                     + (f"; different or missing: {b['different']}" if b["different"] else "")
                     + ".")
    lines += earlier_lines(result)
    return lines


def attach_earlier(result, earlier, head) -> None:
    """Put the batch runs of an earlier result (``earlier``, read with :func:`read_result`,
    ``head`` its header) into ``result["earlier"]``, with the sha256 of its main command's
    files, so the page can state them and whether this run wrote the same files."""
    s = summarize(earlier)
    result["earlier"] = {
        "revision": head["revision"], "date": head["date"], "command": head["command"],
        "batch": s["batch"], "batch_workers": earlier["config"].get("batch_workers"),
        "cli_sha256": [{"labels": r["labels"], "method": r["method"],
                        "sha256": {lab: c["sha256"] for lab, c in r["checks"].items()}}
                       for r in earlier["runs"]]}


def earlier_lines(result) -> list[str]:
    """The page's lines on an earlier run's batch figures (:func:`attach_earlier`)."""
    e = result.get("earlier")
    if not e:
        return []
    same = total = 0
    for old in e["cli_sha256"]:
        run = _run(result, old["labels"], old["method"])
        if run is None:
            continue
        for lab, digest in old["sha256"].items():
            total += 1
            same += run["checks"].get(int(lab), {}).get("sha256") == digest
    lines = ["", "## Batch on the whole map, from another run", "",
             f"`{e['command']}` at git {e['revision']} ({e['date']}), the same map and "
             f"methods, ran `slicerecon batch` on the map of every label. This run's main "
             f"command wrote {same} of {total} files byte-identical to that run's, so its "
             "batch identity holds for these files too. (That run measured peak memory "
             "without the launcher, so its peak RSS figures carry the benchmark's own peak as "
             "a floor and are left out here.)", ""]
    for b in e["batch"]:
        lines.append(f"- **Batch, {b['labels']} labels, {b['method']}** "
                     f"({e.get('batch_workers')} local Dask workers): "
                     f"exit {b['returncode']}, {b['seconds']:.1f} s wall"
                     + ("" if b.get("to_cli") is None else
                        f" ({b['to_cli']:.2f}x that run's main command)")
                     + f", tree peak {b['tree_peak_mib']:.0f} MiB; {b['identical']} of "
                       f"{b['files']} files byte-identical (sha256) to the main command's"
                     + (f"; different or missing: {b['different']}" if b["different"] else "")
                     + ".")
    return lines


def write_report(result, out: Path, *, command: str, revision: str, date: str,
                 figure=None) -> None:
    """Write the page ``out`` and the JSON beside it (``.json``), each atomically; ``figure``
    (a path) is linked from the page."""
    rel = None if figure is None else os.path.relpath(figure, Path(out).resolve().parent)
    text = "\n".join(report(result, command=command, revision=revision, date=date,
                            figure=rel)) + "\n"
    data = {"revision": revision, "date": date, "machine": machine_line(),
            "command": command, "summary": summarize(result),
            **{k: v for k, v in result.items() if k != "runs"},
            "runs": [{k: v for k, v in r.items() if k not in ("stdout",)}
                     for r in result["runs"]]}
    for path, body in ((out, text), (out.with_suffix(".json"),
                                     json.dumps(data, indent=1, default=str) + "\n")):
        tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
        tmp.write_text(body, encoding="utf-8")
        os.replace(tmp, path)


def read_result(path) -> tuple[dict, dict]:
    """A result and its header (``revision``, ``date``, ``command``) from the JSON that
    :func:`write_report` wrote (label keys back to int)."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    head = {k: data[k] for k in ("revision", "date", "command")}
    result = {k: data[k] for k in ("config", "objects", "batch", "finished", "runs")}
    if "earlier" in data:
        result["earlier"] = data["earlier"]
    for r in result["runs"]:
        r["checks"] = {int(k): v for k, v in r["checks"].items()}
        r["lines"] = {int(k): tuple(v) for k, v in r["lines"].items()}
    for b in result["batch"]:
        b["sha256"] = {int(k): v for k, v in b["sha256"].items()}
    return result, head


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--labels", type=int, nargs="+", default=[25, 50, 100],
                    help="label counts (maps of the first N labels)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, nargs=3, metavar=("Z", "Y", "X"), default=None,
                    help="voxels (default 300 512 512); a smaller size for a smoke run")
    ap.add_argument("--methods", nargs="+", default=None,
                    help="methods (default: the default method and mc-smooth)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "scale.md",
                    help="the page to write; the JSON goes beside it")
    ap.add_argument("--no-batch", action="store_true", help="skip the slicerecon batch runs")
    ap.add_argument("--batch-labels", type=int, default=None,
                    help="label count of the map run through batch (default: the largest)")
    ap.add_argument("--batch-methods", nargs="+", default=None,
                    help="methods run through batch (default: --methods)")
    ap.add_argument("--batch-workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs of the main command per count and method (the fastest kept)")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "img" / "scale_map.png",
                    help="PNG of the map's two projections, coloured by kind")
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--workdir", type=Path, default=None,
                    help="keep maps and outputs here (default: a temporary folder)")
    ap.add_argument("--report", type=Path, default=None, metavar="JSON",
                    help="measure nothing: rewrite --out from a JSON this script wrote and "
                         "print its figures")
    ap.add_argument("--earlier", type=Path, default=None, metavar="JSON",
                    help="with --report: also state the batch runs of another run's JSON "
                         "and whether this run's files are the same")
    args = ap.parse_args(argv)
    if args.report is not None:
        result, head = read_result(args.report)
        if args.earlier is not None:
            attach_earlier(result, *read_result(args.earlier))
        figure = None if args.no_figure else args.figure.resolve()
        write_report(result, args.out, figure=figure, **head)
        lines = report(result, **head)
        print("\n".join(lines[lines.index("## Against the targets"):]))
        return 0
    revision = git_revision()
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    command = "python pipelines/bench_scale.py " + shlex.join(
        sys.argv[1:] if argv is None else list(argv))
    command = command.strip()

    figure = None if args.no_figure else args.figure.resolve()

    def save(result, run):
        write_report(result, args.out, command=command, revision=revision, date=date,
                     figure=figure)
        print(f"{run['labels']} labels, {run['method']}"
              f"{' (batch)' if 'sha256' in run else ''}: {run['seconds']:.1f} s, peak RSS "
              f"{run['maxrss_mib']:.0f} MiB, exit {run['returncode']}", flush=True)

    result = run_benchmark(counts=args.labels, seed=args.seed, shape=args.size,
                           methods=args.methods, batch=not args.no_batch,
                           batch_labels=args.batch_labels, batch_methods=args.batch_methods,
                           batch_workers=args.batch_workers, repeat=args.repeat,
                           workdir=args.workdir, on_step=save)
    write_report(result, args.out, command=command, revision=revision, date=date,
                 figure=figure)
    if figure is not None:
        from slicerecon.data.body import body_label_map

        cfg = result["config"]
        labels, objects = body_label_map(shape=cfg["shape"], spacing=cfg["spacing"],
                                         n_labels=len(result["objects"]), seed=cfg["seed"])
        map_figure(labels, objects, figure, cfg["spacing"])
    lines = report(result, command=command, revision=revision, date=date)
    print("\n".join(lines[lines.index("## Against the targets"):]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
