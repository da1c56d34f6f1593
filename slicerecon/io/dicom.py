"""DICOM files, whatever they hold: what the RTSTRUCT and the SEG readers share.

Two kinds of DICOM object carry segmentations, and each has its reader:
:mod:`slicerecon.io.rtstruct` (closed planar contours of regions of interest) and
:mod:`slicerecon.io.seg` (label maps from DICOM SEG).  This module holds what both use:

* :func:`is_dicom_file`, the cheap test by the ``DICM`` prefix, and :func:`dicom_modality`;
* ``_dcmread``, a pydicom dataset of a path or a one-line
  :class:`~slicerecon.errors.InputFileError` (missing, a folder, not DICOM, no permission,
  corrupt), and ``_guarded``, which turns any error of pydicom's lazy parsing into one;
* ``_group_planes``, positions closer than ``DICOM_PLANE_ABS`` taken as one plane;
* :class:`DicomWarning`, for an assumption or a repair made while reading.

Every error is a :class:`~slicerecon.errors.SliceReconError` whose one-line message starts
with the file name.  pydicom is imported inside the functions that read, not with this
module.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, SliceReconError
from ..tolerances import DICOM_PLANE_ABS

__all__ = ["DicomWarning", "is_dicom_file", "dicom_modality"]


class DicomWarning(UserWarning):
    """A DICOM file was read with an assumption or a repair (overlapping segments,
    fractional masks thresholded, skipped contours, ...)."""


def _name(path) -> str:
    """The name that starts a message about ``path``: its basename, else the path itself."""
    name = Path(os.fspath(path)).name
    return name or os.fspath(path)


def _brief(exc: BaseException) -> str:
    """A library's exception as one line of at most 120 characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return (text[:117] + "...") if len(text) > 120 else text


def is_dicom_file(path) -> bool:
    """Whether ``path`` is a file that starts like a DICOM Part 10 file.

    True when the 4 bytes at offset 128 are ``DICM`` (the preamble and prefix every DICOM
    file written to disk carries); False for folders, missing files and other formats.
    Use it to send extension-less files to :func:`slicerecon.io.seg.read_dicom_volume`.
    """
    p = Path(os.fspath(path))
    try:
        with open(p, "rb") as fh:
            fh.seek(128)
            return fh.read(4) == b"DICM"
    except OSError:
        return False


def _dcmread(path, *, stop_before_pixels: bool = False):
    """The pydicom dataset of ``path``, or a one-line InputFileError.

    Parameters
    ----------
    path : str or os.PathLike
    stop_before_pixels : bool
        Leave the pixel data unread (an RTSTRUCT has none; a modality test needs none).

    Raises
    ------
    InputFileError
        If ``path`` is missing, a folder, not DICOM (no ``DICM`` prefix and no header, or
        neither Modality nor SOP Class UID), not readable, or corrupt.
    """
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
    """The Modality of a pydicom dataset, upper case; ``""`` when missing or malformed."""
    try:
        return str(ds.get("Modality", "") or "").strip().upper()
    except Exception:  # a malformed element
        return ""


def dicom_modality(path) -> str:
    """The Modality of a DICOM file (``"RTSTRUCT"``, ``"SEG"``, ``"CT"``, ...), upper case.

    The header is read without the pixel data; ``""`` when the file has no Modality.

    Raises
    ------
    InputFileError
        If ``path`` is missing, not a DICOM file, or corrupt.
    """
    return _modality(_dcmread(path, stop_before_pixels=True))


def _guarded(name: str, what: str, fn, *args):
    """``fn(*args)``, with any error that is not slicerecon's own as one InputFileError.

    pydicom parses lazily, so a missing attribute or a value it cannot convert (a malformed
    or truncated file) surfaces as an AttributeError, a ValueError, ... wherever a reader
    first touches it; this is the one place that turns those into
    ``"NAME: malformed or truncated WHAT (...)"``.

    Parameters
    ----------
    name : str
        The file's name, that starts the message.
    what : str
        What the file was read as (``"RTSTRUCT"``, ``"SEG"``).
    fn : callable
        The reader of the dataset; ``args`` are passed on.
    """
    try:
        return fn(*args)
    except SliceReconError:
        raise
    except Exception as exc:  # noqa: BLE001 - pydicom's lazy parsing raises many kinds
        raise InputFileError(f"{name}: malformed or truncated {what} ({_brief(exc)})") from None


def _group_planes(zs: np.ndarray) -> np.ndarray:
    """Plane index of each position along the slice normal.

    Parameters
    ----------
    zs : (n,) float
        Positions in mm (patient z of RTSTRUCT contours, frame positions along a SEG's
        normal), in any order.

    Returns
    -------
    (n,) intp ndarray
        ``plane[i]`` numbers the planes from 0 in ascending order: sorted positions closer
        than ``DICOM_PLANE_ABS`` = 1e-3 mm to the previous one share its plane.

    Examples
    --------
    >>> _group_planes(np.array([2.0, 0.0, 2.0004, 1.0])).tolist()
    [2, 0, 2, 1]
    """
    order = np.argsort(zs, kind="stable")
    new = np.concatenate([[True], np.diff(zs[order]) > DICOM_PLANE_ABS])
    plane = np.empty(len(zs), dtype=np.intp)
    plane[order] = np.cumsum(new) - 1
    return plane
