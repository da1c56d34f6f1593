"""Measures of triangle meshes ``(V, F)``: invariant checks, area, volume, curvature, accuracy.

Every reconstruction method in slicerecon returns a mesh ``(V, F)``: ``V`` is an ``(n, 3)``
float array of vertex positions in millimetres (frame coordinates, see ``docs/conventions.md``)
and ``F`` an ``(m, 3)`` integer array of vertex indices, each face counter-clockwise seen
from outside (outward normals, positive signed volume).  Every method is measured by the
functions here, so that the numbers of two methods can be compared.

The module has four parts.

* **Invariant checks** (:func:`check_mesh`, :func:`points_on_mesh`,
  :func:`self_intersecting_faces`): watertight, edge- and vertex-manifold, consistently and
  outward oriented, free of self-intersections (libigl's exact test) and of degenerate,
  duplicate or unreferenced elements; Euler characteristic, components, genus.
* **Area, volume, curvature**, each with libigl and with pymeshlab, which must agree
  (:func:`area`, :func:`area_meshlab`, :func:`volume`, :func:`volume_meshlab`,
  :func:`mean_curvature_igl`, :func:`mean_curvature_meshlab`, :func:`gaussian_curvature_igl`,
  :func:`gaussian_curvature_meshlab`), and the mesh measures of the b-morph paper's
  section 5.3 (:func:`surface_area`, :func:`mean_sq_mean_curvature`,
  :func:`max_sq_mean_curvature`).
* **Accuracy against a ground-truth surface** (:func:`surface_distance`).
* **Helpers** (:func:`dihedral_angles`, :func:`corner_angles`, :func:`vertex_areas`,
  :func:`mesh_report`).

pymeshlab is imported only inside the functions that call it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import threading

import numpy as np

from ..errors import MeshError, MethodError, SliceReconError
from ..mesh.base import as_mesh_arrays
from ..tolerances import DEGENERATE_AREA_REL

__all__ = [
    "MeshError",
    "as_mesh",
    "MeshCheck",
    "check_mesh",
    "self_intersecting_faces",
    "problem_faces",
    "points_on_mesh",
    "face_areas",
    "area",
    "area_meshlab",
    "volume",
    "volume_meshlab",
    "vertex_areas",
    "mean_curvature_igl",
    "mean_curvature_meshlab",
    "gaussian_curvature_igl",
    "gaussian_curvature_meshlab",
    "surface_area",
    "mean_sq_mean_curvature",
    "max_sq_mean_curvature",
    "surface_distance",
    "band_floor",
    "dihedral_angles",
    "corner_angles",
    "angle_figures",
    "crease_figures",
    "mesh_report",
]

#: Names accepted by the ``backend`` option of the curvature measures.
BACKENDS = ("igl", "meshlab")


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------


def as_mesh(V, F, *, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Validate and return a mesh as C-contiguous ``float64`` / ``int64`` arrays.

    :func:`slicerecon.mesh.base.as_mesh_arrays` with at least one face, integral float faces
    accepted, and the arrays called ``V`` and ``F`` in messages.

    Parameters
    ----------
    V : (n, 3) array_like of float
        Vertex positions (mm).
    F : (m, 3) array_like of int
        Triangles as indices into ``V``; at least one.
    name : str
        Name of the mesh in error messages (the arrays are called ``{name} V`` and
        ``{name} F``).

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray

    Raises
    ------
    MeshError
        If ``V`` is not ``(n, 3)`` and finite, if ``F`` is not ``(m, 3)`` integer-valued with
        ``m >= 1``, or if an index of ``F`` is outside ``[0, n)``.

    Examples
    --------
    >>> V, F = as_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> V.dtype, F.dtype, F.shape
    (dtype('float64'), dtype('int64'), (1, 3))
    """
    return as_mesh_arrays(V, F, name=name, min_faces=1, float_faces=True, wording="V, F")


def _check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise MethodError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    return backend


# --------------------------------------------------------------------------------------
# elementary geometry
# --------------------------------------------------------------------------------------


def _face_cross(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    a = V[F[:, 0]]
    return np.cross(V[F[:, 1]] - a, V[F[:, 2]] - a)


def face_areas(V, F) -> np.ndarray:
    """Area of each triangle, ``(m,)`` float, mm^2.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Examples
    --------
    >>> face_areas([[0, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    array([1.])
    """
    V, F = as_mesh(V, F)
    return 0.5 * np.linalg.norm(_face_cross(V, F), axis=1)


def area(V, F) -> float:
    """Total surface area, mm^2: the sum of the triangle areas (computed in numpy).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Returns
    -------
    float
        ``sum_f |(b - a) x (c - a)| / 2``.

    See Also
    --------
    area_meshlab : the same figure from pymeshlab, as an independent check.

    Examples
    --------
    >>> area([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    2.3660254037844384
    """
    return float(face_areas(V, F).sum())


def volume(V, F) -> float:
    """Signed enclosed volume, mm^3, by the divergence theorem.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.

    Returns
    -------
    float
        ``sum_f a . (b x c) / 6`` with the vertices taken about their centroid: positive
        for a closed mesh with outward normals, negative when every face is turned inward.
        For a closed mesh the origin does not matter; for an open one the figure is the
        cone volume from the vertex centroid (0 for a flat patch).

    Examples
    --------
    >>> volume([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    0.16666666666666666
    """
    V, F = as_mesh(V, F)
    # Shift to the centroid first: the same value for a closed mesh, less cancellation.
    V = V - V.mean(axis=0)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


_PYMESHLAB_LOCK = threading.Lock()


def _pymeshlab():
    """The ``pymeshlab`` module, first loaded on a thread that lives as long as the process.

    pymeshlab loads its Qt plugins on the thread that imports it, and at process exit
    their destructors release that thread's Qt thread data once more than they took it.
    When the importing thread has already ended (a Dask worker's task thread, shut down
    before the process exits) that release decrements freed heap memory, and glibc aborts
    with ``malloc_consolidate(): unaligned fastbin chunk detected``.  Imported off the main
    thread, the module is therefore loaded on a daemon thread that never ends.
    """
    import sys

    with _PYMESHLAB_LOCK:
        if "pymeshlab" not in sys.modules and \
                threading.current_thread() is not threading.main_thread():
            loaded = threading.Event()

            def keep():
                try:
                    import pymeshlab  # noqa: F401
                finally:
                    loaded.set()
                threading.Event().wait()

            threading.Thread(target=keep, name="slicerecon-pymeshlab", daemon=True).start()
            loaded.wait()
    import pymeshlab

    return pymeshlab


def _meshset(V: np.ndarray, F: np.ndarray):
    pymeshlab = _pymeshlab()

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F))
    return ms


def area_meshlab(V, F) -> float:
    """Total surface area, mm^2, computed by pymeshlab (double precision).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Notes
    -----
    Selects every face and reads ``get_area_and_perimeter_of_selection()`` which
    accumulates in double precision.  ``get_geometric_measures()['surface_area']`` is
    accumulated in single precision in pymeshlab 2025.7 (relative error about 1e-7), too
    coarse to check :func:`area` against.
    """
    V, F = as_mesh(V, F)
    ms = _meshset(V, F)
    ms.set_selection_all()
    return float(ms.get_area_and_perimeter_of_selection()["selected_surface_area"])


def volume_meshlab(V, F) -> float:
    """Signed enclosed volume, mm^3, computed by pymeshlab (``get_geometric_measures``).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles of a closed (watertight) mesh.

    Raises
    ------
    MeshError
        If pymeshlab does not report a volume (it does so only for watertight meshes).
    """
    V, F = as_mesh(V, F)
    measures = _meshset(V, F).get_geometric_measures()
    if "mesh_volume" not in measures:
        raise MeshError("pymeshlab reports no volume for this mesh: it is not watertight")
    return float(measures["mesh_volume"])


# --------------------------------------------------------------------------------------
# invariant checks
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeshCheck:
    """Invariants of one triangle mesh, as counted by :func:`check_mesh`.

    Attributes
    ----------
    n_vertices, n_faces, n_edges : int
        Vertices (all rows of ``V``), faces, and distinct undirected edges.
    n_boundary_edges : int
        Edges used by exactly one face.
    n_nonmanifold_edges : int
        Edges used by three faces or more.
    n_nonmanifold_vertices : int
        Referenced vertices around which the faces do not form one single fan (a cone of
        triangles joined edge to edge, closed or open): bow-tie vertices where two fans
        touch at a point.
    n_misoriented_edges : int
        Edges of exactly two faces that run the same way in both (the two faces disagree
        on orientation).
    signed_volume : float
        Volume by the divergence theorem, mm^3 (positive for outward faces).
    n_self_intersecting_faces : int or None
        Faces that cross or touch another face, as :func:`self_intersecting_faces`
        counts them (libigl's exact test); ``None`` when the check was skipped.
    n_degenerate_faces : int
        Faces of area below ``DEGENERATE_AREA_REL`` times the squared mean edge length
        (this includes faces that repeat a vertex index).
    n_duplicate_faces : int
        Faces that repeat the vertex set of an earlier face (either orientation).
    n_unreferenced_vertices : int
        Rows of ``V`` no face uses.
    euler_characteristic : int
        ``V - E + F`` over the referenced vertices.
    n_components : int
        Connected components (faces joined through shared vertices).
    genus : int or None
        Total genus ``sum_c g_c = (2 C - chi) / 2`` when the mesh is closed, manifold and
        oriented; ``None`` otherwise.
    """

    n_vertices: int
    n_faces: int
    n_edges: int
    n_boundary_edges: int
    n_nonmanifold_edges: int
    n_nonmanifold_vertices: int
    n_misoriented_edges: int
    signed_volume: float
    n_self_intersecting_faces: int | None
    n_degenerate_faces: int
    n_duplicate_faces: int
    n_unreferenced_vertices: int
    euler_characteristic: int
    n_components: int
    genus: int | None

    @property
    def watertight(self) -> bool:
        """Every edge is shared by exactly two faces."""
        return self.n_boundary_edges == 0 and self.n_nonmanifold_edges == 0

    @property
    def edge_manifold(self) -> bool:
        """No edge has more than two faces."""
        return self.n_nonmanifold_edges == 0

    @property
    def vertex_manifold(self) -> bool:
        """The faces around every referenced vertex form one fan."""
        return self.n_nonmanifold_vertices == 0

    @property
    def manifold(self) -> bool:
        """Edge-manifold and vertex-manifold."""
        return self.edge_manifold and self.vertex_manifold

    @property
    def oriented(self) -> bool:
        """Every edge of two faces is used once in each direction."""
        return self.n_misoriented_edges == 0

    @property
    def outward(self) -> bool:
        """The signed volume is positive."""
        return self.signed_volume > 0.0

    def problems(self) -> list[str]:
        """What fails, one short sentence per failure; empty when :attr:`ok`."""
        out = []
        if self.n_boundary_edges:
            out.append(f"not watertight: {self.n_boundary_edges} boundary edge(s)")
        if self.n_nonmanifold_edges:
            out.append(f"not edge-manifold: {self.n_nonmanifold_edges} edge(s) with more than two faces")
        if self.n_nonmanifold_vertices:
            out.append(f"not vertex-manifold: {self.n_nonmanifold_vertices} vertex(es) "
                       "with more than one fan")
        if self.n_misoriented_edges:
            out.append(f"not consistently oriented: {self.n_misoriented_edges} edge(s) "
                       "used twice in one direction")
        if not self.outward:
            out.append(f"not outward: signed volume {self.signed_volume:.6g} mm^3 is not positive")
        if self.n_self_intersecting_faces:
            out.append(f"self-intersecting: {self.n_self_intersecting_faces} face(s)")
        if self.n_degenerate_faces:
            out.append(f"{self.n_degenerate_faces} degenerate face(s) of (near) zero area")
        if self.n_duplicate_faces:
            out.append(f"{self.n_duplicate_faces} duplicate face(s)")
        if self.n_unreferenced_vertices:
            out.append(f"{self.n_unreferenced_vertices} unreferenced vertex(es)")
        return out

    @property
    def ok(self) -> bool:
        """No problem at all (the self-intersection count counts only when it was run)."""
        return not self.problems()

    def as_dict(self) -> dict:
        """Fields and verdicts as plain ints, floats, bools and ``None`` (JSON-ready)."""
        d = {k: (None if v is None else (float(v) if isinstance(v, float) else int(v)))
             for k, v in asdict(self).items()}
        d.update(watertight=self.watertight, edge_manifold=self.edge_manifold,
                 vertex_manifold=self.vertex_manifold, oriented=self.oriented,
                 outward=self.outward, ok=self.ok)
        return d


def _edge_table(F: np.ndarray, n: int):
    """Half-edges of ``F`` and their undirected edges.

    Returns ``he`` (3m, 2) directed half-edges (half-edge ``3 f + k`` runs from corner ``k``
    to corner ``k + 1`` of face ``f``), ``eid`` (3m,) index of each half-edge's undirected
    edge, ``edges`` (E, 2) sorted endpoint pairs and ``count`` (E,) faces per edge.

    Each undirected edge ``(lo, hi)`` is one ``int64`` key ``lo * n + hi``; the keys are
    sorted once (one 1-D sort, no ``np.unique`` over rows), so the edges come in increasing
    ``(lo, hi)`` order and ``eid`` numbers them in that order.
    """
    he = np.stack([F, np.roll(F, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1])
    order = np.argsort(key)
    sk = key[order]
    new = np.empty(len(sk), dtype=bool)
    new[:1] = True
    np.not_equal(sk[1:], sk[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    eid = np.empty(len(sk), dtype=np.intp)
    eid[order] = np.cumsum(new) - 1
    count = np.diff(np.append(starts, len(sk)))
    ukey = sk[starts]
    edges = np.stack([ukey // n, ukey % n], axis=1)
    return he, eid, edges, count


def _n_components(F: np.ndarray, n: int, edges: np.ndarray) -> tuple[int, np.ndarray]:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    return int(np.unique(labels[used]).size), labels


def _nonmanifold_vertices(F: np.ndarray, eid: np.ndarray, edges: np.ndarray, count: np.ndarray,
                          misoriented: np.ndarray) -> np.ndarray:
    """Referenced vertices whose incident faces form more than one fan.

    The graph has one node per (edge, endpoint) pair, ``2 e`` for the lower endpoint of
    edge ``e`` and ``2 e + 1`` for the higher; each face corner at vertex ``v`` joins the
    nodes of its two edges at ``v``.  The faces around ``v`` form one fan exactly when the
    nodes of ``v`` form one connected component.

    Most vertices are *regular*: every face at ``v`` has three distinct vertices and every
    edge at ``v`` has two faces that run it in opposite directions.  Around such a vertex
    the graph is a union of cycles, and stepping from a corner (half-edge ``h`` out of
    ``v``) across its incoming edge to the twin half-edge, which leaves ``v`` in the next
    face, walks one cycle; the vertex has one fan exactly when the walk from one of its
    corners visits all of them.  The walks run together, one step per round.  The other
    vertices are counted on the graph of their corners alone.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = F.shape[0]
    n = int(F.max()) + 1
    v = F.ravel()
    e_out = eid.reshape(m, 3)  # edge of half-edge k -> k+1, at corners k and k+1
    e_in = np.roll(e_out, 1, axis=1)  # edge of half-edge k-1 -> k, at corner k
    good_edge = (count == 2) & ~misoriented
    distinct = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    good_corner = (good_edge[e_out] & good_edge[e_in] & distinct[:, None]).ravel()
    irregular = np.bincount(v[~good_corner], minlength=n) > 0
    degree = np.bincount(v, minlength=n)
    bad = np.zeros(n, dtype=bool)

    # regular vertices: walk the cycle of one corner each
    he = np.arange(3 * m)
    h_in = np.roll(he.reshape(m, 3), 1, axis=1).ravel()  # the half-edge into each corner
    twin_sum = np.bincount(eid, weights=he, minlength=len(count))  # h + twin(h) on 2-face edges
    step = twin_sum[e_in.ravel()].astype(np.int64) - h_in  # the next corner round the vertex
    seed = np.full(n, -1, dtype=np.int64)
    seed[v] = he
    verts = np.flatnonzero((degree > 0) & ~irregular)
    start = seed[verts]
    cur = step[start]
    length = np.zeros(len(verts), dtype=np.int64)
    live = np.arange(len(verts))
    rounds, top = 1, int(degree.max())
    while live.size and rounds <= top:  # a walk closes within its vertex's degree
        back = cur == start
        length[live[back]] = rounds
        live, cur, start = live[~back], step[cur[~back]], start[~back]
        rounds += 1
    irregular[verts[live]] = True  # none: counted on the graph if ever one did not close
    done = np.ones(len(verts), dtype=bool)
    done[live] = False
    bad[verts[done & (length < degree[verts])]] = True

    # the other vertices: components of the graph of their corners
    if irregular.any():
        sel = np.flatnonzero(irregular[v])
        f, k = sel // 3, sel % 3
        eo, ei, vv = e_out[f, k], e_in[f, k], v[sel]
        node_out = 2 * eo + (edges[eo, 1] == vv)
        node_in = 2 * ei + (edges[ei, 1] == vv)
        # every node at an irregular vertex, linked or not (the lower node of an edge (v, v)
        # of a degenerate face is a component of its own, as in the graph of all corners)
        touched = np.unique(np.concatenate([eo, ei]))
        ends = np.stack([2 * touched, 2 * touched + 1], axis=1)
        nodes = ends[irregular[edges[touched]]]  # sorted: touched is, and 2e < 2e + 1
        src = np.searchsorted(nodes, node_out)
        dst = np.searchsorted(nodes, node_in)
        g = coo_matrix((np.ones(len(sel)), (src, dst)), shape=(len(nodes), len(nodes)))
        n_comp, comp = connected_components(g, directed=False)
        # every component lies at one vertex (a corner joins two nodes of the same vertex)
        comp_vertex = np.empty(n_comp, dtype=np.int64)
        comp_vertex[comp] = edges[nodes // 2, nodes % 2]
        bad |= np.bincount(comp_vertex, minlength=n) > 1
    return np.flatnonzero(bad)


@dataclass(frozen=True)
class _Defects:
    """The local invariants of a mesh, per edge and per face, for :func:`check_mesh` (which
    counts them) and :func:`problem_faces` (which locates them)."""

    he: np.ndarray            # (3m, 2) half-edges
    eid: np.ndarray           # (3m,) undirected edge of each half-edge
    edges: np.ndarray         # (E, 2)
    count: np.ndarray         # (E,) faces per edge
    misoriented: np.ndarray   # (E,) bool: two faces that run the edge the same way
    bad_vertices: np.ndarray  # indices of vertices whose faces form more than one fan
    degenerate: np.ndarray    # (m,) bool
    repeated: np.ndarray      # (m,) bool: the face and every copy of it
    n_duplicate: int          # faces equal to an earlier one


def _row_norm(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` for a last axis of 3, bit for bit (the squares summed
    left to right), without the strided reduction; raveled."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2).ravel()


def _cross_rows(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``np.cross(u, w)`` of two ``(m, 3)`` arrays, by components (``np.cross`` copies its
    operands, which costs more than the products on a mesh of millions of faces)."""
    return np.column_stack([u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1],
                            u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2],
                            u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]])


def _degenerate(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m,)`` bool: faces of area at most ``DEGENERATE_AREA_REL`` times the squared mean
    edge length of ``F`` (each face's three edges counted)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    u, w = b - a, c - a
    fa = 0.5 * _row_norm(_cross_rows(u, w))  # (b - a) x (c - a), as _face_cross
    # the three edges of every face, each edge's length summed once per face side
    total = float(_row_norm(u).sum() + _row_norm(c - b).sum() + _row_norm(w).sum())
    mean_edge = total / (3 * len(F)) if len(F) else 0.0
    return fa <= DEGENERATE_AREA_REL * mean_edge**2


def _defects(V: np.ndarray, F: np.ndarray, degenerate: np.ndarray | None = None) -> _Defects:
    """``degenerate``: the faces' degenerate-area verdicts when known (at the scale of a
    larger mesh that ``F`` is part of); default :func:`_degenerate` of ``F``."""
    n, m = V.shape[0], F.shape[0]
    he, eid, edges, count = _edge_table(F, n)
    # orientation: on an edge of two faces, exactly one half-edge runs low -> high
    n_forward = np.bincount(eid, weights=he[:, 0] < he[:, 1], minlength=len(edges))
    if degenerate is None:
        degenerate = _degenerate(V, F)
    # repeated faces: a face's vertex set {a <= b <= c} is its edge (a, b) (the smallest
    # edge key of its three, hence the smallest edge index) and c, one int64 key
    fkey = eid.reshape(m, 3).min(axis=1) * n + F.max(axis=1)
    order = np.argsort(fkey)
    sk = fkey[order]
    same = sk[1:] == sk[:-1]
    repeated = np.zeros(m, dtype=bool)
    repeated[order[1:][same]] = True
    repeated[order[:-1][same]] = True
    misoriented = (count == 2) & (n_forward != 1)
    return _Defects(he, eid, edges, count, misoriented,
                    _nonmanifold_vertices(F, eid, edges, count, misoriented),
                    degenerate, repeated, int(same.sum()))


#: Faces per box of :func:`self_intersecting_faces`: a larger mesh is tested box by box (a
#: third of the memory of one call; the boxes go to a pool's workers when one is given), and
#: so are the pairs with a changed face.
_SI_CHUNK = 6000


def _box_blocks(lo: np.ndarray, hi: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray, int]:
    """``(block, face)`` pairs: every block of :func:`_box_chunks`' grid that each face's
    box reaches (one pair per face and block, the first block of every face first), and
    the number of blocks of the grid."""
    m = len(lo)
    eps = 1e-6 * max(-float(lo.min()), float(hi.max()), 1.0)
    origin = lo.min(axis=0) - eps
    ext = hi.max(axis=0) + eps - origin
    # the faces' mean box size stands for their size; about `target` of them per block face
    d = hi - lo
    size = float(np.mean(np.maximum(np.maximum(d[:, 0], d[:, 1]), d[:, 2])))
    side = max(size * np.sqrt(target), float(ext.max()) / 64, 1e-300)
    dims = np.maximum(np.ceil(ext / side).astype(np.int64), 1)
    # any map of a coordinate to its block that never decreases keeps the guarantee (the
    # point two boxes share falls in both ranges); the products are >= 0, so astype floors
    r = 1.0 / side
    b0 = np.clip(((lo - (origin + eps)) * r).astype(np.int64), 0, dims - 1)
    b1 = np.clip(((hi - (origin - eps)) * r).astype(np.int64), 0, dims - 1)
    blk = (b0[:, 0] * dims[1] + b0[:, 1]) * dims[2] + b0[:, 2]
    multi = np.flatnonzero((b1[:, 0] != b0[:, 0]) | (b1[:, 1] != b0[:, 1]) | (b1[:, 2] != b0[:, 2]))
    n_blocks = int(dims.prod())
    if not multi.size:
        return blk, np.arange(m), n_blocks
    # the faces that reach into more than one block: the k-th block of a face's range,
    # k in [1, reps), decoded in the mixed radix of the range's sides
    span = b1[multi] - b0[multi] + 1
    reps = span.prod(axis=1)
    row = np.repeat(np.arange(len(multi)), reps - 1)
    k = np.arange(len(row)) - np.repeat(np.cumsum(reps - 1) - (reps - 1), reps - 1) + 1
    sp = span[row]
    c = np.stack([k // (sp[:, 2] * sp[:, 1]), (k // sp[:, 2]) % sp[:, 1], k % sp[:, 2]], axis=1)
    c += b0[multi][row]
    return (np.concatenate([blk, (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]]),
            np.concatenate([np.arange(m), multi[row]]), n_blocks)


def _box_chunks(lo: np.ndarray, hi: np.ndarray, target: int) -> list[np.ndarray]:
    """Sets of faces such that any two faces whose bounding boxes meet share a set.

    ``lo``, ``hi`` are the ``(m, 3)`` corners of the faces' boxes.  Space is cut into a
    grid of equal cubic blocks, of a side that puts about ``target`` faces of mean area in
    a block crossed by the surface, and each face goes to every block its box reaches,
    widened by a relative ``1e-6`` of the coordinates (most faces lie in one block).  Two
    boxes that meet share a point, and the block that holds it holds both faces.  Each set
    is in increasing face order; empty blocks give no set.
    """
    m = len(lo)
    blk, face, _ = _box_blocks(lo, hi, target)
    key = np.sort(blk * m + face)  # by block, then by face
    blk, face = key // m, key % m
    cuts = np.flatnonzero(blk[1:] != blk[:-1]) + 1
    return np.split(face, cuts)


#: Faces per block of the grid that picks the faces near the changed ones
#: (:func:`_near_changed`): smaller blocks than the boxes tested, so fewer faces are kept.
_NEAR_BLOCK = 256


def _near_changed(lo: np.ndarray, hi: np.ndarray, changed: np.ndarray,
                  target: int = _NEAR_BLOCK) -> np.ndarray:
    """``(m,)`` bool: the faces in a block of :func:`_box_blocks`' grid that a changed face
    reaches (so every face whose box meets a changed face's box, and more)."""
    blk, face, n_blocks = _box_blocks(lo, hi, target)
    touched = np.zeros(n_blocks, dtype=bool)
    touched[blk[changed[face]]] = True
    near = np.zeros(len(lo), dtype=bool)
    near[face[touched[blk]]] = True
    return near


def _self_intersecting(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Sorted faces of the pairs that libigl's exact (CGAL) test finds meeting."""
    from igl.copyleft.cgal import remesh_self_intersections

    if len(F) < 2:
        return np.zeros(0, dtype=np.int64)
    pairs = remesh_self_intersections(np.ascontiguousarray(V, dtype=np.float64),
                                      np.ascontiguousarray(F, dtype=np.int64),
                                      detect_only=True)[2]
    return np.unique(pairs).astype(np.int64)


def self_intersecting_faces(V, F, *, pool=None) -> np.ndarray:
    """Indices of the faces that meet another face of the same mesh anywhere but where
    they share vertices, by libigl's exact test (CGAL's predicates).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.
    pool : concurrent.futures.Executor, optional
        Test the boxes of a large mesh (see Notes) in its workers; the same faces.

    Returns
    -------
    (k,) int64 ndarray
        Sorted indices into ``F`` of the faces of every pair that
        ``igl.copyleft.cgal.remesh_self_intersections(..., detect_only=True)`` finds:
        two faces that share no vertex and cross, touch (a vertex or an edge of one on
        the other) or overlap in one plane; two that share one vertex and meet elsewhere
        too; two that share an edge and lie folded onto each other.  Not reported:
        exact duplicates (:func:`check_mesh` counts those separately).  The test is
        exact, so a gap of ``1e-9`` mm is a gap and a contact is a contact, and the
        answer is the same on every call and in every process.

    Notes
    -----
    The test looks at every pair of faces whose bounding boxes meet, each pair on its
    own.  A mesh of more than 6000 faces is cut into blocks of a grid such that every
    such pair lies together in at least one block, each block is tested as a mesh of its
    own faces (with their vertices, unmoved), in the pool's workers if one is given, and
    the selections are merged: the same faces as one call on the whole mesh, in a third
    of its memory (on the frog skeleton's 2.5 million faces one call took 950 MB more,
    the boxes 310 MB, in about the same time).  libigl holds Python's lock, so threads
    would not run the boxes at once.

    Examples
    --------
    >>> V = [[0, 0, 0], [2, 0, 0], [0, 2, 0], [1, 0.5, -1], [0.5, 1, 1]]
    >>> self_intersecting_faces(V, [[0, 1, 2], [0, 3, 4]]).tolist()
    [0, 1]
    """
    V, F = as_mesh(V, F)
    if len(F) <= _SI_CHUNK:
        return _self_intersecting(V, F)
    return _self_intersecting_in_boxes(V, F, pool=pool)


def _face_boxes(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``(m, 3)`` lower and upper corners of each face's bounding box."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)


def _self_intersecting_in_boxes(V: np.ndarray, F: np.ndarray, pool=None,
                                changed=None) -> np.ndarray:
    """:func:`self_intersecting_faces` on validated arrays, the faces cut into boxes of about
    ``_SI_CHUNK`` faces; each box is passed with only the vertices it uses.  ``pool``: an
    executor (``concurrent.futures``) that tests the boxes, a few at a time, in its
    workers; the same faces either way.

    ``changed`` (``(m,)`` bool), when given, limits the test to the pairs of faces of which
    at least one is changed.  Of a large mesh only the faces in the blocks of
    :func:`_box_blocks`' grid that a changed face reaches are kept (a pair whose boxes meet
    shares a block); those are cut into boxes, and only the boxes that hold a changed face
    are tested, each with its changed faces and the faces whose bounding box meets their
    common box (the unchanged face of a pair meets its changed face's box).  Faces that
    cross only unchanged faces are not reported; the caller knows there are none.
    """
    if changed is None:
        if len(F) <= _SI_CHUNK:
            parts = [np.arange(len(F))]
        else:
            parts = _box_chunks(*_face_boxes(V, F), _SI_CHUNK)
    else:
        changed = np.asarray(changed, dtype=bool)
        if not changed.any():
            return np.zeros(0, dtype=np.int64)
        lo, hi = _face_boxes(V, F)
        at = np.arange(len(F))
        if len(F) > _SI_CHUNK:
            # first only the faces in the blocks the changed ones reach (a pair whose boxes
            # meet shares such a block), then the boxes of those faces alone
            at = np.flatnonzero(_near_changed(lo, hi, changed))
            lo, hi, changed = lo[at], hi[at], changed[at]
        local = [np.arange(len(at))] if len(at) <= _SI_CHUNK else _box_chunks(lo, hi, _SI_CHUNK)
        parts = []
        for ids in local:
            mine = changed[ids]
            if not mine.any():
                continue
            a, b = lo[ids[mine]].min(axis=0), hi[ids[mine]].max(axis=0)
            meets = np.all((hi[ids] >= a) & (lo[ids] <= b), axis=1)
            if meets.sum() > 1:
                parts.append(at[ids[meets]])
    hit = np.zeros(len(F), dtype=bool)
    boxes = []
    for ids in parts:
        used, sub = np.unique(F[ids], return_inverse=True)
        boxes.append((ids, V[used], sub.reshape(-1, 3)))
    if pool is None or len(boxes) < 2:
        for ids, Vb, Fb in boxes:
            hit[ids[_self_intersecting(Vb, Fb)]] = True
    else:
        # about four tasks per worker, each of whole boxes: few round trips, even loads
        n_tasks = 4 * max(1, getattr(pool, "_max_workers", 2))
        batches = np.array_split(np.arange(len(boxes)), min(n_tasks, len(boxes)))
        futures = [pool.submit(_self_intersecting_boxes, [boxes[i][1:] for i in b])
                   for b in batches]
        for b, f in zip(batches, futures):
            for i, sel in zip(b, f.result()):
                hit[boxes[i][0][sel]] = True
    return np.flatnonzero(hit).astype(np.int64)


def _self_intersecting_boxes(boxes) -> list:
    """:func:`_self_intersecting` of each ``(V, F)`` box (a worker's task)."""
    return [_self_intersecting(Vb, Fb) for Vb, Fb in boxes]


def problem_faces(V, F, *, boundary: bool = True, candidates=None, moved=None,
                  changed=None, pool=None) -> np.ndarray:
    """Which faces take part in a failure of :func:`check_mesh`, ``(m,)`` bool.

    A face is flagged when it lies on a boundary edge (if ``boundary``), on an edge of
    three faces or more, on an edge its neighbour runs the same way (misoriented), at a
    vertex whose faces form more than one fan, or when it is degenerate, repeats another
    face, or crosses another face (:func:`self_intersecting_faces`).  It locates the
    problems that :func:`check_mesh` counts, so that a mesh made of pieces can re-make
    just the pieces that hold them.

    ``candidates`` (``(m,)`` bool), when given, limits the self-intersection test to those
    faces among themselves: the caller knows that no two other faces cross (they were
    tested before and have not moved) and includes every face that may meet a moved one.

    ``changed`` (``(m,)`` bool), when given instead, limits the self-intersection test to
    the pairs of faces of which at least one is changed: the caller knows that no two
    unchanged faces cross.  It finds the faces that a test of ``candidates`` holding every
    face whose box meets a changed one finds, with less to test.

    ``moved`` (``(m,)`` bool), when given, limits the local tests (edges, vertices, faces)
    to the faces that share a vertex with a moved face: the caller knows that the rest of
    the mesh held no local problem before and has not changed.  An edge or a vertex of a
    moved face has all its faces in that star, so its verdict is the one the whole mesh
    gives; every other edge and vertex is as it was.  The degenerate-area test runs on
    every face (its scale is the whole mesh's mean edge).

    ``pool`` (a ``concurrent.futures`` executor), when given, runs the self-intersection
    test of a large mesh in its workers, box by box (the same faces).

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> problem_faces(V, F).tolist()
    [False, False, False, False]
    >>> problem_faces(V, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 3, 2]]).tolist()
    [True, True, True, True]
    """
    if candidates is not None and changed is not None:
        raise ValueError("problem_faces: give candidates or changed, not both")
    V, F = as_mesh(V, F)
    n = V.shape[0]
    if moved is None:
        Fs, d = F, _defects(V, F)
    else:
        mv = np.zeros(n, dtype=bool)
        mv[F[np.asarray(moved, dtype=bool)]] = True  # the moved faces' vertices
        star = np.flatnonzero(mv[F].any(axis=1))      # every face at one of them
        degenerate = _degenerate(V, F)               # the whole mesh's scale, every face
        Fs = F[star]
        d = _defects(V, Fs, degenerate=degenerate[star])
    bad_edge = (d.count > 2) | d.misoriented
    if boundary:
        bad_edge |= d.count == 1
    bad_v = np.zeros(n, dtype=bool)
    bad_v[d.bad_vertices] = True
    if moved is not None:
        # only edges and vertices of moved faces have all their faces in the star
        bad_edge &= mv[d.edges].any(axis=1)
        bad_v &= mv
    bad_s = bad_edge[d.eid].reshape(len(Fs), 3).any(axis=1)
    bad_s |= bad_v[Fs].any(axis=1) | d.degenerate | d.repeated
    if moved is None:
        bad = bad_s
    else:
        bad = degenerate
        bad[star[bad_s]] = True
    if changed is not None:
        bad[_self_intersecting_in_boxes(V, F, pool=pool, changed=changed)] = True
    elif candidates is None:
        bad[self_intersecting_faces(V, F, pool=pool)] = True
    else:
        idx = np.flatnonzero(np.asarray(candidates, dtype=bool))
        if len(idx) > 1:
            bad[idx[_self_intersecting_in_boxes(V, F[idx], pool=pool)]] = True
    return bad


def check_mesh(V, F, *, self_intersections: bool = True) -> MeshCheck:
    """Count the invariants every slicerecon surface must keep (DESIGN.md, "Contracts").

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    self_intersections : bool
        Run the self-intersection test (libigl's exact test; by far the most expensive
        part).  When ``False``, :attr:`MeshCheck.n_self_intersecting_faces` is ``None``.

    Returns
    -------
    MeshCheck
        Counts and verdicts; ``check.ok`` is true and ``check.problems()`` empty for a
        closed, manifold, outward-oriented mesh with no self-intersection and no
        degenerate, duplicate or unreferenced element.

    Notes
    -----
    Everything except the self-intersections is computed with numpy and
    ``scipy.sparse.csgraph`` on the ``3 m`` half-edges, with no Python loop over faces.
    Edges are identified by their sorted vertex pair, so two faces repeating the same
    vertex index pair share an edge combinatorially even where their positions coincide
    with other vertices (duplicate vertex positions are not merged).

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> c = check_mesh(V, F)
    >>> c.ok, c.euler_characteristic, c.genus
    (True, 2, 0)
    >>> check_mesh(V, F[:3]).problems()
    ['not watertight: 3 boundary edge(s)']
    """
    V, F = as_mesh(V, F)
    n, m = V.shape[0], F.shape[0]
    d = _defects(V, F)
    edges, count = d.edges, d.count

    n_boundary = int(np.count_nonzero(count == 1))
    n_nonmanifold_e = int(np.count_nonzero(count > 2))
    n_misoriented = int(np.count_nonzero(d.misoriented))
    bad_v = d.bad_vertices

    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    n_used = int(np.count_nonzero(used))
    n_comp, _ = _n_components(F, n, edges)
    chi = n_used - len(edges) + m

    n_degenerate = int(np.count_nonzero(d.degenerate))
    n_duplicate = d.n_duplicate

    sv = volume(V, F)
    closed_manifold = n_boundary == 0 and n_nonmanifold_e == 0 and bad_v.size == 0 and n_misoriented == 0
    genus = (2 * n_comp - chi) // 2 if closed_manifold else None

    n_si = int(self_intersecting_faces(V, F).size) if self_intersections else None
    return MeshCheck(
        n_vertices=n, n_faces=m, n_edges=int(len(edges)), n_boundary_edges=n_boundary,
        n_nonmanifold_edges=n_nonmanifold_e, n_nonmanifold_vertices=int(bad_v.size),
        n_misoriented_edges=n_misoriented, signed_volume=sv, n_self_intersecting_faces=n_si,
        n_degenerate_faces=n_degenerate, n_duplicate_faces=n_duplicate,
        n_unreferenced_vertices=n - n_used, euler_characteristic=int(chi),
        n_components=n_comp, genus=None if genus is None else int(genus),
    )


def points_on_mesh(points, V, F) -> np.ndarray:
    """Exact distance from each point to the nearest point of the triangles, mm.

    Parameters
    ----------
    points : (k, 3) float
        Query points (mm), e.g. every vertex of every input contour lifted to its slice.
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (k,) float ndarray
        Unsigned Euclidean distances (libigl ``point_mesh_squared_distance``, an AABB tree
        over the triangles; exact point-to-triangle distances, unreferenced vertices
        ignored).  The contract "every contour vertex lies on the mesh" is
        ``points_on_mesh(p, V, F) <= ON_MESH_REL * mean edge length``.

    Raises
    ------
    MeshError
        If ``points`` is not ``(k, 3)`` finite.

    Examples
    --------
    >>> points_on_mesh([[0.2, 0.2, 1.0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    array([1.])
    """
    import igl

    V, F = as_mesh(V, F)
    P = _as_points(points, "points")
    if P.shape[0] == 0:
        return np.zeros(0)
    d2, _, _ = igl.point_mesh_squared_distance(P, V, F)
    return np.sqrt(np.maximum(d2, 0.0))


def _as_points(points, name: str) -> np.ndarray:
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2:
        raise MeshError(f"{name} must be (k, 3) float; got an array with {P.ndim} dimension(s)")
    if P.shape[1] != 3:
        raise MeshError(f"{name} must be (k, 3) float; got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise MeshError(f"{name} holds NaN or infinite values")
    return np.ascontiguousarray(P)


# --------------------------------------------------------------------------------------
# curvature
# --------------------------------------------------------------------------------------


def vertex_areas(V, F) -> np.ndarray:
    """Mixed Voronoi area of each vertex, ``(n,)`` float, mm^2 (Meyer et al. 2003).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (n,) float ndarray
        The diagonal of libigl's ``massmatrix(V, F, MASSMATRIX_TYPE_VORONOI)``: the Voronoi
        cell of the vertex within each non-obtuse incident triangle, and half or a quarter
        of an obtuse one.  The entries sum to :func:`area`; unreferenced vertices get 0.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> bool(np.isclose(vertex_areas(V, F).sum(), area(V, F)))
    True
    """
    import igl

    V, F = as_mesh(V, F)
    m = np.asarray(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal(), dtype=np.float64)
    # libigl sizes the matrix by the largest index used; trailing unreferenced vertices get 0
    return np.concatenate([m, np.zeros(V.shape[0] - m.shape[0])])


def _pointwise(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    out = np.full(values.shape, np.nan)
    ok = weights > 0
    out[ok] = values[ok] / weights[ok]
    return out


def mean_curvature_igl(V, F) -> np.ndarray:
    """Signed mean curvature ``H = (k1 + k2) / 2`` at each vertex, 1/mm, with libigl.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles of a closed mesh, counter-clockwise seen from outside.

    Returns
    -------
    (n,) float ndarray
        ``H_i = sign(-(L V)_i . N_i) * |(M^-1 L V)_i| / 2`` with ``L`` the cotangent
        Laplacian (``igl.cotmatrix``, negative semi-definite), ``M`` the mixed Voronoi mass
        matrix (:func:`vertex_areas`) and ``N_i`` the area-weighted vertex normal.  The
        discrete mean curvature normal of Meyer et al. (2003), ``-M^-1 L V / 2 = H n``.
        Positive on a sphere with outward normals (``H = 1/R``), negative where the
        surface is saddle-dominated towards the inside (inner equator of a thin-holed torus).
        ``NaN`` at unreferenced vertices.  At boundary vertices the value is not a
        curvature.

    See Also
    --------
    mean_curvature_meshlab : the same operator in pymeshlab, as an independent check.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    >>> H = mean_curvature_igl(s.vertices, s.faces)
    >>> bool(np.allclose(H, 0.5, rtol=1e-4))
    True
    """
    import igl

    V, F = as_mesh(V, F)
    L = igl.cotmatrix(V, F)
    m = vertex_areas(V, F)
    LV = L @ V
    N = igl.per_vertex_normals(V, F, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)
    sign = np.where(np.einsum("ij,ij->i", LV, N) > 0.0, -1.0, 1.0)
    return sign * _pointwise(0.5 * np.linalg.norm(LV, axis=1), m)


def gaussian_curvature_igl(V, F, *, integrated: bool = False) -> np.ndarray:
    """Gaussian curvature at each vertex by the angle defect, with libigl.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.
    integrated : bool
        Return the angle defect ``2 pi - sum of the corner angles`` itself (radians,
        ``igl.gaussian_curvature``) instead of the pointwise curvature.

    Returns
    -------
    (n,) float ndarray
        ``K_i = (2 pi - sum_j theta_j) / A_i`` in 1/mm^2 with ``A_i`` the mixed Voronoi
        area (:func:`vertex_areas`), or the defect alone when ``integrated``.  On a closed
        mesh the defects sum to ``2 pi chi`` exactly (discrete Gauss-Bonnet).  ``NaN`` at
        unreferenced vertices for the pointwise value; at boundary vertices the defect
        is not a curvature.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> bool(np.isclose(gaussian_curvature_igl(V, F, integrated=True).sum(), 4 * np.pi))
    True
    """
    import igl

    V, F = as_mesh(V, F)
    defect = np.asarray(igl.gaussian_curvature(V, F), dtype=np.float64)
    if integrated:
        used = np.zeros(V.shape[0], dtype=bool)
        used[F.ravel()] = True
        return np.where(used, defect, 0.0)
    return _pointwise(defect, vertex_areas(V, F))


def _meshlab_curvature(V, F, kind: str) -> np.ndarray:
    V, F = as_mesh(V, F)
    # The filter drops unreferenced vertices (renumbering the rest), so hand it only the
    # referenced ones and scatter the values back.
    used, Fc = np.unique(F, return_inverse=True)
    ms = _meshset(V[used], Fc.reshape(F.shape))
    ms.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype=kind)
    cm = ms.current_mesh()
    if cm.vertex_number() != used.size:
        raise RuntimeError("pymeshlab changed the vertex list while computing curvature")
    out = np.full(V.shape[0], np.nan)
    out[used] = cm.vertex_scalar_array()
    return out


def mean_curvature_meshlab(V, F) -> np.ndarray:
    """Signed mean curvature at each vertex, 1/mm, with pymeshlab.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles of a closed mesh, counter-clockwise seen from outside.

    Returns
    -------
    (n,) float ndarray
        pymeshlab ``compute_scalar_by_discrete_curvature_per_vertex(curvaturetype='Mean
        Curvature')``: the cotangent mean curvature normal over the mixed area (Meyer et
        al. 2003), its length halved and signed by the vertex normal, the same convention
        as :func:`mean_curvature_igl` (positive on a sphere with outward normals).  ``NaN``
        at unreferenced vertices.
    """
    return _meshlab_curvature(V, F, "Mean Curvature")


def gaussian_curvature_meshlab(V, F) -> np.ndarray:
    """Gaussian curvature at each vertex, 1/mm^2, with pymeshlab.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Returns
    -------
    (n,) float ndarray
        pymeshlab ``compute_scalar_by_discrete_curvature_per_vertex(curvaturetype=
        'Gaussian Curvature')``: the angle defect over the mixed area (Meyer et al. 2003).
        Its mixed area differs from libigl's at obtuse triangles, so the two agree to the
        discretisation error, not to round-off.  ``NaN`` at unreferenced vertices.
    """
    return _meshlab_curvature(V, F, "Gaussian Curvature")


# --------------------------------------------------------------------------------------
# mesh measures of section 5.3
# --------------------------------------------------------------------------------------


def surface_area(V, F, *, backend: str = "igl") -> float:
    """Surface area of the mesh, mm^2: the first mesh measure of the paper's section 5.3.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.
    backend : {"igl", "meshlab"}
        ``"igl"``: :func:`area` (numpy); ``"meshlab"``: :func:`area_meshlab`.
    """
    return area(V, F) if _check_backend(backend) == "igl" else area_meshlab(V, F)


def _mean_curvature(V, F, backend: str) -> np.ndarray:
    if _check_backend(backend) == "igl":
        return mean_curvature_igl(V, F)
    return mean_curvature_meshlab(V, F)


def mean_sq_mean_curvature(V, F, *, backend: str = "igl") -> float:
    """Area-weighted average of ``H^2`` over the surface, 1/mm^2 (paper section 5.3).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles of a closed mesh, counter-clockwise seen from outside.
    backend : {"igl", "meshlab"}
        Which library computes ``H`` (:func:`mean_curvature_igl` or
        :func:`mean_curvature_meshlab`).

    Returns
    -------
    float
        ``sum_i A_i H_i^2 / sum_i A_i`` with ``A_i`` the mixed Voronoi vertex areas of
        :func:`vertex_areas` (libigl's mass matrix, for both backends, so that the two
        differ only by ``H``).  ``1/R^2`` for a sphere of radius ``R``; scale-dependent
        (multiply by the area for the dimensionless Willmore-type energy).

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    >>> round(mean_sq_mean_curvature(s.vertices, s.faces), 4)
    0.25
    """
    H = _mean_curvature(V, F, backend)
    A = vertex_areas(V, F)
    ok = A > 0
    return float(np.sum(A[ok] * H[ok] ** 2) / np.sum(A[ok]))


def max_sq_mean_curvature(V, F, *, backend: str = "igl") -> float:
    """Largest ``H^2`` over the referenced vertices, 1/mm^2 (paper section 5.3).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles of a closed mesh.
    backend : {"igl", "meshlab"}
        Which library computes ``H``, as in :func:`mean_sq_mean_curvature`.

    Notes
    -----
    A per-vertex extreme: on a good mesh it converges to the largest ``H^2`` of the
    surface (``1/R^2`` on a sphere), but at a vertex whose mixed area is tiny (marching
    cubes slivers) the cotangent ``H`` is not a curvature, and the maximum can be orders of
    magnitude above the smooth surface's (a marching-cubes sphere of radius 9.7 mm on a
    1 mm grid gives about 1e5 / R^2).  Compare it only between meshes of like quality.
    """
    H = _mean_curvature(V, F, backend)
    return float(np.nanmax(H**2))


# --------------------------------------------------------------------------------------
# accuracy against a ground truth
# --------------------------------------------------------------------------------------


def _sample_surface(V: np.ndarray, F: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` points uniform by area on the triangles, from a generator seeded with ``seed``."""
    rng = np.random.default_rng(seed)
    fa = 0.5 * np.linalg.norm(_face_cross(V, F), axis=1)
    cdf = np.cumsum(fa)
    f = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right")
    f = np.minimum(f, len(F) - 1)
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    a, b, c = V[F[f, 0]], V[F[f, 1]], V[F[f, 2]]
    return a + u[:, None] * (b - a) + v[:, None] * (c - a)


def _check_sampling(density, max_samples) -> None:
    """The sampling options of :func:`surface_distance` and :func:`band_floor`."""
    if not (np.isfinite(density) and density > 0):
        raise SliceReconError(f"density must be a positive number of samples per mm^2; got {density!r}")
    if int(max_samples) < 1:
        raise SliceReconError(f"max_samples must be >= 1; got {max_samples!r}")


def _area_samples(V, F, name: str, *, density: float, max_samples: int, seed: int):
    """``(points, area)``: ``ceil(density * area)`` points (at most ``max_samples``) uniform
    by area on a validated mesh (:func:`_sample_surface`, seeded); zero area raises."""
    A = area(V, F)
    if not A > 0:
        raise MeshError(f"{name} has zero area; cannot sample it")
    return _sample_surface(V, F, int(min(max_samples, max(1, np.ceil(density * A)))), seed), A


def surface_distance(V, F, V_true, F_true, *, density: float = 4.0, max_samples: int = 1_000_000,
                     seed: int = 0, include_vertices: bool = True) -> dict:
    """Distances between a surface ``(V, F)`` and a ground-truth surface, and the volume error.

    Parameters
    ----------
    V : (n, 3) float
        Vertices of the surface to measure (mm).
    F : (m, 3) int
        Its triangles.
    V_true : (n', 3) float
        Vertices of the ground-truth surface (mm), in the same frame.
    F_true : (m', 3) int
        Its triangles.
    density : float
        Samples per mm^2 on each surface (> 0).
    max_samples : int
        Cap on the samples per surface (>= 1); when the cap binds, that surface's density
        is lower, and ``density_used`` says by how much.
    seed : int
        Seed of the sampling.  Each surface is sampled by its own generator seeded with
        ``seed``, so the result is deterministic and exactly symmetric in the two
        surfaces.
    include_vertices : bool
        Also measure from every vertex of each surface for the Hausdorff maximum.  Each
        query point costs about 20 microseconds, so on meshes of some 1e5 vertices the
        vertices dominate the run time; ``False`` takes the maximum over the samples only.

    Returns
    -------
    dict
        Plain floats and ints:

        ``mean``
            mean symmetric surface distance (ASSD): the mean of the distances over the
            union of both sample sets, ``(sum_a d(a, T) + sum_t d(t, S)) / (n_S + n_T)``;
        ``rms``
            root mean square over the same union;
        ``hd95``
            95th-percentile Hausdorff distance, the convention of medical segmentation
            evaluation: ``max(P95(d(a, T)), P95(d(t, S)))``, the larger of the two directed
            95th percentiles (linear interpolation between order statistics);
        ``hausdorff``
            ``max(max_a d(a, T), max_t d(t, S))`` over the samples **and all vertices** of
            both surfaces (samples only when ``include_vertices`` is false): a lower bound
            of the exact Hausdorff distance that converges with the density, exact when
            the farthest points are vertices;
        ``mean_to_true``, ``mean_from_true``, ``hd95_to_true``, ``hd95_from_true``
            the directed means and 95th percentiles (surface to truth, truth to surface);
        ``volume``, ``volume_true``, ``volume_error``, ``abs_volume_error``,
        ``rel_volume_error``
            signed volumes (mm^3), ``volume - volume_true`` (mm^3), its absolute value,
            and ``(volume - volume_true) / volume_true`` (``None`` when the true volume is
            0, as for an open patch);
        ``n_samples``, ``n_samples_true``, ``density_used``, ``density_used_true``
            sample counts and the densities they give (per mm^2).

    Notes
    -----
    Samples are uniform by area: a face drawn with probability proportional to its area,
    then a point uniform in the triangle, ``ceil(density * area)`` samples per surface
    (at most ``max_samples``).  Distances are exact point-to-triangle distances to the
    other surface (:func:`points_on_mesh`, libigl AABB tree).  The mean, RMS and
    percentiles use the area samples only (vertices would bias them towards finely
    meshed regions); the Hausdorff maximum adds the vertices.

    Raises
    ------
    MeshError
        If a mesh is malformed or has zero area.
    SliceReconError
        If ``density`` or ``max_samples`` is not positive.

    Examples
    --------
    >>> import trimesh
    >>> a = trimesh.creation.icosphere(subdivisions=4, radius=10.0)
    >>> d = surface_distance(a.vertices, a.faces, a.vertices * 1.05, a.faces)
    >>> round(d["mean"], 2), round(d["hd95"], 2), round(d["rel_volume_error"], 3)
    (0.5, 0.5, -0.136)
    """
    V, F = as_mesh(V, F, name="mesh")
    V_true, F_true = as_mesh(V_true, F_true, name="true mesh")
    _check_sampling(density, max_samples)
    sampling = dict(density=density, max_samples=max_samples, seed=seed)
    S, A = _area_samples(V, F, "mesh", **sampling)
    T, A_true = _area_samples(V_true, F_true, "true mesh", **sampling)
    n_s, n_t = len(S), len(T)

    d_st = points_on_mesh(np.concatenate([S, V]) if include_vertices else S, V_true, F_true)
    d_ts = points_on_mesh(np.concatenate([T, V_true]) if include_vertices else T, V, F)
    a_st, a_ts = d_st[:n_s], d_ts[:n_t]
    both = np.concatenate([a_st, a_ts])
    vol, vol_true = volume(V, F), volume(V_true, F_true)
    err = vol - vol_true
    return {
        "mean": float(both.mean()),
        "rms": float(np.sqrt(np.mean(both**2))),
        "hd95": float(max(np.percentile(a_st, 95), np.percentile(a_ts, 95))),
        "hausdorff": float(max(d_st.max(), d_ts.max())),
        "mean_to_true": float(a_st.mean()),
        "mean_from_true": float(a_ts.mean()),
        "hd95_to_true": float(np.percentile(a_st, 95)),
        "hd95_from_true": float(np.percentile(a_ts, 95)),
        "volume": float(vol),
        "volume_true": float(vol_true),
        "volume_error": float(err),
        "abs_volume_error": float(abs(err)),
        "rel_volume_error": float(err / vol_true) if vol_true != 0 else None,
        "n_samples": n_s,
        "n_samples_true": n_t,
        "density_used": float(n_s / A),
        "density_used_true": float(n_t / A_true),
    }


def band_floor(V_true, F_true, lo: float, hi: float, *, normal=(0.0, 0.0, 1.0),
               density: float = 4.0, max_samples: int = 1_000_000, seed: int = 0) -> dict:
    """The least directed HD95 from a true surface that any surface inside a band can have.

    A reconstruction whose caps close within half a slice spacing of the first and last
    contours lies in the band ``lo <= x . normal <= hi``.  A point of the true surface
    outside the band is at least its distance to the band from any such surface, so the
    95th percentile of those distances, over the same samples :func:`surface_distance`
    draws from the true surface (same ``density``, ``max_samples`` and ``seed``), is a
    lower bound of its ``hd95_from_true``, and hence of its ``hd95``, for every surface in
    the band.  A surface that reaches it cannot be beaten there by any surface in the band.

    Parameters
    ----------
    V_true : (n, 3) float
        Vertices of the true surface (mm).
    F_true : (m, 3) int
        Its triangles.
    lo, hi : float
        The band along ``normal`` (mm), ``lo <= hi``.
    normal : (3,) float
        The band's axis (normalised here); the slice normal of the stack.
    density, max_samples, seed
        As for :func:`surface_distance`.

    Returns
    -------
    dict
        ``hd95_floor`` (mm), ``max_floor`` (the farthest true sample from the band, mm) and
        ``outside`` (the fraction of the true samples outside the band).

    Raises
    ------
    MeshError
        If the mesh is malformed or has zero area.
    SliceReconError
        If the band, the normal, ``density`` or ``max_samples`` is not valid.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=5, radius=10.0)
    >>> f = band_floor(s.vertices, s.faces, -5.0, 5.0)   # z is uniform by area on a sphere
    >>> round(f["hd95_floor"], 1), round(f["outside"], 1)
    (4.5, 0.5)
    """
    V_true, F_true = as_mesh(V_true, F_true, name="true mesh")
    lo, hi = float(lo), float(hi)
    n = np.asarray(normal, dtype=float).reshape(-1)
    if n.shape != (3,) or not np.all(np.isfinite(n)) or not np.linalg.norm(n) > 0:
        raise SliceReconError(f"normal must be a finite non-zero 3-vector; got {normal!r}")
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise SliceReconError(f"the band must have finite lo <= hi; got {lo!r}, {hi!r}")
    _check_sampling(density, max_samples)
    T, _ = _area_samples(V_true, F_true, "true mesh", density=density, max_samples=max_samples,
                         seed=seed)
    h = T @ (n / np.linalg.norm(n))
    d = np.maximum(0.0, np.maximum(lo - h, h - hi))
    return {"hd95_floor": float(np.percentile(d, 95)), "max_floor": float(d.max()),
            "outside": float(np.mean(d > 0))}


# --------------------------------------------------------------------------------------
# dihedral angles and the report
# --------------------------------------------------------------------------------------


def dihedral_angles(V, F, *, signed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Angle between the normals of the two faces of each interior edge, radians.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, consistently oriented.
    signed : bool
        Give concave edges (the surface folds towards its outside, as inside a dent) a
        negative angle; convex edges stay positive.

    Returns
    -------
    edges : (E, 2) int64 ndarray
        The edges used by exactly two faces, as sorted vertex pairs ``(i, j)``, ``i < j``,
        in increasing order.
    angles : (E,) float ndarray
        ``atan2(|n1 x n2|, n1 . n2)`` in ``[0, pi]`` (``[-pi, pi]`` when ``signed``): 0 for
        two coplanar faces, ``pi/2`` across a cube edge.  This is the exterior (bending)
        angle, ``pi`` minus the interior dihedral angle.  Edges with a degenerate face get
        an angle computed from a zero normal (0).

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> e, a = dihedral_angles(V, F)
    >>> e[0].tolist(), round(float(a[0]), 6)
    ([0, 1], 1.570796)
    """
    V, F = as_mesh(V, F)
    n = V.shape[0]
    he, eid, edges, count = _edge_table(F, n)
    interior = count == 2
    order = np.argsort(eid, kind="stable")
    # The two half-edges of each interior edge are consecutive in ``order``.
    sel = interior[eid[order]]
    pairs = order[sel].reshape(-1, 2)
    cross = _face_cross(V, F)
    norm = np.linalg.norm(cross, axis=1, keepdims=True)
    N = np.divide(cross, norm, out=np.zeros_like(cross), where=norm > 0)
    n1, n2 = N[pairs[:, 0] // 3], N[pairs[:, 1] // 3]
    c = np.cross(n1, n2)
    ang = np.arctan2(np.linalg.norm(c, axis=1), np.einsum("ij,ij->i", n1, n2))
    if signed:
        h = he[pairs[:, 0]]
        e_dir = V[h[:, 1]] - V[h[:, 0]]
        # For the half-edge a -> b in face 1, n1 x n2 points along a -> b when convex.
        ang = np.where(np.einsum("ij,ij->i", c, e_dir) < 0.0, -ang, ang)
    return edges[interior], ang


#: A triangle with a corner over this many degrees is counted as a sliver by
#: :func:`mesh_report` (its third corner lies nearly on the opposite edge).
SLIVER_DEG = 170.0


def corner_angles(V, F) -> np.ndarray:
    """The three corner angles of each triangle, degrees, ``(m, 3)``: column ``k`` at
    corner ``F[:, k]``; libigl's ``internal_angles``.  Each row sums to 180; a face with a
    repeated or coincident corner gives NaN.

    >>> corner_angles([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).round(6).tolist()
    [[90.0, 45.0, 45.0]]
    """
    import igl

    V, F = as_mesh(V, F)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.degrees(igl.internal_angles(np.ascontiguousarray(V, dtype=np.float64),
                                              np.ascontiguousarray(F, dtype=np.int64)))


def angle_figures(V, F) -> dict:
    """``{"angle_min", "angle_max", "n_sliver_faces"}``: the least and largest corner angle
    (degrees, :func:`corner_angles`) and the faces with a corner over :data:`SLIVER_DEG`,
    faces with coincident corners left out (the angles ``None`` when no face is left).

    >>> angle_figures([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    {'angle_min': 45.0, 'angle_max': 90.0, 'n_sliver_faces': 0}
    """
    corners = corner_angles(V, F)
    sound = corners[~np.isnan(corners).any(axis=1)]
    return {"angle_min": float(sound.min()) if len(sound) else None,
            "angle_max": float(sound.max()) if len(sound) else None,
            "n_sliver_faces": int(np.sum(sound.max(axis=1) > SLIVER_DEG)) if len(sound) else 0}


def crease_figures(V, F, z_slices, *, tol: float = 1e-9) -> dict:
    """How much a lofted surface bends at its slices, from its dihedral angles.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm), slices at constant ``z``.
    F : (m, 3) int
        Triangles, consistently oriented.
    z_slices : (s,) float
        Heights of the slice planes (mm).
    tol : float
        Two heights within ``tol`` mm are the same.

    Returns
    -------
    dict
        ``crease``: the mean :func:`dihedral_angles` angle across the edges that lie on a
        slice plane over the mean across all other edges (issue 4's figure: at most 1.5).
        ``vs_rows``: the same numerator over the mean across the other horizontal edges.
        ``rows_over_others``: those horizontal edges over the non-horizontal ones (what the
        triangulation alone gives).  ``per_slice``: ``(s,)`` each slice's mean angle over
        that of the nearest rows of horizontal edges just below and above it (NaN for a
        slice with no horizontal edge or between straight walls, ``inf`` for a bend there);
        ``worst_slice``: their largest finite-or-infinite value (the crease where it is).

    Examples
    --------
    >>> import trimesh
    >>> m = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=32)
    >>> d = crease_figures(m.vertices, m.faces, [-1.0, 1.0])
    >>> round(d["crease"], 3) > 1.0  # the rims of a cylinder are creases
    True
    """
    V, F = as_mesh(V, F)
    zs = np.asarray(z_slices, dtype=float).ravel()
    edges, ang = dihedral_angles(V, F)
    z = V[edges, 2]
    flat = np.abs(z[:, 0] - z[:, 1]) < tol
    on = flat & (np.min(np.abs(z[:, :1] - zs[None, :]), axis=1) < tol)
    rows = flat & ~on
    out = {"crease": float(ang[on].mean() / ang[~on].mean()),
           "vs_rows": float(ang[on].mean() / ang[rows].mean()) if rows.any() else float("nan"),
           "rows_over_others": (float(ang[rows].mean() / ang[~flat].mean()) if rows.any()
                                else float("nan"))}
    zl, a = z[flat, 0], ang[flat]
    levels = np.unique(np.round(zl, 9))
    per = np.full(len(zs), np.nan)
    for i, zk in enumerate(zs):
        here = np.abs(zl - zk) < tol
        j = int(np.argmin(np.abs(levels - zk))) if len(levels) else 0
        nb = [levels[q] for q in (j - 1, j + 1) if 0 <= q < len(levels)]
        if not here.any() or not nb:
            continue
        near = float(np.mean([a[np.abs(zl - lv) < tol].mean() for lv in nb]))
        bend = float(a[here].mean())
        if near > 0:
            per[i] = bend / near
        elif bend > 1e-12:  # a bend between straight walls
            per[i] = np.inf
    out["per_slice"] = per
    out["worst_slice"] = float("nan") if np.isnan(per).all() else float(np.nanmax(per))
    return out


def mesh_report(V, F, *, truth=None, self_intersections: bool = True, density: float = 4.0,
                seed: int = 0) -> dict:
    """Every measure of one mesh in one JSON-serialisable dict.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    truth : tuple of ((n', 3) float, (m', 3) int), optional
        A ground-truth mesh ``(V_true, F_true)``; adds ``"accuracy"`` from
        :func:`surface_distance`.
    self_intersections : bool
        Passed to :func:`check_mesh`.
    density, seed
        Passed to :func:`surface_distance`.

    Returns
    -------
    dict
        ``"check"``: :meth:`MeshCheck.as_dict` and ``"problems"``; ``"area"``,
        ``"area_meshlab"`` (mm^2), ``"volume"``, ``"volume_meshlab"`` (mm^3, ``None`` when
        the mesh is not watertight); ``"mean_sq_mean_curvature"`` and
        ``"max_sq_mean_curvature"`` (1/mm^2) with libigl and with pymeshlab
        (``"..._meshlab"``); ``"dihedral_max"`` (radians, largest bending angle);
        ``"angle_min"`` and ``"angle_max"`` (degrees, the least and largest corner angle
        of the faces, :func:`corner_angles`, faces with coincident corners left out) and
        ``"n_sliver_faces"`` (faces with a corner over ``SLIVER_DEG`` = 170 degrees), as
        :func:`angle_figures`;
        ``"accuracy"`` when ``truth`` is given.  Values are plain Python ``float``, ``int``,
        ``bool``, ``str``, ``list`` or ``None``.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> r = mesh_report(V, F)
    >>> r["check"]["ok"], round(r["volume"], 6), round(r["volume_meshlab"], 6)
    (True, 0.166667, 0.166667)
    """
    V, F = as_mesh(V, F)
    chk = check_mesh(V, F, self_intersections=self_intersections)
    out: dict = {"check": chk.as_dict(), "problems": chk.problems()}
    out["area"] = area(V, F)
    out["area_meshlab"] = area_meshlab(V, F)
    out["volume"] = volume(V, F)
    try:
        out["volume_meshlab"] = volume_meshlab(V, F)
    except MeshError:
        out["volume_meshlab"] = None
    for b, suffix in (("igl", ""), ("meshlab", "_meshlab")):
        out["mean_sq_mean_curvature" + suffix] = mean_sq_mean_curvature(V, F, backend=b)
        out["max_sq_mean_curvature" + suffix] = max_sq_mean_curvature(V, F, backend=b)
    _, ang = dihedral_angles(V, F)
    out["dihedral_max"] = float(ang.max()) if ang.size else None
    out.update(angle_figures(V, F))
    if truth is not None:
        try:
            V_true, F_true = truth
        except (TypeError, ValueError) as exc:
            raise MeshError("truth must be a pair (V_true, F_true)") from exc
        out["accuracy"] = surface_distance(V, F, V_true, F_true, density=density, seed=seed)
    return out
