"""Native-library memory faults: pymeshlab off the main thread, and short MetaImage headers.

Two faults once showed as heap garbage:

* pymeshlab first imported on a thread that ends before the process (a Dask worker's task
  thread) decrements freed memory at exit: glibc aborts with ``malloc_consolidate():
  unaligned fastbin chunk detected`` (``slicerecon batch`` with a loft method).
* SimpleITK inflates only the ``CompressedDataSize`` bytes a MetaImage header declares and
  leaves the rest of the image as the heap held it; the frog tissue header declares 260020
  of its 262087 bytes, so its last slices read as zeros in a fresh process and as stray
  labels later.
"""

import re
import subprocess
import sys
import zlib

import numpy as np
import pytest

from slicerecon.errors import InputFileError
from slicerecon.data.stacks import write_stack
from slicerecon.io.volume import read_volume

THREAD_SCRIPT = """
import threading

def work():
    from slicerecon.reconstruct import reconstruct
    from slicerecon.data.stacks import make_stack
    from slicerecon.data.shapes import sphere
    from slicerecon.io.volume import Volume

    labels, geo = make_stack(sphere(radius=12.0), spacing=(3.0, 1.0, 1.0))
    vol = Volume.from_array(labels, spacing=geo.spacing, origin=geo.origin)
    print(reconstruct(vol, label=1, method="circular").n_faces, flush=True)

t = threading.Thread(target=work)
t.start()
t.join()
"""


def test_loft_on_a_thread_that_ends_exits_cleanly():
    """The loft (which checks itself with pymeshlab) on a worker thread that ends before
    the process: the process exits 0.  Before the fix it aborted (signal 6) every time."""
    r = subprocess.run([sys.executable, "-c", THREAD_SCRIPT], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "malloc" not in r.stderr
    assert int(r.stdout.split()[-1]) > 0


def _random_labels(seed=0):
    rng = np.random.default_rng(seed)
    # incompressible enough that a few hundred missing bytes cost whole rows, and no
    # run of zeros at the end: every tail voxel is 1..5
    return rng.integers(1, 6, size=(6, 40, 50), dtype=np.uint8)


def _set_size(path, size):
    text = path.read_bytes()
    new, n = re.subn(rb"CompressedDataSize = \d+", b"CompressedDataSize = %d" % size, text,
                     count=1)
    assert n == 1
    path.write_bytes(new)


def _declared(path):
    return int(re.search(rb"CompressedDataSize = (\d+)", path.read_bytes()[:4096]).group(1))


@pytest.mark.parametrize("ext", [".mhd", ".mha"])
def test_header_understating_compressed_size_reads_every_voxel(tmp_path, ext):
    labels = _random_labels()
    p = write_stack(tmp_path / f"img{ext}", labels, (2.0, 0.5, 0.25), compress=True)
    true_size = _declared(p)
    ref = read_volume(p)
    np.testing.assert_array_equal(ref.labels, labels)
    _set_size(p, true_size - 300)
    # read repeatedly, with garbage left on the heap in between
    for _ in range(3):
        junk = [np.full(labels.size, 255, dtype=np.uint8) for _ in range(4)]
        del junk
        vol = read_volume(p)
        np.testing.assert_array_equal(vol.labels, labels)
        assert vol.spacing == ref.spacing and vol.origin == ref.origin


@pytest.mark.parametrize("ext", [".mhd", ".mha"])
def test_header_overstating_compressed_size_is_a_truncated_file(tmp_path, ext):
    p = write_stack(tmp_path / f"img{ext}", _random_labels(1), (1.0, 1.0, 1.0), compress=True)
    size = _declared(p)
    _set_size(p, size + 17)
    with pytest.raises(InputFileError, match=rf"img{ext}.*CompressedDataSize = {size + 17}.*"
                       rf"holds {size}.*truncated"):
        read_volume(p)


def test_uncompressed_and_exact_headers_are_read_as_written(tmp_path):
    labels = _random_labels(2)
    for compress in (False, True):
        p = write_stack(tmp_path / f"img{int(compress)}.mhd", labels, (1.0, 1.0, 1.0),
                        compress=compress)
        np.testing.assert_array_equal(read_volume(p).labels, labels)


@pytest.mark.realdata
def test_frog_reads_its_whole_compressed_stream_after_vtk_writes(real_data, tmp_path):
    """The frog MetaImage, read after VTK scene writes in the same process, equals the
    zlib inflation of its whole data file, every time."""
    from slicerecon.reconstruct import reconstruct
    from slicerecon.io.scene import write_scene

    src = real_data / "frogtissue" / "frogtissue.mhd"
    raw = (real_data / "frogtissue" / "frogtissue.zraw").read_bytes()
    vol = read_volume(src)
    truth = np.frombuffer(zlib.decompress(raw), dtype=np.uint8).reshape(vol.labels.shape)
    np.testing.assert_array_equal(vol.labels, truth)
    meshes = [reconstruct(vol, label=lab, method="mc") for lab in (1, 2, 3)]
    write_scene(meshes, tmp_path / "frog.vtm")
    for _ in range(2):
        again = read_volume(src)
        np.testing.assert_array_equal(again.labels, truth)
    assert set(np.unique(truth).tolist()) == {0, *range(1, 18), 20, 21, 23, 24, 25, 26, 27, 29}
