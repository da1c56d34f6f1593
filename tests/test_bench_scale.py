"""The scale benchmark: its memory measure, its report's figures, and a tiny run end to end.

The generator's own properties (labels, kinds, sizes, holes, no overlap, determinism) are in
``tests/test_body.py``.
"""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import bench_scale as bsc  # noqa: E402

_ALLOC = ("import numpy as np, time; a = np.ones({mib} * 2**20 // 8); a[::512] += 1; "
          "time.sleep(0.8)")


def test_peak_memory_of_a_child_and_of_its_own_child():
    """``ru_maxrss`` from ``wait4`` sees the child's peak, and that of a process the child
    started and reaped (the larger of the two); the polled tree sum sees the allocation;
    this process's own peak is not in the child's (it was, through vfork, before the
    launcher: a 400 MiB measurement gave 493 MiB in a test worker that had held more)."""
    import numpy as np

    big = np.ones(700 * 2 ** 20 // 8)  # this process's high-water mark above the child's
    big[::512] += 1
    del big
    one = bsc.run_measured([sys.executable, "-c", _ALLOC.format(mib=300)])
    assert one["returncode"] == 0
    assert 300 <= one["maxrss_mib"] < 450
    assert 250 <= one["tree_peak_mib"] < 450
    inner = _ALLOC.format(mib=400)
    nested = bsc.run_measured([sys.executable, "-c",
                               f"import subprocess, sys; subprocess.run([sys.executable, '-c', "
                               f"{inner!r}], check=True)"])
    assert nested["returncode"] == 0 and 400 <= nested["maxrss_mib"] < 550
    failed = bsc.run_measured([sys.executable, "-c", "import sys; sys.exit(3)"])
    assert failed["returncode"] == 3 and failed["cpu_s"] > 0


def _checks(labels, *, bad=(), faces=10, tag=""):
    return {lab: {"ok": lab not in bad, "problems": ["x"] if lab in bad else [],
                  "faces": faces, "sha256": f"{tag}{lab}"} for lab in labels}


def _result():
    """Two counts, two methods, one batch run with one differing file."""
    def run(n, m, seconds, cpu, rss, checks):
        return {"labels": n, "method": m, "returncode": 0, "seconds": seconds, "cpu_s": cpu,
                "maxrss_mib": rss, "tree_peak_mib": rss + 1, "checks": checks,
                "lines": {lab: (10, 0.5) for lab in checks}}

    objects = [{"label": i, "kind": "organ" if i == 3 else "vessel", "variant": "single",
                "box": [[0, 2], [0, 3], [0, 4 + i]], "voxels": 5} for i in range(1, 5)]
    return {"config": {"counts": [2, 4], "seed": 0, "shape": [8, 9, 10],
                       "spacing": [3.0, 0.8, 0.8], "methods": ["circular", "mc-smooth"],
                       "batch": True, "batch_labels": 4, "batch_workers": 2,
                       "default_method": "circular", "reference": "mc-smooth"},
            "objects": objects, "finished": True,
            "runs": [run(2, "circular", 10.0, 8.0, 400.0, _checks([1, 2])),
                     run(2, "mc-smooth", 4.0, 2.0, 300.0, _checks([1, 2], tag="m")),
                     run(4, "circular", 30.0, 32.0, 420.0, _checks([1, 2, 3], bad=(3,))),
                     run(4, "mc-smooth", 8.0, 4.0, 310.0, _checks([1, 2, 3, 4], tag="m"))],
            "batch": [{"labels": 4, "method": "mc-smooth", "returncode": 0, "seconds": 20.0,
                       "maxrss_mib": 350.0, "tree_peak_mib": 900.0,
                       "sha256": {1: "m1", 2: "m2", 3: "m3", 4: "other"}}]}


def test_summary_ratios_growth_validity_and_identity():
    s = bsc.summarize(_result())
    assert s["ratios"] == {"circular": {2: pytest.approx(2.5), 4: pytest.approx(3.75)}}
    # seconds per label: 5 -> 7.5 (circular), 2 -> 2 (mc-smooth)
    assert s["growth"]["circular"] == {2: pytest.approx(1.0), 4: pytest.approx(1.5)}
    assert s["growth"]["mc-smooth"] == {2: pytest.approx(1.0), 4: pytest.approx(1.0)}
    # the same from CPU time: circular 4 -> 8 per label, mc-smooth 1 -> 1
    assert s["ratios_cpu"] == {"circular": {2: pytest.approx(4.0), 4: pytest.approx(8.0)}}
    assert s["growth_cpu"]["circular"] == {2: pytest.approx(1.0), 4: pytest.approx(2.0)}
    assert s["growth_cpu"]["mc-smooth"] == {2: pytest.approx(1.0), 4: pytest.approx(1.0)}
    rows = {(r["labels"], r["method"]): r for r in s["rows"]}
    bad = rows[(4, "circular")]
    assert (bad["files"], bad["valid"], bad["invalid"], bad["missing"]) == (3, 2, [3], [4])
    assert rows[(2, "circular")]["largest_box"] == 2 * 3 * 6
    assert rows[(4, "circular")]["largest_box"] == 2 * 3 * 8
    assert s["nested"] == {"circular": {"identical": 2, "different": 0},
                           "mc-smooth": {"identical": 2, "different": 0}}
    assert s["batch"][0]["identical"] == 3 and s["batch"][0]["different"] == [4]
    assert s["batch"][0]["to_cli"] == pytest.approx(20.0 / 8.0)
    # the printed per-label times (0.5 s, 10 faces each) by kind at 4 labels
    assert s["by_kind"] == {"labels": 4, "kinds": {
        "vessel": {"circular": {"labels": 2, "seconds": 1.0, "faces": 20},
                   "mc-smooth": {"labels": 3, "seconds": 1.5, "faces": 30}},
        "organ": {"circular": {"labels": 1, "seconds": 0.5, "faces": 10},
                  "mc-smooth": {"labels": 1, "seconds": 0.5, "faces": 10}}}}


def test_report_states_the_figures():
    text = "\n".join(bsc.report(_result(), command="python pipelines/bench_scale.py",
                                revision="abc", date="d"))
    assert ("| 4 | circular | 0 | 30.0 | 32.0 | 7.50 | 8.00 | 1.50x / 2.00x | 420 | 421 | 3 "
            "| 2 | 30 | 1.5 |") in text
    assert ("**Time circular / mc-smooth** (same run), wall: 2 labels 2.50x, 4 labels 3.75x; "
            "CPU: 2 labels 4.00x, 4 labels 8.00x") in text
    assert ("seconds per label at 4 labels are 1.50x those at 2 (wall), 2.00x (CPU) (more "
            "than linear") in text
    assert ("seconds per label at 4 labels are 1.00x those at 2 (wall), 1.00x (CPU) (at most "
            "linear") in text
    assert "**Valid outputs**: 10 of 11 files pass `check_mesh`; 1 label(s) without a file." \
        in text
    assert "4 labels, circular: invalid [3], missing [4]" in text
    assert "3 of 4 files byte-identical (sha256) to the main command's; different or " \
        "missing: [4]." in text
    assert "largest tree peak 900 MiB" not in text  # batch memory is stated on its own line
    assert "| vessel | 3 | 1.0 | 20 | 1.5 | 30 | 0.67x |" in text
    assert "| organ | 1 | 0.5 | 10 | 0.5 | 10 | 1.00x |" in text
    assert "(2.50x the main command's)" in text
    assert "Partial" not in text


@pytest.mark.slow
def test_a_tiny_run_end_to_end(tmp_path):
    """Two nested maps of one and two labels through the command line and through batch:
    every file there, valid, the CLI's face counts those of the files read back, the first
    label's file the same in both maps, batch byte-identical."""
    res = bsc.run_benchmark(counts=(1, 2), seed=2, shape=(24, 64, 64),
                            methods=["circular", "mc-smooth"], batch_labels=2,
                            batch_methods=["mc-smooth"], batch_workers=1,
                            workdir=tmp_path / "w")
    assert res["finished"] and len(res["runs"]) == 4 and len(res["batch"]) == 1
    for run in res["runs"]:
        assert run["returncode"] == 0, run["stderr"]
        assert sorted(run["checks"]) == list(range(1, run["labels"] + 1))
        assert all(c["ok"] for c in run["checks"].values()), run["checks"]
        assert {lab: f for lab, (f, _) in run["lines"].items()} == \
            {lab: c["faces"] for lab, c in run["checks"].items()}
        assert run["maxrss_mib"] > 50 and run["tree_peak_mib"] > 0 and run["cpu_s"] > 0
    s = bsc.summarize(res)
    assert s["nested"] == {"circular": {"identical": 1, "different": 0},
                           "mc-smooth": {"identical": 1, "different": 0}}
    assert s["batch"][0]["returncode"] == 0
    assert s["batch"][0]["identical"] == s["batch"][0]["files"] == 2
    out = tmp_path / "scale.md"
    bsc.write_report(res, out, command="c", revision="r", date="d")
    assert "2 of 2 files byte-identical" in out.read_text()
    assert out.with_suffix(".json").stat().st_size > 0


@pytest.mark.slow
def test_repeats_keep_the_fastest_and_compare_the_files(tmp_path):
    res = bsc.run_benchmark(counts=(1,), seed=2, shape=(24, 64, 64), methods=["mc-smooth"],
                            batch=False, repeat=2, workdir=tmp_path / "w")
    (run,) = res["runs"]
    assert len(run["seconds_all"]) == len(run["cpu_all"]) == 2
    assert run["seconds"] == min(run["seconds_all"]) and run["cpu_s"] == min(run["cpu_all"])
    assert run["repeats_identical"] and run["returncode"] == 0
    assert sorted(p.name for p in (tmp_path / "w" / "cli_1_mc-smooth").iterdir()) == \
        ["run0", "run1"]


def test_the_json_gives_the_same_page_back(tmp_path):
    """``--report JSON`` rewrites the page from the JSON alone: the same figures."""
    res = _result()
    page = tmp_path / "scale.md"
    bsc.write_report(res, page, command="python pipelines/bench_scale.py", revision="abc",
                     date="d")
    back, head = bsc.read_result(page.with_suffix(".json"))
    assert head == {"revision": "abc", "date": "d", "command": "python pipelines/bench_scale.py"}
    assert bsc.summarize(back) == bsc.summarize(res)
    again = tmp_path / "again.md"
    assert bsc.main(["--report", str(page.with_suffix(".json")), "--out", str(again),
                     "--no-figure"]) == 0
    assert again.read_text() == page.read_text()


def test_an_earlier_runs_batch_is_stated_with_the_identity_of_the_files():
    now, before = _result(), _result()
    before["runs"][3]["checks"][2]["sha256"] = "changed"  # one file differs between runs
    bsc.attach_earlier(now, before, {"revision": "old", "date": "then", "command": "c"})
    text = "\n".join(bsc.earlier_lines(now))
    # 2 + 2 + 3 + 4 files in the earlier runs, one of them different
    assert "wrote 10 of 11 files byte-identical to that run's" in text
    assert "at git old (then)" in text
    assert ("**Batch, 4 labels, mc-smooth** (2 local Dask workers): exit 0, 20.0 s wall "
            "(2.50x that run's main command), tree peak 900 MiB; 2 of 4 files") in text
    assert bsc.earlier_lines(_result()) == []
