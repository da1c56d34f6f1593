"""Accuracy against a ground-truth surface: symmetric surface distances (mean, 95 %,
Hausdorff) by area-uniform sampling, and the floor a slice band puts under them.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError, SliceReconError
from ..mesh.checks import points_on_mesh
from ..mesh.geometry import _face_cross, area, as_mesh, volume

__all__ = ['surface_distance', 'band_floor']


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
    d_st = _distances_to(S, V if include_vertices else None, V_true, F_true)
    d_ts = _distances_to(T, V_true if include_vertices else None, V, F)
    return {**_distance_summary(d_st, d_ts, len(S), len(T)),
            **_volume_errors(V, F, V_true, F_true),
            **_sampling_summary(len(S), len(T), A, A_true)}


def _distances_to(samples: np.ndarray, vertices, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Distances from the samples, then from ``vertices`` (if not None), to the mesh ``(V, F)``.

    Parameters
    ----------
    samples : (s, 3) float
        Area samples of one surface (mm).
    vertices : (n, 3) float or None
        That surface's vertices, measured after the samples; None for the samples only.
    V : (n', 3) float
        Vertices of the other surface (mm).
    F : (m', 3) int
        Its triangles.

    Returns
    -------
    (s,) or (s + n,) float
        Exact point-to-triangle distances (mm), :func:`points_on_mesh`; the first ``s`` are
        the samples'.
    """
    return points_on_mesh(np.concatenate([samples, vertices]) if vertices is not None else samples,
                          V, F)


def _distance_summary(d_st: np.ndarray, d_ts: np.ndarray, n_s: int, n_t: int) -> dict:
    """The symmetric and directed distance statistics of :func:`surface_distance`.

    Parameters
    ----------
    d_st : (n_s,) or (n_s + n,) float
        Distances from the surface's samples (then its vertices) to the true surface (mm).
    d_ts : (n_t,) or (n_t + n',) float
        Distances from the true surface's samples (then its vertices) to the surface (mm).
    n_s, n_t : int
        How many of each are area samples: mean, RMS and percentiles use those only; the
        Hausdorff maximum uses all.

    Returns
    -------
    dict
        ``mean``, ``rms``, ``hd95``, ``hausdorff``, ``mean_to_true``, ``mean_from_true``,
        ``hd95_to_true``, ``hd95_from_true`` as floats (mm).
    """
    a_st, a_ts = d_st[:n_s], d_ts[:n_t]
    both = np.concatenate([a_st, a_ts])
    return {
        "mean": float(both.mean()),
        "rms": float(np.sqrt(np.mean(both**2))),
        "hd95": float(max(np.percentile(a_st, 95), np.percentile(a_ts, 95))),
        "hausdorff": float(max(d_st.max(), d_ts.max())),
        "mean_to_true": float(a_st.mean()),
        "mean_from_true": float(a_ts.mean()),
        "hd95_to_true": float(np.percentile(a_st, 95)),
        "hd95_from_true": float(np.percentile(a_ts, 95)),
    }


def _volume_errors(V: np.ndarray, F: np.ndarray, V_true: np.ndarray, F_true: np.ndarray) -> dict:
    """Signed volumes of both meshes and the volume error of :func:`surface_distance`.

    Returns
    -------
    dict
        ``volume``, ``volume_true``, ``volume_error``, ``abs_volume_error`` (mm^3) and
        ``rel_volume_error`` (``None`` when the true volume is 0).
    """
    vol, vol_true = volume(V, F), volume(V_true, F_true)
    err = vol - vol_true
    return {
        "volume": float(vol),
        "volume_true": float(vol_true),
        "volume_error": float(err),
        "abs_volume_error": float(abs(err)),
        "rel_volume_error": float(err / vol_true) if vol_true != 0 else None,
    }


def _sampling_summary(n_s: int, n_t: int, A: float, A_true: float) -> dict:
    """``n_samples``, ``n_samples_true`` and the densities they give per mm^2 of area ``A``, ``A_true``."""
    return {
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
