"""One registry of 3D reconstruction methods with one signature, and `reconstruct`.

Every method takes a :class:`~slicerecon.volume.Volume` and a label and returns a closed,
outward mesh in the frame (see ``docs/conventions.md``); :func:`reconstruct` moves it into
the input's physical frame, so every method leaves as the same :class:`~slicerecon.mesh.Mesh`
and is measured by the same code.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import LabelError, MethodError
from .mesh import Mesh, flip_faces

__all__ = ["MethodSpec", "METHODS", "DEFAULT_METHOD", "register", "reconstruct",
           "check_method"]


@dataclass(frozen=True)
class MethodSpec:
    """A reconstruction method: its name, kind (``"volumetric"`` or ``"loft"``), summary and function."""

    name: str
    kind: str
    summary: str
    func: Callable


#: name -> MethodSpec, in the order they were registered.
METHODS: dict[str, MethodSpec] = {}

#: The method ``slicerecon INPUT -o OUTPUT`` uses when none is named.
DEFAULT_METHOD = "circular"


def register(name: str, *, kind: str, summary: str):
    """Decorator: add ``func(volume, label, **options)`` to :data:`METHODS`.

    The function returns ``(V, F)`` in the frame, or ``(V, F, info)`` with a dict of
    JSON-serialisable facts about the run that :func:`reconstruct` adds to ``Mesh.info``.
    """
    def deco(func):
        METHODS[name] = MethodSpec(name, kind, summary, func)
        return func
    return deco


def check_method(method: str) -> MethodSpec:
    """Return the :class:`MethodSpec` for ``method``, or raise :class:`MethodError` listing the valid names."""
    try:
        return METHODS[method]
    except (KeyError, TypeError):
        raise MethodError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}") from None


def reconstruct(volume, *, label: int = 1, method: str = DEFAULT_METHOD, **options) -> Mesh:
    """Reconstruct the surface of one label of a volume.

    Parameters
    ----------
    volume : Volume
        The segmented stack.
    label : int
        Which label to reconstruct (a binary mask is label 1).
    method : str
        A name from :data:`METHODS` (``slicerecon methods`` lists them).
    **options
        Passed to the method.

    Returns
    -------
    Mesh
        Vertices in mm in the input's physical frame, faces outward; ``info`` records the
        method, label, options and the time taken.
    """
    spec = check_method(method)
    present = volume.labels_present()
    if int(label) not in set(present.tolist()):
        where = f"{volume.path}: " if volume.path else ""
        raise LabelError(f"{where}label {label} is not in the volume; labels present: "
                         f"{', '.join(str(int(v)) for v in present[:20])}"
                         + (" ..." if len(present) > 20 else ""))
    t0 = time.perf_counter()
    out = spec.func(volume, int(label), **options)
    seconds = time.perf_counter() - t0
    V, F = out[0], out[1]
    extra = out[2] if len(out) > 2 else {}
    V = volume.to_physical(V)
    if np.linalg.det(np.asarray(volume.direction, dtype=float)) < 0:
        F = flip_faces(F)
    info = {"method": method, "label": int(label), "options": dict(options),
            "seconds": seconds, **extra}
    name = volume.label_names.get(int(label)) if volume.label_names else None
    if name:
        info["label_name"] = name
    return Mesh(np.ascontiguousarray(V), np.ascontiguousarray(F), info)


def _frame(V, volume):
    return V + np.asarray(volume.frame_origin, dtype=float)


class LoftFallbackWarning(UserWarning):
    """A loft method could not loft a label and used shape-based interpolation instead."""


def _volumetric_fallback(volume, label, *, check):
    """A closed surface all the same: shape-based interpolation, or the voxels themselves
    (marching cubes) where that is too small for a level set or fails its checks."""
    from .metrics import check_mesh

    try:
        V, F = _sbi(volume, label)
        if not check or check_mesh(V, F).ok:
            return V, F, "sbi"
    except (ValueError, RuntimeError):  # too small even for a level set
        pass
    V, F = _mc(volume, label)
    return V, F, "mc"


def _loft(path_kind):
    from .loft import LoftError
    def run(volume, label, *, frames=None, cap="smooth", cap_height=None, smooth=True,
            sample_spacing=None, progress=False, check=True, fine_grids=False, workers=1):
        from .contours import stack_contours
        from .loft import loft_stack

        stack = stack_contours(volume, label, smooth=smooth, sample_spacing=sample_spacing,
                               progress=False)
        try:
            # the contract is a closed, manifold, outward surface with no self-intersection:
            # the loft checks itself and re-makes the pieces that miss it, and a surface that
            # still misses it on awkward data is not handed on
            V, F, summary = loft_stack(stack, method=path_kind, frames=frames, cap=cap,
                                       cap_height=cap_height, progress=progress,
                                       fine_grids=fine_grids, repair=check,
                                       workers=workers)
            if check and summary.problems:
                raise LoftError("the lofted surface fails its checks ("
                                + "; ".join(summary.problems) + ")")
        except LoftError as exc:
            V, F, used = _volumetric_fallback(volume, label, check=check)
            where = f"{os.path.basename(volume.path)}: " if volume.path else ""
            warnings.warn(f"{where}label {label}: {exc}; reconstructed by {used} instead",
                          LoftFallbackWarning, stacklevel=2)
            return V, F, {"loft_failed": str(exc), "loft_line": f"{used} for the whole label "
                          f"({exc})", "not_b_compatible": []}
        return V, F, {"loft": summary.as_dict(), "loft_line": summary.line(),
                      "not_b_compatible": [list(x) for x in summary.incompatible]}
    run.__name__ = f"_loft_{path_kind}"
    return run


for _kind, _what in (("circular", "circular b-morph loft: arcs orthogonal to both slices' "
                                  "contours, C1 across slices"),
                     ("linear", "linear b-morph loft: straight ball-map trajectories"),
                     ("parabolic", "parabolic b-morph loft: quadratic Bezier trajectories "
                                   "orthogonal to both contours")):
    register(_kind, kind="loft", summary=_what)(_loft(_kind))


def _register_baseline_lofts():
    from .morphs import MORPHS

    for name, spec in MORPHS.items():
        if spec.family == "baseline":
            what = spec.description.split(":")[0]
            register(name, kind="loft", summary=f"{what} loft: every 1-1 slab swept by the "
                     f"{name} morph, its curves stacked linearly in z; caps and branches as "
                     "the b-morph loft")(_loft(name))


_register_baseline_lofts()


@register("mc", kind="volumetric",
          summary="marching cubes on the raw stack (zero-padded, level 0.5)")
def _mc(volume, label):
    from .volumetric import marching_cubes_mesh

    V, F = marching_cubes_mesh(volume.mask(label), volume.spacing)
    return _frame(V, volume), F


@register("mc-smooth", kind="volumetric",
          summary="marching cubes then windowed-sinc smoothing (20 iterations, pass band 0.01)")
def _mc_smooth(volume, label, *, iterations: int = 20, pass_band: float = 0.01,
               check: bool = True):
    """``check``: where the smoothing folded the surface onto itself (noisy masks), put the
    vertices around the crossing faces back (:func:`volumetric.unfold_smoothing`); False
    gives the smoothing alone, as the viewers show it."""
    from .volumetric import marching_cubes_mesh, smooth_windowed_sinc, unfold_smoothing

    V0, F = marching_cubes_mesh(volume.mask(label), volume.spacing)
    V, F = smooth_windowed_sinc(V0, F, iterations=iterations, pass_band=pass_band)
    extra = {}
    if check:
        V, restored = unfold_smoothing(V0, V, F)
        if restored:
            extra["unsmoothed_vertices"] = restored
    return _frame(V, volume), F, extra


@register("sbi", kind="volumetric",
          summary="shape-based interpolation: per-slice signed distance, linear in z, marching cubes")
def _sbi(volume, label):
    from .volumetric import shape_based_interpolation

    V, F = shape_based_interpolation(volume.mask(label), volume.spacing)
    return _frame(V, volume), F


# optional methods: each registers itself only when its package is installed
from . import mci  # noqa: E402,F401
