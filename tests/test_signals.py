"""SIGINT and SIGTERM end a run cleanly, at any moment (while the libraries load too): one
line, exit code 130 or 143, no traceback, no partial or temporary file left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk

ROOT = Path(__file__).resolve().parents[1]


def labels_stack(path: Path) -> Path:
    z, y, x = np.indices((12, 48, 48))
    a = np.zeros((12, 48, 48), np.uint8)
    for lab in range(1, 7):
        cz, cy, cx = 2 + lab, 8 + 5 * lab, 40 - 4 * lab
        a[((z - cz) / 3) ** 2 + ((y - cy) / 6) ** 2 + ((x - cx) / 7) ** 2 <= 1] = lab
    img = sitk.GetImageFromArray(a)
    img.SetSpacing((1.0, 1.0, 3.0))
    sitk.WriteImage(img, os.fspath(path))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("delay", [0.3, 3.0])  # while importing; while lofting
def test_signal_ends_the_run_cleanly(tmp_path, sig, code, delay):
    src = labels_stack(tmp_path / "six.nrrd")
    out = tmp_path / "out"
    out.mkdir()
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp)}
    proc = subprocess.Popen([sys.executable, "-m", "slicerecon", src, "-o", out / "m.ply",
                             "--all-labels", "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(delay)
    if proc.poll() is not None:
        pytest.skip("the run ended before the signal")
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    # the exit code 128 + the signal's number, as a shell reports it: the run's own (130,
    # 143), or the interpreter ending itself by that signal once it has printed the line
    # (Python does so after a Ctrl-C while it starts up, so that a shell sees a Ctrl-C)
    assert proc.returncode in (code, -sig), stderr
    assert (stdout, stderr) == ("", "slicerecon: interrupted\n")
    assert list(out.iterdir()) == [] and list(tmp.iterdir()) == []


def _processes_with(marker: str) -> list[int]:
    import psutil

    found = []
    for proc in psutil.process_iter():
        try:
            if proc.environ().get("SLICERECON_TEST_RUN") == marker:
                found.append(proc.pid)
        except (psutil.Error, OSError):
            continue
    return found


@pytest.mark.slow
def test_sigkill_leaves_no_worker_running(tmp_path):
    """SIGKILL runs no clean-up in the main process; its spawned workers notice that it is
    gone and end within a second or two instead of waiting on their queue for ever."""
    import uuid

    src = labels_stack(tmp_path / "six.nrrd")
    marker = uuid.uuid4().hex
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SLICERECON_TEST_RUN": marker}
    proc = subprocess.Popen([sys.executable, "-m", "slicerecon", src, "-o", tmp_path / "m.ply",
                             "--all-labels", "--workers", "2", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    deadline = time.monotonic() + 60
    while len(_processes_with(marker)) < 3 and time.monotonic() < deadline:
        time.sleep(0.2)  # the main process and its two workers
    if proc.poll() is not None:
        pytest.skip("the run ended before the workers were seen")
    assert len(_processes_with(marker)) >= 3
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 20
    while _processes_with(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = _processes_with(marker)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == []
