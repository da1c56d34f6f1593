"""The seven measures of section 5 on cases with known answers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from slicerecon.measure import measures as M
from slicerecon.contours.curves import closest_points, curve_length
from slicerecon.errors import MethodError, SliceReconError
from slicerecon.morph.morphs import Morph, correspond
from slicerecon.morph.paths import make_path


def circle(n, r=1.0, c=(0.0, 0.0)):
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])


def hand_morph(p, q, *, closed, kind="linear", m=None):
    """A morph with given pairs and paths, independent of any correspondence."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    m = 0.5 * (p + q) if m is None else m
    return Morph(method=kind, P=p, Q=q, closed=closed, p=p, q=q, path=make_path(kind, p, m, q),
                 path_kind=kind)


# ---------------------------------------------------------------- sampling (section 5.1)

def test_samples_lie_on_both_curves_and_weights_sum_to_mean_perimeter():
    from slicerecon.data.pairs import apple_pear

    P, Q = apple_pear()
    mo = correspond(P, Q, method="circular")
    for side, dep, arr in (("P", mo.P, mo.Q), ("Q", mo.Q, mo.P)):
        S = M.sample_morph(mo, side=side, spacing=0.1)
        assert S.n == math.ceil(curve_length(dep) / 0.1)
        assert closest_points(S.X[0], dep)[1].max() < 1e-9
        assert closest_points(S.X[-1], arr)[1].max() < 1e-9
        dp = np.linalg.norm(S.X[0] - np.roll(S.X[0], -1, axis=0), axis=1).sum()
        dq = np.linalg.norm(S.X[-1] - np.roll(S.X[-1], -1, axis=0), axis=1).sum()
        assert S.weights.sum() == pytest.approx(0.5 * (dp + dq), rel=1e-12)
        assert S.back_steps == 0


def test_stroke_samples_keep_both_end_points():
    from slicerecon.data.pairs import s_strokes

    P, Q = s_strokes()
    mo = correspond(P, Q, method="linear")
    S = M.sample_morph(mo, side="Q", spacing=0.2)
    np.testing.assert_allclose(S.X[:, 0], np.broadcast_to(P[0], S.X[:, 0].shape), atol=1e-12)
    np.testing.assert_allclose(S.X[:, -1], np.broadcast_to(P[-1], S.X[:, -1].shape), atol=1e-12)
    assert S.spacing <= 0.2


def test_q_side_runs_the_same_trajectories_backwards():
    P, Q = circle(64), circle(64, 2.0)
    mo = hand_morph(P, Q, closed=True)
    SP = M.sample_morph(mo, side="P", spacing=2 * np.pi / 64, steps=8)
    SQ = M.sample_morph(mo, side="Q", spacing=4 * np.pi / 64, steps=8)
    np.testing.assert_allclose(SQ.X[::-1], SP.X, atol=1e-12)


# ---------------------------------------------------------------- travel distance

@pytest.mark.parametrize("method", ["linear", "circular", "parabolic"])
def test_travel_distance_of_concentric_circles_is_the_radius_gap(method):
    mo = correspond(circle(256), circle(256, 2.0), method=method)
    assert M.travel_distance(mo) == pytest.approx(1.0, abs=1e-4)


def test_travel_distance_of_exact_radial_pairs_is_exactly_one():
    P = circle(200)
    mo = hand_morph(P, 2 * P, closed=True)
    # from P the samples are the pairs: every trajectory is a unit radial segment (from Q,
    # at the same spacing, every other sample lies on a chord)
    r = M.morph_measures(mo, spacing=curve_length(P) / 200, frames=3)
    assert r["from_P"]["travel"] == pytest.approx(1.0, abs=1e-12)
    assert r["sampling"]["n_P"] == 200 and r["sampling"]["n_Q"] == 400
    # samples between pairs lie on chords, inside the unit circle: shorter on average
    assert 1 - 1e-4 < M.travel_distance(mo, spacing=0.01) < 1.0


def test_travel_distance_of_quarter_arcs_is_the_inscribed_polyline():
    # two circular paths, quarter arcs of radius 1 and 1.1 about the origin
    p = np.array([[1.0, 0.0], [1.1, 0.0]])
    q = np.array([[0.0, 1.0], [0.0, 1.1]])
    mo = hand_morph(p, q, closed=False, kind="circular", m=p + q)
    for T in (16, 64):
        chord = 2 * T * math.sin(math.pi / 4 / T)           # polyline of T equal chords, R = 1
        got = M.travel_distance(mo, spacing=1.0, steps=T)
        assert got == pytest.approx(chord * (1.0 + 1.1) / 2, rel=1e-12)
    assert M.travel_distance(mo, spacing=1.0, steps=1024) == pytest.approx(1.05 * np.pi / 2, rel=1e-6)


# ---------------------------------------------------------------- distortion

def _pivot_morph(kind, alpha=1.0, n=60):
    """Pairs on two segments meeting at the origin at angle alpha (figure 9)."""
    rho = np.linspace(0.5, 2.0, n)
    e0 = np.array([1.0, 0.0])
    ea = np.array([math.cos(alpha), math.sin(alpha)])
    p, q = rho[:, None] * e0, rho[:, None] * ea
    m = p + (rho * math.tan(alpha / 2))[:, None] * np.array([0.0, 1.0])   # disk tangent to both
    return hand_morph(p, q, closed=False, kind=kind, m=m), e0, ea


def test_circular_b_morph_between_pivoting_segments_has_no_distortion():
    mo, _, _ = _pivot_morph("circular")
    r = np.linalg.norm(mo.trajectory(np.linspace(0, 1, 9)), axis=-1)
    np.testing.assert_allclose(r, np.broadcast_to(r[0], r.shape), atol=1e-12)  # a rotation
    assert M.distortion(mo, spacing=0.01) < 1e-4


def test_linear_paths_between_pivoting_segments_distort_as_the_closed_form():
    alpha = 1.0
    mo, e0, ea = _pivot_morph("linear", alpha)
    d = ea - e0
    t = (np.arange(20000) + 0.5) / 20000
    w = (1 - t)[:, None] * e0 + t[:, None] * ea
    nrm = np.column_stack([-w[:, 1], w[:, 0]]) / np.linalg.norm(w, axis=1)[:, None]
    cos = np.abs(nrm @ d) / np.linalg.norm(d)
    expect = float(np.mean(1 / cos - 1))                    # time average of 1/cos - 1
    assert expect > 0.02
    assert M.distortion(mo, spacing=0.005, steps=256) == pytest.approx(expect, rel=2e-3)


def test_distortion_of_a_uniform_scaling_is_zero():
    mo = correspond(circle(256), circle(256, 2.0), method="linear")
    assert M.distortion(mo) < 1e-4


def test_distortion_is_capped_for_motion_along_the_curve():
    # a stroke sliding along itself: quads of zero area, every ratio at the cap
    p = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    mo = hand_morph(p, p + [0.5, 0.0], closed=False)
    from slicerecon.tolerances import DISTORTION_CAP

    assert M.distortion(mo, spacing=0.05) == pytest.approx(DISTORTION_CAP - 1, rel=1e-9)


# ---------------------------------------------------------------- stretch

def test_stretch_of_a_uniform_scaling_is_the_perimeter_change():
    mo = hand_morph(circle(256), circle(256, 2.0), closed=True)
    perimeter = 256 * 2 * math.sin(math.pi / 256)       # of the unit 256-gon
    # samples at half the pair spacing lie on the polygon's edges: the same perimeters
    assert M.stretch(mo, spacing=math.pi / 256) == pytest.approx(perimeter * (2 - 1), rel=1e-10)


def test_stretch_of_the_linear_b_morph_between_concentric_circles():
    mo = correspond(circle(256), circle(256, 2.0), method="linear")
    assert M.stretch(mo) == pytest.approx(2 * np.pi, rel=1e-3)


def test_stretch_of_a_translation_is_zero():
    mo = hand_morph(circle(100), circle(100, 1.0, (5.0, 1.0)), closed=True)
    assert M.stretch(mo) < 1e-10


# ---------------------------------------------------------------- acceleration

def test_acceleration_of_a_rigid_translation_is_zero():
    P = circle(100) * [1.0, 0.5]
    mo = hand_morph(P, P + [3.0, 1.0], closed=True)
    assert M.acceleration(mo) < 1e-10


def test_acceleration_of_li_between_translated_curves_is_zero():
    t = 2 * np.pi * np.arange(256) / 256
    P = np.column_stack([np.cos(t), 0.5 * np.sin(t) + 0.2 * np.sin(3 * t)])
    mo = correspond(P, P + [3.0, 1.0], method="li")
    assert M.acceleration(mo) < 1e-9
    assert M.stretch(mo) < 1e-9


def test_acceleration_of_a_similarity_about_the_centre_is_zero():
    # concentric radial pairs: the neighbours' triangles are mirror images
    mo = hand_morph(circle(128), circle(128, 2.0), closed=True)
    assert M.acceleration(mo, spacing=0.01) < 1e-10


def test_acceleration_of_the_b_morph_between_concentric_circles_is_small():
    mo = correspond(circle(1024), circle(1024, 2.0), method="linear", samples=False)
    assert M.acceleration(mo) < 2e-3


def test_acceleration_sees_an_unsteady_motion():
    # half of the loop moves, the other half stays: the velocity field is not rigid
    P = circle(128)
    Q = P.copy()
    Q[P[:, 1] > 0] *= 1.5
    mo = hand_morph(P, Q, closed=True)
    assert M.acceleration(mo) > 0.01


# ---------------------------------------------------------------- stacked surface (section 5.3)

def test_stacked_surface_of_concentric_circles_is_the_frustum():
    mo = hand_morph(circle(720), circle(720, 2.0), closed=True)
    V, F, interior = M.stacked_surface(mo, columns=720, frames=5, height=3.0)
    assert V.shape == (5 * 720, 3) and F.shape == (2 * 4 * 720, 3)
    assert V[:720, 2].max() == 0.0 and V[-720:, 2].min() == 3.0
    # 720 planar trapezoids: chords 2 sin(pi/n) and twice that, slant sqrt(cos^2(pi/n) + 9)
    a = math.pi / 720
    exact = 3 * 720 * math.sin(a) * math.sqrt(math.cos(a) ** 2 + 9)
    assert M.surface_area(mo, columns=720, frames=5, height=3.0) == pytest.approx(exact, rel=1e-12)
    assert exact == pytest.approx(np.pi * 3 * math.sqrt(10), rel=2e-5)   # the frustum's
    assert interior.sum() == 3 * 720
    # faces point away from the axis
    from slicerecon.mesh.geometry import _face_cross

    cen = V[F].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", _face_cross(V, F)[:, :2], cen[:, :2]) > 0)


def test_b_morph_surface_area_tends_to_the_frustum():
    mo = correspond(circle(256), circle(256, 2.0), method="linear")
    lateral = np.pi * 3 * math.sqrt(10)
    assert M.surface_area(mo, height=3.0) == pytest.approx(lateral, rel=2e-4)
    assert M.surface_area(mo) == pytest.approx(lateral, rel=2e-4)  # default height: mean diameter 3


@pytest.mark.parametrize("backend", ["igl", "meshlab"])
def test_curvature_of_the_frustum_surface(backend):
    # cone: H = cos(a) / (2 rho), cos(a) = 3 / sqrt(10); area-weighted mean of H^2 over
    # rho in [1, 2] is (9/40) ln 2 / (3/2); the largest interior H^2 is at the first row
    mo = hand_morph(circle(180), circle(180, 2.0), closed=True)
    kw = dict(columns=180, frames=49, height=3.0, backend=backend)
    mean = M.average_curvature(mo, **kw)
    assert mean == pytest.approx(9 / 40 * math.log(2) / 1.5, rel=5e-3)
    rho1 = 1 + 1 / 48
    assert M.maximal_curvature(mo, **kw) == pytest.approx(9 / 40 / rho1**2, rel=1e-2)


def test_curve_diameter():
    assert M.curve_diameter(circle(400, 3.0)) == pytest.approx(6.0, rel=1e-12)
    assert M.curve_diameter([[0, 0], [1, 1], [2, 2]]) == pytest.approx(math.sqrt(8))  # collinear


# ---------------------------------------------------------------- all seven, two ways

def test_morph_measures_are_the_means_of_both_ways_and_match_the_single_functions():
    from slicerecon.data.pairs import offset_circles

    P, Q = offset_circles()
    r = M.measure_pair(P, Q, method="circular")
    for k in M.MEASURES:
        assert r[k] == pytest.approx(0.5 * (r["from_P"][k] + r["from_Q"][k]), rel=1e-12)
    mo = correspond(P, Q, method="circular")
    s = r["sampling"]
    assert M.travel_distance(mo, spacing=s["spacing"]) == pytest.approx(r["travel"], rel=1e-12)
    assert M.distortion(mo, spacing=s["spacing"]) == pytest.approx(r["distortion"], rel=1e-12)
    assert M.stretch(mo, spacing=s["spacing"]) == pytest.approx(r["stretch"], rel=1e-12)
    assert M.acceleration(mo, spacing=s["spacing"]) == pytest.approx(r["acceleration"], rel=1e-12)
    assert M.surface_area(mo) == pytest.approx(r["area"], rel=1e-12)
    # offset circles of radius 10, 6 apart: the b-morphs all travel about the same distance
    assert 3.0 < r["travel"] < 6.0


def test_symmetric_b_morph_measures_the_same_from_either_curve():
    from slicerecon.data.pairs import offset_circles

    P, Q = offset_circles()
    a = M.measure_pair(P, Q, method="linear")
    b = M.measure_pair(Q, P, method="linear")
    for k in ("travel", "stretch", "area", "distortion"):
        assert a[k] == pytest.approx(b[k], rel=1e-3)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(r1=st.floats(0.5, 3.0), f=st.floats(0.2, 1.0), x=st.floats(-5, 5), y=st.floats(-5, 5))
def test_concentric_circles_any_size(r1, f, x, y):
    # radii r1 and r1 (1 + f), 256-gons: the polygon's chord contacts stay below 5e-4
    gap = r1 * f
    mo = correspond(circle(256, r1, (x, y)), circle(256, r1 + gap, (x, y)), method="circular")
    assert M.travel_distance(mo) == pytest.approx(gap, rel=5e-4)
    assert M.stretch(mo) == pytest.approx(2 * np.pi * gap, rel=5e-4)
    assert 0.0 <= M.distortion(mo) < 1e-4


# ---------------------------------------------------------------- errors

@pytest.fixture(scope="module")
def small_morph():
    return hand_morph(circle(16), circle(16, 2.0), closed=True)


@pytest.mark.parametrize("kw, match", [
    (dict(spacing=0), "spacing"), (dict(spacing=-1.0), "spacing"),
    (dict(spacing=float("nan")), "spacing"), (dict(spacing="a"), "spacing"),
    (dict(steps=0), "steps"), (dict(steps=2.5), "steps"), (dict(steps=True), "steps"),
])
def test_motion_measure_options_are_checked(small_morph, kw, match):
    with pytest.raises(M.MeasureError, match=match):
        M.travel_distance(small_morph, **kw)


@pytest.mark.parametrize("kw, match", [
    (dict(frames=2), "frames"), (dict(height=0.0), "height"), (dict(height="x"), "height"),
    (dict(side="R"), "side"), (dict(columns=2), "columns"),
])
def test_surface_options_are_checked(small_morph, kw, match):
    with pytest.raises(M.MeasureError, match=match):
        M.stacked_surface(small_morph, **kw)


def test_bad_backend_lists_the_valid_ones(small_morph):
    with pytest.raises(MethodError, match="igl"):
        M.surface_area(small_morph, backend="vtk")


def test_not_a_morph_and_too_few_pairs():
    with pytest.raises(M.MeasureError, match="Morph"):
        M.travel_distance(np.zeros((4, 2)))
    one = hand_morph([[0.0, 0.0]], [[1.0, 0.0]], closed=False)
    with pytest.raises(M.MeasureError, match="at least 2 pairs"):
        M.distortion(one)
    assert issubclass(M.MeasureError, SliceReconError)


def test_bad_times_and_bad_diameter_input(small_morph):
    with pytest.raises(M.MeasureError, match="times"):
        M.sample_morph(small_morph, times=[0.0, 0.5, 0.4, 1.0])
    with pytest.raises(M.MeasureError, match=r"\(n, 2\)"):
        M.curve_diameter(np.zeros((3, 3)))


def test_measure_pair_unknown_method():
    with pytest.raises(MethodError, match="valid morphs"):
        M.measure_pair(circle(16), circle(16, 2.0), method="nope")
