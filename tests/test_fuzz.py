"""The fuzz suite's cases as a fast property test (issue #23 item 3): random small stacks of
every kind ``pipelines/fuzz.py`` makes, through every method in this process, give a valid
closed surface inside the image's box or one clear error; damaged files give one clear
error; and the fuzz run's judge classifies outcomes as it says."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import fuzz  # noqa: E402

from slicerecon.errors import SliceReconError  # noqa: E402
from slicerecon.io.labelmap import Volume  # noqa: E402
from slicerecon.io.volume import read_volume  # noqa: E402
from slicerecon.mesh.checks import check_mesh  # noqa: E402
from slicerecon.reconstruct import reconstruct  # noqa: E402

FAST = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def judge_mesh(mesh, labels, spacing, origin, direction, method, cap):
    problems = check_mesh(mesh.vertices, mesh.faces).problems()
    if cap == "none" and method in fuzz.LOFTS:
        problems = [q for q in problems if not q.startswith(("not watertight", "not outward"))]
    assert problems == [], problems
    case = {"labels": labels, "spacing": spacing, "origin": origin, "direction": direction}
    lo, hi, to_index = fuzz._physical_box(case)
    idx = to_index(mesh.vertices)
    assert np.all(idx >= lo - 1e-6) and np.all(idx <= hi + 1e-6), (idx.min(0), idx.max(0))


@FAST
@given(seed=st.integers(0, 2**31 - 1), kind=st.sampled_from(fuzz.KINDS),
       method=st.sampled_from(fuzz.METHODS), cap=st.sampled_from(fuzz.CAPS))
def test_random_stacks_give_a_valid_surface_or_one_clear_error(seed, kind, method, cap):
    rng = np.random.default_rng(seed)
    labels = fuzz.make_stack(kind, rng, small=True)
    spacing, origin, direction = fuzz.random_geometry(rng, oblique=bool(seed % 2))
    try:
        vol = Volume.from_array(labels, spacing=spacing, origin=origin, direction=direction)
        present = vol.labels_present()
        label = int(present[seed % len(present)])
        options = {"cap": cap} if method in fuzz.LOFTS else {}
        mesh = reconstruct(vol, label=label, method=method, **options)
    except SliceReconError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "Traceback" not in msg
        # an empty loft (issue #23, the loft's: "mesh F must hold at least one face") is a
        # defect the fuzz run reports; every other error must be a stated one
        assert method in fuzz.LOFTS or not msg.startswith("mesh F must hold"), msg
        return
    judge_mesh(mesh, labels, spacing, origin, direction, method, cap)


@FAST
@given(seed=st.integers(0, 2**31 - 1))
def test_damaged_and_unusable_files_give_one_clear_error(seed):
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as d:
        case = fuzz.bad_file_case(rng, 0, Path(d))
        with pytest.raises(SliceReconError) as exc:
            read_volume(case["src"])
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{case['src'].name}: "), (case["kind"], msg)


# ---------------------------------------------------------------- the judge


def result(rc=0, stdout="", stderr="", outputs=(), temps=(), alive=(), timed_out=False):
    return {"cmd": ["python", "-m", "slicerecon", "/x/stack.nrrd", "-o", "/x/out/mesh.ply"],
            "returncode": rc, "stdout": stdout, "stderr": stderr, "seconds": 1.0,
            "timed_out": timed_out, "alive": list(alive), "outputs": list(outputs),
            "temps": list(temps), "outdir": Path("/nonexistent")}


def test_classify_errors_signals_and_leftovers():
    good = {"group": "stack", "kind": "blobs", "quiet": True}
    bad = {"group": "bad file", "kind": "nan", "bad": True, "quiet": True}
    line = "slicerecon: error: stack.nrrd: 1 voxel(s) hold NaN or infinite values\n"
    assert fuzz.classify(bad, result(2, stderr=line))[0] == "clear error"
    assert fuzz.classify(bad, result(0))[0] == "accepted bad input"
    assert fuzz.classify(bad, result(2, stderr=line + line))[0] == "unclear error"
    assert fuzz.classify(bad, result(2, stderr="ITK says no\n"))[0] == "unclear error"
    nodir = "slicerecon: error: /x/out/mesh.ply: directory /x/out does not exist\n"
    assert fuzz.classify(bad, result(2, stderr=nodir))[0] == "clear error"
    inner = "slicerecon: error: stack.nrrd: label 1: mesh F must hold at least one face\n"
    assert fuzz.classify(good, result(2, stderr=inner))[0] == "unclear error"
    assert fuzz.classify(bad, result(2, stderr=line, outputs=["mesh.ply"]))[0] == "leftover"
    assert fuzz.classify(bad, result(2, stderr=line, temps=["tmpab12"]))[0] == "leftover"
    trace = "Traceback (most recent call last):\n  File ...\nValueError: boom\n"
    assert fuzz.classify(good, result(1, stderr=trace)) == ("crash", "exit 1: ValueError: boom")
    assert fuzz.classify(good, result(-11))[0] == "crash"
    assert fuzz.classify(good, result(0, timed_out=True))[0] == "timeout"
    assert fuzz.classify(good, result(0, alive=[123]))[0] == "leftover"
    assert fuzz.classify(good, result(0))[0] == "broken mesh"  # exit 0, nothing written
    for sig, rc in (("SIGINT", 130), ("SIGTERM", 143), ("SIGKILL", -9)):
        case = {"group": "signal", "kind": sig, "signal": sig}
        err = "" if sig == "SIGKILL" else "slicerecon: interrupted\n"
        assert fuzz.classify(case, result(rc, stderr=err))[0] == "clear error"
        assert fuzz.classify(case, result(rc, stderr=err,
                                          outputs=[".mesh.x.partial.ply"]))[0] == "leftover"
        assert fuzz.classify(case, result(1, stderr=trace))[0] == "crash"
    # SIGTERM before the handler is set (Python starting): the default action, no message
    term = {"group": "signal", "kind": "SIGTERM", "signal": "SIGTERM"}
    assert fuzz.classify(term, result(-15))[0] == "clear error"
    assert fuzz.classify(term, result(143, stderr=""))[0] == "unclear error"


def test_cases_are_seeded(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    for i in range(12):
        ca, cb = fuzz.make_case(5, i, a), fuzz.make_case(5, i, b)
        assert (ca["group"], ca["kind"], ca["args"]) == (cb["group"], cb["kind"], cb["args"])
        assert Path(ca["src"]).name == Path(cb["src"]).name
        if Path(ca["src"]).exists():
            assert Path(ca["src"]).read_bytes() == Path(cb["src"]).read_bytes()


@pytest.mark.slow
def test_a_few_cases_through_the_command_line(tmp_path):
    """Three cases run as the fuzz run runs them (a subprocess each): a stack, a bad file
    and bad arguments, each ``ok`` or a ``clear error``."""
    seen = set()
    for i in range(40):
        group = fuzz.make_case(0, i, tmp_path)["group"]
        if group in seen or group == "signal":
            continue
        seen.add(group)
        row = fuzz.one(0, i, 300, tmp_path / "saved")
        assert row["class"] in ("ok", "clear error"), row
        if len(seen) == 3:
            break
    assert seen == {"stack", "bad file", "bad args"}


def test_classify_an_all_labels_run_where_some_labels_failed():
    """Exit 1 of ``--all-labels`` (some labels written, some failed): clear when each failure
    is its own line and the last names them; a traceback is a crash, a stray line unclear."""
    good = {"group": "stack", "kind": "many_labels"}

    def all_labels(rc, stderr, outputs=()):
        r = result(rc, stderr=stderr, temps=())
        r["cmd"] = [*r["cmd"], "--all-labels"]
        return r

    said = ("slicerecon: label 5 failed: stack.nrrd: label 5: with --cap none a region on "
            "one slice has no surface\n"
            "slicerecon: 1 of 6 labels failed (5 written or already there; rerun with --resume "
            "to make only the failed): label 5: with --cap none a region on one slice\n")
    assert fuzz.classify(good, all_labels(1, said))[0] == "clear error"
    assert fuzz.classify(good, all_labels(1, said + "ITK says no\n"))[0] == "unclear error"
    assert fuzz.classify(good, all_labels(1, said.splitlines()[0] + "\n"))[0] == "unclear error"
    trace = "Traceback (most recent call last):\n  File ...\nValueError: boom\n"
    assert fuzz.classify(good, all_labels(1, trace))[0] == "crash"
    # a Ctrl-C that the interpreter ends by the signal itself, once the line is printed
    case = {"group": "signal", "kind": "SIGINT", "signal": "SIGINT"}
    assert fuzz.classify(case, result(-2, stderr="slicerecon: interrupted\n"))[0] == "clear error"
