"""Warnings said once, and ``--quiet`` silent on success (issue #23 item 6, issue #25 item 9):
no warning, no library, VTK or SWIG message, no pydicom warning; what was assumed or fell
back is in the mesh's ``info`` instead.  Each run is a subprocess, as a user runs it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk

from slicerecon.io.meshes import read_mesh
from slicerecon.mesh.checks import check_mesh

ROOT = Path(__file__).resolve().parents[1]
STS = ROOT.parent / "shared" / "data_real" / "ibsi_sts001" / "rtstruct.dcm"


def run_cli(*args, cwd=None, env=None):
    base = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    return subprocess.run([sys.executable, "-m", "slicerecon", *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=cwd,
                          env={**base, "PYTHONPATH": str(ROOT), **(env or {})})


def specks(path: Path) -> Path:
    """Two one-voxel specks (each lofted as a lens, tests/test_contract.py)."""
    a = np.zeros((4, 20, 20), np.uint8)
    a[1, 5, 5] = a[2, 12, 7] = 1
    img = sitk.GetImageFromArray(a)
    img.SetSpacing((1.0, 1.0, 3.0))
    sitk.WriteImage(img, os.fspath(path))
    return path


#: Why the loft fails in the fallback runs below.
LOFT_FAILS = "the lofted surface fails its checks (self-intersecting: 4 face(s))"


def failing_loft(tmp_path: Path) -> dict:
    """The environment of a CLI run whose every loft of contours gives up, as one that
    cannot meet the contract does (no small stack makes the loft give up, since every region
    gets a body): a ``sitecustomize`` that each process of the run, its workers too, imports
    at start."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "from slicerecon.surface import methods\n"
        "from slicerecon.surface.loft import LoftError\n\n\n"
        "def _give_up(*args, **kwargs):\n"
        f"    raise LoftError({LOFT_FAILS!r})\n\n\n"
        "methods.loft_contours = _give_up\n")
    return {"PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}


def box_npy(path: Path) -> Path:
    a = np.zeros((6, 20, 20), np.uint8)
    a[1:5, 4:16, 4:16] = 1
    np.save(path, a)
    return path


def assert_valid(path: Path):
    V, F = read_mesh(path)
    check = check_mesh(V, F)
    assert check.ok, check.problems()


def test_quiet_fallback_prints_nothing(tmp_path):
    src = specks(tmp_path / "specks.nii.gz")
    r = run_cli(src, "-o", tmp_path / "s.ply", "--quiet", env=failing_loft(tmp_path))
    assert (r.returncode, r.stdout, r.stderr) == (0, "", "")
    assert_valid(tmp_path / "s.ply")


def test_fallback_said_once_in_the_result_line(tmp_path):
    src = specks(tmp_path / "specks.nii.gz")
    env = failing_loft(tmp_path)
    r = run_cli(src, "-o", tmp_path / "s.ply", env=env)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # no LoftFallbackWarning beside the line that says it
    assert r.stdout.count("made by ") == 1 and f"not circular: {LOFT_FAILS}" in r.stdout
    # the same for every label of a run with workers
    r = run_cli(src, "-o", tmp_path / "all.ply", "--all-labels", "--workers", "2", env=env)
    assert r.returncode == 0 and r.stderr == "" and r.stdout.count("made by ") == 1


def test_quiet_npy_without_spacing_prints_nothing_and_info_keeps_it(tmp_path):
    src = box_npy(tmp_path / "box.npy")
    r = run_cli(src, "-o", tmp_path / "b.ply", "--quiet")
    assert (r.returncode, r.stdout, r.stderr) == (0, "", "")
    assert_valid(tmp_path / "b.ply")
    # without --quiet: said once, as a warning
    r = run_cli(src, "-o", tmp_path / "b2.ply")
    assert r.returncode == 0 and r.stderr.count("\n") == 1
    assert r.stderr.startswith("slicerecon: warning: box.npy: no voxel spacing in a .npy file")
    # and what was assumed is in the volume and the mesh's info
    import warnings

    from slicerecon.io.volume import read_volume
    from slicerecon.reconstruct import reconstruct

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vol = read_volume(src)
    assert vol.assumed == ("no voxel spacing in a .npy file; assumed 1 mm voxels",)
    mesh = reconstruct(vol, method="mc")
    assert mesh.info["assumed"] == ["no voxel spacing in a .npy file; assumed 1 mm voxels"]
    assert vol.with_spacing((2, 1, 1)).assumed == ()
    assert "assumed" not in reconstruct(vol.with_spacing((2, 1, 1)), method="mc").info


@pytest.mark.realdata
@pytest.mark.skipif(not STS.exists(), reason="needs ../shared/data_real")
def test_quiet_sts_rtstruct_prints_nothing(tmp_path):
    r = run_cli(STS, "-o", tmp_path / "sts.ply", "--quiet")
    assert (r.returncode, r.stdout, r.stderr) == (0, "", "")
    assert_valid(tmp_path / "sts.ply")
    # not quiet: its line, and no pydicom warning ("Invalid value for VR DS")
    r = run_cli(STS, "-o", tmp_path / "sts2.ply")
    assert r.returncode == 0 and r.stderr == "" and r.stdout.startswith(str(tmp_path))


def test_offscreen_screenshot_has_no_vtk_x_server_warning(tmp_path):
    src = box_npy(tmp_path / "box.npy")
    r = run_cli("view", src, "--method", "mc", "--screenshot", tmp_path / "v.png",
                "--window", "200", "160")
    assert r.returncode == 0
    # the spacing warning only: VTK's "bad X server connection" does not reach stderr
    assert r.stderr.count("\n") == 1 and "X server" not in r.stderr, r.stderr
    assert "slicerecon: warning: box.npy: no voxel spacing" in r.stderr
    assert r.stdout.startswith(f"{tmp_path / 'v.png'}: 1 surface(s)")
    assert (tmp_path / "v.png").stat().st_size > 1000


def test_quiet_error_is_still_one_line(tmp_path):
    a = np.zeros((10, 20, 20), np.uint8)
    a[2:8, 5:15, 5:15] = 1
    sitk.WriteImage(sitk.GetImageFromArray(a), os.fspath(tmp_path / "w.mha"))
    data = (tmp_path / "w.mha").read_bytes()
    (tmp_path / "half.mha").write_bytes(data[: len(data) // 2])
    for extra in ((), ("--quiet",)):
        r = run_cli(tmp_path / "half.mha", "-o", tmp_path / "h.ply", *extra)
        assert r.returncode == 2 and r.stdout == ""
        assert r.stderr.count("\n") == 1 and r.stderr.startswith(
            "slicerecon: error: half.mha: truncated"), r.stderr
        assert not (tmp_path / "h.ply").exists()


def test_no_library_warning_even_with_python_warnings_on(tmp_path):
    """With every Python warning shown (PYTHONWARNINGS=default, as a developer's shell may
    have it), a run through ITK (mci) and VTK (an off-screen screenshot) prints no library
    warning: no SWIG DeprecationWarning, no VTK or ITK line."""
    src = tmp_path / "box.nrrd"
    a = np.zeros((6, 20, 20), np.uint8)
    a[1:5, 4:16, 4:16] = 1
    sitk.WriteImage(sitk.GetImageFromArray(a), os.fspath(src))
    env = {"PYTHONWARNINGS": "default"}
    r = run_cli(src, "-o", tmp_path / "b.ply", "--method", "mci", "--quiet", env=env)
    assert (r.returncode, r.stdout, r.stderr) == (0, "", "")
    r = run_cli("view", tmp_path / "b.ply", "--screenshot", tmp_path / "b.png", "--window",
                "120", "100", env=env)
    assert r.returncode == 0 and r.stderr == "", r.stderr
