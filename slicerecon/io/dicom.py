"""DICOM input: RTSTRUCT planar contours and DICOM SEG label maps.

Two kinds of DICOM object carry segmentations:

* **RTSTRUCT** (radiotherapy structure set): each region of interest (ROI) is a set of
  closed planar contours in patient millimetres.  :func:`read_rtstruct` reads them as they
  are, without rasterising, and :meth:`Roi.stack_contours` hands them to the loft as a
  :class:`~slicerecon.contours.slices.StackContours`.
* **SEG** (segmentation): a multi-frame image whose frames are binary (or fractional)
  masks of numbered segments.  :func:`read_dicom_seg` builds a
  :class:`~slicerecon.io.volume.Volume` label map with its frame geometry.

:func:`read_dicom_volume` is the entry for any DICOM file that should become a volume: a SEG
does, an RTSTRUCT is sent to :func:`read_rtstruct` with a one-line error, anything else is
refused.  Every error is a :class:`~slicerecon.errors.SliceReconError` whose one-line
message starts with the file name.

Coordinates are DICOM patient coordinates, LPS (x towards the patient's left, y posterior,
z superior), in mm.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, LabelError, SliceReconError, SpacingError, VolumeError
from ..tolerances import DICOM_GAP_REL, DICOM_PLANE_ABS

__all__ = [
    "Roi",
    "RTStruct",
    "DicomWarning",
    "read_rtstruct",
    "rtstruct_of",
    "is_rtstruct",
    "select_roi",
    "read_dicom_seg",
    "read_dicom_volume",
    "dicom_modality",
    "is_dicom_file",
    "default_sample_spacing",
    "one_plane_left_out",
]

#: Default sample spacing of RTSTRUCT contours: the median over an ROI's contours of
#: (perimeter / number of points), clipped to this range in mm.
SAMPLE_SPACING_RANGE = (0.25, 2.0)

#: Modalities of DICOM objects that hold images rather than segmentations.
_IMAGE_MODALITIES = {"CT", "MR", "PT", "NM", "US", "CR", "DX", "MG", "XA", "RF", "OT", "SC"}


class DicomWarning(UserWarning):
    """A DICOM file was read with an assumption or a repair (overlapping segments,
    fractional masks thresholded, skipped contours, ...)."""


# --------------------------------------------------------------------------------------
# reading a file
# --------------------------------------------------------------------------------------


def _name(path) -> str:
    name = Path(os.fspath(path)).name
    return name or os.fspath(path)


def one_plane_left_out(src: str, number: int, name: str) -> str:
    """The one line that says an ROI is left out of "every ROI" for spanning one plane only
    (the CLI's warning and the batch's ``skipped`` row).

    >>> one_plane_left_out("rt.dcm", 7, "Marker")
    "rt.dcm: ROI 7 ('Marker') has contours on one plane only; no surface spans one plane: left out"
    """
    return (f"{src}: ROI {number} ({name!r}) has contours on one plane only; no surface "
            "spans one plane: left out")


def _brief(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return (text[:117] + "...") if len(text) > 120 else text


def is_dicom_file(path) -> bool:
    """Whether ``path`` is a file that starts like a DICOM Part 10 file.

    True when the 4 bytes at offset 128 are ``DICM`` (the preamble and prefix every DICOM
    file written to disk carries); False for folders, missing files and other formats.
    Use it to send extension-less files to :func:`read_dicom_volume`.
    """
    p = Path(os.fspath(path))
    try:
        with open(p, "rb") as fh:
            fh.seek(128)
            return fh.read(4) == b"DICM"
    except OSError:
        return False


def _dcmread(path, *, stop_before_pixels: bool = False):
    """pydicom dataset of ``path``, or a one-line InputFileError."""
    import pydicom
    from pydicom.errors import InvalidDicomError

    p = Path(os.fspath(path))
    name = _name(p)
    if not p.exists():
        raise InputFileError(f"{name}: no such file or directory")
    if p.is_dir():
        raise InputFileError(f"{name}: is a folder; give one DICOM file (RTSTRUCT or SEG)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds = pydicom.dcmread(p, stop_before_pixels=stop_before_pixels)
    except InvalidDicomError:
        raise InputFileError(f"{name}: not a DICOM file (no DICM prefix and no DICOM "
                             "header)") from None
    except PermissionError:
        raise InputFileError(f"{name}: permission denied") from None
    except Exception as exc:  # pydicom raises many kinds on truncated or corrupt files
        raise InputFileError(f"{name}: cannot read this DICOM file, it looks corrupt "
                             f"({_brief(exc)})") from None
    if "Modality" not in ds and "SOPClassUID" not in ds:
        raise InputFileError(f"{name}: not a DICOM file (no Modality and no SOP Class UID)")
    return ds


def _modality(ds) -> str:
    try:
        return str(ds.get("Modality", "") or "").strip().upper()
    except Exception:  # a malformed element
        return ""


def is_rtstruct(path) -> bool:
    """Whether ``path`` is a DICOM RTSTRUCT file, by content (what the commands decide by).

    Raises what :func:`dicom_modality` raises for a DICOM file it cannot read.
    """
    return Path(path).is_file() and is_dicom_file(path) and dicom_modality(path) == "RTSTRUCT"


def dicom_modality(path) -> str:
    """The Modality of a DICOM file (``"RTSTRUCT"``, ``"SEG"``, ``"CT"``, ...), upper case.

    Raises
    ------
    InputFileError
        If ``path`` is missing, not a DICOM file, or corrupt.
    """
    return _modality(_dcmread(path, stop_before_pixels=True))


# --------------------------------------------------------------------------------------
# RTSTRUCT
# --------------------------------------------------------------------------------------


def default_sample_spacing(loops) -> float:
    """Default resampling step of drawn contours, in mm.

    Parameters
    ----------
    loops : iterable of (n, 2) float
        Closed loops in mm (first point not repeated).

    Returns
    -------
    float
        The median over the loops of ``perimeter / n`` (the mean distance between the
        loop's points), clipped to ``SAMPLE_SPACING_RANGE`` = [0.25, 2] mm.  Resampling at
        this step keeps about as many points as were drawn.  A median of point gaps would
        not do: contours traced along pixel edges (as STS_001's are) put many points
        1/8 pixel apart on the diagonals and few on long straight runs.

    Examples
    --------
    >>> default_sample_spacing([np.array([[0., 0.], [4., 0.], [4., 4.], [0., 4.]])])
    2.0
    >>> t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    >>> round(default_sample_spacing([10 * np.c_[np.cos(t), np.sin(t)]]), 4)
    0.6282
    """
    per_point = []
    for loop in loops:
        pts = np.asarray(loop, dtype=float)
        if len(pts) >= 3:
            per = float(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1).sum())
            per_point.append(per / len(pts))
    if not per_point:
        return SAMPLE_SPACING_RANGE[1]
    lo, hi = SAMPLE_SPACING_RANGE
    return float(np.clip(np.median(per_point), lo, hi))


@dataclasses.dataclass(frozen=True, eq=False)
class Roi:
    """One region of interest of an RTSTRUCT: its closed planar contours, grouped in planes.

    Attributes
    ----------
    number : int
        ROI Number (the label of its surface).
    name : str
        ROI Name.
    color : tuple of 3 int or None
        ROI Display Color ``(r, g, b)``, 0-255, where the file gives one.
    z : (P,) float ndarray, read-only
        Patient z in mm of each plane that holds contours, ascending; the gaps need not be
        equal.
    loops : tuple of P tuples of (n, 2) float ndarray
        ``loops[k]`` are the closed planar contours on plane ``z[k]``, ``(x, y)`` patient
        mm, in the order and orientation of the file, the closing point not repeated.
    skipped : dict of str to int
        Contours that were not read, by reason: ``"POINT"``, ``"OPEN_PLANAR"``, ... for
        other geometric types, ``"degenerate"`` for closed contours of fewer than 3
        distinct points.
    path : str or None
        The file it came from, for messages.

    Notes
    -----
    The frame is the physical frame: contours are in DICOM patient coordinates (LPS, mm)
    with the identity direction, so a surface lofted from them is in patient LPS mm.
    """

    number: int
    name: str
    color: tuple | None
    z: np.ndarray
    loops: tuple
    skipped: dict
    path: str | None = None

    @property
    def n_planes(self) -> int:
        """Number of planes that hold closed planar contours."""
        return len(self.z)

    @property
    def n_contours(self) -> int:
        """Number of closed planar contours read."""
        return sum(len(p) for p in self.loops)

    @property
    def gaps(self) -> np.ndarray:
        """``(P-1,)`` float: distances in mm between consecutive planes."""
        return np.diff(self.z)

    @property
    def uneven(self) -> bool:
        """Whether the plane gaps differ from their median by more than ``DICOM_GAP_REL``."""
        g = self.gaps
        if g.size < 2:
            return False
        med = float(np.median(g))
        return bool(np.any(np.abs(g - med) > DICOM_GAP_REL * med))

    def default_sample_spacing(self) -> float:
        """The default resampling step, mm: :func:`default_sample_spacing` of all loops."""
        return default_sample_spacing(l for plane in self.loops for l in plane)

    def __repr__(self) -> str:
        return (f"Roi(number={self.number}, name={self.name!r}, planes={self.n_planes}, "
                f"contours={self.n_contours})")


@dataclasses.dataclass(frozen=True, eq=False)
class RTStruct:
    """The ROIs of an RTSTRUCT file.

    Attributes
    ----------
    path : str
        The file.
    rois : list of Roi
        Every ROI of the Structure Set ROI Sequence (and any ROI contour that refers to an
        ROI number it lacks), by ROI number; an ROI without closed planar contours has no
        planes.
    """

    path: str
    rois: list

    @property
    def names(self) -> list[str]:
        """ROI names, in the order of :attr:`rois`."""
        return [r.name for r in self.rois]

    def roi(self, name) -> Roi:
        """:func:`select_roi` on this structure set."""
        return select_roi(self, name)

    def __repr__(self) -> str:
        return f"RTStruct(path={self.path!r}, rois={self.names!r})"


def _roi_list(rois) -> str:
    shown = [f"{r.name!r} ({r.number})" for r in rois if r.n_planes]
    return ", ".join(shown[:30]) + (", ..." if len(shown) > 30 else "") if shown else "none"


def select_roi(rtstruct: RTStruct, name) -> Roi:
    """The ROI of a structure set with a given name (or ROI number).

    Parameters
    ----------
    rtstruct : RTStruct
    name : str or int
        The ROI Name, matched exactly, else case-insensitively when that matches one ROI
        only; or an int ROI Number.

    Returns
    -------
    Roi
        It has closed planar contours on at least one plane.

    Raises
    ------
    LabelError
        If no ROI has that name (or number), the name is ambiguous, or the ROI has no
        closed planar contours; the message lists the ROIs that can be chosen.
    """
    where = _name(rtstruct.path)
    rois = rtstruct.rois
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        found = [r for r in rois if r.number == int(name)]
        what = f"ROI number {int(name)}"
    else:
        text = str(name)
        found = [r for r in rois if r.name == text]
        if not found:
            found = [r for r in rois if r.name.casefold() == text.casefold()]
        what = f"ROI {text!r}"
    if not found:
        raise LabelError(f"{where}: no {what}; ROIs with closed planar contours: {_roi_list(rois)}")
    if len(found) > 1:
        nums = ", ".join(str(r.number) for r in found)
        raise LabelError(f"{where}: {what} names ROIs {nums}; choose one by ROI number")
    roi = found[0]
    if roi.n_planes == 0:
        skipped = ", ".join(f"{n} {k}" for k, n in roi.skipped.items()) or "no contours"
        raise LabelError(f"{where}: {what} has no closed planar contours ({skipped}); "
                         f"ROIs with closed planar contours: {_roi_list(rois)}")
    return roi


def _contour_points(c, where: str) -> np.ndarray:
    raw = c.get("ContourData", None)
    if raw is None:
        raise InputFileError(f"{where}: has no Contour Data")
    try:
        scalar = isinstance(raw, (str, bytes, float, int))
        data = np.array([raw] if scalar else raw, dtype=float)
    except (TypeError, ValueError):
        raise InputFileError(f"{where}: Contour Data is not a list of numbers") from None
    if data.size % 3:
        raise InputFileError(f"{where}: Contour Data holds {data.size} numbers, not a multiple "
                             "of 3 (x, y, z triples)")
    if not np.all(np.isfinite(data)):
        raise InputFileError(f"{where}: Contour Data holds NaN or infinite values")
    return data.reshape(-1, 3)


def _axial_loop(pts: np.ndarray, where: str) -> tuple[np.ndarray, float]:
    """``(n, 2)`` loop and its z; an error for a contour that is not on one axial plane."""
    z = pts[:, 2]
    if float(z.max() - z.min()) <= DICOM_PLANE_ABS:
        return np.ascontiguousarray(pts[:, :2]), float(np.median(z))
    centred = pts - pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    # a sign that does not depend on the SVD's: the first of z, y, x that is not 0 positive
    # (the largest component would tie on a plane at 45 degrees)
    normal = np.where(np.abs(vt[-1]) < 5e-4, 0.0, vt[-1])
    normal = normal * np.sign(next(c for c in normal[::-1] if c != 0.0)) + 0.0  # no -0.000
    off = float(np.abs(centred @ vt[-1]).max())
    if off <= DICOM_PLANE_ABS:
        raise InputFileError(
            f"{where}: planar but not axial (plane normal ({normal[0]:.3f}, {normal[1]:.3f}, "
            f"{normal[2]:.3f}), z spans {z.max() - z.min():.3g} mm); slicerecon reads "
            "RTSTRUCT contours on axial planes (constant z) only")
    raise InputFileError(f"{where}: CLOSED_PLANAR but not planar (points up to {off:.3g} mm "
                         "off their best-fit plane)")


def _color(item) -> tuple | None:
    raw = item.get("ROIDisplayColor", None) if item is not None else None
    if raw is None:
        return None
    try:
        rgb = tuple(int(v) for v in raw)
    except (TypeError, ValueError):
        return None
    return rgb if len(rgb) == 3 else None


def _group_planes(zs: np.ndarray) -> np.ndarray:
    """Plane index of each z: sorted z values closer than ``DICOM_PLANE_ABS`` share one."""
    order = np.argsort(zs, kind="stable")
    new = np.concatenate([[True], np.diff(zs[order]) > DICOM_PLANE_ABS])
    plane = np.empty(len(zs), dtype=np.intp)
    plane[order] = np.cumsum(new) - 1
    return plane


def read_rtstruct(path) -> RTStruct:
    """Read the closed planar contours of every ROI of a DICOM RTSTRUCT file.

    Parameters
    ----------
    path : str or os.PathLike
        A DICOM file of Modality RTSTRUCT.

    Returns
    -------
    RTStruct
        Its ROIs (:class:`Roi`), each with its contours grouped in planes by z (contours
        whose z differ by at most ``DICOM_PLANE_ABS`` = 1e-3 mm share a plane), planes
        ascending in z.

    Raises
    ------
    InputFileError
        If the file is missing, not a DICOM file, corrupt, not an RTSTRUCT, holds no ROI
        with closed planar contours, or holds a contour whose data is malformed, not
        planar, or planar but not axial (an oblique plane: not supported, the message gives
        its normal).

    Warns
    -----
    DicomWarning
        When contours of other geometric types (POINT, OPEN_PLANAR, ...) or degenerate
        closed contours were skipped.

    Notes
    -----
    Every Contour Sequence item of type CLOSED_PLANAR gives one loop; Contour Data is
    ``x1, y1, z1, x2, ...`` in patient mm (LPS).  A contour is axial when all its points
    share z within ``DICOM_PLANE_ABS``.  Several loops on one plane are kept as they are;
    which are holes is settled when they become contours
    (:func:`slicerecon.contours.slices.contours_from_loops`: a loop inside another is a hole, a
    keyhole loop is split into its outer loop and hole).

    Examples
    --------
    >>> rs = read_rtstruct("rtstruct.dcm")                     # doctest: +SKIP
    >>> roi = rs.roi("GTV_Mass_CT"); roi.n_planes, roi.n_contours   # doctest: +SKIP
    (31, 32)
    """
    p = Path(os.fspath(path))
    name = _name(p)
    ds = _dcmread(p, stop_before_pixels=True)  # an RTSTRUCT has no pixels
    mod = _modality(ds)
    if mod != "RTSTRUCT":
        hint = ("; it is a DICOM SEG, read it as a volume (read_dicom_volume)" if mod == "SEG"
                else "")
        raise InputFileError(f"{name}: not an RTSTRUCT (Modality {mod or 'missing'}){hint}")
    return _guarded(name, "RTSTRUCT", _rtstruct_from, ds, p, name)


def rtstruct_of(path) -> RTStruct | None:
    """The structure set of ``path`` when it is a DICOM RTSTRUCT, else None; one read.

    What :func:`is_rtstruct` decides, and :func:`read_rtstruct` of the same dataset when
    it says yes: the commands call this instead of the two, so that the file is read once.

    Raises
    ------
    InputFileError
        As :func:`read_rtstruct`, for a DICOM file that cannot be read or an RTSTRUCT that
        is malformed; a file that is not DICOM, or DICOM of another modality, gives None.
    """
    p = Path(os.fspath(path))
    if not (p.is_file() and is_dicom_file(p)):
        return None
    ds = _dcmread(p, stop_before_pixels=True)
    if _modality(ds) != "RTSTRUCT":
        return None
    name = _name(p)
    return _guarded(name, "RTSTRUCT", _rtstruct_from, ds, p, name)


def _guarded(name: str, what: str, fn, *args):
    """``fn(*args)``, with any error that is not slicerecon's own (a missing attribute, a
    value pydicom cannot convert: a malformed or truncated file) as one InputFileError."""
    try:
        return fn(*args)
    except SliceReconError:
        raise
    except Exception as exc:  # noqa: BLE001 - pydicom's lazy parsing raises many kinds
        raise InputFileError(f"{name}: malformed or truncated {what} ({_brief(exc)})") from None


def _rtstruct_from(ds, p: Path, name: str) -> RTStruct:
    names: dict[int, str] = {}
    for item in ds.get("StructureSetROISequence", []) or []:
        num = int(item.ROINumber)
        names.setdefault(num, str(item.get("ROIName", "") or f"ROI {num}").strip())
    contours_of = {}
    for item in ds.get("ROIContourSequence", []) or []:
        num = int(item.ReferencedROINumber)
        contours_of.setdefault(num, []).append(item)

    rois = []
    for num in sorted(set(names) | set(contours_of)):
        roi_name = names.get(num, f"ROI {num}")
        items = contours_of.get(num, [])
        color = next((c for c in (_color(i) for i in items) if c is not None), None)
        skipped: dict[str, int] = {}
        loops, zs = [], []
        for item in items:
            for ci, c in enumerate(item.get("ContourSequence", []) or []):
                kind = str(c.get("ContourGeometricType", "") or "").strip().upper() or "untyped"
                if kind != "CLOSED_PLANAR":
                    skipped[kind] = skipped.get(kind, 0) + 1
                    continue
                where = f"{name}: ROI {roi_name!r}: contour {ci + 1}"
                pts = _contour_points(c, where)
                if len(np.unique(pts, axis=0)) < 3:
                    skipped["degenerate"] = skipped.get("degenerate", 0) + 1
                    continue
                loop, z = _axial_loop(pts, where)
                if np.all(loop[-1] == loop[0]):
                    loop = loop[:-1]
                loop.setflags(write=False)
                loops.append(loop)
                zs.append(z)
        if zs:
            zs_arr = np.array(zs)
            plane = _group_planes(zs_arr)
            n_planes = int(plane.max()) + 1
            z = np.array([float(np.median(zs_arr[plane == k])) for k in range(n_planes)])
            grouped = tuple(tuple(l for l, pk in zip(loops, plane) if pk == k)
                            for k in range(n_planes))
        else:
            z, grouped = np.empty(0), ()
        z.setflags(write=False)
        rois.append(Roi(number=num, name=roi_name, color=color, z=z, loops=grouped,
                        skipped=skipped, path=os.fspath(p)))
    if not any(r.n_planes for r in rois):
        skipped_all: dict[str, int] = {}
        for r in rois:
            for k, n in r.skipped.items():
                skipped_all[k] = skipped_all.get(k, 0) + n
        what = ", ".join(f"{n} {k}" for k, n in skipped_all.items()) or "no contours at all"
        raise InputFileError(f"{name}: no ROI with closed planar contours ({len(rois)} ROI(s); "
                             f"{what})")
    for r in rois:
        if r.skipped and r.n_planes:
            what = ", ".join(f"{n} {k}" for k, n in r.skipped.items())
            warnings.warn(f"{name}: ROI {r.name!r}: skipped {what} contour(s)", DicomWarning,
                          stacklevel=4)
    return RTStruct(path=os.fspath(p), rois=rois)


# --------------------------------------------------------------------------------------
# DICOM SEG
# --------------------------------------------------------------------------------------


def _first(seq_owner, keyword):
    """First item of a sequence attribute, or None."""
    if seq_owner is None:
        return None
    seq = seq_owner.get(keyword, None)
    if not seq:
        return None
    return seq[0]


def _floats(value, n: int, what: str, name: str) -> np.ndarray:
    try:
        arr = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError):
        raise InputFileError(f"{name}: {what} is not {n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputFileError(f"{name}: {what} must be {n} finite numbers; got {list(value)}")
    return arr


def _frame_attr(shared, per_frame, f: int, group: str, attr: str):
    """``group[0].attr`` from frame ``f``'s functional groups, else from the shared ones."""
    for owner in (per_frame[f] if per_frame is not None and f < len(per_frame) else None, shared):
        item = _first(owner, group)
        if item is not None and attr in item:
            return item.get(attr)
    return None


def read_dicom_seg(path, *, spacing=None):
    """Read a DICOM SEG into a label map :class:`~slicerecon.io.volume.Volume`.

    Parameters
    ----------
    path : str or os.PathLike
        A DICOM file of Modality SEG (Segmentation Storage), BINARY, FRACTIONAL or LABELMAP.
    spacing : (3,) float, optional
        ``(dz, dy, dx)`` mm replacing the file's.

    Returns
    -------
    Volume
        ``labels`` ``(Z, Y, X)`` = (slice, row, column): the label of a voxel is the number
        of the segment it belongs to; ``label_names`` from each segment's Segment Label;
        ``spacing`` ``(dz, PixelSpacing[0], PixelSpacing[1])`` (Pixel Spacing is row
        spacing then column spacing); ``origin`` the Image Position (Patient) of the
        first slice; ``direction`` columns: the row direction (first triple of Image
        Orientation (Patient): the way the column index grows), the column direction
        (second triple: the way the row index grows) and their cross product, the slice
        normal, along which slices are sorted ascending (so ``det(direction) = +1``).

    Raises
    ------
    InputFileError
        If the file is missing, not DICOM, corrupt, not a SEG, or lacks the geometry
        (orientation, pixel spacing, frame positions, segment numbers) or pixel data, or
        its frames are not on parallel, aligned planes.
    SpacingError
        If the slice positions along the normal are not on one regular grid: the message
        names the two positions whose gap breaks it.

    Warns
    -----
    DicomWarning
        When segments overlap (the higher segment number wins, the count of voxels is
        given), when a FRACTIONAL SEG is thresholded, and when Spacing Between Slices
        disagrees with the frame positions (the positions win).
    SpacingWarning
        When all frames lie on one plane: dz is Spacing Between Slices, else Slice
        Thickness, else 1 mm.

    Notes
    -----
    Frames are grouped into slices by their position along the normal (``DICOM_PLANE_ABS``
    = 1e-3 mm); frames of different segments on one plane share a slice.  dz is the
    smallest gap between slices; every slice must lie within ``DICOM_GAP_REL`` = 1 % of dz
    of the grid ``first + k dz``, and slices of the grid that no frame covers (a SEG may
    leave out empty frames) are empty.  FRACTIONAL frames are thresholded at half the
    Maximum Fractional Value (``value >= max / 2`` is inside).  LABELMAP frames hold the
    segment numbers themselves.

    Examples
    --------
    >>> vol = read_dicom_seg("liver_seg.dcm")             # doctest: +SKIP
    >>> vol.shape, vol.voxel_counts(), vol.label_names     # doctest: +SKIP
    ((3, 512, 512), {1: 107098}, {1: 'Liver'})
    """
    from .volume import validate_spacing

    override = None if spacing is None else validate_spacing(spacing)
    p = Path(os.fspath(path))
    name = _name(p)
    ds = _dcmread(p)
    mod = _modality(ds)
    if mod != "SEG":
        hint = "; read its contours with read_rtstruct" if mod == "RTSTRUCT" else ""
        raise InputFileError(f"{name}: not a DICOM SEG (Modality {mod or 'missing'}){hint}")
    return _guarded(name, "SEG", _seg_from, ds, p, name, override)


def _seg_from(ds, p: Path, name: str, override):
    from .volume import SpacingWarning, Volume

    seg_type = str(ds.get("SegmentationType", "BINARY") or "BINARY").strip().upper()
    if seg_type not in ("BINARY", "FRACTIONAL", "LABELMAP"):
        raise InputFileError(f"{name}: Segmentation Type {seg_type!r} is not BINARY, "
                             "FRACTIONAL or LABELMAP")
    if "PixelData" not in ds:
        raise InputFileError(f"{name}: the SEG holds no pixel data")
    try:
        pix = np.asarray(ds.pixel_array)
    except Exception as exc:
        raise InputFileError(f"{name}: cannot decode the SEG's pixel data "
                             f"({_brief(exc)})") from None
    if pix.ndim == 2:
        pix = pix[None]
    if pix.ndim != 3:
        raise InputFileError(f"{name}: pixel data of shape {pix.shape}; a SEG has (frames, rows, "
                             "columns)")
    n_frames = pix.shape[0]

    shared = _first(ds, "SharedFunctionalGroupsSequence")
    per_frame = ds.get("PerFrameFunctionalGroupsSequence", None)
    if per_frame is not None and len(per_frame) != n_frames:
        raise InputFileError(f"{name}: {len(per_frame)} per-frame functional groups for "
                             f"{n_frames} frames")

    orients, positions, pixel_sp, segs = [], [], [], []
    for f in range(n_frames):
        o = _frame_attr(shared, per_frame, f, "PlaneOrientationSequence", "ImageOrientationPatient")
        if o is None:
            o = ds.get("ImageOrientationPatient", None)
        pos = _frame_attr(shared, per_frame, f, "PlanePositionSequence", "ImagePositionPatient")
        if pos is None and n_frames == 1:
            pos = ds.get("ImagePositionPatient", None)
        ps = _frame_attr(shared, per_frame, f, "PixelMeasuresSequence", "PixelSpacing")
        if ps is None:
            ps = ds.get("PixelSpacing", None)
        for value, what in ((o, "Image Orientation (Patient)"), (pos, "Image Position (Patient)"),
                            (ps, "Pixel Spacing")):
            if value is None:
                raise InputFileError(f"{name}: frame {f + 1} has no {what}")
        orients.append(_floats(o, 6, f"frame {f + 1}: Image Orientation (Patient)", name))
        positions.append(_floats(pos, 3, f"frame {f + 1}: Image Position (Patient)", name))
        pixel_sp.append(_floats(ps, 2, f"frame {f + 1}: Pixel Spacing", name))
        if seg_type != "LABELMAP":
            sn = _frame_attr(shared, per_frame, f, "SegmentIdentificationSequence",
                             "ReferencedSegmentNumber")
            if sn is None:
                raise InputFileError(f"{name}: frame {f + 1} has no Referenced Segment Number")
            try:
                segs.append(int(sn))
            except (TypeError, ValueError):
                raise InputFileError(f"{name}: frame {f + 1}: Referenced Segment Number "
                                     f"{sn!r} is not an integer") from None
    orients = np.array(orients)
    positions = np.array(positions)
    pixel_sp = np.array(pixel_sp)
    if np.abs(orients - orients[0]).max() > 1e-4:
        raise InputFileError(f"{name}: frames have different Image Orientation (Patient); "
                             "slicerecon needs parallel slices")
    if np.abs(pixel_sp - pixel_sp[0]).max() > DICOM_GAP_REL * pixel_sp[0].min():
        raise InputFileError(f"{name}: frames have different Pixel Spacing")
    if not np.all(pixel_sp[0] > 0):
        raise SpacingError(f"{name}: Pixel Spacing must be > 0; got {pixel_sp[0].tolist()}")
    row_dir, col_dir = orients[0, :3], orients[0, 3:]
    nr, nc = np.linalg.norm(row_dir), np.linalg.norm(col_dir)
    if nr < 0.5 or nc < 0.5:
        raise InputFileError(f"{name}: Image Orientation (Patient) {orients[0].tolist()} is "
                             "not two unit vectors")
    row_dir, col_dir = row_dir / nr, col_dir / nc
    normal = np.cross(row_dir, col_dir)
    dy, dx = (float(v) for v in pixel_sp[0])

    along = positions @ normal
    in_plane = positions @ np.column_stack([row_dir, col_dir])
    drift = np.abs(in_plane - in_plane[0]).max(axis=0)
    if np.any(drift > DICOM_GAP_REL * np.array([dx, dy])):
        raise InputFileError(f"{name}: frames are shifted in their plane by up to "
                             f"{drift.max():.3g} mm; slicerecon needs frames on one grid")
    plane = _group_planes(along)
    n_planes = int(plane.max()) + 1
    s = np.array([along[plane == k].min() for k in range(n_planes)])

    pm = _first(shared, "PixelMeasuresSequence")
    if pm is None and per_frame is not None:
        pm = _first(per_frame[0], "PixelMeasuresSequence")
    declared = None
    for key in ("SpacingBetweenSlices", "SliceThickness"):
        value = pm.get(key, None) if pm is not None else None
        if value is None:
            value = ds.get(key, None)
        try:
            v = float(value) if value is not None else None
        except (TypeError, ValueError):
            v = None
        if v is not None and math.isfinite(v) and v > 0:
            declared = (key, v)
            break
    if n_planes == 1:
        if override is None:
            if declared is None:
                dz = 1.0
                warnings.warn(f"{name}: all frames lie on one plane and the file gives no slice "
                              "spacing; assumed dz = 1 mm", SpacingWarning, stacklevel=4)
            else:
                dz = declared[1]
                warnings.warn(f"{name}: all frames lie on one plane; dz = {dz:g} mm from "
                              f"{declared[0]}", SpacingWarning, stacklevel=4)
        else:
            dz = override[0]
        k_of_plane = np.zeros(1, dtype=np.intp)
    else:
        gaps = np.diff(s)
        dz = float(gaps.min())
        k_float = (s - s[0]) / dz
        k_of_plane = np.rint(k_float).astype(np.intp)
        off = np.abs(k_float - k_of_plane)
        if np.any(off > DICOM_GAP_REL):
            i = int(np.argmax(off))
            raise SpacingError(
                f"{name}: slices at {s[i - 1]:.4g} and {s[i]:.4g} mm along the normal are "
                f"{s[i] - s[i - 1]:.4g} mm apart, not a multiple of the slice spacing "
                f"{dz:.4g} mm; slicerecon needs slices on a regular grid")
        if (declared is not None and declared[0] == "SpacingBetweenSlices"
                and abs(declared[1] - dz) > DICOM_GAP_REL * dz):
            warnings.warn(f"{name}: Spacing Between Slices is {declared[1]:g} mm but the frames "
                          f"are {dz:.4g} mm apart; used {dz:.4g} mm", DicomWarning, stacklevel=4)
    n_slices = int(k_of_plane[-1]) + 1
    k_of_frame = k_of_plane[plane]

    if seg_type == "FRACTIONAL":
        top = ds.get("MaximumFractionalValue", None)
        try:
            top = float(top) if top is not None else float(np.iinfo(pix.dtype).max)
        except (TypeError, ValueError):
            top = float(pix.max()) or 1.0
        masks = pix >= 0.5 * top
        warnings.warn(f"{name}: a FRACTIONAL SEG; voxels of value >= {0.5 * top:g} (half the "
                      f"maximum {top:g}) taken as inside", DicomWarning, stacklevel=4)
    else:
        masks = pix

    label_names = {}
    for item in ds.get("SegmentSequence", []) or []:
        try:
            num = int(item.SegmentNumber)
        except (AttributeError, TypeError, ValueError):
            continue
        text = str(item.get("SegmentLabel", "") or "").strip()
        if text:
            label_names[num] = text

    rows, cols = pix.shape[1:]
    if seg_type == "LABELMAP":
        top_label = int(masks.max()) if masks.size else 0
        labels = np.zeros((n_slices, rows, cols), dtype=np.min_scalar_type(max(top_label, 1)))
        labels[k_of_frame] = masks
    else:
        seg_arr = np.array(segs, dtype=np.int64)
        if np.any(seg_arr < 1):
            raise InputFileError(f"{name}: Referenced Segment Number must be >= 1; got "
                                 f"{int(seg_arr.min())}")
        labels = np.zeros((n_slices, rows, cols), dtype=np.min_scalar_type(int(seg_arr.max())))
        overlap = 0
        for f in np.lexsort((np.arange(n_frames), seg_arr)):  # by segment, later wins
            m = masks[f] != 0
            target = labels[k_of_frame[f]]
            overlap += int(np.count_nonzero(m & (target != 0) & (target != seg_arr[f])))
            target[m] = seg_arr[f]
        if overlap:
            warnings.warn(f"{name}: segments overlap in {overlap} voxel(s); the higher segment "
                          "number was kept there", DicomWarning, stacklevel=4)

    origin = positions[int(np.flatnonzero(plane == 0)[0])]
    origin = origin - (along[int(np.flatnonzero(plane == 0)[0])] - s[0]) * normal
    direction = np.column_stack([row_dir, col_dir, normal])
    if not labels.any():
        raise VolumeError(f"{name}: no foreground: every frame of the SEG is empty")
    return Volume.from_array(labels, spacing=override if override is not None else (dz, dy, dx),
                             origin=tuple(origin), direction=direction, label_names=label_names,
                             path=os.fspath(p))


def read_dicom_volume(path, *, spacing=None):
    """Read a DICOM file that holds a label map: a DICOM SEG.

    The entry that :func:`slicerecon.io.volume.read_volume` hands ``.dcm`` files (and
    extension-less files for which :func:`is_dicom_file` is true) to.

    Parameters
    ----------
    path : str or os.PathLike
    spacing : (3,) float, optional
        ``(dz, dy, dx)`` mm replacing the file's.

    Returns
    -------
    Volume
        As :func:`read_dicom_seg`.

    Raises
    ------
    InputFileError
        For an RTSTRUCT (its contours are read with :func:`read_rtstruct`; on the command
        line, ``--roi NAME``), for an image (CT, MR, ...: slicerecon needs a segmentation),
        for any other Modality, and for a file that is missing, not DICOM or corrupt.
    """
    p = Path(os.fspath(path))
    name = _name(p)
    mod = dicom_modality(p)
    if mod == "SEG":
        return read_dicom_seg(p, spacing=spacing)
    if mod == "RTSTRUCT":
        raise InputFileError(f"{name}: an RTSTRUCT holds contours, not a label map; read it with "
                             "read_rtstruct (on the command line: --roi NAME, and "
                             "'slicerecon info' lists the ROIs)")
    if mod in _IMAGE_MODALITIES:
        raise InputFileError(f"{name}: a {mod} image, not a segmentation; slicerecon reads "
                             "DICOM SEG and RTSTRUCT files")
    raise InputFileError(f"{name}: DICOM Modality {mod or 'missing'} is not a segmentation; "
                         "slicerecon reads DICOM SEG and RTSTRUCT files")
