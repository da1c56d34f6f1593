"""Fuzzing the command line as a user runs it (not a test: it prints and saves cases).

Seeded random cases, each one ``python -m slicerecon ...`` in a subprocess with its own
output folder and its own ``TMPDIR``:

* **stacks**: blobs, tori, thin lines and specks, checkerboards, objects touching the
  border, a label on one slice, single-slice stacks, holes and cavities, many labels,
  3 x 3 x 3 stacks, branching objects; written as tif / nii / nii.gz / nrrd / mha / npy in
  a dtype from uint8 to float64, with random spacing, origin and (for the formats that
  store one) direction; reconstructed by a random method of ``slicerecon methods`` with a
  random cap, one label, every label, or none named;
* **bad files**: truncated files of each format, NaN, infinity, fractional and negative
  labels, 2D images, empty stacks, colour TIFFs, text under an image extension, a header
  that claims terabytes, a gzip bomb;
* **bad arguments**: spacings that are zero, negative, NaN or short; unknown methods and
  caps; a label not present; negative frames; an output in a missing folder or of an
  unknown type; a missing input;
* **signals**: SIGINT, SIGTERM or SIGKILL sent to a run after a random delay.

Each outcome is classified:

``ok``
    exit 0, every mesh written passes :func:`slicerecon.mesh.checks.check_mesh` and lies
    in the image's box (``BOX_TOLERANCE``), and a ``--quiet`` run printed nothing;
``clear error``
    exit 2 with exactly one line, ``slicerecon: error: NAME: ...``, on stderr and nothing
    left behind; for a signal, the run ended with the signal's exit code and left nothing
    behind (no partial or temporary file, no process still running);
``crash``
    any other exit code, or a traceback;
``broken mesh``
    a written mesh that fails the check or leaves the box;
``leftover``
    a file left behind after an error or a signal (an output, a ``.partial`` file, a
    temporary file), or a process still running;
``unclear error``
    exit 2 with more than one line, or a line not of the form above;
``accepted bad input``
    exit 0 on a bad file or bad arguments;
``noisy``
    a ``--quiet`` run that succeeded and printed something;
``timeout``
    the run took longer than ``--timeout`` seconds.

Every case that is not ``ok`` or ``clear error`` is saved under ``--save`` (its input,
``cmd.sh`` that reruns it, ``outcome.txt``).

Usage::

    python pipelines/fuzz.py [-n 200] [--seed 0] [--workers 1] [--budget SECONDS]
                             [--timeout 300] [--save fuzz_failures] [--doc docs/reliability.md]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import gzip
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from _bench import git_revision, machine_line  # noqa: E402

#: How far beyond the centres of its first and last voxels, in voxels along each index
#: axis, a surface may reach: one voxel (a contour runs between a pixel inside and one
#: outside, the padding's included; a cap closes within one slice spacing).
BOX_TOLERANCE = 1.0

METHODS = ("circular", "linear", "parabolic", "li", "cp", "ci", "lb", "hp", "mc",
           "mc-smooth", "sbi", "mci")
CAPS = ("smooth", "flat", "none")
#: The methods that loft contours (and take ``--cap``).
LOFTS = METHODS[:8]
FORMATS = (".tif", ".nii", ".nii.gz", ".nrrd", ".mha", ".npy")
DTYPES = ("uint8", "int8", "uint16", "int16", "uint32", "int32", "int64", "float32",
          "float64")
KINDS = ("blobs", "torus", "lines_specks", "checkerboard", "border", "one_slice",
         "single_slice", "holes", "many_labels", "tiny", "branching")
#: Words of slicerecon's internal checks: an error line that holds them says what failed
#: inside a method, not what is wrong with the input (an ``unclear error``).
INTERNAL_WORDS = ("mesh F must hold", "mesh V must", "must be (n, 3)", "must be (m, 3)")

#: The line of the ``--doc`` page after which the summary is written (and rewritten).
DOC_MARK = "<!-- fuzz summary: written by pipelines/fuzz.py --doc -->"
CLASSES = ("ok", "clear error", "crash", "broken mesh", "leftover", "unclear error",
           "accepted bad input", "noisy", "timeout")

# ---------------------------------------------------------------- stacks


def _grid(shape):
    z, y, x = np.indices(shape, dtype=float)
    return z, y, x


def _ellipsoid(shape, centre, radii):
    z, y, x = _grid(shape)
    return (((z - centre[0]) / radii[0]) ** 2 + ((y - centre[1]) / radii[1]) ** 2
            + ((x - centre[2]) / radii[2]) ** 2) <= 1.0


def _shape(rng, zmin=3, zmax=9, nmin=12, nmax=32):
    return (int(rng.integers(zmin, zmax + 1)), int(rng.integers(nmin, nmax + 1)),
            int(rng.integers(nmin, nmax + 1)))


def make_stack(kind: str, rng, *, small: bool = False) -> np.ndarray:
    """A random label map ``(Z, Y, X)`` of the given kind (``KINDS``), labels >= 1 on a 0
    background; values stay below 100 so that every dtype holds them.  ``small``: at most
    6 slices of 20 x 20 (the in-process test)."""
    if kind == "tiny":
        a = (rng.random((3, 3, 3)) < 0.5).astype(np.int64)
        a[1, 1, 1] = 1
        return a
    shape = _shape(rng, zmax=6, nmax=20) if small else _shape(rng)
    Z, Y, X = shape
    a = np.zeros(shape, np.int64)
    if kind == "blobs":
        for _ in range(int(rng.integers(1, 4))):
            c = (rng.uniform(1, Z - 2), rng.uniform(3, Y - 4), rng.uniform(3, X - 4))
            r = (rng.uniform(1, Z / 2), rng.uniform(2, Y / 3), rng.uniform(2, X / 3))
            a[_ellipsoid(shape, c, r)] = 1
    elif kind == "torus":
        z, y, x = _grid(shape)
        R, r = rng.uniform(3, max(3.5, min(Y, X) / 2 - 3)), rng.uniform(1.2, 3)
        cy, cx, cz = Y / 2, X / 2, Z / 2
        if rng.random() < 0.5:  # lying: hole along z
            d = np.hypot(np.hypot(y - cy, x - cx) - R, (z - cz) * 2)
        else:  # standing: hole along y
            d = np.hypot(np.hypot((z - cz) * 2, x - cx) - R, y - cy)
        a[d <= max(r, 1.0)] = 1
    elif kind == "lines_specks":
        for _ in range(int(rng.integers(1, 4))):
            k = int(rng.integers(0, Z))
            if rng.random() < 0.5:
                row = int(rng.integers(1, Y - 1))
                a[k, row, int(rng.integers(1, X // 2)):int(rng.integers(X // 2 + 1, X - 1))] = 1
            else:
                col = int(rng.integers(1, X - 1))
                a[k, int(rng.integers(1, Y // 2)):int(rng.integers(Y // 2 + 1, Y - 1)), col] = 1
        for _ in range(int(rng.integers(0, 4))):
            a[int(rng.integers(0, Z)), int(rng.integers(0, Y)), int(rng.integers(0, X))] = 1
        a[int(rng.integers(0, Z)), int(rng.integers(1, Y - 1)), int(rng.integers(1, X - 1))] = 1
    elif kind == "checkerboard":
        b = int(rng.integers(1, 4))
        z, y, x = np.indices(shape)
        board = ((y // b + x // b + (z // b if rng.random() < 0.5 else 0)) % 2) == 0
        box = np.zeros(shape, bool)
        box[:, 2:Y - 2, 2:X - 2] = True
        a[board & box] = 1
    elif kind == "border":
        c = (rng.uniform(0, Z - 1), rng.choice([0.0, Y - 1.0]), rng.uniform(0, X - 1))
        r = (rng.uniform(1.5, Z), rng.uniform(3, Y / 2), rng.uniform(3, X / 2))
        a[_ellipsoid(shape, c, r)] = 1
        a[:, :, 0][rng.random((Z, Y)) < 0.3] = 1  # and voxels on the x = 0 face
    elif kind == "one_slice":
        c = (Z / 2, Y / 2, X / 2)
        a[_ellipsoid(shape, c, (Z / 2, Y / 3, X / 3))] = 1
        k = int(rng.integers(0, Z))
        a[k][_ellipsoid((1, Y, X), (0, Y / 4, X / 4), (1, Y / 6 + 1, X / 6 + 1))[0]] = 2
    elif kind == "single_slice":
        a = np.zeros((1, Y, X), np.int64)
        a[0][_ellipsoid((1, Y, X), (0, Y / 2, X / 2), (1, Y / 3, X / 3))[0]] = 1
    elif kind == "holes":
        a[:, 2:Y - 2, 2:X - 2] = 1
        cy, cx = Y / 2, X / 2
        y, x = np.indices((Y, X))
        hole = np.hypot(y - cy, x - cx) < min(Y, X) / 5
        a[:, hole] = 0  # a hole through every slice
        if Z >= 5:
            a[Z // 2, 3:5, 3:5] = 0  # a cavity on one slice
        a[0] = 0
        a[-1] = 0
    elif kind == "many_labels":
        n = int(rng.integers(5, 30))
        for lab in range(1, n + 1):
            c = (rng.uniform(0, Z - 1), rng.uniform(0, Y - 1), rng.uniform(0, X - 1))
            r = (rng.uniform(0.5, 2.5), rng.uniform(1, 4), rng.uniform(1, 4))
            a[_ellipsoid(shape, c, r)] = lab
    elif kind == "branching":
        z, y, x = _grid(shape)
        t = z / max(Z - 1, 1)
        cy = Y / 2
        for side in (-1, 1):
            cx = X / 2 + side * t * X / 4
            a[np.hypot(y - cy, x - cx) < rng.uniform(2, 4)] = 1
    else:
        raise ValueError(f"unknown kind {kind!r}")
    if not a.any():
        a[a.shape[0] // 2, a.shape[1] // 2, a.shape[2] // 2] = 1
    return a


def random_geometry(rng, oblique: bool):
    """``(spacing (dz, dy, dx), origin (x, y, z), direction (3, 3))``."""
    spacing = (float(rng.uniform(0.5, 5)), float(rng.uniform(0.3, 2)), float(rng.uniform(0.3, 2)))
    spacing = (spacing[0], spacing[1], spacing[1] if rng.random() < 0.7 else spacing[2])
    origin = tuple(float(v) for v in rng.uniform(-200, 200, 3))
    if oblique:
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        direction = q * np.sign(np.diag(r))
    else:
        direction = np.diag(rng.choice([-1.0, 1.0], 3)) if rng.random() < 0.3 else np.eye(3)
    return spacing, origin, direction


def write_stack(path: Path, labels: np.ndarray, dtype: str, spacing, origin, direction):
    """Write ``labels`` in ``dtype`` to ``path`` (format by extension); returns the
    geometry the file holds (a TIFF and a .npy hold none: origin 0, identity)."""
    arr = labels.astype(dtype)
    name = path.name.lower()
    if name.endswith(".npy"):
        np.save(path, arr)
        return None
    if name.endswith(".tif"):
        import tifffile

        tifffile.imwrite(path, arr, photometric="minisblack")
        return None
    import SimpleITK as sitk

    img = sitk.GetImageFromArray(arr)
    img.SetSpacing((spacing[2], spacing[1], spacing[0]))
    img.SetOrigin(origin)
    img.SetDirection(tuple(np.asarray(direction, float).ravel()))
    sitk.WriteImage(img, os.fspath(path), useCompression=not name.endswith(".nii"))
    return spacing, origin, direction


# ---------------------------------------------------------------- cases


def good_case(rng, i: int) -> dict:
    kind = KINDS[int(rng.integers(len(KINDS)))]
    labels = make_stack(kind, rng)
    fmt = FORMATS[int(rng.integers(len(FORMATS)))]
    dtype = DTYPES[int(rng.integers(len(DTYPES)))]
    spacing, origin, direction = random_geometry(rng, oblique=rng.random() < 0.5)
    method = METHODS[int(rng.integers(len(METHODS)))]
    cap = CAPS[int(rng.integers(len(CAPS)))]
    present = sorted(int(v) for v in np.unique(labels) if v)
    choice = rng.random()
    args = ["--method", method, "--cap", cap]
    if choice < 0.4 and len(present) > 1:
        args.append("--all-labels")
    elif choice < 0.8:
        args += ["--label", str(present[int(rng.integers(len(present)))])]
    geometry_in_file = fmt not in (".tif", ".npy")
    if not geometry_in_file and rng.random() < 0.8:
        args += ["--spacing", *(f"{v:.6g}" for v in spacing)]
        spacing = tuple(float(f"{v:.6g}") for v in spacing)
    if not geometry_in_file:
        origin, direction = (0.0, 0.0, 0.0), np.eye(3)
        if "--spacing" not in args:
            spacing = (1.0, 1.0, 1.0)
    quiet = rng.random() < 0.7
    return {"id": i, "group": "stack", "kind": kind, "format": fmt, "dtype": dtype,
            "method": method, "cap": cap, "labels": labels, "spacing": spacing,
            "origin": origin, "direction": np.asarray(direction), "args": args,
            "quiet": quiet, "all_labels": "--all-labels" in args}


def _truncate(data: bytes, rng) -> bytes:
    return data[: max(1, int(len(data) * rng.uniform(0.3, 0.95)))]


BAD_FILES = ("truncated", "nan", "inf", "fractional", "negative", "flat_2d", "empty",
             "rgb_tif", "text", "huge_claim", "gzip_bomb")


def bad_file_case(rng, i: int, folder: Path) -> dict:
    """A damaged or unusable input, written into ``folder``; returns the case."""
    what = BAD_FILES[int(rng.integers(len(BAD_FILES)))]
    labels = make_stack("blobs", rng)
    spacing, origin, direction = random_geometry(rng, oblique=True)
    fmt = FORMATS[int(rng.integers(len(FORMATS)))]
    src = folder / f"bad_{what}{fmt}"
    if what == "truncated":
        big = np.repeat(np.repeat(labels, 2, axis=1), 2, axis=2)
        full = folder / f"whole{fmt}"
        write_stack(full, big, "uint16", spacing, origin, direction)
        src.write_bytes(_truncate(full.read_bytes(), rng))
        full.unlink()
    elif what in ("nan", "inf", "fractional", "negative"):
        arr = labels.astype("float32" if what != "negative" else "int16")
        z, y, x = (int(rng.integers(n)) for n in arr.shape)
        arr[z, y, x] = {"nan": np.nan, "inf": np.inf, "fractional": 0.5, "negative": -3}[what]
        write_stack(src, arr, str(arr.dtype), spacing, origin, direction)
    elif what == "flat_2d":
        import SimpleITK as sitk

        if fmt in (".npy", ".tif"):
            write_stack(src, labels[0] + 1, "uint8", spacing, origin, direction)
        else:
            sitk.WriteImage(sitk.GetImageFromArray(labels[0].astype(np.uint8) + 1),
                            os.fspath(src))
    elif what == "empty":
        write_stack(src, np.zeros_like(labels), "uint8", spacing, origin, direction)
    elif what == "rgb_tif":
        import tifffile

        src = folder / "bad_rgb.tif"
        tifffile.imwrite(src, np.stack([labels.astype(np.uint8) * 200] * 3, axis=-1),
                         photometric="rgb")
    elif what == "text":
        src.write_text("this is not an image\n" * int(rng.integers(1, 50)))
    elif what == "huge_claim":
        src = folder / "bad_huge.nrrd"
        src.write_text("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 40000 40000 2000\n"
                       "encoding: raw\n\n")
    elif what == "gzip_bomb":
        src = folder / "bad_bomb.nii.gz"
        import SimpleITK as sitk
        import struct

        tmp = folder / "small.nii"
        sitk.WriteImage(sitk.Image([4, 4, 4], sitk.sitkUInt8), os.fspath(tmp))
        raw = bytearray(tmp.read_bytes())
        tmp.unlink()
        raw[40:56] = struct.pack("<8h", 3, 30000, 30000, 9000, 1, 1, 1, 1)
        src.write_bytes(gzip.compress(bytes(raw) + bytes(1 << 22)))
    method = METHODS[int(rng.integers(len(METHODS)))]
    return {"id": i, "group": "bad file", "kind": what, "format": src.name, "method": method,
            "cap": "smooth", "src": src, "args": ["--method", method], "quiet": True,
            "bad": True}


BAD_ARGS = (
    ["--spacing", "0", "1", "1"], ["--spacing", "-2", "1", "1"], ["--spacing", "nan", "1", "1"],
    ["--spacing", "1", "1"], ["--spacing", "a", "b", "c"], ["--method", "nope"],
    ["--cap", "round"], ["--label", "97"], ["--frames", "-1"], ["--workers", "0"],
    ["--label", "x"], ["--roi", "GTV"],
)


def bad_args_case(rng, i: int, folder: Path) -> dict:
    labels = make_stack("blobs", rng)
    src = folder / "stack.nrrd"
    spacing, origin, direction = random_geometry(rng, oblique=False)
    write_stack(src, labels, "uint8", spacing, origin, direction)
    k = int(rng.integers(len(BAD_ARGS) + 3))
    out = None
    if k < len(BAD_ARGS):
        args, what = list(BAD_ARGS[k]), " ".join(BAD_ARGS[k])
    elif k == len(BAD_ARGS):
        args, what, out = [], "output in a missing folder", "missing/dir/out.ply"
    elif k == len(BAD_ARGS) + 1:
        args, what, out = [], "output of an unknown type", "out.xyz"
    else:
        args, what = [], "missing input"
        src = folder / "no_such_stack.nii.gz"
    return {"id": i, "group": "bad args", "kind": what, "format": src.name, "method": "-",
            "cap": "-", "src": src, "args": args, "out": out, "quiet": True, "bad": True}


def signal_case(rng, i: int) -> dict:
    sig = ("SIGINT", "SIGTERM", "SIGKILL")[int(rng.integers(3))]
    labels = np.zeros((12, 48, 48), np.int64)
    for lab in range(1, 9):
        c = (rng.uniform(2, 9), rng.uniform(8, 40), rng.uniform(8, 40))
        labels[_ellipsoid(labels.shape, c, (rng.uniform(2, 5), rng.uniform(4, 9),
                                            rng.uniform(4, 9)))] = lab
    method = ("circular", "linear", "mci", "sbi")[int(rng.integers(4))]
    workers = ["--workers", "2"] if rng.random() < 0.5 else []
    return {"id": i, "group": "signal", "kind": sig, "format": ".nrrd", "dtype": "uint8",
            "method": method, "cap": "smooth", "labels": labels, "spacing": (3.0, 1.0, 1.0),
            "origin": (0.0, 0.0, 0.0), "direction": np.eye(3), "quiet": True,
            "args": ["--method", method, "--all-labels", *workers], "all_labels": True,
            "signal": sig, "delay": float(rng.uniform(0.5, 4.0))}


def make_case(seed: int, i: int, folder: Path) -> dict:
    """Case ``i`` of the run seeded ``seed``, its input written into ``folder``."""
    rng = np.random.default_rng([seed, i])
    u = rng.random()
    if u < 0.68:
        case = good_case(rng, i)
    elif u < 0.84:
        return bad_file_case(rng, i, folder)
    elif u < 0.93:
        return bad_args_case(rng, i, folder)
    else:
        case = signal_case(rng, i)
    src = folder / f"stack{case['format']}"
    write_stack(src, case["labels"], case["dtype"], case["spacing"], case["origin"],
                case["direction"])
    case["src"] = src
    return case


# ---------------------------------------------------------------- running and judging


def command(case: dict, out: Path) -> list[str]:
    cmd = [sys.executable, "-m", "slicerecon", str(case["src"]), "-o", str(out), *case["args"]]
    return cmd + (["--quiet"] if case.get("quiet") else [])


def _processes_with(marker: str) -> list[int]:
    """Processes still running whose environment holds ``marker``."""
    import psutil

    found = []
    for proc in psutil.process_iter(["pid"]):
        try:
            if proc.environ().get("SLICERECON_FUZZ_RUN") == marker:
                found.append(proc.pid)
        except (psutil.Error, OSError):
            continue
    return found


def _survivors(marker: str, grace: float) -> list[int]:
    """The processes of a run still there ``grace`` seconds after its main process ended
    (killed then, so that nothing of the fuzz run is left)."""
    deadline = time.monotonic() + grace
    alive = _processes_with(marker)
    while alive and time.monotonic() < deadline:
        time.sleep(0.25)
        alive = _processes_with(marker)
    for pid in alive:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return alive


def run_case(case: dict, work: Path, timeout: float) -> dict:
    """Run one case in ``work`` (its input already there); returns what happened."""
    outdir = work / "out"
    tmpdir = work / "tmp"
    outdir.mkdir(exist_ok=True)
    tmpdir.mkdir(exist_ok=True)
    out = outdir / (case.get("out") or "mesh.ply")
    cmd = command(case, out)
    marker = uuid.uuid4().hex
    env = {**{k: v for k, v in os.environ.items() if k != "DISPLAY"},
           "PYTHONPATH": str(ROOT), "TMPDIR": str(tmpdir), "SLICERECON_FUZZ_RUN": marker,
           "COLUMNS": "80"}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=work, start_new_session=True)
    timed_out = False
    alive = []
    try:
        if "signal" in case:
            try:
                proc.wait(timeout=case["delay"])
            except subprocess.TimeoutExpired:
                proc.send_signal(getattr(signal, case["signal"]))
            # the main process first: an orphaned worker would hold the pipes open
            proc.wait(timeout=timeout)
            alive = _survivors(marker, grace=15.0)
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, signal.SIGKILL)
        _survivors(marker, grace=0.0)
        stdout, stderr = proc.communicate()
    seconds = time.perf_counter() - t0
    alive = alive or _survivors(marker, grace=2.0)
    return {"cmd": cmd, "returncode": proc.returncode, "stdout": stdout, "stderr": stderr,
            "seconds": seconds, "timed_out": timed_out, "alive": alive,
            "outputs": sorted(p.name for p in outdir.rglob("*") if p.is_file()),
            "temps": sorted(str(p.relative_to(tmpdir)) for p in tmpdir.rglob("*")),
            "outdir": outdir}


def _physical_box(case: dict):
    """Index-space bounds of the image and the map from physical mm to index ``(i, j, k)``."""
    labels = case["labels"]
    Z, Y, X = labels.shape
    dz, dy, dx = case["spacing"]
    D = np.asarray(case["direction"], float)
    origin = np.asarray(case["origin"], float)
    lo = np.array([0, 0, 0]) - BOX_TOLERANCE
    hi = np.array([X - 1, Y - 1, Z - 1]) + BOX_TOLERANCE

    def to_index(P):
        return ((np.asarray(P, float) - origin) @ D) / np.array([dx, dy, dz])

    return lo, hi, to_index


def check_outputs(case: dict, result: dict) -> tuple[str, str]:
    """``(class, detail)`` of a run that exited 0 on a good stack."""
    from slicerecon.io.meshes import read_mesh
    from slicerecon.mesh.checks import check_mesh

    meshes = [n for n in result["outputs"] if n.endswith(".ply")]
    if not meshes:
        return "broken mesh", "exit 0 and no mesh written"
    extra = [n for n in result["outputs"] if not n.endswith(".ply") or ".partial" in n]
    if extra or result["temps"]:
        return "leftover", f"left behind: {extra + result['temps']}"
    lo, hi, to_index = _physical_box(case)
    for n in meshes:
        V, F = read_mesh(result["outdir"] / n)
        problems = check_mesh(V, F).problems()
        if case.get("cap") == "none" and case.get("method") in LOFTS:
            # --cap none leaves where objects start and end open, as asked: the surface is
            # judged by everything else (manifold, no self-intersection, no degenerate face)
            problems = [q for q in problems if not q.startswith(("not watertight",
                                                                  "not outward"))]
        if problems:
            return "broken mesh", f"{n}: {'; '.join(problems)}"
        idx = to_index(V)
        worst = max(float(np.max(lo - idx)), float(np.max(idx - hi)))
        if worst > 1e-6:
            return "broken mesh", (f"{n}: outside the image's box by {worst:.3g} voxel(s) "
                                   f"beyond the tolerance of {BOX_TOLERANCE:g}")
    if case.get("quiet") and (result["stdout"] or result["stderr"]):
        text = (result["stderr"] or result["stdout"]).strip().splitlines()
        return "noisy", f"--quiet printed: {text[0][:200] if text else ''}"
    return "ok", f"{len(meshes)} mesh(es)"


def _one_clear_line(result: dict, case: dict | None = None) -> tuple[bool, str]:
    """Whether stderr is one ``slicerecon: error:`` line that names the file, an option or
    the value given, and that line."""
    err = result["stderr"]
    lines = err.splitlines()
    name = Path(str(result["cmd"][3])).name
    if "Traceback" in err:
        return False, "traceback"
    if len(lines) != 1 or result["stdout"]:
        return False, f"{len(lines)} line(s) on stderr, {len(result['stdout'])} chars on stdout"
    line = lines[0]
    if not line.startswith("slicerecon: error: "):
        return False, f"not an error line: {line[:200]}"
    body = line[len("slicerecon: error: "):]
    given = [a for a in (case or {}).get("args", []) if len(a) > 1 and not a.startswith("-")]
    given.append(str(result["cmd"][5]))  # the output asked for
    if (name not in body and "--" not in body and "see 'slicerecon" not in body
            and not any(a in body for a in given)):
        return False, f"names neither the file nor the option or value: {line[:200]}"
    return True, body[:200]


def classify(case: dict, result: dict) -> tuple[str, str]:
    """The class (``CLASSES``) of one outcome and a line saying why."""
    if result["timed_out"]:
        return "timeout", f"no end after {result['seconds']:.0f} s"
    rc, err = result["returncode"], result["stderr"]
    if result["alive"]:
        return "leftover", f"{len(result['alive'])} process(es) still running"
    if "signal" in case:
        sig = getattr(signal, case["signal"])
        partial = [n for n in result["outputs"] if ".partial" in n] + result["temps"]
        if partial:
            return "leftover", f"after {case['signal']}: {partial[:5]}"
        if rc == 0:  # finished before the signal came
            return check_outputs(case, result)
        if "Traceback" in err:
            return "crash", f"after {case['signal']}: traceback"
        want = {signal.SIGINT: (130, -signal.SIGINT), signal.SIGTERM: (143, -signal.SIGTERM),
                signal.SIGKILL: (-signal.SIGKILL,)}[sig]
        if rc not in want:
            return "crash", f"after {case['signal']}: exit {rc}, not {want}"
        if rc in (130, 143) and err.strip() != "slicerecon: interrupted":
            return "unclear error", f"after {case['signal']}: stderr {err.strip()[:200]!r}"
        return "clear error", f"{case['signal']}: exit {rc}"
    if rc == 0:
        if case.get("bad"):
            return "accepted bad input", f"exit 0 on {case['kind']}"
        return check_outputs(case, result)
    if rc == 2:
        clear, why = _one_clear_line(result, case)
        if not clear:
            return "unclear error", why
        internal = next((w for w in INTERNAL_WORDS if w in err), None)
        if internal:  # one line, but an internal check's words, not the input's problem
            return "unclear error", f"an internal check's words ({internal!r}): {why}"
        if result["outputs"] or result["temps"]:
            return "leftover", f"left behind: {(result['outputs'] + result['temps'])[:5]}"
        return "clear error", why
    if rc == 1 and "--all-labels" in map(str, result["cmd"]):
        return _some_labels_failed(case, result)
    if "Traceback" in err:
        tail = err.strip().splitlines()[-1][:200]
        return "crash", f"exit {rc}: {tail}"
    return "crash", f"exit {rc}: {err.strip()[:200]!r}"


def _some_labels_failed(case: dict, result: dict) -> tuple[str, str]:
    """An ``--all-labels`` run that wrote some labels and not others (exit 1): each failed
    label said in its own line, the last line naming them all, every file written valid."""
    err = result["stderr"]
    lines = err.strip().splitlines()
    if "Traceback" in err:
        return "crash", f"exit 1: {lines[-1][:200] if lines else ''}"
    if not lines or not all(line.startswith("slicerecon: ") for line in lines):
        return "unclear error", f"exit 1: {err.strip()[:200]!r}"
    if "labels failed" not in lines[-1]:
        return "unclear error", f"exit 1, the last line names no failed label: {lines[-1][:200]}"
    internal = next((w for w in INTERNAL_WORDS if w in err), None)
    if internal:
        return "unclear error", f"an internal check's words ({internal!r}): {lines[-1][:200]}"
    if result["outputs"]:
        # the failures are said, --quiet or not (it silences success only)
        verdict, why = check_outputs({**case, "quiet": False}, result)
        if verdict != "ok":
            return verdict, why
    elif result["temps"]:
        return "leftover", f"left behind: {result['temps'][:5]}"
    return "clear error", f"some labels failed: {lines[-1][:200]}"


# ---------------------------------------------------------------- the run


def save_case(case: dict, result: dict, verdict: tuple[str, str], save: Path) -> Path:
    """Keep a failing case: its input, ``cmd.sh`` and ``outcome.txt``."""
    where = save / f"case_{case['id']:04d}"
    where.mkdir(parents=True, exist_ok=True)
    src = Path(case["src"])
    if src.exists():
        shutil.copy2(src, where / src.name)
    cmd = [Path(result["cmd"][0]).name, *result["cmd"][1:3], src.name, "-o",
           Path(result["cmd"][5]).name, *result["cmd"][6:]]
    (where / "cmd.sh").write_text("#!/bin/sh\n# rerun from this folder\ncd \"$(dirname \"$0\")\"\n"
                                  + " ".join(shlex.quote(c) for c in cmd) + "\n")
    (where / "outcome.txt").write_text(
        f"class: {verdict[0]}\nwhy: {verdict[1]}\ncase: {case['group']} / {case['kind']} / "
        f"{case.get('format')} / {case.get('dtype', '-')} / {case.get('method')} / "
        f"cap {case.get('cap')}\nexit: {result['returncode']}\nseconds: "
        f"{result['seconds']:.1f}\n--- stdout\n{result['stdout']}\n--- stderr\n"
        f"{result['stderr']}\n")
    return where


def one(seed: int, i: int, timeout: float, save: Path | None) -> dict:
    with tempfile.TemporaryDirectory(prefix=f"fuzz{i:04d}-") as d:
        work = Path(d)
        case = make_case(seed, i, work)
        result = run_case(case, work, timeout)
        try:
            verdict = classify(case, result)
        except Exception as exc:  # the judge itself failed on an output: keep the case
            verdict = ("broken mesh", f"unreadable output: {type(exc).__name__}: {exc}")
        saved = save_case(case, result, verdict, save) if (
            save is not None and verdict[0] not in ("ok", "clear error")) else None
    return {"id": i, "group": case["group"], "kind": case["kind"], "method": case["method"],
            "cap": case.get("cap"), "format": case.get("format"), "dtype": case.get("dtype"),
            "class": verdict[0], "why": verdict[1], "seconds": round(result["seconds"], 2),
            "saved": str(saved) if saved else None}


def _class_table(what: str, parts) -> list[str]:
    """A Markdown table of the cases of each part ``(name, rows)`` by class."""
    from collections import Counter

    lines = [f"| {what} | cases | " + " | ".join(CLASSES) + " |",
             "|---|---:|" + "---:|" * len(CLASSES)]
    for name, sub in parts:
        cnt = Counter(r["class"] for r in sub)
        lines.append(f"| {name} | {len(sub)} | " + " | ".join(str(cnt.get(c, 0)) for c in CLASSES)
                     + " |")
    return lines


def summary(rows: list[dict], args, elapsed: float, revision: str | None = None) -> str:
    from collections import Counter

    lines = []
    total = Counter(r["class"] for r in rows)
    lines.append(f"Command: `python pipelines/fuzz.py -n {args.n} --seed {args.seed} "
                 f"--workers {args.workers}" + (f" --budget {args.budget:g}" if args.budget
                                                 else "") + "`")
    lines.append("")
    lines.append(f"Code: {revision or git_revision()}. {machine_line()}. {len(rows)} cases of {args.n} "
                 f"run in {elapsed:.0f} s.")
    lines.append("")
    lines.append("| class | cases |")
    lines.append("|---|---:|")
    for c in CLASSES:
        lines.append(f"| {c} | {total.get(c, 0)} |")
    lines.append("")
    stacks = [r for r in rows if r["group"] == "stack"]
    lines += _class_table("group", [(g, [r for r in rows if r["group"] == g])
                                    for g in sorted({r["group"] for r in rows})])
    lines += ["", "Stacks by method (cap random per case):", ""]
    lines += _class_table("method", [(m, [r for r in stacks if r["method"] == m])
                                     for m in METHODS])
    lines += ["", "Stacks through the loft methods by cap:", ""]
    lines += _class_table("cap", [(cap, [r for r in stacks if r["method"] in LOFTS
                                         and r["cap"] == cap]) for cap in CAPS])
    bad = [r for r in rows if r["class"] not in ("ok", "clear error")]
    if bad:
        lines.append("")
        lines.append("Cases not ok:")
        lines.append("")
        for r in bad:
            lines.append(f"- case {r['id']} ({r['group']}, {r['kind']}, {r['format']}, "
                         f"{r['dtype']}, {r['method']}, cap {r['cap']}): **{r['class']}**: "
                         f"{r['why']}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-n", type=int, default=200, help="cases (default 200)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1, help="cases run at once (default 1)")
    p.add_argument("--budget", type=float, default=None, metavar="SECONDS",
                   help="start no case after this many seconds")
    p.add_argument("--timeout", type=float, default=300.0, metavar="SECONDS",
                   help="a run taking longer is a timeout (default 300)")
    p.add_argument("--save", type=Path, default=Path("fuzz_failures"),
                   help="folder for failing cases (default fuzz_failures)")
    p.add_argument("--first", type=int, default=0, help="first case number (default 0)")
    p.add_argument("--json", type=Path, default=None, help="write every row to this file")
    p.add_argument("--doc", type=Path, default=None,
                   help="write the summary into this Markdown page, after its DOC_MARK line")
    p.add_argument("--summarize", type=Path, default=None, metavar="JSON",
                   help="run nothing: summarise the rows a run wrote with --json")
    args = p.parse_args(argv)
    git_revision()
    if args.summarize is not None:
        data = json.loads(args.summarize.read_text())
        if isinstance(data, list):  # rows alone: the options are this command's
            data = {"rows": data, "meta": {
                "n": args.n, "seed": args.seed, "workers": args.workers, "budget": args.budget,
                "elapsed": sum(r["seconds"] for r in data), "revision": git_revision()}}
        rows, meta = data["rows"], data["meta"]
        for key in ("n", "seed", "workers", "budget"):
            setattr(args, key, meta[key])
        text = summary(rows, args, meta["elapsed"], revision=meta["revision"])
        print(text)
        if args.doc:
            _write_doc(args.doc, text)
        return 0
    t0 = time.perf_counter()
    rows = []
    ids = range(args.first, args.first + args.n)
    with cf.ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        pending = {}
        it = iter(ids)
        while True:
            while len(pending) < max(1, args.workers):
                if args.budget and time.perf_counter() - t0 > args.budget:
                    break
                i = next(it, None)
                if i is None:
                    break
                pending[pool.submit(one, args.seed, i, args.timeout, args.save)] = i
            if not pending:
                break
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                pending.pop(fut)
                row = fut.result()
                rows.append(row)
                print(f"{row['id']:4d} {row['class']:<18} {row['group']:<8} {row['kind']:<14} "
                      f"{str(row['format']):<16} {str(row['dtype']):<8} {row['method']:<9} "
                      f"{row['seconds']:6.1f}s  {row['why'][:90]}", flush=True)
    rows.sort(key=lambda r: r["id"])
    elapsed = time.perf_counter() - t0
    text = summary(rows, args, elapsed)
    print()
    print(text)
    if args.json:
        meta = {"n": args.n, "seed": args.seed, "workers": args.workers,
                "budget": args.budget, "elapsed": elapsed, "revision": git_revision()}
        args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    if args.doc:
        _write_doc(args.doc, text)
    return 0


def _write_doc(doc: Path, text: str) -> None:
    """Write ``text`` into the page ``doc`` after its :data:`DOC_MARK` line."""
    old = doc.read_text() if doc.exists() else "# Reliability\n"
    head = old.split(DOC_MARK)[0] if DOC_MARK in old else old + "\n"
    doc.write_text(head + DOC_MARK + "\n\n" + text)


if __name__ == "__main__":
    sys.exit(main())
