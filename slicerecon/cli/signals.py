"""SIGTERM as an interruption: :class:`Terminated`, raised where the run is."""

__all__ = ["Terminated", "on_sigterm", "EXIT_TERMINATED"]

#: Exit code after SIGTERM: 128 + 15, as a shell reports a process it ended.
EXIT_TERMINATED = 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the run is, so that its clean-up (temporary and partial
    files, worker processes) runs as after Ctrl-C; the run ends with exit code 143."""


def on_sigterm(signum, frame):
    """The SIGTERM handler: raise :class:`Terminated`."""
    raise Terminated()
