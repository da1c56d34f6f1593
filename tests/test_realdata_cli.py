"""The main job on real label maps from ../shared/data_real, through the CLI."""

import numpy as np
import pytest

from slicerecon.cli import main
from slicerecon.io.meshes import read_mesh
from slicerecon.mesh.checks import check_mesh
from slicerecon.io.volume import read_volume

pytestmark = pytest.mark.realdata


def _cli(*args):
    """The CLI in a fresh process, as a user runs it (each run is its own process).

    The frog's header under-states its compressed size; before ``read_volume`` corrected
    that (tests/test_native_memory.py), the voxels SimpleITK left undecompressed held
    whatever the process's memory held, so these tests ran the CLI in fresh processes."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "slicerecon", *map(str, args)],
                       capture_output=True, text=True)
    return r.returncode, r.stdout, r.stderr


FROG_LABELS = [*range(1, 18), 20, 21, 23, 24, 25, 26, 27, 29]


def test_frog_all_labels_mc(real_data, tmp_path):
    src = real_data / "frogtissue" / "frogtissue.mhd"
    code, _, err = _cli(src, "-o", tmp_path / "frog.ply", "--all-labels", "--method", "mc", "-q")
    assert code == 0, err
    vol = read_volume(src)
    present = FROG_LABELS
    files = sorted(tmp_path.glob("frog_*.ply"), key=lambda p: int(p.stem.split("_")[1]))
    assert [int(p.stem.split("_")[1]) for p in files] == present
    ox, oy, oz = vol.origin
    for p in files:
        V, F = read_mesh(p)
        c = check_mesh(V, F, self_intersections=False)
        assert c.watertight and c.manifold and c.oriented and c.outward, (p.name, c.problems())
        # in mm in the frame the file states: inside the image's physical extent
        ext = np.array(vol.shape[::-1]) * np.array(vol.spacing[::-1])
        assert np.all(V.min(0) >= np.array([ox, oy, oz]) - 1.0)
        assert np.all(V.max(0) <= np.array([ox, oy, oz]) + ext)


@pytest.mark.parametrize("case", ["brain1", "lung1"])
def test_pyradiomics_thick_slices(real_data, tmp_path, case):
    src = real_data / "pyradiomics_labels" / f"{case}_label.nrrd"
    out = tmp_path / f"{case}.vtp"
    assert main([str(src), "-o", str(out), "-q"]) == 0
    V, F = read_mesh(out)
    c = check_mesh(V, F)
    assert c.ok, c.problems()


def test_rtstruct_loft_agrees_with_the_mask_loft(real_data, tmp_path, capsys):
    """STS_001: the surface lofted straight from the RTSTRUCT's planar contours and the one
    reconstructed from the same case's mask agree to well under a pixel (0.977 mm)."""
    from slicerecon.measure.accuracy import surface_distance

    case = real_data / "ibsi_sts001"
    rt, mk = tmp_path / "rt.ply", tmp_path / "mask.ply"
    assert main([str(case / "rtstruct.dcm"), "-o", str(rt), "--roi", "GTV_Mass_CT"]) == 0
    assert "GTV_Mass_CT" in capsys.readouterr().out
    assert main([str(case / "CT_mask.nii.gz"), "-o", str(mk), "-q"]) == 0
    A, B = read_mesh(rt), read_mesh(mk)
    assert check_mesh(*A).ok, check_mesh(*A).problems()
    d = surface_distance(*A, *B, density=0.5)
    assert d["mean"] < 0.2 and d["hd95"] < 0.977, d


def test_rtstruct_bad_roi_and_method(real_data, tmp_path, capsys):
    rt = real_data / "ibsi_sts001" / "rtstruct.dcm"
    out = tmp_path / "x.ply"
    assert main([str(rt), "-o", str(out), "--roi", "Heart"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Heart" in err and "GTV_Mass_CT" in err
    assert main([str(rt), "-o", str(out), "--method", "mc"]) == 2
    assert "loft method" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_frog_all_labels_default_method_is_valid(real_data, tmp_path, capsys):
    """The default loft on the 15 frog organs (and the stray labels): every output passes the
    invariants; labels the loft could not mesh validly are said once each, in their result
    line, with no warning beside it."""
    src = real_data / "frogtissue" / "frogtissue.mhd"
    code, out, err = _cli(src, "-o", tmp_path / "frog.ply", "--all-labels")
    assert code == 0, err
    files = sorted(tmp_path.glob("frog_*.ply"))
    assert len(files) == 25
    for p in files:
        V, F = read_mesh(p)
        c = check_mesh(V, F)
        assert c.ok, (p.name, c.problems())
    warned = [ln for ln in err.splitlines() if ln.startswith("slicerecon: warning: ")]
    lines = out.splitlines()
    fell_back = [(lines[i - 1], ln) for i, ln in enumerate(lines) if ln.startswith("  made by ")]
    assert [w for w in warned if "instead" in w] == []
    # every label lofts: the two stray labels made of specks alone (which fell back, nothing
    # being above the speck size) are lofted on their specks, each a body; the nerve's thin
    # hole pair, whose strips folded on every grid, lofts since its rings can move near the
    # contours
    assert fell_back == []
    assert out.count("b-morph") >= 23
