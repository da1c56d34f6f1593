"""Polyline primitives: the pruned closest-point search against the full one."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import slicerecon.contours.curves as curves


@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_closest_points_pruned_equals_the_full_search_bit_for_bit(monkeypatch, closed, seed):
    """Above ``_PRUNE_PAIRS`` only the edges near each point are tested; the feet, distances,
    edges and positions are those of the test over every edge, ties included (rounded
    vertices make equal distances, which go to the lowest edge either way)."""
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(3, 300)), int(rng.integers(1, 500))
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = 10 + rng.uniform(-4, 4, n)
    curve = np.column_stack([r * np.cos(t), r * np.sin(t)])
    if seed % 2:
        curve = np.round(curve)
    pts = np.vstack([rng.normal(scale=15.0, size=(k, 2)), curve[rng.integers(0, n, 20)]])
    monkeypatch.setattr(curves, "_PRUNE_PAIRS", 10 ** 12)
    full = curves.closest_points(pts, curve, closed=closed)
    monkeypatch.setattr(curves, "_PRUNE_PAIRS", 0)
    pruned = curves.closest_points(pts, curve, closed=closed)
    for a, b in zip(full, pruned):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("prune", [10 ** 12, 0])
def test_closest_points_on_a_square_closed_form(monkeypatch, prune):
    """Feet and distances on the unit square's edges, by the full and the pruned search."""
    monkeypatch.setattr(curves, "_PRUNE_PAIRS", prune)
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pts = np.array([[0.5, -2.0], [3.0, 0.25], [0.5, 0.4], [-1.0, -1.0]])
    foot, dist, seg, u = curves.closest_points(pts, sq)
    np.testing.assert_allclose(foot, [[0.5, 0.0], [1.0, 0.25], [0.5, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(dist, [2.0, 2.0, 0.4, np.sqrt(2.0)])
    np.testing.assert_allclose(u, [0.5, 0.25, 0.5, 0.0])
    assert seg[:3].tolist() == [0, 1, 0]


@pytest.mark.parametrize("seed", range(8))
def test_distance_to_loops_is_the_smallest_closest_points_distance(seed):
    """One pass over several loops gives, bit for bit, the smallest of the distances that
    :func:`closest_points` gives loop by loop (small and pruned searches both), points on
    and off the loops, with rounded vertices for ties."""
    rng = np.random.default_rng(seed)
    loops = []
    for _ in range(int(rng.integers(1, 7))):
        n = int(rng.integers(3, 200))
        t = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(1, 8) + rng.uniform(-0.5, 0.5, n)
        c = rng.uniform(-20, 20, 2)
        lp = c + np.column_stack([r * np.cos(t), r * np.sin(t)])
        loops.append(np.round(lp) if seed % 2 else lp)
    k = int(rng.integers(1, 400))
    pts = np.vstack([rng.normal(scale=20.0, size=(k, 2)), loops[0][rng.integers(0, len(loops[0]), 10)]])
    want = np.min([curves.closest_points(pts, lp, closed=True)[1] for lp in loops], axis=0)
    np.testing.assert_array_equal(curves.distance_to_loops(pts, loops), want)


def test_distance_to_loops_closed_form_and_empty():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    d = curves.distance_to_loops([[0.5, 0.4], [2.5, 0.5], [-1.0, -1.0]], [sq, sq + [3.0, 0.0]])
    np.testing.assert_allclose(d, [0.4, 0.5, np.sqrt(2.0)], rtol=0, atol=1e-15)
    assert np.isinf(curves.distance_to_loops([[0.0, 0.0]], [])).all()


def test_orientation_is_twice_the_signed_triangle_area():
    """Counter-clockwise positive, clockwise negative, collinear zero; equal to twice the
    shoelace area of the same triangles."""
    rng = np.random.default_rng(5)
    P, Q, R = (rng.normal(size=(50, 2)) for _ in range(3))
    got = curves.orientation(P, Q, R)
    want = [2 * curves.signed_area(np.array([p, q, r])) for p, q, r in zip(P, Q, R)]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(curves.orientation(P, R, Q), -got)
    assert curves.orientation(np.array([[1.0, 1.0]]), np.array([[2.0, 3.0]]),
                              np.array([[3.0, 5.0]]))[0] == 0.0


@given(n=st.integers(0, 12), width=st.sampled_from([None, 1, 2, 3]),
       shift=st.integers(-30, 30))
def test_roll_rows_is_np_roll_on_the_first_axis(n, width, shift):
    """``roll_rows`` gives ``np.roll(a, shift, axis=0)`` exactly, a new array each time,
    for 1-D and 2-D arrays, empty ones and shifts of any size and sign."""
    from slicerecon.contours.curves import roll_rows

    shape = (n,) if width is None else (n, width)
    a = np.arange(int(np.prod(shape)), dtype=float).reshape(shape) * 0.5 - 3.0
    got = roll_rows(a, shift)
    np.testing.assert_array_equal(got, np.roll(a, shift, axis=0))
    assert got.dtype == a.dtype and got.shape == a.shape and not np.shares_memory(got, a)
