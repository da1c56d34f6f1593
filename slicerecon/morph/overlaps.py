"""The split at overlaps (paper, appendix A.1): two curves that share stretches (pixel edges
that stay put between slices) are cut there; each shared stretch is a vertical wall, and
the sub-curves between them are morphed as strokes with shared end points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..contours.curves import cumulative_length, segment_lengths
from ..errors import CompatibilityError
from ..tolerances import OVERLAP_REL
from .ballmap import prepare_pair
from .compatibility import _runs
from .disks import _segments

__all__ = ['StaticStretch', 'StrokePiece', 'Overlaps', 'split_at_overlaps']


@dataclass(frozen=True)
class StaticStretch:
    """A stretch shared by both curves: it does not move during the morph.

    ``p_index`` and ``q_index`` are the vertex indices, in order along each curve (a loop's
    stretch may wrap past index 0); ``points`` are ``P``'s vertices there.
    """

    p_index: np.ndarray
    q_index: np.ndarray
    points: np.ndarray


@dataclass(frozen=True)
class StrokePiece:
    """A stroke of ``P`` and a stroke of ``Q`` between two shared stretches, same end points.

    ``P`` and ``Q`` are the ``(a, 2)`` and ``(b, 2)`` strokes; ``p_index``/``q_index`` are the
    vertex indices they are made of.  The two end points are vertices of ``P`` (the last of
    the shared stretch before, the first of the one after); ``Q``'s stroke uses them exactly,
    and its ``q_index`` is -1 there (its other points are the vertices of ``Q`` between the
    projections of those two end points).
    """

    P: np.ndarray
    Q: np.ndarray
    p_index: np.ndarray
    q_index: np.ndarray


@dataclass(frozen=True)
class Overlaps:
    """Result of :func:`split_at_overlaps`.

    Attributes
    ----------
    static : list of StaticStretch
        Shared stretches, in order along ``P``.
    strokes : list of StrokePiece
        Stroke pairs between them, in order along ``P``.
    whole : bool
        True when the curves share no stretch (nothing to split: morph them whole).
    q_reversed : bool
        Whether ``Q`` was reversed (indices refer to the reversed ``Q``).
    """

    static: list
    strokes: list
    whole: bool
    q_reversed: bool


def _project(A, B, closed):
    """Distance from each vertex of ``A`` to the polyline ``B`` and the arc length of the
    closest point on ``B`` (among the segments at the four nearest vertices of ``B``)."""
    tree = cKDTree(B)
    kk = min(4, len(B))
    _, j = tree.query(A, k=kk)
    j = j.reshape(len(A), kk)
    n = len(B)
    a_all, b_all = _segments(B, closed)
    nseg = len(a_all)
    prev = (j - 1) % n if closed else np.clip(j - 1, 0, nseg - 1)
    segs = np.concatenate([prev, np.clip(j, 0, nseg - 1)], axis=1)
    a, b = a_all[segs], b_all[segs]
    e = b - a
    ee = np.einsum("kij,kij->ki", e, e)
    u = np.clip(np.einsum("kij,kij->ki", A[:, None, :] - a, e) / np.where(ee > 0, ee, 1), 0, 1)
    f = a + u[..., None] * e
    d = np.linalg.norm(A[:, None, :] - f, axis=2)
    c = np.argmin(d, axis=1)
    row = np.arange(len(A))
    cum = cumulative_length(B, closed=closed)
    sg = segs[row, c]
    return d[row, c], cum[sg] + u[row, c] * (cum[sg + 1] - cum[sg])


def _between(s, lo, hi, L, closed, open_=True):
    """Indices of the arc lengths ``s`` (sorted vertex positions) within (lo, hi), cyclic."""
    if closed:
        rel = np.mod(s - lo, L)
        span = np.mod(hi - lo, L)
        sel = (rel > 0) & (rel < span) if open_ else (rel <= span)
        idx = np.flatnonzero(sel)
        return idx[np.argsort(rel[idx], kind="stable")]
    sel = (s > lo) & (s < hi) if open_ else (s >= lo) & (s <= hi)
    return np.flatnonzero(sel)


def split_at_overlaps(P, Q, *, closed=True, tol=None, names=("P", "Q")) -> Overlaps:
    """Cut two curves where they share a stretch (paper, appendix A.1).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with shared end points.
    closed : bool or (bool, bool)
        As for :func:`prepare_pair`.
    tol : float, optional
        Distance below which a vertex of ``P`` counts as lying on ``Q``; default
        ``OVERLAP_REL`` times the smaller mean edge length.
    names : (str, str)
        Names used in error messages.

    Returns
    -------
    Overlaps
        The shared stretches (at least two consecutive vertices of ``P`` on ``Q``; they are
        static during the morph) and the stroke pairs between them, each to be b-morphed as
        strokes.  A single vertex of ``P`` on ``Q`` (the curves touch or cross there) is not
        a stretch.  The stretches are found on ``P``'s vertices and located on ``Q`` by
        projection, so ``Q`` may be sampled differently along them.

    Raises
    ------
    CompatibilityError
        When the shared stretches do not come in the same order along both curves.

    Notes
    -----
    The ball-map itself copes with shared stretches (the disks there have radius 0 and the
    pairs stay put); splitting lets a loft treat them as static and b-morph only the
    strokes between them.
    """
    P, Q, closed, rev = prepare_pair(P, Q, closed=closed, names=names)
    if tol is None:
        tol = OVERLAP_REL * min(segment_lengths(P, closed=closed).mean(),
                                segment_lengths(Q, closed=closed).mean())
    cumQ = cumulative_length(Q, closed=closed)
    LQ, sQ = float(cumQ[-1]), cumQ[:len(Q)]
    shared, sproj = _on_other(P, Q, closed, tol, LQ)
    if closed and shared.all():
        return Overlaps(static=[StaticStretch(np.arange(len(P)), np.arange(len(Q)), P.copy())],
                        strokes=[], whole=False, q_reversed=rev)
    runs = _shared_runs(shared, closed)
    if not runs:
        return Overlaps(static=[], strokes=[], whole=True, q_reversed=rev)
    runs = _in_order_along_q(runs, sproj, LQ, closed, names)
    static = [_static_stretch(P, sQ, sproj, a, b, LQ, closed) for a, b in runs]
    strokes = [_stroke_between(P, Q, sQ, sproj, b, a2, LQ, closed)
               for (_, b), (a2, _) in _consecutive(runs, closed)]
    return Overlaps(static=[x for x in static if x is not None],
                    strokes=[x for x in strokes if x is not None], whole=False, q_reversed=rev)


def _on_other(P, Q, closed, tol, LQ):
    """Which vertices of ``P`` lie on ``Q``, and where they project on it.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    closed : bool
    tol : float
        Distance below which a vertex lies on ``Q``.
    LQ : float
        ``Q``'s length.

    Returns
    -------
    shared : (n,) bool
        Strokes' end points always.
    sproj : (n,) float
        Arc length on ``Q`` of each vertex's closest point (strokes' end points at 0 and
        ``LQ``).
    """
    dist, sproj = _project(P, Q, closed)
    shared = dist <= tol
    if not closed:
        shared[[0, -1]] = True
        sproj[0], sproj[-1] = 0.0, LQ
    return shared, sproj


def _shared_runs(shared, closed):
    """The runs of vertices of ``P`` on ``Q`` that split the curves.

    Parameters
    ----------
    shared : (n,) bool
        :func:`_on_other`.
    closed : bool

    Returns
    -------
    list of (int, int)
        First and last vertex of each run, in order along ``P``: for loops the runs of two
        vertices or more; for strokes also the end points, each a run of its own.  Empty
        when there is nothing to split (no stretch is shared).
    """
    nP = len(shared)
    if closed:
        return [(a, b) for a, b in _runs(shared, True) if (b - a) % nP >= 1]
    runs = [(a, b) for a, b in _runs(shared, False) if b > a or a in (0, nP - 1)]
    if len(runs) == 2 and runs[0] == (0, 0) and runs[-1] == (nP - 1, nP - 1):
        return []
    return runs


def _in_order_along_q(runs, sproj, LQ, closed, names):
    """The runs, a loop's starting with the one that comes first along ``Q``.

    Parameters
    ----------
    runs : list of (int, int)
        :func:`_shared_runs`.
    sproj : (n,) float
        Arc lengths on ``Q`` of the vertices of ``P``.
    LQ : float
        ``Q``'s length.
    closed : bool
    names : (str, str)

    Returns
    -------
    list of (int, int)

    Raises
    ------
    CompatibilityError
        When the runs do not come in the same order along ``Q`` as along ``P``.
    """
    if closed:
        first = int(np.argmin([sproj[a] for a, _ in runs]))
        runs = runs[first:] + runs[:first]
    starts = np.array([sproj[a] for a, _ in runs])
    steps = np.diff(np.mod(starts - starts[0], LQ)) if closed else np.diff(starts)
    if np.any(steps < 0):
        raise CompatibilityError(f"the stretches shared by {names[0]} and {names[1]} come in "
                                 "a different order along the two curves")
    return runs


def _consecutive(runs, closed):
    """The pairs of consecutive runs (for loops also the last with the first).

    Parameters
    ----------
    runs : list of (int, int)
    closed : bool

    Returns
    -------
    list of ((int, int), (int, int))
    """
    return list(zip(runs, runs[1:] + runs[:1])) if closed else list(zip(runs, runs[1:]))


def _static_stretch(P, sQ, sproj, a, b, LQ, closed):
    """The shared stretch of ``P``'s vertices ``a`` to ``b``, if it has two vertices or more.

    Parameters
    ----------
    P : (n, 2) float
    sQ : (m,) float
        Arc lengths of ``Q``'s vertices.
    sproj : (n,) float
        Arc lengths on ``Q`` of the vertices of ``P``.
    a, b : int
        First and last vertex of the run (``b < a`` wraps on a loop).
    LQ : float
    closed : bool

    Returns
    -------
    StaticStretch or None
        With the vertices of ``Q`` between the projections of ``a`` and ``b``.
    """
    nP = len(P)
    pidx = np.arange(a, a + ((b - a) % nP) + 1) % nP
    if len(pidx) < 2:
        return None
    qidx = _between(sQ, sproj[a], sproj[b], LQ, closed, open_=False)
    return StaticStretch(pidx, qidx, P[pidx])


def _stroke_between(P, Q, sQ, sproj, b, a2, LQ, closed):
    """The stroke pair from the end ``b`` of one shared run to the start ``a2`` of the next.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) float
    sQ : (m,) float
        Arc lengths of ``Q``'s vertices.
    sproj : (n,) float
        Arc lengths on ``Q`` of the vertices of ``P``.
    b, a2 : int
        Vertices of ``P`` (``a2 <= b`` wraps on a loop; ``a2 == b`` goes round it).
    LQ : float
    closed : bool

    Returns
    -------
    StrokePiece or None
        None for a single shared edge (two vertices of ``P``, none of ``Q`` between): nothing
        moves there.
    """
    nP = len(P)
    pi = np.arange(b, b + (a2 - b) % nP + 1) % nP
    qi = _between(sQ, sproj[b], sproj[a2], LQ, closed)
    if len(pi) == 2 and len(qi) == 0:
        return None
    return StrokePiece(P=P[pi], Q=np.vstack([P[b], Q[qi], P[a2]]), p_index=pi,
                       q_index=np.concatenate([[-1], qi, [-1]]).astype(np.intp))
