"""Awkward stacks through the default loft: a valid closed surface or a clear error."""

import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from slicerecon.mesh.checks import check_mesh
from slicerecon.reconstruct import LoftFallbackWarning, reconstruct
from slicerecon.io.volume import Volume


def disk(shape, cx, cy, r):
    yy, xx = np.mgrid[:shape[0], :shape[1]]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def cases():
    out = {}
    one = np.zeros((1, 30, 30), np.uint8)
    one[0] = disk((30, 30), 15, 15, 9)
    out["one slice"] = one
    single = np.zeros((5, 30, 30), np.uint8)
    single[2] = disk((30, 30), 14, 16, 8)
    out["label on a single slice"] = single
    border = np.zeros((4, 20, 20), np.uint8)
    border[:, :, :12] = 1  # touches three faces of the grid on every slice
    out["touching the border"] = border
    rng = np.random.default_rng(7)
    speck = np.zeros((4, 20, 20), np.uint8)
    speck[1, 5, 5] = speck[2, 12, 7] = 1
    out["one-pixel specks"] = speck
    noisy = (rng.random((5, 24, 24)) < 0.5).astype(np.uint8)
    out["random noise"] = noisy
    check = np.indices((4, 16, 16)).sum(axis=0) % 2
    out["checkerboard"] = check.astype(np.uint8)
    return out


@pytest.mark.parametrize("name", list(cases()))
def test_awkward_stacks_give_closed_surfaces(name):
    labels = cases()[name]
    vol = Volume.from_array(labels, spacing=(3.0, 1.0, 1.0), path=f"{name}.npy")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = reconstruct(vol, label=1, method="circular")
    c = check_mesh(mesh.vertices, mesh.faces)
    assert c.ok, (name, c.problems())
    # a fallback, where it happens, is said in one warning naming the file and the label
    for w in caught:
        if issubclass(w.category, LoftFallbackWarning):
            assert str(w.message).startswith(f"{name}.npy: label 1: ")
            assert "\n" not in str(w.message)


def component_volumes(V, F):
    """The volume (mm^3) of each connected component of a closed mesh."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    _, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])),
                                             shape=(len(V), len(V))), directed=False)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return np.bincount(lab[F[:, 0]], weights=np.einsum("ij,ij->i", a, np.cross(b, c)) / 6)[
        np.unique(lab[F[:, 0]])]


def test_specks_only_are_lofted_each_a_body():
    """A label of nothing but one-pixel specks (which the speck rule drops beside larger
    loops) is lofted on its specks' marching-squares loops: two lenses, each a body of
    between BODY_FACTOR_MIN and 1 times its voxel (it fell back to sbi, 1e-4 of them)."""
    labels = cases()["one-pixel specks"]
    vol = Volume.from_array(labels, spacing=(3.0, 1.0, 1.0), path="specks.npy")
    with warnings.catch_warnings():
        warnings.simplefilter("error", LoftFallbackWarning)
        mesh = reconstruct(vol, label=1, method="circular")
    assert mesh.info["method"] == "circular"
    vols = component_volumes(mesh.vertices, mesh.faces)
    assert len(vols) == 2
    assert np.all((0.25 * 3.0 < vols) & (vols < 1.0 * 3.0)), vols


@pytest.mark.parametrize("frames", [3, 10, 11, 37])
def test_shape_based_slab_has_no_zero_area_faces(frames):
    """Levels 1 - 1/nf and (nf - 1)/nf differ by one ulp for some nf; kept both, they gave
    coincident vertices and zero-area faces (found on the STS_001 RTSTRUCT)."""
    from slicerecon.surface.loft.shape_based import _shape_based_slab
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.mesh.geometry import face_areas

    t = 2 * np.pi * np.arange(80) / 80
    lo = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    up = np.column_stack([3 + 8 * np.cos(t), 8 * np.sin(t)])
    b = MeshBuilder()
    ids_lo = b.add(np.column_stack([lo, np.zeros(80)]))
    ids_up = b.add(np.column_stack([up, np.full(80, 4.0)]))
    _shape_based_slab(b, [lo], [ids_lo], [up], [ids_up], 0.0, 4.0, is_hole=False, h=0.8,
                      frames=frames)
    V, F = b.result()
    from slicerecon.tolerances import DEGENERATE_AREA_REL

    edge = np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean()
    assert face_areas(V, F).min() > DEGENERATE_AREA_REL * edge ** 2  # check_mesh's own rule
    e = np.sort(np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, c = np.unique(e, axis=0, return_counts=True)
    assert (c == 1).sum() == 160 and c.max() == 2  # an open tube between the two contours


@pytest.mark.parametrize("piece", ["shape-based", "eroded cap"])
def test_repair_meshes_on_the_grid_after_the_one_that_worked(monkeypatch, piece):
    """A level-set piece re-made on a finer grid (``skip``) passes over the grids that
    meshed it and is made on the next rung: one step finer, not the finest (half the grid
    that worked here, where the old repair jumped to the quarter grid, 16 times the faces).
    What the passed-over grids made is rolled back: the builder holds exactly the piece
    of the rung taken, as made on that grid directly."""
    from slicerecon.surface.loft import caps, shape_based
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.ladder import _grid_ladder

    t = 2 * np.pi * np.arange(80) / 80
    circle = np.column_stack([np.cos(t), np.sin(t)])
    lo = [14 * circle]
    up = [4 * circle + [-4.25, 0.0], 4 * circle + [4.25, 0.0]]  # 0.5 mm apart
    # the grid maker, patched in the module where the piece's maker looks it up
    maker = shape_based if piece == "shape-based" else caps
    on_grid = (shape_based._shape_based_slab_on_grid if piece == "shape-based"
               else caps._eroded_cap_on_grid)
    name = on_grid.__name__
    made = []

    def recording(builder, *args, **kw):
        mark = builder.mark()
        ok = on_grid(builder, *args, **kw)
        if ok:
            made.append((kw["h"], builder.since(mark)))
        return ok

    monkeypatch.setattr(maker, name, recording)

    def build(skip):
        made.clear()
        b = MeshBuilder()
        ids_lo = [b.add(np.column_stack([lp, np.zeros(len(lp))])) for lp in lo]
        ids_up = [b.add(np.column_stack([lp, np.full(len(lp), 4.0)])) for lp in up]
        mark = b.mark()
        if piece == "shape-based":
            shape_based._shape_based_slab(b, lo, ids_lo, up, ids_up, 0.0, 4.0, is_hole=False,
                                          h=1.0, frames=3, skip=skip)
        else:
            caps._eroded_cap(b, up, ids_up, 4.0, top=True, height=2.0, h=1.0, frames=3,
                             skip=skip)
        return b.since(mark)

    ladder = _grid_ladder(lo + up if piece == "shape-based" else up, 1.0)
    assert ladder == [1.0, 0.5, 0.25]  # the stack's grid, half of it, the gap's
    first = build(0)
    assert len(made) == 1 and made[0][0] in ladder[:2]
    i = ladder.index(made[0][0])
    assert all(np.array_equal(x, y) for x, y in zip(first, made[0][1]))
    again = build(1)
    assert [g for g, _ in made] == ladder[i:i + 2]  # the next rung: half the grid used
    assert all(np.array_equal(x, y) for x, y in zip(again, made[1][1]))
    assert len(again[1]) > 2 * len(first[1])


def test_rings_match_their_loops_by_the_polyline_not_its_vertices():
    """A ring that runs along its loop matches it on a fine grid even where the loop's
    vertices are two pixels apart; a ring off its loop by more than the tolerance does not,
    nor do rings and loops of different counts."""
    from slicerecon.surface.loft.rings import _match_rings

    t = 2 * np.pi * np.arange(63) / 63
    loop = 20.0 * np.column_stack([np.cos(t), np.sin(t)])  # vertices 2.0 mm apart
    mid = 0.5 * (loop + np.roll(loop, -1, axis=0))         # on the polyline, 1 mm off a vertex
    other = loop + [60.0, 0.0]
    V = np.column_stack([np.vstack([np.roll(mid, 5, axis=0), other[::-1] * 1.0]), np.zeros(126)])
    rings = [np.arange(63), np.arange(63, 126)]
    # grid 0.25 mm: tolerance 0.5 mm; the ring's vertices lie 1.0 mm from the loop's
    np.testing.assert_array_equal(_match_rings(V, rings, [other, loop], tol=0.5), [1, 0])
    off = V.copy()
    off[:63, :2] *= 1.04  # 0.8 mm outside the loop
    assert _match_rings(off, rings, [other, loop], tol=0.5) is None
    assert _match_rings(V, rings[:1], [other, loop], tol=0.5) is None
    # many rings of different sizes against many loops, in shuffled order: each finds its own
    rng = np.random.default_rng(4)
    loops = [loop * (0.2 + 0.1 * k) + [50.0 * k, 0.0] for k in range(7)]
    order = rng.permutation(7)
    rings, pts, start = [], [], 0
    for k in order:
        ring = np.repeat(loops[k], 1 + k % 3, axis=0) + rng.normal(0.0, 0.05, (63 * (1 + k % 3), 2))
        rings.append(np.arange(start, start + len(ring)))
        pts.append(ring)
        start += len(ring)
    V = np.column_stack([np.vstack(pts), np.zeros(start)])
    np.testing.assert_array_equal(_match_rings(V, rings, loops, tol=0.5), order)


def test_grid_ladder_orders_and_fine_grids_option():
    """The level-set grids: the stack's grid, then halving down to the fine grid the
    loops' gap asks for; first the piece's own sample spacing (the finest of its loops',
    up to twice the stack's grid) where that is coarser; one more, twice as fine, for a
    repair; the finest first on request; a branching shape lofts validly either way."""
    from pathlib import Path

    from slicerecon.contours.slices import stack_contours
    from slicerecon.surface.loft import loft_stack
    from slicerecon.surface.loft.ladder import _grid_ladder
    from slicerecon.io.volume import read_volume

    t = 2 * np.pi * np.arange(60) / 60
    circle = np.column_stack([np.cos(t), np.sin(t)])
    a = circle * 10.0  # samples 20 sin(pi / 60) = 1.047 mm apart
    b = a + [20.3, 0.0]  # 0.3 mm apart: the gap asks for a finer grid
    chord = 20 * np.sin(np.pi / 60)
    coarse = _grid_ladder([a, b], 1.0)
    assert coarse[0] == pytest.approx(chord) and coarse[1:] == [1.0, 0.5, 0.25]
    assert _grid_ladder([a, b], 0.5)[:2] == [1.0, 0.5]   # at most twice the stack's grid
    assert _grid_ladder([a, b], 2.0)[0] == 2.0           # never finer than it
    # a piece with a small loop, sampled finer, starts on the stack's grid
    assert _grid_ladder([a, circle * 3.0 + [0.0, 30.0]], 1.0)[0] == 1.0
    # a halving rung only where it is at least 1.5 times the fine grid
    assert _grid_ladder([a, a + [20.8, 0.0]], 1.0)[1:] == pytest.approx([1.0, 0.4, 0.25])
    # a repair's ladder ends with a grid twice as fine (the piece passes over the grids
    # that meshed it: test_repair_meshes_on_the_grid_after_the_one_that_worked)
    assert _grid_ladder([a, b], 1.0, skip=1) == coarse + [0.125]
    assert _grid_ladder([a, b], 1.0, fine_first=True) == [0.25, 1.0]
    vol = read_volume(Path(__file__).resolve().parents[1] / "data_synthetic" / "y_tube_dz4.tif")
    for flag in (False, True):
        V, F, summary = loft_stack(stack_contours(vol, 1), fine_grids=flag)
        assert summary.treatments.get("shape-based", 0) >= 1
        assert check_mesh(V, F).ok, check_mesh(V, F).problems()


# ---------------------------------------------------------------- check and repair

def test_escalation_ladder_of_each_piece():
    from slicerecon.surface.loft.repair import _escalate, _Overrides

    ov = _Overrides()
    slab, group, cap, gap = ("slab", 3, 0, 1), ("group", 4, (0,), (0, 1)), ("cap", 6, 2, True), ("gap", 1)
    assert _escalate([slab, group, cap, gap], ov, cap="smooth", n_slices=8)
    assert ov.shape == {(3, 0, 1)}                       # a slab goes shape-based
    assert ov.near == {group, gap} and not ov.skip       # shape-based: rings near the contours
    assert ov.cap == {cap: "eroded"}                     # a smooth cap is eroded
    assert _escalate([group, cap], ov, cap="smooth", n_slices=8)
    assert ov.skip == {group: 1, cap: 1}                 # then a finer grid, the cap's too
    assert _escalate([group], ov, cap="smooth", n_slices=8)
    assert ov.gap == {4}                                 # the group's gap is lofted whole
    assert _escalate([cap], ov, cap="smooth", n_slices=8) and ov.cap[cap] == "flat"
    assert _escalate([cap], ov, cap="smooth", n_slices=8) and ov.gap == {4, 6}  # top cap
    assert _escalate([("gap", 4)], ov, cap="smooth", n_slices=8)   # a whole gap: near rings
    assert _escalate([("gap", 4)], ov, cap="smooth", n_slices=8)   # and a finer grid once
    assert ov.skip[("gap", 4)] == 1 and ("gap", 4) in ov.near
    assert not _escalate([("gap", 4)], ov, cap="smooth", n_slices=8)  # nothing left
    assert _escalate([gap], ov, cap="smooth", n_slices=8) and gap in ov.near
    # nothing left to change: the caller stops
    assert not _escalate([gap, ("gap", 4), slab], ov, cap="smooth", n_slices=8)
    # a bottom cap of the first slice has no gap below to hand over to
    ov2 = _Overrides(cap={("cap", 0, 0, False): "flat"})
    assert not _escalate([("cap", 0, 0, False)], ov2, cap="smooth", n_slices=8)


def _frog_crop(real_data, out, label, k0, k1):
    """Slices ``k0:k1`` (counted from one slice below the label's first) of one frog label,
    cut to the label's extent, read in a fresh process as the other frog tests do."""
    import subprocess
    import sys

    code = f"""
import numpy as np
from scipy import ndimage
from slicerecon.io.volume import read_volume
vol = read_volume({str(real_data / "frogtissue" / "frogtissue.mhd")!r})
box = ndimage.find_objects((vol.labels == {label}).astype(np.uint8))[0]
m = vol.labels[box[0].start - 1 + {k0}: box[0].start - 1 + {k1}] == {label}
zz, yy, xx = np.nonzero(m)
m = m[:, yy.min() - 1: yy.max() + 2, xx.min() - 1: xx.max() + 2]
np.save({str(out)!r}, m.astype(np.uint8))
print(tuple(vol.spacing))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    spacing = tuple(float(v) for v in r.stdout.strip().strip("()").split(","))
    return Volume.from_array(np.load(out), spacing=spacing)


@pytest.fixture(scope="module")
def frog_liver_crop(real_data, tmp_path_factory):
    """Four slices of the frog's liver (label 10) where a small island comes and goes inside
    a hole: the slabs that meet there cross and misorient each other."""
    return _frog_crop(real_data, tmp_path_factory.mktemp("liver") / "crop.npy", 10, 59, 63)


@pytest.mark.realdata
def test_shape_based_rings_zip_to_their_own_contours(real_data, tmp_path):
    """Two slices of the frog's duodenum (label 3), 2 loops below and 3 above: at the
    first level a ring of one branch lay nearest (in the assignment) to another branch's
    contour, and the zipper strip fanned across the region through the rest of the slab.
    Rings are now matched only within two grid spacings of their contour."""
    from slicerecon.contours.slices import stack_contours
    from slicerecon.surface.loft.sampling import _sample_spacing
    from slicerecon.surface.loft.shape_based import _shape_based_slab
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.mesh.checks import self_intersecting_faces

    stack = stack_contours(_frog_crop(real_data, tmp_path / "d.npy", 3, 14, 16), 1)
    assert [len(stack[k]) for k in range(len(stack))] == [2, 3]
    b = MeshBuilder()
    ids = [[b.add(np.column_stack([c.points, np.full(len(c.points), stack.z[k])]))
            for c in stack[k]] for k in range(2)]
    h = _sample_spacing(stack)
    _shape_based_slab(b, [c.points for c in stack[0]], ids[0], [c.points for c in stack[1]],
                      ids[1], stack.z[0], stack.z[1], is_hole=False, h=h,
                      frames=max(2, int(round(2 * stack.spacing[0] / h))))
    V, F = b.result()
    assert self_intersecting_faces(V, F).size == 0
    # no face spans more than a few grid spacings: nothing zipped across the region
    span = np.linalg.norm(V[F] - V[F].mean(axis=1, keepdims=True), axis=2).max()
    assert span <= 3.0 * h, span


@pytest.mark.realdata
def test_repair_remakes_the_pieces_that_fail(frog_liver_crop):
    from slicerecon.contours.slices import stack_contours
    from slicerecon.surface.loft import loft_stack
    from slicerecon.mesh.checks import points_on_mesh

    stack = stack_contours(frog_liver_crop, 1)
    V, F, raw = loft_stack(stack, repair=False)
    before = check_mesh(V, F)
    assert not before.ok and before.n_misoriented_edges > 0, before.problems()
    assert raw.problems is None and raw.repairs == {}
    V, F, summary = loft_stack(stack)
    after = check_mesh(V, F)
    assert after.ok, after.problems()
    assert summary.problems == []
    assert summary.repairs.get("slice gap lofted whole, shape-based", 0) >= 1
    assert "repaired:" in summary.line()
    pts = np.vstack([np.column_stack([c.points, np.full(len(c.points), stack.z[k])])
                     for k in range(len(stack)) for c in stack[k]])
    assert points_on_mesh(pts, V, F).max() <= 1e-9


@pytest.mark.realdata
def test_repair_rounds_are_bounded(frog_liver_crop):
    from slicerecon.contours.slices import stack_contours
    from slicerecon.surface.loft import loft_stack

    stack = stack_contours(frog_liver_crop, 1)
    V, F, summary = loft_stack(stack, max_rounds=1)  # one check, no second chance
    assert summary.problems == check_mesh(V, F).problems() != []
    assert summary.repairs == {}


def _notched_stack():
    from slicerecon.contours.slices import Contour, StackContours
    from slicerecon.contours.curves import signed_area

    t = 2 * np.pi * np.arange(126) / 126
    P = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    u = 2 * np.pi * np.arange(134) / 134
    r = 10.6 - 1.6 * np.exp(-(np.angle(np.exp(1j * (u - 1.0))) / 0.06) ** 2)
    Q = np.column_stack([r * np.cos(u), r * np.sin(u)])
    slices = [[Contour(c, 0, -1, signed_area(c))] for c in (P, Q, P)]
    return StackContours(1, np.array([0.0, 3.0, 6.0]), slices, (3.0, 0.5, 0.5))


def test_a_pair_failing_on_a_short_stretch_is_still_b_morphed():
    from slicerecon.surface.loft import loft_stack
    from slicerecon.mesh.checks import points_on_mesh

    stack = _notched_stack()
    V, F, summary = loft_stack(stack, cap="flat")
    assert summary.treatments == {"b-morph re-laced locally": 2, "flat cap": 2}
    assert len(summary.incompatible) == 2 and summary.problems == []
    c = check_mesh(V, F)
    assert c.ok, c.problems()
    pts = np.vstack([np.column_stack([s.points, np.full(len(s.points), stack.z[k])])
                     for k in range(3) for s in stack[k]])
    assert points_on_mesh(pts, V, F).max() <= 1e-9
    # without re-lacing the same pairs go shape-based
    V2, F2, s2 = loft_stack(stack, cap="flat", relace=False)
    assert s2.treatments == {"shape-based": 2, "flat cap": 2} and check_mesh(V2, F2).ok


def test_a_piece_that_cannot_be_meshed_takes_the_next_treatment():
    from slicerecon.surface.loft.repair import _escalate, _escalate_failed, _Overrides

    ov = _Overrides()
    group, cap = ("group", 2, (0,), (0, 1)), ("cap", 5, 0, True)
    assert _escalate_failed(group, ov, cap="smooth", n_slices=8) and ov.gap == {2}
    assert _escalate_failed(cap, ov, cap="smooth", n_slices=8) and ov.cap[cap] == "flat"
    assert not _escalate_failed(cap, ov, cap="smooth", n_slices=8)   # flat is the last
    # a whole gap that cannot be meshed is given up, and never handed out again
    assert _escalate_failed(("gap", 2), ov, cap="smooth", n_slices=8) and ov.gap == set()
    assert not _escalate_failed(group, ov, cap="smooth", n_slices=8)
    ov.near.add(group)
    assert _escalate([group], ov, cap="smooth", n_slices=8) and ov.skip == {group: 1}
    assert not _escalate([group], ov, cap="smooth", n_slices=8) and ov.gap == set()


@pytest.mark.realdata
def test_a_problem_that_is_not_repaired_is_still_reported(frog_liver_crop, monkeypatch):
    """A round that changes only other pieces must still see the problem it left alone
    (the later rounds test only what moved, plus what was bad before)."""
    from slicerecon.surface.loft import loft_stack, rounds
    from slicerecon.contours.slices import stack_contours

    calls = []

    def elsewhere(pieces, overrides, **kw):
        calls.append(pieces)
        if len(calls) == 1:  # move one piece that holds no problem, leave the bad ones be
            overrides.cap[("cap", 0, 0, False)] = "eroded"
            return True
        return False

    monkeypatch.setattr(rounds, "_escalate", elsewhere)
    stack = stack_contours(frog_liver_crop, 1)
    V, F, summary = loft_stack(stack)
    assert len(calls) == 2 and calls[1] == calls[0]
    assert summary.problems and summary.problems == check_mesh(V, F).problems()


def _star_maker(rng):
    """``star(cx, cy, r0, k)``: a random star-shaped loop of ``k`` vertices (CCW) about
    ``(cx, cy)``, radii between ``r0 / 2`` and ``r0``."""

    def star(cx, cy, r0, k):
        t = np.sort(rng.uniform(0, 2 * np.pi, k))
        r = r0 * rng.uniform(0.5, 1.0, k)
        return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])

    return star


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(3, 60), st.floats(0.1, 1.5))
def test_scanline_inside_test_agrees_with_matplotlib(seed, n, h):
    """Random star-shaped loops, one with a star-shaped hole and a separate island: the
    even-odd scanline test of the level-set pieces equals matplotlib's point-in-path test at
    every grid point not within 1e-9 of an edge."""
    from matplotlib.path import Path

    from slicerecon.contours.curves import closest_points
    from slicerecon.surface.loft.grid import _grid_around, _inside_even_odd

    rng = np.random.default_rng(seed)
    star = _star_maker(rng)
    loops = [star(0, 0, 10, n), star(0, 0, 3, max(3, n // 2))[::-1], star(25, 3, 4, n)]
    xs, ys, X, Y = _grid_around(loops, h)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    want = np.zeros(len(pts), bool)
    for lp in loops:
        want ^= Path(lp).contains_points(pts)
    got = _inside_even_odd(loops, xs, ys).ravel()
    d = np.min([closest_points(pts, lp, closed=True)[1] for lp in loops], axis=0)
    far = d > 1e-9
    np.testing.assert_array_equal(got[far], want[far])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(3, 40), st.floats(0.3, 1.5))
@example(0, 3, 1.0)  # a star's vertex on a grid node
def test_banded_distances_give_the_same_level_set_as_the_full_field(seed, n, h):
    """The shape-based slab computes its signed distances only on the band where the blend
    can change sign (grid._band): on random star-shaped loops (with a hole, an island, and a
    second slice that moved) marching cubes makes exactly the same mesh from the banded field
    as from the distances on the whole grid, at every level of the blend."""
    from skimage.measure import marching_cubes

    from slicerecon.surface.loft.grid import _band, _grid_around, _inside_even_odd, _sdf

    rng = np.random.default_rng(seed)
    star = _star_maker(rng)
    lo = [star(0, 0, 10, n), star(0, 0, 3, max(3, n // 2))[::-1], star(25, 3, 4, n)]
    up = [star(rng.uniform(-4, 4), rng.uniform(-4, 4), 9, n), star(22, 0, 5, n)]
    xs, ys, X, Y = _grid_around(lo + up, h)
    m0, m1 = _inside_even_odd(lo, xs, ys), _inside_even_odd(up, xs, ys)
    band = _band(m0, m1)
    assert not band.all()  # the test means something: part of the grid is left out
    full = [_sdf(lo, X, Y, h), _sdf(up, X, Y, h)]
    banded = [_sdf(lo, X, Y, h, inside=m0, where=band), _sdf(up, X, Y, h, inside=m1, where=band)]
    for f, g in zip(full, banded):
        np.testing.assert_array_equal(f[band], g[band])
        on = f != 0  # a grid point exactly on a loop is 0 in the full field, either side here
        np.testing.assert_array_equal(np.sign(f[on]), np.sign(g[on]))
    u = np.array([0.05, 0.3, 0.5, 0.7, 0.95])
    meshes = []
    for f0, f1 in (full, banded):
        field = (1 - u)[:, None, None] * f0[None] + u[:, None, None] * f1[None]
        verts, faces, _, _ = marching_cubes(field, level=0.0, spacing=(1.0, h, h),
                                            allow_degenerate=False)
        meshes.append((verts, faces))
    np.testing.assert_array_equal(meshes[0][0], meshes[1][0])
    np.testing.assert_array_equal(meshes[0][1], meshes[1][1])


def test_a_curved_b_morph_slab_is_made_straight_before_it_goes_shape_based():
    from slicerecon.surface.loft.repair import _escalate, _Overrides

    slab = ("slab", 3, 0, 1)
    ov = _Overrides()
    assert _escalate([slab], ov, cap="smooth", n_slices=8, curved=True)
    assert ov.straight == {(3, 0, 1)} and ov.shape == set()
    assert _escalate([slab], ov, cap="smooth", n_slices=8, curved=True) and ov.shape == {(3, 0, 1)}
    # a slab already straight (the linear b-morph) or a baseline's goes shape-based at once
    ov2 = _Overrides()
    assert _escalate([slab], ov2, cap="smooth", n_slices=8, curved=False) and ov2.shape == {(3, 0, 1)}


def test_a_shape_based_group_moves_its_rings_near_the_contours_before_its_gap_goes_whole():
    from slicerecon.surface.loft.repair import _escalate, _Overrides

    group = ("group", 20, (1,), (1,))
    ov = _Overrides()
    # near rings first (the same grid), then the finer grid (up to 16 times the faces)
    assert _escalate([group], ov, cap="smooth", n_slices=40)
    assert ov.near == {group} and not ov.skip and ov.gap == set()
    assert _escalate([group], ov, cap="smooth", n_slices=40)
    assert ov.skip == {group: 1} and ov.gap == set()
    assert _escalate([group], ov, cap="smooth", n_slices=40) and ov.gap == {20}
    # the whole gap: near rings, then a finer grid, then nothing left
    gap = ("gap", 20)
    assert _escalate([gap], ov, cap="smooth", n_slices=40) and gap in ov.near
    assert gap not in ov.skip
    assert _escalate([gap], ov, cap="smooth", n_slices=40) and ov.skip[gap] == 1
    assert not _escalate([gap], ov, cap="smooth", n_slices=40)


def test_near_rings_take_the_shape_a_twentieth_of_a_step_in_but_stand_half_a_step_up():
    """With ``near`` the level-set piece's first and last levels have the shapes of the
    blend at 5 % of a step from the slices (one step without), so its rings run along the
    contours, about ten times closer to them in the plane (within the field's nudge off
    zero, ``_LEVEL_SET_PUSH`` of a grid step); but they stand half a step off the slices
    (a whole step without), so the strips that join them to the contours are not slivers:
    at 5 % of a step every strip had faces of nearly 180 degrees."""
    from slicerecon.contours.curves import closest_points
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.shape_based import _shape_based_slab

    lo, up = [_ellipse(0.0, 0.0, 6.0, 3.0)], [_ellipse(2.0, 0.0, 4.0, 4.0)]
    out = {}
    for near in (False, True):
        b = MeshBuilder()
        ids_lo = b.add(np.column_stack([lo[0], np.zeros(80)]))
        ids_up = b.add(np.column_stack([up[0], np.full(80, 3.0)]))
        nf = _shape_based_slab(b, lo, [ids_lo], up, [ids_up], 0.0, 3.0, is_hole=False, h=0.5,
                               frames=6, near=near)
        V, F = b.result()
        z = np.unique(np.round(V[:, 2], 9))
        ring_lo = V[np.isclose(V[:, 2], z[1]), :2]
        ring_up = V[np.isclose(V[:, 2], z[-2]), :2]
        strips = np.isin(F, np.arange(160)).any(axis=1)  # faces at a contour vertex
        out[near] = dict(gaps=(z[1] - z[0], z[-1] - z[-2]), step=3.0 / nf,
                         off=(closest_points(ring_lo, lo[0])[1].max(),
                              closest_points(ring_up, up[0])[1].max()),
                         worst=_face_angles(V, F[strips]).max())
    near, far = out[True], out[False]
    assert near["gaps"] == pytest.approx((0.5 * near["step"],) * 2)
    assert far["gaps"] == pytest.approx((far["step"],) * 2)
    assert far["off"][0] > 0.2 and far["off"][1] > 0.2
    from slicerecon.surface.loft.grid import _LEVEL_SET_PUSH

    assert max(near["off"]) <= 0.05 * max(far["off"]) + _LEVEL_SET_PUSH * 0.5
    assert near["off"][0] < 0.15 * far["off"][0] and near["off"][1] < 0.15 * far["off"][1]
    assert near["worst"] < 160.0 and far["worst"] < 160.0


def test_straightened_slabs_pass_on_the_talus(real_data):
    """The talus at 4 mm: re-laced slabs cross their own straight stretches (one, with the
    contours sampled at 1 to 2 pixels and each half slab following one contour's
    vertices; two with every pair in every row, four at one pixel); made straight they
    pass, and none of its slabs needs to go shape-based for it."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
    from bench_accuracy import load_case

    from slicerecon.contours.slices import stack_contours
    from slicerecon.surface.loft import loft_stack

    vol, _, _, _ = load_case("talus", 4.0)
    V, F, summary = loft_stack(stack_contours(vol, 1))
    assert summary.problems == [] and check_mesh(V, F).ok
    assert summary.repairs.get("b-morph slab made straight", 0) >= 1
    assert "slab to shape-based" not in summary.repairs


def test_shape_based_slab_on_a_grid_coarser_than_its_loops_falls_back_cleanly():
    """Loops smaller than every grid step of the ladder leave the blended field one sign
    everywhere; marching cubes raised ValueError there (a traceback out of the loft), and
    the piece must instead report that it cannot be meshed, for the repair to take over."""
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.errors import _FallbackError
    from slicerecon.surface.loft.shape_based import _shape_based_slab

    t = 2 * np.pi * np.arange(12) / 12
    lo = np.column_stack([0.3 * np.cos(t), 0.3 * np.sin(t)])
    up = lo + [0.2, 0.0]
    b = MeshBuilder()
    ids_lo = b.add(np.column_stack([lo, np.zeros(12)]))
    ids_up = b.add(np.column_stack([up, np.full(12, 4.0)]))
    with pytest.raises(_FallbackError, match="level set does not match"):
        _shape_based_slab(b, [lo], [ids_lo], [up], [ids_up], 0.0, 4.0, is_hole=False, h=5.0,
                          frames=3)


def _ellipse(cx, cy, a, b, th=0.0, *, n=80):
    """``n`` points of the ellipse of semi-axes ``a``, ``b`` turned by ``th`` radians about
    its centre ``(cx, cy)``, counter-clockwise."""
    t = 2 * np.pi * np.arange(n) / n
    x, y = a * np.cos(t), b * np.sin(t)
    return np.column_stack([cx + x * np.cos(th) - y * np.sin(th),
                            cy + x * np.sin(th) + y * np.cos(th)])


def _circle(r, n=200, *, ccw=True):
    t = 2 * np.pi * np.arange(n) / n
    pts = np.column_stack([r * np.cos(t), r * np.sin(t)])
    return pts if ccw else pts[::-1].copy()


def test_level_set_speeds_agree_with_the_b_morph_secants_on_concentric_circles():
    """A level-set piece between circles of radius 10 and 8, 4 mm apart, moves each contour
    vertex 2 mm along its normal: secant speed -0.5 (inward as z grows) at both contours,
    what the b-morph slab of the same pair gives; +0.5 for the same loops as holes (a hole
    that narrows as z grows is solid that grows)."""
    from slicerecon.morph.ballmap import ball_map
    from slicerecon.surface.loft.timing import outward_normals
    from slicerecon.surface.loft.bmorph_slab import _Slab
    from slicerecon.surface.loft.timing import _bmorph_speeds, _level_set_speeds
    from slicerecon.surface.loft.trajectories import _paths

    lo, up = _circle(10.0), _circle(8.0)
    sag = 10.0 * (1 - np.cos(np.pi / 200))  # the polygons' own error, mm
    ls_lo = _level_set_speeds(lo, [up], 4.0, others_above=True)
    ls_up = _level_set_speeds(up, [lo], 4.0, others_above=False)
    np.testing.assert_allclose(ls_lo, -0.5, atol=sag / 4.0)
    np.testing.assert_allclose(ls_up, -0.5, atol=sag / 4.0)
    bm = ball_map(lo, up)
    b_lo, b_up = _bmorph_speeds(_Slab(0, 0, 0, bm, _paths(bm, "circular")), 4.0,
                                outward_normals(lo), outward_normals(up))
    np.testing.assert_allclose(ls_lo, b_lo, atol=sag / 4.0)
    np.testing.assert_allclose(ls_up, b_up, atol=sag / 4.0)
    holes = [_circle(10.0, ccw=False), _circle(8.0, ccw=False)]
    np.testing.assert_allclose(_level_set_speeds(holes[0], [holes[1]], 4.0, others_above=True,
                                                 solid=False), 0.5, atol=sag / 4.0)


def test_level_set_speeds_are_clipped_to_two_slice_spacings():
    """Circles of radius 3 and 15, 4 mm apart: the far contour is 12 mm away, clipped to
    two slice spacings (shape_based.LEVEL_SET_CLIP), so the level set leaves each contour at
    8 / 4 = 2 mm per mm (out of the small circle as z grows, into the large one as z falls),
    not 3."""
    from slicerecon.surface.loft.shape_based import LEVEL_SET_CLIP
    from slicerecon.surface.loft.timing import _level_set_speeds

    assert LEVEL_SET_CLIP == 2.0
    lo, up = _circle(3.0), _circle(15.0)
    np.testing.assert_allclose(_level_set_speeds(lo, [up], 4.0, others_above=True), 2.0)
    np.testing.assert_allclose(_level_set_speeds(up, [lo], 4.0, others_above=False), 2.0)
    # nearer than that: the distance itself (radius 10 to 8: -0.5, as before)
    np.testing.assert_allclose(_level_set_speeds(_circle(10.0), [_circle(8.0)], 4.0,
                                                 others_above=True), -0.5, atol=2e-3)


def test_a_region_on_one_slice_only_ends_half_way_up_the_slab():
    """A shape-based slab from a circle of radius 3 to one of radius 15, 2 mm higher: the
    blend of distances clipped to two slice spacings, 4 mm, is (1 - u)(-4) + 4 u = 0 at
    u = 1/2 wherever the point is more than 4 mm outside the small circle and inside the
    large one (radius 7 to 11), so the surface there is flat at mid-slab, exactly; with the
    distances unclipped it would climb from u = 1/3 to 2/3 over that stretch.  Nearer the
    contours it ramps."""
    from slicerecon.surface.loft.shape_based import _shape_based_slab
    from slicerecon.surface.loft.builder import MeshBuilder

    lo, up = _circle(3.0), _circle(15.0)
    b = MeshBuilder()
    ids_lo = b.add(np.column_stack([lo, np.zeros(len(lo))]))
    ids_up = b.add(np.column_stack([up, np.full(len(up), 2.0)]))
    _shape_based_slab(b, [lo], [ids_lo], [up], [ids_up], 0.0, 2.0, is_hole=False, h=0.5,
                      frames=8)
    V, F = b.result()
    r = np.hypot(V[:, 0], V[:, 1])
    mid = (r > 7.5) & (r < 10.5)
    assert mid.sum() > 50
    # to marching cubes' float32 and the nudge of the field off zero at the nodes
    # (push_off_zero, _LEVEL_SET_PUSH of a 0.5 mm step), which moves the flat stretch by
    # that over the field's rise in z, 8 mm of distance over 2 mm
    from slicerecon.surface.loft.grid import _LEVEL_SET_PUSH

    np.testing.assert_allclose(V[mid, 2], 1.0, atol=_LEVEL_SET_PUSH * 0.5 / 4.0 + 1e-4)
    assert np.all(V[r < 6.5, 2] < 1.0 - 1e-3)
    assert np.all(V[(r > 11.5) & (V[:, 2] < 2.0), 2] > 1.0 + 1e-3)


@pytest.mark.parametrize("name, worst, crease", [("y_tube_dz4.tif", 1.9, 1.0),
                                                 ("torus_lying_dz4.tif", 5.2, 2.0)])
def test_b_morph_slabs_meet_level_set_pieces_tangent_to_them(name, worst, crease):
    """A contour between a b-morph slab and a level-set piece (a branch, lofted shape-based)
    takes the Catmull-Rom mean of both sides' secant speeds, the level set's from its signed
    distances, as between two b-morph slabs.  When the level-set side gave no speed, the
    b-morph slab stood vertical there whatever the piece did: the slices at the branches
    bent 3.42 (Y-tube) and 9.26 (lying torus) times their neighbouring rows, and the crease
    figures were 0.99 and 2.94; now at most 1.78 and 4.92, and 0.81 and 1.94."""
    from pathlib import Path

    from slicerecon.contours.slices import stack_contours
    from slicerecon.surface.loft import loft_stack
    from slicerecon.measure.angles import crease_figures
    from slicerecon.io.volume import read_volume

    stack = stack_contours(read_volume(Path(__file__).resolve().parents[1] / "data_synthetic"
                                       / name), 1)
    V, F, summary = loft_stack(stack, method="circular")
    assert summary.treatments.get("shape-based", 0) >= 1 and not summary.problems
    figures = crease_figures(V, F, stack.z[stack.nonempty()])
    assert figures["worst_slice"] <= worst
    assert figures["crease"] <= crease


def test_a_dome_whose_rows_cross_at_full_lead_closes_at_a_fraction_of_it():
    """Leaving an irregular contour at the full speed of the slab below, a dome's rows cross;
    at half of it they nest, and the cap is that dome (leaving the contour on the slab's side
    of vertical) instead of the eroded cap, which meets the contour with no tangent
    matching at all (on the talus at 8 mm: mean distance 0.785 -> 0.773 mm, HD95 1.001 ->
    0.927 times the best other method's)."""
    from slicerecon.surface.loft import domes
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.caps import _cap_mesh
    from slicerecon.surface.loft.domes import _dome_rows, _rows_nested
    from slicerecon.surface.loft.medial import _region_medial
    from slicerecon.mesh.checks import self_intersecting_faces

    t = 2 * np.pi * np.arange(120) / 120
    lp = np.column_stack([10 * np.cos(t), 4 * np.sin(t)]) * (1 + 0.15 * np.sin(2 * t))[:, None]
    reach = np.linalg.norm(_region_medial([lp])[0][0] - lp, axis=1)
    # inward, 3/4 to all of the reach over the height (the dome's rows at their own heights
    # per vertex nest at 0 to all of it)
    v = -(reach / 2.0) * (0.75 + 0.25 * np.sin(4 * t))
    assert not _rows_nested([lp], _dome_rows([lp], height=2.0, v_loops=[v], spacing=1.0))
    made = {}
    for leads in (domes._DOME_LEADS, ()):
        b = MeshBuilder()
        ids = b.add(np.column_stack([lp, np.zeros(len(lp))]))
        old, domes._DOME_LEADS = domes._DOME_LEADS, leads
        try:
            made[leads] = _cap_mesh(b, [lp], [ids], 0.0, top=True, height=2.0, v_loops=[v],
                                    mode="smooth", spacing=1.0, frames=3)
        finally:
            domes._DOME_LEADS = old
        V, F = b.result()
        e = np.sort(np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        _, count = np.unique(e, axis=0, return_counts=True)
        assert (count == 1).sum() == len(lp) and count.max() == 2  # open only at the contour
        assert not self_intersecting_faces(V, F).any()
        assert 1.5 < V[:, 2].max() <= 2.0 and V[:, 2].min() == 0.0  # closed within the height
    assert made == {domes._DOME_LEADS: "smooth", (): "eroded"}


def test_slivers_that_float32_files_would_break_are_flagged_for_the_check():
    """PLY and STL hold float32 coordinates.  An octahedron at 500 mm with one face fanned
    round a point 1e-5 mm off an edge passes every check in float64; written, the point
    rounds onto the edge (a float32 step there is 3e-5 mm) and a face degenerates: the frog's
    ileum passed the loft's own check and failed it read back from its PLY.  The faces at
    such a sliver are the ones the loft checks again as written."""
    from slicerecon.surface.loft.float32 import _as_written, _risky_in_float32

    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    mid = 0.5 * (V[0] + V[2]) + 1e-6 * np.array([-1.0, -1.0, 2.0]) / np.sqrt(6.0)  # in face 0
    V = np.vstack([V, mid]) * 10.0 + 500.0
    F = np.vstack([F[1:], [[0, 2, 6], [2, 4, 6], [4, 0, 6]]])  # face 0 fanned round the point
    assert check_mesh(V, F).ok, check_mesh(V, F).problems()
    assert not check_mesh(_as_written(V), F).ok
    risky = _risky_in_float32(V, F)
    sliver = np.flatnonzero(np.isin(F, [6]).any(axis=1))
    assert risky[sliver].all() and risky.sum() < len(F)


def test_a_dome_whose_strips_fold_under_its_top_is_not_taken(monkeypatch):
    """An irregular contour left at speeds that vary fivefold around it: the dome's rows nest,
    but between two rows nearly level under its top one vertex's path crosses its
    neighbour's, and that strip folds onto itself.  The dome is refused for it (each strip
    triangle must turn the loop's way seen from above), and the cap it makes instead does
    not cross itself."""
    from slicerecon.surface.loft import domes
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.caps import _cap_mesh
    from slicerecon.mesh.checks import self_intersecting_faces

    t = 2 * np.pi * np.arange(160) / 160
    amps = [0.0771, -0.0121, 0.0758, 0.0406, -0.0038]
    phases = [5.0627, 5.8781, 3.0221, 5.483, 5.1827]
    r = 10 * (1 + sum(a * np.cos(k * t + p) for k, a, p in zip(range(2, 7), amps, phases)))
    lp = np.column_stack([r * np.cos(t), 0.6 * r * np.sin(t)])
    v = -1.112 * (1 + 0.8 * np.sin(5 * t + 4.6059))

    def cap(unfolded_check: bool):
        if not unfolded_check:
            monkeypatch.setattr(domes, "_strips_unfolded", lambda loops, rows: True)
        b = MeshBuilder()
        ids = b.add(np.column_stack([lp, np.zeros(len(lp))]))
        kind = _cap_mesh(b, [lp], [ids], 0.0, top=True, height=2.0, v_loops=[v],
                         mode="smooth", spacing=0.5, frames=3)
        monkeypatch.undo()
        V, F = b.result()
        return kind, self_intersecting_faces(V, F).size

    kind, n_si = cap(unfolded_check=False)
    assert kind == "smooth" and n_si > 0  # the region test alone takes the folded dome
    kind, n_si = cap(unfolded_check=True)
    assert n_si == 0


@pytest.mark.parametrize("hole", [False, True])
def test_the_strip_test_takes_a_round_dome_over_an_object_or_a_hole(hole):
    """An object's end (counter-clockwise loop, the region on its left) and a hole's end (the
    loop clockwise, the region on its right) both close as a smooth dome over a circle: the
    strip test turns with the loop.  (Taken one way only, it refused the hollow shell's
    cavity ends, which closed eroded: HD95 at 2 mm 1.05 -> 1.17 times mc-smooth's.)"""
    from slicerecon.contours.curves import signed_area
    from slicerecon.surface.loft import domes
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.caps import _cap_mesh
    from slicerecon.mesh.checks import self_intersecting_faces

    t = 2 * np.pi * np.arange(80) / 80
    lp = np.column_stack([6 * np.cos(t), 6 * np.sin(t)])
    if hole:
        lp = lp[::-1]
    assert (signed_area(lp) < 0) == hole
    v = np.full(len(lp), -0.6)
    rows = domes._dome_rows([lp], height=2.0, v_loops=[v], spacing=0.5)
    assert domes._strips_unfolded([lp], rows)
    # rows moving out of the region instead turn against the loop everywhere
    outward = [([2 * lp - xy for xy in rows[0][0]], rows[0][1])]
    assert not domes._strips_unfolded([lp], outward)
    b = MeshBuilder()
    ids = b.add(np.column_stack([lp, np.zeros(len(lp))]))
    kind = _cap_mesh(b, [lp], [ids], 0.0, top=True, height=2.0, v_loops=[v],
                     mode="smooth", spacing=0.5, frames=3)
    V, F = b.result()
    assert kind == "smooth" and self_intersecting_faces(V, F).size == 0


def _face_angles(P, F):
    """Corner angles (degrees) of the triangles ``F`` of the points ``P`` (2D or 3D)."""
    out = []
    for k in range(3):
        u = P[F[:, (k + 1) % 3]] - P[F[:, k]]
        w = P[F[:, (k + 2) % 3]] - P[F[:, k]]
        cos = np.einsum("ij,ij->i", u, w) / np.linalg.norm(u, axis=1) / np.linalg.norm(w, axis=1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.column_stack(out)


def test_a_lid_of_bunched_corners_is_fanned_from_its_centroid():
    """Ear clipping a ring whose corners bunch leaves slivers of nearly 180 degrees; the lid
    is then a fan from a new vertex at the centroid (at the lid's height), which fills the
    same region with counter-clockwise faces and no angle near 180; a ring that is not
    star-shaped from its centroid, and a region with a hole, keep ear clipping."""
    import manifold3d

    from slicerecon.contours.curves import signed_area
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.lids import _lid

    t = np.linspace(0.0, 2 * np.pi, 80, endpoint=False)
    t = t - 0.35 * np.sin(4 * t) / 4  # corners bunched at four places
    ring = np.column_stack([3.0 * np.cos(t) + 10.0, 2.5 * np.sin(t) - 4.0])
    ear = np.asarray(manifold3d.triangulate([ring]), dtype=np.intp)
    assert _face_angles(ring, ear).max() > 175.0

    def lid(loops, facing_up=True):
        b = MeshBuilder()
        ids = [b.add(np.column_stack([lp, np.full(len(lp), 7.0)])) for lp in loops]
        _lid(b, loops, ids, facing_up=facing_up, z=7.0)
        return b.result()

    V, F = lid([ring])
    assert len(V) == len(ring) + 1 and len(F) == len(ring)  # one new vertex, a fan
    np.testing.assert_allclose(V[-1], [*np.mean(ring, axis=0), 7.0], atol=0.05)
    assert _face_angles(V, F).max() < 120.0
    u, w = V[F[:, 1], :2] - V[F[:, 0], :2], V[F[:, 2], :2] - V[F[:, 0], :2]
    area = 0.5 * (u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
    assert np.all(area > 0) and area.sum() == pytest.approx(signed_area(ring), rel=1e-12)
    Vd, Fd = lid([ring], facing_up=False)  # facing down: the same faces, reversed
    np.testing.assert_array_equal(Fd, F[:, ::-1])
    # boundary: every edge of the ring once, the fan's spokes twice
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    edges, count = np.unique(e, axis=0, return_counts=True)
    ring_edges = np.sort(np.column_stack([np.arange(80), (np.arange(80) + 1) % 80]), axis=1)
    assert {tuple(x) for x in edges[count == 1]} == {tuple(x) for x in ring_edges}
    # a C shape is not star-shaped from its centroid; an annulus has a hole: ear clipping
    s = np.linspace(0.25 * np.pi, 1.75 * np.pi, 40)
    c_shape = np.vstack([np.column_stack([np.cos(s), np.sin(s)]) * 5.0,
                         (np.column_stack([np.cos(s), np.sin(s)]) * 4.0)[::-1]])
    V, F = lid([c_shape])
    assert len(V) == len(c_shape) and len(F) == len(c_shape) - 2
    V, F = lid([ring, 0.3 * (ring - [10.0, -4.0])[::-1] + [10.0, -4.0]])
    assert len(V) == 2 * len(ring) and len(F) == 2 * len(ring)


def test_sphere_lids_have_no_slivers():
    """The README's sphere at 4 mm: no face has an angle over 170 degrees (its two lids,
    ear-clipped, had 42), and pymeshlab's curvature maximum is libigl's."""
    from pathlib import Path

    from slicerecon.measure.geometry import max_sq_mean_curvature
    from slicerecon.reconstruct import reconstruct
    from slicerecon.io.volume import read_volume

    vol = read_volume(Path(__file__).resolve().parents[1] / "data_synthetic" / "sphere_dz4.tif")
    m = reconstruct(vol, label=1)
    assert _face_angles(m.vertices, m.faces).max() < 170.0
    assert max_sq_mean_curvature(m.vertices, m.faces, backend="meshlab") == pytest.approx(
        max_sq_mean_curvature(m.vertices, m.faces, backend="igl"), rel=1e-3)


def _incircle(P, a, b, c, d):
    """The incircle determinant of ``d`` against the counter-clockwise ``a b c`` (index
    arrays into ``P``): positive where ``d`` lies inside their circle."""
    A, B, C = P[a] - P[d], P[b] - P[d], P[c] - P[d]
    return ((A * A).sum(1) * (B[:, 0] * C[:, 1] - C[:, 0] * B[:, 1])
            - (B * B).sum(1) * (A[:, 0] * C[:, 1] - C[:, 0] * A[:, 1])
            + (C * C).sum(1) * (A[:, 0] * B[:, 1] - B[:, 0] * A[:, 1]))


def _tiles(P, F, loops):
    """Assert that the counter-clockwise triangles ``F`` of ``P`` tile the region of
    ``loops`` (index arrays, outer counter-clockwise then holes clockwise): every loop edge
    once, every other edge twice and the other way round, and the region's area."""
    u, w = P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]
    area = 0.5 * (u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
    assert np.all(area > 0)
    directed = {(int(p), int(q)) for f in F for p, q in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    assert len(directed) == 3 * len(F)
    boundary = {(int(p), int(q)) for lp in loops for p, q in zip(lp, np.roll(lp, -1))}
    assert {e for e in directed if e[::-1] not in directed} == boundary
    from slicerecon.contours.curves import signed_area

    assert area.sum() == pytest.approx(sum(signed_area(P[lp]) for lp in loops), rel=1e-12)


def _inner_edges_delaunay(P, F, rel=1e-9):
    """Assert that across every edge of two triangles, each opposite corner lies on or
    outside the other triangle's circle (within ``rel`` of the determinant's scale)."""
    opp = {}
    for f in F:
        for k in range(3):
            opp[int(f[k]), int(f[(k + 1) % 3])] = int(f[(k + 2) % 3])
    inner = [(a, b, c, opp[b, a]) for (a, b), c in opp.items() if (b, a) in opp]
    a, b, c, d = (np.array(x) for x in zip(*inner))
    span = float(np.ptp(P, axis=0).max())
    assert _incircle(P, a, b, c, d).max() <= rel * span**4


def test_delaunay_flips_of_a_convex_polygon_give_its_delaunay_triangulation():
    """Corners in convex position (on an ellipse, at seeded random angles): the flips from
    a fan out of corner 0 end at scipy's (Qhull's) Delaunay triangulation of the corners,
    triangle for triangle, on each of 200 polygons."""
    from scipy.spatial import Delaunay

    from slicerecon.surface.loft.lids import delaunay_flips

    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(4, 40))
        t = np.sort(rng.uniform(0.0, 2 * np.pi, n))
        P = np.column_stack([rng.uniform(1, 30) * np.cos(t), rng.uniform(1, 30) * np.sin(t)])
        P = P @ np.array([[np.cos(1.0), -np.sin(1.0)], [np.sin(1.0), np.cos(1.0)]]) + [5.0, -2.0]
        fan = np.column_stack([np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)])
        got = delaunay_flips(P, fan)
        _tiles(P, got, [np.arange(n)])
        want = Delaunay(P).simplices
        assert {tuple(sorted(f)) for f in got} == {tuple(sorted(f)) for f in want}


def test_delaunay_flips_of_a_region_with_a_hole():
    """A wavy annulus, ear-clipped: after the flips the triangles still tile it (each loop
    edge once, area kept), every inner edge is locally Delaunay, and the least angle has
    not fallen (it rises: the ear clipping's slivers are gone)."""
    import manifold3d

    from slicerecon.surface.loft.lids import delaunay_flips

    t = np.linspace(0.0, 2 * np.pi, 120, endpoint=False)
    t = t - 0.3 * np.sin(6 * t) / 6  # corners bunched at six places
    outer = np.column_stack([(20 + 2 * np.sin(5 * t)) * np.cos(t), (18 + np.cos(3 * t)) * np.sin(t)])
    s = np.linspace(0.0, 2 * np.pi, 60, endpoint=False)
    hole = np.column_stack([12 * np.cos(s), 10 * np.sin(s)])[::-1]
    P = np.vstack([outer, hole])
    loops = [np.arange(120), np.arange(120, 180)]
    ear = np.asarray(manifold3d.triangulate([outer, hole]), dtype=np.intp)
    got = delaunay_flips(P, ear)
    _tiles(P, ear, loops)
    _tiles(P, got, loops)
    _inner_edges_delaunay(P, got)
    with pytest.raises(AssertionError):
        _inner_edges_delaunay(P, ear)  # so the check can fail
    before, after = _face_angles(P, ear), _face_angles(P, got)
    assert after.min() > before.min() and after.max() < 170.0 < before.max()


@pytest.mark.parametrize("name", ["ellipsoid", "torus_standing", "hollow_shell",
                                  "twisted_ellipsoid"])
def test_dome_lids_have_no_slivers(name):
    """The lids of the synthetic shapes at 4 mm (each face in a plane of its own height,
    off the slices): no angle over 170 degrees, where ear clipping alone left 31, 82, 20
    and 15 such faces (the standing torus's annuli up to 179.3 degrees)."""
    from slicerecon.reconstruct import reconstruct
    from slicerecon.data.stacks import make_stack
    from slicerecon.io.volume import Volume

    lab = make_stack(name, spacing=(4.0, 1.0, 1.0))[0]
    m = reconstruct(Volume.from_array(lab, spacing=(4.0, 1.0, 1.0)), label=1)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    z = V[F][:, :, 2]
    lid = np.ptp(z, axis=1) == 0.0
    lid &= ~np.isin(z[:, 0], 4.0 * np.arange(-40, 41))  # not on a slice plane
    assert lid.sum() > 40
    assert _face_angles(V, F[lid]).max() < 170.0


def test_the_fan_of_a_loop_of_no_area_is_refused_without_a_warning():
    """A loop whose corners are collinear has no centroid (0 / 0): no fan, its vertices'
    mean as the centre, and no RuntimeWarning (it divided by zero before)."""
    import warnings

    from slicerecon.surface.loft.lids import _fan

    flat = np.column_stack([np.arange(6.0), 2.0 * np.arange(6.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fan, centre = _fan(np.vstack([flat, flat[-2:0:-1]]))
    assert fan is None
    np.testing.assert_allclose(centre, [2.5, 5.0])
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    fan, centre = _fan(square)
    np.testing.assert_allclose(centre, [1.0, 1.0])
    assert fan.tolist() == [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]


@pytest.mark.parametrize("push, worst, needles", [(None, 160.0, 0), (1e-4, 170.0, 50)])
def test_level_set_pieces_keep_their_field_off_zero_at_the_nodes(monkeypatch, push, worst,
                                                                 needles):
    """A shape-based slab between two tilted ellipses on a 0.37 mm grid: with the field kept
    ``_LEVEL_SET_PUSH`` (0.15) of a step off zero at the nodes, no face has an angle over
    160 degrees or under 5; with the old 1e-4 of a step, crossings nearly on nodes made
    needles (100 faces under 5 degrees, down to 0.27) and faces over 170 (the same faces,
    1736, either way)."""
    from slicerecon.surface.loft import grid
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.shape_based import _shape_based_slab

    if push is not None:
        monkeypatch.setattr(grid, "_LEVEL_SET_PUSH", push)

    lo = [_ellipse(0.3, 0.1, 6.2, 3.1, 0.3, n=90)]
    up = [_ellipse(1.7, 0.6, 4.3, 4.9, -0.4, n=90)]
    b = MeshBuilder()
    ids_lo = b.add(np.column_stack([lo[0], np.zeros(90)]))
    ids_up = b.add(np.column_stack([up[0], np.full(90, 3.0)]))
    _shape_based_slab(b, lo, [ids_lo], up, [ids_up], 0.0, 3.0, is_hole=False, h=0.37,
                      frames=7)
    V, F = b.result()
    A = _face_angles(V, F)
    assert len(F) == 1736
    if push is None:
        assert A.max() < worst and (A.min(axis=1) < 5.0).sum() == needles
    else:
        assert A.max() > worst and (A.min(axis=1) < 5.0).sum() > needles


def test_the_frog_duodenum_has_few_slivers_and_needles(real_data):
    """The frog's duodenum (label 3, 30 shape-based slabs among 124 groups), cut to its
    box: a valid surface with at most 10 faces over 170 degrees and under 1 % of its faces
    under 5 degrees (3 and 0.49 % measured).  Before the level-set pieces' end levels stood
    half a step off the slices it had 6 096 faces over 170; before their fields were kept
    0.15 of a step off zero at the nodes, 89 over 170 and 4.5 % under 5."""
    from scipy import ndimage

    from slicerecon.mesh.geometry import corner_angles
    from slicerecon.reconstruct import reconstruct
    from slicerecon.io.volume import Volume, read_volume

    vol = read_volume(real_data / "frogtissue" / "frogtissue.mhd")
    box = ndimage.find_objects((vol.labels == 3).astype(np.uint8))[0]
    sl = tuple(slice(max(s.start - 1, 0), s.stop + 1) for s in box)
    dz, dy, dx = vol.spacing
    origin = np.asarray(vol.origin, float) + np.asarray(vol.direction, float) @ np.array(
        [sl[2].start * dx, sl[1].start * dy, sl[0].start * dz])
    sub = Volume.from_array(vol.labels[sl], spacing=vol.spacing, origin=tuple(origin),
                            direction=vol.direction)
    mesh = reconstruct(sub, label=3)
    assert "loft_failed" not in mesh.info and check_mesh(mesh.vertices, mesh.faces).ok
    ang = corner_angles(mesh.vertices, mesh.faces)
    assert np.sum(ang.max(axis=1) > 170.0) <= 10
    assert np.mean(ang.min(axis=1) < 5.0) < 0.01


def test_best_shift_is_the_overlap_peak_and_zero_where_one_footprint_holds_the_other():
    from slicerecon.surface.loft.shape_based import _best_shift

    a = np.zeros((20, 30), bool)
    a[5:8, 3:20] = True
    b = np.zeros((20, 30), bool)
    b[9:12, 6:23] = True                       # the same bar, 4 rows and 3 columns on
    assert _best_shift(a, b).tolist() == [4, 3]
    assert _best_shift(b, a).tolist() == [-4, -3]
    big = np.zeros((20, 30), bool)
    big[3:12, 2:25] = True                     # holds the bar wherever it slides inside
    assert _best_shift(a, big).tolist() == [0, 0]
    assert _best_shift(a, np.zeros_like(a)).tolist() == [0, 0]


def test_moving_blend_of_a_shape_and_its_translate_is_that_shape_carried_along():
    """With the upper field the lower one translated by the shift, the blend at every height
    u is the lower field translated by u times the shift (both terms agree): a thread that
    slides keeps its cross-section instead of thinning where the two do not overlap."""
    from slicerecon.surface.loft.shape_based import _moving_blend

    gy, gx = np.mgrid[0:40, 0:60].astype(float)
    disk = lambda cy, cx: 3.0 - np.hypot(gy - cy, gx - cx)   # signed distance, + inside
    f0, f1 = disk(20, 15), disk(26, 39)                      # 6 rows and 24 columns on
    u = np.array([0.0, 0.25, 0.5, 1.0])
    field = _moving_blend(f0, f1, u, np.array([6, 24]))
    for k, t in enumerate(u):
        want = disk(20 + 6 * t, 15 + 24 * t)
        # the same inside (bilinear sampling of the cones: exact but within a cell of the
        # apex; beyond the grid the edge values, all outside)
        near = np.abs(want) < 0.25
        assert np.array_equal(field[k][~near] > 0, want[~near] > 0)
        # and the same values, to bilinear sampling's bound h^2 |f''| / 8 = 1 / (8 r) on a
        # distance r >= 1 cell from the centre
        inner = (np.abs(gy - 20 - 6 * t) < 5) & (np.abs(gx - 15 - 24 * t) < 5) & (want <= 2.0)
        np.testing.assert_allclose(field[k][inner], want[inner], atol=0.125)
    still = _moving_blend(f0, f1, u, np.zeros(2, int))
    assert (still[2] > 0).sum() == 0                          # as they lie: gone mid-way
    np.testing.assert_array_equal(still, (1 - u)[:, None, None] * f0 + u[:, None, None] * f1)


def test_a_sliding_thread_keeps_its_cross_section_through_a_shape_based_slab():
    """Two thin ellipses that overlap a little (a vessel crossing the slices obliquely): the
    shape-based piece's cut half-way up holds about the thread's own area, where the blend
    as they lie would pinch it."""
    from slicerecon.surface.loft.builder import MeshBuilder
    from slicerecon.surface.loft.shape_based import _shape_based_slab

    lo, up = _ellipse(0.0, 0.0, 8.0, 1.5), _ellipse(2.5, 2.5, 8.0, 1.5)
    b = MeshBuilder()
    ids_lo = b.add(np.column_stack([lo, np.zeros(len(lo))]))
    ids_up = b.add(np.column_stack([up, np.full(len(up), 4.0)]))
    _shape_based_slab(b, [lo], [ids_lo], [up], [ids_up], 0.0, 4.0, is_hole=False, h=0.25,
                      frames=8)
    V, F = b.result()
    import trimesh

    cut = trimesh.Trimesh(V, F, process=False).section(plane_origin=[0, 0, 2.0],
                                                       plane_normal=[0, 0, 1])
    area = sum(p.area for p in cut.to_2D()[0].polygons_full)
    assert area == pytest.approx(np.pi * 8.0 * 1.5, rel=0.1)
