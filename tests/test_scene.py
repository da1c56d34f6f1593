"""Labelled scenes: .vtm and .vtp writing, reading back, RAS, colours, names, atomic writes."""

import json
import os

import numpy as np
import pytest

from slicerecon.errors import InputFileError, SliceReconError
from slicerecon.mesh.base import Mesh, signed_volume
from slicerecon.reconstruct import reconstruct
from slicerecon.io.scene import (PALETTE, colors_from_file, label_color, palette,
                                 read_names_file, read_scene, scene_parts, scene_space,
                                 write_scene)
from slicerecon.data.stacks import make_stack
from slicerecon.data.shapes import two_objects
from slicerecon.io.volume import Volume

FROG_TISSUES = {1: "blood", 2: "brain", 3: "duodenum", 4: "eye_retina", 5: "eye_white",
                6: "heart", 7: "ileum", 8: "kidney", 9: "l_intestine", 10: "liver",
                11: "lung", 12: "nerve", 13: "skeleton", 14: "spleen", 15: "stomach"}

TET_V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def closed_and_oriented(F) -> bool:
    """Every directed edge once, and its reverse once: closed, 2-manifold edges, consistent."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = int(F.max()) + 1
    key = e[:, 0].astype(np.int64) * n + e[:, 1]
    rev = e[:, 1].astype(np.int64) * n + e[:, 0]
    if len(np.unique(key)) != len(key):
        return False
    return bool(np.isin(rev, key).all())


@pytest.fixture(scope="module")
def two_meshes():
    labels, geo = make_stack(two_objects(label_map=True), spacing=(3.0, 1.0, 1.0))
    # as from a medical image: in LPS
    vol = Volume.from_array(labels, spacing=geo.spacing, origin=geo.origin, space="LPS")
    return [reconstruct(vol, label=lab, method="mc") for lab in (1, 2)]


def listing(d):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


# ---------------------------------------------------------------- colours and names


def _lab(rgb):
    from skimage.color import rgb2lab

    return rgb2lab((np.asarray(rgb, dtype=float) / 255.0)[None])[0]


def _min_distance(lab):
    d = np.sqrt(((lab[:, None] - lab[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return d.min()


def test_palette_starts_with_tab10_and_keeps_its_colours_apart():
    import matplotlib

    tab10 = np.round(np.array(matplotlib.colormaps["tab10"].colors) * 255).astype(int)
    np.testing.assert_array_equal(PALETTE, tab10)
    table = palette()
    assert table.shape == (256, 3) and table.dtype == np.uint8 and not table.flags.writeable
    np.testing.assert_array_equal(table[:10], tab10)
    assert len({tuple(c) for c in table}) == 256
    assert [label_color(k) for k in range(1, 257)] == [tuple(int(v) for v in c) for c in table]
    assert label_color(257) == label_color(1) and label_color(0) == label_color(256)
    # the colours the old 20-colour table repeated are now distinct up to 256 labels; the
    # first 30 nearly as far apart (CIELAB) as tab10's two closest colours (27.7)
    lab = _lab(table)
    assert _min_distance(lab[:10]) == pytest.approx(27.70, abs=0.01)
    assert _min_distance(lab[:30]) > 27 and _min_distance(lab[:40]) > 24.9
    assert _min_distance(lab) > 10
    # none is near the white background; the added ones have lightness 30-80 and chroma
    # at most 70 (to rounding)
    white = _lab([[255, 255, 255]])[0]
    assert np.sqrt(((lab - white) ** 2).sum(-1)).min() > 15
    assert np.all((lab[10:, 0] > 29.5) & (lab[10:, 0] < 80.5))
    assert np.hypot(lab[10:, 1], lab[10:, 2]).max() < 70.5
    # deterministic: the same table when it is made again
    palette.cache_clear()
    np.testing.assert_array_equal(palette(), table)


def test_scene_of_40_labels_has_40_distinct_colours_and_blocks_named_by_label(tmp_path):
    import xml.etree.ElementTree as ET

    import pyvista as pv

    meshes = [Mesh(TET_V + 3 * k, TET_F, {"label": k, **({"label_name": f"organ {k}"}
                                                         if k % 2 else {})})
              for k in range(1, 41)]
    out = write_scene(meshes, tmp_path / "many.vtm")
    sets = ET.parse(out).getroot().find("vtkMultiBlockDataSet").findall("DataSet")
    assert [d.get("name") for d in sets] == [
        f"label_{k}_organ {k}" if k % 2 else f"label_{k}" for k in range(1, 41)]
    assert [d.get("file") for d in sets] == [
        f"many/many_{k}_organ_{k}.vtp" if k % 2 else f"many/many_{k}.vtp"
        for k in range(1, 41)]
    back = read_scene(out)
    assert [m.info["label"] for m in back] == list(range(1, 41))
    colours = [m.info["color"] for m in back]
    assert len(set(colours)) == 40 and colours == [label_color(k) for k in range(1, 41)]
    assert _min_distance(_lab(colours)) > 24.9
    # the .vtp scene: the same 40 colours in its per-cell RGB array
    poly = pv.read(str(write_scene(meshes, tmp_path / "many.vtp")))
    rgb = np.asarray(poly.cell_data["RGB"])
    lab = np.asarray(poly.cell_data["label"])
    assert {tuple(rgb[lab == k][0]) for k in range(1, 41)} == set(colours)


def test_scene_parts_priority_and_defaults(two_meshes):
    a, b = two_meshes
    b2 = Mesh(b.vertices, b.faces, {**b.info, "label_name": "own", "color": (1, 2, 3)})
    parts = scene_parts([a, b2], names={1: "left"}, colors={1: (0.0, 0.5, 1.0)})
    assert [p["label"] for p in parts] == [1, 2]
    assert [p["name"] for p in parts] == ["left", "own"]
    assert parts[0]["color"] == (0, 128, 255) and parts[1]["color"] == (1, 2, 3)
    plain = scene_parts([(TET_V, TET_F), (TET_V, TET_F)])
    assert [(p["label"], p["name"], p["color"]) for p in plain] == \
        [(1, "label_1", label_color(1)), (2, "label_2", label_color(2))]


@pytest.mark.parametrize("meshes, kw, match", [
    ([], {}, "at least one"),
    ([(TET_V, TET_F), Mesh(TET_V, TET_F, {"label": 1})], {}, "more than once"),
    ([(TET_V, TET_F)], {"names": ["a", "b"]}, "one value per mesh"),
    ([(TET_V, TET_F)], {"colors": [(300, 0, 0)]}, "0-255"),
    ([(TET_V, TET_F)], {"colors": [(1.5, 0.0, 0.0)]}, "0-1"),
    ([(TET_V, TET_F)], {"colors": [(1, 2)]}, r"3 values"),
    ([(TET_V[:, :2], TET_F)], {}, r"\(n, 3\)"),
    ([object()], {}, "Mesh or a \\(V, F\\) pair"),
])
def test_scene_parts_bad_input(meshes, kw, match):
    with pytest.raises(SliceReconError, match=match):
        scene_parts(meshes, **kw)


def test_read_names_file_json_and_csv(tmp_path):
    j = tmp_path / "n.json"
    j.write_text(json.dumps({"1": "blood", "15": "stomach"}))
    assert read_names_file(j) == {1: "blood", 15: "stomach"}
    c = tmp_path / "n.csv"
    c.write_text("label,name\n1,blood\n2, brain\n\n")
    assert read_names_file(c) == {1: "blood", 2: "brain"}
    t = tmp_path / "n.txt"
    t.write_text("3\tduodenum\n4\teye_retina\n")
    assert read_names_file(t) == {3: "duodenum", 4: "eye_retina"}


@pytest.mark.parametrize("name, text, match", [
    ("a.json", "[1, 2]", "JSON object"),
    ("b.json", "{\"x\": \"blood\"}", "not an integer label"),
    ("c.json", "{1: blood", "not valid JSON"),
    ("d.csv", "1,blood\nx,brain\n", "row 2"),
    ("e.csv", "label,name\n", "no label names"),
    ("f.csv", "1\n2\n", "label,name"),
])
def test_read_names_file_bad(tmp_path, name, text, match):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(InputFileError, match=match):
        read_names_file(p)
    with pytest.raises(InputFileError, match="no such file"):
        read_names_file(tmp_path / "missing.csv")


def test_colors_from_slicer_segmentation_header(tmp_path):
    import SimpleITK as sitk

    img = sitk.GetImageFromArray(np.zeros((3, 4, 5), np.uint8))
    img.SetMetaData("Segment0_Color", "0.5 0.25 1")
    img.SetMetaData("Segment0_LabelValue", "3")
    img.SetMetaData("Segment1_Color", "not a colour")
    img.SetMetaData("Segment1_LabelValue", "4")
    p = tmp_path / "seg.nrrd"
    sitk.WriteImage(img, str(p))
    assert colors_from_file(p) == {3: (128, 64, 255)}
    q = tmp_path / "plain.nrrd"
    sitk.WriteImage(sitk.GetImageFromArray(np.zeros((3, 4, 5), np.uint8)), str(q))
    assert colors_from_file(q) == {}
    with pytest.raises(InputFileError, match="no such file"):
        colors_from_file(tmp_path / "nope.nrrd")


@pytest.mark.realdata
def test_colors_from_rtstruct(real_data):
    from slicerecon.io.rtstruct import read_rtstruct

    p = real_data / "ibsi_sts001" / "rtstruct.dcm"
    rois = {r.number: r.color for r in read_rtstruct(p).rois if r.color is not None}
    assert rois, "the STS_001 RTSTRUCT carries ROI display colours"
    assert colors_from_file(p) == {k: tuple(v) for k, v in rois.items()}


# ---------------------------------------------------------------- .vtp


def test_vtp_round_trip_keeps_labels_colours_names(tmp_path, two_meshes):
    import pyvista as pv

    out = write_scene(two_meshes, tmp_path / "scene.vtp", names={1: "left", 2: "right"},
                      colors={2: (10, 200, 30)})
    poly = pv.read(str(out))
    a, b = two_meshes
    assert poly.n_cells == a.n_faces + b.n_faces
    lab = np.asarray(poly.cell_data["label"])
    assert lab.dtype == np.int32
    np.testing.assert_array_equal(lab, np.r_[np.ones(a.n_faces), np.full(b.n_faces, 2)])
    rgb = np.asarray(poly.cell_data["RGB"])
    assert rgb.dtype == np.uint8 and rgb.shape == (poly.n_cells, 3)
    np.testing.assert_array_equal(rgb[lab == 1], np.tile(label_color(1), (a.n_faces, 1)))
    np.testing.assert_array_equal(rgb[lab == 2], np.tile((10, 200, 30), (b.n_faces, 1)))
    assert list(poly.field_data["label_names"]) == ["left", "right"]
    np.testing.assert_array_equal(poly.field_data["label_values"], [1, 2])
    assert list(poly.field_data["SPACE"]) == ["LPS"]

    back = read_scene(out)
    assert [m.info["label"] for m in back] == [1, 2]
    assert [m.info["label_name"] for m in back] == ["left", "right"]
    assert [m.info["color"] for m in back] == [label_color(1), (10, 200, 30)]
    for m, orig in zip(back, two_meshes):
        np.testing.assert_array_equal(m.vertices, orig.vertices)
        np.testing.assert_array_equal(m.faces, orig.faces)


def test_ras_negates_x_and_y_exactly_and_stays_outward(tmp_path, two_meshes):
    lps = read_scene(write_scene(two_meshes, tmp_path / "lps.vtp"))
    ras = read_scene(write_scene(two_meshes, tmp_path / "ras.vtp", ras=True))
    vtm = read_scene(write_scene(two_meshes, tmp_path / "ras.vtm", ras=True))
    for a, b, c, orig in zip(lps, ras, vtm, two_meshes):
        assert a.info["space"] == "LPS" and b.info["space"] == "RAS"
        assert c.info["space"] == "RAS"
        np.testing.assert_array_equal(b.vertices[:, :2], -orig.vertices[:, :2])
        np.testing.assert_array_equal(b.vertices[:, 2], orig.vertices[:, 2])
        np.testing.assert_array_equal(c.vertices, b.vertices)
        np.testing.assert_array_equal(b.faces, orig.faces)
        assert closed_and_oriented(b.faces)
        # a rotation: the enclosed volume keeps its sign (outward) and its size
        assert signed_volume(b.vertices, b.faces) == pytest.approx(orig.volume, rel=1e-12)
        assert signed_volume(b.vertices, b.faces) > 0
        # outward: the normal of each face points away from the part's centroid on average
        Vb, Fb = b.vertices, b.faces
        n = np.cross(Vb[Fb[:, 1]] - Vb[Fb[:, 0]], Vb[Fb[:, 2]] - Vb[Fb[:, 0]])
        assert np.einsum("ij,ij->i", n, Vb[Fb].mean(1) - Vb.mean(0)).sum() > 0


def test_a_scene_without_a_stated_frame_says_none_and_refuses_ras(tmp_path):
    import pyvista as pv

    plain = [(TET_V, TET_F), Mesh(TET_V + 2, TET_F, {"label": 2})]  # as from a TIFF
    assert scene_space(plain) is None
    for name in ("plain.vtp", "plain.vtm"):
        out = write_scene(plain, tmp_path / name)
        data = pv.read(str(out))
        for poly in (data if isinstance(data, pv.MultiBlock) else [data]):
            assert "SPACE" not in poly.field_data and "coordinates" not in poly.field_data
        assert all("space" not in m.info for m in read_scene(out))
        with pytest.raises(SliceReconError, match="no stated frame"):
            write_scene(plain, tmp_path / f"ras_{name}", ras=True)
        assert not (tmp_path / f"ras_{name}").exists()
    # a frame stated for meshes that carry none; meshes that disagree
    assert read_scene(write_scene(plain, tmp_path / "s.vtp", space="LPS"))[0].info["space"] \
        == "LPS"
    mixed = [Mesh(TET_V, TET_F, {"label": 1, "space": "LPS"}),
             Mesh(TET_V, TET_F, {"label": 2, "space": "RAS"})]
    with pytest.raises(SliceReconError, match="different frames"):
        write_scene(mixed, tmp_path / "mixed.vtp")
    with pytest.raises(SliceReconError, match="space must be"):
        write_scene(plain, tmp_path / "x.vtp", space="lps")


def test_read_scene_takes_the_frame_of_older_scenes(tmp_path, two_meshes):
    """Scenes of slicerecon 0.1 named the frame in a field array ``coordinates``."""
    import pyvista as pv

    old = tmp_path / "old.vtp"
    poly = pv.read(str(write_scene(two_meshes, tmp_path / "new.vtp")))
    poly.field_data.remove("SPACE")
    poly.field_data["coordinates"] = ["RAS"]
    poly.save(str(old))
    assert [m.info["space"] for m in read_scene(old)] == ["RAS", "RAS"]


# ---------------------------------------------------------------- .vtm


def test_vtm_named_blocks_labels_colours(tmp_path, two_meshes):
    import pyvista as pv

    out = write_scene(two_meshes, tmp_path / "scene.vtm", names=["left", "right"])
    assert listing(tmp_path) == ["scene", "scene.vtm", "scene/scene_1_left.vtp",
                                 "scene/scene_2_right.vtp"]
    mb = pv.read(str(out))
    assert isinstance(mb, pv.MultiBlock) and mb.keys() == ["label_1_left", "label_2_right"]
    for lab, key, name, orig in zip((1, 2), mb.keys(), ("left", "right"), two_meshes):
        blk = mb[key]
        np.testing.assert_array_equal(blk.cell_data["label"], np.full(blk.n_cells, lab))
        np.testing.assert_array_equal(blk.field_data["color"], [label_color(lab)])
        assert list(blk.field_data["name"]) == [name]
        assert list(blk.field_data["SPACE"]) == ["LPS"]
        np.testing.assert_array_equal(blk.points, orig.vertices)
    # rewriting with fewer labels replaces the pieces folder: no stale piece is left
    write_scene(two_meshes[:1], out)
    assert listing(tmp_path) == ["scene", "scene.vtm", "scene/scene_1.vtp"]
    assert [m.info["label"] for m in read_scene(out)] == [1]
    # blocks are named by label, whatever their order in the scene
    write_scene(two_meshes[::-1], out)
    assert pv.read(str(out)).keys() == ["label_2", "label_1"]
    assert [m.info["label"] for m in read_scene(out)] == [2, 1]


def test_vtm_duplicate_names_keep_distinct_blocks(tmp_path):
    out = write_scene([(TET_V, TET_F), (TET_V + 3, TET_F)], tmp_path / "d.vtm",
                      names=["bone", "bone"])
    import pyvista as pv

    assert pv.read(str(out)).keys() == ["label_1_bone", "label_2_bone"]
    assert [m.info["label_name"] for m in read_scene(out)] == ["bone", "bone"]


def test_write_scene_bad_paths(tmp_path):
    with pytest.raises(InputFileError, match=r"s.ply: unknown scene format '.ply'; use one of "
                                             r"\.vtm, \.vtp"):
        write_scene([(TET_V, TET_F)], tmp_path / "s.ply")
    with pytest.raises(InputFileError, match="does not exist"):
        write_scene([(TET_V, TET_F)], tmp_path / "no" / "s.vtm")
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "notes.txt").write_text("mine")
    with pytest.raises(InputFileError, match="holds other files"):
        write_scene([(TET_V, TET_F)], tmp_path / "s.vtm")
    assert (tmp_path / "s" / "notes.txt").read_text() == "mine"


def test_read_scene_bad_files(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_scene(tmp_path / "x.vtm")
    bad = tmp_path / "bad.vtp"
    bad.write_bytes(b"<VTKFile garbage")
    with pytest.raises(InputFileError, match="bad.vtp"):
        read_scene(bad)


# ---------------------------------------------------------------- what ParaView and 3D Slicer read
# Neither program runs here; these tests read the files with the plain VTK readers those
# programs are built on (no pyvista in between), and the .vtm's XML as text.


def _vtk_arrays(data):
    return {data.GetArrayName(i): data.GetAbstractArray(i)
            for i in range(data.GetNumberOfArrays())}


def _vtk_faces(poly):
    from vtk.util.numpy_support import vtk_to_numpy

    polys = poly.GetPolys()
    offsets = vtk_to_numpy(polys.GetOffsetsArray())
    assert np.all(np.diff(offsets) == 3), "triangles only"
    return vtk_to_numpy(polys.GetConnectivityArray()).reshape(-1, 3)


def test_vtm_xml_names_blocks_and_every_piece_reads_alone(tmp_path, two_meshes):
    import xml.etree.ElementTree as ET

    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    out = write_scene(two_meshes, tmp_path / "scene.vtm", names=["left lung", "right"],
                      colors={2: (10, 200, 30)})
    root = ET.parse(out).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "vtkMultiBlockDataSet"
    sets = root.find("vtkMultiBlockDataSet").findall("DataSet")
    # the block names ParaView's pipeline browser and multiblock inspector show
    assert [(d.get("index"), d.get("name"), d.get("file")) for d in sets] == [
        ("0", "label_1_left lung", "scene/scene_1_left_lung.vtp"),
        ("1", "label_2_right", "scene/scene_2_right.vtp")]

    # VTK's own multiblock reader hands the names on as block metadata
    mbr = vtk.vtkXMLMultiBlockDataReader()
    mbr.SetFileName(str(out))
    mbr.Update()
    mb = mbr.GetOutput()
    assert mb.GetNumberOfBlocks() == 2
    assert [mb.GetMetaData(i).Get(vtk.vtkCompositeDataSet.NAME()) for i in range(2)] == \
        ["label_1_left lung", "label_2_right"]

    # each piece is a complete PolyData on its own (a user may open one organ alone)
    for d, lab, name, rgb, orig in zip(sets, (1, 2), ("left lung", "right"),
                                       (label_color(1), (10, 200, 30)), two_meshes):
        reader = vtk.vtkXMLPolyDataReader()
        reader.SetFileName(str(tmp_path / d.get("file")))
        reader.Update()
        poly = reader.GetOutput()
        assert reader.GetErrorCode() == 0
        np.testing.assert_array_equal(vtk_to_numpy(poly.GetPoints().GetData()), orig.vertices)
        np.testing.assert_array_equal(_vtk_faces(poly), orig.faces)
        cells = _vtk_arrays(poly.GetCellData())
        np.testing.assert_array_equal(vtk_to_numpy(cells["label"]), np.full(orig.n_faces, lab))
        colours = vtk_to_numpy(cells["RGB"])
        assert colours.dtype == np.uint8 and colours.shape == (orig.n_faces, 3)
        np.testing.assert_array_equal(colours, np.tile(rgb, (orig.n_faces, 1)))
        field = _vtk_arrays(poly.GetFieldData())
        assert field["name"].GetValue(0) == name
        # 3D Slicer's frame tag: a string array SPACE in the field data
        assert isinstance(field["SPACE"], vtk.vtkStringArray)
        assert field["SPACE"].GetValue(0) == "LPS"
        np.testing.assert_array_equal(vtk_to_numpy(field["color"]).ravel(), rgb)


def test_vtp_scene_reads_with_vtk_xml_reader(tmp_path, two_meshes):
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    out = write_scene(two_meshes, tmp_path / "scene.vtp", names={1: "a", 2: "b"})
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(out))
    reader.Update()
    poly = reader.GetOutput()
    a, b = two_meshes
    F = _vtk_faces(poly)
    assert len(F) == a.n_faces + b.n_faces
    lab = vtk_to_numpy(_vtk_arrays(poly.GetCellData())["label"])
    np.testing.assert_array_equal(lab, np.r_[np.ones(a.n_faces), np.full(b.n_faces, 2)])
    field = _vtk_arrays(poly.GetFieldData())
    names = field["label_names"]
    assert isinstance(names, vtk.vtkStringArray)
    assert [names.GetValue(i) for i in range(names.GetNumberOfValues())] == ["a", "b"]
    np.testing.assert_array_equal(vtk_to_numpy(field["label_values"]), [1, 2])
    np.testing.assert_array_equal(vtk_to_numpy(field["label_colors"]).reshape(-1, 3),
                                  [label_color(1), label_color(2)])
    # the faces of each label use only that label's vertices (the parts are separate)
    V = vtk_to_numpy(poly.GetPoints().GetData())
    assert set(np.unique(F[lab == 1])).isdisjoint(np.unique(F[lab == 2]))
    assert signed_volume(V, F[lab == 2]) == pytest.approx(b.volume, rel=1e-12)


@pytest.mark.parametrize("binary", [True, False])
def test_legacy_vtk_mesh_reads_with_vtk_polydata_reader(tmp_path, two_meshes, binary):
    """``.vtk`` files read with vtkPolyDataReader, VTK's legacy polydata reader."""
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    from slicerecon.io.meshes import write_mesh

    m = two_meshes[0]
    out = write_mesh(m.vertices, m.faces, tmp_path / "m.vtk", binary=binary)
    # the legacy layout VTK 9 writes (OFFSETS and CONNECTIVITY arrays): the readers of
    # VTK 9 read it, those of VTK 8 and older do not
    assert out.read_bytes().startswith(b"# vtk DataFile Version 5.1\n")
    reader = vtk.vtkPolyDataReader()
    reader.SetFileName(str(out))
    assert reader.IsFilePolyData() == 1
    reader.Update()
    poly = reader.GetOutput()
    assert reader.GetErrorCode() == 0
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPoints().GetData()), m.vertices)
    np.testing.assert_array_equal(_vtk_faces(poly), m.faces)


# ---------------------------------------------------------------- failed writes


class Boom(RuntimeError):
    pass


def test_failed_vtm_save_leaves_nothing(tmp_path, two_meshes, monkeypatch):
    import pyvista as pv

    real = pv.PolyData.save
    saved = []

    def save_then_fail(self, filename, *a, **k):
        real(self, filename, *a, **k)  # the pieces are on disk, in the temporary folder
        saved.append(filename)
        if len(saved) == 2:
            raise Boom("disk full")

    monkeypatch.setattr(pv.PolyData, "save", save_then_fail)
    with pytest.raises(Boom):
        write_scene(two_meshes, tmp_path / "scene.vtm")
    assert listing(tmp_path) == []


def test_failed_final_rename_restores_previous_scene(tmp_path, two_meshes, monkeypatch):
    import slicerecon.io.scene as scene

    out = write_scene(two_meshes, tmp_path / "scene.vtm", names=["a", "b"])
    before = {f: (tmp_path / f).read_bytes() for f in listing(tmp_path)
              if (tmp_path / f).is_file()}
    real = os.replace

    def fail_on_vtm(src, dst):
        if str(dst).endswith(".vtm"):
            raise Boom("rename failed")
        return real(src, dst)

    monkeypatch.setattr(scene.os, "replace", fail_on_vtm)
    with pytest.raises(Boom):
        write_scene(two_meshes[1:], out, names=["c"])
    after = {f: (tmp_path / f).read_bytes() for f in listing(tmp_path)
             if (tmp_path / f).is_file()}
    assert after == before


def test_failed_vtp_save_leaves_nothing(tmp_path, two_meshes, monkeypatch):
    import pyvista as pv

    real = pv.PolyData.save

    def save_then_fail(self, filename, *a, **k):
        real(self, filename, *a, **k)
        raise Boom("disk full")

    monkeypatch.setattr(pv.PolyData, "save", save_then_fail)
    with pytest.raises(Boom):
        write_scene(two_meshes, tmp_path / "scene.vtp")
    assert listing(tmp_path) == []


# ---------------------------------------------------------------- the frog


@pytest.mark.realdata
@pytest.mark.slow
def test_frog_scene_has_15_named_closed_outward_blocks(real_data, tmp_path):
    import pyvista as pv

    import json
    import subprocess
    import sys

    # in a fresh process, as the CLI runs (see test_realdata_cli._cli for the history)
    script = (
        "import json, sys\n"
        "from slicerecon.io.volume import read_volume\n"
        "from slicerecon.reconstruct import reconstruct\n"
        "from slicerecon.io.scene import write_scene\n"
        "vol = read_volume(sys.argv[1])\n"
        "meshes = [reconstruct(vol, label=l, method='mc') for l in range(1, 16)]\n"
        "names = {int(k): v for k, v in json.loads(sys.argv[3]).items()}\n"
        "write_scene(meshes, sys.argv[2], names=names)\n"
        "c = vol.voxel_counts()\n"
        "print(json.dumps({'voxels': {str(k): int(c[k]) for k in range(1, 16)},"
        " 'spacing': list(vol.spacing)}))\n")
    out = tmp_path / "frog.vtm"
    r = subprocess.run([sys.executable, "-c", script, str(real_data / "frogtissue" /
                        "frogtissue.mhd"), str(out), json.dumps(FROG_TISSUES)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    facts = json.loads(r.stdout.strip().splitlines()[-1])
    mb = pv.read(str(out))
    assert mb.n_blocks == 15
    assert mb.keys() == [f"label_{k}_{FROG_TISSUES[k]}" for k in range(1, 16)]
    for lab, key in zip(range(1, 16), mb.keys()):
        blk = mb[key]
        assert list(blk.field_data["name"]) == [FROG_TISSUES[lab]]
        assert list(blk.field_data["SPACE"]) == ["LPS"]  # a MetaImage: ITK's LPS
        assert tuple(blk.field_data["color"][0]) == label_color(lab)
        labels = np.asarray(blk.cell_data["label"])
        assert np.all(labels == lab)
        F = np.asarray(blk.faces).reshape(-1, 4)[:, 1:]
        V = np.asarray(blk.points)
        assert closed_and_oriented(F), key
        assert signed_volume(V, F) > 0, key
        # marching cubes at level 0.5 cuts the voxels' corners: the enclosed volume is just
        # below the voxel count, by less than a tenth of a (1 mm) voxel per unit area
        voxels = facts["voxels"][str(lab)] * float(np.prod(facts["spacing"]))
        area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]),
                                    axis=1).sum()
        assert 0 < voxels - signed_volume(V, F) < 0.1 * area, key


def test_a_scene_is_the_same_bytes_every_time(tmp_path, two_meshes):
    def files(d):
        return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
                if p.is_file()}

    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        write_scene(two_meshes, tmp_path / run / "s.vtm", names=["left", "right"])
        write_scene(two_meshes, tmp_path / run / "s.vtp", names=["left", "right"])
    assert files(tmp_path / "a") == files(tmp_path / "b")
    assert len(files(tmp_path / "a")) == 4
