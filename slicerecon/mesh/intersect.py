"""A second exact self-intersection test, independent of libigl's: every pair of faces whose
bounding boxes meet (a uniform grid), tested with orientation predicates that are exact (a
float64 evaluation with an error bound, and integer arithmetic where the bound leaves the
sign in doubt).  :func:`slicerecon.mesh.checks.self_intersecting_faces` (CGAL's test
through libigl) is the one the contract check runs; this one is the reference it must agree
with (``tests/test_contract.py``).

What counts as meeting, for two faces that share ``s`` vertex indices:

* ``s = 0``: the closed triangles have a point in common (crossing, touching at a vertex or
  along an edge, overlapping in one plane);
* ``s = 1``: they have a point in common other than the shared vertex;
* ``s = 2``: they lie in one plane on the same side of the shared edge (folded onto each
  other);
* ``s = 3`` (the same face twice) is not reported: :func:`~slicerecon.mesh.checks.check_mesh`
  counts duplicate faces on their own.

Two distinct vertices at one position are not one vertex here (they are for CGAL's test,
which finds no contact there); the contract check counts them on their own
(``n_coincident_vertices``), so the two tests are compared on meshes without them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["intersecting_faces"]

#: Relative error bound of the float64 orientation determinants, against the sum of the
#: absolute values of their terms (Shewchuk's first bounds are about 8e-16 for orient3d and
#: 3.4e-16 for orient2d; this is looser, so a sign it leaves is certain, and the doubtful
#: ones are recomputed exactly in integers).
_FILTER_REL = 1e-13


def _as_integers(rows: np.ndarray) -> np.ndarray:
    """The float rows as Python integers (an object array) on one common scale ``2^s``:
    every float64 is ``M 2^e`` with an integer ``M`` of 53 bits, so ``M 2^(e - s)`` for the
    least ``s`` of the batch is an exact integer, and the signs of the determinants below,
    homogeneous in the coordinates, are the same on them."""
    mant, exp = np.frexp(rows)
    M = (mant * 2.0**53).astype(np.int64)
    e = exp.astype(np.int64) - 53
    low = int(e[M != 0].min()) if np.any(M != 0) else 0
    shift = np.where(M != 0, e - low, 0)
    return M.astype(object) * np.power(2, shift.astype(object))


def _signs(values: np.ndarray) -> np.ndarray:
    return np.array([(v > 0) - (v < 0) for v in values], dtype=np.int8)


def _o3_exact(rows: np.ndarray) -> np.ndarray:
    """Exact signs of orient3d for ``(k, 12)`` rows ``a, b, c, d``, in integers."""
    x = _as_integers(rows)
    a, b, c, d = x[:, 0:3], x[:, 3:6], x[:, 6:9], x[:, 9:12]
    u, v, w = b - a, c - a, d - a
    det = (u[:, 0] * (v[:, 1] * w[:, 2] - v[:, 2] * w[:, 1])
           - u[:, 1] * (v[:, 0] * w[:, 2] - v[:, 2] * w[:, 0])
           + u[:, 2] * (v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0]))
    return _signs(det)


def _o2_exact(rows: np.ndarray) -> np.ndarray:
    """Exact signs of orient2d for ``(k, 6)`` rows ``a, b, c``, in integers."""
    x = _as_integers(rows)
    a, b, c = x[:, 0:2], x[:, 2:4], x[:, 4:6]
    return _signs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                  - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def orient3d(a, b, c, d) -> np.ndarray:
    """Exact sign of ``det[b - a, c - a, d - a]`` for ``(k, 3)`` float rows: ``+1`` where
    ``d`` lies on the side of the plane ``abc`` that its normal ``(b - a) x (c - a)`` points
    to, ``-1`` on the other, ``0`` on the plane."""
    u, v, w = b - a, c - a, d - a
    m0 = v[:, 1] * w[:, 2] - v[:, 2] * w[:, 1]
    m1 = v[:, 0] * w[:, 2] - v[:, 2] * w[:, 0]
    m2 = v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0]
    det = u[:, 0] * m0 - u[:, 1] * m1 + u[:, 2] * m2
    au, av, aw = np.abs(u), np.abs(v), np.abs(w)
    perm = (au[:, 0] * (av[:, 1] * aw[:, 2] + av[:, 2] * aw[:, 1])
            + au[:, 1] * (av[:, 0] * aw[:, 2] + av[:, 2] * aw[:, 0])
            + au[:, 2] * (av[:, 0] * aw[:, 1] + av[:, 1] * aw[:, 0]))
    sign = np.sign(det).astype(np.int8)
    doubt = (np.abs(det) <= _FILTER_REL * perm) & (perm > 0)
    sign[perm == 0] = 0  # every term is an exact zero
    if doubt.any():
        sign[doubt] = _o3_exact(np.hstack([a[doubt], b[doubt], c[doubt], d[doubt]]))
    return sign


def orient2d(a, b, c) -> np.ndarray:
    """Exact sign of ``(b - a) x (c - a)`` for ``(k, 2)`` float rows (``+1``: ``c`` left of
    ``a -> b``)."""
    p = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
    q = (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    det = p - q
    sign = np.sign(det).astype(np.int8)
    scale = np.abs(p) + np.abs(q)
    doubt = (np.abs(det) <= _FILTER_REL * scale) & (scale > 0)
    if doubt.any():
        sign[doubt] = _o2_exact(np.hstack([a[doubt], b[doubt], c[doubt]]))
    return sign


# ---------------------------------------------------------------- the pairs to test


def _box_pairs(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(p, 2)`` sorted face pairs ``i < j`` whose closed bounding boxes meet: each face is
    put in every cell of a uniform grid (cells twice the median box size) that its box
    reaches, and the pairs of each cell are kept where the boxes meet."""
    m = len(lo)
    if m < 2:
        return np.zeros((0, 2), dtype=np.int64)
    base = lo.min(axis=0)
    cell = 2.0 * float(np.median((hi - lo).max(axis=1)))
    span = float((hi.max(axis=0) - base).max())
    if not cell > 0.0:
        cell = span if span > 0 else 1.0
    cell = max(cell, span / 512.0)  # at most 512 cells a side
    i0 = np.floor((lo - base) / cell).astype(np.int64)
    i1 = np.floor((hi - base) / cell).astype(np.int64)
    n = i1 - i0 + 1
    dims = i1.max(axis=0) + 1
    per = n.prod(axis=1)
    face = np.repeat(np.arange(m), per)
    k = np.arange(len(face)) - np.repeat(np.cumsum(per) - per, per)
    nx, ny = n[face, 0], n[face, 1]
    cx = i0[face, 0] + k % nx
    cy = i0[face, 1] + (k // nx) % ny
    cz = i0[face, 2] + k // (nx * ny)
    key = (cz * dims[1] + cy) * dims[0] + cx
    order = np.argsort(key, kind="stable")
    key, face = key[order], face[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    group_end = np.repeat(ends, ends - starts)
    count = group_end - np.arange(len(key)) - 1  # partners after each entry in its cell
    first = np.repeat(np.arange(len(key)), count)
    second = first + 1 + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count))
    a, b = face[first], face[second]
    i, j = np.minimum(a, b), np.maximum(a, b)
    meet = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1) & (i != j)
    key = np.unique(i[meet] * m + j[meet])  # a pair that shares several cells, once
    return np.column_stack([key // m, key % m])


# ---------------------------------------------------------------- the predicates


def _drop_axis(points: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``(k, 2)``: each row's coordinates other than ``axis`` (an exact projection)."""
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    return np.take_along_axis(points, keep, axis=1)


def _normal_axis(a, b, c) -> np.ndarray:
    """The axis along which each triangle's normal is largest: projecting along it keeps
    the triangle's orientation in its plane (up to the normal component's sign)."""
    return np.argmax(np.abs(np.cross(b - a, c - a)), axis=1)


def _on_segment(p, q, x) -> np.ndarray:
    """For ``x`` collinear with ``p q`` (2D): whether it lies on the closed segment."""
    return np.all((np.minimum(p, q) <= x) & (x <= np.maximum(p, q)), axis=1)


def _segments_meet_2d(p, q, a, b) -> np.ndarray:
    """Closed 2D segments ``p q`` and ``a b`` have a point in common."""
    d1, d2 = orient2d(p, q, a), orient2d(p, q, b)
    d3, d4 = orient2d(a, b, p), orient2d(a, b, q)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    return (proper | ((d1 == 0) & _on_segment(p, q, a)) | ((d2 == 0) & _on_segment(p, q, b))
            | ((d3 == 0) & _on_segment(a, b, p)) | ((d4 == 0) & _on_segment(a, b, q)))


def _in_triangle_2d(x, a, b, c) -> np.ndarray:
    """``x`` in the closed 2D triangle ``abc`` (either orientation, not degenerate)."""
    s1, s2, s3 = orient2d(a, b, x), orient2d(b, c, x), orient2d(c, a, x)
    return ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))


def _segment_meets_triangle(p, q, a, b, c) -> np.ndarray:
    """The closed segment ``p q`` and the closed triangle ``abc`` (3D) have a point in common."""
    op, oq = orient3d(a, b, c, p), orient3d(a, b, c, q)
    hit = np.zeros(len(p), dtype=bool)
    cross = (op * oq <= 0) & ~((op == 0) & (oq == 0))
    if cross.any():
        i = np.flatnonzero(cross)
        s1 = orient3d(p[i], q[i], a[i], b[i])
        s2 = orient3d(p[i], q[i], b[i], c[i])
        s3 = orient3d(p[i], q[i], c[i], a[i])
        hit[i] = (((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0)))
    flat = (op == 0) & (oq == 0)
    if flat.any():
        i = np.flatnonzero(flat)
        ax = _normal_axis(a[i], b[i], c[i])
        P, Q, A, B, C = (_drop_axis(x[i], ax) for x in (p, q, a, b, c))
        hit[i] = (_in_triangle_2d(P, A, B, C) | _in_triangle_2d(Q, A, B, C)
                  | _segments_meet_2d(P, Q, A, B) | _segments_meet_2d(P, Q, B, C)
                  | _segments_meet_2d(P, Q, C, A))
    return hit


def _in_cone(v, c, d, x) -> np.ndarray:
    """For ``x`` in the plane of the triangle ``v c d``: whether the direction ``x - v``
    lies in the triangle's closed angle at ``v`` (so the segment ``v x`` enters it)."""
    ax = _normal_axis(v, c, d)
    V, C, D, X = (_drop_axis(y, ax) for y in (v, c, d, x))
    s = orient2d(V, C, D)
    return (orient2d(V, C, X) * s >= 0) & (orient2d(V, X, D) * s >= 0)


def _pairs_meet(V, F, pairs) -> np.ndarray:
    """``(p,)`` bool: the pairs of faces that meet, by the rules of the module docstring."""
    f, g = F[pairs[:, 0]], F[pairs[:, 1]]
    eq = f[:, :, None] == g[:, None, :]  # (p, 3, 3): corner i of f is corner j of g
    s = eq.any(axis=2).sum(axis=1)
    hit = np.zeros(len(pairs), dtype=bool)

    i = np.flatnonzero(s == 0)
    if len(i):
        A, B = V[f[i]], V[g[i]]
        h = np.zeros(len(i), dtype=bool)
        for k in range(3):
            p, q = A[:, k], A[:, (k + 1) % 3]
            h |= _segment_meets_triangle(p, q, B[:, 0], B[:, 1], B[:, 2])
            p, q = B[:, k], B[:, (k + 1) % 3]
            h |= _segment_meets_triangle(p, q, A[:, 0], A[:, 1], A[:, 2])
        hit[i] = h

    for n_shared, test in ((1, _one_shared), (2, _edge_shared)):
        i = np.flatnonzero(s == n_shared)
        if len(i):
            # each face's shared corners first (a stable sort keeps their order in f)
            fi, gi, e = f[i], g[i], eq[i]
            fr = np.take_along_axis(fi, np.argsort(~e.any(axis=2), axis=1, kind="stable"), 1)
            gr = np.take_along_axis(gi, np.argsort(~e.any(axis=1), axis=1, kind="stable"), 1)
            if n_shared == 2:  # g's shared corners in f's order
                swap = gr[:, 0] != fr[:, 0]
                gr[swap, :2] = gr[swap, 1::-1]
            hit[i] = test(V[fr], V[gr])
    return hit


def _one_shared(A, B) -> np.ndarray:
    """Faces ``(v, a, b)`` and ``(v, c, d)`` (rows of corners, the shared one first) meet
    somewhere other than ``v``: the far edge of one meets the other, or an edge at ``v``
    lies in the other's plane and leaves ``v`` into it."""
    v, a, b = A[:, 0], A[:, 1], A[:, 2]
    c, d = B[:, 1], B[:, 2]
    hit = _segment_meets_triangle(a, b, v, c, d) | _segment_meets_triangle(c, d, v, a, b)
    for x, (p, q, r) in ((a, (v, c, d)), (b, (v, c, d)), (c, (v, a, b)), (d, (v, a, b))):
        todo = ~hit & (orient3d(p, q, r, x) == 0)
        if todo.any():
            j = np.flatnonzero(todo)
            hit[j] = _in_cone(p[j], q[j], r[j], x[j])
    return hit


def _edge_shared(A, B) -> np.ndarray:
    """Faces ``(v, w, a)`` and ``(v, w, b)`` (the shared edge first, in the same order)
    fold onto each other: ``b`` in the plane of ``v w a`` and on the same side of ``v w``
    as ``a``."""
    v, w, a, b = A[:, 0], A[:, 1], A[:, 2], B[:, 2]
    hit = np.zeros(len(A), dtype=bool)
    flat = orient3d(v, w, a, b) == 0
    if flat.any():
        j = np.flatnonzero(flat)
        ax = _normal_axis(v[j], w[j], a[j])
        Vp, Wp, Ap, Bp = (_drop_axis(x[j], ax) for x in (v, w, a, b))
        hit[j] = orient2d(Vp, Wp, Ap) * orient2d(Vp, Wp, Bp) > 0
    return hit


#: Face pairs tested at once (bounds the memory of the narrow phase).
_PAIRS_CHUNK = 200_000


def intersecting_faces(V, F) -> np.ndarray:
    """Sorted indices of the faces that meet another face of the mesh, by the rules of
    this module's docstring (exact; an independent reference for
    :func:`slicerecon.mesh.checks.self_intersecting_faces`).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles (degenerate ones are not tested: the contract check counts them).

    Returns
    -------
    (k,) int64 ndarray

    Examples
    --------
    Two faces that share vertex 0 and cross elsewhere; then two folded onto each other
    across their shared edge:

    >>> V = [[0, 0, 0], [2, 0, 0], [0, 2, 0], [1, 0.5, -1], [0.5, 1, 1]]
    >>> intersecting_faces(V, [[0, 1, 2], [0, 3, 4]]).tolist()
    [0, 1]
    >>> V = [[0, 0, 0], [2, 0, 0], [1, 2, 0], [1, 1, 0], [1, -1, 0]]
    >>> intersecting_faces(V, [[0, 1, 2], [1, 0, 3]]).tolist()
    [0, 1]
    >>> intersecting_faces(V, [[0, 1, 2], [1, 0, 4]]).tolist()
    []
    """
    from .geometry import as_mesh

    V, F = as_mesh(V, F)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    live = np.flatnonzero(np.any(n != 0, axis=1) & (F[:, 0] != F[:, 1])
                          & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0]))
    if len(live) < 2:
        return np.zeros(0, dtype=np.int64)
    Fl = F[live]
    lo = np.minimum(np.minimum(a[live], b[live]), c[live])
    hi = np.maximum(np.maximum(a[live], b[live]), c[live])
    pairs = _box_pairs(lo, hi)
    hit = np.zeros(len(Fl), dtype=bool)
    for s in range(0, len(pairs), _PAIRS_CHUNK):
        p = pairs[s:s + _PAIRS_CHUNK]
        meet = _pairs_meet(V, Fl, p)
        hit[p[meet].ravel()] = True
    return np.sort(live[hit]).astype(np.int64)
