"""``slicerecon batch``: one Dask task per (file, label), summary, failures, resume, bytes."""

import csv
import logging
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from slicerecon.cli import common, main as cli_main
from slicerecon.cli import reconstruct as cli_reconstruct
from slicerecon.batch import (SUMMARY_FIELDS, expand_inputs, output_path, parse_labels,
                              plan_tasks, probe_file, run_batch, run_task)
from slicerecon.errors import InputFileError, SliceReconError
from slicerecon.mesh.base import signed_volume
from slicerecon.io.meshes import read_mesh
from slicerecon.data.stacks import make_stack, write_stack
from slicerecon.data.shapes import sphere, two_objects

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two worker processes, one thread each, closed after the module."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as lc, \
            Client(lc) as client:
        yield lc, client


@pytest.fixture
def stacks(tmp_path):
    """Three good stacks (four labels in all, one of them named) and one corrupt file."""
    import SimpleITK as sitk

    d = tmp_path / "in"
    d.mkdir()
    labels, geo = make_stack(two_objects(label_map=True), spacing=(3.0, 1.0, 1.0))
    write_stack(d / "pair.nii.gz", labels, geo.spacing, geo.origin)
    labels, geo = make_stack(sphere(radius=9.0), spacing=(2.5, 1.0, 1.0))
    write_stack(d / "ball.nrrd", labels, geo.spacing, geo.origin)
    labels, geo = make_stack(sphere(radius=7.0, center=(1.0, -2.0, 0.5)), spacing=(2.0, 0.8, 0.8))
    img = sitk.GetImageFromArray(labels)
    img.SetSpacing(geo.spacing[::-1])
    img.SetOrigin(geo.origin)
    img.SetMetaData("Segment0_Name", "left kidney")
    img.SetMetaData("Segment0_LabelValue", "1")
    sitk.WriteImage(img, str(d / "named.nrrd"))
    (d / "broken.nii.gz").write_bytes(b"this is not an image")
    return d


def read_summary(out):
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows


def by_key(rows):
    return {(os.path.basename(r["file"]), str(r["label"])): r for r in rows}


@pytest.fixture
def main(capsys):
    """The command line's ``main`` on ARGS: (code, stdout, stderr)."""

    def call(*args):
        code = cli_main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err
    return call


# ---------------------------------------------------------------- the whole run


def test_batch_summary_failure_resume_and_identical_bytes(tmp_path, stacks, cluster, main):
    lc, client = cluster
    out = tmp_path / "out"
    code, stdout, err = main("batch", str(stacks / "*"), "--out", out,
                             "--scheduler", lc.scheduler_address)
    assert code == 1, err  # one file failed
    assert "4 ok, 0 skipped, 1 failed" in stdout
    assert "broken.nii.gz" in err and err.count("\n") == 1

    rows = by_key(read_summary(out))
    assert set(rows) == {("pair.nii.gz", "1"), ("pair.nii.gz", "2"), ("ball.nrrd", "1"),
                         ("named.nrrd", "1"), ("broken.nii.gz", "")}
    bad = rows[("broken.nii.gz", "")]
    assert bad["status"] == "failed" and bad["error"].startswith("broken.nii.gz: ")
    assert "\n" not in bad["error"] and bad["output"] == ""
    names = {"pair_1.ply", "pair_2.ply", "ball_1.ply", "named_1_left_kidney.ply"}
    assert {p.name for p in out.iterdir()} == names | {"summary.csv"}
    assert rows[("named.nrrd", "1")]["name"] == "left kidney"
    for key, r in rows.items():
        if r["status"] != "ok":
            continue
        V, F = read_mesh(r["output"])
        assert (int(r["vertices"]), int(r["faces"])) == (len(V), len(F))
        # PLY stores float32 positions: the volume agrees to float32 round-off
        assert float(r["volume"]) == pytest.approx(signed_volume(V, F), rel=1e-5)
        assert float(r["volume"]) > 0 and float(r["seconds"]) > 0

    # byte-identical to the main job on one file and one label, run in this process
    single = tmp_path / "single"
    single.mkdir()
    for (fname, lab), r in rows.items():
        if r["status"] != "ok":
            continue
        one = single / f"{fname}_{lab}.ply"
        code, _, err = main(stacks / fname, "-o", one, "--label", lab, "-q")
        assert code == 0, err
        assert one.read_bytes() == open(r["output"], "rb").read(), (fname, lab)

    # a rerun skips every finished output and leaves it untouched
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.ply")}
    code, stdout, _ = main("batch", str(stacks / "*"), "--out", out,
                           "--scheduler", lc.scheduler_address)
    assert code == 1 and "0 ok, 4 skipped, 1 failed" in stdout
    again = by_key(read_summary(out))
    assert {k for k, r in again.items() if r["status"] == "skipped"} == \
        {k for k, r in rows.items() if r["status"] == "ok"}
    for k, r in again.items():
        if r["status"] == "skipped":
            assert (r["vertices"], r["faces"], r["volume"]) == \
                (rows[k]["vertices"], rows[k]["faces"], rows[k]["volume"])
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.ply")} == stamps

    # remove one output: only that task runs again, to the same bytes
    first = out / "pair_2.ply"
    kept = first.read_bytes()
    first.unlink()
    rows3 = run_batch(str(stacks / "[pn]*"), out, client=client)
    assert [(os.path.basename(r["file"]), r["label"], r["status"]) for r in rows3] == [
        ("named.nrrd", 1, "skipped"), ("pair.nii.gz", 1, "skipped"), ("pair.nii.gz", 2, "ok")]
    assert first.read_bytes() == kept


def test_failing_tasks_are_recorded_and_do_not_stop_the_others(tmp_path, stacks, cluster):
    _, client = cluster
    out = tmp_path / "out"
    # an option no method takes: every task raises on its worker
    rows = run_batch([stacks / "pair.nii.gz", stacks / "ball.nrrd"], out, method="mc",
                     options={"bogus": 1}, client=client)
    assert [r["status"] for r in rows] == ["failed"] * 3
    assert all("unexpected keyword argument 'bogus'" in r["error"] for r in rows)
    assert [p.name for p in out.iterdir()] == ["summary.csv"]
    # a label a file lacks fails for that file alone; the other labels are made
    rows = run_batch([stacks / "pair.nii.gz", stacks / "ball.nrrd"], out, method="mc",
                     labels=[2], client=client)
    got = {(os.path.basename(r["file"]), r["status"]) for r in rows}
    assert got == {("ball.nrrd", "failed"), ("pair.nii.gz", "ok")}
    (lack,) = [r for r in rows if r["status"] == "failed"]
    assert "label 2 is not in the volume" in lack["error"]
    assert sorted(p.name for p in out.iterdir()) == ["pair_2.ply", "summary.csv"]
    assert list(read_summary(out)[0]) == list(SUMMARY_FIELDS)


def test_interrupt_writes_the_summary_so_far_and_a_rerun_resumes(tmp_path, stacks, cluster,
                                                                 monkeypatch):
    import distributed

    _, client = cluster
    out = tmp_path / "out"
    real = distributed.as_completed

    def one_then_interrupt(futures):
        for fut in real(futures):
            yield fut
            raise KeyboardInterrupt

    monkeypatch.setattr(distributed, "as_completed", one_then_interrupt)
    files = [stacks / "pair.nii.gz", stacks / "ball.nrrd"]
    with pytest.raises(KeyboardInterrupt):
        run_batch(files, out, method="mc", client=client)
    rows = read_summary(out)
    assert sorted(r["status"] for r in rows) == ["failed", "failed", "ok"]
    assert sum("interrupted" in r["error"] for r in rows) == 2
    monkeypatch.setattr(distributed, "as_completed", real)
    again = run_batch(files, out, method="mc", client=client)
    assert {r["status"] for r in again} <= {"ok", "skipped"} and len(again) == 3
    assert sum(r["status"] == "skipped" for r in again) >= 1
    assert sorted(p.name for p in out.glob("*.ply")) == ["ball_1.ply", "pair_1.ply", "pair_2.ply"]


def test_default_local_cluster_and_other_format(tmp_path, stacks):
    out = tmp_path / "out"
    rows = run_batch(stacks / "ball.nrrd", out, method="mc", fmt="vtp", workers=1)
    assert [(r["status"], os.path.basename(r["output"])) for r in rows] == [("ok", "ball_1.vtp")]
    V, F = read_mesh(out / "ball_1.vtp")
    # marching cubes on a 9 mm ball: its volume within 10 % of 4/3 pi r^3
    assert signed_volume(V, F) == pytest.approx(4 / 3 * np.pi * 9.0 ** 3, rel=0.1)


def test_run_task_in_process_matches_its_row(tmp_path, stacks):
    row = run_task(str(stacks / "ball.nrrd"), 1, str(tmp_path / "b.stl"), "mc", {})
    V, F = read_mesh(tmp_path / "b.stl")
    assert row["status"] == "ok" and row["faces"] == len(F)
    bad = run_task(str(stacks / "broken.nii.gz"), 1, str(tmp_path / "x.ply"), "mc", {})
    assert bad["status"] == "failed" and bad["error"].startswith("broken.nii.gz:")
    assert not (tmp_path / "x.ply").exists()


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize("extra, match", [
    (["--labels", "1,-2"], "--labels takes"),
    (["--labels", "1,,GTV"], "--labels takes"),
    (["--labels", "0"], "0 is background"),
    (["--labels", "3-1"], "--labels takes"),
    (["--workers", "0"], "--workers must be 1 or more"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "one or the other"),
    (["--format", "xyz"], "--format must be one of"),
    (["--method", "nope"], "unknown method"),
    (["--spacing", "1", "0", "1"], "spacing"),
    (["--spacing", "1", "a", "1"], "three numbers"),
    (["--frames", "1"], "--frames must be at least 2"),
])
def test_bad_options_exit_2(tmp_path, stacks, main, extra, match):
    code, _, err = main("batch", stacks / "ball.nrrd", "--out", tmp_path / "o", *extra)
    assert code == 2
    assert err.startswith("slicerecon: error:") and err.count("\n") == 1 and match in err
    assert not (tmp_path / "o").exists()


def test_batch_and_main_command_share_the_loft_options():
    """One definition of --spacing/--frames/--cap/--no-smooth and one options dict: the
    batch parser and the main one read the same words into the same options (the CLI adds
    its progress bar on top), and batch's three spacing numbers may precede the inputs."""
    import argparse

    from slicerecon import batch
    from slicerecon.cli import batch as batch_cli
    from slicerecon.surface import methods

    assert batch.loft_options is common.loft_options is methods.loft_options
    words = ["--frames", "5", "--cap", "flat", "--no-smooth", "--method", "linear"]
    sub = argparse.ArgumentParser().add_subparsers(dest="command")
    batch_cli.add_parser(sub)
    b = sub.choices["batch"].parse_args(["--spacing", "3", "1", "1", "in/*.nii", "--out", "o",
                                         *words])
    m = cli_reconstruct.parser().parse_args(["x.nii", "-o", "x.ply", "--spacing", "3", "1",
                                              "1", *words])
    assert b.inputs == ["in/*.nii"]
    assert common.stack_options(b) == common.stack_options(m, source="x.nii") == (
        (3.0, 1.0, 1.0), {"frames": 5, "cap": "flat", "smooth": False, "progress": False})
    # --smooth is the default, said out loud; the last of the pair wins
    for tail, smooth in (([], True), (["--smooth"], True), (["--no-smooth", "--smooth"], True),
                         (["--smooth", "--no-smooth"], False)):
        m = cli_reconstruct.parser().parse_args(["x.nii", "-o", "x.ply", *tail])
        assert common.stack_options(m)[1]["smooth"] is smooth
    m.method = b.method = "mc"
    assert common.stack_options(b)[1] == common.stack_options(m)[1] == {}
    with pytest.raises(SliceReconError, match="--frames must be at least 2; got 1"):
        common.loft_options("mc", frames=1)
    with pytest.raises(SliceReconError, match="x.nii: --spacing takes three numbers"):
        common.parse_spacing(["a"], "x.nii")


def test_a_loft_that_falls_back_is_named_in_the_summary(tmp_path, cluster, main,
                                                       monkeypatch):
    """summary.csv names the method that made each surface (info["method"]): the loft asked
    for where it made it (a label of one-pixel specks, each lofted as a lens, and a ball,
    on the cluster), else sbi or mc, with the loft asked for and why (a loft made to fail,
    in this process: the task's row, and the summary written from it)."""
    from slicerecon.batch import write_summary
    from slicerecon.reconstruct import LoftFallbackWarning
    from slicerecon.surface import methods
    from slicerecon.surface.loft import LoftError

    lc, _ = cluster
    d = tmp_path / "in"
    d.mkdir()
    specks = np.zeros((4, 20, 20), np.uint8)
    specks[1, 5, 5] = specks[2, 12, 7] = 1
    write_stack(d / "specks.nii.gz", specks, (3.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    labels, geo = make_stack(sphere(radius=7.0), spacing=(2.0, 1.0, 1.0))
    write_stack(d / "ball.nrrd", labels, geo.spacing, geo.origin)
    out = tmp_path / "out"
    code, stdout, err = main("batch", str(d / "*"), "--out", out, "--method", "linear",
                             "--scheduler", lc.scheduler_address)
    assert code == 0, err
    rows = by_key(read_summary(out))
    for key in (("specks.nii.gz", "1"), ("ball.nrrd", "1")):
        r = rows[key]
        assert (r["status"], r["method"], r["method_requested"], r["loft_failed"]) == (
            "ok", "linear", "", "")
    assert "made by" not in stdout
    why = "the lofted surface fails its checks (self-intersecting: 4 face(s))"

    def give_up(*args, **kwargs):
        raise LoftError(why)

    monkeypatch.setattr(methods, "loft_contours", give_up)
    with pytest.warns(LoftFallbackWarning, match="reconstructed by (sbi|mc) instead"):
        row = run_task(str(d / "specks.nii.gz"), 1, str(tmp_path / "s.ply"), "circular", {})
    assert row["status"] == "ok" and row["method"] in ("sbi", "mc")
    assert (row["method_requested"], row["loft_failed"]) == ("circular", why)
    write_summary([row], tmp_path / "summary.csv")
    again = by_key(read_summary(tmp_path))[("specks.nii.gz", "1")]
    assert (again["method"], again["method_requested"], again["loft_failed"]) == (
        row["method"], "circular", why)


def test_glob_matching_nothing_is_one_line_exit_2(tmp_path, main):
    code, out, err = main("batch", str(tmp_path / "inputs" / "*.nii.gz"), "--out", tmp_path / "o")
    assert code == 2 and out == ""
    assert err == f"slicerecon: error: no file matches {str(tmp_path / 'inputs' / '*.nii.gz')!r}\n"


def test_missing_dask_is_one_line_exit_2(tmp_path, stacks, main, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # import raises ImportError
    code, _, err = main("batch", stacks / "ball.nrrd", "--out", tmp_path / "o")
    assert code == 2 and "pip install 'slicerecon[batch]'" in err and err.count("\n") == 1


def test_inputs_with_one_stem_are_refused(tmp_path, stacks, main):
    other = tmp_path / "other"
    other.mkdir()
    (other / "ball.nrrd").write_bytes((stacks / "ball.nrrd").read_bytes())
    code, _, err = main("batch", stacks / "ball.nrrd", other / "ball.nrrd", "--out", tmp_path / "o")
    assert code == 2 and "same stem 'ball'" in err


def test_unreachable_scheduler_is_one_line_exit_2(tmp_path, stacks, main, monkeypatch):
    import slicerecon.batch as batch

    monkeypatch.setattr(batch, "SCHEDULER_TIMEOUT", 1.0)
    code, _, err = main("batch", stacks / "ball.nrrd", "--out", tmp_path / "o",
                        "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "cannot reach the Dask scheduler" in err and err.count("\n") == 1


# ---------------------------------------------------------------- pieces


def test_parse_labels_and_output_path():
    assert parse_labels("all") is None and parse_labels(None) is None
    assert parse_labels(" 5, 1-3 ,2") == [1, 2, 3, 5]
    # names (ROI Names may hold dashes and spaces) follow the numbers, in the order given
    assert parse_labels("PTV-1, 3 ,GTV Mass,PTV-1,2 - 3", names=True) == \
        [2, 3, "PTV-1", "GTV Mass"]
    for bad in ("", "1,,2", "-1", "2-", "3-1", "1-2-3", " , "):
        for named in (False, True):
            with pytest.raises(SliceReconError, match="--labels"):
                parse_labels(bad, names=named)
    # without names=True (slicerecon view's --label), a name is an error
    for bad in ("a", "1,x", "GTV"):
        with pytest.raises(SliceReconError, match="label numbers like 1,2,5-7; got"):
            parse_labels(bad)
    assert output_path("o", "x/case.nii.gz", 3, None, "ply").as_posix() == "o/case_3.ply"
    assert output_path("o", "x/seg.seg.nrrd", 1, "a/b", ".stl").as_posix() == "o/seg_1_a_b.stl"
    assert output_path("o", "x/stack.tif", 12, "", "obj").as_posix() == "o/stack_12.obj"


def test_expand_inputs_natural_order_and_dedup(tmp_path):
    for n in ("s10.nrrd", "s2.nrrd", "s1.nrrd"):
        (tmp_path / n).write_bytes(b"")
    got = expand_inputs([str(tmp_path / "s*.nrrd"), tmp_path / "s2.nrrd"])
    assert [p.name for p in got] == ["s1.nrrd", "s2.nrrd", "s10.nrrd"]
    with pytest.raises(InputFileError, match="no file matches"):
        expand_inputs(tmp_path / "missing.nrrd")


# ---------------------------------------------------------------- RTSTRUCT inputs


def test_plan_tasks_resolves_roi_numbers_and_names():
    """ROIs are chosen by ROI Number or Name; a lack, an empty ROI, an ambiguity are rows."""
    files = [Path("a/rt.dcm"), Path("a/img.nrrd")]
    rt = {"kind": "rtstruct", "labels": [1, 4, 5], "empty": [9],
          "names": {1: "GTV", 4: "PTV-1", 5: "ptv-1", 9: "Couch"}}
    img = {"kind": "image", "labels": [1, 2], "names": {2: "gtv"}, "empty": []}
    tasks, failed = plan_tasks(files, [rt, img], Path("o"),
                               labels=[1, 9, "gtv", "PTV-1", "Couch", "Lung", "GTV x"],
                               fmt="ply")
    # rt: 1 and "gtv" (case-insensitive, unique) are ROI 1, made once; "PTV-1" exactly ROI 4;
    # img: 1, and "gtv" its label 2
    assert [(Path(t.file).name, t.label, t.name, Path(t.output).name) for t in tasks] == [
        ("rt.dcm", 1, "GTV", "rt_1_GTV.ply"), ("rt.dcm", 4, "PTV-1", "rt_4_PTV-1.ply"),
        ("img.nrrd", 1, None, "img_1.ply"), ("img.nrrd", 2, "gtv", "img_2_gtv.ply")]
    errs = {(Path(r["file"]).name, r["label"], r["name"]): r["error"] for r in failed}
    assert set(errs) == {("rt.dcm", 9, ""), ("rt.dcm", 9, "Couch"), ("rt.dcm", "", "Lung"),
                         ("rt.dcm", "", "GTV x"), ("img.nrrd", 9, ""),
                         ("img.nrrd", "", "PTV-1"), ("img.nrrd", "", "Couch"),
                         ("img.nrrd", "", "Lung"), ("img.nrrd", "", "GTV x")}
    assert errs[("rt.dcm", 9, "")] == ("rt.dcm: ROI 9 ('Couch') has no closed planar contours; "
                                       "ROIs with closed planar contours on two planes or "
                                       "more: 1 (GTV), 4 (PTV-1), 5 (ptv-1)")
    assert errs[("rt.dcm", "", "Lung")].startswith("rt.dcm: no ROI named 'Lung'; ROIs with")
    assert errs[("img.nrrd", 9, "")] == ("img.nrrd: label 9 is not in the volume; labels "
                                         "present: 1, 2 (gtv)")
    # "ptv-1" alone matches ROI 5 exactly; "PTV-1" matched 4 exactly; "Ptv-1" is ambiguous
    tasks, failed = plan_tasks(files[:1], [rt], Path("o"), labels=["ptv-1", "Ptv-1"], fmt="ply")
    assert [t.label for t in tasks] == [5]
    assert "names ROIs 4, 5; choose by number" in failed[0]["error"]
    # every ROI by default; a structure set with none is one failed row
    tasks, _ = plan_tasks(files[:1], [rt], Path("o"), labels=None, fmt="ply")
    assert [t.label for t in tasks] == [1, 4, 5]
    none = {"kind": "rtstruct", "labels": [], "empty": [9], "names": {9: "Couch"}}
    tasks, failed = plan_tasks(files[:1], [none], Path("o"), labels=None, fmt="ply")
    assert tasks == [] and failed[0]["error"] == \
        "rt.dcm: holds no ROI with closed planar contours on two planes or more"


def test_plan_tasks_leaves_out_rois_on_one_plane_as_the_cli_does():
    """An ROI with contours on one plane only (no surface spans one plane): every ROI leaves
    it out with a ``skipped`` row saying why (the CLI's --all-labels warns and leaves it
    out); asked for by number or name it is a ``failed`` row."""
    files = [Path("a/rt.dcm")]
    rt = {"kind": "rtstruct", "labels": [1, 4], "empty": [9], "flat": [7],
          "names": {1: "GTV", 4: "PTV", 7: "Marker", 9: "Couch"}}
    tasks, rows = plan_tasks(files, [rt], Path("o"), labels=None, fmt="ply")
    assert [t.label for t in tasks] == [1, 4]
    assert [(r["label"], r["name"], r["status"]) for r in rows] == [(7, "Marker", "skipped")]
    assert rows[0]["error"] == ("rt.dcm: ROI 7 ('Marker') has contours on one plane only; "
                                "no surface spans one plane: left out")
    for want in (7, "Marker"):
        tasks, rows = plan_tasks(files, [rt], Path("o"), labels=[want], fmt="ply")
        assert tasks == [] and [r["status"] for r in rows] == ["failed"]
        assert rows[0]["error"].startswith("rt.dcm: ROI 7 ('Marker') has contours on one "
                                           "plane only (a surface needs two); ROIs with")


@pytest.mark.realdata
def test_rtstruct_probe_and_task_errors_in_process(real_data, tmp_path):
    rt = real_data / "ibsi_sts001" / "rtstruct.dcm"
    assert probe_file(str(rt)) == {"kind": "rtstruct", "labels": [1],
                                   "names": {1: "GTV_Mass_CT"}, "empty": [], "flat": []}
    cut = tmp_path / "cut.dcm"
    cut.write_bytes(rt.read_bytes()[:4096])  # a DICOM file cut short
    assert probe_file(str(cut))["error"].startswith("cut.dcm: cannot read this DICOM file")
    # a volumetric method has no stack to work on; an ROI Number the file lacks
    row = run_task(str(rt), 1, str(tmp_path / "x.ply"), "mc", {})
    assert row["status"] == "failed" and "needs a voxel stack" in row["error"]
    row = run_task(str(rt), 7, str(tmp_path / "x.ply"), "circular", {})
    assert row["status"] == "failed" and row["error"].startswith("rtstruct.dcm: no ROI number 7")
    assert not (tmp_path / "x.ply").exists()
    # --roi of the main command: a name (any case), else digits as the ROI Number
    from slicerecon.cli.reconstruct import pick_roi
    from slicerecon.io.rtstruct import read_rtstruct
    from slicerecon.errors import LabelError

    rs = read_rtstruct(rt)
    assert pick_roi(rs, "GTV_Mass_CT") is pick_roi(rs, "gtv_mass_ct") is pick_roi(rs, " 1") \
        is rs.rois[0]
    for bad in ("7", "GTV"):
        with pytest.raises(LabelError, match=f"no ROI '{bad}'; ROIs with closed planar"):
            pick_roi(rs, bad)


@pytest.mark.realdata
@pytest.mark.slow
def test_batch_mixes_rtstruct_and_masks_identical_bytes_and_resumes(real_data, tmp_path,
                                                                    cluster, main):
    lc, _ = cluster
    d = tmp_path / "in"
    d.mkdir()
    rt = real_data / "ibsi_sts001" / "rtstruct.dcm"
    shutil.copy(rt, d / "sts001.dcm")
    (d / "broken.dcm").write_bytes(rt.read_bytes()[:4096])
    labels, geo = make_stack(sphere(radius=6.0), spacing=(2.0, 1.0, 1.0))
    write_stack(d / "ball.nrrd", labels, geo.spacing, geo.origin)
    out = tmp_path / "out"
    code, stdout, err = main("batch", str(d / "*"), "--out", out,
                             "--scheduler", lc.scheduler_address)
    assert code == 1 and "2 ok, 0 skipped, 1 failed" in stdout, err
    assert "broken.dcm: cannot read this DICOM file" in err and err.count("\n") == 1
    rows = by_key(read_summary(out))
    assert set(rows) == {("sts001.dcm", "1"), ("ball.nrrd", "1"), ("broken.dcm", "")}
    roi = rows[("sts001.dcm", "1")]
    assert roi["status"] == "ok" and roi["name"] == "GTV_Mass_CT"
    assert os.path.basename(roi["output"]) == "sts001_1_GTV_Mass_CT.ply"
    assert {p.name for p in out.iterdir()} == {"sts001_1_GTV_Mass_CT.ply", "ball_1.ply",
                                               "summary.csv"}
    V, F = read_mesh(roi["output"])
    assert (int(roi["vertices"]), int(roi["faces"])) == (len(V), len(F))
    assert float(roi["volume"]) == pytest.approx(signed_volume(V, F), rel=1e-5)

    # byte-identical to the main command: the ROI by name, the mask by label
    one = tmp_path / "roi.ply"
    code, _, err = main(rt, "-o", one, "--roi", "GTV_Mass_CT", "-q")
    assert code == 0, err
    assert one.read_bytes() == Path(roi["output"]).read_bytes()
    code, _, err = main(d / "ball.nrrd", "-o", tmp_path / "ball.ply", "--label", "1", "-q")
    assert code == 0, err
    assert (tmp_path / "ball.ply").read_bytes() == (out / "ball_1.ply").read_bytes()

    # a rerun that names the ROI (case-insensitively) and its number skips both outputs;
    # the name is not a label of the mask (a failed row), and the corrupt file fails again
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.ply")}
    code, stdout, err = main("batch", str(d / "*"), "--out", out, "--labels", "1,gtv_mass_ct",
                             "--scheduler", lc.scheduler_address)
    assert code == 1 and "0 ok, 2 skipped, 2 failed" in stdout, err
    again = read_summary(out)
    assert sorted((os.path.basename(r["file"]), r["label"], r["status"]) for r in again) == [
        ("ball.nrrd", "", "failed"), ("ball.nrrd", "1", "skipped"),
        ("broken.dcm", "", "failed"), ("sts001.dcm", "1", "skipped")]
    lack = [r for r in again if r["file"].endswith("ball.nrrd") and r["status"] == "failed"]
    assert lack[0]["error"] == "ball.nrrd: no label named 'gtv_mass_ct'; labels present: 1"
    assert lack[0]["name"] == "gtv_mass_ct"
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.ply")} == stamps


def test_a_rerun_merges_summary_csv_by_input_label_and_method(tmp_path, stacks, cluster):
    """A rerun on other inputs, other labels or with another method adds its rows to
    summary.csv instead of overwriting it; a row of this run replaces the earlier row of
    its (input, label, method); a skipped output keeps the method that made it."""
    _, client = cluster
    out = tmp_path / "out"
    run_batch(stacks / "pair.nii.gz", out, method="mc", labels=[1], client=client)
    first = by_key(read_summary(out))
    assert set(first) == {("pair.nii.gz", "1")}
    # another input: both files' rows are in the summary
    run_batch(stacks / "ball.nrrd", out, method="mc", client=client)
    rows = by_key(read_summary(out))
    assert set(rows) == {("pair.nii.gz", "1"), ("ball.nrrd", "1")}
    assert rows[("pair.nii.gz", "1")] == first[("pair.nii.gz", "1")]  # untouched
    # another label of the first input, with another method and format
    run_batch(stacks / "pair.nii.gz", out, method="sbi", labels=[2], fmt="stl", client=client)
    rows = read_summary(out)
    got = sorted((os.path.basename(r["file"]), r["label"], r["method"], r["status"])
                 for r in rows)
    assert got == [("ball.nrrd", "1", "mc", "ok"), ("pair.nii.gz", "1", "mc", "ok"),
                   ("pair.nii.gz", "2", "sbi", "ok")]
    # the same run again: its row is replaced (skipped, made by sbi), not added
    again = run_batch(stacks / "pair.nii.gz", out, method="sbi", labels=[2], fmt="stl",
                      client=client)
    assert [(r["status"], r["method"]) for r in again] == [("skipped", "sbi")]
    rows = read_summary(out)
    assert len(rows) == 3
    assert [r["status"] for r in rows if r["label"] == "2"] == ["skipped"]
    # label 1 with sbi in stl: another output, a row of its own beside mc's ply
    run_batch(stacks / "pair.nii.gz", out, method="sbi", labels=[1], fmt="stl", client=client)
    rows = read_summary(out)
    assert sorted((r["label"], r["method"]) for r in rows
                  if r["file"].endswith("pair.nii.gz")) == [("1", "mc"), ("1", "sbi"),
                                                            ("2", "sbi")]
    # a file that is not a summary is replaced, not merged
    (out / "summary.csv").write_text("something else\n1,2\n")
    run_batch(stacks / "ball.nrrd", out, method="mc", client=client)
    assert [r["status"] for r in read_summary(out)] == ["skipped"]
