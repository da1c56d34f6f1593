"""``slicerecon info``: what a file holds, as text and as JSON, and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slicerecon.cli import main
from slicerecon.cli.info import describe, format_info
from slicerecon.io.volume import read_volume

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_dicom import circle, make_rtstruct, make_seg  # noqa: E402

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data_real"
ROOT = Path(__file__).resolve().parents[1]


def info_main(argv) -> int:
    """``slicerecon info ARGV`` in-process, through the command line's ``main``."""
    return main(["info", *map(str, argv)])


def _nifti(path, labels, *, spacing=(2.0, 0.5, 0.25), origin=(1.0, 2.0, 3.0), direction=None):
    import SimpleITK as sitk

    img = sitk.GetImageFromArray(labels)
    img.SetSpacing(tuple(float(s) for s in spacing[::-1]))
    img.SetOrigin(origin)
    if direction is not None:
        img.SetDirection(tuple(np.asarray(direction, float).ravel()))
    sitk.WriteImage(img, str(path))
    return Path(path)


@pytest.fixture
def two_label_nifti(tmp_path):
    lab = np.zeros((6, 5, 4), np.uint8)
    lab[1:3, 1:4, 1:3] = 2      # 2 x 3 x 2 = 12 voxels on slices 1-2
    lab[4, 0, 0] = 7            # one voxel on slice 4
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return _nifti(tmp_path / "two.nii.gz", lab, direction=rot), lab, rot


def test_describe_image(two_label_nifti):
    path, lab, rot = two_label_nifti
    info = describe(path)
    assert info["kind"] == "image" and info["format"] == "NIfTI" and info["file"] == "two.nii.gz"
    assert info["size"] == [4, 5, 6]
    assert info["spacing"] == pytest.approx([2.0, 0.5, 0.25])
    assert info["origin"] == pytest.approx([1.0, 2.0, 3.0])
    np.testing.assert_allclose(info["direction"], rot, atol=1e-6)
    voxel = 2.0 * 0.5 * 0.25
    frame_z0 = float((rot.T @ np.array([1.0, 2.0, 3.0]))[2])
    assert info["frame"] == "patient LPS mm" and info["layers"] == 1
    assert info["labels"] == [
        {"label": 2, "name": None, "color": None, "voxels": 12,
         "volume_mm3": pytest.approx(12 * voxel),
         "slices": [1, 2], "z_mm": pytest.approx([frame_z0 + 2.0, frame_z0 + 4.0])},
        {"label": 7, "name": None, "color": None, "voxels": 1,
         "volume_mm3": pytest.approx(voxel),
         "slices": [4, 4], "z_mm": pytest.approx([frame_z0 + 8.0, frame_z0 + 8.0])},
    ]
    # the counts are the volume's own
    vol = read_volume(path)
    assert {d["label"]: d["voxels"] for d in info["labels"]} == vol.voxel_counts()


def test_info_text_and_json(two_label_nifti, capsys):
    path, _, _ = two_label_nifti
    assert info_main([path]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0] == "file:      two.nii.gz"
    assert lines[2] == "frame:     patient LPS mm"
    assert "size:      4 x 5 x 6 (X x Y x Z), uint8" in lines
    assert "spacing:   2 0.5 0.25 mm (dz dy dx)" in lines
    assert any(l.startswith("direction: (0, -1, 0) (1, 0, 0) (0, 0, 1)") for l in lines)
    rows = [l.split() for l in lines[lines.index("labels:    2") + 2:]]
    assert [r[:5] for r in rows] == [["2", "-", "12", "3.0", "1-2"], ["7", "-", "1", "0.2", "4-4"]]

    assert info_main([path, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data == json.loads(json.dumps(describe(path)))
    assert format_info(data) == out.rstrip("\n")


def test_info_of_a_tiff_names_no_patient_frame(tmp_path, capsys):
    from slicerecon.data.stacks import write_stack

    lab = np.zeros((3, 4, 5), np.uint8)
    lab[1, 1:3, 1:4] = 1
    path = write_stack(tmp_path / "m.tif", lab, (2.0, 1.0, 1.0))
    assert describe(path)["frame"] == "image axes mm (no patient frame)"
    assert info_main([str(path)]) == 0
    assert "frame:     image axes mm (no patient frame)" in capsys.readouterr().out.splitlines()
    assert "LPS" not in format_info(describe(path))


def test_info_seg_names_and_rtstruct(tmp_path, capsys):
    a = np.zeros((8, 16), np.uint8)
    a[1:4, 2:6] = 1
    seg = make_seg(tmp_path / "seg.dcm", [(1, (0, 0, 0.0), a), (3, (0, 0, 2.0), a)],
                   segments={1: "Liver", 3: "Kidney"}, pixel_spacing=(0.5, 0.25))
    info = describe(seg)
    assert info["format"] == "DICOM SEG"
    assert [(d["label"], d["name"], d["voxels"], d["slices"]) for d in info["labels"]] == [
        (1, "Liver", 12, [0, 0]), (3, "Kidney", 12, [1, 1])]

    rt = make_rtstruct(tmp_path / "rt", [  # no extension: found by its DICM prefix
        {"number": 2, "name": "GTV", "color": (255, 0, 0), "contours": [
            ("CLOSED_PLANAR", circle(5.0, z=0.0)), ("CLOSED_PLANAR", circle(2.0, z=0.0)),
            ("CLOSED_PLANAR", circle(4.0, z=3.0)), ("CLOSED_PLANAR", circle(3.0, z=10.0)),
            ("POINT", np.zeros((1, 3)))]},
        {"number": 5, "name": "Iso", "contours": [("POINT", np.zeros((1, 3)))]},
    ])
    info = describe(rt)
    assert info["kind"] == "rtstruct" and info["frame"] == "patient LPS mm"
    gtv, iso = info["rois"]
    assert gtv == {"number": 2, "name": "GTV", "color": [255, 0, 0], "planes": 3, "contours": 4,
                   "z_mm": pytest.approx([0.0, 10.0]), "gaps_mm": pytest.approx([3.0, 5.0, 7.0]),
                   "uneven": True, "skipped": {"POINT": 1}}
    assert iso["planes"] == 0 and iso["z_mm"] is None and iso["skipped"] == {"POINT": 1}
    assert info_main([rt]) == 0
    out = capsys.readouterr()
    assert out.err == ""  # the skipped POINT is listed, not warned about
    row = next(l for l in out.out.splitlines() if l.split()[:2] == ["2", "GTV"])
    assert row.split() == ["2", "GTV", "255,0,0", "3", "4", "0", "..", "10", "3", "..", "7",
                           "(uneven)", "1", "POINT"]


@pytest.mark.parametrize("case", ["corrupt", "missing", "ct", "rtstruct_points", "no_args",
                                  "unsupported"])
def test_info_bad_input(tmp_path, capsys, case):
    if case == "corrupt":
        p = tmp_path / "bad.dcm"
        p.write_bytes(np.random.default_rng(1).integers(0, 256, 1000, dtype=np.uint8).tobytes())
        argv, want = [p], "slicerecon: error: bad.dcm: not a DICOM file"
    elif case == "missing":
        argv, want = [tmp_path / "nope.nii.gz"], "slicerecon: error: nope.nii.gz: no such file"
    elif case == "ct":
        p = make_rtstruct(tmp_path / "ct.dcm", [], modality="CT")
        argv, want = [p], "slicerecon: error: ct.dcm: a CT image, not a segmentation"
    elif case == "rtstruct_points":
        p = make_rtstruct(tmp_path / "pts.dcm", [
            {"number": 1, "name": "M", "contours": [("POINT", np.zeros((1, 3)))]}])
        argv, want = [p], "slicerecon: error: pts.dcm: no ROI with closed planar contours"
    elif case == "unsupported":
        p = tmp_path / "mesh.stl"
        p.write_text("solid x\nendsolid x\n")
        argv, want = [p], "slicerecon: error: mesh.stl: unsupported file type"
    else:
        argv, want = [], "slicerecon: error: the following arguments are required: INPUT"
    assert info_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(want), err
    assert err.count("\n") == 1


@pytest.mark.realdata
def test_info_real_files(capsys):
    if not REAL.is_dir():
        pytest.skip("../shared/data_real is not present")
    rt = describe(REAL / "ibsi_sts001" / "rtstruct.dcm")
    (roi,) = rt["rois"]
    assert (roi["name"], roi["planes"], roi["contours"], roi["uneven"]) == ("GTV_Mass_CT", 31, 32, False)
    assert roi["gaps_mm"] == pytest.approx([3.27, 3.27, 3.27], abs=1e-3)
    mask = describe(REAL / "ibsi_sts001" / "CT_mask.nii.gz")
    (lab,) = mask["labels"]
    assert lab["slices"] == [12, 42] and lab["voxels"] == 117145
    # the mask's slices and the RTSTRUCT's planes span the same z
    assert lab["z_mm"] == pytest.approx(roi["z_mm"], abs=1e-3)
    seg = describe(REAL / "dicomseg_liver" / "liver_seg.dcm")
    assert [(d["label"], d["name"], d["voxels"]) for d in seg["labels"]] == [(1, "Liver", 107098)]
    assert seg["size"] == [512, 512, 3]


def test_info_as_a_subprocess(two_label_nifti):
    path, _, _ = two_label_nifti
    res = subprocess.run([sys.executable, "-m", "slicerecon", "info", str(path), "--json"],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["size"] == [4, 5, 6]
    res = subprocess.run([sys.executable, "-m", "slicerecon", "info", str(path) + ".nope"],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert res.returncode == 2 and res.stderr.count("\n") == 1


def test_describe_folder_of_slices(tmp_path):
    from PIL import Image

    folder = tmp_path / "slices"
    folder.mkdir()
    for k in range(3):
        m = np.zeros((6, 9), np.uint8)
        m[1:4, 2:2 + k + 1] = 255  # the {0, 255} convention: label 1
        Image.fromarray(m).save(folder / f"s{k}.png")
    with pytest.warns(UserWarning, match="assumed 1 mm voxels"):
        info = describe(folder)
    assert info["format"] == "folder of slices" and info["size"] == [9, 6, 3]
    assert [(d["label"], d["voxels"], d["slices"]) for d in info["labels"]] == [(1, 3 + 6 + 9, [0, 2])]
