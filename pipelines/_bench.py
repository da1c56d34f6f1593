"""The header lines every benchmark in ``pipelines/`` writes: code revision and machine.

Imported by the benchmark scripts, which run as ``python pipelines/bench_x.py`` from the
repository root (Python puts the script's folder, ``pipelines/``, first on ``sys.path``).
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["git_revision", "machine_line"]


@functools.cache
def git_revision() -> str:
    """``git describe --always --dirty`` of the checkout (``-dirty``: uncommitted changes ran).

    Asked once per run, at the first call, and remembered: each benchmark calls it before it
    writes anything, since its own outputs (tables, figures in ``docs/``) would otherwise
    mark the tree dirty by the time it writes its header.  ``"unknown"`` if git is missing,
    fails, or takes over 10 s.
    """
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT,
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_line() -> str:
    """``"Machine: <n> cores (<arch>, Python <x.y.z>)"``, without a closing full stop."""
    return (f"Machine: {os.cpu_count()} cores ({platform.machine()}, "
            f"Python {platform.python_version()})")
