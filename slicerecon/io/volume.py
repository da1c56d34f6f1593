"""Reading segmented slice stacks into one :class:`~slicerecon.io.labelmap.Volume`.

:func:`read_volume` is the one entry for every input format: it sends a file by its
extension to its reader here (multi-page TIFF, a folder of TIFF or PNG slices, NIfTI, NRRD
and MetaImage through SimpleITK, ``.npy``) and a ``.dcm`` file, or an extension-less file
that starts like DICOM, to :func:`slicerecon.io.seg.read_dicom_volume` (a DICOM SEG; an
RTSTRUCT gets a one-line error that points to
:func:`~slicerecon.io.rtstruct.read_rtstruct`).  Every reader hands its array to the same
validation (the rules are in :mod:`slicerecon.io.labelmap`, which holds :class:`Volume`;
it is re-exported here with :func:`validate_spacing` and :class:`SpacingWarning`).

Errors are :class:`~slicerecon.errors.InputFileError` (missing, unreadable or unsupported
file), :class:`~slicerecon.errors.VolumeError` (content) and
:class:`~slicerecon.errors.SpacingError` (spacing); each message is one line that starts
with the file name.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, VolumeError
from .dicom import is_dicom_file
from .labelmap import _SPACING_HINT, SpacingWarning, Volume, _display_name, validate_spacing
from .seg import read_dicom_volume
from .slicer_seg import is_slicer_segmentation, slicer_segmentation_fields

__all__ = [
    "Volume",
    "SpacingWarning",
    "read_volume",
    "validate_spacing",
    "SUPPORTED_EXTENSIONS",
]

#: File extensions :func:`read_volume` reads, and the reader each goes to.  A folder of
#: ``.tif``/``.tiff``/``.png`` slices is read too.
SUPPORTED_EXTENSIONS = {
    ".tif": "tiff",
    ".tiff": "tiff",
    ".png": "png",
    ".nii": "itk",
    ".nii.gz": "itk",
    ".nrrd": "itk",
    ".nhdr": "itk",
    ".mha": "itk",
    ".mhd": "itk",
    ".npy": "npy",
}

_SLICE_EXTENSIONS = (".tif", ".tiff", ".png")

#: Millimetres per unit, for the length units found in TIFF and ImageJ metadata.
_UNIT_MM = {
    "nm": 1e-6,
    "nanometer": 1e-6,
    "nanometre": 1e-6,
    "um": 1e-3,
    "micron": 1e-3,
    "microns": 1e-3,
    "micrometer": 1e-3,
    "micrometre": 1e-3,
    "mm": 1.0,
    "millimeter": 1.0,
    "millimetre": 1.0,
    "cm": 10.0,
    "centimeter": 10.0,
    "centimetre": 10.0,
    "m": 1000.0,
    "meter": 1000.0,
    "metre": 1000.0,
    "inch": 25.4,
    "in": 25.4,
}

#: ImageJ's words for "no calibration".
_UNCALIBRATED_UNITS = {"", "pixel", "pixels", "px"}

#: Resolutions in dots per inch that image editors write as a placeholder, not a
#: measurement.
_PLACEHOLDER_DPI = (72.0, 96.0)

# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------


def _extension(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".nii.gz"):
        return ".nii.gz"
    return path.suffix.lower()


def _supported_list() -> str:
    return (", ".join(SUPPORTED_EXTENSIONS) + ", .dcm (DICOM SEG), "
            "or a folder of .tif/.tiff/.png slices")


def read_volume(path, *, spacing=None) -> Volume:
    """Read a segmented slice stack into a :class:`Volume`.

    Parameters
    ----------
    path : str or os.PathLike
        A multi-page TIFF (``.tif``, ``.tiff``), a folder of 2D ``.tif``/``.tiff``/``.png``
        slices (sorted naturally: ``slice2`` before ``slice10``), NIfTI (``.nii``,
        ``.nii.gz``), NRRD (``.nrrd``, ``.nhdr``), MetaImage (``.mha``, ``.mhd``), a
        ``.npy`` array ``(Z, Y, X)``, or a DICOM SEG (``.dcm``, or a file of another
        extension that starts like DICOM: :func:`~slicerecon.io.seg.read_dicom_volume`).
    spacing : (3,) float, optional
        ``(dz, dy, dx)`` in mm, replacing whatever the file says.

    Returns
    -------
    Volume

    Raises
    ------
    InputFileError
        If the file is missing, of an unsupported type, or cannot be read.
    VolumeError
        If its content is not a usable label map (2D, empty, colour, fractional, ...).
    SpacingError
        If ``spacing`` (or the file's own spacing, when no override is given) is not 3
        finite numbers > 0.

    Warns
    -----
    SpacingWarning
        When the file carries no spacing and none is given: 1 mm is assumed.

    Notes
    -----
    Spacing, origin and direction:

    * NIfTI, NRRD, MetaImage: as SimpleITK reads them (``GetSpacing`` is ``(x, y, z)`` and
      is reversed to ``(dz, dy, dx)``), in ITK's LPS frame (``space = "LPS"``). A 3D
      Slicer segmentation (``.seg.nrrd``, or a NRRD with ``SegmentN_`` header fields) is
      read by :func:`slicerecon.io.slicer_seg.slicer_segmentation_fields`: each segment a
      label with its name and colour, overlapping layers included.
    * TIFF: ImageJ metadata (``spacing`` is dz, ``unit``, and X/YResolution in pixels per
      unit, so ``dx = 1 / XResolution``; a calibrated ImageJ stack without ``spacing`` has
      ImageJ's default depth of 1 unit), else X/YResolution with ResolutionUnit inch or
      cm, with dz assumed equal to dx (and a warning). Units nm, um/micron/µm, mm, cm, m
      and inch are converted to mm. 72 and 96 dpi are treated as placeholders, not a
      calibration. The origin is ``(0, 0, 0)`` and the direction the identity; no patient
      frame (``space`` None).
    * folder of slices: as a TIFF for the first slice when it is a TIFF, else 1 mm.
    * ``.npy``: 1 mm, origin 0, identity direction.

    Examples
    --------
    >>> vol = read_volume("brain1_label.nrrd")            # doctest: +SKIP
    >>> vol.spacing                                        # doctest: +SKIP
    (6.499999999999998, 0.7812499999999999, 0.7812499999999999)
    """
    override = None if spacing is None else validate_spacing(spacing)
    p = Path(os.fspath(path))
    name = _display_name(p)
    if not p.exists():
        raise InputFileError(f"{name}: no such file or directory")
    if p.is_dir():
        fields = _read_folder(p, name)
    else:
        ext = _extension(p)
        if ext == ".dcm" or (ext not in SUPPORTED_EXTENSIONS and is_dicom_file(p)):
            # a DICOM SEG; an RTSTRUCT gets a clear error
            return read_dicom_volume(p, spacing=spacing)
        kind = SUPPORTED_EXTENSIONS.get(ext)
        if kind is None:
            shown = f"extension {ext!r}" if ext else "no extension"
            raise InputFileError(f"{name}: unsupported file type ({shown}); slicerecon reads {_supported_list()}")
        reader = {"tiff": _read_tiff, "png": _read_png, "itk": _read_itk, "npy": _read_npy}[kind]
        if kind == "itk" and is_slicer_segmentation(p):
            reader = slicer_segmentation_fields  # each segment a label, layers and all
        fields = reader(p, name)
    if override is not None:
        fields["spacing"] = override
        fields.pop("assumed", None)
    assumed = fields.pop("assumed", None)
    volume = Volume(path=os.fspath(p), assumed=(assumed,) if assumed else (), **fields)
    if assumed:
        warnings.warn(f"{name}: {assumed}; {_SPACING_HINT}", SpacingWarning, stacklevel=2)
    return volume


def _brief(exc: BaseException) -> str:
    """A few words from a library's exception: its meaningful lines, without source
    locations, object addresses or the exception machinery's own words."""
    parts = []
    for line in str(exc).splitlines():
        text = line.strip()
        text = re.sub(r"^Exception thrown in SimpleITK \w+:", "", text)
        text = re.sub(r"\S+\.(cxx|cpp|hxx|h|txx|py):\d+:?", "", text).strip()
        text = re.sub(r"^(sitk::ERROR|itk::ERROR|ITK ERROR|ERROR)\s*:\s*", "", text)
        text = re.sub(r"^\w+\(0x[0-9a-fA-F]+\)\s*:\s*", "", text)
        text = re.sub(r"^Reason\s*:\s*", "", text)
        text = re.sub(r"<[^>]*>", "", text).strip(" :.")
        if "Unable to determine ImageIO reader" in text:
            text = "its content is not in a format SimpleITK recognises"
        if text and text not in parts:
            parts.append(" ".join(text.split()))
    text = "; ".join(parts[:2]) or type(exc).__name__
    return (text[:157] + "...") if len(text) > 160 else text


# ---- TIFF ----------------------------------------------------------------------------


class _TiffLog(logging.Handler):
    """tifffile's log records of one read, kept instead of printed."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(" ".join(record.getMessage().split()))

    def damage(self) -> str | None:
        """What tifffile said about missing or broken pages, or None."""
        for msg in self.messages:
            if any(k in msg for k in ("invalid page offset", "failed to reshape", "truncat",
                                      "corrupt", "failed to read")):
                return re.sub(r"<[^>]*>\s*", "", msg)[:160]
        return None


@contextlib.contextmanager
def _quiet_tifffile():
    """tifffile logs every malformed tag; the reader keeps the records (yielded) and
    reports one line instead."""
    logger = logging.getLogger("tifffile")
    level, propagate = logger.level, logger.propagate
    handler = _TiffLog()
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    logger.propagate = False
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        logger.propagate = propagate


def _normalise_unit(unit) -> str:
    text = str(unit).strip().lower()
    for micro in ("\\u00b5", "\u00b5", "\u03bc"):
        text = text.replace(micro, "u")
    return text


def _tiff_spacing(tif, page) -> tuple[tuple[float, float, float], str | None]:
    """Spacing ``(dz, dy, dx)`` mm from a TIFF's ImageJ metadata or resolution tags, and a
    note of what had to be assumed (None when nothing was)."""
    xres, yres = (float(v) for v in page.resolution)
    ij = tif.imagej_metadata if tif.is_imagej else None
    if ij is not None:
        unit = _normalise_unit(ij.get("unit", ""))
        if unit not in _UNCALIBRATED_UNITS:
            scale = _UNIT_MM.get(unit)
            if scale is None:
                return (1.0, 1.0, 1.0), f"unknown length unit {ij.get('unit')!r}; assumed 1 mm voxels"
            if xres > 0 and yres > 0:
                # ImageJ writes `spacing` only when the voxel depth is not 1 unit
                dz = float(ij.get("spacing", 1.0))
                return (dz * scale, scale / yres, scale / xres), None
    unit = int(page.resolutionunit)  # 1 none, 2 inch, 3 centimetre
    if unit in (2, 3) and xres > 0 and yres > 0:
        if unit == 2 and xres == yres and xres in _PLACEHOLDER_DPI:
            return (1.0, 1.0, 1.0), (
                f"{xres:g} dpi resolution tags look like a placeholder; assumed 1 mm voxels"
            )
        scale = 25.4 if unit == 2 else 10.0
        dy, dx = scale / yres, scale / xres
        return (dx, dy, dx), f"no slice spacing in the file; assumed dz = dx = {dx:g} mm"
    return (1.0, 1.0, 1.0), "no voxel spacing in the file; assumed 1 mm voxels"


def _tiff_stack(tif, name: str) -> np.ndarray:
    """The image data of a TIFF as ``(Z, Y, X)`` (or ``(Y, X)`` for one page)."""
    series = tif.series
    if not series:
        raise InputFileError(f"{name}: the TIFF holds no image")
    first = series[0]
    axes = first.axes
    shape = first.shape
    for ax, n in zip(axes, shape):
        if ax == "S" and n > 1:
            raise VolumeError(
                f"{name}: colour or multi-sample pages ({n} samples per pixel, shape {tuple(shape)}); "
                "slicerecon needs one label per voxel"
            )
    stack_axes = [(ax, n) for ax, n in zip(axes, shape) if ax not in "YXS" and n > 1]
    if len(stack_axes) > 1:
        desc = " x ".join(f"{n} {ax}" for ax, n in stack_axes)
        raise VolumeError(
            f"{name}: a multichannel or time-series TIFF ({desc}, axes {axes}); "
            "slicerecon needs one stack of label slices (Z, Y, X)"
        )
    if len(series) > 1 and all(s.ndim == 2 and s.shape == shape for s in series) and first.ndim == 2:
        # pages written one by one, each its own series
        from .payload import check_claim

        check_claim(name, (len(series), *shape), first.dtype.itemsize)
        return np.stack([s.asarray() for s in series])
    from .payload import check_claim

    check_claim(name, shape, first.dtype.itemsize)
    data = first.asarray()
    keep = [n for ax, n in zip(axes, shape) if ax in "YX" or n > 1]
    return data.reshape(keep) if len(keep) >= 2 else data


def _tiff_damage(name: str, log: _TiffLog, exc: BaseException | None = None) -> None:
    """An InputFileError when tifffile found pages missing or cut short."""
    said = log.damage()
    text = str(exc) if exc is not None else ""
    if said or "failed to read" in text:
        raise InputFileError(f"{name}: truncated or damaged TIFF: {said or _brief(exc)}")


def _read_tiff(p: Path, name: str) -> dict:
    import tifffile

    try:
        with _quiet_tifffile() as log, tifffile.TiffFile(p) as tif:
            try:
                data = _tiff_stack(tif, name)
                spacing, assumed = _tiff_spacing(tif, tif.pages.first)
            except (VolumeError, InputFileError):
                _tiff_damage(name, log)
                raise
            except Exception as exc:
                _tiff_damage(name, log, exc)
                raise
            _tiff_damage(name, log)
    except (VolumeError, InputFileError):
        raise
    except Exception as exc:  # tifffile raises many kinds on corrupt files
        raise InputFileError(f"{name}: cannot read this TIFF ({_brief(exc)})") from None
    if data.ndim == 2:
        raise VolumeError(
            f"{name}: a single 2D image of shape {data.shape}; slicerecon needs a stack of slices (Z, Y, X)"
        )
    return {"labels": data, "spacing": spacing, "assumed": assumed}


# ---- PNG and folders -----------------------------------------------------------------


def _read_png_array(p: Path, name: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    from .payload import check_claim

    try:
        with warnings.catch_warnings():
            # Pillow's own guard warns of large images; the claim check below says it once
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(p) as im:
                mode = im.mode
                if mode in ("RGB", "RGBA", "LA", "CMYK", "YCbCr", "RGBX", "HSV", "LAB"):
                    raise VolumeError(
                        f"{name}: a colour or multichannel image (mode {mode}); "
                        "slicerecon needs one label per pixel (grey, palette or 1-bit PNG)"
                    )
                check_claim(name, im.size[::-1], 4 if mode in ("I", "F", "I;32") else 2)
                arr = np.asarray(im)
    except VolumeError:
        raise
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError,
            Image.DecompressionBombError) as exc:
        raise InputFileError(f"{name}: cannot read this PNG ({_brief(exc)})") from None
    return arr


def _read_png(p: Path, name: str) -> dict:
    # a lone PNG is one slice; the validation turns it down with the 2D message
    return {"labels": _read_png_array(p, name), "spacing": (1.0, 1.0, 1.0)}


def _read_slice(p: Path, folder: str) -> tuple[np.ndarray, tuple | None]:
    """One 2D slice of a folder, and the TIFF's spacing note (None for a PNG)."""
    name = f"{folder}: {p.name}"
    if p.suffix.lower() == ".png":
        return _read_png_array(p, name), None
    import tifffile

    try:
        with _quiet_tifffile() as log, tifffile.TiffFile(p) as tif:
            try:
                data = _tiff_stack(tif, name)
                note = _tiff_spacing(tif, tif.pages.first)
            except Exception as exc:
                _tiff_damage(name, log, exc)
                raise
            _tiff_damage(name, log)
    except (VolumeError, InputFileError):
        raise
    except Exception as exc:
        raise InputFileError(f"{name}: cannot read this TIFF ({_brief(exc)})") from None
    if data.ndim != 2:
        raise VolumeError(
            f"{name}: holds {data.shape[0]} pages; a folder must hold one 2D slice per file"
        )
    return data, note


def _read_folder(p: Path, name: str) -> dict:
    from natsort import natsorted

    files = [f for f in p.iterdir() if f.is_file() and not f.name.startswith(".")
             and f.suffix.lower() in _SLICE_EXTENSIONS]
    if not files:
        raise InputFileError(f"{name}: the folder holds no .tif, .tiff or .png slices")
    files = natsorted(files, key=lambda f: f.name)
    slices = []
    first_shape = None
    note = None
    for k, f in enumerate(files):
        arr, tiff_note = _read_slice(f, name)
        if k == 0:
            note = tiff_note
            first_shape = arr.shape
        if arr.ndim != 2:
            raise VolumeError(
                f"{name}: {f.name} is not a 2D grey or label image (shape {arr.shape})"
            )
        if arr.shape != first_shape:
            raise VolumeError(
                f"{name}: {f.name} has shape {arr.shape}, but {files[0].name} has {first_shape}; "
                "every slice must be the same size"
            )
        slices.append(arr)
    dtype = np.result_type(*{s.dtype for s in slices})
    labels = np.stack([s.astype(dtype, copy=False) for s in slices])
    if note is None:
        spacing, assumed = (1.0, 1.0, 1.0), "no voxel spacing in PNG slices; assumed 1 mm voxels"
    else:
        spacing, assumed = note
    return {"labels": labels, "spacing": spacing, "assumed": assumed}


# ---- SimpleITK formats ---------------------------------------------------------------


def _segment_names(img) -> dict[int, str]:
    """Slicer segmentation header keys ``SegmentN_Name`` and ``SegmentN_LabelValue``."""
    keys = set(img.GetMetaDataKeys())
    names = {}
    for key in keys:
        m = re.fullmatch(r"Segment(\d+)_Name", key)
        if not m:
            continue
        value_key = f"Segment{m.group(1)}_LabelValue"
        if value_key not in keys:
            continue
        try:
            label = int(float(img.GetMetaData(value_key)))
        except ValueError:
            continue
        if label > 0:
            names[label] = img.GetMetaData(key)
    return names


_META_DATA_FILE = re.compile(rb"^[ \t]*ElementDataFile[ \t]*=[ \t]*(.*?)[ \t]*\r?$", re.M)
_META_COMPRESSED = re.compile(rb"^[ \t]*CompressedData[ \t]*=[ \t]*(\w+)", re.M)
_META_SIZE = re.compile(rb"^[ \t]*CompressedDataSize[ \t]*=[ \t]*(\d+)[ \t]*\r?$", re.M)


def _metaimage_repair(p: Path, name: str, stack) -> Path:
    """The MetaImage to read: ``p``, or a copy whose ``CompressedDataSize`` is right.

    The copy goes in a temporary folder that ``stack`` (a :class:`contextlib.ExitStack`)
    removes when it closes; no folder is made when the header is right.

    SimpleITK inflates exactly the ``CompressedDataSize`` bytes the header declares and
    leaves the rest of the image as it found the memory.  A header that understates the
    size (the frog tissue file declares 260020 bytes of its 262087) gives an image whose
    last voxels are whatever the heap held: zeros in a fresh process, other labels later.
    Such a header is read through a copy that declares the data's true size; a data file
    shorter than its header says is an error.

    Raises
    ------
    InputFileError
        The compressed data is shorter than ``CompressedDataSize``.
    """
    with open(p, "rb") as fh:
        head = fh.read(1 << 16)
    where = _META_DATA_FILE.search(head)
    fields = head[:where.start()] if where else b""
    flag, size = _META_COMPRESSED.search(fields), _META_SIZE.search(fields)
    if not (flag and size and flag.group(1).lower() == b"true"):
        return p
    declared, target = int(size.group(1)), where.group(1).decode("utf-8", "replace")
    end = where.end() + (1 if head[where.end():where.end() + 1] == b"\n" else 0)
    if target == "LOCAL":
        actual = p.stat().st_size - end
    elif target and " " not in target and target != "LIST":
        data = p.parent / target
        if not data.is_file():
            return p  # SimpleITK names the missing file
        actual = data.stat().st_size
    else:
        return p  # a list of slice files: sizes per file, left to SimpleITK
    if actual == declared:
        return p
    if actual < declared:
        raise InputFileError(f"{name}: the header declares CompressedDataSize = {declared} "
                             f"bytes but the compressed data holds {actual}: the file is "
                             "truncated")
    header = head[:size.start(1)] + str(actual).encode() + head[size.end(1):where.start(1)]
    import tempfile

    tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="slicerecon-")))
    if target == "LOCAL":
        out = tmp / "image.mha"
        with open(p, "rb") as src, open(out, "wb") as dst:
            src.seek(end)
            dst.write(header + b"LOCAL\n")
            dst.write(src.read())
    else:
        out = tmp / "image.mhd"
        os.symlink(os.path.abspath(p.parent / target), tmp / "image.data")
        out.write_bytes(header + b"image.data\n")
    return out


def _read_itk(p: Path, name: str) -> dict:
    from contextlib import ExitStack

    import SimpleITK as sitk

    from .native import quiet_native_stderr
    from .payload import check_itk_payload

    kind = _extension(p)
    with ExitStack() as stack:  # a temporary folder only for a MetaImage that needs repair
        src = _metaimage_repair(p, name, stack) if kind in (".mha", ".mhd") else p
        check_itk_payload(src, name, kind)  # whole, and not larger than memory
        try:
            with quiet_native_stderr():  # ITK's MetaImage and NIfTI code print to stderr
                img = sitk.ReadImage(os.fspath(src))
        except RuntimeError as exc:
            raise InputFileError(f"{name}: cannot read this file ({_brief(exc)})") from None
    ncomp = img.GetNumberOfComponentsPerPixel()
    if ncomp > 1:
        raise VolumeError(
            f"{name}: {ncomp} values per voxel (colour, vector or overlapping segment layers); "
            "slicerecon needs one label per voxel"
        )
    dim = img.GetDimension()
    if dim == 4 and img.GetSize()[3] == 1:
        img = img[:, :, :, 0]
        dim = 3
    if dim == 2:
        raise VolumeError(
            f"{name}: a single 2D image of shape {img.GetSize()[::-1]}; "
            "slicerecon needs a stack of slices (Z, Y, X)"
        )
    if dim != 3:
        raise VolumeError(
            f"{name}: a {dim}D image of size {img.GetSize()} (x, y, z, ...); "
            "slicerecon needs a stack of slices (Z, Y, X)"
        )
    labels = sitk.GetArrayFromImage(img)
    return {
        "labels": labels,
        "spacing": tuple(float(v) for v in img.GetSpacing()[::-1]),
        "origin": tuple(float(v) for v in img.GetOrigin()),
        "direction": np.array(img.GetDirection(), dtype=float).reshape(3, 3),
        "label_names": _segment_names(img),
        "space": "LPS",  # ITK's physical frame, whatever the file's own convention
    }


# ---- numpy ---------------------------------------------------------------------------


def _read_npy(p: Path, name: str) -> dict:
    try:
        with open(p, "rb") as fh:
            magic = fh.read(6)
        if magic != b"\x93NUMPY":
            raise InputFileError(f"{name}: not a .npy file (no NumPy header)")
        from .payload import check_npy_payload

        check_npy_payload(p, name)  # whole, and not larger than memory
        labels = np.load(p, allow_pickle=False)
    except (InputFileError, VolumeError):
        raise
    except (ValueError, OSError, EOFError) as exc:
        raise InputFileError(f"{name}: cannot read this .npy file ({_brief(exc)})") from None
    if not isinstance(labels, np.ndarray):
        raise InputFileError(f"{name}: does not hold one array")
    return {"labels": labels, "spacing": (1.0, 1.0, 1.0), "assumed": "no voxel spacing in a .npy file; assumed 1 mm voxels"}
