"""The baseline morphs of the paper's section 2: LI, CP, CI, LB and HP.

Each is registered in :data:`slicerecon.morph.morphs.MORPHS` with the signature of the b-morphs,
``correspond(P, Q, *, closed, samples, names) -> Morph``, and works on two loops or on two
strokes with shared end points:

========  ====================================================================================
``li``    Linear Interpolation: the same number of uniform arc-length samples on both curves
          (for loops the cyclic start that minimises the summed squared distance), straight
          trajectories ``v_i = p_i + t (q_i - p_i)``.
``cp``    Closest Projection: each sample of ``P`` goes to its closest point on ``Q``, straight
          trajectories.  Not symmetric; many-to-one and not monotone where ``P`` crosses the
          medial axis of ``Q`` (the paper calls it incompatible for its figures 11-13); the
          Morph carries a :class:`~slicerecon.morph.compatibility.Compatibility` verdict saying where.
``ci``    Curvature Interpolation: edge lengths and turning angles of the uniformly corresponded
          polygons interpolated linearly, the polygon rebuilt by integration, closed by the least
          relative change of lengths (loops) or fitted to the end points by a similarity
          (strokes).
``lb``    Laplace Blending: neighbour-relative coordinates blended linearly, the curve that fits
          them best in least squares with the end constraints.
``hp``    Heat Propagation: steady heat ``u`` in the gap (``0`` on ``P``, ``1`` on ``Q``), the
          trajectories follow ``grad u``, the frames are the level sets ``u = t``.
========  ====================================================================================

Crossings.  The paper, for its offset circles: "to accommodate their limitations, we have split
the curves at their intersections and performed morphs independently on corresponding strokes".
Here two loops that cross (at two or more points) are cut at the crossings into stroke pairs
(:func:`split_at_crossings`) for ``li``, ``ci``, ``lb`` and ``hp``, each pair is morphed as
strokes and the pairs are concatenated in order, so the result is one Morph over the whole
loops.  ``hp`` also cuts crossing strokes (its field lives in the lunes between them); ``li``,
``ci`` and ``lb`` morph strokes whole (the S-strokes of figure 12 are morphed whole in the
paper) and ``cp`` never cuts (the closest point is defined on the whole curve).

Timing.  Every Morph's ``path`` is travelled at uniform arc-length speed, as for the b-morphs
(``Morph.trajectory(t)``, ``Morph.frames``); the ``ci``, ``lb`` and ``hp`` paths
(:class:`FramePaths`) also keep the method's own frames, at its own time ``t`` (for ``hp`` the
level sets ``u = t``), through :meth:`FramePaths.at_time`.

Verdicts.  ``cp`` returns where its map folds or tears; ``li``, ``ci``, ``lb`` and ``hp`` have no
b-compatibility verdict (``Morph.compatibility`` is ``None``) and no ball-map (``Morph.ball``).

Coordinates are in the units of the input curves (mm for slice contours), ``(x, y)``; both
loops of a pair turn the same way (``Q`` is reversed if needed).
"""

from __future__ import annotations

from ..base import MorphSpec
from .ci import ci_frames, curvature_interpolation
from .common import TIME_SAMPLES, FramePaths, best_cyclic_shift, split_at_crossings
from .cp import closest_projection
from .hp import HP_GRID_DIVISIONS, heat_field, heat_propagation
from .lb import laplace_blending, lb_frames
from .li import linear_interpolation

__all__ = ["FramePaths", "best_cyclic_shift", "split_at_crossings", "ci_frames", "lb_frames",
           "heat_field", "linear_interpolation", "closest_projection", "curvature_interpolation",
           "laplace_blending", "heat_propagation", "TIME_SAMPLES", "HP_GRID_DIVISIONS",
           "BASELINES"]


#: The baselines of section 2, in the order the paper gives them.
BASELINES = [MorphSpec(_name, _fn, "baseline", _desc) for _name, _fn, _desc in (
        ("li", linear_interpolation,
         "Linear Interpolation: uniform arc-length pairs, best cyclic start, straight paths (section 2)"),
        ("cp", closest_projection,
         "Closest Projection: each sample of P to its closest point on Q, straight paths (section 2)"),
        ("ci", curvature_interpolation,
         "Curvature Interpolation: edge lengths and turning angles interpolated, closed by least "
         "change of lengths (section 2)"),
        ("lb", laplace_blending,
         "Laplace Blending: neighbour-relative coordinates blended, least-squares curve (section 2)"),
        ("hp", heat_propagation,
         "Heat Propagation: gradient of steady heat in the gap, level sets as frames (section 2)"))]
