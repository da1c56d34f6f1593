"""Ball-map correspondence, b-compatibility verdict and split at overlaps."""

import dataclasses

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from slicerecon.morph.ballmap import ball_map, gap_normals, prepare_pair
from slicerecon.morph.compatibility import check_compatibility
from slicerecon.morph.disks import disk_radius_to_segments, one_way
from slicerecon.morph.overlaps import split_at_overlaps
from slicerecon.errors import CompatibilityError, CurveError
from slicerecon.tolerances import BALL_EMPTY_REL


def circle(n, radius=1.0, centre=(0.0, 0.0), phase=0.0):
    t = phase + np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(t), np.sin(t)]) * radius + centre


def star(n, base=1.0, amps=((3, 0.1, 0.0),), centre=(0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rad = base + sum(a * np.sin(k * t + ph) for k, a, ph in amps)
    return np.column_stack([rad * np.cos(t), rad * np.sin(t)]) + centre


def seg_dist(points, curve, closed=True):
    """Brute force distance from each point to a polyline's segments."""
    a = curve if closed else curve[:-1]
    b = np.roll(curve, -1, axis=0) if closed else curve[1:]
    e = b - a
    d = points[:, None, :] - a[None]
    u = np.clip(np.einsum("kij,ij->ki", d, e) / np.einsum("ij,ij->i", e, e), 0, 1)
    f = a[None] + u[..., None] * e[None]
    return np.linalg.norm(points[:, None, :] - f, axis=2)


def assert_disks_exact(ow, own, other, closed=True, own_check=True):
    """Every disk touches ``other`` at q and holds no point of either curve inside."""
    r = ow.r
    assert np.all(np.isfinite(r))
    np.testing.assert_allclose(np.linalg.norm(ow.m - ow.q, axis=1), r, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ow.m - ow.p, axis=1), r, rtol=1e-10, atol=1e-12)
    # q lies on the other curve
    assert seg_dist(ow.q, other, closed).min(axis=1).max() < 1e-12
    # no point of the other curve's segments inside the disk
    dq = seg_dist(ow.m, other, closed).min(axis=1)
    assert np.all(dq >= r * (1 - BALL_EMPTY_REL) - 1e-13)
    if own_check:
        # the own curve: its vertices, and its segments except the two at p (a polygon's
        # edges at a vertex enter any disk tangent there by O(h^2 kappa^2) r)
        n = len(own)
        dv = np.linalg.norm(ow.m[:, None, :] - own[None], axis=2)
        dv[np.arange(n), np.arange(n)] = np.inf
        assert np.all(dv.min(axis=1) >= r * (1 - BALL_EMPTY_REL))
        ds = seg_dist(ow.m, own, closed)
        i = np.arange(n)
        ds[i, i] = np.inf
        ds[i, (i - 1) % ds.shape[1]] = np.inf
        assert np.all(ds.min(axis=1) >= r * (1 - BALL_EMPTY_REL))


# ----------------------------------------------------------------------------- closed forms


def test_concentric_circles_map_radially_with_half_the_gap():
    n = 400
    P, Q = circle(n, 2.0), circle(n, 1.0)
    bm = ball_map(P, Q)
    # from P's vertices: Q's vertex on the same ray, r = half the gap
    np.testing.assert_allclose(bm.forward.r, 0.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bm.forward.q, P / 2, rtol=0, atol=1e-12)
    # from Q's vertices the disk meets the two chords of P at the vertex first (a convex
    # corner of the gap): r = c / (1 + c), c = cos(h / 2), touching a chord at its tangency
    c = np.cos(np.pi / n)
    np.testing.assert_allclose(bm.backward.r, c / (1 + c), rtol=0, atol=1e-12)
    x = bm.backward.q
    tq = np.arctan2(Q[:, 1], Q[:, 0])
    side = np.sign(Q[:, 0] * x[:, 1] - Q[:, 1] * x[:, 0])
    tn = tq + side * np.pi / n
    on_chord = x[:, 0] * np.cos(tn) + x[:, 1] * np.sin(tn)
    np.testing.assert_allclose(on_chord, 2 * c, rtol=0, atol=1e-12)
    assert len(bm.p) == 2 * n
    assert check_compatibility(None, ball=bm).ok


def test_concentric_polygon_touches_the_chord_exactly():
    # Q's vertices half a step off P's: each disk from P touches the chord of Q whose line
    # is at distance cos(pi/n) from the centre, at its midpoint
    n = 90
    P = circle(n, 2.0)
    Q = circle(n, 1.0, phase=np.pi / n)
    ow = one_way(P, gap_normals(P, Q), Q)
    c = np.cos(np.pi / n)
    np.testing.assert_allclose(ow.r, (2.0 - c) / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ow.q, P / 2 * c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ow.u, 0.5, atol=1e-9)


def test_offset_circles_monotone_continuous_and_through_crossings():
    n = 600
    P = circle(n)
    Q = circle(n, centre=(0.6, 0.0))
    bm = ball_map(P, Q)
    v = check_compatibility(None, ball=bm)
    assert v.ok, v.summary()
    hP = 2 * np.pi / n
    # continuity: consecutive pairs move by at most one edge on each curve
    dp = np.linalg.norm(np.diff(np.vstack([bm.p, bm.p[:1]]), axis=0), axis=1)
    dq = np.linalg.norm(np.diff(np.vstack([bm.q, bm.q[:1]]), axis=0), axis=1)
    assert dp.max() <= hP * (1 + 1e-9) and dq.max() <= hP * (1 + 1e-9)
    # the map passes through the two crossing points (0.3, +-sqrt(0.91)), r -> 0 there
    for y in (np.sqrt(0.91), -np.sqrt(0.91)):
        x = np.array([0.3, y])
        near = np.linalg.norm(bm.p - x, axis=1) < hP
        assert near.any()
        assert bm.r[near].min() < hP
        assert np.linalg.norm(bm.q[near] - x, axis=1).min() < hP
    # normals flip side across the crossings: inward where p is outside Q
    inside_q = np.linalg.norm(P - (0.6, 0), axis=1) < 1
    radial_in = -P
    side = np.einsum("ij,ij->i", bm.forward.normal, radial_in)
    assert np.all(side[~inside_q] > 0) and np.all(side[inside_q] < 0)


def test_exact_zero_radius_where_curves_cross_at_a_shared_vertex():
    tc = np.arccos(0.3)
    P = circle(40, phase=tc)                         # a vertex at the crossing (0.3, sqrt(.91))
    Q = circle(40, centre=(0.6, 0.0), phase=np.pi - tc)  # a vertex there too
    x = np.array([0.3, np.sqrt(0.91)])
    bm = ball_map(P, Q)
    k = np.argmin(np.linalg.norm(bm.p - x, axis=1))
    assert np.linalg.norm(bm.p[k] - x) < 1e-12
    assert bm.r[k] == 0.0 and np.linalg.norm(bm.q[k] - bm.p[k]) < 1e-12


@pytest.mark.parametrize("nP,nQ", [(60, 45), (37, 80)])
def test_disks_exact_on_coarse_polygons(nP, nQ):
    P = star(nP, 1.0, ((3, 0.08, 0.3), (2, 0.05, 1.0)))
    Q = star(nQ, 0.7, ((5, 0.03, 0.0),), centre=(0.05, -0.02))
    bm = ball_map(P, Q)
    assert_disks_exact(bm.forward, P, Q)
    assert_disks_exact(bm.backward, Q, P)


def test_shrinking_ball_agrees_with_brute_force_over_all_segments():
    P = star(150, 1.0, ((3, 0.1, 0.2),))
    Q = star(170, 1.0, ((4, 0.08, 1.1),), centre=(0.3, 0.1))  # crossing pair
    N = gap_normals(P, Q)
    ow = one_way(P, N, Q)
    a, b = Q, np.roll(Q, -1, axis=0)
    r, x, _ = disk_radius_to_segments(P[:, None], N[:, None], a[None], b[None])
    j = np.argmin(r, axis=1)
    np.testing.assert_allclose(ow.r, r[np.arange(len(P)), j], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ow.q, x[np.arange(len(P)), j], atol=1e-10)


def test_segment_kernel_against_dense_points():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(200, 2))
    ang = rng.uniform(0, 2 * np.pi, 200)
    N = np.column_stack([np.cos(ang), np.sin(ang)])
    a = rng.normal(size=(200, 2)) * 2
    b = rng.normal(size=(200, 2)) * 2
    r, x, u = disk_radius_to_segments(p, N, a, b)
    # r(x) = |x-p|^2 / (2 N.(x-p)) on 20001 points of each segment
    uu = np.linspace(0, 1, 20001)
    pts = a[:, None] + uu[None, :, None] * (b - a)[:, None]
    d = pts - p[:, None]
    dn = np.einsum("kij,kj->ki", d, N)
    with np.errstate(divide="ignore", invalid="ignore"):
        rr = np.where(dn > 0, np.einsum("kij,kij->ki", d, d) / (2 * dn), np.inf)
    dense = rr.min(axis=1)
    fin = np.isfinite(r)
    assert np.array_equal(fin, np.isfinite(dense))
    assert np.all(r[fin] <= dense[fin] * (1 + 1e-12))
    assert np.all(dense[fin] - r[fin] <= 1e-4 * (1 + dense[fin]))
    np.testing.assert_allclose(x, a + u[:, None] * (b - a))
    np.testing.assert_allclose(np.linalg.norm(p + r[:, None] * N - x, axis=1)[fin], r[fin], rtol=1e-9)


def test_symmetry_swapping_P_and_Q_gives_the_same_pairs():
    P = star(200, 1.0, ((3, 0.07, 0.0),))
    Q = star(230, 1.0, ((2, 0.05, 0.5),), centre=(0.4, 0.0))
    a = ball_map(P, Q)
    b = ball_map(Q, P)
    ka = np.lexsort((a.p[:, 1], a.p[:, 0]))
    kb = np.lexsort((b.q[:, 1], b.q[:, 0]))
    np.testing.assert_allclose(a.p[ka], b.q[kb], atol=1e-12)
    np.testing.assert_allclose(a.q[ka], b.p[kb], atol=1e-12)
    np.testing.assert_allclose(a.r[ka], b.r[kb], atol=1e-12)


def test_every_vertex_is_in_the_lacing():
    P = circle(120)
    Q = circle(150, 0.8, centre=(0.1, 0.0))
    bm = ball_map(P, Q)
    vp = bm.vertex_p[bm.vertex_p >= 0]
    vq = bm.vertex_q[bm.vertex_q >= 0]
    # every vertex is in the lacing; several pairs may share one (the fan at a convex vertex)
    assert np.array_equal(np.unique(vp), np.arange(120))
    assert np.array_equal(np.unique(vq), np.arange(150))
    np.testing.assert_array_equal(bm.p[bm.vertex_p >= 0], bm.P[vp])
    np.testing.assert_array_equal(bm.q[bm.vertex_q >= 0], bm.Q[vq])
    # each vertex is the source of exactly one pair (or of one pair shared with its partner)
    src_p = np.sort(bm.vertex_p[bm.source == 0])
    assert np.array_equal(src_p, np.arange(120))


def test_orientation_of_Q_is_matched_to_P():
    P = circle(100)
    Q = circle(100, 0.5)[::-1]
    bm = ball_map(P, Q)
    assert bm.q_reversed
    assert check_compatibility(None, ball=bm).ok


# ----------------------------------------------------------------------------- strokes


def test_strokes_half_ellipse_and_half_circle():
    t = np.linspace(0, np.pi, 201)
    P = np.column_stack([np.cos(t), 0.5 * np.sin(t)])
    Q = np.column_stack([np.cos(t), np.sin(t)])
    bm = ball_map(P, Q, closed=False)
    v = check_compatibility(None, ball=bm)
    assert v.ok, v.summary()
    # the end points map to themselves with r = 0
    assert bm.r[0] == 0 and bm.r[-1] == 0
    np.testing.assert_allclose(bm.p[[0, -1]], P[[0, -1]])
    # on the axis of symmetry the disk from (0, 0.5) meets the two chords of Q at (0, 1)
    # (h = pi / 200 apart): r = c / (2 (1 + c)), c = cos(h / 2); 0.25 for the smooth curves
    c = np.cos(np.pi / 400)
    assert abs(bm.forward.r[100] - c / (2 * (1 + c))) < 1e-12
    assert np.all(np.diff(bm.s_p) >= 0) and np.all(np.diff(bm.s_q) >= -1e-12)


def test_crossing_strokes_flip_side():
    x = np.linspace(0, 1, 301)
    P = np.column_stack([x, 0.15 * np.sin(2 * np.pi * x)])
    Q = np.column_stack([x, -0.1 * np.sin(2 * np.pi * x)])
    bm = ball_map(P, Q, closed=False)
    v = check_compatibility(None, ball=bm)
    assert v.ok, v.summary()
    N = bm.forward.normal
    left = x < 0.5 - 1e-9
    right = x > 0.5 + 1e-9
    assert np.all(N[left & (x > 0), 1] < 0) and np.all(N[right & (x < 1), 1] > 0)
    k = np.argmin(np.abs(bm.p[:, 0] - 0.5))
    assert bm.r[k] < 1e-9


def test_reversed_stroke_Q_is_turned_round():
    t = np.linspace(0, np.pi, 50)
    P = np.column_stack([np.cos(t), 0.5 * np.sin(t)])
    Q = np.column_stack([np.cos(t), np.sin(t)])[::-1]
    bm = ball_map(P, Q, closed=False)
    assert bm.q_reversed and check_compatibility(None, ball=bm).ok


# ----------------------------------------------------------------------------- verdict


def test_verdict_flags_disks_that_the_own_curve_enters():
    # a wavy Q inside a circle: the disks from Q's valleys are entered by the valley walls
    P = circle(300, 1.0)
    Q = star(400, 0.6, ((8, 0.25, 0.0),))
    v = check_compatibility(P, Q)
    assert not v.ok
    bad = [f for f in v.failures if f.reason == "disk not empty" and f.curve == "Q"]
    assert len(bad) == 8
    # each failing interval of Q holds a valley (sin(8 t) = -1)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(np.vstack([Q, Q[:1]]), axis=0), axis=1))])
    tv = (1.5 * np.pi + 2 * np.pi * np.arange(8)) / 8
    valleys = s[np.round(tv / (2 * np.pi) * 400).astype(int) % 400]
    for f in bad:
        if f.start <= f.end:
            inside = (valleys >= f.start - 1e-9) & (valleys <= f.end + 1e-9)
        else:  # wraps past the start of the loop
            inside = (valleys >= f.start - 1e-9) | (valleys <= f.end + 1e-9)
        assert inside.sum() == 1
    assert "disk not empty" in v.summary()


def test_verdict_flags_samples_whose_disk_touches_nothing():
    P = circle(100)
    Q = circle(100, centre=(5.0, 0.0))
    v = check_compatibility(P, Q)
    assert not v.ok
    onto = [f for f in v.failures if f.reason == "not onto" and f.curve == "P"]
    assert onto
    # the samples with no contact face away from Q: x < 0 on P
    for f in onto:
        mid = 0.5 * (f.start + f.end)
        assert np.cos(mid) < 0.1


def test_verdict_flags_a_backward_step():
    bm = ball_map(circle(80), circle(80, 0.5))
    s_q = bm.s_q.copy()
    s_q[[20, 21]] = s_q[[21, 20]]
    v = check_compatibility(None, ball=dataclasses.replace(bm, s_q=s_q))
    assert not v.ok
    f = [f for f in v.failures if f.reason == "not monotone"]
    assert len(f) == 1 and f[0].curve == "Q"
    assert f[0].start == pytest.approx(min(s_q[20], s_q[21]))


def test_compatible_verdict_is_truthy():
    v = check_compatibility(circle(64), circle(64, 0.5))
    assert v and v.summary() == "b-compatible" and not v.failures


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("P,Q,closed,match,err", [
    (np.zeros((2, 2)) + [[0, 0], [1, 0]], circle(10), True, "at least 3 points", CurveError),
    (np.array([[0, 0], [1, np.nan], [0, 1.0]]), circle(10), True, "NaN", CurveError),
    (np.array([[0, 0], [1, 1], [1, 0], [0, 1.0]]), circle(10), True, "intersects itself", CurveError),
    (circle(10), np.array([[0, 0], [1, 0], [1, 0], [0, 1.0]]), True, "repeats a point", CurveError),
    (np.zeros((4, 3)), circle(10), True, r"\(n, 2\)", CurveError),
    (circle(10), circle(10, 0.5), (True, False), "loop but Q is a stroke", CompatibilityError),
    (np.array([[0, 0], [1, 0.]]), np.array([[0, 0], [1, 0.5]]), False, "share both end points",
     CompatibilityError),
])
def test_bad_input(P, Q, closed, match, err):
    with pytest.raises(err, match=match):
        ball_map(P, Q, closed=closed)


def test_error_messages_name_the_curve():
    with pytest.raises(CurveError, match="^a.csv intersects itself"):
        prepare_pair(np.array([[0, 0], [1, 1], [1, 0], [0, 1.0]]), circle(8), names=("a.csv", "b.csv"))


# ----------------------------------------------------------------------------- properties


@st.composite
def compatible_pairs(draw):
    """Smooth, b-compatible loops: Q a shrunken, shifted or crossing perturbed copy of P."""
    ks = draw(st.lists(st.integers(2, 4), min_size=1, max_size=2))
    amps = [(k, draw(st.floats(0.0, 0.04)), draw(st.floats(0, 2 * np.pi))) for k in ks]
    mode = draw(st.sampled_from(["nested", "crossing"]))
    nP = draw(st.integers(150, 260))
    nQ = draw(st.integers(150, 260))
    P = star(nP, 1.0, amps)
    amps_q = [(k, draw(st.floats(0.0, 0.03)), draw(st.floats(0, 2 * np.pi))) for k in (2, 3)]
    if mode == "nested":
        scale = draw(st.floats(0.75, 0.9))
        shift = (draw(st.floats(-0.05, 0.05)), draw(st.floats(-0.05, 0.05)))
    else:
        scale = draw(st.floats(0.9, 1.1))
        ang = draw(st.floats(0, 2 * np.pi))
        d = draw(st.floats(0.1, 0.4))
        shift = (d * np.cos(ang), d * np.sin(ang))
    Q = star(nQ, scale, amps_q, centre=shift)
    return P, Q


@settings(max_examples=25, deadline=None)
@given(compatible_pairs())
def test_property_monotone_onto_symmetric(pair):
    P, Q = pair
    a = ball_map(P, Q)
    v = check_compatibility(None, ball=a)
    assert v.ok, v.summary()
    # every vertex of both curves is in the lacing (onto), consecutive pairs are neighbours
    assert np.array_equal(np.unique(a.vertex_p[a.vertex_p >= 0]), np.arange(len(P)))
    assert np.array_equal(np.unique(a.vertex_q[a.vertex_q >= 0]), np.arange(len(Q)))
    # symmetric: the map from Q to P has the same pairs
    b = ball_map(Q, P)
    assert len(a.p) == len(b.p)
    ka = np.lexsort((a.p[:, 1], a.p[:, 0], a.q[:, 1], a.q[:, 0]))
    kb = np.lexsort((b.q[:, 1], b.q[:, 0], b.p[:, 1], b.p[:, 0]))
    np.testing.assert_allclose(a.p[ka], b.q[kb], atol=1e-12)
    np.testing.assert_allclose(a.q[ka], b.p[kb], atol=1e-12)
    # the lacing is the skeleton of an isotopy: circular b-morph frames are simple loops
    import shapely

    from slicerecon.morph.paths import make_path

    path = make_path("circular", a.p, a.m, a.q, normal=a.normal_p)
    for t in (0.25, 0.5, 0.75):
        assert shapely.LinearRing(path.point(t)).is_simple
    # disks exact and empty against the other curve
    for ow, other in ((a.forward, Q), (a.backward, P)):
        dq = seg_dist(ow.m, other).min(axis=1)
        assert np.all(dq >= ow.r * (1 - BALL_EMPTY_REL) - 1e-13)
        np.testing.assert_allclose(np.linalg.norm(ow.m - ow.q, axis=1), ow.r, rtol=1e-10, atol=1e-13)


# ----------------------------------------------------------------------------- split at overlaps


def bumped(P, lo, hi, depth):
    """P with the vertices at angles in (lo, hi) pushed inwards by a smooth bump."""
    t = np.mod(np.arctan2(P[:, 1], P[:, 0]), 2 * np.pi)
    w = np.clip((t - lo) / (hi - lo), 0, 1)
    bump = np.where((t > lo) & (t < hi), np.sin(np.pi * w) ** 2, 0.0)
    return P * (1 - depth * bump)[:, None]


def test_split_one_shared_stretch():
    P = circle(120)
    Q = bumped(P, 1.0, 2.0, 0.15)
    ov = split_at_overlaps(P, Q)
    assert not ov.whole
    assert len(ov.static) == 1 and len(ov.strokes) == 1
    piece = ov.strokes[0]
    np.testing.assert_array_equal(piece.P[[0, -1]], piece.Q[[0, -1]])
    np.testing.assert_array_equal(piece.P, P[piece.p_index])
    np.testing.assert_array_equal(piece.Q[1:-1], Q[piece.q_index[1:-1]])
    moving = np.flatnonzero(np.linalg.norm(P - Q, axis=1) > 0)
    # the stroke spans the moving vertices plus one shared vertex at each end
    assert set(moving) == set(piece.p_index[1:-1])
    static = ov.static[0]
    assert len(static.p_index) + len(moving) == 120 and not set(static.p_index) & set(moving)
    # and the stroke pair is b-morphable
    assert check_compatibility(piece.P, piece.Q, closed=False).ok


def test_split_two_stretches_in_order():
    P = circle(150)
    Q = bumped(bumped(P, 0.5, 1.2, 0.08), 3.5, 4.5, 0.12)
    ov = split_at_overlaps(P, Q)
    assert len(ov.static) == 2 and len(ov.strokes) == 2
    firsts = [int(s.p_index[0]) for s in ov.strokes]
    t = 2 * np.pi * np.array(firsts) / 150
    assert np.any((t > 0.3) & (t < 0.6)) and np.any((t > 3.3) & (t < 3.6))


def test_split_nothing_shared_and_all_shared():
    P = circle(60)
    assert split_at_overlaps(P, circle(60, 0.5)).whole
    ov = split_at_overlaps(P, P.copy())
    assert len(ov.static) == 1 and not ov.strokes and len(ov.static[0].p_index) == 60


def test_split_strokes_with_shared_middle():
    x = np.linspace(0, 3, 91)
    P = np.column_stack([x, np.zeros_like(x)])
    y = np.where(x < 1, np.sin(np.pi * x) * 0.3, np.where(x > 2, np.sin(np.pi * (x - 2)) * 0.3, 0.0))
    Q = np.column_stack([x, y])
    ov = split_at_overlaps(P, Q, closed=False)
    assert len(ov.strokes) == 2
    assert any(len(s.p_index) > 2 for s in ov.static)
    for s in ov.strokes:
        assert check_compatibility(s.P, s.Q, closed=False).ok


def test_a_bump_tighter_than_its_disks_is_not_b_compatible():
    # the bump's bottom bends with radius ~0.17 < the disks' radius ~0.15..0.3: Q enters them
    P = circle(120)
    Q = bumped(P, 1.0, 2.0, 0.3)
    v = check_compatibility(P, Q)
    assert not v.ok
    f = [f for f in v.failures if f.reason == "disk not empty"]
    assert f and all(f_.curve == "Q" for f_ in f)
    # the failing stretch is at the bottom of the bump (angle 1.5)
    s_mid = 0.5 * (f[0].start + f[0].end)
    cum = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(np.vstack([Q, Q[:1]]), axis=0), axis=1))])
    k = np.searchsorted(cum, s_mid)
    assert abs(np.arctan2(Q[k, 1], Q[k, 0]) - 1.5) < 0.1


def test_split_stretch_wrapping_past_vertex_zero():
    P = circle(120)
    Q = bumped(P, 2.0, 3.0, 0.1)
    for shift in (50, 90):  # the shared stretch, then the moving one, wraps past index 0
        ov = split_at_overlaps(np.roll(P, shift, axis=0), np.roll(Q, shift, axis=0))
        assert len(ov.static) == 1 and len(ov.strokes) == 1
        moving = np.flatnonzero(np.linalg.norm(np.roll(P - Q, shift, axis=0), axis=1) > 0)
        assert set(ov.strokes[0].p_index[1:-1]) == set(moving)
        assert len(ov.static[0].p_index) == 120 - len(moving)


def test_split_when_Q_is_sampled_differently_along_the_shared_stretch():
    P = circle(120)
    Q = bumped(P, 1.0, 2.0, 0.1)
    nxt = np.roll(P, -1, axis=0)
    Q = np.vstack([Q[:60], 0.5 * (P[60:] + nxt[60:])])  # Q's vertices on P's edge midpoints
    # P's vertices there are h^2 / 8 = 3.4e-4 off Q's chords: a stroke at the default
    # tolerance (1e-3 of an edge), shared with a tolerance above that
    assert len(split_at_overlaps(P, Q).strokes) == 2
    ov = split_at_overlaps(P, Q, tol=1e-3)
    assert len(ov.strokes) == 1
    piece = ov.strokes[0]
    assert check_compatibility(piece.P, piece.Q, closed=False).ok
    # the static stretch on Q holds the midpoints and the unchanged vertices
    assert len(ov.static[0].q_index) + len(piece.q_index) - 2 == len(Q)


def test_split_strokes_sharing_their_first_stretch():
    x = np.linspace(0, 2, 61)
    P = np.column_stack([x, 0 * x])
    Q = np.column_stack([x, np.where(x > 1, 0.2 * np.sin(np.pi * (x - 1)), 0.0)])
    ov = split_at_overlaps(P, Q, closed=False)
    assert len(ov.strokes) == 1
    np.testing.assert_array_equal(ov.static[0].p_index, np.arange(31))
    np.testing.assert_array_equal(ov.strokes[0].p_index, np.arange(30, 61))


@pytest.mark.parametrize("closed", [True, False])
def test_capsule_tree_finds_exactly_the_segments_within_reach(closed):
    from slicerecon.morph.disks import CapsuleTree

    rng = np.random.default_rng(5)
    Q = star(333, 1.0, ((3, 0.1, 0.0), (7, 0.03, 1.0)))
    m = rng.uniform(-1.3, 1.3, size=(400, 2))
    r = rng.uniform(0.0, 0.6, 400)
    samp, seg = CapsuleTree(Q, closed=closed).segments_reaching(m, r, np.arange(400))
    d = seg_dist(m, Q, closed)                       # (400, nseg) brute force
    want = set(zip(*np.nonzero(d <= r[:, None])))
    got = set(zip(samp.tolist(), seg.tolist()))
    assert want <= got
    extra = np.array([d[i, j] - r[i] for i, j in got - want])
    assert extra.size == 0 or extra.max() <= 1e-9 * r.max() + 1e-12


@pytest.mark.parametrize("factor,ok", [(0.9, True), (0.97, True), (1.03, False), (1.1, False)])
def test_mirror_s_strokes_are_b_compatible_up_to_a_closed_form_amplitude(factor, ok):
    # P = (a sin(2 pi t), L (t - 1/2)) and its mirror Q = (-x, y) bound two lobes.  The disk
    # centred on the axis at a lobe's middle touches the widest points at radius a; it is
    # maximal (the medial axis stays the axis) while the curvature there, a (2 pi / L)^2, is
    # at most 1 / a: a <= L / (2 pi).  Beyond, the disk meets the curve elsewhere first.
    L = 20.0
    a = factor * L / (2 * np.pi)
    t = np.linspace(0, 1, 301)
    P = np.column_stack([a * np.sin(2 * np.pi * t), L * (t - 0.5)])
    P[0], P[-1] = (0, -L / 2), (0, L / 2)
    v = check_compatibility(P, P * [-1, 1], closed=False)
    assert v.ok == ok, v.summary()
    if not ok:
        assert any(f.reason == "disk not empty" for f in v.failures)


# ---------------------------------------------------------------- local re-lacing

def _notched_pair():
    """A circle and a slightly larger one with a narrow notch: the ball-map folds at the
    notch (not monotone on Q) and is fine everywhere else."""
    t = 2 * np.pi * np.arange(126) / 126
    P = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    u = 2 * np.pi * np.arange(134) / 134
    r = 10.6 - 1.6 * np.exp(-(np.angle(np.exp(1j * (u - 1.0))) / 0.06) ** 2)
    return P, np.column_stack([r * np.cos(u), r * np.sin(u)])


def _one_turn(s, L):
    steps = np.diff(s, append=s[0] + L) % L
    steps[np.abs(steps - L) < 1e-12 * L] = 0.0
    return steps.sum() <= L * (1 + 1e-9)


def test_repair_lacing_relaces_only_the_failing_stretch():
    from slicerecon.morph.relace import repair_lacing

    P, Q = _notched_pair()
    bm = ball_map(P, Q)
    verdict = check_compatibility(P, Q, ball=bm)
    assert not verdict.ok and not _one_turn(bm.s_q, bm.length_q)
    fixed = repair_lacing(bm, verdict)
    assert fixed is not None and fixed.n_stretches == 1
    new = fixed.ball
    # ordered along both curves, one turn each
    assert _one_turn(new.s_p, new.length_p) and _one_turn(new.s_q, new.length_q)
    # every vertex of both curves is still the source of a pair
    assert set(range(len(P))) <= set(new.vertex_p[new.vertex_p >= 0].tolist())
    assert set(range(len(Q))) <= set(new.vertex_q[new.vertex_q >= 0].tolist())
    # the new pairs lie on the curves, at the notch (angle 1 rad), and nowhere else
    from slicerecon.contours.curves import closest_points

    rep = fixed.repaired
    assert closest_points(new.p[rep], P, closed=True)[1].max() < 1e-9
    assert closest_points(new.q[rep], Q, closed=True)[1].max() < 1e-9
    ang = np.angle(np.exp(1j * (np.arctan2(new.q[rep, 1], new.q[rep, 0]) - 1.0)))
    assert np.abs(ang).max() < 0.35
    assert 0 < fixed.fraction < 0.06
    # the good pairs are the ball-map's own, disks and all
    old = {tuple(np.round(x, 12)) for x in np.hstack([bm.p, bm.q, bm.m])}
    kept = np.hstack([new.p[~rep], new.q[~rep], new.m[~rep]])
    assert all(tuple(np.round(x, 12)) in old for x in kept)
    np.testing.assert_allclose(np.linalg.norm(new.m[~rep] - new.p[~rep], axis=1), new.r[~rep],
                               atol=1e-9)


def test_repair_lacing_refuses_long_failures_and_compatible_pairs():
    from slicerecon.morph.relace import repair_lacing

    t = 2 * np.pi * np.arange(150) / 150
    E = np.column_stack([12 * np.cos(t), 4 * np.sin(t)])
    E2 = np.column_stack([-4 * np.sin(t), 12 * np.cos(t)])  # the same ellipse turned 90 degrees
    bm = ball_map(E, E2)
    v = check_compatibility(E, E2, ball=bm)
    assert not v.ok and repair_lacing(bm, v) is None
    P, Q = _notched_pair()
    bm = ball_map(P, Q)
    v = check_compatibility(P, Q, ball=bm)
    assert repair_lacing(bm, v, max_fraction=0.01) is None   # 4 % of P is more than 1 %
    ok = check_compatibility(P, 1.1 * P)
    assert ok.ok and repair_lacing(ok.ball_map, ok) is None


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.5, 2.0), st.floats(0.02, 0.12), st.floats(-1.0, 1.0))
# a vertex of Q whose own disk is not empty and that no pair of the merged map reaches: its
# failure is an interval of no length with no pair in it (it was left out of the re-lacing)
@example(seed=450, depth=1.0, width=0.03125, shift=-1.0)
def test_repaired_lacing_is_ordered_and_covers_every_vertex(seed, depth, width, shift):
    """Whatever the notch (depth, angular width, a shift of the centre), a lacing that
    repair_lacing returns keeps the order along both curves and pairs every vertex."""
    from slicerecon.morph.relace import repair_lacing

    rng = np.random.default_rng(seed)
    t = 2 * np.pi * np.arange(120) / 120
    P = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    u = 2 * np.pi * np.arange(130) / 130
    at = rng.uniform(0, 2 * np.pi)
    r = 10.5 - depth * np.exp(-(np.angle(np.exp(1j * (u - at))) / width) ** 2)
    Q = np.column_stack([shift + r * np.cos(u), r * np.sin(u)])
    bm = ball_map(P, Q)
    v = check_compatibility(P, Q, ball=bm)
    fixed = repair_lacing(bm, v)
    if v.ok:
        assert fixed is None
        return
    if fixed is None:
        return  # too long to re-lace: the loft lofts it shape-based
    new = fixed.ball
    assert _one_turn(new.s_p, new.length_p) and _one_turn(new.s_q, new.length_q)
    assert set(range(len(P))) <= set(new.vertex_p[new.vertex_p >= 0].tolist())
    assert set(range(len(Q))) <= set(new.vertex_q[new.vertex_q >= 0].tolist())
    assert 0 < fixed.fraction <= 0.25 and fixed.repaired.any()
    assert len(new.p) == len(new.q) == len(new.s_p) == len(fixed.repaired)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), closed=st.booleans())
def test_capsules_hold_their_segments_and_the_reused_tree_gives_the_same_verdict(seed, closed):
    """Every capsule of every level holds all the points of the segments below it (sampled
    densely), and :func:`check_compatibility` with the capsule trees the ball-map was found
    with (or, on curves small enough, its every-vertex test) gives exactly the verdict it
    gives when it builds new trees."""
    from unittest import mock

    from slicerecon.morph import disks
    from slicerecon.morph.disks import CapsuleTree

    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 200))
    amps = ((int(rng.integers(2, 7)), rng.uniform(0, 0.25), rng.uniform(0, 6)),)
    P = star(n, 1.0, amps)
    Q = star(int(rng.integers(5, 200)), rng.uniform(0.6, 1.4), amps, centre=rng.normal(0, 0.1, 2))
    if not closed:
        P, Q = P[: n // 2 + 2], Q[: len(Q) // 2 + 2]
        Q[0], Q[-1] = P[0], P[-1]
    try:
        bm = ball_map(P, Q, closed=closed)
    except (CurveError, CompatibilityError):
        return
    tree = bm.backward.ctree
    if len(bm.P) * len(bm.Q) > disks._ALL_PAIRS:  # mapped with the trees
        assert isinstance(tree, CapsuleTree) and np.array_equal(tree.curve, bm.P)
    else:
        tree = CapsuleTree(bm.P, closed=closed)
    t = np.linspace(0, 1, 9)
    pts = (tree.a[:, None, :] + t[None, :, None] * (tree.b - tree.a)[:, None, :])  # (s, 9, 2)
    for level, (ax, ay, ex, ey, inv, rad) in enumerate(tree.levels[::-1]):
        span = 2 ** level  # node i of this level covers segments [i span, (i + 1) span)
        node = np.arange(len(tree.a)) // span
        x = pts - np.stack([ax, ay], axis=1)[node][:, None, :]
        e = np.stack([ex, ey], axis=1)[node][:, None, :]
        u = np.clip(np.sum(x * e, axis=2) * inv[node][:, None], 0.0, 1.0)
        d = np.linalg.norm(x - u[..., None] * e, axis=2)
        assert np.all(d <= rad[node][:, None] * (1 + 1e-9) + 1e-12)
    fresh = dataclasses.replace(bm, forward=dataclasses.replace(bm.forward, ctree=None),
                                backward=dataclasses.replace(bm.backward, ctree=None))
    a = check_compatibility(P, Q, ball=bm, closed=closed)
    with mock.patch.object(disks, "_ALL_PAIRS", 0):  # the capsules, always
        b = check_compatibility(P, Q, ball=fresh, closed=closed)
    assert a.ok == b.ok
    assert [(f.curve, f.start, f.end, f.reason) for f in a.failures] == \
        [(f.curve, f.start, f.end, f.reason) for f in b.failures]


@pytest.mark.parametrize("amp", [1.6e-304, -1e-200, 3e-160])
def test_curves_that_coincide_to_round_off_give_finite_disks_and_no_overflow(amp):
    """Strokes offset by 1e-160 mm or less: the tangent disks' radii (1e300 and more) used to
    overflow their squares and centres (RuntimeWarning, an error in the tests); radii are
    capped at DISK_RADIUS_CAP, where a disk is a half-plane, and the map is still made."""
    import warnings

    from slicerecon.morph.ballmap import ball_map
    from slicerecon.morph.compatibility import check_compatibility
    from slicerecon.tolerances import DISK_RADIUS_CAP

    x1, x2 = np.linspace(0, 1, 60), np.linspace(0, 1, 61)
    P = np.column_stack([x1, np.zeros(60)])
    Q = np.column_stack([x2, amp * np.sin(3 * np.pi * x2)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bm = ball_map(P, Q, closed=False)
        check_compatibility(P, Q, closed=False, ball=bm)
    r = np.concatenate([bm.forward.r, bm.backward.r])
    assert np.all(np.isfinite(bm.p)) and np.all(np.isfinite(bm.q))
    assert np.isfinite(r).any() and np.all(r[np.isfinite(r)] <= DISK_RADIUS_CAP)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), closed=st.booleans())
def test_one_way_by_the_table_equals_one_way_by_the_trees(seed, closed):
    """Small curves are mapped by the closed form of every sample against every segment
    (``_one_way_all``); the trees (capsules, KD-tree, shrinking balls) find the same disks:
    the same radii to 1e-12 relative, the same touching points and the same arc-length
    positions on the other curve (two segments that share the touching vertex are one)."""
    from unittest import mock

    from slicerecon.morph import disks
    from slicerecon.morph.ballmap import _arc_param
    from slicerecon.morph.disks import _one_way_all
    from slicerecon.contours.curves import cumulative_length

    rng = np.random.default_rng(seed)
    amps = ((int(rng.integers(2, 7)), rng.uniform(0, 0.3), rng.uniform(0, 6)),)
    P = star(int(rng.integers(5, 120)), 1.0, amps)
    Q = star(int(rng.integers(5, 120)), rng.uniform(0.5, 1.5), amps, centre=rng.normal(0, 0.2, 2))
    if not closed:
        P, Q = P[: len(P) // 2 + 2], Q[: len(Q) // 2 + 2]
        Q[0], Q[-1] = P[0], P[-1]
    try:
        P, Q, closed_, _ = prepare_pair(P, Q, closed=closed)
    except (CurveError, CompatibilityError):
        return
    N = gap_normals(P, Q, closed=closed_)
    table = _one_way_all(P, N, Q, closed_)
    with mock.patch.object(disks, "_ALL_PAIRS", 0):
        trees = one_way(P, N, Q, closed=closed_)
    assert np.array_equal(np.isfinite(table.r), np.isfinite(trees.r))
    ok = np.isfinite(table.r)
    np.testing.assert_allclose(table.r[ok], trees.r[ok], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(table.q[ok], trees.q[ok], rtol=0, atol=1e-9)
    cum = cumulative_length(Q, closed=closed_)
    s_table, v_table = _arc_param(Q, closed_, table.seg[ok], table.u[ok], cum)
    s_trees, v_trees = _arc_param(Q, closed_, trees.seg[ok], trees.u[ok], cum)
    gap = np.abs(s_table - s_trees)
    if closed_:
        gap = np.minimum(gap, cum[-1] - gap)
    assert np.all(gap <= 1e-9) and np.array_equal(v_table, v_trees)


# ---------------------------------------------------------------- the named steps

def test_radius_to_a_point_closed_form():
    """r(x) = |x - p|^2 / (2 N.(x - p)) in front, inf behind, 0 at p itself."""
    from slicerecon.morph.disks import _radius_to_point

    p, N = np.zeros((4, 2)), np.tile([0.0, 1.0], (4, 1))
    x = np.array([[1.0, 1.0], [0.0, 2.0], [1.0, -1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(_radius_to_point(p, N, x), [1.0, 1.0, np.inf, 0.0])


def test_one_way_result_clamps_round_off_and_leaves_misses_empty():
    from slicerecon.morph.disks import _one_way_of

    p, N = np.zeros((3, 2)), np.tile([0.0, 1.0], (3, 1))
    x = np.array([[0.0, 0.0], [1.0, 1.0], [5.0, 5.0]])
    ow = _one_way_of(p, N, np.array([-1e-17, 1.0, np.inf]), x, np.array([0, 1, -1]),
                     np.zeros(3), 0, None)
    np.testing.assert_array_equal(ow.r, [0.0, 1.0, np.inf])
    np.testing.assert_array_equal(ow.m, [[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    assert np.isnan(ow.q[2]).all() and np.array_equal(ow.q[:2], x[:2])


def test_upper_bounds_hold_the_exact_radii():
    """The first disks (coarse map, nearest vertices) are never smaller than the exact ones."""
    from scipy.spatial import cKDTree

    from slicerecon.morph.disks import CapsuleTree, _radius_to_point, _upper_bounds

    P, Q = star(300, 1.0, ((5, 0.2, 0.3),)), circle(280, 1.4, (0.05, 0.0))
    P, Q, closed, _ = prepare_pair(P, Q)
    N = gap_normals(P, Q, closed=closed)
    exact = one_way(P, N, Q, closed=closed).r
    r, _ = _upper_bounds(P, N, Q, closed, cKDTree(Q), CapsuleTree(Q, closed=closed), 500,
                         lambda x, idx: _radius_to_point(P[idx], N[idx], x))
    assert np.all(np.isfinite(r)) and np.all(r >= exact * (1 - 1e-12))


def test_vertex_pair_disks_are_on_the_bisector_and_symmetric():
    from slicerecon.morph.ballmap import _vertex_pair_disks

    p, q = np.array([[0.0, 0.0]]), np.array([[2.0, 2.0]])
    npv, nqv = np.array([[0.0, 1.0]]), np.array([[-1.0, 0.0]])
    m, r = _vertex_pair_disks(p, q, npv, nqv)
    np.testing.assert_array_equal(m, [[0.0, 2.0]])   # both tangent disks have centre (0, 2)
    np.testing.assert_array_equal(r, [2.0])
    rng = np.random.default_rng(3)
    p, q = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    npv = (q - p) + rng.normal(scale=0.3, size=(50, 2))
    nqv = (p - q) + rng.normal(scale=0.3, size=(50, 2))
    npv /= np.linalg.norm(npv, axis=1, keepdims=True)
    nqv /= np.linalg.norm(nqv, axis=1, keepdims=True)
    m, r = _vertex_pair_disks(p, q, npv, nqv)
    m2, _ = _vertex_pair_disks(q, p, nqv, npv)
    np.testing.assert_allclose(m, m2, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(m - q, axis=1), r, rtol=1e-9)


def test_a_vertex_of_q_that_is_the_image_of_its_own_image_makes_one_pair():
    from slicerecon.morph.ballmap import _same_vertex_pair

    vQ_f = np.array([2, -1, 0, 1])        # P's vertices land on Q's 2, -, 0, 1
    vP_b = np.array([2, 3, 0])            # Q's vertices land on P's 2, 3, 0
    okf = np.array([True, True, True, False])
    np.testing.assert_array_equal(_same_vertex_pair(vQ_f, vP_b, okf), [True, False, True])


def test_merged_pairs_hold_every_sample_once():
    """Both one-way maps, P's samples first, each pair seen from P (p on P, q on Q)."""
    from slicerecon.contours.curves import cumulative_length
    from slicerecon.morph.ballmap import _merged_pairs

    P, Q, closed, _ = prepare_pair(circle(40), circle(50, 2.0))
    nP, nQ = gap_normals(P, Q, closed=closed), gap_normals(Q, P, closed=closed)
    fw, bw = one_way(P, nP, Q, closed=closed), one_way(Q, nQ, P, closed=closed)
    A = _merged_pairs(P, Q, nP, nQ, fw, bw, cumulative_length(P, closed=True),
                      cumulative_length(Q, closed=True), closed)
    f, b = A["source"] == 0, A["source"] == 1
    assert f.sum() == 40 and b.sum() == 50 and np.all(f[:40])
    np.testing.assert_array_equal(A["vertex_p"][f], np.arange(40))
    np.testing.assert_array_equal(A["vertex_q"][b], np.arange(50))
    np.testing.assert_array_equal(A["p"][f], P)
    np.testing.assert_array_equal(A["q"][b], Q)
    np.testing.assert_array_equal(A["r"], np.concatenate([fw.r, bw.r]))
    for x in ("p", "q"):  # every disk touches both of its points
        np.testing.assert_allclose(np.linalg.norm(A["m"] - A[x], axis=1), A["r"], atol=1e-12)


def test_gap_stretches_between_crossings_and_their_middles():
    from slicerecon.contours.curves import cumulative_length
    from slicerecon.morph.ballmap import _crossings_along, _stretch_middles, _stretches

    P, Q = circle(64, 10.0), circle(64, 10.0, (6.0, 0.0))
    s_cross = _crossings_along(P, Q, True)
    cum = cumulative_length(P, closed=True)
    np.testing.assert_allclose(s_cross, 10 * np.array([np.arccos(0.3), 2 * np.pi - np.arccos(0.3)]),
                               rtol=2e-3)
    s_cross, piece, wrap = _stretches(s_cross, cum[:64], float(cum[-1]), True)
    assert wrap and set(piece.tolist()) == {0, 1}   # the stretch past vertex 0 is one
    ids, rep = _stretch_middles(piece, cum[:64], s_cross, wrap)
    np.testing.assert_array_equal(ids, [0, 1])
    assert rep[0] == 0 and rep[1] == 32            # the middles: angle 0 and pi


def test_stroke_ends_are_matched_and_set_exactly():
    from slicerecon.morph.ballmap import _stroke_to_ends

    x = np.linspace(0, 1, 11)
    P = np.column_stack([x, np.zeros(11)])
    Q = np.column_stack([x[::-1], 0.1 * np.sin(np.pi * x)])
    Q[0] += 1e-9
    Q2, rev = _stroke_to_ends(P, Q.copy(), ("P", "Q"))
    assert rev and np.array_equal(Q2[[0, -1]], P[[0, -1]])
    with pytest.raises(CompatibilityError, match="share both end points"):
        _stroke_to_ends(P, Q + [0.5, 0.0], ("P", "Q"))


def test_not_monotone_and_winding_failures():
    from slicerecon.morph.compatibility import _not_monotone, _run_failures

    s = np.array([0.0, 1.0, 2.0, 1.5, 3.0, 4.0])
    f = _not_monotone(s, 5.0, "Q", False)
    assert [(x.start, x.end, x.reason) for x in f] == [(1.5, 2.0, "not monotone")]
    twice = np.mod(np.linspace(0, 20, 40, endpoint=False), 10.0)
    f = _not_monotone(twice, 10.0, "P", True)
    assert len(f) == 1 and f[0].reason == "not onto (winds 2 times)"
    assert _not_monotone(np.linspace(0, 10, 40, endpoint=False), 10.0, "P", True) == []
    f = _run_failures(np.array([True, False, False, True, True]), np.arange(6.0), "P", "x", True)
    assert [(x.start, x.end) for x in f] == [(3.0, 0.0)]   # one run, wrapping past vertex 0


def test_own_disk_test_by_table_and_by_capsules_agree():
    from unittest import mock

    from slicerecon.morph import disks
    from slicerecon.morph.compatibility import _in_own_disk

    P, Q = star(200, 1.0, ((6, 0.25, 0.0),)), circle(150, 1.3)
    bm = ball_map(P, Q)
    table = _in_own_disk(bm.forward, bm.backward, bm.P, True)
    with mock.patch.object(disks, "_ALL_PAIRS", 0):
        caps = _in_own_disk(bm.forward, bm.backward, bm.P, True)
    assert table.any() and np.array_equal(table, caps)


def test_relace_steps_runs_turns_and_fractions():
    from slicerecon.morph.relace import _bad_runs, _fractions_inside, _one_turn, _walk_from_good

    bad = np.array([True, False, False, True, True, False, True])
    order = _walk_from_good(bad)
    np.testing.assert_array_equal(order, [1, 2, 3, 4, 5, 6, 0])
    assert _bad_runs(bad[order]) == [(2, 3), (5, 6)]          # the last reaches the end
    assert _one_turn(np.array([0.0, 1.0, 3.0, 7.0]), 8.0)
    assert not _one_turn(np.array([0.0, 3.0, 1.0, 7.0]), 8.0)   # a step back
    cum = np.array([0.0, 1.0, 2.0, 3.0, 4.0])                  # a loop of 4 unit edges
    np.testing.assert_array_equal(_fractions_inside(cum, 3.0, 2.0, 4.0), [0.5, 1.0, 1.5, 0.0])
    np.testing.assert_array_equal(_fractions_inside(cum, 3.0, 0.0, 4.0), [2.0] * 4)


def test_overlap_steps_runs_order_and_pairs_of_runs():
    from slicerecon.morph.overlaps import _consecutive, _in_order_along_q, _shared_runs

    shared = np.array([True, True, False, False, True, True, True, False, True])
    assert _shared_runs(shared, True) == [(8, 1), (4, 6)]   # the run past vertex 0 first
    ends_only = np.array([True, False, True, False, True])
    assert _shared_runs(ends_only, False) == []                 # nothing but the end points
    assert _shared_runs(np.array([True, True, False, False, True]), False) == [(0, 1), (4, 4)]
    runs = [(0, 1), (4, 6)]
    assert _consecutive(runs, True) == [((0, 1), (4, 6)), ((4, 6), (0, 1))]
    assert _consecutive(runs, False) == [((0, 1), (4, 6))]
    sproj = np.array([5.0, 0, 0, 0, 1.0, 0, 0])
    assert _in_order_along_q(runs, sproj, 8.0, True, ("P", "Q")) == [(4, 6), (0, 1)]
    with pytest.raises(CompatibilityError, match="different order"):
        _in_order_along_q(runs, sproj, 8.0, False, ("P", "Q"))


def _circle_and_bulge(n, k, amp):
    """A circle of radius 2 (``n`` vertices) and a loop sharing its lower half (the same
    polygon, each edge cut in ``k``), bulging to radius ``2 + amp sin^2`` on the upper half."""
    from slicerecon.contours.curves import cumulative_length, loop_at

    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    a = 2 * np.column_stack([np.cos(t), np.sin(t)])
    cum = cumulative_length(a)
    h = n // 2
    low = loop_at(a, cum, np.linspace(cum[h], cum[n], h * k, endpoint=False))
    tu = np.linspace(0, np.pi, 3 * h, endpoint=False)
    up = (2 + amp * np.sin(tu) ** 2)[:, None] * np.column_stack([np.cos(tu), np.sin(tu)])
    return a, np.vstack([up, low])


@pytest.mark.parametrize("n, k, amp", [(48, 4, 0.5), (36, 5, 0.6)])
def test_lacing_at_overlaps_walls_and_strokes(n, k, amp):
    """Appendix A.1: two loops sharing a stretch whose whole ball-map fails the check (the
    shared half is degenerate) are laced by a wall on the shared half and the stroke's own
    ball-map on the other: every vertex of both in the lacing, in order along both, the
    wall's pairs standing still, the stroke's disks touching both curves."""
    from slicerecon.contours.curves import cumulative_length
    from slicerecon.morph.overlaps import lacing_at_overlaps

    a, b = _circle_and_bulge(n, k, amp)
    assert not check_compatibility(a, b).ok
    split = lacing_at_overlaps(a, b)
    assert (split.n_static, split.n_strokes) == (1, 1) and split.verdict.ok
    bm, wall = split.ball, split.static
    assert set(bm.vertex_p[bm.vertex_p >= 0]) == set(range(len(a)))
    assert set(bm.vertex_q[bm.vertex_q >= 0]) == set(range(len(b)))
    # in order: one turn of each loop, never a step back
    for s, L in ((bm.s_p, bm.length_p), (bm.s_q, bm.length_q)):
        d = np.mod(np.diff(np.concatenate([s, s[:1]])) + 0.5 * L, L) - 0.5 * L
        assert d.min() >= -1e-9 and abs(d.sum() - L) < 1e-9
    # the wall: the lower half, standing still; its pairs are vertices on both curves
    assert np.all(bm.p[wall, 1] <= 1e-9) and np.allclose(bm.p[wall], bm.q[wall], atol=1e-9)
    assert np.allclose(bm.r[wall], 0.0, atol=1e-9)
    # the stroke: the upper half, each disk tangent at p and touching q
    st = ~wall
    assert np.all(bm.p[st, 1] >= -1e-9) and bm.r[st].max() > 0.1
    np.testing.assert_allclose(np.linalg.norm(bm.m[st] - bm.p[st], axis=1), bm.r[st], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(bm.m[st] - bm.q[st], axis=1), bm.r[st], atol=1e-9)
    # arc lengths agree with the points' places on their loops
    cum = cumulative_length(b)
    on = bm.vertex_q >= 0
    np.testing.assert_allclose(bm.s_q[on], cum[bm.vertex_q[on]], atol=1e-9)


def test_lacing_at_overlaps_is_none_without_a_shared_stretch():
    from slicerecon.morph.overlaps import lacing_at_overlaps

    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    c = np.column_stack([np.cos(t), np.sin(t)])
    assert lacing_at_overlaps(2 * c, c) is None            # nested, nothing shared
    assert lacing_at_overlaps(c, c[::-1]) is None           # turning opposite ways
