"""The ``slicerecon info`` subcommand: what an input file holds.

``slicerecon info INPUT`` prints, for an image (anything :func:`slicerecon.io.volume.read_volume`
reads, and DICOM SEG), its format, frame, size, spacing, origin, direction and, per label,
the voxel count, the volume in mm^3, the name and colour where the file carries them (and
the layer, in a segmentation of overlapping layers) and the slices it occupies; for a DICOM RTSTRUCT, each ROI with its number, name, colour, planes, contours,
z range and plane gaps.  ``--json`` prints the same as one JSON object.  It is what a user
reads to choose ``--label`` or ``--roi``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from ..errors import SliceReconError
from .common import print_error

__all__ = ["add_parser", "run", "describe", "format_info"]

_FORMATS = {
    ".tif": "TIFF",
    ".tiff": "TIFF",
    ".png": "PNG",
    ".nii": "NIfTI",
    ".nii.gz": "NIfTI",
    ".nrrd": "NRRD",
    ".nhdr": "NRRD",
    ".mha": "MetaImage",
    ".mhd": "MetaImage",
    ".npy": "NumPy",
}

#: How ``info`` names a volume's frame (``Volume.space``).
_FRAMES = {"LPS": "patient LPS mm", "RAS": "patient RAS mm",
           None: "image axes mm (no patient frame)"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``info`` subparser to an ``argparse`` subparsers object and return it."""
    p = subparsers.add_parser(
        "info", prog="slicerecon info",
        help="what an input file holds (size, spacing, labels, ROIs)",
        description="Print what an input file holds: for an image its size, spacing, origin, "
                    "direction and labels (voxels, volume, names, slices); for a DICOM "
                    "RTSTRUCT its ROIs (number, name, colour, planes, contours, z range).")
    p.add_argument("input", metavar="INPUT",
                   help="segmented stack (TIFF, PNG folder, NIfTI, NRRD, MetaImage, .npy, "
                        "DICOM SEG) or DICOM RTSTRUCT")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
    return p


def _is_dicom(p: Path) -> bool:
    from ..io.dicom import is_dicom_file

    return p.is_file() and (p.suffix.lower() == ".dcm" or is_dicom_file(p))


def _extension(p: Path) -> str:
    name = p.name.lower()
    return ".nii.gz" if name.endswith(".nii.gz") else p.suffix.lower()


def _occupied(labels, present) -> np.ndarray:
    """``(Z, L)`` bool: which slices of one label map (one layer) hold each label of
    ``present`` (labels of other layers hold none)."""
    top = int(labels.max())
    if top <= 1 << 16:
        per_slice = np.stack([np.bincount(s.ravel(), minlength=top + 1) for s in labels])
        occ = np.zeros((len(labels), len(present)), dtype=bool)
        inside = present <= top
        occ[:, inside] = per_slice[:, present[inside]] > 0
        return occ
    return np.stack([np.isin(present, np.unique(s)) for s in labels])


def _label_table(volume) -> list[dict]:
    """Per label: voxels, mm^3, name, colour, first and last slice and their frame z (and,
    in a volume of several layers, the layer that holds it)."""
    present = volume.labels_present()
    dz, dy, dx = volume.spacing
    z0 = float(volume.frame_origin[2])
    layers = (volume.labels, *volume.layers)
    occupied = np.zeros((volume.shape[0], len(present)), dtype=bool)
    layer_of = np.zeros(len(present), dtype=int)
    for k, layer in enumerate(layers):
        occ = _occupied(layer, present)
        layer_of[occ.any(axis=0)] = k
        occupied |= occ
    counts = volume.voxel_counts()
    rows = []
    for col, lab in enumerate(int(v) for v in present):
        ks = np.flatnonzero(occupied[:, col])
        color = volume.label_colors.get(lab)
        row = {
            "label": lab,
            "name": volume.label_names.get(lab),
            "color": list(color) if color is not None else None,
            "voxels": counts[lab],
            "volume_mm3": counts[lab] * dz * dy * dx,
            "slices": [int(ks[0]), int(ks[-1])],
            "z_mm": [z0 + ks[0] * dz, z0 + ks[-1] * dz],
        }
        if len(layers) > 1:
            row["layer"] = int(layer_of[col])
        rows.append(row)
    return rows


def _describe_volume(volume, fmt: str) -> dict:
    nz, ny, nx = volume.shape
    direction = np.asarray(volume.direction)
    identity = bool(np.array_equal(direction, np.eye(3)))
    return {
        "file": Path(volume.path).name if volume.path else None,
        "path": volume.path,
        "kind": "image",
        "format": fmt,
        "size": [nx, ny, nz],
        "dtype": str(volume.labels.dtype),
        "spacing": list(volume.spacing),
        "origin": list(volume.origin),
        "direction": None if identity else direction.tolist(),
        "frame": _FRAMES[volume.space],
        "layers": 1 + len(volume.layers),
        "labels": _label_table(volume),
    }


def _describe_rtstruct(rs) -> dict:
    rois = []
    for r in rs.rois:
        gaps = r.gaps
        rois.append({
            "number": r.number,
            "name": r.name,
            "color": list(r.color) if r.color is not None else None,
            "planes": r.n_planes,
            "contours": r.n_contours,
            "z_mm": [float(r.z[0]), float(r.z[-1])] if r.n_planes else None,
            "gaps_mm": ([float(gaps.min()), float(np.median(gaps)), float(gaps.max())]
                        if gaps.size else None),
            "uneven": r.uneven,
            "skipped": dict(r.skipped),
        })
    return {
        "file": Path(rs.path).name,
        "path": rs.path,
        "kind": "rtstruct",
        "format": "DICOM RTSTRUCT",
        "frame": "patient LPS mm",
        "rois": rois,
    }


def describe(path) -> dict:
    """What a file holds, as a JSON-ready dict.

    Parameters
    ----------
    path : str or os.PathLike
        An image (anything :func:`slicerecon.io.volume.read_volume` reads, or a DICOM SEG) or a
        DICOM RTSTRUCT.

    Returns
    -------
    dict
        For an image, ``kind = "image"``: ``file``, ``path``, ``format``, ``size``
        ``[X, Y, Z]``, ``dtype``, ``spacing`` ``[dz, dy, dx]`` mm, ``origin`` ``[x, y, z]``
        mm, ``direction`` (rows of the matrix, None for the identity), ``frame``
        (``"patient LPS mm"``, or ``"image axes mm (no patient frame)"`` for a TIFF, PNG
        or ``.npy``), ``layers`` (label maps: more than 1 where segments overlap) and
        ``labels``: one dict per label with ``label``, ``name`` (or None), ``color``
        (``[r, g, b]`` 0-255 or None), ``voxels``, ``volume_mm3``, ``slices``
        ``[first, last]`` index and ``z_mm`` their frame z (``frame_origin[2] + k dz``;
        the physical z when the direction is the identity), and, with several layers,
        ``layer``.
        For an RTSTRUCT, ``kind = "rtstruct"``: ``file``, ``path``, ``format``, ``frame``
        and ``rois``: ``number``, ``name``, ``color`` ``[r, g, b]`` or None, ``planes``,
        ``contours``, ``z_mm`` ``[first, last]``, ``gaps_mm`` ``[min, median, max]``,
        ``uneven`` and ``skipped`` (contour counts by type).

    Raises
    ------
    SliceReconError
        Whatever the readers raise for a missing, unreadable or unusable file.
    """
    import warnings

    from ..io.dicom import DicomWarning, dicom_modality
    from ..io.rtstruct import read_rtstruct
    from ..io.seg import read_dicom_volume
    from ..io.volume import read_volume

    p = Path(os.fspath(path))
    if _is_dicom(p):
        if dicom_modality(p) == "RTSTRUCT":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DicomWarning)  # skipped counts are listed
                return _describe_rtstruct(read_rtstruct(p))
        return _describe_volume(read_dicom_volume(p), "DICOM SEG")
    volume = read_volume(p)
    fmt = "folder of slices" if p.is_dir() else _FORMATS.get(_extension(p), _extension(p))
    return _describe_volume(volume, fmt)


def _g(v: float) -> str:
    return f"{v:.6g}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    width = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
             for i, h in enumerate(header)]

    def fmt(cells):
        return "  " + "  ".join(c.ljust(w) for c, w in zip(cells, width)).rstrip()

    return [fmt(header)] + [fmt(r) for r in rows]


def format_info(info: dict) -> str:
    """The text that ``slicerecon info`` prints for a :func:`describe` dict."""
    lines = [f"file:      {info['file']}", f"format:    {info['format']}"]
    if info["kind"] == "rtstruct":
        lines.append(f"frame:     {info['frame']}")
        lines.append(f"ROIs:      {len(info['rois'])}")
        rows = []
        for r in info["rois"]:
            colour = ",".join(str(c) for c in r["color"]) if r["color"] else "-"
            if r["planes"]:
                z = f"{_g(r['z_mm'][0])} .. {_g(r['z_mm'][1])}"
            else:
                z = "-"
            if r["gaps_mm"]:
                lo, med, hi = r["gaps_mm"]
                gaps = (f"{_g(lo)} .. {_g(hi)} (uneven)" if r["uneven"] else f"{_g(med)}")
            else:
                gaps = "-"
            skipped = ", ".join(f"{n} {k}" for k, n in r["skipped"].items()) or "-"
            rows.append([str(r["number"]), r["name"], colour, str(r["planes"]),
                         str(r["contours"]), z, gaps, skipped])
        lines += _table(["number", "name", "colour", "planes", "contours", "z mm", "gaps mm",
                         "skipped"], rows)
        return "\n".join(lines)
    nx, ny, nz = info["size"]
    dz, dy, dx = info["spacing"]
    lines.append(f"frame:     {info['frame']}")
    layers = f", {info['layers']} layers" if info["layers"] > 1 else ""
    lines.append(f"size:      {nx} x {ny} x {nz} (X x Y x Z), {info['dtype']}{layers}")
    lines.append(f"spacing:   {_g(dz)} {_g(dy)} {_g(dx)} mm (dz dy dx)")
    lines.append("origin:    (" + ", ".join(_g(v) for v in info["origin"]) + ") mm")
    if info["direction"] is None:
        lines.append("direction: identity")
    else:
        rows = ["(" + ", ".join(f"{round(v, 6) + 0.0:.4g}" for v in row) + ")"
                for row in info["direction"]]
        lines.append("direction: " + " ".join(rows) + " (rows)")
    lines.append(f"labels:    {len(info['labels'])}")
    colours = any(lab["color"] for lab in info["labels"])
    rows = []
    for lab in info["labels"]:
        k0, k1 = lab["slices"]
        z0, z1 = lab["z_mm"]
        row = [str(lab["label"]), lab["name"] or "-"]
        if colours:
            row.append(",".join(map(str, lab["color"])) if lab["color"] else "-")
        if info["layers"] > 1:
            row.append(str(lab["layer"]))
        rows.append(row + [str(lab["voxels"]), f"{lab['volume_mm3']:.1f}", f"{k0}-{k1}",
                           f"{_g(z0)} .. {_g(z1)}"])
    header = (["label", "name"] + (["colour"] if colours else [])
              + (["layer"] if info["layers"] > 1 else [])
              + ["voxels", "volume mm^3", "slices", "z mm"])
    lines += _table(header, rows)
    return "\n".join(lines)


def run(args) -> int:
    """Run the ``info`` subcommand; return the exit code (0 ok, 2 bad input).

    Errors caused by the input are printed as one line, ``slicerecon: error: <message>``.
    """
    try:
        info = describe(args.input)
    except SliceReconError as exc:
        return print_error(exc)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(format_info(info))
    return 0
