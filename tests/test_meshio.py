"""Mesh output by extension, atomic writes, and the mesh type."""

import os

import numpy as np
import pytest

from slicerecon.errors import InputFileError, SliceReconError
from slicerecon.mesh.base import Mesh, as_mesh_arrays, signed_volume, flip_faces, merge_meshes
from slicerecon.io.meshes import MESH_FORMATS, read_mesh, write_mesh
from slicerecon.surface.volumetric import marching_cubes_mesh


@pytest.fixture(scope="module")
def blob():
    z, y, x = np.mgrid[:16, :20, :24]
    m = ((x - 12) / 8.0) ** 2 + ((y - 10) / 6.0) ** 2 + ((z - 8) / 5.0) ** 2 <= 1
    V, F = marching_cubes_mesh(m, (1.5, 0.5, 0.25))
    return V + np.array([-100.25, 30.5, 7.0]), F


@pytest.mark.parametrize("ext", sorted(MESH_FORMATS))
def test_round_trip_every_format(tmp_path, blob, ext):
    V, F = blob
    p = write_mesh(V, F, tmp_path / f"m{ext}")
    V2, F2 = read_mesh(p)
    assert F2.shape == F.shape
    # same geometry: STL stores float32, the others float64 (or ASCII with full precision)
    tol = 1e-4 if ext == ".stl" else 1e-9
    assert abs(signed_volume(V2, F2) - signed_volume(V, F)) <= tol * abs(signed_volume(V, F))
    np.testing.assert_allclose(np.sort(V2, axis=0), np.sort(V, axis=0), atol=tol * 100)
    assert os.listdir(tmp_path) == [f"m{ext}"], "no temporary file is left behind"


def test_vtp_carries_cell_data(tmp_path, blob):
    import pyvista as pv

    V, F = blob
    lab = np.arange(len(F)) % 3
    write_mesh(V, F, tmp_path / "m.vtp", cell_data={"label": lab})
    poly = pv.read(tmp_path / "m.vtp")
    np.testing.assert_array_equal(np.asarray(poly.cell_data["label"]), lab)


def test_failed_write_leaves_nothing(tmp_path, blob, monkeypatch):
    import trimesh

    V, F = blob
    target = tmp_path / "m.ply"
    target.write_bytes(b"old content")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(trimesh.Trimesh, "export", boom)
    with pytest.raises(RuntimeError):
        write_mesh(V, F, target)
    assert target.read_bytes() == b"old content", "the old file is untouched"
    assert sorted(os.listdir(tmp_path)) == ["m.ply"], "the temporary file is removed"


@pytest.mark.parametrize("name", ["m.xyz", "m"])
def test_unknown_extension(tmp_path, blob, name):
    with pytest.raises(InputFileError, match="unknown mesh format"):
        write_mesh(*blob, tmp_path / name)


def test_missing_directory(tmp_path, blob):
    with pytest.raises(InputFileError, match="does not exist"):
        write_mesh(*blob, tmp_path / "nope" / "m.ply")


def test_check_output_path(tmp_path, monkeypatch):
    from slicerecon.io.meshes import check_output_path

    monkeypatch.chdir(tmp_path)
    assert check_output_path("bare.PNG", suffixes=(".png",)) == tmp_path.joinpath("bare.PNG") \
        .relative_to(tmp_path)  # a bare name is in the working directory
    with pytest.raises(InputFileError, match=r"^x.jpg: unknown picture format '.jpg'; "
                                             r"use one of .png, .svg$"):
        check_output_path("x.jpg", suffixes=(".png", ".svg"), what="picture")
    with pytest.raises(InputFileError, match=r"^x: unknown output format '\(no extension\)'"):
        check_output_path("x", suffixes=(".png",))
    with pytest.raises(InputFileError, match=r"^gone/x.png: directory gone does not exist$"):
        check_output_path("gone/x.png")


def test_polydata_round_trip(blob):
    """``polydata`` and ``polydata_arrays`` are inverse: same points, faces, order, winding."""
    from slicerecon.mesh.base import polydata, polydata_arrays

    V, F = blob
    poly = polydata(V, F.astype(np.int32))
    assert poly.n_points == len(V) and poly.n_cells == len(F) and poly.is_all_triangles
    V2, F2 = polydata_arrays(poly)
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)
    # the winding survives: VTK's outward normals agree with the signed volume's sign
    assert poly.volume == pytest.approx(signed_volume(V, F), rel=1e-9)


def test_read_mesh_errors(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_mesh(tmp_path / "absent.ply")
    bad = tmp_path / "bad.ply"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(InputFileError, match="bad.ply"):
        read_mesh(bad)


@pytest.mark.parametrize("V,F,match", [
    (np.zeros((4, 2)), np.zeros((1, 3), int), r"vertices must be \(n, 3\)"),
    (np.zeros((4, 3)), np.zeros((1, 4), int), r"faces must be \(m, 3\)"),
    (np.zeros((4, 3)), np.array([[0, 1, 4]]), "outside"),
    (np.zeros((4, 3)), np.array([[0.0, 1.0, 2.0]]), "integers"),
    (np.full((4, 3), np.nan), np.array([[0, 1, 2]]), "NaN"),
])
def test_mesh_validation(V, F, match):
    with pytest.raises(SliceReconError, match=match):
        as_mesh_arrays(V, F)


def test_signed_volume_and_flip():
    # unit cube from a voxel: volume exactly 1 after marching cubes? no: use a tetrahedron
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 3, 0], [0, 0, 4]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    assert signed_volume(V, F) == pytest.approx(4.0, rel=1e-12)  # 2*3*4/6
    assert signed_volume(V, flip_faces(F)) == pytest.approx(-4.0, rel=1e-12)
    V2, F2 = merge_meshes([(V, F), (V + 10, F)])
    assert signed_volume(V2, F2) == pytest.approx(8.0, rel=1e-12)
    assert Mesh(V, F).volume == pytest.approx(4.0)


@pytest.mark.parametrize("ext", [".ply", ".stl", ".obj", ".vtp", ".vtk"])
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_take_the_users_umask(tmp_path, ext, umask):
    """A mesh file gets the mode any new file gets (0o666 less the umask), not the private
    0o600 of the temporary file it was written to (every mesh used to be 0o600: others in
    the user's group could not open it)."""
    import os
    import stat

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    old = os.umask(umask)
    try:
        out = write_mesh(V, F, tmp_path / f"m{ext}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask


# ---------------------------------------------------------------- the frame tag 3D Slicer reads
# 3D Slicer's model storage node looks for SPACE=LPS / SPACE=RAS in the header of a legacy
# .vtk, the header of an .stl, the comments of a .ply and of an .obj (the VTK readers'
# GetHeader / GetComments / GetComment), and in a field-data string array SPACE of a .vtp.
# These tests read the files with those VTK readers, with pyvista, and as bytes.


def _vtk_tag_text(path, ext):
    """What Slicer's reader hands to its SPACE= search: the same VTK calls it makes."""
    import vtk

    if ext == ".vtk":
        r = vtk.vtkPolyDataReader()
    elif ext == ".stl":
        r = vtk.vtkSTLReader()
    elif ext == ".ply":
        r = vtk.vtkPLYReader()
    elif ext == ".obj":
        r = vtk.vtkOBJReader()
    else:
        r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(str(path))
    r.Update()
    assert r.GetOutput().GetNumberOfCells() > 0
    if ext in (".vtk", ".stl"):
        return r.GetHeader() or ""
    if ext == ".ply":
        c = r.GetComments()
        return "\n".join(c.GetValue(i) for i in range(c.GetNumberOfValues()))
    if ext == ".obj":
        return r.GetComment() or ""
    fd = r.GetOutput().GetFieldData()
    arr = fd.GetAbstractArray("SPACE")
    if arr is None:
        return ""
    assert isinstance(arr, vtk.vtkStringArray)
    return "SPACE=" + arr.GetValue(0)


def _header_bytes(path, ext) -> bytes:
    """The header of the file as bytes, parsed by hand (no VTK, no trimesh)."""
    data = path.read_bytes()
    if ext == ".vtk":
        return data.split(b"\n")[1]  # the legacy format's second line is its header
    if ext == ".stl":
        return data[:80] if not data.startswith(b"solid") else data.split(b"\n")[0]
    if ext == ".ply":
        return data[:data.index(b"end_header")]
    if ext == ".obj":
        return data.split(b"\n")[0]
    return data[:data.index(b"<AppendedData")] if b"<AppendedData" in data else data


@pytest.mark.parametrize("binary", [True, False])
@pytest.mark.parametrize("ext", sorted(MESH_FORMATS))
@pytest.mark.parametrize("space", ["LPS", "RAS"])
def test_every_format_carries_the_frame_tag(tmp_path, blob, ext, space, binary):
    import pyvista as pv

    from slicerecon.io.meshes import file_space

    V, F = blob
    p = write_mesh(V, F, tmp_path / f"m{ext}", space=space, binary=binary)
    assert file_space(p) == space
    # Slicer's own test: the substring SPACE=<frame> in what the VTK reader returns
    text = _vtk_tag_text(p, ext)
    assert f"SPACE={space}" in text and f"SPACE={'RAS' if space == 'LPS' else 'LPS'}" \
        not in text
    head = _header_bytes(p, ext)
    if ext == ".vtp":  # a string array named SPACE in the field data, read by pyvista too
        assert list(pv.read(p).field_data["SPACE"]) == [space]
        assert b'Name="SPACE"' in head
    else:
        assert f"SPACE={space}".encode() in head
        assert head.count(b"SPACE=") == 1
    if ext == ".ply":
        assert f"\ncomment SPACE={space}\n".encode() in head
    if ext == ".obj":
        assert head == f"# slicerecon output. SPACE={space}".encode()
    if ext == ".stl" and binary:
        assert head == f"slicerecon output. SPACE={space}".encode().ljust(80, b"\0")
    # the tag changes nothing else: the same mesh reads back
    V2, F2 = read_mesh(p)
    assert F2.shape == F.shape
    assert abs(signed_volume(V2, F2) - signed_volume(V, F)) <= 1e-4 * signed_volume(V, F)


@pytest.mark.parametrize("ext", sorted(MESH_FORMATS))
def test_no_frame_no_tag_and_the_same_bytes_every_run(tmp_path, blob, ext):
    from slicerecon.io.meshes import file_space

    V, F = blob
    a = write_mesh(V, F, tmp_path / f"a{ext}")
    assert file_space(a) is None
    assert b"SPACE" not in a.read_bytes()[:4096] and "SPACE" not in _vtk_tag_text(a, ext)
    for space in (None, "LPS"):
        one = write_mesh(V, F, tmp_path / f"one{ext}", space=space).read_bytes()
        two = write_mesh(V, F, tmp_path / f"two{ext}", space=space).read_bytes()
        assert one == two, "byte-identical run to run"
    with pytest.raises(SliceReconError, match="space must be one of LPS, RAS or None"):
        write_mesh(V, F, tmp_path / f"x{ext}", space="ras")
    assert not (tmp_path / f"x{ext}").exists()


def _mesh_files(run_dir, src, extra=()):
    """``slicerecon SRC -o out.<ext>`` for every format (marching cubes: quick)."""
    from slicerecon.cli import main

    out = {}
    for ext in sorted(MESH_FORMATS):
        p = run_dir / f"out{ext}"
        assert main([str(src), "-o", str(p), "--method", "mc", "-q", *extra]) == 0
        out[ext] = p
    return out


def test_cli_tags_what_the_input_states(tmp_path):
    """A NRRD (ITK's LPS) gives LPS files, with --ras RAS files; a TIFF, which has no
    patient frame, gives files that name no frame at all."""
    from slicerecon.data.stacks import write_stack
    from slicerecon.io.meshes import file_space

    z, y, x = np.mgrid[:9, :20, :20]
    lab = (((x - 10) ** 2 + (y - 10) ** 2 + (3 * (z - 4)) ** 2) < 49).astype(np.uint8)
    nrrd = write_stack(tmp_path / "ball.nrrd", lab, (3.0, 1.0, 1.0), origin=(5.0, -7.0, 2.0))
    tif = write_stack(tmp_path / "ball.tif", lab, (3.0, 1.0, 1.0))
    for src, extra, want in ((nrrd, (), "LPS"), (nrrd, ("--ras",), "RAS"), (tif, (), None)):
        d = tmp_path / f"{src.suffix[1:]}{'_'.join(extra)}"
        d.mkdir()
        for ext, p in _mesh_files(d, src, extra).items():
            assert file_space(p) == want, (src.name, extra, ext)
            if want is None:
                assert b"LPS" not in p.read_bytes()[:4096] and "LPS" not in _vtk_tag_text(p, ext)
    # the RAS file is the LPS one with x and y negated
    lps, _ = read_mesh(tmp_path / "nrrd" / "out.vtp")
    ras, _ = read_mesh(tmp_path / "nrrd--ras" / "out.vtp")
    np.testing.assert_array_equal(ras, lps * [-1, -1, 1])
