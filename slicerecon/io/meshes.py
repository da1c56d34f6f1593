"""Mesh output (and input) by file extension, written atomically.

Supported: ``.ply``, ``.stl``, ``.obj`` (through trimesh) and ``.vtp``, ``.vtk`` (VTK XML
PolyData and legacy VTK, through VTK) for ParaView and 3D Slicer.

Each file can say which physical frame its coordinates are in, as 3D Slicer writes and
reads it (its model storage node): ``SPACE=LPS`` (or ``SPACE=RAS``) in the header line of a
legacy ``.vtk``, in the 80-byte header (binary) or ``solid`` line (ASCII) of an ``.stl``,
in a ``comment`` line of a ``.ply`` and a ``#`` comment at the top of an ``.obj``; a
``.vtp`` carries a field-data string array ``SPACE`` holding ``LPS``.  Slicer loads a
model in the frame its file states and, where none is stated, as LPS with a warning.
:func:`file_space` reads the tag back.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import InputFileError, SliceReconError
from ..mesh.base import as_mesh_arrays, polydata, polydata_arrays
from ..mesh.checks import written_vertices

__all__ = ["MESH_FORMATS", "write_mesh", "read_mesh", "atomic_path", "check_output_path",
           "check_mesh_path", "label_output_path", "file_space", "HEADER"]

#: Extensions write_mesh understands, with the library that writes them.
MESH_FORMATS = {".ply": "trimesh", ".stl": "trimesh", ".obj": "trimesh",
                ".vtp": "pyvista", ".vtk": "pyvista"}


#: The header text slicerecon writes into mesh files (``.vtk`` header line, ``.stl``
#: header, ``.obj`` comment), followed by the frame tag where the frame is known.
HEADER = "slicerecon output."

#: Frames a mesh file can be tagged with (3D Slicer's ``SPACE=`` values).
_SPACES = ("LPS", "RAS")


def _ext(path) -> str:
    return Path(path).suffix.lower()


def check_output_path(path, *, suffixes=None, what: str = "output") -> Path:
    """Check an output file's extension (when ``suffixes`` is given) and directory; return it.

    Parameters
    ----------
    path : str or Path
        The file to be written.
    suffixes : sequence of str, optional
        Extensions allowed (lower case, with the dot), compared case-insensitively.
    what : str
        What the file is, for the message (``"mesh"``, ``"scene"``, ...).

    Raises
    ------
    InputFileError
        Naming the path: an extension not among ``suffixes`` (listing them), or a
        directory that does not exist.

    Examples
    --------
    >>> check_output_path("surface.PLY", suffixes=(".ply",)).name
    'surface.PLY'
    """
    p = Path(path)
    if suffixes is not None and _ext(p) not in suffixes:
        raise InputFileError(f"{p}: unknown {what} format {p.suffix or '(no extension)'!r}; "
                             f"use one of {', '.join(suffixes)}")
    if not p.parent.is_dir():  # Path("x").parent is Path("."), never empty
        raise InputFileError(f"{p}: directory {p.parent} does not exist")
    return p


def check_mesh_path(path) -> Path:
    """Check that ``path`` has a mesh extension and a directory that exists; return it.

    Raises
    ------
    InputFileError
        Naming the path and the supported extensions, or the missing directory.
    """
    return check_output_path(path, suffixes=tuple(MESH_FORMATS), what="mesh")


def label_output_path(output, label: int, name: str | None = None) -> Path:
    """File name for one label of ``--all-labels``: ``surface.ply`` -> ``surface_6_heart.ply``.

    The label number comes first, then the label's name where the input carries one
    (characters other than letters, digits, ``-`` and ``_`` become ``_``).

    >>> label_output_path("out/surface.ply", 6, "heart").as_posix()
    'out/surface_6_heart.ply'
    >>> label_output_path("surface.vtp", 12).as_posix()
    'surface_12.vtp'
    """
    p = Path(output)
    tag = f"{label}"
    if name:
        safe = "".join(c if (c.isalnum() or c in "-_") else "_" for c in name).strip("_")
        if safe:
            tag += f"_{safe}"
    return p.with_name(f"{p.stem}_{tag}{p.suffix}")


def new_file_mode() -> int:
    """The mode a new file gets from ``open``: ``0o666`` less the process's umask.

    A temporary file (``mkstemp``) is private (``0o600``), and a rename keeps its mode, so
    a file written through one is given this mode before it takes its final name.

    >>> import os
    >>> old = os.umask(0o022)
    >>> oct(new_file_mode())
    '0o644'
    >>> _ = os.umask(old)
    """
    return 0o666 & ~_umask()


def _umask() -> int:
    """The process's umask: read from ``/proc`` where the kernel shows it (Linux), since
    setting and restoring it would, for an instant, give other threads' new files none."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path`` (same extension); rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left as it was.  The
    file takes the mode any new file would (:func:`new_file_mode`: the user's umask), not
    the temporary file's private one.
    """
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=f".partial{p.suffix}",
                               dir=p.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _check_space(space):
    if space is not None and space not in _SPACES:
        raise SliceReconError(f"space must be one of {', '.join(_SPACES)} or None; "
                              f"got {space!r}")


def _header(space) -> str:
    return HEADER if space is None else f"{HEADER} SPACE={space}"


def _tag_trimesh_export(data, ext: str, space, binary: bool):
    """Put the frame tag into what trimesh exported: an STL header, a PLY comment, an OBJ
    comment (the places 3D Slicer looks for it)."""
    if ext == ".stl":
        if binary:  # the 80-byte header, padded with zeros
            return _header(space).encode("ascii").ljust(80, b"\0") + data[80:]
        first, rest = data.split("\n", 1)
        return f"solid {_header(space)}\n{rest}" if first.startswith("solid") else data
    if space is None:
        return data
    if ext == ".ply":  # a comment line right after the format line
        cut = data.index(b"\n", data.index(b"format")) + 1
        return data[:cut] + f"comment SPACE={space}\n".encode("ascii") + data[cut:]
    return f"# {_header(space)}\n{data}"  # .obj: the first comment of the file


def write_mesh(vertices, faces, path, *, space=None, cell_data=None, point_data=None,
               binary: bool = True) -> Path:
    """Write a triangle mesh; the format follows the extension of ``path``.

    Parameters
    ----------
    vertices : (n, 3) float
        Positions in mm.
    faces : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    path : str or Path
        Output file: ``.ply``, ``.stl``, ``.obj``, ``.vtp`` or ``.vtk``.
    space : {"LPS", "RAS"} or None
        The physical frame of ``vertices``, written into the file as 3D Slicer reads it
        (see the module docstring); None (a TIFF's stack, which has no patient frame)
        writes no tag.
    cell_data, point_data : dict of str -> array, optional
        Arrays attached to faces / vertices (written to ``.vtp``/``.vtk`` and, for
        integer or float arrays of faces, to ``.ply`` as face properties by trimesh).
    binary : bool
        Binary encoding where the format has one.

    Returns
    -------
    Path
        The written path.

    Raises
    ------
    InputFileError
        An unknown extension or a missing directory.
    SliceReconError
        A ``space`` other than ``"LPS"``, ``"RAS"`` or None.

    Notes
    -----
    The mesh is written to a temporary file in the same directory and renamed onto ``path``
    at the end, so a failed write never leaves a half-written file.  Coordinates are written
    as given (slicerecon passes physical millimetres), rounded to float32 in every format
    (:func:`slicerecon.mesh.checks.written_vertices`: PLY and STL hold float32; VTP and
    VTK are written with those values, OBJ with them to 17 digits), so that every file
    holds the values the contract check tested.  The same mesh gives the same bytes on
    every run.

    Examples
    --------
    >>> import tempfile, os
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> d = tempfile.mkdtemp()
    >>> out = write_mesh(V, F, os.path.join(d, "t.stl"), space="LPS")
    >>> out.name, file_space(out)
    ('t.stl', 'LPS')
    """
    V, F = as_mesh_arrays(vertices, faces)
    _check_space(space)
    p = check_mesh_path(path)
    ext = _ext(p)
    V = written_vertices(V)  # as PLY and STL hold them; the other formats the same values
    with atomic_path(p) as tmp:
        if MESH_FORMATS[ext] == "trimesh":
            import trimesh

            mesh = trimesh.Trimesh(V, F, process=False, validate=False)
            if ext == ".ply" and cell_data:
                for k, v in cell_data.items():
                    mesh.face_attributes[k] = np.asarray(v)
            if ext == ".stl":
                data = mesh.export(file_type="stl" if binary else "stl_ascii")
            elif ext == ".ply":
                data = mesh.export(file_type="ply", encoding="binary" if binary else "ascii")
            else:
                data = _obj_text(V, F)
            data = _tag_trimesh_export(data, ext, space, binary)
            mode = "wb" if isinstance(data, bytes) else "w"
            with open(tmp, mode) as fh:
                fh.write(data)
        else:
            poly = polydata(V, F)
            for k, v in (cell_data or {}).items():
                poly.cell_data[k] = np.asarray(v)
            for k, v in (point_data or {}).items():
                poly.point_data[k] = np.asarray(v)
            _write_vtk(poly, tmp, ext, space, binary)
    return p


def _write_vtk(poly, path, ext: str, space, binary: bool) -> None:
    """A ``.vtp`` (the frame as field data ``SPACE``) or a legacy ``.vtk`` (in its header)."""
    if ext == ".vtp":
        if space is not None:
            poly.field_data["SPACE"] = [space]
        poly.save(str(path), binary=binary)
        return
    from vtkmodules.vtkIOLegacy import vtkPolyDataWriter

    writer = vtkPolyDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(poly)
    writer.SetHeader(_header(space))
    if binary:
        writer.SetFileTypeToBinary()
    else:
        writer.SetFileTypeToASCII()
    if writer.Write() != 1:
        raise OSError(f"{path}: VTK could not write the file")


def file_space(path) -> str | None:
    """The frame a mesh file states, as 3D Slicer reads it: ``"LPS"``, ``"RAS"`` or None.

    The legacy ``.vtk`` header line, the ``.stl`` header, the ``.ply`` comments and the
    ``.obj`` comments at the top of the file are searched for ``SPACE=LPS`` or
    ``SPACE=RAS``; a ``.vtp``'s field-data array ``SPACE`` is read.

    Raises
    ------
    InputFileError
        A missing file or an extension that is not a mesh format.
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{p}: no such file")
    ext = _ext(p)
    if ext not in MESH_FORMATS:
        raise InputFileError(f"{p}: unknown mesh format {p.suffix or '(no extension)'!r}")
    if ext == ".vtp":
        import pyvista as pv

        poly = pv.read(str(p))
        if "SPACE" not in poly.field_data:
            return None
        text = " ".join(str(v) for v in np.atleast_1d(poly.field_data["SPACE"]))
        return next((s for s in _SPACES if s in text), None)
    with open(p, "rb") as fh:
        head = fh.read(1 << 16)
    if ext == ".vtk":
        lines = head.split(b"\n", 2)
        text = lines[1] if len(lines) > 1 else b""
    elif ext == ".stl":
        text = head[:80] if not head.startswith(b"solid") else head.split(b"\n", 1)[0]
    elif ext == ".ply":
        end = head.find(b"end_header")
        text = b"\n".join(line for line in head[:end].split(b"\n")
                          if line.startswith(b"comment"))
    else:  # .obj: the comment lines before the first data line
        top = []
        for line in head.split(b"\n"):
            if not line.startswith(b"#"):
                break
            top.append(line)
        text = b"\n".join(top)
    return next((s for s in _SPACES if f"SPACE={s}".encode() in text), None)


def _obj_text(V: np.ndarray, F: np.ndarray) -> str:
    """A Wavefront OBJ of the mesh: ``v`` lines with 17 significant digits (every value
    reads back as itself) and 1-based ``f`` lines."""
    import io

    out = io.StringIO()
    np.savetxt(out, V, fmt="v %.17g %.17g %.17g")
    np.savetxt(out, np.asarray(F, dtype=np.int64) + 1, fmt="f %d %d %d")
    return out.getvalue()


def read_mesh(path):
    """Read a triangle mesh; returns ``(V, F)`` as float ``(n, 3)`` and int ``(m, 3)``.

    Any format trimesh reads (``.ply``, ``.stl``, ``.obj``, ``.off``) or pyvista reads
    (``.vtp``, ``.vtk``).  STL files are welded (their vertices are stored per face).
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{p}: no such file or directory")
    try:
        if _ext(p) in (".vtp", ".vtk"):
            import pyvista as pv

            V, F = polydata_arrays(pv.read(str(p)).extract_surface(algorithm=None)
                                   .triangulate())
        else:
            import trimesh

            m = trimesh.load(str(p), force="mesh", process=_ext(p) == ".stl")
            V, F = np.asarray(m.vertices, dtype=float), np.asarray(m.faces)
    except SliceReconError:
        raise
    except Exception as exc:  # the libraries raise many types for a corrupt file
        raise InputFileError(f"{p}: not a readable mesh ({type(exc).__name__})") from None
    if len(F) == 0:
        raise InputFileError(f"{p}: holds no triangles")
    return as_mesh_arrays(V, F, name=str(p))
