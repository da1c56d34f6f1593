"""What the commands share: the parser, exit codes, errors and warnings as one line, the
stack options of the main command and ``batch``, and worker processes that print warnings
as the command line does."""

from __future__ import annotations

import argparse
import sys

from ..errors import SliceReconError, SpacingError
from ..surface.methods import loft_options

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_INTERRUPTED", "Parser",
           "print_error", "show_warning", "stderr_is_tty", "fallback_note",
           "add_stack_arguments", "parse_spacing", "stack_options", "run_in_workers"]

#: Exit codes: success; some tasks failed (``batch``); bad input or options; Ctrl-C.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: a usage error raises :class:`SliceReconError`, which
    :func:`slicerecon.cli.app.main` prints as one line with exit code 2."""

    def error(self, message):
        raise SliceReconError(f"{message} (see '{self.prog} --help')")


def print_error(exc) -> int:
    """Print ``slicerecon: error: <exc>`` on stderr (one line) and return :data:`EXIT_USAGE`."""
    print(f"slicerecon: error: {exc}", file=sys.stderr)
    return EXIT_USAGE


def show_warning(message, category, filename, lineno, file=None, line=None):
    """A :func:`warnings.showwarning` that prints ``slicerecon: warning: <message>``."""
    print(f"slicerecon: warning: {message}", file=sys.stderr)


def stderr_is_tty() -> bool:
    """Whether stderr is a terminal (progress bars are drawn only there)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def fallback_note(made_by: str, requested: str, why: str | None) -> str:
    """``made by sbi, not circular: why``: the method that made a surface, where it is not
    the one asked for.

    >>> fallback_note("sbi", "circular", "no contour to loft")
    'made by sbi, not circular: no contour to loft'
    """
    return f"made by {made_by}, not {requested}" + (f": {why}" if why else "")


def add_stack_arguments(p, *, spacing_help: str, spacing_nargs="+") -> None:
    """Add the options the main command and ``batch`` share: ``--spacing`` and the loft's.

    ``--spacing DZ DY DX`` (mm), ``--frames N``, ``--cap {smooth,flat,none}``,
    ``--smooth``/``--no-smooth`` (``smooth``) and ``--pixel-true``/``--no-pixel-true``
    (``pixel_true``); read them back with :func:`stack_options`.  ``batch``
    takes exactly three spacing numbers (``spacing_nargs=3``), so that its input patterns
    may follow them; the main command takes any count and names the input in the error.
    """
    p.add_argument("--spacing", nargs=spacing_nargs, default=None,
                   metavar=("DZ", "DY", "DX") if spacing_nargs == 3 else "D", help=spacing_help)
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="loft methods: in-between steps per slab (default: rows half a contour "
                        "sample apart along the trajectories)")
    p.add_argument("--cap", choices=("smooth", "flat", "none"), default="smooth",
                   help="loft methods: how objects and holes close where they start or end "
                        "(default: smooth, within one slice spacing, as far as the trend of "
                        "the region's area over its last slices puts the end)")
    p.add_argument("--smooth", dest="smooth", action=argparse.BooleanOptionalAction,
                   default=True,
                   help="loft methods: smooth the contours below the pixel scale (default); "
                        "--no-smooth lofts the raw marching-squares contours")
    p.add_argument("--pixel-true", dest="pixel_true", action=argparse.BooleanOptionalAction,
                   default=True,
                   help="loft methods: hold the smoothed contours true to the pixels, every "
                        "pixel centre of the label inside and every other outside, so the "
                        "surface gives each slice back (default); --no-pixel-true keeps the "
                        "smoothing alone, which cuts pixel corners and one-pixel spurs")


def parse_spacing(values, source: str | None = None):
    """``--spacing`` as ``(dz, dy, dx)`` float mm, or None when it was not given.

    Raises
    ------
    SpacingError
        Not three finite numbers > 0; the message starts with ``source`` where given.
    """
    if values is None:
        return None
    from ..io.volume import validate_spacing

    where = f"{source}: " if source else ""
    try:
        nums = [float(v) for v in values]
    except ValueError:
        raise SpacingError(f"{where}--spacing takes three numbers DZ DY DX in mm; "
                           f"got {' '.join(values)}") from None
    try:
        return validate_spacing(nums, name="--spacing")
    except SpacingError as exc:
        raise SpacingError(f"{where}{exc}") from None


def stack_options(args, *, source: str | None = None):
    """``(spacing, options)`` from the arguments :func:`add_stack_arguments` added.

    ``spacing`` as :func:`parse_spacing`; ``options`` as
    :func:`slicerecon.surface.methods.loft_options` for ``args.method`` (``progress`` off).
    """
    options = loft_options(args.method, frames=args.frames, cap=args.cap, smooth=args.smooth,
                           pixel_true=args.pixel_true)
    return parse_spacing(args.spacing, source), options


def run_in_workers(task, items, *, workers: int, shared, cost=None, show: bool = False,
                   desc: str = "items") -> list:
    """:func:`slicerecon.workers.run_in_workers`, the workers printing warnings as the
    command line does (:func:`show_warning`)."""
    from ..workers import run_in_workers as run

    return run(task, items, workers=workers, shared=shared, cost=cost, show=show, desc=desc,
               show_warning=show_warning)
