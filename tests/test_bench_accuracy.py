"""The accuracy benchmark's verdicts: the target, ties at the HD95 floor, the band."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import bench_accuracy as ba  # noqa: E402

from slicerecon.io.volume import Volume  # noqa: E402


def _records(dz, circular, others, floor):
    """Records of one (case, spacing): ``circular`` and ``others`` map a method to
    ``(mean, hd95)``."""
    out = []
    for m, (mean, hd95) in {"circular": circular, **others}.items():
        out.append({"case": "c", "dz": dz, "method": m, "status": "ok", "mean": mean,
                    "hd95": hd95, "hd95_floor": floor})
    return out


@pytest.mark.parametrize("dz, circular, others, floor, meets, tie", [
    (4.0, (0.2, 1.0), {"mc": (0.3, 1.1)}, 0.5, True, False),       # lower on both
    (4.0, (0.2, 1.0), {"mc": (0.3, 1.0)}, 1.0, False, True),       # HD95 tied at the floor
    (4.0, (0.2, 1.0), {"mc": (0.3, 1.0)}, 0.8, False, False),      # tied above the floor
    (4.0, (0.2, 1.0), {"mc": (0.3, 0.9)}, 1.0, False, False),      # another is lower (left the band)
    (4.0, (0.4, 1.0), {"mc": (0.3, 1.0)}, 1.0, False, False),      # the mean misses
    (2.0, (0.2, 1.05), {"mc": (0.3, 1.0)}, 0.0, True, False),      # within 10 % at 2 mm
])
def test_verdicts(dz, circular, others, floor, meets, tie):
    row, = ba.compare(_records(dz, circular, others, floor), ["circular", *others])
    assert row["meets"] is meets and row.get("tie_at_floor", False) is tie
    assert row["hd95_floor"] == floor
    s = ba.summarise([row])
    assert s["pairs_meeting"] == int(meets) and s["pairs_tied_at_floor"] == int(tie)
    assert s["cases_meeting_with_ties"] == int(meets or tie)
    line = ba.summary_line(s, True)
    assert ("tie" in line) is tie


def test_band_is_half_a_slice_beyond_the_label_slices():
    lab = np.zeros((6, 4, 4), np.uint8)
    lab[2:5, 1:3, 1:3] = 1
    vol = Volume.from_array(lab, spacing=(3.0, 1.0, 1.0), origin=(0.0, 0.0, 10.0))
    lo, hi, n = ba.data_band(vol)
    z0 = float(vol.frame_origin[2])
    assert (lo, hi) == (z0 + 2 * 3.0 - 1.5, z0 + 4 * 3.0 + 1.5)
    assert np.allclose(n, [0.0, 0.0, 1.0])
    V = np.array([[0.0, 0.0, lo + 0.1], [0.0, 0.0, hi - 0.1]])
    assert ba.beyond_band(V, (lo, hi, n)) == 0.0
    assert ba.beyond_band(V + [0.0, 0.0, 0.6], (lo, hi, n)) == pytest.approx(0.5)
    assert ba.beyond_band(V - [0.0, 0.0, 0.3], (lo, hi, n)) == pytest.approx(0.2)


def test_records_name_the_method_that_made_the_surface():
    """A loft that fell back is recorded as made by its fallback, with the reason; a loft
    that lofted, with its treatments."""
    fell = ba.made_by_method({"method": "sbi", "method_requested": "circular",
                              "loft_failed": "the lofted surface fails its checks"})
    assert fell == {"made_by": "sbi", "loft_failed": "the lofted surface fails its checks"}
    lofted = ba.made_by_method({"method": "circular", "loft": {"treatments": {"b-morph": 8}}})
    assert lofted == {"made_by": "circular", "treatments": {"b-morph": 8}}
    row = {"case": "c", "dz": 4.0, "method": "circular", "status": "ok", **fell}
    assert "(made by sbi: the lofted surface fails its checks)" in ba.result_table([row])[2]


def test_revision_is_the_code_that_ran(tmp_path, monkeypatch):
    """The header's revision is asked before the run writes anything and remembered: the
    run's own outputs do not mark it dirty (they did: every table said ``-dirty``), while a
    tree that was dirty when the run started still says so."""
    import subprocess

    import _bench

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "table.md").write_text("old\n")
    git("add", "table.md")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    monkeypatch.setattr(_bench, "ROOT", tmp_path)
    _bench.git_revision.cache_clear()
    try:
        clean = _bench.git_revision()
        assert clean and not clean.endswith("-dirty")
        (tmp_path / "table.md").write_text("the run's new table\n")  # what a benchmark writes
        assert _bench.git_revision() == clean
        _bench.git_revision.cache_clear()  # a new run, started on a dirty tree
        assert _bench.git_revision() == clean + "-dirty"
    finally:
        _bench.git_revision.cache_clear()
