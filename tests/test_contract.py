"""The contract on every output (issue 23): closed, 2-manifold, outward, free of
self-intersections (neighbouring faces included), no two vertices at one position, every
component a body, checked on the vertices as they are written; two independent
self-intersection tests that agree; and a body for every region (docs/methods.md, "Every
region a body")."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slicerecon.errors import ContractError
from slicerecon.io.labelmap import Volume
from slicerecon.io.meshes import read_mesh, write_mesh
from slicerecon.mesh.base import merge_meshes
from slicerecon.mesh.checks import (check_mesh, contract_check, self_intersecting_faces,
                                    written_vertices)
from slicerecon.mesh.intersect import intersecting_faces
from slicerecon.reconstruct import reconstruct

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "data_synthetic"
REPRO = ROOT.parent / "shared" / "repro"

#: Each component of a lofted surface (smooth or flat caps) encloses between these times its
#: voxels' volume (docs/methods.md, "Every region a body").
BODY_FACTOR = (1 / 5, 2.0)


def repro(name: str) -> Path:
    p = REPRO / name
    if not p.exists():
        pytest.skip(f"{p} is not present")
    return p


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "slicerecon", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def components(V, F):
    """``(volumes, centres)``: each connected component's volume (mm^3, by the divergence
    theorem) and the mean of its vertices."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    _, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])),
                                             shape=(len(V), len(V))), directed=False)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = np.bincount(lab[F[:, 0]], weights=np.einsum("ij,ij->i", a, np.cross(b, c)) / 6)
    ids = np.unique(lab[F[:, 0]])
    centres = np.array([V[lab == i].mean(axis=0) for i in ids])
    return vol[ids], centres


# ---------------------------------------------------------------- the three repro classes


def test_oblique_stack_written_surface_has_no_crossing_faces(tmp_path):
    """primitives_oblique, label 1000, default method: the loft checked its surface in the
    frame, and rounding to float32 in the physical frame made 633 faces cross in the file.
    The rounds now check the surface as written; the file read back passes both tests."""
    out = tmp_path / "out.ply"
    r = run_cli(repro("primitives_oblique.nrrd"), "--label", "1000", "-o", out, "-q",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    V, F = read_mesh(out)
    c = check_mesh(V, F)
    assert c.ok, c.problems()
    assert intersecting_faces(V, F).size == 0


def test_the_frame_check_misses_what_rounding_in_the_physical_frame_does():
    """The class behind the first repro: the same loft checked in the frame (as before)
    passes there, and its physical float32 vertices cross; both tests find the same faces."""
    from slicerecon.contours.slices import stack_contours
    from slicerecon.io.volume import read_volume
    from slicerecon.surface.loft.float32 import PhysicalFloat32
    from slicerecon.surface.methods import loft_contours

    vol = read_volume(repro("primitives_oblique.nrrd"))
    stack = stack_contours(vol, 1000)
    V, F, _ = loft_contours(stack, method="circular")  # checked in the frame only
    assert check_mesh(V, F).ok
    Vw = PhysicalFloat32(vol.direction)(V)
    a, b = self_intersecting_faces(Vw, F), intersecting_faces(Vw, F)
    assert a.size > 0
    np.testing.assert_array_equal(a, b)


def test_branching_flat_caps_leave_no_folded_or_touching_faces(tmp_path):
    """branching_oblique, linear with flat caps: a branch on one slice had two flat lids on
    each other (folded faces, two vertices at one position; libigl saw nothing)."""
    out = tmp_path / "out.ply"
    r = run_cli(repro("branching_oblique.nii.gz"), "-o", out, "--method", "linear", "--cap",
                "flat", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    V, F = read_mesh(out)
    c = check_mesh(V, F)
    assert c.ok and c.n_coincident_vertices == 0, c.problems()
    assert intersecting_faces(V, F).size == 0


def test_one_slice_label_with_flat_caps_is_its_pixels_slab(tmp_path):
    """one_slice_label, label 2 on one slice, linear with flat caps: was two sheets on each
    other (volume 0); now the contours extruded half a slice spacing each way."""
    out = tmp_path / "out.ply"
    src = repro("one_slice_label.nii.gz")
    r = run_cli(src, "--all-labels", "-o", out, "--method", "linear", "--cap", "flat", "-q",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from slicerecon.io.volume import read_volume

    vol = read_volume(src)
    voxels = vol.voxel_counts()[2] * np.prod(vol.spacing)
    V, F = read_mesh(tmp_path / "out_2.ply")
    assert contract_check(V, F, pixel=min(vol.spacing[1:])).ok
    assert 0.9 * voxels < check_mesh(V, F).signed_volume < 1.1 * voxels


def test_one_slice_region_with_flat_caps_spans_one_slice_spacing():
    """A region on one slice alone, flat caps: two lids ``dz / 2`` above and below its
    contour, joined by a vertical wall through it, so its volume is the contour's area
    times dz."""
    from slicerecon.contours.slices import stack_contours

    lab = np.zeros((3, 20, 20), np.uint8)
    lab[1, 4:15, 5:13] = 1
    dz = 2.5
    vol = Volume.from_array(lab, spacing=(dz, 0.7, 0.9))
    mesh = reconstruct(vol, label=1, method="linear", cap="flat")
    z = mesh.vertices[:, 2]
    assert z.min() == pytest.approx(dz / 2, abs=1e-5) and z.max() == pytest.approx(1.5 * dz,
                                                                                    abs=1e-5)
    area = sum(abs(c.area) for c in stack_contours(vol, 1)[1])
    assert mesh.volume == pytest.approx(area * dz, rel=1e-5)


# ---------------------------------------------------------------- what the check counts


def _tet(offset=(0.0, 0.0, 0.0), scale=1.0, flip=False):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * scale + offset
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return V, (F[:, ::-1] if flip else F)


def test_a_cavity_faces_inward_and_a_solid_outward():
    outer, inner = _tet(scale=8.0), _tet(offset=(1, 1, 1), scale=2.0, flip=True)
    c = check_mesh(*merge_meshes([outer, inner]))
    assert c.ok and c.n_inward_components == 0 and c.n_components == 2
    # the cavity's wall facing outward: a solid inside a solid
    c = check_mesh(*merge_meshes([outer, _tet(offset=(1, 1, 1), scale=2.0)]))
    assert c.n_inward_components == 1 and not c.ok
    # a separate solid facing inward, beside one facing outward
    c = check_mesh(*merge_meshes([outer, _tet(offset=(20, 0, 0), flip=True)]))
    assert c.n_inward_components == 1 and not c.ok
    # and the reversed mesh: the solid inward (the whole volume negative) and the cavity
    # wall outward inside nothing
    V, F = merge_meshes([outer, inner])
    c = check_mesh(V, F[:, ::-1])
    assert not c.outward and c.n_inward_components == 2


def test_two_sheets_on_each_other_enclose_no_body():
    # a rectangle's two sides, each on its own diagonal: closed, manifold, no volume
    V = np.array([[0, 0, 0], [4, 0, 0], [0, 3, 0], [4, 3, 0]], float)
    F = np.array([[0, 1, 3], [0, 3, 2], [0, 2, 1], [1, 2, 3]])
    c = check_mesh(V, F)
    assert c.watertight and c.manifold and c.n_thin_components == 1 and not c.ok
    assert any(p.startswith("no body") for p in c.problems())
    # a thin slab, 1/50 of its edge thick, is a body at the default scale
    V2 = np.vstack([V, V + [0, 0, 0.1]])
    slab = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 5], [0, 5, 4],
                     [1, 3, 7], [1, 7, 5], [3, 2, 6], [3, 6, 7], [2, 0, 4], [2, 4, 6]])
    c = check_mesh(V2, slab)
    assert c.ok, c.problems()
    assert check_mesh(V2, slab, min_thickness=0.2).n_thin_components == 1


def test_vertices_at_one_position_are_counted():
    V, F = _tet()
    V2, F2 = merge_meshes([(V, F), _tet(offset=(1, 0, 0))])  # vertex 1 of one is vertex 0 of the other
    c = check_mesh(V2, F2)
    assert c.n_coincident_vertices == 2 and not c.ok
    assert self_intersecting_faces(V2, F2).size == 0  # CGAL's test sees no contact there
    assert intersecting_faces(V2, F2).size == 6        # ours does: the six faces at them


def test_an_open_surface_asked_for_passes_without_a_body():
    V, F = _tet()
    c = check_mesh(V, F[:3], closed=False)
    assert c.ok and not c.watertight
    assert not check_mesh(V, F[:3]).ok


# ---------------------------------------------------------------- the two tests agree


def _points(draw_coords):
    return np.array(draw_coords, dtype=float)


@st.composite
def small_meshes(draw):
    """A few triangles on a 4 x 4 x 4 grid of points, no two vertices at one position and no
    degenerate face: crossings, contacts at vertices and along edges, coplanar overlaps,
    folds across a shared edge and overlaps at a shared vertex all come up often."""
    n = draw(st.integers(4, 7))
    pts = draw(st.lists(st.tuples(*[st.integers(0, 3)] * 3), min_size=n, max_size=n,
                        unique=True))
    V = np.array(pts, dtype=float)
    tri = st.lists(st.integers(0, n - 1), min_size=3, max_size=3, unique=True)
    F = np.array(draw(st.lists(tri, min_size=2, max_size=5)), dtype=np.int64)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    keep = np.any(np.cross(b - a, c - a) != 0, axis=1)
    F = F[keep]
    key = np.sort(F, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    return V, F[np.sort(first)]


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_meshes())
def test_the_two_self_intersection_tests_agree_on_made_contacts(mesh):
    V, F = mesh
    if len(F) < 2:
        return
    np.testing.assert_array_equal(self_intersecting_faces(V, F), intersecting_faces(V, F))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_two_tests_agree_on_random_rotations_of_made_contacts(seed):
    """Folded, touching and crossing pairs in general position (rotated, so no coordinate
    is shared and every contact is decided by the exact predicates, not by zeros)."""
    rng = np.random.default_rng(seed)
    V = rng.integers(0, 4, size=(7, 3)).astype(float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 4, 5], [4, 6, 1], [2, 3, 6]])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V = V @ Q.T + rng.normal(size=3)
    if len(np.unique(V, axis=0)) < len(V):
        return
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    F = F[np.linalg.norm(np.cross(b - a, c - a), axis=1) > 1e-9]
    if len(F) >= 2:
        np.testing.assert_array_equal(self_intersecting_faces(V, F), intersecting_faces(V, F))


SHIPPED = sorted(p.name for p in SYNTHETIC.iterdir() if p.suffix in (".tif", ".nrrd"))


@pytest.mark.parametrize("name", SHIPPED)
def test_the_two_tests_agree_on_shipped_stacks_and_on_them_folded(name):
    """Every shipped stack's default surface: valid by both; then with a few vertices pushed
    through the surface (a crossing made on purpose, and its neighbours folded): the same
    faces by both."""
    from slicerecon.io.volume import read_volume

    vol = read_volume(SYNTHETIC / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = reconstruct(vol, label=int(vol.labels_present()[0]))
    V, F = mesh.vertices, mesh.faces
    assert self_intersecting_faces(V, F).size == 0 == intersecting_faces(V, F).size
    rng = np.random.default_rng(len(name))
    W = V.copy()
    centre = V.mean(axis=0)
    for i in rng.choice(len(V), 3, replace=False):
        W[i] = centre - 1.1 * (V[i] - centre)  # through the far side: its faces cross it
    W = W.astype(np.float32).astype(np.float64)
    a = self_intersecting_faces(W, F)
    assert a.size > 0
    np.testing.assert_array_equal(a, intersecting_faces(W, F))


# ---------------------------------------------------------------- what is written


@pytest.mark.parametrize("ext", [".ply", ".stl", ".obj", ".vtp", ".vtk"])
def test_every_format_holds_exactly_the_vertices_that_were_checked(tmp_path, ext):
    """The contract is checked on ``written_vertices`` (float32, in the physical frame of an
    oblique stack here); every format holds exactly those values."""
    lab = np.zeros((4, 16, 16), np.uint8)
    lab[:, 4:12, 3:11] = 1
    direction = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    direction *= np.sign(np.linalg.det(direction))
    vol = Volume.from_array(lab, spacing=(2.0, 0.7, 0.9), origin=(-101.3, 17.2, 55.1),
                            direction=direction)
    mesh = reconstruct(vol, label=1)
    checked = written_vertices(mesh.vertices)
    assert not np.array_equal(checked, mesh.vertices)  # float64 in memory, rounded on file
    V, F = read_mesh(write_mesh(mesh.vertices, mesh.faces, tmp_path / f"m{ext}"))
    if ext == ".stl":  # triangles stored apart, welded on reading: the same vertex set
        np.testing.assert_array_equal(np.unique(V, axis=0), np.unique(checked, axis=0))
        np.testing.assert_array_equal(V[F], checked[mesh.faces])
    else:
        np.testing.assert_array_equal(V, checked)
        np.testing.assert_array_equal(F, mesh.faces)


def test_a_surface_that_fails_the_contract_exits_2_naming_the_label(tmp_path):
    """Shape-based interpolation of a one-voxel speck encloses 1e-4 of its voxel, no body:
    ``--method sbi`` ends in one line naming the label and the defect, and writes nothing."""
    lab = np.zeros((5, 12, 12), np.uint8)
    lab[2, 5, 5] = 3
    src = tmp_path / "speck.npy"
    np.save(src, lab)
    r = run_cli(src, "-o", tmp_path / "out.ply", "--method", "sbi", "--spacing", "3", "0.8",
                "0.8", cwd=tmp_path)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and "label 3" in line and "no body" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["speck.npy"]
    with pytest.raises(ContractError, match="label 3: the sbi surface is not a valid solid"):
        reconstruct(Volume.from_array(lab, spacing=(3.0, 0.8, 0.8)), label=3, method="sbi")


def test_cap_none_on_a_region_on_one_slice_alone_is_one_clear_error(tmp_path):
    lab = np.zeros((3, 12, 12), np.uint8)
    lab[1, 3:9, 3:9] = 1
    src = tmp_path / "one.npy"
    np.save(src, lab)
    r = run_cli(src, "-o", tmp_path / "out.ply", "--cap", "none", "--spacing", "2", "1", "1",
                cwd=tmp_path)
    assert r.returncode == 2
    assert "one.npy: label 1: with --cap none a region on one slice alone has no surface" \
        in r.stderr and r.stderr.count("\n") == 1


# ---------------------------------------------------------------- every region a body


def _region(kind):
    a = np.zeros((5, 14, 14), np.uint8)
    if kind == "speck":
        a[2, 5, 5] = 1
    elif kind == "line":
        a[2, 5, 2:10] = 1
    elif kind == "diagonal line":
        a[2, np.arange(3, 11), np.arange(3, 11)] = 1
    elif kind == "one slice":
        a[2, 3:9, 3:8] = 1
    elif kind == "ring on one slice":
        a[2, 3:10, 3:10] = 1
        a[2, 4:9, 4:9] = 0
    elif kind == "column":
        a[1:4, 5, 5] = 1
    elif kind == "two-slice column":
        a[1:3, 5, 5] = 1
    elif kind == "line on two slices":
        a[1:3, 5, 2:10] = 1
    return a


@pytest.mark.parametrize("kind", ["speck", "line", "diagonal line", "one slice",
                                  "ring on one slice", "column", "two-slice column",
                                  "line on two slices"])
@pytest.mark.parametrize("method,cap", [("circular", "smooth"), ("circular", "flat"),
                                        ("linear", "flat"), ("parabolic", "smooth")])
def test_every_region_gets_a_body(kind, method, cap):
    lab = _region(kind)
    spacing = (3.0, 0.8, 0.8)
    vol = Volume.from_array(lab, spacing=spacing)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # lofted, not a fallback
        mesh = reconstruct(vol, label=1, method=method, cap=cap)
    assert mesh.info["method"] == method
    # each component against the region (voxels joined through their faces) it sits in
    from scipy import ndimage

    regions, n = ndimage.label(lab)
    vols, centres = components(mesh.vertices, mesh.faces)
    assert len(vols) == n
    # the region whose voxel centres' mean (x, y, z mm) is nearest the component's
    idx = np.arange(1, n + 1)
    mid = np.column_stack([ndimage.mean(np.indices(lab.shape)[axis] * spacing[axis], regions,
                                        idx) for axis in (2, 1, 0)])
    near = np.argmin(np.linalg.norm(centres[:, None] - mid[None], axis=2), axis=1)
    assert sorted(near) == list(range(n))
    voxels = np.bincount(regions.ravel())[1:][near] * np.prod(spacing)
    ratio = vols / voxels
    lo, hi = BODY_FACTOR
    assert np.all((lo < ratio) & (ratio < hi)), ratio
