"""The ``slicerecon`` command line: :func:`main`.

``slicerecon INPUT -o OUTPUT`` reconstructs a surface (:mod:`.reconstruct`); ``slicerecon
help [COMMAND]`` prints the help of the main command or of a command; ``slicerecon
COMMAND ...`` runs one of the :data:`SUBCOMMANDS`, each a module of this package with
``add_parser(subparsers)`` and ``run(args)``.  Errors caused by the input or the options
print one line, ``slicerecon: error: ...``, and exit with code 2; no output file is left
behind.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import warnings

from ..errors import SliceReconError
from ..io.native import quiet_native_stderr
from . import batch, compare, info, measure, methods, morph, reconstruct, view
from .common import EXIT_INTERRUPTED, EXIT_USAGE, Parser, show_warning
from .signals import EXIT_TERMINATED, Terminated, on_sigterm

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


def _quiet(argv) -> bool:
    """Whether ``-q``/``--quiet`` is among the options (before a ``--``)."""
    args = argv[:argv.index("--")] if "--" in argv else argv
    return "-q" in args or "--quiet" in args


def _dispatch(argv) -> tuple[int, str | None]:
    """Run the command; ``(exit code, the error line to print or None)``."""
    try:
        if argv and argv[0] in SUBCOMMANDS:
            return _run_subcommand(argv[0], argv[1:]), None
        if argv and argv[0] == "help":  # not an input file called help
            return _help(argv[1:]), None
        return reconstruct.run(reconstruct.parser().parse_args(argv)), None
    except SliceReconError as exc:
        return EXIT_USAGE, f"slicerecon: error: {exc}"
    except OSError as exc:  # e.g. permission denied on the output directory
        name = getattr(exc, "filename", None)
        return EXIT_USAGE, f"slicerecon: error: {name + ': ' if name else ''}{exc.strerror or exc}"
    except Terminated:
        return EXIT_TERMINATED, "slicerecon: interrupted"
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED, "slicerecon: interrupted"


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises :class:`~slicerecon.cli.Terminated` for the block (in the main
    thread only, where Python delivers signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 success, 1 some ``batch`` tasks
    failed, 2 bad input or options, 130 interrupted, 143 ended by SIGTERM).

    With ``--quiet``, a run that succeeds prints nothing: no warning (what was assumed or
    fell back is in the meshes' ``info``), and nothing that compiled libraries (ITK, VTK)
    write to the process's standard error; an error is still its one line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``slicerecon`` (default ``sys.argv[1:]``).
    """
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    quiet = _quiet(argv)
    old = warnings.showwarning
    warnings.showwarning = show_warning
    native = None
    try:
        with warnings.catch_warnings():
            if quiet:
                warnings.simplefilter("ignore")
            try:
                with _sigterm_as_interrupt(), \
                        (quiet_native_stderr() if quiet else contextlib.nullcontext()) as native:
                    code, error = _dispatch(argv)
            except BaseException:
                if native is not None and native.text:  # a crash: what the libraries said
                    sys.stderr.write(native.text)
                raise
    finally:
        warnings.showwarning = old
    if error:
        print(error, file=sys.stderr)
    return int(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
