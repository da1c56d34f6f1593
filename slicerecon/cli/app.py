"""The ``slicerecon`` command line.

``slicerecon INPUT -o OUTPUT`` reconstructs a surface; ``slicerecon COMMAND ...`` runs one of
the other commands (``slicerecon methods`` lists the reconstruction methods).  Errors caused
by the input or the options print one line, ``slicerecon: error: ...``, and exit with code 2;
no output file is left behind.
"""

from __future__ import annotations

import argparse
import sys

import warnings
from pathlib import Path

from .. import __version__
from ..errors import SliceReconError, SpacingError
from ..io.meshes import label_output_path
from ..workers import check_count as check_workers
from ..workers import shared as worker_shared
from ..surface.methods import contour_method, loft_options, loft_roi

__all__ = ["main", "label_output_path", "add_stack_arguments", "parse_spacing", "loft_options",
           "stack_options", "contour_method", "loft_roi", "pick_roi", "rtstruct_rois"]

EXIT_OK, EXIT_USAGE = 0, 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message):
        raise SliceReconError(f"{message} (see '{self.prog} --help')")


def _stderr_is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"slicerecon: warning: {message}", file=sys.stderr)


# ---------------------------------------------------------------- reconstruct (the main job)

def _reconstruct_parser() -> argparse.ArgumentParser:
    from ..reconstruct import DEFAULT_METHOD

    p = _Parser(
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


def add_stack_arguments(p, *, spacing_help: str, spacing_nargs="+") -> None:
    """Add the options the main command and ``batch`` share: ``--spacing`` and the loft's.

    ``--spacing DZ DY DX`` (mm), ``--frames N``, ``--cap {smooth,flat,none}`` and
    ``--smooth``/``--no-smooth`` (``smooth``); read them back with :func:`stack_options`.  ``batch``
    takes exactly three spacing numbers (``spacing_nargs=3``), so that its input patterns
    may follow them; the main command takes any count and names the input in the error.
    """
    p.add_argument("--spacing", nargs=spacing_nargs, default=None,
                   metavar=("DZ", "DY", "DX") if spacing_nargs == 3 else "D", help=spacing_help)
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="loft methods: in-between steps per slab (default: rows half a contour "
                        "sample apart along the trajectories)")
    p.add_argument("--cap", choices=("smooth", "flat", "none"), default="smooth",
                   help="loft methods: how objects and holes close where they start or end "
                        "(default: smooth, within half a slice spacing)")
    p.add_argument("--smooth", dest="smooth", action=argparse.BooleanOptionalAction,
                   default=True,
                   help="loft methods: smooth the contours below the pixel scale (default); "
                        "--no-smooth lofts the raw marching-squares contours")


def parse_spacing(values, source: str | None = None):
    """``--spacing`` as ``(dz, dy, dx)`` float mm, or None when it was not given.

    Raises
    ------
    SpacingError
        Not three finite numbers > 0; the message starts with ``source`` where given.
    """
    if values is None:
        return None
    from ..io.volume import validate_spacing

    where = f"{source}: " if source else ""
    try:
        nums = [float(v) for v in values]
    except ValueError:
        raise SpacingError(f"{where}--spacing takes three numbers DZ DY DX in mm; "
                           f"got {' '.join(values)}") from None
    try:
        return validate_spacing(nums, name="--spacing")
    except SpacingError as exc:
        raise SpacingError(f"{where}{exc}") from None



def stack_options(args, *, source: str | None = None):
    """``(spacing, options)`` from the arguments :func:`add_stack_arguments` added.

    ``spacing`` as :func:`parse_spacing`; ``options`` as :func:`loft_options` for
    ``args.method`` (``progress`` off).
    """
    options = loft_options(args.method, frames=args.frames, cap=args.cap, smooth=args.smooth)
    return parse_spacing(args.spacing, source), options


def _reconstruct_main(argv) -> int:
    from ..io.meshes import check_mesh_path
    from ..reconstruct import check_method, reconstruct
    from ..io.volume import read_volume

    args = _reconstruct_parser().parse_args(argv)
    src = Path(args.input).name
    spec = check_method(args.method)
    spacing, options = stack_options(args, source=src)
    workers = check_workers(args.workers)
    scene = args.scene or Path(args.output).suffix.lower() == ".vtm"
    if scene:
        from ..io.scene import check_scene_path

        check_scene_path(args.output)
    else:
        check_mesh_path(args.output)
    names = None
    if args.names is not None:
        from ..io.scene import read_names_file

        names = read_names_file(args.names)
    from ..io.dicom import rtstruct_of

    rt = rtstruct_of(args.input)
    if rt is not None:
        return _rtstruct_main(args, rt, spec, src, scene=scene, names=names, workers=workers)
    if args.roi is not None:
        raise SliceReconError(f"{src}: --roi is for DICOM RTSTRUCT input; this is an image "
                              "(use --label N)")
    volume = read_volume(args.input, spacing=spacing)
    present = [int(v) for v in volume.labels_present()]
    if args.all_labels:
        labels = present
    elif args.label is not None:
        labels = [args.label]
    elif len(present) == 1:
        labels = present
    elif 1 in present:
        labels = [1]
    else:
        raise SliceReconError(f"{src}: holds labels {', '.join(map(str, present[:20]))}; "
                              "choose one with --label N or use --all-labels")

    from tqdm import tqdm

    show = not args.quiet and _stderr_is_tty()
    if options:
        options["progress"] = show and len(labels) == 1
        if len(labels) == 1 and workers > 1:
            options["workers"] = workers  # one label: its pieces in the workers
    if workers > 1 and len(labels) > 1:
        import numpy as np

        # the largest labels first, so that no worker is left with a big one at the end
        sizes = np.bincount(volume.labels.ravel().astype(np.int64, copy=False))
        meshes = run_in_workers(_reconstruct_label, labels, workers=workers,
                                shared=(volume, args.method, options),
                                cost=lambda lab: sizes[lab] if lab < len(sizes) else 0,
                                show=show, desc="labels")
    else:
        meshes = [reconstruct(volume, label=lab, method=args.method, **options)
                  for lab in tqdm(labels, desc="labels", unit="label",
                                  disable=not show or len(labels) < 2)]
    colors = None
    if scene:
        from ..io.scene import colors_from_file

        colors = colors_from_file(args.input) or None
    return _write_outputs(args, meshes, scene=scene, names=names, colors=colors)


def _write_outputs(args, meshes, *, scene, names, colors) -> int:
    """Name, map (``--ras``) and write the meshes: one file, one per label, or a scene
    (coloured by ``colors``, a dict label -> RGB, over the meshes' ``info["color"]``)."""
    from ..mesh.base import Mesh
    from ..io.meshes import write_mesh

    if names:
        for m in meshes:
            if m.info["label"] in names:
                m.info["label_name"] = names[m.info["label"]]
    if scene:
        from ..io.scene import write_scene

        # the scene writer maps to RAS itself and records the frame in the file
        write_scene(meshes, args.output, colors=colors, ras=args.ras)
        if not args.quiet:
            print(f"{args.output}: scene of {len(meshes)} label(s), "
                  f"{sum(m.n_faces for m in meshes)} faces, "
                  f"{'RAS' if args.ras else 'LPS (the input physical frame)'}")
        return EXIT_OK
    if args.ras:
        from ..io.scene import _LPS_TO_RAS

        meshes = [Mesh(m.vertices * _LPS_TO_RAS, m.faces, {**m.info, "coordinates": "RAS"})
                  for m in meshes]
    # every mesh is built before any is written: a failure leaves no partial set of files
    outputs = ([label_output_path(args.output, m.info["label"], m.info.get("label_name"))
                for m in meshes] if args.all_labels else [Path(args.output)])
    written = []
    try:
        for m, out in zip(meshes, outputs):
            written.append(write_mesh(m.vertices, m.faces, out))
    except BaseException:
        for w in written:
            w.unlink(missing_ok=True)
        raise
    if not args.quiet:
        for m, out in zip(meshes, outputs):
            what = m.info.get("what", "label")
            print(f"{out}: {what} {m.info['label']}"
                  + (f" ({m.info['label_name']})" if m.info.get("label_name") else "")
                  + f", {m.n_vertices} vertices, {m.n_faces} faces, "
                    f"volume {m.volume:.1f} mm^3, {m.info['method']} in "
                    f"{m.info['seconds']:.2f} s")
            if "loft_line" in m.info:
                bad = len(m.info["not_b_compatible"])
                from ..surface.loft import BMORPHS

                what = ("not b-compatible" if m.info["method"] in BMORPHS
                        else f"the {m.info['method']} morph could not sweep")
                print(f"  groups: {m.info['loft_line']}; {bad} 1-1 pair(s) {what}")
    return EXIT_OK


def pick_roi(rtstruct, text):
    """The ROI ``--roi TEXT`` names: its ROI Name, else, for digits, its ROI Number.

    A name is matched as :func:`~slicerecon.io.dicom.select_roi` matches it (exactly, else
    case-insensitively when that is unique); ``TEXT`` made of digits that names no ROI is
    taken as an ROI Number.

    Raises
    ------
    LabelError
        No ROI has that name (or number), or it has no closed planar contours.
    """
    from ..io.dicom import select_roi
    from ..errors import LabelError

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
    rtstruct : slicerecon.io.dicom.RTStruct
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
    list of slicerecon.io.dicom.Roi
        With none of the options, the only loftable ROI.

    Raises
    ------
    LabelError
        A ``roi`` or ``numbers`` the file does not hold (or not on two planes), no loftable
        ROI at all, or several with none chosen; the message lists the loftable ROIs.
    """
    from ..io.dicom import _name, one_plane_left_out
    from ..errors import LabelError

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


def _rtstruct_main(args, rt, spec, src, *, scene, names, workers=1) -> int:
    """Loft straight from an RTSTRUCT's planar contours: one surface per ROI."""
    contour_method(spec.name, src)
    rois = rtstruct_rois(rt, every=args.all_labels,
                         roi=None if args.all_labels else args.roi)
    loft = dict(method=spec.name, frames=args.frames, cap=args.cap, smooth=args.smooth)
    if workers > 1 and len(rois) > 1:
        meshes = run_in_workers(_loft_roi_task, rois, workers=workers, shared=loft,
                                cost=lambda roi: sum(len(lp) for plane in roi.loops for lp in plane),
                                show=not args.quiet and _stderr_is_tty(), desc="ROIs")
    else:
        meshes = [loft_roi(roi, **loft, workers=workers) for roi in rois]
    # the ROI colours are in the meshes' info: the file is not read again for them
    return _write_outputs(args, meshes, scene=scene, names=names, colors=None)


# ---------------------------------------------------------------- worker processes

def _reconstruct_label(label):
    from ..reconstruct import reconstruct

    volume, method, options = worker_shared()
    return reconstruct(volume, label=label, method=method, **options)


def _loft_roi_task(roi):
    return loft_roi(roi, **worker_shared())


def run_in_workers(task, items, *, workers: int, shared, cost=None, show: bool = False,
                   desc: str = "items") -> list:
    """:func:`slicerecon.workers.run_in_workers`, the workers printing warnings as the CLI
    does."""
    from ..workers import run_in_workers as run

    return run(task, items, workers=workers, shared=shared, cost=cost, show=show, desc=desc,
               show_warning=_show_warning)


# ---------------------------------------------------------------- other commands

def _methods_main(argv) -> int:
    from ..reconstruct import DEFAULT_METHOD, METHODS

    p = _Parser(prog="slicerecon methods", description="List the reconstruction methods.")
    p.parse_args(argv)
    width = max(len(n) for n in METHODS)
    for name, spec in METHODS.items():
        mark = " (default)" if name == DEFAULT_METHOD else ""
        print(f"{name:<{width}}  {spec.kind:<10}  {spec.summary}{mark}")
    return EXIT_OK


def _subcommand_from_module(module, prog: str):
    """Run a command whose parser and runner live in ``slicerecon.<module>``.

    ``module`` is a module name (its ``add_parser`` and ``run``) or a tuple
    ``(module, add_parser_name, run_name)``.
    """
    name, add_name, run_name = (module, "add_parser", "run") if isinstance(module, str) \
        else module

    def run(argv) -> int:
        import importlib

        mod = importlib.import_module(f"slicerecon.{name}")
        parser = _Parser(prog=prog.split()[0])
        sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
        getattr(mod, add_name)(sub)
        args = parser.parse_args([prog.split()[-1], *argv])
        return int(getattr(mod, run_name)(args) or 0)
    return run


SUBCOMMANDS = {
    "methods": _methods_main,
}

_OPTIONAL_SUBCOMMANDS = {"morph": "cli.morph", "info": "cli.info", "view": "cli.view",
                         "batch": "cli.batch",
                         "compare": ("cli.compare", "add_compare_parser", "run_compare"),
                         "measure": ("cli.compare", "add_measure_parser", "run_measure")}


def _subcommands():
    import importlib.util

    cmds = dict(SUBCOMMANDS)
    for name, module in _OPTIONAL_SUBCOMMANDS.items():
        modname = module if isinstance(module, str) else module[0]
        if importlib.util.find_spec(f"slicerecon.{modname}") is not None:
            cmds[name] = _subcommand_from_module(module, f"slicerecon {name}")
    return cmds


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 success, 2 bad input or options)."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    old = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        cmds = _subcommands()
        if argv and argv[0] in cmds:
            return cmds[argv[0]](argv[1:])
        return _reconstruct_main(argv)
    except SliceReconError as exc:
        print(f"slicerecon: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # e.g. permission denied on the output directory
        name = getattr(exc, "filename", None)
        print(f"slicerecon: error: {name + ': ' if name else ''}{exc.strerror or exc}",
              file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("slicerecon: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = old


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
