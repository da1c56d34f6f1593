"""The main job on real label maps from ../shared/data_real, through the CLI."""

import numpy as np
import pytest

from slicerecon.cli import main
from slicerecon.meshio import read_mesh
from slicerecon.metrics import check_mesh
from slicerecon.volume import read_volume

pytestmark = pytest.mark.realdata


def test_frog_all_labels_mc(real_data, tmp_path, capsys):
    src = real_data / "frogtissue" / "frogtissue.mhd"
    assert main([str(src), "-o", str(tmp_path / "frog.ply"), "--all-labels", "--method", "mc",
                 "-q"]) == 0
    vol = read_volume(src)
    present = [int(v) for v in vol.labels_present()]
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
