"""Tests of slicerecon.contours.slices: slice contours and stacks of them."""

import dataclasses

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st
from shapely.geometry import LinearRing, Polygon

import slicerecon.contours.slices as contours_mod
import slicerecon.contours.fidelity as fidelity_mod
import slicerecon.contours.smoothing as smoothing_mod
from slicerecon.contours.slices import Contour, StackContours, slice_contours, stack_contours
from slicerecon.contours.curves import (closest_points, cumulative_length, curve_length, segment_lengths,
                               signed_area)
from slicerecon.contours.curves import resample as curves_resample
from slicerecon.errors import CurveError, LabelError, SliceReconError, SpacingError, VolumeError
from slicerecon.io.volume import Volume


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def disk_mask(r, centre, shape):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= r * r


def assert_pixel_true(points, m):
    """The loop's polygon holds exactly the pixel centres of the mask ``m`` (pixel units)."""
    got = fidelity_mod.rasterised([np.asarray(points)], m.shape)
    assert np.array_equal(got, m), f"{int((got != m).sum())} pixel centres on the wrong side"


def default_spacing(loop, pixel):
    """The documented default sample spacing of a loop (mm): the chord that strays 0.02 px
    from a circle of the loop's mean radius 2 area / perimeter, clipped to 1 to 2 pixels."""
    radius = 2 * abs(signed_area(loop)) / curve_length(loop)
    return float(np.clip(np.sqrt(8 * radius * 0.02 * pixel), pixel, 2 * pixel))


def total_turning(loop):
    """Sum of absolute turning angles of a loop, in turns (1.0 for a convex loop)."""
    e = np.roll(loop, -1, axis=0) - loop
    a = np.arctan2(e[:, 1], e[:, 0])
    return np.abs(np.angle(np.exp(1j * (np.roll(a, -1) - a)))).sum() / (2 * np.pi)


def assert_simple_and_disjoint(cs):
    """Every loop simple and a valid polygon, no two loops of the list meeting at all."""
    rings = [LinearRing(c.points) for c in cs]
    for ring in rings:
        assert ring.is_simple
        assert Polygon(ring).is_valid
    if len(rings) > 1:
        tree = shapely.STRtree(rings)
        i, j = tree.query(rings, predicate="intersects")
        assert np.all(i == j), "two loops of one slice touch or cross"


def to_px(points, spacing, offset):
    dy, dx = spacing
    return (np.asarray(points) - np.asarray(offset)) / np.array([dx, dy])


# --------------------------------------------------------------------------------------
# orientation, closure, nesting, order
# --------------------------------------------------------------------------------------


def test_annulus_orientation_and_areas():
    m = disk_mask(20, (30.3, 29.6), (61, 61)) & ~disk_mask(9, (30.3, 29.6), (61, 61))
    cs = slice_contours(m)
    assert [(c.depth, c.parent, c.is_hole) for c in cs] == [(0, -1, False), (1, 0, True)]
    outer, hole = cs
    assert outer.area > 0 and hole.area < 0
    for c in cs:
        assert c.area == pytest.approx(signed_area(c.points), rel=1e-12)
    # smooth annulus radii: area-equivalent radii within 0.15 px of the analytic ones
    assert np.sqrt(outer.area / np.pi) == pytest.approx(20, abs=0.15)
    assert np.sqrt(-hole.area / np.pi) == pytest.approx(9, abs=0.15)
    # left normals point into the label everywhere: towards the centre on the CCW outer
    # loop, away from it on the CW hole
    from slicerecon.contours.curves import normals

    centre = np.array([30.3, 29.6])
    assert np.all(np.einsum("ij,ij->i", normals(outer.points), centre - outer.points) > 0)
    assert np.all(np.einsum("ij,ij->i", normals(hole.points), hole.points - centre) > 0)


def test_border_closure_on_the_padded_boundary():
    """Rows filled to the image edges give one closed loop half a pixel outside the image."""
    m = np.zeros((10, 12), bool)
    m[:3] = True  # whole rows along the top edge, touching left, right and the first row
    (c,) = slice_contours(m, smooth=False, resample=False)
    p = c.points
    assert not np.allclose(p[0], p[-1])  # first point not repeated
    assert p[:, 0].min() == -0.5 and p[:, 0].max() == 11.5 and p[:, 1].min() == -0.5
    on_edge = (np.isclose(p[:, 0], -0.5) | np.isclose(p[:, 0], 11.5) | np.isclose(p[:, 1], -0.5)
               | np.isclose(p[:, 1], 2.5))
    assert on_edge.all()
    # the rectangle [-0.5, 11.5] x [-0.5, 2.5] less two chamfers of 1/8 at the bottom corners
    # and two at the top: 36 pixels - 4/8
    assert c.area == pytest.approx(36 - 0.5, abs=1e-12)
    # the same with smoothing and resampling: still closed, within half a pixel of that
    (s,) = slice_contours(m)
    edges = np.linalg.norm(np.roll(s.points, -1, axis=0) - s.points, axis=1)
    # the closing edge is an edge like any; the shortest are the pixel-true corners', whose
    # two vertices stop PIXEL_TRUE_MARGIN_PX short of the corner pixel's centre
    corner = fidelity_mod.PIXEL_TRUE_MARGIN_PX * np.sqrt(2.0)
    assert edges[-1] <= 1.0 + 1e-9 and edges.min() >= corner - 1e-9
    assert_pixel_true(s.points, m)
    assert_simple_and_disjoint([s])
    assert closest_points(s.points, p)[1].max() <= 0.5 + 1e-9


def test_whole_image_mask():
    m = np.ones((7, 9), bool)
    (c,) = slice_contours(m, smooth=False, resample=False, spacing=(2.0, 3.0), offset=(1.0, 4.0))
    assert c.points[:, 0].min() == pytest.approx(1.0 - 1.5)
    assert c.points[:, 0].max() == pytest.approx(1.0 + 8 * 3.0 + 1.5)
    assert c.points[:, 1].min() == pytest.approx(4.0 - 1.0)
    assert c.points[:, 1].max() == pytest.approx(4.0 + 6 * 2.0 + 1.0)
    assert c.area == pytest.approx((63 - 0.5) * 6.0, rel=1e-12)


def test_hole_with_island_nesting_and_exact_areas():
    m = np.zeros((50, 70), bool)
    m[5:35, 5:35] = True  # 30 x 30 outer
    m[11:29, 11:29] = False  # 18 x 18 hole
    m[17:23, 17:23] = True  # 6 x 6 island in the hole
    m[40:45, 50:60] = True  # a separate 5 x 10 blob
    raw = slice_contours(m, smooth=False, resample=False)
    assert [(c.depth, c.parent) for c in raw] == [(0, -1), (1, 0), (2, 1), (0, -1)]
    assert [c.is_hole for c in raw] == [False, True, False, False]
    # marching squares: a blob of m pixels (or a hole of m pixels) encloses m - 1/2
    assert [c.area for c in raw] == pytest.approx([899.5, -323.5, 35.5, 49.5], abs=1e-12)
    assert sum(c.area for c in raw) == pytest.approx(m.sum() - 1.0, abs=1e-12)
    cs = slice_contours(m)
    assert [(c.depth, c.parent) for c in cs] == [(0, -1), (1, 0), (2, 1), (0, -1)]
    assert [np.sign(c.area) for c in cs] == [1, -1, 1, 1]
    for c, r in zip(cs, raw):
        assert c.area == pytest.approx(r.area, abs=2.5)  # four rounded corners per square
    # each child lies inside its parent, checked with shapely
    for c in cs:
        if c.parent >= 0:
            assert Polygon(cs[c.parent].points).contains(Polygon(c.points))


def test_order_siblings_by_decreasing_area_parent_first():
    m = np.zeros((40, 80), bool)
    m[2:8, 2:8] = True  # small
    m[2:30, 20:48] = True  # big, with two holes of different sizes
    m[5:9, 24:28] = False
    m[12:24, 30:42] = False
    m[15:21, 33:39] = True  # island in the larger hole
    m[2:15, 55:68] = True  # middle
    cs = slice_contours(m, smooth=False, resample=False)
    outer = [c for c in cs if c.depth == 0]
    assert [c.area for c in outer] == sorted([c.area for c in outer], reverse=True)
    assert [(c.depth, c.parent) for c in cs] == [(0, -1), (1, 0), (2, 1), (1, 0), (0, -1), (0, -1)]
    assert abs(cs[1].area) > abs(cs[3].area)
    for i, c in enumerate(cs):
        assert c.parent < i
        if c.parent >= 0:
            assert cs[c.parent].depth == c.depth - 1


def test_translation_and_crop_invariance():
    rng = np.random.default_rng(5)
    m = rng.random((30, 40)) < 0.45
    m[8:22, 10:30] = True
    m[12:18, 14:20] = False
    a = slice_contours(m, spacing=(0.6, 0.9), offset=(3.0, -7.0), min_area=0)
    b = slice_contours(np.pad(m, ((4, 2), (7, 3))), spacing=(0.6, 0.9),
                       offset=(3.0 - 7 * 0.9, -7.0 - 4 * 0.6), min_area=0)
    assert len(a) == len(b)
    for ca, cb in zip(a, b):
        assert (ca.depth, ca.parent) == (cb.depth, cb.parent)
        np.testing.assert_allclose(ca.points, cb.points, atol=1e-9)


def test_contour_is_frozen_and_read_only():
    m = np.zeros((9, 9), bool)
    m[2:7, 2:7] = True
    (c,) = slice_contours(m)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.depth = 3
    with pytest.raises(ValueError):
        c.points[0, 0] = 1.0
    assert "depth=0" in repr(c)


def test_empty_masks():
    assert slice_contours(np.zeros((5, 6), bool)) == []
    assert slice_contours(np.zeros((0, 6), bool)) == []
    assert slice_contours(np.array([[0, 1], [0, 0]]), min_area=1.0) == []


# --------------------------------------------------------------------------------------
# sub-pixel accuracy and smoothing
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("r", [5, 20, 50])
def test_disk_radius_area_and_fidelity(r):
    rng = np.random.default_rng(r)
    for _ in range(3):
        centre = np.array([r + 6.0, r + 6.0]) + rng.random(2)
        m = disk_mask(r, centre, (int(2 * r + 13),) * 2)
        (c,) = slice_contours(m)
        (raw,) = slice_contours(m, smooth=False, resample=False)
        radius = np.linalg.norm(c.points - centre, axis=1)
        # mean radius and area-equivalent radius: within 0.1 px (measured: 0.08 px worst, r=5)
        assert radius.mean() == pytest.approx(r, abs=0.1)
        assert np.sqrt(c.area / np.pi) == pytest.approx(r, abs=0.1)
        # area against the pixel count: raw polygon is N - 1/2 exactly; the samples, s px
        # apart on the smoothed circle, make an inscribed polygon, short of it by
        # (2/3)(s^2 / 8r)(2 pi r) = pi s^2 / 6, and the smoothing changes it by less than
        # one more pixel (measured 0.5 to 0.7 px^2 beyond that deficit)
        assert raw.area == pytest.approx(m.sum() - 0.5, abs=1e-9)
        # the loop is true to the pixels, and its area that of the disk less the chords'
        # deficit (samples s px apart on a circle cut pi s^2 / 6), to a mean offset of
        # 0.03 px along the perimeter (measured: 0.3, 3.2 and 0.1 px^2 at r = 5, 20, 50)
        assert_pixel_true(c.points, m)
        s = float(np.median(segment_lengths(c.guide)))
        assert c.area == pytest.approx(np.pi * r * r - np.pi * s * s / 6,
                                       abs=0.5 + 0.03 * 2 * np.pi * r)
        # true to the pixels: no output point more than half a pixel off the raw polyline
        assert closest_points(c.points, raw.points)[1].max() <= 0.5


def test_disk_radius_20_within_0_3_px_and_staircase_removed():
    centre = (31.37, 30.81)
    m = disk_mask(20, centre, (63, 63))
    (c,) = slice_contours(m)
    (raw,) = slice_contours(m, smooth=False, resample=True, sample_spacing=1.0)  # a pixel
    radius = np.linalg.norm(c.points - centre, axis=1)
    assert abs(radius.mean() - 20) <= 0.3
    assert abs(np.sqrt(c.area / np.pi) - 20) <= 0.3
    # the staircase turns back and forth; the smoothed disk is (nearly) convex
    assert total_turning(raw.points) > 4.0
    assert total_turning(c.points) < 1.15
    # the guide's normals agree with the radial direction to within 10 degrees everywhere;
    # the points' too, but where pixel-true vertices were spliced in (measured 21 degrees
    # at most, where the smoothing put a centre 0.1 px from the circle on its wrong side)
    from slicerecon.contours.curves import normals

    for pts, worst in ((c.guide, 10), (c.points, 25)):
        n = normals(pts)
        radial = (pts - centre) / np.linalg.norm(pts - centre, axis=1)[:, None]
        assert np.degrees(np.arccos(np.clip(-(n * radial).sum(axis=1), -1, 1))).max() < worst
    assert_pixel_true(c.points, m)


def test_smoothing_samples_stay_within_half_a_pixel():
    """Without resampling, every smoothed sample is within 0.5 px of the raw polyline
    (the clamp), also on a shape with sharp corners and thin parts."""
    m = np.zeros((40, 40), bool)
    m[5:35, 5:8] = True  # 3 px wide bar
    m[5:8, 5:35] = True
    m[20, 10:38] = True  # 1 px wide line
    m[25:33, 25:33] = True
    for s, r in zip(slice_contours(m, resample=False, min_area=0),
                    slice_contours(m, smooth=False, resample=False, min_area=0)):
        assert closest_points(s.points, r.points)[1].max() <= 0.5 + 1e-9
        assert len(s.points) >= len(r.points)  # sampled every half pixel


#: Two loops of a frog skeleton slice (label 13, slice 133) that the smoothing would bring
#: within 0.19 px of each other without its clearance: a region cut by a diagonal of
#: background pixels.
FACING_LOOPS = np.array([[c == "#" for c in row] for row in """
.............
.............
......###.#..
.....########
.....########
#####.#######
######.######
#######.####.
########.##..
########.....
########.....
########.....
#######......""".split()])


def _facing_gap(cs, arc=smoothing_mod.SMOOTH_FACING_ARC_PX):
    """The least distance between samples of two loops, or of one loop more than ``arc``
    of arc apart (arc length measured along the loop, both ways)."""
    best = np.inf
    for a, ca in enumerate(cs):
        for b, cb in enumerate(cs[a:], start=a):
            d = np.linalg.norm(ca.points[:, None] - cb.points[None], axis=-1)
            if a == b:
                s = cumulative_length(ca.points, closed=True)
                sep = np.abs(s[:-1, None] - s[None, :-1])
                d = d[np.minimum(sep, s[-1] - sep) > arc]
            if d.size:
                best = min(best, float(d.min()))
    return best


def test_smoothing_keeps_facing_loops_apart(monkeypatch):
    """No two facing smoothing samples end closer than SMOOTH_CLEARANCE_PX (0.5 px): the
    raw loops pass at 1/sqrt(2) px, the smoothing alone would bring them to 0.19 px, a gap
    the level-set pieces of the loft cannot resolve."""
    c = smoothing_mod.SMOOTH_CLEARANCE_PX
    assert c == 0.5
    raw = slice_contours(FACING_LOOPS, smooth=False, resample=False)
    assert len(raw) == 2
    assert LinearRing(raw[0].points).distance(LinearRing(raw[1].points)) == pytest.approx(
        np.sqrt(0.5), abs=1e-9)
    kept = slice_contours(FACING_LOOPS, resample=False)
    assert _facing_gap(kept) >= c - 1e-9
    # resampled, a chord may cut a few hundredths of a pixel closer
    assert LinearRing(slice_contours(FACING_LOOPS)[0].points).distance(
        LinearRing(slice_contours(FACING_LOOPS)[1].points)) > c - 0.05
    # without the clearance the smoothing alone brings them to 0.19 px; held true to the
    # pixels, their vertices stop PIXEL_TRUE_MARGIN_PX = 0.25 px short of the centres
    # between them, which keeps them apart by more than that
    monkeypatch.setattr(smoothing_mod, "SMOOTH_CLEARANCE_PX", 0.0)
    gap = _facing_gap(slice_contours(FACING_LOOPS, resample=False))
    assert gap >= fidelity_mod.PIXEL_TRUE_MARGIN_PX - 1e-9


@pytest.mark.parametrize("kind", ["noise", "checkerboard", "slits"])
def test_smoothing_clearance_on_crowded_masks(kind):
    """Every pair of facing smoothing samples ends at least the clearance apart (their raw
    loops pass at 1/sqrt(2) px and more), on masks full of saddles and slits."""
    rng = np.random.default_rng(3)
    if kind == "noise":
        m = rng.random((30, 30)) < 0.55
    elif kind == "checkerboard":
        m = (np.indices((20, 20)) // 2).sum(axis=0) % 2 == 0
    else:  # one-pixel slits into a block, and one across its middle
        m = np.zeros((30, 30), bool)
        m[3:27, 3:27] = True
        m[3:20, 8:24:4] = False
        m[14, 3:27] = False
    cs = slice_contours(m, resample=False, min_area=0)
    assert _facing_gap(cs) >= smoothing_mod.SMOOTH_CLEARANCE_PX - 1e-9


def test_clearance_reach_matches_every_pair():
    """The KD-tree's reach of each sample equals the one from every pair of samples."""
    rng = np.random.default_rng(8)
    n = np.array([40, 25, 60])
    owner = np.repeat(np.arange(3), n)
    q = np.concatenate([np.arange(k) for k in n])
    u = rng.random((n.sum(), 2)) * 6.0
    got = smoothing_mod._clearance_reach(u, owner, q, n)
    c = smoothing_mod.SMOOTH_CLEARANCE_PX
    want = np.full(len(u), np.inf)
    for i in range(len(u)):
        for j in range(len(u)):
            if i == j:
                continue
            d = float(np.linalg.norm(u[i] - u[j]))
            gap = abs(q[i] - q[j])
            arc = min(gap, n[owner[i]] - gap) * smoothing_mod.SMOOTH_STEP_PX
            facing = owner[i] != owner[j] or arc > smoothing_mod.SMOOTH_FACING_ARC_PX
            if facing and d <= 2 * smoothing_mod.CONTOUR_MAX_SHIFT_PX + c:
                want[i] = min(want[i], max(0.0, (d - c) / 2))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.isfinite(got).sum() > 50 and (got == 0).any()  # the test has pairs of both kinds


@pytest.mark.parametrize("side", [10, 20, 40])
def test_square_keeps_its_area(side):
    m = np.zeros((side + 6, side + 6), bool)
    m[3:3 + side, 3:3 + side] = True
    (c,) = slice_contours(m)
    # four rounded corners, each losing at most half a pixel area (measured 1.5-2.0 total),
    # and the samples s px apart cut the corners' arcs, which turn once in all, by
    # pi s^2 / 6 at most (measured: 2.6 px^2 in all at side 40, s = 1.8 px)
    # held true to the pixels, the corners keep their pixels: the area is the square's to a
    # mean offset of 0.075 px along the sides (the low-pass bulges the sides out on a
    # square whose perimeter is under three pass bands: measured +2.96 px^2 at side 10,
    # +1.8 at 20, +1.2 at 40)
    assert_pixel_true(c.points, m)
    assert c.area == pytest.approx(side * side, abs=0.075 * 4 * side)
    (raw,) = slice_contours(m, smooth=False, resample=False)
    (kept,) = slice_contours(m, resample=False)
    assert closest_points(kept.points, raw.points)[1].max() <= 0.5 + 1e-9  # the clamp
    # the resampled points lie on chords between those samples, which at a rounded corner
    # pass a little farther out (measured 0.508 px at side 20)
    assert closest_points(c.points, raw.points)[1].max() <= 0.52
    # sides stay straight: points more than 7 px from a corner lie on the raw edges to
    # 0.1 px on sides of 30 px and more (the low-pass rings next to a sharp corner: measured
    # 0.07-0.08 px at sides 30-60), 0.2 px on sides of 20 px (0.18 px: both corners' rings)
    p = c.points
    far = (np.minimum(np.abs(p - 2.5), np.abs(p - (2.5 + side))).max(axis=1) > 7)
    edge = np.minimum(np.abs(p - 2.5), np.abs(p - (2.5 + side))).min(axis=1)
    if side >= 20:
        assert far.sum() > 10 and edge[far].max() < (0.1 if side >= 30 else 0.2)


# --------------------------------------------------------------------------------------
# physical coordinates and resampling
# --------------------------------------------------------------------------------------


def test_anisotropic_ellipse_in_mm():
    dy, dx = 0.8, 0.5
    x0, y0 = -12.3, 40.1
    a, b = 20.0, 13.0  # semi-axes in mm along x and y
    cx, cy = x0 + 30.2 * dx + 5.0, y0 + 20.4 * dy
    rows, cols = 45, 100
    yy, xx = np.mgrid[0:rows, 0:cols]
    x, y = x0 + xx * dx, y0 + yy * dy
    m = ((x - cx) / a) ** 2 + ((y - cy) / b) ** 2 <= 1
    (c,) = slice_contours(m, spacing=(dy, dx), offset=(x0, y0))
    p = c.points
    # extents within half a pixel of the semi-axes, in each axis's own pixel size
    assert (p[:, 0].max() - p[:, 0].min()) / 2 == pytest.approx(a, abs=0.5 * dx)
    assert (p[:, 1].max() - p[:, 1].min()) / 2 == pytest.approx(b, abs=0.5 * dy)
    assert c.area == pytest.approx(np.pi * a * b, rel=5e-3)
    # every point within half a pixel (in y, the coarser axis) of the ellipse
    f = np.sqrt(((p[:, 0] - cx) / a) ** 2 + ((p[:, 1] - cy) / b) ** 2)
    assert np.abs(f - 1).max() * b < 0.5 * dy
    # resampled at the default spacing, in units of the smaller pixel size dx = 0.5 mm
    dense = slice_contours(m, spacing=(dy, dx), offset=(x0, y0), resample=False)[0].points
    n = len(p)
    assert n == round(curve_length(dense) / default_spacing(dense, dx))


@pytest.mark.parametrize("smooth, sample_spacing", [(True, None), (True, 0.37), (False, 1.3)])
def test_resampled_spacing_is_uniform_in_arc_length(smooth, sample_spacing):
    dy, dx = 0.8, 0.5
    yy, xx = np.mgrid[0:40, 0:60]
    m = ((xx - 28.3) / 22) ** 2 + ((yy - 19.1) / 15) ** 2 <= 1
    m[15:24, 20:30] = False  # with a hole
    kw = dict(spacing=(dy, dx), offset=(2.0, 3.0), smooth=smooth)
    dense = slice_contours(m, resample=False, **kw)
    sampled = slice_contours(m, sample_spacing=sample_spacing, **kw)
    assert len(dense) == len(sampled) == 2
    for d, s in zip(dense, sampled):
        h = default_spacing(d.guide, min(dx, dy)) if sample_spacing is None else sample_spacing
        # the guides' samples lie on the dense guide, at arc lengths k * L / n from its first
        # point (the points are the guide's but where pixel-true vertices were spliced in)
        foot, dist, seg, u = closest_points(s.guide, d.guide)
        assert dist.max() < 1e-9
        cum = cumulative_length(d.guide)
        L = cum[-1]
        arc = cum[seg] + u * (cum[seg + 1] - cum[seg])
        n = len(s.guide)
        assert n == max(3, round(L / h))
        steps = np.diff(np.concatenate([arc, [L]]))
        np.testing.assert_allclose(steps, L / n, rtol=1e-9)


# --------------------------------------------------------------------------------------
# specks and connectivity
# --------------------------------------------------------------------------------------


def speck_mask():
    m = np.zeros((40, 40), bool)
    m[2:20, 2:20] = True  # big blob (depth 0)
    m[5, 5] = False  # pinhole: 1 pixel (0.5 px^2)
    m[10, 5:7] = False  # 2-pixel hole (1.5)
    m[14:16, 10] = False  # ...
    m[14, 11] = False  # L-shaped 3-pixel hole (2.5)
    m[30, 30] = True  # 1-pixel speck (0.5)
    m[25, 30:32] = True  # domino (1.5)
    m[33:35, 20] = True
    m[34, 21] = True  # L-tromino (2.5)
    return m


def test_specks_dropped_by_the_two_pixel_rule():
    m = speck_mask()
    everything = slice_contours(m, smooth=False, resample=False, min_area=0)
    assert sorted(abs(c.area) for c in everything) == [0.5, 0.5, 1.5, 1.5, 2.5, 2.5, 323.5]
    kept = slice_contours(m, smooth=False, resample=False)
    assert sorted(c.area for c in kept) == [-2.5, 2.5, 323.5]
    assert [(c.depth, c.parent) for c in kept] == [(0, -1), (1, 0), (0, -1)]
    # the rule scales with the pixel: same choice with dy = 0.5, dx = 3 (pixel area 1.5)
    scaled = slice_contours(m, spacing=(0.5, 3.0), smooth=False, resample=False)
    assert [c.area / 1.5 for c in scaled] == pytest.approx([c.area for c in kept])
    # an explicit threshold in mm^2
    assert len(slice_contours(m, smooth=False, resample=False, min_area=2.6)) == 1
    assert len(slice_contours(m, min_area=0)) == 7


def test_dropped_loop_takes_its_islands_along():
    m = np.zeros((12, 12), bool)
    m[1:11, 1:11] = True
    m[4:7, 4:7] = False  # 3 x 3 hole, 8.5 px^2
    m[5, 5] = True  # one-pixel island in it, 0.5 px^2
    all3 = slice_contours(m, smooth=False, resample=False, min_area=0)
    assert [(c.depth, c.parent, c.area) for c in all3] == [(0, -1, 99.5), (1, 0, -8.5), (2, 1, 0.5)]
    no_island = slice_contours(m, smooth=False, resample=False, min_area=1.0)
    assert [(c.depth, c.parent) for c in no_island] == [(0, -1), (1, 0)]
    no_hole = slice_contours(m, smooth=False, resample=False, min_area=9.0)
    assert [(c.depth, c.parent) for c in no_hole] == [(0, -1)]


def test_diagonal_pixels_are_separate_loops_that_do_not_touch():
    m = np.array([[1, 0], [0, 1]], bool)  # 2 x 2 checkerboard
    for smooth in (False, True):
        cs = slice_contours(m, min_area=0, smooth=smooth)
        assert len(cs) == 2 and all(c.depth == 0 for c in cs)
        assert_simple_and_disjoint(cs)
    raw = slice_contours(m, min_area=0, smooth=False, resample=False)
    assert [c.area for c in raw] == [0.5, 0.5]
    # the two diamonds pass each other at 1/sqrt(2) pixel at the saddle
    gap = LinearRing(raw[0].points).distance(LinearRing(raw[1].points))
    assert gap == pytest.approx(np.sqrt(0.5), abs=1e-12)
    # a diagonal chain of 6 pixels: 6 loops; its complement in a frame: one hole, since
    # the background is 8-connected and the label 4-connected
    chain = np.eye(6, dtype=bool)
    assert len(slice_contours(chain, min_area=0)) == 6
    framed = np.pad(~chain, 1, constant_values=True)
    cs = slice_contours(framed, min_area=0, smooth=False, resample=False)
    assert [(c.depth, c.parent) for c in cs][:2] == [(0, -1), (1, 0)]
    assert sum(c.depth == 1 for c in cs) == 1


@pytest.mark.parametrize("block", [1, 2, 3])
def test_checkerboard_noise_gives_valid_non_touching_loops(block):
    ij = np.indices((24, 24)) // block
    m = (ij.sum(axis=0) % 2 == 0)
    for smooth in (False, True):
        cs = slice_contours(m, min_area=0, smooth=smooth)
        assert len(cs) == (24 // block) ** 2 // 2
        assert_simple_and_disjoint(cs)


def test_random_noise_gives_valid_non_touching_loops():
    rng = np.random.default_rng(11)
    for p in (0.3, 0.5, 0.7):
        m = rng.random((50, 50)) < p
        for min_area in (0, None):
            cs = slice_contours(m, min_area=min_area)
            assert_simple_and_disjoint(cs)
            for c in cs:
                assert (c.area > 0) == (c.depth % 2 == 0)


# --------------------------------------------------------------------------------------
# the crossing check and its fallback
# --------------------------------------------------------------------------------------


def test_crossing_check_finds_crossings_touches_and_spikes():
    sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    far = sq + 10
    assert not contours_mod._crossing_loops([sq, far]).any()
    assert contours_mod._crossing_loops([sq, sq + [2, 2], far]).tolist() == [True, True, False]
    touching = np.array([[4, 1], [6, 1], [6, 3], [4, 3]], float)  # shares an edge piece
    assert contours_mod._crossing_loops([sq, touching]).tolist() == [True, True]
    corner = sq + [4, 4]  # meets sq at one corner point
    assert contours_mod._crossing_loops([sq, corner]).tolist() == [True, True]
    bowtie = np.array([[0, 0], [4, 4], [4, 0], [0, 4]], float)
    assert contours_mod._crossing_loops([bowtie]).tolist() == [True]
    spike = np.array([[0, 0], [4, 0], [4, 4], [4, 6], [4, 5], [0, 4]], float)
    assert contours_mod._crossing_loops([spike]).tolist() == [True]


def test_fallback_when_smoothing_would_cross(monkeypatch):
    """If the smoothed loops cross, the output falls back to unsmoothed loops, still valid."""
    m = np.array([[1, 0], [0, 1]], bool)

    def swollen(loops):  # an absurd "smoothing" that blows every loop up 3 times
        return [3.0 * (l - l.mean(axis=0)) + l.mean(axis=0) for l in smoothing_mod._lowpass(loops)]

    monkeypatch.setattr(contours_mod, "_lowpass", swollen)  # where slice_contours looks it up
    for kw in ({}, {"resample": False}):
        cs = slice_contours(m, min_area=0, **kw)
        assert_simple_and_disjoint(cs)
        # each falls back to its vertices slid along their pixel edges, which never cross
        # and hold the mask's pixels
        assert_pixel_true(np.vstack([cs[0].points]), m & np.array([[1, 0], [0, 0]], bool))
        assert all(c.smooth is None for c in cs)


# --------------------------------------------------------------------------------------
# hypothesis: random blobs
# --------------------------------------------------------------------------------------


@st.composite
def blobs(draw):
    rows = draw(st.integers(6, 40))
    cols = draw(st.integers(6, 40))
    yy, xx = np.mgrid[0:rows, 0:cols]
    m = np.zeros((rows, cols), bool)
    n_add = draw(st.integers(1, 6))
    n_cut = draw(st.integers(0, 3))
    for k in range(n_add + n_cut):
        cx = draw(st.floats(0, cols))
        cy = draw(st.floats(0, rows))
        r = draw(st.floats(0.3, 10))
        d = (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
        m = (m | d) if k < n_add else (m & ~d)
    dy = draw(st.floats(0.3, 2.0))
    dx = draw(st.floats(0.3, 2.0))
    return m, (dy, dx)


@settings(max_examples=60, deadline=None)
@given(blobs(), st.booleans())
def test_random_blobs_property(blob, smooth):
    m, spacing = blob
    offset = (1.5, -2.0)
    cs = slice_contours(m, spacing=spacing, offset=offset, smooth=smooth, min_area=0)
    raw = slice_contours(m, spacing=spacing, offset=offset, smooth=False, resample=False,
                         min_area=0)
    assert len(cs) == len(raw)
    assert_simple_and_disjoint(cs)
    for i, (c, r) in enumerate(zip(cs, raw)):
        assert (c.depth, c.parent) == (r.depth, r.parent)
        assert (c.area > 0) == (c.depth % 2 == 0) == (not c.is_hole)
        assert c.parent < i and (c.parent == -1) == (c.depth == 0)
        if c.parent >= 0:
            assert cs[c.parent].depth == c.depth - 1
        # within 0.6 px of the raw polyline (0.5 at the smoothing samples, plus the chords
        # of the final resampling)
        p, q = to_px(c.points, spacing, offset), to_px(r.points, spacing, offset)
        assert closest_points(p, q)[1].max() <= 0.6
    # total signed area against the pixel count: the raw polygons lose 1/8 px^2 per
    # corner, smoothing and resampling (down to a triangle for a single pixel) a bit more;
    # bounded by 0.3 px times the total raw perimeter (worst case: single pixels, 0.25)
    dy, dx = spacing
    total = sum(c.area for c in cs) / (dx * dy)
    perimeter = sum(curve_length(to_px(r.points, spacing, offset)) for r in raw)
    assert abs(total - m.sum()) <= 0.3 * perimeter + 1e-9
    # and smoothed or not, the loops hold exactly the mask's pixel centres (even-odd)
    got = fidelity_mod.rasterised([to_px(c.points, spacing, offset) for c in cs], m.shape)
    assert np.array_equal(got, m)


# --------------------------------------------------------------------------------------
# stacks
# --------------------------------------------------------------------------------------


def make_volume():
    lab = np.zeros((6, 30, 40), np.uint8)
    zz, yy, xx = np.mgrid[0:6, 0:30, 0:40]
    ball = (xx - 20.3) ** 2 + (yy - 14.8) ** 2 + ((zz - 2.5) * 4) ** 2 <= 10.5 ** 2
    lab[ball] = 2
    lab[1:3, 12:17, 18:22] = 0  # a hole on slices 1 and 2
    lab[:, 0:4, 30:40] = 3  # label 3 touches the border on every slice
    return lab


def test_stack_matches_slice_contours_on_whole_slices():
    lab = make_volume()
    spacing = (2.5, 0.7, 0.9)
    direction = np.diag([-1.0, -1.0, 1.0])
    vol = Volume.from_array(lab, spacing=spacing, origin=(10.0, -5.0, 3.0), direction=direction)
    fx, fy, fz = vol.frame_origin
    assert (fx, fy) == (-10.0, 5.0)
    for label in (2, 3):
        sc = stack_contours(vol, label)
        assert isinstance(sc, StackContours) and sc.label == label
        assert len(sc) == 6 and sc.spacing == spacing
        np.testing.assert_allclose(sc.z, fz + 2.5 * np.arange(6), atol=0)
        for k in range(6):
            whole = slice_contours(lab[k] == label, spacing=(0.7, 0.9), offset=(fx, fy))
            assert len(sc[k]) == len(whole)
            for a, b in zip(sc[k], whole):
                assert (a.depth, a.parent) == (b.depth, b.parent)
                np.testing.assert_allclose(a.points, b.points, atol=1e-9)
                assert isinstance(a, Contour)
        assert sc.n_contours == sum(len(s) for s in sc.slices)
    sc2 = stack_contours(vol, 2)
    assert sc2.nonempty().tolist() == [k for k in range(6) if (lab[k] == 2).sum() > 2]
    assert [len(sc2[k]) for k in (1, 2)] == [2, 2] and sc2[1][1].is_hole
    sc3 = stack_contours(vol, 3)
    assert sc3.nonempty().tolist() == list(range(6))
    # label 3 runs half a pixel over the top and right borders (rows 0, cols 39): in the
    # frame y = fy + row dy, x = fx + col dx
    raw_top = stack_contours(vol, 3, smooth=False)[0][0].points
    assert raw_top[:, 1].min() == pytest.approx(fy - 0.35, abs=1e-9)
    assert raw_top[:, 0].max() == pytest.approx(fx + 39.5 * 0.9, abs=1e-9)


def test_stack_options_and_progress(capsys):
    lab = make_volume()
    vol = Volume.from_array(lab, spacing=(2.0, 1.0, 1.0))
    sc = stack_contours(vol, 2, smooth=False, min_area=0, sample_spacing=2.0, progress=True)
    assert "contours of label 2" in capsys.readouterr().err
    raw = slice_contours(lab[2] == 2, smooth=False, resample=False, min_area=0)
    assert [len(c.points) for c in sc[2]] == [round(curve_length(r.points) / 2.0) for r in raw]
    assert "StackContours(label=2" in repr(sc)


def test_stack_errors():
    vol = Volume.from_array(make_volume(), spacing=(2.0, 1.0, 1.0), path="stack.tif")
    with pytest.raises(LabelError, match="stack.tif"):
        stack_contours(vol, 7)
    with pytest.raises(SpacingError, match="sample_spacing"):
        stack_contours(vol, 2, sample_spacing=-1)


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("mask, match", [
    (np.zeros((3, 4, 5), bool), "2D"),
    (np.zeros(5, bool), "2D"),
    (np.array([[0, 2], [1, 0]]), "0 and 1"),
    (np.array([[0.0, np.nan], [1.0, 0.0]]), "0 and 1"),
    (np.array([["a", "b"]]), "dtype"),
])
def test_bad_mask(mask, match):
    with pytest.raises(VolumeError, match=match):
        slice_contours(mask)


def test_mask_of_zeros_and_ones_accepted():
    m = np.zeros((8, 8))
    m[2:6, 2:6] = 1.0
    a = slice_contours(m)
    b = slice_contours(m.astype(bool))
    np.testing.assert_array_equal(a[0].points, b[0].points)


@pytest.mark.parametrize("kw, error, match", [
    (dict(spacing=(0.0, 1.0)), SpacingError, "spacing must be > 0"),
    (dict(spacing=(1.0, -2.0)), SpacingError, "spacing must be > 0"),
    (dict(spacing=(1.0, 1.0, 1.0)), SpacingError, "spacing must be two numbers"),
    (dict(spacing=(np.nan, 1.0)), SpacingError, "spacing must be finite"),
    (dict(spacing="ab"), SpacingError, "spacing must be two numbers"),
    (dict(offset=(0.0,)), VolumeError, "offset must be two numbers"),
    (dict(offset=(np.inf, 0.0)), VolumeError, "offset must be finite"),
    (dict(min_area=-1.0), SliceReconError, "min_area"),
    (dict(min_area=np.nan), SliceReconError, "min_area"),
    (dict(min_area="big"), SliceReconError, "min_area"),
    (dict(sample_spacing=0.0), SpacingError, "sample_spacing"),
    (dict(sample_spacing=np.inf), SpacingError, "sample_spacing"),
])
def test_bad_options(kw, error, match):
    m = np.zeros((8, 8), bool)
    m[2:6, 2:6] = True
    with pytest.raises(error, match=match):
        slice_contours(m, **kw)


# --------------------------------------------------------------------------------------
# the steps, one by one
# --------------------------------------------------------------------------------------


def _square(h, centre=(0.0, 0.0), ccw=True):
    sq = np.array([[-h, -h], [h, -h], [h, h], [-h, h]], float) + centre
    return sq if ccw else sq[::-1].copy()


def test_drop_specks_keeps_loops_of_min_area_and_up():
    loops = [_square(1.0), _square(0.25), _square(0.5, ccw=False)]
    area = np.array([signed_area(l) for l in loops])  # 4, 0.25, -1
    kept, kept_area = contours_mod._drop_specks(loops, area, 1.0)
    assert [k is l for k, l in zip(kept, [loops[0], loops[2]])] == [True, True]
    np.testing.assert_array_equal(kept_area, [4.0, -1.0])


@pytest.mark.parametrize("nesting", ["_nesting", "_nesting_by_cover"])
def test_nest_and_orient_orders_depth_first_and_orients_by_depth(nesting):
    """An island in a hole in an outer square, and a second, smaller outer square, given
    smallest first and all clockwise: out come the big square, its hole, the island, then
    the small square, counter-clockwise at even depths."""
    loops = [_square(0.5, ccw=False), _square(2.0, (20, 0), ccw=False),
             _square(2.0, ccw=False), _square(4.0, ccw=False)]
    area = np.array([signed_area(l) for l in loops])
    out, depth, parent = contours_mod._nest_and_orient(loops, area,
                                                       getattr(contours_mod, nesting))
    assert [abs(signed_area(l)) for l in out] == [64.0, 16.0, 1.0, 16.0]
    assert depth.tolist() == [0, 1, 2, 0] and parent.tolist() == [-1, 0, 1, -1]
    assert [signed_area(l) > 0 for l in out] == [True, False, True, True]
    assert out[3][0].tolist() == loops[1][0].tolist()  # reversed from the same start point


def test_untangled_falls_back_a_level_per_round():
    raw = [_square(1.0), _square(1.0, (3, 0))]
    swollen = [3.0 * (l - l.mean(axis=0)) + l.mean(axis=0) for l in raw]  # these cross
    far = [raw[0] + 100.0, raw[1]]
    sp = [0.5, 0.5]
    want_1 = [curves_resample(r, spacing=0.5) for r in raw]
    got = contours_mod._untangled(swollen, raw, sp, smoothed=True)
    assert all(np.array_equal(g, w) for g, w in zip(got, want_1))  # level 1
    got = contours_mod._untangled(swollen, raw, sp, smoothed=False)
    assert all(g is r for g, r in zip(got, raw))  # level 2: not resampled again
    got = contours_mod._untangled(swollen, raw, None, smoothed=True)
    assert all(g is r for g, r in zip(got, raw))  # no level 1 without resampling
    got = contours_mod._untangled(far, raw, sp, smoothed=True)
    assert all(g is f for g, f in zip(got, far))  # nothing crosses: as asked


def test_as_contours_read_only_with_the_area_of_the_points():
    (c,) = contours_mod._as_contours([_square(1.0).astype(np.float32)], np.array([0]),
                                     np.array([-1]))
    assert c.points.dtype == np.float64 and not c.points.flags.writeable
    assert (c.depth, c.parent, c.area) == (0, -1, 4.0)
    assert type(c.depth) is int and type(c.area) is float


def test_sample_spacings_given_or_per_loop():
    loops = [_square(2.0), _square(20.0)]
    np.testing.assert_array_equal(contours_mod._sample_spacings(loops, 0.7, 1.0), [0.7, 0.7])
    got = contours_mod._sample_spacings(loops, None, 1.0)
    np.testing.assert_allclose(got, [default_spacing(l, 1.0) for l in loops], rtol=1e-12)


def test_cleaned_loops_skip_empty_and_degenerate_and_name_the_bad_one():
    closed = np.vstack([_square(1.0), _square(1.0)[:1]])
    out = contours_mod._cleaned_loops([np.zeros((0, 2)), closed, [[0, 0], [1, 1], [2, 2]]])
    assert len(out) == 1 and np.array_equal(out[0], _square(1.0))
    with pytest.raises(CurveError, match=r"loops\[1\] must be \(n, 2\) float; got shape"):
        contours_mod._cleaned_loops([_square(1.0), np.zeros((4, 3))])
    with pytest.raises(CurveError, match=r"loops\[0\] holds NaN"):
        contours_mod._cleaned_loops([[[0, 0], [1, np.nan], [1, 1]]])


def test_repaired_keeps_simple_loops_and_rebuilds_overlaps():
    apart = [_square(1.0), _square(1.0, (5, 0))]
    assert contours_mod._repaired(apart) is apart
    rings = contours_mod._repaired([_square(1.0), _square(1.0, (1, 0))])
    # the even-odd region of two overlapping squares: two 1 x 2 rectangles
    assert sorted(abs(signed_area(r)) for r in rings) == [2.0, 2.0]


def test_uniform_samples_half_a_pixel_apart_on_the_loop():
    loops = [_square(5.0), _square(2.0, (20, 0))]
    u, owner, q, n, first, perimeter = smoothing_mod._uniform_samples(loops)
    np.testing.assert_allclose(perimeter, [40.0, 16.0])
    assert n.tolist() == [80, 32] and first.tolist() == [0, 80]
    assert owner.tolist() == [0] * 80 + [1] * 32 and q.tolist() == list(range(80)) + list(range(32))
    np.testing.assert_allclose(u[first], [l[0] for l in loops])
    np.testing.assert_allclose(np.linalg.norm(np.diff(u[:20], axis=0), axis=1), 0.5)
    for k, l in enumerate(loops):
        assert LinearRing(l).distance(shapely.MultiPoint(u[owner == k])) < 1e-12


def test_band_gains_pass_stop_and_raised_cosine_between():
    n = np.array([64])  # a loop of 32 px: mode m has wavelength 32 / m
    q = np.arange(64)
    gain = smoothing_mod._band_gains(np.array([32.0]), np.zeros(64, np.intp), q, n)
    mode = np.minimum(q, 64 - q)
    assert np.all(gain[mode <= 2] == 1.0)  # mean, ellipse, and 16 px
    assert np.all(gain[mode >= 4] == 0.0)  # 8 px and shorter
    assert gain[3] == pytest.approx(0.5 - 0.5 * np.cos(np.pi * (32 / 3 - 8) / 8))
    np.testing.assert_array_equal(gain[1:], gain[:0:-1])  # +m and -m alike


def test_clamped_moves_no_sample_more_than_its_reach():
    u = np.column_stack([np.arange(10.0) * 10, np.zeros(10)])
    shift = np.column_stack([np.linspace(0, 2, 10), np.zeros(10)])
    reach = np.linspace(0.0, 1.0, 10)
    out = smoothing_mod._clamped(u, shift, reach)
    np.testing.assert_allclose(out[:, 0] - u[:, 0], np.minimum(shift[:, 0], reach))
    np.testing.assert_array_equal(out[:, 1], 0.0)


def test_lowpass_moves_no_sample_more_than_half_a_pixel_nor_past_its_limit():
    from scipy import ndimage

    rng = np.random.default_rng(3)
    m = ndimage.binary_opening(rng.random((60, 60)) < 0.55, iterations=2)
    lp = smoothing_mod._Lowpass(contours_mod._raw_loops(m))
    assert np.all(lp.reach <= smoothing_mod.CONTOUR_MAX_SHIFT_PX)
    moved = np.linalg.norm(np.concatenate(lp.loops()) - lp.u, axis=1)
    assert moved.max() <= smoothing_mod.CONTOUR_MAX_SHIFT_PX + 1e-12
    limit = np.where(np.arange(len(lp.u)) % 2 == 0, 0.0, 0.1)
    moved = np.linalg.norm(np.concatenate(lp.loops(limit)) - lp.u, axis=1)
    assert np.all(moved <= limit + 1e-12)


def test_pixel_true_off_keeps_the_smoothing_alone():
    """``pixel_true=False``: the smoothed loops as they are, which cut a square's corner
    pixels; on, the same square's pixels all come back, the guide being that smoothing."""
    m = np.zeros((16, 16), bool)
    m[3:13, 3:13] = True
    (off,) = slice_contours(m, pixel_true=False)
    (on,) = slice_contours(m)
    assert off.smooth is None
    got = fidelity_mod.rasterised([off.points], m.shape)
    assert (m & ~got).sum() > 0  # the corners the smoothing cuts
    assert_pixel_true(on.points, m)
    np.testing.assert_allclose(on.guide, off.points, atol=1e-9)
