"""``--all-labels`` writes each label's file as it is made; ``--resume`` makes only the rest.

A label that fails loses no other (exit 1, the last line names it and why); a run killed
midway leaves complete files only, and ``--resume`` finishes it with files identical to an
uninterrupted run, without touching the files that were there.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slicerecon.cli import main
from slicerecon.io.meshes import read_mesh, write_mesh
from slicerecon.mesh.checks import check_mesh

ROOT = Path(__file__).resolve().parents[1]


def many_labels(n=8, size=34):
    """``n`` balls side by side along x, label ``i + 1`` the ``i``-th, radii 9 to 15
    voxels in-plane and 3 mm slices (spacing 3, 1, 1)."""
    lab = np.zeros((11, size, size * n), np.uint8)
    z, y, x = np.indices((11, size, size), dtype=float)
    c = (size - 1) / 2
    for i in range(n):
        r = 9 + 2 * (i % 4)
        ball = (x - c) ** 2 + (y - c) ** 2 + ((z - 5) * 3) ** 2 <= r * r
        lab[:, :, size * i:size * (i + 1)][ball] = i + 1
    return lab


@pytest.fixture
def stack(tmp_path):
    p = tmp_path / "many.npy"
    np.save(p, many_labels())
    return p


def cli(*args):
    return [sys.executable, "-m", "slicerecon", *map(str, args), "--spacing", "3", "1", "1"]


def env():
    return dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def test_killed_midway_then_resumed_gives_the_uninterrupted_files(stack, tmp_path):
    """SIGKILL once three labels are written: only whole files are left (each a valid
    surface, no temporary file), and ``--resume`` skips exactly those (their lines say so
    and their mtimes do not move), makes the others, and every file has the bytes of an
    uninterrupted run."""
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    whole.mkdir(), cut.mkdir()
    r = subprocess.run(cli(stack, "-o", whole / "o.ply", "--all-labels"), env=env(),
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in whole.iterdir())
    assert names == sorted(f"o_{i}.ply" for i in range(1, 9))

    proc = subprocess.Popen(cli(stack, "-o", cut / "o.ply", "--all-labels"), env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    written = []
    for line in proc.stdout:
        if line.startswith(str(cut)):
            written.append(line.split(":")[0])
            if len(written) == 3:
                proc.send_signal(signal.SIGKILL)
                break
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    left = sorted(cut.iterdir())
    assert 3 <= len(left) < 8, [p.name for p in left]  # killed midway, whole files only
    assert {str(p) for p in left} >= set(written)
    for p in left:
        assert p.suffix == ".ply" and check_mesh(*read_mesh(p)).ok
    before = {p.name: p.stat().st_mtime_ns for p in left}

    r = subprocess.run(cli(stack, "-o", cut / "o.ply", "--all-labels", "--resume"), env=env(),
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    skipped = [ln.split(":")[0] for ln in r.stdout.splitlines()
               if ln.endswith("already there (--resume): skipped")]
    assert sorted(Path(s).name for s in skipped) == sorted(before)
    made = [ln.split(":")[0] for ln in r.stdout.splitlines() if ", circular in " in ln]
    assert len(made) == 8 - len(before)
    assert sorted(p.name for p in cut.iterdir()) == names
    for name in names:
        assert (cut / name).read_bytes() == (whole / name).read_bytes(), name
    for name, t in before.items():
        assert (cut / name).stat().st_mtime_ns == t, f"{name} was written again"


def test_a_failing_label_loses_no_other(stack, tmp_path, capsys, monkeypatch):
    """Label 3 fails: labels 1, 2 and 4-8 are written, the exit code is 1, the failure is
    said as it happens and the last line on stderr names label 3 and why; ``--resume``
    then makes label 3 alone."""
    import slicerecon.reconstruct as rec
    from slicerecon.surface.loft import LoftError

    real = rec.reconstruct

    def failing(volume, *, label, **kw):
        if label == 3:
            raise LoftError("slices 4-5: no way through")
        return real(volume, label=label, **kw)

    out = tmp_path / "out" / "o.ply"
    out.parent.mkdir()
    monkeypatch.setattr(rec, "reconstruct", failing)
    code = main([str(stack), "-o", str(out), "--all-labels", "--spacing", "3", "1", "1"])
    stdout, err = capsys.readouterr()
    assert code == 1
    assert sorted(p.name for p in out.parent.iterdir()) == [
        f"o_{i}.ply" for i in (1, 2, 4, 5, 6, 7, 8)]
    lines = err.strip().splitlines()
    assert lines[-1] == ("slicerecon: 1 of 8 labels failed (7 written or already there; "
                         "rerun with --resume to make only the failed): label 3: "
                         "slices 4-5: no way through")
    assert "slicerecon: label 3 failed: slices 4-5: no way through" in lines
    # the lines of the written labels are printed, in label order
    heads = [ln.split(":")[0] for ln in stdout.splitlines() if not ln.startswith(" ")]
    assert heads == [str(out.parent / f"o_{i}.ply") for i in (1, 2, 4, 5, 6, 7, 8)]

    monkeypatch.setattr(rec, "reconstruct", real)
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.parent.iterdir()}
    assert main([str(stack), "-o", str(out), "--all-labels", "--resume", "--spacing", "3",
                 "1", "1"]) == 0
    stdout, _ = capsys.readouterr()
    assert sum(ln.endswith("(--resume): skipped") for ln in stdout.splitlines()) == 7
    assert (out.parent / "o_3.ply").exists() and check_mesh(*read_mesh(out.parent / "o_3.ply")).ok
    assert {p.name: p.stat().st_mtime_ns for p in out.parent.iterdir()
            if p.name != "o_3.ply"} == mtimes


def test_an_unexpected_error_is_a_failed_label_with_its_type(stack, tmp_path, capsys,
                                                             monkeypatch):
    """An error that is not a slicerecon error (a bug) fails its label, named with its
    type, and the others are still written."""
    import slicerecon.reconstruct as rec

    real = rec.reconstruct

    def buggy(volume, *, label, **kw):
        if label in (2, 7):
            raise IndexError("index 9 is out of bounds")
        return real(volume, label=label, **kw)

    monkeypatch.setattr(rec, "reconstruct", buggy)
    out = tmp_path / "o.ply"
    assert main([str(stack), "-o", str(out), "--all-labels", "-q", "--spacing", "3", "1",
                 "1"]) == 1
    stdout, err = capsys.readouterr()
    assert stdout == ""
    last = err.strip().splitlines()[-1]
    assert last.startswith("slicerecon: 2 of 8 labels failed")
    assert "label 2: IndexError: index 9 is out of bounds; label 7: IndexError" in last
    assert len(list(tmp_path.glob("o_*.ply"))) == 6


def test_resume_makes_again_a_file_that_is_not_a_valid_surface(stack, tmp_path, capsys):
    """A file that is there but is not a closed surface (damaged, or an open piece) is
    made again, with a line that says why; a valid one is skipped."""
    out = tmp_path / "o.ply"
    argv = [str(stack), "-o", str(out), "--all-labels", "--spacing", "3", "1", "1"]
    assert main(argv + ["-q"]) == 0
    capsys.readouterr()
    good = (tmp_path / "o_2.ply").read_bytes()
    (tmp_path / "o_1.ply").write_bytes(b"ply\nformat nonsense\n")
    V, F = read_mesh(tmp_path / "o_2.ply")
    write_mesh(V, F[:-5], tmp_path / "o_2.ply")  # five faces short: open
    assert main(argv + ["--resume"]) == 0
    stdout, err = capsys.readouterr()
    assert f"slicerecon: {tmp_path / 'o_1.ply'}: made again: not a readable mesh" in err
    assert f"slicerecon: {tmp_path / 'o_2.ply'}: made again: not watertight" in err
    assert (tmp_path / "o_2.ply").read_bytes() == good
    assert check_mesh(*read_mesh(tmp_path / "o_1.ply")).ok
    assert sum(ln.endswith("(--resume): skipped") for ln in stdout.splitlines()) == 6


def test_resume_with_a_scene_is_a_usage_error(stack, tmp_path, capsys):
    out = tmp_path / "s.vtm"
    assert main([str(stack), "-o", str(out), "--all-labels", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resume" in err and "s.vtm" in err
    assert not out.exists()


def test_resume_of_one_output_skips_it_when_valid(stack, tmp_path, capsys):
    """Without --all-labels, --resume skips the one output when it is valid."""
    out = tmp_path / "one.stl"
    argv = [str(stack), "-o", str(out), "--label", "4", "--spacing", "3", "1", "1"]
    assert main(argv) == 0
    t = out.stat().st_mtime_ns
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 0
    assert capsys.readouterr().out.strip().endswith("label 4, " + "".join(
        f"{len(read_mesh(out)[0])} vertices, {len(read_mesh(out)[1])} faces, already there "
        "(--resume): skipped"))
    assert out.stat().st_mtime_ns == t


def test_each_in_workers_gives_every_result_and_each_error_alone():
    """One item's error comes back with it; the others' results come back all the same."""
    import math

    from slicerecon.workers import each_in_workers

    got = {i: (res, exc) for i, res, exc in each_in_workers(math.sqrt, [4.0, -1.0, 9.0],
                                                             workers=2)}
    assert got[0] == (2.0, None) and got[2] == (3.0, None)
    assert got[1][0] is None and isinstance(got[1][1], ValueError)


def test_workers_write_the_bytes_one_process_writes(stack, tmp_path, capsys):
    """With --workers 2 the labels come back as they finish, written as they come: the
    files are the bytes one process writes, the lines in the same label order."""
    one, two = tmp_path / "1", tmp_path / "2"
    one.mkdir(), two.mkdir()
    outs = []
    for d, extra in ((one, []), (two, ["--workers", "2"])):
        assert main([str(stack), "-o", str(d / "o.ply"), "--all-labels", *extra,
                     "--spacing", "3", "1", "1"]) == 0
        outs.append([ln.split(" in ")[0].replace(str(d), "")
                     for ln in capsys.readouterr().out.splitlines()])
    assert outs[0] == outs[1] and len(outs[0]) == 16
    assert sorted(os.listdir(one)) == sorted(os.listdir(two))
    for name in os.listdir(one):
        assert (one / name).read_bytes() == (two / name).read_bytes()
