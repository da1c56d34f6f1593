"""Every numerical tolerance slicerecon uses, named in one place.

Lengths are in the units of the arrays they apply to (millimetres for contours and meshes).
"""

#: Relative tolerance for treating two lengths as equal (scaled by the curve's size).
REL_LENGTH = 1e-9

#: Absolute tolerance below which a squared or plain length is treated as zero.
ABS_ZERO = 1e-12

#: Ball-map: a disk may contain points of the curves up to this fraction of its radius inside
#: its boundary and still count as empty (round-off of the closed-form tangency).
BALL_EMPTY_REL = 1e-7

#: Angle (radians) below which two tangents count as parallel (circular path becomes a segment).
PARALLEL_ANGLE = 1e-9

#: Two points of two curves closer than this fraction of the sample spacing count as shared
#: (split at overlaps, appendix A.1).
OVERLAP_REL = 1e-3

#: A point lies on a mesh when its distance to the mesh is below this fraction of the mean
#: edge length.
ON_MESH_REL = 1e-6

#: Synthetic truth meshes of implicit shapes: vertices are Newton-projected onto the zero set
#: until the implicit value (about a distance in mm) is below this.
SYNTH_PROJECT_ABS = 1e-10

#: Slice contours: the sub-pixel smoothing moves no sample farther than this, in pixels,
#: from the marching-squares polyline it came from.
CONTOUR_MAX_SHIFT_PX = 0.5

#: Slice contours: the default speck threshold, in pixel areas (``min_area = 2 dx dy``):
#: drops one- and two-pixel blobs and pinholes, keeps blobs of three pixels or more.
SPECK_PIXELS = 2.0

#: A volume's direction matrix counts as orthonormal when every entry of ``D^T D - I`` is
#: below this (NIfTI headers store the rotation in single precision).
DIRECTION_ORTHO = 1e-4

#: A triangle is degenerate when its area is at most this fraction of the squared mean edge
#: length of its mesh (numerically zero: a sliver of aspect 1e-10 or a repeated vertex).
DEGENERATE_AREA_REL = 1e-10

#: A component of a closed surface encloses a body when its mean thickness, twice its
#: volume over its area (a slab of thickness t: t; a ball of radius r: 2 r / 3), is at least
#: this fraction of a length scale: a pixel (``min(dy, dx)``) where the surface came from a
#: stack, else the mesh's mean edge length.  Two sheets lying on each other have a
#: thickness of round-off (1e-15 of the scale); the thinnest body slicerecon makes, the
#: lens of a one-pixel speck, about half a slice spacing.
BODY_THICKNESS_REL = 1e-2

#: Voxelizing a closed mesh: a point is inside when the absolute value of the mesh's
#: (fast, generalised) winding number there exceeds this (1 inside, 0 outside, 0.5 on it).
WINDING_INSIDE = 0.5

#: DICOM: points of one RTSTRUCT contour, contours of one ROI, and SEG frames whose z (or
#: position along the slice normal) differ by at most this, in mm, lie on one plane.
DICOM_PLANE_ABS = 1e-3

#: DICOM: slice positions may stray from a regular grid (SEG), and RTSTRUCT plane gaps from
#: their median before they count as uneven, by this fraction of the slice spacing.
DICOM_GAP_REL = 1e-2

#: Ball-map: a vertex counts as inside a disk (and shrinks it) when it is closer to the
#: centre than ``(1 - BALL_SHRINK_REL)`` times the radius.
BALL_SHRINK_REL = 1e-13

#: Ball-map: relative slack on the reach radius ``sqrt(r^2 + (l_max / 2)^2)`` within which
#: the end points of every segment entering a disk are sought.
BALL_REACH_REL = 1e-9

#: Ball-map: a touching point within this parameter of a segment's end is that vertex.
BALL_SNAP_U = 1e-12

#: Ball-map: the side of a stroke is probed this fraction of the local edge length off it.
GAP_PROBE_REL = 1e-4

#: b-compatibility: a step back along a curve shorter than this fraction of its length is
#: round-off, not a fold.
MONOTONE_REL = 1e-8

#: Morph measures (section 5): a triangle ``(p_t, p'_t, p'_{t+e})`` of the space-time mesh
#: counts as degenerate for the acceleration when the height of ``p'_{t+e}`` over the line
#: ``p_t p'_t`` is at most this fraction of the longer of the two steps ``p_t p_{t+e}`` and
#: ``p'_t p'_{t+e}`` (a neighbour that hardly moves, or moves along the segment): there the
#: barycentric coordinates of the velocity grow without bound and are not used.
MEASURE_DEGENERATE_REL = 1e-2

#: Morph measures: the distortion ratio ``1 / cos(theta)`` of one space-time quad is capped at
#: this value (theta about 89.4 degrees), so that motion along the curve counts as very large
#: but finite distortion.
DISTORTION_CAP = 100.0

#: Closest Projection: a step between consecutive feet on Q longer than this many times the step
#: between the samples on P tears Q (the stretch between is reached by no sample: not onto).
CP_JUMP_RATIO = 10.0

#: Heat Propagation: a grid link cut by the boundary keeps at least this fraction of the grid
#: spacing (a node closer to the boundary is treated as this close; keeps the system well scaled).
HP_MIN_LINK = 1e-3

#: Morphological contour interpolation: the slice spacing counts as an integer multiple of
#: the wanted fine spacing when their ratio is within this fraction of an integer.
FINE_GRID_REL = 1e-9

#: Largest finite disk radius of the ball-map, mm.  Two curves that coincide to round-off
#: (offsets of 1e-160 mm) give tangent disks of radius 1e300 and more, whose squares and
#: centres overflow; any radius beyond this is a half-plane for every purpose here, and
#: the square of a sum of two such lengths stays finite.
DISK_RADIUS_CAP = 1e150

#: Relative slack for round-off when a length, a parameter along a segment or a ratio that
#: should land on an integer is compared with a bound: values within this (relative to their
#: scale; absolutely for parameters in [0, 1]) count as on it.  About 4.5e6 times the unit
#: round-off of a double (2.2e-16), room for the error of a sum of thousands of terms, and on
#: the largest medical image (half a metre) still a nanometre.
ROUND_OFF_REL = 1e-9

#: A relative nudge far below :data:`ROUND_OFF_REL` and above the round-off of a handful of
#: operations (a few 1e-16): it moves a bound, a radius or a grid index just past a value
#: that was computed the same way twice, so that the two compare as intended, without
#: moving anything a length in the data could tell apart.
NUDGE_REL = 1e-12

#: A winding number summed from a loop's turning angles counts as one (a point inside) when
#: it is within this of 1: the sum of up to a million angles each rounded to 1e-15 stays far
#: below it, and the next possible values are 0 and 2.
WINDING_ONE_ABS = 1e-6

#: The self-intersection test's face boxes are widened by this fraction of the mesh's
#: largest coordinate, so that faces that touch exactly (a shared edge, a contact) fall in
#: one block whatever the rounding of the box bounds: ten orders above a coordinate's
#: round-off (2e-16 relative), and a micrometre on a metre, below any triangle lofted here.
BOX_WIDEN_REL = 1e-6

#: A vertex within this many mm of a slice plane lies on it (crease figures): lofted slice
#: vertices are placed on the plane exactly, and 1e-9 mm is far below any row spacing.
SLICE_PLANE_ABS = 1e-9

#: Synthetic truth: the step (mm) of the central differences that give an implicit shape's
#: gradient, near the cube root of the double's epsilon (6e-6) that balances truncation
#: (which grows as step^2) against round-off (which grows as 1/step).
SYNTH_GRADIENT_STEP = 1e-6

#: Synthetic truth: an inner part of a shape (a shell's cavity) lies strictly inside its
#: outer part when the outer implicit value at every projected vertex of it is below minus
#: this (ten times :data:`SYNTH_PROJECT_ABS`, the accuracy of the projection).
SYNTH_INSIDE_ABS = 10 * SYNTH_PROJECT_ABS

#: The viewer's camera: the least scene radius and view half-height (mm) and the least
#: camera distance, so that a scene of one point still has a finite, non-zero view.
VIEW_MIN_EXTENT = 1e-9
VIEW_MIN_DISTANCE = 1e-6
