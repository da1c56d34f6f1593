"""Closed, oriented, nested slice contours in frame millimetres.

One slice of one label is a 2D bool mask; its boundary is a list of :class:`Contour` loops
found by marching squares on the zero-padded mask (so every loop closes, also where the
mask touches the image border), smoothed below the pixel scale, oriented (outer boundaries
counter-clockwise, holes clockwise, seen from +z), nested (depth and parent), cleaned of
specks and resampled uniformly in arc length.  :func:`stack_contours` does this for every
slice of a :class:`~slicerecon.io.volume.Volume`.

The b-morph construction (paper, section 3) works on smooth curves: the ball-map fans out at
the convex vertices of a polygon and collapses at its reflex ones, so the staircase of a
pixel boundary has to go before any correspondence is sought.  The smoothing
(:mod:`.smoothing`) removes that staircase and nothing that the pixel data resolve.

:func:`contours_from_loops` gives the same kind of contours from loops drawn in mm (the planar
contours of an RTSTRUCT, :func:`roi_contours`): the steps of orientation, order, resampling,
fallback and output are shared; cleaning, repair and nesting by cover are its own.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..errors import CurveError, SliceReconError, SpacingError, VolumeError
from ..tolerances import NUDGE_REL, REL_LENGTH, ROUND_OFF_REL, SPECK_PIXELS
from .curves import cumulative_length, curve_length, loop_at, orientation, point_in_polygon
from .curves import resample as _resample
from .fidelity import true_to_pixels
from .packed import _Packed, _signed_areas
from .smoothing import _lowpass

__all__ = ["Contour", "StackContours", "contours_from_loops", "roi_contours", "slice_contours",
           "stack_contours"]

#: Default sampling: each loop at the chord that strays this far (pixels) from a circle of
#: the loop's mean radius, and no finer or coarser than the next two (pixels).
SAMPLE_CHORD_PX = 0.02
SAMPLE_MIN_PX = 1.0
SAMPLE_MAX_PX = 2.0


@dataclasses.dataclass(frozen=True, eq=False)
class Contour:
    """One closed boundary loop of one label on one slice.

    Attributes
    ----------
    points : (n, 2) float ndarray, read-only
        ``(x, y)`` in frame mm; a loop, first point not repeated.  Counter-clockwise seen
        from +z for an outer boundary (even depth), clockwise for a hole (odd depth).
    depth : int
        Nesting depth: 0 for an outer boundary, 1 for a hole in it, 2 for an island inside
        that hole, ...; the number of loops of the same slice that enclose this one.
    parent : int
        Index, in the same slice's list, of the loop that directly encloses this one
        (depth one less); -1 for depth 0.
    area : float
        Signed area of ``points`` in mm^2 (shoelace): positive for outer boundaries,
        negative for holes.
    smooth : (m, 2) float ndarray, read-only, or None
        The loop's smoothed twin where it differs from ``points``.  A smoothed contour is
        held true to its pixels (:mod:`.fidelity`): where the smoothing would put a pixel
        centre on the wrong side, vertices slid along the pixel edges are spliced in.
        ``smooth`` is the smoothed curve resampled without them; the b-morph finds its
        correspondence on it (:attr:`guide`), and its slabs bend from it to ``points``
        towards each slice.  None where the two are the same.
    smooth_at : (n,) float ndarray, read-only, or None
        Where along ``smooth`` (mm of its arc length from its first point) each point of
        ``points`` lies; None with ``smooth``.
    """

    points: np.ndarray
    depth: int
    parent: int
    area: float
    smooth: np.ndarray | None = None
    smooth_at: np.ndarray | None = None

    @property
    def guide(self) -> np.ndarray:
        """The curve the b-morph's correspondence is found on: :attr:`smooth` if set, else
        :attr:`points`."""
        return self.points if self.smooth is None else self.smooth

    @property
    def guide_at(self) -> np.ndarray:
        """``(n,)`` where along :attr:`guide` each point lies (mm of its arc length)."""
        if self.smooth_at is not None:
            return self.smooth_at
        return cumulative_length(self.points, closed=True)[:-1]

    @property
    def guide_offsets(self) -> np.ndarray:
        """``(n, 2)`` each point less the guide where it lies along it (zeros without a
        twin): what a slab or a dome carries from the guide to the points."""
        if self.smooth is None:
            return np.zeros_like(self.points)
        return self.points - loop_at(self.smooth, cumulative_length(self.smooth), self.smooth_at)

    @property
    def is_hole(self) -> bool:
        """Whether the loop bounds a hole (odd depth: clockwise, negative area)."""
        return self.depth % 2 == 1

    def __repr__(self) -> str:
        return (f"Contour(n={len(self.points)}, depth={self.depth}, parent={self.parent}, "
                f"area={self.area:.6g})")


@dataclasses.dataclass(frozen=True, eq=False)
class StackContours:
    """The contours of one label on every slice of a volume.

    Attributes
    ----------
    label : int
        The label whose boundary this is.
    z : (Z,) float ndarray
        Frame z in mm of each slice: ``frame_origin[2] + k * dz``.
    slices : list of Z lists of Contour
        ``slices[k]`` is the output of :func:`slice_contours` for slice ``k``; an empty
        list where the label is absent.
    spacing : tuple of 3 float
        ``(dz, dy, dx)`` in mm, as the volume's.
    """

    label: int
    z: np.ndarray
    slices: list
    spacing: tuple

    def __len__(self) -> int:
        return len(self.slices)

    def __getitem__(self, k) -> list:
        return self.slices[k]

    def nonempty(self) -> np.ndarray:
        """``(m,)`` int: indices of the slices that hold at least one contour, ascending."""
        return np.array([k for k, s in enumerate(self.slices) if s], dtype=np.intp)

    @property
    def n_contours(self) -> int:
        """Total number of contours over all slices."""
        return sum(len(s) for s in self.slices)

    def __repr__(self) -> str:
        return (f"StackContours(label={self.label}, slices={len(self.slices)}, "
                f"nonempty={len(self.nonempty())}, contours={self.n_contours})")


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------


def _as_mask(mask) -> np.ndarray:
    arr = np.asarray(mask)
    if arr.ndim != 2:
        raise VolumeError(f"mask must be a 2D (rows, cols) bool array; got {arr.ndim} dimension(s)")
    if arr.dtype == bool:
        return arr
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise VolumeError(f"mask must be a 2D bool array; got dtype {arr.dtype}")
    if not np.all((arr == 0) | (arr == 1)):
        raise VolumeError("mask must be a 2D bool array (or hold only 0 and 1); got other values")
    return arr.astype(bool)


def _two_floats(value, name: str, error, *, positive: bool) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f"{name} must be two numbers; got {value!r}") from None
    if arr.shape != (2,):
        raise error(f"{name} must be two numbers; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} must be finite; got {tuple(arr.tolist())}")
    if positive and not np.all(arr > 0):
        raise error(f"{name} must be > 0; got {tuple(arr.tolist())}")
    return float(arr[0]), float(arr[1])


def _positive_or_none(value, name: str, error, *, allow_zero: bool):
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number; got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise error(f"{name} must be a finite number {bound}; got {value!r}")
    return v


def _slice_options(mask, spacing, offset, min_area, sample_spacing):
    """The arguments of :func:`slice_contours`, checked, with their defaults filled in.

    Returns
    -------
    mask : (rows, cols) bool ndarray
    frame : tuple of 4 float
        ``(dx, dy, x0, y0)`` mm: pixel size and centre of pixel ``(0, 0)``, as
        :func:`_to_mm` takes them.
    min_area : float
        In mm^2; default ``SPECK_PIXELS * dx * dy``.
    sample_spacing : float or None
        In mm; None for each loop's own (:func:`_loop_spacings`).
    """
    mask = _as_mask(mask)
    dy, dx = _two_floats(spacing, "spacing", SpacingError, positive=True)
    x0, y0 = _two_floats(offset, "offset", VolumeError, positive=False)
    min_area = _positive_or_none(min_area, "min_area", SliceReconError, allow_zero=True)
    sample_spacing = _positive_or_none(sample_spacing, "sample_spacing", SpacingError,
                                       allow_zero=False)
    if min_area is None:
        min_area = SPECK_PIXELS * dx * dy
    return mask, (dx, dy, x0, y0), min_area, sample_spacing


def _loop_options(sample_spacing, resolution) -> tuple[float, float]:
    """``(sample_spacing, resolution)`` of :func:`contours_from_loops`, checked (both finite
    and > 0, mm); ``resolution`` defaults to ``sample_spacing``."""
    sample_spacing = _positive_or_none(sample_spacing, "sample_spacing", SpacingError,
                                       allow_zero=False)
    if sample_spacing is None:
        raise SpacingError("sample_spacing must be a finite number > 0; got None")
    resolution = _positive_or_none(resolution, "resolution", SpacingError, allow_zero=False)
    if resolution is None:
        resolution = sample_spacing
    return sample_spacing, resolution


def _checked_loop(loop, i: int) -> np.ndarray | None:
    """Loop ``i`` of :func:`contours_from_loops` as an ``(n, 2)`` float array of finite
    numbers; None when it is empty.  Raises :class:`CurveError` naming ``loops[i]``."""
    try:
        arr = np.asarray(loop, dtype=np.float64)
    except (TypeError, ValueError):
        raise CurveError(f"loops[{i}] must be (n, 2) float; "
                         f"got {type(loop).__name__}") from None
    if arr.size == 0:
        return None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise CurveError(f"loops[{i}] must be (n, 2) float; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CurveError(f"loops[{i}] holds NaN or infinite values")
    return arr


# --------------------------------------------------------------------------------------
# the steps of slice_contours: marching squares, specks, nesting, crossings, sampling, mm
# (the smoothing is in .smoothing)
# --------------------------------------------------------------------------------------


def _raw_loops(mask: np.ndarray) -> list[np.ndarray]:
    """Marching-squares loops of a bool mask in pixel ``(x, y) = (col, row)``, unpadded."""
    from skimage.measure import find_contours

    padded = np.pad(mask, 1).astype(np.float64)
    loops = []
    for c in find_contours(padded, 0.5):
        # (row, col) -> (x, y) = (col, row), undo the one-pixel pad, drop the closing point
        loops.append(np.ascontiguousarray(c[:-1, ::-1] - 1.0))
    return loops


def _drop_specks(loops: list[np.ndarray], area: np.ndarray,
                 min_area: float) -> tuple[list[np.ndarray], np.ndarray]:
    """The loops whose polygon encloses at least ``min_area``, and their signed ``area``.

    Parameters
    ----------
    loops : list of L (n, 2) float ndarray
    area : (L,) float ndarray
        Signed area of each loop, in the unit of ``min_area``.
    min_area : float

    Returns
    -------
    loops : list of K (n, 2) float ndarray
    area : (K,) float ndarray
    """
    keep = np.abs(area) >= min_area
    return [l for l, k in zip(loops, keep) if k], area[keep]


def _reverse(loop: np.ndarray) -> np.ndarray:
    """The same loop traversed the other way, starting at the same point."""
    return np.concatenate([loop[:1], loop[:0:-1]])


def _nesting(loops: list[np.ndarray], abs_area: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth and direct parent of each loop, from point-in-polygon of one vertex.

    Loops from marching squares never touch, so any vertex of a loop is strictly inside or
    strictly outside any other loop, and a loop can only enclose loops of smaller area.
    """
    n = len(loops)
    inside = np.zeros((n, n), dtype=bool)  # inside[i, j]: loop i lies inside loop j
    if n > 1:
        lo = np.array([l.min(axis=0) for l in loops])
        hi = np.array([l.max(axis=0) for l in loops])
        first = np.array([l[0] for l in loops])
        for j in range(n):
            cand = ((abs_area < abs_area[j]) & np.all(lo > lo[j], axis=1)
                    & np.all(hi < hi[j], axis=1))
            idx = np.flatnonzero(cand)
            if idx.size:
                inside[idx, j] = point_in_polygon(first[idx], loops[j])
    depth = inside.sum(axis=1)
    direct = inside & (depth[None, :] == depth[:, None] - 1)
    parent = np.where(direct.any(axis=1), direct.argmax(axis=1), -1)
    return depth, parent


def _crossing_loops(loops: list[np.ndarray]) -> np.ndarray:
    """``(n,)`` bool: loops that touch or cross themselves or another loop of the list.

    Segment pairs near enough to meet are found with a KD-tree on segment midpoints, then
    tested with orientation predicates (touching counts as crossing), all vectorised.
    """
    from scipy.spatial import cKDTree

    n_loops = len(loops)
    bad = np.zeros(n_loops, dtype=bool)
    if n_loops == 0:
        return bad
    pk = _Packed(loops)
    pts, nxt, owner = pk.pts, pk.nxt, pk.owner
    a, b = pts, pts[nxt]
    e = b - a
    seg_len = np.linalg.norm(e, axis=1)

    # consecutive segments that fold back on each other (a spike) touch along a piece
    e_next = e[nxt]
    cross_adj = e[:, 0] * e_next[:, 1] - e[:, 1] * e_next[:, 0]
    dot_adj = np.einsum("ij,ij->i", e, e_next)
    spike = (np.abs(cross_adj) <= NUDGE_REL * seg_len * seg_len[nxt]) & (dot_adj < 0)
    bad[owner[spike]] = True

    mid = 0.5 * (a + b)
    pairs = cKDTree(mid).query_pairs(r=float(seg_len.max()) * (1 + ROUND_OFF_REL), output_type="ndarray")
    if len(pairs) == 0:
        return bad
    i, j = pairs[:, 0], pairs[:, 1]
    adjacent = (nxt[i] == j) | (nxt[j] == i)
    i, j = i[~adjacent], j[~adjacent]

    o1 = orientation(a[i], b[i], a[j])
    o2 = orientation(a[i], b[i], b[j])
    o3 = orientation(a[j], b[j], a[i])
    o4 = orientation(a[j], b[j], b[i])
    hit = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    collinear = (o1 == 0) & (o2 == 0)
    if np.any(hit & collinear):
        # collinear pairs meet only if their projections on the line overlap
        d = e[i] / np.maximum(seg_len[i], 1e-300)[:, None]
        s0 = np.einsum("ij,ij->i", a[j] - a[i], d)
        s1 = np.einsum("ij,ij->i", b[j] - a[i], d)
        overlap = (np.maximum(s0, s1) >= 0) & (np.minimum(s0, s1) <= seg_len[i])
        hit &= ~collinear | overlap
    bad[owner[i[hit]]] = True
    bad[owner[j[hit]]] = True
    return bad


def _loop_spacings(loops: list[np.ndarray], pixel: float) -> np.ndarray:
    """Sample spacing (mm) of each loop: the chord that strays ``SAMPLE_CHORD_PX`` pixels
    from a circle of the loop's mean radius ``2 area / perimeter``, between
    ``SAMPLE_MIN_PX`` and ``SAMPLE_MAX_PX`` pixels of size ``pixel``."""
    if not loops:
        return np.zeros(0)
    perim = np.array([curve_length(l) for l in loops])
    radius = 2.0 * np.abs(_signed_areas(loops)) / np.maximum(perim, 1e-300)
    chord = np.sqrt(8.0 * radius * SAMPLE_CHORD_PX * pixel)
    return np.clip(chord, SAMPLE_MIN_PX * pixel, SAMPLE_MAX_PX * pixel)


def _sample_spacings(loops: list[np.ndarray], sample_spacing: float | None,
                     pixel: float) -> np.ndarray:
    """``(L,)`` sample spacing (mm) of each loop: ``sample_spacing``, or when None each
    loop's own (:func:`_loop_spacings` with pixels of size ``pixel``)."""
    if sample_spacing is None:
        return _loop_spacings(loops, pixel)
    return np.full(len(loops), sample_spacing)


def _to_mm(loop_px: np.ndarray, dx: float, dy: float, x0: float, y0: float) -> np.ndarray:
    """``(n, 2)`` pixel ``(x, y) = (col, row)`` to frame mm: ``(x0 + x dx, y0 + y dy)``."""
    return loop_px * np.array([dx, dy]) + np.array([x0, y0])


# --------------------------------------------------------------------------------------
# the steps both public functions take: orientation and order, resampling, fallback, output
# --------------------------------------------------------------------------------------


def _nest_and_orient(loops: list[np.ndarray], signed_area: np.ndarray,
                     nesting) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Nest the loops of one plane, orient them by depth and put them in depth-first order.

    Parameters
    ----------
    loops : list of L (n, 2) float ndarray
        Closed loops, first point not repeated, in any orientation.
    signed_area : (L,) float ndarray
        Their shoelace areas (in any unit).
    nesting : callable
        ``nesting(loops, abs_area) -> (depth, parent)``: :func:`_nesting` or
        :func:`_nesting_by_cover`.

    Returns
    -------
    loops : list of L (n, 2) float ndarray
        In :func:`_depth_first` order; even depths counter-clockwise, odd depths clockwise.
    depth, parent : (L,) int ndarray
        Of each returned loop; ``parent`` indexes the returned list, -1 at depth 0.
    """
    abs_area = np.abs(signed_area)
    depth, parent = nesting(loops, abs_area)
    loops = _oriented_by_depth(loops, signed_area, depth)
    return _in_depth_first_order(loops, depth, parent, abs_area)


def _oriented_by_depth(loops: list[np.ndarray], signed_area: np.ndarray,
                       depth: np.ndarray) -> list[np.ndarray]:
    """The loops, each reversed where its ``signed_area`` disagrees with its ``depth``: even
    depth counter-clockwise (positive area), odd depth clockwise."""
    loops = list(loops)
    want_positive = depth % 2 == 0
    for i in np.flatnonzero((signed_area > 0) != want_positive):
        loops[i] = _reverse(loops[i])
    return loops


def _depth_first(abs_area: np.ndarray, parent: np.ndarray) -> np.ndarray:
    """Order of :func:`slice_contours`: outer loops by decreasing area, each followed by its
    children (by decreasing area), recursively; ties keep the input order."""
    children: dict[int, list[int]] = {}
    for i in np.lexsort((np.arange(len(abs_area)), -abs_area)):
        children.setdefault(int(parent[i]), []).append(int(i))
    order: list[int] = []
    stack = list(reversed(children.get(-1, [])))
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children.get(i, [])))
    return np.array(order, dtype=np.intp)


def _in_depth_first_order(loops: list[np.ndarray], depth: np.ndarray, parent: np.ndarray,
                          abs_area: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """``(loops, depth, parent)`` put in :func:`_depth_first` order (siblings by decreasing
    ``abs_area``, ties in the given order), ``parent`` renumbered to the new order."""
    order = _depth_first(abs_area, parent)
    new_index = np.empty(len(loops), dtype=np.intp)
    new_index[order] = np.arange(len(order))
    loops = [loops[i] for i in order]
    depth = depth[order]
    parent = np.where(parent[order] >= 0, new_index[np.maximum(parent[order], 0)], -1)
    return loops, depth, parent


def _resampled(loops: list[np.ndarray], spacings) -> list[np.ndarray]:
    """Each loop resampled uniformly in arc length at its entry of ``spacings`` (mm)."""
    return [_resample(c, spacing=sp) for c, sp in zip(loops, spacings)]


def _untangled(first: list[np.ndarray], raw: list[np.ndarray], spacings, *,
               smoothed: bool) -> list[np.ndarray]:
    """The loops, each that touches or crosses itself or another falling back until none does.

    Parameters
    ----------
    first : list of L (n, 2) float ndarray
        The loops as asked (smoothed and/or resampled).
    raw : list of L (n, 2) float ndarray
        The same loops neither smoothed nor resampled, which do not cross.
    spacings : (L,) float or None
        Their sample spacings; None when they were not resampled.
    smoothed : bool
        Whether ``first`` was smoothed.

    Returns
    -------
    list of L (n, 2) float ndarray
        Each loop at its fallback level: 0 as in ``first``; 1 the raw loop resampled at its
        spacing (only below a smoothed and resampled loop); 2 the raw loop.  A loop goes a
        level down each round in which it still crosses.
    """
    lowest = 1 if (spacings is not None and not smoothed) else 0
    level = np.full(len(raw), lowest)
    final = list(first)
    while True:
        bad = _crossing_loops(final) & (level < 2)
        if not bad.any():
            break
        for i in np.flatnonzero(bad):
            level[i] = 1 if (level[i] == 0 and spacings is not None) else 2
            final[i] = _resample(raw[i], spacing=spacings[i]) if level[i] == 1 else raw[i]
    return final


def _as_contours(loops: list[np.ndarray], depth: np.ndarray, parent: np.ndarray,
                 twins: list | None = None) -> list[Contour]:
    """Read-only float64 :class:`Contour` of each loop, its area that of its points, with
    its smoothed twin ``(guide, at)`` from ``twins`` where it has one."""
    areas = _signed_areas(loops)
    twins = [None] * len(loops) if twins is None else twins
    out = []
    for pts, d, p, a, t in zip(loops, depth, parent, areas, twins):
        smooth, at = (None, None) if t is None else (_read_only(t[0]), _read_only(t[1]))
        out.append(Contour(points=_read_only(pts), depth=int(d), parent=int(p), area=float(a),
                           smooth=smooth, smooth_at=at))
    return out


def _read_only(a) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------


def slice_contours(mask, *, spacing=(1.0, 1.0), offset=(0.0, 0.0), smooth: bool = True,
                   min_area: float | None = None, resample: bool = True,
                   sample_spacing: float | None = None, pixel_true: bool = True) -> list[Contour]:
    """Closed, oriented, nested boundary loops of a 2D mask, in mm.

    Parameters
    ----------
    mask : (rows, cols) bool array_like
        The slice; rows run along y, columns along x.  Integer or float arrays holding only
        0 and 1 are accepted.
    spacing : (2,) float
        ``(dy, dx)`` in mm: distance between row centres and between column centres.
    offset : (2,) float
        ``(x0, y0)`` in mm: position of the centre of pixel ``(0, 0)``.
    smooth : bool
        Remove the marching-squares staircase (default); see Notes.
    min_area : float, optional
        Loops whose marching-squares polygon encloses less than this, in mm^2, are dropped
        as specks, together with every loop inside them.  Default ``2 * dx * dy`` (see
        Notes); 0 keeps every loop.
    resample : bool
        Resample each loop uniformly in arc length (default).  Without it a loop keeps the
        marching-squares vertices (``smooth=False``) or the smoothing samples.
    pixel_true : bool
        Hold the smoothed loops true to the pixels (default; :mod:`.fidelity`): every pixel
        centre of the region inside, every other outside.  False keeps the smoothing alone,
        which cuts pixel corners and one-pixel spurs (within half a pixel).
    sample_spacing : float, optional
        Target arc-length spacing of the resampled loops in mm.  The count is
        ``max(3, round(perimeter / sample_spacing))`` (:func:`slicerecon.contours.curves.resample`).
        Default: per loop, the chord that strays ``SAMPLE_CHORD_PX`` = 0.02 px from a circle
        of the loop's mean radius ``2 area / perimeter``, clipped to ``SAMPLE_MIN_PX`` = 1 to
        ``SAMPLE_MAX_PX`` = 2 pixels of size ``min(dx, dy)``: a pixel on loops of radius 6 px
        and less, two pixels from 25 px up.  The smoothed loops hold no detail finer than
        6 px, so the coarser samples cost little: on the accuracy benchmark's 33 cases the
        mean distance of the circular loft changed by +0.2 % on average (at most +5 %, the
        talus at 4 mm), its HD95 by -0.1 %, with 0.54 times the faces (0.25 on the bones)
        and 0.43 times the time; two pixels everywhere cost +2.7 % on the mean distance
        (+15 % on the Y-tube at 2 mm, whose loops have a radius of 6 px).

    Returns
    -------
    list of Contour
        In depth-first order: outer loops by decreasing area, each followed by its holes
        (by decreasing area), each hole followed by its islands, and so on.  Equal areas
        keep the order of :func:`skimage.measure.find_contours` (lexicographic smallest
        ``(row, col)``), so the order is deterministic and unchanged by cropping.  A parent
        always comes before its children.

    Raises
    ------
    VolumeError
        If ``mask`` is not 2D or holds values other than 0 and 1, or ``offset`` is not two
        finite numbers.
    SpacingError
        If ``spacing`` is not two finite numbers > 0, or ``sample_spacing`` is not > 0.
    SliceReconError
        If ``min_area`` is negative or not finite.

    Notes
    -----
    Coordinates are frame mm, ``x = x0 + col * dx``, ``y = y0 + row * dy``; loops are
    counter-clockwise seen from +z around the label (positive area) and clockwise around
    holes.  The steps:

    1. **Marching squares** (:func:`skimage.measure.find_contours` at level 0.5) on the
       mask padded with one background pixel, so every loop is closed; a loop along the
       image border runs half a pixel outside it (x = x0 - dx/2, ...).  The vertices are
       pixel-edge midpoints.  At a saddle (two pixels touching only at a corner) the
       background is taken as 8-connected and the label as 4-connected: diagonal
       neighbours are separate loops, which pass each other at 1/sqrt(2) pixel.  Loops
       never touch or cross.
    2. **Specks.**  The marching-squares polygon of a 4-connected blob of ``m`` pixels
       without holes encloses ``m - 1/2`` pixel areas (each convex corner cuts 1/8, each
       reflex corner adds 1/8, and there are four more convex than reflex corners), so
       the default ``min_area = 2 dx dy`` drops single pixels and two-pixel dominoes
       (0.5 and 1.5 pixel areas) and their like among holes (pinholes), and keeps every
       blob of three pixels or more (2.5 and up).  A loop inside a dropped loop has a
       smaller area and goes too, so depths and parents of the loops kept are unchanged.
    3. **Nesting**: a loop's depth is the number of loops that contain one of its vertices
       (point in polygon); its parent is the container one level up.
    4. **Smoothing** (``smooth=True``), in pixel units: each loop is sampled every
       ``SMOOTH_STEP_PX`` = 0.5 px of arc length and low-passed in arc length by its
       Fourier series: modes of wavelength >= ``SMOOTH_PASS_PX`` = 16 px pass with gain
       exactly 1 (so no shrinking, unlike Gaussian or Laplacian smoothing, and area and
       large features are kept), modes <= ``SMOOTH_STOP_PX`` = 8 px are removed, with a
       raised-cosine roll-off in between to avoid ringing at corners.  The mean and the
       first harmonics (the best-fit ellipse) always pass, so a small loop never
       vanishes.  No sample is moved more than ``CONTOUR_MAX_SHIFT_PX`` = 0.5 px from the
       raw sample it came from, so the result stays within half a pixel of the
       marching-squares polyline: true to the pixel data.  Nor does a sample move closer
       than ``SMOOTH_CLEARANCE_PX`` = 0.5 px to a sample it faces, of another loop or of
       its own loop's other side (a slit, a neck): two facing samples ``d`` apart move at
       most ``(d - 0.5) / 2`` each (:func:`.smoothing._clearance_reach`).  The raw loops pass at
       1/sqrt(2) px at saddles; without the clearance the smoothing brought loops of the
       frog skeleton within 0.18 px, closer than the loft's level-set pieces resolve.
       Measured on rasterised disks of radius 5, 20 and 50 px (centred off the pixel
       grid): mean and area-equivalent radii within 0.02 px of the true radius, every point within 0.17 px of the circle at
       r = 5 px, 0.24 px at r = 20 px, 0.37 px at r = 50 px; total absolute turning (1 for
       a convex loop) down from 7.2 to 1.00 at r = 20 px and from 18 to 1.03 at r = 50 px,
       where flat runs longer than the pass band stay as a faint undulation.  (A 12 px
       pass band left 0.32 px, 0.44 px and a turning of 1.30 at r = 50 px; on the accuracy
       benchmark it gave 24 of 33 pairs where 16 px gives 26, ``docs/accuracy.md``; 20 px
       rounded the twisted ellipsoid's thin ends and lost its 2 mm case.)  The price of
       the longer pass band is ringing next to sharp corners: along the sides of a square,
       0.07-0.08 px from sides of 30 px up, 0.18 px on a 20 px square.  On boundaries that
       wind at the pixel scale (dense noise) the clamp rules and the loop is only as
       smooth as half a pixel allows.
    5. **Resampling** (``resample=True``) in mm at ``sample_spacing`` (by default each
       loop's own, from its size; see above).
    6. **Safety**: if smoothing or resampling makes a loop touch or cross itself or
       another loop of the slice (not seen on noise or real label maps, but guarded
       against: loops of one slice can pass within 0.7 px at saddles), that loop falls
       back to the resampled unsmoothed polyline, and if that still crosses, to the
       marching-squares vertices themselves, which never cross.

    The area of a contour is that of its final points.  Smoothing is done in pixel units
    and everything else in mm, so anisotropic pixels (dy != dx) are handled.  The paper's
    b-morphs (section 3) need smooth curves; this is where they get them.

    Examples
    --------
    >>> m = np.zeros((8, 8), bool); m[2:6, 2:6] = True; m[3:5, 3:5] = False
    >>> cs = slice_contours(m, smooth=False, resample=False)
    >>> [(c.depth, c.parent, c.area) for c in cs]
    [(0, -1, 15.5), (1, 0, -3.5)]
    """
    mask, frame, min_area, sample_spacing = _slice_options(mask, spacing, offset, min_area,
                                                           sample_spacing)
    if mask.size == 0 or not mask.any():
        return []
    # the work on the label's bounding box alone: the same pixels give the same loops
    # bit for bit wherever they sit in the image (the pixel-true step decides by distances)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    mask = mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    dx, dy = frame[:2]
    frame = (dx, dy, frame[2] + cols[0] * dx, frame[3] + rows[0] * dy)
    raw = _raw_loops(mask)
    raw, raw_area = _drop_specks(raw, _signed_areas(raw) * (dx * dy), min_area)
    if not raw:
        return []
    raw, depth, parent = _nest_and_orient(raw, raw_area, _nesting)
    raw_mm = [_to_mm(l, *frame) for l in raw]
    smooth_px = _lowpass(raw) if smooth else None
    first = raw_mm if not smooth else [_to_mm(l, *frame) for l in smooth_px]
    spacings = _sample_spacings(first, sample_spacing, min(dx, dy)) if resample else None
    if not smooth or not pixel_true:
        first = _resampled(first, spacings) if resample else first
        return _as_contours(_untangled(first, raw_mm, spacings, smoothed=smooth), depth, parent)
    final, twins = true_to_pixels(
        raw, smooth_px, mask.shape, frame=frame,
        untangle=lambda loops, fallback: _untangled(loops, fallback, spacings, smoothed=True),
        spacings=spacings)
    return _as_contours(final, depth, parent, twins)


def stack_contours(volume, label: int, *, smooth: bool = True, min_area: float | None = None,
                   sample_spacing: float | None = None, progress: bool = False,
                   pixel_true: bool = True) -> StackContours:
    """The contours of one label on every slice of a volume.

    Parameters
    ----------
    volume : slicerecon.io.volume.Volume
        Labels ``(Z, Y, X)``, spacing ``(dz, dy, dx)`` mm, ``frame_origin`` ``(x, y, z)``.
    label : int
        The label to contour; must be present in the volume.
    smooth, min_area, sample_spacing, pixel_true
        As for :func:`slice_contours`, applied to every slice (loops are always resampled).
    progress : bool
        Show a progress bar (tqdm) over the slices.

    Returns
    -------
    StackContours
        ``slices[k]`` holds the contours of slice ``k`` at ``z[k] = frame_origin[2] + k dz``,
        in frame mm ``x = frame_origin[0] + col dx``, ``y = frame_origin[1] + row dy``.

    Raises
    ------
    LabelError
        If the volume does not hold ``label``.

    Notes
    -----
    Each slice is cropped to the label's bounding box in that slice plus one pixel before
    marching squares, and the offset moved to match; the result is the same as contouring
    the whole slice (the order of loops, their start points and the smoothing do not depend
    on the crop).

    Examples
    --------
    >>> from slicerecon.io.volume import Volume
    >>> lab = np.zeros((3, 6, 6), np.uint8); lab[1, 1:5, 1:5] = 2
    >>> sc = stack_contours(Volume.from_array(lab, spacing=(2.0, 1.0, 1.0)), 2)
    >>> len(sc), sc.nonempty().tolist(), sc.z.tolist()
    (3, [1], [0.0, 2.0, 4.0])
    """
    mask = volume.mask(label)  # raises LabelError naming the file if the label is absent
    dz, dy, dx = (float(s) for s in volume.spacing)
    fx, fy, fz = (float(v) for v in volume.frame_origin)
    n_slices = mask.shape[0]
    rows_any = mask.any(axis=2)  # (Z, Y)
    cols_any = mask.any(axis=1)  # (Z, X)
    n_rows, n_cols = mask.shape[1:]

    ks = range(n_slices)
    if progress:
        from tqdm import tqdm

        ks = tqdm(ks, desc=f"contours of label {label}", unit="slice", leave=False)
    slices = []
    for k in ks:
        r = np.flatnonzero(rows_any[k])
        if r.size == 0:
            slices.append([])
            continue
        c = np.flatnonzero(cols_any[k])
        r0, r1 = max(r[0] - 1, 0), min(r[-1] + 2, n_rows)
        c0, c1 = max(c[0] - 1, 0), min(c[-1] + 2, n_cols)
        slices.append(slice_contours(mask[k, r0:r1, c0:c1], spacing=(dy, dx),
                                     offset=(fx + c0 * dx, fy + r0 * dy), smooth=smooth,
                                     min_area=min_area, sample_spacing=sample_spacing,
                                     pixel_true=pixel_true))
    z = fz + dz * np.arange(n_slices, dtype=np.float64)
    z.setflags(write=False)
    return StackContours(label=int(label), z=z, slices=slices, spacing=(dz, dy, dx))


# --------------------------------------------------------------------------------------
# contours from given loops (planar contours of RTSTRUCT and the like)
# --------------------------------------------------------------------------------------

def _clean_loop(loop) -> np.ndarray | None:
    """``(n, 2)`` float loop without the repeated closing point and without consecutive
    duplicates; None when fewer than 3 distinct points remain or all lie on one line."""
    pts = np.asarray(loop, dtype=np.float64)
    if len(pts) == 0:
        return None
    step = np.abs(np.diff(pts, axis=0, append=pts[:1])).max(axis=1)
    scale = max(float(np.abs(pts).max()), 1.0)
    pts = pts[step > REL_LENGTH * scale]  # drops p[i] when p[i+1] repeats it (cyclically)
    if len(pts) < 3 or len(np.unique(pts, axis=0)) < 3:
        return None
    # zero area: all points on one line (a figure-eight's zero signed area does not count)
    sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if sv[1] <= REL_LENGTH * sv[0]:
        return None
    return np.ascontiguousarray(pts)


def _cleaned_loops(loops) -> list[np.ndarray]:
    """The given loops checked (:func:`_checked_loop`) and cleaned (:func:`_clean_loop`),
    in order; empty and degenerate loops left out."""
    out = []
    for i, loop in enumerate(loops):
        arr = _checked_loop(loop, i)
        cleaned = None if arr is None else _clean_loop(arr)
        if cleaned is not None:
            out.append(cleaned)
    return out


def _ring_arrays(geom) -> list[np.ndarray]:
    """Every ring (exteriors and interiors) of the polygons in a shapely geometry, as
    ``(n, 2)`` loops without the closing point; lines and points are left out."""
    out = []
    for g in getattr(geom, "geoms", [geom]):
        if g.geom_type in ("MultiPolygon", "GeometryCollection"):
            out.extend(_ring_arrays(g))
        elif g.geom_type == "Polygon" and not g.is_empty:
            for ring in (g.exterior, *g.interiors):
                out.append(np.asarray(ring.coords, dtype=np.float64)[:-1, :2])
    return out


def _even_odd_rings(loops: list[np.ndarray]) -> list[np.ndarray]:
    """The rings of the region enclosed by an odd number of ``loops`` (even-odd rule).

    Each loop is first made a valid polygon (:func:`shapely.make_valid`, ``structure``
    method, collapsed parts dropped): a keyhole (a loop that runs in along a channel of
    zero width, round a hole and back) becomes an outer ring and a hole, a figure-eight
    becomes its two lobes.  The loops are then combined by symmetric difference.
    """
    import shapely
    from shapely.geometry import Polygon

    region = None
    for loop in loops:
        poly = shapely.make_valid(Polygon(loop), method="structure", keep_collapsed=False)
        region = poly if region is None else shapely.symmetric_difference(region, poly)
    rings = [_clean_loop(r) for r in _ring_arrays(region)] if region is not None else []
    return [r for r in rings if r is not None]


def _loops_need_repair(loops: list[np.ndarray]) -> bool:
    """Whether any loop touches or crosses itself or another loop of the list."""
    import shapely

    rings = np.array([shapely.LinearRing(l) for l in loops], dtype=object)
    if not np.all(shapely.is_simple(rings)):
        return True
    if len(rings) > 1:
        meet = shapely.intersects(rings[:, None], rings[None, :])
        np.fill_diagonal(meet, False)
        return bool(meet.any())
    return False


def _repaired(loops: list[np.ndarray]) -> list[np.ndarray]:
    """The loops as they are if none touches or crosses itself or another
    (:func:`_loops_need_repair`), else the rings of their even-odd region
    (:func:`_even_odd_rings`)."""
    if loops and _loops_need_repair(loops):
        return _even_odd_rings(loops)
    return loops


def _smoothed_at(loops: list[np.ndarray], resolution: float) -> list[np.ndarray]:
    """The loops (mm) low-passed as :func:`slice_contours` does, with ``resolution`` mm in
    place of the pixel (:func:`~slicerecon.contours.smoothing._lowpass`)."""
    return [l * resolution for l in _lowpass([l / resolution for l in loops])]


def _nesting_by_cover(loops: list[np.ndarray],
                      abs_area: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth and direct parent of each loop: loop ``i`` lies inside loop ``j`` when ``j``'s
    filled polygon covers ``i``'s and is larger; loops may touch at points."""
    import shapely

    n = len(loops)
    if n < 2:
        return np.zeros(n, dtype=np.intp), np.full(n, -1, dtype=np.intp)
    polys = np.array([shapely.Polygon(l) for l in loops], dtype=object)
    larger = abs_area[None, :] > abs_area[:, None]
    inside = shapely.covers(polys[None, :], polys[:, None]) & larger
    depth = inside.sum(axis=1)
    direct = inside & (depth[None, :] == depth[:, None] - 1)
    parent = np.where(direct.any(axis=1), direct.argmax(axis=1), -1)
    return depth, parent


def contours_from_loops(loops, *, sample_spacing: float, smooth: bool = False,
                        resolution: float | None = None) -> list[Contour]:
    """Closed, oriented, nested, resampled contours from given loops of one plane.

    Parameters
    ----------
    loops : sequence of (n, 2) float array_like
        Closed planar loops ``(x, y)`` in mm, all on one plane, in any orientation; the
        first point may be repeated at the end.  Loops enclosed by an odd number of others
        are holes (even-odd rule).
    sample_spacing : float
        Target arc-length spacing in mm of the resampled loops; the count is
        ``max(3, round(perimeter / sample_spacing))`` (:func:`slicerecon.contours.curves.resample`).
    smooth : bool
        Low-pass each loop as :func:`slice_contours` does (Notes, step 4 there), with
        ``resolution`` mm in place of the pixel: modes of wavelength ``<= 6 resolution``
        are removed, ``>= 12 resolution`` kept, and no point moves more than
        ``resolution / 2``.  Off by default: the loops are kept as drawn.
    resolution : float, optional
        The length scale of ``smooth`` in mm (the pixel size of the image the loops were
        drawn on); default ``sample_spacing``.

    Returns
    -------
    list of Contour
        In the order of :func:`slice_contours`: outer loops by decreasing area, each
        followed by its holes, each hole by its islands; equal areas keep the input order.
        Even depths counter-clockwise seen from +z, odd depths clockwise.

    Raises
    ------
    SpacingError
        If ``sample_spacing`` or ``resolution`` is not a finite number > 0.
    CurveError
        If a loop is not an ``(n, 2)`` array of finite numbers.

    Notes
    -----
    1. **Cleaning.**  The closing point and consecutive repeated points are dropped; a loop
       left with fewer than 3 distinct points, or with zero area, is dropped.
    2. **Repair.**  If no loop touches or crosses itself or another loop, the loops are
       kept as they are.  Otherwise the plane's region is rebuilt by the even-odd rule
       with shapely: each loop is made valid (a *keyhole*, a loop that runs in to a hole
       along a zero-width channel and back, becomes an outer loop and a hole; a
       figure-eight becomes two loops), and the loops are combined by symmetric
       difference, so overlapping loops leave their overlap out.  The rings of that region
       are the loops from then on.
    3. **Nesting**: loop ``i`` is inside loop ``j`` when ``j``'s filled polygon covers
       ``i``'s and is larger (shapely ``covers``, so loops that touch at a point nest
       correctly); depth is the number of loops around a loop, the parent the one a level
       up.
    4. **Orientation** by depth parity, **smoothing** (if asked), **resampling**, and the
       same safety as :func:`slice_contours`: a loop that then touches or crosses itself
       or another loop falls back to its resampled unsmoothed form, then to its cleaned
       points.

    Coordinates are kept as given (frame mm); nothing is rasterised.

    Examples
    --------
    >>> sq = lambda h: np.array([[-h, -h], [-h, h], [h, h], [h, -h]], float)  # clockwise
    >>> cs = contours_from_loops([sq(1.0), sq(3.0)], sample_spacing=0.5)
    >>> [(c.depth, c.parent, round(c.area, 6), len(c.points)) for c in cs]
    [(0, -1, 36.0, 48), (1, 0, -4.0, 16)]
    """
    sample_spacing, resolution = _loop_options(sample_spacing, resolution)
    raw = _repaired(_cleaned_loops(loops))
    if not raw:
        return []
    raw, depth, parent = _nest_and_orient(raw, _signed_areas(raw), _nesting_by_cover)
    first = _smoothed_at(raw, resolution) if smooth else raw
    spacings = [sample_spacing] * len(raw)
    final = _untangled(_resampled(first, spacings), raw, spacings, smoothed=smooth)
    return _as_contours(final, depth, parent)


def roi_contours(roi, *, sample_spacing: float | None = None, smooth: bool = False,
                 resolution: float | None = None) -> StackContours:
    """An RTSTRUCT ROI's planar contours, resampled, as a :class:`StackContours`.

    Parameters
    ----------
    roi : slicerecon.io.dicom.Roi
        Its ``loops`` per plane and plane heights ``z``, patient LPS mm.
    sample_spacing : float, optional
        Arc-length step in mm; default ``roi.default_sample_spacing()``.
    smooth, resolution
        As for :func:`contours_from_loops` (off by default; for
        contours traced on pixel edges, ``smooth=True`` with ``resolution`` the image's
        pixel size removes the staircase that the b-morph's ball-map dislikes).

    Returns
    -------
    StackContours
        ``label`` the ROI number; ``z`` the plane positions (ascending, possibly
        uneven); ``slices[k]`` the output of
        :func:`contours_from_loops` for plane ``k`` (one entry per
        plane, none empty unless all its loops were degenerate); ``spacing``
        ``(median plane gap, sample_spacing, sample_spacing)`` mm.  All in patient LPS
        mm, which is the frame (identity direction).

    Raises
    ------
    VolumeError
        If the ROI has contours on fewer than two planes: no surface spans one plane.
    SpacingError
        If ``sample_spacing`` or ``resolution`` is not a finite number > 0.
    """
    where = f"{Path(roi.path).name}: ROI {roi.name!r}" if roi.path else f"ROI {roi.name!r}"
    if roi.n_planes < 2:
        raise VolumeError(f"{where}: closed planar contours on {roi.n_planes} plane(s); "
                          "a surface needs contours on two planes or more")
    if sample_spacing is None:
        sample_spacing = roi.default_sample_spacing()
    slices = [contours_from_loops(plane, sample_spacing=sample_spacing, smooth=smooth,
                                  resolution=resolution) for plane in roi.loops]
    ss = float(sample_spacing)
    z = np.array(roi.z, dtype=np.float64)
    z.setflags(write=False)
    return StackContours(label=int(roi.number), z=z, slices=slices,
                         spacing=(float(np.median(roi.gaps)), ss, ss))

