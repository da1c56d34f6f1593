"""The ``slicerecon view`` subcommand: look at a mesh, a scene or a reconstructed stack.

``slicerecon view FILE`` opens a pyvista window on ``FILE``: a mesh (``.ply``, ``.stl``,
``.obj``, ``.off``, ``.vtp``, ``.vtk``), a labelled scene (``.vtm``, or a ``.vtp`` with a
``label`` cell array, as :func:`slicerecon.io.scene.write_scene` writes them), or an input stack
(anything :func:`slicerecon.io.volume.read_volume` reads, or a DICOM RTSTRUCT), which it
reconstructs first: the labels of ``--label`` (``N`` or a list ``1,4,7-9``), else every
label, as a scene.  Each label
has its colour (:mod:`slicerecon.io.scene`) and an entry with its name in the legend.
``--screenshot out.png`` renders off-screen instead (no display needed) and writes the PNG.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError, SliceReconError, one_line
from ..tolerances import VIEW_MIN_DISTANCE, VIEW_MIN_EXTENT

__all__ = ["add_parser", "run", "load_parts", "render", "camera_for"]

#: Files ``view`` reads as meshes rather than as input stacks.
MESH_SUFFIXES = (".ply", ".stl", ".obj", ".off", ".vtp", ".vtk", ".vtm")

#: Background of the view, RGB 0-1 (white, for pictures in documents).
BACKGROUND = (1.0, 1.0, 1.0)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``view`` subparser to an ``argparse`` subparsers object and return it."""
    from ..reconstruct import DEFAULT_METHOD

    p = subparsers.add_parser(
        "view", prog="slicerecon view",
        help="show a mesh, a scene or a reconstructed stack (or render it to a PNG)",
        description="Show FILE with pyvista: a mesh (.ply .stl .obj .off .vtp .vtk), a "
                    "labelled scene (.vtm, or .vtp with a 'label' cell array), or an input "
                    "stack, reconstructed first (one label with --label, else every label). "
                    "With --screenshot, render off-screen to a PNG instead of opening a "
                    "window.")
    p.add_argument("file", metavar="FILE", help="mesh, scene, or segmented stack")
    p.add_argument("--label", default=None, metavar="N",
                   help="show only label N, or labels like 1,4,7-9 (of a stack, a scene, or an "
                        "RTSTRUCT's ROI numbers); default: every label")
    p.add_argument("--method", default=DEFAULT_METHOD,
                   help=f"stack input: reconstruction method (default: {DEFAULT_METHOD})")
    p.add_argument("--names", default=None, metavar="FILE",
                   help="label names: JSON {label: name} or CSV rows 'label,name'")
    p.add_argument("--screenshot", default=None, metavar="PNG",
                   help="render off-screen to this PNG file instead of opening a window")
    p.add_argument("--window", nargs=2, type=int, default=(1024, 768), metavar=("W", "H"),
                   help="window (and screenshot) size in pixels (default: 1024 768)")
    p.add_argument("--no-legend", dest="legend", action="store_false",
                   help="no legend of label names")
    p.set_defaults(func=run)
    return p


# ---------------------------------------------------------------- loading


def _stack_meshes(path: Path, *, label, method: str, show_progress: bool):
    """Reconstruct a stack (or loft an RTSTRUCT): one Mesh per label, with colours where known."""
    from ..io.rtstruct import rtstruct_of
    from ..mesh.base import Mesh
    from ..reconstruct import reconstruct

    src = path.name
    rt = rtstruct_of(path)
    if rt is not None:
        from ..surface.methods import contour_method, loft_roi
        from .reconstruct import rtstruct_rois

        contour_method(method, src)
        rois = rtstruct_rois(rt, numbers=label, every=label is None)
        file_colors = {}  # loft_roi puts each ROI's colour in its mesh's info
        jobs = [(r.number, r.name, lambda r=r: loft_roi(r, method=method)) for r in rois]
    else:
        from ..io.scene import colors_from_file
        from ..io.volume import read_volume

        file_colors = colors_from_file(path)
        volume = read_volume(path)
        present = [int(v) for v in volume.labels_present()]
        labels = list(label) if label is not None else present
        missing = [lab for lab in labels if lab not in present]
        if missing:
            from ..errors import LabelError

            raise LabelError(f"{src}: label {', '.join(map(str, missing))} is not in the "
                             f"volume; labels present: {', '.join(map(str, present[:20]))}")
        jobs = [(lab, volume.label_names.get(lab),
                 lambda lab=lab: reconstruct(volume, label=lab, method=method)) for lab in labels]
    from tqdm import tqdm

    meshes = []
    for lab, name, job in tqdm(jobs, desc="reconstructing", unit="label",
                               disable=not show_progress or len(jobs) < 2):
        try:
            out = job()
        except (SliceReconError, RuntimeError) as exc:
            # a method may give up on one label (RuntimeError from inside it): show the rest
            if len(jobs) == 1:
                if isinstance(exc, SliceReconError):
                    raise
                raise SliceReconError(f"{src}: label {lab}: {method} failed "
                                      f"({one_line(exc)})") from None
            warnings.warn(f"{src}: label {lab}{f' ({name})' if name else ''}: {method} failed "
                          f"({one_line(exc)}); not shown", stacklevel=2)
            continue
        mesh = out if isinstance(out, Mesh) else Mesh(out[0], out[1], {"label": lab})
        info = {**mesh.info, "label": lab}
        if name:
            info["label_name"] = name
        if lab in file_colors:
            info["color"] = file_colors[lab]
        meshes.append(Mesh(mesh.vertices, mesh.faces, info))
    if not meshes:
        raise SliceReconError(f"{src}: {method} failed on every label")
    return meshes


def load_parts(path, *, label=None, method: str | None = None, names=None,
               show_progress: bool = False) -> list[dict]:
    """What ``slicerecon view`` shows: one part per label, with its name and colour.

    Parameters
    ----------
    path : str or Path
        A mesh, a scene (``.vtm``, ``.vtp``) or an input stack (see the module docstring).
    label : int or sequence of int, optional
        Keep only this label or these labels (for a stack, reconstruct only them).
    method : str, optional
        Reconstruction method for a stack (default
        :data:`slicerecon.reconstruct.DEFAULT_METHOD`).
    names : dict of int -> str, optional
        Label names overriding those of the file.
    show_progress : bool
        A progress bar over labels while a stack is reconstructed.

    Returns
    -------
    list of dict
        As :func:`slicerecon.io.scene.scene_parts`: ``label``, ``name``, ``color`` (0-255),
        ``vertices`` ``(n, 3)`` mm, ``faces`` ``(m, 3)``.

    Raises
    ------
    InputFileError
        A missing or unreadable file.
    LabelError, SliceReconError
        A ``label`` the file does not hold; a stack on which the method fails for every label.
    """
    from ..io.scene import scene_parts
    from ..reconstruct import DEFAULT_METHOD

    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{p}: no such file or directory")
    method = DEFAULT_METHOD if method is None else method
    if label is not None:
        label = sorted({int(label)} if np.ndim(label) == 0 else {int(v) for v in label})
    suffix = p.suffix.lower()
    if p.is_file() and suffix in MESH_SUFFIXES:
        from ..mesh.base import Mesh

        if suffix in (".vtm", ".vtp", ".vtk"):
            from ..io.scene import read_scene

            meshes = read_scene(p)
            if len(meshes) == 1 and "label_name" not in meshes[0].info:
                meshes[0].info["label_name"] = p.stem
        else:
            from ..io.meshes import read_mesh

            V, F = read_mesh(p)
            meshes = [Mesh(V, F, {"label": 1, "label_name": p.stem})]
        if label is not None:
            have = [m.info.get("label") for m in meshes]
            missing = [lab for lab in label if lab not in have]
            if missing:
                from ..errors import LabelError

                raise LabelError(f"{p.name}: no label {', '.join(map(str, missing))}; labels "
                                 f"in the file: {', '.join(map(str, have))}")
            meshes = [m for m in meshes if m.info.get("label") in label]
    else:
        meshes = _stack_meshes(p, label=label, method=method, show_progress=show_progress)
    return scene_parts(meshes, names=names)


# ---------------------------------------------------------------- rendering


def camera_for(bounds) -> list[tuple]:
    """A camera ``[position, focal point, view up]`` that shows a scene's bounding box well.

    It looks along the box's thinnest axis (from its negative side, so an LPS patient is
    seen from the front when the thinnest axis is anterior-posterior), tipped 20 degrees
    towards the longest axis and turned 25 degrees about it for depth, with the longest
    remaining axis up.  The distance is set later by the renderer's camera reset.

    Parameters
    ----------
    bounds : (6,) float
        ``(xmin, xmax, ymin, ymax, zmin, zmax)`` mm.

    >>> [tuple(round(float(c), 3) for c in v) for v in camera_for((0, 10, 0, 4, 0, 2))][1:]
    [(5.0, 2.0, 1.0), (1.0, 0.0, 0.0)]
    """
    b = np.asarray(bounds, dtype=float).reshape(3, 2)
    centre = b.mean(axis=1)
    extent = b[:, 1] - b[:, 0]
    order = np.argsort(extent, kind="stable")
    look, side, up = order[0], order[1], order[2]
    e = np.eye(3)
    tip, turn = np.radians(20.0), np.radians(25.0)
    # d: from the focal point towards the camera, on the negative side of the thinnest axis
    d = -e[look] * np.cos(tip) + e[up] * np.sin(tip)
    d = d * np.cos(turn) + e[side] * np.sin(turn)
    d /= np.linalg.norm(d)
    radius = max(float(np.linalg.norm(extent)), VIEW_MIN_EXTENT)
    position = centre + 2.5 * radius * d
    up_vec = e[up]  # the renderer makes it orthogonal to the view direction
    return [tuple(position), tuple(centre), tuple(up_vec)]


def _fit_camera(cam, points, *, aspect: float, reserve_right: float = 0.0,
                margin: float = 0.06) -> None:
    """Move a perspective camera along its view line so ``points`` ``(n, 3)`` just fit.

    The points are projected on the camera's right and up axes; the distance is the one at
    which they fill the view but for ``margin`` on each side and ``reserve_right`` (a
    fraction of the width, kept free for the legend).
    """
    pos, foc = np.array(cam.position, dtype=float), np.array(cam.focal_point, dtype=float)
    ahead = foc - pos
    ahead /= np.linalg.norm(ahead)
    right = np.cross(ahead, np.array(cam.up, dtype=float))
    right /= np.linalg.norm(right)
    up = np.cross(right, ahead)
    corners = np.asarray(points, dtype=float) - foc
    u, v, depth = corners @ right, corners @ up, corners @ ahead
    t = np.tan(np.radians(cam.view_angle) / 2)
    usable = max(1.0 - reserve_right - 2 * margin, 0.2)
    # the box's centre on screen sits at the middle of the part of the width left usable
    centre_u = 0.5 * (u.max() + u.min())
    half_w = 0.5 * (u.max() - u.min()) / usable
    half_h = 0.5 * (v.max() - v.min()) / (1 - 2 * margin)
    centre_v = 0.5 * (v.max() + v.min())
    half = max(half_h, half_w / aspect, VIEW_MIN_EXTENT)
    dist = half / t - depth.min()  # the nearest corner at the screen's scale
    dist = max(dist, VIEW_MIN_DISTANCE)
    # shift the aim so the box sits left of the reserved strip
    screen_shift = reserve_right * (dist + depth.min()) * t * aspect
    target = foc + centre_u * right + centre_v * up + screen_shift * right
    cam.focal_point = tuple(target)
    cam.position = tuple(target - ahead * dist)


def render(parts, *, screenshot=None, window=(1024, 768), legend: bool = True,
           title: str | None = None):
    """Show parts in a pyvista window, or render them off-screen to a PNG.

    Parameters
    ----------
    parts : list of dict
        As :func:`load_parts` returns.
    screenshot : str or Path, optional
        Render off-screen and write this PNG (atomically); otherwise open a window.
    window : (W, H) int
        Size in pixels.
    legend : bool
        A legend with each label's name in its colour (when there are two labels or more,
        or one with a name).
    title : str, optional
        Text in the lower-left corner.

    Returns
    -------
    (H, W, 3) uint8 ndarray or None
        The rendered image with ``screenshot``; None after an interactive window closes.

    Raises
    ------
    SliceReconError
        ``window`` not two integers 16..8192.
    InputFileError
        A screenshot path that is not ``.png``, or in a directory that does not exist.
    """
    w = np.asarray(window)
    if w.shape != (2,) or not np.issubdtype(w.dtype, np.integer) or w.min() < 16 or w.max() > 8192:
        raise SliceReconError(f"--window must be two integers W H from 16 to 8192; "
                              f"got {' '.join(map(str, np.ravel(w)))}")
    if screenshot is not None:
        from ..io.meshes import check_output_path

        shot = check_output_path(screenshot, suffixes=(".png",), what="--screenshot")
    if not parts:
        raise SliceReconError("nothing to show: no surfaces")
    import pyvista as pv

    from ..mesh.base import polydata

    off = screenshot is not None
    if off:
        # VTK's off-screen window says "bad X server connection" on stderr where there is
        # no display, below Python's warnings: keep its descriptor off the terminal
        from ..io.native import quiet_native_stderr

        with quiet_native_stderr():
            return _render(pv, polydata, parts, w, off, shot, legend, title)
    return _render(pv, polydata, parts, w, off, None, legend, title)


def _render(pv, polydata, parts, w, off: bool, shot, legend: bool, title):
    """:func:`render` once its arguments are checked."""
    pl = pv.Plotter(off_screen=off, window_size=[int(w[0]), int(w[1])])
    pl.set_background(BACKGROUND)
    entries = []
    for part in parts:
        rgb = tuple(c / 255.0 for c in part["color"])
        poly = polydata(part["vertices"], part["faces"])
        pl.add_mesh(poly, color=rgb, smooth_shading=True, specular=0.25, specular_power=20,
                    name=f"label_{part['label']}")
        entries.append([part["name"], rgb])
    show_legend = legend and (len(parts) > 1 or not parts[0]["name"].startswith("label_"))
    reserve = 0.0
    if show_legend:
        rows = len(entries)
        width = min(max(0.17, 130.0 / w[0]), 0.45)
        height = min(rows * max(0.032, 20.0 / w[1]) + 0.01, 0.95)
        box = pl.add_legend(entries, bcolor=(0.97, 0.97, 0.97), border=False,
                            face="rectangle", loc=None, size=(width, height))
        # right edge, centred vertically (normalised viewport coordinates)
        box.SetPosition(1.0 - width - 0.01, 0.5 - height / 2)
        box.SetPosition2(width, height)
        reserve = width + 0.02
    if title:
        pl.add_text(title, position="lower_left", font_size=9, color="black")
    bounds = np.array([[p["vertices"].min(0), p["vertices"].max(0)] for p in parts])
    lo, hi = bounds[:, 0].min(0), bounds[:, 1].max(0)
    pl.camera_position = camera_for((lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
    # fit the surfaces' vertices (every k-th of them: a few hundred thousand are plenty)
    allv = np.vstack([p["vertices"] for p in parts])
    allv = allv[:: max(1, len(allv) // 200_000)]
    _fit_camera(pl.camera, allv, aspect=w[0] / w[1],
                reserve_right=reserve)
    pl.reset_camera_clipping_range()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # off-screen VTK builds use SSAA and say so
        pl.enable_anti_aliasing("ssaa" if off else "fxaa")
    if not off:
        pl.show(title=title or "slicerecon")
        return None
    from ..io.meshes import atomic_path

    try:
        with atomic_path(shot) as tmp:
            image = pl.screenshot(str(tmp), return_img=True)
    finally:
        pl.close()
    return np.asarray(image)


# ---------------------------------------------------------------- the command


def run(args) -> int:
    """Run ``slicerecon view`` on parsed arguments; returns the exit code (0)."""
    names = None
    if args.names is not None:
        from ..io.scene import read_names_file

        names = read_names_file(args.names)
    from ..reconstruct import check_method

    check_method(args.method)
    label = None
    if args.label is not None:
        from ..batch import parse_labels

        try:
            label = parse_labels(args.label)
        except SliceReconError:
            raise SliceReconError(f"--label takes a label number or a list like 1,4,7-9; "
                                  f"got {args.label!r}") from None
    if args.screenshot is None:
        import os

        if sys.platform.startswith("linux") and not os.environ.get("DISPLAY") \
                and not os.environ.get("WAYLAND_DISPLAY"):
            raise SliceReconError("no display to open a window on; use --screenshot out.png "
                                  "to render off-screen")
    from .common import stderr_is_tty

    parts = load_parts(args.file, label=label, method=args.method, names=names,
                       show_progress=stderr_is_tty())
    render(parts, screenshot=args.screenshot, window=tuple(args.window), legend=args.legend,
           title=Path(args.file).name)
    if args.screenshot is not None:
        print(f"{args.screenshot}: {len(parts)} surface(s), "
              f"{sum(len(p['faces']) for p in parts)} faces, "
              f"{args.window[0]}x{args.window[1]} px")
    return 0
