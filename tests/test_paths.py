"""The five b-morph paths and the average curves (section 4.2)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from slicerecon.errors import CurveError, MethodError
from slicerecon.morph.paths import PATH_KINDS, average_curve, make_path


def triangles(k=50, seed=0):
    """Random isosceles triangles (p, m, q): p and q on a circle about m."""
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(k, 2))
    r = rng.uniform(0.1, 2.0, k)
    a = rng.uniform(0, 2 * np.pi, k)
    # opening angle pmq in (0.05, pi - 0.05)
    w = rng.uniform(0.05, np.pi - 0.05, k) * rng.choice([-1, 1], k)
    p = m - r[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    q = m - r[:, None] * np.column_stack([np.cos(a + w), np.sin(a + w)])
    return p, m, q


def polyline_length(x):
    return np.linalg.norm(np.diff(x, axis=0), axis=-1).sum(axis=0)


@pytest.mark.parametrize("kind", PATH_KINDS)
def test_end_points_and_uniform_arc_length(kind):
    p, m, q = triangles()
    path = make_path(kind, p, m, q)
    np.testing.assert_allclose(path.point(0.0), p, atol=1e-12)
    np.testing.assert_allclose(path.point(1.0), q, atol=1e-12)
    t = np.linspace(0, 1, 4001)
    x = path.point(t)                          # (T, k, 2)
    seg = np.linalg.norm(np.diff(x, axis=0), axis=-1)
    cum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(seg, axis=0)])
    # the dense polyline's length is the path's length, and arc length grows as t * length
    np.testing.assert_allclose(cum[-1], path.length, rtol=1e-6)
    err = np.abs(cum - t[:, None] * cum[-1][None])
    assert err.max() <= 1e-6 * path.length.max()


def test_closed_form_lengths():
    p, m, q = triangles()
    r = np.linalg.norm(m - p, axis=1)
    c = np.linalg.norm(q - p, axis=1)
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", p - m, q - m) / r**2, -1, 1))  # angle pmq
    np.testing.assert_allclose(make_path("hat", p, m, q).length, 2 * r)
    np.testing.assert_allclose(make_path("linear", p, m, q).length, c)
    np.testing.assert_allclose(make_path("tangent", p, m, q).length, r * ang)
    rho = r * np.tan(ang / 2)  # right angles at p and q: the arc turns by pi - ang
    np.testing.assert_allclose(make_path("circular", p, m, q).length, rho * (np.pi - ang), rtol=1e-12)


def test_circular_path_centre_is_where_the_tangents_meet():
    p, m, q = triangles()
    path = make_path("circular", p, m, q)
    # the tangent of P at p is perpendicular to m - p; solve for the meeting point c of the
    # two tangent lines: (c - p).(m - p) = 0 and (c - q).(m - q) = 0
    A = np.stack([m - p, m - q], axis=1)
    b = np.stack([np.einsum("ij,ij->i", p, m - p), np.einsum("ij,ij->i", q, m - q)], axis=1)
    c = np.linalg.solve(A, b[..., None])[..., 0]
    x = path.point(np.linspace(0, 1, 17))
    d = np.linalg.norm(x - c[None], axis=-1)
    rho = np.linalg.norm(p - c, axis=1)
    np.testing.assert_allclose(d, np.broadcast_to(rho, d.shape), rtol=1e-9)
    # and the midpoint is the point of that circle nearest m (the N average)
    mid = c + rho[:, None] * (m - c) / np.linalg.norm(m - c, axis=1, keepdims=True)
    np.testing.assert_allclose(average_curve("N", p, m, q), mid, atol=1e-10)


@pytest.mark.parametrize("kind", ["circular", "parabolic"])
def test_right_angles_at_both_ends(kind):
    p, m, q = triangles()
    path = make_path(kind, p, m, q)
    d0 = path.direction(0.0)
    d1 = path.direction(1.0)
    # the disk is tangent to P at p and to Q at q: the curves' tangents are perpendicular to
    # m - p and m - q, so the path must run along m - p at p and along q - m at q
    n0 = (m - p) / np.linalg.norm(m - p, axis=1, keepdims=True)
    n1 = (q - m) / np.linalg.norm(q - m, axis=1, keepdims=True)
    assert np.abs(np.einsum("ij,ij->i", d0, n0) - 1).max() < 1e-12
    assert np.abs(np.einsum("ij,ij->i", d1, n1) - 1).max() < 1e-12


def test_direction_is_the_derivative_of_point():
    p, m, q = triangles(20, seed=4)
    for kind in ("linear", "tangent", "circular", "parabolic"):
        path = make_path(kind, p, m, q)
        t = np.array([0.1, 0.37, 0.8])
        e = 1e-6
        fd = (path.point(t + e) - path.point(t - e)) / (2 * e)
        fd /= np.linalg.norm(fd, axis=-1, keepdims=True)
        np.testing.assert_allclose(path.direction(t), fd, atol=1e-6)


def test_parabolic_is_the_bezier_by_arc_length():
    p, m, q = triangles(10, seed=2)
    path = make_path("parabolic", p, m, q)
    u = np.linspace(0, 1, 200001)[:, None, None]
    B = (1 - u) ** 2 * p + 2 * u * (1 - u) * m + u**2 * q
    cum = np.concatenate([np.zeros((1, 10)), np.cumsum(np.linalg.norm(np.diff(B, axis=0), axis=-1), axis=0)])
    np.testing.assert_allclose(path.length, cum[-1], rtol=1e-8)
    t = np.array([0.2, 0.5, 0.9])
    got = path.point(t)
    for j in range(10):
        uu = np.interp(t * cum[-1, j], cum[:, j], u[:, 0, 0])
        want = (1 - uu)[:, None] ** 2 * p[j] + 2 * (uu * (1 - uu))[:, None] * m[j] + uu[:, None] ** 2 * q[j]
        np.testing.assert_allclose(got[:, j], want, atol=1e-8)


def test_midpoints_closed_forms():
    p, m, q = triangles()
    r = np.linalg.norm(m - p, axis=1, keepdims=True)
    l = 0.5 * (p + q)
    np.testing.assert_array_equal(average_curve("M", p, m, q), m)
    np.testing.assert_allclose(average_curve("L", p, m, q), l, atol=1e-12)
    np.testing.assert_allclose(average_curve("B", p, m, q), (p + 2 * m + q) / 4, atol=1e-10)
    tmid = m + r * (l - m) / np.linalg.norm(l - m, axis=1, keepdims=True)
    np.testing.assert_allclose(average_curve("T", p, m, q), tmid, atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(PATH_KINDS), st.floats(0, 1))
def test_swapping_ends_reverses_time(seed, kind, t):
    p, m, q = triangles(8, seed=seed)
    a = make_path(kind, p, m, q)
    b = make_path(kind, q, m, p)
    np.testing.assert_allclose(b.length, a.length, rtol=1e-12)
    np.testing.assert_allclose(b.point(1 - t), a.point(t), atol=1e-9)


def test_parallel_tangents_give_the_segment():
    p = np.array([[0.0, 0.0], [1.0, 1.0]])
    q = np.array([[2.0, 0.0], [1.0, 3.0]])
    m = 0.5 * (p + q)
    for kind in ("circular", "parabolic", "linear"):
        path = make_path(kind, p, m, q)
        t = np.linspace(0, 1, 7)
        want = p[None] + t[:, None, None] * (q - p)[None]
        np.testing.assert_allclose(path.point(t), want, atol=1e-12)
    # nearly parallel: the arc stays within angle * chord of the segment, no blow-up
    eps = 1e-7
    m2 = np.array([[1.0, 1 * eps]])
    path = make_path("circular", p[:1], m2, q[:1])
    x = path.point(np.linspace(0, 1, 11))[:, 0]
    assert np.all(np.abs(x[:, 1]) < 4 * eps) and np.all(np.isfinite(x))
    assert abs(path.length[0] - 2.0) < 1e-12


def test_zero_radius_pair_stays_put_and_moves_along_the_normal():
    p = np.array([[0.3, 0.4]])
    path = make_path("circular", p, p, p, normal=[[0.0, 1.0]])
    np.testing.assert_array_equal(path.length, [0.0])
    np.testing.assert_allclose(path.point([0.0, 0.5, 1.0]), np.broadcast_to(p, (3, 1, 2)))
    np.testing.assert_allclose(path.direction(0.5), [[0.0, 1.0]])


def test_bad_input():
    p, m, q = triangles(3)
    with pytest.raises(MethodError, match="valid paths: hat, linear, tangent, circular, parabolic"):
        make_path("spline", p, m, q)
    with pytest.raises(CurveError, match=r"m must be \(k, 2\) float; got \(3,\)"):
        make_path("linear", p, m[:, 0], q)
    with pytest.raises(CurveError, match="same shape"):
        make_path("linear", p, m[:2], q)
    with pytest.raises(CurveError, match="NaN"):
        make_path("linear", p, np.full_like(m, np.nan), q)
    with pytest.raises(CurveError, match=r"normal must be \(3, 2\)"):
        make_path("linear", p, m, q, normal=np.zeros((2, 2)))
    with pytest.raises(CurveError, match=r"t must lie in \[0, 1\]"):
        make_path("circular", p, m, q).point(1.5)
    with pytest.raises(MethodError, match="valid: M, L, T, N, B"):
        average_curve("X", p, m, q)


@pytest.mark.parametrize("kind", PATH_KINDS)
def test_point_along_times_each_path_on_its_own(kind):
    p, m, q = triangles(12, seed=7)
    path = make_path(kind, p, m, q)
    t = np.linspace(0, 1, 12)
    got = path.point_along(t)
    want = np.stack([path.point(ti)[i] for i, ti in enumerate(t)])
    np.testing.assert_allclose(got, want, atol=1e-13)
    rows = np.stack([t, 1 - t, np.full(12, 0.3)], axis=1)
    got2 = path.point_along(rows)
    assert got2.shape == (12, 3, 2)
    np.testing.assert_allclose(got2[:, 1], path.point_along(1 - t), atol=1e-13)
    with pytest.raises(CurveError, match=r"t must be \(12,\) or \(12, R\)"):
        path.point_along(t[:5])


def test_arc_paths_closed_form():
    """A quarter circle from (1, 0) to (0, 1) about the origin: length pi/2, curvature 1,
    leaving along the normal (circular) or the tangent (tangent), either way the same arc."""
    from slicerecon.morph.paths import _arc_path

    p, m, q = np.array([[1.0, 0.0]]), np.array([[1.0, 1.0]]), np.array([[0.0, 1.0]])
    circ = _arc_path("circular", p, m, q, np.array([[0.0, 1.0]]), q - p)
    np.testing.assert_allclose(circ.length, [np.pi / 2], rtol=1e-12)
    np.testing.assert_allclose(circ.point(0.5), [[np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-12)
    tang = _arc_path("tangent", p, m, q, np.array([[1.0, 0.0]]), q - p)  # P's tangent: (0, 1)
    np.testing.assert_allclose(tang.point(0.5), [[np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-12)
    np.testing.assert_allclose(tang.length, [np.pi / 2], rtol=1e-12)


def test_parabolic_path_table_ends_at_the_bezier_length():
    from slicerecon.morph.paths import _parabolic_path

    p, m, q = np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]), np.array([[2.0, 0.0]])
    path = _parabolic_path(p, m, q, np.array([[np.sqrt(0.5), np.sqrt(0.5)]]))
    # B(u) = (2u, 2u(1 - u)): length = int_0^1 2 sqrt(1 + (1 - 2u)^2) du = sqrt(2) + asinh(1)
    np.testing.assert_allclose(path.length, [np.sqrt(2) + np.arcsinh(1.0)], rtol=1e-9)
    np.testing.assert_allclose(path.point(0.5), [[1.0, 0.5]], atol=1e-12)
