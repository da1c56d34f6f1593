"""3D Slicer segmentations (.seg.nrrd) in: names, colours, label values, overlapping layers."""

import gzip
import json

import numpy as np
import pytest

from slicerecon.cli import main
from slicerecon.data.stacks import write_slicer_segmentation
from slicerecon.errors import VolumeError
from slicerecon.io.labelmap import Volume
from slicerecon.io.slicer_seg import is_slicer_segmentation, read_segments
from slicerecon.io.volume import read_volume

SPACING = (3.0, 1.0, 1.0)
ORIGIN = (-10.0, 5.0, 20.0)


def _shapes():
    """Two overlapping cylinders (a kidney and a tumour in it) and a small one apart."""
    z, y, x = np.mgrid[0:12, 0:30, 0:40]
    kidney = ((x - 15) ** 2 + (y - 15) ** 2 < 81) & (z > 1) & (z < 10)
    tumour = ((x - 22) ** 2 + (y - 15) ** 2 < 64) & (z > 2) & (z < 9)
    cyst = ((x - 33) ** 2 + (y - 8) ** 2 < 9) & (z > 2) & (z < 9)
    return kidney, tumour, cyst


SEGMENTS = [{"name": "left kidney", "value": 1, "layer": 0, "color": (0.9, 0.1, 0.1)},
            {"name": "tumour", "value": 1, "layer": 1, "color": (0.1, 0.8, 0.2)},
            {"name": "cyst", "value": 2, "layer": 0, "color": (0.2, 0.2, 0.9)}]


@pytest.fixture(scope="module")
def two_layers(tmp_path_factory):
    kidney, tumour, cyst = _shapes()
    assert (kidney & tumour).sum() > 100, "the segments overlap"
    layers = np.stack([kidney.astype(np.uint8) + 2 * cyst, tumour.astype(np.uint8)])
    path = tmp_path_factory.mktemp("seg") / "two.seg.nrrd"
    return write_slicer_segmentation(path, layers, SEGMENTS, SPACING, ORIGIN)


def test_written_as_slicer_writes_a_two_layer_segmentation(two_layers):
    """The header has the fields and axes Slicer 5 writes (the first axis a list)."""
    head, _, data = two_layers.read_bytes().partition(b"\n\n")
    lines = head.decode().split("\n")
    assert lines[0] == "NRRD0004"
    for line in ("dimension: 4", "sizes: 2 40 30 12", "kinds: list domain domain domain",
                 "space: left-posterior-superior",
                 "space directions: none (1,0,0) (0,1,0) (0,0,3)", "encoding: gzip",
                 "space origin: (-10,5,20)", "Segment1_Name:=tumour", "Segment1_Layer:=1",
                 "Segment1_LabelValue:=1", "Segment1_Color:=0.1 0.8 0.2",
                 "Segment2_LabelValue:=2", "Segment0_Extent:=7 23 7 23 2 9"):
        assert line in lines, line
    raw = np.frombuffer(gzip.decompress(data), np.uint8).reshape(12, 30, 40, 2)
    kidney, tumour, _ = _shapes()
    np.testing.assert_array_equal(raw[..., 1], tumour)
    np.testing.assert_array_equal(raw[..., 0] == 1, kidney)


def test_two_layers_read_back_with_names_values_colours(two_layers):
    assert is_slicer_segmentation(two_layers)
    segs = read_segments(two_layers)
    # two segments share value 1 (in different layers): segment N becomes label N + 1
    assert [(s.index, s.name, s.layer, s.value, s.label) for s in segs] == [
        (0, "left kidney", 0, 1, 1), (1, "tumour", 1, 1, 2), (2, "cyst", 0, 2, 3)]
    assert [s.color for s in segs] == [(230, 26, 26), (26, 204, 51), (51, 51, 230)]
    assert segs[0].extent == (7, 23, 7, 23, 2, 9)
    vol = read_volume(two_layers)
    assert vol.space == "LPS" and vol.spacing == SPACING and vol.origin == ORIGIN
    assert vol.label_names == {1: "left kidney", 2: "tumour", 3: "cyst"}
    assert vol.label_colors == {1: (230, 26, 26), 2: (26, 204, 51), 3: (51, 51, 230)}
    assert len(vol.layers) == 1
    kidney, tumour, cyst = _shapes()
    # each segment whole, the overlap in both
    for label, mask in ((1, kidney), (2, tumour), (3, cyst)):
        np.testing.assert_array_equal(vol.mask(label), mask)
    assert vol.voxel_counts() == {1: int(kidney.sum()), 2: int(tumour.sum()),
                                  3: int(cyst.sum())}
    assert vol.labels_present().tolist() == [1, 2, 3]


def test_one_layer_labels_are_the_label_values(tmp_path):
    kidney, _, cyst = _shapes()
    lab = np.where(cyst, 7, np.where(kidney, 4, 0)).astype(np.uint8)
    p = write_slicer_segmentation(tmp_path / "one.seg.nrrd", lab,
                                  [{"name": "kidney", "value": 4}, {"name": "cyst", "value": 7,
                                                                    "color": (0, 0, 1)}],
                                  SPACING)
    assert "dimension: 3" in p.read_text(errors="replace").split("\n\n")[0]
    vol = read_volume(p)
    assert vol.layers == () and vol.labels_present().tolist() == [4, 7]
    assert vol.label_names == {4: "kidney", 7: "cyst"}
    assert vol.label_colors == {4: (128, 128, 128), 7: (0, 0, 255)}
    np.testing.assert_array_equal(vol.labels, lab)


def test_an_older_file_with_one_segment_per_layer_and_no_label_values(tmp_path):
    """Slicer 4.10 and before: a 4D list file, each layer one segment of value 1, and no
    SegmentN_LabelValue or SegmentN_Layer fields (header written here by hand)."""
    kidney, tumour, _ = _shapes()
    data = np.ascontiguousarray(np.stack([kidney, tumour], axis=-1).astype(np.uint8))
    head = "\n".join([
        "NRRD0004", "type: unsigned char", "dimension: 4", "space: right-anterior-superior",
        "sizes: 2 40 30 12", "space directions: none (-1,0,0) (0,-1,0) (0,0,3)",
        "kinds: list domain domain domain", "encoding: raw", "space origin: (10,-5,20)",
        "Segment0_ID:=Segment_1", "Segment0_Name:=kidney", "Segment0_Color:=1 0 0",
        "Segment1_ID:=Segment_2", "Segment1_Name:=tumour", "Segment1_Color:=0 1 0"])
    p = tmp_path / "old.seg.nrrd"
    p.write_bytes(head.encode() + b"\n\n" + data.tobytes())
    segs = read_segments(p)
    assert [(s.layer, s.value, s.label) for s in segs] == [(0, 1, 1), (1, 1, 2)]
    vol = read_volume(p)
    np.testing.assert_array_equal(vol.mask(1), kidney)
    np.testing.assert_array_equal(vol.mask(2), tumour)
    # a RAS header: ITK gives it in LPS (x and y of the origin and directions negated)
    assert vol.space == "LPS" and vol.origin == pytest.approx((-10.0, 5.0, 20.0))
    np.testing.assert_allclose(vol.direction, np.eye(3), atol=1e-12)


def test_info_on_a_two_layer_segmentation(two_layers, capsys):
    assert main(["info", str(two_layers)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[:8] == [
        "file:      two.seg.nrrd", "format:    NRRD", "frame:     patient LPS mm",
        "size:      40 x 30 x 12 (X x Y x Z), uint8, 2 layers",
        "spacing:   3 1 1 mm (dz dy dx)", "origin:    (-10, 5, 20) mm",
        "direction: identity", "labels:    3"]
    rows = [line.split("  ") for line in out[9:]]
    rows = [[c.strip() for c in r if c.strip()] for r in rows]
    kidney, tumour, cyst = (int(m.sum()) for m in _shapes())
    assert rows == [
        ["1", "left kidney", "230,26,26", "0", str(kidney), f"{kidney * 3:.1f}", "2-9",
         "26 .. 47"],
        ["2", "tumour", "26,204,51", "1", str(tumour), f"{tumour * 3:.1f}", "3-8", "29 .. 44"],
        ["3", "cyst", "51,51,230", "0", str(cyst), f"{cyst * 3:.1f}", "3-8", "29 .. 44"]]
    assert main(["info", str(two_layers), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["layers"] == 2 and data["frame"] == "patient LPS mm"
    assert [(d["label"], d["name"], d["color"], d["layer"]) for d in data["labels"]] == [
        (1, "left kidney", [230, 26, 26], 0), (2, "tumour", [26, 204, 51], 1),
        (3, "cyst", [51, 51, 230], 0)]


def test_all_labels_names_files_by_segment(two_layers, tmp_path, capsys):
    from slicerecon.io.meshes import file_space, read_mesh
    from slicerecon.io.scene import read_scene

    out = tmp_path / "organ.ply"
    assert main([str(two_layers), "--all-labels", "--method", "mc", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["organ_1_left_kidney.ply", "organ_2_tumour.ply", "organ_3_cyst.ply"]
    assert "organ_2_tumour.ply: label 2 (tumour)" in printed
    for name in files:
        assert file_space(tmp_path / name) == "LPS"
    # the tumour's surface is the whole tumour, the part inside the kidney too
    _, tumour, _ = _shapes()
    V, _ = read_mesh(tmp_path / "organ_2_tumour.ply")
    x = V[:, 0] - ORIGIN[0]
    assert x.min() == pytest.approx(15 - 0.5, abs=0.5) and x.max() == pytest.approx(29, abs=1)
    # a scene: blocks named by label and segment, in the file's own colours
    vtm = tmp_path / "scene.vtm"
    assert main([str(two_layers), "--all-labels", "--method", "mc", "-q", "-o", str(vtm)]) == 0
    back = read_scene(vtm)
    assert [(m.info["label"], m.info["label_name"], m.info["color"], m.info["space"])
            for m in back] == [(1, "left kidney", (230, 26, 26), "LPS"),
                               (2, "tumour", (26, 204, 51), "LPS"),
                               (3, "cyst", (51, 51, 230), "LPS")]
    import pyvista as pv

    assert pv.read(vtm).keys() == ["label_1_left kidney", "label_2_tumour", "label_3_cyst"]


@pytest.mark.parametrize("fields, match", [
    (["Segment0_Name:=a", "Segment0_LabelValue:=1", "Segment0_Layer:=3"], "Layer is 3"),
    (["Segment0_Name:=a", "Segment0_LabelValue:=1.5"], "whole number"),
    (["Segment0_Name:=a", "Segment0_LabelValue:=0"], "values are >= 1"),
    (["Segment0_Name:=a", "Segment0_LabelValue:=1", "Segment1_Name:=b",
      "Segment1_LabelValue:=1"], "Segment0 and Segment1 are both value 1 of layer 0"),
    (["Segment0_Name:=a"], "none of whose segments has a SegmentN_LabelValue"),
])
def test_bad_segment_tables_are_one_line_errors(tmp_path, capsys, fields, match):
    data = np.zeros((2, 3, 4), np.uint8)
    data[0, 1, 1] = 1
    head = "\n".join(["NRRD0004", "type: unsigned char", "dimension: 3", "sizes: 4 3 2",
                      "space: left-posterior-superior", "kinds: domain domain domain",
                      "space directions: (1,0,0) (0,1,0) (0,0,1)", "encoding: raw",
                      "space origin: (0,0,0)", *fields])
    p = tmp_path / "bad.seg.nrrd"
    p.write_bytes(head.encode() + b"\n\n" + data.tobytes())
    with pytest.raises(VolumeError, match=match):
        read_volume(p)
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slicerecon: error: bad.seg.nrrd: ") and err.count("\n") == 1


def test_voxels_no_segment_names_in_a_renumbered_file(tmp_path):
    kidney, tumour, cyst = _shapes()
    layers = np.stack([kidney.astype(np.uint8) + 5 * cyst, tumour.astype(np.uint8)])
    p = write_slicer_segmentation(tmp_path / "stray.seg.nrrd", layers, SEGMENTS[:2],
                                  SPACING)
    with pytest.raises(VolumeError, match="layer 0 holds value.s. 5 that no "
                                          "SegmentN_LabelValue names"):
        read_volume(p)


def test_volume_layers_are_checked():
    a = np.zeros((3, 4, 5), np.uint8)
    a[1, 1, 1] = 1
    b = np.zeros_like(a)
    b[1, 1:3, 1] = 2
    vol = Volume.from_array(a, layers=[b])
    assert vol.labels_present().tolist() == [1, 2] and vol.voxel_counts() == {1: 1, 2: 2}
    np.testing.assert_array_equal(vol.mask(2), b == 2)
    assert vol.with_spacing((2, 1, 1)).layers[0] is vol.layers[0]
    with pytest.raises(VolumeError, match="label 1 is in layers 0 and 1"):
        Volume.from_array(a, layers=[a])
    with pytest.raises(VolumeError, match="layer 1 has shape"):
        Volume.from_array(a, layers=[b[:2]])
    with pytest.raises(VolumeError, match="space must be one of LPS, RAS or None"):
        Volume.from_array(a, space="patient")
    with pytest.raises(VolumeError, match="label_colors"):
        Volume.from_array(a, label_colors={1: (300, 0, 0)})


def test_the_shipped_segmentation_is_the_pipelines_and_its_surfaces_fit_the_shapes(tmp_path):
    """``data_synthetic/segmentation/kidney.seg.nrrd``: rebuilt byte for byte by its
    pipeline; each segment's circular loft within 1.5 % of its shape's exact volume."""
    import importlib.util
    from pathlib import Path

    from slicerecon.reconstruct import reconstruct

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("make_segmentation",
                                                  root / "pipelines" / "make_segmentation.py")
    pipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pipe)
    shipped = root / "data_synthetic" / "segmentation" / "kidney.seg.nrrd"
    assert pipe.build(tmp_path).read_bytes() == shipped.read_bytes()
    vol = read_volume(shipped)
    assert vol.label_names == {1: "kidney", 2: "tumour", 3: "cyst"}
    assert int((vol.mask(1) & vol.mask(2)).sum()) == 857
    for label, (name, shape, *_rest) in enumerate(pipe.SEGMENTS, start=1):
        mesh = reconstruct(vol, label=label)
        assert mesh.info["label_name"] == name and mesh.info["space"] == "LPS"
        assert mesh.volume == pytest.approx(shape.volume, rel=0.015), name
