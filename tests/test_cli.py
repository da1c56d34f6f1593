"""The command line: the main job, --all-labels, methods, and every bad input."""

import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from slicerecon.cli import main
from slicerecon.mesh.base import signed_volume
from slicerecon.io.meshes import label_output_path, read_mesh


def ball(shape=(9, 24, 24), r=8.0, spacing=(3.0, 1.0, 1.0), centre=(12, 12, 12)):
    dz, dy, dx = spacing
    z, y, x = np.indices(shape, dtype=float)
    return (((x * dx - centre[0]) ** 2 + (y * dy - centre[1]) ** 2
             + (z * dz - centre[2]) ** 2) <= r * r).astype(np.uint8)


@pytest.fixture
def npy(tmp_path):
    p = tmp_path / "ball.npy"
    np.save(p, ball())
    return p


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_main_job_writes_closed_mesh_in_mm(tmp_path, npy, capsys):
    out = tmp_path / "s.ply"
    code, stdout, err = run(capsys, npy, "-o", out, "--spacing", 3, 1, 1)
    assert code == 0, err
    V, F = read_mesh(out)
    t = trimesh.Trimesh(V, F, process=False)
    assert t.is_watertight and t.is_winding_consistent and signed_volume(V, F) > 0
    # the ball of radius 8 mm about (12, 12, 12) mm, to within a voxel
    np.testing.assert_allclose((V.min(0) + V.max(0)) / 2, [12, 12, 12], atol=1.5)
    assert "s.ply" in stdout and "label 1" in stdout


def test_physical_frame_with_origin_and_direction(tmp_path, capsys):
    import SimpleITK as sitk

    img = sitk.GetImageFromArray(ball())
    img.SetSpacing((1.0, 1.0, 3.0))
    img.SetOrigin((-50.0, 20.0, 100.0))
    img.SetDirection((-1, 0, 0, 0, -1, 0, 0, 0, 1))  # LPS-style flip of x and y
    src = tmp_path / "ball.nrrd"
    sitk.WriteImage(img, str(src))
    out = tmp_path / "s.vtp"
    code, _, err = run(capsys, src, "-o", out)
    assert code == 0, err
    V, F = read_mesh(out)
    centre = np.array(img.TransformContinuousIndexToPhysicalPoint((12.0, 12.0, 4.0)))
    np.testing.assert_allclose((V.min(0) + V.max(0)) / 2, centre, atol=1.5)
    assert signed_volume(V, F) > 0, "outward after a direction with det > 0"
    img.SetDirection((-1, 0, 0, 0, 1, 0, 0, 0, 1))  # det < 0: the winding must flip
    sitk.WriteImage(img, str(src))
    assert run(capsys, src, "-o", out)[0] == 0
    V, F = read_mesh(out)
    assert signed_volume(V, F) > 0, "outward after a direction with det < 0"


def test_all_labels_one_file_each(tmp_path, capsys):
    lab = ball()
    lab[:, :, 12:] *= 2  # label 1 left half, label 2 right half
    src = tmp_path / "two.npy"
    np.save(src, lab)
    code, stdout, err = run(capsys, src, "-o", tmp_path / "org.stl", "--all-labels", "-q")
    assert code == 0, err
    assert sorted(os.listdir(tmp_path)) == ["org_1.stl", "org_2.stl", "two.npy"]
    assert stdout == ""
    v1 = signed_volume(*read_mesh(tmp_path / "org_1.stl"))
    v2 = signed_volume(*read_mesh(tmp_path / "org_2.stl"))
    assert v1 > 0 and v2 > 0


def test_workers_give_the_same_files(tmp_path, capsys):
    """--workers 2 reconstructs the labels in two processes: the very same bytes, in the
    same order of output lines, as one process."""
    lab = ball()
    lab[:, :, 12:] *= 2
    lab[:, 3:6, 3:6] = 3  # a third, small label: the largest go out first
    src = tmp_path / "three.npy"
    np.save(src, lab)
    outs = {}
    for n in (1, 2):
        (tmp_path / str(n)).mkdir()
        code, stdout, err = run(capsys, src, "-o", tmp_path / str(n) / "o.ply", "--all-labels",
                                "--workers", n)
        assert code == 0, err
        outs[n] = stdout
    names = sorted(os.listdir(tmp_path / "1"))
    assert names == ["o_1.ply", "o_2.ply", "o_3.ply"] == sorted(os.listdir(tmp_path / "2"))
    for name in names:
        assert (tmp_path / "1" / name).read_bytes() == (tmp_path / "2" / name).read_bytes()
    strip = [[line.split(" in ")[0].replace(str(tmp_path / str(n)), "")
              for line in outs[n].splitlines()] for n in (1, 2)]
    assert strip[0] == strip[1] and len(strip[0]) >= 3


def test_workers_with_one_label_share_its_pieces(tmp_path, npy, capsys, monkeypatch):
    """With one label, --workers goes to the loft, whose pieces the workers make (the
    threshold lowered so that this small ball uses them): the same file."""
    from slicerecon.surface.loft import pool, rounds

    monkeypatch.setattr(pool, "_POOL_MIN_VERTICES", 0)
    calls, prefetch = [], rounds._prefetch  # the rounds start the prefetch
    monkeypatch.setattr(rounds, "_prefetch", lambda *a, **k: calls.append(1) or prefetch(*a, **k))
    for n in (1, 2):
        code, _, err = run(capsys, npy, "-o", tmp_path / f"w{n}.ply", "--spacing", 3, 1, 1,
                           "--workers", n, "-q")
        assert code == 0, err
        assert len(calls) == n - 1  # the pieces went to the workers with 2 only
    assert (tmp_path / "w1.ply").read_bytes() == (tmp_path / "w2.ply").read_bytes()


def test_workers_bad_count_and_worker_error(tmp_path, npy, capsys):
    from slicerecon.cli.common import run_in_workers
    from slicerecon.cli.reconstruct import _reconstruct_label
    from slicerecon.errors import LabelError
    from slicerecon.io.volume import read_volume

    code, _, err = run(capsys, npy, "-o", tmp_path / "x.ply", "--workers", -1)
    assert code == 2 and err.count("\n") == 1 and "--workers" in err
    assert not (tmp_path / "x.ply").exists()
    # an error in a worker reaches the caller as itself (the CLI's one line, exit code 2)
    volume = read_volume(npy, spacing=(3.0, 1.0, 1.0))
    with pytest.raises(LabelError, match="7"):
        run_in_workers(_reconstruct_label, [1, 7], workers=2, shared=(volume, "mc", {}))


def specks():
    """Two one-pixel specks on two slices (each lofted as a lens, tests/test_contract.py)."""
    labels = np.zeros((4, 20, 20), np.uint8)
    labels[1, 5, 5] = labels[2, 12, 7] = 1
    return labels


#: Why the loft fails in the fallback tests below (a loft made to fail: since every region
#: gets a body, no shipped or small stack makes the loft give up).
LOFT_FAILS = "the lofted surface fails its checks (self-intersecting: 4 face(s))"


def fail_the_loft(monkeypatch):
    """Make every loft of contours give up, as one that cannot meet the contract does."""
    from slicerecon.surface import methods
    from slicerecon.surface.loft import LoftError

    def give_up(*args, **kwargs):
        raise LoftError(LOFT_FAILS)

    monkeypatch.setattr(methods, "loft_contours", give_up)


def test_a_loft_that_falls_back_is_named_by_the_method_that_made_it(tmp_path, capsys,
                                                                    monkeypatch):
    """The line of each file names the method that made the surface (info["method"]),
    and the loft asked for and why, not the --method given."""
    fail_the_loft(monkeypatch)
    src = tmp_path / "specks.npy"
    np.save(src, specks())
    out = tmp_path / "s.ply"
    code, stdout, err = run(capsys, src, "-o", out, "--spacing", 3, 1, 1, "--method", "linear")
    assert code == 0, err
    first, second = stdout.splitlines()
    made = first.split(", ")[-1].split(" in ")[0]
    assert made in ("sbi", "mc") and "linear" not in first.split(": ", 1)[1]
    assert second == f"  made by {made}, not linear: {LOFT_FAILS}"
    assert "groups:" not in stdout
    # said once, in the result line: no warning beside it (issue #23 item 6)
    assert err == ""
    assert signed_volume(*read_mesh(out)) > 0


def test_label_lines_name_the_method_that_made_each_surface():
    from slicerecon.cli.reconstruct import label_lines
    from slicerecon.mesh.base import Mesh

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    lofted = Mesh(V, F, {"method": "circular", "label": 2, "seconds": 0.5,
                         "loft_line": "2 b-morph, 2 smooth cap", "not_b_compatible": [[0, 1]]})
    assert label_lines(lofted, "o.ply") == [
        "o.ply: label 2, 4 vertices, 4 faces, volume 0.2 mm^3, circular in 0.50 s",
        "  groups: 2 b-morph, 2 smooth cap; 1 1-1 pair(s) not b-compatible"]
    fell = Mesh(V, F, {"method": "mc", "method_requested": "li", "loft_failed": "why",
                       "label": 2, "label_name": "x", "seconds": 0.5,
                       "loft_line": "mc for the whole label (why)", "not_b_compatible": []})
    assert label_lines(fell, "o.ply") == [
        "o.ply: label 2 (x), 4 vertices, 4 faces, volume 0.2 mm^3, mc in 0.50 s",
        "  made by mc, not li: why"]
    assert label_lines(Mesh(V, F, {"method": "mc", "label": 2, "seconds": 0.5}), "o.ply") == [
        "o.ply: label 2, 4 vertices, 4 faces, volume 0.2 mm^3, mc in 0.50 s"]


def test_every_subcommand_is_registered_and_runs_in_process_and_as_a_subprocess():
    """The registry is the whole list (no optional commands): each one's --help, through
    main and through ``python -m slicerecon``, prints its own usage."""
    from slicerecon.cli.app import SUBCOMMANDS

    assert sorted(SUBCOMMANDS) == ["batch", "compare", "info", "measure", "methods", "morph",
                                   "view"]
    for name in SUBCOMMANDS:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
    r = subprocess.run([sys.executable, "-m", "slicerecon", "measure", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("usage: slicerecon measure")
    r = subprocess.run([sys.executable, "-m", "slicerecon", "info"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith("slicerecon: error: ") and "slicerecon info --help" in r.stderr


def test_label_choice(tmp_path, capsys):
    lab = ball() * 3
    lab[0, 0, 0] = 5
    src = tmp_path / "l.npy"
    np.save(src, lab)
    code, _, err = run(capsys, src, "-o", tmp_path / "x.ply")
    assert code == 2 and "--label" in err and "3, 5" in err
    code, _, err = run(capsys, src, "-o", tmp_path / "x.ply", "--label", 3)
    assert code == 0, err


def test_label_output_names():
    assert label_output_path("a/b.ply", 3).as_posix() == "a/b_3.ply"
    assert label_output_path("b.vtk", 11, "l_intestine").as_posix() == "b_11_l_intestine.vtk"
    assert label_output_path("b.vtk", 2, "eye white/retina").as_posix() == "b_2_eye_white_retina.vtk"


def test_methods_lists_registry(capsys):
    from slicerecon.reconstruct import METHODS

    code, out, _ = run(capsys, "methods")
    assert code == 0
    names = [line.split()[0] for line in out.strip().splitlines()]
    assert names == list(METHODS)
    assert "(default)" in out


def _bad_inputs(tmp_path):
    p = tmp_path
    np.save(p / "flat.npy", np.ones((8, 8), np.uint8))
    np.save(p / "empty.npy", np.zeros((4, 8, 8), np.uint8))
    np.save(p / "frac.npy", ball().astype(float) * 0.5)
    nan = ball().astype(float)
    nan[0, 0, 0] = np.nan
    np.save(p / "nan.npy", nan)
    (p / "corrupt.nii.gz").write_bytes(b"not a nifti file at all")
    np.save(p / "ok.npy", ball())
    return [
        (["missing.tif", "-o", "o.ply"], "missing.tif", "no such file"),
        (["corrupt.nii.gz", "-o", "o.ply"], "corrupt.nii.gz", ""),
        (["flat.npy", "-o", "o.ply"], "flat.npy", "2D"),
        (["empty.npy", "-o", "o.ply"], "empty.npy", "foreground"),
        (["frac.npy", "-o", "o.ply"], "frac.npy", "fractional"),
        (["nan.npy", "-o", "o.ply"], "nan.npy", "NaN"),
        (["ok.npy", "-o", "o.ply", "--spacing", "0", "1", "1"], "ok.npy", "spacing"),
        (["ok.npy", "-o", "o.ply", "--spacing", "-1", "1", "1"], "ok.npy", "spacing"),
        (["ok.npy", "-o", "o.ply", "--spacing", "1", "1"], "ok.npy", "spacing"),
        (["ok.npy", "-o", "o.ply", "--spacing", "a", "b", "c"], "ok.npy", "spacing"),
        (["ok.npy", "-o", "o.ply", "--method", "nope"], "nope", "mc"),
        (["ok.npy", "-o", "o.ply", "--label", "7"], "ok.npy", "label 7"),
        (["ok.npy", "-o", "o.xyz"], "o.xyz", "mesh format"),
        (["ok.npy", "-o", "nodir/o.ply"], "nodir", "does not exist"),
        (["ok.npy"], "", "-o"),
    ]


def test_every_bad_input_one_line_exit_2_no_output(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args, name, what in _bad_inputs(tmp_path):
        before = set(os.listdir(tmp_path))
        code, out, err = run(capsys, *args)
        lines = [ln for ln in err.strip().splitlines()
                 if not ln.startswith("slicerecon: warning: ")]
        assert code == 2, (args, err)
        assert len(lines) == 1 and lines[0].startswith("slicerecon: error: "), (args, err)
        assert name in lines[0] and what.lower() in lines[0].lower(), (args, err)
        assert "Traceback" not in err
        assert set(os.listdir(tmp_path)) == before, (args, "no output file")


def test_missing_spacing_warns_in_one_line(tmp_path, npy, capsys):
    code, _, err = run(capsys, npy, "-o", tmp_path / "w.ply")
    assert code == 0
    assert err.count("\n") == 1 and err.startswith("slicerecon: warning: ") and "--spacing" in err
    # --quiet: nothing at all on success
    assert run(capsys, npy, "-o", tmp_path / "w.ply", "-q") == (0, "", "")


def test_subprocess_and_python_m(tmp_path, npy):
    out = tmp_path / "sub.obj"
    r = subprocess.run([sys.executable, "-m", "slicerecon", str(npy), "-o", str(out),
                        "--spacing", "3", "1", "1", "-q"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert read_mesh(out)[1].shape[1] == 3
    r = subprocess.run([sys.executable, "-m", "slicerecon", str(tmp_path / "none.tif"), "-o",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("slicerecon: error: ")


def test_all_labels_as_one_scene(tmp_path, capsys):
    import json

    import pyvista as pv

    lab = ball()
    lab[:, :, 12:] *= 2
    src = tmp_path / "two.npy"
    np.save(src, lab)
    names = tmp_path / "names.json"
    names.write_text(json.dumps({"1": "left", "2": "right"}))
    vtm = tmp_path / "scene.vtm"
    code, out, err = run(capsys, src, "-o", vtm, "--all-labels", "--spacing", 3, 1, 1,
                         "--names", names, "--method", "mc")
    assert code == 0, err
    blocks = pv.read(vtm)
    assert len(blocks) == 2 and all(b.n_cells > 0 for b in blocks)
    assert "scene of 2 label(s)" in out
    # a .npy has no patient frame: the scene states none, and --ras is refused at once
    assert "no patient frame" in out
    assert all("SPACE" not in b.field_data for b in blocks)
    code, _, err = run(capsys, src, "-o", tmp_path / "r.vtp", "--all-labels", "--scene",
                       "--ras", "--spacing", 3, 1, 1, "--method", "mc")
    assert code == 2 and "two.npy: --ras maps LPS to RAS, but this file states no " \
        "patient frame" in err and not (tmp_path / "r.vtp").exists()
    # the same labels in a NRRD (LPS): one .vtp with a per-cell label array, in RAS: x and
    # y negated, z kept
    from slicerecon.data.stacks import write_stack

    nrrd = write_stack(tmp_path / "two.nrrd", lab, (3.0, 1.0, 1.0))
    vtp = tmp_path / "scene.vtp"
    assert run(capsys, nrrd, "-o", vtp, "--all-labels", "--scene", "--ras",
               "--method", "mc")[0] == 0
    poly = pv.read(vtp)
    assert sorted(set(np.asarray(poly.cell_data["label"]).tolist())) == [1, 2]
    lps = tmp_path / "lps.vtp"
    code, out, _ = run(capsys, nrrd, "-o", lps, "--all-labels", "--scene", "--method", "mc")
    assert code == 0 and "LPS (the input physical frame)" in out
    np.testing.assert_allclose(np.asarray(poly.points), np.asarray(pv.read(lps).points)
                               * [-1, -1, 1])
    # and the file says which frame its points are in, as 3D Slicer reads it
    assert list(poly.field_data["SPACE"]) == ["RAS"]
    assert list(pv.read(lps).field_data["SPACE"]) == ["LPS"]
    # a scene needs a scene format
    code, _, err = run(capsys, src, "-o", tmp_path / "x.ply", "--scene", "--spacing", 3, 1, 1)
    assert code == 2 and "x.ply: unknown scene format '.ply'; use one of .vtm, .vtp" in err
    code, _, err = run(capsys, src, "-o", tmp_path / "no" / "x.vtm", "--all-labels")
    assert code == 2 and f"directory {tmp_path / 'no'} does not exist" in err


def test_stop_workers_ends_a_running_task_at_once():
    """Ctrl-C (or an error) in the main process stops the workers now: a task that would
    run a minute is ended, the processes are gone, and the workers themselves leave SIGINT
    to the main process."""
    import multiprocessing
    import time
    from concurrent.futures import ProcessPoolExecutor

    from slicerecon.workers import ignore_interrupts, stop as stop_workers

    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=ignore_interrupts)
    f = pool.submit(time.sleep, 60)
    t0 = time.monotonic()
    while not f.running() and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    assert f.running()
    procs = list(pool._processes.values())
    t1 = time.monotonic()
    stop_workers(pool)
    assert time.monotonic() - t1 < 10
    assert procs and not any(p.is_alive() for p in procs)


def test_docs_cli_help_blocks_are_the_parsers_help():
    """docs/cli.md shows every command's --help as the parsers print it (80 columns):
    each ``usage: slicerecon ...`` block is re-made here and must match, so an option
    changed in the code cannot leave the page behind."""
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    blocks = re.findall(r"```text\n(usage: slicerecon.*?)\n```", page, flags=re.S)
    assert len(blocks) >= 8
    env = dict(os.environ, COLUMNS="80")
    for block in blocks:
        first = block.splitlines()[0]
        sub = [] if first.startswith("usage: slicerecon [") else [first.split()[2]]
        r = subprocess.run([sys.executable, "-m", "slicerecon", *sub, "--help"],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        assert r.stdout.rstrip("\n") == block, f"docs/cli.md: the help of {sub or 'the main command'} is stale"


def test_no_pixel_true_lofts_the_smoothing_alone(tmp_path):
    """``--no-pixel-true`` reaches the contours: on a box, whose corner pixels the smoothing
    cuts, the surface differs from the default's, and the same method made both."""
    import SimpleITK as sitk

    lab = np.zeros((5, 20, 20), np.uint8)
    lab[1:4, 4:16, 5:15] = 1
    img = sitk.GetImageFromArray(lab)
    img.SetSpacing((1.0, 1.0, 3.0))
    src = tmp_path / "box.nrrd"
    sitk.WriteImage(img, str(src))
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    assert main([str(src), "-o", str(a), "-q"]) == 0
    assert main([str(src), "-o", str(b), "-q", "--no-pixel-true"]) == 0
    Va, _ = read_mesh(a)
    Vb, _ = read_mesh(b)
    assert len(Va) != len(Vb) or not np.allclose(Va, Vb)


def test_help_is_a_command_not_a_file(capsys):
    """``slicerecon help`` prints the main help (it was taken as an input file called
    help); ``slicerecon help COMMAND`` that command's; anything else is one line, exit 2."""
    from slicerecon.cli.app import SUBCOMMANDS
    from slicerecon.cli.reconstruct import parser

    assert main(["help"]) == 0
    assert capsys.readouterr().out == parser().format_help()
    for name in SUBCOMMANDS:
        assert main(["help", name]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: slicerecon {name} "), name
    assert main(["help", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nosuch" in err and "compare" in err


def test_measure_a_scene_measures_each_block(tmp_path, capsys):
    """``slicerecon measure scene.vtm`` (it failed: not a readable mesh) reports each block
    as the measure of that label's own file reports it."""
    import json

    lab = ball()
    lab[:, :, 12:] *= 2
    src = tmp_path / "two.npy"
    np.save(src, lab)
    vtm = tmp_path / "scene.vtm"
    assert main([str(src), "-o", str(vtm), "--all-labels", "-q", "--spacing", 3, 1, 1]) == 0
    assert main([str(src), "-o", str(tmp_path / "o.ply"), "--all-labels", "-q", "--spacing",
                 3, 1, 1]) == 0
    assert main(["measure", str(vtm), "--json"]) == 0
    scene = json.loads(capsys.readouterr().out)
    assert [b["label"] for b in scene["blocks"]] == [1, 2]
    for b in scene["blocks"]:
        assert main(["measure", str(tmp_path / f"o_{b['label']}.ply"), "--json"]) == 0
        own = json.loads(capsys.readouterr().out)
        assert b["check"]["n_faces"] == own["check"]["n_faces"]
        assert b["check"]["ok"] and b["area"] == pytest.approx(own["area"], rel=1e-6)
    assert main(["measure", str(vtm)]) == 0
    out = capsys.readouterr().out
    assert out.count("verdict         passes every check") == 2
    assert out.startswith(f"{vtm} label 1")
    assert main(["measure", str(vtm), "--truth", str(tmp_path / "o_1.ply")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--truth" in err and "2" in err
