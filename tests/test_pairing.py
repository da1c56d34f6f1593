"""Pairing contours across slices: events by region overlap, nesting-aware."""

import numpy as np

from slicerecon.contours.slices import Contour, slice_contours
from slicerecon.contours.curves import signed_area
from slicerecon.surface.pairing import event_counts, pair_slices

T = np.linspace(0, 2 * np.pi, 96, endpoint=False)


def loop(cx, cy, r, *, hole=False, depth=None, parent=-1):
    pts = np.column_stack([cx + r * np.cos(T), cy + r * np.sin(T)])
    if hole:
        pts = pts[::-1]
    d = (1 if hole else 0) if depth is None else depth
    return Contour(pts, d, parent, signed_area(pts))


def events(a, b):
    return sorted(g.event for g in pair_slices(a, b))


def test_one_to_one_and_end_and_start():
    assert events([loop(0, 0, 5)], [loop(1, 0, 4)]) == ["1-1"]
    assert events([loop(0, 0, 5)], []) == ["1-0"]
    assert events([], [loop(0, 0, 5)]) == ["0-1"]


def test_disjoint_objects_are_not_joined():
    groups = pair_slices([loop(0, 0, 2)], [loop(10, 0, 2)])
    assert sorted(g.event for g in groups) == ["0-1", "1-0"]


def test_branch_merge_and_n_m():
    trunk = [loop(0, 0, 5)]
    two = [loop(-3, 0, 2.5), loop(3, 0, 2.5)]
    assert events(trunk, two) == ["1-n"]
    assert events(two, trunk) == ["n-1"]
    # two side by side, then two shifted so that each overlaps both: one n-m group
    a = [loop(-2, 0, 1.8), loop(2, 0, 1.8)]
    b = [loop(0, 2, 1.9), loop(0, -2, 1.9)]
    g = pair_slices(a, b)
    assert [x.event for x in g] == ["n-m"] and g[0].lower == (0, 1) and g[0].upper == (0, 1)


def test_holes_pair_with_holes_only():
    # annulus on both slices (a standing torus)
    lo = [loop(0, 0, 10), loop(0, 0, 4, hole=True, parent=0)]
    up = [loop(0.5, 0, 10), loop(0.5, 0, 4.5, hole=True, parent=0)]
    g = pair_slices(lo, up)
    assert [(x.event, x.is_hole, x.lower, x.upper) for x in g] == [
        ("1-1", False, (0,), (0,)), ("1-1", True, (1,), (1,))]


def test_hole_that_starts():
    # a disk, then a disk with a cavity: the cavity starts (0-1 hole event)
    g = pair_slices([loop(0, 0, 10)], [loop(0, 0, 10), loop(0, 0, 3, hole=True, parent=0)])
    assert sorted((x.event, x.is_hole) for x in g) == [("0-1", True), ("1-1", False)]


def test_island_in_a_hole_does_not_pair_with_the_solid_around_it():
    # slice k: an annulus whose hole (radius 6) is empty; slice k+1: a small disk inside
    # that hole.  The disk overlaps the annulus's loop interior but not its solid.
    lo = [loop(0, 0, 10), loop(0, 0, 6, hole=True, parent=0)]
    up = [loop(0, 0, 2)]
    ev = sorted((x.event, x.is_hole) for x in pair_slices(lo, up))
    assert ev == [("0-1", False), ("1-0", False), ("1-0", True)]


def test_min_overlap():
    a, b = [loop(0, 0, 2)], [loop(3.9, 0, 2)]  # a lens of about 0.06 mm^2
    assert events(a, b) == ["1-1"]
    assert sorted(g.event for g in pair_slices(a, b, min_overlap=0.05)) == ["1-1"]
    assert sorted(g.event for g in pair_slices(a, b, min_overlap=0.1)) == ["0-1", "1-0"]


def test_every_contour_in_exactly_one_group():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = [loop(*rng.uniform(-10, 10, 2), rng.uniform(1, 4)) for _ in range(rng.integers(0, 6))]
        b = [loop(*rng.uniform(-10, 10, 2), rng.uniform(1, 4)) for _ in range(rng.integers(1, 6))]
        g = pair_slices(a, b)
        lo = sorted(i for x in g for i in x.lower)
        up = sorted(i for x in g for i in x.upper)
        assert lo == list(range(len(a))) and up == list(range(len(b)))
        assert all(x.lower or x.upper for x in g)


def test_on_real_slice_contours():
    # two slices of a Y: a blob, then two blobs, through the contour extraction itself
    yy, xx = np.mgrid[:60, :60]
    k0 = (xx - 30) ** 2 + (yy - 30) ** 2 < 14 ** 2
    k1 = ((xx - 20) ** 2 + (yy - 30) ** 2 < 8 ** 2) | ((xx - 40) ** 2 + (yy - 30) ** 2 < 8 ** 2)
    g = pair_slices(slice_contours(k0), slice_contours(k1))
    assert event_counts(g) == {"1-n": 1}


def test_regions_that_just_miss_each_other_pair_within_the_reach():
    """A thread crossing the slices obliquely: its two cross-sections do not overlap, but
    they are nearer than the reach (the slice spacing: a surface leaning under 45 degrees
    from the slices' normal) and each is the other's nearest, so they are one 1-1 group;
    farther apart, an end and a start."""
    from slicerecon.contours.slices import Contour
    from slicerecon.surface.pairing import pair_slices

    t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    disk = lambda cx, r=1.0: Contour(np.column_stack([cx + r * np.cos(t), r * np.sin(t)]),
                                     0, -1, np.pi * r * r)
    lo, up = [disk(0.0)], [disk(3.5)]                      # 1.5 mm apart
    assert [g.event for g in pair_slices(lo, up)] == ["1-0", "0-1"]
    assert [g.event for g in pair_slices(lo, up, reach=2.0)] == ["1-1"]
    assert [g.event for g in pair_slices(lo, up, reach=1.0)] == ["1-0", "0-1"]
    # two ends below, one start above: only the nearer end joins it
    lo2 = [disk(0.0), disk(-4.0)]
    events = sorted(g.event for g in pair_slices(lo2, up, reach=10.0))
    assert events == ["1-0", "1-1"]
    g = next(g for g in pair_slices(lo2, up, reach=10.0) if g.event == "1-1")
    assert (g.lower, g.upper) == ((0,), (0,))
    # a region that overlaps one above is not joined to another by reach
    up2 = [disk(0.5), disk(3.5)]
    assert sorted(g.event for g in pair_slices(lo, up2, reach=10.0)) == ["0-1", "1-1"]
