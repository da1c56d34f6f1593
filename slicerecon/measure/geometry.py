"""Area and curvature of triangle meshes, each with libigl and with pymeshlab, which must
agree, the volume with pymeshlab (numpy's is :func:`slicerecon.mesh.geometry.volume`), and the
mesh measures of the b-morph paper's section 5.3 (:func:`surface_area`,
:func:`mean_sq_mean_curvature`, :func:`max_sq_mean_curvature`).

libigl and pymeshlab are imported only inside the functions that call them.
"""

from __future__ import annotations

import numpy as np
from ..errors import MeshError, MethodError
from ..mesh.geometry import as_mesh
from ..mesh.meshlab import _meshset

__all__ = ['area_igl', 'area_meshlab', 'volume_meshlab', 'vertex_areas', 'mean_curvature_igl', 'mean_curvature_meshlab', 'gaussian_curvature_igl', 'gaussian_curvature_meshlab', 'surface_area', 'mean_sq_mean_curvature', 'max_sq_mean_curvature']


#: Names accepted by the ``backend`` option of the curvature measures.
BACKENDS = ("igl", "meshlab")


def _check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise MethodError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    return backend


def area_igl(V, F) -> float:
    """Total surface area, mm^2, computed by libigl.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.

    Returns
    -------
    float
        Half the sum of ``igl.doublearea(V, F)``, twice the area of each triangle (libigl
        takes the root of the squared areas of its projections on the three coordinate
        planes).  Degenerate triangles count 0.

    See Also
    --------
    area_meshlab : the same figure from pymeshlab, as an independent check.
    slicerecon.mesh.geometry.area : the same figure in numpy, which the loft uses.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> bool(np.isclose(area_igl(V, F), 1.5 + np.sqrt(3) / 2, rtol=1e-15))
    True
    """
    import igl

    V, F = as_mesh(V, F)
    return float(0.5 * np.sum(igl.doublearea(V, F)))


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
    coarse to check :func:`area_igl` against.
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
        of an obtuse one.  The entries sum to :func:`area_igl`; unreferenced vertices get 0.

    Examples
    --------
    >>> V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    >>> bool(np.isclose(vertex_areas(V, F).sum(), area_igl(V, F)))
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


def surface_area(V, F, *, backend: str = "igl") -> float:
    """Surface area of the mesh, mm^2: the first mesh measure of the paper's section 5.3.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mm).
    F : (m, 3) int
        Triangles.
    backend : {"igl", "meshlab"}
        Which library computes it: :func:`area_igl` (``igl.doublearea``) or
        :func:`area_meshlab`.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=5, radius=2.0)
    >>> a = [surface_area(s.vertices, s.faces, backend=b) for b in BACKENDS]
    >>> [round(x / (16 * np.pi), 4) for x in a]   # 4 pi R^2, inscribed: a little below
    [0.9997, 0.9997]
    """
    return area_igl(V, F) if _check_backend(backend) == "igl" else area_meshlab(V, F)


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
