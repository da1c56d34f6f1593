"""Building blocks of the loft, each against a closed form or an invariant."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from slicerecon.surface.loft.builder import MeshBuilder
from slicerecon.surface.loft.cap_profile import cap_profile
from slicerecon.surface.loft.lids import triangulate_lid
from slicerecon.surface.loft.medial import medial_balls
from slicerecon.surface.loft.strips import loop_params, project_params, quad_strip, zipper_strip
from slicerecon.surface.loft.timing import combine_speeds, hermite_arclength, outward_normals
from slicerecon.mesh.base import signed_volume


def circle(n, r=1.0, cx=0.0, cy=0.0, phase=0.0):
    t = phase + 2 * np.pi * np.arange(n) / n
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def edge_use(F):
    e = np.sort(np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, c = np.unique(e, axis=0, return_counts=True)
    return c


def directed_unique(F):
    e = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    return len(np.unique(e, axis=0)) == len(e)


# ------------------------------------------------------------------ timing

def test_hermite_end_conditions_and_monotone():
    u = np.linspace(0, 1, 201)
    L = np.array([3.0, 3.0, 3.0, 0.0])
    m0 = np.array([0.0, 9.0, 3.0, 1.0])
    m1 = np.array([9.0, 0.0, 3.0, 1.0])
    s = hermite_arclength(u, L, m0, m1)
    np.testing.assert_allclose(s[:, 0], 0, atol=1e-15)
    np.testing.assert_allclose(s[:, -1], L, atol=1e-12)
    assert np.all(np.diff(s, axis=1) >= -1e-12), "monotone within the Fritsch-Carlson bound"
    # derivatives at the ends by finite differences
    du = u[1] - u[0]
    np.testing.assert_allclose((s[:3, 1] - s[:3, 0]) / du, m0[:3], rtol=0.03, atol=0.05)
    np.testing.assert_allclose((s[:3, -1] - s[:3, -2]) / du, m1[:3], rtol=0.03, atol=0.05)
    # m0 = m1 = L is uniform speed: s = L u exactly
    np.testing.assert_allclose(s[2], 3 * u, atol=1e-12)
    assert np.all(s[3] == 0), "a static trajectory stays put"


def test_combine_speeds_rules():
    b = np.array([1.0, 1.0, -2.0, 1.0, 0.0, np.nan, 2.0, np.nan])
    a = np.array([1.0, 3.0, -2.0, -1.0, 5.0, 4.0, np.nan, np.nan])
    v = combine_speeds(b, a, rule="harmonic")
    np.testing.assert_allclose(v[:7], [1.0, 1.5, -2.0, 0.0, 0.0, 4.0, 2.0])
    assert np.isnan(v[7])
    # the mean (Catmull-Rom), clipped to three times the slower side
    v = combine_speeds(np.array([1.0, 1.0, 1.0, -1.0]), np.array([3.0, 9.0, -1.0, -2.0]))
    np.testing.assert_allclose(v, [2.0, 3.0, 0.0, -1.5])


# ------------------------------------------------------------------ strips

@settings(max_examples=40, deadline=None)
@given(n=st.integers(3, 40), m=st.integers(3, 40), shift=st.floats(0, 1))
def test_zipper_uses_every_vertex_and_closes(n, m, shift):
    lo = np.arange(n)
    up = np.arange(n, n + m)
    lo_t = np.arange(n) / n
    up_t = (np.arange(m) / m + shift) % 1.0
    F = zipper_strip(lo, lo_t, up, up_t)
    assert F.shape == (n + m, 3)
    # an annulus: each interior edge used twice, the two boundary loops once
    c = edge_use(F)
    assert (c == 1).sum() == n + m and np.all(c <= 2)
    assert directed_unique(F), "consistently oriented"
    # each row's own edges run along the row in its own direction
    e = set(map(tuple, np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).tolist()))
    assert all((int(lo[i]), int(lo[(i + 1) % n])) in e for i in range(n))
    assert all((int(up[(j + 1) % m]), int(up[j])) in e for j in range(m))


def test_zipper_strip_faces_outward_on_a_cylinder():
    n, m = 24, 17
    b = MeshBuilder()
    lo = b.add(np.column_stack([circle(n), np.zeros(n)]))
    up = b.add(np.column_stack([circle(m, phase=0.3), np.ones(m)]))
    F = zipper_strip(lo, loop_params(circle(n)), up, loop_params(circle(m, phase=0.3)) + 0.3 / (2 * np.pi))
    V, _ = b.result()
    cent = V[F].mean(1)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert np.all(np.einsum("ij,ij->i", nrm[:, :2], cent[:, :2]) > 0), "normals point out"


def test_quad_strip_is_outward_and_takes_short_diagonals():
    n = 30
    b = MeshBuilder()
    p0 = np.column_stack([circle(n), np.zeros(n)])
    p1 = np.column_stack([circle(n, 1.2, phase=0.05), np.full(n, 0.5)])
    lo, up = b.add(p0), b.add(p1)
    F = quad_strip(lo, up, p0, p1)
    V, _ = b.result()
    assert directed_unique(F) and (edge_use(F) == 1).sum() == 2 * n
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert np.all(np.einsum("ij,ij->i", nrm[:, :2], V[F].mean(1)[:, :2]) > 0)


def test_project_params_on_the_loop_itself():
    P = circle(50, 3.0)
    t = loop_params(P)
    np.testing.assert_allclose(project_params(P, P), t, atol=1e-12)
    # a point halfway along the first edge
    mid = 0.5 * (P[0] + P[1])
    assert project_params(mid[None], P)[0] == pytest.approx(0.5 / 50, abs=1e-12)


# ------------------------------------------------------------------ caps

def test_medial_balls_of_a_circle_and_an_ellipse():
    m, r, inward = medial_balls(circle(400, 5.0))
    np.testing.assert_allclose(r, 5.0, rtol=1e-3)
    np.testing.assert_allclose(m, 0.0, atol=5e-3)
    np.testing.assert_allclose(np.linalg.norm(inward, axis=1), 1.0)
    # a clockwise copy gives the same disks
    m2, r2, _ = medial_balls(circle(400, 5.0)[::-1])
    np.testing.assert_allclose(r2[::-1], r, rtol=1e-9)
    # ellipse a=4, b=1: at the end of the minor axis the disk is bounded by the other side
    # (radius b = 1); at the end of the major axis by the curvature (b^2 / a = 0.25)
    t = 2 * np.pi * np.arange(2000) / 2000
    E = np.column_stack([4 * np.cos(t), np.sin(t)])
    _, r, _ = medial_balls(E)
    assert r[500] == pytest.approx(1.0, rel=2e-3)
    assert r[0] == pytest.approx(0.25, rel=2e-2)
    # every disk is empty of loop vertices
    m, r, _ = medial_balls(E)
    d = np.linalg.norm(m[:, None, :] - E[None, :, :], axis=2).min(1)
    assert np.all(d >= r * (1 - 1e-6))


def test_cap_profile_ends_and_tangents():
    tau = np.linspace(0, 1, 2001)
    reach = np.array([2.0, 4.0, 0.3])  # the last one is too small for a fillet
    lead = np.array([0.0, 0.5, 0.2])
    travel, rise = cap_profile(tau, reach, 1.5, lead)
    np.testing.assert_allclose(travel[:, 0], 0)
    np.testing.assert_allclose(travel[:, -1], reach)
    np.testing.assert_allclose(rise[:, -1], 1.5)
    # leaves with in-plane speed lead/height per unit rise, arrives horizontally
    dt = travel[:, 1] - travel[:, 0]
    dr = rise[:, 1] - rise[:, 0]
    np.testing.assert_allclose(dt / dr, lead / 1.5, atol=0.01)
    # slope d(rise)/d(travel) at the end is O(step) in a one-sided difference: 0 in the limit
    assert np.all(rise[:, -1] - rise[:, -2] < 0.01 * (travel[:, -1] - travel[:, -2]))
    assert np.all(np.diff(rise, axis=1) >= -1e-12) and np.all(np.diff(travel, axis=1) >= -1e-12)
    # the fillet: its angle above the horizontal falls as a (1 - 3x^2 + 2x^3) of its
    # arc-length fraction x, so the curvature is zero where it leaves and where it levels
    a = np.arctan2(1.5, 0.5)
    x, y = travel[1], rise[1]
    seg = np.hypot(np.diff(x), np.diff(y))
    ang = np.arctan2(np.diff(y), np.diff(x))
    turning = y[1:] < 1.5 - 1e-9
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    S = arc[1:][turning].max()  # the fillet's length: where the rise reaches the height
    xm = (0.5 * (arc[:-1] + arc[1:]) / S)[turning]
    want = a * (1 - 3 * xm**2 + 2 * xm**3)
    # (the fillet is tabulated at _FILLET_NODES and linear in between: a direction is off by
    # at most one node's turn)
    from slicerecon.surface.loft.cap_profile import _FILLET_NODES

    np.testing.assert_allclose(ang[turning], want, atol=1.5 * a / (_FILLET_NODES - 1))
    # no bend where it leaves or where it levels: over the first and the last 2 % of its
    # length it turns by under 0.5 % of alpha (a fillet of constant curvature turns 2 %)
    assert ang[turning][xm < 0.02].min() > a * (1 - 0.005)
    assert ang[turning][xm > 0.98].max() < a * 0.005
    # the cubic where the fillet does not fit: the same zero curvature at both ends
    xq, yq = travel[2], rise[2]
    angq = np.arctan2(np.diff(yq), np.diff(xq))
    turn = np.abs(np.diff(angq))
    assert turn[:5].max() < 0.05 * turn.max() and turn[-5:].max() < 0.05 * turn.max()


def test_cap_travel_at_rise_inverts_the_profile():
    """Where each profile has risen to a height, the inverse gives the travel the profile
    has there: on fillets, on a flat run, and on the cubic where the fillet does not fit."""
    from slicerecon.surface.loft.cap_profile import cap_travel_at_rise

    tau = np.linspace(0, 1, 4001)
    reach = np.array([2.0, 4.0, 0.3, 6.0])
    lead = np.array([0.0, 0.5, 0.2, 3.5])
    travel, rise = cap_profile(tau, reach, 1.5, lead)
    for i in range(len(reach)):
        climbing = rise[i] < 1.5 * (1 - 1e-6)  # before the flat run
        got = cap_travel_at_rise(rise[i, climbing], reach, 1.5, lead)[i]
        # exact on the cubic; on the fillet, linear between its tabulated nodes
        np.testing.assert_allclose(got, travel[i, climbing], rtol=0, atol=2e-5 * reach[i])
    # at the height itself, the end of the climb: the fillet's travel, or the reach
    end = cap_travel_at_rise(np.array([1.5]), reach, 1.5, lead)[:, 0]
    first_flat = [int(np.argmax(r >= 1.5 * (1 - 1e-9))) for r in rise]
    for i in range(len(reach)):
        assert end[i] == pytest.approx(travel[i, first_flat[i]], abs=2e-3 * reach[i])
    # the first two level off on a fillet short of their reach; the cubics (too little room
    # for a fillet, or too fast a start) climb all the way to it
    assert end[0] < reach[0] and end[1] < reach[1]
    np.testing.assert_allclose(end[2:], reach[2:])
    # both from one tabulation of the fillets: the same figures
    from slicerecon.surface.loft.cap_profile import CapProfile

    heights = np.array([0.3, 0.9, 1.4])
    profile = CapProfile(reach, 1.5, lead)
    tr2, ri2 = profile.at(tau)
    np.testing.assert_array_equal(tr2, travel)
    np.testing.assert_array_equal(ri2, rise)
    np.testing.assert_array_equal(profile.travel_at_rise(heights),
                                  cap_travel_at_rise(heights, reach, 1.5, lead))


def test_dome_rows_leave_each_vertex_at_its_own_slab_speed():
    """A dome's rows are horizontal, one height each; every vertex's first row is where its
    own profile reaches that height, so each leaves its contour at the in-plane speed of
    the slab on its other side (here ranging 0.2 to 2 per unit rise around the loop).  With
    one vertex's heights for all, the first row's slope was off by up to 60 % (the crease
    at the tilted ellipsoid's bottom slice)."""
    from slicerecon.surface.loft.domes import _dome_rows
    from slicerecon.surface.loft.medial import _region_medial

    lp = circle(120, 8.0)
    v = 1.1 + 0.9 * np.cos(np.linspace(0, 2 * np.pi, 120, endpoint=False))
    height = 2.0
    (xys, rises), = _dome_rows([lp], height=height, v_loops=[v], spacing=0.25)
    rises = np.asarray(rises)
    # rising rows; the last near the height, the lid over what is left of the flat runs:
    # no rows out on the flat runs, which the rows below would reach in one nearly flat
    # strip (it folded on the talus at 8 mm)
    assert np.all(np.diff(rises) > 0) and 0.99 * height < rises[-1] <= height
    assert (rises >= height).sum() <= 1
    # the first row: secant slope in-plane travel / rise, against v (the fillet has no
    # curvature where it leaves, so the secant over a short first row is the tangent)
    travel1 = np.linalg.norm(xys[0] - lp, axis=1)
    np.testing.assert_allclose(travel1 / rises[0], v, rtol=0.03)
    # rows nest: each row's travel beyond the one before, towards the medial target
    reach = np.linalg.norm(_region_medial([lp])[0][0] - lp, axis=1)
    trav = np.stack([np.linalg.norm(xy - lp, axis=1) for xy in xys])
    assert np.all(np.diff(trav, axis=0) > 0) and np.all(trav[-1] < reach)


@pytest.mark.parametrize("facing_up", [True, False])
@pytest.mark.parametrize("ccw", [True, False])
def test_lid_orientation_and_area(facing_up, ccw):
    P = circle(60, 2.0)
    if not ccw:
        P = P[::-1]
    ids = np.arange(60) + 100
    F = triangulate_lid(ids, P, facing_up=facing_up)
    V = np.zeros((160, 3))
    V[100:, :2] = P
    nz = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2]
    assert np.all(nz > 0) if facing_up else np.all(nz < 0)
    assert 0.5 * np.abs(nz).sum() == pytest.approx(abs(0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])), rel=1e-12)


def test_outward_normals_for_outer_and_hole():
    P = circle(100, 2.0)
    np.testing.assert_allclose(outward_normals(P), P / 2.0, atol=2e-3)
    H = P[::-1]  # a hole: clockwise; out of the solid is into the hole
    np.testing.assert_allclose(outward_normals(H), -H / 2.0, atol=2e-3)


def test_builder_closed_cylinder_is_a_volume():
    # two lids and a quad strip make a closed, outward prism
    n = 40
    b = MeshBuilder()
    P = circle(n, 1.0)
    lo = b.add(np.column_stack([P, np.zeros(n)]))
    up = b.add(np.column_stack([P, np.ones(n)]))
    b.faces(quad_strip(lo, up, np.column_stack([P, np.zeros(n)]), np.column_stack([P, np.ones(n)])))
    b.faces(triangulate_lid(up, P, facing_up=True))
    b.faces(triangulate_lid(lo, P, facing_up=False))
    V, F = b.result()
    assert np.all(edge_use(F) == 2) and directed_unique(F)
    area = 0.5 * n * np.sin(2 * np.pi / n)
    assert signed_volume(V, F) == pytest.approx(area, rel=1e-12)
