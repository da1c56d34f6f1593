"""Files that are damaged or claim too much (issue #23 item 4): every reader checks that the
file holds all the data its header promises, refuses NaN and infinite values, refuses a
header that claims more than memory before allocating, and keeps the libraries' own
messages off the terminal."""

from __future__ import annotations

import gzip
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import SimpleITK as sitk
import tifffile

from slicerecon.errors import InputFileError, VolumeError
from slicerecon.io.payload import check_claim, memory_budget
from slicerecon.io.volume import read_volume

ROOT = Path(__file__).resolve().parents[1]
LIVER_SEG = ROOT.parent / "shared" / "data_real" / "dicomseg_liver" / "liver_seg.dcm"


def stack(dtype=np.uint8) -> np.ndarray:
    a = np.zeros((10, 20, 24), dtype=dtype)
    a[2:8, 5:15, 4:18] = 1
    a[4:6, 8:12, 6:10] = 2
    return a


def write_itk(path: Path, arr: np.ndarray, compress: bool = False) -> Path:
    sitk.WriteImage(sitk.GetImageFromArray(arr), os.fspath(path), useCompression=compress)
    return path


def one_line(exc_info, name: str, *fragments: str) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg and msg.startswith(f"{name}: "), msg
    for frag in fragments:
        assert frag in msg, (frag, msg)
    return msg


def cut(src: Path, dst: Path, keep: int) -> Path:
    dst.write_bytes(src.read_bytes()[:keep])
    return dst


def run_cli(*args, env=None, cwd=None):
    return subprocess.run([sys.executable, "-m", "slicerecon", *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})


# ---------------------------------------------------------------- whole files still read


@pytest.mark.parametrize("ext", [".nii", ".nii.gz", ".nrrd", ".mha"])
@pytest.mark.parametrize("compress", [False, True])
def test_whole_files_read_as_written(tmp_path, ext, compress):
    a = stack(np.int16)
    f = write_itk(tmp_path / f"whole{ext}", a, compress)
    np.testing.assert_array_equal(read_volume(f).labels, a)


# ---------------------------------------------------------------- truncated


def _expected_missing(msg: str) -> tuple[int, int]:
    """``(promised, held)`` byte counts from a truncation message."""
    import re

    m = re.search(r"promises (\d+) bytes of voxel data but .*? (\d+) \((\d+) bytes", msg)
    assert m, msg
    promised, held, missing = map(int, m.groups())
    assert promised - held == missing, msg
    return promised, held


def test_truncated_nifti_names_how_much_is_missing(tmp_path):
    a = stack()
    whole = write_itk(tmp_path / "whole.nii", a)
    size = whole.stat().st_size
    half = cut(whole, tmp_path / "half.nii", size // 2)
    with pytest.raises(InputFileError) as exc:
        read_volume(half)
    msg = one_line(exc, "half.nii", "truncated")
    promised, held = _expected_missing(msg)
    assert promised == a.size  # uint8: one byte a voxel
    assert held == size // 2 - 352  # the file less its header (vox_offset 352)


def test_truncated_nifti_gz_names_how_much_is_missing(tmp_path):
    a = stack()
    raw = write_itk(tmp_path / "whole.nii", a).read_bytes()
    half = tmp_path / "half.nii.gz"
    half.write_bytes(gzip.compress(raw[: len(raw) // 2]))  # a whole gzip stream of half
    with pytest.raises(InputFileError) as exc:
        read_volume(half)
    promised, held = _expected_missing(one_line(exc, "half.nii.gz", "truncated",
                                                "compressed data ends"))
    assert (promised, held) == (a.size, len(raw) // 2 - 352)
    # and a gzip stream cut in the middle of the voxels
    big = np.zeros((40, 64, 64), np.uint8)
    big[:] = (np.arange(64)[None, None] * 7 + np.arange(40)[:, None, None]) % 5
    zipped = gzip.compress(write_itk(tmp_path / "big.nii", big).read_bytes())
    mid = tmp_path / "mid.nii.gz"
    mid.write_bytes(zipped[: len(zipped) * 3 // 4])
    with pytest.raises(InputFileError) as exc:
        read_volume(mid)
    promised, held = _expected_missing(one_line(exc, "mid.nii.gz", "truncated"))
    assert promised == big.size and 0 < held < big.size


@pytest.mark.parametrize("ext,compress", [(".nrrd", False), (".nrrd", True), (".mha", False)])
def test_truncated_nrrd_and_metaimage(tmp_path, ext, compress):
    a = stack(np.uint16)
    whole = write_itk(tmp_path / f"whole{ext}", a, compress)
    short = cut(whole, tmp_path / f"short{ext}", whole.stat().st_size - 40)
    with pytest.raises(InputFileError) as exc:
        read_volume(short)
    promised, held = _expected_missing(one_line(exc, f"short{ext}", "truncated"))
    assert promised == a.nbytes and held < promised
    if not compress:
        assert promised - held == 40


def test_truncated_mhd_data_file(tmp_path):
    a = stack()
    sitk.WriteImage(sitk.GetImageFromArray(a), os.fspath(tmp_path / "img.mhd"))
    raw = tmp_path / "img.raw"
    raw.write_bytes(raw.read_bytes()[:1000])
    with pytest.raises(InputFileError) as exc:
        read_volume(tmp_path / "img.mhd")
    assert _expected_missing(one_line(exc, "img.mhd", "truncated")) == (a.size, 1000)


def test_truncated_npy(tmp_path):
    a = stack(np.int32)
    np.save(tmp_path / "whole.npy", a)
    whole = tmp_path / "whole.npy"
    short = cut(whole, tmp_path / "short.npy", whole.stat().st_size - 100)
    with pytest.raises(InputFileError) as exc:
        read_volume(short)
    assert _expected_missing(one_line(exc, "short.npy", "truncated")) == \
        (a.nbytes, a.nbytes - 100)


@pytest.mark.parametrize("compression", [None, "zlib"])
def test_truncated_tiff(tmp_path, compression):
    whole = tmp_path / "whole.tif"
    tifffile.imwrite(whole, stack(), compression=compression)
    short = cut(whole, tmp_path / "short.tif", whole.stat().st_size // 2)
    with pytest.raises(InputFileError) as exc:
        read_volume(short)
    one_line(exc, "short.tif", "truncated or damaged TIFF")


@pytest.mark.skipif(not LIVER_SEG.exists(), reason="needs ../shared/data_real")
def test_truncated_dicom_seg(tmp_path):
    short = cut(LIVER_SEG, tmp_path / "short.dcm", LIVER_SEG.stat().st_size // 2)
    with pytest.raises(InputFileError) as exc:
        read_volume(short)
    promised, held = _expected_missing(one_line(exc, "short.dcm", "truncated"))
    assert promised == 3 * 512 * 512 // 8  # three 1-bit frames of 512 x 512


# ---------------------------------------------------------------- NaN and infinity


@pytest.mark.parametrize("ext", [".nii", ".nii.gz", ".nrrd", ".mha", ".npy", ".tif"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_nan_and_infinity_refused_in_every_format(tmp_path, ext, bad, dtype):
    a = stack(dtype)
    a[3, 3, 3] = bad
    a[7, 1, 2] = bad
    f = tmp_path / f"bad{ext}"
    if ext == ".npy":
        np.save(f, a)
    elif ext == ".tif":
        tifffile.imwrite(f, a)
    else:
        write_itk(f, a, compress=ext != ".nii")
    with pytest.raises(VolumeError) as exc:
        read_volume(f)
    one_line(exc, f.name, "2 voxel(s) hold NaN or infinite values")


# ---------------------------------------------------------------- claims beyond memory


def test_check_claim_against_the_budget():
    budget = memory_budget()
    assert budget > 0
    assert check_claim("a.nrrd", (2, 3, 4), 2) == 48
    with pytest.raises(VolumeError) as exc:
        check_claim("a.nrrd", (budget + 1,), 1)
    one_line(exc, "a.nrrd", "refused before reading")


def test_small_nrrd_claiming_terabytes(tmp_path):
    f = tmp_path / "huge.nrrd"
    f.write_text("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 40000 40000 2000\n"
                 "encoding: raw\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n\n")
    assert f.stat().st_size < 140
    with pytest.raises(VolumeError) as exc:
        read_volume(f)
    one_line(exc, "huge.nrrd", "claims 40000 x 40000 x 2000 voxels (3.2 TB)",
             "refused before reading")


def test_gzip_bombs_refused_before_inflating(tmp_path):
    # a .nii.gz whose header (inside the gzip stream) claims 3.2 TB
    img = sitk.Image([4, 4, 4], sitk.sitkUInt8)
    sitk.WriteImage(img, os.fspath(tmp_path / "small.nii"))
    raw = bytearray((tmp_path / "small.nii").read_bytes())
    import struct

    raw[40:56] = struct.pack("<8h", 3, 20000, 20000, 8000, 1, 1, 1, 1)
    bomb = tmp_path / "bomb.nii.gz"
    bomb.write_bytes(gzip.compress(bytes(raw) + bytes(1 << 20)))
    with pytest.raises(VolumeError) as exc:
        read_volume(bomb)
    one_line(exc, "bomb.nii.gz", "claims 20000 x 20000 x 8000 voxels", "refused")
    # a gzip NRRD whose zeros inflate to what the header claims, under a lowered budget
    nrrd = tmp_path / "bomb.nrrd"
    nrrd.write_bytes(b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 1000 1000 64\n"
                     b"encoding: gzip\n\n" + gzip.compress(bytes(64_000_000)))
    assert nrrd.stat().st_size < 100_000
    r = run_cli(nrrd, "-o", tmp_path / "out.ply", env={"SLICERECON_MAX_IMAGE_BYTES": "1e7"})
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "claims 1000 x 1000 x 64 voxels (64 MB)" in r.stderr
    assert not (tmp_path / "out.ply").exists()


def test_npy_and_tiff_claiming_too_much(tmp_path):
    from numpy.lib import format as npformat

    f = tmp_path / "huge.npy"
    with open(f, "wb") as fh:
        npformat.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                             "shape": (40000, 40000, 2000)})
    with pytest.raises(VolumeError) as exc:
        read_volume(f)
    one_line(exc, "huge.npy", "claims 40000 x 40000 x 2000 elements (25.6 TB)")
    t = tmp_path / "big.tif"
    tifffile.imwrite(t, stack())
    with pytest.raises(VolumeError):
        os.environ["SLICERECON_MAX_IMAGE_BYTES"] = "100"
        try:
            read_volume(t)
        finally:
            del os.environ["SLICERECON_MAX_IMAGE_BYTES"]


@pytest.mark.skipif(not LIVER_SEG.exists(), reason="needs ../shared/data_real")
def test_dicom_seg_claiming_too_much(tmp_path):
    import pydicom

    ds = pydicom.dcmread(LIVER_SEG)
    ds.Rows, ds.Columns, ds.NumberOfFrames = 40000, 40000, 2000
    ds.save_as(tmp_path / "huge.dcm")
    with pytest.raises(VolumeError) as exc:
        read_volume(tmp_path / "huge.dcm")
    one_line(exc, "huge.dcm", "claims 2000 x 40000 x 40000 pixels")


# ---------------------------------------------------------------- as a user sees it


def test_cli_damaged_inputs_one_line_exit_2_nothing_left(tmp_path):
    a = stack()
    files = []
    whole = write_itk(tmp_path / "w.mha", a)
    files.append(cut(whole, tmp_path / "half.mha", whole.stat().st_size // 2))
    whole = write_itk(tmp_path / "w.nii", a)
    files.append(cut(whole, tmp_path / "half.nii", whole.stat().st_size // 2))
    f = stack(np.float32)
    f[0, 0, 0] = np.nan
    files.append(write_itk(tmp_path / "nan.nii", f))
    out = tmp_path / "out"
    out.mkdir()
    for src in files:
        r = run_cli(src, "-o", out / "mesh.ply", cwd=out)
        assert r.returncode == 2, (src, r.stderr)
        assert r.stdout == "" and r.stderr.count("\n") == 1, (src, r.stderr)
        assert r.stderr.startswith(f"slicerecon: error: {src.name}: "), r.stderr
        # no ITK line ("MetaImage: M_ReadElementsData ...") and no system error text
        assert "MetaImage" not in r.stderr and "No such file" not in r.stderr, r.stderr
        assert list(out.iterdir()) == []


@pytest.mark.parametrize("kind", ["gzip", "gzip, two members", "bzip2", "zlib"])
@pytest.mark.parametrize("n", [0, 10, 70_000, 3_000_000])
def test_streamed_count_matches_the_inflated_length(tmp_path, kind, n):
    """The streaming count (at most 4 MB inflated at a time) against plain decompression:
    every byte counted up to the claim, never beyond it."""
    import bz2
    import zlib

    from slicerecon.io.payload import _Scan, _scan_stream

    data = np.random.default_rng(n).integers(0, 4, n).astype(np.uint8).tobytes()
    packed = {"gzip": lambda: gzip.compress(data),
              "gzip, two members": lambda: gzip.compress(data[:n // 3])
              + gzip.compress(data[n // 3:]),
              "bzip2": lambda: bz2.compress(data), "zlib": lambda: zlib.compress(data)}[kind]()
    f = tmp_path / "x"
    f.write_bytes(b"HEAD" + packed)
    for claim in (n, n + 1, max(n // 2, 1)):
        decomp = bz2.BZ2Decompressor() if kind == "bzip2" else zlib.decompressobj(47)
        assert _scan_stream(f, 4, _Scan(claim), decomp, "x").got == min(claim, n)
