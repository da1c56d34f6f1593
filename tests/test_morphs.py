"""2D morphs: registry, b-morph frames, symmetry, closed forms."""

import numpy as np
import pytest
import shapely

from slicerecon.morph.disks import one_way
from slicerecon.errors import CompatibilityError, CurveError, MethodError
from slicerecon.morph.morphs import MORPHS, MorphSpec, correspond, infer_closed, morph, register
from slicerecon.morph.paths import make_path


def circle(n, radius=1.0, centre=(0.0, 0.0), phase=0.0):
    t = phase + np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(t), np.sin(t)]) * radius + centre


def ellipse(n, a, b, centre=(0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([a * np.cos(t), b * np.sin(t)]) + centre


def ellipse_tangent(x, a, b, centre):
    """Unit tangent of the ellipse through x (x on it)."""
    d = x - centre
    n = np.column_stack([d[:, 0] / a**2, d[:, 1] / b**2])
    t = np.column_stack([-n[:, 1], n[:, 0]])
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def test_registry_holds_the_b_morphs():
    for name in ("linear", "circular", "parabolic"):
        assert MORPHS[name].family == "b-morph" and MORPHS[name].name == name
    with pytest.raises(MethodError, match="valid morphs: ") as err:
        correspond(circle(20), circle(20, 0.5), method="heat")
    listed = str(err.value).split("valid morphs: ")[1].split(", ")
    assert sorted(listed) == sorted(MORPHS)  # every registered morph is offered
    with pytest.raises(MethodError, match="already registered"):
        register(MorphSpec("linear", MORPHS["linear"].correspond, "b-morph", "again"))


def test_concentric_circles_morph_radially_at_uniform_speed():
    P, Q = circle(300, 2.0), circle(300, 1.0)
    for method in ("linear", "circular", "parabolic"):
        mo = correspond(P, Q, method=method, samples=False)
        t = np.linspace(0, 1, 9)
        x = mo.trajectory(t)
        rad = np.linalg.norm(x, axis=-1)
        # every point moves radially; from P's vertices the gap is 1 exactly
        fromP = mo.ball.source == 0
        np.testing.assert_allclose(rad[:, fromP], np.broadcast_to((2 - t)[:, None], rad[:, fromP].shape),
                                   atol=1e-12)
        ang0 = np.arctan2(x[0, fromP, 1], x[0, fromP, 0])
        angt = np.arctan2(x[:, fromP, 1], x[:, fromP, 0])
        assert np.abs(np.angle(np.exp(1j * (angt - ang0)))).max() < 1e-12


def test_segments_about_a_pivot_rotate_rigidly():
    # figure 9: the circular b-morph between two segments from a common pivot is a rotation
    theta = 0.7
    s = np.linspace(0.05, 1.0, 40)
    A = np.column_stack([s, 0 * s])
    B = np.column_stack([s * np.cos(theta), s * np.sin(theta)])
    Bline = np.vstack([[0.0, 0.0], B])
    N = np.tile([0.0, 1.0], (len(A), 1))
    ow = one_way(A, N, Bline, closed=False)
    np.testing.assert_allclose(np.linalg.norm(ow.q, axis=1), s, rtol=1e-12)  # same distance
    path = make_path("circular", A, ow.m, ow.q)
    t = np.linspace(0, 1, 11)
    x = path.point(t)
    # pure rotation about the pivot by t * theta: no distortion, no stretch
    R = np.stack([np.stack([np.cos(t * theta), -np.sin(t * theta)], -1),
                  np.stack([np.sin(t * theta), np.cos(t * theta)], -1)], -2)   # (T, 2, 2)
    want = np.einsum("tij,kj->tki", R, A)
    np.testing.assert_allclose(x, want, atol=1e-12)
    # while the linear and parabolic ones shrink the segment on the way
    lin = make_path("linear", A, ow.m, ow.q).point(0.5)
    assert np.linalg.norm(lin[-1]) < np.cos(theta / 2) + 1e-12


@pytest.mark.parametrize("method", ["circular", "parabolic"])
def test_right_angles_with_smooth_ellipses(method):
    a1, b1, c1 = 1.0, 0.7, np.array([0.0, 0.0])
    a2, b2, c2 = 0.8, 0.9, np.array([0.25, 0.1])
    n = 4000
    P, Q = ellipse(n, a1, b1, c1), ellipse(n, a2, b2, c2)
    mo = correspond(P, Q, method=method, samples=False)
    assert mo.compatibility.ok, mo.compatibility.summary()
    bm = mo.ball
    d0, d1 = mo.tangent(0.0), mo.tangent(1.0)
    tp = ellipse_tangent(bm.p, a1, b1, c1)
    tq = ellipse_tangent(bm.q, a2, b2, c2)
    c0 = np.abs(np.einsum("ij,ij->i", d0, tp))
    c1_ = np.abs(np.einsum("ij,ij->i", d1, tq))
    move = bm.r > 1e-3  # away from the crossings, where the path has no length
    # at the vertex end of each pair the angle is 90 degrees to 1e-6 against the smooth
    # ellipse; at the other end the point lies on a chord, whose direction is off the
    # ellipse's tangent by up to half the turning over one edge
    at_vertex_p = (bm.source == 0) & move
    at_vertex_q = (bm.source == 1) & move
    assert c0[at_vertex_p].max() < 1e-6
    assert c1_[at_vertex_q].max() < 1e-6
    h = 2 * np.pi / n
    assert c0[move].max() < 2 * h and c1_[move].max() < 2 * h


def test_swapping_P_and_Q_reverses_time():
    P = ellipse(300, 1.0, 0.7)
    Q = circle(280, 0.8, centre=(0.3, 0.0))
    for method in ("linear", "circular", "parabolic"):
        a = correspond(P, Q, method=method, samples=False)
        b = correspond(Q, P, method=method, samples=False)
        assert len(a) == len(b)
        ka = np.lexsort((a.p[:, 1], a.p[:, 0], a.q[:, 1], a.q[:, 0]))
        kb = np.lexsort((b.q[:, 1], b.q[:, 0], b.p[:, 1], b.p[:, 0]))
        t = np.linspace(0, 1, 7)
        np.testing.assert_allclose(a.trajectory(t)[:, ka], b.trajectory(1 - t)[:, kb], atol=1e-9)


def test_offset_circles_in_between_curves_are_simple_and_between():
    P = circle(400)
    Q = circle(400, centre=(0.6, 0.0))
    mo = correspond(P, Q, method="circular")
    assert mo.compatibility.ok
    frames = mo.frames(9)
    assert frames.shape == (9, len(mo), 2)
    np.testing.assert_allclose(frames[0], mo.p, atol=1e-12)
    np.testing.assert_allclose(frames[-1], mo.q, atol=1e-12)
    hull = shapely.Polygon(P).union(shapely.Polygon(Q)).buffer(1e-9)
    for f in frames:
        ring = shapely.LinearRing(f)
        assert ring.is_simple
        assert np.all(shapely.contains(hull, shapely.points(f)))
    # trajectories of a circular b-morph stay in the gap: within both circles' union and
    # outside their intersection (the lens) except at the crossings
    lens = shapely.Polygon(P).intersection(shapely.Polygon(Q)).buffer(-1e-6)
    mid = shapely.points(frames[4])
    assert not np.any(shapely.contains(lens, mid))


def test_morph_returns_curves_at_time_t():
    P, Q = circle(100, 2.0), circle(100, 1.0)
    x = morph(P, Q, 0.25, samples=False)
    fromP = correspond(P, Q, samples=False).ball.source == 0
    np.testing.assert_allclose(np.linalg.norm(x, axis=1)[fromP], 1.75, atol=1e-12)
    xs = morph(P, Q, [0.0, 1.0], samples=False)
    assert xs.shape == (2, len(x), 2)


def test_strokes_are_inferred_and_morphed():
    t = np.linspace(0, np.pi, 60)
    P = np.column_stack([np.cos(t), 0.5 * np.sin(t)])
    Q = np.column_stack([np.cos(t), np.sin(t)])
    mo = correspond(P, Q)
    assert not mo.closed and mo.compatibility.ok
    np.testing.assert_allclose(mo.trajectory(0.5)[[0, -1]], P[[0, -1]])
    # a loop given with its first point repeated is a loop
    L = np.vstack([circle(30), circle(30)[:1]])
    a, b, closed = infer_closed(L, circle(30, 0.5))
    assert closed == (True, True) and len(a) == 30


def test_default_resampling_is_dense_and_uniform():
    P = np.array([[0, 0], [2, 0], [2, 2], [0, 2.0]])
    Q = circle(40, 0.6, centre=(1, 1))
    mo = correspond(P, Q)
    seg = np.linalg.norm(np.diff(np.vstack([mo.P, mo.P[:1]]), axis=0), axis=1)
    assert len(mo.P) >= 128 and seg.max() / seg.min() < 1.01 + 1e-9
    assert mo.resampled
    mo2 = correspond(P, Q, samples=50)
    assert len(mo2.P) == 50 and len(mo2.Q) == 50
    assert not correspond(circle(40), Q, samples=False).resampled


def test_bad_input():
    with pytest.raises(CompatibilityError, match="P is a loop but Q is a stroke"):
        correspond(circle(20), circle(20, 0.5), closed=(True, False))
    with pytest.raises(CompatibilityError, match="share both end points"):
        correspond([[0, 0], [1, 0.]], [[0, 0], [1, 1.]], closed=False)
    with pytest.raises(CurveError, match="samples must be"):
        correspond(circle(20), circle(20, 0.5), samples=2)
    with pytest.raises(CurveError, match="frames needs n >= 2"):
        correspond(circle(20), circle(20, 0.5)).frames(1)
    with pytest.raises(CurveError, match="P holds NaN"):
        correspond(np.full((5, 2), np.nan), circle(20))


from hypothesis import example, given, settings, strategies as st  # noqa: E402


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-0.08, 0.08, allow_subnormal=False), min_size=6, max_size=6),
       st.integers(60, 300), st.integers(60, 300))
@example(c=[0.0] * 6, n1=60, n2=61)  # coincident strokes sampled differently
@example(c=[1e-12, 0.0, 0.0, 0.0, 0.0, 0.0], n1=60, n2=61)  # nearly coincident
@example(c=[0.0, 0.0, 1.6045142169605414e-304, 0.0, 0.0, 0.0], n1=60, n2=60)  # radii past 1e300
@example(c=[0.0, 0.0, 0.0, 0.0, 0.0, 1.6045142169605414e-304], n1=60, n2=61)
def test_property_a_b_compatible_verdict_means_simple_frames(c, n1, n2):
    """Random smooth strokes over [0, 1] with shared end points (some crossing, some not
    b-compatible): whenever the verdict is ok, every in-between curve is simple."""
    x1, x2 = np.linspace(0, 1, n1), np.linspace(0, 1, n2)
    f = lambda x, a: sum(a[k] * np.sin((k + 1) * np.pi * x) for k in range(3))  # noqa: E731
    P = np.column_stack([x1, f(x1, c[:3])])
    Q = np.column_stack([x2, f(x2, c[3:])])
    mo = correspond(P, Q, method="circular", closed=False, samples=False)
    if mo.compatibility.ok:
        for fr in mo.trajectory(np.linspace(0.05, 0.95, 7)):
            assert shapely.LineString(fr).is_simple


def test_sampled_paths_match_a_path_and_validate():
    from slicerecon.morph.morphs import SampledPaths

    p = np.array([[1.0, 0.0], [2.0, 0.0]])
    m = np.array([[1.0, 1.0], [2.0, 2.0]])
    q = np.array([[0.0, 1.0], [0.0, 2.0]])
    arc = make_path("circular", p, m, q)
    sp = SampledPaths(arc.point(np.linspace(0, 1, 4001)))
    np.testing.assert_allclose(sp.length, arc.length, rtol=1e-6)
    t = np.array([0.0, 0.3, 0.77, 1.0])
    np.testing.assert_allclose(sp.point(t), arc.point(t), atol=1e-6)
    np.testing.assert_allclose(sp.direction(0.5), arc.direction(0.5), atol=1e-3)
    with pytest.raises(CurveError, match=r"samples must be \(T, k, 2\)"):
        SampledPaths(np.zeros((1, 3, 2)))
    with pytest.raises(CurveError, match=r"t must lie in \[0, 1\]"):
        sp.point(-0.1)
