"""``slicerecon INPUT -o OUTPUT``: the main job, one surface per label (or RTSTRUCT ROI).

Reads the input, chooses the labels (``--label``, ``--all-labels``, or the only one), makes
each surface by :func:`slicerecon.reconstruct.reconstruct` (an RTSTRUCT: by
:func:`slicerecon.surface.methods.loft_roi` from its planar contours, the ROIs chosen by
:func:`rtstruct_rois`), in worker processes with ``--workers``, and writes them: one file,
one per label, or one labelled scene.  Each written file gets a line naming the method
that made it (``mesh.info["method"]``), and, where a loft could not loft the label and a
volumetric method made it, the method asked for and why.

With ``--all-labels`` each label's file is written (atomically) as soon as its surface is
made, so a label that fails, a Ctrl-C or a killed process loses only the labels not yet
done; ``--resume`` skips the labels whose file is already there and valid
(:func:`valid_output`).  The exit code is 0 when every label was written or skipped, 1 when
some failed (the last line on stderr names them and says why; the others are written), 2
for bad input or options (nothing written).  A scene is one file, written when every
surface is made.
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..errors import SliceReconError
from ..io.meshes import label_output_path
from ..surface.methods import contour_method, loft_roi
from ..workers import check_count as check_workers
from ..workers import each_in_workers
from ..workers import shared as worker_shared
from .common import EXIT_FAILED, EXIT_OK, Parser, add_stack_arguments, fallback_note
from .common import show_warning, stack_options, stderr_is_tty

__all__ = ["parser", "run", "choose_labels", "write_outputs", "label_lines", "pick_roi",
           "rtstruct_rois", "valid_output"]


def parser() -> Parser:
    """The parser of the main command (``prog`` ``slicerecon``)."""
    from ..reconstruct import DEFAULT_METHOD

    p = Parser(
        prog="slicerecon",
        description="Reconstruct a closed triangle surface (mm, in the image's physical frame) "
                    "from a segmented slice stack.",
        epilog="other commands ('slicerecon help COMMAND' prints one's help): "
               "'slicerecon methods' lists the reconstruction methods; "
               "'slicerecon info INPUT' tells what a file holds; "
               "'slicerecon compare INPUT --methods a,b --out DIR' compares methods; "
               "'slicerecon measure MESH' measures a mesh; "
               "'slicerecon view FILE [--screenshot PNG]' shows a mesh or a stack; "
               "'slicerecon batch PATTERN --out DIR' runs many files on Dask; "
               "'slicerecon morph A B -o OUT' morphs two curves. "
               "Inputs: multi-page TIFF, a folder of TIFF/PNG slices, NIfTI, NRRD, MetaImage, .npy. "
               "Outputs: .ply .stl .obj .vtp .vtk.",
    )
    p.add_argument("input", metavar="INPUT", help="segmented stack (mask or label map)")
    p.add_argument("-o", "--output", required=True, metavar="OUTPUT",
                   help="output mesh; with --all-labels, one file per label named "
                        "OUTPUT_STEM_<label>[_<name>].EXT")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--label", type=int, default=None, metavar="N",
                   help="label to reconstruct (default: 1 for a binary mask, else the only label)")
    g.add_argument("--all-labels", action="store_true", help="one mesh per label present")
    p.add_argument("--method", default=DEFAULT_METHOD,
                   help=f"reconstruction method (default: {DEFAULT_METHOD}; see 'slicerecon methods')")
    p.add_argument("--scene", action="store_true",
                   help="write every label into one labelled scene: OUTPUT .vtm (a named "
                        "block per label) or .vtp (per-cell label and RGB arrays); an OUTPUT "
                        "ending in .vtm is always a scene")
    p.add_argument("--names", default=None, metavar="FILE",
                   help="label names for output files and scenes: JSON {label: name} or a "
                        "CSV of label,name (overrides names the input carries)")
    p.add_argument("--ras", action="store_true",
                   help="write RAS coordinates (x and y negated) instead of the input's LPS "
                        "physical frame, for tools that expect RAS")
    p.add_argument("--resume", action="store_true",
                   help="skip the labels whose output file is already there and a valid "
                        "closed surface (a rerun after a failure or a kill makes only the "
                        "rest); not with a scene")
    p.add_argument("--roi", default=None, metavar="NAME",
                   help="DICOM RTSTRUCT input: the ROI to loft (name or number; "
                        "'slicerecon info FILE' lists them); --all-labels lofts every ROI")
    add_stack_arguments(p, spacing_help="voxel spacing DZ DY DX in mm, overriding the file's")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="worker processes (default 1; 0 for one per core): several labels "
                        "or ROIs are reconstructed N at once, each worker holding a copy of "
                        "the stack; one large label lofts its independent pieces in them")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--version", action="version", version=f"slicerecon {__version__}")
    return p


def run(args) -> int:
    """Run the main job on parsed arguments; returns the exit code (0, or 1 when some
    labels of ``--all-labels`` failed and the others were written).

    Raises
    ------
    SliceReconError
        Bad input or options (:func:`slicerecon.cli.app.main` prints it as one line).
    """
    from ..io.rtstruct import rtstruct_of
    from ..io.volume import read_volume
    from ..reconstruct import check_method

    src = Path(args.input).name
    spec = check_method(args.method)
    spacing, options = stack_options(args, source=src)
    workers = check_workers(args.workers)
    scene = _check_output(args)
    if scene and args.resume:
        raise SliceReconError(f"{args.output}: --resume skips label files that are already "
                              "there; a scene is one file, written when every surface is made "
                              "(drop --resume, or write one file per label)")
    names = _names(args)
    rt = rtstruct_of(args.input)
    show = not args.quiet and stderr_is_tty()
    if rt is not None:
        contour_method(spec.name, src)
        rois = rtstruct_rois(rt, every=args.all_labels,
                             roi=None if args.all_labels else args.roi)
        units = [_Unit(r.number, (names or {}).get(r.number, r.name), r, "ROI") for r in rois]
        job = _roi_job(args, spec.name, rois, workers=workers, show=show)
        colors = None  # the ROI colours are in the meshes' info: the file is not read again
    else:
        if args.roi is not None:
            raise SliceReconError(f"{src}: --roi is for DICOM RTSTRUCT input; this is an "
                                  "image (use --label N)")
        volume = read_volume(args.input, spacing=spacing)
        if args.ras and volume.space != "LPS":
            raise SliceReconError(f"{src}: --ras maps LPS to RAS, but this file states no "
                                  "patient frame (a TIFF, PNG or .npy stack has none); its "
                                  "coordinates are the image's own")
        labels = choose_labels([int(v) for v in volume.labels_present()], label=args.label,
                               every=args.all_labels, src=src)
        own = volume.label_names or {}
        units = [_Unit(lab, (names or {}).get(lab, own.get(lab)), lab, "label")
                 for lab in labels]
        job = _label_job(volume, labels, args.method, options, workers=workers, show=show)
        colors = None
        if scene:
            from ..io.scene import colors_from_file

            colors = colors_from_file(args.input) or None
    if scene:
        meshes = [mesh for _, mesh, _ in job(units, stop_at_error=True)]
        return write_outputs(args, meshes, scene=True, names=names, colors=colors)
    return _write_each(args, units, job, names=names)


# ---------------------------------------------------------------- one surface after another


@dataclass(frozen=True)
class _Unit:
    """One surface to make: its label (an RTSTRUCT's ROI Number), the name its file takes,
    what the job takes to make it (a label, an ROI), and what it is called in lines."""

    label: int
    name: str | None
    item: object
    what: str


def _label_job(volume, labels, method: str, options: dict, *, workers: int, show: bool):
    """A job that makes the labels' surfaces (:func:`_jobs`): in ``workers`` processes when
    there are several labels, else here (one label lofts its pieces in the workers)."""
    if options:
        options["progress"] = show and len(labels) == 1
        if len(labels) == 1 and workers > 1:
            options["workers"] = workers  # one label: its pieces in the workers
    if workers > 1 and len(labels) > 1:
        import numpy as np

        # the largest labels first, so that no worker is left with a big one at the end
        sizes = np.bincount(volume.labels.ravel().astype(np.int64, copy=False))
        return _jobs(None, _reconstruct_label, workers=workers,
                     shared=(volume, method, options), show=show,
                     cost=lambda lab: sizes[lab] if lab < len(sizes) else 0)
    return _jobs(lambda lab: _reconstruct_said_once(volume, lab, method, options),
                 None, workers=1, show=show)


def _roi_job(args, method: str, rois, *, workers: int, show: bool):
    """A job that lofts the ROIs straight from their planar contours (:func:`_jobs`)."""
    loft = dict(method=method, frames=args.frames, cap=args.cap, smooth=args.smooth)
    if workers > 1 and len(rois) > 1:
        return _jobs(None, _loft_roi_task, workers=workers, shared=loft, show=show,
                     cost=lambda roi: sum(len(lp) for plane in roi.loops for lp in plane))
    return _jobs(lambda roi: loft_roi(roi, **loft, workers=workers), None, workers=1,
                 show=show)


def _jobs(make, task, *, workers: int, show: bool, shared=None, cost=None):
    """``job(units, stop_at_error=False)``: a generator of ``(unit, mesh, error)`` for each
    unit as its surface is made, here by ``make(item)`` or in ``workers`` processes by
    ``task(item)`` (the workers' order is the order they finish in).  A unit that fails
    comes with its error, unless ``stop_at_error``, when the error is raised.  A bar over
    the units is drawn on stderr with ``show`` and two units or more."""
    def job(units, stop_at_error=False):
        from tqdm import tqdm

        units = list(units)
        bar = tqdm(total=len(units), desc=f"{units[0].what if units else 'label'}s",
                   unit=units[0].what if units else "label",
                   disable=not show or len(units) < 2)
        try:
            if task is None:
                results = (_made(make, u) for u in units)
            else:
                results = ((units[i], mesh, exc) for i, mesh, exc in each_in_workers(
                    task, [u.item for u in units], workers=workers, shared=shared,
                    cost=None if cost is None else (lambda item: cost(item)),
                    show_warning=show_warning))
            for unit, mesh, exc in results:
                bar.update(1)
                if exc is not None and stop_at_error:
                    raise exc
                yield unit, mesh, exc
        finally:
            bar.close()
    return job


def _made(make, unit):
    """``(unit, mesh, None)``, or ``(unit, None, error)`` where making it raised."""
    try:
        return unit, make(unit.item), None
    except Exception as exc:  # noqa: BLE001 - a label that fails loses no other
        return unit, None, exc


def _write_each(args, units, job, *, names) -> int:
    """Make, write and report the surfaces one after another: each file written as soon
    as its surface is made, the lines printed in the order of ``units``.

    With ``--resume`` a unit whose file is already there and valid (:func:`valid_output`)
    is skipped.  Without ``--all-labels`` (one output) a failure is raised as it is; with
    it, a failing label is said on stderr as it fails and the others go on, and the last
    line names every label that failed and why.  Returns the exit code (0, or 1 when some
    label failed).
    """
    from tqdm import tqdm

    def out_path(u):
        return label_output_path(args.output, u.label, u.name) if args.all_labels \
            else Path(args.output)

    todo, lines = [], {}
    for u in units:
        if args.resume:
            why = valid_output(out_path(u), closed=args.cap != "none")
            if why is None:
                lines[u.label] = [_skipped_line(u, out_path(u))]
                continue
            if why != "missing":
                tqdm.write(f"slicerecon: {out_path(u)}: made again: {why}", file=sys.stderr)
        todo.append(u)
    order = [u.label for u in units]
    failed = []

    def flush():  # the lines of every unit done, up to the first one not done
        while order and order[0] in lines:
            for line in lines.pop(order.pop(0)):
                if not args.quiet:
                    tqdm.write(line, file=sys.stdout)

    flush()
    for u, mesh, exc in job(todo):
        if exc is not None:
            if not args.all_labels:
                raise exc
            # the line names the label already: not again in the error's own words
            why = _why(exc).removeprefix(f"{Path(args.input).name}: {u.what} {u.label}: ")
            failed.append((u, why))
            tqdm.write(f"slicerecon: {_unit_text(u)} failed: {why}", file=sys.stderr)
            lines[u.label] = []
        else:
            lines[u.label] = _write_one(args, mesh, out_path(u), names)
        flush()
    if failed:
        done = len(units) - len(failed)
        print(f"slicerecon: {len(failed)} of {len(units)} {units[0].what}s failed "
              f"({done} written or already there; rerun with --resume to make only the "
              "failed): " + "; ".join(f"{_unit_text(u)}: {why}" for u, why in failed),
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _unit_text(u) -> str:
    return f"{u.what} {u.label}" + (f" ({u.name})" if u.name else "")


def _why(exc) -> str:
    """An error as one line: a slicerecon error's own message, else its type and message."""
    text = " ".join(str(exc).split())
    return text if isinstance(exc, SliceReconError) else f"{type(exc).__name__}: {text}"


def _skipped_line(u, out) -> str:
    from ..io.meshes import read_mesh

    V, F = read_mesh(out)
    return (f"{out}: {_unit_text(u)}, {len(V)} vertices, {len(F)} faces, already there "
            "(--resume): skipped")


def _write_one(args, mesh, out, names) -> list[str]:
    """Name, map (``--ras``) and write one mesh; returns its lines (:func:`label_lines`)."""
    from ..io.meshes import write_mesh

    if names and mesh.info["label"] in names:
        mesh.info["label_name"] = names[mesh.info["label"]]
    if args.ras:
        mesh = _to_ras([mesh])[0]
    write_mesh(mesh.vertices, mesh.faces, out, space=mesh.info.get("space"))
    return label_lines(mesh, out)


def valid_output(path, *, closed: bool = True) -> str | None:
    """None when ``path`` holds a valid surface, else why not (``"missing"`` when there
    is no file): what ``--resume`` asks of a file before it skips its label.

    Valid is readable by :func:`slicerecon.io.meshes.read_mesh` and passing
    :func:`slicerecon.mesh.checks.check_mesh` (watertight unless not ``closed``, 2-manifold,
    outward, no degenerate or duplicate face) without its self-intersection test: every
    file is written to a temporary name and renamed, so a file that is there is whole, and
    the check tells a surface from a foreign or damaged file; the exact self-intersection
    test would take as long as a good part of the loft on a large label.
    """
    from ..io.meshes import read_mesh
    from ..mesh.checks import check_mesh

    p = Path(path)
    if not p.is_file():
        return "missing"
    try:
        V, F = read_mesh(p)
    except (SliceReconError, OSError, ValueError) as exc:
        return f"not a readable mesh: {_why(exc)}"
    if len(F) == 0:
        return "no faces"
    problems = check_mesh(V, F, self_intersections=False).problems()
    if not closed:
        problems = [q for q in problems if not q.startswith("not watertight")]
    return "; ".join(problems) or None


def _check_output(args) -> bool:
    """Check ``--output`` before any work; returns whether it is a scene."""
    scene = args.scene or Path(args.output).suffix.lower() == ".vtm"
    if scene:
        from ..io.scene import check_scene_path

        check_scene_path(args.output)
    else:
        from ..io.meshes import check_mesh_path

        check_mesh_path(args.output)
    return scene


def _names(args) -> dict | None:
    if args.names is None:
        return None
    from ..io.scene import read_names_file

    return read_names_file(args.names)


def choose_labels(present, *, label=None, every: bool = False, src: str = "") -> list[int]:
    """The labels to reconstruct: ``every`` one present, the ``label`` asked for, the only one
    present, else 1 (a binary mask).

    >>> choose_labels([1, 2], every=True), choose_labels([3]), choose_labels([1, 4])
    ([1, 2], [3], [1])

    Raises
    ------
    SliceReconError
        Several labels, none of them 1, and none chosen; the message lists them.
    """
    if every:
        return list(present)
    if label is not None:
        return [label]
    if len(present) == 1:
        return list(present)
    if 1 in present:
        return [1]
    raise SliceReconError(f"{src}: holds labels {', '.join(map(str, present[:20]))}; "
                          "choose one with --label N or use --all-labels")


# ---------------------------------------------------------------- writing


def write_outputs(args, meshes, *, scene: bool, names, colors) -> int:
    """Name, map (``--ras``) and write the meshes: one file, one per label, or a scene
    (coloured by ``colors``, a dict label -> RGB, over the meshes' ``info["color"]``);
    then, unless ``--quiet``, a line for each.  Returns the exit code (0)."""
    if names:
        for m in meshes:
            if m.info["label"] in names:
                m.info["label_name"] = names[m.info["label"]]
    if scene:
        _write_scene(args, meshes, colors)
        return EXIT_OK
    if args.ras:
        meshes = _to_ras(meshes)
    outputs = ([label_output_path(args.output, m.info["label"], m.info.get("label_name"))
                for m in meshes] if args.all_labels else [Path(args.output)])
    _write_all(meshes, outputs)
    if not args.quiet:
        for m, out in zip(meshes, outputs):
            print("\n".join(label_lines(m, out)))
    return EXIT_OK


def _write_scene(args, meshes, colors) -> None:
    from ..io.scene import write_scene

    # the scene writer maps to RAS itself and records the frame in the file
    write_scene(meshes, args.output, colors=colors, ras=args.ras)
    if not args.quiet:
        print(f"{args.output}: scene of {len(meshes)} label(s), "
              f"{sum(m.n_faces for m in meshes)} faces, {_frame_words(meshes, args.ras)}")


def _frame_words(meshes, ras: bool) -> str:
    """How the scene line names the frame: LPS, RAS, or none (a TIFF's own axes)."""
    from ..io.scene import scene_space

    if ras:
        return "RAS"
    if scene_space(meshes) == "LPS":
        return "LPS (the input physical frame)"
    return "the image's own x, y, z (no patient frame)"


def _to_ras(meshes) -> list:
    from ..io.scene import _LPS_TO_RAS
    from ..mesh.base import Mesh

    return [Mesh(m.vertices * _LPS_TO_RAS, m.faces, {**m.info, "space": "RAS"})
            for m in meshes]


def _write_all(meshes, outputs) -> None:
    """Write every mesh, or, when one fails, none: the files written are removed."""
    from ..io.meshes import write_mesh

    written = []
    try:
        for m, out in zip(meshes, outputs):
            written.append(write_mesh(m.vertices, m.faces, out, space=m.info.get("space")))
    except BaseException:
        for w in written:
            w.unlink(missing_ok=True)
        raise


def label_lines(mesh, out) -> list[str]:
    """The lines printed for one written mesh.

    The first names the file, the label, the size and the method that made the surface
    (``mesh.info["method"]``).  A second is either the loft's treatments (``groups: ...``)
    or, where the loft asked for could not loft the label and a volumetric method made it
    (``info["method_requested"]``, ``info["loft_failed"]``), ``made by sbi, not circular:
    why``.
    """
    info = mesh.info
    made = info["method"]
    lines = [f"{out}: {info.get('what', 'label')} {info['label']}"
             + (f" ({info['label_name']})" if info.get("label_name") else "")
             + f", {mesh.n_vertices} vertices, {mesh.n_faces} faces, "
               f"volume {mesh.volume:.1f} mm^3, {made} in {info['seconds']:.2f} s"]
    if "method_requested" in info:
        lines.append(f"  {fallback_note(made, info['method_requested'], info.get('loft_failed'))}")
    elif "loft_line" in info:
        from ..surface.loft import BMORPHS

        what = ("not b-compatible" if made in BMORPHS
                else f"the {made} morph could not sweep")
        lines.append(f"  groups: {info['loft_line']}; {len(info['not_b_compatible'])} 1-1 "
                     f"pair(s) {what}")
    return lines


# ---------------------------------------------------------------- RTSTRUCT input


def pick_roi(rtstruct, text):
    """The ROI ``--roi TEXT`` names: its ROI Name, else, for digits, its ROI Number.

    A name is matched as :func:`~slicerecon.io.rtstruct.select_roi` matches it (exactly, else
    case-insensitively when that is unique); ``TEXT`` made of digits that names no ROI is
    taken as an ROI Number.

    Raises
    ------
    LabelError
        No ROI has that name (or number), or it has no closed planar contours.
    """
    from ..errors import LabelError
    from ..io.rtstruct import select_roi

    text = str(text).strip()
    try:
        return select_roi(rtstruct, text)
    except LabelError:
        if not text.isdigit() or not any(r.number == int(text) for r in rtstruct.rois):
            raise
    return select_roi(rtstruct, int(text))


def rtstruct_rois(rtstruct, *, roi=None, numbers=None, every: bool = False) -> list:
    """The ROIs of a structure set that ``slicerecon FILE`` (and ``slicerecon view``) lofts.

    A surface needs closed planar contours on two planes or more; those ROIs are the
    *loftable* ones.

    Parameters
    ----------
    rtstruct : slicerecon.io.rtstruct.RTStruct
    roi : str, optional
        ``--roi TEXT``: the one ROI :func:`pick_roi` finds (:func:`loft_roi` then says if it
        spans one plane only).
    numbers : sequence of int, optional
        ROI Numbers wanted (``view --label``); each must be loftable.
    every : bool
        Every loftable ROI (``--all-labels``); an ROI with contours on one plane only is
        left out with a warning.

    Returns
    -------
    list of slicerecon.io.rtstruct.Roi
        With none of the options, the only loftable ROI.

    Raises
    ------
    LabelError
        A ``roi`` or ``numbers`` the file does not hold (or not on two planes), no loftable
        ROI at all, or several with none chosen; the message lists the loftable ROIs.
    """
    from ..errors import LabelError
    from ..io.dicom import _name
    from ..io.rtstruct import one_plane_left_out

    src = _name(rtstruct.path)
    if roi is not None:
        return [pick_roi(rtstruct, roi)]
    loftable = [r for r in rtstruct.rois if r.n_planes >= 2]
    listing = ", ".join(f"{r.name!r} ({r.number})" for r in loftable) or "none"
    if numbers is not None:
        have = {r.number for r in loftable}
        missing = [n for n in numbers if n not in have]
        if missing:
            raise LabelError(f"{src}: no ROI number {', '.join(map(str, missing))} with "
                             f"contours on two planes or more; ROIs that have them: {listing}")
        return [r for r in loftable if r.number in set(numbers)]
    if not loftable:
        raise LabelError(f"{src}: no ROI has closed planar contours on two planes or more "
                         "(a surface needs two)")
    if every:
        for r in rtstruct.rois:
            if r.n_planes == 1:
                warnings.warn(one_plane_left_out(src, r.number, r.name), stacklevel=2)
        return loftable
    if len(loftable) > 1:
        raise LabelError(f"{src}: holds ROIs {listing}; choose one with --roi NAME or use "
                         "--all-labels")
    return loftable


def _reconstruct_said_once(volume, label: int, method: str, options: dict):
    """:func:`slicerecon.reconstruct.reconstruct`, without the fallback's warning: the
    label's result line says ``made by sbi, not circular: why`` (:func:`label_lines`)."""
    from ..errors import SliceReconError
    from ..reconstruct import LoftFallbackWarning, reconstruct

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=LoftFallbackWarning)
        try:
            return reconstruct(volume, label=label, method=method, **options)
        except SliceReconError as exc:
            # an error from inside a method names neither the file nor the label: add both
            src = Path(volume.path).name if volume.path else "labels"
            msg = " ".join(str(exc).split())
            if msg.startswith(f"{src}: ") or msg.startswith(f"{volume.path}: "):
                raise
            try:
                named = type(exc)(f"{src}: label {label}: {msg}")
            except TypeError:  # a subclass that takes other arguments
                named = SliceReconError(f"{src}: label {label}: {msg}")
            raise named from None


# ---------------------------------------------------------------- in the worker processes


def _reconstruct_label(label):
    volume, method, options = worker_shared()
    return _reconstruct_said_once(volume, label, method, options)


def _loft_roi_task(roi):
    return loft_roi(roi, **worker_shared())
