"""How finely a loft samples: the contours' sample spacing, the grid of the level-set pieces,
and the steps (rows) of each piece."""

from __future__ import annotations

import numpy as np


def _sample_spacing(stack) -> float:
    """Median vertex spacing of the stack's contours (mm)."""
    from ...contours.curves import segment_lengths

    lens = [np.median(segment_lengths(c.points, closed=True)) for s in stack.slices for c in s]
    if not lens:
        return float(min(stack.spacing[1:]))
    return float(np.median(lens))


def _grid_spacing(stack, h: float) -> float:
    """Grid of the level-set pieces (shape-based slabs, eroded caps): the sample spacing
    ``h``, but no coarser than a pixel, since the contours' smallest loops and narrowest
    gaps are a pixel's size whatever the spacing of their samples (the frog kidney's
    holes of 2 to 5 px^2 needed one more round on a grid at two pixels).  A piece whose
    loops are all sampled coarser starts on a grid of up to twice it
    (:func:`.ladder._grid_ladder`)."""
    return float(min(h, min(stack.spacing[1:])))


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
