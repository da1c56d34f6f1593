"""The examples of docs/api.md print what the page says they print."""

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api.md"


def _words(lines):
    """The printed text as one line of single-spaced words (the page wraps long output)."""
    return " ".join(" ".join(lines).split())


def test_api_examples_print_what_the_page_says(monkeypatch):
    """Every ```python block of the page runs, in order, in one namespace, from the
    repository root; its output is the block's lines that start with ``# `` (a comment
    that follows code on its line is not output)."""
    from slicerecon.reconstruct import METHODS

    monkeypatch.chdir(ROOT)
    blocks = re.findall(r"```python\n(.*?)```", API.read_text(), re.S)
    assert len(blocks) >= 10
    namespace: dict = {}
    for i, block in enumerate(blocks):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(block, f"{API.name} block {i}", "exec"), namespace)
        said = [line[2:] for line in block.splitlines() if line.startswith("# ")]
        got = out.getvalue().splitlines()
        if "mci" not in METHODS:  # the page lists it; it is there with its extra only
            said = [line.replace(", 'mci'", "") for line in said]
        assert _words(got) == _words(said), f"docs/api.md block {i} prints otherwise"


def test_the_comparison_sees_a_stale_line():
    """The comparison is not blind: one changed figure is a difference."""
    assert _words(["(5760, 3) (11516, 3)"]) != _words(["(5760, 3) (11515, 3)"])
    assert _words(["{'a': 1,", "  'b': 2}"]) == _words(["{'a': 1, 'b': 2}"])


#: The pages' reconstruction examples whose printed lines are checked: quick ones, from the
#: repository's data and ../shared/data_real (CI has both).
CLI_PAGES = ("docs/index.md", "docs/cli.md")
CLI_CHECKED = ("-o two.ply", "brain1.vtk", "gtv.vtp", "liver.stl", "-o scene.vtm",
               "-o surface.ply", "mcs.vtk", "li.ply", "torus.obj", "scene.vtp",
               "measure surface.ply", "kidney.seg.nrrd")


def _examples(page):
    """``(command, printed lines)`` of each ``$ slicerecon`` line of a page and the lines
    that follow it at its indentation up to the next command or the block's end."""
    lines = (ROOT / page).read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        s = line.lstrip()
        if not s.startswith("$ slicerecon "):
            continue
        indent = len(line) - len(s)
        printed = []
        for nxt in lines[i + 1:]:
            t = nxt.lstrip()
            if not t or t.startswith("$ ") or len(nxt) - len(t) < indent:
                break
            printed.append(nxt[indent:])
        out.append((s[2:].split("  #")[0].strip(), printed))
    return out


def _masked(text):
    return re.sub(r"in \d+\.\d+ s$", "in T s", text.rstrip())


@pytest.mark.parametrize("page", CLI_PAGES)
def test_cli_examples_print_what_the_pages_say(page, tmp_path, monkeypatch, capsys):
    """The reconstruction examples print the lines the page shows (times aside), run from
    a folder of their own with the repository's paths."""
    import shlex

    from slicerecon.cli import main

    from slicerecon.io.meshes import write_mesh
    from slicerecon.data.shapes import make_shape

    examples = [(c, p) for c, p in _examples(page) if p and any(k in c for k in CLI_CHECKED)]
    assert len(examples) >= 5
    monkeypatch.chdir(tmp_path)
    # the truth the measure example scores against, made as cli.md says
    write_mesh(*make_shape("sphere", radius=20.0, center=[20.0, 20.0, 20.0]).truth_mesh(),
               tmp_path / "sphere_truth.ply")
    for command, printed in examples:
        argv = [a.replace("data_synthetic/", f"{ROOT}/data_synthetic/")
                 .replace("../shared/", f"{ROOT.parent}/shared/") for a in shlex.split(command)[1:]]
        assert main(argv) == 0, command
        got = [_masked(x) for x in capsys.readouterr().out.splitlines()]
        assert got == [_masked(x) for x in printed], f"{page}: {command}"
