"""The b-morph loft: one closed surface through every contour of one label.

The stack's contours are paired between consecutive slices (:mod:`slicerecon.surface.pairing`) and
each group gets one treatment:

``b-morph``
    A ``1-1`` pair that passes the b-compatibility check: the slab is swept by the ball-map
    trajectories of the chosen path (circular by default), sampled at ``frames - 1``
    horizontal rows; its bottom and top rows are the contours' own vertices.
``b-morph re-laced locally``, ``b-morph split at overlaps``
    A ``1-1`` pair that fails the check on short stretches only, re-laced there; one whose
    contours share stretches (appendix A.1), b-morphed as the strokes between them with the
    stretches standing as vertical walls (:func:`slicerecon.morph.overlaps.lacing_at_overlaps`).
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
    first and last slice): the region closes within ``cap_height`` (by default each cap's
    own, from the trend of the region's area, :func:`.caps.cap_height`) by a dome whose
    trajectories run from each contour vertex to its point on the region's medial axis,
    leaving the contour at the slab's speed and arriving horizontally with no bend at
    either end (:func:`.cap_profile.cap_profile`), then a small flat lid.
    ``cap="flat"`` closes with the flat region at the contour's height; ``cap="none"``
    leaves the ends open.

C1 timing: every contour vertex on an interior slice has a trajectory down and one up.  Each
trajectory keeps its 2D path and gets a monotone cubic Hermite timing of arc length against
height; the in-plane speed per unit height at the vertex is the mean of the two slabs'
secant speeds (the Catmull-Rom tangent, clipped to three times the smaller so both timings
stay monotone) where both move the same way, and zero where they move opposite ways (the
contour is at its widest or narrowest: the surface stands vertical there).  Circular
and parabolic paths meet the contours at right angles, so matching that one number makes
the surface tangent-continuous across the slice.

Where each piece lives: :mod:`.stack` (:func:`loft_stack`), :mod:`.rounds` (lofting and
checking in rounds), :mod:`.repair` (the ladder of treatments), :mod:`.assembly` (one loft:
treatments chosen, speeds combined, pieces meshed), :mod:`.bmorph_slab`,
:mod:`.baseline_slab`, :mod:`.shape_based` and :mod:`.caps` (the treatments), :mod:`.timing`
(C1 speeds), :mod:`.prefetch` and :mod:`.pool` (the worker processes), and below them the
meshing primitives: :mod:`.builder`, :mod:`.strips`, :mod:`.rows`, :mod:`.trajectories`,
:mod:`.grid`, :mod:`.ladder`, :mod:`.rings`, :mod:`.medial`, :mod:`.cap_profile`,
:mod:`.domes`, :mod:`.lids`.
"""

from .errors import LoftError
from .modes import BMORPHS, CAP_MODES
from .pool import WorkersWarning
from .stack import loft_stack
from .summary import LoftSummary

__all__ = ["LoftSummary", "LoftError", "loft_stack", "CAP_MODES", "BMORPHS", "WorkersWarning"]
