"""The b-morph loft: one closed surface through every contour of one label.

The stack's contours are paired between consecutive slices (:mod:`slicerecon.surface.pairing`) and
each group gets one treatment:

``b-morph``
    A ``1-1`` pair that passes the b-compatibility check: the slab is swept by the ball-map
    trajectories of the chosen path (circular by default), sampled at ``frames - 1``
    horizontal rows; its bottom and top rows are the contours' own vertices.
``li``, ``cp``, ``ci``, ``lb``, ``hp``
    With ``method`` a baseline morph (section 2), every ``1-1`` pair is swept by that morph,
    its in-between curves stacked linearly in z, whether or not the pair is b-compatible
    (the baselines have no such test); a pair the morph cannot handle goes shape-based.
``shape-based``
    Every other group (``1-n``, ``n-1``, ``n-m`` branching, and ``1-1`` pairs that are not
    b-compatible): the zero level set of the linear blend of the two slices' signed
    distances, each clipped to plus or minus two slice spacings (``LEVEL_SET_CLIP``), so
    that a region present on one slice only changes sides half-way up the slab wherever it
    is farther than that from both contours, extracted by marching cubes strictly inside
    the slab and joined to the contours' own vertices by a strip one frame high.  It
    handles any change of topology and stays closed and manifold; it is not C1 at the
    slices.
``cap``
    Where an object or a hole starts or ends (``1-0``, ``0-1``, and every contour of the
    first and last slice): the region closes within ``cap_height`` (default half the slice
    spacing) by a dome whose trajectories run from each contour vertex to its point on the
    region's medial axis, leaving the contour at the slab's speed and arriving horizontally
    with no bend at either end (:func:`slicerecon.surface.lofting.cap_profile`), then a small flat
    lid.  ``cap="flat"`` closes with the flat region at the contour's
    height; ``cap="none"`` leaves the ends open.

C1 timing: every contour vertex on an interior slice has a trajectory down and one up.  Each
trajectory keeps its 2D path and gets a monotone cubic Hermite timing of arc length against
height; the in-plane speed per unit height at the vertex is the mean of the two slabs'
secant speeds (the Catmull-Rom tangent, clipped to three times the smaller so both timings
stay monotone) where both move the same way, and zero where they move opposite ways (the
contour is at its widest or narrowest: the surface stands vertical there).  Circular
and parabolic paths meet the contours at right angles, so matching that one number makes
the surface tangent-continuous across the slice.
"""

from __future__ import annotations

from concurrent.futures import BrokenExecutor
from dataclasses import dataclass, field

import numpy as np

from ..contours.curves import cumulative_length, orientation, roll_rows, signed_area
from .lofting import (CapProfile, MeshBuilder, combine_speeds, hermite_arclength,
                      loop_params, outward_normals, project_params, quad_strip,
                      region_triangles, shrink_balls, zipper_strip)
from ..errors import SliceReconError
from .pairing import pair_stack
from .volumetric import push_off_zero

__all__ = ["LoftSummary", "LoftError", "loft_stack", "CAP_MODES"]

CAP_MODES = ("smooth", "flat", "none")

#: The b-morph paths a loft can sweep its slabs along; any baseline morph of
#: :data:`slicerecon.morph.morphs.MORPHS` can sweep them too (``baseline`` treatment).
BMORPHS = ("circular", "linear", "parabolic")


@dataclass
class LoftSummary:
    """What the loft did: how many groups took which treatment, and the pairs that were not b-compatible."""

    treatments: dict = field(default_factory=dict)
    events: dict = field(default_factory=dict)
    incompatible: list = field(default_factory=list)  # (k, lower index, upper index, reason)
    repairs: dict = field(default_factory=dict)        # what the check-and-repair changed
    problems: list | None = None                       # what the check found at the end

    def count(self, key: str, n: int = 1) -> None:
        self.treatments[key] = self.treatments.get(key, 0) + n

    def line(self) -> str:
        """One line for the CLI."""
        parts = [f"{v} {k}" for k, v in sorted(self.treatments.items())]
        line = ", ".join(parts) if parts else "nothing lofted"
        if self.repairs:
            line += " (repaired: " + ", ".join(f"{v} {k}" for k, v in self.repairs.items()) + ")"
        return line

    def as_dict(self) -> dict:
        return {"treatments": dict(self.treatments), "events": dict(self.events),
                "not_b_compatible": len(self.incompatible), "repairs": dict(self.repairs),
                "problems": self.problems}


# ------------------------------------------------------------------------------ regions

def _regions_that_end(contours, ending: set):
    """Group ending contours of one slice into regions: a loop with its ending children.

    Returns a list of lists of contour indices, the first being the region's outer loop.
    """
    regions = []
    for i, c in enumerate(contours):
        if i not in ending:
            continue
        if c.parent >= 0 and c.parent in ending:
            continue  # it belongs to its parent's region
        kids = [j for j, d in enumerate(contours) if d.parent == i and j in ending]
        regions.append([i, *kids])
    return regions


def _region_medial(loops):
    """Where each vertex of a region's loops closes to: ``(target, inward)`` per loop.

    The first loop is the region's outer boundary; the others lie inside it.  The target
    of a vertex is the centre of the maximal disk (shrinking ball against every loop) at
    the matching vertex of a smoothed copy of the loops; ``inward`` is the loop's own unit
    normal into the region, along which the cap leaves the vertex.
    """
    from scipy.ndimage import gaussian_filter1d

    from ..contours.curves import normals, segment_lengths

    # the medial axis of a sampled contour grows a branch into every small corner: find the
    # disks on a copy of the loops smoothed in arc length at 0.3 of their equivalent radius
    smoothed = []
    for lp in loops:
        h = float(np.median(segment_lengths(lp, closed=True)))
        size = np.sqrt(abs(signed_area(lp)) / np.pi)
        sig = min(0.3 * size / max(h, 1e-12), len(lp) / 6.0)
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

    from ..contours.curves import segment_lengths

    h = float(np.median(segment_lengths(loop, closed=True)))
    sigma = 0.25 * float(np.median(r)) / max(h, 1e-12)
    if sigma < 0.5 or len(r) < 4:
        return r
    return gaussian_filter1d(r, sigma=min(sigma, len(r) / 4.0), mode="wrap")


# ------------------------------------------------------------------------------ b-morph slabs

@dataclass
class _Slab:
    k: int
    lo: int
    up: int
    bm: object          # BallMap
    traj: object        # Trajectories


@dataclass
class _Trajectories:
    """One 2D path per ball-map pair: lengths, unit directions at both ends, evaluation."""

    path: object

    @property
    def length(self):
        return self.path.length

    @property
    def d0(self):
        return self.path.direction(0.0)

    @property
    def d1(self):
        return self.path.end_dir()

    def at(self, frac):
        """(k, R) uniform arc-length fractions -> (k, R, 2) points."""
        return self.path.point_along(np.clip(frac, 0.0, 1.0))


def _paths(bm, method: str, repaired=None):
    """Trajectories of a ball-map's pairs along the paths of ``method`` (section 4.2).

    ``repaired`` marks pairs of a re-laced stretch (:func:`slicerecon.morph.ballmap.repair_lacing`):
    they have no disk and travel straight.
    """
    from ..morph.paths import make_path

    if repaired is not None and repaired.all():
        return _Trajectories(make_path("linear", bm.p, bm.m, bm.q, normal=bm.normal_p))
    if repaired is None or not repaired.any():
        return _Trajectories(make_path(method, bm.p, bm.m, bm.q, normal=bm.normal_p))
    ok = ~repaired
    return _MixedTrajectories(
        ok, make_path(method, bm.p[ok], bm.m[ok], bm.q[ok], normal=bm.normal_p[ok]),
        make_path("linear", bm.p[repaired], bm.m[repaired], bm.q[repaired],
                  normal=bm.normal_p[repaired]))


class _MixedTrajectories:
    """The b-morph paths for the good pairs, straight ones for the re-laced pairs."""

    def __init__(self, ok, good, straight):
        self.ok, self.good, self.straight = ok, good, straight

    def _merge(self, a, b):
        out = np.empty((len(self.ok),) + np.shape(a)[1:], dtype=float)
        out[self.ok], out[~self.ok] = a, b
        return out

    @property
    def length(self):
        return self._merge(self.good.length, self.straight.length)

    @property
    def d0(self):
        return self._merge(self.good.direction(0.0), self.straight.direction(0.0))

    @property
    def d1(self):
        return self._merge(self.good.end_dir(), self.straight.end_dir())

    def at(self, frac):
        f = np.clip(frac, 0.0, 1.0)
        return self._merge(self.good.point_along(f[self.ok]), self.straight.point_along(f[~self.ok]))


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
    return below_up, above_lo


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
        mine, land, curve = bm.vertex_p, bm.s_q, bm.Q
    else:
        far = beyond[slab.k][slab.lo]
        mine, land, curve = bm.vertex_q, bm.s_p, bm.P
    if not np.isfinite(far).any():
        return sigma1
    cum = cumulative_length(curve, closed=True)
    sel = mine >= 0
    sigma2 = np.full(len(sigma1), np.nan)
    sigma2[mine[sel]] = np.interp(land[sel], cum[:-1], np.nan_to_num(far), period=cum[-1])
    est = 0.5 * (3.0 * sigma1 - sigma2)
    ok = np.isfinite(est) & (np.sign(est) == np.sign(sigma1))
    est = np.sign(sigma1) * np.minimum(np.abs(est), 3.0 * np.abs(sigma1))
    return np.where(ok, est, sigma1)


#: The shape-based pieces blend the two slices' signed distances clipped to plus or minus
#: this many slice spacings.  Unclipped (the textbook shape-based interpolation), a region
#: present on one slice only is drawn out along a ramp whose height grows with the distance
#: from the other slice's contour, up to the far slice at its far edge; clipped, every point
#: farther than two slice spacings from both contours changes sides half-way up the slab,
#: as the nearer slice would say.  Surfaces steeper than that (in-plane travel under two
#: slice spacings per slab) keep the linear blend.  Measured (docs/accuracy.md): the talus,
#: whose lobe grows between two slices, HD95 1.384 -> 1.231 mm at 4 mm slices and
#: 0.392 -> 0.374 mm at 2 mm; no other case changed.  One slice spacing did more on the
#: talus (1.123 mm) but cost the patella's dome 14 % of HD95.
LEVEL_SET_CLIP = 2.0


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
    from ..contours.curves import distance_to_loops, point_in_polygon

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
    :func:`_speeds_key` of :func:`_loft_once`."""
    return ([_level_set_speeds(lp, upper_loops, dz, others_above=True, solid=not hole)
             for lp in lower_loops],
            [_level_set_speeds(lp, lower_loops, dz, others_above=False, solid=not hole)
             for lp in upper_loops])


# the cache keys of what depends on the loops alone (shared by _loft_once and _prefetch)
def _group_key(k, lower, upper):
    return ("group", k, tuple(lower), tuple(upper))


def _speeds_key(k, lower, upper, hole):
    return ("level-set speeds", k, tuple(lower), tuple(upper), hole)


def _medial_key(k, region):
    return ("medial", k, tuple(region))


def _ends(groups, loops, skip=()):
    """``(ends_top, ends_bot)``: per slice, the loops where a region ends above or below
    (the first and last slices', and the ``1-0`` and ``0-1`` events of the slice gaps not
    in ``skip``)."""
    Z = len(loops)
    ends_top = [set() for _ in range(Z)]
    ends_bot = [set() for _ in range(Z)]
    ends_bot[0].update(range(len(loops[0])))
    ends_top[Z - 1].update(range(len(loops[Z - 1])))
    for k, gs in enumerate(groups):
        if k in skip:
            continue
        for g in gs:
            if g.event == "1-0":
                ends_top[k].add(g.lower[0])
            elif g.event == "0-1":
                ends_bot[k + 1].add(g.upper[0])
    return ends_top, ends_bot


#: A slab's default rows follow its trajectories' 3D length up to this many times the
#: rows of a vertical slab.
_MAX_FRAMES_GROWTH = 4


def _default_frames(length, h) -> int:
    """Steps of a piece ``length`` mm long: rows half a sample spacing ``h`` apart, at least
    two.  A b-morph slab's rows hold one vertex per sample of one of its contours, so its
    triangles are about twice as wide as they are tall; with rows a whole sample apart
    (a third of the faces fewer) the slices bent more than the target allows (crease 1.53
    on the tilted ellipsoid at 4 mm, 1.40 on the sphere; ``pipelines/bench_crease.py``)."""
    return max(2, int(round(2.0 * length / h)))


def _slab_frames(slab, dz, h) -> int:
    """Default steps of a b-morph slab: rows half a sample apart along the trajectories.

    The rows of a slab are evenly spaced in height, so where the trajectories travel far
    in the plane (the surface leans towards the horizontal, as near the poles of a
    sphere) the triangles would be taller than they are wide by ``sqrt(1 + (L / dz)^2)``;
    the rows follow the mean 3D length ``sqrt(dz^2 + L^2)`` of the slab's trajectories
    instead, at most ``_MAX_FRAMES_GROWTH`` times the rows of a vertical slab.
    """
    base = _default_frames(dz, h)
    along = float(np.mean(np.hypot(dz, slab.traj.length))) if len(slab.traj.length) else dz
    return int(np.clip(_default_frames(along, h), base, _MAX_FRAMES_GROWTH * base))


def _interp_cyclic(s, s_vertices, values, period):
    return np.interp(s, s_vertices, values, period=period)


#: Two pairs of a slab closer than this many float32 steps (at the slab's largest
#: coordinate) at both ends are one: written to PLY or STL, which hold float32, their rows'
#: vertices would round onto each other (on the frog's skeleton upsampled 2x in-plane, the
#: one-way maps' pairs 1e-5 mm apart made needles whose repairs took three more rounds).
_SAME_PAIR_STEPS = 16.0


def _same_pair_tol(P, Q, z0, z1) -> float:
    """The distance (mm) at or under which two pairs of a slab between ``P`` at ``z0`` and
    ``Q`` at ``z1`` count as one: ``_SAME_PAIR_STEPS`` float32 steps at the largest
    coordinate, or a relative 1e-9 of ``P``'s extent if that is larger."""
    scale = max(float(np.ptp(P, axis=0).max()), 1e-12)
    big = max(float(np.abs(P).max()), float(np.abs(Q).max()), abs(float(z0)), abs(float(z1)))
    return max(1e-9 * scale, _SAME_PAIR_STEPS * float(np.spacing(np.float32(big))))


def _vertex_pairs(vertex, keep):
    """``(k,)`` bool: of the kept pairs whose end on one contour is a vertex of it
    (``vertex >= 0``), one per vertex: the middle of the run of pairs that fan out from it."""
    v = np.where(keep, np.asarray(vertex), -1)
    idx = np.flatnonzero(v >= 0)
    out = np.zeros(len(v), dtype=bool)
    if not idx.size:
        return out
    vals = v[idx]
    start = np.flatnonzero(np.concatenate([[True], vals[1:] != vals[:-1]]))
    end = np.concatenate([start[1:], [len(vals)]])
    out[idx[(start + end - 1) // 2]] = True
    return out


def _bmorph_slab_mesh(builder, slab, ids_lo, ids_up, z0, z1, v_lo, v_up, frames):
    bm, tr = slab.bm, slab.traj
    dz = z1 - z0
    sP = cumulative_length(bm.P, closed=True)
    sQ = cumulative_length(bm.Q, closed=True)
    vP = _interp_cyclic(bm.s_p, sP[:-1], np.abs(v_lo), sP[-1])
    vQ = _interp_cyclic(bm.s_q, sQ[:-1], np.abs(v_up), sQ[-1])
    u = np.arange(1, frames) / frames
    s = hermite_arclength(u, tr.length, vP * dz, vQ * dz)
    frac = np.divide(s, tr.length[:, None], out=np.zeros_like(s), where=tr.length[:, None] > 0)
    xy = tr.at(frac)  # (M, frames-1, 2)
    # pairs that repeat their neighbour (both curves' points the same, as where the one-way
    # maps meet at a crossing, or as good as the same once written) would give zero-area
    # triangles: keep one of each run
    tol = _same_pair_tol(bm.P, bm.Q, z0, z1)
    same = (np.linalg.norm(bm.p - roll_rows(bm.p, 1), axis=1) <= tol) & \
           (np.linalg.norm(bm.q - roll_rows(bm.q, 1), axis=1) <= tol)
    keep = ~same
    if not keep.any():
        keep[0] = True
    heights = z0 + u * dz
    t_lo, t_up = sP[:-1] / sP[-1], sQ[:-1] / sQ[-1]
    t_p, t_q = bm.s_p / sP[-1], bm.s_q / sQ[-1]
    half = len(u) // 2
    lower, upper = _vertex_pairs(bm.vertex_p, keep), _vertex_pairs(bm.vertex_q, keep)
    if half == 0 or min(lower.sum(), upper.sum()) < 3:
        parts = [(xy[keep].transpose(1, 0, 2), heights, t_p[keep], t_q[keep])]
    else:
        # the lower rows follow the trajectories of the lower contour's vertices, the upper
        # rows those of the upper contour's, zipped together at mid-slab (by their positions
        # along P, which both sets keep in order)
        parts = [(xy[lower, :half].transpose(1, 0, 2), heights[:half], t_p[lower], t_p[lower]),
                 (xy[upper, half:].transpose(1, 0, 2), heights[half:], t_p[upper], t_q[upper])]
    _rows_mesh(builder, parts, ids_lo, t_lo, ids_up, t_up, tol=tol)


def _part_close(xy, tol):
    """The rows ``xy (R, k, 2)`` with each two neighbours of a row closer than ``tol`` moved
    apart along the row, each by half the shortfall, to ``tol`` (two trajectories that pass
    that close at one row, their ends further apart: written as float32 they would meet).
    A copy when anything moves."""
    if xy.shape[1] < 3:
        return xy
    nxt = np.roll(xy, -1, axis=1)
    d = np.linalg.norm(nxt - xy, axis=2)
    close = d < tol
    if not close.any():
        return xy
    xy = xy.copy()
    # apart along the pair's own direction, or where the two coincide, along the row there
    # (from the vertex before the pair to the one after it)
    r, i = np.nonzero(close)
    k = xy.shape[1]
    t = nxt[r, i] - xy[r, i]
    row = xy[r, (i + 2) % k] - xy[r, (i - 1) % k]
    flat = d[r, i] <= 1e-3 * tol
    t[flat] = row[flat]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    push = 0.5 * (tol - d[r, i])[:, None] * t
    xy[r, i] -= push
    xy[r, (i + 1) % k] += push
    return xy


def _rows_mesh(builder, parts, ids_lo, t_lo, ids_up, t_up, *, tol):
    """The mesh of one slab from its rows, bottom to top, in ``parts``: each
    ``(xy (R, k, 2), heights (R,), t_below, t_above)``, rows of the same ``k`` trajectories
    joined by quad strips; a zipper strip joins the lower contour to the first part's first
    row, each part's last row to the next part's first, and the last row to the upper
    contour.

    ``t_lo``/``t_up`` are the contours' vertices' arc-length fractions; ``t_below`` and
    ``t_above`` the part's trajectories' cyclic positions for the zipper strips below and
    above it: the first part's ``t_below`` on the lower contour, the last part's
    ``t_above`` on the upper, and between two parts one parameter along both rows.  Two
    neighbours of a row closer than ``tol`` (:func:`_same_pair_tol`) move apart to it
    (:func:`_part_close`).
    """
    below_ids, below_t = ids_lo, t_lo
    for xy, heights, t_below, t_above in parts:
        xy = _part_close(xy, tol)
        rows, pts = [], []
        for r in range(len(heights)):
            pts.append(np.column_stack([xy[r], np.full(xy.shape[1], heights[r])]))
            rows.append(builder.add(pts[-1]))
        for r in range(len(heights) - 1):
            builder.faces(quad_strip(rows[r], rows[r + 1], pts[r], pts[r + 1]))
        builder.faces(zipper_strip(below_ids, below_t, rows[0], t_below))
        below_ids, below_t = rows[-1], t_above
    builder.faces(zipper_strip(below_ids, below_t, ids_up, t_up))


def _baseline_slab_mesh(builder, method, P, Q, ids_lo, ids_up, z0, z1, frames):
    """A slab swept by a baseline morph (section 2): its in-between curves stacked linearly in z.

    The morph's curve at time ``t`` is placed at height ``z0 + t (z1 - z0)`` ("the surface
    created by linearly interpolating the morph curves along the z-axis"), at the same
    ``frames - 1`` inner rows as a b-morph slab; the morph's pairs are joined to the
    contours' own vertices by zipper strips at their arc-length positions on each contour.
    Not C1 across slices: the baselines have no speed to match.

    Raises
    ------
    _FallbackError
        The morph fails on this pair (the caller lofts it shape-based instead).
    """
    from ..errors import SliceReconError
    from ..morph.morphs import correspond

    try:
        mo = correspond(P, Q, method=method, closed=True)
    except (SliceReconError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise _FallbackError(f"{method} morph failed ({exc})") from None
    u = np.arange(1, frames) / frames
    xy = np.asarray(mo.trajectory(u), dtype=float)             # (frames-1, k, 2)
    if not np.all(np.isfinite(xy)) or xy.shape[1] < 3:
        raise _FallbackError(f"{method} morph gave no usable in-between curves")
    # the morph may have turned both curves to run counter-clockwise: follow the contours'
    # own order
    pts_p, pts_q = mo.p, mo.q
    if np.sign(signed_area(mo.P)) != np.sign(signed_area(P)):
        xy, pts_p, pts_q = xy[:, ::-1], pts_p[::-1], pts_q[::-1]
    # pairs that repeat their neighbour at both ends give zero-area triangles: keep one
    tol = _same_pair_tol(P, Q, z0, z1)
    same = np.all(np.linalg.norm(xy - np.roll(xy, 1, axis=1), axis=2) <= tol, axis=0)
    keep = ~same
    if not keep.any():
        keep[0] = True
    _rows_mesh(builder, [(xy[:, keep], z0 + u * (z1 - z0), project_params(pts_p[keep], P),
                          project_params(pts_q[keep], Q))],
               ids_lo, loop_params(P), ids_up, loop_params(Q), tol=tol)


# ------------------------------------------------------------------------------ caps

def _cap_mesh(builder, loops, loop_ids, z, *, top, height, v_loops, mode, spacing, frames,
              fine_first=False, skip=0, medial=None, grid=None):
    """Close a region (outer loop + ending children) above (``top``) or below a slice.

    Returns the kind of cap made: ``"smooth"`` (medial dome), ``"flat"``, or ``"eroded"``
    where the dome's rows would cross (an irregular contour) and the region closes instead
    by the level sets of its eroding signed distance.
    """
    outer_is_hole = signed_area(loops[0]) < 0
    facing_up = top != outer_is_hole
    if mode == "flat":
        _lid(builder, loops, loop_ids, facing_up=facing_up, z=z)
        return "flat"
    rows = None
    if mode != "eroded":
        # the dome leaves the contour at the speed of the slab on the other side; where its
        # rows cross, at a fraction of it (``_DOME_LEADS``), and then the eroded cap
        moving = any(np.any(v) for v in v_loops)
        for lead in (1.0, *_DOME_LEADS) if moving else (1.0,):
            tried = _dome_rows(loops, height=height, v_loops=[lead * v for v in v_loops],
                               spacing=spacing, medial=medial)
            if _rows_nested(loops, tried) and _strips_unfolded(loops, tried):
                rows = tried
                break
    if rows is None:
        _eroded_cap(builder, loops, loop_ids, z, top=top, height=height,
                    h=spacing if grid is None else grid,
                    fine_first=fine_first, frames=frames, skip=skip)
        return "eroded"
    sgn = 1.0 if top else -1.0
    last_ids, last_xy = [], []
    for lp, ids, (xys, rises) in zip(loops, loop_ids, rows):
        prev, prev_pts = ids, np.column_stack([lp, np.full(len(lp), z)])
        for xy, rise in zip(xys, rises):
            pts = np.column_stack([xy, np.full(len(lp), z + sgn * rise)])
            row = builder.add(pts)
            if top:
                builder.faces(quad_strip(prev, row, prev_pts, pts))
            else:
                builder.faces(quad_strip(row, prev, pts, prev_pts))
            prev, prev_pts = row, pts
        last_ids.append(prev)
        last_xy.append(prev_pts[:, :2])
    # the rows are level, one height for every loop: the last row's is the lid's
    _lid(builder, last_xy, last_ids, facing_up=facing_up, z=float(prev_pts[0, 2]))
    return "smooth"


#: A dome whose rows cross when it leaves its contour at the full speed of the slab on the
#: other side tries these fractions of it before the eroded cap.
_DOME_LEADS = (0.5, 0.25)


def _dome_rows(loops, *, height, v_loops, spacing, medial=None):
    """Rows of a medial dome: per loop, a list of ``(n, 2)`` row positions and their rises.
    ``medial``: :func:`_region_medial` of ``loops`` when known."""
    med = _region_medial(loops) if medial is None else medial
    reach_all = np.concatenate([np.linalg.norm(t - lp, axis=1) for (t, _), lp in zip(med, loops)])
    rows_n = int(np.clip(np.ceil(max(height, np.percentile(reach_all, 90)) / spacing), 2, 32))
    tau_max = 0.92
    tau = tau_max * np.arange(1, rows_n + 1) / rows_n
    out = []
    reaches = [np.linalg.norm(target - lp, axis=1) for lp, (target, _) in zip(loops, med)]
    # one set of heights for every loop of the region: its rows and its lid are level
    sizes = np.cumsum([len(lp) for lp in loops])[:-1]
    travels, rise = _level_rows(tau, np.concatenate(reaches), height,
                                np.concatenate([np.abs(v) for v in v_loops]) * height)
    for lp, (target, inward), reach, travel in zip(loops, med, reaches,
                                                   np.split(travels, sizes)):
        # in the plane: the quadratic Bezier that leaves the vertex along its own normal
        # and ends at its target, at parameter travel / reach
        ctrl = lp + inward * (0.5 * reach)[:, None]
        w = np.divide(travel, reach[:, None], out=np.zeros_like(travel), where=reach[:, None] > 0)
        xys = [(1 - w[:, r:r + 1]) ** 2 * lp + 2 * w[:, r:r + 1] * (1 - w[:, r:r + 1]) * ctrl
               + w[:, r:r + 1] ** 2 * target for r in range(travel.shape[1])]
        out.append((xys, rise))
    return out


def _level_rows(tau, reach, height, lead):
    """Travel ``(k, r')`` and common heights ``(r',)`` of a dome's horizontal rows, ``r' <= r``.

    Row ``r`` lies at the least of the vertices' :func:`cap_profile` rises at ``tau[r]``, and
    each vertex's point on it is where its own profile reaches that height
    (:func:`cap_travel_at_rise`), so every vertex leaves its contour at its own slab's
    speed.  (With one vertex's heights for all, the others' first rows left at the wrong
    slope: on the tilted ellipsoid at 4 mm the bottom slice bent 2.7 times its
    neighbouring rows.)  Being the least, that height is one each profile reaches by
    ``tau[r]``, so a vertex's points move inward row by row and never pass its own point at
    ``tau[r]``, short of the medial axis where rows pinch.  The rows end with the first one
    at ``height``, through the ends of the fillets; the lid closes the flat runs inside it.
    (Rows on the flat runs, each vertex at its own ``tau[r]``, jumped there from the rows
    just below in one nearly flat strip, which folded on the talus at 8 mm.)
    """
    profile = CapProfile(reach, height, lead)
    travel, rise = profile.at(tau)
    heights = rise.min(axis=0)
    flat = heights >= height * (1.0 - 1e-12)
    keep = int(np.argmax(flat)) + 1 if flat.any() else len(tau)
    heights = heights[:keep]
    heights[flat[:keep]] = height
    return np.minimum(profile.travel_at_rise(heights), travel[:, :keep]), heights


def _rows_nested(loops, rows) -> bool:
    """Whether every row of a dome bounds a valid region inside the one before it."""
    from shapely.geometry import Polygon

    def region(level):
        outer = Polygon(level[0])
        if not outer.is_valid:
            return None
        holes = [Polygon(x) for x in level[1:]]
        if any(not h.is_valid or not outer.contains(h) for h in holes):
            return None
        for i in range(len(holes)):
            for j in range(i + 1, len(holes)):
                if holes[i].intersects(holes[j]):
                    return None
        out = outer
        for h in holes:
            out = out.difference(h)
        return out

    prev = region(list(loops))
    if prev is None:
        return False
    n_rows = len(rows[0][0])
    for r in range(n_rows):
        cur = region([xys[r] for xys, _ in rows])
        if cur is None or cur.is_empty:
            return False
        if not prev.buffer(1e-9 * max(1.0, np.sqrt(prev.area))).contains(cur):
            return False
        prev = cur
    return True


def _strips_unfolded(loops, rows) -> bool:
    """Whether every triangle of a dome's strips, as :func:`quad_strip` will split them, turns
    the loop's way seen from above.  Rows that nest can still have a vertex's path cross its
    neighbour's between them; where the rows are nearly level (under the top) that strip
    folds onto itself with no region test seeing it (5 faces on an irregular contour).
    The region lies left of its loops where the outer one runs counter-clockwise (an
    object's end), right of them where it runs clockwise (a hole's end)."""
    way = 1.0 if signed_area(loops[0]) > 0 else -1.0
    for lp, (xys, rises) in zip(loops, rows):
        n = len(lp)
        ids = np.arange(n)
        lo, z_lo = np.asarray(lp, float), 0.0
        for xy, z in zip(xys, rises):
            T = quad_strip(ids, ids + n, np.column_stack([lo, np.full(n, z_lo)]),
                           np.column_stack([xy, np.full(n, z)]))
            P = np.vstack([lo, xy])
            if not np.all(way * orientation(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]) > 0):
                return False
            lo, z_lo = xy, z
    return True


def _eroded_cap(builder, loops, loop_ids, z, *, top, height, h, frames, fine_first=False,
                skip=0):
    """Cap by erosion: the level sets of the region's signed distance less a growing offset.

    At height ``u * height`` the cap's cross-section is the region eroded by
    ``d(u) = D (1 - sqrt(1 - u^2))`` (``D`` the region's largest inscribed radius): the
    profile of a quarter ellipse, vertical at the contour and flat at the top.  Marching
    cubes extracts it, so it is embedded whatever the contour's shape; the ring one frame
    above the contour is joined to the contour's own vertices.
    """
    def on_grid(g):
        return any(_eroded_cap_on_grid(builder, loops, loop_ids, z, top=top, height=height,
                                       h=g, nf=nf) for nf in (max(4, frames), max(16, 4 * frames)))

    if not _on_ladder(builder, _grid_ladder(loops, h, fine_first, skip=skip), skip, on_grid):
        raise _FallbackError("eroded cap: the level sets do not match the contours")


def _eroded_cap_on_grid(builder, loops, loop_ids, z, *, top, height, h, nf):
    from skimage.measure import marching_cubes

    xs, ys, X, Y = _grid_around(loops, h)
    f0 = _sdf(loops, X, Y, h)
    D = float(f0.max())
    u = np.arange(1, nf + 1) / nf
    d = D * (1.0 - np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0)))
    field = f0[None] - d[:, None, None]
    field[-1] = np.minimum(field[-1], -h)  # closed at the top
    push_off_zero(field, _LEVEL_SET_PUSH * h)
    if not (field[0] > 0).any():
        return False
    verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(height / nf, h, h),
                                        allow_degenerate=False)
    dzs = verts[:, 0] + height / nf
    V = np.column_stack([verts[:, 2] + xs[0], verts[:, 1] + ys[0],
                         z + dzs if top else z - dzs])
    F = faces.astype(np.intp)
    if not top:
        F = F[:, ::-1]  # mirrored in z
    if signed_area(loops[0]) < 0:
        F = F[:, ::-1]  # a cavity: the solid is outside the loops
    try:
        rings = _boundary_loops(F)
    except _FallbackError:
        return False
    match = _match_rings(V, rings, loops)
    if match is None:
        return False
    base = builder.add(V)[0]
    builder.faces(F + base)
    for ring, c in zip(rings, match):
        _join_ring(builder, V[ring], ring + base, loops[c], loop_ids[c], ring_above=top)
    return True


def _lid(builder, loops_xy, loop_ids, *, facing_up, z):
    """Flat triangulation, at height ``z``, of a region bounded by an outer loop and loops
    inside it.

    Ear clipping (``manifold3d.triangulate``) on the loops' own corners, then Lawson's
    flips to the region's constrained Delaunay triangulation (:func:`.lofting.delaunay_flips`); a
    region of one loop that is star-shaped from its centroid is instead fanned from a new
    vertex there when that gives the smaller largest angle.  Ear clipping alone left
    slivers wherever the loop runs nearly straight through close corners (an ear of three
    of them), as a dome's last row does where it pinches towards the medial axis: the
    lids of the synthetic shapes at 4 mm had up to 82 faces with an angle over 170 degrees
    (the standing torus's annuli), at which vertex pymeshlab's mixed area (so its
    curvature) parted from libigl's.  The flips leave none over 170 in those lids, at
    2, 4 and 8 mm; a fan still does better on a disk of bunched corners (the sphere's).
    """
    polys, ids, tri = region_triangles(loops_xy, loop_ids)
    corners = np.vstack(polys)
    allids = np.concatenate(ids)[tri]  # counter-clockwise from +z: normal up
    if len(polys) == 1:
        fan, centre = _fan(polys[0])
        pts = np.vstack([polys[0], centre[None]])
        if fan is not None and _largest_angle(pts, fan) < _largest_angle(corners, tri):
            c = builder.add(np.array([[centre[0], centre[1], z]]))
            allids = np.concatenate([ids[0], c])[fan]
    builder.faces(allids if facing_up else allids[:, ::-1])


def _fan(poly):
    """``(triangles, centre)``: the fan of a counter-clockwise loop from its area centroid
    (index ``len(poly)``), or ``(None, centre)`` where a triangle of it would not be
    counter-clockwise (the loop is not star-shaped from there), as for a loop of no area
    (whose centroid is undefined: ``centre`` is then its vertices' mean)."""
    p, q = poly, roll_rows(poly, -1)
    w = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    twice_area = np.sum(w)
    if not twice_area > 0.0:
        return None, np.mean(poly, axis=0)
    centre = np.array([np.sum((p[:, 0] + q[:, 0]) * w), np.sum((p[:, 1] + q[:, 1]) * w)]) / (
        3.0 * twice_area)
    if not np.all(orientation(centre[None], p, q) > 0.0):
        return None, centre
    n = len(poly)
    i = np.arange(n)
    return np.column_stack([i, (i + 1) % n, np.full(n, n)]), centre


def _largest_angle(pts, tri) -> float:
    """The largest corner angle (degrees) of the 2D triangles ``tri`` of ``pts``
    (:func:`slicerecon.mesh.geometry.corner_angles`, faces with coincident corners left out)."""
    from ..mesh.geometry import corner_angles

    return float(np.nanmax(corner_angles(np.column_stack([pts, np.zeros(len(pts))]), tri)))


# ------------------------------------------------------------------------------ fallback slab

def _grid_around(loops, h):
    """A grid of spacing ``h`` over the loops' bounding box grown by three cells:
    ``xs (nx,), ys (ny,)`` and their ``(ny, nx)`` meshgrid ``X, Y``."""
    allp = np.vstack(loops)
    lo, hi = allp.min(0) - 3 * h, allp.max(0) + 3 * h
    xs = np.arange(lo[0], hi[0] + h, h)
    ys = np.arange(lo[1], hi[1] + h, h)
    X, Y = np.meshgrid(xs, ys)
    return xs, ys, X, Y


def _sdf(loops, X, Y, h, *, inside=None, where=None):
    """Signed distance (positive inside any loop, even-odd) on the grid points.

    The distance is exact to the loops' edges next to each grid point's nearest vertex
    (a KD-tree on the vertices, then the two adjacent edges), which is the distance to the
    polyline wherever the nearest edge touches the nearest vertex.  ``h`` is unused but
    kept for the callers' symmetry.  ``inside`` (the grid's even-odd inside test, computed
    here if not given) and ``where``, a ``(ny, nx)`` bool mask: the distance is computed only
    there, and elsewhere the field is plus or minus the grid's diagonal (more than any
    distance on it) by the side (see :func:`_band`).
    """
    from scipy.spatial import cKDTree

    if inside is None:
        inside = _inside_even_odd(loops, X[0], Y[:, 0])
    far = float(np.hypot(np.ptp(X), np.ptp(Y))) + 1.0
    out = np.where(inside, far, -far)
    sel = np.ones(X.shape, dtype=bool) if where is None else where
    pts = np.column_stack([X[sel], Y[sel]])
    verts = np.vstack(loops)
    base = np.concatenate([[0], np.cumsum([len(lp) for lp in loops])])
    owner = np.concatenate([np.full(len(lp), i) for i, lp in enumerate(loops)])
    idx = np.arange(len(verts))
    nxt = np.where(idx + 1 < base[owner + 1], idx + 1, base[owner])
    prv = np.where(idx - 1 >= base[owner], idx - 1, base[owner + 1] - 1)
    _, j = cKDTree(verts).query(pts)
    ex, ey = verts[nxt, 0] - verts[:, 0], verts[nxt, 1] - verts[:, 1]  # edge i -> nxt[i]
    ee = np.maximum(ex * ex + ey * ey, 1e-300)
    px, py = pts[:, 0], pts[:, 1]
    best = None
    for a in (j, prv[j]):  # the edges leaving the nearest vertex and arriving at it
        ax, ay, bx, by = verts[a, 0], verts[a, 1], ex[a], ey[a]
        rx, ry = px - ax, py - ay
        t = np.clip((rx * bx + ry * by) / ee[a], 0.0, 1.0)
        d = np.hypot(rx - t * bx, ry - t * by)
        best = d if best is None else np.minimum(best, d)
    out[sel] = np.where(inside[sel], best, -best)
    return out


def _band(m0, m1):
    """``(ny, nx)`` bool: the grid points where a blend of the two slices' signed distances
    can take part in marching cubes.

    A cube edge of the blended field changes sign only between two points on either side of
    one slice's boundary (4-neighbours with different inside tests) or at a point inside one
    slice and outside the other; every corner of a cube that holds such an edge lies within
    one step (8-neighbours) of it.  Elsewhere every cube has one sign at all its corners and
    only the sign of the field matters, so the distances are needed on this band alone.
    """
    from scipy import ndimage

    edge = np.zeros(m0.shape, dtype=bool)
    for m in (m0, m1):
        dx = m[:, 1:] != m[:, :-1]
        dy = m[1:, :] != m[:-1, :]
        edge[:, 1:] |= dx
        edge[:, :-1] |= dx
        edge[1:, :] |= dy
        edge[:-1, :] |= dy
    return ndimage.binary_dilation(edge | (m0 != m1), structure=np.ones((3, 3), dtype=bool))


def _inside_even_odd(loops, xs, ys) -> np.ndarray:
    """``(ny, nx)`` bool: which points of the grid ``xs`` x ``ys`` lie inside an odd number
    of the loops (the region they bound, holes and all), by one scanline pass.

    Every loop edge is crossed with every grid row it spans (half-open in y, so a vertex on
    a row counts once); a point is inside when an odd number of crossings on its row lie
    strictly to its left.  ``O((grid + crossings) log crossings)`` with no loop over rows.
    """
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    A = np.vstack(loops)
    B = np.vstack([roll_rows(lp, -1) for lp in loops])
    ylo, yhi = np.minimum(A[:, 1], B[:, 1]), np.maximum(A[:, 1], B[:, 1])
    # rows j with ylo <= ys[j] < yhi: a contiguous run per edge (ys is increasing)
    j0 = np.searchsorted(ys, ylo, side="left")
    j1 = np.searchsorted(ys, yhi, side="left")
    n = np.maximum(j1 - j0, 0)
    if n.sum() == 0:
        return np.zeros((len(ys), len(xs)), dtype=bool)
    edge = np.repeat(np.arange(len(A)), n)
    row = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(j0, n)
    a, b = A[edge], B[edge]
    t = (ys[row] - a[:, 1]) / (b[:, 1] - a[:, 1])
    xc = a[:, 0] + t * (b[:, 0] - a[:, 0])
    # crossings sorted by (row, x); a grid point's count is a search on the same key
    span = float(max(xs[-1] - xs[0], 0.0) + 4.0 * max(np.ptp(A[:, 0]), 1.0) + 1.0)
    base = min(float(xs[0]), float(A[:, 0].min())) - 1.0
    key = row * span + (xc - base)
    key.sort()
    gk = np.arange(len(ys))[:, None] * span + (xs[None, :] - base)
    before_row = np.searchsorted(key, np.arange(len(ys)) * span, side="left")
    count = np.searchsorted(key, gk, side="left") - before_row[:, None]
    return (count % 2).astype(bool)


def _boundary_loops(F):
    """Directed boundary loops of an oriented mesh with manifold boundary: list of vertex-id arrays."""
    from ..mesh.checks import _edge_table

    F = np.asarray(F)
    m = len(F)
    he, eid, _, count = _edge_table(F, int(F.max()) + 1 if m else 1)
    h = np.flatnonzero(count[eid] == 1)  # half-edge 3 f + k: corner k -> k + 1 of face f
    b = he[h[np.argsort((h % 3) * m + h // 3, kind="stable")]]  # by corner, then face
    if len(np.unique(b[:, 0])) != len(b):
        raise _FallbackError("boundary of the shape-based slab is not manifold")
    nxt = dict(zip(b[:, 0].tolist(), b[:, 1].tolist()))
    loops, seen = [], set()
    for start in b[:, 0].tolist():
        if start in seen:
            continue
        lp = [start]
        seen.add(start)
        cur = nxt[start]
        while cur != start:
            lp.append(cur)
            seen.add(cur)
            cur = nxt[cur]
        loops.append(np.array(lp))
    return loops


class _FallbackError(RuntimeError):
    pass


class LoftError(SliceReconError):
    """A group of contours the loft could not mesh (slices and treatment named)."""


def _shape_based_slab(builder, lo_loops, lo_ids, up_loops, up_ids, z0, z1, *, is_hole, h,
                      frames, fine_first=False, skip=0, near=False):
    """Shape-based slab between two sets of loops, joined to their vertices; see module notes.

    ``near``: the first and last levels sit at 5 % of a step from the contours (then 1 %)
    instead of one step, so the strips that join them to the contours are thin and the
    level set does the change of shape (the repair of a slab whose strips fold, as between
    two thin slits that slide along each other).
    """
    deltas = _NEAR_RING_DELTAS if near else _RING_DELTAS
    made = _on_ladder(builder, _grid_ladder(lo_loops + up_loops, h, fine_first, skip=skip), skip,
                      lambda g: _shape_based_slab_on_grid(builder, lo_loops, lo_ids, up_loops,
                                                          up_ids, z0, z1, is_hole=is_hole, h=g,
                                                          frames=frames, deltas=deltas))
    if not made:
        raise _FallbackError("shape-based slab: the level set does not match the contours")
    return made


def _on_ladder(builder, ladder, skip, make):
    """Make a level-set piece on the grids of ``ladder`` in turn (``make(g)`` adds it to
    ``builder`` and returns something true, or adds nothing and returns something false):
    what the first grid that meshes it returns, or, for a repair (``skip``), the grid after
    the first ``skip`` that mesh it, whose pieces are rolled back; false when none does."""
    passed = 0
    for g in ladder:
        mark = builder.mark()
        made = make(g)
        if made:
            if passed == skip:
                return made
            builder.rollback(mark)  # a repair: a grid finer than the one that worked
            passed += 1
    return 0


def _grid_ladder(loops, h, fine_first=False, skip=0):
    """Grid spacings to try for a level-set piece, coarse to fine: the stack's grid ``h``,
    then grids halving towards the one fine enough to resolve the smallest loop (half its
    equivalent radius) and the narrowest gap between two loops, then that one and half of
    it, never finer than a quarter of ``h``.  A piece whose loops are all sampled coarser
    than ``h`` tries first a grid of its own sample spacing (the finest of its loops', each
    loop's median), up to ``2 h``.  With ``skip`` (the repair of a piece that met its
    neighbours badly) the ladder gets one more grid, half its finest: the callers pass over
    the first ``skip`` grids that mesh the piece and take the next one."""
    from scipy.spatial import cKDTree

    from ..contours.curves import segment_lengths

    need = min(np.sqrt(abs(signed_area(lp)) / np.pi) for lp in loops) * 0.5
    if len(loops) > 1:
        pts = np.vstack(loops)
        owner = np.concatenate([np.full(len(lp), i) for i, lp in enumerate(loops)])
        d, j = cKDTree(pts).query(pts, k=min(8, len(pts)))
        other = owner[j] != owner[:, None]
        if other.any():
            need = min(need, 0.5 * float(d[other].min()))
    fine = float(np.clip(need, h / 4.0, h))
    # the sample spacing first (as many faces as marching cubes would make), finer only
    # where the level set at that grid does not match the contours
    ladder = [h]
    for g in (fine, fine / 2.0):
        g = max(g, h / 4.0)
        if g < ladder[-1] * 0.999:
            ladder.append(g)
    if fine_first:
        ladder = ladder[1:] + ladder[:1]
    else:
        # between the stack's grid and the fine one, grids halving towards it (each at
        # least 1.5 times it): a piece that fails on the stack's grid only where two loops
        # nearly touch mostly meshes at half of it (the frog skeleton's groups: 63 of 69
        # such pieces, 0.52 M faces where the fine grid gave 1.21 M)
        halves = []
        g = h / 2.0
        while len(ladder) > 1 and g >= ladder[1] * 1.5:
            halves.append(g)
            g /= 2.0
        ladder = ladder[:1] + halves + ladder[1:]
        # loops are sampled by their size (contours._loop_spacings: one to two pixels), so
        # a piece whose loops are all large starts on a grid of up to two pixels
        seg = min(float(np.median(segment_lengths(lp, closed=True))) for lp in loops)
        if seg > h * 1.001:
            # the piece's own coarser grid first; where it fails, the ladder as above (in
            # its place, the finer rungs gave the frog skeleton's groups up to 10x the faces)
            ladder = [min(seg, 2.0 * h)] + ladder
    if skip:
        ladder.append(max(min(ladder) / 2.0, h / 8.0))
    return ladder


#: A level-set piece's field (and an eroded cap's) is kept this fraction of a grid step off
#: zero at every node before marching cubes (:func:`.volumetric.push_off_zero`), which
#: moves its surface by at most that much in the plane.  A crossing nearly on a node puts
#: several marching-cubes vertices next to it, and their triangles are needles and
#: slivers: at 1e-4 of a step, on the frog's stomach, duodenum and nerve, 30 796 faces had
#: an angle under 5 degrees and 1 103 one over 170; at 0.15, 3 034 and 173.  Over the
#: accuracy cases the circular loft's faces over 170 degrees went from 101 to 6, its mean
#: distance moved by less than 0.002 mm and its HD95 by -0.019 to +0.003 mm.
_LEVEL_SET_PUSH = 0.15


#: Heights (in steps of the slab) of a level-set piece's first and last levels, tried in
#: turn until its rings match the contours: one step, then closer and closer.
_RING_DELTAS = (1.0, 0.25, 0.05, 0.01)
_NEAR_RING_DELTAS = (0.05, 0.01)

#: A level-set piece's first and last levels stand at least this fraction of a step off
#: the slices, whatever delta (:data:`_RING_DELTAS`) gave their shapes.  The marching-cubes
#: mesh is mapped to z level by level, affinely between two levels (each face lies between
#: two), so it stays embedded, and a ring a hundredth of a step above its contour, nearly
#: on it, made the strip that joins them of slivers: its triangles' third corners lay
#: almost on their contour edges (on the frog, 15 199 of the stomach's 15 662 faces with an
#: angle over 170 degrees, and 6029 of the duodenum's 6096).
_RING_LIFT = 0.5


def _shape_based_slab_on_grid(builder, lo_loops, lo_ids, up_loops, up_ids, z0, z1, *,
                              is_hole, h, frames, deltas=_RING_DELTAS):
    from skimage.measure import marching_cubes

    xs, ys, X, Y = _grid_around(lo_loops + up_loops, h)
    m0, m1 = _inside_even_odd(lo_loops, xs, ys), _inside_even_odd(up_loops, xs, ys)
    band = _band(m0, m1)
    f0 = _sdf(lo_loops, X, Y, h, inside=m0, where=band)
    f1 = _sdf(up_loops, X, Y, h, inside=m1, where=band)
    dz = z1 - z0
    # clipped to LEVEL_SET_CLIP slice spacings: the sign of each field, hence the band, is
    # unchanged
    clip = LEVEL_SET_CLIP * abs(dz)
    f0, f1 = np.clip(f0, -clip, clip), np.clip(f1, -clip, clip)
    nf = max(3, frames)
    # the first and last levels close to the contours, so that a small contour still has
    # its own ring there before the blend closes it; tried nearer and nearer
    for delta in (d / nf for d in deltas):
        u = np.concatenate([[delta], np.arange(1, nf) / nf, [1.0 - delta]])
        u = np.unique(u[(u >= delta) & (u <= 1.0 - delta)])
        # drop levels that repeat a neighbour up to round-off (1 - 1/nf against
        # (nf - 1)/nf): two levels an ulp apart give coincident vertices
        u = u[np.concatenate([[True], np.diff(u) > 1e-9])]
        field = (1 - u)[:, None, None] * f0[None] + u[:, None, None] * f1[None]
        push_off_zero(field, _LEVEL_SET_PUSH * h)
        if not field.min() < 0.0 < field.max():
            continue  # loops too small for this grid: no level set at all
        verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(1.0, h, h),
                                            allow_degenerate=False)
        # the end levels have the shapes of the blend at u[0] and u[-1] but stand at least
        # _RING_LIFT of a step off the slices (see there)
        w = u.copy()
        w[0], w[-1] = max(u[0], _RING_LIFT / nf), min(u[-1], 1.0 - _RING_LIFT / nf)
        zv = z0 + dz * np.interp(verts[:, 0], np.arange(len(u)), w)
        V = np.column_stack([verts[:, 2] + xs[0], verts[:, 1] + ys[0], zv])
        # with the vertices' axes reversed to (x, y, z), scikit-image's winding faces towards
        # lower field: out of the loops' interiors (tests check the winding of every piece)
        F = faces.astype(np.intp)
        try:
            loops = _boundary_loops(F)
        except _FallbackError:
            continue
        zb, zt = z0 + dz * w[0], z0 + dz * w[-1]
        bot = [lp for lp in loops if abs(V[lp[0], 2] - zb) < 1e-9 * max(dz, 1)]
        top = [lp for lp in loops if abs(V[lp[0], 2] - zt) < 1e-9 * max(dz, 1)]
        if len(bot) + len(top) != len(loops):
            continue
        mb = _match_rings(V, bot, lo_loops, tol=2.0 * h)
        mt = _match_rings(V, top, up_loops, tol=2.0 * h)
        if mb is None or mt is None:
            continue
        if is_hole:
            F = F[:, ::-1]
        base = builder.add(V)[0]
        builder.faces(F + base)
        for ring, c in zip(bot, mb):
            _join_ring(builder, V[ring], ring + base, lo_loops[c], lo_ids[c], ring_above=True)
        for ring, c in zip(top, mt):
            _join_ring(builder, V[ring], ring + base, up_loops[c], up_ids[c], ring_above=False)
        return nf
    return 0


def _match_rings(V, rings, loops, *, tol=np.inf):
    """Assign each ring to the loop it runs along (a bijection), or None.

    None also when a ring lies further than ``tol`` (mean distance of its vertices to the
    loop's polyline) from its loop: a ring that belongs to another part of the level set, as
    where one loop has already closed at this level and another has split, would be zipped
    across the region.  The rings are assigned by their mean distance to the loops'
    vertices (a KD-tree each), which is never less; on loops sampled two pixels apart it is
    up to a pixel more, so it would turn away a ring that runs along its loop on a grid of
    a quarter pixel (tol half a pixel).
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    from ..contours.curves import closest_points

    if len(rings) != len(loops):
        return None
    # every ring's vertices against each loop's tree in one query (the same distances as
    # ring by ring, and the same means: each ring's own slice); a whole slice gap with
    # tens of loops took thousands of small queries
    pts = V[np.concatenate(rings), :2]
    cuts = np.cumsum([len(ring) for ring in rings])[:-1]
    cost = np.empty((len(rings), len(loops)))
    for c, lp in enumerate(loops):
        cost[:, c] = [d.mean() for d in np.split(cKDTree(lp).query(pts)[0], cuts)]
    r, c = linear_sum_assignment(cost)
    far = cost[r, c] > tol  # to the vertices: the polyline may still be near enough
    if any(closest_points(V[rings[i], :2], loops[j])[1].mean() > tol
           for i, j in zip(r[far], c[far])):
        return None
    out = np.empty(len(rings), dtype=int)
    out[r] = c
    return out


def _join_ring(builder, V, ring_ids, loop, loop_ids, *, ring_above):
    """``V`` is ``(k, 3)``: the ring's own positions, in ring order."""
    """Zipper strip between a marching-cubes ring and a contour's own vertices."""
    pts = V[:, :2]
    if (signed_area(pts) > 0) != (signed_area(loop) > 0):
        ring_ids, pts = ring_ids[::-1], pts[::-1]
    t_loop = loop_params(loop)
    t_ring = project_params(pts, loop, loop_t=t_loop)
    if ring_above:
        builder.faces(zipper_strip(loop_ids, t_loop, ring_ids, t_ring))
    else:
        builder.faces(zipper_strip(ring_ids, t_ring, loop_ids, t_loop))


# ------------------------------------------------------------------------------ the loft

def loft_stack(stack, *, method: str = "circular", frames: int | None = None,
               cap: str = "smooth", cap_height: float | None = None, progress: bool = False,
               fine_grids: bool = False, repair: bool = True, max_rounds: int = 5,
               relace: bool = True, workers: int = 1):
    """Loft one closed surface through every contour of a stack.

    Parameters
    ----------
    stack : StackContours
        Contours of one label (frame mm, outer loops CCW, holes CW).
    method : str
        Trajectory path of the b-morph slabs: ``"circular"`` (default), ``"linear"`` or
        ``"parabolic"``; or a baseline morph (``"li"``, ``"cp"``, ``"ci"``, ``"lb"``,
        ``"hp"``) that sweeps every ``1-1`` slab instead.
    frames : int, optional
        Number of in-between steps per slab (rows of vertices per slab is ``frames - 1``).
        By default each b-morph slab takes rows half a sample spacing ``h`` apart along its
        trajectories (``round(2 sqrt(dz^2 + L^2) / h)`` for their mean in-plane length
        ``L``, between ``round(2 dz / h)`` and four times that) and every other piece
        ``max(2, round(2 dz / h))``.  A slab's rows hold one vertex per sample of one of
        its contours, so its triangles are about twice as wide as they are tall (rows a
        whole sample apart bent the slices past the crease target).
    cap : {"smooth", "flat", "none"}
        How regions close where an object or a hole starts or ends.
    cap_height : float, optional
        Height of a smooth cap in mm; default half the slice spacing.
    progress : bool
        Show a progress bar over the slice gaps.
    fine_grids : bool
        Mesh the level-set pieces (shape-based slabs, eroded caps) on the finest grid
        first rather than on the sample spacing first: more faces, and a second chance
        where the coarse pieces meet their neighbours badly.
    repair : bool
        Check the surface (:func:`slicerecon.mesh.checks.problem_faces`: open, non-manifold,
        misoriented, degenerate or self-intersecting faces) and re-make each piece that
        holds a problem another way, then check again, for up to ``max_rounds`` rounds: a
        circular or parabolic b-morph slab is made straight (the linear b-morph of the same
        lacing), then shape-based; a baseline slab goes shape-based; a shape-based slab
        takes its first and last levels near the contours, then moves one rung down its
        grid ladder; a smooth cap becomes eroded, then moves one rung down its grid ladder,
        then becomes flat; a piece at the end of its ladder hands its slice gap to one
        shape-based slab of every loop on both slices.
        ``summary.repairs`` counts what was changed and ``summary.problems`` lists what is
        left (empty when the surface passes).
    max_rounds : int
        Rounds of checking with ``repair`` (each re-lofts the stack and re-checks it).
    relace : bool
        A ``1-1`` pair that fails the b-compatibility check only on short stretches (at
        most a quarter of either contour) is still b-morphed: the stretches are re-laced
        in order along both contours and their pairs travel straight
        (:func:`slicerecon.morph.ballmap.repair_lacing`; treatment ``b-morph, re-laced
        locally``).  ``False`` lofts every such pair shape-based.
    workers : int
        Worker processes for the pieces that need no other piece (the ball-maps of the
        ``1-1`` pairs, the shape-based pieces, the level-set speeds, the caps' medial
        targets) and for the self-intersection test of the check.  Used on a stack of at
        least ``_POOL_MIN_VERTICES`` contour vertices (below that, starting the processes
        costs more than they save); the surface is the same, bit for bit, whatever the count.

    Returns
    -------
    V : (n, 3) float
        Frame mm.
    F : (m, 3) int
        Outward faces.
    summary : LoftSummary
    """
    pool = _piece_pool(stack, workers)
    try:
        out = _loft_rounds(stack, method=method, frames=frames, cap=cap,
                           cap_height=cap_height, progress=progress, fine_grids=fine_grids,
                           repair=repair, max_rounds=max_rounds, relace=relace, pool=pool)
    except BaseException:
        if pool is not None:  # an error or Ctrl-C: the workers stop now
            from ..workers import stop

            stop(pool)
        raise
    if pool is not None:
        pool.shutdown()
    return out


def _loft_rounds(stack, *, method, frames, cap, cap_height, progress, fine_grids, repair,
                 max_rounds, relace, pool):
    """:func:`loft_stack`'s rounds of lofting and checking; ``pool`` an executor or None."""
    from ..mesh.checks import check_mesh, problem_faces

    overrides = _Overrides()
    cache: dict = {}  # what does not change between repair rounds: ball-maps, level-set pieces
    if pool is not None and method in BMORPHS:
        try:
            _prefetch(stack, pool, cache, frames=frames, cap=cap, fine_grids=fine_grids,
                      local_repair=relace, progress=progress)
        except BrokenExecutor as exc:
            pool = _pool_broke(exc)  # what came back is in the cache; the rest is made here
    summary = None
    last = previous = None
    was_bad: set = set()
    rounds = max(1, int(max_rounds)) if repair else 1
    round_ = tries = 0
    while round_ < rounds:
        tries += 1
        made_by: dict = {}
        try:
            V, F, summary, keys, owner = _loft_once(
                stack, method=method, frames=frames, cap=cap, cap_height=cap_height,
                progress=progress and tries == 1, fine_grids=fine_grids, overrides=overrides,
                cache=cache, local_repair=relace, made_by=made_by)
        except _PieceFailed as exc:
            # a piece that cannot be meshed its way at all: the next treatment on its ladder,
            # without spending a round of checking (bounded: each piece's ladder is short)
            if repair and tries < 4 * rounds and _escalate_failed(exc.key, overrides, cap=cap,
                                                                  n_slices=len(stack)):
                continue
            if last is None:
                raise
            V, F, summary = last  # a repair that cannot be made: keep what the last round made
            break
        round_ += 1
        last = (V, F, summary)
        summary.repairs = {k: v for k, v in _repair_counts(overrides).items() if v}
        if not repair:
            return V, F, summary
        # after the first round only the pieces that moved can cross anything new
        signature = _piece_signatures(V, F, owner, keys, made_by)
        moved_faces = None
        if previous is not None:
            # the pieces that moved, and those that held a problem last round (one that could
            # not be changed still crosses what it crossed); the rest was checked clean, so
            # only pairs with a face of these can cross
            moved = [i for i, key in enumerate(keys)
                     if previous.get(key) != signature[key] or key in was_bad]
            moved_faces = np.isin(owner, moved) | (owner < 0)
        previous = signature
        check = dict(boundary=cap != "none", changed=moved_faces, moved=moved_faces)
        try:
            bad = problem_faces(V, F, **check, pool=pool)
        except BrokenExecutor as exc:  # the same test in this process
            pool = _pool_broke(exc)
            bad = problem_faces(V, F, **check)
        if not bad.any():
            # and as written: PLY and STL files hold float32 coordinates, in which a sliver
            # sound in float64 can vanish or fold (the loft works in frame mm)
            risky = _risky_in_float32(V, F)
            if risky.any():
                bad = problem_faces(_as_written(V), F, boundary=cap != "none",
                                    candidates=risky, moved=risky)
                if bad.any() and rounds < 2 * max(1, int(max_rounds)):
                    rounds += 1  # its repairs get rounds of their own (on the frog upsampled
                    # 2x in-plane, the stomach's 51 such faces took four more)
        was_bad = {keys[i] for i in np.unique(owner[bad]) if i >= 0}
        if not bad.any():
            summary.problems = []
            return V, F, summary
        if not _escalate(sorted(was_bad), overrides, cap=cap, n_slices=len(stack),
                         curved=method in ("circular", "parabolic"),
                         timed=cache.get("level-set timed", frozenset())):
            break
    summary.problems = check_mesh(V, F).problems() or [
        f"{p} (in float32, as PLY and STL files hold it)"
        for p in check_mesh(_as_written(V), F).problems()]
    if cap == "none":
        summary.problems = [p for p in summary.problems if not p.startswith("not watertight")]
    return V, F, summary


#: A stack of fewer contour vertices is lofted in this process whatever ``workers`` says:
#: starting the worker processes (each imports numpy, scipy, scikit-image and libigl,
#: about two seconds) costs more than they save below it.  With two workers on the frog:
#: the blood (22 000 vertices) 8.2 s in one process against 9.0 s, twice each; the stomach
#: (27 000) and the stomach upsampled 2x in-plane (48 000) no faster either way; the
#: skeleton (116 000) 40 s against 32 s.
_POOL_MIN_VERTICES = 50000


def _piece_pool(stack, workers: int):
    """A pool of ``workers`` spawned processes for the stack's independent pieces, or None
    (one worker, or a stack too small to gain from more)."""
    if int(workers) <= 1:
        return None
    n = sum(len(c.points) for s in stack.slices for c in s)
    if n < _POOL_MIN_VERTICES:
        return None
    from ..workers import spawn_pool

    return spawn_pool(int(workers), initializer=_warm_worker)


class WorkersWarning(UserWarning):
    """The worker processes of a loft could not start or died; it goes on in this process."""


def _pool_broke(exc):
    """Warn that the pool broke (returns None, the pool the loft goes on with)."""
    import warnings

    warnings.warn("the loft's worker processes failed (" + " ".join(str(exc).split())
                  + "); a script that passes workers > 1 must run its code under "
                  "'if __name__ == \"__main__\":'; lofting in this process instead",
                  WorkersWarning, stacklevel=3)
    return None


def _warm_worker() -> None:
    """Import in each worker, as it starts, what its first piece would wait for; leave
    Ctrl-C to the main process (which stops the workers)."""
    import igl.copyleft.cgal  # noqa: F401  (the self-intersection test)
    import skimage.measure  # noqa: F401

    from ..mesh import checks  # noqa: F401
    from ..morph import ballmap  # noqa: F401
    from ..workers import ignore_interrupts

    ignore_interrupts()


def _pair_lacing(A, B, local_repair):
    """A ``1-1`` pair's ``(ball-map, b-compatibility verdict, local re-lacing)``, the cache
    entry ``("bm", k, i, j)`` of :func:`_loft_once`; the re-lacing is None where the pair is
    b-compatible, where ``local_repair`` is off, or where it cannot be re-laced."""
    from ..morph.ballmap import ball_map, check_compatibility, repair_lacing

    bm = ball_map(A, B)
    verdict = check_compatibility(A, B, ball=bm)
    return bm, verdict, (repair_lacing(bm, verdict) if not verdict.ok and local_repair else None)


def _b_morphed(bm, verdict, fixed) -> bool:
    """Whether a ``1-1`` pair with this :func:`_pair_lacing` is b-morphed (else shape-based)."""
    return fixed is not None or (verdict.ok and not bm.q_reversed)


def _ball_maps_job(pairs, local_repair):
    """:func:`_pair_lacing` of a few pairs ``(A, B)`` at a time (one round trip for them all)."""
    return [_pair_lacing(A, B, local_repair) for A, B in pairs]


def _level_set_job(n_before, lo_loops, lo_ids, up_loops, up_ids, z0, z1, kwargs):
    """A shape-based piece made on its own, and the level-set speeds at its contours.

    The piece is the cache entry of :func:`_replayed` (its own vertices from 0, the
    ``n_before`` contour vertices as ``-(id + 1)``), or None where it cannot be made (the
    loft then meets the failure itself); the speeds the entry ``("level-set speeds", ...)``
    of :func:`_loft_once`.
    """
    speeds = _piece_speeds(lo_loops, up_loops, z1 - z0, kwargs["is_hole"])
    builder = MeshBuilder()
    builder.n = n_before  # the contour vertices come first, with these ids, in every round
    mark = builder.mark()
    try:
        out = _shape_based_slab(builder, lo_loops, lo_ids, up_loops, up_ids, z0, z1, **kwargs)
    except _FallbackError:
        return None, speeds
    return (builder.since(mark), out), speeds


def _medials_job(regions):
    """:func:`_region_medial` of each region's loops."""
    return [_region_medial(rl) for rl in regions]


#: Ball-maps (and medial targets) per task of :func:`_prefetch`: each task costs a round trip
#: to a worker, about a millisecond, and a ball-map a few.
_PREFETCH_BATCH = 16


def _prefetch(stack, pool, cache, *, frames, cap, fine_grids, local_repair, progress=False):
    """Fill ``cache`` with the first round's independent pieces, made in ``pool``.

    The ball-maps of every ``1-1`` pair; the shape-based pieces and their level-set speeds,
    of the groups that are not ``1-1`` at once and of the pairs that are not b-compatible
    (nor re-laced) as their ball-maps come back; and the medial targets of the regions that
    end.  Each entry is the one :func:`_loft_once` would compute under the same key, by the
    same function, so the loft is the same; a piece that fails in a worker is left out, and
    the loft meets the failure itself.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    from tqdm import tqdm

    if stack.n_contours == 0:
        return
    Z = len(stack)
    z = np.asarray(stack.z, dtype=float)
    loops = [[c.points for c in stack[k]] for k in range(Z)]
    ids, start = [], 0
    for k in range(Z):  # the contour vertices' ids, as _loft_once adds them
        row = []
        for lp in loops[k]:
            row.append(np.arange(start, start + len(lp)))
            start += len(lp)
        ids.append(row)
    h = _sample_spacing(stack)
    grid = _grid_spacing(stack, h)
    nf = _default_frames(float(stack.spacing[0]), h) if frames is None else int(frames)
    if "groups" not in cache:
        cache["groups"] = pair_stack(stack)
    groups = cache["groups"]
    tasks = {}  # future -> what it brings back

    def level_set(k, g):
        f = pool.submit(_level_set_job, start, [loops[k][i] for i in g.lower],
                        [ids[k][i] for i in g.lower], [loops[k + 1][j] for j in g.upper],
                        [ids[k + 1][j] for j in g.upper], z[k], z[k + 1],
                        dict(is_hole=g.is_hole, h=grid, frames=nf, fine_first=fine_grids,
                             skip=0, near=False))
        tasks[f] = ("level set", k, g)
        return f

    pairs = []
    for k, gs in enumerate(groups):
        for g in gs:
            if g.event == "1-1":
                pairs.append((k, g))
            elif g.event not in ("1-0", "0-1"):
                level_set(k, g)
    for b in range(0, len(pairs), _PREFETCH_BATCH):
        batch = pairs[b:b + _PREFETCH_BATCH]
        f = pool.submit(_ball_maps_job, [(loops[k][g.lower[0]], loops[k + 1][g.upper[0]])
                                         for k, g in batch], local_repair)
        tasks[f] = ("ball maps", batch)
    if cap == "smooth":
        ends_top, ends_bot = _ends(groups, loops)
        keys = list(dict.fromkeys(_medial_key(k, region) for k in range(Z)
                                  for ends in (ends_top[k], ends_bot[k])
                                  for region in _regions_that_end(stack[k], ends)))
        for b in range(0, len(keys), _PREFETCH_BATCH):
            batch = keys[b:b + _PREFETCH_BATCH]
            f = pool.submit(_medials_job, [[loops[k][i] for i in region]
                                           for _, k, region in batch])
            tasks[f] = ("medials", batch)
    pending = set(tasks)
    with tqdm(total=len(pending), desc="pieces", unit="task", disable=not progress) as bar:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                bar.update(1)
                what = tasks.pop(f)
                out = f.result()
                if what[0] == "ball maps":
                    for (k, g), lacing in zip(what[1], out):
                        cache["bm", k, g.lower[0], g.upper[0]] = lacing
                        if not _b_morphed(*lacing):
                            pending.add(level_set(k, g))  # lofted shape-based
                            bar.total += 1
                elif what[0] == "medials":
                    for key, medial in zip(what[1], out):
                        cache[key] = medial
                else:
                    _, k, g = what
                    piece, speeds = out
                    if piece is not None:
                        cache[_group_key(k, g.lower, g.upper), 0, False] = piece
                    cache[_speeds_key(k, g.lower, g.upper, g.is_hole)] = speeds


def _as_written(V) -> np.ndarray:
    """The vertices as a float32 mesh file holds them (PLY and STL), back in float64."""
    return np.asarray(V, dtype=np.float32).astype(np.float64)


#: Faces thinner than this many float32 steps (at the mesh's largest coordinate) are checked
#: again as written; rounding moves a vertex by half a step along each axis at most.
_FLOAT32_RISK_STEPS = 10.0


def _risky_in_float32(V, F) -> np.ndarray:
    """``(m,)`` bool: the faces at a vertex of a face whose height (twice its area over its
    longest edge) is under ``_FLOAT32_RISK_STEPS`` float32 steps, the only faces whose
    verdicts rounding to float32 can change (a face that thin can flip or flatten, and
    then cross or coincide with its neighbours)."""
    from ..mesh.geometry import _cross_rows, _row_norm

    V = np.asarray(V, dtype=np.float64)
    step = float(np.spacing(np.float32(np.abs(V).max())))
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    u, w = b - a, c - a
    longest = np.maximum(np.maximum(_row_norm(u), _row_norm(c - b)), _row_norm(w))
    # twice the area against the longest edge times the steps
    thin = _row_norm(_cross_rows(u, w)) <= _FLOAT32_RISK_STEPS * step * longest
    if not thin.any():
        return thin
    at = np.zeros(len(V), dtype=bool)
    at[F[thin]] = True
    return at[F].any(axis=1)


@dataclass
class _Overrides:
    """The treatments the repair chose, by piece (see :func:`_escalate`); empty at first."""

    shape: set = field(default_factory=set)     # (k, i, j): 1-1 pairs lofted shape-based
    straight: set = field(default_factory=set)  # (k, i, j): b-morph slabs made straight
    own: set = field(default_factory=set)       # (k, i, j): slabs timed by b-morph sides only
    skip: dict = field(default_factory=dict)    # level-set piece key -> grid rungs skipped
    near: set = field(default_factory=set)      # shape-based pieces with near rings
    cap: dict = field(default_factory=dict)     # cap key -> mode
    gap: set = field(default_factory=set)       # slice gaps lofted whole, shape-based
    nogap: set = field(default_factory=set)     # slice gaps that cannot be lofted whole


def _repair_counts(overrides) -> dict:
    return {"b-morph slab made straight": len(overrides.straight),
            "b-morph slab timed without its level-set neighbour": len(overrides.own),
            "slab to shape-based": len(overrides.shape),
            "level-set piece on a finer grid": sum(1 for v in overrides.skip.values() if v),
            "shape-based piece with its rings near the contours": len(overrides.near),
            "cap re-made": len(overrides.cap),
            "slice gap lofted whole, shape-based": len(overrides.gap)}


def _escalate(pieces, overrides, *, cap, n_slices, curved=False, timed=frozenset()) -> bool:
    """Change the treatment of every piece in ``pieces``; False when none can change.

    The ladder of a piece: a curved b-morph slab is made straight (the linear b-morph of the
    same lacing); then, if a level-set piece next to it gave its contour a speed (``timed``:
    the slab leaves that contour at the mean of both sides' secants), it is timed by its own
    secant there instead; then it goes shape-based.  A shape-based piece takes its first and
    last levels near the contours (``near`` of :func:`_shape_based_slab`), then moves down
    its grid ladder (the costlier rung: a grid half as fine has four times the faces); a
    smooth cap becomes eroded, then moves down its grid ladder, then becomes flat.  A piece
    at the end of its ladder hands its whole slice gap to one shape-based slab of every loop
    on both slices (any nesting and any change of topology between them; the regions that
    end there close inside it), which moves down its own grid ladder in turn.  ``curved``:
    the slabs are circular or parabolic b-morphs (a baseline's slabs and linear ones are
    straight already).
    """
    changed = False

    def whole_gap(k):
        nonlocal changed
        if 0 <= k < n_slices - 1 and k not in overrides.gap and k not in overrides.nogap:
            overrides.gap.add(k)
            changed = True

    def finer(key):
        nonlocal changed
        n = overrides.skip.get(key, 0)
        if n < _MAX_SKIP:
            overrides.skip[key] = n + 1
            changed = True
            return True
        return False

    def nearer(key):
        nonlocal changed
        near = overrides.near
        if key not in near:
            near.add(key)
            changed = True
            return True
        return False

    for key in pieces:
        kind = key[0]
        if kind == "slab":
            straight = overrides.straight
            if key[1:] in overrides.shape:
                continue
            if key[1:] not in straight and curved:
                straight.add(key[1:])  # the same lacing, every trajectory straight
            elif key[1:] in timed and key[1:] not in overrides.own:
                overrides.own.add(key[1:])
            else:
                overrides.shape.add(key[1:])
            changed = True
        elif kind == "group":
            # near rings first: they keep the piece's grid, a finer grid makes up to 16
            # times its faces (on the frog's stomach upsampled 2x in-plane, one group went
            # from 39 000 faces to 286 000 and crossed its neighbours more, not less)
            if not nearer(key) and not finer(key):
                whole_gap(key[1])
        elif kind == "gap":
            if not nearer(key):
                finer(key)
        elif kind == "cap" and cap != "none":
            mode = overrides.cap.get(key, cap)
            if mode == "smooth":
                overrides.cap[key] = "eroded"
                changed = True
            elif mode == "eroded" and not finer(key):
                overrides.cap[key] = "flat"
                changed = True
            elif mode == "flat":
                whole_gap(key[1] if key[3] else key[1] - 1)
    return changed


def _piece_signatures(V, F, owner, keys, made_by=None) -> dict:
    """What each piece's triangles are, by piece key: the cache key it was made or replayed
    under where ``made_by`` (piece key -> cache key) has one (the same cache key gives the
    same triangles), else a hash of its triangles' corner positions."""
    made_by = made_by or {}
    out = {key: made_by[key] for key in keys if key in made_by}
    rest = [i for i, key in enumerate(keys) if key not in out]
    if rest:
        sel = np.flatnonzero(np.isin(owner, rest))
        order = sel[np.argsort(owner[sel], kind="stable")]
        bounds = np.searchsorted(owner[order], np.arange(len(keys) + 1))
        corners = V[F[order]]
        out.update({keys[i]: hash(corners[bounds[i]:bounds[i + 1]].tobytes()) for i in rest})
    return out


def _escalate_failed(key, overrides, *, cap, n_slices) -> bool:
    """The treatment after one that could not mesh ``key`` at all; False when none is left.

    A shape-based group whose level set matches its contours on no grid hands its slice
    gap to one shape-based slab; an eroded cap that matches on no grid becomes flat.
    """
    kind = key[0]
    nogap = overrides.nogap
    if (kind == "group" and 0 <= key[1] < n_slices - 1 and key[1] not in overrides.gap
            and key[1] not in nogap):
        overrides.gap.add(key[1])
        return True
    if kind == "gap":  # the gap cannot be lofted whole: its pieces keep their treatments
        overrides.gap.discard(key[1])
        nogap.add(key[1])
        return True
    if kind == "cap" and cap != "none" and overrides.cap.get(key, cap) != "flat":
        overrides.cap[key] = "flat"
        return True
    return False


class _PieceFailed(LoftError):
    """One piece of the loft could not be meshed by its treatment (``key`` names it)."""

    def __init__(self, key, message):
        super().__init__(message)
        self.key = key


#: A level-set piece moves at most this many rungs down its grid ladder in repair.
_MAX_SKIP = 1


def _replayed(builder, cache, key, make):
    """Run ``make()`` (which adds one piece to ``builder``) once per ``key``; replay it after.

    A piece may reference the vertices that were in the builder before it (the contours',
    added first and in the same order every round) and its own; it is stored with its own
    vertices renumbered from zero and the others as ``-(id + 1)``.
    """
    if key not in cache:
        mark = builder.mark()
        out = make()
        cache[key] = (builder.since(mark), out)
        return out
    piece, out = cache[key]
    builder.replay(piece)
    return out


def _loft_once(stack, *, method, frames, cap, cap_height, progress, fine_grids, overrides,
               cache, local_repair=True, made_by=None):
    """One loft with the treatments of ``overrides``; see :func:`loft_stack`.

    Returns ``V, F, summary, keys, owner``: ``owner[f]`` indexes ``keys``, the pieces
    (``("slab", k, i, j)``, ``("group", k, lower, upper)`` or ``("cap", k, i, top)``).
    """
    from tqdm import tqdm

    from ..errors import MethodError

    from ..morph.morphs import MORPHS

    baseline = method not in BMORPHS
    if baseline and (method not in MORPHS or MORPHS[method].family != "baseline"):
        raise MethodError(f"unknown loft morph {method!r}; choose one of "
                          f"{', '.join([*BMORPHS, *(n for n, m in MORPHS.items() if m.family == 'baseline')])}")
    if cap not in CAP_MODES:
        raise MethodError(f"unknown cap {cap!r}; choose one of {', '.join(CAP_MODES)}")
    if stack.n_contours == 0:
        raise LoftError("no contour to loft (every loop is below the speck size of "
                        "slice_contours)")
    dz = float(stack.spacing[0])
    h = _sample_spacing(stack)
    grid = _grid_spacing(stack, h)
    adapt = frames is None
    if frames is None:
        frames = _default_frames(dz, h)
    frames = int(frames)
    if frames < 2:
        raise MethodError(f"frames must be >= 2; got {frames}")
    H = dz / 2.0 if cap_height is None else float(cap_height)
    summary = LoftSummary()
    builder = MeshBuilder()
    keys: list = []

    made_by = {} if made_by is None else made_by

    def own(key):
        keys.append(key)
        builder.owner = len(keys) - 1

    def replayed(cache_key, make):
        # the piece being made is the last one owned; its cache key says what it is
        made_by[keys[-1]] = cache_key
        return _replayed(builder, cache, cache_key, make)
    Z = len(stack)
    z = np.asarray(stack.z, dtype=float)
    loops = [[c.points for c in stack[k]] for k in range(Z)]
    ids = [[builder.add(np.column_stack([lp, np.full(len(lp), z[k])])) for lp in loops[k]]
           for k in range(Z)]
    outn = [[outward_normals(lp) for lp in loops[k]] for k in range(Z)]
    below = [[np.full(len(lp), np.nan) for lp in loops[k]] for k in range(Z)]
    above = [[np.full(len(lp), np.nan) for lp in loops[k]] for k in range(Z)]
    if "groups" not in cache:  # the pairing depends on the contours alone
        cache["groups"] = pair_stack(stack)
    groups = cache["groups"]
    for gs in groups:
        for g in gs:
            summary.events[g.event] = summary.events.get(g.event, 0) + 1

    slabs, fallbacks, baseline_slabs = [], [], []
    gaps = sorted(k for k in overrides.gap if loops[k] and loops[k + 1])
    ends_top, ends_bot = _ends(groups, loops, skip=gaps)
    for k, gs in enumerate(tqdm(groups, desc="pairing", unit="gap", disable=not progress)):
        if k in gaps:
            continue  # one shape-based slab of every loop on both slices (repair)
        for g in gs:
            if g.event in ("1-0", "0-1"):
                continue  # a region that ends: a cap (ends_top, ends_bot)
            elif g.event == "1-1" and (k, g.lower[0], g.upper[0]) in overrides.shape:
                fallbacks.append((k, g))
            elif g.event == "1-1" and baseline:
                baseline_slabs.append((k, g))
            elif g.event == "1-1":
                i, j = g.lower[0], g.upper[0]
                if ("bm", k, i, j) not in cache:
                    cache["bm", k, i, j] = _pair_lacing(loops[k][i], loops[k + 1][j],
                                                        local_repair)
                bm, verdict, fixed = cache["bm", k, i, j]
                if _b_morphed(bm, verdict, fixed):
                    lacing, repaired = (bm, None) if fixed is None else (fixed.ball, fixed.repaired)
                    if fixed is not None:
                        summary.incompatible.append((k, i, j, verdict.summary()))
                        summary.count("b-morph, re-laced locally", 1)
                    if (k, i, j) in overrides.straight:
                        repaired = np.ones(len(lacing.p), dtype=bool)
                    slab = _Slab(k, i, j, lacing, _paths(lacing, method, repaired))
                    slabs.append(slab)
                    a, b = _bmorph_speeds(slab, z[k + 1] - z[k], outn[k][i], outn[k + 1][j])
                    above[k][i], below[k + 1][j] = a, b
                else:
                    summary.incompatible.append((k, i, j, verdict.summary()))
                    fallbacks.append((k, g))
            else:
                fallbacks.append((k, g))

    # the speeds of the level-set pieces at their contours, so that a b-morph slab or a
    # cap on a contour's other side meets the piece tangent to it (C1 as between two
    # b-morph slabs) instead of standing vertical there
    # (the b-morph sides alone kept for the slabs the repair times by them, ``own``)
    if overrides.own:
        below_bm = [[b.copy() for b in row] for row in below]
        above_bm = [[a.copy() for a in row] for row in above]
    level_sets = [(k, g.lower, g.upper, g.is_hole) for k, g in fallbacks]
    level_sets += [(k, range(len(loops[k])), range(len(loops[k + 1])), False) for k in gaps]
    timed = set()  # contours that a level-set piece gave a speed
    for k, lower, upper, hole in level_sets:
        key = _speeds_key(k, lower, upper, hole)
        if key not in cache:
            cache[key] = _piece_speeds([loops[k][i] for i in lower],
                                       [loops[k + 1][j] for j in upper], z[k + 1] - z[k], hole)
        for i, v in zip(lower, cache[key][0]):
            above[k][i] = v
            timed.add((k, i))
        for j, v in zip(upper, cache[key][1]):
            below[k + 1][j] = v
            timed.add((k + 1, j))
    cache["level-set timed"] = {(sl.k, sl.lo, sl.up) for sl in slabs
                                if (sl.k, sl.lo) in timed or (sl.k + 1, sl.up) in timed}

    # caps: speeds first (they enter the C1 matching), meshes after
    caps = []
    cap_limit = [[np.full(len(lp), np.inf) for lp in loops[k]] for k in range(Z)]
    cap_above = [[np.full(len(lp), np.nan) for lp in loops[k]] for k in range(Z)]
    cap_below = [[np.full(len(lp), np.nan) for lp in loops[k]] for k in range(Z)]
    if cap != "none":
        for k in range(Z):
            for top, ends in ((True, ends_top[k]), (False, ends_bot[k])):
                for region in _regions_that_end(stack[k], ends):
                    rl = [loops[k][i] for i in region]
                    medial = None
                    if cap == "smooth":
                        # every vertex of a solid region moves into the solid (against its
                        # outward normal) as the cap rises; a cavity's the other way
                        solid = signed_area(rl[0]) > 0
                        d = (-1.0 if solid else 1.0) * (1.0 if top else -1.0)
                        mkey = _medial_key(k, region)
                        if mkey not in cache:
                            cache[mkey] = _region_medial(rl)
                        medial = cache[mkey]
                        for i, (target, _) in zip(region, medial):
                            reach = np.linalg.norm(target - loops[k][i], axis=1)
                            (cap_above if top else cap_below)[k][i] = d * reach / H
                            cap_limit[k][i] = np.minimum(cap_limit[k][i], reach / H)
                    caps.append((k, region, top, medial))
    # a cap follows the slab on its other side (its own secant speed only sets the sign):
    # it leaves the contour at the slab's speed if both move the same way, else vertically
    slab_above = {(sl.k, sl.lo): sl for sl in slabs}      # the slab above contour (k, i)
    slab_below = {(sl.k + 1, sl.up): sl for sl in slabs}  # the slab below contour (k, i)

    def combined(below, above):
        speeds = []
        for k in range(Z):
            row = []
            for i in range(len(loops[k])):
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

    speeds = combined(below, above)
    own_speeds = combined(below_bm, above_bm) if overrides.own else speeds

    for slab in tqdm(slabs, desc="b-morph slabs", unit="slab", disable=not progress):
        k = slab.k
        own(("slab", k, slab.lo, slab.up))
        by = own_speeds if (k, slab.lo, slab.up) in overrides.own else speeds
        v_lo, v_up = by[k][slab.lo], by[k + 1][slab.up]
        straight = (k, slab.lo, slab.up) in overrides.straight
        # a slab's mesh depends on its lacing and paths (fixed per pair and straightness)
        # and the speeds at both contours
        replayed((("slab", k, slab.lo, slab.up), straight, v_lo.tobytes(), v_up.tobytes()),
                 lambda: _bmorph_slab_mesh(builder, slab, ids[k][slab.lo], ids[k + 1][slab.up],
                                           z[k], z[k + 1], v_lo, v_up,
                                           _slab_frames(slab, z[k + 1] - z[k], h) if adapt
                                           else frames))
    n_plain = len(slabs) - summary.treatments.get("b-morph, re-laced locally", 0)
    if n_plain:
        summary.count("b-morph", n_plain)
    for k, g in tqdm(baseline_slabs, desc=f"{method} slabs", unit="slab", disable=not progress):
        i, j = g.lower[0], g.upper[0]
        own(("slab", k, i, j))
        try:
            _baseline_slab_mesh(builder, method, loops[k][i], loops[k + 1][j], ids[k][i],
                                ids[k + 1][j], z[k], z[k + 1], frames)
            summary.count(method, 1)
        except _FallbackError as exc:
            summary.incompatible.append((k, i, j, str(exc)))
            fallbacks.append((k, g))
    # the level-set pieces: shape-based groups, and slice gaps lofted whole by the repair
    pieces = [(_group_key(k, g.lower, g.upper), k, g.lower, g.upper, g.is_hole,
               f"{g.event} group", "shape-based") for k, g in fallbacks]
    pieces += [(("gap", k), k, range(len(loops[k])), range(len(loops[k + 1])), False,
                "the whole gap", "shape-based gap") for k in gaps]
    for key, k, lower, upper, is_hole, what, treatment in pieces:
        own(key)
        skip, near = overrides.skip.get(key, 0), key in overrides.near
        try:
            replayed((key, skip, near), lambda: _shape_based_slab(
                builder, [loops[k][i] for i in lower], [ids[k][i] for i in lower],
                [loops[k + 1][j] for j in upper], [ids[k + 1][j] for j in upper],
                z[k], z[k + 1], is_hole=is_hole, h=grid, frames=frames, fine_first=fine_grids,
                skip=skip, near=near))
        except _FallbackError as exc:
            raise _PieceFailed(key, f"slices {k}-{k + 1}: {what}: {exc}") from None
        summary.count(treatment, 1)
    for k, region, top, medial in caps:
        key = ("cap", k, region[0], top)
        own(key)
        mode, skip = overrides.cap.get(key, cap), overrides.skip.get(key, 0)
        v_loops = [speeds[k][i] for i in region]
        try:
            # a cap depends on its loops, its mode and rung, and the speeds it leaves with
            made = replayed((key, mode, skip, *(v.tobytes() for v in v_loops)),
                            lambda: _cap_mesh(builder, [loops[k][i] for i in region],
                                              [ids[k][i] for i in region], z[k], top=top,
                                              height=H, v_loops=v_loops, mode=mode, spacing=h,
                                              grid=grid, frames=max(2, frames // 2),
                                              fine_first=fine_grids, skip=skip,
                                              medial=medial))
        except _FallbackError as exc:
            raise _PieceFailed(key, f"slice {k}: {'top' if top else 'bottom'} cap: {exc}") from None
        summary.count(f"{made} cap", 1)
    V, F = builder.result()
    return V, F, summary, keys, builder.face_owner()


def _grid_spacing(stack, h: float) -> float:
    """Grid of the level-set pieces (shape-based slabs, eroded caps): the sample spacing
    ``h``, but no coarser than a pixel, since the contours' smallest loops and narrowest
    gaps are a pixel's size whatever the spacing of their samples (the frog kidney's
    holes of 2 to 5 px^2 needed one more round on a grid at two pixels).  A piece whose
    loops are all sampled coarser starts on a grid of up to twice it (:func:`_grid_ladder`)."""
    return float(min(h, min(stack.spacing[1:])))


def _sample_spacing(stack) -> float:
    """Median vertex spacing of the stack's contours (mm)."""
    from ..contours.curves import segment_lengths

    lens = [np.median(segment_lengths(c.points, closed=True)) for s in stack.slices for c in s]
    if not lens:
        return float(min(stack.spacing[1:]))
    return float(np.median(lens))
