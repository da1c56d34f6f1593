"""Batch reconstruction on Dask distributed: one task per (file, label), resumable.

:func:`run_batch` reconstructs every label of every input file on a Dask cluster (a
``LocalCluster`` of worker processes by default, or an existing scheduler), writes one mesh per
(file, label) as ``DIR/<file stem>_<label>[_<name>].<format>`` and a ``DIR/summary.csv`` with
one row per task.  Each mesh is made exactly as ``slicerecon FILE -o OUT --label N`` makes it
(same reading, same method and options, same writer), so the files are byte-identical.

A DICOM RTSTRUCT input gives one task per ROI instead: the ROI Number is the label, the ROI
Name the name, and the surface is lofted straight from the contours by
:func:`slicerecon.surface.methods.loft_roi`, as ``slicerecon FILE -o OUT --roi NAME`` lofts it.  Masks and
RTSTRUCTs can be mixed in one run.

Resuming: every mesh is written to a temporary name and renamed, so an output that exists is
complete; a rerun skips it.  A task that fails is recorded in the summary with its error and
does not stop the others.
"""

from __future__ import annotations

import csv
import glob
import io
import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from .surface.methods import loft_options  # noqa: F401  (the CLI's options too)
from .errors import InputFileError, SliceReconError
from .errors import one_line as _one_line
from .io.rtstruct import one_plane_left_out

__all__ = ["Task", "SUMMARY_FIELDS", "expand_inputs", "parse_labels", "output_path",
           "is_rtstruct", "probe_file", "run_task", "made_by", "plan_tasks", "run_batch",
           "write_summary", "read_summary", "merge_summary", "loft_options"]

#: Columns of ``summary.csv``, in order.  ``method`` is the method that made the surface
#: (``mesh.info["method"]``); where a loft could not loft the label and a volumetric method
#: made it, ``method_requested`` is the loft asked for and ``loft_failed`` why.  A skipped
#: row (an output made by an earlier run) takes them from the earlier summary's row of its
#: output (:func:`merge_summary`), else leaves them empty.
SUMMARY_FIELDS = ("file", "label", "name", "status", "method", "method_requested", "seconds",
                  "vertices", "faces", "volume", "output", "loft_failed", "error")

#: Seconds to wait for a scheduler given by address before giving up.
SCHEDULER_TIMEOUT = 10.0

_COMPOUND = (".nii.gz", ".seg.nrrd")


@dataclass(frozen=True)
class Task:
    """One (file, label) job: the input, the label (and its name) and the output path.

    For an RTSTRUCT, ``label`` is the ROI Number and ``name`` the ROI Name.
    """

    file: str
    label: int
    name: str | None
    output: str


# ---------------------------------------------------------------- planning


def expand_inputs(patterns) -> list[Path]:
    """Files (or slice folders) matching one glob pattern or several, in natural order.

    ``**`` matches any depth.  A pattern with no wildcard is taken as a path.

    Raises
    ------
    InputFileError
        A pattern that matches nothing (named in the message).
    """
    from natsort import natsorted

    if isinstance(patterns, (str, os.PathLike)):
        patterns = [patterns]
    found: list[Path] = []
    seen = set()
    for pat in patterns:
        pat = os.fspath(pat)
        hits = glob.glob(pat, recursive=True) if glob.has_magic(pat) else \
            ([pat] if os.path.exists(pat) else [])
        if not hits:
            raise InputFileError(f"no file matches {pat!r}")
        for h in natsorted(hits):
            key = os.path.abspath(h)
            if key not in seen:
                seen.add(key)
                found.append(Path(h))
    return found


_NUMBER = re.compile(r"\d+")
_RANGE = re.compile(r"(\d+)\s*-\s*(\d+)")
_NUMERIC = re.compile(r"[\d\s-]+")


def parse_labels(text, *, names: bool = False) -> list | None:
    """``"all"`` -> None; ``"1,2,5-7"`` -> ``[1, 2, 5, 6, 7]``; with ``names``, names too.

    Each comma-separated item is a label number or a range ``a-b`` of them; with
    ``names=True`` any other item is a name (a label name the file carries, or an
    RTSTRUCT's ROI Name: ``GTV``, ``PTV-1``), kept as a string.  Numbers come first (sorted,
    unique, >= 1), then the names in the order given.

    >>> parse_labels("3,1-2,3"), parse_labels("all"), parse_labels("2, GTV ,PTV-1", names=True)
    ([1, 2, 3], None, [2, 'GTV', 'PTV-1'])

    Raises
    ------
    SliceReconError
        An empty item, a reversed range, label 0, an item made of digits and dashes that is
        neither a number nor a range (``-1``, ``2-``), or (without ``names``) a name,
        naming ``--labels``.
    """
    if text is None or str(text).strip().lower() == "all":
        return None
    numbers, named = set(), []
    for item in str(text).split(","):
        item = item.strip()
        rng = _RANGE.fullmatch(item)
        if _NUMBER.fullmatch(item):
            numbers.add(int(item))
        elif rng and int(rng[2]) >= int(rng[1]):
            numbers.update(range(int(rng[1]), int(rng[2]) + 1))
        elif names and item and not _NUMERIC.fullmatch(item):
            if item not in named:
                named.append(item)
        else:
            raise SliceReconError(f"--labels takes 'all'{',' if names else ' or'} label "
                                  f"numbers like 1,2,5-7{' or names' if names else ''}; "
                                  f"got {text!r}")
    if numbers and min(numbers) < 1:
        raise SliceReconError(f"--labels: labels are 1 or more (0 is background); got {text!r}")
    return sorted(numbers) + named


def _stem(path: Path) -> str:
    name = path.name
    for ext in _COMPOUND:
        if name.lower().endswith(ext):
            return name[: -len(ext)]
    return path.stem if path.is_file() or path.suffix else name


def output_path(out_dir, file, label: int, name: str | None, fmt: str) -> Path:
    """``DIR/<file stem>_<label>[_<name>].<fmt>`` (the name as :func:`slicerecon.io.meshes.label_output_path` cleans it).

    >>> output_path("out", "scans/case1.nii.gz", 6, "left kidney", "ply").as_posix()
    'out/case1_6_left_kidney.ply'
    """
    from .io.meshes import label_output_path

    return label_output_path(Path(out_dir) / f"{_stem(Path(file))}.{fmt.lstrip('.')}",
                             int(label), name)


# ---------------------------------------------------------------- what runs on a worker


def is_rtstruct(file) -> bool:
    """Whether ``file`` is a DICOM RTSTRUCT (:func:`slicerecon.io.rtstruct.is_rtstruct`)."""
    from .io.rtstruct import is_rtstruct as _is_rtstruct

    return _is_rtstruct(file)


def probe_file(file: str, spacing=None) -> dict:
    """What a worker reports about an input.

    Returns ``{"kind", "labels", "names", "empty"}``, or ``{"error": one line}`` when the
    file cannot be read (returned rather than raised, so a worker logs no traceback).
    ``kind`` is ``"image"`` (``labels`` present, ``names`` those the file carries) or
    ``"rtstruct"`` (``labels`` the ROI Numbers with closed planar contours on two planes or
    more, ``names`` every ROI's name, ``empty`` the ROI Numbers without contours, ``flat``
    those with contours on one plane only: no surface spans one plane).  ``spacing`` does not apply
    to an RTSTRUCT, whose contours are in patient mm.
    """
    try:
        from .io.rtstruct import rtstruct_of

        rt = rtstruct_of(file)
        if rt is not None:
            return {"kind": "rtstruct",
                    "labels": [int(r.number) for r in rt.rois if r.n_planes >= 2],
                    "names": {int(r.number): str(r.name) for r in rt.rois},
                    "empty": [int(r.number) for r in rt.rois if r.n_planes == 0],
                    "flat": [int(r.number) for r in rt.rois if r.n_planes == 1]}
        from .io.volume import read_volume

        vol = read_volume(file, spacing=spacing)
    except Exception as exc:  # recorded in the summary as a failed row
        return {"error": _one_line(exc)}
    return {"kind": "image", "labels": [int(v) for v in vol.labels_present()],
            "names": {int(k): str(v) for k, v in (vol.label_names or {}).items()},
            "empty": []}


def run_task(file: str, label: int, output: str, method: str, options: dict,
             spacing=None) -> dict:
    """Reconstruct one label of one file and write it; returns its summary row.

    Exactly what ``slicerecon FILE -o OUTPUT --label LABEL`` does: :func:`read_volume`,
    :func:`reconstruct` with ``options``, :func:`write_mesh` (atomic).  For an RTSTRUCT,
    what ``slicerecon FILE -o OUTPUT --roi LABEL`` does: :func:`read_rtstruct`, the ROI
    with ROI Number ``LABEL``, :func:`slicerecon.surface.methods.loft_roi` with ``options`` (less
    ``progress``), :func:`write_mesh`.  Any exception is caught and returned as a row with
    status ``failed`` and a one-line error.
    """
    t0 = time.perf_counter()
    row = {"file": str(file), "label": int(label), "output": str(output)}
    try:
        from .io.meshes import read_mesh, write_mesh
        from .mesh.base import signed_volume

        mesh = _make_mesh(file, int(label), method, options, spacing)
        write_mesh(mesh.vertices, mesh.faces, output, space=mesh.info.get("space"))
        # the volume of the file as written (PLY and STL hold float32), as a rerun that
        # skips the task reads it back: the two summaries agree to the last decimal
        row.update(status="ok", vertices=mesh.n_vertices, faces=mesh.n_faces,
                   volume=signed_volume(*read_mesh(output)),
                   name=mesh.info.get("label_name", ""), error="", **made_by(mesh.info))
    except Exception as exc:  # recorded in the summary; the other tasks go on
        row.update(status="failed", error=_one_line(exc))
    row["seconds"] = time.perf_counter() - t0
    return row


def _make_mesh(file: str, label: int, method: str, options: dict, spacing):
    """The surface of one label of an image, or of the ROI numbered ``label`` of an
    RTSTRUCT (the file read once: what it is and what it holds)."""
    from .io.rtstruct import rtstruct_of

    rt = rtstruct_of(file)
    if rt is not None:
        from .io.rtstruct import select_roi
        from .surface.methods import loft_roi

        opts = {k: v for k, v in options.items() if k != "progress"}
        return loft_roi(select_roi(rt, label), method=method, **opts)
    from .io.volume import read_volume
    from .reconstruct import reconstruct

    return reconstruct(read_volume(file, spacing=spacing), label=label, method=method,
                       **options)


def made_by(info: dict) -> dict:
    """A summary row's ``method``, ``method_requested`` and ``loft_failed`` from a mesh's
    ``info``: the method that made the surface and, where a loft fell back to another, the
    loft asked for and why (else empty).

    >>> made_by({"method": "sbi", "method_requested": "circular", "loft_failed": "no contour"})
    {'method': 'sbi', 'method_requested': 'circular', 'loft_failed': 'no contour'}
    >>> made_by({"method": "circular"})
    {'method': 'circular', 'method_requested': '', 'loft_failed': ''}
    """
    return {"method": info["method"], "method_requested": info.get("method_requested", ""),
            "loft_failed": info.get("loft_failed", "")}


# ---------------------------------------------------------------- the client side


def write_summary(rows, path) -> Path:
    """Write summary rows as CSV (columns :data:`SUMMARY_FIELDS`), atomically.

    Rows are sorted by file and label; seconds and volume are written with 3 decimals.
    """
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS, extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    for r in sorted(rows, key=_row_key):
        out = {k: r.get(k, "") for k in SUMMARY_FIELDS}
        for k in ("seconds", "volume"):
            if out[k] not in ("", None):
                out[k] = f"{float(out[k]):.3f}"
        w.writerow({k: ("" if v is None else v) for k, v in out.items()})
    from .io.meshes import atomic_path

    p = Path(path)
    with atomic_path(p) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    return p


def read_summary(path) -> list[dict]:
    """The rows of a ``summary.csv`` (every value a string), or ``[]`` when there is none
    or it is not a summary (its columns are not :data:`SUMMARY_FIELDS`)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != SUMMARY_FIELDS:
                return []
            return [dict(r) for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error):
        return []


def _asked(row: dict) -> str:
    """The method a row's task asked for: the loft that fell back, else the method."""
    return str(row.get("method_requested") or row.get("method") or "")


def merge_summary(rows, old, *, method: str) -> list[dict]:
    """This run's ``rows`` merged with the rows of an earlier summary, ``old``, by (input,
    label, method asked for).

    A row of this run replaces the earlier rows of its file and label that asked for
    ``method`` (this run's), that name no method (a failure, an interruption), or that
    describe the same output file (it now holds what this run says); every other earlier
    row stays, so a rerun on some of the inputs, some labels or with another method adds
    to the summary instead of overwriting it.  A ``skipped`` row (an output made by an
    earlier run) takes the method, ``method_requested`` and ``loft_failed`` of the earlier
    row of its output.

    >>> old = [{"file": "a.nii", "label": "1", "method": "mc", "output": "o/a_1.ply",
    ...         "status": "ok"},
    ...        {"file": "b.nii", "label": "1", "method": "mc", "output": "o/b_1.ply",
    ...         "status": "ok"}]
    >>> new = [{"file": "a.nii", "label": 1, "output": "o/a_1.ply", "status": "skipped"}]
    >>> [(r["file"], r["status"], r["method"]) for r in merge_summary(new, old, method="sbi")]
    [('b.nii', 'ok', 'mc'), ('a.nii', 'skipped', 'mc')]

    Returns the earlier rows kept, then this run's rows.
    """
    by_output = {str(o["output"]): o for o in old if o.get("output") and o.get("method")}
    rows = [dict(r) for r in rows]
    for r in rows:
        made = by_output.get(str(r.get("output") or ""))
        if r.get("status") == "skipped" and made is not None and not r.get("method"):
            for k in ("method", "method_requested", "loft_failed"):
                r[k] = made.get(k, "")
    mine = {}
    for r in rows:
        mine.setdefault((str(r["file"]), str(r.get("label", ""))), set()).add(
            _asked(r) or method)
    outputs = {str(r["output"]) for r in rows if r.get("output")}

    def replaced(o) -> bool:
        asked = mine.get((str(o["file"]), str(o.get("label", ""))))
        if asked is not None and (not _asked(o) or _asked(o) in asked | {method}):
            return True
        return bool(o.get("output")) and str(o["output"]) in outputs

    return [o for o in old if not replaced(o)] + rows


def _row_key(row: dict):
    """Rows in order of file, then label (a row of a whole file first)."""
    lab = row.get("label")
    return (str(row.get("file", "")), -1 if lab in (None, "") else int(lab))


def _skipped_row(task: Task) -> dict:
    from .mesh.base import signed_volume
    from .io.meshes import read_mesh

    V, F = read_mesh(task.output)
    return {"file": task.file, "label": task.label, "name": task.name or "",
            "status": "skipped", "seconds": 0.0, "vertices": len(V), "faces": len(F),
            "volume": signed_volume(V, F), "output": task.output, "error": ""}


def plan_tasks(files, probes, out_dir, *, labels, fmt: str):
    """Tasks and up-front failures from the probe of each file.

    Parameters
    ----------
    files : list of Path
    probes : list of dict or BaseException
        :func:`probe_file` result for each file (possibly ``{"error": ...}``), or the
        error its task raised.
    out_dir : Path
    labels : list of int and str, or None
        Labels wanted (None: every label present; for an RTSTRUCT every ROI with closed
        planar contours), as :func:`parse_labels` with ``names=True`` returns them: numbers (for an RTSTRUCT,
        ROI Numbers) and names (label names the file carries, ROI Names), a name matched
        exactly, else case-insensitively when that is unique.
    fmt : str
        Mesh format (extension without dot).

    Returns
    -------
    tasks : list of Task
    failed : list of dict
        Summary rows for files that could not be read and labels they do not hold
        (``failed``), and, when every ROI is wanted, for ROIs with contours on one plane
        only (``skipped``: no surface spans one plane, as ``slicerecon FILE --all-labels``
        leaves them out).
    """
    tasks, failed = [], []
    for f, probe in zip(files, probes):
        if isinstance(probe, BaseException) or "error" in probe:
            err = _one_line(probe) if isinstance(probe, BaseException) else probe["error"]
            failed.append({"file": str(f), "label": "", "status": "failed", "error": err,
                           "seconds": 0.0})
            continue
        present, names = probe["labels"], probe["names"]
        rt = probe.get("kind") == "rtstruct"
        if labels is None and not present:
            failed.append({"file": str(f), "label": "", "status": "failed", "seconds": 0.0,
                           "error": f"{f.name}: " + ("holds no ROI with closed planar contours "
                                                     "on two planes or more" if rt else
                                                     "holds no labels (every voxel is 0)")})
        if labels is None:  # every ROI: those on one plane are left out, as by the CLI
            for lab in probe.get("flat", []):
                failed.append({"file": str(f), "label": lab, "name": names.get(lab, ""),
                               "status": "skipped", "seconds": 0.0,
                               "error": one_plane_left_out(f.name, lab, names.get(lab, ""))})
        want, seen = [], set()
        for item in (present if labels is None else labels):
            lab, err = _resolve(item, f.name, present, names, probe.get("empty", []), rt,
                                flat=probe.get("flat", []))
            if err is not None:
                failed.append({"file": str(f), "label": "" if lab is None else lab,
                               "name": "" if isinstance(item, int) else item,
                               "status": "failed", "seconds": 0.0, "error": err})
            elif lab not in seen:
                seen.add(lab)
                want.append(lab)
        for lab in want:
            name = names.get(lab)
            tasks.append(Task(str(f), int(lab), name,
                              str(output_path(out_dir, f, lab, name, fmt))))
    return tasks, failed


def _resolve(item, fname: str, present, names: dict, empty, rt: bool, flat=()):
    """``(label, None)`` for a wanted item a file holds, else ``(label or None, one-line error)``."""
    what = "ROI" if rt else "label"
    listing = ", ".join(f"{lab} ({names[lab]})" if names.get(lab) else str(lab)
                        for lab in present[:20]) or "none"
    listing = (f"ROIs with closed planar contours on two planes or more: {listing}" if rt
               else f"labels present: {listing}")
    if isinstance(item, str):
        hits = [lab for lab, n in names.items() if n == item] or \
            [lab for lab, n in names.items() if n.casefold() == item.casefold()]
        if not hits:
            return None, f"{fname}: no {what} named {item!r}; {listing}"
        if len(hits) > 1:
            return None, (f"{fname}: {what} name {item!r} names {what}s "
                          f"{', '.join(map(str, sorted(hits)))}; choose by number")
        item = hits[0]
    if item in present:
        return int(item), None
    if item in empty:
        return int(item), (f"{fname}: ROI {item} ({names.get(item, '')!r}) has no closed "
                           f"planar contours; {listing}")
    if item in flat:
        return int(item), (f"{fname}: ROI {item} ({names.get(item, '')!r}) has contours on "
                           f"one plane only (a surface needs two); {listing}")
    return int(item), (f"{fname}: {what} {item} is not in the "
                       f"{'structure set' if rt else 'volume'}; {listing}")


class _Cluster:
    """A Dask client: the caller's, one on a scheduler address, or a new LocalCluster."""

    def __init__(self, *, client=None, scheduler=None, workers=None):
        self.client, self._own = client, []
        if client is not None:
            return
        from distributed import Client

        if scheduler is not None:
            try:
                self.client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise SliceReconError(f"cannot reach the Dask scheduler at {scheduler!r} "
                                      f"({_one_line(exc)})") from None
            self._own = [self.client]
            return
        from distributed import LocalCluster

        n = int(workers) if workers is not None else max(1, min(os.cpu_count() or 1, 8))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        self.client = Client(cluster)
        self._own = [self.client, cluster]

    def close(self):
        for obj in self._own:
            obj.close()


def run_batch(inputs, out_dir, *, labels=None, method: str | None = None, fmt: str = "ply",
              options: dict | None = None, spacing=None, client=None, scheduler=None,
              workers: int | None = None, progress: bool = False) -> list[dict]:
    """Reconstruct every (file, label) on Dask distributed; write meshes and ``summary.csv``.

    Parameters
    ----------
    inputs : str, Path or list of them
        Glob pattern(s) or paths of segmented stacks (anything
        :func:`~slicerecon.io.volume.read_volume` reads) and DICOM RTSTRUCT files (one task
        per ROI, lofted from its contours), mixed as they come.
    out_dir : str or Path
        Output folder (made if missing): ``<file stem>_<label>[_<name>].<fmt>`` per task and
        ``summary.csv`` (columns :data:`SUMMARY_FIELDS`, status ``ok``/``skipped``/``failed``).
    labels : list of int and str, or None
        Labels to reconstruct in each file; None for every label present (every ROI with
        closed planar contours).  Numbers are label values, for an RTSTRUCT ROI Numbers;
        strings are names (label names the file carries, ROI Names; see
        :func:`parse_labels` with ``names=True``).  A label a file lacks is a failed row for
        that file.
    method : str, optional
        Reconstruction method (default :data:`~slicerecon.reconstruct.DEFAULT_METHOD`).
    fmt : str
        Mesh format: ``ply``, ``stl``, ``obj``, ``vtp`` or ``vtk``.
    options : dict, optional
        Options to the method; default :func:`loft_options` (the CLI's defaults).
    spacing : (dz, dy, dx) float, optional
        Override every image's spacing, mm (RTSTRUCT contours are in patient mm and keep
        them, as in the main command).
    client : distributed.Client, optional
        Use this client (it is left open).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); the workers must see
        the inputs and ``out_dir`` at the same paths.
    workers : int, optional
        Worker processes of the default ``LocalCluster`` (one thread each; default the
        number of CPUs, at most 8).
    progress : bool
        A tqdm progress bar over finished tasks (on stderr).

    Returns
    -------
    list of dict
        The summary rows, sorted by file and label.

    Raises
    ------
    InputFileError
        A pattern that matches nothing; two inputs with one stem (their outputs would
        collide).
    SliceReconError
        An unknown method or format, an unreachable scheduler.

    Notes
    -----
    ``summary.csv`` is merged with the one an earlier run left (:func:`merge_summary`): a
    row per (input, label, method asked for), this run's replacing the earlier ones.

    Outputs are written to a temporary name and renamed, so an existing output is complete
    and a rerun skips it (status ``skipped``; vertices, faces and volume read back from the
    file); an RTSTRUCT's ROIs with contours on one plane only are also ``skipped`` when every
    ROI is wanted, and ``failed`` when asked for by ``labels``.  The meshes are byte-identical to ``slicerecon FILE -o OUT --label N`` (for an
    RTSTRUCT ``--roi N``) with the same method and options: each task runs the same code
    on one label, and the writers put nothing that varies (no time stamp) in the files.
    """
    method, ext = _check_method_and_format(method, fmt)
    opts = loft_options(method) if options is None else dict(options)
    files = _unique_stems(expand_inputs(inputs))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    earlier = read_summary(out / "summary.csv")  # merged with this run's rows at the end
    cluster = _Cluster(client=client, scheduler=scheduler, workers=workers)
    rows: list[dict] = []
    pending: dict = {}  # future -> Task, emptied as the tasks finish
    try:
        probes = _probe_files(cluster.client, files, spacing)
        tasks, rows = plan_tasks(files, probes, out, labels=labels, fmt=ext.lstrip("."))
        for t in _not_done(tasks, rows):
            pending[cluster.client.submit(run_task, t.file, t.label, t.output, method, opts,
                                          spacing, pure=False)] = t
        _gather(pending, rows, progress=progress)
    except KeyboardInterrupt:
        # what finished is on disk and in the summary; a rerun makes the rest
        _cancel(cluster.client, pending, rows)
        write_summary(merge_summary(rows, earlier, method=method), out / "summary.csv")
        raise
    finally:
        cluster.close()
    merged = merge_summary(rows, earlier, method=method)
    write_summary(merged, out / "summary.csv")
    # this run's rows are the last ones of the merge (skipped ones with their method)
    return sorted(merged[len(merged) - len(rows):], key=_row_key)


def _check_method_and_format(method, fmt):
    """``(method, ".ext")``: the method (default :data:`~slicerecon.reconstruct.DEFAULT_METHOD`)
    and the mesh format as an extension, both checked."""
    from .io.meshes import MESH_FORMATS
    from .reconstruct import DEFAULT_METHOD, check_method

    method = DEFAULT_METHOD if method is None else method
    check_method(method)
    ext = "." + str(fmt).lower().lstrip(".")
    if ext not in MESH_FORMATS:
        raise SliceReconError(f"--format must be one of "
                              f"{', '.join(e.lstrip('.') for e in MESH_FORMATS)}; got {fmt!r}")
    return method, ext


def _unique_stems(files) -> list[Path]:
    """``files``, checked that no two share a stem (their outputs would collide)."""
    stems: dict[str, Path] = {}
    for f in files:
        other = stems.setdefault(_stem(f), f)
        if other is not f:
            raise InputFileError(f"{other} and {f} have the same stem {_stem(f)!r}; their "
                                 "outputs would collide (batch them separately)")
    return files


def _probe_files(client, files, spacing) -> list:
    """:func:`probe_file` of each file, on the cluster: its result, or the error its task
    raised."""
    probes = []
    for fut in client.map(probe_file, [str(f) for f in files], spacing=spacing, pure=False):
        try:
            probes.append(fut.result())
        except Exception as exc:
            probes.append(exc)
    return probes


def _not_done(tasks, rows: list) -> list:
    """The tasks whose output is not there yet; for each of the others a ``skipped`` row is
    added to ``rows`` (an output that is not a readable mesh is made again)."""
    todo = []
    for t in tasks:
        if os.path.exists(t.output):
            try:
                rows.append(_skipped_row(t))
                continue
            except SliceReconError:
                pass  # not a readable mesh after all: make it again
        todo.append(t)
    return todo


def _gather(pending: dict, rows: list, *, progress: bool) -> None:
    """Add the row of each submitted task (``pending``: future -> Task) to ``rows`` as it
    finishes, popping it from ``pending``, with a progress bar; a task that could not run
    is a failed row."""
    from distributed import as_completed
    from tqdm import tqdm

    with tqdm(total=len(pending), desc="tasks", unit="task", disable=not progress) as bar:
        for fut in as_completed(list(pending)):
            t = pending.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:  # the worker died, or the task could not run
                row = {"file": t.file, "label": t.label, "status": "failed",
                       "output": t.output, "error": _one_line(exc)}
            row["name"] = row.get("name") or t.name or ""
            rows.append(row)
            bar.update(1)


def _cancel(client, pending: dict, rows: list) -> None:
    """Cancel the tasks still pending, each a failed row in ``rows``."""
    if pending:
        client.cancel(list(pending))
    for t in pending.values():
        rows.append({"file": t.file, "label": t.label, "name": t.name or "",
                     "status": "failed", "output": t.output,
                     "error": "interrupted before it finished (rerun to resume)"})
