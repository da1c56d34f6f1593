"""The ``slicerecon morph`` subcommand: in-between frames of two 2D curves.

``slicerecon morph A B --method circular --frames 7 -o OUT`` reads two curves (``.csv``,
``.npy`` or ``.svg``; see :mod:`slicerecon.io.curve_files`), b-morphs ``A`` into ``B`` and writes
the frames to ``OUT``: ``.svg`` (curves, frames and trajectories, as in the paper's figure 4),
``.npy`` (a ``(frames, k, 2)`` array) or ``.csv`` (``frame,x,y`` rows).
"""

from __future__ import annotations

import argparse

import numpy as np

from ..errors import SliceReconError
from .common import print_error

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``morph`` subparser to an ``argparse`` subparsers object and return it."""
    from ..morph.morphs import MORPHS

    p = subparsers.add_parser(
        "morph", help="in-between frames of two 2D curves (b-morph)",
        description="Morph curve A into curve B and write the in-between frames.")
    p.add_argument("a", metavar="A", help="first curve (.csv, .npy or .svg)")
    p.add_argument("b", metavar="B", help="second curve (.csv, .npy or .svg)")
    p.add_argument("--method", default="circular", choices=sorted(MORPHS),
                   help="morph (default: circular)")
    p.add_argument("--frames", type=int, default=7,
                   help="number of frames, both curves included (default: 7)")
    p.add_argument("--samples", type=int, default=None,
                   help="samples per curve (default: dense uniform resampling; 0 keeps the vertices)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--loops", dest="closed", action="store_const", const=True,
                      help="treat both curves as loops")
    kind.add_argument("--strokes", dest="closed", action="store_const", const=False,
                      help="treat both curves as strokes with shared end points")
    p.add_argument("--trajectories", type=int, default=60,
                   help="trajectories drawn in an SVG output (default: 60)")
    p.add_argument("-o", "--output", required=True, help="output file (.svg, .npy or .csv)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run the ``morph`` subcommand; return the exit code (0 ok, 2 bad input).

    Errors caused by the input are printed as one line, ``slicerecon: error: <message>``.
    """
    from ..io.curve_files import FRAME_SUFFIXES, read_curve, write_frames
    from ..morph.morphs import correspond

    try:
        if args.frames < 2:
            raise SliceReconError(f"--frames must be >= 2; got {args.frames}")
        out = str(args.output)
        if not out.lower().endswith(FRAME_SUFFIXES):
            raise SliceReconError(f"{out}: unknown output format; expected one of "
                                  f"{', '.join(FRAME_SUFFIXES)}")
        A, ca = read_curve(args.a)
        B, cb = read_curve(args.b)
        if args.closed is not None:
            closed = args.closed
        elif ca is not None and cb is not None:
            closed = (ca, cb)
        elif ca is not None or cb is not None:
            known = ca if ca is not None else cb
            closed = (known, known)
        else:
            closed = None
        samples = args.samples
        if samples == 0:
            samples = False
        mo = correspond(A, B, method=args.method, closed=closed, samples=samples,
                        names=(str(args.a), str(args.b)))
        frames = mo.frames(args.frames)
        traj = None
        if out.lower().endswith(".svg") and args.trajectories > 0:
            pick = np.unique(np.linspace(0, len(mo) - 1, min(args.trajectories, len(mo))).round().astype(int))
            traj = mo.path.point(np.linspace(0.0, 1.0, 33))[:, pick]
        write_frames(out, frames, P=mo.P, Q=mo.Q, closed=mo.closed, trajectories=traj)
    except SliceReconError as exc:
        return print_error(exc)
    verdict = mo.compatibility.summary() if mo.compatibility is not None else "no verdict"
    how = (f"curves resampled to {len(mo.P)} and {len(mo.Q)} points" if mo.resampled
           else f"curves of {len(mo.P)} and {len(mo.Q)} points")
    print(f"{out}: {args.frames} frames of {len(mo)} points ({args.method}; {how}); {verdict}")
    return 0
