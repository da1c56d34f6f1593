"""The leave-k-out benchmark's scoring: the scanline fill, Dice, the thinned stack, the
verdicts, and an end-to-end run on a synthetic cylinder."""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import bench_leaveout as bl

from slicerecon.io.labelmap import Volume
from slicerecon.measure.angles import plane_section
from slicerecon.reconstruct import reconstruct


def loop_segments(*loops) -> np.ndarray:
    """``(m, 2, 2)`` segments of closed loops ``(n, 2)`` (the last point joins the first)."""
    segs = [np.stack([loop, np.roll(loop, -1, axis=0)], axis=1) for loop in map(np.asarray, loops)]
    return np.concatenate(segs).astype(float)


def box(x0, y0, x1, y1) -> np.ndarray:
    """Counter-clockwise rectangle."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


GRID = bl.Grid(x0=0.0, y0=0.0, dx=1.0, dy=1.0, ny=12, nx=14)


# ---------------------------------------------------------------- the scanline fill


@pytest.mark.parametrize("grid", [GRID, bl.Grid(x0=-3.0, y0=2.0, dx=0.5, dy=0.8, ny=12, nx=14)])
def test_square_with_sides_at_half_pixels_fills_its_pixels(grid):
    """Sides half a pixel beyond pixel centres 2..5 (x) and 3..7 (y): exactly those 4 x 5."""
    x = grid.x0 + grid.dx * np.array([1.5, 5.5])
    y = grid.y0 + grid.dy * np.array([2.5, 7.5])
    got = bl.scanline_fill(loop_segments(box(x[0], y[0], x[1], y[1])), grid)
    want = np.zeros((grid.ny, grid.nx), bool)
    want[3:8, 2:6] = True
    assert np.array_equal(got, want)


def test_fill_ignores_segment_order_and_direction():
    segs = loop_segments(box(1.5, 2.5, 5.5, 7.5), box(7.2, 1.1, 12.6, 9.9))
    rng = np.random.default_rng(0)
    shuffled = segs[rng.permutation(len(segs))]
    flip = rng.random(len(segs)) < 0.5
    shuffled[flip] = shuffled[flip, ::-1]
    assert np.array_equal(bl.scanline_fill(segs, GRID), bl.scanline_fill(shuffled, GRID))
    assert np.count_nonzero(bl.scanline_fill(segs, GRID)) == 20 + 5 * 8  # cols 8..12, rows 2..9


def test_circle_matches_the_pixel_centre_distance_test():
    """A 2048-gon inscribed in a circle: no pixel centre lies in the sliver between them,
    so the fill equals ``|c - centre| < r`` exactly."""
    n, r, c = 2048, 4.3, np.array([6.8, 5.6])
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    poly = c + r * np.column_stack([np.cos(t), np.sin(t)])
    xx, yy = np.meshgrid(GRID.x0 + np.arange(GRID.nx), GRID.y0 + np.arange(GRID.ny))
    d = np.hypot(xx - c[0], yy - c[1])
    assert not np.any((d > r * np.cos(np.pi / n) - 1e-9) & (d < r + 1e-9))
    got = bl.scanline_fill(loop_segments(poly), GRID)
    assert np.array_equal(got, d < r)


@pytest.mark.parametrize("hole_cw", [True, False])
def test_polygon_with_a_hole(hole_cw):
    """Outer square over centres 1..8 (64 pixels) less a hole over centres 3..5 (9): 55,
    whichever way the hole runs (the even-odd rule)."""
    hole = box(2.5, 2.5, 5.5, 5.5)
    got = bl.scanline_fill(loop_segments(box(0.5, 0.5, 8.5, 8.5), hole[::-1] if hole_cw else hole), GRID)
    assert np.count_nonzero(got) == 64 - 9
    assert not got[3:6, 3:6].any() and got[1:9, 1:3].all()


def test_edges_through_pixel_centres_are_half_open():
    """Two squares sharing an edge through a column of pixel centres tile exactly: every
    centre on the shared edge goes to one of them, none to both."""
    a, b, both = box(1.0, 2.0, 5.0, 7.0), box(5.0, 2.0, 9.0, 7.0), box(1.0, 2.0, 9.0, 7.0)
    fa, fb = bl.scanline_fill(loop_segments(a), GRID), bl.scanline_fill(loop_segments(b), GRID)
    assert not (fa & fb).any()
    assert np.array_equal(fa | fb, bl.scanline_fill(loop_segments(both), GRID))
    assert np.count_nonzero(fa) == 4 * 5  # half-open: 4 of the 5 columns 1..5, 5 of the 6 rows


def test_no_segments_fill_nothing():
    assert not bl.scanline_fill(np.zeros((0, 2, 2)), GRID).any()


# ---------------------------------------------------------------- Dice


def test_dice():
    a = np.zeros((6, 6), bool)
    a[1:4, 1:4] = True
    b = np.roll(a, 3, axis=1)
    assert bl.dice(np.count_nonzero(a & a), 9, 9) == 1.0
    assert bl.dice(np.count_nonzero(a & b), 9, 9) == 0.0
    assert bl.dice(0, 0, 0) == 1.0  # both empty: identical
    assert bl.dice(np.count_nonzero(a & np.roll(a, 1, axis=1)), 9, 9) == pytest.approx(6 / 9)


# ---------------------------------------------------------------- the thinned stack


def test_kept_and_held_out_slices():
    assert bl.kept_slices(11, 3).tolist() == [0, 3, 6, 9]
    assert bl.held_out_slices(11, 3).tolist() == [1, 2, 4, 5, 7, 8]  # 10 is beyond slice 9
    assert bl.held_out_slices(10, 2).tolist() == [1, 3, 5, 7]
    inside = bl.interior(np.array([1, 2, 4, 5, 7, 8, 10]), np.arange(2, 11), 3)
    assert inside.tolist() == [False, False, True, True, True, True, False]  # kept 3, 6, 9


def test_reduced_volume_keeps_the_physical_planes():
    """Kept slice m of the thinned stack sits where slice m k of the full one does, in
    the frame and in physical mm, under a direction with a flip and a rotation."""
    rng = np.random.default_rng(1)
    lab = (rng.random((10, 5, 6)) < 0.5).astype(np.uint8)
    lab[0, 0, 0] = 1
    direction = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    full = Volume.from_array(lab, spacing=(1.5, 0.8, 0.7), origin=(3.0, -2.0, 10.0), direction=direction)
    k = 3
    red = bl.reduce_volume(full, k)
    assert np.array_equal(red.labels, lab[::k])
    assert red.spacing == (4.5, 0.8, 0.7)
    m = np.arange(red.shape[0])
    assert np.allclose(bl.slice_z(red, m), bl.slice_z(full, m * k))

    def physical(vol, kji):  # origin + D (i dx, j dy, k dz)
        kji = np.asarray(kji, float)
        return vol.to_physical(vol.frame_origin + kji[:, ::-1] * np.array(vol.spacing)[::-1])

    idx = np.array([[mm, j, i] for mm in m for j in (0, 4) for i in (0, 5)])
    assert np.allclose(physical(red, idx), physical(full, idx * [k, 1, 1]))
    assert np.allclose(physical(full, [[0, 0, 0]]), full.origin)


def test_window_covers_the_label_and_the_mesh():
    """The scoring window holds every pixel of the label on any slice and every pixel
    under the mesh, with one pixel to spare, clipped to the grid."""
    lab = np.zeros((3, 20, 20), np.uint8)
    lab[1, 3:6, 4:7] = 1
    vol = Volume.from_array(lab, spacing=(2.0, 0.5, 0.25), origin=(10.0, -5.0, 0.0))
    pix = np.array([[10.2, 1.5], [12.7, 4.0], [25.0, 2.0]])  # (col, row), the last off the grid
    V = np.column_stack([10.0 + 0.25 * pix[:, 0], -5.0 + 0.5 * pix[:, 1], np.zeros(3)])
    assert bl.label_window(vol, 1, V) == (slice(0, 7), slice(3, 20))
    assert bl.label_window(vol, 1, V[:0]) == (slice(2, 7), slice(3, 8))


def test_sectioner_cuts_as_plane_section_does():
    """The face prefilter by z range changes nothing: the same segments as cutting every face."""
    lab = np.zeros((6, 12, 12), np.uint8)
    lab[1:5, 3:9, 2:10] = 1
    vol = Volume.from_array(lab, spacing=(2.0, 1.0, 1.0))
    mesh = reconstruct(vol, label=1, method="mc")
    V, F = vol.to_frame(mesh.vertices), mesh.faces
    cut = bl.Sectioner(V, F, GRID)
    for z in (2.0, 3.0, 4.5, 8.0, 9.0):
        a, b = cut.segments(z), plane_section(V, F, z)
        key = (lambda s: np.sort(np.round(s.reshape(len(s), -1), 9), axis=0))
        assert len(a) == len(b) and np.array_equal(key(a), key(b))


# ---------------------------------------------------------------- the verdicts


def test_winners_tie_at_four_decimals_and_errors_count_zero():
    row = {"circular": 0.91241, "mc": 0.91244, "sbi": 0.91234, "li": None}
    assert bl.winners(row) == ["circular", "mc"]
    assert bl.winners({"li": None}) == []
    labels = {1: {"circular": 0.8, "mc": None}, 2: {"circular": 0.6, "mc": 0.9}}
    means = bl.mean_dice(labels, ["circular", "mc"])
    assert means == pytest.approx({"circular": 0.7, "mc": 0.45})
    assert bl.rank_of(means, "circular") == 1 and bl.rank_of(means, "mc") == 2
    assert bl.win_counts({("s", 2): labels}, ["circular", "mc"]) == {"circular": 1, "mc": 1}


def test_targets_a_and_b():
    table = {("frog", 2): {lab: {"circular": 0.9, "mc": 0.8} for lab in (1, 2, 3)},
             ("sts001", 2): {1: {"circular": 0.7, "mc": 0.8}}}
    a, b = bl.target_a(table), bl.target_b(table, ["circular", "mc"])
    assert (a["won"], a["cases"], a["ok"]) == (3, 4, False) and a["lost"] == ["sts001 k2 1"]
    assert b["ok"] is True and [(r["stack"], r["best_other"]) for r in b["rows"]] == [("frog", "mc")]


# ---------------------------------------------------------------- end to end


def cylinder_stack(dz: float = 2.0) -> Volume:
    """Slices 2..18 of 21 hold a disc of radius 7 px (1 mm pixels)."""
    yy, xx = np.mgrid[:24, :24]
    disc = np.hypot(xx - 11.6, yy - 11.3) < 7.0
    lab = np.zeros((21, 24, 24), np.uint8)
    lab[2:19] = disc
    return Volume.from_array(lab, spacing=(dz, 1.0, 1.0), origin=(-4.0, 3.0, 7.0))


def leave_two_out(method: str) -> dict:
    full, k = cylinder_stack(), 2
    vol = bl.reduce_volume(full, k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = reconstruct(vol, label=1, method=method)
    return bl.score_mesh(vol.to_frame(mesh.vertices), mesh.faces, full, 1, k)


def test_cylinder_marching_cubes_gives_the_slices_back():
    """Leave-2-out on a cylinder whose first and last slices are kept (2 and 18 of 21):
    marching cubes is a prism whose sections are the slices' own masks, and its flat caps
    lie in the planes of the left-out slices 1 and 19, where each counts one half."""
    s, disc = leave_two_out("mc"), np.count_nonzero(cylinder_stack().labels[2])
    assert s["interior_dice"] == pytest.approx(1.0, abs=1e-12)
    assert s["kept_dice"] == pytest.approx(1.0, abs=1e-12)
    assert s["heldout_true_px"] == 8 * disc  # slices 3, 5, ..., 17
    assert s["kept_true_px"] == 9 * disc  # slices 2, 4, ..., 18
    assert s["heldout_extra_px"] == pytest.approx(disc)  # half a disc on each of 1 and 19
    assert s["heldout_dice"] == pytest.approx(2 * 8 * disc / (17 * disc), abs=1e-12)


def test_cylinder_circular_loft():
    """The circular loft through the same slices' (smoothed) contours gives them back
    inside (1.0 here, to a 1e-3 tolerance: smoothing may move a contour across a pixel
    centre); its caps dome past the end slices, into the left-out slices 1 and 19 by
    about a quarter disc in all (0.968 here)."""
    s, disc = leave_two_out("circular"), np.count_nonzero(cylinder_stack().labels[2])
    assert s["interior_dice"] >= 0.999 and s["kept_dice"] >= 0.999
    assert 0.95 <= s["heldout_dice"] < 1.0 and 0 < s["heldout_extra_px"] < disc
