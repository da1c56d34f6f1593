"""The examples of docs/api.md print what the page says they print."""

import contextlib
import io
import re
from pathlib import Path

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
