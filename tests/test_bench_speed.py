"""The speed benchmark's report: ratios over the common labels and the floor of the exact test."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import bench_speed as bs  # noqa: E402


def _result(method, rows, *, read=0.5, boxes=0.25):
    """One worker result on the original stack; ``rows``: label -> (seconds, check_s, faces)."""
    return {"method": method, "factor": 1, "shape": [3, 4, 5], "read_s": read, "boxes_s": boxes,
            "upsample_s": 0.0, "warmup_s": 1.0, "rss_import_mib": 100.0, "rss_ready_mib": 200.0,
            "rss_peak_mib": 300.0,
            "rows": [{"label": lab, "status": "ok", "box": [1, 2, 3], "seconds": s,
                      "n_faces": n, **({} if c is None else {"check_s": c})}
                     for lab, (s, c, n) in rows.items()]}


def test_report_ratio_and_floor_of_the_exact_test():
    results = {("circular", 1): _result("circular", {1: (8.0, 2.0, 100), 2: (4.0, 1.0, 50)}),
               ("mc-smooth", 1): _result("mc-smooth", {1: (1.0, 0.5, 60), 2: (0.25, 0.25, 30)})}
    lines, summary = bs.report(results, ["circular", "mc-smooth"], [1, 2], 1)
    # end to end = read + boxes + the labels: 12.75 against 2.0
    assert summary["ratio_end_to_end"] == pytest.approx(12.75 / 2.0)
    assert summary["ratio_labels"] == pytest.approx(12.0 / 1.25)
    assert summary["exact_check_s"] == {"circular": pytest.approx(3.0),
                                        "mc-smooth": pytest.approx(0.75)}
    # the floor: the test of the first method's outputs against the reference's whole run
    assert summary["ratio_floor_of_the_check"] == pytest.approx(3.0 / 2.0)
    text = "\n".join(lines)
    assert "| circular | 3.00 | 150 |" in text and "| mc-smooth | 0.75 | 90 |" in text
    assert "takes 1.50x the mc-smooth run end to end" in text


def test_report_leaves_the_floor_out_without_checks():
    results = {("circular", 1): _result("circular", {1: (8.0, None, 100)}),
               ("mc-smooth", 1): _result("mc-smooth", {1: (1.0, None, 60)})}
    lines, summary = bs.report(results, ["circular", "mc-smooth"], [1], 1)
    assert "ratio_floor_of_the_check" not in summary
    assert not any("exact self-intersection test costs" in line for line in lines)
    assert summary["ratio_end_to_end"] == pytest.approx(8.75 / 1.75)


def test_merge_repeats_keeps_each_labels_fastest_run_and_check():
    a = _result("circular", {1: (8.0, 2.0, 100), 2: (3.0, 1.5, 50)})
    b = _result("circular", {1: (6.0, 2.5, 100), 2: (4.0, 1.0, 50)}, read=0.25)
    out = bs.merge_repeats([a, b])
    assert [r["seconds"] for r in out["rows"]] == [6.0, 3.0]
    assert [r["check_s"] for r in out["rows"]] == [2.0, 1.0]
    assert out["read_s"] == 0.25 and out["labels_s"] == pytest.approx(9.0)


def test_report_of_several_methods_ratios_to_the_reference_and_verification_inside():
    def with_verify(res, v):
        for row in res["rows"]:
            row["verify_s"] = v
        return res

    results = {("circular", 1): with_verify(_result("circular", {1: (8.0, 2.0, 100)}), 3.0),
               ("sbi", 1): _result("sbi", {1: (4.0, 1.0, 80)}),
               ("mci", 1): _result("mci", {1: (16.0, 1.0, 90)}),
               ("mc-smooth", 1): _result("mc-smooth", {1: (1.0, 0.5, 60)})}
    methods = ["circular", "sbi", "mci", "mc-smooth"]
    lines, summary = bs.report(results, methods, [1], 1, "mc-smooth")
    e2e = {m: 0.75 + s for m, s in (("circular", 8.0), ("sbi", 4.0), ("mci", 16.0),
                                     ("mc-smooth", 1.0))}
    for m in methods:
        assert summary["ratios"][m] == pytest.approx(e2e[m] / e2e["mc-smooth"])
    assert summary["totals"]["circular x1"]["verify_s"] == pytest.approx(3.0)
    assert summary["totals"]["sbi x1"]["verify_s"] is None      # no loft, no own check
    assert summary["faster_than"] == ["mci"] and summary["slower_than"] == ["sbi"]
    text = "\n".join(lines)
    assert "| original (3, 4, 5) | circular | 8.75 | 3.00 | **5.00x** | 100 |" in text
    assert "of which its verification 1.71x" in text
    # every table row has its header's cell count
    for block in text.split("\n\n"):
        rows = [r for r in block.splitlines() if r.startswith("|")]
        if rows:
            assert len({r.count("|") for r in rows}) == 1, block


def test_default_methods_are_the_loft_and_the_users_alternatives():
    assert bs.default_methods("circular") == ["circular", "linear", "sbi", "mci", "mc-smooth",
                                              "mc"]
