"""What a file's header promises, checked before its voxels are read.

An image header states how many voxels follow and how large each is; a reader that trusts
it either allocates whatever the header claims (a 120-byte NRRD that claims 40000 x 40000 x
2000 voxels, a gzip bomb) or, given less data than claimed, fills the rest with background
(ITK's NIfTI reader reads a NIfTI cut to half as half an object).  The checks here run on
the header alone and on a streaming pass over the data, before any image is allocated:

* :func:`check_claim`: the image the header claims fits in the memory this process can
  use (:func:`memory_budget`);
* :func:`check_itk_payload`: a NIfTI (``.nii``, ``.nii.gz``), NRRD (``.nrrd``, ``.nhdr``;
  raw, gzip or bzip2) or MetaImage (``.mha``, ``.mhd``; raw or zlib) holds every byte its
  header promises, and a floating-point NIfTI holds no NaN or infinite value (ITK reads
  NaN as 0 in a NIfTI, which would make it background);
* :func:`check_npy_payload`: the same for a ``.npy``.

Each failure is an :class:`~slicerecon.errors.InputFileError` (a short or unreadable file)
or a :class:`~slicerecon.errors.VolumeError` (NaN, too large), one line starting with the
file name.
"""

from __future__ import annotations

import bz2
import os
import re
import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import InputFileError, VolumeError

__all__ = ["memory_budget", "check_claim", "check_itk_payload", "check_npy_payload",
           "MEMORY_FRACTION"]

#: The share of the memory available when a file is read that its image may take: the
#: label map is copied a few times on its way to a :class:`Volume` (cast, validated,
#: counted), so an image of more than half the free memory cannot be reconstructed.
MEMORY_FRACTION = 0.5

#: Bytes streamed per step when a compressed payload is counted.
_CHUNK = 1 << 22


def memory_budget() -> int:
    """Bytes an image read now may take: :data:`MEMORY_FRACTION` of the memory available
    (``psutil.virtual_memory().available``; the physical memory where psutil is missing).

    The environment variable ``SLICERECON_MAX_IMAGE_BYTES`` lowers it (never raises it).
    """
    try:
        import psutil

        avail = int(psutil.virtual_memory().available)
    except ImportError:  # pragma: no cover - psutil is a dependency
        avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    budget = int(avail * MEMORY_FRACTION)
    cap = os.environ.get("SLICERECON_MAX_IMAGE_BYTES")
    if cap:
        try:
            budget = min(budget, int(float(cap)))
        except ValueError:
            pass
    return budget


def _size_text(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{int(nbytes)} bytes"


def check_claim(name: str, shape, itemsize: int, *, what: str = "voxels") -> int:
    """The bytes of the image a header claims; a VolumeError when they exceed
    :func:`memory_budget`.

    Parameters
    ----------
    name : str
        The file's name, that starts the message.
    shape : sequence of int
        The claimed size, in the file's own axis order (as shown in the message).
    itemsize : int
        Bytes per voxel (all components).

    Raises
    ------
    VolumeError
        The image would take more than :func:`memory_budget`; nothing has been allocated.
    """
    dims = [int(n) for n in shape]
    if any(n < 0 for n in dims):
        raise InputFileError(f"{name}: the header claims a negative image size {tuple(dims)}")
    nbytes = int(np.prod(np.array(dims, dtype=object))) * int(itemsize)
    budget = memory_budget()
    if nbytes > budget:
        size = " x ".join(map(str, dims))
        raise VolumeError(f"{name}: the header claims {size} {what} ({_size_text(nbytes)}), "
                          f"more than the {_size_text(budget)} of memory this machine has "
                          f"free for one image; refused before reading")
    return nbytes


def _short(name: str, claimed: int, have: int, compressed: bool = False) -> InputFileError:
    missing = claimed - have
    pct = 100.0 * missing / claimed if claimed else 0.0
    where = "the compressed data ends after" if compressed else "the file holds"
    return InputFileError(f"{name}: truncated: the header promises {claimed} bytes of voxel "
                          f"data but {where} {have} ({missing} bytes, {pct:.3g} %, missing)")


# ---------------------------------------------------------------- streaming passes


class _Scan:
    """Counts the bytes of a payload, up to the claimed size, and the non-finite values of a
    floating-point one (after its first ``skip`` bytes: a header inside the stream)."""

    def __init__(self, claimed: int, dtype=None, skip: int = 0):
        self.claimed = claimed
        self.got = 0
        self.dtype = None if dtype is None else np.dtype(dtype)
        self.skip = skip
        self.nonfinite = 0
        self._carry = b""

    def feed(self, data: bytes) -> bool:
        """Take the next bytes; True once the claimed size is reached."""
        data = data[: self.claimed - self.got]
        start = max(0, self.skip - self.got)
        self.got += len(data)
        if self.dtype is not None and len(data) > start:
            data = self._carry + data[start:]
            cut = len(data) - len(data) % self.dtype.itemsize
            self._carry = data[cut:]
            vals = np.frombuffer(data[:cut], dtype=self.dtype)
            self.nonfinite += int(vals.size - np.count_nonzero(np.isfinite(vals)))
        return self.got >= self.claimed


def _scan_raw(path: Path, offset: int, scan: _Scan) -> _Scan:
    with open(path, "rb") as fh:
        fh.seek(offset)
        while True:
            block = fh.read(_CHUNK)
            if not block or scan.feed(block):
                return scan


def _scan_stream(path: Path, offset: int, scan: _Scan, decomp, name: str) -> _Scan:
    """Feed ``scan`` with what ``decomp`` (a zlib or bz2 decompressor) inflates from
    ``path`` after ``offset``, at most ``_CHUNK`` bytes at a time; stops at the claimed
    size, so a bomb is never inflated beyond it.  Further gzip members are read on.  A
    stream that ends early leaves ``scan.got`` short.

    Raises
    ------
    InputFileError
        The stream is corrupt.
    """
    is_zlib = not isinstance(decomp, bz2.BZ2Decompressor)
    with open(path, "rb") as fh:
        fh.seek(offset)
        while True:
            pending = fh.read(1 << 16)
            if not pending:
                return scan
            try:
                while True:
                    out = decomp.decompress(pending, _CHUNK)
                    pending = decomp.unconsumed_tail if is_zlib else b""
                    if scan.feed(out):
                        return scan
                    if decomp.eof:
                        rest = decomp.unused_data
                        if not (is_zlib and rest[:2] == b"\x1f\x8b"):
                            return scan
                        decomp, pending = zlib.decompressobj(31), rest  # next gzip member
                        continue
                    more = bool(pending) if is_zlib else not decomp.needs_input
                    if not more:
                        break
            except (zlib.error, OSError, EOFError, ValueError) as exc:
                raise InputFileError(f"{name}: the compressed voxel data is corrupt after "
                                     f"{scan.got} of the {scan.claimed} bytes the header "
                                     f"promises ({' '.join(str(exc).split())})") from None


def _gzip_member_scan(path: Path, scan: _Scan, name: str) -> _Scan:
    return _scan_stream(path, 0, scan, zlib.decompressobj(31), name)


# ---------------------------------------------------------------- NIfTI

#: NIfTI datatype codes of floating-point voxels, and their numpy types (little endian).
_NIFTI_FLOATS = {16: "f4", 64: "f8"}


def _nifti_header(head: bytes, name: str):
    """``(shape, itemsize, vox_offset, float dtype or None)`` of a NIfTI-1 or -2 header."""
    if len(head) < 4:
        return None
    for endian in "<>":
        size = struct.unpack(endian + "i", head[:4])[0]
        if size in (348, 540) and len(head) < size:
            raise InputFileError(f"{name}: truncated: {len(head)} bytes, shorter than the "
                                 f"NIfTI header it starts ({size})")
        if size == 348:
            dim = struct.unpack(endian + "8h", head[40:56])
            dtype, bitpix = struct.unpack(endian + "2h", head[70:74])
            offset = int(struct.unpack(endian + "f", head[108:112])[0])
            break
        if size == 540:
            dtype, bitpix = struct.unpack(endian + "2h", head[12:16])
            dim = struct.unpack(endian + "8q", head[16:80])
            offset = int(struct.unpack(endian + "q", head[168:176])[0])
            break
    else:
        return None  # not a header we know: left to ITK
    ndim = int(dim[0])
    if not 1 <= ndim <= 7:
        return None
    shape = [max(int(n), 1) for n in dim[1:ndim + 1]]
    if int(bitpix) <= 0 or int(bitpix) % 8:
        return None
    float_type = _NIFTI_FLOATS.get(int(dtype))
    if float_type is not None:
        float_type = endian + float_type
    return shape, int(bitpix) // 8, max(offset, 348 if size == 348 else 540), float_type


def _check_nifti(p: Path, name: str, gz: bool) -> None:
    if gz:
        decomp = zlib.decompressobj(31)
        with open(p, "rb") as fh:
            try:
                head = decomp.decompress(fh.read(1 << 16), 540)
            except zlib.error:
                return  # not gzip after all: ITK says what it is
    else:
        with open(p, "rb") as fh:
            head = fh.read(540)
    parsed = _nifti_header(head, name)
    if parsed is None:
        return
    shape, itemsize, offset, float_type = parsed
    claimed = check_claim(name, shape, itemsize)
    if gz:
        # the header and the voxels in one pass; the non-finite count starts after the header
        scan = _gzip_member_scan(p, _Scan(offset + claimed, float_type, skip=offset), name)
        if scan.got < scan.claimed:
            raise _short(name, claimed, max(0, scan.got - offset), compressed=True)
        nonfinite = scan.nonfinite
    else:
        have = p.stat().st_size - offset
        if have < claimed:
            raise _short(name, claimed, max(0, have))
        nonfinite = _scan_raw(p, offset, _Scan(claimed, float_type)).nonfinite \
            if float_type else 0
    if nonfinite:
        raise VolumeError(f"{name}: {nonfinite} voxel(s) hold NaN or infinite values; labels "
                          "must be whole numbers >= 0")


# ---------------------------------------------------------------- NRRD

_NRRD_FIELD = re.compile(r"^([^:#][^:]*):=?\s*(.*?)\s*$")


def _text_header(p: Path, name: str) -> tuple[dict, int] | None:
    """The fields of a NRRD header (keys lower case, spaces removed) and the byte offset of
    the data that follows it (the first blank line); None when no blank line ends it."""
    with open(p, "rb") as fh:
        head = fh.read(1 << 20)
    m = re.search(rb"\r?\n\r?\n", head)
    if p.suffix.lower() == ".nhdr":
        end = m.end() if m else len(head)
    elif not m:
        return None
    else:
        end = m.end()
    fields = {}
    for line in head[:end].decode("latin-1").splitlines()[1:]:
        fm = _NRRD_FIELD.match(line)
        if fm:
            fields[fm.group(1).strip().lower().replace(" ", "")] = fm.group(2)
    return fields, end


#: Bytes of the NRRD scalar types, by the type names the NRRD format allows.
_NRRD_TYPES = {1: ("signed char", "int8", "int8_t", "uchar", "unsigned char", "uint8",
                   "uint8_t"),
               2: ("short", "short int", "signed short", "signed short int", "int16",
                   "int16_t", "ushort", "unsigned short", "unsigned short int", "uint16",
                   "uint16_t"),
               4: ("int", "signed int", "int32", "int32_t", "uint", "unsigned int", "uint32",
                   "uint32_t", "float"),
               8: ("longlong", "long long", "long long int", "signed long long",
                   "signed long long int", "int64", "int64_t", "ulonglong",
                   "unsigned long long", "unsigned long long int", "uint64", "uint64_t",
                   "double")}


def _nrrd_claim(p: Path, name: str) -> None:
    """The claim check on a NRRD header that ITK could not parse: its ``sizes`` and
    ``type`` fields, where both are readable."""
    parsed = _text_header(p, name)
    if parsed is None:
        return
    fields = parsed[0]
    kind = " ".join(fields.get("type", "").lower().split())
    itemsize = next((n for n, names in _NRRD_TYPES.items() if kind in names), None)
    try:
        sizes = [int(v) for v in fields.get("sizes", "").split()]
    except ValueError:
        return
    if itemsize and sizes:
        check_claim(name, sizes, itemsize)


def _check_nrrd(p: Path, name: str, claimed: int) -> None:
    parsed = _text_header(p, name)
    if parsed is None:
        return
    fields, end = parsed
    encoding = fields.get("encoding", "raw").strip().lower()
    target = fields.get("datafile", fields.get("data_file"))
    if target is not None:
        target = target.strip()
        if " " in target or target.upper().startswith("LIST"):
            return  # several data files: left to ITK
        data = Path(target) if os.path.isabs(target) else p.parent / target
        if not data.is_file():
            return  # ITK names the missing file
        src, offset = data, 0
    else:
        src, offset = p, end
    try:
        skip = int(fields.get("byteskip", "0"))
        lines = int(fields.get("lineskip", "0"))
    except ValueError:
        return
    if lines or skip < 0:
        return  # left to ITK
    offset += skip
    if encoding == "raw":
        have = src.stat().st_size - offset
        if have < claimed:
            raise _short(name, claimed, max(0, have))
    elif encoding in ("gzip", "gz"):
        scan = _scan_stream(src, offset, _Scan(claimed), zlib.decompressobj(31), name)
        if scan.got < claimed:
            raise _short(name, claimed, scan.got, compressed=True)
    elif encoding in ("bzip2", "bz2"):
        scan = _scan_stream(src, offset, _Scan(claimed), bz2.BZ2Decompressor(), name)
        if scan.got < claimed:
            raise _short(name, claimed, scan.got, compressed=True)


# ---------------------------------------------------------------- MetaImage


def _check_meta(p: Path, name: str, claimed: int) -> None:
    with open(p, "rb") as fh:
        head = fh.read(1 << 16)
    where = re.search(rb"^[ \t]*ElementDataFile[ \t]*=[ \t]*(.*?)[ \t]*\r?$", head, re.M)
    if where is None:
        return
    fields = {}
    for line in head[:where.start()].decode("latin-1").splitlines():
        key, sep, value = line.partition("=")
        if sep:
            fields[key.strip().lower()] = value.strip()
    target = where.group(1).decode("utf-8", "replace")
    end = where.end() + (1 if head[where.end():where.end() + 1] == b"\n" else 0)
    if target == "LOCAL":
        src, offset = p, end
    elif target and " " not in target and target != "LIST" and "%" not in target:
        src, offset = p.parent / target, 0
        if not src.is_file():
            return  # ITK names the missing file
    else:
        return
    compressed = fields.get("compresseddata", "false").lower() == "true"
    try:
        skip = int(fields.get("headersize", "0"))
    except ValueError:
        return
    if skip < 0:
        return  # data at the end of the file: nothing to count from
    offset += skip
    if compressed:
        scan = _scan_stream(src, offset, _Scan(claimed), zlib.decompressobj(47), name)
        if scan.got < claimed:
            raise _short(name, claimed, scan.got, compressed=True)
    else:
        have = src.stat().st_size - offset
        if have < claimed:
            raise _short(name, claimed, max(0, have))


# ---------------------------------------------------------------- entry points


def _component_bytes(pixel_id: int) -> int:
    import SimpleITK as sitk

    return sitk.Image([1, 1], pixel_id).GetSizeOfPixelComponent()


def check_itk_payload(p: Path, name: str, kind: str) -> None:
    """Check a NIfTI, NRRD or MetaImage against its header before ITK reads it.

    Parameters
    ----------
    p : Path
        The file (the MetaImage copy with a corrected ``CompressedDataSize``, where one was
        needed).
    name : str
        The name that starts messages.
    kind : str
        ``".nii"``, ``".nii.gz"``, ``".nrrd"``, ``".nhdr"``, ``".mha"`` or ``".mhd"``.

    Raises
    ------
    VolumeError
        The claimed image exceeds :func:`memory_budget`, or a float NIfTI holds NaN or
        infinite values.
    InputFileError
        The file holds fewer bytes of voxel data than its header promises.

    Notes
    -----
    A header that ITK cannot parse is passed over: ITK's own read then gives the error.
    """
    if kind in (".nii", ".nii.gz"):
        _check_nifti(p, name, gz=kind == ".nii.gz")
        return
    import SimpleITK as sitk

    from .native import quiet_native_stderr

    reader = sitk.ImageFileReader()
    reader.SetFileName(os.fspath(p))
    try:
        with quiet_native_stderr():
            reader.ReadImageInformation()
    except RuntimeError:
        if kind in (".nrrd", ".nhdr"):
            _nrrd_claim(p, name)  # the claim from the header's own words, then ITK's error
        return
    size = reader.GetSize()
    itemsize = reader.GetNumberOfComponents() * _component_bytes(reader.GetPixelID())
    claimed = check_claim(name, size, itemsize)
    if kind in (".nrrd", ".nhdr"):
        _check_nrrd(p, name, claimed)
    else:
        _check_meta(p, name, claimed)


def check_npy_payload(p: Path, name: str) -> None:
    """Check a ``.npy`` against its header: the array fits in memory and the file holds all
    its bytes.

    Raises
    ------
    VolumeError, InputFileError
        As :func:`check_itk_payload`.
    """
    from numpy.lib import format as npformat

    with open(p, "rb") as fh:
        try:
            version = npformat.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = npformat.read_array_header_1_0(fh)
            else:
                shape, _, dtype = npformat.read_array_header_2_0(fh)
        except (ValueError, OSError, EOFError, SyntaxError) as exc:
            raise InputFileError(f"{name}: cannot read this .npy header "
                                 f"({' '.join(str(exc).split())})") from None
        offset = fh.tell()
    if dtype.hasobject:
        raise InputFileError(f"{name}: cannot read this .npy file (it holds Python objects, "
                             f"dtype {dtype}; slicerecon reads numeric arrays only)")
    claimed = check_claim(name, shape, dtype.itemsize, what="elements")
    have = p.stat().st_size - offset
    if have < claimed:
        raise _short(name, claimed, max(0, have))
