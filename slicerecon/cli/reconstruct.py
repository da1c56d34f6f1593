"""``slicerecon INPUT -o OUTPUT``: the main job, one surface per label (or RTSTRUCT ROI).

Reads the input, chooses the labels (``--label``, ``--all-labels``, or the only one), makes
each surface by :func:`slicerecon.reconstruct.reconstruct` (an RTSTRUCT: by
:func:`slicerecon.surface.methods.loft_roi` from its planar contours, the ROIs chosen by
:func:`rtstruct_rois`), in worker processes with ``--workers``, and writes them: one file,
one per label, or one labelled scene.  Every surface is made before any is written, so a
failure leaves no partial set of files.  Each written file gets a line naming the method
that made it (``mesh.info["method"]``), and, where a loft could not loft the label and a
volumetric method made it, the method asked for and why.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from .. import __version__
from ..errors import SliceReconError
from ..io.meshes import label_output_path
from ..surface.methods import contour_method, loft_roi
from ..workers import check_count as check_workers
from ..workers import shared as worker_shared
from .common import EXIT_OK, Parser, add_stack_arguments, run_in_workers, stack_options
from .common import fallback_note, stderr_is_tty

__all__ = ["parser", "run", "choose_labels", "write_outputs", "label_lines", "pick_roi",
           "rtstruct_rois"]


def parser() -> Parser:
    """The parser of the main command (``prog`` ``slicerecon``)."""
    from ..reconstruct import DEFAULT_METHOD

    p = Parser(
        prog="slicerecon",
        description="Reconstruct a closed triangle surface (mm, in the image's physical frame) "
                    "from a segmented slice stack.",
        epilog="other commands: 'slicerecon methods' lists the reconstruction methods; "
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
    """Run the main job on parsed arguments; returns the exit code (0).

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
    names = _names(args)
    rt = rtstruct_of(args.input)
    if rt is not None:
        meshes = _rtstruct_meshes(args, rt, spec.name, src, workers=workers)
        # the ROI colours are in the meshes' info: the file is not read again for them
        return write_outputs(args, meshes, scene=scene, names=names, colors=None)
    if args.roi is not None:
        raise SliceReconError(f"{src}: --roi is for DICOM RTSTRUCT input; this is an image "
                              "(use --label N)")
    volume = read_volume(args.input, spacing=spacing)
    labels = choose_labels([int(v) for v in volume.labels_present()], label=args.label,
                           every=args.all_labels, src=src)
    meshes = _reconstruct_labels(volume, labels, args.method, options, workers=workers,
                                 show=not args.quiet and stderr_is_tty())
    colors = None
    if scene:
        from ..io.scene import colors_from_file

        colors = colors_from_file(args.input) or None
    return write_outputs(args, meshes, scene=scene, names=names, colors=colors)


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


def _reconstruct_labels(volume, labels, method: str, options: dict, *, workers: int,
                        show: bool) -> list:
    """One mesh per label: in ``workers`` processes when there are several labels, else
    here (one label lofts its pieces in the workers)."""
    from tqdm import tqdm

    from ..reconstruct import reconstruct

    if options:
        options["progress"] = show and len(labels) == 1
        if len(labels) == 1 and workers > 1:
            options["workers"] = workers  # one label: its pieces in the workers
    if workers > 1 and len(labels) > 1:
        import numpy as np

        # the largest labels first, so that no worker is left with a big one at the end
        sizes = np.bincount(volume.labels.ravel().astype(np.int64, copy=False))
        return run_in_workers(_reconstruct_label, labels, workers=workers,
                              shared=(volume, method, options),
                              cost=lambda lab: sizes[lab] if lab < len(sizes) else 0,
                              show=show, desc="labels")
    return [reconstruct(volume, label=lab, method=method, **options)
            for lab in tqdm(labels, desc="labels", unit="label",
                            disable=not show or len(labels) < 2)]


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
              f"{sum(m.n_faces for m in meshes)} faces, "
              f"{'RAS' if args.ras else 'LPS (the input physical frame)'}")


def _to_ras(meshes) -> list:
    from ..io.scene import _LPS_TO_RAS
    from ..mesh.base import Mesh

    return [Mesh(m.vertices * _LPS_TO_RAS, m.faces, {**m.info, "coordinates": "RAS"})
            for m in meshes]


def _write_all(meshes, outputs) -> None:
    """Write every mesh, or, when one fails, none: the files written are removed."""
    from ..io.meshes import write_mesh

    written = []
    try:
        for m, out in zip(meshes, outputs):
            written.append(write_mesh(m.vertices, m.faces, out))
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


def _rtstruct_meshes(args, rt, method: str, src: str, *, workers: int = 1) -> list:
    """Loft straight from an RTSTRUCT's planar contours: one surface per ROI."""
    contour_method(method, src)
    rois = rtstruct_rois(rt, every=args.all_labels,
                         roi=None if args.all_labels else args.roi)
    loft = dict(method=method, frames=args.frames, cap=args.cap, smooth=args.smooth)
    if workers > 1 and len(rois) > 1:
        return run_in_workers(_loft_roi_task, rois, workers=workers, shared=loft,
                              cost=lambda roi: sum(len(lp) for plane in roi.loops for lp in plane),
                              show=not args.quiet and stderr_is_tty(), desc="ROIs")
    return [loft_roi(roi, **loft, workers=workers) for roi in rois]


# ---------------------------------------------------------------- in the worker processes


def _reconstruct_label(label):
    from ..reconstruct import reconstruct

    volume, method, options = worker_shared()
    return reconstruct(volume, label=label, method=method, **options)


def _loft_roi_task(roi):
    return loft_roi(roi, **worker_shared())
