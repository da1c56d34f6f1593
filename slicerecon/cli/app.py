"""The ``slicerecon`` command line: :func:`main`.

``slicerecon INPUT -o OUTPUT`` reconstructs a surface (:mod:`.reconstruct`); ``slicerecon
help [COMMAND]`` prints the help of the main command or of a command; ``slicerecon
COMMAND ...`` runs one of the :data:`SUBCOMMANDS`, each a module of this package with
``add_parser(subparsers)`` and ``run(args)``.  Errors caused by the input or the options
print one line, ``slicerecon: error: ...``, and exit with code 2; no output file is left
behind.
"""

from __future__ import annotations

import sys
import warnings

from ..errors import SliceReconError
from . import batch, compare, info, measure, methods, morph, reconstruct, view
from .common import EXIT_INTERRUPTED, Parser, print_error, show_warning

__all__ = ["main", "SUBCOMMANDS"]

#: The subcommands: name -> module with ``add_parser(subparsers)`` and ``run(args)``.
SUBCOMMANDS = {
    "methods": methods,
    "info": info,
    "compare": compare,
    "measure": measure,
    "view": view,
    "batch": batch,
    "morph": morph,
}


def _run_subcommand(name: str, argv) -> int:
    """Parse ``slicerecon NAME ARGV`` with the subcommand's own parser and run it."""
    module = SUBCOMMANDS[name]
    parser = Parser(prog="slicerecon")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    module.add_parser(sub)
    args = parser.parse_args([name, *argv])
    return int(module.run(args) or 0)


def _help(argv) -> int:
    """``slicerecon help [COMMAND]``: the main command's help, or COMMAND's."""
    if not argv:
        reconstruct.parser().print_help()
        return 0
    if argv[0] not in SUBCOMMANDS or len(argv) > 1:
        raise SliceReconError(f"help takes one command name, one of "
                              f"{', '.join(SUBCOMMANDS)}; got {' '.join(argv)}")
    parser = Parser(prog="slicerecon")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    SUBCOMMANDS[argv[0]].add_parser(sub).print_help()
    return 0


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 success, 1 some ``batch`` tasks
    failed, 2 bad input or options, 130 interrupted).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``slicerecon`` (default ``sys.argv[1:]``).
    """
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    old = warnings.showwarning
    warnings.showwarning = show_warning
    try:
        if argv and argv[0] in SUBCOMMANDS:
            return _run_subcommand(argv[0], argv[1:])
        if argv and argv[0] == "help":  # not an input file called help
            return _help(argv[1:])
        return reconstruct.run(reconstruct.parser().parse_args(argv))
    except SliceReconError as exc:
        return print_error(exc)
    except OSError as exc:  # e.g. permission denied on the output directory
        name = getattr(exc, "filename", None)
        return print_error(f"{name + ': ' if name else ''}{exc.strerror or exc}")
    except KeyboardInterrupt:
        print("slicerecon: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        warnings.showwarning = old


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
