"""Which contours of slice k go with which of slice k+1.

Contours pair by the overlap of the regions they bound, nesting-aware: the region of an
outer boundary (even depth) is its solid (its interior less its holes), the region of a hole
(odd depth) is the empty space it bounds (less the islands inside it); solids pair only with
solids and holes only with holes.  The connected components of the overlap graph are the
*groups*; each group is an *event*: ``1-1``, ``1-0`` / ``0-1`` (an object or a hole ends /
starts), ``1-n`` / ``n-1`` (branching / merging) or ``n-m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Group", "pair_slices", "pair_stack", "region_polygons", "event_counts"]


@dataclass(frozen=True)
class Group:
    """Contours of two consecutive slices that belong together.

    Attributes
    ----------
    lower, upper : tuple of int
        Indices into the contour lists of slice ``k`` and slice ``k + 1``.
    is_hole : bool
        Whether the group's contours are holes (odd depth).
    """

    lower: tuple
    upper: tuple
    is_hole: bool

    @property
    def event(self) -> str:
        """``"1-1"``, ``"1-0"``, ``"0-1"``, ``"1-n"``, ``"n-1"`` or ``"n-m"``."""
        a, b = len(self.lower), len(self.upper)
        if a <= 1 and b <= 1:
            return f"{a}-{b}"
        if a == 1:
            return "1-n"
        if b == 1:
            return "n-1"
        return "n-m"  # a group is connected, so one side empty means the other holds one


def region_polygons(contours):
    """Shapely polygons of the regions the contours of one slice bound (see module notes).

    Parameters
    ----------
    contours : list of Contour
        One slice's contours with consistent ``depth`` and ``parent``.

    Returns
    -------
    list of shapely.Polygon
        ``polys[i]`` is the region of ``contours[i]``: its loop less its direct children.
    """
    from shapely.geometry import Polygon

    children = [[] for _ in contours]
    for i, c in enumerate(contours):
        if c.parent >= 0:
            children[c.parent].append(i)
    polys = []
    for i, c in enumerate(contours):
        holes = [contours[j].points for j in children[i]]
        poly = Polygon(c.points, holes)
        if not poly.is_valid:
            poly = poly.buffer(0)
        polys.append(poly)
    return polys


def pair_slices(lower, upper, *, min_overlap: float = 0.0, reach: float = 0.0):
    """Group the contours of two consecutive slices by region overlap.

    Parameters
    ----------
    lower, upper : list of Contour
        Contours of slice ``k`` and ``k + 1`` (frame mm; only their ``x, y`` matter).
    min_overlap : float
        Area (mm^2) two regions must share to be joined; 0 joins any positive overlap.
    reach : float
        Also join a region that overlaps nothing on the other slice to the nearest such
        region there, where each is the other's nearest and they are at most ``reach`` (mm)
        apart (:func:`pair_stack` passes the slice spacing); 0 joins by overlap alone.

    Returns
    -------
    list of Group
        Every contour of either slice is in exactly one group.  Groups are ordered by the
        smallest contour index they hold on the lower slice, then on the upper slice.

    Examples
    --------
    A disk that splits into two disks is a ``1-n`` event:

    >>> from slicerecon.contours.slices import Contour
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    >>> disk = lambda cx, r: np.column_stack([cx + r * np.cos(t), r * np.sin(t)])
    >>> A = [Contour(disk(0, 3), 0, -1, 28.2)]
    >>> B = [Contour(disk(-2, 1.5), 0, -1, 7.0), Contour(disk(2, 1.5), 0, -1, 7.0)]
    >>> [g.event for g in pair_slices(A, B)]
    ['1-n']
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from shapely import STRtree

    na, nb = len(lower), len(upper)
    pa, pb = region_polygons(lower), region_polygons(upper)
    hole_a = np.array([c.depth % 2 == 1 for c in lower], dtype=bool)
    hole_b = np.array([c.depth % 2 == 1 for c in upper], dtype=bool)
    rows, cols = [], []
    if na and nb:
        tree = STRtree(pb)
        ia, ib = tree.query(pa, predicate="intersects")
        for i, j in zip(ia.tolist(), ib.tolist()):
            if hole_a[i] != hole_b[j]:
                continue
            if pa[i].intersection(pb[j]).area > min_overlap:
                rows.append(i)
                cols.append(na + j)
    n = na + nb
    if reach > 0 and na and nb:
        near_rows, near_cols = _near_misses(pa, pb, hole_a, hole_b, rows, cols, na, reach)
        rows, cols = rows + near_rows, cols + near_cols
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    groups = {}
    for node, c in enumerate(comp.tolist()):
        groups.setdefault(c, ([], []))[0 if node < na else 1].append(node if node < na else node - na)
    out = []
    for lo, up in groups.values():
        is_hole = bool(hole_a[lo[0]]) if lo else bool(hole_b[up[0]])
        out.append(Group(tuple(sorted(lo)), tuple(sorted(up)), is_hole))
    out.sort(key=lambda g: (min(g.lower) if g.lower else na + nb,
                            min(g.upper) if g.upper else na + nb))
    return out


def pair_stack(stack, *, min_overlap: float = 0.0, reach: float | None = None):
    """Pair every pair of consecutive slices of a :class:`~slicerecon.contours.slices.StackContours`.

    ``reach`` (mm, default the slice spacing): a region that ends on one slice and one that
    starts on the next, each the other's nearest, closer than this, are one region
    crossing the slices obliquely (:func:`pair_slices`).  One slice spacing is the reach of
    a surface that leans at most 45 degrees from the slices' normal: a thread that slides
    less than that per slice stays one thread, as a surface steeper than the slices are
    apart is read as continuous; flatter than that, two ends.

    Returns
    -------
    list of list of Group
        ``groups[k]`` pairs slice ``k`` with slice ``k + 1``; ``len(groups) == len(stack) - 1``.
    """
    reach = float(stack.spacing[0]) if reach is None else float(reach)
    return [pair_slices(stack[k], stack[k + 1], min_overlap=min_overlap, reach=reach)
            for k in range(len(stack) - 1)]


def _near_misses(pa, pb, hole_a, hole_b, rows, cols, na, reach):
    """``(rows, cols)``: the edges of :func:`pair_slices`'s graph between a region of the
    lower slice that overlaps nothing above and one of the upper slice that overlaps
    nothing below (both solids or both holes), each the other's nearest such region, at
    most ``reach`` apart."""
    lone_a = sorted(set(range(len(pa))) - set(rows))
    lone_b = sorted(set(range(len(pb))) - {c - na for c in cols})
    if not lone_a or not lone_b:
        return [], []
    d = np.array([[pa[i].distance(pb[j]) if hole_a[i] == hole_b[j] else np.inf
                   for j in lone_b] for i in lone_a])
    near_rows, near_cols = [], []
    for ii, i in enumerate(lone_a):
        jj = int(np.argmin(d[ii]))
        if d[ii, jj] <= reach and int(np.argmin(d[:, jj])) == ii:
            near_rows.append(i)
            near_cols.append(na + lone_b[jj])
    return near_rows, near_cols


def event_counts(groups) -> dict:
    """How many groups of each event, over a list (or a list of lists) of groups."""
    counts = {}
    flat = groups if not groups or isinstance(groups[0], Group) else [g for gs in groups for g in gs]
    for g in flat:
        counts[g.event] = counts.get(g.event, 0) + 1
    return dict(sorted(counts.items()))
