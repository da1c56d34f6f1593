"""3D Slicer segmentations (``.seg.nrrd``): each segment a label, with its name and colour.

A Slicer segmentation is a NRRD label map whose header describes its segments in custom
fields (``SegmentN_ID``, ``SegmentN_Name``, ``SegmentN_Color``, ``SegmentN_LabelValue``,
``SegmentN_Layer``, ``SegmentN_Extent``, N = 0, 1, ...).  Where segments overlap, Slicer
writes several label maps, *layers*, as a 4D NRRD whose first axis (``kinds: list domain
domain domain``) counts them; each segment is the voxels of value ``SegmentN_LabelValue``
in layer ``SegmentN_Layer``, and segments of different layers may share a value.

:func:`read_segments` reads the segment table from the header alone;
:func:`slicer_segmentation_fields` (what :func:`slicerecon.io.volume.read_volume` reads a
``.seg.nrrd`` with) gives the :class:`~slicerecon.io.labelmap.Volume` of the file: one
label per segment, named and coloured as in the file, overlapping segments in the
volume's ``layers``.

Labels: a segment's label is its ``SegmentN_LabelValue`` when no two segments share one
(every one-layer file, and most others), so the labels are the voxel values Slicer shows
(a value no segment names stays a label, unnamed); else (two layers both using value 1,
say) segment N is label ``N + 1``, and a voxel value no segment names is an error.  A
segment with no ``SegmentN_LabelValue`` is left out, except in the files of older Slicer
versions, one segment per layer, where its value is 1.  Geometry (spacing,
origin, direction) is read by SimpleITK, in ITK's LPS frame.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import numpy as np

from ..errors import InputFileError, VolumeError, one_line

__all__ = ["Segment", "is_slicer_segmentation", "read_segments", "slicer_segmentation_fields"]

#: The extension 3D Slicer gives its segmentation files.
SEG_SUFFIX = ".seg.nrrd"

_KEY = re.compile(r"Segment(\d+)_(\w+)")


@dataclasses.dataclass(frozen=True)
class Segment:
    """One segment of a Slicer segmentation, as its header describes it.

    Attributes
    ----------
    index : int
        ``N`` of its ``SegmentN_`` fields.
    id, name : str
        ``SegmentN_ID`` and ``SegmentN_Name`` (the name shown to the user; the ID where
        the name is missing).
    color : (r, g, b) int 0-255 or None
        ``SegmentN_Color`` (three floats 0-1 in the file); None where it is missing or
        not three numbers 0-1.
    layer : int
        ``SegmentN_Layer``: which label map holds it (0 in a one-layer file).
    value : int
        ``SegmentN_LabelValue``: its voxel value in that layer.
    label : int
        Its label in slicerecon (see the module docstring).
    extent : (6,) int or None
        ``SegmentN_Extent``: ``minI maxI minJ maxJ minK maxK`` of its voxels.
    """

    index: int
    id: str
    name: str
    color: tuple | None
    layer: int
    value: int
    label: int
    extent: tuple | None


def _name(path) -> str:
    return Path(os.fspath(path)).name


def _header_text(p: Path) -> str | None:
    """The text header of a NRRD (``.nhdr``: the whole file), or None if it is not one."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(1 << 20)
    except OSError:
        return None
    if not head.startswith(b"NRRD000"):
        return None
    end = head.find(b"\n\n")
    text = head if end < 0 else head[:end]
    return text.replace(b"\r\n", b"\n").decode("utf-8", "replace")


def _header_fields(text: str) -> dict[str, str]:
    """``key:=value`` pairs of a NRRD header (the custom fields)."""
    out = {}
    for line in text.split("\n"):
        key, sep, value = line.partition(":=")
        if sep and not line.startswith("#"):
            out[key.strip()] = value
    return out


def is_slicer_segmentation(path) -> bool:
    """Whether ``path`` is a 3D Slicer segmentation: a NRRD whose name ends in
    ``.seg.nrrd`` or whose header has ``SegmentN_`` fields.

    >>> is_slicer_segmentation("no_such_file.nrrd")
    False
    """
    p = Path(os.fspath(path))
    if not p.is_file() or not p.name.lower().endswith((".nrrd", ".nhdr")):
        return False
    text = _header_text(p)
    if text is None:
        return False
    return p.name.lower().endswith(SEG_SUFFIX) or any(
        _KEY.fullmatch(k) for k in _header_fields(text))


def _rgb(text: str) -> tuple[int, int, int] | None:
    """``SegmentN_Color`` (``r g b``, 0-1) as 0-255 integers; None where it is not that."""
    try:
        vals = np.array([float(v) for v in text.split()])
    except ValueError:
        return None
    if vals.shape != (3,) or not np.all(np.isfinite(vals)) or vals.min() < 0 or vals.max() > 1:
        return None
    return tuple(int(v) for v in np.round(vals * 255))


def _int(text: str, where: str) -> int:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value) or value != int(value):
        raise VolumeError(f"{where} must be a whole number; got {text!r}")
    return int(value)


def _segments_from_fields(fields: dict, n_layers: int, name: str) -> list[Segment]:
    by_index: dict[int, dict] = {}
    for key, value in fields.items():
        m = _KEY.fullmatch(key)
        if m:
            by_index.setdefault(int(m.group(1)), {})[m.group(2)] = value.strip()
    if not by_index:
        raise VolumeError(f"{name}: a segmentation with no SegmentN_ fields in its header")
    one_per_layer = n_layers > 1 and n_layers == len(by_index)
    raw = []
    for n in sorted(by_index):
        f = by_index[n]
        where = f"{name}: Segment{n}"
        layer = _int(f["Layer"], f"{where}_Layer") if "Layer" in f else (
            n if one_per_layer else 0)
        if "LabelValue" not in f and not one_per_layer:
            continue  # no voxel value to find it by (old files: one segment per layer, 1)
        value = _int(f["LabelValue"], f"{where}_LabelValue") if "LabelValue" in f else 1
        if not 0 <= layer < n_layers:
            raise VolumeError(f"{where}_Layer is {layer}; the file has {n_layers} layer(s)")
        if value < 1:
            raise VolumeError(f"{where}_LabelValue is {value}; segment values are >= 1")
        extent = None
        if f.get("Extent"):
            try:
                extent = tuple(int(v) for v in f["Extent"].split())
            except ValueError:
                extent = None
            if extent is not None and len(extent) != 6:
                extent = None
        color = _rgb(f.get("Color", ""))  # a colour that is not one: the palette's
        ident = f.get("ID", "") or f"Segment_{n + 1}"
        raw.append((n, ident, f.get("Name") or ident, color, layer, value, extent))
    seen: dict[tuple, int] = {}
    for n, *_, layer, value, _extent in raw:
        if (layer, value) in seen:
            raise VolumeError(f"{name}: Segment{seen[layer, value]} and Segment{n} are both "
                              f"value {value} of layer {layer}")
        seen[layer, value] = n
    if not raw:
        raise VolumeError(f"{name}: a segmentation none of whose segments has a "
                          "SegmentN_LabelValue")
    values = [r[5] for r in raw]
    by_value = len(set(values)) == len(values)
    return [Segment(index=n, id=ident, name=nm, color=color, layer=layer, value=value,
                    label=value if by_value else n + 1, extent=extent)
            for n, ident, nm, color, layer, value, extent in raw]


def _n_layers(p: Path, name: str) -> int:
    """Layers of a NRRD: the first size when the first axis is a ``list`` (the header's
    fields as :mod:`.payload` reads them)."""
    from .payload import _text_header

    parsed = _text_header(p, name)
    fields = parsed[0] if parsed else {}
    sizes, kinds = fields.get("sizes", "").split(), fields.get("kinds", "").split()
    if (fields.get("dimension", "").strip() == "4" and sizes and kinds
            and kinds[0].lower() not in ("domain", "space")):
        try:
            return int(sizes[0])
        except ValueError:
            return 1
    return 1


def read_segments(path) -> list[Segment]:
    """The segments of a Slicer segmentation, from its header (no voxels are read).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.seg.nrrd`` (or any NRRD with ``SegmentN_`` header fields).

    Returns
    -------
    list of Segment
        In the order of ``N``, each with the label slicerecon gives it.

    Raises
    ------
    InputFileError
        A missing file, or one that is not a NRRD.
    VolumeError
        A header with no segments, or with a layer or value that is not valid, or two
        segments with one value in one layer.
    """
    p = Path(os.fspath(path))
    name = _name(p)
    if not p.is_file():
        raise InputFileError(f"{name}: no such file")
    text = _header_text(p)
    if text is None:
        raise InputFileError(f"{name}: not a NRRD file (no NRRD000 magic line)")
    return _segments_from_fields(_header_fields(text), _n_layers(p, name), name)


def _layer_labels(layer: np.ndarray, segments, k: int, name: str) -> np.ndarray:
    """One layer's voxel values turned into the labels of its segments."""
    mine = [s for s in segments if s.layer == k]
    if layer.dtype.kind not in "ui":
        raise VolumeError(f"{name}: layer {k} holds {layer.dtype} voxels; a segmentation's "
                          "are integers")
    top = int(layer.max(initial=0))
    if int(layer.min(initial=0)) < 0:
        raise VolumeError(f"{name}: layer {k} holds negative values")
    counts = np.zeros(top + 1, dtype=np.int64)
    for plane in layer:
        counts += np.bincount(plane.ravel(), minlength=top + 1)
    present = set(np.flatnonzero(counts).tolist()) - {0}
    named = {s.value for s in mine}
    if all(s.label == s.value for s in segments):
        return layer  # labels are the voxel values (a value no segment names: unnamed)
    stray = sorted(present - named)
    if stray:
        raise VolumeError(f"{name}: layer {k} holds value(s) {', '.join(map(str, stray[:10]))} "
                          "that no SegmentN_LabelValue names")
    hi = max(s.label for s in segments)
    lut = np.zeros(max(top, max(named, default=0)) + 1, dtype=np.min_scalar_type(hi))
    for s in mine:
        lut[s.value] = s.label
    return lut[layer]


def slicer_segmentation_fields(p: Path, name: str) -> dict:
    """The :class:`~slicerecon.io.labelmap.Volume` fields of a Slicer segmentation.

    ``labels`` and ``layers`` hold the labels of the segments (see the module docstring),
    layers with no segment voxels left out; ``label_names`` and ``label_colors`` come from
    ``SegmentN_Name`` and ``SegmentN_Color``; spacing, origin and direction are SimpleITK's
    (``space`` LPS).

    Raises
    ------
    InputFileError
        A file SimpleITK cannot read.
    VolumeError
        A bad segment table (:func:`read_segments`), voxel values no segment names, or no
        segment voxels at all.
    """
    import SimpleITK as sitk

    segments = read_segments(p)
    try:
        img = sitk.ReadImage(os.fspath(p))
    except RuntimeError as exc:
        raise InputFileError(f"{name}: cannot read this file ({one_line(exc)})") from None
    if img.GetDimension() != 3:
        raise VolumeError(f"{name}: a {img.GetDimension()}D image of size {img.GetSize()}; a "
                          "segmentation is 3D, with its layers along a list axis")
    arr = sitk.GetArrayFromImage(img)  # (Z, Y, X) or (Z, Y, X, layers)
    stack = [arr] if arr.ndim == 3 else [arr[..., k] for k in range(arr.shape[-1])]
    n_layers = len(stack)
    high = max(s.layer for s in segments)
    if high >= n_layers:
        raise VolumeError(f"{name}: Segment{max(segments, key=lambda s: s.layer).index}_Layer "
                          f"is {high}; the file has {n_layers} layer(s)")
    layers = [_layer_labels(layer, segments, k, name) for k, layer in enumerate(stack)]
    layers = [lay for lay in layers if lay.any()]
    if not layers:
        raise VolumeError(f"{name}: no foreground: every segment is empty")
    return {
        "labels": layers[0],
        "layers": tuple(layers[1:]),
        "spacing": tuple(float(v) for v in img.GetSpacing()[::-1]),
        "origin": tuple(float(v) for v in img.GetOrigin()),
        "direction": np.array(img.GetDirection(), dtype=float).reshape(3, 3),
        "label_names": {s.label: s.name for s in segments},
        "label_colors": {s.label: s.color for s in segments if s.color is not None},
        "space": "LPS",
    }
