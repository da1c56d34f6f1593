"""``slicerecon compare --truth``: the docs example on the shipped stack and its truth, and a
report whose every table is well formed, every measure defined, every figure explained."""

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from slicerecon.cli import main
from slicerecon.cli.report import (COLUMNS, DEFINITIONS, definitions, markdown_report,
                                   table_cells, values_table)

ROOT = Path(__file__).resolve().parents[1]
SYN = ROOT / "data_synthetic"


def tables(markdown: str) -> list[list[str]]:
    """Every Markdown table of a page: runs of lines that start with ``|``."""
    out, cur = [], []
    for line in markdown.splitlines() + [""]:
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            out.append(cur)
            cur = []
    return out


def check_table(lines: list[str]) -> list[str]:
    """A table's header cells, after checking it: a header with no empty cell, a ``---``
    rule with a cell per header cell, and every row with as many cells as the header."""
    head = table_cells(lines[0])
    assert all(head), f"empty header cell: {lines[0]}"
    assert table_cells(lines[1]) == ["---"] * len(head), lines[1]
    for row in lines[2:]:
        assert len(table_cells(row)) == len(head), f"{len(table_cells(row))} cells under " \
                                                    f"{len(head)}: {row}"
    return head


def test_the_shipped_truth_is_the_ellipsoid_of_truth_json():
    """``ellipsoid_dz4_truth.ply`` is the exact surface truth.json names: its enclosed
    volume is the closed form's to the icosphere's chord error (under 0.5 %)."""
    from slicerecon.io.meshes import read_mesh
    from slicerecon.mesh.checks import check_mesh
    from slicerecon.mesh.geometry import volume

    entry = next(e for e in json.loads((SYN / "truth.json").read_text())["stacks"]
                 if e.get("truth_mesh"))
    assert entry["file"] == "ellipsoid_dz4.tif"
    V, F = read_mesh(SYN / entry["truth_mesh"])
    assert check_mesh(V, F).ok
    assert volume(V, F) == pytest.approx(entry["volume_mm3"], rel=5e-3)
    assert volume(V, F) < entry["volume_mm3"]  # inscribed: its vertices are on the surface


def test_docs_compare_example_runs_and_its_report_is_well_formed(tmp_path, monkeypatch,
                                                                   capsys):
    """The ``compare --truth`` example of docs/cli.md, run as shown from the repository's
    data: it prints what the page shows; every table of report.md parses (a header with no
    empty cell, the same number of cells in every row); every column of the values table is
    defined below it with its unit; the figures are listed with how the bars are scaled;
    and the figures the page quotes are those of report.json."""
    page = (ROOT / "docs" / "cli.md").read_text()
    m = re.search(r"^    \$ (slicerecon compare \S+ --methods \S+ --truth \S+ --out cmp)\n"
                  r"((?:    [^$\n].*\n)+)", page, flags=re.M)
    assert m, "docs/cli.md shows no compare --truth example"
    argv = [a.replace("data_synthetic/", f"{SYN}/") for a in shlex.split(m.group(1))[1:]]
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [ln[4:] for ln in m.group(2).splitlines()]

    md = (tmp_path / "cmp" / "report.md").read_text()
    found = tables(md)
    assert len(found) == 2
    heads = [check_table(t) for t in found]
    report = json.loads((tmp_path / "cmp" / "report.json").read_text())
    cols = report["columns"]
    assert len(heads[0]) == len(cols) + 1 == 17  # method + 7 morph + 4 mesh + 4 accuracy + time
    for c in cols:
        name, unit = COLUMNS[c]
        assert f"- **{name}** ({unit or 'no unit'}): {DEFINITIONS[c]}" in md
    assert "divided by the largest (worst) value" in md and "`bars.png`" in md
    for png in ("bars.png", "figure.png"):
        assert (tmp_path / "cmp" / png).stat().st_size > 10_000

    # the figures the page quotes, from report.json
    rec = {r["method"]: r["values"] for r in report["records"]}
    quoted = page[m.end():m.end() + 1500]
    for method, key in (("circular", "mean_distance"), ("cp", "mean_distance"),
                        ("circular", "hd95"), ("sbi", "hd95")):
        assert f"{rec[method][key]:.3f}" in quoted, (method, key, rec[method][key])
    # the loft is the closest to the truth, as the page says
    assert min(rec, key=lambda k: rec[k]["mean_distance"]) == "circular"


def test_a_cell_with_a_pipe_does_not_split_the_row():
    """A header or an error holding ``|`` stays one cell (the volume error's header was
    ``|vol err|``, which split into three, so the header had two cells more than its rows)."""
    recs = [{"method": "a", "ok": True, "values": {"abs_volume_error": 1.5, "seconds": 2.0},
             "normalised": {"abs_volume_error": 1.0}},
            {"method": "b", "ok": False, "error": "x | y\nz"}]
    lines = values_table(recs, ["abs_volume_error", "seconds"])
    assert check_table(lines) == ["method", "abs volume error (mm^3)", "time (s)"]
    assert table_cells(lines[3])[1] == r"failed: x \| y z"
    report = {"input": "in|put", "columns": ["abs_volume_error", "seconds"], "records": recs,
              "notes": []}
    for t in tables(markdown_report(report)):
        check_table(t)


def test_every_column_has_a_definition():
    assert set(DEFINITIONS) == set(COLUMNS)
    assert definitions(["seconds"])[1].startswith("- **time** (s): wall time")


def test_the_bar_colours_are_all_different():
    """Twelve methods (every registered one) get twelve different colours, and the bars'
    axes are labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from slicerecon.cli.report import _draw_bars

    methods = [f"m{i}" for i in range(12)]
    bars = {m: {"travel": (i + 1) / 12, "hd95": 1.0} for i, m in enumerate(methods)}
    fig, ax = plt.subplots()
    _draw_bars(ax, methods, bars, ["travel", "hd95"])
    colours = {tuple(np.round(p.get_facecolor(), 3)) for p in ax.patches}
    assert len(colours) == 12
    assert ax.get_xlabel() and ax.get_ylabel() == "value / largest over the methods"
    plt.close(fig)
