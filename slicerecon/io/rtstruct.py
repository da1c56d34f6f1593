"""DICOM RTSTRUCT input: the closed planar contours of each region of interest.

An RTSTRUCT (radiotherapy structure set) holds, for each region of interest (ROI), a set of
closed planar contours in patient millimetres.  :func:`read_rtstruct` reads them as they
are, without rasterising, into an :class:`RTStruct` of :class:`Roi`; :func:`select_roi`
picks one by name or number; :func:`slicerecon.contours.slices.roi_contours` hands an ROI's
loops to the loft.  :func:`rtstruct_of` is the one read that both decides whether a file is
an RTSTRUCT and reads it.

Every error is a :class:`~slicerecon.errors.SliceReconError` whose one-line message starts
with the file name.  Coordinates are DICOM patient coordinates, LPS (x towards the
patient's left, y posterior, z superior), in mm.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, LabelError
from ..tolerances import DICOM_GAP_REL, DICOM_PLANE_ABS
from .dicom import (DicomWarning, _dcmread, _group_planes, _guarded, _modality, _name,
                    dicom_modality, is_dicom_file)

__all__ = [
    "Roi",
    "RTStruct",
    "read_rtstruct",
    "rtstruct_of",
    "is_rtstruct",
    "select_roi",
    "default_sample_spacing",
    "one_plane_left_out",
    "SAMPLE_SPACING_RANGE",
]

#: Default sample spacing of RTSTRUCT contours: the median over an ROI's contours of
#: (perimeter / number of points), clipped to this range in mm.
SAMPLE_SPACING_RANGE = (0.25, 2.0)


def one_plane_left_out(src: str, number: int, name: str) -> str:
    """The one line that says an ROI is left out of "every ROI" for spanning one plane only
    (the CLI's warning and the batch's ``skipped`` row).

    >>> one_plane_left_out("rt.dcm", 7, "Marker")
    "rt.dcm: ROI 7 ('Marker') has contours on one plane only; no surface spans one plane: left out"
    """
    return (f"{src}: ROI {number} ({name!r}) has contours on one plane only; no surface "
            "spans one plane: left out")


def is_rtstruct(path) -> bool:
    """Whether ``path`` is a DICOM RTSTRUCT file, by content (what the commands decide by).

    Raises what :func:`dicom_modality` raises for a DICOM file it cannot read.
    """
    return Path(path).is_file() and is_dicom_file(path) and dicom_modality(path) == "RTSTRUCT"


# --------------------------------------------------------------------------------------
# the structure set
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
    """The ROIs that can be chosen, for a message: ``'GTV' (1), 'CTV' (2)``, or ``none``."""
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


# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------


def _contour_points(c, where: str) -> np.ndarray:
    """``(n, 3)`` float: a Contour Sequence item's Contour Data as ``(x, y, z)`` mm points.

    Raises
    ------
    InputFileError
        If the data is missing, not numbers, not a multiple of 3 long, or not finite;
        the message starts with ``where`` (file, ROI and contour).
    """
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
    """A contour's ``(n, 2)`` loop and its z; an error for one that is not on an axial plane.

    Parameters
    ----------
    pts : (n, 3) float
        The contour's points, patient mm.
    where : str
        File, ROI and contour, to start a message.

    Returns
    -------
    loop : (n, 2) float ndarray
        ``(x, y)`` of the points, C-contiguous.
    z : float
        The median z of the points.

    Raises
    ------
    InputFileError
        If the points' z span more than ``DICOM_PLANE_ABS``: planar but not axial (the
        message gives the plane normal, its sign fixed so that the first non-zero of
        z, y, x is positive) or not planar at all.
    """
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
    """ROI Display Color of an ROI Contour item as ``(r, g, b)``, or None when absent or
    malformed."""
    raw = item.get("ROIDisplayColor", None) if item is not None else None
    if raw is None:
        return None
    try:
        rgb = tuple(int(v) for v in raw)
    except (TypeError, ValueError):
        return None
    return rgb if len(rgb) == 3 else None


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


def _roi_table(ds) -> tuple[dict[int, str], dict[int, list]]:
    """The ROIs of a structure set: names by number, and the ROI Contour items of each.

    Parameters
    ----------
    ds : pydicom.Dataset
        An RTSTRUCT.

    Returns
    -------
    names : dict of int to str
        ROI Name of each ROI Number of the Structure Set ROI Sequence (``"ROI N"`` when it
        has none); the first item wins where a number repeats.
    contours_of : dict of int to list
        The ROI Contour Sequence items that refer to each ROI number, in file order; the
        numbers need not all be in ``names``.
    """
    names: dict[int, str] = {}
    for item in ds.get("StructureSetROISequence", []) or []:
        num = int(item.ROINumber)
        names.setdefault(num, str(item.get("ROIName", "") or f"ROI {num}").strip())
    contours_of: dict[int, list] = {}
    for item in ds.get("ROIContourSequence", []) or []:
        num = int(item.ReferencedROINumber)
        contours_of.setdefault(num, []).append(item)
    return names, contours_of


def _roi_loops(items, roi_name: str, name: str) -> tuple[list, list, dict[str, int]]:
    """The closed planar loops of one ROI, with their z, and what was skipped.

    Parameters
    ----------
    items : list of pydicom.Dataset
        The ROI's ROI Contour items.
    roi_name : str
        For messages.
    name : str
        The file's name, for messages.

    Returns
    -------
    loops : list of (n, 2) float ndarray, read-only
        One per CLOSED_PLANAR contour of at least 3 distinct points, in file order, the
        closing point dropped where the file repeats it.
    zs : list of float
        The z of each loop, mm.
    skipped : dict of str to int
        Contours not read: by geometric type (``"POINT"``, ``"OPEN_PLANAR"``, ...,
        ``"untyped"``), and ``"degenerate"`` for closed ones of fewer than 3 distinct points.

    Raises
    ------
    InputFileError
        As :func:`_contour_points` and :func:`_axial_loop`.
    """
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
    return loops, zs, skipped


def _planes(loops: list, zs: list) -> tuple[np.ndarray, tuple]:
    """Loops grouped in planes by z, as :class:`Roi` holds them.

    Parameters
    ----------
    loops : list of (n, 2) float ndarray
    zs : list of float
        The z of each loop, mm.

    Returns
    -------
    z : (P,) float ndarray, read-only
        The median z of each plane's loops, ascending (planes by :func:`_group_planes`).
    grouped : tuple of P tuples of (n, 2) float ndarray
        The loops of each plane, in their given order.

    Examples
    --------
    >>> sq = np.zeros((4, 2))
    >>> z, grouped = _planes([sq, sq, sq], [1.0, 0.0, 1.0002])
    >>> z.tolist(), [len(g) for g in grouped]
    ([0.0, 1.0001], [1, 2])
    """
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
    return z, grouped


def _rtstruct_from(ds, p: Path, name: str) -> RTStruct:
    """The :class:`RTStruct` of an RTSTRUCT dataset: every ROI, by ROI number.

    Parameters
    ----------
    ds : pydicom.Dataset
        Of Modality RTSTRUCT.
    p : Path
        Its file, stored in each :class:`Roi` and the result.
    name : str
        The file's name, for messages.

    Raises
    ------
    InputFileError
        If no ROI has closed planar contours (the message counts what was skipped), or as
        :func:`_roi_loops`.

    Warns
    -----
    DicomWarning
        For each ROI with closed planar contours whose other contours were skipped.
    """
    names, contours_of = _roi_table(ds)
    rois = []
    for num in sorted(set(names) | set(contours_of)):
        roi_name = names.get(num, f"ROI {num}")
        items = contours_of.get(num, [])
        color = next((c for c in (_color(i) for i in items) if c is not None), None)
        loops, zs, skipped = _roi_loops(items, roi_name, name)
        z, grouped = _planes(loops, zs)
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
