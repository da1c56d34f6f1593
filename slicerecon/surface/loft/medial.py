"""Where a region closes to: the largest disks tangent at its loops' vertices (the
shrinking-ball iteration, Ma, Bae, Choi 2012) and their centres on its medial axis, the
targets of a smooth cap's trajectories."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ...contours.curves import normals, signed_area
from ...tolerances import ABS_ZERO, ROUND_OFF_REL

__all__ = ["shrink_balls", "medial_balls"]


def shrink_balls(points: np.ndarray, inward: np.ndarray, *, max_iter: int = 60) -> np.ndarray:
    """Radius of the largest disk tangent at each point that holds no other point.

    Parameters
    ----------
    points : (n, 2) float
        Samples of one or several loops.
    inward : (n, 2) float
        Unit normal at each sample, on the side where its disk lies.

    Returns
    -------
    (n,) float
        The radii, by the shrinking-ball iteration (Ma, Bae, Choi 2012): start from a disk
        larger than the samples, find the sample nearest its centre with a KD-tree, and
        shrink the disk so that sample lies on its boundary, ``r = |x - p|^2 / (2 N.(x - p))``,
        until none lies inside; all samples are iterated together.
    """
    P = np.asarray(points, dtype=float)
    tree = cKDTree(P)
    r = np.full(len(P), float(np.linalg.norm(P.max(0) - P.min(0))))
    idx = np.arange(len(P))
    active = np.ones(len(P), dtype=bool)
    for _ in range(max_iter):
        if not active.any():
            break
        a = np.flatnonzero(active)
        d, j = tree.query(P[a] + r[a, None] * inward[a])
        inside = (d < r[a] * (1 - ROUND_OFF_REL)) & (j != idx[a])
        ai = a[inside]
        x = P[j[inside]] - P[ai]
        denom = 2.0 * np.einsum("ij,ij->i", inward[ai], x)
        new_r = np.einsum("ij,ij->i", x, x) / np.maximum(denom, 1e-300)
        shrink = new_r < r[ai]
        r[ai[shrink]] = new_r[shrink]
        active[:] = False
        active[ai[shrink]] = True
    return r


def medial_balls(loop: np.ndarray, *, max_iter: int = 60):
    """Largest disk inside the loop's own interior tangent at each vertex (shrinking ball).

    Parameters
    ----------
    loop : (n, 2) float
        A simple loop, either orientation, densely sampled (the disks are found against the
        loop's vertices).

    Returns
    -------
    centre : (n, 2) float
        Centre of each maximal disk: a point of the loop's medial axis.
    radius : (n,) float
        Its radius.
    inward : (n, 2) float
        Unit normal at each vertex into the region the loop encloses.

    Notes
    -----
    The shrinking-ball iteration (Ma, Bae, Choi 2012): start from a disk larger than the
    loop, find the loop vertex nearest its centre with a KD-tree, and shrink the disk so
    that vertex lies on its boundary, ``r = |x - p|^2 / (2 N.(x - p))``, until no vertex
    lies inside.  All vertices are iterated together.
    """
    P = np.asarray(loop, dtype=float)
    inward = normals(P, closed=True) * np.sign(signed_area(P))
    r = shrink_balls(P, inward, max_iter=max_iter)
    return P + r[:, None] * inward, r, inward


def _region_medial(loops):
    """Where each vertex of a region's loops closes to: ``(target, inward)`` per loop.

    The first loop is the region's outer boundary; the others lie inside it.  The target
    of a vertex is the centre of the maximal disk (shrinking ball against every loop) at
    the matching vertex of a smoothed copy of the loops; ``inward`` is the loop's own unit
    normal into the region, along which the cap leaves the vertex.
    """
    from scipy.ndimage import gaussian_filter1d

    from ...contours.curves import segment_lengths

    # the medial axis of a sampled contour grows a branch into every small corner: find the
    # disks on a copy of the loops smoothed in arc length at 0.3 of their equivalent radius
    smoothed = []
    for lp in loops:
        h = float(np.median(segment_lengths(lp, closed=True)))
        size = np.sqrt(abs(signed_area(lp)) / np.pi)
        sig = min(0.3 * size / max(h, ABS_ZERO), len(lp) / 6.0)
        smoothed.append(gaussian_filter1d(lp, sigma=sig, axis=0, mode="wrap") if sig >= 0.5 else lp)
    # into the region: into the first loop, out of the others (the caps move the contour's
    # own vertices along its own normals, so that they leave it as the slab arrives)
    own_inward = np.vstack([normals(lp, closed=True) * np.sign(signed_area(lp)) * (1 if i == 0 else -1)
                            for i, lp in enumerate(loops)])
    loops = smoothed
    allp = np.vstack(loops)
    base = np.concatenate([[0], np.cumsum([len(lp) for lp in loops])])
    inward = np.vstack([normals(lp, closed=True) * np.sign(signed_area(lp)) * (1 if i == 0 else -1)
                        for i, lp in enumerate(loops)])
    r = shrink_balls(allp, inward, max_iter=80)
    out = []
    for i in range(len(loops)):
        s = slice(base[i], base[i + 1])
        target = allp[s] + _smooth_reach(r[s], allp[s])[:, None] * inward[s]
        out.append((target, own_inward[s]))
    return out


def _smooth_reach(r, loop):
    """Low-pass the medial radius along the loop.

    The medial axis of a sampled contour grows a branch into every small corner, and a cap
    that followed each branch would carry a ridge to it.  A Gaussian in arc length, of width
    a quarter of the median radius, keeps the cap's shape and drops those branches.
    """
    from scipy.ndimage import gaussian_filter1d

    from ...contours.curves import segment_lengths

    h = float(np.median(segment_lengths(loop, closed=True)))
    sigma = 0.25 * float(np.median(r)) / max(h, ABS_ZERO)
    if sigma < 0.5 or len(r) < 4:
        return r
    return gaussian_filter1d(r, sigma=min(sigma, len(r) / 4.0), mode="wrap")
