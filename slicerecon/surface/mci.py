"""Morphological contour interpolation: the slices between thick slices filled by ITK.

This is the method behind 3D Slicer's "Fill between slices": the thick-slice stack is put on a
grid that is fine in z, with the original slices at their own z and empty slices between;
``itk.MorphologicalContourInterpolator`` (Zukic et al., 2016, after Albu et al., 2008) fills
the empty slices along z, and marching cubes at 0.5 gives the surface.  It is one of the
volumetric anchors the b-morph loft is measured against: what a segmentation viewer gives.

The ITK module is an optional dependency (``pip install 'slicerecon[mci]'``, package
``itk-morphologicalcontourinterpolation``).  It is looked for without being imported, and the
``mci`` method is registered only when it is there; ITK itself loads on the first call (many
seconds, once per process).
"""

from __future__ import annotations

import importlib.util
import math
import os
import warnings

import numpy as np

from ..errors import SpacingError, VolumeError
from ..io.volume import validate_spacing
from .volumetric import fine_steps, label_bbox, marching_cubes_mesh

__all__ = ["available", "fine_steps", "fill_between_slices", "morphological_contour_interpolation"]

#: The pip package that provides ``itk.MorphologicalContourInterpolator``.
PACKAGE = "itk-morphologicalcontourinterpolation"
#: The module it adds to the ``itk`` package.
_MODULE_FILE = "MorphologicalContourInterpolationPython.py"


def available() -> bool:
    """Whether ITK's morphological contour interpolation is installed (without importing ITK).

    >>> isinstance(available(), bool)
    True
    """
    spec = importlib.util.find_spec("itk")
    if spec is None or not spec.submodule_search_locations:
        return False
    return any(os.path.isfile(os.path.join(d, _MODULE_FILE)) for d in spec.submodule_search_locations)


def _check_inputs(mask, spacing, fine_dz):
    m = np.asarray(mask)
    if m.ndim != 3:
        raise VolumeError(f"mask must be (Z, Y, X); got {m.ndim} dimension(s) of shape {m.shape}")
    m = m != 0
    dz, dy, dx = validate_spacing(spacing)
    if fine_dz is None:
        fine_dz = min(dx, dy)
    else:
        try:
            fine_dz = float(fine_dz)
        except (TypeError, ValueError):
            raise SpacingError(f"fine_dz must be a number of mm > 0; got {fine_dz!r}") from None
        if not (math.isfinite(fine_dz) and fine_dz > 0):
            raise SpacingError(f"fine_dz must be a number of mm > 0; got {fine_dz!r}")
    return m, (dz, dy, dx), fine_steps(dz, fine_dz)


def _require_itk():
    if not available():
        raise ModuleNotFoundError(
            f"morphological contour interpolation needs the optional package {PACKAGE}: "
            "pip install 'slicerecon[mci]'")
    import itk

    return itk


def _fill_box(m: np.ndarray, spacing, n: int):
    """Fill the mask's bounding box (one pixel of margin in-plane) on the fine grid.

    Returns the fine ``(n (K - 1) + 1, Y', X')`` bool array of the box's ``K`` slices and the
    index ``(k, j, i)`` of the box's first voxel in ``m``.
    """
    box = label_bbox(m)
    if box is None:
        raise VolumeError("mask is empty: nothing to reconstruct")
    Y, X = m.shape[1:]
    box = (box[0], slice(max(box[1].start - 1, 0), min(box[1].stop + 1, Y)),
           slice(max(box[2].start - 1, 0), min(box[2].stop + 1, X)))
    sub = m[box]
    K = sub.shape[0]
    fine = np.zeros(((K - 1) * n + 1,) + sub.shape[1:], dtype=np.uint8)
    fine[::n] = sub
    start = tuple(s.start for s in box)
    if n == 1 or K == 1:
        return fine.astype(bool), start
    with warnings.catch_warnings():
        # ITK's SWIG wrappers warn about their own types as they load
        warnings.simplefilter("ignore", DeprecationWarning)
        return _run_filter(_require_itk(), fine, spacing, n), start


def _run_filter(itk, fine: np.ndarray, spacing, n: int) -> np.ndarray:
    """``itk.MorphologicalContourInterpolator`` along z on the fine ``(Z', Y, X)`` uint8 grid."""
    dz, dy, dx = spacing
    image = itk.image_from_array(fine)  # ITK index order (x, y, z): z is axis 2
    image.SetSpacing((dx, dy, dz / n))
    filt = itk.MorphologicalContourInterpolator.New(image)
    filt.SetLabel(1)
    filt.SetAxis(2)
    # every original slice counts as drawn, the empty ones too: without this the filter takes
    # only non-empty slices as drawn, and bridges an empty slice between two objects
    filt.SetUseCustomSlicePositions(True)
    filt.SetLabeledSliceIndices(2, 1, [int(k) for k in range(0, fine.shape[0], n)])
    filt.SetUseExtrapolation(False)
    # plain threads, joined when the filter is done: with ITK's default TBB threader (the
    # wheel ships a second copy of TBB), a process that had also run pymeshlab aborted at
    # exit with a corrupted heap, in 10 runs of 10; with these threads, in none of 10
    filt.SetMultiThreader(itk.PlatformMultiThreader.New())
    filt.Update()
    return itk.array_from_image(filt.GetOutput()) != 0


def fill_between_slices(mask, spacing, *, fine_dz: float | None = None):
    """The stack on a fine grid in z, the slices between the originals filled by ITK.

    Parameters
    ----------
    mask : (Z, Y, X) array_like
        The segmented slices; non-zero is inside.
    spacing : (dz, dy, dx) float
        Voxel spacing in mm.
    fine_dz : float, optional
        Wanted z spacing of the fine grid, mm; default the smaller in-plane spacing.  The
        spacing used is ``dz / n`` with ``n = fine_steps(dz, fine_dz)``.

    Returns
    -------
    fine : ((Z - 1) n + 1, Y, X) bool
        Fine slice ``n k`` is original slice ``k``, exactly; the slices between are filled by
        morphological contour interpolation along z.  Nothing is filled before the first
        non-empty slice or after the last one.
    dz_fine : float
        The fine spacing ``dz / n``, mm.

    Raises
    ------
    VolumeError
        If ``mask`` is not 3D or is empty.
    SpacingError
        If ``spacing`` or ``fine_dz`` is not positive and finite.
    ModuleNotFoundError
        If ``itk-morphologicalcontourinterpolation`` is not installed (and there is
        something to fill).

    Notes
    -----
    The filter (``itk.MorphologicalContourInterpolator``, Zukic et al., 2016) runs with
    ``Axis = 2`` (z in ITK's (x, y, z) order), ``Label = 1``, every original slice given as a
    drawn slice (``UseCustomSlicePositions``; an empty original slice stays empty), no
    extrapolation beyond the first and last slices, and its defaults otherwise: distance
    transform on, heuristic alignment on, cross structuring element.  It works on the mask's
    bounding box with one pixel of margin in-plane.
    """
    m, sp, n = _check_inputs(mask, spacing, fine_dz)
    part, (k0, j0, i0) = _fill_box(m, sp, n)
    fine = np.zeros(((m.shape[0] - 1) * n + 1,) + m.shape[1:], dtype=bool)
    fine[k0 * n:k0 * n + part.shape[0], j0:j0 + part.shape[1], i0:i0 + part.shape[2]] = part
    return fine, sp[0] / n


def morphological_contour_interpolation(mask, spacing, *, fine_dz: float | None = None):
    """Surface of a thick-slice stack by morphological contour interpolation and marching cubes.

    Parameters
    ----------
    mask : (Z, Y, X) array_like
        The segmented slices; non-zero is inside.
    spacing : (dz, dy, dx) float
        Voxel spacing in mm.
    fine_dz : float, optional
        Wanted z spacing of the fine grid, mm; default the smaller in-plane spacing (see
        :func:`fill_between_slices` for the spacing actually used).

    Returns
    -------
    V : (n, 3) float
        Vertices ``(x, y, z)`` in mm, voxel ``(0, 0, 0)`` at ``(0, 0, 0)`` (the frame less its
        origin, as the other volumetric methods give it).
    F : (m, 3) int
        Faces, counter-clockwise seen from outside.

    Raises
    ------
    VolumeError, SpacingError, ModuleNotFoundError
        As :func:`fill_between_slices`.

    Notes
    -----
    The fine volume of :func:`fill_between_slices` goes through
    :func:`slicerecon.surface.volumetric.marching_cubes_mesh` (zero-padded, level 0.5) with spacing
    ``(dz / n, dy, dx)``.  The object ends at its first and last slice: the surface crosses z
    half a fine step beyond them, as it crosses x and y half a pixel beyond the last pixel.

    Examples
    --------
    >>> m = np.zeros((3, 5, 5), bool); m[:, 1:4, 1:4] = True
    >>> V, F = morphological_contour_interpolation(m, (2.0, 1.0, 1.0), fine_dz=2.0)
    >>> V.min(0).tolist(), V.max(0).tolist()
    ([0.5, 0.5, -1.0], [3.5, 3.5, 5.0])
    """
    m, sp, n = _check_inputs(mask, spacing, fine_dz)
    part, (k0, j0, i0) = _fill_box(m, sp, n)
    dz, dy, dx = sp
    V, F = marching_cubes_mesh(part, (dz / n, dy, dx))
    V = V + np.array([i0 * dx, j0 * dy, k0 * dz])
    return V, F
