"""DICOM SEG input: a segmentation's frames as one label map :class:`Volume`.

A DICOM SEG (Segmentation Storage) is a multi-frame image whose frames are binary or
fractional masks of numbered segments (or, for a LABELMAP SEG, the segment numbers
themselves), each frame with its own plane position.  :func:`read_dicom_seg` builds from it
a :class:`~slicerecon.io.labelmap.Volume` label map with its frame geometry, in these steps:

1. the pixel data as ``(frames, rows, columns)`` (:func:`_frame_pixels`);
2. each frame's orientation, position, pixel spacing and segment number, from its own
   functional groups or the shared ones (:func:`_frame_table`);
3. the slice geometry the frames share: row, column and normal directions, pixel spacing,
   each frame's position along the normal (:func:`_frame_geometry`);
4. the slices: frames grouped by plane, and the regular grid the planes must lie on
   (:func:`_slice_spacing`);
5. the masks (:func:`_binary_masks`) placed into the label array, the higher segment number
   winning where segments overlap (:func:`_segment_labels`, :func:`_labelmap_labels`);
6. the names and colours of the segments (:func:`_segment_names`, :func:`_segment_colors`)
   and the origin (:func:`_seg_origin`).

:func:`read_dicom_volume` is the entry for any DICOM file that should become a volume (what
:func:`slicerecon.io.volume.read_volume` sends ``.dcm`` files to): a SEG does, an RTSTRUCT
is sent to :func:`~slicerecon.io.rtstruct.read_rtstruct` with a one-line error, anything
else is refused.  Every error is a :class:`~slicerecon.errors.SliceReconError` whose
one-line message starts with the file name.  Coordinates are DICOM patient coordinates, LPS
(x towards the patient's left, y posterior, z superior), in mm.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, SpacingError, VolumeError
from ..tolerances import DICOM_GAP_REL
from .dicom import (DicomWarning, _brief, _dcmread, _group_planes, _guarded, _modality, _name,
                    dicom_modality)
from .labelmap import SpacingWarning, Volume, validate_spacing

__all__ = ["read_dicom_seg", "read_dicom_volume"]

#: Modalities of DICOM objects that hold images rather than segmentations.
_IMAGE_MODALITIES = {"CT", "MR", "PT", "NM", "US", "CR", "DX", "MG", "XA", "RF", "OT", "SC"}

#: ``stacklevel`` of the reader's warnings: they name the caller of :func:`read_dicom_seg`
#: (``_seg_from`` < ``_guarded`` < ``read_dicom_seg`` < its caller).
_WARN_LEVEL = 4


def read_dicom_seg(path, *, spacing=None):
    """Read a DICOM SEG into a label map :class:`~slicerecon.io.labelmap.Volume`.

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
    override = None if spacing is None else validate_spacing(spacing)
    p = Path(os.fspath(path))
    name = _name(p)
    ds = _dcmread(p)
    mod = _modality(ds)
    if mod != "SEG":
        hint = "; read its contours with read_rtstruct" if mod == "RTSTRUCT" else ""
        raise InputFileError(f"{name}: not a DICOM SEG (Modality {mod or 'missing'}){hint}")
    return _guarded(name, "SEG", _seg_from, ds, p, name, override)


def _seg_from(ds, p: Path, name: str, override) -> Volume:
    """The label map :class:`Volume` of a SEG dataset: the steps of the module docstring.

    Parameters
    ----------
    ds : pydicom.Dataset
        Of Modality SEG, with its pixel data.
    p : Path
        Its file, the volume's ``path``.
    name : str
        The file's name, that starts every message.
    override : tuple of 3 float or None
        ``(dz, dy, dx)`` mm replacing the file's spacing.

    Returns, raises and warns as :func:`read_dicom_seg`; the checks run in the order of the
    steps, so a file with several faults is refused for the first.
    """
    seg_type = _segmentation_type(ds, name)
    pix = _frame_pixels(ds, name)
    shared, per_frame = _functional_groups(ds, pix.shape[0], name)
    orients, positions, pixel_sp, segs = _frame_table(ds, shared, per_frame, pix.shape[0],
                                                       seg_type, name)
    row_dir, col_dir, normal, (dy, dx), along = _frame_geometry(orients, positions, pixel_sp,
                                                                name)
    plane = _group_planes(along)
    s = np.array([along[plane == k].min() for k in range(int(plane.max()) + 1)])
    declared = _declared_slice_spacing(ds, shared, per_frame)
    dz, k_of_plane, note = _slice_spacing(s, declared, override, name)
    notes = []
    if note is not None:
        warnings.warn(note, stacklevel=_WARN_LEVEL)
        notes.append(str(note))
    masks, note = _binary_masks(pix, ds, seg_type, name)
    if note is not None:
        warnings.warn(note, stacklevel=_WARN_LEVEL)
        notes.append(str(note))
    label_names = _segment_names(ds)

    n_slices = int(k_of_plane[-1]) + 1
    k_of_frame = k_of_plane[plane]
    if seg_type == "LABELMAP":
        labels = _labelmap_labels(masks, k_of_frame, n_slices)
    else:
        labels, overlap = _segment_labels(masks, segs, k_of_frame, n_slices, name)
        if overlap:
            notes.append(f"{name}: segments overlap in {overlap} voxel(s); the higher "
                         "segment number was kept there")
            warnings.warn(notes[-1], DicomWarning, stacklevel=_WARN_LEVEL)

    origin = _seg_origin(positions, along, plane, s, normal)
    direction = np.column_stack([row_dir, col_dir, normal])
    if not labels.any():
        raise VolumeError(f"{name}: no foreground: every frame of the SEG is empty")
    return Volume.from_array(labels, spacing=override if override is not None else (dz, dy, dx),
                             origin=tuple(origin), direction=direction, label_names=label_names,
                             path=os.fspath(p), space="LPS",
                             label_colors=_segment_colors(ds), assumed=notes)


# --------------------------------------------------------------------------------------
# the frames
# --------------------------------------------------------------------------------------


def _segmentation_type(ds, name: str) -> str:
    """The Segmentation Type, upper case: BINARY (the default), FRACTIONAL or LABELMAP.

    Raises
    ------
    InputFileError
        For any other type.
    """
    seg_type = str(ds.get("SegmentationType", "BINARY") or "BINARY").strip().upper()
    if seg_type not in ("BINARY", "FRACTIONAL", "LABELMAP"):
        raise InputFileError(f"{name}: Segmentation Type {seg_type!r} is not BINARY, "
                             "FRACTIONAL or LABELMAP")
    return seg_type


def _frame_pixels(ds, name: str) -> np.ndarray:
    """The SEG's pixel data as ``(F, R, C)``: frames, rows, columns.

    A single frame (which pydicom decodes as ``(R, C)``) gets its frame axis back.

    Raises
    ------
    InputFileError
        If there is no pixel data, it cannot be decoded, or it is not one or several 2D
        frames.
    """
    if "PixelData" not in ds:
        raise InputFileError(f"{name}: the SEG holds no pixel data")
    _check_pixel_claim(ds, name)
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
    return pix


def _check_pixel_claim(ds, name: str) -> None:
    """Before the pixels are decoded: the frames the header claims fit in memory, and
    uncompressed pixel data holds every byte they need.

    Raises
    ------
    VolumeError
        Rows x Columns x Number of Frames exceeds :func:`~slicerecon.io.payload.memory_budget`.
    InputFileError
        Uncompressed pixel data shorter than the header promises.
    """
    from .payload import _short, check_claim

    try:
        rows, cols = int(ds.Rows), int(ds.Columns)
        frames = int(ds.get("NumberOfFrames", 1) or 1)
        bits = int(ds.get("BitsAllocated", 8) or 8)
    except (TypeError, ValueError, AttributeError):
        return  # pydicom's decoder names what is missing
    # decoded, every pixel takes at least one byte
    check_claim(name, (frames, rows, cols), max(1, bits // 8), what="pixels (frames x rows x "
                "columns)")
    if ds.file_meta.get("TransferSyntaxUID", None) is None or \
            ds.file_meta.TransferSyntaxUID.is_compressed:
        return
    need = (rows * cols * frames * bits + 7) // 8
    have = len(ds.PixelData)
    if have < need:
        raise _short(name, need, have)


def _first(seq_owner, keyword):
    """First item of a sequence attribute, or None."""
    if seq_owner is None:
        return None
    seq = seq_owner.get(keyword, None)
    if not seq:
        return None
    return seq[0]


def _functional_groups(ds, n_frames: int, name: str):
    """The Shared Functional Groups item and the Per-frame Functional Groups Sequence.

    Returns
    -------
    shared : pydicom.Dataset or None
        The first (only) item of the Shared Functional Groups Sequence.
    per_frame : pydicom.Sequence or None
        One item per frame, where the file has the sequence.

    Raises
    ------
    InputFileError
        If the per-frame sequence does not hold one item per frame.
    """
    shared = _first(ds, "SharedFunctionalGroupsSequence")
    per_frame = ds.get("PerFrameFunctionalGroupsSequence", None)
    if per_frame is not None and len(per_frame) != n_frames:
        raise InputFileError(f"{name}: {len(per_frame)} per-frame functional groups for "
                             f"{n_frames} frames")
    return shared, per_frame


def _frame_attr(shared, per_frame, f: int, group: str, attr: str):
    """``group[0].attr`` from frame ``f``'s functional groups, else from the shared ones."""
    for owner in (per_frame[f] if per_frame is not None and f < len(per_frame) else None, shared):
        item = _first(owner, group)
        if item is not None and attr in item:
            return item.get(attr)
    return None


def _floats(value, n: int, what: str, name: str) -> np.ndarray:
    """``(n,)`` float: a multi-valued attribute ``what``, checked to be ``n`` finite numbers.

    Raises
    ------
    InputFileError
        If it is not ``n`` numbers, or not all finite.
    """
    try:
        arr = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError):
        raise InputFileError(f"{name}: {what} is not {n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputFileError(f"{name}: {what} must be {n} finite numbers; got {list(value)}")
    return arr


def _frame_plane(ds, shared, per_frame, f: int, n_frames: int, name: str):
    """Frame ``f``'s Image Orientation, Image Position (Patient) and Pixel Spacing.

    Each comes from the frame's functional groups, else the shared ones, else the top
    level of the dataset (the position only for a single-frame SEG).

    Returns
    -------
    orientation : (6,) float ndarray
        The row direction then the column direction.
    position : (3,) float ndarray
        Patient mm of the frame's first pixel.
    pixel_spacing : (2,) float ndarray
        Row spacing then column spacing, mm.

    Raises
    ------
    InputFileError
        If one is missing or is not finite numbers of the right count.
    """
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
    return (_floats(o, 6, f"frame {f + 1}: Image Orientation (Patient)", name),
            _floats(pos, 3, f"frame {f + 1}: Image Position (Patient)", name),
            _floats(ps, 2, f"frame {f + 1}: Pixel Spacing", name))


def _frame_segment(shared, per_frame, f: int, name: str) -> int:
    """Frame ``f``'s Referenced Segment Number (BINARY and FRACTIONAL SEGs).

    Raises
    ------
    InputFileError
        If it is missing or not an integer.
    """
    sn = _frame_attr(shared, per_frame, f, "SegmentIdentificationSequence",
                     "ReferencedSegmentNumber")
    if sn is None:
        raise InputFileError(f"{name}: frame {f + 1} has no Referenced Segment Number")
    try:
        return int(sn)
    except (TypeError, ValueError):
        raise InputFileError(f"{name}: frame {f + 1}: Referenced Segment Number "
                             f"{sn!r} is not an integer") from None


def _frame_table(ds, shared, per_frame, n_frames: int, seg_type: str, name: str):
    """The plane and segment of every frame, read frame by frame.

    Returns
    -------
    orients : (F, 6) float ndarray
    positions : (F, 3) float ndarray
    pixel_sp : (F, 2) float ndarray
        As :func:`_frame_plane`, one row per frame.
    segs : list of F int
        Each frame's segment number (:func:`_frame_segment`); empty for a LABELMAP SEG,
        whose frames hold the numbers themselves.

    Raises
    ------
    InputFileError
        For the first frame, in order, that lacks one of them or holds a malformed one.
    """
    orients, positions, pixel_sp, segs = [], [], [], []
    for f in range(n_frames):
        o, pos, ps = _frame_plane(ds, shared, per_frame, f, n_frames, name)
        orients.append(o)
        positions.append(pos)
        pixel_sp.append(ps)
        if seg_type != "LABELMAP":
            segs.append(_frame_segment(shared, per_frame, f, name))
    return np.array(orients), np.array(positions), np.array(pixel_sp), segs


# --------------------------------------------------------------------------------------
# the slice geometry
# --------------------------------------------------------------------------------------


def _frame_geometry(orients: np.ndarray, positions: np.ndarray, pixel_sp: np.ndarray,
                    name: str):
    """The slice geometry the frames share, checked.

    Parameters
    ----------
    orients : (F, 6) float
    positions : (F, 3) float
    pixel_sp : (F, 2) float
        As :func:`_frame_table` returns them.
    name : str
        The file's name, for messages.

    Returns
    -------
    row_dir, col_dir : (3,) float ndarray
        Unit vectors: the way the column index grows (first triple of Image Orientation
        (Patient)), the way the row index grows (second triple).
    normal : (3,) float ndarray
        ``row_dir x col_dir``, the slice normal.
    (dy, dx) : tuple of 2 float
        Row spacing and column spacing, mm.
    along : (F,) float ndarray
        Each frame's position along ``normal``, mm.

    Raises
    ------
    InputFileError
        If the frames' orientations differ by more than 1e-4 or their pixel spacings by
        more than ``DICOM_GAP_REL``, if the orientation is not two unit vectors (their norms
        must be >= 0.5: they are normalised), or if the frames are shifted in their plane by
        more than ``DICOM_GAP_REL`` of a pixel.
    SpacingError
        If the pixel spacing is not > 0.

    Examples
    --------
    >>> o = np.array([[0., 1., 0., 0., 0., 1.]] * 2)        # sagittal: rows along +y, +z
    >>> pos = np.array([[5., 0., 0.], [7., 0., 0.]])
    >>> r, c, n, (dy, dx), along = _frame_geometry(o, pos, np.array([[2., 1.]] * 2), "s.dcm")
    >>> n.tolist(), (dy, dx), along.tolist()
    ([1.0, 0.0, 0.0], (2.0, 1.0), [5.0, 7.0])
    """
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
    return row_dir, col_dir, normal, (dy, dx), along


def _declared_slice_spacing(ds, shared, per_frame) -> tuple[str, float] | None:
    """The slice spacing the file states: ``("SpacingBetweenSlices", v)``, else
    ``("SliceThickness", v)``, else None.

    Each is looked up in the shared Pixel Measures (else the first frame's), then at the
    top level of the dataset; a value that is missing, not a number or not > 0 is passed
    over.
    """
    pm = _first(shared, "PixelMeasuresSequence")
    if pm is None and per_frame is not None:
        pm = _first(per_frame[0], "PixelMeasuresSequence")
    for key in ("SpacingBetweenSlices", "SliceThickness"):
        value = pm.get(key, None) if pm is not None else None
        if value is None:
            value = ds.get(key, None)
        try:
            v = float(value) if value is not None else None
        except (TypeError, ValueError):
            v = None
        if v is not None and math.isfinite(v) and v > 0:
            return key, v
    return None


def _slice_spacing(s: np.ndarray, declared, override, name: str):
    """The slice spacing dz and each plane's slice index on the grid ``s[0] + k dz``.

    Parameters
    ----------
    s : (P,) float
        The planes' positions along the normal, ascending, at least 1e-3 mm apart.
    declared : tuple of (str, float) or None
        As :func:`_declared_slice_spacing`.
    override : tuple of 3 float or None
        The caller's ``(dz, dy, dx)``; its dz is used only when there is one plane.
    name : str
        The file's name, for messages.

    Returns
    -------
    dz : float
        The smallest gap between planes; for one plane, the override, else the declared
        spacing, else 1 mm.
    k_of_plane : (P,) intp ndarray
        Slice index of each plane; slices between them are empty.
    warning : Warning or None
        For the caller to issue: a :class:`~slicerecon.io.labelmap.SpacingWarning` when
        one plane leaves dz to be assumed, a :class:`~slicerecon.io.dicom.DicomWarning`
        when Spacing Between Slices disagrees with the positions by more than
        ``DICOM_GAP_REL`` (the positions win).

    Raises
    ------
    SpacingError
        If a plane lies off the grid by more than ``DICOM_GAP_REL`` of dz; the message
        names the two positions whose gap breaks it.

    Examples
    --------
    >>> dz, k, w = _slice_spacing(np.array([0.0, 2.0, 6.0]), None, None, "s.dcm")
    >>> dz, k.tolist(), w
    (2.0, [0, 1, 3], None)
    """
    note = None
    if len(s) == 1:
        if override is None:
            if declared is None:
                dz = 1.0
                note = SpacingWarning(f"{name}: all frames lie on one plane and the file gives "
                                      "no slice spacing; assumed dz = 1 mm")
            else:
                dz = declared[1]
                note = SpacingWarning(f"{name}: all frames lie on one plane; dz = {dz:g} mm "
                                      f"from {declared[0]}")
        else:
            dz = override[0]
        return dz, np.zeros(1, dtype=np.intp), note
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
        note = DicomWarning(f"{name}: Spacing Between Slices is {declared[1]:g} mm but the "
                            f"frames are {dz:.4g} mm apart; used {dz:.4g} mm")
    return dz, k_of_plane, note


def _seg_origin(positions: np.ndarray, along: np.ndarray, plane: np.ndarray, s: np.ndarray,
                normal: np.ndarray) -> np.ndarray:
    """``(3,)`` float: the patient position of voxel ``(0, 0, 0)``.

    The Image Position (Patient) of the first frame on the first plane, moved along the
    normal to that plane's position ``s[0]`` (frames of one plane may differ by up to
    ``DICOM_PLANE_ABS``).
    """
    first = int(np.flatnonzero(plane == 0)[0])
    return positions[first] - (along[first] - s[0]) * normal


# --------------------------------------------------------------------------------------
# the segments
# --------------------------------------------------------------------------------------


def _binary_masks(pix: np.ndarray, ds, seg_type: str, name: str):
    """The frames as masks: a FRACTIONAL SEG thresholded, the others as they are.

    Returns
    -------
    masks : (F, R, C) ndarray
        For FRACTIONAL, bool: ``value >= max / 2`` with ``max`` the Maximum Fractional
        Value (else the largest value of the pixel type); for BINARY, the 0/1 frames; for
        LABELMAP, the segment numbers.
    warning : DicomWarning or None
        For a FRACTIONAL SEG, the threshold that was used, for the caller to issue.

    Examples
    --------
    >>> pix = np.array([[[0, 99, 100, 200]]], dtype=np.uint8)
    >>> masks, w = _binary_masks(pix, {"MaximumFractionalValue": 200}, "FRACTIONAL", "f.dcm")
    >>> masks.astype(int).tolist(), str(w)
    ([[[0, 0, 1, 1]]], 'f.dcm: a FRACTIONAL SEG; voxels of value >= 100 (half the maximum 200) taken as inside')
    """
    if seg_type != "FRACTIONAL":
        return pix, None
    top = ds.get("MaximumFractionalValue", None)
    try:
        top = float(top) if top is not None else float(np.iinfo(pix.dtype).max)
    except (TypeError, ValueError):
        top = float(pix.max()) or 1.0
    note = DicomWarning(f"{name}: a FRACTIONAL SEG; voxels of value >= {0.5 * top:g} (half the "
                        f"maximum {top:g}) taken as inside")
    return pix >= 0.5 * top, note


def _segment_names(ds) -> dict[int, str]:
    """Segment Label of each Segment Number of the Segment Sequence, where it has one.

    Items without a usable number, and empty labels, are left out; labels are stripped.
    """
    label_names = {}
    for item in ds.get("SegmentSequence", []) or []:
        try:
            num = int(item.SegmentNumber)
        except (AttributeError, TypeError, ValueError):
            continue
        text = str(item.get("SegmentLabel", "") or "").strip()
        if text:
            label_names[num] = text
    return label_names


def _segment_colors(ds) -> dict[int, tuple[int, int, int]]:
    """Recommended Display CIELab Value of each segment, as sRGB 0-255.

    DICOM scales L* (0-100) and a*, b* (-128-127) to 0-65535 (PS3.3 C.10.7.1.1); the
    conversion to sRGB takes the D65 white point, as DCMTK's and dcmjs's do, and clips a
    colour outside the sRGB gamut.  Items without a usable number or value are left out.
    """
    out = {}
    for item in ds.get("SegmentSequence", []) or []:
        try:
            num = int(item.SegmentNumber)
            v = np.array([float(x) for x in item.RecommendedDisplayCIELabValue])
        except (AttributeError, TypeError, ValueError):
            continue
        if v.shape != (3,) or not np.all(np.isfinite(v)) or v.min() < 0 or v.max() > 65535:
            continue
        lab = np.array([v[0] * 100.0 / 65535.0, v[1] * 255.0 / 65535.0 - 128.0,
                        v[2] * 255.0 / 65535.0 - 128.0])
        from skimage.color import lab2rgb

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # out of gamut: clipped, as said
            rgb = np.clip(lab2rgb(lab[None, None])[0, 0], 0.0, 1.0)
        out[num] = tuple(int(c) for c in np.round(rgb * 255))
    return out


def _labelmap_labels(masks: np.ndarray, k_of_frame: np.ndarray, n_slices: int) -> np.ndarray:
    """``(Z, R, C)`` label array of a LABELMAP SEG: each frame copied to its slice.

    The dtype is the smallest unsigned type that holds the largest label; slices that no
    frame covers are 0.

    Examples
    --------
    >>> _labelmap_labels(np.array([[[3, 0]], [[0, 7]]]), np.array([0, 2]), 3).tolist()
    [[[3, 0]], [[0, 0]], [[0, 7]]]
    """
    rows, cols = masks.shape[1:]
    top_label = int(masks.max()) if masks.size else 0
    labels = np.zeros((n_slices, rows, cols), dtype=np.min_scalar_type(max(top_label, 1)))
    labels[k_of_frame] = masks
    return labels


def _segment_labels(masks: np.ndarray, segs, k_of_frame: np.ndarray, n_slices: int,
                    name: str) -> tuple[np.ndarray, int]:
    """``(Z, R, C)`` label array of a BINARY or FRACTIONAL SEG, and its overlaps.

    Parameters
    ----------
    masks : (F, R, C)
        The frames' masks (non-zero is inside).
    segs : list of F int
        Each frame's segment number.
    k_of_frame : (F,) int
        Each frame's slice index.
    n_slices : int
    name : str
        The file's name, for messages.

    Returns
    -------
    labels : (n_slices, R, C) ndarray
        The segment number of each voxel, 0 outside every segment, in the smallest unsigned
        type that holds the largest number.  Frames are placed by segment number (and by
        frame order within one), so where segments overlap the higher number wins.
    overlap : int
        How many times a frame overwrote a voxel of another segment.

    Raises
    ------
    InputFileError
        If a segment number is < 1.

    Examples
    --------
    >>> masks = np.array([[[1, 1, 0]], [[0, 1, 1]]])
    >>> labels, overlap = _segment_labels(masks, [2, 1], np.array([0, 0]), 1, "s.dcm")
    >>> labels.tolist(), overlap
    ([[[2, 2, 1]]], 1)
    """
    rows, cols = masks.shape[1:]
    seg_arr = np.array(segs, dtype=np.int64)
    if np.any(seg_arr < 1):
        raise InputFileError(f"{name}: Referenced Segment Number must be >= 1; got "
                             f"{int(seg_arr.min())}")
    labels = np.zeros((n_slices, rows, cols), dtype=np.min_scalar_type(int(seg_arr.max())))
    overlap = 0
    for f in np.lexsort((np.arange(len(seg_arr)), seg_arr)):  # by segment, later wins
        m = masks[f] != 0
        target = labels[k_of_frame[f]]
        overlap += int(np.count_nonzero(m & (target != 0) & (target != seg_arr[f])))
        target[m] = seg_arr[f]
    return labels, overlap


# --------------------------------------------------------------------------------------
# any DICOM file as a volume
# --------------------------------------------------------------------------------------


def read_dicom_volume(path, *, spacing=None):
    """Read a DICOM file that holds a label map: a DICOM SEG.

    The entry that :func:`slicerecon.io.volume.read_volume` hands ``.dcm`` files (and
    extension-less files for which :func:`~slicerecon.io.dicom.is_dicom_file` is true) to.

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
        For an RTSTRUCT (its contours are read with :func:`~slicerecon.io.rtstruct.read_rtstruct`; on the command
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
