"""Workers benchmark: the whole frog label map through the CLI, in one process and in several.

``slicerecon frogtissue.mhd --all-labels -q -o DIR/frog.ply --method M --workers W`` is run for
the default method and for ``mc-smooth`` (the reference), each with ``--workers 1`` and
``--workers N`` (default 2, the cores of the machines this project runs on), every run in
a fresh process; then the same for a few large labels alone (``--label L``, default the
skeleton and the stomach), where the workers share one label's pieces.  It prints the wall
time of each run, the speed-up from the workers, the ratio of the default method to the
reference with the same workers, and whether the files are the same, byte for byte,
whatever the number of workers.  Peak memory is the largest resident set of any one
process of the run (the CLI or one of its workers); with workers the machine holds about
that much per worker.

    python pipelines/bench_workers.py                 # writes docs/workers.md
    python pipelines/bench_workers.py --workers 4 --out /tmp/workers.md

Order is fixed (for each method: one process, then the workers), nothing is random.  This
is a benchmark, not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

from _bench import git_revision, machine_line  # pipelines/, the script's folder

ROOT = Path(__file__).resolve().parents[1]
FROG = ROOT.parent / "shared" / "data_real" / "frogtissue" / "frogtissue.mhd"
REFERENCE = "mc-smooth"

#: Runs one command and prints its exit code, wall seconds and the largest resident set of
#: any process it waited for (the CLI, and through it its workers), KiB.
_TIMER = ("import json, resource, subprocess, sys, time\n"
          "t = time.perf_counter()\n"
          "r = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
          "s = time.perf_counter() - t\n"
          "print(json.dumps([r.returncode, s, resource.getrusage(resource.RUSAGE_CHILDREN)"
          ".ru_maxrss, r.stderr.strip().splitlines()[-1:]]))\n")


def run_cli(method: str, workers: int, out_dir: Path, label: int | None = None) -> dict:
    """One CLI run in a fresh process (every label, or ``label`` alone): seconds, peak MiB,
    and a hash of every file written."""
    out_dir.mkdir(parents=True)
    which = ["--all-labels"] if label is None else ["--label", str(label)]
    cmd = [sys.executable, "-m", "slicerecon", str(FROG), *which, "-q",
           "--method", method, "--workers", str(workers), "-o", str(out_dir / "frog.ply")]
    proc = subprocess.run([sys.executable, "-c", _TIMER, *cmd], capture_output=True, text=True,
                          cwd=ROOT, check=True)
    code, seconds, rss_kib, err = json.loads(proc.stdout.strip().splitlines()[-1])
    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out_dir.iterdir())}
    return {"method": method, "workers": workers, "code": code, "seconds": seconds,
            "rss_mib": rss_kib / 1024.0, "files": files, "error": err[0] if err else ""}


def main(argv=None) -> int:
    from slicerecon.reconstruct import DEFAULT_METHOD

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the parallel runs")
    ap.add_argument("--methods", nargs="+", default=[DEFAULT_METHOD, REFERENCE],
                    help="methods; the last is the reference of the ratios")
    ap.add_argument("--single", type=int, nargs="*", default=[13, 15],
                    help="labels also run alone (--label L), whose pieces the workers share")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "workers.md")
    args = ap.parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything
    counts = [1, args.workers]
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for lab in [None, *args.single]:
            for m in args.methods:
                for w in counts:
                    r = runs[(lab, m, w)] = run_cli(m, w, Path(tmp) / f"{lab}_{m}_{w}", lab)
                    print(f"label {lab or 'all'} {m} --workers {w}: {r['seconds']:.1f} s, peak "
                          f"{r['rss_mib']:.0f} MiB, {len(r['files'])} files, exit {r['code']} "
                          f"{r['error']}", flush=True)
    ref = args.methods[-1]
    lines = ["# The frog label map through the CLI, with and without worker processes", "",
             "Written by `pipelines/bench_workers.py`; do not edit by hand.", "",
             "    python pipelines/bench_workers.py", "",
             f"Code: git {git_revision()}. Date: "
             f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M')} UTC. {machine_line()}; "
             "times are one run each on a shared machine, the ratios within a row are the "
             "figures to read.", "",
             "Input: `frogtissue.mhd` (500 x 470 x 136 voxels, 25 labels: the 15 organs and "
             "the stray labels of a few voxels), `slicerecon frogtissue.mhd --all-labels -q "
             "--method M --workers W -o frog.ply`, end to end (start, read, every label, write "
             "one PLY per label). Peak memory: the largest resident set of any one process of "
             "the run, MiB.", "",
             "With every label the workers take one label each (the largest first); with one "
             "label (`--label L`) a loft method makes its independent pieces (ball-maps, "
             "shape-based pieces, level-set speeds, medial targets) and its self-intersection "
             "test in them (`docs/methods.md`, worker processes).", "",
             "| labels | method | workers | seconds | peak MiB | files | exit | speed-up from "
             f"workers | ratio to {ref}, same workers | same bytes as 1 worker |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    first = args.methods[0]
    bold = []
    for lab in [None, *args.single]:
        what = "all 25" if lab is None else f"{lab} alone"
        for m in args.methods:
            for w in counts:
                r = runs[(lab, m, w)]
                one = runs[(lab, m, 1)]
                speed = one["seconds"] / r["seconds"]
                ratio = r["seconds"] / runs[(lab, ref, w)]["seconds"]
                same = "yes" if r["files"] == one["files"] else "NO"
                lines.append(f"| {what} | {m} | {w} | {r['seconds']:.1f} | {r['rss_mib']:.0f} | "
                             f"{len(r['files'])} | {r['code']} | {speed:.2f}x | {ratio:.2f} | "
                             f"{same} |")
        one, many = runs[(lab, first, 1)]["seconds"], runs[(lab, first, args.workers)]["seconds"]
        bold.append(f"{what}: {first} {one / many:.2f}x faster with {args.workers} workers, "
                    f"ratio to {ref} {one / runs[(lab, ref, 1)]['seconds']:.1f} with one "
                    f"process, {many / runs[(lab, ref, args.workers)]['seconds']:.1f} with "
                    f"{args.workers} workers each")
    lines += ["", "**" + "; ".join(bold) + ".**", ""]
    text = "\n".join(lines)
    print(text)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
