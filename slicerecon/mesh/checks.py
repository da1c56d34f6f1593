"""The contract every output keeps, checked: watertight, 2-manifold, outward, free of
self-intersections and of degenerate, duplicate or unreferenced elements.

:func:`check_mesh` gives the whole verdict (:class:`MeshCheck`, with the Euler
characteristic, components and genus); :func:`problem_faces` the faces that break it, as
the loft's repair rounds need them; :func:`self_intersecting_faces` libigl's exact test,
cut into boxes; :func:`points_on_mesh` whether points lie on the surface.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..tolerances import BODY_THICKNESS_REL, BOX_WIDEN_REL, DEGENERATE_AREA_REL
from .geometry import _as_points, _cross_rows, _row_norm, as_mesh, volume

__all__ = ['MeshCheck', 'check_mesh', 'contract_check', 'written_vertices',
           'self_intersecting_faces', 'problem_faces', 'points_on_mesh']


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
    n_coincident_vertices : int
        Referenced vertices at exactly the position of another referenced vertex (two
        sheets touching through distinct vertices, or faces lying on each other through
        them: CGAL's test takes such vertices for one and sees no contact there).
    n_thin_components : int
        Components that enclose no body: mean thickness ``2 |volume| / area`` below
        :attr:`min_thickness` (two sheets on each other, a flat patch closed on itself).
        Counted on closed, manifold meshes only.
    n_inward_components : int
        Components whose orientation is not that of a solid's boundary: where ``w`` is the
        winding number of the other components at a vertex of this one, an outward
        component (positive volume) must have ``w = 0`` and an inward one (a cavity's wall)
        ``w = 1`` (a solid inside a solid, or a cavity's wall outside any solid, is
        inward).  Counted on closed, manifold meshes only; a component is tested against
        the components whose bounding box holds its vertex (any other winds 0 around it).
    min_thickness : float
        The thickness (mm) below which a component counts as thin.
    closed : bool
        Whether a closed surface was asked for: ``False`` for an open one (``--cap none``),
        whose boundary edges, volume and components' bodies are then no problem.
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
    n_coincident_vertices: int = 0
    n_thin_components: int = 0
    n_inward_components: int = 0
    min_thickness: float = 0.0
    closed: bool = True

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
        if self.n_boundary_edges and self.closed:
            out.append(f"not watertight: {self.n_boundary_edges} boundary edge(s)")
        if self.n_nonmanifold_edges:
            out.append(f"not edge-manifold: {self.n_nonmanifold_edges} edge(s) with more than two faces")
        if self.n_nonmanifold_vertices:
            out.append(f"not vertex-manifold: {self.n_nonmanifold_vertices} vertex(es) "
                       "with more than one fan")
        if self.n_misoriented_edges:
            out.append(f"not consistently oriented: {self.n_misoriented_edges} edge(s) "
                       "used twice in one direction")
        if self.closed and not self.outward:
            out.append(f"not outward: signed volume {self.signed_volume:.6g} mm^3 is not positive")
        if self.closed and self.n_inward_components:
            out.append(f"not outward: {self.n_inward_components} component(s) facing inward "
                       "outside any cavity (or outward inside one)")
        if self.closed and self.n_thin_components:
            out.append(f"no body: {self.n_thin_components} component(s) enclosing no volume "
                       f"(2 |volume| / area under {self.min_thickness:.3g} mm)")
        if self.n_coincident_vertices:
            out.append(f"{self.n_coincident_vertices} vertex(es) at the position of another "
                       "vertex")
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
        d = {k: (None if v is None else (float(v) if isinstance(v, float)
                                         else (v if isinstance(v, bool) else int(v))))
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
    eps = BOX_WIDEN_REL * max(-float(lo.min()), float(hi.max()), 1.0)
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


def self_intersecting_faces(V, F, *, pool=None, progress: bool = False) -> np.ndarray:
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
    progress : bool
        A tqdm bar over the boxes of a large mesh (on stderr).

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
    return _self_intersecting_in_boxes(V, F, pool=pool, progress=progress)


def _face_boxes(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``(m, 3)`` lower and upper corners of each face's bounding box."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)


def _self_intersecting_in_boxes(V: np.ndarray, F: np.ndarray, pool=None,
                                changed=None, progress: bool = False) -> np.ndarray:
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
    ``progress``: a tqdm bar over the boxes tested (on stderr).
    """
    from tqdm import tqdm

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
    bar = tqdm(total=len(boxes), desc="checking", unit="box", leave=False,
               disable=not progress or len(boxes) < 2)
    if pool is None or len(boxes) < 2:
        for ids, Vb, Fb in boxes:
            hit[ids[_self_intersecting(Vb, Fb)]] = True
            bar.update(1)
    else:
        # about four tasks per worker, each of whole boxes: few round trips, even loads
        n_tasks = 4 * max(1, getattr(pool, "_max_workers", 2))
        batches = np.array_split(np.arange(len(boxes)), min(n_tasks, len(boxes)))
        futures = [pool.submit(_self_intersecting_boxes, [boxes[i][1:] for i in b])
                   for b in batches]
        for b, f in zip(batches, futures):
            for i, sel in zip(b, f.result()):
                hit[boxes[i][0][sel]] = True
            bar.update(len(b))
    bar.close()
    return np.flatnonzero(hit).astype(np.int64)


def _self_intersecting_boxes(boxes) -> list:
    """:func:`_self_intersecting` of each ``(V, F)`` box (a worker's task)."""
    return [_self_intersecting(Vb, Fb) for Vb, Fb in boxes]


def problem_faces(V, F, *, boundary: bool = True, candidates=None, moved=None,
                  changed=None, pool=None, progress: bool = False) -> np.ndarray:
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
    test of a large mesh in its workers, box by box (the same faces).  ``progress``: a
    tqdm bar over those boxes (on stderr).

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
        bad[_self_intersecting_in_boxes(V, F, pool=pool, changed=changed,
                                        progress=progress)] = True
    elif candidates is None:
        bad[self_intersecting_faces(V, F, pool=pool, progress=progress)] = True
    else:
        idx = np.flatnonzero(np.asarray(candidates, dtype=bool))
        if len(idx) > 1:
            sel = _self_intersecting_in_boxes(V, F[idx], pool=pool, progress=progress)
            bad[idx[sel]] = True
    return bad


def _coincident_vertices(V: np.ndarray, used: np.ndarray) -> int:
    """How many referenced vertices share their exact position with another referenced one."""
    idx = np.flatnonzero(used)
    P = V[idx]
    order = np.lexsort((P[:, 2], P[:, 1], P[:, 0]))
    P = P[order]
    same = np.all(P[1:] == P[:-1], axis=1)
    hit = np.zeros(len(P), dtype=bool)
    hit[1:] |= same
    hit[:-1] |= same
    return int(np.count_nonzero(hit))


def _bodies(V: np.ndarray, F: np.ndarray, vertex_comp: np.ndarray, *,
            min_thickness: float) -> tuple[int, int]:
    """``(thin, inward)``: the components of a closed, manifold, oriented mesh that enclose
    no body (mean thickness ``2 |volume| / area`` under ``min_thickness``) and those whose
    orientation is not a solid's (see :class:`MeshCheck`)."""
    comp_ids, face_comp = np.unique(vertex_comp[F[:, 0]], return_inverse=True)
    k = len(comp_ids)
    P = V - V[F].reshape(-1, 3).mean(axis=0)  # centred: less round-off in the volumes
    a, b, c = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
    cr = _cross_rows(b - a, c - a)
    area = np.bincount(face_comp, weights=0.5 * _row_norm(cr), minlength=k)
    vol = np.bincount(face_comp, weights=np.einsum("ij,ij->i", a, _cross_rows(b, c)) / 6.0,
                      minlength=k)
    thin = int(np.count_nonzero(2.0 * np.abs(vol) < min_thickness * area))
    inward = 0
    if k > 1:
        first = np.zeros(k, dtype=np.intp)
        first[face_comp[::-1]] = np.arange(len(F))[::-1]  # each component's first face
        order = np.argsort(face_comp, kind="stable")
        starts = np.searchsorted(face_comp[order], np.arange(k))
        lo = np.minimum.reduceat(np.minimum(np.minimum(a, b), c)[order], starts)
        hi = np.maximum.reduceat(np.maximum(np.maximum(a, b), c)[order], starts)
        for ci in range(k):
            # the winding number of the other components at a vertex of this one (its own
            # is not a whole number on it); a component whose box does not hold the point
            # winds 0 around it
            p = P[F[first[ci], 0]]
            around = np.flatnonzero(np.all((lo <= p) & (p <= hi), axis=1))
            around = around[around != ci]
            rest = 0.0
            if len(around):
                sel = np.isin(face_comp, around)
                rest = float(_solid_angles(p, a[sel], b[sel], c[sel]).sum() / (4.0 * np.pi))
            inward += int(round(rest) != (1 if vol[ci] < 0 else 0))
    return thin, inward


def _solid_angles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The signed solid angle at the point ``p`` of each triangle ``(a, b, c)`` (rows), by
    Van Oosterom and Strackee's formula (0 for a triangle with a corner at ``p``)."""
    r1, r2, r3 = a - p, b - p, c - p
    l1, l2, l3 = _row_norm(r1), _row_norm(r2), _row_norm(r3)
    det = np.einsum("ij,ij->i", r1, _cross_rows(r2, r3))
    den = (l1 * l2 * l3 + np.einsum("ij,ij->i", r1, r2) * l3
           + np.einsum("ij,ij->i", r1, r3) * l2 + np.einsum("ij,ij->i", r2, r3) * l1)
    return 2.0 * np.arctan2(det, den)


def check_mesh(V, F, *, self_intersections: bool | str = True, closed: bool = True,
               min_thickness: float | None = None) -> MeshCheck:
    """Count the invariants every slicerecon surface must keep (DESIGN.md, "Contracts").

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    self_intersections : bool or str
        Run the self-intersection test (libigl's exact test, :func:`self_intersecting_faces`;
        by far the most expensive part).  ``"reference"`` runs the independent test of
        :func:`slicerecon.mesh.intersect.intersecting_faces` instead (the two agree on
        meshes without coincident vertices).  When ``False``,
        :attr:`MeshCheck.n_self_intersecting_faces` is ``None``.
    closed : bool
        A closed surface is asked for (the default); ``False`` for an open one, whose
        boundary edges, volume and components' bodies are then not problems.
    min_thickness : float, optional
        The least mean thickness ``2 |volume| / area`` (mm) of a component that encloses a
        body; default ``BODY_THICKNESS_REL`` times the mean edge length.  slicerecon's
        surfaces are checked at ``BODY_THICKNESS_REL`` times the stack's pixel.

    Returns
    -------
    MeshCheck
        Counts and verdicts; ``check.ok`` is true and ``check.problems()`` empty for a
        closed, manifold, outward-oriented mesh with no self-intersection and no
        degenerate, duplicate or unreferenced element, no two vertices at one position, and
        every component a body (see :class:`MeshCheck`).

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
    n_comp, labels = _n_components(F, n, edges)
    chi = n_used - len(edges) + m

    n_degenerate = int(np.count_nonzero(d.degenerate))
    n_duplicate = d.n_duplicate

    sv = volume(V, F)
    closed_manifold = n_boundary == 0 and n_nonmanifold_e == 0 and bad_v.size == 0 and n_misoriented == 0
    genus = (2 * n_comp - chi) // 2 if closed_manifold else None

    if self_intersections == "reference":
        from .intersect import intersecting_faces

        n_si = int(intersecting_faces(V, F).size)
    else:
        n_si = int(self_intersecting_faces(V, F).size) if self_intersections else None
    if min_thickness is None:
        min_thickness = BODY_THICKNESS_REL * _mean_edge(V, edges)
    thin = inward = 0
    if closed_manifold and closed:
        thin, inward = _bodies(V, F, labels, min_thickness=float(min_thickness))
    return MeshCheck(
        n_vertices=n, n_faces=m, n_edges=int(len(edges)), n_boundary_edges=n_boundary,
        n_nonmanifold_edges=n_nonmanifold_e, n_nonmanifold_vertices=int(bad_v.size),
        n_misoriented_edges=n_misoriented, signed_volume=sv, n_self_intersecting_faces=n_si,
        n_degenerate_faces=n_degenerate, n_duplicate_faces=n_duplicate,
        n_unreferenced_vertices=n - n_used, euler_characteristic=int(chi),
        n_components=n_comp, genus=None if genus is None else int(genus),
        n_coincident_vertices=_coincident_vertices(V, used), n_thin_components=thin,
        n_inward_components=inward, min_thickness=float(min_thickness), closed=bool(closed),
    )


def _mean_edge(V: np.ndarray, edges: np.ndarray) -> float:
    return float(_row_norm(V[edges[:, 0]] - V[edges[:, 1]]).mean()) if len(edges) else 0.0


def written_vertices(V) -> np.ndarray:
    """``(n, 3)`` float64: the vertices as every mesh file slicerecon writes holds them,
    rounded to float32 (PLY and STL store float32; :func:`slicerecon.io.meshes.write_mesh`
    writes VTP, VTK and OBJ with the same values), so that the contract is checked on what
    is written.

    >>> written_vertices([[0.1, 1.0, 3.0]]).tolist() == [[float(np.float32(0.1)), 1.0, 3.0]]
    True
    """
    return np.asarray(V, dtype=np.float64).astype(np.float32).astype(np.float64)


def contract_check(V, F, *, pixel: float | None = None, closed: bool = True,
                   self_intersections: bool = True, subject: str = "the surface") -> MeshCheck:
    """The contract every output keeps, on the vertices as they are written
    (:func:`written_vertices`, which the callers pass): the verdict of
    :func:`check_mesh`, every component's body measured against ``BODY_THICKNESS_REL`` of
    the stack's ``pixel`` (``min(dy, dx)``, mm).

    ``self_intersections=False`` where these very values were tested already (a loft's
    repair rounds test its surface as the file will hold it).

    Returns
    -------
    MeshCheck
        The verdict, which passed.

    Raises
    ------
    ContractError
        ``subject`` (the file, the label and the method) and each defect, in one line.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> contract_check(V, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).ok
    True
    >>> from slicerecon.errors import ContractError
    >>> try:
    ...     contract_check(V[:3], [[0, 1, 2], [0, 2, 1]], subject="label 2")
    ... except ContractError as exc:
    ...     print(str(exc).split("; ")[1])
    no body: 1 component(s) enclosing no volume (2 |volume| / area under 0.0114 mm)
    """
    from ..errors import ContractError

    thick = None if pixel is None else BODY_THICKNESS_REL * float(pixel)
    verdict = check_mesh(V, F, self_intersections=self_intersections, closed=closed,
                         min_thickness=thick)
    if not verdict.ok:
        raise ContractError(f"{subject} is not a valid solid ({'; '.join(verdict.problems())}); "
                            "nothing written")
    return verdict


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
