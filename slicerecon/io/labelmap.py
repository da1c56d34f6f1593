"""The :class:`Volume`: a label map with its geometry, and the rules every reader obeys.

A volume is a label map ``(Z, Y, X)`` (0 is background, a binary mask is label 1) with its
geometry: spacing ``(dz, dy, dx)`` in mm, origin ``(x, y, z)`` in mm and a ``(3, 3)``
direction matrix, as SimpleITK reports them (see ``docs/conventions.md``).  Every reader
(:func:`slicerecon.io.volume.read_volume` for TIFF, PNG folders, NIfTI, NRRD, MetaImage and
``.npy``; :func:`slicerecon.io.seg.read_dicom_seg` for DICOM SEG) hands its array to the same
validation, so a volume from any file or from :meth:`Volume.from_array` obeys the same rules:

* the labels are 3D (a 2D image is an error: one slice cannot be lofted);
* they hold at least one non-zero voxel, no NaN or infinity, and whole numbers ``>= 0``
  (floats with whole values are cast to the smallest unsigned integer type, bool becomes
  label 1);
* a ``uint8`` array whose only values are 0 and 255 (the usual PNG/TIFF mask convention) is
  a binary mask and becomes label 1; every other label map keeps its labels;
* colour (RGB, RGBA) and multichannel images are errors.

A volume may carry more than one label map, as *layers*, where its segments overlap (a
multi-layer 3D Slicer ``.seg.nrrd``): ``labels`` is the first layer and ``layers`` the
others, each ``(Z, Y, X)``, no label in two layers; :meth:`Volume.mask`,
:meth:`Volume.labels_present` and :meth:`Volume.voxel_counts` look at them all.

Errors are :class:`~slicerecon.errors.VolumeError` (content) and
:class:`~slicerecon.errors.SpacingError` (spacing); each message is one line that starts
with the file name.  This module imports no reader: the readers import it.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path

import numpy as np

from ..errors import LabelError, SpacingError, VolumeError
from ..tolerances import DIRECTION_ORTHO

__all__ = ["Volume", "SpacingWarning", "validate_spacing", "SPACES"]

#: Names of the physical frames a volume can declare (``Volume.space``).  ``"LPS"``: +x
#: towards the patient's left, +y posterior, +z superior, the frame ITK and DICOM give
#: every NIfTI, NRRD, MetaImage and DICOM image; ``"RAS"``: x and y the other way.  A
#: volume with no stated frame (a TIFF, PNG slices, ``.npy``) has ``space`` None.
SPACES = ("LPS", "RAS")

#: The end of a message about a missing or bad spacing: how to give one.
_SPACING_HINT = "set it with --spacing DZ DY DX (or read_volume(..., spacing=(dz, dy, dx)))"


class SpacingWarning(UserWarning):
    """The voxel spacing was not in the file and had to be assumed."""


# --------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------


def _display_name(path) -> str:
    """Name used at the start of messages: the basename of ``path``, or ``labels``."""
    if path is None:
        return "labels"
    name = Path(os.fspath(path)).name
    return name or os.fspath(path)


def validate_spacing(spacing, *, name: str = "spacing") -> tuple[float, float, float]:
    """Check a voxel spacing and return it as a tuple of three floats.

    Parameters
    ----------
    spacing : (3,) array_like of float
        ``(dz, dy, dx)`` in mm: distance between slice centres, rows and columns.
    name : str
        How the value is called in the error message (``"--spacing"`` in the CLI).

    Returns
    -------
    tuple of 3 float
        ``(dz, dy, dx)`` in mm.

    Raises
    ------
    SpacingError
        If ``spacing`` is not 3 numbers, or any of them is zero, negative or not finite.

    Examples
    --------
    >>> validate_spacing([6.5, 0.78, 0.78])
    (6.5, 0.78, 0.78)
    """
    want = f"{name} must be 3 numbers (dz, dy, dx) in mm, each > 0"
    if isinstance(spacing, (str, bytes)):
        raise SpacingError(f"{want}; got the string {spacing!r}")
    try:
        arr = np.asarray(spacing, dtype=float)
    except (TypeError, ValueError):
        raise SpacingError(f"{want}; got {spacing!r}") from None
    if arr.ndim != 1 or arr.shape[0] != 3:
        count = arr.size if arr.ndim <= 1 else f"an array of shape {arr.shape}"
        raise SpacingError(f"{want}; got {count} value(s): {spacing!r}")
    if not np.all(np.isfinite(arr)):
        raise SpacingError(f"{want}; got a NaN or infinite value: {tuple(arr.tolist())}")
    if np.any(arr <= 0):
        raise SpacingError(f"{want}; got {tuple(arr.tolist())}")
    return tuple(float(v) for v in arr)


def _validate_origin(origin, name: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(origin, dtype=float)
    except (TypeError, ValueError):
        raise VolumeError(f"{name}: origin must be 3 numbers (x, y, z) in mm; got {origin!r}") from None
    if arr.shape != (3,):
        raise VolumeError(f"{name}: origin must be 3 numbers (x, y, z) in mm; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise VolumeError(f"{name}: origin holds NaN or infinite values: {tuple(arr.tolist())}")
    return tuple(float(v) for v in arr)


def _validate_direction(direction, name: str) -> np.ndarray:
    if direction is None:
        arr = np.eye(3)
    else:
        try:
            arr = np.array(direction, dtype=float)
        except (TypeError, ValueError):
            raise VolumeError(f"{name}: direction must be a (3, 3) float matrix; got {direction!r}") from None
        if arr.shape == (9,):
            arr = arr.reshape(3, 3)
        if arr.shape != (3, 3):
            raise VolumeError(f"{name}: direction must be a (3, 3) float matrix; got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise VolumeError(f"{name}: direction holds NaN or infinite values")
        err = float(np.abs(arr.T @ arr - np.eye(3)).max())
        if err > DIRECTION_ORTHO:
            raise VolumeError(
                f"{name}: direction must be orthonormal (a rotation, possibly with a flip); "
                f"|D^T D - I| is {err:.3g}"
            )
        # snap to the nearest orthonormal matrix (headers store it in single precision),
        # so that frame = D^T physical inverts physical = D frame exactly
        if err > 0:
            u, _, vt = np.linalg.svd(arr)
            arr = u @ vt
    arr = np.ascontiguousarray(arr)
    arr.flags.writeable = False
    return arr


def _squeeze_extra_axes(arr: np.ndarray) -> np.ndarray:
    """Drop leading and trailing axes of length 1 beyond the third."""
    while arr.ndim > 3 and arr.shape[0] == 1:
        arr = arr[0]
    while arr.ndim > 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    return arr


def _validate_labels(labels, name: str) -> tuple[np.ndarray, bool]:
    """Validate a label array; return it as a read-only integer array.

    The second value tells whether the ``{0, 255}`` rule turned 255 into label 1.
    """
    arr = np.asarray(labels)
    if arr.dtype == object or arr.dtype.kind in "USVMmc":
        raise VolumeError(f"{name}: labels must be numbers; got an array of dtype {arr.dtype}")
    arr = _squeeze_extra_axes(arr)
    if arr.ndim == 2:
        raise VolumeError(
            f"{name}: a single 2D image of shape {arr.shape}; "
            "slicerecon needs a stack of slices (Z, Y, X)"
        )
    if arr.ndim == 4 and arr.shape[-1] in (3, 4):
        raise VolumeError(
            f"{name}: colour (RGB/RGBA) slices of shape {arr.shape}; "
            "slicerecon needs one label per voxel (Z, Y, X)"
        )
    if arr.ndim != 3:
        raise VolumeError(
            f"{name}: a {arr.ndim}D array of shape {arr.shape}; "
            "slicerecon needs a stack of slices (Z, Y, X)"
        )
    if arr.size == 0:
        raise VolumeError(f"{name}: the stack is empty, shape {arr.shape}")
    binary255 = False
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    elif arr.dtype.kind == "f":
        finite = np.isfinite(arr)
        if not finite.all():
            bad = int(arr.size - np.count_nonzero(finite))
            raise VolumeError(f"{name}: {bad} voxel(s) hold NaN or infinite values; labels must be whole numbers >= 0")
        frac = arr != np.round(arr)
        if frac.any():
            bad = int(np.count_nonzero(frac))
            example = float(arr[frac].flat[0])
            raise VolumeError(
                f"{name}: {bad} voxel(s) hold fractional values (e.g. {example:g}); "
                "labels must be whole numbers >= 0"
            )
    lo = arr.min()
    if lo < 0:
        bad = int(np.count_nonzero(arr < 0))
        raise VolumeError(f"{name}: {bad} voxel(s) hold negative labels (min {lo:g}); labels must be >= 0")
    hi = arr.max()
    if hi == 0:
        raise VolumeError(f"{name}: no foreground: every voxel is 0 (background)")
    if arr.dtype.kind == "f":
        if hi >= 2.0**63:
            raise VolumeError(f"{name}: label {hi:g} is too large for an integer label map")
        arr = arr.astype(np.min_scalar_type(int(hi)))
    elif arr.dtype == np.uint8 and hi == 255 and not np.any((arr != 0) & (arr != 255)):
        arr = (arr == 255).view(np.uint8)
        binary255 = True
    arr = np.ascontiguousarray(arr)
    if arr.flags.writeable:
        arr = arr.view()
        arr.flags.writeable = False
    return arr, binary255


def _validate_space(space, name: str):
    if space is None:
        return None
    if space not in SPACES:
        raise VolumeError(f"{name}: space must be one of {', '.join(SPACES)} or None; "
                          f"got {space!r}")
    return str(space)


def _validate_colors(colors, name: str) -> dict:
    """``{label: (r, g, b)}`` with integers 0-255."""
    out = {}
    for key, value in dict(colors or {}).items():
        try:
            ikey = int(key)
            rgb = np.asarray(value)
            ok = rgb.shape == (3,) and np.issubdtype(rgb.dtype, np.integer) \
                and rgb.min() >= 0 and rgb.max() <= 255
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise VolumeError(f"{name}: label_colors must map integer labels to 3 integers "
                              f"0-255; got {key!r}: {value!r}")
        out[ikey] = tuple(int(v) for v in rgb)
    return out


def _validate_layers(layers, first: np.ndarray, name: str) -> tuple:
    """The layers after the first, validated as ``labels`` are; no label in two layers."""
    if not layers:
        return ()
    out = []
    seen = {int(v): 0 for v in _label_counts(first)[0]}
    for k, layer in enumerate(layers or (), start=1):
        arr, _ = _validate_labels(layer, f"{name}: layer {k}")
        if arr.shape != first.shape:
            raise VolumeError(f"{name}: layer {k} has shape {arr.shape}, the first layer "
                              f"{first.shape}; every layer must be the same size")
        for v in _label_counts(arr)[0]:
            if int(v) in seen:
                raise VolumeError(f"{name}: label {int(v)} is in layers {seen[int(v)]} and "
                                  f"{k}; a label lies in one layer")
            seen[int(v)] = k
        out.append(arr)
    return tuple(out)


def _label_counts(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Non-zero labels, sorted, and how many voxels hold each."""
    hi = int(labels.max())
    if hi <= 1 << 16:
        # one bincount per slice: fast, and never a full-volume int64 copy
        counts = np.zeros(hi + 1, dtype=np.int64)
        for plane in labels:
            counts += np.bincount(plane.ravel(), minlength=hi + 1)
        values = np.flatnonzero(counts)
        values = values[values > 0]
        return values.astype(np.int64), counts[values]
    values, counts = np.unique(labels, return_counts=True)
    keep = values > 0
    return values[keep].astype(np.int64), counts[keep].astype(np.int64)


# --------------------------------------------------------------------------------------
# the volume
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Volume:
    """A label map with its geometry, in the frame of the file it came from.

    Attributes
    ----------
    labels : (Z, Y, X) integer ndarray, read-only
        0 is background; a binary mask is label 1.
    spacing : tuple of 3 float
        ``(dz, dy, dx)`` in mm: distance between slice centres, rows and columns.
    origin : tuple of 3 float
        ``(x, y, z)`` in mm: physical position of the centre of voxel ``(0, 0, 0)``, as
        SimpleITK's ``GetOrigin``.
    direction : (3, 3) float ndarray, read-only
        Column ``c`` is the physical direction of index axis ``c`` in ``(i, j, k)`` =
        (column, row, slice) order, as ``np.reshape(img.GetDirection(), (3, 3))``.
        Orthonormal: a direction within ``tolerances.DIRECTION_ORTHO`` of orthonormal (a
        NIfTI header's single-precision rotation) is replaced by the nearest orthonormal
        matrix, so :meth:`to_physical` and :meth:`to_frame` invert each other exactly.
    label_names : dict of int to str
        Names of labels where the file carries them, else empty.
    path : str or None
        The file it came from, for messages.
    space : {"LPS", "RAS"} or None
        The physical frame the file states (:data:`SPACES`): ``"LPS"`` for every NIfTI,
        NRRD, MetaImage and DICOM image (ITK's and DICOM's patient frame); None for a
        TIFF, PNG slices or ``.npy``, which have no patient frame (their ``x, y, z`` are
        the image's columns, rows and slices in mm).
    label_colors : dict of int to (r, g, b)
        Colours (integers 0-255) of labels where the file carries them (a 3D Slicer
        segmentation's segment colours), else empty.
    layers : tuple of (Z, Y, X) integer ndarray
        Further label maps where segments overlap (see the module docstring); empty for an
        ordinary label map.
    assumed : tuple of str
        What the reader had to assume, one note each (``"no voxel spacing in a .npy file;
        assumed 1 mm voxels"``); empty when the file said everything.  The reader warns of
        each once; :func:`slicerecon.reconstruct.reconstruct` copies them into the mesh's
        ``info["assumed"]``, where a quiet run still has them.

    Notes
    -----
    Voxel ``(k, j, i)`` sits at ``origin + direction @ (i*dx, j*dy, k*dz)`` in physical mm
    and at ``frame_origin + (i*dx, j*dy, k*dz)`` in the image-aligned frame
    ``frame = direction.T @ physical`` in which all slicerecon geometry is computed.

    Construction validates and normalises the labels (see the module docstring), the
    spacing, the origin and the direction; build one with :meth:`from_array` or
    :func:`~slicerecon.io.volume.read_volume`.

    Examples
    --------
    >>> import numpy as np
    >>> vol = Volume.from_array(np.pad(np.ones((2, 3, 3), bool), 1), spacing=(5, 1, 1))
    >>> vol.shape, vol.labels_present().tolist(), vol.voxel_counts()
    ((4, 5, 5), [1], {1: 18})
    """

    labels: np.ndarray
    spacing: tuple = (1.0, 1.0, 1.0)
    origin: tuple = (0.0, 0.0, 0.0)
    direction: np.ndarray = None
    label_names: dict = dataclasses.field(default_factory=dict)
    path: str | None = None
    space: str | None = None
    label_colors: dict = dataclasses.field(default_factory=dict)
    layers: tuple = ()
    assumed: tuple = ()

    def __post_init__(self):
        name = _display_name(self.path)
        labels, binary255 = _validate_labels(self.labels, name)
        try:
            spacing = validate_spacing(self.spacing, name=f"{name}: spacing")
        except SpacingError as exc:
            raise SpacingError(f"{exc}; {_SPACING_HINT}") from None
        origin = _validate_origin(self.origin, name)
        direction = _validate_direction(self.direction, name)
        names = {}
        for key, value in dict(self.label_names or {}).items():
            try:
                ikey = int(key)
            except (TypeError, ValueError):
                raise VolumeError(f"{name}: label_names keys must be integer labels; got {key!r}") from None
            if binary255 and ikey == 255:
                ikey = 1
            names[ikey] = str(value)
        path = None if self.path is None else os.fspath(self.path)
        space = _validate_space(self.space, name)
        colors = _validate_colors(self.label_colors, name)
        layers = _validate_layers(self.layers, labels, name)
        for field, value in (
            ("labels", labels),
            ("spacing", spacing),
            ("origin", origin),
            ("direction", direction),
            ("label_names", names),
            ("path", path),
            ("space", space),
            ("label_colors", colors),
            ("layers", layers),
            ("assumed", tuple(str(note) for note in (self.assumed or ()))),
        ):
            object.__setattr__(self, field, value)

    @classmethod
    def from_array(
        cls,
        labels,
        *,
        spacing=(1.0, 1.0, 1.0),
        origin=(0.0, 0.0, 0.0),
        direction=None,
        label_names=None,
        path=None,
        space=None,
        label_colors=None,
        layers=(),
        assumed=(),
    ) -> "Volume":
        """Build a volume from an array, validated as the file readers do.

        Parameters
        ----------
        labels : (Z, Y, X) array_like of int, bool or whole-valued float
            The label map; see the module docstring for the rules.
        spacing : (3,) float
            ``(dz, dy, dx)`` in mm.
        origin : (3,) float
            ``(x, y, z)`` in mm of the centre of voxel ``(0, 0, 0)``.
        direction : (3, 3) float, optional
            Orthonormal; column ``c`` is index axis ``c`` in ``(i, j, k)`` order. Identity
            by default.
        label_names : dict of int to str, optional
        path : str, optional
            Where the array came from, used in messages.
        space : {"LPS", "RAS"}, optional
            The physical frame of ``origin`` and ``direction``, where it is known.
        label_colors : dict of int to (r, g, b), optional
            Colours, integers 0-255.
        layers : sequence of (Z, Y, X) array_like, optional
            Further label maps, for segments that overlap those of ``labels``.
        assumed : sequence of str, optional
            What the reader assumed (see the class's attributes).

        Raises
        ------
        VolumeError, SpacingError
            For labels, origin or direction, or spacing, that break the rules.
        """
        return cls(
            labels=labels,
            spacing=spacing,
            origin=origin,
            direction=direction,
            label_names={} if label_names is None else label_names,
            path=path,
            space=space,
            label_colors={} if label_colors is None else label_colors,
            layers=tuple(layers),
            assumed=tuple(assumed or ()),
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(Z, Y, X)``: slices, rows, columns."""
        return tuple(int(n) for n in self.labels.shape)

    @property
    def frame_origin(self) -> np.ndarray:
        """``(3,)`` float: ``direction.T @ origin``, voxel ``(0, 0, 0)`` in the frame, mm."""
        return self.direction.T @ np.asarray(self.origin)

    def to_physical(self, points) -> np.ndarray:
        """Map ``(n, 3)`` frame points ``(x, y, z)`` in mm to the file's physical frame.

        Parameters
        ----------
        points : (n, 3) array_like of float
            Points in the image-aligned frame (``frame = direction.T @ physical``).

        Returns
        -------
        (n, 3) float ndarray
            ``points @ direction.T``, physical mm.
        """
        return _as_points(points) @ self.direction.T

    def to_frame(self, points) -> np.ndarray:
        """Map ``(n, 3)`` physical points to the image-aligned frame: the inverse of
        :meth:`to_physical`, ``points @ direction``."""
        return _as_points(points) @ self.direction

    def labels_present(self) -> np.ndarray:
        """``(L,)`` int64: the non-zero labels in the volume, sorted ascending."""
        return self._counts[0].copy()

    def voxel_counts(self) -> dict[int, int]:
        """Number of voxels of each non-zero label, ``{label: count}``."""
        values, counts = self._counts
        return {int(v): int(c) for v, c in zip(values, counts)}

    def mask(self, label: int = 1) -> np.ndarray:
        """``(Z, Y, X)`` bool: where the volume holds ``label`` (in whichever layer holds it).

        Raises
        ------
        LabelError
            If ``label`` is not one of :meth:`labels_present`.
        """
        present = self._counts[0]
        if isinstance(label, (bool, np.bool_)) or not isinstance(label, (int, np.integer)) or label not in present:
            shown = ", ".join(str(v) for v in present[:20]) + (", ..." if present.size > 20 else "")
            raise LabelError(
                f"{_display_name(self.path)}: label {label!r} is not in the volume; labels present: {shown}"
            )
        for layer, (values, _) in zip((self.labels, *self.layers), self._layer_counts):
            if label in values:
                return layer == label
        raise AssertionError("unreachable: the label is present")  # pragma: no cover

    def with_spacing(self, spacing) -> "Volume":
        """A copy of the volume with ``spacing`` ``(dz, dy, dx)`` mm in place of its own.

        Raises
        ------
        SpacingError
            If ``spacing`` is not 3 finite numbers > 0.
        """
        spacing = validate_spacing(spacing)
        # a spacing given makes the reader's assumption about it void
        kept = tuple(n for n in self.assumed if "spacing" not in n)
        return dataclasses.replace(self, spacing=spacing, assumed=kept)

    @functools.cached_property
    def _layer_counts(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [_label_counts(layer) for layer in (self.labels, *self.layers)]

    @functools.cached_property
    def _counts(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.layers:
            return self._layer_counts[0]
        values = np.concatenate([v for v, _ in self._layer_counts])
        counts = np.concatenate([c for _, c in self._layer_counts])
        order = np.argsort(values, kind="stable")
        return values[order], counts[order]

    def __repr__(self) -> str:
        return (
            f"Volume(shape={self.shape}, dtype={self.labels.dtype}, spacing={self.spacing}, "
            f"origin={self.origin}, labels={len(self._counts[0])}, path={self.path!r})"
        )


def _as_points(points) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise VolumeError(f"points must be (n, 3) float; got shape {arr.shape}")
    return arr
