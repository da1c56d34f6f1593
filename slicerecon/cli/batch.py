"""The ``slicerecon batch`` subcommand: many stacks, every label, on Dask distributed.

``slicerecon batch 'inputs/*.nii.gz' --out DIR`` reconstructs each label of each matching file
as its own task on a Dask cluster (a local one of ``--workers`` processes, or the scheduler at
``--scheduler ADDRESS``), with a progress bar over finished tasks.  Meshes are written as
``DIR/<file stem>_<label>[_<name>].<format>``, byte-identical to ``slicerecon FILE -o OUT
--label N``; ``DIR/summary.csv`` has one row per task.  A DICOM RTSTRUCT among the inputs
gives one task per ROI (label: ROI Number, name: ROI Name), lofted from its contours as
``slicerecon FILE -o OUT --roi N`` lofts it.  Rerunning skips the outputs that
exist, and merges its rows into ``summary.csv`` by (input, label, method asked for)
(:func:`slicerecon.batch.merge_summary`) instead of overwriting the earlier rows.  Exit
code 0 when every task succeeded or was skipped, 1 when some failed (see the summary), 2
for bad options or a pattern that matches nothing.  A surface that a loft could not make,
and a volumetric method made instead, is named with both methods and why, in the summary
(``method``, ``method_requested``, ``loft_failed``) and in a line printed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import SliceReconError
from .common import EXIT_FAILED, EXIT_OK, fallback_note

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``batch`` subparser to an ``argparse`` subparsers object and return it."""
    from .common import add_stack_arguments
    from ..reconstruct import DEFAULT_METHOD

    p = subparsers.add_parser(
        "batch", prog="slicerecon batch",
        help="reconstruct many stacks, one Dask task per (file, label), resumable",
        description="Reconstruct every label of every input on Dask distributed: one task per "
                    "(file, label), outputs DIR/<stem>_<label>[_<name>].<format> identical to "
                    "single runs, DIR/summary.csv with a row per task (ok, skipped, failed). "
                    "A DICOM RTSTRUCT input gives one task per ROI (ROI Number and Name), "
                    "lofted from its contours as 'slicerecon FILE --roi N' lofts it (an ROI "
                    "with contours on one plane only is a skipped row). A rerun skips "
                    "outputs that exist and merges its rows into summary.csv by (input, "
                    "label, method). Exit code 1 if a task failed.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="glob pattern(s) or files, e.g. 'inputs/*.nii.gz' (quote the pattern); "
                        "stacks and RTSTRUCT .dcm files may be mixed")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (made if missing)")
    p.add_argument("--labels", default="all", metavar="LIST",
                   help="labels to reconstruct in each file: 'all' (default), numbers like "
                        "1,2,5-7 (for an RTSTRUCT, ROI Numbers) and/or names (label names the "
                        "file carries, RTSTRUCT ROI Names, e.g. GTV,PTV-1)")
    p.add_argument("--method", default=DEFAULT_METHOD,
                   help=f"reconstruction method (default: {DEFAULT_METHOD})")
    p.add_argument("--format", default="ply", metavar="EXT",
                   help="mesh format: ply (default), stl, obj, vtp, vtk")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local cluster (default: number of CPUs, at "
                        "most 8); one thread each")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="use the running Dask scheduler at ADDRESS (e.g. tcp://host:8786) "
                        "instead of a local cluster; workers must see the same paths")
    add_stack_arguments(p, spacing_nargs=3,
                        spacing_help="voxel spacing in mm for every image, overriding the "
                                     "files' (RTSTRUCT contours keep their patient mm)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary line")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``slicerecon batch`` on parsed arguments; returns the exit code (0, or 1 if a task failed)."""
    from ..batch import parse_labels, run_batch
    from ..reconstruct import check_method

    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SliceReconError("slicerecon batch runs on Dask distributed, which is not "
                              "installed: pip install 'slicerecon[batch]' (dask, distributed)"
                              ) from None

    labels = parse_labels(args.labels, names=True)
    check_method(args.method)
    if args.workers is not None and args.workers < 1:
        raise SliceReconError(f"--workers must be 1 or more; got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise SliceReconError("--workers sizes the local cluster; with --scheduler the "
                              "cluster's own workers run the tasks (give one or the other)")
    from .common import stack_options, stderr_is_tty

    spacing, options = stack_options(args)
    rows = run_batch(args.inputs, args.out, labels=labels, method=args.method,
                     fmt=args.format, options=options, spacing=spacing,
                     scheduler=args.scheduler, workers=args.workers,
                     progress=not args.quiet and stderr_is_tty())
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "skipped", "failed")}
    if not args.quiet:
        _print_summary(args.out, rows, counts)
    return EXIT_FAILED if counts["failed"] else EXIT_OK


def _print_summary(out, rows, counts) -> None:
    """The counts; a line for each surface a loft could not make (the method that made it
    and why), and on stderr one for each failed task."""
    print(f"{out}/summary.csv: {counts['ok']} ok, {counts['skipped']} skipped, "
          f"{counts['failed']} failed")
    for r in rows:
        lab = f" label {r['label']}" if r.get("label") not in (None, "") else ""
        if r.get("method_requested"):
            print(f"  {r['file']}{lab}: "
                  + fallback_note(r["method"], r["method_requested"], r.get("loft_failed")))
        if r["status"] == "failed":
            err, own = r["error"], f"{Path(r['file']).name}: "
            err = err[len(own):] if err.startswith(own) else err
            print(f"  failed: {r['file']}{lab}: {err}", file=sys.stderr)
