"""Baseline morphs of section 2 (LI, CP, CI, LB, HP): closed forms, invariants, bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slicerecon import data as syn
from slicerecon.morph.baselines import (FramePaths, best_cyclic_shift, ci_frames, heat_propagation,
                                        lb_frames, split_at_crossings)
from slicerecon.contours.curves import closest_points, cumulative_length
from slicerecon.errors import CompatibilityError, CurveError, MethodError
from slicerecon.morph.morphs import MORPHS, correspond, morph

BASELINES = ("li", "cp", "ci", "lb", "hp")


def circle(n, radius=1.0, centre=(0.0, 0.0), phase=0.0):
    t = phase + np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(t), np.sin(t)]) * radius + centre


def rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def similarity_residual(A, B):
    """Max distance between B and the least-squares similarity image of A (complex fit)."""
    za, zb = A[:, 0] + 1j * A[:, 1], B[:, 0] + 1j * B[:, 1]
    a0, b0 = za - za.mean(), zb - zb.mean()
    beta = np.vdot(a0, b0) / np.vdot(a0, a0)
    return float(np.abs(zb.mean() + beta * a0 - zb).max()), beta


def arc_positions(x, C, closed):
    _, _, seg, u = closest_points(x, C, closed=closed)
    cum = cumulative_length(C, closed=closed)
    return cum[seg] + u * (cum[seg + 1] - cum[seg]), float(cum[-1])


PAIRS = {
    "offset_circles": (syn.offset_circles(), True),
    "s_strokes": (syn.s_strokes(), False),
    "apple_pear": (syn.apple_pear(), True),
    # two ellipses crossing at four points: four stroke pairs
    "crossed_ellipses": ((np.column_stack([10 * np.cos(np.linspace(0, 2 * np.pi, 160, endpoint=False)),
                                           5 * np.sin(np.linspace(0, 2 * np.pi, 160, endpoint=False))]),
                          np.column_stack([0.5 - 5 * np.sin(np.linspace(0, 2 * np.pi, 140, endpoint=False)),
                                           0.3 + 10 * np.cos(np.linspace(0, 2 * np.pi, 140, endpoint=False))])),
                         True),
}


# ------------------------------------------------------------------------------- registry


def test_registered_with_the_b_morph_signature():
    for name in BASELINES:
        spec = MORPHS[name]
        assert spec.family == "baseline" and spec.name == name and "section 2" in spec.description
    P, Q = circle(40, 2.0), circle(40, 1.0)
    for name in BASELINES:
        x = morph(P, Q, 0.5, method=name, samples=False)
        assert x.shape == (40, 2)
        mo = correspond(P, Q, method=name, samples=False)
        assert mo.method == name and len(mo) == 40 and mo.closed
        assert mo.trajectory(np.linspace(0, 1, 5)).shape == (5, 40, 2)
        np.testing.assert_allclose(mo.path.point_along(np.full(40, 0.3)), mo.trajectory(0.3),
                                   atol=1e-12)
        assert mo.path.point_along(np.full((40, 3), 1.0)).shape == (40, 3, 2)


def test_default_sampling_is_the_b_morphs():
    """With ``samples=None`` every morph samples the curves alike: the spacing-based
    baselines (cp, hp) at the b-morphs' spacing (the finer input spacing, at least
    ``DEFAULT_MIN_SAMPLES`` per curve), the count-based ones (li, ci, lb) with the larger of
    the two counts that spacing gives; ``samples=n`` puts n samples on each."""
    from slicerecon.contours.curves import curve_length
    from slicerecon.morph.morphs import DEFAULT_MIN_SAMPLES

    P, Q = circle(40, 3.0), circle(300, 5.0, (0.4, 0.1))  # Q spaced 0.105, P 0.47 mm
    h = min(curve_length(P, closed=True) / max(40, DEFAULT_MIN_SAMPLES),
            curve_length(Q, closed=True) / 300)
    nP = round(curve_length(P, closed=True) / h)
    nQ = round(curve_length(Q, closed=True) / h)
    for name in ("cp", "hp", "linear"):
        mo = correspond(P, Q, method=name)
        assert mo.resampled
        assert (len(mo.P), len(mo.Q)) == (nP, nQ), name
    for name in ("li", "ci", "lb"):
        mo = correspond(P, Q, method=name)
        assert len(mo.P) == len(mo.Q) == max(nP, nQ), name
    for name in ("cp", "li", "linear"):
        mo = correspond(P, Q, method=name, samples=64)
        assert len(mo.P) == len(mo.Q) == 64, name


def test_best_cyclic_shift_agrees_with_brute_force():
    rng = np.random.default_rng(3)
    for n in (3, 17, 64):
        P = rng.normal(size=(n, 2))
        Q = rng.normal(size=(n, 2))
        cost = [np.sum((P - np.roll(Q, -s, axis=0)) ** 2) for s in range(n)]
        assert best_cyclic_shift(P, Q) == int(np.argmin(cost))
    with pytest.raises(CurveError, match="same shape"):
        best_cyclic_shift(np.zeros((4, 2)), np.zeros((5, 2)))


# ------------------------------------------------------------------------------------ LI


def test_li_of_a_circle_and_its_translate_is_a_translation_with_the_best_start():
    P = circle(72, 5.0)
    shift = np.array([30.0, 4.0])            # far enough that the loops do not cross
    Q = np.roll(P, 17, axis=0) + shift       # the same loop, started elsewhere
    mo = correspond(P, Q, method="li", samples=False)
    np.testing.assert_allclose(mo.q - mo.p, np.broadcast_to(shift, mo.p.shape), atol=1e-12)
    np.testing.assert_allclose(mo.path.length, np.linalg.norm(shift), rtol=1e-12)
    half = mo.trajectory(0.5)
    np.testing.assert_allclose(half, P + 0.5 * shift, atol=1e-12)


def test_li_of_concentric_circles_is_radial():
    P = circle(90, 2.0)
    Q = np.roll(circle(90, 5.0), -31, axis=0)[::-1]    # other start, other orientation
    mo = correspond(P, Q, method="li", samples=False)
    np.testing.assert_allclose(mo.q, 2.5 * mo.p, atol=1e-12)
    for t in (0.25, 0.6):
        np.testing.assert_allclose(np.linalg.norm(mo.trajectory(t), axis=1), 2 + 3 * t, atol=1e-12)


# ------------------------------------------------------------------------------------ CP


def test_cp_of_concentric_circles_is_radial_and_of_a_circle_to_itself_the_identity():
    n = 80
    Q = circle(n, 1.0)
    P = circle(2 * n, 3.0)      # samples over Q's vertices and over its edge midpoints
    mo = correspond(P, Q, method="cp", samples=False)
    ang_p = np.arctan2(mo.p[:, 1], mo.p[:, 0])
    ang_q = np.arctan2(mo.q[:, 1], mo.q[:, 0])
    assert np.abs(np.angle(np.exp(1j * (ang_q - ang_p)))).max() < 1e-12
    r = np.linalg.norm(mo.q, axis=1)
    np.testing.assert_allclose(r[0::2], 1.0, atol=1e-12)                # the vertices
    np.testing.assert_allclose(r[1::2], np.cos(np.pi / n), atol=1e-12)  # the edge midpoints
    assert mo.compatibility is not None and mo.compatibility.ok
    same = correspond(Q, Q, method="cp", samples=False)
    np.testing.assert_allclose(same.q, same.p, atol=1e-15)
    assert np.all(same.path.length == 0.0)


@pytest.mark.parametrize("name", ["s_strokes", "apple_pear"])
def test_cp_verdict_says_where_it_tears_Q(name):
    (P, Q), closed = PAIRS[name]
    mo = correspond(P, Q, method="cp")
    v = mo.compatibility
    assert not v.ok
    torn = [f for f in v.failures if f.reason == "not onto" and f.curve == "Q"]
    assert torn
    # the stretch of Q said to be missed holds no foot: CP reaches none of it
    s, LQ = arc_positions(mo.q, mo.Q, closed)
    for f in torn:
        inside = (s > f.start + 1e-9 * LQ) & (s < f.end - 1e-9 * LQ)
        assert not inside.any() and f.end - f.start > 0.05 * LQ


# ------------------------------------------------------------------------------------ CI


def test_ci_of_a_curve_to_itself_is_constant():
    P, _ = syn.apple_pear(n=60)
    S, _ = syn.s_strokes(n=41)
    for C, closed in ((P, True), (S, False)):
        F = ci_frames(C, C, np.linspace(0, 1, 7), closed=closed)
        np.testing.assert_allclose(F, np.broadcast_to(C, F.shape), atol=1e-12)
        mo = correspond(C, C, method="ci", samples=False, closed=closed)
        np.testing.assert_allclose(mo.frames(5), np.broadcast_to(C, (5,) + C.shape), atol=1e-12)


def test_ci_between_a_polygon_and_its_similarity_image_stays_similar():
    P, _ = syn.apple_pear(n=50)
    c = P.mean(axis=0)
    theta, scale = 0.9, 1.7
    Q = c + (P - c) @ rot(theta).T * scale + [3.0, -2.0]
    t = np.linspace(0, 1, 9)
    F = ci_frames(P, Q, t, closed=True)
    for ti, f in zip(t, F):
        res, beta = similarity_residual(P, f)
        assert res < 1e-10
        assert abs(abs(beta) - (1 + ti * (scale - 1))) < 1e-12      # lengths interpolated
        assert abs(np.angle(beta) - ti * theta) < 1e-12              # turning linearly
    # about the centroid the registry's uniform-speed frames are similarity images too (for
    # nested loops, whose best cyclic start keeps the similar vertices paired)
    E = np.column_stack([3 * np.cos(np.linspace(0, 2 * np.pi, 64, endpoint=False)),
                         2 * np.sin(np.linspace(0, 2 * np.pi, 64, endpoint=False))])
    Qc = E @ rot(0.05).T * 2.0
    assert best_cyclic_shift(E, Qc) == 0
    mo = correspond(E, Qc, method="ci", samples=False)
    for f in mo.frames(7):
        assert similarity_residual(E, f)[0] < 1e-9


def test_ci_closes_loops_by_the_least_relative_change_of_lengths():
    P, Q = syn.apple_pear(n=40)
    P, Q = P, np.roll(Q, -best_cyclic_shift(P, Q), axis=0)
    t = 0.4
    F = ci_frames(P, Q, t, closed=True)
    eP, eQ = np.roll(P, -1, 0) - P, np.roll(Q, -1, 0) - Q
    lP, lQ = np.linalg.norm(eP, axis=1), np.linalg.norm(eQ, axis=1)
    thP, thQ = np.arctan2(eP[:, 1], eP[:, 0]), np.arctan2(eQ[:, 1], eQ[:, 0])
    a = (1 - t) * np.angle(np.exp(1j * np.diff(thP))) + t * np.angle(np.exp(1j * np.diff(thQ)))
    eF = np.roll(F, -1, 0) - F
    thF = np.arctan2(eF[:, 1], eF[:, 0])
    # every turning angle is the interpolated one, only the lengths change ...
    np.testing.assert_allclose(np.angle(np.exp(1j * np.diff(thF))), a, atol=1e-12)
    ell = (1 - t) * lP + t * lQ
    eps = np.linalg.norm(eF, axis=1) / ell - 1
    assert 1e-4 < np.abs(eps).max() < 0.1          # the interpolated polygon does not close
    # ... and the relative changes are the least-norm ones: in the span of l_i u_i (Lagrange)
    A = ell[:, None] * np.column_stack([np.cos(thF), np.sin(thF)])
    coef, *_ = np.linalg.lstsq(A, eps, rcond=None)
    assert np.abs(A @ coef - eps).max() < 1e-10 * np.abs(eps).max() + 1e-13
    np.testing.assert_allclose(F.mean(axis=0), (1 - t) * P.mean(0) + t * Q.mean(0), atol=1e-12)


def test_ci_strokes_are_fitted_to_the_end_points():
    P, Q = syn.s_strokes(n=61)
    mo = correspond(P, Q, method="ci", samples=False)
    F = mo.path.at_time(np.linspace(0, 1, 11))
    np.testing.assert_array_equal(F[:, 0], np.broadcast_to(P[0], (11, 2)))
    np.testing.assert_array_equal(F[:, -1], np.broadcast_to(P[-1], (11, 2)))
    # mirror strokes: half way the turning angles cancel, the frame is the straight chord
    mid = mo.path.at_time(0.5)
    assert np.abs(mid[:, 0]).max() < 1e-9
    assert np.all(np.diff(mid[:, 1]) > 0)


# ------------------------------------------------------------------------------------ LB


def test_lb_of_a_curve_to_itself_is_constant():
    P, _ = syn.apple_pear(n=60)
    S, _ = syn.s_strokes(n=41)
    for C, closed in ((P, True), (S, False)):
        F = lb_frames(C, C, np.linspace(0, 1, 7), closed=closed)
        np.testing.assert_allclose(F, np.broadcast_to(C, F.shape), atol=1e-10)
        mo = correspond(C, C, method="lb", samples=False, closed=closed)
        np.testing.assert_allclose(mo.frames(5), np.broadcast_to(C, (5,) + C.shape), atol=1e-10)


def test_lb_between_a_stroke_and_its_rotated_copy_keeps_the_end_points():
    s = np.linspace(0, 1, 41)
    P = np.column_stack([4 * s, np.sin(np.pi * s) + 0.3 * np.sin(3 * np.pi * s)])
    mid = 0.5 * (P[0] + P[-1])
    Q = mid + (P - mid) @ rot(np.pi).T          # half a turn about the chord's midpoint
    mo = correspond(P, Q, method="lb", samples=False, closed=False)
    np.testing.assert_allclose(mo.q, Q[::-1], atol=1e-12)   # Q reversed to share the ends
    for F in (mo.path.at_time(np.linspace(0, 1, 9)), mo.frames(9)):
        np.testing.assert_array_equal(F[:, 0], np.broadcast_to(P[0], (9, 2)))
        np.testing.assert_array_equal(F[:, -1], np.broadcast_to(P[-1], (9, 2)))
    # every stored frame satisfies the blended relative coordinates exactly (a square system)
    t = 10 / 32
    f = mo.path.at_time(t)

    def w(C):
        z = C[:, 0] + 1j * C[:, 1]
        return (z[1:-1] - z[:-2]) / (z[2:] - z[:-2])

    np.testing.assert_allclose(w(f), (1 - t) * w(P) + t * w(Q[::-1]), atol=1e-9)


def test_lb_between_a_loop_and_its_similarity_image_stays_similar():
    P, _ = syn.apple_pear(n=50)
    Q = P @ rot(-0.6).T * 0.7 + [5.0, 1.0]
    t = np.linspace(0, 1, 7)
    F = lb_frames(P, Q, t, closed=True)
    for ti, f in zip(t, F):
        assert similarity_residual(P, f)[0] < 1e-9
        # placed by the least-squares similarity fit of the LI frame: same centroid
        np.testing.assert_allclose(f.mean(axis=0), ((1 - ti) * P + ti * Q).mean(axis=0), atol=1e-12)


# ------------------------------------------------------------------------------------ HP


def test_hp_of_concentric_circles_is_radial_with_harmonic_level_sets():
    r1, r2 = 5.0, 10.0
    n = 200
    P, Q = circle(n, r1), circle(n, r2)
    mo = correspond(P, Q, method="hp", samples=False)
    t = np.linspace(0, 1, 9)
    L = mo.path.at_time(t)
    r = np.linalg.norm(L, axis=-1)
    # the steady heat is u = log(r / r1) / log(r2 / r1): the level set u = t is the circle
    # r1 (r2 / r1)^t.  Tolerance: the sag of the polygons (1.2e-3 on Q) and the grid
    want = r1 * (r2 / r1) ** t
    assert np.abs(r - want[:, None]).max() < 5e-3
    ang = np.arctan2(L[..., 1], L[..., 0]) - np.arctan2(P[:, 1], P[:, 0])
    assert np.abs(np.angle(np.exp(1j * ang))).max() < 1e-3        # radial
    # the registry's uniform-speed frames: circles of radius r1 + t (r2 - r1)
    ra = np.linalg.norm(mo.frames(9), axis=-1)
    assert np.abs(ra - (r1 + t * (r2 - r1))[:, None]).max() < 5e-3
    assert np.abs(np.linalg.norm(mo.q, axis=1) - r2).max() < r2 * (1 - np.cos(np.pi / n)) + 1e-9


def test_hp_swapped_circles_go_inwards():
    P, Q = circle(120, 8.0, (1.0, 2.0)), circle(120, 4.0, (1.0, 2.0))
    mo = correspond(P, Q, method="hp", samples=False)
    t = np.linspace(0, 1, 5)
    r = np.linalg.norm(mo.path.at_time(t) - [1.0, 2.0], axis=-1)
    want = 8.0 * (4.0 / 8.0) ** t
    assert np.abs(r - want[:, None]).max() < 5e-3


# ------------------------------------------------------------------------- crossings


def test_split_at_crossings_of_offset_circles_and_s_strokes():
    P, Q = syn.offset_circles(n=128, radius=10.0, offset=6.0)
    pieces = split_at_crossings(P, Q, closed=True)
    assert len(pieces) == 2
    ends = np.array([a[0] for a, _ in pieces])
    # the polygons cross within the sag of a chord of the exact crossings (3, +-sqrt(91))
    exact = np.array([[3.0, np.sqrt(91.0)], [3.0, -np.sqrt(91.0)]])
    d = np.linalg.norm(ends[:, None] - exact[None], axis=2).min(axis=1)
    assert d.max() < 10 * (1 - np.cos(np.pi / 128)) * 2
    for a, b in pieces:
        np.testing.assert_array_equal(a[[0, -1]], b[[0, -1]])
    np.testing.assert_array_equal(pieces[0][0][-1], pieces[1][0][0])
    E, F = PAIRS["crossed_ellipses"][0]
    assert len(split_at_crossings(E, F, closed=True)) == 4
    S, T = syn.s_strokes()
    sp = split_at_crossings(S, T, closed=False)
    assert len(sp) == 2
    np.testing.assert_allclose(sp[0][0][-1], [0.0, 0.0], atol=1e-12)
    assert split_at_crossings(circle(30, 1.0), circle(30, 2.0), closed=True) is None


def test_split_at_crossings_refuses_crossings_in_different_orders():
    # a meander: Q crosses the segment P at x = 3, 2, 1 in that order
    def arc(c, r, a0, a1, k=40):
        a = np.linspace(a0, a1, k)
        return np.column_stack([c + r * np.cos(a), r * np.sin(a)])

    Q = np.vstack([arc(1.5, 1.5, np.pi, 0.0), arc(2.5, 0.5, 0.0, -np.pi)[1:],
                   arc(1.5, 0.5, 0.0, np.pi)[1:], arc(5.5, 4.5, np.pi, 2 * np.pi)[1:]])
    P = np.column_stack([np.linspace(0, 10, 50), np.zeros(50)])
    Q[0], Q[-1] = P[0], P[-1]
    with pytest.raises(CompatibilityError, match="different order"):
        split_at_crossings(P, Q, closed=False)
    with pytest.raises(CompatibilityError, match="different order"):
        correspond(P, Q, method="hp", samples=False, closed=False)
    # closed up, P counter-clockwise and Q clockwise: in these orientations the crossings come
    # in different orders; correspond reverses Q first, and then they agree
    a0 = np.arctan2(2.0, 5.0)
    lower = np.column_stack([5 + np.hypot(5, 2) * np.cos(np.linspace(a0, -np.pi - a0, 80)),
                             -2 + np.hypot(5, 2) * np.sin(np.linspace(a0, -np.pi - a0, 80))])
    Ql = np.vstack([Q, lower[1:-1]])
    Pl = np.vstack([P, arc(5.0, 5.0, 0.0, np.pi, 60)[1:-1]])
    with pytest.raises(CompatibilityError, match="crossings of the two loops"):
        split_at_crossings(Pl, Ql, closed=True)
    mo = correspond(Pl, Ql, method="li", samples=False)
    assert mo.closed and len(mo) > len(Pl)


# ------------------------------------------------------------------ every pair, every method


@pytest.mark.parametrize("name", sorted(PAIRS))
@pytest.mark.parametrize("method", BASELINES)
def test_every_baseline_on_the_paper_pairs(name, method):
    (P, Q), closed = PAIRS[name]
    mo = correspond(P, Q, method=method)
    assert mo.closed == closed
    F = mo.frames(9)
    h = max(np.linalg.norm(np.diff(P, axis=0), axis=1).max(),
            np.linalg.norm(np.diff(Q, axis=0), axis=1).max())
    # end frames on P and on Q: every point within the sag of the input polygons' resampling
    # (a tenth of the spacing is generous) ...
    assert closest_points(F[0], P, closed=closed)[1].max() < 0.1 * h
    assert closest_points(F[-1], Q, closed=closed)[1].max() < 0.1 * h
    # ... and covering P; covering Q too except for CP, which tears it
    assert closest_points(P, F[0], closed=closed)[1].max() < 0.1 * h
    cover = closest_points(Q, F[-1], closed=closed)[1].max()
    assert cover < (0.5 * h if method == "hp" else 0.1 * h) or method == "cp"
    # the frames stay in the bounding box of the two curves grown by a tenth of its diagonal
    both = np.vstack([P, Q])
    lo, hi = both.min(axis=0), both.max(axis=0)
    margin = 0.1 * np.linalg.norm(hi - lo)
    X = mo.trajectory(np.linspace(0, 1, 33))
    assert np.all(X >= lo - margin) and np.all(X <= hi + margin)
    # pairs ordered along P (and along Q, except for CP)
    for x, C, need in ((mo.p, P, True), (mo.q, Q, method != "cp")):
        s, L = arc_positions(x, C, closed)
        d = np.diff(np.concatenate([s, s[:1]])) if closed else np.diff(s)
        if closed:
            d = np.mod(d + 0.5 * L, L) - 0.5 * L
            assert abs(d.sum() / L - 1.0) < 1e-9 or not need
        assert d.min() > -1e-9 * L or not need


def test_frame_paths_time_and_arc_length():
    s = np.linspace(0, 1, 5)[:, None, None]
    samples = np.concatenate([s ** 2 * [[1.0, 0.0]], s * [[0.0, 2.0]]], axis=1)  # (5, 2, 2)
    fp = FramePaths(samples)
    np.testing.assert_allclose(fp.at_time(0.5), [[0.25, 0.0], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(fp.point(0.5), [[0.5, 0.0], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(fp.point_along([0.5, 0.25]), [[0.5, 0.0], [0.0, 0.5]], atol=1e-15)
    np.testing.assert_allclose(fp.end_dir(), [[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(CurveError, match=r"t must be \(2,\) or \(2, R\)"):
        fp.point_along([0.5, 0.5, 0.5])
    with pytest.raises(CurveError, match=r"t must lie in \[0, 1\]"):
        fp.point_along([0.5, 1.5])
    with pytest.raises(CurveError, match=r"t must lie in \[0, 1\]"):
        fp.at_time(-0.1)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.6, 1.6), st.floats(-1.0, 1.0), st.integers(12, 40), st.floats(0, 1))
def test_property_ci_and_lb_scale_and_rotate_with_the_input(scale, angle, n, t):
    # both are built from similarity-invariant quantities: morphing transformed inputs gives
    # the transformed frames
    P, Q = syn.apple_pear(n=n)
    Q = np.roll(Q, -best_cyclic_shift(P, Q), axis=0)
    R = rot(angle) * scale
    for fn in (ci_frames, lb_frames):
        a = fn(P, Q, t, closed=True) @ R.T
        b = fn(P @ R.T, Q @ R.T, t, closed=True)
        np.testing.assert_allclose(a, b, atol=1e-9)


# ------------------------------------------------------------------------------ bad input


def test_bad_input():
    P, Q = circle(30, 2.0), circle(30, 1.0)
    with pytest.raises(MethodError, match="valid morphs: ci, circular, cp, hp, lb, li, linear, parabolic"):
        correspond(P, Q, method="heat")
    S = np.column_stack([np.linspace(0, 1, 10), np.zeros(10)])
    bad = P.copy()
    bad[3, 1] = np.nan
    for method in BASELINES:
        with pytest.raises(CompatibilityError, match="is a loop but .* is a stroke"):
            correspond(P, S, method=method, closed=(True, False))
        with pytest.raises(CurveError, match="P holds NaN"):
            correspond(bad, Q, method=method)
        with pytest.raises(CurveError, match="samples must be >= 3"):
            correspond(P, Q, method=method, samples=2)
        with pytest.raises(CompatibilityError, match="must share both end points"):
            correspond(S, S + [0.0, 1.0], method=method, closed=False)
    with pytest.raises(CompatibilityError, match="neither cross nor nest"):
        heat_propagation(circle(30, 1.0), circle(30, 1.0, (5.0, 0.0)))
    with pytest.raises(CurveError, match="same number of points"):
        ci_frames(P, circle(31, 1.0), 0.5, closed=True)
    with pytest.raises(CurveError, match=r"t must be a float or \(T,\) floats in \[0, 1\]"):
        lb_frames(P, Q, 1.5, closed=True)
    with pytest.raises(CurveError, match="two neighbours of a vertex coincide"):
        lb_frames(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]), Q[:4], 0.5, closed=True)
    with pytest.raises(CurveError, match="closes on itself"):
        hook = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
        ci_frames(hook, hook, 0.5, closed=False)


# ---------------------------------------------------------------- the named steps

def test_shortley_weller_is_exact_for_a_harmonic_quadratic():
    """One node with four uneven links to the boundary: the five-point Laplacian on the
    uneven stencil and the one-sided gradient are exact for u = x^2 - y^2 + 3x + 2y."""
    from slicerecon.morph.baselines.hp import _LINKS, _gradient, _solve_shortley_weller

    def u(x, y):
        return x * x - y * y + 3 * x + 2 * y

    hh = np.array([[0.3], [0.7], [0.5], [0.2]])
    bval = np.array([[u(sg * hh[d, 0], 0.0) if axis == 0 else u(0.0, sg * hh[d, 0])]
                     for d, (_, _, axis, sg) in enumerate(_LINKS)])
    nb = np.full((4, 1), -1)
    sol = _solve_shortley_weller(hh, nb, bval)
    np.testing.assert_allclose(sol, [0.0], atol=1e-13)
    np.testing.assert_allclose(_gradient(sol, hh, nb, bval), [[3.0, 2.0]], atol=1e-12)


def test_heat_grid_keeps_its_border_out_of_the_region():
    from slicerecon.morph.baselines.hp import _heat_grid

    c = circle(40, 1.0)
    xs, ys, ins = _heat_grid([np.vstack([c, c[:1]])], lambda x: np.ones(len(x), bool), 0.1)
    assert xs[0] <= -1.25 and xs[-1] >= 1.25 and np.allclose(np.diff(xs), 0.1)
    assert ins.shape == (len(ys), len(xs)) and ins[1:-1, 1:-1].all()
    assert not (ins[[0, -1]].any() or ins[:, [0, -1]].any())


def test_rk4_levels_follow_a_constant_velocity_exactly():
    from slicerecon.morph.baselines.hp import HP_SUBSTEPS, _integrate_levels
    from slicerecon.morph.baselines import TIME_SAMPLES

    P = circle(7)
    S = _integrate_levels(lambda x: np.tile([2.0, -1.0], (len(x), 1)), P,
                          1.0 / ((TIME_SAMPLES - 1) * HP_SUBSTEPS))
    assert S.shape == (TIME_SAMPLES, 7, 2)
    np.testing.assert_array_equal(S[0], P)
    np.testing.assert_allclose(S[-1], P + [2.0, -1.0], atol=1e-12)


def test_resampled_pieces_share_their_end_points():
    from slicerecon.morph.baselines.common import _resampled_pieces

    x = np.linspace(0, 1, 9)
    a = np.column_stack([x, 0.2 * np.sin(np.pi * x)])
    b = np.column_stack([x, -0.5 * np.sin(np.pi * x)])
    (ra, rb), = _resampled_pieces([(a, b)], 0.05, equal=True)
    assert len(ra) == len(rb) and np.array_equal(ra[[0, -1]], rb[[0, -1]])
    (ra, rb), = _resampled_pieces([(a, b)], 0.05, equal=False)
    assert len(ra) < len(rb) and np.array_equal(ra[[0, -1]], rb[[0, -1]])


def test_crossings_are_found_once_and_their_order_checked():
    import shapely

    from slicerecon.morph.baselines.common import _check_same_order, _crossings

    P, Q = circle(64, 10.0), circle(64, 10.0, (6.0, 0.0))
    X = _crossings(shapely.LinearRing(P), shapely.LinearRing(Q), P, True, 1e-6)
    np.testing.assert_allclose(np.sort(X[:, 1]), [-np.sqrt(91), np.sqrt(91)], rtol=2e-3)
    assert _crossings(shapely.LinearRing(P), shapely.LinearRing(P + 50), P, True, 1e-6) is None
    _check_same_order(np.array([3.0, 5.0, 1.0]), True)          # cyclically in order
    with pytest.raises(CompatibilityError, match="loops"):
        _check_same_order(np.array([3.0, 1.0, 5.0]), True)
    with pytest.raises(CompatibilityError, match="strokes"):
        _check_same_order(np.array([1.0, 3.0, 2.0]), False)


def test_lb_placement_is_the_identity_on_the_li_frame():
    """A shape that already is the Linear Interpolation frame is placed where it is."""
    from slicerecon.morph.baselines.lb import _lb_place

    P, Q = circle(12), 2 * circle(12) + [1.0, 0.5]
    ta = np.array([0.0, 0.4, 1.0])
    g = (1 - ta[:, None]) * (P[:, 0] + 1j * P[:, 1]) + ta[:, None] * (Q[:, 0] + 1j * Q[:, 1])
    np.testing.assert_allclose(_lb_place(0.3j * g + 7, P, Q, ta), g, atol=1e-12)


def test_ci_stroke_fit_refuses_a_closed_rebuild():
    from slicerecon.morph.baselines.ci import _ci_fit_stroke

    P = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.5]])
    U = np.array([[[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]])   # a unit square
    with pytest.raises(CurveError, match="closes on itself"):
        _ci_fit_stroke(np.ones((1, 4)), U, P, np.ones(4))
