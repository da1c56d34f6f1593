"""The command line: ``slicerecon`` and its subcommands (a leaf: nothing in the package imports it)."""

import signal
import threading

from .signals import Terminated, on_sigint_loading, on_sigterm, on_sigterm_loading

__all__ = ["main", "Terminated"]


def main(argv=None) -> int:
    """Run the command line (:func:`slicerecon.cli.app.main`); returns the exit code.

    The command line's modules, and the libraries they load, are imported here, and SIGTERM
    is turned into :class:`Terminated` for the whole run, so that a Ctrl-C or a SIGTERM
    while they load ends the run as one at any other moment does: ``slicerecon:
    interrupted``, exit code 130 (143 after SIGTERM), no traceback, nothing left behind.
    """
    import sys
    import warnings

    # SWIG-wrapped modules (SimpleITK, VTK) warn of their own types at import and exit
    warnings.filterwarnings("ignore", message=r"builtin type (swig|Swig)",
                            category=DeprecationWarning)
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, on_sigterm_loading) if main_thread else None
    old_int = signal.signal(signal.SIGINT, on_sigint_loading) if main_thread else None
    try:
        try:
            from .app import main as run
        except KeyboardInterrupt as exc:
            print("slicerecon: interrupted", file=sys.stderr)
            return 143 if isinstance(exc, Terminated) else 130
        if main_thread:
            signal.signal(signal.SIGTERM, on_sigterm)
            signal.signal(signal.SIGINT, old_int)
        return run(argv)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old)
            signal.signal(signal.SIGINT, old_int)
