"""Analytic shapes sampled as segmented slice stacks, and stacks written to files.

:func:`make_stack` samples a shape (:mod:`.shapes`) on a voxel grid into a label stack
``(Z, Y, X)`` (a voxel carries a label iff its centre lies strictly inside);
:func:`write_stack` writes such a stack to TIFF (ImageJ), NRRD, NIfTI or MetaImage, and
:func:`write_slicer_segmentation` named, coloured segments as a 3D Slicer ``.seg.nrrd``.

Conventions (``docs/conventions.md``): volumes are indexed ``(z, y, x)`` with spacing
``(dz, dy, dx)`` mm and origin ``(x, y, z)`` mm = the centre of voxel ``(0, 0, 0)``; slices
are planes of constant ``z``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from ..errors import (
    InputFileError,
    SliceReconError,
    VolumeError,
)
from .shapes import SHAPES, Shape, _spacing3, _vec3, make_shape

__all__ = ['StackGeometry', 'make_stack', 'write_stack', 'write_slicer_segmentation']


@dataclasses.dataclass(frozen=True)
class StackGeometry:
    """Where a label stack sits in physical space.

    Attributes
    ----------
    spacing : (dz, dy, dx) float, mm
    origin : (x, y, z) float, mm
        Centre of voxel ``(0, 0, 0)``.
    shape : (Z, Y, X) int
    """

    spacing: tuple
    origin: tuple
    shape: tuple

    def axis_positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Voxel-centre coordinates ``(x (X,), y (Y,), z (Z,))`` mm along each axis."""
        dz, dy, dx = self.spacing
        Z, Y, X = self.shape
        ox, oy, oz = self.origin
        return ox + dx * np.arange(X), oy + dy * np.arange(Y), oz + dz * np.arange(Z)

    @property
    def voxel_volume(self) -> float:
        """Volume of one voxel, mm^3."""
        return float(np.prod(self.spacing))


def _paint(shape: Shape, xs, ys, zs) -> np.ndarray:
    out = np.zeros((len(zs), len(ys), len(xs)), dtype=np.uint8)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")  # (Y, X)
    lo, hi = shape.bounds
    for k, z in enumerate(zs):  # one slice at a time; slices outside the box stay empty
        if lo[2] <= z <= hi[2]:
            pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
            out[k] = shape.label_of(pts).reshape(gx.shape)
    return out


def make_stack(shape, *, spacing=(4.0, 1.0, 1.0), origin=None, margin: int = 1, size=None):
    """Sample a shape on a voxel grid: a label stack and where it sits.

    A voxel carries a part's label iff its **centre** lies strictly inside that part (point
    sampling, no partial-volume averaging), so ``count * dz * dy * dx`` estimates the volume
    to first order in the spacing.

    Parameters
    ----------
    shape : Shape or str
        A shape, or a name from :data:`SHAPES` (default parameters).
    spacing : (dz, dy, dx) float, mm
        Distance between slice centres, rows and columns.
    origin : (x, y, z) float, mm, optional
        Centre of voxel ``(0, 0, 0)``.  By default the grid points are integer multiples of
        the spacing (so physical 0 is a voxel centre) and the stack is cropped to the
        occupied voxels plus ``margin`` empty layers on each of its six sides.  When given,
        voxel ``(0, 0, 0)`` sits exactly there and the stack extends to ``margin`` empty
        layers past the last occupied voxel along each axis (the low sides are whatever the
        origin makes them: an origin inside the shape's box cuts it at the border).
    margin : int
        Empty layers kept beyond the occupied voxels (default 1, so every slice mask
        closes).  ``0`` makes the shape touch all six faces of the grid (with the default
        origin); a negative value cuts that many occupied layers off each side.
    size : (Z, Y, X) int, optional
        Grid size, with ``origin`` only: the grid is exactly this, whatever it holds.

    Returns
    -------
    labels : (Z, Y, X) uint8
        0 outside; the shape's label(s) inside.
    geometry : StackGeometry
        ``spacing``, ``origin`` and ``shape`` of the stack.

    Raises
    ------
    SpacingError
        If ``spacing`` is not three positive numbers.
    VolumeError
        If no voxel centre falls inside the shape.

    Examples
    --------
    >>> labels, geo = make_stack("sphere", spacing=(4.0, 1.0, 1.0))
    >>> labels.shape, geo.origin
    ((11, 41, 41), (-20.0, -20.0, -20.0))
    """
    shape = _as_shape(shape)
    sp = _spacing3(spacing)
    d = np.array(sp[::-1])  # (dx, dy, dz)
    m = _int_margin(margin)
    if size is not None and origin is None:
        raise SliceReconError("size is only taken together with origin")
    if origin is None:
        labels, org = _stack_on_lattice(shape, d, m)
    else:
        labels, org = _stack_from_origin(shape, origin, size, d, m)
    return labels, StackGeometry(spacing=sp, origin=org, shape=tuple(int(v) for v in labels.shape))


def _as_shape(shape) -> Shape:
    """``shape`` itself, or the named shape of :data:`SHAPES` with default parameters."""
    if isinstance(shape, str):
        shape = make_shape(shape)
    if not isinstance(shape, Shape):
        raise SliceReconError(f"shape must be a Shape or one of {', '.join(SHAPES)}; got {type(shape).__name__}")
    return shape


def _int_margin(margin) -> int:
    """``margin`` as an ``int``; it must be a whole number (negative allowed)."""
    m = int(margin)
    if m != margin:
        raise SliceReconError(f"margin must be an integer; got {margin!r}")
    return m


def _paint_grid(shape: Shape, org, d: np.ndarray, n) -> np.ndarray:
    """Paint ``shape`` at the centres ``org + d * arange(n)`` along each of ``x, y, z``.

    Parameters
    ----------
    shape : Shape
    org : (3,) float
        Centre of voxel ``(0, 0, 0)``, ``(x, y, z)`` mm.
    d : (3,) float
        Spacing ``(dx, dy, dz)`` mm.
    n : (3,) int
        Voxels along ``(x, y, z)``.

    Returns
    -------
    (Z, Y, X) uint8
        The shape's labels at the voxel centres (:func:`_paint`).
    """
    return _paint(shape, *[org[a] + d[a] * np.arange(n[a]) for a in range(3)])


def _stack_on_lattice(shape: Shape, d: np.ndarray, m: int) -> tuple[np.ndarray, tuple]:
    """The default stack: centres at integer multiples of ``d``, cropped to ``m`` layers.

    Parameters
    ----------
    shape : Shape
    d : (3,) float
        Spacing ``(dx, dy, dz)`` mm.
    m : int
        Empty layers kept beyond the occupied voxels on each of the six sides (negative:
        occupied layers cut off).

    Returns
    -------
    labels : (Z, Y, X) uint8, C-contiguous
    origin : (x, y, z) float tuple, mm
        An exact multiple of the spacing.

    Raises
    ------
    VolumeError
        If no voxel centre falls inside the shape, or ``m`` cuts every voxel away.
    """
    lo, hi = shape.bounds
    pad = max(m, 1)
    i0 = np.floor(lo / d).astype(int) - pad
    i1 = np.ceil(hi / d).astype(int) + pad
    axes = [d[a] * np.arange(i0[a], i1[a] + 1) for a in range(3)]
    grid = _paint(shape, *axes)
    sl = _crop_slices(_occupied(grid, shape), m, shape)
    # from integer indices, so the origin is an exact multiple of the spacing
    org = tuple(float(d[a] * (i0[a] + sl[2 - a].start)) for a in range(3))
    # paint again at exactly the centres a reader computes, origin + i * spacing: the
    # first grid's d * (i0 + i) can differ from them in the last bit, which flips
    # voxels whose centre lies on the surface (e.g. a 3-4-5 triangle on a circle)
    n = [sl[2 - a].stop - sl[2 - a].start for a in range(3)]
    return np.ascontiguousarray(_paint_grid(shape, org, d, n)), org


def _crop_slices(occ, m: int, shape: Shape) -> list[slice]:
    """``(z, y, x)`` slices of the occupied index ranges ``occ`` widened by ``m`` on each side.

    Raises
    ------
    VolumeError
        If a negative ``m`` leaves nothing along an axis.
    """
    sl = []
    for a0, a1 in occ:
        s0, s1 = a0 - m, a1 + m + 1
        if s0 >= s1:
            raise VolumeError(f"margin {m} cuts away every voxel of shape {shape.name!r}")
        sl.append(slice(s0, s1))
    return sl


def _stack_from_origin(shape: Shape, origin, size, d: np.ndarray,
                       m: int) -> tuple[np.ndarray, tuple]:
    """A stack whose voxel ``(0, 0, 0)`` is at ``origin``: exactly ``size``, or cropped past the shape.

    Parameters
    ----------
    shape : Shape
    origin : (x, y, z) float, mm
        As given to :func:`make_stack`; validated here.
    size : (Z, Y, X) int or None
        As given to :func:`make_stack`; validated here.  None: the grid runs past the
        shape's box and is cut to ``m`` layers past the last occupied voxel along each axis.
    d : (3,) float
        Spacing ``(dx, dy, dz)`` mm.
    m : int
        Empty layers kept past the last occupied voxel.

    Returns
    -------
    labels : (Z, Y, X) uint8
    origin : (x, y, z) float tuple, mm

    Raises
    ------
    SliceReconError
        If ``origin`` or ``size`` is malformed.
    VolumeError
        If ``size`` is None and no voxel centre falls inside the shape.
    """
    o = _vec3(origin, "origin")
    if size is not None:
        n = _grid_size(size)
    else:
        n = np.maximum(np.ceil((shape.bounds[1] - o) / d).astype(int) + max(m, 1) + 1, 1)
    labels = _paint_grid(shape, o, d, n)
    if size is None:
        occ = _occupied(labels, shape)
        labels = np.ascontiguousarray(labels[: occ[0][1] + m + 1, : occ[1][1] + m + 1, : occ[2][1] + m + 1])
    return labels, tuple(float(v) for v in o)


def _grid_size(size) -> np.ndarray:
    """``size`` ``(Z, Y, X)`` as voxel counts ``(X, Y, Z)``; whole positive numbers only."""
    sz = np.asarray(size)
    if sz.shape != (3,) or np.any(sz < 1) or np.any(sz != np.round(sz)):
        raise SliceReconError(f"size must be (Z, Y, X) positive integers; got {size!r}")
    return sz[::-1].astype(int)  # (X, Y, Z)


def _occupied(grid, shape):
    nz = [np.flatnonzero(grid.any(axis=tuple(b for b in range(3) if b != a))) for a in range(3)]
    if any(len(v) == 0 for v in nz):
        raise VolumeError(f"no voxel centre falls inside shape {shape.name!r} at this spacing and origin")
    return [(int(v[0]), int(v[-1])) for v in nz]


_SITK_SUFFIXES = (".nrrd", ".nhdr", ".nii", ".nii.gz", ".mha", ".mhd")
_TIFF_SUFFIXES = (".tif", ".tiff")


def write_stack(path, labels, spacing, origin=None, *, compress: bool = True) -> Path:
    """Write a label stack ``(Z, Y, X)`` with its spacing (and origin where the format has one).

    Parameters
    ----------
    path : str or Path
        ``.tif``/``.tiff``: multi-page ImageJ TIFF (zlib-compressed when ``compress``), with
        ``resolution = (1/dx, 1/dy)`` pixels per mm and ``spacing = dz``, unit mm, axes ZYX.
        ImageJ TIFFs carry **no origin**: a reader puts voxel ``(0, 0, 0)`` at ``(0, 0, 0)``,
        so an ``origin`` other than zero is refused for TIFF.
        ``.nrrd``, ``.nhdr``, ``.nii``, ``.nii.gz``, ``.mha``, ``.mhd``: written by SimpleITK with
        spacing ``(dx, dy, dz)``, ``origin`` and identity direction.
    labels : (Z, Y, X) integer array
    spacing : (dz, dy, dx) float, mm
    origin : (x, y, z) float, mm, optional
        Centre of voxel ``(0, 0, 0)``; default zero.
    compress : bool
        Compress where the format allows (zlib TIFF, gzip NRRD/NIfTI/MHA).

    Returns
    -------
    Path
        The file written.  It is written to a temporary name in the same folder and moved
        into place, so a failure never leaves a half-written file.
    """
    path = Path(path)
    name = path.name.lower()
    arr = np.asarray(labels)
    if arr.ndim != 3:
        raise VolumeError(f"{path.name}: labels must be (Z, Y, X); got an array with {arr.ndim} dimension(s)")
    if not np.issubdtype(arr.dtype, np.integer) and arr.dtype != bool:
        raise VolumeError(f"{path.name}: labels must be integer-valued; got dtype {arr.dtype}")
    dz, dy, dx = _spacing3(spacing)
    org = np.zeros(3) if origin is None else _vec3(origin, "origin")
    if arr.dtype == bool or (arr.min(initial=0) >= 0 and arr.max(initial=0) <= 255):
        arr = arr.astype(np.uint8)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    try:
        if name.endswith(_TIFF_SUFFIXES):
            if np.any(org != 0):
                raise InputFileError(f"{path.name}: ImageJ TIFF carries no origin; got origin {tuple(org)} "
                                     "(write NRRD or NIfTI, or move the shape so the origin is zero)")
            import tifffile

            tifffile.imwrite(tmp, arr, imagej=True, resolution=(1.0 / dx, 1.0 / dy),
                             metadata={"spacing": dz, "unit": "mm", "axes": "ZYX"},
                             compression="zlib" if compress else None)
        elif name.endswith(_SITK_SUFFIXES):
            import SimpleITK as sitk

            img = sitk.GetImageFromArray(arr)
            img.SetSpacing((dx, dy, dz))
            img.SetOrigin(tuple(float(v) for v in org))
            sitk.WriteImage(img, str(tmp), useCompression=bool(compress))
        else:
            raise InputFileError(f"{path.name}: cannot write this format; use one of "
                                 f"{', '.join(_TIFF_SUFFIXES + _SITK_SUFFIXES)}")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_slicer_segmentation(path, layers, segments, spacing, origin=None) -> Path:
    """Write a 3D Slicer segmentation (``.seg.nrrd``) as Slicer 5 writes one.

    Parameters
    ----------
    path : str or Path
        The file, ``.seg.nrrd`` by Slicer's convention.
    layers : (Z, Y, X) or (L, Z, Y, X) integer array
        One label map, or ``L`` layers of them where segments overlap (written as a 4D
        NRRD whose first axis is a ``list``: ``sizes: L X Y Z``).
    segments : sequence of dict
        In ``SegmentN_`` order, each with ``"name"``, ``"value"`` (its voxel value),
        and optionally ``"layer"`` (default 0), ``"color"`` (three floats 0-1) and
        ``"id"`` (default the name).
    spacing : (dz, dy, dx) float, mm
    origin : (x, y, z) float, mm, optional
        Centre of voxel ``(0, 0, 0)`` in LPS; default zero.

    Returns
    -------
    Path
        The file, written atomically (gzip-encoded voxels, LPS ``space``, identity
        directions); each segment's ``SegmentN_Extent`` is that of its voxels.

    Raises
    ------
    VolumeError
        Layers that are not 3D or 4D integer arrays of values 0-255.
    """
    import gzip

    from ..io.meshes import atomic_path

    path = Path(path)
    arr = np.asarray(layers)
    if arr.ndim == 3:
        arr = arr[None]
    if arr.ndim != 4 or not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0 \
            or arr.max() > 255:
        raise VolumeError(f"{path.name}: layers must be (Z, Y, X) or (L, Z, Y, X) integers "
                          f"0-255; got shape {arr.shape}, dtype {arr.dtype}")
    n, nz, ny, nx = arr.shape
    dz, dy, dx = _spacing3(spacing)
    org = np.zeros(3) if origin is None else _vec3(origin, "origin")
    g = "{:.17g}".format
    directions = f"({g(dx)},0,0) (0,{g(dy)},0) (0,0,{g(dz)})"
    head = ["NRRD0004", "# Complete NRRD file format specification at:",
            "# http://teem.sourceforge.net/nrrd/format.html", "type: unsigned char"]
    if n > 1:
        head += ["dimension: 4", "space: left-posterior-superior",
                 f"sizes: {n} {nx} {ny} {nz}", f"space directions: none {directions}",
                 "kinds: list domain domain domain"]
    else:
        head += ["dimension: 3", "space: left-posterior-superior", f"sizes: {nx} {ny} {nz}",
                 f"space directions: {directions}", "kinds: domain domain domain"]
    head += ["encoding: gzip", f"space origin: ({g(org[0])},{g(org[1])},{g(org[2])})"]
    for i, seg in enumerate(segments):
        layer, value = int(seg.get("layer", 0)), int(seg["value"])
        where = np.argwhere(arr[layer] == value)  # (k, j, i) of its voxels
        if len(where):
            lo, hi = where.min(0), where.max(0)
            extent = f"{lo[2]} {hi[2]} {lo[1]} {hi[1]} {lo[0]} {hi[0]}"
        else:
            extent = "0 -1 0 -1 0 -1"
        fields = {"Color": " ".join(f"{c:.6g}" for c in seg.get("color", (0.5, 0.5, 0.5))),
                  "ColorAutoGenerated": "0", "Extent": extent,
                  "ID": seg.get("id", seg["name"]), "LabelValue": str(value),
                  "Layer": str(layer), "Name": seg["name"], "NameAutoGenerated": "0",
                  "Tags": "Segmentation.Status:inprogress|"}
        head += [f"Segment{i}_{k}:={v}" for k, v in fields.items()]
    head += ["Segmentation_ContainedRepresentationNames:=Binary labelmap|",
             "Segmentation_MasterRepresentation:=Binary labelmap",
             "Segmentation_ReferenceImageExtentOffset:=0 0 0"]
    # NRRD's fastest axis first: (list,) x, y, z, i.e. a C-order (Z, Y, X, L) array
    data = np.ascontiguousarray(np.moveaxis(arr, 0, -1).astype(np.uint8))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(head) + "\n\n").encode("utf-8"))
            fh.write(gzip.compress(data.tobytes(), mtime=0))
    return path
