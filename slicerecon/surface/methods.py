"""The registry of 3D reconstruction methods, and the one loft of contours behind every loft method.

Every method takes a :class:`~slicerecon.io.volume.Volume` and a label and returns ``(V, F)``
or ``(V, F, info)``, a closed, outward mesh in the frame (see ``docs/conventions.md``);
:func:`slicerecon.reconstruct.reconstruct` moves it into the input's physical frame.  A
loft method that cannot loft a label makes it by a volumetric method instead, and says so:
``info["made_by"]`` is the method that made the surface (``sbi`` or ``mc``).

:func:`loft_contours` is the path every lofted surface takes, from a label's contours
(:func:`loft_label`) or from an RTSTRUCT ROI's planar contours (:func:`loft_roi`): the loft,
its check, and the facts about the run that every output reports.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import MeshError, MethodError, SliceReconError

__all__ = ["MethodSpec", "METHODS", "DEFAULT_METHOD", "register", "check_method",
           "LoftFallbackWarning", "loft_contours", "loft_label", "loft_roi", "loft_options",
           "contour_method"]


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
    JSON-serialisable facts about the run that :func:`~slicerecon.reconstruct.reconstruct`
    adds to ``Mesh.info`` (``made_by``: the method that made the surface, where it is not
    ``name``).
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


def loft_options(method: str, *, frames=None, cap: str = "smooth", smooth: bool = True,
                 progress: bool = False, pixel_true: bool = True) -> dict:
    """The options the CLI and the batch pass to :func:`~slicerecon.reconstruct.reconstruct` for ``method``.

    Loft methods take ``frames``, ``cap``, ``smooth``, ``pixel_true`` and ``progress``;
    volumetric methods take none (``{}``).

    Raises
    ------
    SliceReconError
        An unknown method, or ``frames`` below 2.
    """
    if frames is not None and frames < 2:
        raise SliceReconError(f"--frames must be at least 2; got {frames}")
    if check_method(method).kind != "loft":
        return {}
    out = {"frames": frames, "cap": cap, "smooth": smooth, "progress": progress}
    if not pixel_true:
        out["pixel_true"] = False  # the default is left out, as the options were before
    return out


def contour_method(method: str, src: str) -> MethodSpec:
    """The :class:`MethodSpec` of ``method``, which must be a loft (contours have no voxels).

    Raises
    ------
    SliceReconError
        An unknown method, or one that needs a voxel stack (an RTSTRUCT holds contours);
        the message starts with ``src``.
    """
    spec = check_method(method)
    if spec.kind != "loft":
        raise SliceReconError(f"{src}: an RTSTRUCT holds contours, and method {spec.name!r} "
                              "needs a voxel stack; use a loft method (circular, linear, "
                              "parabolic)")
    return spec


# ---------------------------------------------------------------- the loft of contours

def loft_contours(stack, *, method: str, frames=None, cap: str = "smooth", cap_height=None,
                  progress: bool = False, check: bool = True, fine_grids: bool = False,
                  workers: int = 1, as_written=None):
    """Loft a stack of contours and keep the contract: ``(V, F, info)`` in the frame.

    Parameters
    ----------
    stack : StackContours
        One label's (or one ROI's) contours.
    method : str
        A loft morph (``circular``, ``linear``, ``parabolic`` or a baseline).
    frames, cap, cap_height, progress, fine_grids, workers, as_written
        As for :func:`~slicerecon.surface.loft.loft_stack`.
    check : bool
        Check the surface and repair the pieces that fail (``repair`` of ``loft_stack``);
        a surface that still fails raises.

    Returns
    -------
    V : (n, 3) float
        Frame mm.
    F : (m, 3) int
        Outward faces.
    info : dict
        ``loft`` (treatments and events), ``loft_line``, ``not_b_compatible`` and
        ``check_seconds`` (the time the loft spent checking its surface, in every round).

    Raises
    ------
    LoftError
        A group no treatment can mesh, or (with ``check``) a surface that fails its checks
        after the repair rounds.
    """
    from .loft import LoftError, loft_stack

    # the contract is a closed, manifold, outward surface with no self-intersection: the
    # loft checks itself and re-makes the pieces that miss it, and a surface that still
    # misses it on awkward data is not handed on
    V, F, summary = loft_stack(stack, method=method, frames=frames, cap=cap,
                               cap_height=cap_height, progress=progress,
                               fine_grids=fine_grids, repair=check, workers=workers,
                               as_written=as_written)
    if check and summary.problems:
        raise LoftError("the lofted surface fails its checks (" + "; ".join(summary.problems) + ")")
    return V, F, {"loft": summary.as_dict(), "loft_line": summary.line(),
                  "not_b_compatible": [list(x) for x in summary.incompatible],
                  "check_seconds": summary.check_seconds}


class LoftFallbackWarning(UserWarning):
    """A loft method could not loft a label and made it by a volumetric method instead."""


def _as_file_holds(volume, V, F):
    """The contract's verdict on a surface in the frame as the output file will hold it
    (in the input's physical frame, in float32; :func:`slicerecon.reconstruct.contract_check`
    checks the same values)."""
    from ..mesh.checks import check_mesh
    from ..tolerances import BODY_THICKNESS_REL
    from .loft.float32 import PhysicalFloat32

    written = PhysicalFloat32(volume.direction)
    return check_mesh(written(V), written.faces(F),
                      min_thickness=BODY_THICKNESS_REL * float(min(volume.spacing[1:])))


#: The least volume of a fallback surface, against its voxels' volume: below it (a
#: shape-based interpolation of a region one pixel thin or on one slice, 1e-4 to 1e-3 of
#: its voxels) the fallback is marching cubes, whose least is a lone voxel's octahedron (1/6).
FALLBACK_VOLUME_MIN = 1.0 / 6.0


def _volumetric_fallback(volume, label, *, check):
    """A closed surface all the same, and the method that made it: shape-based
    interpolation, or the voxels themselves (marching cubes) where that is too small for a
    level set, fails its checks or encloses less than ``FALLBACK_VOLUME_MIN`` of its voxels'
    volume.  With ``check``, the marching cubes surface is checked like any other output
    (as the file will hold it); one that fails raises :class:`MeshError`."""
    from ..mesh.geometry import volume as mesh_volume

    voxels = volume.voxel_counts()[int(label)] * float(np.prod(volume.spacing))
    try:
        V, F = _sbi(volume, label)
        if not check or (_as_file_holds(volume, V, F).ok
                         and mesh_volume(V, F) >= FALLBACK_VOLUME_MIN * voxels):
            return V, F, "sbi"
    except (ValueError, RuntimeError):  # too small even for a level set
        pass
    V, F = _mc(volume, label)
    if check:
        verdict = _as_file_holds(volume, V, F)
        if not verdict.ok:
            where = f"{os.path.basename(volume.path)}: " if volume.path else ""
            raise MeshError(f"{where}label {label}: neither the loft nor its fallbacks (sbi, "
                            f"mc) give a valid surface; marching cubes: "
                            f"{'; '.join(verdict.problems())}")
    return V, F, "mc"


def loft_label(volume, label, *, method: str, frames=None, cap="smooth", cap_height=None,
               smooth=True, sample_spacing=None, progress=False, check=True,
               fine_grids=False, workers=1, pixel_true=True):
    """One label of a volume lofted by ``method``, made by a volumetric method where the
    loft fails: ``(V, F, info)`` in the frame.  ``smooth``, ``sample_spacing``,
    ``pixel_true``: the contours' (:func:`slicerecon.contours.slices.stack_contours`).

    ``info["made_by"]`` names the fallback (``sbi`` or ``mc``) and ``info["loft_failed"]``
    the reason, with a :class:`LoftFallbackWarning`, when the loft did not make the surface.
    """
    from ..contours.slices import stack_contours
    from .loft import LoftError
    from .loft.float32 import PhysicalFloat32

    stack = stack_contours(volume, label, smooth=smooth, sample_spacing=sample_spacing,
                           progress=progress, pixel_true=pixel_true)
    if stack.n_contours == 0:
        # a label of nothing but specks (one- and two-pixel blobs, which the speck rule
        # drops beside larger loops): its specks are all there is, and each gets a body, on
        # its marching-squares loop sampled at a quarter pixel (a one-pixel speck's diamond
        # of half a pixel's area; smoothed, or at the default spacing, a triangle of 2/9)
        fine = 0.25 * min(volume.spacing[1:])
        stack = stack_contours(volume, label, smooth=False, sample_spacing=fine,
                               progress=False, pixel_true=pixel_true, min_area=0.0)
    where = f"{os.path.basename(volume.path)}: " if volume.path else ""
    _open_surface_exists(stack, cap, f"{where}label {label}: ")
    try:
        V, F, info = loft_contours(stack, method=method, frames=frames, cap=cap,
                                   cap_height=cap_height, progress=progress, check=check,
                                   fine_grids=fine_grids, workers=workers,
                                   as_written=PhysicalFloat32(volume.direction))
        if check:
            _bodies_or_fail(volume, V, F, closed=cap != "none")
        return V, F, info
    except LoftError as exc:
        V, F, used = _volumetric_fallback(volume, label, check=check)
        warnings.warn(f"{where}label {label}: {exc}; reconstructed by {used} instead",
                      LoftFallbackWarning, stacklevel=3)
        return V, F, {"made_by": used, "loft_failed": str(exc),
                      "loft_line": f"{used} for the whole label ({exc})",
                      "not_b_compatible": []}


def _open_surface_exists(stack, cap: str, where: str) -> None:
    """With ``cap="none"`` the surface is the slabs alone (open by design): a stack whose
    contours lie on no two adjacent slices has none, which is said, not written empty.

    Raises
    ------
    SliceReconError
        Starting with ``where``.
    """
    filled = stack.nonempty()
    if cap == "none" and len(filled) and not np.any(np.diff(filled) == 1):
        raise SliceReconError(f"{where}with --cap none a region on one slice alone has no "
                              "surface (no slab reaches it and no cap closes it); use "
                              "--cap smooth or --cap flat")


def _bodies_or_fail(volume, V, F, *, closed):
    """Raise :class:`LoftError` where the lofted surface, as the file will hold it, fails
    the parts of the contract the loft's rounds do not test (the self-intersections they
    test on these very values): two vertices at one position, a component with no body or
    facing the wrong way, an open surface where a closed one was asked for."""
    from ..mesh.checks import check_mesh
    from ..tolerances import BODY_THICKNESS_REL
    from .loft import LoftError
    from .loft.float32 import PhysicalFloat32

    if len(F) == 0:
        raise LoftError("the loft made no faces (with --cap none, a region on one slice "
                        "alone has no surface)")
    written = PhysicalFloat32(volume.direction)
    verdict = check_mesh(written(V), written.faces(F), self_intersections=False,
                         closed=closed,
                         min_thickness=BODY_THICKNESS_REL * float(min(volume.spacing[1:])))
    if not verdict.ok:
        raise LoftError("the lofted surface fails its checks (" + "; ".join(verdict.problems())
                        + ")")


def loft_roi(roi, *, method: str, frames=None, cap: str = "smooth", smooth: bool = True,
             workers: int = 1):
    """Loft one RTSTRUCT ROI straight from its planar contours, as ``slicerecon FILE --roi NAME``.

    Parameters
    ----------
    roi : slicerecon.io.rtstruct.Roi
        The ROI, with closed planar contours on two planes or more.
    method : str
        A loft method (``circular``, ``linear``, ``parabolic``).
    frames, cap, smooth
        As the main command's ``--frames``, ``--cap`` and ``--no-smooth``.  The contours,
        traced on pixel edges, are smoothed (when ``smooth``) and sampled at 1 mm, about a
        CT pixel.
    workers : int
        Worker processes for the loft's independent pieces (see
        :func:`~slicerecon.surface.loft.loft_stack`).

    Returns
    -------
    Mesh
        Closed, outward surface in patient LPS mm, checked as every output file holds it
        (in float32: :func:`~slicerecon.mesh.checks.contract_check`, the bodies against a
        1 mm pixel); ``info`` has ``what`` ``"ROI"``,
        ``label`` the ROI Number, ``label_name`` the ROI Name, ``color`` its ROI Display
        Colour ``(r, g, b)`` 0-255 where the file gives one, ``method``, ``seconds``,
        ``loft_line``, ``not_b_compatible`` and ``space`` (``"LPS"``).

    Raises
    ------
    SliceReconError
        A method that is not a loft (contours have no voxel stack), or a lofted surface
        that fails its checks (no voxel fallback exists for contours;
        :class:`~slicerecon.errors.ContractError` where it is a part of the contract the
        loft's rounds do not repair).
    """
    from ..contours.slices import roi_contours
    from ..mesh.base import Mesh
    from ..mesh.checks import contract_check, written_vertices
    from .loft import LoftError
    from .loft.float32 import _as_written

    src = Path(roi.path).name if roi.path else "RTSTRUCT"
    spec = contour_method(method, src)
    t0 = time.perf_counter()
    # contours traced on pixel edges: smooth and sample them at about a CT pixel (1 mm)
    stack = roi_contours(roi, sample_spacing=1.0, smooth=smooth, resolution=1.0)
    _open_surface_exists(stack, cap, f"{src}: ROI {roi.name!r}: ")
    try:
        V, F, info = loft_contours(stack, method=spec.name, frames=frames, cap=cap,
                                   workers=workers, as_written=_as_written)
    except LoftError as exc:
        raise SliceReconError(f"{src}: ROI {roi.name!r}: {exc}; no voxel fallback exists "
                              "for contours: try --method linear or --frames") from None
    # the rest of the contract, on patient mm as the file holds them (which the loft's
    # rounds tested for self-intersections)
    contract_check(written_vertices(V), F, pixel=1.0, closed=cap != "none",
                   self_intersections=False,
                   subject=f"{src}: ROI {roi.name!r}: the {spec.name} surface")
    colour = {} if roi.color is None else {"color": tuple(int(v) for v in roi.color)}
    return Mesh(V, F, {"what": "ROI", "label": roi.number, "label_name": roi.name, **colour,
                       "method": spec.name, "seconds": time.perf_counter() - t0,
                       "loft_line": info["loft_line"],
                       "not_b_compatible": info["not_b_compatible"],
                       "space": "LPS"})  # DICOM patient coordinates


# ---------------------------------------------------------------- the registered methods

def _frame(V, volume):
    return V + np.asarray(volume.frame_origin, dtype=float)


def _loft_method(path_kind):
    def run(volume, label, **options):
        return loft_label(volume, label, method=path_kind, **options)
    run.__name__ = f"_loft_{path_kind}"
    return run


for _kind, _what in (("circular", "circular b-morph loft: arcs orthogonal to both slices' "
                                  "contours, C1 across slices"),
                     ("linear", "linear b-morph loft: straight ball-map trajectories"),
                     ("parabolic", "parabolic b-morph loft: quadratic Bezier trajectories "
                                   "orthogonal to both contours")):
    register(_kind, kind="loft", summary=_what)(_loft_method(_kind))


def _register_baseline_lofts():
    from ..morph.morphs import MORPHS

    for name, spec in MORPHS.items():
        if spec.family == "baseline":
            what = spec.description.split(":")[0]
            register(name, kind="loft", summary=f"{what} loft: every 1-1 slab swept by the "
                     f"{name} morph, its curves stacked linearly in z; caps and branches as "
                     "the b-morph loft")(_loft_method(name))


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


def _register_mci():
    """``mci``, only where ITK's morphological contour interpolation is installed."""
    from . import mci

    if not mci.available():
        return

    @register("mci", kind="volumetric",
              summary="morphological contour interpolation (ITK; 3D Slicer's fill between "
                      "slices) on a z grid as fine as the pixels, then marching cubes")
    def _mci(volume, label, *, fine_dz: float | None = None):
        V, F = mci.morphological_contour_interpolation(volume.mask(label), volume.spacing,
                                                       fine_dz=fine_dz)
        dz, dy, dx = volume.spacing
        n = mci.fine_steps(dz, min(dx, dy) if fine_dz is None else fine_dz)
        return _frame(V, volume), F, {"mci_dz_fine": dz / n}


_register_mci()
