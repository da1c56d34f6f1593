"""C1 timing across the slices: the in-plane speed per unit height of each piece at its
contours, the one speed per contour vertex that both sides keep, and the Hermite timing of a
trajectory that leaves and arrives at those speeds.

Every contour vertex on an interior slice has a trajectory down and one up.  Each keeps its
2D path and gets a monotone cubic Hermite timing of arc length against height
(:func:`hermite_arclength`); the speed at the vertex is the mean of the two sides' secant
speeds where both move the same way, zero where they move opposite ways
(:func:`combine_speeds`).  The secant speeds come from the b-morph slabs
(:func:`_bmorph_speeds`), the level-set pieces (:func:`_level_set_speeds`) and, at an end
contour, from the parabola through three slices (:func:`_end_speed`); the caps follow the
slab on their other side (:func:`_combined_speeds`).
"""

from __future__ import annotations

import numpy as np

from ...contours.curves import cumulative_length, normals
from .shape_based import LEVEL_SET_CLIP

__all__ = ["hermite_arclength", "combine_speeds", "outward_normals"]


def hermite_arclength(u: np.ndarray, length: np.ndarray, m0: np.ndarray, m1: np.ndarray):
    """Arc length travelled at heights ``u`` by cubic Hermite timing, ``(k, r)``.

    Parameters
    ----------
    u : (r,) float
        Heights as fractions of the slab, in ``[0, 1]``.
    length : (k,) float
        Length of each trajectory.
    m0, m1 : (k,) float
        Derivative of arc length with respect to ``u`` at ``u = 0`` and ``u = 1``
        (in-plane speed per unit height times the slab height).  Clipped to
        ``[0, 3 * length]``, the Fritsch-Carlson bound that keeps the timing monotone.

    Returns
    -------
    (k, r) float
        ``s(u)`` with ``s(0) = 0``, ``s(1) = length``, ``s'(0) = m0``, ``s'(1) = m1``.

    Examples
    --------
    >>> hermite_arclength(np.array([0.0, 0.5, 1.0]), np.array([2.0]), np.array([2.0]), np.array([2.0]))
    array([[0., 1., 2.]])
    """
    u = np.asarray(u, dtype=float)[None, :]
    L = np.asarray(length, dtype=float)[:, None]
    a = np.clip(np.asarray(m0, dtype=float)[:, None], 0.0, 3.0 * L)
    b = np.clip(np.asarray(m1, dtype=float)[:, None], 0.0, 3.0 * L)
    u2, u3 = u * u, u * u * u
    s = L * (3 * u2 - 2 * u3) + a * (u3 - 2 * u2 + u) + b * (u3 - u2)
    return np.clip(s, 0.0, L)


def combine_speeds(below: np.ndarray, above: np.ndarray, *, rule: str = "mean") -> np.ndarray:
    """One signed in-plane speed per unit height at each vertex, from its two sides.

    Parameters
    ----------
    below, above : (n,) float
        Secant speeds (in-plane travel per unit height; positive when the surface moves
        out of the solid as z grows) of the trajectory arriving from below and of the one
        leaving upwards; NaN where that side imposes nothing.

    rule : {"mean", "harmonic"}
        Where both sides move the same way: their mean (the Catmull-Rom tangent, the slope
        of the parabola through the three slices when the slices are evenly spaced),
        clipped to three times the smaller secant so both Hermite timings stay monotone;
        or their harmonic mean (Fritsch-Butland), which is biased to the slower side.

    Returns
    -------
    (n,) float
        The combined speed where both sides move the same way, 0 where they move opposite
        ways or either is static (the surface stands vertical there), the one given side
        where the other is NaN.
    """
    b = np.asarray(below, dtype=float)
    a = np.asarray(above, dtype=float)
    out = np.zeros(np.broadcast(b, a).shape)
    both = np.isfinite(b) & np.isfinite(a)
    same = both & (b * a > 0)
    if rule == "harmonic":
        out[same] = 2.0 * b[same] * a[same] / (b[same] + a[same])
    else:  # the Catmull-Rom tangent, clipped to the Fritsch-Carlson bound of both sides
        mean = 0.5 * (b[same] + a[same])
        bound = 3.0 * np.minimum(np.abs(b[same]), np.abs(a[same]))
        out[same] = np.sign(mean) * np.minimum(np.abs(mean), bound)
    only_b = np.isfinite(b) & ~np.isfinite(a)
    only_a = np.isfinite(a) & ~np.isfinite(b)
    out[only_b] = b[only_b]
    out[only_a] = a[only_a]
    out[~np.isfinite(b) & ~np.isfinite(a)] = np.nan
    return out


def outward_normals(loop: np.ndarray) -> np.ndarray:
    """Unit normals pointing out of the solid, ``(n, 2)``.

    With slicerecon's orientation (outer boundaries CCW, holes CW) this is the right
    normal of the loop for both: out of an object, and into a hole.
    """
    return -normals(loop, closed=True)


def _bmorph_speeds(slab, dz, outP, outQ):
    """Signed secant speeds of a b-morph slab at the vertices of its lower and upper contour."""
    bm, tr = slab.bm, slab.traj
    nP, nQ = len(bm.P), len(bm.Q)
    below_up = np.full(nP, np.nan)  # the slab as seen from the lower contour (its "above")
    above_lo = np.full(nQ, np.nan)  # as seen from the upper contour (its "below")
    sp = bm.vertex_p >= 0
    sign0 = np.sign(np.einsum("ij,ij->i", tr.d0, outP[np.clip(bm.vertex_p, 0, nP - 1)]))
    below_up[bm.vertex_p[sp]] = (tr.length / dz * sign0)[sp]
    sq = bm.vertex_q >= 0
    sign1 = np.sign(np.einsum("ij,ij->i", tr.d1, outQ[np.clip(bm.vertex_q, 0, nQ - 1)]))
    above_lo[bm.vertex_q[sq]] = (tr.length / dz * sign1)[sq]
    # at the contours' own points (the guides' vertices unless the contours leave them)
    return slab.on_points(below_up, lower=True), slab.on_points(above_lo, lower=False)


def _end_speed(sigma1, slab, *, above, beyond):
    """Speed at the vertices of an end contour from the parabola through three slices.

    ``sigma1`` is the secant speed of the slab next to the end contour at its vertices;
    ``sigma2``, the secant of the following slab where each trajectory lands, is read from
    ``beyond`` (the speeds of the far contour on its far side).  For evenly spaced slices
    the one-sided parabola gives ``(3 sigma1 - sigma2) / 2``; it is kept to the sign of
    ``sigma1`` and within three times it, and ``sigma1`` alone is used where there is no
    following slab.
    """
    if slab is None:
        return sigma1
    bm = slab.bm
    if above:  # end contour is the slab's lower one: trajectories land on its upper one
        far = beyond[slab.k + 1][slab.up]
        mine, land, curve, at_far, n_mine = bm.vertex_p, bm.s_q, bm.Q, slab.at_up, len(bm.P)
    else:
        far = beyond[slab.k][slab.lo]
        mine, land, curve, at_far, n_mine = bm.vertex_q, bm.s_p, bm.P, slab.at_lo, len(bm.Q)
    if not np.isfinite(far).any():
        return sigma1
    cum = cumulative_length(curve, closed=True)
    sel = mine >= 0
    # per vertex of this end's guide, the far speed where its trajectory lands (the far
    # contour's points placed along the far guide), then at this end's own points
    sigma2 = np.full(n_mine, np.nan)
    sigma2[mine[sel]] = np.interp(land[sel], at_far, np.nan_to_num(far), period=cum[-1])
    sigma2 = slab.on_points(sigma2, lower=above)
    est = 0.5 * (3.0 * sigma1 - sigma2)
    ok = np.isfinite(est) & (np.sign(est) == np.sign(sigma1))
    est = np.sign(sigma1) * np.minimum(np.abs(est), 3.0 * np.abs(sigma1))
    return np.where(ok, est, sigma1)


def _level_set_speeds(loop, others, dz, *, others_above, solid=True):
    """Secant speeds at the vertices of ``loop`` of a level-set piece that joins it to
    ``others``, the loops on the far side of the piece (``dz`` mm away, above or below).

    The piece blends signed distances linearly over the slab, ``(1 - u) f_here + u f_far``,
    each clipped to ``LEVEL_SET_CLIP * dz`` in size, so at a vertex of ``loop`` (where
    ``f_here = 0``, its gradient the unit normal) the level set moves along the normal by
    ``-f_far`` per unit of ``u``: the speed is the (clipped) signed distance to the far
    region over ``dz``, signed as :func:`_bmorph_speeds` signs a b-morph slab's (positive
    where the surface moves out of the solid as ``z`` grows).
    ``solid``: the far loops bound solid (a hole group's bound its void).
    """
    from ...contours.curves import distance_to_loops, point_in_polygon

    dist = distance_to_loops(loop, others)
    inside = np.zeros(len(loop), dtype=bool)
    for other in others:
        inside ^= point_in_polygon(loop, other)
    dist = np.minimum(dist, LEVEL_SET_CLIP * dz)
    f_far = np.where(inside, -dist, dist) / dz
    out = -f_far if others_above else f_far
    return out if solid else -out


def _piece_speeds(lower_loops, upper_loops, dz, hole):
    """The level-set speeds of one piece at its lower and upper loops: the cache entry
    :func:`.cache._speeds_key` of :func:`.assembly._loft_once`."""
    return ([_level_set_speeds(lp, upper_loops, dz, others_above=True, solid=not hole)
             for lp in lower_loops],
            [_level_set_speeds(lp, lower_loops, dz, others_above=False, solid=not hole)
             for lp in upper_loops])


def _combined_speeds(below, above, slabs, caps):
    """One signed speed per contour vertex, ``speeds[k][i]`` ``(n,)``, from the speeds of
    the pieces below and above each contour.

    ``below``, ``above``: per slice and loop, the secant speeds of the piece below and above
    the contour (NaN where there is none); ``slabs``: the b-morph slabs
    (:class:`.bmorph_slab._Slab`), whose next slab gives an end contour its speed
    (:func:`_end_speed`); ``caps``: the caps' plan (:class:`.caps._CapPlan`: the speeds
    ``above`` and ``below`` of the caps on each contour, NaN where there is none, and their
    ``limit``).  A cap follows the slab on its other
    side (its own secant speed only sets the sign): it leaves the contour at the slab's
    speed if both move the same way, else vertically; a contour capped on both sides stands
    vertical; every other vertex takes :func:`combine_speeds` of its two sides.  A cap's lead
    cannot pass its reach (the control point stays in the profile).
    """
    slab_above = {(sl.k, sl.lo): sl for sl in slabs}      # the slab above contour (k, i)
    slab_below = {(sl.k + 1, sl.up): sl for sl in slabs}  # the slab below contour (k, i)
    cap_above, cap_below, cap_limit = caps.above, caps.below, caps.limit
    speeds = []
    for k in range(len(below)):
        row = []
        for i in range(len(below[k])):
            ca, cb = cap_above[k][i], cap_below[k][i]
            b, a = below[k][i], above[k][i]
            if np.isfinite(ca).any() and np.isfinite(cb).any():
                v = np.zeros(len(ca))
            elif np.isfinite(ca).any():
                b = _end_speed(b, slab_below.get((k, i)), above=False, beyond=below)
                v = np.where(np.isfinite(b) & (np.sign(b) == np.sign(ca)), b, 0.0)
            elif np.isfinite(cb).any():
                a = _end_speed(a, slab_above.get((k, i)), above=True, beyond=above)
                v = np.where(np.isfinite(a) & (np.sign(a) == np.sign(cb)), a, 0.0)
            else:
                v = combine_speeds(b, a)
            v[~np.isfinite(v)] = 0.0
            # a cap's lead cannot pass its reach (the control point stays in the profile)
            row.append(np.sign(v) * np.minimum(np.abs(v), cap_limit[k][i]))
        speeds.append(row)
    return speeds
