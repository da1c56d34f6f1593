"""The examples of docs/api.md print what the page says they print."""

import os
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


#: Every page that shows commands: docs/*.md and the README.
PAGES = sorted([p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md")]
               + ["README.md"])

#: Pages whose commands take minutes (the whole frog, its 2.9 million-face scene).
SLOW_PAGES = ("docs/gallery.md",)


def _examples(page):
    """``(command, printed lines)`` of each ``$ `` line of a page (``slicerecon ...`` or
    ``python -c ...``) and the lines that follow it at its indentation up to the next
    command or the block's end; the command without its trailing ``# comment``."""
    lines = (ROOT / page).read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        s = line.lstrip()
        if not s.startswith(("$ slicerecon ", "$ python ")):
            continue
        indent = len(line) - len(s)
        printed = []
        for nxt in lines[i + 1:]:
            t = nxt.lstrip()
            if not t or t.startswith("$ ") or len(nxt) - len(t) < indent:
                break
            printed.append(nxt[indent:])
        out.append((s[2:], printed))
    return out


def _install_lines(page):
    """The ``slicerecon ...`` after ``&&`` in a page's ``pip install . && ...`` lines."""
    return [line.split("&&", 1)[1].strip() for line in (ROOT / page).read_text().splitlines()
            if line.lstrip().startswith("pip install . && slicerecon ")]


def _masked(text):
    """A printed line with what varies from run to run (a time) masked, and the
    repository's paths written as the page writes them (relative)."""
    text = text.replace(f"{ROOT}/", "").replace(f"{ROOT.parent}/", "../")
    return re.sub(r"in \d+\.\d+ s$", "in T s", text.rstrip())


def _expected_code(command, printed) -> int:
    """The exit code a shown command has: as its comment says (``# exit code N``), else 2
    where it prints an error, 1 where ``batch`` counts failed tasks, else 0."""
    said = re.search(r"#.*exit code (\d+)", command)
    if said:
        return int(said.group(1))
    if any(p.startswith("slicerecon: error:") for p in printed):
        return 2
    if any(re.search(r"\b[1-9]\d* failed$", p) for p in printed):
        return 1
    return 0


def _on_stderr(line) -> bool:
    return line.startswith(("slicerecon: error:", "slicerecon: warning:", "  failed: "))


def _argv(command):
    """A shown command's arguments, its paths made the repository's."""
    import shlex

    command = re.sub(r"\s+#.*$", "", command) if not command.startswith("python") else command
    return [a.replace("data_synthetic/", f"{ROOT}/data_synthetic/")
             .replace("../shared/", f"{ROOT.parent}/shared/") for a in shlex.split(command)]


def _page_params():
    out = []
    for page in PAGES:
        if not _examples(page) and not _install_lines(page):
            continue
        marks = [pytest.mark.slow] if page in SLOW_PAGES else []
        if page in SLOW_PAGES and not (ROOT.parent / "shared" / "data_real").is_dir():
            marks.append(pytest.mark.skip(reason="needs ../shared/data_real"))
        if page in SLOW_PAGES and not os.environ.get("SLICERECON_SLOW_DOCS"):
            # minutes of the suite's ten: the whole frog lofted once more (its every label
            # is lofted and checked by tests/test_realdata_cli.py)
            marks.append(pytest.mark.skip(reason="the whole frog again: run with "
                                                 "SLICERECON_SLOW_DOCS=1"))
        out.append(pytest.param(page, marks=marks))
    return out


def test_the_pages_show_commands():
    """The runner below is not idle: the pages show the commands it runs."""
    pages = {p.values[0] for p in _page_params()}
    assert {"docs/cli.md", "docs/index.md", "docs/gallery.md", "README.md"} <= pages
    assert sum(len(_examples(p)) for p in pages) >= 41


@pytest.mark.parametrize("page", _page_params())
def test_every_command_a_page_shows_runs_as_it_says(page, tmp_path, monkeypatch, capsys):
    """Every command a page shows (``$ slicerecon ...``, ``$ python -c ...``, and the
    ``slicerecon`` of ``pip install . && ...``) runs, in order, from a folder of its own
    with the repository's data and ../shared/data_real: with the exit code it shows (2 where
    it prints an error, ``# exit code N`` where it says so, else 0) and, where the page
    shows what it prints, those lines (times aside; errors and warnings on stderr, the rest
    on stdout)."""
    import subprocess
    import sys

    from slicerecon.cli import main
    from slicerecon.data.shapes import make_shape
    from slicerecon.io.meshes import write_mesh

    if "../shared/" in (ROOT / page).read_text() and not (ROOT.parent / "shared").is_dir():
        pytest.skip("needs ../shared/data_real")
    monkeypatch.chdir(tmp_path)
    # the truth the measure example scores against, made as cli.md says
    write_mesh(*make_shape("sphere", radius=20.0, center=[20.0, 20.0, 20.0]).truth_mesh(),
               tmp_path / "sphere_truth.ply")
    examples = _examples(page) + [(c, []) for c in _install_lines(page)]
    assert examples
    for command, printed in examples:
        argv = _argv(command)
        if argv[0] == "python":
            env = dict(__import__("os").environ, PYTHONPATH=str(ROOT))
            r = subprocess.run([sys.executable, *argv[1:]], cwd=tmp_path, env=env,
                               capture_output=True, text=True)
            assert r.returncode == 0, f"{page}: {command}: {r.stderr}"
            continue
        code = main(argv[1:])
        out, err = capsys.readouterr()
        assert code == _expected_code(command, printed), f"{page}: {command}: {err}"
        if not printed:
            continue
        want_out = [_masked(x) for x in printed if not _on_stderr(x)]
        want_err = [_masked(x) for x in printed if _on_stderr(x)]
        assert [_masked(x) for x in out.splitlines()] == want_out, f"{page}: {command}"
        if want_err:
            got_err = [_masked(x) for x in err.splitlines() if _on_stderr(x)]
            assert got_err == want_err, f"{page}: {command}"
