"""Leave-k-out benchmark: every reconstruction method against the slices it did not see.

Real label maps are thinned to every k-th slice (slices 0, k, 2k, ... of the whole stack,
at the same physical planes), each label is reconstructed from the thinned stack by each
method of :data:`slicerecon.reconstruct.METHODS`, and the surface is cut at the planes of the
slices that were left out.  Each cut is filled on the pixel grid (a pixel is inside iff its
centre is, by the even-odd rule) and compared with the label's true mask on that slice:

* **held-out Dice**: ``2 |A n B| / (|A| + |B|)`` over all left-out slices of a label together
  (slices between 0 and the last kept slice whose index is not a multiple of k);
* **kept-slice Dice**: the same just above each kept slice (``z + 1e-3 dz_k``) against that
  slice's own mask: a surface that passes through its own contours gives its slices back
  (1.0), so this measures how far a method strays from the data it was given;
* **volume error**: the mesh's signed volume against the full stack's voxel count times the
  voxel volume, relative;
* the mesh invariants (:func:`slicerecon.mesh.checks.check_mesh`) and the wall time.

Stacks (``../shared/data_real/``): the frog tissue map (labels 1-15; VTK textbook data),
the IBSI soft-tissue sarcoma STS_001 mask (CC BY 3.0, Vallieres et al. 2015, TCIA) and the
pyradiomics tumour labels (BSD-3).  A (stack, k, label) held on fewer than three kept slices
is skipped and listed.

The records are a cache: a re-run with ``--methods circular linear`` re-runs only those
methods and keeps every other record of the existing JSON (each record carries the git
revision it ran on), so after a change to the loft only the loft methods need re-running.

Run from the repository root (a full run takes about half an hour on 2 cores)::

    python pipelines/bench_leaveout.py                       # docs/leaveout.md, .json, figure
    python pipelines/bench_leaveout.py --quick               # smoke run, writes to /tmp
    python pipelines/bench_leaveout.py --methods circular linear parabolic   # loft only
    python pipelines/bench_leaveout.py --stacks frog --ks 4 --labels 2 6 --workers 1

This is a benchmark, not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import multiprocessing
import os
import shlex
import sys
import time
import warnings
from collections import namedtuple
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _bench import git_revision, machine_line  # pipelines/, the script's folder

from slicerecon.io.labelmap import Volume
from slicerecon.io.volume import read_volume
from slicerecon.measure.angles import plane_section
from slicerecon.mesh.checks import check_mesh
from slicerecon.reconstruct import METHODS, reconstruct

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data_real"

#: The default method, whose fidelity the targets are about.
REFERENCE = "circular"
#: The volumetric method the figure shows beside the reference.
FIGURE_OTHER = "sbi"
KS = (2, 3, 4)
#: A (stack, k, label) needs this many kept slices holding the label to be run.
MIN_KEPT = 3
#: Dice values are compared for the winner at this many decimals (ties count for all).
TIE_DECIMALS = 4
#: Target (a): the reference is best or tied best on at least this share of the cases.
WIN_SHARE = 0.90
#: Target (c): kept-slice Dice counted as 1.
KEPT_ONE = 0.9999
#: Kept-slice cuts lie this fraction of the thinned spacing above the slice.
KEPT_OFFSET = 1e-3
#: Held-out cuts are the mean of the fills this fraction of dz below and above the slice.
HELD_OUT_EPS = 1e-3
#: Frog labels 1-15 (16-29 are stray voxels), named as in data_real/README.md.
FROG_NAMES = {1: "blood", 2: "brain", 3: "duodenum", 4: "eye_retina", 5: "eye_white",
              6: "heart", 7: "ileum", 8: "kidney", 9: "l_intestine", 10: "liver", 11: "lung",
              12: "nerve", 13: "skeleton", 14: "spleen", 15: "stomach"}
#: Stack name -> (file under DATA, labels to run or None for all present).
STACKS = {
    "frog": ("frogtissue/frogtissue.mhd", tuple(FROG_NAMES)),
    "sts001": ("ibsi_sts001/CT_mask.nii.gz", None),
    "lung2": ("pyradiomics_labels/lung2_label.nrrd", None),
    "brain1": ("pyradiomics_labels/brain1_label.nrrd", None),
    "lung1": ("pyradiomics_labels/lung1_label.nrrd", None),
    "brain2": ("pyradiomics_labels/brain2_label.nrrd", None),
    "breast1": ("pyradiomics_labels/breast1_label.nrrd", None),
}
QUICK = {"stacks": ("brain1", "lung2"), "ks": (2,), "methods": ("circular", "linear", "mc", "sbi")}
QUICK_DIR = Path("/tmp/slicerecon_leaveout_quick")
N_WORST = 4
#: Write the partial JSON after this many finished jobs (a crashed run resumes with --resume).
SAVE_EVERY = 10

Grid = namedtuple("Grid", "x0 y0 dx dy ny nx")
Grid.__doc__ = """Pixel centres ``x0 + i dx`` (``i < nx``) by ``y0 + j dy`` (``j < ny``), mm."""


# --------------------------------------------------------------------------------------
# the thinned stack
# --------------------------------------------------------------------------------------


def reduce_volume(vol: Volume, k: int) -> Volume:
    """Every ``k``-th slice of ``vol`` (0, k, 2k, ...) at the same physical planes.

    The origin is the centre of voxel ``(0, 0, 0)`` and slice ``m`` sits at
    ``frame_origin + m dz``, so keeping slice 0, the origin and the direction and taking
    ``k dz`` as the spacing puts kept slice ``m`` where slice ``m k`` of ``vol`` is.
    """
    dz, dy, dx = vol.spacing
    return Volume(labels=vol.labels[::k], spacing=(dz * k, dy, dx), origin=vol.origin,
                  direction=vol.direction, label_names=vol.label_names, path=vol.path)


def kept_slices(n: int, k: int) -> np.ndarray:
    """Indices (into the full stack of ``n`` slices) of the slices kept: 0, k, 2k, ..."""
    return np.arange(0, n, k)


def held_out_slices(n: int, k: int) -> np.ndarray:
    """Indices of the slices left out between slice 0 and the last kept slice."""
    s = np.arange(kept_slices(n, k)[-1] + 1)
    return s[s % k != 0]


def slice_z(vol: Volume, s) -> np.ndarray:
    """Frame z (mm) of slice(s) ``s`` of ``vol``."""
    return float(vol.frame_origin[2]) + np.asarray(s, float) * float(vol.spacing[0])


def slices_holding(vol: Volume, label: int) -> np.ndarray:
    """Indices of the slices of ``vol`` that hold ``label``."""
    return np.flatnonzero((vol.labels == label).any(axis=(1, 2)))


# --------------------------------------------------------------------------------------
# scoring: fill a plane section on the pixel grid, compare with the mask
# --------------------------------------------------------------------------------------


def _row_crossings(segs: np.ndarray, grid: Grid):
    """``(rows, x)`` of every crossing of a segment with a pixel-centre row, half-open in y
    (a segment crosses row ``y`` when ``min(y0, y1) <= y < max(y0, y1)``)."""
    p, q = segs[:, 0], segs[:, 1]
    a, b = (p[:, 1] - grid.y0) / grid.dy, (q[:, 1] - grid.y0) / grid.dy
    first = np.ceil(np.minimum(a, b)).astype(np.int64)
    count = np.ceil(np.maximum(a, b)).astype(np.int64) - first
    seg = np.repeat(np.arange(len(segs)), count)
    rows = first[seg] + np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
    y = grid.y0 + rows * grid.dy
    t = (y - p[seg, 1]) / (q[seg, 1] - p[seg, 1])
    x = p[seg, 0] + t * (q[seg, 0] - p[seg, 0])
    return rows, x


def scanline_fill(segs, grid: Grid) -> np.ndarray:
    """``(ny, nx)`` bool: pixel centres inside the segments by the even-odd rule.

    Parameters
    ----------
    segs : (m, 2, 2) float
        Segments ``(x, y)`` in mm, in any order and direction, that form closed loops (the
        section of a closed surface).
    grid : Grid
        The pixel centres.

    Notes
    -----
    A centre is inside when an odd number of crossings of its row lie strictly left of it:
    each crossing adds one to every pixel right of it (a histogram of the crossings' first
    pixel, summed along the row), so no loop runs over rows or pixels.
    """
    out = np.zeros((grid.ny, grid.nx + 1), np.int64)
    segs = np.asarray(segs, float).reshape(-1, 2, 2)
    if len(segs):
        rows, x = _row_crossings(segs, grid)
        keep = (rows >= 0) & (rows < grid.ny)
        col = np.floor((x[keep] - grid.x0) / grid.dx).astype(np.int64) + 1
        flat = rows[keep] * (grid.nx + 1) + np.clip(col, 0, grid.nx)
        out = np.bincount(flat, minlength=out.size).reshape(out.shape)
    return (np.cumsum(out, axis=1)[:, :grid.nx] & 1).astype(bool)


def dice(inter: int, n_a: int, n_b: int) -> float:
    """``2 |A n B| / (|A| + |B|)``; 1.0 when both are empty."""
    return 1.0 if n_a + n_b == 0 else 2.0 * inter / (n_a + n_b)


def _span(held: np.ndarray, pix: np.ndarray, n: int) -> slice:
    """Indices from the least to the greatest of ``held`` (int) and ``pix`` (float pixel
    coordinates), one wider each side, clipped to ``[0, n)``."""
    lo = min(int(held[0]), int(np.floor(pix.min()))) if len(pix) else int(held[0])
    hi = max(int(held[-1]), int(np.ceil(pix.max()))) if len(pix) else int(held[-1])
    return slice(max(lo - 1, 0), min(hi + 2, n))


def label_window(full: Volume, label: int, V: np.ndarray) -> tuple[slice, slice]:
    """Rows and columns of ``full`` that hold ``label`` or lie under the mesh's frame
    vertices ``V``, one pixel wider, clipped to the grid."""
    m = full.labels == label
    fx, fy, _ = full.frame_origin
    _, dy, dx = full.spacing
    _, ny, nx = full.shape
    return (_span(np.flatnonzero(m.any(axis=(0, 2))), (V[:, 1] - fy) / dy, ny),
            _span(np.flatnonzero(m.any(axis=(0, 1))), (V[:, 0] - fx) / dx, nx))


def window_grid(full: Volume, rows: slice, cols: slice) -> Grid:
    """The pixel centres of ``full`` in the window ``rows``, ``cols``, frame mm."""
    fx, fy, _ = full.frame_origin
    _, dy, dx = full.spacing
    return Grid(fx + cols.start * dx, fy + rows.start * dy, dx, dy,
                rows.stop - rows.start, cols.stop - cols.start)


class Sectioner:
    """Fills of the plane sections of one mesh ``(V, F)`` (frame mm) on one pixel grid.

    Holds each face's z range, so that each plane only cuts the faces it can cross.
    """

    def __init__(self, V, F, grid: Grid):
        self.V, self.F, self.grid = np.asarray(V, float), np.asarray(F), grid
        zf = self.V[self.F, 2]
        self.zlo, self.zhi = zf.min(axis=1), zf.max(axis=1)

    def segments(self, z: float) -> np.ndarray:
        """``(m, 2, 2)`` the section's segments at height ``z``, as :func:`plane_section`."""
        sel = (self.zlo < z) & (self.zhi >= z)  # plane_section's own test: corners both sides
        return plane_section(self.V, self.F[sel], z)

    def fill(self, z: float) -> np.ndarray:
        """``(ny, nx)`` bool: the section at height ``z`` filled on the grid."""
        return scanline_fill(self.segments(z), self.grid)


def compare_slices(cut: Sectioner, truth: np.ndarray, z: np.ndarray, *, eps: float = 0.0) -> np.ndarray:
    """``(n, 3)`` float: ``|A n B|``, ``|A|`` (truth) and ``|B|`` (cut) on each slice, for
    ``truth`` ``(n, ny, nx)`` bool masks and the cut at each height ``z``.

    With ``eps`` the cut is the mean of the fills at ``z - eps`` and ``z + eps``: where a
    face lies in the plane (a flat cap or step of marching cubes, half-way between two
    slices) the pixels under it count one half, whatever side a tie-break would give them.
    """
    out = np.zeros((len(z), 3))
    for i, (t, zi) in enumerate(zip(truth, z)):
        if eps:
            b = 0.5 * (cut.fill(float(zi) - eps).astype(float) + cut.fill(float(zi) + eps))
        else:
            b = cut.fill(float(zi)).astype(float)
        out[i] = b[t].sum(), np.count_nonzero(t), b.sum()
    return out


def _pooled(counts: np.ndarray, slices: np.ndarray, prefix: str) -> dict:
    """Dice over all rows of ``counts`` together, the pixel counts, and the slice with the
    most differing pixels (its index into the full stack)."""
    inter, n_true, n_mesh = (float(v) for v in counts.sum(axis=0))
    diff = counts[:, 1] + counts[:, 2] - 2 * counts[:, 0]
    worst = int(np.argmax(diff)) if len(diff) else 0
    return {f"{prefix}_dice": dice(inter, n_true, n_mesh), f"{prefix}_slices": len(slices),
            f"{prefix}_true_px": n_true, f"{prefix}_mesh_px": n_mesh,
            f"{prefix}_missed_px": n_true - inter, f"{prefix}_extra_px": n_mesh - inter,
            f"{prefix}_worst_slice": int(slices[worst]) if len(slices) else None,
            f"{prefix}_worst_diff_px": float(diff[worst]) if len(diff) else 0.0}


def _in_reach(slices: np.ndarray, z: np.ndarray, holding: np.ndarray, V: np.ndarray):
    """The slices (and heights) that the label's true mask or the mesh can reach."""
    near = np.isin(slices, holding)
    if len(V):
        near |= (z >= V[:, 2].min()) & (z <= V[:, 2].max())
    return slices[near], z[near]


def interior(slices: np.ndarray, holding: np.ndarray, k: int) -> np.ndarray:
    """``(n,)`` bool: which of ``slices`` lie strictly between the first and the last kept
    slice that hold the label (``holding``: the slices that hold it), where the surface
    interpolates; the others lie beyond them, where only a cap can reach."""
    kept = holding[holding % k == 0]
    if len(kept) == 0:
        return np.zeros(len(slices), bool)
    return (slices > kept[0]) & (slices < kept[-1])


def score_mesh(V, F, full: Volume, label: int, k: int) -> dict:
    """Held-out (all, and interior: see :func:`interior`) and kept-slice Dice of the mesh
    ``(V, F)`` (frame mm) of ``label``, reconstructed from every ``k``-th slice of ``full``."""
    rows, cols = label_window(full, label, V)
    cut = Sectioner(V, F, window_grid(full, rows, cols))
    holding = slices_holding(full, label)
    n = full.shape[0]
    out = {}
    dz = float(full.spacing[0])
    for prefix, slices, dz_up, eps in (("heldout", held_out_slices(n, k), 0.0, HELD_OUT_EPS * dz),
                                       ("kept", kept_slices(n, k), KEPT_OFFSET * k * dz, 0.0)):
        s, z = _in_reach(slices, slice_z(full, slices), holding, np.asarray(V))
        truth = full.labels[s, rows, cols] == label
        counts = compare_slices(cut, truth, z + dz_up, eps=eps)
        out.update(_pooled(counts, s, prefix))
        if prefix == "heldout":
            inside = interior(s, holding, k)
            out.update(_pooled(counts[inside], s[inside], "interior"))
            # [slice, |A n B|, |A|, |B|] of each left-out slice in reach
            out["heldout_per_slice"] = np.column_stack([s, counts]).tolist()
    return out


def true_volume(full: Volume, label: int) -> float:
    """Voxel count of ``label`` times the voxel volume, mm^3."""
    return float(full.voxel_counts()[label] * np.prod(full.spacing))


# --------------------------------------------------------------------------------------
# one job: (stack, k, label, method)
# --------------------------------------------------------------------------------------


@functools.cache
def stack_volume(stack: str) -> Volume:
    """The full stack, read once per process."""
    return read_volume(DATA / STACKS[stack][0])


@functools.cache
def reduced_volume(stack: str, k: int) -> Volume:
    """The stack thinned to every ``k``-th slice, made once per process."""
    return reduce_volume(stack_volume(stack), k)


def label_name(stack: str, label: int) -> str:
    return FROG_NAMES.get(label, str(label)) if stack == "frog" else str(label)


def _first_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}"[:200]


def mesh_verdict(V, F) -> dict:
    """The invariants :func:`check_mesh` counts, as the record keeps them."""
    try:
        c = check_mesh(V, F)
    except Exception as exc:  # noqa: BLE001  recorded, the benchmark goes on
        return {"valid": False, "problems": [f"check failed: {_first_line(exc)}"]}
    return {"valid": c.ok, "problems": c.problems(), "watertight": c.watertight,
            "manifold": c.manifold, "self_intersecting_faces": c.n_self_intersecting_faces,
            "genus": c.genus, "n_components": c.n_components, "signed_volume": c.signed_volume}


def made_by(info: dict) -> dict:
    """``made_by`` (the method whose surface it is) and, for a fallback, ``loft_failed``."""
    out = {"made_by": info["method"]}
    if "loft_failed" in info:
        out["loft_failed"] = str(info["loft_failed"])[:300]
    return out


def run_job(job: tuple) -> dict:
    """Reconstruct, check and score one ``(stack, k, label, method)``; the record."""
    stack, k, label, method = job
    full, vol = stack_volume(stack), reduced_volume(stack, k)
    rec = {"stack": stack, "k": int(k), "label": int(label), "label_name": label_name(stack, label),
           "method": method}
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a loft's fallback is recorded as made_by
            mesh = reconstruct(vol, label=int(label), method=method)
    except Exception as exc:  # noqa: BLE001  recorded, the benchmark goes on
        return {**rec, "status": "error", "error": _first_line(exc),
                "seconds": time.perf_counter() - t0}
    rec.update(seconds=time.perf_counter() - t0, **made_by(mesh.info),
               n_faces=len(mesh.faces), **mesh_verdict(mesh.vertices, mesh.faces))
    t1 = time.perf_counter()
    rec.update(score_mesh(vol.to_frame(mesh.vertices), mesh.faces, full, label, k))
    truth = true_volume(full, label)
    if "signed_volume" in rec:
        rec.update(volume_true=truth, volume_error=rec["signed_volume"] / truth - 1.0)
    rec.update(status="ok" if rec["valid"] else "invalid", score_seconds=time.perf_counter() - t1)
    return rec


def warm_up(methods) -> None:
    """Run each method once on a small cylinder: its first call loads its libraries."""
    lab = np.zeros((4, 12, 12), np.uint8)
    lab[:, 3:9, 3:9] = 1
    vol = Volume.from_array(lab, spacing=(3.0, 1.0, 1.0))
    for m in methods:
        # a failure here is the real run's to record
        with warnings.catch_warnings(), contextlib.suppress(Exception):
            warnings.simplefilter("ignore")
            reconstruct(vol, label=1, method=m)


# --------------------------------------------------------------------------------------
# the plan, the cache and the pool
# --------------------------------------------------------------------------------------


def record_key(r: dict) -> tuple:
    return r["stack"], int(r["k"]), int(r["label"]), r["method"]


def plan(stacks, ks, methods, frog_labels=None) -> tuple[list[tuple], list[dict]]:
    """The jobs ``(stack, k, label, method)`` and the skipped ``(stack, k, label)`` (fewer
    than :data:`MIN_KEPT` kept slices hold the label), the largest labels first."""
    jobs, skipped = [], []
    for stack in stacks:
        full = stack_volume(stack)
        counts = full.voxel_counts()
        wanted = STACKS[stack][1] or tuple(counts)
        if stack == "frog" and frog_labels:
            wanted = tuple(frog_labels)
        for label in (lab for lab in wanted if lab in counts):
            holding = slices_holding(full, label)
            for k in ks:
                n_kept = int(np.count_nonzero(holding % k == 0))
                if n_kept < MIN_KEPT:
                    skipped.append({"stack": stack, "k": int(k), "label": int(label),
                                    "kept_slices": n_kept})
                    continue
                jobs += [(stack, int(k), int(label), m, counts[label] / k) for m in methods]
    jobs.sort(key=lambda j: -j[4])
    return [j[:4] for j in jobs], skipped


def load_cache(path: Path) -> dict:
    """The JSON of an earlier run (records, skipped and runs), or empty lists."""
    if not path.exists():
        return {"records": [], "skipped": [], "runs": []}
    data = json.loads(path.read_text())
    return {key: data.get(key, []) for key in ("records", "skipped", "runs")}


def merge(cached: list[dict], new: list[dict]) -> list[dict]:
    """Records of ``new`` and those of ``cached`` for keys not in ``new``, in report order."""
    by_key = {record_key(r): r for r in cached}
    by_key.update({record_key(r): r for r in new})
    stacks, methods = list(STACKS), list(METHODS)
    return sorted(by_key.values(), key=lambda r: (
        stacks.index(r["stack"]) if r["stack"] in stacks else 99, r["k"], r["label"],
        methods.index(r["method"]) if r["method"] in methods else 99))


def merge_skipped(cached: list[dict], new: list[dict], records: list[dict]) -> list[dict]:
    """Skipped entries of both runs, without those that now have records."""
    ran = {record_key(r)[:3] for r in records}
    out = {(s["stack"], s["k"], s["label"]): s for s in cached + new}
    return [s for key, s in sorted(out.items()) if key not in ran]


def _print_record(r: dict, done: int, total: int) -> None:
    fell = f" (made by {r['made_by']})" if r.get("made_by", r["method"]) != r["method"] else ""
    body = (f"[{r['error']}]" if r["status"] == "error" else
            f"held-out {r['heldout_dice']:.4f}  kept {r['kept_dice']:.4f}  "
            f"dV {100 * r.get('volume_error', float('nan')):+.1f} %  {r['status']}{fell}")
    print(f"{done:4d}/{total} {r['stack']:8s} k{r['k']} {r['label_name'][:12]:12s} "
          f"{r['method']:10s} {r['seconds']:7.2f} s  {body}", flush=True)


def run_jobs(jobs, *, workers: int, methods, on_record) -> list[dict]:
    """Run the jobs (in a pool of ``workers`` spawned processes when above 1), handing each
    record to ``on_record`` as it comes."""
    out = []
    if workers <= 1:
        warm_up(methods)
        results = map(run_job, jobs)
        pool = None
    else:
        pool = multiprocessing.get_context("spawn").Pool(workers, initializer=warm_up,
                                                         initargs=(tuple(methods),))
        results = pool.imap_unordered(run_job, jobs, chunksize=1)
    try:
        for rec in results:
            # the parent's revision, asked before this run wrote anything
            out.append({**rec, "git": git_revision()})
            on_record(out[-1], out)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return out


# --------------------------------------------------------------------------------------
# summaries and targets
# --------------------------------------------------------------------------------------


def dice_table(records: list[dict], field: str = "heldout_dice") -> dict:
    """``{(stack, k): {label: {method: Dice or None (error)}}}``."""
    out: dict = {}
    for r in records:
        row = out.setdefault((r["stack"], r["k"]), {}).setdefault(r["label"], {})
        row[r["method"]] = r.get(field)
    return out


def winners(row: dict) -> list[str]:
    """The methods of ``{method: Dice or None}`` with the highest Dice at
    :data:`TIE_DECIMALS` decimals (all of them where tied); none if none scored."""
    scored = {m: round(v, TIE_DECIMALS) for m, v in row.items() if v is not None}
    if not scored:
        return []
    best = max(scored.values())
    return [m for m, v in scored.items() if v == best]


def mean_dice(labels: dict, methods) -> dict:
    """``{method: mean over labels}`` of ``{label: {method: Dice}}``; an error (no surface)
    counts as 0, a method missing from a label leaves the mean undefined (None)."""
    out = {}
    for m in methods:
        vals = [row[m] if row[m] is not None else 0.0 for row in labels.values() if m in row]
        out[m] = float(np.mean(vals)) if len(vals) == len(labels) else None
    return out


def rank_of(means: dict, method: str) -> int | None:
    """1 + how many methods have a higher mean (at :data:`TIE_DECIMALS`) than ``method``."""
    if means.get(method) is None:
        return None
    ref = round(means[method], TIE_DECIMALS)
    return 1 + sum(round(v, TIE_DECIMALS) > ref for v in means.values() if v is not None)


def win_counts(table: dict, methods) -> dict:
    """How many (stack, k, label) each method wins (ties count for every tied method)."""
    counts = dict.fromkeys(methods, 0)
    for labels in table.values():
        for row in labels.values():
            for m in winners(row):
                counts[m] = counts.get(m, 0) + 1
    return counts


def target_a(table: dict) -> dict:
    cases = [(key, lab) for key, labels in table.items() for lab, row in labels.items()
             if REFERENCE in row]
    won = [c for c in cases if REFERENCE in winners(table[c[0]][c[1]])]
    share = len(won) / len(cases) if cases else None
    lost = [f"{s} k{k} {lab}" for (s, k), lab in cases if (((s, k), lab) not in won)]
    return {"ok": None if share is None else share >= WIN_SHARE, "won": len(won),
            "cases": len(cases), "share": share, "lost": lost}


def target_b(table: dict, methods) -> dict:
    rows = []
    for key, labels in table.items():
        means = mean_dice(labels, methods)
        if len(labels) < 3 or means.get(REFERENCE) is None:
            continue
        others = {m: v for m, v in means.items() if m != REFERENCE and v is not None}
        best = max(others, key=others.get) if others else None
        rows.append({"stack": key[0], "k": key[1], "ok": all(means[REFERENCE] > v for v in others.values()),
                     "mean": means[REFERENCE], "best_other": best,
                     "best_other_mean": others.get(best)})
    return {"ok": all(r["ok"] for r in rows) if rows else None, "rows": rows}


def target_c(records: list[dict]) -> dict:
    ref = [r for r in records if r["method"] == REFERENCE and "kept_dice" in r]
    low = [{"stack": r["stack"], "k": r["k"], "label": r["label_name"], "dice": r["kept_dice"],
            "missed_px": r["kept_missed_px"], "extra_px": r["kept_extra_px"],
            "true_px": r["kept_true_px"], "worst_slice": r["kept_worst_slice"],
            "worst_diff_px": r["kept_worst_diff_px"]}
           for r in ref if r["kept_dice"] < KEPT_ONE]
    low.sort(key=lambda x: x["dice"])
    return {"ok": None if not ref else not low,
            "min": min((r["kept_dice"] for r in ref), default=None), "below": low}


def target_d(records: list[dict]) -> dict:
    bad = [r for r in records if r["status"] == "invalid"]
    return {"ok": not bad, "invalid": [
        f"{r['stack']} k{r['k']} {r['label_name']} {r['method']}: {'; '.join(r['problems'])}"
        for r in bad]}


def targets(records: list[dict], methods) -> dict:
    table = dice_table(records)
    return {"a": target_a(table), "b": target_b(table, methods), "c": target_c(records),
            "d": target_d(records)}


def _verdict(ok) -> str:
    return "not assessed" if ok is None else ("**met**" if ok else "**missed**")


def target_lines(t: dict) -> list[str]:
    a, b, c, d = t["a"], t["b"], t["c"], t["d"]
    share = "-" if a["share"] is None else f"{100 * a['share']:.0f} %"
    lines = [(f"- (a) {REFERENCE} best or tied best (at {TIE_DECIMALS} decimals) on at least "
             f"{100 * WIN_SHARE:.0f} % of the (stack, k, label): {_verdict(a['ok'])}, "
             f"{a['won']} of {a['cases']} ({share}).")]
    brow = "; ".join(f"{r['stack']} k{r['k']}: {r['mean']:.4f} vs {r['best_other']} "
                     f"{_f(r['best_other_mean'], '.4f')}" for r in b["rows"]) or "no (stack, k) with 3 labels"
    lines.append(f"- (b) on every (stack, k) with at least 3 labels its mean held-out Dice is "
                 f"above every other method's: {_verdict(b['ok'])} ({brow}).")
    lines.append(f"- (c) kept-slice Dice 1.0 for {REFERENCE} (at least {KEPT_ONE}): "
                 f"{_verdict(c['ok'])}, min {_f(c['min'], '.5f')}; "
                 f"{len(c['below'])} (stack, k, label) below.")
    lines.append(f"- (d) every mesh valid (`check_mesh`): {_verdict(d['ok'])}, "
                 f"{len(d['invalid'])} invalid.")
    return lines


# --------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------


def _f(v, fmt=".4f") -> str:
    return "-" if v is None else format(v, fmt)


def _cell(v, best: bool) -> str:
    s = "error" if v is None else f"{v:.4f}"
    return f"**{s}**" if best else s


def mean_table(table: dict, methods) -> list[str]:
    lines = ["| stack | k | dz_k mm | labels | " + " | ".join(methods) + f" | {REFERENCE} rank |",
             "|---|---|---|---|" + "---|" * (len(methods) + 1)]
    for (stack, k), labels in table.items():
        means = mean_dice(labels, methods)
        top = winners(means)
        cells = [("-" if means[m] is None else _cell(means[m], m in top)) for m in methods]
        dz = float(stack_volume(stack).spacing[0]) * k
        lines.append(f"| {stack} | {k} | {dz:.3g} | {len(labels)} | " + " | ".join(cells)
                     + f" | {_f(rank_of(means, REFERENCE), 'd')} |")
    return lines


def label_tables(table: dict, methods, records) -> list[str]:
    names = {record_key(r)[:3]: r["label_name"] for r in records}
    out = []
    for (stack, k), labels in table.items():
        out += [f"### {stack}, k = {k}", "",
                "| label | " + " | ".join(methods) + " | winner |",
                "|---|" + "---|" * (len(methods) + 1)]
        for lab, row in labels.items():
            top = winners(row)
            cells = [("-" if m not in row else _cell(row[m], m in top)) for m in methods]
            out.append(f"| {names[(stack, k, lab)]} | " + " | ".join(cells) + f" | {', '.join(top)} |")
        out.append("")
    return out


def kept_table(records, methods) -> list[str]:
    table = dice_table(records, "kept_dice")
    lines = ["| stack | k | " + " | ".join(f"{m} min" for m in methods) + " |",
             "|---|---|" + "---|" * len(methods)]
    for (stack, k), labels in table.items():
        mins = [min((row[m] for row in labels.values() if row.get(m) is not None), default=None)
                for m in methods]
        lines.append(f"| {stack} | {k} | " + " | ".join(_f(v) for v in mins) + " |")
    return lines


def volume_table(records, methods) -> list[str]:
    table = dice_table(records, "volume_error")
    lines = ["| stack | k | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for (stack, k), labels in table.items():
        vals = [[100 * abs(row[m]) for row in labels.values() if row.get(m) is not None] for m in methods]
        lines.append(f"| {stack} | {k} | " + " | ".join(_f(np.mean(v) if v else None, ".1f") for v in vals) + " |")
    return lines


def kept_low_lines(c: dict) -> list[str]:
    if not c["below"]:
        return [f"None: every kept-slice Dice of {REFERENCE} is at least {KEPT_ONE}."]
    lines = ["| stack | k | label | kept Dice | true px | missed px | extra px | worst slice (px differing) |",
             "|---|---|---|---|---|---|---|---|"]
    for x in c["below"]:
        lines.append(f"| {x['stack']} | {x['k']} | {x['label']} | {x['dice']:.5f} | {x['true_px']:g} "
                     f"| {x['missed_px']:g} | {x['extra_px']:g} | {x['worst_slice']} ({x['worst_diff_px']:g}) |")
    return lines


def event_lines(records) -> dict[str, list[str]]:
    """Errors, fallbacks (made_by != method) and invalid meshes, one line each."""
    def where(r):
        return f"{r['stack']} k{r['k']} {r['label_name']} {r['method']}"

    return {"errors": [f"- {where(r)}: {r['error']}" for r in records if r["status"] == "error"],
            "fallbacks": [f"- {where(r)}: made by {r['made_by']} ({r.get('loft_failed', '')})"
                          for r in records if r.get("made_by", r["method"]) != r["method"]],
            "invalid": [f"- {where(r)}: {'; '.join(r['problems'])}"
                        for r in records if r["status"] == "invalid"]}


def time_table(records, methods) -> list[str]:
    lines = ["| method | runs | reconstruct s | scoring s |", "|---|---|---|---|"]
    for m in methods:
        rs = [r for r in records if r["method"] == m]
        lines.append(f"| {m} | {len(rs)} | {sum(r['seconds'] for r in rs):.1f} | "
                     f"{sum(r.get('score_seconds', 0.0) for r in rs):.1f} |")
    return lines


def stack_lines(records, skipped) -> list[str]:
    lines = ["| stack | file | shape (z, y, x) | spacing (dz, dy, dx) mm |", "|---|---|---|---|"]
    for stack in dict.fromkeys([r["stack"] for r in records] + [s["stack"] for s in skipped]):
        v = stack_volume(stack)
        lines.append(f"| {stack} | `{STACKS[stack][0]}` | {v.shape} | "
                     f"{tuple(round(s, 4) for s in v.spacing)} |")
    return lines


PROTOCOL = f"""\
**Protocol.** Each stack is thinned to every k-th slice (slices 0, k, 2k, ... of the whole
stack; same origin and direction, spacing k dz, so kept slice m lies at the plane of slice
m k) and each label is reconstructed from the thinned stack by each method. The mesh, moved
into the image-aligned frame (`Volume.to_frame`: axis-aligned mm, slice s at
`frame_origin[2] + s dz`), is cut by the plane of each left-out slice between slice 0 and
the last kept slice (`slicerecon.measure.angles.plane_section`); the cut is filled on the
pixel grid (a pixel is inside iff its centre is, by the even-odd rule along each pixel row,
half-open in y) and compared with the label's true mask on that slice. The cut is the mean
of the fills {HELD_OUT_EPS:g} dz below and above the slice, so that where a face lies in the
plane (marching cubes puts its flat caps and steps half-way between kept slices, which for
even k is a left-out slice) the pixels under it count one half. **Held-out Dice** is
2|A n B| / (|A| + |B|) over all left-out slices of a label together. **Kept-slice Dice** is
the same with cuts {KEPT_OFFSET:g} k dz above each kept slice, against that slice's mask: a
surface that passes through its own contours gives its slices back (1.0), so it measures how
far a method strays from the data it was given, and is a check of the scoring itself (marching
cubes passes its level-0.5 contour between inside and outside pixel centres). The loft
methods loft the label's contours smoothed (`stack_contours(..., smooth=True)`, the default),
so their kept-slice Dice falls short of 1 by the pixel centres the smoothing moves a contour
across. **Volume error**
is the mesh's signed volume against the full stack's voxel count times the voxel volume,
|relative| in %. Winners are taken at {TIE_DECIMALS} decimals, ties counting for every tied
method. In means over labels, a run that raised (no surface) counts as Dice 0. Time is the
wall time of `reconstruct` alone; the meshes are checked by `slicerecon.mesh.checks.check_mesh`
(watertight, manifold, outward, no self-intersection, no degenerate face).
"""


def report(records, skipped, methods, t: dict, *, header: list[str], figure_rel) -> str:
    table = dice_table(records)
    ev = event_lines(records)
    wins = win_counts(table, methods)
    revs = {}
    for r in records:
        revs[r["git"]] = revs.get(r["git"], 0) + 1
    md = [*header, "", "Records by code revision: "
          + ", ".join(f"git {g} ({n})" for g, n in revs.items()) + ".", "",
          *stack_lines(records, skipped), "", PROTOCOL, "## Targets", "", *target_lines(t), "",
          "## Mean held-out Dice per method", "",
          ("Mean over the labels of each (stack, k) of the held-out Dice; the best in bold; "
          f"the last column is the rank of {REFERENCE}'s mean."), "",
          *mean_table(table, methods), "",
          ("**Interior** held-out Dice: the same over the left-out slices strictly between the "
          "first and the last kept slice holding the label, where the surface interpolates (the "
          "left-out slices beyond them are reached by the caps alone, or by nothing):"), "",
          *mean_table(dice_table(records, "interior_dice"), methods), "", "## Wins", "",
          "Winner per (stack, k, label) by held-out Dice (ties count for all tied): wins per method.", "",
          "| " + " | ".join(methods) + " |", "|" + "---|" * len(methods),
          "| " + " | ".join(str(wins.get(m, 0)) for m in methods) + " |", "",
          f"{REFERENCE} not best on: " + (", ".join(t["a"]["lost"]) or "none") + ".", "",
          "## Kept-slice Dice", "", "Least kept-slice Dice over the labels of each (stack, k):", "",
          *kept_table(records, methods), "",
          (f"(stack, k, label) where {REFERENCE}'s kept-slice Dice is below {KEPT_ONE}, with the "
          "pixels that differ over all kept slices:"), "", *kept_low_lines(t["c"]), "",
          "## Volume error", "", "Mean |relative volume error| over the labels, %:", "",
          *volume_table(records, methods), "",
          "## Fallbacks, errors, invalid meshes", "",
          f"Fallbacks (made_by differs from the method asked for): {len(ev['fallbacks'])}.", "",
          *ev["fallbacks"], "", f"Errors: {len(ev['errors'])}.", "", *ev["errors"], "",
          f"Invalid meshes: {len(ev['invalid'])}.", "", *ev["invalid"], "",
          "## Time", "", *time_table(records, methods), "",
          "## Skipped", "", f"Fewer than {MIN_KEPT} kept slices hold the label:", "",
          *[f"- {s['stack']} k{s['k']} label {s['label']} ({s['kept_slices']} kept slices)" for s in skipped],
          ""]
    if figure_rel:
        md += ["## Worst cases", "", f"![worst held-out Dice of {REFERENCE}]({figure_rel})", "",
               (f"The {N_WORST} (stack, k, label) where {REFERENCE} has the lowest held-out Dice, "
               "each at its interior left-out slice with the most differing pixels (the slices "
               "beyond the last kept slice, often worse, show an empty cut): the true mask (grey), "
               f"the pixels {REFERENCE}'s cut adds (red) and misses (blue), the cuts of "
               f"{REFERENCE} (dark red) and {FIGURE_OTHER} (green, dashed), and the true "
               "outlines on the kept slices below and above (black, dotted)."), ""]
    md += ["## Per-label held-out Dice", "", *label_tables(table, methods, records)]
    return "\n".join(md)


# --------------------------------------------------------------------------------------
# the figure
# --------------------------------------------------------------------------------------


def worst_cases(records, n: int) -> list[dict]:
    ref = [r for r in records if r["method"] == REFERENCE and "heldout_dice" in r]
    return sorted(ref, key=lambda r: r["heldout_dice"])[:n]


def frame_mesh(vol: Volume, label: int, method: str):
    """``(V, F)`` of ``method``'s surface in the frame, or None where it fails."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = reconstruct(vol, label=label, method=method)
    except Exception:  # noqa: BLE001  the record has the error; the panel goes without
        return None
    return vol.to_frame(mesh.vertices), mesh.faces


def figure_case(r: dict) -> dict:
    """What the panel of one worst case shows: the window, the true masks of the slice and
    of the kept slices around it, and the reference's and the other method's cuts."""
    full, vol = stack_volume(r["stack"]), reduced_volume(r["stack"], r["k"])
    s, k, label = r.get("interior_worst_slice") or r["heldout_worst_slice"], r["k"], r["label"]
    meshes = {m: frame_mesh(vol, label, m) for m in (REFERENCE, FIGURE_OTHER)}
    meshes = {m: mesh for m, mesh in meshes.items() if mesh is not None}
    rows, cols = label_window(full, label, np.vstack([V for V, _ in meshes.values()]))
    grid = window_grid(full, rows, cols)
    z = float(slice_z(full, s))
    cuts = {m: Sectioner(V, F, grid) for m, (V, F) in meshes.items()}
    below, above = (s // k) * k, min((s // k + 1) * k, full.shape[0] - 1)
    return {"rec": r, "grid": grid, "slice": s, "truth": full.labels[s, rows, cols] == label,
            "kept": [full.labels[i, rows, cols] == label for i in (below, above)],
            "fills": {m: c.fill(z) for m, c in cuts.items()},
            "segments": {m: c.segments(z) for m, c in cuts.items()}}


def draw_case(ax, case: dict) -> None:
    from matplotlib.collections import LineCollection

    g, t = case["grid"], case["truth"]
    mine = case["fills"].get(REFERENCE, np.zeros_like(t))
    img = np.ones(t.shape + (3,))
    img[t] = (0.75, 0.75, 0.75)
    img[mine & ~t] = (1.0, 0.55, 0.55)
    img[t & ~mine] = (0.55, 0.65, 1.0)
    ext = (g.x0 - g.dx / 2, g.x0 + (g.nx - 0.5) * g.dx, g.y0 - g.dy / 2, g.y0 + (g.ny - 0.5) * g.dy)
    ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
    xs, ys = g.x0 + g.dx * np.arange(g.nx), g.y0 + g.dy * np.arange(g.ny)
    for m in case["kept"]:
        if m.any():
            ax.contour(xs, ys, m.astype(float), levels=[0.5], colors="k", linewidths=0.6,
                       linestyles="dotted")
    styles = {REFERENCE: ("darkred", "solid"), FIGURE_OTHER: ("green", "dashed")}
    for m, segs in case["segments"].items():
        ax.add_collection(LineCollection(segs, colors=styles[m][0], linestyles=styles[m][1],
                                         linewidths=1.0, label=m))
    r = case["rec"]
    d = ", ".join(f"{m} {dice(np.count_nonzero(f & t), np.count_nonzero(t), np.count_nonzero(f)):.3f}"
                  for m, f in case["fills"].items())
    ax.set_title(f"{r['stack']} k={r['k']} {r['label_name']}: held-out Dice {r['heldout_dice']:.3f}\n"
                 f"slice {case['slice']}: {d}", fontsize=8)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)


def legend_handles() -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return [Patch(color=(0.75, 0.75, 0.75), label="true mask"),
            Patch(color=(1.0, 0.55, 0.55), label=f"{REFERENCE} adds"),
            Patch(color=(0.55, 0.65, 1.0), label=f"{REFERENCE} misses"),
            Line2D([], [], color="darkred", label=f"{REFERENCE} cut"),
            Line2D([], [], color="green", linestyle="dashed", label=f"{FIGURE_OTHER} cut"),
            Line2D([], [], color="k", linestyle="dotted", lw=0.8, label="kept slices' masks")]


def render_figure(records, path: Path) -> bool:
    """The worst cases of the reference to ``path`` (PNG); False when there are none."""
    worst = worst_cases(records, N_WORST)
    if not worst:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(worst)
    ncol = min(n, 2)
    nrow = -(-n // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 5.0 * nrow), squeeze=False)
    for ax, r in zip(axes.ravel(), worst):
        draw_case(ax, figure_case(r))
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes[0, 0].legend(handles=legend_handles(), loc="upper right", fontsize=6)
    fig.suptitle(f"Leave-k-out: the worst held-out Dice of {REFERENCE} (frame mm)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# --------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stacks", nargs="+", choices=list(STACKS), default=None,
                    help=f"stacks (default all: {' '.join(STACKS)})")
    ap.add_argument("--ks", nargs="+", type=int, default=None, help="keep every k-th slice (default 2 3 4)")
    ap.add_argument("--methods", nargs="+", default=None, help="methods (default all registered)")
    ap.add_argument("--labels", nargs="+", type=int, default=None,
                    help="frog labels (default 1-15); other stacks run all their labels")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", type=Path, default=None,
                    help="folder of leaveout.md and leaveout.json (default docs/; /tmp with --quick)")
    ap.add_argument("--figure", type=Path, default=None,
                    help="PNG of the worst cases (default docs/img/leaveout_worst.png, or beside the report)")
    ap.add_argument("--no-figure", action="store_true", help="do not draw the figure")
    ap.add_argument("--quick", action="store_true",
                    help=f"smoke run: stacks {' '.join(QUICK['stacks'])}, k {QUICK['ks'][0]}, "
                         f"methods {' '.join(QUICK['methods'])}, to {QUICK_DIR}")
    ap.add_argument("--fresh", action="store_true", help="ignore the records of the existing JSON")
    ap.add_argument("--resume", action="store_true",
                    help="also keep existing records of the selected jobs made on this revision")
    args = ap.parse_args(argv)
    bad = [m for m in (args.methods or []) if m not in METHODS]
    if bad:
        ap.error(f"unknown method(s) {', '.join(bad)}; choose from {', '.join(METHODS)}")
    if any(k < 2 for k in args.ks or []):
        ap.error("--ks must be 2 or more")
    return args


def settings(args) -> dict:
    q = args.quick
    out = args.out or (QUICK_DIR if q else ROOT / "docs")
    default_fig = ROOT / "docs" / "img" / "leaveout_worst.png" if args.out is None and not q \
        else out / "leaveout_worst.png"
    return {"stacks": args.stacks or list(QUICK["stacks"] if q else STACKS),
            "ks": args.ks or list(QUICK["ks"] if q else KS),
            "methods": args.methods or list(QUICK["methods"] if q else METHODS),
            "md": out / "leaveout.md", "json": out / "leaveout.json",
            "figure": None if args.no_figure else (args.figure or default_fig)}


def header(runs: list[dict]) -> list[str]:
    date = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    last = runs[-1]
    lines = ["# Leave-k-out fidelity on real label maps", "",
             "Written by `pipelines/bench_leaveout.py`; do not edit by hand.", "",
             f"    {last['command']}", "",
             (f"Code: git {git_revision()}. Date: {date}. {machine_line()}. "
              f"This invocation ran {last['jobs']} jobs on {last['workers']} workers in "
              f"{last['seconds']:.0f} s.")]
    if len(runs) > 1:
        lines += ["", ("The records come from these runs (a run keeps the records of the runs "
                       "before it for the jobs it does not run):"), ""]
        lines += [f"- `{r['command']}`: git {r['git']}, {r['date']}, {r['jobs']} jobs, "
                  f"{r['seconds']:.0f} s" for r in runs]
    return lines


def write_outputs(cfg, records, skipped, methods, runs, *, complete=True) -> dict:
    t = targets(records, methods)
    cfg["json"].parent.mkdir(parents=True, exist_ok=True)
    cfg["json"].write_text(json.dumps({
        "command": runs[-1]["command"], "git": git_revision(), "machine": machine_line(),
        "complete": complete, "runs": runs, "methods": methods,
        "targets": t, "skipped": skipped, "records": records}, indent=1, default=float))
    if not complete:
        return t
    fig = cfg["figure"]
    drawn = fig is not None and render_figure(records, fig)
    rel = os.path.relpath(fig, cfg["md"].parent) if drawn else None
    cfg["md"].write_text(report(records, skipped, methods, t, header=header(runs), figure_rel=rel))
    print(f"wrote {cfg['md']} and {cfg['json']}" + (f" and {fig}" if drawn else ""))
    return t


def select_jobs(args, cfg, cache) -> tuple[list[tuple], list[dict]]:
    """The jobs of this run and the skipped (stack, k, label); with ``--resume``, without
    the jobs the cache holds a record of made on this revision."""
    jobs, skipped = plan(cfg["stacks"], cfg["ks"], cfg["methods"], args.labels)
    if args.resume:
        done = {record_key(r) for r in cache["records"] if r.get("git") == git_revision()}
        jobs = [j for j in jobs if j not in done]
    return jobs, skipped


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything
    cfg = settings(args)
    cache = {"records": [], "skipped": [], "runs": []} if args.fresh else load_cache(cfg["json"])
    jobs, skipped = select_jobs(args, cfg, cache)
    print(f"{len(jobs)} jobs, {len(skipped)} (stack, k, label) skipped, {args.workers} workers; "
          f"{len(cache['records'])} cached records", flush=True)
    used = set(cfg["methods"]) | {r["method"] for r in cache["records"]}
    methods = [m for m in METHODS if m in used] + sorted(used - set(METHODS))
    run = {"command": "python pipelines/bench_leaveout.py" + (" " + shlex.join(argv) if argv else ""),
           "git": git_revision(), "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
           "jobs": len(jobs), "workers": args.workers, "seconds": 0.0}
    t0 = time.perf_counter()

    def on_record(rec, done):
        _print_record(rec, len(done), len(jobs))
        if len(done) % SAVE_EVERY == 0:
            run["seconds"] = time.perf_counter() - t0
            write_outputs(cfg, merge(cache["records"], done), skipped, methods,
                          [*cache["runs"], run], complete=False)

    new = run_jobs(jobs, workers=args.workers, methods=cfg["methods"], on_record=on_record)
    run["seconds"] = time.perf_counter() - t0
    records = merge(cache["records"], new)
    skipped = merge_skipped(cache["skipped"], skipped, records)
    t = write_outputs(cfg, records, skipped, methods, [*cache["runs"], run])
    print("\n".join(["", *mean_table(dice_table(records), methods), "", *target_lines(t), "",
                     *kept_low_lines(t["c"])]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
