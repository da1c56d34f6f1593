"""SIGTERM as an interruption: :class:`Terminated`, raised where the run is."""

__all__ = ["Terminated", "on_sigterm", "on_sigterm_loading", "on_sigint_loading",
           "EXIT_TERMINATED", "EXIT_INTERRUPTED"]

#: Exit code after SIGTERM: 128 + 15, as a shell reports a process it ended.
EXIT_TERMINATED = 143

#: Exit code after Ctrl-C (SIGINT): 128 + 2.
EXIT_INTERRUPTED = 130


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the run is, so that its clean-up (temporary and partial
    files, worker processes) runs as after Ctrl-C; the run ends with exit code 143."""


def on_sigterm(signum, frame):
    """The SIGTERM handler: raise :class:`Terminated`."""
    raise Terminated()


def _end_now(code: int) -> None:
    import os
    import sys

    sys.stderr.write("slicerecon: interrupted\n")
    sys.stderr.flush()
    os._exit(code)


def on_sigterm_loading(signum, frame):
    """The SIGTERM handler while the command line's modules load: nothing is made yet, so
    the run ends at once (``slicerecon: interrupted``, exit code 143).  An exception raised
    here could land in an import lock's callback, where Python prints and ignores it, and
    the run would go on (found by ``tests/test_signals.py``: a SIGTERM 0.3 s in)."""
    _end_now(EXIT_TERMINATED)


def on_sigint_loading(signum, frame):
    """The same for Ctrl-C while the modules load (exit code 130): a KeyboardInterrupt
    raised in such a callback was ignored, and the run went on to exit 0."""
    _end_now(EXIT_INTERRUPTED)
