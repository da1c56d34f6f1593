"""Labelled scenes: several label surfaces in one file, named and coloured.

A scene is what ``--all-labels`` makes of a label map: one closed surface per label.  It is
written either as a VTK multiblock (``.vtm``, one block per label, named by its label and
name) or as one VTK XML PolyData (``.vtp``) whose cells carry their label and colour, so
that ParaView and 3D Slicer open it with the organs named and coloured.

Coordinates are millimetres in the input's physical frame.  For the medical formats
slicerecon reads (NIfTI, NRRD, MetaImage and DICOM, all through ITK or pydicom) that frame
is **LPS**: +x towards the patient's left, +y posterior, +z superior, as ITK and DICOM
define it, and the scene says so (field-data array ``SPACE``, 3D Slicer's convention).  A
TIFF, PNG or ``.npy`` stack has no patient frame; its scene states none.  ``ras=True``
writes **RAS** instead of LPS (x and y negated) for tools that want it.

Colours: the input's own where it has them (a Slicer segmentation's segment colours, a
DICOM SEG's Recommended Display CIELab values, an RTSTRUCT's ROI Display Colours), else
:func:`label_color`, a table of distinct colours.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import re
import shutil
import tempfile
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, SliceReconError
from ..mesh.base import Mesh, as_mesh_arrays
from ..mesh.checks import written_vertices

__all__ = ["SCENE_FORMATS", "PALETTE", "palette", "label_color", "check_scene_path",
           "scene_space", "block_name", "write_scene", "read_scene", "colors_from_file", "read_names_file", "scene_parts"]

#: Extensions :func:`write_scene` writes.
SCENE_FORMATS = (".vtm", ".vtp")

#: The ten colours the label colours start with, ``(10, 3)`` uint8 RGB: matplotlib's
#: ``tab10`` (the Vega ``category10`` scheme), so labels 1..10 look as in most plots.
PALETTE = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
], dtype=np.uint8)
PALETTE.setflags(write=False)

#: How many colours :func:`palette` makes before the label colours repeat.
PALETTE_SIZE = 256

#: Lightness (CIELAB L*) of the colours :func:`palette` adds: dark enough to stand out on a
#: white background, light enough to show shading.
_LIGHTNESS = (30.0, 80.0)

#: Largest chroma (CIELAB C*) of the colours :func:`palette` adds: no neon primaries, which
#: the farthest-point rule would pick first and which drown the shading of a large surface.
_CHROMA = 70.0

#: LPS -> RAS: negate x and y.  A rotation by 180 degrees about z (determinant +1), so the
#: face winding, and with it the outward orientation, stays as it is.
_LPS_TO_RAS = np.array([-1.0, -1.0, 1.0])


@functools.lru_cache(maxsize=1)
def palette() -> np.ndarray:
    """The label colour table, ``(PALETTE_SIZE, 3)`` uint8 RGB, read-only.

    :data:`PALETTE` (``tab10``) first; then, one at a time, the colour farthest (CIELAB
    distance) from every colour chosen so far and from the white background, among the
    colours of a 24-level RGB grid with lightness in ``_LIGHTNESS`` and chroma at most
    ``_CHROMA``: the greedy farthest-point construction of Glasbey et al. (2007, "Colour
    displays for categorical images").  Deterministic; any first ``n`` are as far apart as
    the method makes them (CIELAB distance: the first 30 at least 27.3 apart, nearly
    ``tab10``'s closest pair, 27.7; the first 40 at least 25; all 256 distinct).

    >>> palette().shape, palette()[0].tolist()
    ((256, 3), [31, 119, 180])
    """
    from skimage.color import rgb2lab

    grid = np.linspace(0.0, 1.0, 24)
    rgb = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1).reshape(-1, 3)
    lab = rgb2lab(rgb[None])[0]
    keep = ((lab[:, 0] >= _LIGHTNESS[0]) & (lab[:, 0] <= _LIGHTNESS[1])
            & (np.hypot(lab[:, 1], lab[:, 2]) <= _CHROMA))
    rgb, lab = rgb[keep], lab[keep]
    seeds = rgb2lab(np.vstack([PALETTE / 255.0, np.ones((1, 3))])[None])[0]
    dist = ((lab[:, None, :] - seeds[None]) ** 2).sum(axis=-1).min(axis=1)
    chosen = [np.asarray(PALETTE, dtype=float) / 255.0]
    for _ in range(PALETTE_SIZE - len(PALETTE)):
        i = int(np.argmax(dist))
        chosen.append(rgb[i:i + 1])
        dist = np.minimum(dist, ((lab - lab[i]) ** 2).sum(axis=-1))
    table = np.round(np.vstack(chosen) * 255).astype(np.uint8)
    table.setflags(write=False)
    return table


def label_color(label: int) -> tuple[int, int, int]:
    """The colour of a label, ``(r, g, b)`` 0-255: ``palette()[(label - 1) % PALETTE_SIZE]``.

    Labels 1 to 256 get 256 distinct colours, the first ten those of ``tab10``.

    >>> label_color(1), label_color(257)
    ((31, 119, 180), (31, 119, 180))
    """
    table = palette()
    return tuple(int(v) for v in table[(int(label) - 1) % len(table)])


# ---------------------------------------------------------------- inputs


def _as_rgb(value, what: str) -> tuple[int, int, int]:
    """An RGB triple: integers are 0-255, floats are 0-1."""
    arr = np.asarray(value)
    if arr.shape != (3,):
        raise SliceReconError(f"{what} must be 3 values (r, g, b); got shape {arr.shape}")
    if np.issubdtype(arr.dtype, np.integer):
        if arr.min() < 0 or arr.max() > 255:
            raise SliceReconError(f"{what}: integer colours are 0-255; got {tuple(arr.tolist())}")
        return tuple(int(v) for v in arr)
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() > 1:
            raise SliceReconError(f"{what}: float colours are 0-1; got {tuple(arr.tolist())}")
        return tuple(int(v) for v in np.round(arr * 255))
    raise SliceReconError(f"{what} must be numbers; got dtype {arr.dtype}")


def _per_label(option, labels, what: str) -> dict:
    """``option`` (None, a dict label -> value, or a sequence aligned with the meshes) as a dict."""
    if option is None:
        return {}
    if isinstance(option, dict):
        return {int(k): v for k, v in option.items()}
    seq = list(option)
    if len(seq) != len(labels):
        raise SliceReconError(f"{what} must be a dict label -> value or one value per mesh "
                              f"({len(labels)}); got {len(seq)}")
    return dict(zip(labels, seq))


def scene_parts(meshes, *, names=None, colors=None) -> list[dict]:
    """Resolve label, name and colour of each mesh of a scene.

    Parameters
    ----------
    meshes : sequence of Mesh or (V, F)
        One surface per label.  A :class:`~slicerecon.mesh.base.Mesh` gives its label as
        ``info["label"]`` (else its position + 1), its name as ``info["label_name"]`` and
        may give a colour as ``info["color"]``; a ``(V, F)`` pair is labelled by position.
    names : dict of int -> str or sequence of str, optional
        Label names; they override the meshes' own.  Labels with no name are called
        ``label_<L>``.
    colors : dict of int -> RGB or sequence of RGB, optional
        Colours, integers 0-255 or floats 0-1; they override ``info["color"]``, which
        overrides :func:`label_color`.

    Returns
    -------
    list of dict
        ``{"label", "name", "color", "vertices", "faces"}`` per mesh, in order; ``color`` is
        an ``(r, g, b)`` tuple of int 0-255.

    Raises
    ------
    SliceReconError
        No meshes, a mesh that is not ``(n, 3)``/``(m, 3)``, two meshes with one label, a
        name or colour list of the wrong length, a colour out of range.
    """
    if isinstance(meshes, Mesh):
        meshes = [meshes]
    meshes = list(meshes)
    if not meshes:
        raise SliceReconError("meshes must hold at least one surface; got none")
    raw = []
    for i, m in enumerate(meshes):
        if isinstance(m, Mesh):
            info = m.info or {}
            V, F = as_mesh_arrays(m.vertices, m.faces, name=f"meshes[{i}]")
            raw.append((int(info.get("label", i + 1)), info.get("label_name"),
                        info.get("color"), V, F))
        else:
            try:
                V, F = m
            except (TypeError, ValueError):
                raise SliceReconError(f"meshes[{i}] must be a Mesh or a (V, F) pair; "
                                      f"got {type(m).__name__}") from None
            V, F = as_mesh_arrays(V, F, name=f"meshes[{i}]")
            raw.append((i + 1, None, None, V, F))
    labels = [r[0] for r in raw]
    dup = sorted({l for l in labels if labels.count(l) > 1})
    if dup:
        raise SliceReconError(f"meshes: label(s) {', '.join(map(str, dup))} appear more than "
                              "once; a scene holds one surface per label")
    name_of = _per_label(names, labels, "names")
    color_of = _per_label(colors, labels, "colors")
    parts = []
    for lab, own_name, own_color, V, F in raw:
        name = name_of.get(lab, own_name)
        name = str(name) if name not in (None, "") else f"label_{lab}"
        if lab in color_of:
            rgb = _as_rgb(color_of[lab], f"colors[{lab}]")
        elif own_color is not None:
            rgb = _as_rgb(own_color, f"label {lab} info['color']")
        else:
            rgb = label_color(lab)
        # as every mesh file holds them (the values the contract check tested)
        parts.append({"label": lab, "name": name, "color": rgb,
                      "vertices": written_vertices(V), "faces": F})
    return parts


def check_scene_path(path) -> Path:
    """Check that ``path`` ends in ``.vtm`` or ``.vtp`` and its directory exists; return it.

    Raises
    ------
    InputFileError
        Another extension, or a missing directory (:func:`slicerecon.io.meshes.check_output_path`).
    """
    from .meshes import check_output_path

    return check_output_path(path, suffixes=SCENE_FORMATS, what="scene")


# ---------------------------------------------------------------- writing


def scene_space(meshes, space=None):
    """The frame a scene's meshes are in: ``space`` when given, else the one their
    ``info["space"]`` all state, else None (no stated frame).

    Raises
    ------
    SliceReconError
        ``space`` not ``"LPS"``, ``"RAS"`` or None, or meshes that state different frames.

    >>> scene_space([Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), {"space": "LPS"})])
    'LPS'
    """
    if space is not None:
        if space not in ("LPS", "RAS"):
            raise SliceReconError(f"space must be 'LPS', 'RAS' or None; got {space!r}")
        return space
    if isinstance(meshes, Mesh):
        meshes = [meshes]
    stated = {(m.info or {}).get("space") for m in meshes if isinstance(m, Mesh)}
    stated.discard(None)
    if len(stated) > 1:
        raise SliceReconError(f"meshes state different frames ({', '.join(sorted(stated))}); "
                              "a scene is in one frame")
    return stated.pop() if stated else None


def write_scene(meshes, path, *, names=None, colors=None, ras: bool = False,
                space=None) -> Path:
    """Write one surface per label as a named, coloured scene (``.vtm`` or ``.vtp``).

    Parameters
    ----------
    meshes : sequence of Mesh or (V, F)
        ``V`` ``(n, 3)`` float mm in the input's physical frame (LPS for medical images),
        ``F`` ``(m, 3)`` int counter-clockwise seen from outside; one mesh per label, as
        :func:`slicerecon.reconstruct.reconstruct` returns them (see :func:`scene_parts`
        for how labels, names and colours are found).
    path : str or Path
        ``.vtm``: a VTK multiblock, one block per label named ``label_<L>`` or
        ``label_<L>_<name>``, each a PolyData with cell array ``label`` (int32), cell array
        ``RGB`` (uint8, 3 components) and field arrays ``label`` (int32), ``name``
        (string) and ``color`` (uint8 ``(1, 3)``); the blocks are written as
        ``<stem>/<stem>_<L>[_<name>].vtp`` beside the ``.vtm``.
        ``.vtp``: one PolyData of all labels (vertices not shared between labels) with cell
        arrays ``label`` (int32) and ``RGB`` (uint8, 3 components) and field arrays
        ``label_values`` (int32 ``(L,)``), ``label_names`` (string ``(L,)``) and
        ``label_colors`` (uint8 ``(L, 3)``).
        Where the frame is known, every PolyData carries the field-data string array
        ``SPACE`` (``"LPS"`` or ``"RAS"``), which 3D Slicer reads.
    names : dict of int -> str or sequence of str, optional
        Label names, overriding the meshes' own (``info["label_name"]``).
    colors : dict of int -> RGB or sequence of RGB, optional
        Colours (integers 0-255 or floats 0-1), overriding the meshes' ``info["color"]`` and
        :func:`label_color`.
    ras : bool
        Write RAS coordinates (``x, y -> -x, -y``) instead of the input's LPS.
    space : {"LPS", "RAS"}, optional
        The frame of the meshes' vertices; by default the one their ``info["space"]``
        states (:func:`scene_space`), and none for meshes that state none (a TIFF's).

    Returns
    -------
    Path
        The written ``.vtm`` or ``.vtp``.

    Raises
    ------
    InputFileError
        An extension other than ``.vtm``/``.vtp``, a missing directory, or (``.vtm``) a
        folder ``<stem>/`` in the way that is not a previous scene's pieces.
    SliceReconError
        Bad meshes, names or colours (see :func:`scene_parts`); ``ras=True`` for meshes
        that are not in LPS.

    Notes
    -----
    The coordinate convention is LPS, as in ITK and DICOM: slicerecon writes vertices in the
    physical frame SimpleITK reports for the input, which for NIfTI, NRRD, MetaImage and
    DICOM is LPS (for a TIFF or PNG stack, which has no patient frame, it is just the
    image's ``(x, y, z)`` in mm, and no frame is written).  3D Slicer's scene is RAS; it
    reads a model file in the frame the file states (``docs/conventions.md``); ParaView
    has no patient frame and shows the numbers as they are.  Negating x and y is a
    rotation by 180 degrees about z, so the faces keep their winding and stay outward.

    The write is atomic: a ``.vtp`` is written to a temporary file and renamed; a ``.vtm``
    and its folder of pieces are written into a temporary folder beside ``path`` and moved
    into place, the folder first and the ``.vtm`` last, so an existing ``.vtm`` is a whole
    scene.  A failed write leaves no file behind, and an earlier scene of the same name as
    it was.

    Examples
    --------
    >>> import tempfile, os
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> d = tempfile.mkdtemp()
    >>> write_scene([(V, F), (V + 2, F)], os.path.join(d, "s.vtp"), names=["a", "b"]).name
    's.vtp'
    >>> [(m.info["label"], m.info["label_name"]) for m in read_scene(os.path.join(d, "s.vtp"))]
    [(1, 'a'), (2, 'b')]
    """
    frame = scene_space(meshes, space)
    parts = scene_parts(meshes, names=names, colors=colors)
    p = check_scene_path(path)
    if ras:
        if frame != "LPS":
            raise SliceReconError(f"{p.name}: --ras maps LPS to RAS, but the meshes are "
                                  + ("in RAS already" if frame else
                                     "in no stated frame (a TIFF, PNG or .npy stack has no "
                                     "patient frame)"))
        frame = "RAS"
        for part in parts:
            part["vertices"] = part["vertices"] * _LPS_TO_RAS
    if p.suffix.lower() == ".vtp":
        _write_vtp(parts, p, frame)
    else:
        _write_vtm(parts, p, frame)
    return p


def _write_vtp(parts, p: Path, frame) -> None:
    from .meshes import atomic_path
    from ..mesh.base import polydata

    Vs, Fs, lab, rgb, off = [], [], [], [], 0
    for part in parts:
        V, F = part["vertices"], part["faces"]
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
        lab.append(np.full(len(F), part["label"], dtype=np.int32))
        rgb.append(np.tile(np.array(part["color"], dtype=np.uint8), (len(F), 1)))
    poly = polydata(np.vstack(Vs), np.vstack(Fs))
    poly.cell_data["label"] = np.concatenate(lab)
    poly.cell_data["RGB"] = np.vstack(rgb)
    poly.field_data["label_values"] = np.array([q["label"] for q in parts], dtype=np.int32)
    poly.field_data["label_names"] = [q["name"] for q in parts]
    poly.field_data["label_colors"] = np.array([q["color"] for q in parts], dtype=np.uint8)
    if frame is not None:
        poly.field_data["SPACE"] = [frame]
    with atomic_path(p) as tmp:
        poly.save(str(tmp), binary=True)


def _named(part) -> bool:
    return part["name"] != f"label_{part['label']}"


def block_name(part) -> str:
    """A scene block's name: ``label_<L>``, or ``label_<L>_<name>`` for a named label.

    >>> block_name({"label": 6, "name": "heart"}), block_name({"label": 3, "name": "label_3"})
    ('label_6_heart', 'label_3')
    """
    return f"label_{part['label']}" + (f"_{part['name']}" if _named(part) else "")


def _piece_name(part, stem: str) -> str:
    """A block's file: ``<stem>_<L>[_<name>].vtp``, as ``--all-labels`` names its files."""
    from .meshes import label_output_path

    return label_output_path(f"{stem}.vtp", part["label"],
                             part["name"] if _named(part) else None).name


def _is_piece_folder(folder: Path, stem: str) -> bool:
    """Whether ``folder`` holds nothing but a previous scene's ``<stem>_<L>[_<name>].vtp``."""
    pat = re.compile(rf"{re.escape(stem)}_\d+(_[\w-]+)?\.vtp")
    return all(f.is_file() and pat.fullmatch(f.name) for f in folder.iterdir())


def _vtm_xml(entries) -> str:
    """The ``.vtm`` index: one ``DataSet`` per ``(name, file)``, in order."""
    from xml.sax.saxutils import quoteattr

    rows = "".join(f"    <DataSet index=\"{i}\" name={quoteattr(name)} file={quoteattr(file)}/>\n"
                   for i, (name, file) in enumerate(entries))
    return ('<?xml version="1.0"?>\n'
            '<VTKFile type="vtkMultiBlockDataSet" version="1.0" byte_order="LittleEndian" '
            'header_type="UInt32" compressor="vtkZLibDataCompressor">\n'
            f"  <vtkMultiBlockDataSet>\n{rows}  </vtkMultiBlockDataSet>\n</VTKFile>\n")


def _write_vtm(parts, p: Path, frame) -> None:
    from ..mesh.base import polydata

    parent = p.parent
    folder = parent / p.stem
    if folder.exists() and not (folder.is_dir() and _is_piece_folder(folder, p.stem)):
        raise InputFileError(f"{p}: the scene's pieces go in {folder}/, which exists and "
                             "holds other files; choose another name")
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{p.stem}.", suffix=".partial", dir=parent))
    old = None
    moved = False
    try:
        pieces = tmpdir / p.stem
        pieces.mkdir()
        entries = []
        for part in parts:
            poly = polydata(part["vertices"], part["faces"])
            poly.cell_data["label"] = np.full(poly.n_cells, part["label"], dtype=np.int32)
            poly.cell_data["RGB"] = np.tile(np.array(part["color"], dtype=np.uint8),
                                            (poly.n_cells, 1))
            poly.field_data["label"] = np.array([part["label"]], dtype=np.int32)
            poly.field_data["name"] = [part["name"]]
            poly.field_data["color"] = np.array([part["color"]], dtype=np.uint8)
            if frame is not None:
                poly.field_data["SPACE"] = [frame]
            piece = _piece_name(part, p.stem)
            poly.save(str(pieces / piece), binary=True)
            entries.append((block_name(part), f"{p.stem}/{piece}"))
        (tmpdir / p.name).write_text(_vtm_xml(entries), encoding="utf-8")
        if folder.exists():
            old = parent / f"{tmpdir.name}.old"
            os.replace(folder, old)
        os.replace(pieces, folder)
        moved = True
        os.replace(tmpdir / p.name, p)
    except BaseException:
        if moved:
            shutil.rmtree(folder, ignore_errors=True)
        if old is not None and old.exists():
            os.replace(old, folder)
        raise
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


# ---------------------------------------------------------------- reading


def _field_str(poly, key):
    if key not in poly.field_data:
        return None
    val = poly.field_data[key]
    return [str(v) for v in np.atleast_1d(val)]


def _frame_of(poly):
    """``"LPS"``/``"RAS"`` from field array ``SPACE`` (or the older ``coordinates``)."""
    text = _field_str(poly, "SPACE") or _field_str(poly, "coordinates") or []
    return next((f for f in ("LPS", "RAS") if any(f in t for t in text)), None)


def _split_by_label(V, F, cell_labels):
    """Per label (ascending): its faces and the vertices they use, renumbered in order."""
    out = []
    for lab in np.unique(cell_labels):
        Fl = F[cell_labels == lab]
        used, inv = np.unique(Fl.ravel(), return_inverse=True)
        out.append((int(lab), V[used], inv.reshape(-1, 3)))
    return out


def read_scene(path) -> list[Mesh]:
    """Read a scene written by :func:`write_scene` (or any ``.vtm``/``.vtp`` of triangles).

    Parameters
    ----------
    path : str or Path
        A ``.vtm`` (one mesh per block) or a ``.vtp``/``.vtk`` (one mesh per value of its
        cell array ``label``; the whole file as label 1 when it has none).

    Returns
    -------
    list of Mesh
        In block order (``.vtm``) or ascending label (``.vtp``); ``info`` holds ``label``,
        ``label_name`` (block name or field data, where present), ``color`` (``(r, g, b)``
        0-255, where present) and ``space`` (``"LPS"``/``"RAS"``, where the file states
        it: field array ``SPACE``, or ``coordinates`` in scenes of slicerecon 0.1).
        Vertices in mm as stored; faces triangulated.

    Raises
    ------
    InputFileError
        A missing or unreadable file, or one with no triangles.
    """
    import pyvista as pv

    from ..mesh.base import polydata_arrays

    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{p}: no such file or directory")
    try:
        with warnings.catch_warnings():
            # pyvista reports a VTK reader's error as a UserWarning: a corrupt file
            warnings.simplefilter("error", UserWarning)
            data = pv.read(str(p))
    except Exception as exc:  # VTK raises many types for a corrupt file
        raise InputFileError(f"{p}: not a readable VTK file ({type(exc).__name__})") from None
    meshes = []
    if isinstance(data, pv.MultiBlock):
        for i, key in enumerate(data.keys()):
            block = data[key]
            if block is None or block.n_cells == 0:
                continue
            poly = block.extract_surface(algorithm=None).triangulate() \
                if not isinstance(block, pv.PolyData) else block.triangulate()
            fd_label = poly.field_data["label"] if "label" in poly.field_data else None
            label = int(np.atleast_1d(fd_label)[0]) if fd_label is not None else i + 1
            names = _field_str(poly, "name")
            info = {"label": label, "label_name": names[0] if names else (key or None)}
            if "color" in poly.field_data:
                info["color"] = tuple(int(v) for v in np.asarray(poly.field_data["color"]).ravel()[:3])
            frame = _frame_of(poly)
            if frame:
                info["space"] = frame
            V, F = polydata_arrays(poly)
            meshes.append(Mesh(V, F, info))
    else:
        poly = data if isinstance(data, pv.PolyData) else data.extract_surface(algorithm=None)
        poly = poly.triangulate()
        V, F = polydata_arrays(poly)
        cell_labels = (np.asarray(poly.cell_data["label"]).astype(int)
                       if "label" in poly.cell_data else np.ones(len(F), dtype=int))
        values = poly.field_data["label_values"] if "label_values" in poly.field_data else []
        names = _field_str(poly, "label_names") or []
        colors = (np.asarray(poly.field_data["label_colors"]).reshape(-1, 3)
                  if "label_colors" in poly.field_data else np.zeros((0, 3), int))
        name_of = {int(v): n for v, n in zip(np.atleast_1d(values), names)}
        color_of = {int(v): tuple(int(c) for c in rgb) for v, rgb in zip(np.atleast_1d(values), colors)}
        frame = _frame_of(poly)
        for lab, Vl, Fl in _split_by_label(V, F, cell_labels):
            info = {"label": lab}
            if lab in name_of:
                info["label_name"] = name_of[lab]
            if lab in color_of:
                info["color"] = color_of[lab]
            if frame:
                info["space"] = frame
            meshes.append(Mesh(Vl, Fl, info))
    if not meshes:
        raise InputFileError(f"{p}: holds no triangles")
    return [Mesh(*as_mesh_arrays(m.vertices, m.faces, name=str(p)), m.info) for m in meshes]


# ---------------------------------------------------------------- names and colours from files


def colors_from_file(path) -> dict[int, tuple[int, int, int]]:
    """Label colours that an input file carries, ``{label: (r, g, b)}`` 0-255.

    A 3D Slicer segmentation (``.seg.nrrd``: :func:`slicerecon.io.slicer_seg.read_segments`)
    gives its segment colours by the labels :func:`~slicerecon.io.volume.read_volume`
    gives the segments; NIfTI/MetaImage headers with ``SegmentN_Color`` and
    ``SegmentN_LabelValue`` theirs by label value; a DICOM RTSTRUCT its ROI Display
    Colours by ROI number.  Anything else gives ``{}``.

    Raises
    ------
    InputFileError
        If the file does not exist.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{p}: no such file or directory")
    from .dicom import is_dicom_file
    from .rtstruct import rtstruct_of

    if p.is_file() and is_dicom_file(p):
        rt = rtstruct_of(p)
        return {} if rt is None else {int(r.number): tuple(int(v) for v in r.color)
                                      for r in rt.rois if r.color is not None}
    from .slicer_seg import is_slicer_segmentation, read_segments

    if is_slicer_segmentation(p):  # labels as read_volume gives them, layers and all
        try:
            return {s.label: s.color for s in read_segments(p) if s.color is not None}
        except SliceReconError:
            return {}
    name = p.name.lower()
    if not name.endswith((".nrrd", ".nhdr", ".nii", ".nii.gz", ".mha", ".mhd")):
        return {}
    import SimpleITK as sitk

    reader = sitk.ImageFileReader()
    reader.SetFileName(os.fspath(p))
    try:
        reader.ReadImageInformation()
    except RuntimeError:
        return {}
    keys = set(reader.GetMetaDataKeys())
    out = {}
    for key in keys:
        m = re.fullmatch(r"Segment(\d+)_Color", key)
        value_key = f"Segment{m.group(1)}_LabelValue" if m else None
        if not m or value_key not in keys:
            continue
        try:
            label = int(float(reader.GetMetaData(value_key)))
            rgb = np.array([float(v) for v in reader.GetMetaData(key).split()])
            out[label] = _as_rgb(rgb, key)
        except (ValueError, SliceReconError):
            continue
    return out


def read_names_file(path) -> dict[int, str]:
    """Label names from a file: JSON ``{"1": "blood", ...}`` or a two-column CSV ``label,name``.

    A CSV may have a header row (a first row whose first cell is not an integer is skipped)
    and may be separated by commas, semicolons or tabs.

    Raises
    ------
    InputFileError
        A missing file, a JSON that is not an object of label -> name, a CSV row that is not
        ``integer,name``, or a file with no names.
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{p}: no such file")
    text = p.read_text(encoding="utf-8-sig")
    out: dict[int, str] = {}
    if p.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputFileError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
        if not isinstance(obj, dict):
            raise InputFileError(f"{p}: label names must be a JSON object label -> name")
        for k, v in obj.items():
            try:
                out[int(k)] = str(v)
            except ValueError:
                raise InputFileError(f"{p}: key {k!r} is not an integer label") from None
    else:
        try:
            dialect = csv.Sniffer().sniff(text[:4096], delimiters=",;\t")
        except csv.Error:
            dialect = csv.excel
        for i, row in enumerate(csv.reader(text.splitlines(), dialect)):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) < 2:
                raise InputFileError(f"{p}: row {i + 1} must be 'label,name'; got {row!r}")
            try:
                label = int(row[0].strip())
            except ValueError:
                if i == 0:
                    continue  # header
                raise InputFileError(f"{p}: row {i + 1}: {row[0]!r} is not an integer label") from None
            out[label] = row[1].strip()
    if not out:
        raise InputFileError(f"{p}: holds no label names")
    return out
