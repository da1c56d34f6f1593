"""Compiled libraries kept off the terminal.

ITK's MetaImage and NIfTI readers, VTK's off-screen renderer and other compiled code write
their own messages straight to the process's standard error (file descriptor 2), below
Python's ``sys.stderr`` and its warnings.  :func:`quiet_native_stderr` sends that
descriptor to a temporary file for the length of a call, so that a reader's one-line
error, and a quiet run's silence, are all the user sees; what the library said is kept
for the error message.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile

__all__ = ["quiet_native_stderr", "NativeOutput"]


class NativeOutput:
    """What compiled code wrote to standard error inside :func:`quiet_native_stderr`.

    ``text`` is filled in when the block ends.
    """

    def __init__(self):
        self.text = ""

    def lines(self) -> list[str]:
        """The non-blank lines written, stripped."""
        return [line.strip() for line in self.text.splitlines() if line.strip()]


@contextlib.contextmanager
def quiet_native_stderr():
    """Send file descriptor 2 to a temporary file for the block; yield a
    :class:`NativeOutput` whose ``text`` holds what was written once the block ends.

    Python's own ``sys.stderr``, where it is descriptor 2, is flushed first and, for the
    block, replaced by a stream to where descriptor 2 went before: Python's writes (a
    one-line error, a traceback) reach the terminal, the libraries' do not.  Where
    descriptor 2 cannot be duplicated (no such descriptor), the block runs as it is.

    Examples
    --------
    >>> with quiet_native_stderr() as out:
    ...     _ = os.write(2, b"a library's own line\\n")
    >>> out.lines()
    ["a library's own line"]
    """
    out = NativeOutput()
    try:
        sys.stderr.flush()
    except (AttributeError, ValueError, OSError):
        pass
    try:
        saved = os.dup(2)
    except OSError:
        yield out
        return
    old = sys.stderr
    python_side = None
    if old is not None and _is_fd2(old):
        # Python's own writes (an error line, a traceback) still go where they went
        python_side = os.fdopen(os.dup(saved), "w", buffering=1,
                                encoding=getattr(old, "encoding", None) or "utf-8",
                                errors="backslashreplace")
    with tempfile.TemporaryFile(prefix="slicerecon-stderr-") as tmp:
        os.dup2(tmp.fileno(), 2)
        if python_side is not None:
            sys.stderr = python_side
        try:
            yield out
        finally:
            if python_side is not None:
                sys.stderr = old
                python_side.close()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.text = tmp.read(1 << 16).decode("utf-8", "replace")


def _is_fd2(stream) -> bool:
    """Whether ``stream`` writes to file descriptor 2 (not a test's capture buffer)."""
    try:
        return stream.fileno() == 2
    except (AttributeError, ValueError, OSError):
        return False
