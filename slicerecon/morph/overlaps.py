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
    nP, nQ = len(P), len(Q)
    dist, sproj = _project(P, Q, closed)
    shared = dist <= tol
    cumQ = cumulative_length(Q, closed=closed)
    LQ = float(cumQ[-1])
    sQ = cumQ[:nQ]
    if not closed:
        shared[[0, -1]] = True
        sproj[0], sproj[-1] = 0.0, LQ
        runs = [(a, b) for a, b in _runs(shared, False) if b > a or a in (0, nP - 1)]
    else:
        if shared.all():
            return Overlaps(static=[StaticStretch(np.arange(nP), np.arange(nQ), P.copy())],
                            strokes=[], whole=False, q_reversed=rev)
        runs = [(a, b) for a, b in _runs(shared, True) if (b - a) % nP >= 1]
    if (closed and not runs) or (not closed and len(runs) == 2 and runs[0] == (0, 0)
                                 and runs[-1] == (nP - 1, nP - 1)):
        return Overlaps(static=[], strokes=[], whole=True, q_reversed=rev)
    if closed:
        # start from the run that comes first along Q, and check the order along Q
        first = int(np.argmin([sproj[a] for a, _ in runs]))
        runs = runs[first:] + runs[:first]
        starts = np.array([sproj[a] for a, _ in runs])
        if np.any(np.diff(np.mod(starts - starts[0], LQ)) < 0):
            raise CompatibilityError(f"the stretches shared by {names[0]} and {names[1]} come in "
                                     "a different order along the two curves")
    else:
        starts = np.array([sproj[a] for a, _ in runs])
        if np.any(np.diff(starts) < 0):
            raise CompatibilityError(f"the stretches shared by {names[0]} and {names[1]} come in "
                                     "a different order along the two curves")
    static, strokes = [], []
    count = len(runs)
    for i in range(count):
        a, b = runs[i]
        pidx = np.arange(a, a + ((b - a) % nP) + 1) % nP
        if len(pidx) > 1:
            qidx = _between(sQ, sproj[a], sproj[b], LQ, closed, open_=False)
            static.append(StaticStretch(pidx, qidx, P[pidx]))
        if not closed and i == count - 1:
            break
        a2, _ = runs[(i + 1) % count]
        span = (a2 - b) % nP if closed else a2 - b
        if closed and count == 1:
            span = (a - b) % nP
            a2 = a
        pi = np.arange(b, b + span + 1) % nP
        qi = _between(sQ, sproj[b], sproj[a2], LQ, closed)
        if len(pi) == 2 and len(qi) == 0:
            continue  # a single shared edge on both curves: nothing moves
        Pp = P[pi]
        Qp = np.vstack([P[b], Q[qi], P[a2]])
        strokes.append(StrokePiece(P=Pp, Q=Qp, p_index=pi,
                                   q_index=np.concatenate([[-1], qi, [-1]]).astype(np.intp)))
    return Overlaps(static=static, strokes=strokes, whole=False, q_reversed=rev)
