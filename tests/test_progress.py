"""Progress bars: drawn on stderr when it is a terminal (a pty here), over the real units of
work (labels, the loft's stages, methods, tasks), and none when stderr is piped or with
``--quiet``; stdout is the same either way."""

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SPHERE = ROOT / "data_synthetic" / "sphere_dz4.tif"


def run(argv, *, tty: bool, cwd):
    """``python -m slicerecon ARGV``: ``(code, stdout, stderr)``, stderr a pty if ``tty``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="100")
    cmd = [sys.executable, "-m", "slicerecon", *map(str, argv)]
    if not tty:
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
        return r.returncode, r.stdout, r.stderr
    master, slave = pty.openpty()
    # a terminal of 24 x 100 (a new pty is 0 x 0, where tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=slave, env=env, cwd=cwd)
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed its end
            break
        if not chunk:
            break
        err += chunk
    out = proc.stdout.read().decode()
    proc.wait()
    os.close(master)
    return proc.returncode, out, err.decode(errors="replace")


def bars(text: str) -> set:
    """The names of the tqdm bars drawn: ``name: NN%|`` or ``name: N unit``."""
    return set(re.findall(r"([A-Za-z][\w -]*?): +\d+%\|", text))


@pytest.fixture
def labels(tmp_path):
    lab = np.zeros((9, 30, 90), np.uint8)
    z, y, x = np.indices(lab.shape, dtype=float)
    for i in range(3):
        lab[(x - 15 - 30 * i) ** 2 + (y - 15) ** 2 + ((z - 4) * 3) ** 2 <= 100] = i + 1
    p = tmp_path / "three.npy"
    np.save(p, lab)
    return p


def test_one_label_shows_the_lofts_stages_on_a_terminal_only(tmp_path):
    """One label: bars over the contours' slices, the pairing's gaps, the b-morph slabs,
    the caps (and no bar of zero items, such as the baseline slabs of a b-morph loft, which
    used to sit at '0 slab' while the rest ran); piped: no bar, the same stdout."""
    argv = [SPHERE, "-o", tmp_path / "s.ply"]
    code, out_tty, err = run(argv, tty=True, cwd=tmp_path)
    assert code == 0, err
    drawn = bars(err)
    assert {"contours of label 1", "pairing", "b-morph slabs", "caps"} <= drawn, drawn
    assert "circular slabs" not in err and "0slab" not in err.replace(" ", "")
    code, out_pipe, err_pipe = run(argv, tty=False, cwd=tmp_path)
    assert code == 0 and err_pipe == "" and not bars(err_pipe)
    strip = [re.sub(r" in \d+\.\d+ s$", "", ln) for ln in out_tty.splitlines()]
    assert strip == [re.sub(r" in \d+\.\d+ s$", "", ln) for ln in out_pipe.splitlines()]


def test_all_labels_shows_a_bar_over_labels_and_quiet_shows_none(labels, tmp_path):
    argv = [labels, "-o", tmp_path / "o.ply", "--all-labels", "--spacing", 3, 1, 1]
    code, out, err = run(argv, tty=True, cwd=tmp_path)
    assert code == 0, err
    assert "labels" in bars(err) and re.search(r"labels: 100%\|.*\| 3/3", err), err
    assert len(out.splitlines()) == 6  # the lines of each label on stdout, not in the bar
    code, out, err = run(argv + ["--quiet"], tty=True, cwd=tmp_path)
    assert code == 0 and out == "" and not bars(err) and "%|" not in err, err


def test_compare_shows_a_bar_over_methods(tmp_path):
    argv = ["compare", SPHERE, "--methods", "mc,sbi", "--out", tmp_path / "c", "--no-figures"]
    code, out, err = run(argv, tty=True, cwd=tmp_path)
    assert code == 0, err
    assert re.search(r"methods: 100%\|.*\| 2/2", err), err
    assert out.splitlines()[:2] == ["mc: ok", "sbi: ok"]
    code, out_pipe, err_pipe = run(argv, tty=False, cwd=tmp_path)
    assert code == 0 and "%|" not in err_pipe and out_pipe == out


def test_batch_shows_a_bar_over_tasks(labels, tmp_path):
    pytest.importorskip("distributed")
    argv = ["batch", labels, "--out", tmp_path / "b", "--workers", 1, "--method", "mc",
            "--spacing", 3, 1, 1]
    code, out, err = run(argv, tty=True, cwd=tmp_path)
    assert code == 0, err
    assert re.search(r"tasks: 100%\|.*\| 3/3", err), err
    code, out, err = run(argv, tty=False, cwd=tmp_path)  # a rerun: all skipped, piped
    assert code == 0 and "%|" not in err and "3 skipped" in out
