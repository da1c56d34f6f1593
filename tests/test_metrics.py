"""Mesh metrics: invariant checks, area, volume and curvature (libigl vs pymeshlab), accuracy.

Every figure is checked against a closed form with a stated tolerance, or against a second,
independent computation.
"""

import json

import numpy as np
import pytest
import trimesh
from hypothesis import example, given, settings, HealthCheck
from hypothesis import strategies as st

from slicerecon.mesh import geometry as M_mgeom
from slicerecon.mesh import meshlab as M_mlab
from slicerecon.mesh import checks as M_checks
from slicerecon.measure import geometry as M_geom
from slicerecon.measure import accuracy as M_acc
from slicerecon.measure import angles as M_ang
from slicerecon.measure import report as M_rep
from slicerecon.errors import MethodError, SliceReconError
from slicerecon.errors import MeshError

# --------------------------------------------------------------------------------------
# shapes with closed forms
# --------------------------------------------------------------------------------------

TET_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def cube(side=1.0):
    """Axis-aligned cube ``[0, side]^3``, 8 vertices, 12 outward triangles."""
    t = trimesh.creation.box(extents=(side, side, side))
    V = np.asarray(t.vertices) + side / 2
    return V, np.asarray(t.faces, dtype=np.int64)


def octahedron(a=1.0):
    V = a * np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return V, F


def icosphere(radius=1.0, subdivisions=4, centre=(0.0, 0.0, 0.0)):
    t = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(t.vertices) + np.asarray(centre), np.asarray(t.faces, dtype=np.int64)


def uv_sphere(radius, n_lat, n_lon):
    """Sphere with ``n_lat`` latitude bands and ``n_lon`` meridians, vertices on the sphere."""
    theta = np.arange(1, n_lat) * np.pi / n_lat  # polar angle of the inner rings
    phi = np.arange(n_lon) * 2 * np.pi / n_lon
    T, P = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    V = radius * np.vstack([[0, 0, 1], ring, [0, 0, -1]])
    n_r = n_lat - 1
    j = np.arange(n_lon)
    jn = (j + 1) % n_lon
    top = np.stack([np.zeros(n_lon, int), 1 + j, 1 + jn], 1)
    i = np.arange(n_r - 1)[:, None]
    a, b = 1 + i * n_lon + j, 1 + i * n_lon + jn
    c, d = a + n_lon, b + n_lon
    quads = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3), np.stack([a, d, b], -1).reshape(-1, 3)])
    south = len(V) - 1
    last = 1 + (n_r - 1) * n_lon
    bottom = np.stack([np.full(n_lon, south), last + jn, last + j], 1)
    return V, np.concatenate([top, quads, bottom]).astype(np.int64)


def torus(R, r, nu, nv):
    """Torus of radii R > r, ``nu`` steps round the axis, ``nv`` round the tube.

    Returns V, F and the tube angle theta of each vertex (theta = 0 on the outer equator).
    """
    u = np.arange(nu) * 2 * np.pi / nu
    v = np.arange(nv) * 2 * np.pi / nv
    U, T = np.meshgrid(u, v, indexing="ij")
    V = np.stack([(R + r * np.cos(T)) * np.cos(U), (R + r * np.cos(T)) * np.sin(U), r * np.sin(T)],
                 -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F.astype(np.int64), T.ravel()


def torus_H(R, r, theta):
    return (R + 2 * r * np.cos(theta)) / (2 * r * (R + r * np.cos(theta)))


def torus_K(R, r, theta):
    return np.cos(theta) / (r * (R + r * np.cos(theta)))


def grid_patch(L, n):
    """Flat square ``[0, L]^2`` at z = 0, ``n`` x ``n`` cells, normals +z."""
    x = np.linspace(0, L, n + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = i * (n + 1) + j
    b, c, d = a + (n + 1), a + (n + 2), a + 1
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F.astype(np.int64)


def sdf_sphere_mc(radius=9.7, offset=0.31):
    """Marching cubes of the exact signed distance of a sphere on a 1 mm grid.

    The grid is offset from the centre so that no vertex lands on a grid point (which would
    make skimage produce zero-area triangles).
    """
    from skimage.measure import marching_cubes

    g = np.arange(-13, 14, 1.0) + offset
    Z, Y, X = np.meshgrid(g, g, g, indexing="ij")
    v, f, _, _ = marching_cubes(np.sqrt(X**2 + Y**2 + Z**2) - radius, 0.0)
    V = np.ascontiguousarray(v[:, ::-1] + g[0])
    F = np.ascontiguousarray(f[:, ::-1]).astype(np.int64)  # axis reversal is odd: flip faces
    assert M_mgeom.volume(V, F) > 0
    return V, F


def merge(*meshes):
    Vs, Fs, off = [], [], 0
    for V, F in meshes:
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    return np.vstack(Vs), np.vstack(Fs)


def inradius_defect(V, F):
    """``R - min plane distance``: a convex inscribed mesh lies in the shell ``[R - s, R]``."""
    R = np.linalg.norm(V, axis=1).max()
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return R, R - np.abs(np.einsum("ij,ij->i", n, V[F[:, 0]])).min()


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "V, F, match",
    [
        (np.zeros(9), TET_F, r"V must be \(n, 3\) float; got an array with 1 dimension"),
        (np.zeros((4, 2)), TET_F, r"V must be \(n, 3\) float; got \(4, 2\)"),
        (np.where(TET_V == 1, np.nan, TET_V), TET_F, "V holds NaN"),
        (np.array([["a", "b", "c"]] * 4), TET_F, "V must be .* float; got dtype"),
        (TET_V, TET_F.ravel(), r"F must be \(m, 3\) int; got an array with 1 dimension"),
        (TET_V, np.zeros((2, 4), int), r"F must be \(m, 3\) int; got \(2, 4\)"),
        (TET_V, np.zeros((0, 3), int), "at least one face"),
        (TET_V, TET_F + 0.5, "F must be .* int; got dtype float64"),
        (TET_V, TET_F + 1, r"indices must lie in \[0, 4\) .* got range \[1, 4\]"),
        (TET_V, TET_F - 1, r"got range \[-1, 2\]"),
    ],
)
def test_as_mesh_rejects_bad_input(V, F, match):
    with pytest.raises(MeshError, match=match):
        M_mgeom.as_mesh(V, F)
    with pytest.raises(SliceReconError):  # every public function validates the same way
        M_checks.check_mesh(V, F)


def test_as_mesh_accepts_integral_floats_and_lists():
    V, F = M_mgeom.as_mesh(TET_V.tolist(), TET_F.astype(float))
    assert F.dtype == np.int64 and np.array_equal(F, TET_F)
    assert issubclass(MeshError, ValueError)


@pytest.mark.parametrize("points, match", [
    (np.zeros(3), "1 dimension"), (np.zeros((2, 2)), r"got \(2, 2\)"),
    (np.full((1, 3), np.inf), "NaN or infinite"),
])
def test_points_on_mesh_rejects_bad_points(points, match):
    with pytest.raises(MeshError, match=match):
        M_checks.points_on_mesh(points, TET_V, TET_F)


def test_unknown_backend_lists_the_valid_names():
    for f in (M_geom.surface_area, M_geom.mean_sq_mean_curvature, M_geom.max_sq_mean_curvature):
        with pytest.raises(MethodError, match="backend must be one of igl, meshlab; got 'vtk'"):
            f(TET_V, TET_F, backend="vtk")


def test_surface_distance_rejects_bad_options():
    V, F = octahedron()
    with pytest.raises(SliceReconError, match="density must be a positive"):
        M_acc.surface_distance(V, F, V, F, density=0.0)
    with pytest.raises(SliceReconError, match="density must be a positive"):
        M_acc.surface_distance(V, F, V, F, density=float("nan"))
    with pytest.raises(SliceReconError, match="max_samples must be >= 1"):
        M_acc.surface_distance(V, F, V, F, max_samples=0)
    flat = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    with pytest.raises(MeshError, match="true mesh has zero area"):
        M_acc.surface_distance(V, F, flat, [[0, 1, 2]])
    with pytest.raises(MeshError, match=r"true mesh V must be \(n, 3\)"):
        M_acc.surface_distance(V, F, flat[:, :2], [[0, 1, 2]])


def test_volume_meshlab_refuses_an_open_mesh():
    with pytest.raises(MeshError, match="not watertight"):
        M_geom.volume_meshlab(TET_V, TET_F[:3])


def test_mesh_report_rejects_a_bad_truth():
    with pytest.raises(MeshError, match=r"truth must be a pair \(V_true, F_true\)"):
        M_rep.mesh_report(TET_V, TET_F, truth=TET_V, self_intersections=False)


# --------------------------------------------------------------------------------------
# invariant checks
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, mesh, chi, genus, comps", [
    ("tetrahedron", (TET_V, TET_F), 2, 0, 1),
    ("cube", cube(2.0), 2, 0, 1),
    ("octahedron", octahedron(), 2, 0, 1),
    ("icosphere", icosphere(1.0, 3), 2, 0, 1),
    ("uv sphere", uv_sphere(1.0, 12, 24), 2, 0, 1),
    ("torus", torus(3.0, 1.0, 40, 20)[:2], 0, 1, 1),
    ("sphere + torus", merge(icosphere(1.0, 2, (10, 0, 0)), torus(3.0, 1.0, 30, 15)[:2]), 2, 1, 2),
    ("two tori", merge(torus(3.0, 1.0, 30, 15)[:2], (torus(3.0, 1.0, 30, 15)[0] + 20,
                                                      torus(3.0, 1.0, 30, 15)[1])), 0, 2, 2),
])
def test_closed_meshes_pass_with_their_euler_number(name, mesh, chi, genus, comps):
    V, F = mesh
    c = M_checks.check_mesh(V, F)
    assert c.ok, (name, c.problems())
    assert c.problems() == []
    assert (c.euler_characteristic, c.genus, c.n_components) == (chi, genus, comps)
    assert c.n_edges == 3 * len(F) // 2  # closed triangle mesh: 2E = 3F
    assert c.n_self_intersecting_faces == 0
    assert c.watertight and c.manifold and c.oriented and c.outward


def test_open_mesh_has_boundary_and_no_genus():
    c = M_checks.check_mesh(TET_V, TET_F[:3])
    assert c.n_boundary_edges == 3 and not c.watertight
    assert c.genus is None and c.euler_characteristic == 1  # a disk
    assert c.problems() == ["not watertight: 3 boundary edge(s)"]


def test_one_flipped_face_breaks_orientation_on_its_three_edges():
    V, F = icosphere(1.0, 2)
    F = F.copy()
    F[7] = F[7, ::-1]
    c = M_checks.check_mesh(V, F, self_intersections=False)
    assert c.n_misoriented_edges == 3 and not c.oriented and c.watertight and c.manifold
    assert c.genus is None
    assert any("not consistently oriented: 3 edge(s)" in p for p in c.problems())


def test_inward_mesh_is_oriented_but_not_outward():
    V, F = icosphere(2.0, 2)
    c = M_checks.check_mesh(V, F[:, ::-1], self_intersections=False)
    assert c.oriented and not c.outward
    assert c.signed_volume == pytest.approx(-M_mgeom.volume(V, F), rel=1e-12)
    assert c.problems() == [f"not outward: signed volume {c.signed_volume:.6g} mm^3 is not positive"]


def test_three_faces_on_one_edge_is_not_edge_manifold():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]])
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    c = M_checks.check_mesh(V, F, self_intersections=False)
    assert c.n_nonmanifold_edges == 1 and not c.edge_manifold and not c.watertight
    assert c.n_boundary_edges == 6


def test_bowtie_vertex_is_not_vertex_manifold():
    """Two tetrahedra touching at one vertex: watertight and edge-manifold, one bad vertex."""
    V = np.vstack([TET_V, -TET_V[1:]])  # the mirror image shares vertex 0 (the origin)
    F2 = np.where(TET_F == 0, 0, TET_F + 3)[:, ::-1]  # a reflection: flip to stay outward
    F = np.vstack([TET_F, F2])
    c = M_checks.check_mesh(V, F, self_intersections=False)
    assert c.watertight and c.edge_manifold and c.oriented
    assert c.n_nonmanifold_vertices == 1 and not c.vertex_manifold and not c.ok
    assert c.genus is None and c.n_components == 1
    assert c.signed_volume == pytest.approx(2 / 6, rel=1e-12)
    # libigl's own vertex-manifold test agrees
    import igl
    assert np.flatnonzero(~igl.is_vertex_manifold(F)).tolist() == [0]


def _variants():
    V, F = icosphere(1.0, 2)
    rng = np.random.default_rng(3)
    out = {"closed": (V, F), "open": (V, np.delete(F, rng.choice(len(F), 9, replace=False), 0))}
    Vb = np.vstack([V, V + [3, 0, 0]])
    Fb = np.vstack([F, F + len(V)])
    Fb = np.where(Fb == len(V), 0, Fb)  # weld vertex 0 of the second sphere onto the first: bow-tie
    Vb[len(V)] = V[0]
    out["bowtie"] = (Vb, Fb)
    Fn = np.vstack([F, [[F[0, 0], F[0, 1], len(V)]]])
    out["fin"] = (np.vstack([V, [[0, 0, 5.0]]]), Fn)
    return out


def _igl_vertex_manifold(F, n):
    """libigl's per-vertex verdict, padded to ``n`` vertices: libigl sizes its answer by the
    largest index the faces use, so unreferenced vertices at the end are missing from it."""
    import igl

    ok = np.asarray(igl.is_vertex_manifold(F), dtype=bool).ravel()
    return np.concatenate([ok, np.ones(n - len(ok), dtype=bool)])


@pytest.mark.parametrize("name", ["closed", "open", "bowtie", "fin"])
def test_check_agrees_with_libigl_and_trimesh(name):
    """Independent counts: libigl's manifold tests and trimesh's watertight / winding flags."""
    import igl

    V, F = _variants()[name]
    c = M_checks.check_mesh(V, F, self_intersections=False)
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    assert c.n_nonmanifold_vertices == int(np.count_nonzero(~_igl_vertex_manifold(F, len(V)) & used))
    assert c.edge_manifold == bool(igl.is_edge_manifold(F)[0])
    t = trimesh.Trimesh(V, F, process=False)
    assert c.watertight == t.is_watertight
    assert c.n_unreferenced_vertices == int(np.count_nonzero(~used))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
@example(seed=344)  # deletes the last vertex's faces: libigl's answer is one entry short
def test_check_agrees_with_libigl_and_trimesh_on_damaged_spheres(seed):
    """Delete, flip and duplicate random faces of an icosphere: the boundary, manifold and
    orientation verdicts match libigl (``is_vertex_manifold``, ``is_edge_manifold``) and
    trimesh (``is_watertight``, ``is_winding_consistent``)."""
    import igl

    rng = np.random.default_rng(seed)
    V, F = icosphere(1.0, 1)
    G = F[rng.random(len(F)) > rng.uniform(0, 0.5)]
    G = np.where((rng.random(len(G)) < rng.uniform(0, 0.1))[:, None], G[:, ::-1], G)
    extra = F[rng.integers(0, len(F), rng.integers(0, 4))]
    G = np.vstack([G, extra[:, ::-1] if rng.random() < 0.5 else extra])
    if len(G) == 0:
        return
    c = M_checks.check_mesh(V, G, self_intersections=False)
    used = np.zeros(len(V), bool)
    used[G.ravel()] = True
    assert c.n_nonmanifold_vertices == int(np.count_nonzero(~_igl_vertex_manifold(G, len(used)) & used))
    assert c.edge_manifold == bool(igl.is_edge_manifold(G)[0])
    t = trimesh.Trimesh(V, G, process=False)
    assert c.watertight == t.is_watertight
    if c.edge_manifold:
        assert c.oriented == t.is_winding_consistent


def test_degenerate_duplicate_and_unreferenced_are_counted():
    # split face (1, 2, 3) of the tetrahedron at the midpoint p of its edge (1, 2):
    # still closed and manifold, but (1, 2, p) has zero area
    V = np.vstack([TET_V, [[0.5, 0.5, 0.0]]])
    F = np.vstack([TET_F[:3], [[1, 4, 3], [4, 2, 3], [1, 2, 4]]])
    c = M_checks.check_mesh(V, F, self_intersections=False)
    assert c.watertight and c.manifold and c.oriented
    assert c.n_degenerate_faces == 1
    assert "1 degenerate face(s) of (near) zero area" in c.problems()

    Vc, Fc = cube()
    c = M_checks.check_mesh(np.vstack([Vc, [[9.0, 9, 9]]]), np.vstack([Fc, Fc[4:5, ::-1]]),
                     self_intersections=False)
    assert c.n_duplicate_faces == 1 and c.n_unreferenced_vertices == 1
    assert c.euler_characteristic == 8 - 18 + 13  # the extra face adds no vertex or edge
    assert {"1 duplicate face(s)", "1 unreferenced vertex(es)"} <= set(c.problems())


def _tri_edges_cross(P0, P1, A, B, C):
    """Does segment P0-P1 cross triangle ABC (rows, Moller-Trumbore, closed triangle)?"""
    e1, e2, d = B - A, C - A, P1 - P0
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-14
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    s = P0 - A
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, q)
    t = inv * np.einsum("ij,ij->i", e2, q)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def _self_intersecting_reference(V, F):
    """Faces crossing a face they share no vertex with: one face's edge pierces the other."""
    from scipy.spatial import cKDTree

    T = V[F]
    cen = T.mean(1)
    rad = np.linalg.norm(T - cen[:, None], axis=2).max()
    pairs = cKDTree(cen).query_pairs(2 * rad + 1e-9, output_type="ndarray")
    share = (F[pairs[:, 0], :, None] == F[pairs[:, 1], None, :]).any(axis=(1, 2))
    pairs = pairs[~share]
    hit = np.zeros(len(pairs), bool)
    for a, b in ((0, 1), (1, 0)):
        X, Y = T[pairs[:, a]], T[pairs[:, b]]
        for k in range(3):
            hit |= _tri_edges_cross(X[:, k], X[:, (k + 1) % 3], Y[:, 0], Y[:, 1], Y[:, 2])
    return np.unique(pairs[hit].ravel())


def test_self_intersections_of_two_overlapping_spheres():
    """Two unit spheres 1.2 apart cross on a circle of radius 0.8 in the plane x = 0.6."""
    V, F = merge(icosphere(1.0, 3), icosphere(1.0, 3, (1.2, 0, 0)))
    faces = M_checks.self_intersecting_faces(V, F)
    ref = _self_intersecting_reference(V, F)
    assert faces.size > 0 and np.array_equal(faces, ref)
    # every reported face straddles the circle: within one edge length of it
    edge = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).max()
    P = V[F[faces]].reshape(-1, 3)
    d_circle = np.hypot(P[:, 0] - 0.6, np.hypot(P[:, 1], P[:, 2]) - 0.8)
    assert d_circle.max() <= edge
    c = M_checks.check_mesh(V, F)
    assert c.n_self_intersecting_faces == faces.size
    assert c.watertight and c.manifold and not c.ok
    assert f"self-intersecting: {faces.size} face(s)" in c.problems()
    # apart, no face crosses
    Va, Fa = merge(icosphere(1.0, 3), icosphere(1.0, 3, (2.2, 0, 0)))
    assert M_checks.self_intersecting_faces(Va, Fa).size == 0 and _self_intersecting_reference(Va, Fa).size == 0


def test_self_intersection_of_a_pierced_tetrahedron():
    """A long thin triangle through the tetrahedron pierces exactly two of its faces."""
    V = np.vstack([TET_V, [[0.2, 0.2, -1.0], [0.2, 0.25, 2.0], [0.25, 0.2, 2.0]]])
    F = np.vstack([TET_F, [[4, 5, 6]]])
    faces = M_checks.self_intersecting_faces(V, F)
    # the spike enters through the base z = 0 (face 0) and leaves through x + y + z = 1 (face 3)
    assert faces.tolist() == [0, 3, 4]
    assert np.array_equal(faces, _self_intersecting_reference(V, F))
    assert M_checks.check_mesh(V, F, self_intersections=False).n_self_intersecting_faces is None


def test_self_intersection_rules_for_faces_that_share_vertices():
    """Sharing one vertex and crossing elsewhere counts; only touching at the shared vertex
    does not; a fold flat across a shared edge counts, a flat hinge does not; an exact
    duplicate is not reported here (check_mesh counts duplicates on their own)."""
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0], [1, 0.5, -1], [0.5, 1, 1]])
    assert M_checks.self_intersecting_faces(V, [[0, 1, 2], [0, 3, 4]]).tolist() == [0, 1]
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0], [1, 1, 1], [-1, -1, 1]])
    assert M_checks.self_intersecting_faces(V, [[0, 1, 2], [0, 3, 4]]).size == 0
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, 0.5, 0], [0.5, -1, 0]])
    assert M_checks.self_intersecting_faces(V, [[0, 1, 2], [1, 0, 3]]).tolist() == [0, 1]  # folded
    assert M_checks.self_intersecting_faces(V, [[0, 1, 2], [1, 0, 4]]).size == 0  # flat hinge
    assert M_checks.self_intersecting_faces(V, [[0, 1, 2], [0, 1, 2]]).size == 0
    assert M_checks.check_mesh(V, [[0, 1, 2], [0, 1, 2]]).n_duplicate_faces == 1


@pytest.mark.parametrize("other, meets", [
    ([[0.5, 0.5, 0], [0.5, 0.5, 1], [1, 0.5, 1]], True),      # a vertex on the face
    ([[0.5, 0.5, 0], [1.5, 0.2, 0], [1, 0.5, 1]], True),      # an edge lying in it
    ([[0.5, 0.5, 0], [1.2, 0.2, 0], [0.8, 0.5, 0]], True),    # coplanar, inside it
    ([[0.5, 0.5, 1e-9], [1.2, 0.2, 1e-9], [1, 0.5, 1]], False),  # an edge just above it
    ([[3.0, 3, 0], [4, 3, 0], [3, 4, 0]], False),             # coplanar, apart
])
def test_self_intersection_counts_contact_exactly(other, meets):
    """The test is exact: faces that share no vertex and only touch, or overlap in one
    plane, meet (the surface is not embedded there), and a gap of 1e-9 is a gap.  Two
    pieces of a loft that touch on a slice plane are found so (a hole's flat lid on the
    plane where its shell's wall ends)."""
    V = np.vstack([[[0.0, 0, 0], [2, 0, 0], [0, 2, 0]], other])
    got = M_checks.self_intersecting_faces(V, [[0, 1, 2], [3, 4, 5]]).tolist()
    assert got == ([0, 1] if meets else [])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_check_is_invariant_under_relabelling_and_rigid_motion(seed):
    rng = np.random.default_rng(seed)
    V, F = torus(3.0, 1.0, 16, 8)[:2]
    pv = rng.permutation(len(V))
    inv = np.argsort(pv)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))  # a rotation, not a reflection
    V2 = (V[pv] @ Q.T) + rng.normal(size=3) * 10
    F2 = np.roll(inv[F][rng.permutation(len(F))], rng.integers(3), axis=1)
    a = M_checks.check_mesh(V, F, self_intersections=False).as_dict()
    b = M_checks.check_mesh(V2, F2, self_intersections=False).as_dict()
    assert b.pop("signed_volume") == pytest.approx(a.pop("signed_volume"), rel=1e-9)
    assert b.pop("min_thickness") == pytest.approx(a.pop("min_thickness"), rel=1e-9)
    assert a == b


def test_points_on_mesh_exact_distances():
    V, F = cube(2.0)
    P = np.array([[1.0, 1.0, 2.0], [1.0, 1.0, 5.0], [3.0, 3.0, 1.0], [4.0, 5.0, 2.0 + 12.0],
                  [1.0, 1.0, 1.0]])
    expect = [0.0, 3.0, np.sqrt(2.0), np.sqrt(4 + 9 + 144), 1.0]
    np.testing.assert_allclose(M_checks.points_on_mesh(P, V, F), expect, atol=1e-12)
    assert M_checks.points_on_mesh(np.zeros((0, 3)), V, F).shape == (0,)
    # vertices lie on their own mesh
    Vs, Fs = icosphere(5.0, 3)
    assert M_checks.points_on_mesh(Vs, Vs, Fs).max() < 1e-12


# --------------------------------------------------------------------------------------
# area and volume
# --------------------------------------------------------------------------------------


def test_area_and_volume_of_polyhedra():
    assert M_mgeom.area(TET_V, TET_F) == pytest.approx(1.5 + np.sqrt(3) / 2, rel=1e-15)
    assert M_mgeom.volume(TET_V, TET_F) == pytest.approx(1 / 6, rel=1e-14)
    V, F = cube(2.0)
    assert M_mgeom.area(V, F) == pytest.approx(24.0, rel=1e-15)
    assert M_mgeom.volume(V, F) == pytest.approx(8.0, rel=1e-14)
    assert M_mgeom.volume(V + 1e3, F) == pytest.approx(8.0, rel=1e-12)  # closed: origin-free
    assert M_mgeom.volume(V, F[:, ::-1]) == pytest.approx(-8.0, rel=1e-14)
    Vo, Fo = octahedron(3.0)
    assert M_mgeom.volume(Vo, Fo) == pytest.approx(4 / 3 * 27, rel=1e-14)
    assert M_mgeom.area(Vo, Fo) == pytest.approx(4 * np.sqrt(3) * 9, rel=1e-14)  # 8 faces of side 3 sqrt 2


#: The three ways of computing the area: numpy (the loft's), libigl and pymeshlab.
AREAS = {"numpy": M_mgeom.area, "igl": M_geom.area_igl, "meshlab": M_geom.area_meshlab}


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 40), m=st.integers(1, 60))
def test_area_numpy_igl_and_meshlab_agree_on_any_triangle_soup(seed, n, m):
    """Three independent sums (numpy cross products, libigl ``doublearea``, pymeshlab's
    selection area) agree to 1e-12 relative on any soup, degenerate faces included (observed
    at most 6e-16 over 300 seeds); ``surface_area`` hands each backend to its library."""
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(n, 3)) * rng.uniform(0.1, 100)
    F = rng.integers(0, n, size=(m, 3))
    a, b, c = (f(V, F) for f in AREAS.values())
    assert b == pytest.approx(c, rel=1e-12, abs=1e-14 * max(1.0, a))
    assert a == pytest.approx(b, rel=1e-12, abs=1e-14 * max(1.0, a))
    assert M_geom.surface_area(V, F, backend="meshlab") == c and M_geom.surface_area(V, F) == b
    assert M_geom.surface_area(V, F, backend="igl") == b


def test_igl_area_is_libigl_and_meshlab_area_is_pymeshlab(monkeypatch):
    """Each backend really is its library: with ``igl.doublearea`` or pymeshlab's selection
    area made wrong, only the backend that uses it changes."""
    import igl
    import pymeshlab

    V, F = icosphere(3.0, 3)
    a = {b: M_geom.surface_area(V, F, backend=b) for b in M_geom.BACKENDS}
    real = igl.doublearea
    monkeypatch.setattr(igl, "doublearea", lambda *args: 2 * real(*args))
    assert M_geom.surface_area(V, F, backend="igl") == pytest.approx(2 * a["igl"], rel=1e-15)
    assert M_geom.surface_area(V, F, backend="meshlab") == a["meshlab"]
    monkeypatch.undo()
    real_sel = pymeshlab.MeshSet.get_area_and_perimeter_of_selection

    def doubled(ms):
        out = dict(real_sel(ms))
        out["selected_surface_area"] *= 2
        return out

    monkeypatch.setattr(pymeshlab.MeshSet, "get_area_and_perimeter_of_selection", doubled)
    assert M_geom.surface_area(V, F, backend="meshlab") == pytest.approx(2 * a["meshlab"], rel=1e-15)
    assert M_geom.surface_area(V, F, backend="igl") == a["igl"]


@pytest.mark.parametrize("mesh", [cube(2.0), icosphere(3.0, 3), torus(3.0, 1.0, 60, 30)[:2],
                                  sdf_sphere_mc()], ids=["cube", "icosphere", "torus", "mc"])
def test_volume_and_area_igl_and_meshlab_agree(mesh):
    """libigl and pymeshlab agree on the area to 1e-12 relative (observed at most 4e-15
    here, 6e-14 on the 180 x 90 uv sphere), numpy and pymeshlab on the volume to 1e-12
    (observed 2e-15), and libigl's Voronoi vertex areas sum to libigl's area.  Each shape's
    closed form is checked, backend by backend, in the tests that follow."""
    V, F = mesh
    assert M_mgeom.volume(V, F) == pytest.approx(M_geom.volume_meshlab(V, F), rel=1e-12)
    assert M_geom.area_igl(V, F) == pytest.approx(M_geom.area_meshlab(V, F), rel=1e-12)
    assert M_geom.vertex_areas(V, F).sum() == pytest.approx(M_geom.area_igl(V, F), rel=1e-12)


@pytest.mark.parametrize("way", list(AREAS))
def test_area_of_polyhedra_by_each_library(way):
    """Exact areas: the unit right-corner tetrahedron 3/2 + sqrt(3)/2, the cube of side 2
    24, the octahedron of circumradius 3 36 sqrt(3), to 1e-14 relative."""
    f = AREAS[way]
    assert f(TET_V, TET_F) == pytest.approx(1.5 + np.sqrt(3) / 2, rel=1e-14)
    assert f(*cube(2.0)) == pytest.approx(24.0, rel=1e-14)
    assert f(*octahedron(3.0)) == pytest.approx(4 * np.sqrt(3) * 9, rel=1e-14)


@pytest.mark.parametrize("sphere", [icosphere(10.0, 5), uv_sphere(10.0, 90, 180)], ids=["ico", "uv"])
def test_sphere_area_and_volume_within_the_inscribed_shell(sphere):
    """A convex mesh with its vertices on the sphere lies in the shell [R - s, R], where s is
    R minus the smallest plane distance of a face, so its area and volume lie between those
    of the two balls (monotone under inclusion for convex bodies).  Each area (numpy,
    libigl, pymeshlab) and each volume (numpy, pymeshlab) is checked on its own: the shell
    is 2e-3 relative thick, so a wrong backend fails it."""
    V, F = sphere
    R, s = inradius_defect(V, F)
    assert R == pytest.approx(10.0, rel=1e-12) and 0 < s < 0.01
    for f in AREAS.values():
        assert 4 * np.pi * (R - s) ** 2 <= f(V, F) <= 4 * np.pi * R**2
    for f in (M_mgeom.volume, M_geom.volume_meshlab):
        assert 4 / 3 * np.pi * (R - s) ** 3 <= f(V, F) <= 4 / 3 * np.pi * R**3


@pytest.mark.parametrize("nu, nv", [(120, 60), (240, 120)])
def test_torus_area_and_volume_to_second_order(nu, nv):
    """Leading-order chord errors: area -(pi^2/6)(1/nu^2 + 1/nv^2), volume -(pi^2/6)/nu^2
    -(2 pi^2/3)/nv^2 relative (polygon perimeter and polygon area of inscribed n-gons); we
    allow twice that, which still fails any first-order or O(1) mistake.  Each library's
    area and volume on its own."""
    R, r = 3.0, 1.0
    V, F, _ = torus(R, r, nu, nv)
    ea = np.pi**2 / 6 * (1 / nu**2 + 1 / nv**2)
    ev = np.pi**2 / 6 / nu**2 + 2 * np.pi**2 / 3 / nv**2
    for f in AREAS.values():
        assert -2 * ea < f(V, F) / (4 * np.pi**2 * R * r) - 1 < 0
    for f in (M_mgeom.volume, M_geom.volume_meshlab):
        assert -2 * ev < f(V, F) / (2 * np.pi**2 * R * r**2) - 1 < 0


# --------------------------------------------------------------------------------------
# curvature
# --------------------------------------------------------------------------------------


def test_sphere_curvature_per_vertex_both_libraries():
    """Icosphere R = 2 (5120 faces): the cotangent H is 1/R to 1e-5 relative at every
    vertex (observed 9e-6); the angle-defect K is 1/R^2 to 2e-3 relative (observed 1.4e-3:
    the mixed area is not the exact Voronoi area of the sphere); libigl and pymeshlab agree
    per vertex to 1e-6 relative on H (pymeshlab keeps per-vertex scalars in single
    precision) and to 1e-3 on K."""
    R = 2.0
    V, F = icosphere(R, 4)
    Hi, Hm = M_geom.mean_curvature_igl(V, F), M_geom.mean_curvature_meshlab(V, F)
    Ki, Km = M_geom.gaussian_curvature_igl(V, F), M_geom.gaussian_curvature_meshlab(V, F)
    np.testing.assert_allclose(Hi, 1 / R, rtol=1e-5)
    np.testing.assert_allclose(Hm, 1 / R, rtol=1e-5)
    np.testing.assert_allclose(Hi, Hm, rtol=1e-6)
    np.testing.assert_allclose(Ki, 1 / R**2, rtol=2e-3)
    np.testing.assert_allclose(Km, 1 / R**2, rtol=2e-3)
    np.testing.assert_allclose(Ki, Km, rtol=1e-3)
    # the measures of section 5.3
    assert M_geom.mean_sq_mean_curvature(V, F) == pytest.approx(1 / R**2, rel=2e-5)
    assert M_geom.mean_sq_mean_curvature(V, F, backend="meshlab") == pytest.approx(1 / R**2, rel=2e-5)
    assert M_geom.max_sq_mean_curvature(V, F) == pytest.approx(1 / R**2, rel=2e-5)
    assert M_geom.max_sq_mean_curvature(V, F, backend="meshlab") == pytest.approx(1 / R**2, rel=2e-5)
    # sign convention: positive with outward faces, negative when turned inward
    np.testing.assert_allclose(M_geom.mean_curvature_igl(V, F[:, ::-1]), -Hi, rtol=1e-12)
    np.testing.assert_allclose(M_geom.mean_curvature_meshlab(V, F[:, ::-1]), -Hm, rtol=1e-6)


@pytest.mark.parametrize("R, r", [(3.0, 1.0), (1.5, 1.0)])
def test_torus_curvature_per_vertex_both_libraries(R, r):
    """Torus, closed forms H = (R + 2 r cos t) / (2 r (R + r cos t)) and
    K = cos t / (r (R + r cos t)).  The cotangent operators converge at second order on
    this regular grid: we allow 2 h^2 / r^3 for H and 3 h^2 / r^4 for K (h the longest edge;
    observed at most 0.14 h^2 and 0.2 h^2), and check that doubling the resolution
    divides the error by at least 3.  libigl and pymeshlab agree per vertex on H to 1e-6
    (single-precision scalars in pymeshlab)."""
    errs = []
    for nu, nv in ((100, 50), (200, 100)):
        V, F, th = torus(R, r, nu, nv)
        h = np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2).max()
        Hi, Hm = M_geom.mean_curvature_igl(V, F), M_geom.mean_curvature_meshlab(V, F)
        Ki, Km = M_geom.gaussian_curvature_igl(V, F), M_geom.gaussian_curvature_meshlab(V, F)
        H, K = torus_H(R, r, th), torus_K(R, r, th)
        for got in (Hi, Hm):
            assert np.abs(got - H).max() <= 2 * h**2 / r**3
        for got in (Ki, Km):
            assert np.abs(got - K).max() <= 3 * h**2 / r**4
        np.testing.assert_allclose(Hi, Hm, atol=1e-6 * np.abs(H).max())
        errs.append((np.abs(Hi - H).max(), np.abs(Ki - K).max()))
    assert errs[0][0] / errs[1][0] >= 3 and errs[0][1] / errs[1][1] >= 3
    if R < 2 * r:  # the inner equator is saddle-dominated: H < 0 there
        inner = np.isclose(th, np.pi)
        assert np.all(Hi[inner] < 0) and np.all(Hm[inner] < 0)


def test_torus_mean_and_max_squared_mean_curvature():
    """Willmore energy of a torus of revolution: int H^2 dA = pi^2 (R/r) / sqrt(1 - r^2/R^2),
    so the area-weighted mean of H^2 is 1 / (4 r^2 sqrt(1 - r^2/R^2)); the largest H^2 is
    on the outer equator, ((R + 2r) / (2r (R + r)))^2.  On the 100 x 50 grid both backends
    match to 1e-4 and 1e-3 relative (observed 1.9e-5 and 1.9e-4; an unweighted mean of H^2
    would be 10 % off)."""
    R, r = 3.0, 1.0
    V, F, _ = torus(R, r, 100, 50)
    mean_sq = 1 / (4 * r**2 * np.sqrt(1 - r**2 / R**2))
    max_sq = ((R + 2 * r) / (2 * r * (R + r))) ** 2
    for b in ("igl", "meshlab"):
        assert M_geom.mean_sq_mean_curvature(V, F, backend=b) == pytest.approx(mean_sq, rel=1e-4)
        assert M_geom.max_sq_mean_curvature(V, F, backend=b) == pytest.approx(max_sq, rel=1e-3)


def test_gauss_bonnet_is_exact():
    """The angle defects sum to 2 pi chi to round-off, whatever the vertex positions."""
    rng = np.random.default_rng(0)
    V, F = icosphere(1.0, 3)
    cases = [((V, F), 2), ((V + rng.normal(scale=0.02, size=V.shape), F), 2),
             (torus(3.0, 1.0, 50, 25)[:2], 0),
             (merge(torus(3.0, 1.0, 20, 10)[:2], (V + [9, 0, 0], F)), 2)]
    for (Vc, Fc), chi in cases:
        assert M_checks.check_mesh(Vc, Fc, self_intersections=False).euler_characteristic == chi
        total = M_geom.gaussian_curvature_igl(Vc, Fc, integrated=True).sum()
        assert abs(total - 2 * np.pi * chi) < 1e-9
        # pointwise curvature times the mixed area gives back the defects
        A = M_geom.vertex_areas(Vc, Fc)
        assert np.sum(M_geom.gaussian_curvature_igl(Vc, Fc) * A) == pytest.approx(2 * np.pi * chi, abs=1e-9)


def test_marching_cubes_sphere_curvature_in_area_weighted_mean():
    """Marching cubes of a sphere's distance field, R = 9.7 mm, 1 mm voxels: per-vertex H is
    noisy (slivers), but the area-weighted mean of H is 1/R within 0.5 % (observed 0.07 %),
    the area-weighted mean of H^2 is 1/R^2 within 5 % (observed 3 %), and the two libraries
    agree on both means to 1e-6 relative."""
    R = 9.7
    V, F = sdf_sphere_mc(R)
    assert M_checks.check_mesh(V, F).ok
    A = M_geom.vertex_areas(V, F)
    Hi, Hm = M_geom.mean_curvature_igl(V, F), M_geom.mean_curvature_meshlab(V, F)
    mi, mm = np.sum(A * Hi) / A.sum(), np.sum(A * Hm) / A.sum()
    assert mi == pytest.approx(1 / R, rel=5e-3) and mm == pytest.approx(mi, rel=1e-6)
    qi = M_geom.mean_sq_mean_curvature(V, F)
    qm = M_geom.mean_sq_mean_curvature(V, F, backend="meshlab")
    assert qi == pytest.approx(1 / R**2, rel=5e-2) and qm == pytest.approx(qi, rel=1e-6)
    Ki, Km = M_geom.gaussian_curvature_igl(V, F), M_geom.gaussian_curvature_meshlab(V, F)
    assert np.sum(A * Ki) / A.sum() == pytest.approx(1 / R**2, rel=1e-2)
    assert np.sum(A * Km) / A.sum() == pytest.approx(np.sum(A * Ki) / A.sum(), rel=1e-3)
    # the maximum of H^2 is a per-vertex extreme: the libraries agree on it too
    assert M_geom.max_sq_mean_curvature(V, F, backend="meshlab") == pytest.approx(
        M_geom.max_sq_mean_curvature(V, F), rel=1e-5)


def test_curvature_measures_scale_as_inverse_square_length():
    V, F = torus(3.0, 1.0, 40, 20)[:2]
    for f in (M_geom.mean_sq_mean_curvature, M_geom.max_sq_mean_curvature):
        assert f(V * 2.5, F) == pytest.approx(f(V, F) / 2.5**2, rel=1e-12)
    assert M_geom.surface_area(V * 2.5, F) == pytest.approx(M_geom.surface_area(V, F) * 2.5**2, rel=1e-12)


def test_unreferenced_vertices_get_nan_curvature_and_leave_measures_alone():
    V, F = icosphere(2.0, 3)
    V2 = np.vstack([V, [[50.0, 0, 0]]])
    for f in (M_geom.mean_curvature_igl, M_geom.mean_curvature_meshlab, M_geom.gaussian_curvature_igl,
              M_geom.gaussian_curvature_meshlab):
        out = f(V2, F)
        assert np.isnan(out[-1]) and np.all(np.isfinite(out[:-1]))
    assert M_geom.gaussian_curvature_igl(V2, F, integrated=True)[-1] == 0.0
    for b in ("igl", "meshlab"):
        assert M_geom.mean_sq_mean_curvature(V2, F, backend=b) == M_geom.mean_sq_mean_curvature(V, F, backend=b)
        assert M_geom.max_sq_mean_curvature(V2, F, backend=b) == M_geom.max_sq_mean_curvature(V, F, backend=b)


# --------------------------------------------------------------------------------------
# accuracy against a ground truth
# --------------------------------------------------------------------------------------


def test_concentric_spheres_are_half_a_millimetre_apart():
    """Icospheres of radii 10 and 10.5: every directed distance lies in
    [0.5 - s_out, 0.5 + s_in] where s is each mesh's inscribed-shell defect (both convex,
    star-shaped about the centre)."""
    Va, Fa = icosphere(10.0, 5)
    Vb, Fb = icosphere(10.5, 5)
    _, sa = inradius_defect(Va, Fa)
    _, sb = inradius_defect(Vb, Fb)
    d = M_acc.surface_distance(Va, Fa, Vb, Fb, density=2.0)
    lo, hi = 0.5 - sb, 0.5 + sa
    for k in ("mean", "rms", "hd95", "hausdorff", "mean_to_true", "mean_from_true",
              "hd95_to_true", "hd95_from_true"):
        assert lo <= d[k] <= hi, (k, d[k], lo, hi)
    assert hi - lo < 0.01
    assert d["volume_error"] == pytest.approx(M_mgeom.volume(Va, Fa) - M_mgeom.volume(Vb, Fb), rel=1e-12)
    assert d["rel_volume_error"] == pytest.approx(10**3 / 10.5**3 - 1, abs=3 * max(sa, sb) / 10)
    assert d["n_samples"] == int(np.ceil(2.0 * M_mgeom.area(Va, Fa)))


def test_hd95_is_the_larger_directed_percentile_not_the_pooled_one():
    """Truth = the sphere of radius 10 plus a sphere of radius 3 centred 30 mm away (8 % of
    its area).  Surface -> truth distances are all 0; truth -> surface ones are 0 on the big
    sphere and in [17, 23 + s] on the small one, so the truth's directed 95th percentile lies
    in that range, whereas the pooled 95th percentile (4 % of the union is far) would be 0."""
    Va, Fa = icosphere(10.0, 4)
    Vt, Ft = merge((Va, Fa), icosphere(3.0, 3, (30.0, 0, 0)))
    _, s = inradius_defect(Va, Fa)
    d = M_acc.surface_distance(Va, Fa, Vt, Ft, density=2.0)
    assert d["mean_to_true"] < 1e-9 and d["hd95_to_true"] < 1e-9
    assert 17.0 <= d["hd95_from_true"] <= 23.0 + s
    assert d["hd95"] == d["hd95_from_true"]
    assert 23.0 - 1e-9 <= d["hausdorff"] <= 23.0 + s
    # the symmetric mean is the mean over the union of both sample sets
    ns, nt = d["n_samples"], d["n_samples_true"]
    assert d["mean"] == pytest.approx((ns * d["mean_to_true"] + nt * d["mean_from_true"]) / (ns + nt),
                                      rel=1e-12)
    # the truth's far samples are 8 % of its area: its directed mean is 8 % of [17, 23 + s],
    # give or take 5 binomial standard deviations of the share of samples on the small sphere
    p = 9.0 / 109.0
    share = 5 * np.sqrt(p * (1 - p) / nt)
    assert 17.0 * (p - share) <= d["mean_from_true"] <= (23.0 + s) * (p + share)


def test_a_mesh_is_at_distance_zero_from_itself():
    V, F = torus(3.0, 1.0, 60, 30)[:2]
    d = M_acc.surface_distance(V, F, V, F, density=20.0)
    for k in ("mean", "rms", "hd95", "hausdorff"):
        assert d[k] < 1e-9
    assert d["volume_error"] == 0.0 and d["rel_volume_error"] == 0.0


def test_translated_patch_closed_form():
    """Square [0, L]^2 against itself moved by (t, 0, h): a point with x < t is
    sqrt((t - x)^2 + h^2) from the other patch, every other point h.  So the directed mean
    is ((L - t) h + int_0^t sqrt(u^2 + h^2) du) / L, the same both ways; the 95th percentile
    is sqrt((t - 0.05 L)^2 + h^2); the Hausdorff distance sqrt(t^2 + h^2) is reached at
    corner vertices.  Tolerances: 5 standard errors of the sample mean (distances span
    [h, sqrt(t^2 + h^2)]) and of the sample quantile."""
    L, t, h, dens = 10.0, 2.0, 1.0, 400.0
    V, F = grid_patch(L, 10)
    d = M_acc.surface_distance(V, F, V + [t, 0, h], F, density=dens)
    n = L * L * dens
    u = np.linspace(0, t, 200001)
    integral = np.trapezoid(np.sqrt(u**2 + h**2), u)
    mean = ((L - t) * h + integral) / L
    spread = np.sqrt(t**2 + h**2) - h
    assert d["n_samples"] == d["n_samples_true"] == n
    assert d["mean_to_true"] == pytest.approx(mean, abs=5 * spread / 2 / np.sqrt(n))
    assert d["mean_from_true"] == pytest.approx(mean, abs=5 * spread / 2 / np.sqrt(n))
    assert d["mean"] == pytest.approx(mean, abs=5 * spread / 2 / np.sqrt(2 * n))
    q = np.sqrt((t - 0.05 * L) ** 2 + h**2)
    q_se = np.sqrt(0.05 * 0.95 / n) * L  # standard error of the quantile in x, and dq/dx < 1
    assert d["hd95"] == pytest.approx(q, abs=5 * q_se)
    assert d["hausdorff"] == pytest.approx(np.sqrt(t**2 + h**2), rel=1e-12)
    # without the vertices the maximum is over the samples: below the corner value, not far
    d2 = M_acc.surface_distance(V, F, V + [t, 0, h], F, density=dens, include_vertices=False)
    assert np.sqrt(t**2 + h**2) - 0.05 < d2["hausdorff"] < np.sqrt(t**2 + h**2)
    assert {k: v for k, v in d2.items() if k != "hausdorff"} == {
        k: v for k, v in d.items() if k != "hausdorff"}
    assert d["volume_true"] == 0.0 and d["rel_volume_error"] is None
    assert min(d["mean"], d["rms"], d["hd95"]) >= h - 1e-12


def test_surface_distance_is_symmetric_and_deterministic():
    Va, Fa = icosphere(5.0, 3)
    Vb, Fb = torus(4.0, 1.5, 40, 20)[:2]
    ab = M_acc.surface_distance(Va, Fa, Vb, Fb, seed=7)
    ba = M_acc.surface_distance(Vb, Fb, Va, Fa, seed=7)
    for k in ("mean", "rms", "hd95", "hausdorff"):
        assert ab[k] == pytest.approx(ba[k], rel=1e-12)
    assert ab["mean_to_true"] == ba["mean_from_true"] and ab["hd95_to_true"] == ba["hd95_from_true"]
    assert ab["volume_error"] == -ba["volume_error"]
    assert M_acc.surface_distance(Va, Fa, Vb, Fb, seed=7) == ab
    other = M_acc.surface_distance(Va, Fa, Vb, Fb, seed=8)
    assert other["mean"] != ab["mean"] and other["mean"] == pytest.approx(ab["mean"], rel=0.05)


def test_sample_cap_lowers_the_density_and_says_so():
    V, F = icosphere(10.0, 3)
    d = M_acc.surface_distance(V, F, V * 1.1, F, density=10.0, max_samples=1000)
    assert d["n_samples"] == d["n_samples_true"] == 1000
    assert d["density_used"] == pytest.approx(1000 / M_mgeom.area(V, F), rel=1e-12)
    assert d["density_used_true"] == pytest.approx(1000 / M_mgeom.area(V * 1.1, F), rel=1e-12)


def test_distances_to_measures_the_samples_then_the_vertices():
    """Points above the flat patch z = 0 (inside its square) are |z| from it."""
    V, F = grid_patch(10.0, 4)
    S = np.array([[1.0, 2.0, 1.0], [3.0, 3.0, -2.0]])
    verts = np.array([[5.0, 5.0, 3.0]])
    assert np.allclose(M_acc._distances_to(S, verts, V, F), [1.0, 2.0, 3.0], rtol=0, atol=1e-12)
    assert np.allclose(M_acc._distances_to(S, None, V, F), [1.0, 2.0], rtol=0, atol=1e-12)


def test_distance_summary_uses_the_samples_and_the_vertices_only_for_the_maximum():
    """d_st = samples [1, 2, 3] and a vertex at 10; d_ts = samples [0, 4]: the union of the
    samples has mean 2 and RMS sqrt(6); the directed 95th percentiles (linear) are 2.9 and
    3.8; the Hausdorff maximum is the vertex's 10."""
    d = M_acc._distance_summary(np.array([1.0, 2.0, 3.0, 10.0]), np.array([0.0, 4.0]), 3, 2)
    assert list(d) == ["mean", "rms", "hd95", "hausdorff", "mean_to_true", "mean_from_true",
                       "hd95_to_true", "hd95_from_true"]
    assert d["mean"] == pytest.approx(2.0, rel=1e-15)
    assert d["rms"] == pytest.approx(np.sqrt(6.0), rel=1e-15)
    assert d["hd95_to_true"] == pytest.approx(2.9, rel=1e-15)
    assert d["hd95_from_true"] == pytest.approx(3.8, rel=1e-15)
    assert d["hd95"] == d["hd95_from_true"] and d["hausdorff"] == 10.0
    assert d["mean_to_true"] == d["mean_from_true"] == 2.0
    assert all(type(v) is float for v in d.values())


def test_volume_errors_and_sampling_summary():
    Va, Fa = icosphere(2.0, 2)
    Vp, Fp = grid_patch(3.0, 2)
    v = M_mgeom.volume(Va, Fa)
    e = M_acc._volume_errors(Va, Fa, Va * 2.0, Fa)
    assert e["volume_error"] == v - 8.0 * v and e["abs_volume_error"] == -e["volume_error"]
    assert e["rel_volume_error"] == pytest.approx(-7.0 / 8.0, rel=1e-14)
    open_ = M_acc._volume_errors(Va, Fa, Vp, Fp)  # an open patch has no volume: no ratio
    assert open_["volume_true"] == 0.0 and open_["rel_volume_error"] is None
    assert M_acc._sampling_summary(10, 30, 4.0, 12.0) == {
        "n_samples": 10, "n_samples_true": 30, "density_used": 2.5, "density_used_true": 2.5}


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("lo, hi, p95, outside", [(-5.0, 5.0, 4.5, 0.5), (-2.0, 7.0, 7.0, 0.55)])
def test_band_floor_closed_form_on_a_sphere(lo, hi, p95, outside):
    """On a sphere the height along any axis is uniform by area (Archimedes), so the
    distance to the band has a closed-form distribution: for the band [-5, 5] of a radius
    10 sphere the 95th percentile is 0.95 R - 5 = 4.5 with half the area outside; for
    [-2, 7], P(d > x) = (8 - x) / 20 above x = 3 gives 7, with 11/20 outside."""
    m = trimesh.creation.icosphere(subdivisions=5, radius=10.0)
    axis = _unit([1.0, -2.0, 2.0])
    R = trimesh.transformations.rotation_matrix(0.7, [0.3, 0.4, -1.0])[:3, :3]
    for V, n in ((m.vertices, (0.0, 0.0, 1.0)), (m.vertices @ R.T, R @ axis)):
        f = M_acc.band_floor(V, m.faces, lo, hi, normal=n, density=8.0)
        assert f["hd95_floor"] == pytest.approx(p95, abs=0.08)
        assert f["outside"] == pytest.approx(outside, abs=0.02)
        assert max(10.0 - hi, lo + 10.0) - 0.1 < f["max_floor"] <= max(10.0 - hi, lo + 10.0)


def test_band_floor_bounds_surfaces_in_the_band_and_a_clipped_truth_reaches_it():
    """The sphere cut to the band and closed with flat lids attains the floor (a sample
    outside the band is |z| - b from the lid straight above it, one inside is on the
    surface); other surfaces in the band never go below it: a shifted sphere cut the same
    way, or a shrunk one, also has lids over the samples that set the percentile and
    reaches it; one whose lids stop 1 mm short of the band's ends stays 1 mm above it."""
    truth = trimesh.creation.icosphere(subdivisions=4, radius=10.0)
    lo, hi = -4.0, 6.0

    def clipped(m, margin=0.0):
        m = trimesh.intersections.slice_mesh_plane(m, [0, 0, 1], [0, 0, lo + margin], cap=True)
        return trimesh.intersections.slice_mesh_plane(m, [0, 0, -1], [0, 0, hi - margin], cap=True)

    floor = M_acc.band_floor(truth.vertices, truth.faces, lo, hi, seed=3)["hd95_floor"]
    cut = clipped(truth)
    d = M_acc.surface_distance(cut.vertices, cut.faces, truth.vertices, truth.faces, seed=3)
    assert d["hd95_from_true"] == pytest.approx(floor, abs=1e-9)
    assert d["hd95"] >= floor - 1e-9
    for scale, shift in ((0.9, 0.0), (1.0, 1.5), (0.8, -1.0)):
        other = clipped(trimesh.Trimesh(truth.vertices * scale + [0, 0, shift], truth.faces))
        assert np.ptp(other.vertices[:, 2]) <= hi - lo + 1e-9
        e = M_acc.surface_distance(other.vertices, other.faces, truth.vertices, truth.faces, seed=3)
        assert e["hd95_from_true"] >= floor - 1e-9
    short = clipped(truth, margin=1.0)
    e = M_acc.surface_distance(short.vertices, short.faces, truth.vertices, truth.faces, seed=3)
    assert e["hd95_from_true"] == pytest.approx(floor + 1.0, abs=0.02)


@pytest.mark.parametrize("kw", [dict(lo=2.0, hi=1.0), dict(lo=np.nan, hi=1.0),
                                dict(normal=(0.0, 0.0, 0.0)), dict(normal=(1.0, 0.0)),
                                dict(density=0.0), dict(max_samples=0)])
def test_band_floor_rejects_bad_options(kw):
    m = trimesh.creation.icosphere(subdivisions=2, radius=3.0)
    args = {"lo": -1.0, "hi": 1.0, **kw}
    lo, hi = args.pop("lo"), args.pop("hi")
    with pytest.raises(SliceReconError):
        M_acc.band_floor(m.vertices, m.faces, lo, hi, **args)


@settings(max_examples=10, deadline=None)
@given(dx=st.floats(-3, 3), dy=st.floats(-3, 3), dz=st.floats(-3, 3), seed=st.integers(0, 1000))
def test_translation_bounds_every_distance(dx, dy, dz, seed):
    """Each point's translate lies on the other surface, so no distance exceeds |d|;
    and 0 <= mean <= rms <= hausdorff, hd95 <= hausdorff."""
    V, F = icosphere(4.0, 2)
    dvec = np.array([dx, dy, dz])
    d = M_acc.surface_distance(V, F, V + dvec, F, density=1.0, seed=seed)
    assert d["hausdorff"] <= np.linalg.norm(dvec) + 1e-9
    assert 0 <= d["mean"] <= d["rms"] + 1e-12 <= d["hausdorff"] + 2e-12
    assert d["hd95"] <= d["hausdorff"] + 1e-12
    assert abs(d["volume_error"]) < 1e-9 * d["volume_true"]


# --------------------------------------------------------------------------------------
# dihedral angles
# --------------------------------------------------------------------------------------


def test_dihedral_angles_of_platonic_solids():
    V, F = cube()
    e, a = M_ang.dihedral_angles(V, F)
    assert e.shape == (18, 2) and np.all(e[:, 0] < e[:, 1])
    assert np.sum(np.isclose(a, 0.0, atol=1e-12)) == 6  # face diagonals
    assert np.sum(np.isclose(a, np.pi / 2, atol=1e-12)) == 12  # cube edges
    Vt = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])  # regular tetrahedron
    Ft = TET_F if M_mgeom.volume(Vt, TET_F) > 0 else TET_F[:, ::-1]
    assert M_checks.check_mesh(Vt, Ft).ok
    _, a = M_ang.dihedral_angles(Vt, Ft)
    np.testing.assert_allclose(a, np.arccos(-1 / 3), atol=1e-12)  # pi - interior arccos(1/3)
    Vo, Fo = octahedron()
    e, a = M_ang.dihedral_angles(Vo, Fo)
    assert len(e) == 12
    np.testing.assert_allclose(a, np.arccos(1 / 3), atol=1e-12)
    _, s = M_ang.dihedral_angles(Vo, Fo, signed=True)
    np.testing.assert_allclose(s, a, atol=1e-15)  # convex: all positive


def test_dihedral_angles_of_a_dent_are_negative_when_signed():
    """Cube [0, 1]^3 with its top face made a fan of four triangles about its centre, pushed
    down to z = 0.75.  The four spokes are concave: negative when signed, with the unsigned
    angle between the fan normals, e.g. (0, 1/4, 1/2) and (-1/4, 0, 1/2) (cosine 0.8); every
    other edge stays convex."""
    V, F = cube()
    top = np.flatnonzero(np.all(np.isclose(V[F][:, :, 2], 1.0), axis=1))
    corners = [i for i in range(8) if np.isclose(V[i, 2], 1.0)]
    c = len(V)
    V = np.vstack([V, [[0.5, 0.5, 0.75]]])
    ring = sorted(corners, key=lambda i: np.arctan2(V[i, 1] - 0.5, V[i, 0] - 0.5))  # CCW from +z
    fan = [[ring[k], ring[(k + 1) % 4], c] for k in range(4)]
    F = np.vstack([np.delete(F, top, 0), fan])
    assert M_checks.check_mesh(V, F).ok
    e, a = M_ang.dihedral_angles(V, F)
    _, s = M_ang.dihedral_angles(V, F, signed=True)
    np.testing.assert_allclose(np.abs(s), a, atol=1e-15)
    spokes = np.any(e == c, axis=1)
    assert spokes.sum() == 4 and np.all(s[spokes] < 0) and np.all(s[~spokes] >= 0)
    np.testing.assert_allclose(a[spokes], np.arccos(0.8), atol=1e-12)


def test_dihedral_angles_agree_with_trimesh_and_skip_boundary_edges():
    rng = np.random.default_rng(1)
    V, F = icosphere(1.0, 2)
    V = V + rng.normal(scale=0.05, size=V.shape)
    F = F[5:]  # open: the boundary edges have one face and no angle
    e, a = M_ang.dihedral_angles(V, F)
    t = trimesh.Trimesh(V, F, process=False)
    te = np.sort(t.face_adjacency_edges, axis=1)
    order = np.lexsort(te.T[::-1])
    assert np.array_equal(e, te[order])
    np.testing.assert_allclose(a, t.face_adjacency_angles[order], atol=1e-7)
    Vp, Fp = grid_patch(3.0, 4)
    assert np.abs(M_ang.dihedral_angles(Vp, Fp)[1]).max() < 1e-12


# --------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------


def test_mesh_report_is_json_ready_and_consistent():
    V, F = torus(3.0, 1.0, 40, 20)[:2]
    rep = M_rep.mesh_report(V, F, truth=icosphere(3.5, 3))
    json.dumps(rep, allow_nan=False)
    assert rep["check"]["ok"] and rep["problems"] == [] and rep["check"]["genus"] == 1
    assert rep["area"] == M_mgeom.area(V, F) and rep["volume"] == M_mgeom.volume(V, F)
    assert rep["area_meshlab"] == pytest.approx(rep["area"], rel=1e-9)
    assert rep["volume_meshlab"] == pytest.approx(rep["volume"], rel=1e-9)
    assert rep["mean_sq_mean_curvature"] == M_geom.mean_sq_mean_curvature(V, F)
    assert rep["max_sq_mean_curvature_meshlab"] == pytest.approx(rep["max_sq_mean_curvature"], rel=1e-5)
    assert rep["dihedral_max"] == pytest.approx(M_ang.dihedral_angles(V, F)[1].max())
    assert rep["accuracy"] == M_acc.surface_distance(V, F, *icosphere(3.5, 3))
    corners = M_mgeom.corner_angles(V, F)
    assert rep["angle_min"] == corners.min() and rep["angle_max"] == corners.max()
    assert rep["n_sliver_faces"] == 0 and rep["angle_max"] < 170.0

    def plain(x):
        if isinstance(x, dict):
            return all(isinstance(k, str) and plain(v) for k, v in x.items())
        if isinstance(x, list):
            return all(plain(v) for v in x)
        return x is None or type(x) in (int, float, bool, str)

    assert plain(rep)
    open_rep = M_rep.mesh_report(V, F[10:], self_intersections=False)
    assert open_rep["volume_meshlab"] is None and open_rep["check"]["n_self_intersecting_faces"] is None
    json.dumps(open_rep, allow_nan=False)


# --------------------------------------------------------------------------------------
# real data: marching cubes figures published outside slicerecon
# --------------------------------------------------------------------------------------


def _read_labels(path):
    import SimpleITK as sitk

    img = sitk.ReadImage(str(path))
    return sitk.GetArrayFromImage(img), tuple(img.GetSpacing())[::-1]


@pytest.mark.realdata
def test_ibsi_digital_phantom_mesh_volume_and_area(real_data):
    """IBSI-1 consensus: Volume (mesh) 556 +- 4 mm^3, Surface area (mesh) 388 +- 3 mm^2;
    plain marching cubes at 0.5 on the zero-padded mask gives 556.3 and 388.1."""
    from slicerecon.surface.volumetric import marching_cubes_mesh

    labels, spacing = _read_labels(real_data / "ibsi_digital_phantom" / "mask.nii.gz")
    V, F = marching_cubes_mesh(labels > 0, spacing, level=0.5, pad=True)
    assert M_checks.check_mesh(V, F).ok
    vol, ar = M_mgeom.volume(V, F), M_mgeom.area(V, F)
    assert abs(vol - 556) <= 4 and abs(ar - 388) <= 3
    assert vol == pytest.approx(556.3, abs=0.05) and ar == pytest.approx(388.1, abs=0.05)
    assert M_geom.volume_meshlab(V, F) == pytest.approx(vol, rel=1e-9)
    assert M_geom.area_meshlab(V, F) == pytest.approx(ar, rel=1e-9)


@pytest.mark.realdata
@pytest.mark.parametrize("case", ["breast1", "lung1"])
def test_pyradiomics_baseline_mesh_volume_and_area(real_data, case):
    """pyradiomics ``original_shape_MeshVolume`` / ``SurfaceArea`` of breast1 and lung1 are
    reproduced by marching cubes on the zero-padded mask with the NRRD spacing, to 1e-7
    relative (the baseline is printed to 12 digits; breast1 differs by 2e-8, lung1 by
    4e-12)."""
    import csv

    from slicerecon.surface.volumetric import marching_cubes_mesh

    base = real_data / "pyradiomics_labels"
    with open(base / "baseline_shape.csv", newline="") as fh:
        rows = {r["featureName"]: r for r in csv.DictReader(fh)}
    labels, spacing = _read_labels(base / f"{case}_label.nrrd")
    V, F = marching_cubes_mesh(labels == 1, spacing, level=0.5, pad=True)
    assert M_checks.check_mesh(V, F).ok
    assert M_mgeom.volume(V, F) == pytest.approx(float(rows["original_shape_MeshVolume"][case]), rel=1e-7)
    assert M_mgeom.area(V, F) == pytest.approx(float(rows["original_shape_SurfaceArea"][case]), rel=1e-7)


# ---------------------------------------------------------------- problem_faces

def _neighbours_of(F, f):
    e = {frozenset(p) for p in ((F[f, 0], F[f, 1]), (F[f, 1], F[f, 2]), (F[f, 2], F[f, 0]))}
    return {g for g in range(len(F)) if g != f and
            any(frozenset(p) in e for p in ((F[g, 0], F[g, 1]), (F[g, 1], F[g, 2]), (F[g, 2], F[g, 0])))}


@pytest.mark.parametrize("name", ["closed", "open", "bowtie", "fin"])
def test_problem_faces_flag_a_mesh_exactly_when_the_check_fails(name):
    V, F = _variants()[name]
    bad = M_checks.problem_faces(V, F)
    assert bad.shape == (len(F),)
    assert bad.any() == (not M_checks.check_mesh(V, F).ok)


def test_problem_faces_locate_each_defect():
    V, F = icosphere(1.0, 2)
    assert not M_checks.problem_faces(V, F).any()
    # a flipped face: it and its three neighbours (each shares one misoriented edge)
    Ff = F.copy()
    Ff[7] = Ff[7, ::-1]
    assert set(np.flatnonzero(M_checks.problem_faces(V, Ff))) == {7} | _neighbours_of(F, 7)
    # a removed face: the three faces around the hole, and an open mesh is fine without boundary
    Fo = np.delete(F, 11, axis=0)
    assert set(np.flatnonzero(M_checks.problem_faces(V, Fo))) == {g - (g > 11) for g in _neighbours_of(F, 11)}
    assert not M_checks.problem_faces(V, Fo, boundary=False).any()
    # two spheres that cross: exactly the self-intersecting faces
    Vs, Fs = merge(icosphere(1.0, 3), icosphere(1.0, 3, (1.2, 0, 0)))
    np.testing.assert_array_equal(np.flatnonzero(M_checks.problem_faces(Vs, Fs)),
                                  M_checks.self_intersecting_faces(Vs, Fs))
    # a repeated face: both copies (and the faces whose edges they overload)
    Fd = np.vstack([F, F[:1]])
    bad = M_checks.problem_faces(V, Fd)
    assert bad[0] and bad[-1]
    # a degenerate face (a zero-area sliver) is flagged
    Vz = np.vstack([V, (V[F[3, 0]] + V[F[3, 1]]) / 2])
    Fz = np.vstack([np.delete(F, 3, axis=0),
                    [[F[3, 0], len(V), F[3, 2]], [len(V), F[3, 1], F[3, 2]]]])
    sliver = np.vstack([Fz, [[F[3, 0], F[3, 1], len(V)]]])
    assert M_checks.problem_faces(Vz, sliver)[-1]


def test_problem_faces_on_candidates_agree_with_the_full_test():
    """Two crossing spheres and a third far away: testing only the faces of the second
    sphere and the faces whose boxes meet its box finds exactly what the full test finds."""
    A, B = icosphere(1.0, 3), icosphere(1.0, 3, (1.2, 0, 0))
    C = icosphere(1.0, 3, (6.0, 0, 0))
    V, F = merge(merge(A, B), C)
    full = M_checks.problem_faces(V, F)
    nA, nB = len(A[1]), len(B[1])
    owner = np.repeat([0, 1, 2], [nA, nB, len(C[1])])
    near = owner < 2  # every face whose box meets the second sphere's
    np.testing.assert_array_equal(M_checks.problem_faces(V, F, candidates=near), full)
    # the test is limited to the candidates: leave out the first sphere and nothing crosses
    only_b = owner == 1
    got = M_checks.problem_faces(V, F, candidates=only_b)
    assert not got.any() and full.any()
    # changed faces: the pairs with a face of the second sphere, the same faces
    np.testing.assert_array_equal(M_checks.problem_faces(V, F, changed=only_b, moved=only_b), full)
    # a change far from the crossing: the crossing of two unchanged spheres is not sought
    assert not M_checks.problem_faces(V, F, changed=owner == 2, moved=owner == 2).any()
    with pytest.raises(ValueError, match="not both"):
        M_checks.problem_faces(V, F, candidates=near, changed=only_b)


@pytest.mark.parametrize("chunk", [40, 300, 100000])
@pytest.mark.parametrize("seed", range(4))
def test_changed_faces_find_every_crossing_of_a_changed_face(seed, chunk, monkeypatch):
    """The repair rounds' self-intersection test: unchanged spheres that do not cross one
    another, changed ones anywhere among them (crossing them, each other, or nothing).  The
    test of the pairs with a changed face finds exactly the faces the full test finds, cut
    into boxes of 40 or 300 faces or in one piece, and a changed sphere far from the rest
    adds nothing."""
    monkeypatch.setattr(M_checks, "_SI_CHUNK", chunk)
    rng = np.random.default_rng(seed)
    parts = [icosphere(1.0, 2, (3.0 * i, 0.0, 0.0)) for i in range(4)]  # 1 mm apart
    changed = [False] * 4
    for _ in range(3):
        parts.append(icosphere(float(rng.uniform(0.4, 1.2)), 2,
                               (float(rng.uniform(-1, 10)), *rng.uniform(-1, 1, 2))))
        changed.append(True)
    parts.append(icosphere(0.5, 1, (40.0, 0.0, 0.0)))
    changed.append(True)
    V, F = merge(*parts)
    owner = np.repeat(np.arange(len(parts)), [len(q[1]) for q in parts])
    mask = np.asarray(changed)[owner]
    full = M_checks._self_intersecting(V, F)
    assert full.size and np.isin(np.flatnonzero(~mask), full).any()  # unchanged faces cross
    got = M_checks._self_intersecting_in_boxes(V, F, changed=mask)
    np.testing.assert_array_equal(got, full)
    assert not np.isin(np.flatnonzero(owner == len(parts) - 1), got).any()
    assert M_checks._self_intersecting_in_boxes(V, F, changed=np.zeros(len(F), bool)).size == 0


# ---------------------------------------------------------------- the edge table

def _damaged_mesh(seed):
    """An icosphere with random defects: faces deleted, flipped, repeated (either way round),
    vertices welded (bow-ties, fins, degenerate faces that repeat an index)."""
    rng = np.random.default_rng(seed)
    V, F = icosphere(1.0, int(rng.integers(0, 3)))
    F = F[rng.random(len(F)) > rng.uniform(0, 0.3)]
    F = np.where((rng.random(len(F)) < rng.uniform(0, 0.1))[:, None], F[:, ::-1], F)
    if len(F):
        extra = F[rng.integers(0, len(F), rng.integers(0, 4))]
        F = np.vstack([F, extra[:, ::-1] if rng.random() < 0.5 else extra])
    for a, b in rng.integers(0, len(V), (rng.integers(0, 4), 2)):
        F = np.where(F == a, b, F)
    return V, F


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_edge_table_matches_a_row_unique_reference(seed):
    """The int64-keyed edge table equals ``np.unique`` over sorted endpoint rows: the same
    edges in the same order, the same edge of each half-edge, the same face counts; and the
    repeated-face flags equal a per-face comparison of sorted vertex triples."""
    V, F = _damaged_mesh(seed)
    if len(F) == 0:
        return
    he, eid, edges, count = M_checks._edge_table(F, len(V))
    np.testing.assert_array_equal(he.reshape(-1, 3, 2)[:, :, 0], F)
    np.testing.assert_array_equal(he.reshape(-1, 3, 2)[:, :, 1], np.roll(F, -1, axis=1))
    ref_edges, ref_eid, ref_count = np.unique(np.sort(he, axis=1), axis=0, return_inverse=True,
                                              return_counts=True)
    np.testing.assert_array_equal(edges, ref_edges)
    np.testing.assert_array_equal(eid, ref_eid.ravel())
    np.testing.assert_array_equal(count, ref_count)
    d = M_checks._defects(V, F)
    triples = [tuple(sorted(f)) for f in F.tolist()]
    seen = {}
    for t in triples:
        seen[t] = seen.get(t, 0) + 1
    np.testing.assert_array_equal(d.repeated, [seen[t] > 1 for t in triples])
    assert d.n_duplicate == sum(c - 1 for c in seen.values())


# ---------------------------------------------------------------- self-intersections in boxes

def _random_boxes(rng):
    """``(lo, hi)`` of 1 to 119 random boxes: sizes from points to a third of the scene, at
    one of three scales, about a fifth of them flat on a common plane."""
    m = int(rng.integers(1, 120))
    lo = rng.uniform(-5, 5, (m, 3)) * rng.choice([1.0, 1e-3, 1e3])
    scale = float(np.abs(lo).max()) + 1.0
    hi = lo + rng.uniform(0, 1, (m, 3)) ** 3 * scale / 3
    flat = rng.random(m) < 0.2
    lo[flat, 2] = hi[flat, 2] = lo[0, 2]
    return lo, hi


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), target=st.integers(1, 40))
def test_box_chunks_put_every_pair_of_meeting_boxes_together(seed, target):
    """Brute force over all pairs of random boxes (sizes from points to a third of the
    scene, some on a common plane): two boxes that meet (strictly, as pymeshlab's grid
    tests them) share a set; every box is in a set; each set is increasing."""
    rng = np.random.default_rng(seed)
    lo, hi = _random_boxes(rng)
    m = len(lo)
    parts = M_checks._box_chunks(lo, hi, target)
    assert all(np.all(np.diff(p) > 0) for p in parts)
    where = np.zeros((m, len(parts)), dtype=bool)
    for i, p in enumerate(parts):
        where[p, i] = True
    assert where.any(axis=1).all()
    meet = np.all((lo[:, None, :] < hi[None, :, :]) & (hi[:, None, :] > lo[None, :, :]), axis=2)
    together = (where.astype(int) @ where.T.astype(int)) > 0
    assert not np.any(meet & ~together)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), target=st.integers(1, 40))
def test_faces_near_changed_ones_hold_every_box_that_meets_a_changed_box(seed, target):
    """Brute force over random boxes as above, some changed: every box that meets a changed
    box (touching counts) is kept, and so is every changed box."""
    rng = np.random.default_rng(seed)
    lo, hi = _random_boxes(rng)
    m = len(lo)
    changed = rng.random(m) < rng.uniform(0, 0.3)
    near = M_checks._near_changed(lo, hi, changed, target)
    meet = np.all((lo[:, None, :] <= hi[None, :, :]) & (hi[:, None, :] >= lo[None, :, :]), axis=2)
    assert near[changed].all()
    assert near[meet[:, changed].any(axis=1)].all()


def test_faces_near_changed_ones_hold_a_long_box_met_at_its_far_end():
    """Small boxes along a line and one long box over them all: a changed small box at the
    far end keeps the long one (met there, many blocks from where it starts), not the
    small boxes far away."""
    x = np.arange(200, dtype=float)
    lo = np.column_stack([x, np.zeros(200), np.zeros(200)])
    hi = lo + 0.5
    lo = np.vstack([lo, [[0.0, 0.2, 0.2]]])
    hi = np.vstack([hi, [[199.5, 0.3, 0.3]]])
    changed = np.zeros(201, dtype=bool)
    changed[199] = True
    near = M_checks._near_changed(lo, hi, changed, 4)
    assert near[199] and near[200] and not near[:150].any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_self_intersections_in_boxes_equal_one_call(seed, monkeypatch):
    """A mesh cut into boxes of a few dozen faces selects exactly the faces that one
    call on the whole mesh selects: crossing spheres, a sphere pierced by a soup of random
    triangles, some of which share a vertex with the sphere.  pymeshlab's test, an
    independent one that misses contacts, selects no face that libigl's does not."""
    rng = np.random.default_rng(seed)
    A, B = icosphere(1.0, 3), icosphere(1.0, 3, (1.1 + 0.2 * seed, 0.3, 0))
    V, F = merge(A, B)
    k = 400  # small triangles across the first sphere, each crossing a face or two
    u = rng.normal(size=(k, 3))
    centre = u / np.linalg.norm(u, axis=1, keepdims=True)
    soup = centre[:, None, :] + rng.normal(0, 0.08, (k, 3, 3))
    Vs = np.vstack([V, soup.reshape(-1, 3)])
    Fs = np.vstack([F, len(V) + np.arange(3 * k).reshape(-1, 3)])
    share = rng.random(k) < 0.3  # some triangles of the soup use a vertex of the spheres
    Fs[len(F):][share, 0] = rng.integers(0, len(V), share.sum())
    Fs = Fs[rng.permutation(len(Fs))]
    whole = M_checks._self_intersecting(*M_mgeom.as_mesh(Vs, Fs))
    assert whole.size > 300
    monkeypatch.setattr(M_checks, "_SI_CHUNK", 40)
    corners = Vs[Fs]
    assert len(M_checks._box_chunks(corners.min(axis=1), corners.max(axis=1), 40)) > 8
    np.testing.assert_array_equal(M_checks._self_intersecting_in_boxes(*M_mgeom.as_mesh(Vs, Fs)), whole)
    ms = M_mlab._meshset(*M_mgeom.as_mesh(Vs, Fs))
    ms.compute_selection_by_self_intersections_per_face()
    by_meshlab = np.flatnonzero(ms.current_mesh().face_selection_array())
    assert by_meshlab.size > 300 and np.isin(by_meshlab, whole).all()


def test_self_intersections_in_worker_processes_equal_one_call(monkeypatch):
    """The boxes of a large mesh tested in two worker processes: the faces that one call
    on the whole mesh selects, and so do the pairs with a changed face."""
    from slicerecon.workers import spawn_pool, stop

    A, B = icosphere(1.0, 3), icosphere(1.0, 3, (1.3, 0.2, 0))
    V, F = merge(A, B, icosphere(0.7, 3, (0.5, 1.0, 0.3)))
    whole = M_checks._self_intersecting(*M_mgeom.as_mesh(V, F))
    assert whole.size > 100
    monkeypatch.setattr(M_checks, "_SI_CHUNK", 60)  # the workers keep the default: only ours cuts
    pool = spawn_pool(2)
    try:
        np.testing.assert_array_equal(M_checks.self_intersecting_faces(V, F, pool=pool), whole)
        changed = np.zeros(len(F), dtype=bool)
        changed[len(A[1]):] = True  # the first sphere crosses only changed ones
        got = M_checks._self_intersecting_in_boxes(V, F, changed=changed, pool=pool)
        np.testing.assert_array_equal(got, whole)
    finally:
        stop(pool)


def _fans_by_the_graph_of_all_corners(F, eid, edges):
    """Reference: a node per (edge, endpoint), each corner joining its two edges' nodes at its
    vertex; a vertex with more than one component among its nodes has more than one fan."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = len(F)
    e_out = eid.reshape(m, 3)
    e_in = np.roll(e_out, 1, axis=1)
    node_out = 2 * e_out + (edges[e_out, 1] == F)
    node_in = 2 * e_in + (edges[e_in, 1] == F)
    g = coo_matrix((np.ones(3 * m), (node_out.ravel(), node_in.ravel())),
                   shape=(2 * len(edges), 2 * len(edges)))
    n_comp, comp = connected_components(g, directed=False)
    comp_vertex = np.empty(n_comp, dtype=np.int64)
    comp_vertex[comp] = edges.ravel()
    return np.flatnonzero(np.bincount(comp_vertex, minlength=int(F.max()) + 1) > 1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_fans_by_walks_match_the_graph_of_all_corners(seed):
    """The non-manifold vertices found by walking round the regular vertices (and the graph
    of the corners of the others) are those of the graph of all corners, on damaged
    spheres and on two spheres welded at up to three vertices (bow-ties)."""
    V, F = _damaged_mesh(seed)
    rng = np.random.default_rng(seed)
    if rng.random() < 0.3:  # bow-ties: weld vertices of a second copy onto the first
        n = len(V)
        G = F + n
        for a in rng.integers(0, n, rng.integers(1, 4)):
            G = np.where(G == a + n, a, G)
        V, F = np.vstack([V, V + 3.0]), np.vstack([F, G])
    if len(F) == 0:
        return
    d = M_checks._defects(V, F)
    np.testing.assert_array_equal(d.bad_vertices, _fans_by_the_graph_of_all_corners(F, d.eid, d.edges))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_row_norm_is_numpy_norm_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(int(rng.integers(1, 500)), 3)) * rng.lognormal(0, 4, (1, 1))
    np.testing.assert_array_equal(M_mgeom._row_norm(x), np.linalg.norm(x, axis=1))
    y = x[: len(x) // 3 * 3].reshape(-1, 3, 3)
    np.testing.assert_array_equal(M_mgeom._row_norm(y), np.linalg.norm(y.reshape(-1, 3), axis=1))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 4), st.integers(1, 6))
def test_problem_faces_on_the_moved_star_agree_with_the_whole_mesh(seed, kind, k):
    """``moved=``: the local tests run on the faces at a vertex of a moved face only.  When the
    rest of the mesh was clean and has not changed (a closed sphere damaged only where it
    moved: flipped, removed, repeated or collapsed faces, a displaced vertex) the flags are
    exactly those of the whole-mesh test, with other faces marked moved at random too."""
    import trimesh

    from slicerecon.mesh.checks import problem_faces

    rng = np.random.default_rng(seed)
    ico = trimesh.creation.icosphere(3)
    V, F = ico.vertices.copy(), ico.faces.copy()
    dmg = rng.choice(len(F), k, replace=False)
    touched = np.zeros(len(V), dtype=bool)
    touched[F[dmg]] = True
    if kind == 0:
        F[dmg] = F[dmg][:, ::-1]
    elif kind == 1:
        F = np.delete(F, dmg, axis=0)
    elif kind == 2:
        F = np.vstack([F, F[dmg]])
    elif kind == 3:
        v = F[dmg[0], 0]
        V[v] += rng.normal(0.0, 0.4, 3)
        touched[:] = False
        touched[v] = True
    else:
        F[dmg, 1] = F[dmg, 0]
    # what changed: every face at a touched vertex (the faces around a hole included)
    moved = touched[F].any(axis=1) | (rng.random(len(F)) < 0.02)
    full = problem_faces(V, F)
    np.testing.assert_array_equal(problem_faces(V, F, moved=moved), full)
    if kind != 3:
        assert full.any()  # the damage is seen


def test_crease_figures_of_a_cylinder_and_of_a_sphere():
    """A closed cylinder cut at its rims: the rims are right-angle creases (pi/2 against the
    side walls' pi/16 across their vertical edges and 0 across the lids' chords), so the
    crease figure is large; a UV sphere cut at one ring of latitude has no crease there: that
    ring bends like the rings next to it, to within 5 %."""
    import trimesh

    from slicerecon.measure.angles import crease_figures

    cyl = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=32)
    d = crease_figures(cyl.vertices, cyl.faces, [-1.0, 1.0])
    assert d["crease"] > 5.0
    sph = trimesh.creation.uv_sphere(radius=1.0, count=[32, 32])
    zr = np.unique(np.round(sph.vertices[:, 2], 9))
    z0 = zr[len(zr) // 2 + 3]  # a ring of latitude above the equator
    d = crease_figures(sph.vertices, sph.faces, [z0])
    assert d["per_slice"].shape == (1,)
    assert abs(d["per_slice"][0] - 1.0) < 0.05


def test_corner_angles_by_the_law_of_cosines_and_the_slivers_counted():
    """libigl's corner angles equal the law of cosines on the edge lengths (an independent
    computation) on a seeded random mesh, each row sums to 180 degrees; a face whose third
    corner is pushed towards its opposite edge is counted as a sliver by mesh_report once
    its angle there passes 170 degrees, and a face with two coincident corners is left out."""
    rng = np.random.default_rng(3)
    V = rng.normal(size=(60, 3)) * [5.0, 2.0, 1.0]
    F = np.array([rng.choice(60, 3, replace=False) for _ in range(200)])
    got = M_mgeom.corner_angles(V, F)
    a, b, c = (np.linalg.norm(V[F[:, (k + 1) % 3]] - V[F[:, (k + 2) % 3]], axis=1) for k in range(3))
    want = np.degrees(np.column_stack([
        np.arccos(np.clip((b**2 + c**2 - a**2) / (2 * b * c), -1, 1)),
        np.arccos(np.clip((c**2 + a**2 - b**2) / (2 * c * a), -1, 1)),
        np.arccos(np.clip((a**2 + b**2 - c**2) / (2 * a * b), -1, 1))]))
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(got.sum(axis=1), 180.0, atol=1e-9)
    # a tetrahedron with one face's apex flattened towards its opposite edge
    for h, slivers in ((0.2, 0), (0.05, 1)):
        V = np.array([[0, 0, 0], [2, 0, 0], [1, h, 0], [1, 0.3, 1.5]], float)
        F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
        rep = M_rep.mesh_report(V, F, self_intersections=False)
        assert rep["n_sliver_faces"] == slivers
        assert rep["angle_max"] == pytest.approx(np.degrees(np.pi - 2 * np.arctan(h)))
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    ang = M_mgeom.corner_angles(V, [[0, 1, 2], [0, 1, 3]])
    assert np.isnan(ang[0]).any() and not np.isnan(ang[1]).any()
