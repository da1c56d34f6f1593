"""slicerecon compare and slicerecon measure: reports, figures, failures, errors."""

import argparse
import json
import math

import numpy as np
import pytest

from slicerecon.cli import compare as C
from slicerecon.cli import measure as measure_cli
from slicerecon.measure.measures import MEASURES
from slicerecon.morph.morphs import MORPHS, MorphSpec


def _parser():
    p = argparse.ArgumentParser(prog="slicerecon")
    sub = p.add_subparsers(dest="command", required=True)
    C.add_parser(sub)
    measure_cli.add_parser(sub)
    return p


def run(argv):
    args = _parser().parse_args([str(a) for a in argv])
    return args.func(args)


def _is_png(path):
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- normalisation

def test_normalise_divides_by_the_best_and_bars_by_the_largest():
    recs = [{"method": "a", "ok": True, "values": {"x": 2.0, "y": 0.0}},
            {"method": "b", "ok": True, "values": {"x": 4.0, "y": 3.0}},
            {"method": "c", "ok": False, "values": {"x": 0.5}},          # failed: ignored
            {"method": "d", "ok": True, "values": {"x": None, "y": float("nan")}}]
    C.normalise(recs, ["x", "y"])
    assert recs[0]["normalised"] == {"x": 1.0, "y": 1.0}
    assert recs[1]["normalised"] == {"x": 2.0, "y": math.inf}
    assert recs[0]["bars"] == {"x": 0.5, "y": 0.0} and recs[1]["bars"] == {"x": 1.0, "y": 1.0}
    assert recs[2]["normalised"] == {} and recs[3]["normalised"] == {}


# ---------------------------------------------------------------- a pair of curves

def test_compare_pair_writes_every_file_with_every_measure(tmp_path):
    from slicerecon.data.pairs import s_strokes

    P, Q = s_strokes()
    rep = C.compare_pair(P, Q, ["linear", "circular"], out=tmp_path, label="S")
    saved = json.loads((tmp_path / "report.json").read_text())
    assert [r["method"] for r in saved["records"]] == ["linear", "circular"]
    for r in saved["records"]:
        assert r["ok"] and r["error"] is None
        for k in MEASURES:
            assert np.isfinite(r["values"][k])
        assert r["values"]["seconds"] > 0
        assert r["compatibility"] == "b-compatible"
        for f in r["files"]:
            assert _is_png(tmp_path / f.split("/")[-1])
    # strokes: every morph measured at u = min(L_P, L_Q) / DEFAULT_SAMPLES of the open curves
    from slicerecon.contours.curves import curve_length
    from slicerecon.measure.measures import DEFAULT_SAMPLES

    u = min(curve_length(P, closed=False), curve_length(Q, closed=False)) / DEFAULT_SAMPLES
    assert saved["sampling"]["spacing"] == pytest.approx(u, rel=1e-12)
    # the circular b-morph between mirror S-strokes has (nearly) no distortion, the linear some
    lin, cir = saved["records"]
    assert cir["values"]["distortion"] < 0.1 * lin["values"]["distortion"]
    assert cir["normalised"]["distortion"] == 1.0
    assert lin["normalised"]["distortion"] == pytest.approx(
        lin["values"]["distortion"] / cir["values"]["distortion"])
    for name in ("bars.png", "figure.png", "linear_curves.png", "circular_trajectories.png",
                 "circular_surface.png"):
        assert _is_png(tmp_path / name)
    md = (tmp_path / "report.md").read_text()
    assert "| linear |" in md and "Normalised to the best" in md
    assert len(rep["panels"]) == 2


def test_the_drawn_surface_is_made_only_for_figures(tmp_path, monkeypatch):
    """The 96-column surface a panel shows is made when the figures are drawn, not without."""
    from slicerecon.measure import measures
    from slicerecon.data.pairs import offset_circles

    drawn = []
    real = measures.stacked_surface

    def spy(*a, **k):
        drawn.append(k.get("columns"))
        return real(*a, **k)

    monkeypatch.setattr(measures, "stacked_surface", spy)
    P, Q = offset_circles(n=64)
    C.compare_pair(P, Q, ["linear"], out=tmp_path / "a", figures=False)
    assert 96 not in drawn
    C.compare_pair(P, Q, ["linear"], out=tmp_path / "b", figures=True)
    assert drawn.count(96) == 1


def test_a_failing_method_is_recorded_and_the_others_go_on(tmp_path, monkeypatch):
    def broken(P, Q, **kw):
        raise RuntimeError("solver diverged\nsecond line")

    monkeypatch.setitem(MORPHS, "broken", MorphSpec("broken", broken, "baseline", "test"))
    from slicerecon.data.pairs import offset_circles

    P, Q = offset_circles(n=64)
    rep = C.compare_pair(P, Q, ["broken", "linear"], out=tmp_path, figures=False)
    bad, good = rep["records"]
    # one line: the message's lines folded into one (errors.one_line)
    assert not bad["ok"] and bad["error"] == "RuntimeError: solver diverged second line"
    assert good["ok"] and good["normalised"]["travel"] == 1.0
    md = (tmp_path / "report.md").read_text()
    assert "broken**: RuntimeError: solver diverged second line" in md
    assert not (tmp_path / "figure.png").exists()


def test_cli_pair_of_curve_files(tmp_path, capsys):
    t = 2 * np.pi * np.arange(80) / 80
    a = np.column_stack([np.cos(t), np.sin(t)])
    np.savetxt(tmp_path / "a.csv", np.vstack([a, a[:1]]), delimiter=",")
    np.savetxt(tmp_path / "b.csv", np.vstack([2 * a, 2 * a[:1]]), delimiter=",")
    out = tmp_path / "r"
    assert run(["compare", "--pair", tmp_path / "a.csv", tmp_path / "b.csv", "--methods",
                "linear,circular", "--out", out, "--no-figures"]) == 0
    saved = json.loads((out / "report.json").read_text())
    for r in saved["records"]:
        assert r["values"]["travel"] == pytest.approx(1.0, abs=2e-3)       # concentric radii 1, 2
        assert r["values"]["stretch"] == pytest.approx(2 * np.pi, rel=5e-3)
    assert "all ran" in capsys.readouterr().out


@pytest.mark.parametrize("argv, match", [
    (["compare", "--out", "{tmp}/r"], "either INPUT"),
    (["compare", "x.tif", "--pair", "s_strokes", "--out", "{tmp}/r"], "either INPUT"),
    (["compare", "--pair", "circles", "--out", "{tmp}/r"], "built-in"),
    (["compare", "--pair", "a", "b", "c", "--out", "{tmp}/r"], "two curve files"),
    (["compare", "--pair", "s_strokes", "--methods", "linear,nope", "--out", "{tmp}/r"], "nope"),
    (["compare", "--pair", "s_strokes", "--methods", ",", "--out", "{tmp}/r"], "no method"),
    (["compare", "--pair", "s_strokes", "--max-pairs", "0", "--out", "{tmp}/r"], "max-pairs"),
    (["compare", "--pair", "s_strokes", "--out", "{tmp}/file"], "not a directory"),
    (["compare", "--pair", "s_strokes", "--truth", "{tmp}/t.ply", "--out", "{tmp}/r"], "truth"),
    (["compare", "{tmp}/missing.tif", "--out", "{tmp}/r"], "missing.tif"),
    (["compare", "--pair", "{tmp}/missing.csv", "{tmp}/b.csv", "--out", "{tmp}/r"], "missing.csv"),
])
def test_compare_errors_are_one_line_with_exit_2(tmp_path, capsys, argv, match):
    import trimesh

    (tmp_path / "file").write_text("x")
    s = trimesh.creation.icosphere(subdivisions=1)
    s.export(tmp_path / "t.ply")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert run(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("slicerecon: error: ") and match in err and err.count("\n") == 1


# ---------------------------------------------------------------- a stack

@pytest.fixture(scope="module")
def sphere_stack(tmp_path_factory):
    from slicerecon.io.meshes import write_mesh
    from slicerecon.data.stacks import make_stack, write_stack
    from slicerecon.data.shapes import sphere

    d = tmp_path_factory.mktemp("stack")
    shape = sphere(radius=7.0, center=(8.0, 8.0, 8.0))
    labels, geom = make_stack(shape, spacing=(2.0, 1.0, 1.0))
    path = write_stack(d / "sphere.nrrd", labels, geom.spacing, geom.origin)
    V, F = shape.truth_mesh(edge=0.7)
    write_mesh(V, F, d / "truth.ply")
    return path, d / "truth.ply"


def test_compare_stack_meshes_checks_accuracy_and_slice_pair_measures(sphere_stack, tmp_path):
    stack, truth = sphere_stack
    out = tmp_path / "r"
    assert run(["compare", stack, "--methods", "mc,circular,li",
                "--truth", truth, "--out", out, "-q"]) == 0
    saved = json.loads((out / "report.json").read_text())
    recs = {r["method"]: r for r in saved["records"]}
    mc, cir, li = recs["mc"], recs["circular"], recs["li"]
    assert mc["kind"] == "volumetric" and cir["kind"] == li["kind"] == "loft+morph"
    # the baseline lofts its own surface: measured as a mesh and as a morph
    assert all(np.isfinite(li["values"][k]) for k in MEASURES)
    assert li["compatibility"].startswith("groups: ") and " li" in li["compatibility"]
    for r in (mc, cir, li):
        assert r["ok"] and r["mesh_ok"], r.get("problems")
        v = r["values"]
        assert v["mesh_volume"] == pytest.approx(4 / 3 * np.pi * 7**3, rel=0.15)
        assert 0 <= v["mean_distance"] <= v["hd95"] <= v["hausdorff"] < 2.0
        assert (out / f"{r['method']}.ply").is_file() and _is_png(out / f"{r['method']}_surface.png")
    assert all(np.isfinite(cir["values"][k]) for k in MEASURES)
    assert cir["pairs"]["measured"] == cir["pairs"]["used"] >= 4
    assert "mc" not in [k for k in recs if "travel" in recs[k]["values"]]
    assert _is_png(out / "circular_pair_curves.png") and _is_png(out / "bars.png")
    assert "accuracy against the --truth mesh" in (out / "report.md").read_text()


#: Why the loft fails in the fallback tests below (a loft made to fail: since every region
#: gets a body, no shipped or small stack makes the loft give up).
LOFT_FAILS = "the lofted surface fails its checks (self-intersecting: 4 face(s))"


def fail_the_loft(monkeypatch):
    """Make every loft of contours give up, as one that cannot meet the contract does."""
    from slicerecon.surface import methods
    from slicerecon.surface.loft import LoftError

    def give_up(*args, **kwargs):
        raise LoftError(LOFT_FAILS)

    monkeypatch.setattr(methods, "loft_contours", give_up)


def test_a_loft_that_falls_back_is_named_in_the_reports(tmp_path, capsys, monkeypatch):
    """report.json and report.md name the method that made each surface (info["method"]):
    where the loft asked for could not loft the label, sbi or mc, with the loft asked for
    and why."""
    from slicerecon.data.stacks import write_stack

    fail_the_loft(monkeypatch)
    specks = np.zeros((4, 20, 20), np.uint8)
    specks[1, 5, 5] = specks[2, 12, 7] = 1
    src = write_stack(tmp_path / "specks.nii.gz", specks, (3.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    out = tmp_path / "r"
    with pytest.warns(UserWarning, match="reconstructed by"):
        assert run(["compare", src, "--methods", "circular,mc", "--out", out,
                    "--no-figures"]) == 0
    recs = {r["method"]: r for r in json.loads((out / "report.json").read_text())["records"]}
    cir, mc = recs["circular"], recs["mc"]
    made = cir["made_by"]
    assert made in ("sbi", "mc") and cir["method_requested"] == "circular"
    assert cir["loft_failed"] == LOFT_FAILS
    assert cir["compatibility"].startswith(f"made by {made}, not circular: {LOFT_FAILS}")
    assert mc["made_by"] == "mc" and "method_requested" not in mc and "loft_failed" not in mc
    # the loft's surface was measured; its morph measures have no slice pair to run on
    assert cir["ok"] and cir["mesh_ok"] and "no 1-1 contour pair" in cir["error"]
    md = (out / "report.md").read_text()
    assert f"| circular (made by {made}) |" in md and "| mc |" in md
    assert f"- **circular**: made by {made}, not circular: {LOFT_FAILS}" in md
    printed = capsys.readouterr().out
    assert "circular: failed: no 1-1 contour pair" in printed
    assert f"(made by {made}, not circular: {LOFT_FAILS}" in printed
    assert "mc: ok\n" in printed


# ---------------------------------------------------------------- measure

def test_measure_prints_checks_and_measures(tmp_path, capsys):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    s.export(tmp_path / "s.ply")
    assert run(["measure", tmp_path / "s.ply"]) == 0
    text = capsys.readouterr().out
    for word in ("area", "volume", "mean H^2", "max H^2", "Euler number    2", "watertight      yes",
                 "passes every check"):
        assert word in text
    assert run(["measure", tmp_path / "s.ply", "--truth", tmp_path / "s.ply", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    from slicerecon.io.meshes import read_mesh
    from slicerecon.mesh.geometry import area

    V, F = read_mesh(tmp_path / "s.ply")                  # as stored (single precision)
    assert rep["area"] == pytest.approx(area(V, F), rel=1e-12)
    assert rep["area_meshlab"] == pytest.approx(area(V, F), rel=1e-9)
    assert rep["area"] == pytest.approx(s.area, rel=1e-6)
    assert rep["mean_sq_mean_curvature"] == pytest.approx(1 / 25, rel=2e-2)
    assert rep["check"]["euler_characteristic"] == 2 and rep["check"]["ok"]
    assert rep["accuracy"]["hausdorff"] < 1e-9 and rep["accuracy"]["volume_error"] == 0


def test_measure_bad_file_is_one_line_exit_2(tmp_path, capsys):
    assert run(["measure", tmp_path / "nope.ply"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slicerecon: error: ") and "nope.ply" in err


def test_wired_into_the_main_cli(tmp_path):
    from slicerecon.cli import main

    assert main(["compare", "--pair", "offset_circles", "--methods", "linear",
                     "--out", tmp_path / "r", "--no-figures", "-q"]) == 0
    assert (tmp_path / "r" / "report.json").is_file()
    assert main(["compare", "--pair", "nope", "--out", tmp_path / "r"]) == 2
