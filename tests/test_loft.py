"""The b-morph loft on every shipped shape and each lofting method: the contracts."""

import json

import numpy as np
import pytest

from slicerecon.contours.slices import stack_contours
from slicerecon.surface.loft import loft_stack
from slicerecon.mesh.checks import check_mesh, points_on_mesh
from slicerecon.measure.angles import crease_figures
from slicerecon.reconstruct import METHODS, reconstruct
from slicerecon.io.volume import read_volume

from pathlib import Path

SYNTHETIC = Path(__file__).resolve().parents[1] / "data_synthetic"

TRUTH = json.loads((SYNTHETIC / "truth.json").read_text())["stacks"]
STACKS = [s for s in TRUTH if s["file"].endswith(".tif")]
LOFTS = [name for name, spec in METHODS.items() if spec.kind == "loft"]


@pytest.fixture(scope="module")
def volumes():
    return {s["file"]: read_volume(SYNTHETIC / s["file"]) for s in TRUTH}


def contour_points(stack):
    return np.vstack([np.column_stack([c.points, np.full(len(c.points), stack.z[k])])
                      for k in range(len(stack)) for c in stack[k]])


@pytest.mark.parametrize("method", LOFTS)
@pytest.mark.parametrize("entry", STACKS, ids=[s["file"] for s in STACKS])
def test_invariants_every_shape_every_loft(volumes, entry, method):
    vol = volumes[entry["file"]]
    for label in (int(x) for x in entry["labels"]):
        mesh = reconstruct(vol, label=label, method=method)
        check = check_mesh(mesh.vertices, mesh.faces)
        assert check.ok, (entry["file"], label, method, check.problems())
        # passes through every contour vertex (the frame is the physical frame for a TIFF)
        stack = stack_contours(vol, label)
        d = points_on_mesh(contour_points(stack), mesh.vertices, mesh.faces)
        assert d.max() <= 1e-9, d.max()
        # true to the data: volume within 10 % of the exact volume at 4 mm slices (the
        # smallest shape, a 12 mm ball, loses its poles beyond half a slice spacing)
        exact = entry["labels"][str(label)]["volume_mm3"]
        assert abs(mesh.volume - exact) <= 0.10 * exact, (mesh.volume, exact)
        # the topology of the truth: a torus has genus 1, everything else genus 0 per component
        want_euler = 0 if entry["shape"].startswith("torus") else 2 * check.n_components
        assert check.euler_characteristic == want_euler


def _circle_stack(radii, zs, *, h=0.5, centre=(0.0, 0.0)):
    from slicerecon.contours.slices import Contour, StackContours
    from slicerecon.contours.curves import signed_area

    slices = []
    for r in radii:
        n = max(12, int(round(2 * np.pi * r / h)))
        t = 2 * np.pi * np.arange(n) / n
        P = np.column_stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)])
        slices.append([Contour(P, 0, -1, signed_area(P))])
    return StackContours(1, np.asarray(zs, float), slices, (float(zs[1] - zs[0]), h, h))


@pytest.mark.parametrize("r_top, rows", [(5.0, 15), (15.0, 42), (45.0, 63)])
def test_slab_rows_follow_the_trajectories_length(r_top, rows):
    """Rows half a sample apart along the trajectories: two concentric circles 4 mm apart
    sampled every 0.5 mm (base 16 steps) have radial trajectories of length L = r_top - 5,
    so round(2 sqrt(16 + L^2) / 0.5) steps: 16 for a cylinder, 43 for L = 10, and at most
    four times the base (64) however flat the slab."""
    V, F, summary = loft_stack(_circle_stack([5.0, r_top], [0.0, 4.0]), method="circular",
                               cap="none")
    assert summary.treatments == {"b-morph": 1}
    inner = np.unique(np.round(V[(V[:, 2] > 1e-9) & (V[:, 2] < 4 - 1e-9), 2], 9))
    assert len(inner) == rows
    # an explicit frames= is kept as given
    V2, _, _ = loft_stack(_circle_stack([5.0, r_top], [0.0, 4.0]), method="circular",
                          cap="none", frames=8)
    assert len(np.unique(np.round(V2[(V2[:, 2] > 1e-9) & (V2[:, 2] < 4 - 1e-9), 2], 9))) == 7


def test_cone_is_reproduced_exactly_between_its_slices():
    """Concentric circles whose radius grows linearly: the ball-map is radial, the circular
    path is the radial segment, the matched speeds equal the secant, so every in-between row
    lies on the cone itself (up to the chord error of the polygons)."""
    zs = np.arange(0.0, 24.0, 4.0)
    radii = 6.0 + 0.5 * zs
    V, F, summary = loft_stack(_circle_stack(radii, zs), method="circular", cap="flat")
    assert summary.treatments == {"b-morph": len(zs) - 1, "flat cap": 2}
    side = (V[:, 2] > zs[0] + 1e-9) & (V[:, 2] < zs[-1] - 1e-9)
    r = np.hypot(V[side, 0], V[side, 1])
    # a point of a pair may sit on a polygon edge: off the circle by at most the sagitta
    n = np.maximum(12, np.round(2 * np.pi * radii / 0.5))
    sagitta = float(np.max(radii * (1 - np.cos(np.pi / n))))
    np.testing.assert_allclose(r, 6.0 + 0.5 * V[side, 2], rtol=0, atol=1.1 * sagitta)
    assert np.abs(r - (6.0 + 0.5 * V[side, 2])).max() > 0.2 * sagitta  # the bound is tight
    check = check_mesh(V, F)
    assert check.ok, check.problems()


@pytest.mark.parametrize("name", ["sphere_dz4.tif", "ellipsoid_dz4.tif"])
def test_each_slice_bends_like_its_neighbouring_rows(volumes, name):
    """The local form of the crease target: at every slice (the end contours, where the caps
    join, included) the edges on the slice plane bend at most 1.35 times as much as the
    rows just below and above it (measured: at most 1.07 on the sphere, 1.05 on the tilted
    ellipsoid; where the cap's fillet did not fit, a quadratic Bezier with a bend at the
    contour gave 2.15 at the ellipsoid's bottom slice, and dome rows at the first vertex's
    heights, 2.7 there with a stronger contour smoothing)."""
    vol = volumes[name]
    stack = stack_contours(vol, 1)
    V, F, _ = loft_stack(stack, method="circular")
    local = crease_figures(V, F, stack.z[stack.nonempty()])["per_slice"]
    print(f"{name}: slice / neighbouring rows = {np.round(local, 2)}")
    assert local.max() <= 1.35


@pytest.mark.parametrize("entry", STACKS, ids=[s["file"] for s in STACKS])
def test_circular_is_closer_to_the_truth_than_marching_cubes(volumes, entry):
    from slicerecon.mesh.base import merge_meshes
    from slicerecon.measure.accuracy import surface_distance
    from slicerecon.data.shapes import make_shape

    vol = volumes[entry["file"]]
    Vt, Ft = make_shape(entry["shape"], **entry["params"]).truth_mesh()
    labels = [int(x) for x in entry["labels"]]
    score = {}
    for method in ("circular", "mc"):
        meshes = [reconstruct(vol, label=lab, method=method) for lab in labels]
        V, F = merge_meshes([(m.vertices, m.faces) for m in meshes])
        score[method] = surface_distance(V, F, Vt, Ft, density=1.0)["mean"]
    print(f"{entry['file']}: mean surface distance circular {score['circular']:.3f} mm, "
          f"mc {score['mc']:.3f} mm")
    # 1 mm pixels, 4 mm slices: a third of a pixel, and better than marching cubes
    assert score["circular"] < 0.35
    assert score["circular"] < 0.85 * score["mc"]


BASELINES = [name for name in LOFTS if name not in ("circular", "linear", "parabolic")]


def test_every_baseline_morph_drives_the_loft():
    from slicerecon.morph.morphs import MORPHS

    assert sorted(BASELINES) == sorted(n for n, m in MORPHS.items() if m.family == "baseline")
    assert sorted(BASELINES) == ["ci", "cp", "hp", "lb", "li"]


@pytest.mark.parametrize("method", ["li", "cp"])
def test_baseline_loft_of_a_cone_lies_on_the_cone(method):
    """Concentric circles growing linearly in z: LI pairs points at the same angle and CP
    projects radially, both along straight paths, and the curves stack linearly in z, so
    every in-between row lies on the cone (up to the polygons' chord error)."""
    zs = np.arange(0.0, 16.0, 4.0)
    radii = 6.0 + 0.5 * zs
    V, F, summary = loft_stack(_circle_stack(radii, zs), method=method, cap="flat", frames=8)
    assert summary.treatments == {method: len(zs) - 1, "flat cap": 2}
    side = (V[:, 2] > zs[0] + 1e-9) & (V[:, 2] < zs[-1] - 1e-9)
    r = np.hypot(V[side, 0], V[side, 1])
    n = np.maximum(12, np.round(2 * np.pi * radii / 0.5))
    sagitta = float(np.max(radii * (1 - np.cos(np.pi / n))))
    np.testing.assert_allclose(r, 6.0 + 0.5 * V[side, 2], rtol=0, atol=1.1 * sagitta)
    check = check_mesh(V, F)
    assert check.ok, check.problems()
    # the curves are stacked linearly in z: rows at t = 1/8 ... 7/8 of each slab's height
    want = np.union1d(zs[1:-1], (zs[:-1, None] + 4.0 * np.arange(1, 8) / 8).ravel())
    np.testing.assert_allclose(np.unique(np.round(V[side, 2], 9)), want, atol=1e-9)


def test_a_pair_the_baseline_cannot_morph_goes_shape_based(monkeypatch):
    from slicerecon.morph import morphs
    from slicerecon.errors import CurveError

    real = morphs.correspond
    calls = []

    def flaky(P, Q, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise CurveError("a pair this morph cannot handle")
        return real(P, Q, **kw)

    monkeypatch.setattr(morphs, "correspond", flaky)
    zs = np.arange(0.0, 16.0, 4.0)
    V, F, summary = loft_stack(_circle_stack(6.0 + 0.5 * zs, zs), method="li", cap="flat")
    assert summary.treatments == {"li": 2, "shape-based": 1, "flat cap": 2}
    assert len(summary.incompatible) == 1 and "cannot handle" in summary.incompatible[0][3]
    assert check_mesh(V, F).ok


def test_loft_rejects_a_morph_that_is_not_a_loft_path():
    from slicerecon.errors import MethodError

    zs = np.arange(0.0, 12.0, 4.0)
    with pytest.raises(MethodError, match="unknown loft morph 'mc'.*circular.*li"):
        loft_stack(_circle_stack(6.0 + 0.5 * zs, zs), method="mc")


@pytest.mark.parametrize("name", ["y_tube_dz4.tif", "torus_lying_dz4.tif", "hollow_shell_dz4.tif"])
def test_workers_make_the_same_surface(volumes, name, monkeypatch):
    """``workers=2`` makes the independent pieces (ball-maps, shape-based groups, level-set
    speeds, medial targets) and the self-intersection test in two spawned processes: the
    surface is the same, bit for bit, and so is the summary (these shapes hold branches,
    shape-based pairs and holes)."""
    from slicerecon.surface.loft import pool

    stack = stack_contours(volumes[name], 1)
    V1, F1, s1 = loft_stack(stack)
    monkeypatch.setattr(pool, "_POOL_MIN_VERTICES", 0)  # these stacks are small
    V2, F2, s2 = loft_stack(stack, workers=2)
    assert np.array_equal(V1, V2) and np.array_equal(F1, F2)
    assert s2.as_dict() == s1.as_dict() and s1.problems == []
    if name != "hollow_shell_dz4.tif":  # the pieces made in the workers include level sets
        assert s1.treatments.get("shape-based", 0) > 0


class _InProcess:
    """A ``concurrent.futures`` executor that runs each task at once, in this process."""

    _max_workers = 1

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future

        f = Future()
        f.set_result(fn(*args, **kwargs))
        return f


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if hasattr(a, "__dict__") and not isinstance(a, type):
        return type(a) is type(b) and _same(list(vars(a).values()), list(vars(b).values()))
    return a == b


@pytest.mark.parametrize("name", ["y_tube_dz4.tif", "torus_lying_dz4.tif", "hollow_shell_dz4.tif",
                                  "two_objects_dz4.tif"])
def test_prefetch_fills_what_the_first_round_uses(volumes, name):
    """The pieces made ahead (in workers) are, key for key and bit for bit, the ones the
    first round of the loft makes itself: the ball-maps, re-lacings, shape-based pieces,
    level-set speeds and medial targets, and nothing the round would not use."""
    from slicerecon.surface.loft.assembly import _loft_once
    from slicerecon.surface.loft.prefetch import _prefetch
    from slicerecon.surface.loft.repair import _Overrides

    stack = stack_contours(volumes[name], 1)
    ahead = {}
    _prefetch(stack, _InProcess(), ahead, frames=None, cap="smooth", fine_grids=False,
              local_repair=True)
    made = {}
    _loft_once(stack, method="circular", frames=None, cap="smooth", cap_height=None,
               progress=False, fine_grids=False, overrides=_Overrides(), cache=made)
    kinds = ("bm", "relace", "level-set speeds", "medial")
    wanted = {k for k in made if k[0] in kinds or (isinstance(k[0], tuple) and k[0][0] == "group")}
    assert set(ahead) - {"groups"} == wanted and len(wanted) > 0
    for k in wanted:
        assert _same(ahead[k], made[k]), k


def test_piece_signatures_name_the_cache_key_and_hash_the_rest(volumes):
    """Every b-morph piece is made or replayed under a cache key, which is its signature;
    a replayed round gives the same signatures, and a piece without one gets the hash of
    its triangles' corners (as every piece did before), which moves when they move."""
    from slicerecon.surface.loft.assembly import _loft_once
    from slicerecon.surface.loft.repair import _Overrides
    from slicerecon.surface.loft.rounds import _piece_signatures

    stack = stack_contours(volumes["y_tube_dz4.tif"], 1)
    cache = {}
    opts = dict(method="circular", frames=None, cap="smooth", cap_height=None, progress=False,
                fine_grids=False, overrides=_Overrides(), cache=cache)
    rounds = []
    for _ in range(2):  # the second round replays every piece from the cache
        made_by = {}
        V, F, _, keys, owner = _loft_once(stack, made_by=made_by, **opts)
        rounds.append((_piece_signatures(V, F, owner, keys, made_by), keys, made_by))
    (sig1, keys, made_by), (sig2, _, _) = rounds
    assert set(made_by) == set(keys) and sig1 == sig2
    assert all(sig1[k] == made_by[k] and made_by[k] in cache for k in keys)
    assert {k[0] for k in keys} >= {"slab", "cap", "group"}
    # without cache keys: the corner hash of each piece, its own faces alone
    hashed = _piece_signatures(V, F, owner, keys)
    i = keys.index(next(k for k in keys if k[0] == "group"))
    assert hashed[keys[i]] == hash(V[F[owner == i]].tobytes())
    W = V.copy()
    W[F[owner == i][0, 0]] += 1e-3
    moved = _piece_signatures(W, F, owner, keys)
    changed = {k for k in keys if moved[k] != hashed[k]}
    assert keys[i] in changed and len(changed) < len(keys)


class _Broken(_InProcess):
    """An executor whose processes have died: every task fails as a broken pool."""

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool

        f = Future()
        f.set_exception(BrokenProcessPool("a child process terminated abruptly"))
        return f


def test_a_broken_pool_warns_and_the_loft_goes_on(volumes):
    """Worker processes that die (as in a script without the ``__main__`` guard, whose
    spawned children fail to start) cost a warning, not the surface: the loft goes on in
    this process and makes the same one."""
    from slicerecon.surface.loft import WorkersWarning
    from slicerecon.surface.loft.rounds import _loft_rounds

    stack = stack_contours(volumes["y_tube_dz4.tif"], 1)
    V1, F1, _ = loft_stack(stack)
    opts = dict(method="circular", frames=None, cap="smooth", cap_height=None, progress=False,
                fine_grids=False, repair=True, max_rounds=5, relace=True)
    with pytest.warns(WorkersWarning, match="__main__"):
        V2, F2, s2 = _loft_rounds(stack, pool=_Broken(), **opts)
    assert np.array_equal(V1, V2) and np.array_equal(F1, F2) and s2.problems == []


@pytest.mark.parametrize("seed", range(6))
def test_random_blob_stacks_loft_to_valid_surfaces(seed, noise_stack):
    """Thresholded smoothed noise (many objects, holes, branches and specks on every slice),
    2 to 8 mm slices, anisotropic pixels: each b-morph path gives a closed, manifold,
    outward surface with no self-intersection through every contour vertex (100 such
    stacks passed in a longer run; mc-smooth folded on 4 of 26)."""
    vol = noise_stack(1000 + seed, slices=(2, 7), side=(15, 45), sigma=(1.0, 4.0),
                      pixel=(0.5, 1.2))
    stack = stack_contours(vol, 1)
    assert stack.n_contours > 2
    for method in ("circular", "linear", "parabolic"):
        mesh = reconstruct(vol, label=1, method=method)
        assert "loft_failed" not in mesh.info, mesh.info.get("loft_failed")
        check = check_mesh(mesh.vertices, mesh.faces)
        assert check.ok, (seed, method, check.problems())
        assert mesh.volume > 0
        d = points_on_mesh(contour_points(stack), mesh.vertices, mesh.faces)
        assert d.max() <= 1e-9, (seed, method, d.max())


@pytest.mark.parametrize("steps", [None, 0.0])
def test_pairs_that_would_meet_in_float32_are_one(steps, monkeypatch):
    """A slab between circles of radius 10 and 12, 400 mm from the origin (float32 steps
    of 3e-5 mm there), laced radially with one pair repeated 2e-5 mm along both circles, as
    where the two one-way maps land next to each other's vertices.  With one row (two
    frames: every pair in it), by default the two pairs are one: no edge of the slab is
    shorter than 16 float32 steps; with a relative 1e-9 alone (``steps=0``) the row holds
    both pairs: edges 2e-5 mm long, which rounding to float32 collapses.  With more rows
    the lower half follows the lower circle's vertices and the upper half the upper
    circle's, and the repeated pair, a vertex of neither, is in no row either way."""
    from types import SimpleNamespace

    from slicerecon.contours.curves import cumulative_length
    from slicerecon.surface.loft import rows as slab_rows
    from slicerecon.surface.loft.bmorph_slab import _bmorph_slab_mesh, _Slab
    from slicerecon.surface.loft.builder import MeshBuilder

    if steps is not None:
        monkeypatch.setattr(slab_rows, "_SAME_PAIR_STEPS", steps)
    n, centre = 120, np.array([400.0, 400.0])
    t = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([np.cos(t), np.sin(t)])
    P, Q = centre + 10 * ring, centre + 12 * ring
    # the pairs: every vertex radially, and vertex 5 again 2e-5 mm further along both
    tp = np.insert(t, 6, t[5] + 2e-5 / 10)
    tq = np.insert(t, 6, t[5] + 2e-5 / 12)
    p = centre + 10 * np.column_stack([np.cos(tp), np.sin(tp)])
    q = centre + 12 * np.column_stack([np.cos(tq), np.sin(tq)])
    sP, sQ = cumulative_length(P, closed=True), cumulative_length(Q, closed=True)
    s_p = np.interp(tp, np.append(t, 2 * np.pi), sP)
    s_q = np.interp(tq, np.append(t, 2 * np.pi), sQ)
    vertex = np.insert(np.arange(n), 6, -1)
    bm = SimpleNamespace(P=P, Q=Q, p=p, q=q, s_p=s_p, s_q=s_q, vertex_p=vertex, vertex_q=vertex)
    traj = SimpleNamespace(length=np.linalg.norm(q - p, axis=1),
                           at=lambda f: p[:, None] + f[..., None] * (q - p)[:, None])
    tol = slab_rows._same_pair_tol(P, Q, 0.0, 4.0)
    if steps is None:
        assert tol == pytest.approx(16 * 2.0**-15)  # 16 steps of float32 at 256-512 mm
    for frames in (2, 8):
        b = MeshBuilder()
        lo = b.add(np.column_stack([P, np.zeros(n)]))
        up = b.add(np.column_stack([Q, np.full(n, 4.0)]))
        _bmorph_slab_mesh(b, _Slab(0, 0, 0, bm, traj), lo, up, 0.0, 4.0,
                          np.zeros(n), np.zeros(n), frames)
        V, F = np.vstack(b._V), np.vstack(b._F)
        e = np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2)
        rows = len(V) - 2 * n
        if frames == 2 and steps is not None:
            assert e.min() < 3e-5 and rows == n + 1 and len(F) == 2 * (2 * n + 1)
        else:
            assert e.min() > 0.1 and rows == n * (frames - 1) and len(F) == 2 * n * frames


def test_row_vertices_closer_than_the_tolerance_move_apart_along_the_row():
    """Two trajectories that pass 1e-5 mm apart at one row (their ends further apart): the
    two vertices of that row move apart along the row, each by half the shortfall, to the
    tolerance; every other vertex stays, and rows without such a pair are the same array."""
    from slicerecon.surface.loft.rows import _part_close

    k = 40
    t = 2 * np.pi * np.arange(k) / k
    row = 400.0 + 10 * np.column_stack([np.cos(t), np.sin(t)])
    xy = np.stack([row, row * 1.0])
    xy[1, 8] = xy[1, 7] + 1e-5 * (xy[1, 9] - xy[1, 7]) / np.linalg.norm(xy[1, 9] - xy[1, 7])
    tol = 4.9e-4
    out = _part_close(xy, tol)
    d = np.linalg.norm(np.roll(out, -1, axis=1) - out, axis=2)
    assert d.min() == pytest.approx(tol, rel=1e-6)
    moved = np.linalg.norm(out - xy, axis=2)
    assert set(zip(*np.nonzero(moved))) == {(1, 7), (1, 8)}
    assert moved.max() == pytest.approx(0.5 * (tol - 1e-5), rel=1e-6)
    # two vertices on top of each other move apart along the row
    xy[1, 8] = xy[1, 7]
    out = _part_close(xy, tol)
    assert np.linalg.norm(out[1, 8] - out[1, 7]) == pytest.approx(tol, rel=1e-6)
    same = xy[:1].copy()
    assert _part_close(same, tol) is same


def test_each_half_of_a_slab_follows_one_contours_vertices():
    """Two offset circles of different size (60 and 84 samples): every row in the lower
    half of the slab has one vertex per lower-contour vertex, every row in the upper half
    one per upper-contour vertex (the ball-map's 144 pairs are in no row), the first row
    stands over the lower contour's vertices in order and the last under the upper's; so
    no row packs two trajectories side by side, and the slab's shortest edge is more than
    a third of its median (the rows of every pair had needles of a tenth)."""
    from slicerecon.surface.loft import loft_stack

    lo = _circle_stack([5.0, 7.0], [0.0, 4.0], h=0.5)
    lo.slices[1][0].points[:] += [1.0, 0.5]  # offset the upper circle
    P, Q = lo.slices[0][0].points, lo.slices[1][0].points
    V, F, summary = loft_stack(lo, cap="none")
    assert summary.treatments == {"b-morph": 1}
    z = np.round(V[:, 2], 9)
    heights = np.unique(z[(z > 0) & (z < 4)])
    counts = [int(np.sum(z == h)) for h in heights]
    half = len(heights) // 2
    assert counts[:half] == [len(P)] * half and counts[half:] == [len(Q)] * (len(heights) - half)
    from scipy.spatial.distance import cdist

    first, last = V[z == heights[0], :2], V[z == heights[-1], :2]
    # each vertex of the first row is nearest to its own vertex of the lower contour, in
    # the contour's order (from wherever the lacing starts), and the last row's to the upper
    for row, C in ((first, P), (last, Q)):
        near = cdist(row, C).argmin(axis=1)
        assert np.array_equal((near - near[0]) % len(C), np.arange(len(C)))
    e = np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2)
    assert e.min() > e.mean() / 3.0


def test_a_pair_sharing_pixel_edges_is_split_at_overlaps():
    """Appendix A.1 in the loft: raw marching-squares contours of a rectangle and of the
    same rectangle with a bump share three sides; the pair is b-morphed split at the shared
    stretches, which stand as vertical walls (every vertex between the slices over the
    lower half lies on the rectangle's own outline), and the surface is valid."""
    from slicerecon.io.volume import Volume
    from slicerecon.morph.overlaps import _project
    from slicerecon.surface.loft.summary import SPLIT, SPLIT_RELACED

    lab = np.zeros((2, 24, 30), np.uint8)
    yy, xx = np.mgrid[:24, :30]
    lab[:, 4:18, 4:24] = 1
    lab[1][(yy - 17) ** 2 / 16 + (xx - 14) ** 2 / 36 <= 1] = 1
    stack = stack_contours(Volume.from_array(lab, spacing=(2.0, 1.0, 1.0)), 1, smooth=False)
    V, F, summary = loft_stack(stack, method="circular", cap="flat")
    assert summary.treatments.get(SPLIT, 0) + summary.treatments.get(SPLIT_RELACED, 0) == 1
    assert "b-morph split at overlaps" in summary.line()
    assert check_mesh(V, F).ok
    z0, z1 = stack.z[0], stack.z[1]
    # the lower half, two pixels off the corners (where the two loops' samples differ)
    x, y = V[:, 0], V[:, 1]
    away = ((y > 6.0) & (y < 10.0)) | ((y < 6.0) & (x > 6.0) & (x < 21.0))
    mid = (V[:, 2] > z0 + 1e-6) & (V[:, 2] < z1 - 1e-6) & away
    assert mid.sum() > 20
    d, _ = _project(V[mid, :2], stack[0][0].points, True)
    assert d.max() < 1e-6
