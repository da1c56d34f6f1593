"""Sub-pixel smoothing of marching-squares loops: a Fourier low-pass in arc length, held
within half a pixel of the pixel boundary and clear of the loops it faces.

The b-morph (paper, section 3) needs smooth curves: the ball-map fans out at the convex
vertices of a polygon and collapses at its reflex ones, so the staircase of a pixel boundary
goes before any correspondence is sought.  This removes that staircase and nothing that the
pixel data resolve; :func:`slicerecon.contours.slices.slice_contours` (Notes, step 4) states
the numbers.  Everything here is in pixel units, all loops of a slice at once.
"""

from __future__ import annotations

import numpy as np

from ..tolerances import CONTOUR_MAX_SHIFT_PX
from .packed import _Packed

#: Smoothing: the raw polyline is first sampled uniformly at this step, in pixels.
SMOOTH_STEP_PX = 0.5
#: Smoothing: Fourier modes of wavelength at least this (pixels of arc length) pass untouched.
SMOOTH_PASS_PX = 16.0
#: Smoothing: Fourier modes of wavelength at most this are removed; in between, raised cosine.
SMOOTH_STOP_PX = 8.0
#: Smoothing: no two facing samples (of two loops, or of one loop's two sides of a slit or a
#: neck) are brought closer than this, in pixels.
SMOOTH_CLEARANCE_PX = 0.5
#: Smoothing: samples of one loop face each other when more than this much arc apart (pixels).
SMOOTH_FACING_ARC_PX = 4.0


def _lowpass(loops_px: list[np.ndarray]) -> list[np.ndarray]:
    """Smooth pixel loops: uniform samples, Fourier low-pass in arc length, shift clamp.

    All loops of a slice at once: the uniform sampling and the gains are vectorised across
    loops by laying the loops end to end on one arc-length axis; only the FFTs go loop by
    loop.

    Parameters
    ----------
    loops_px : list of (n, 2) float ndarray
        Closed loops in pixel ``(x, y)``, first point not repeated.

    Returns
    -------
    list of (m, 2) float ndarray
        Each loop's ``max(3, round(perimeter / SMOOTH_STEP_PX))`` smoothed samples.
    """
    return _Lowpass(loops_px).loops()


class _Lowpass:
    """The low-pass of :func:`_lowpass`, prepared once: its samples lie at uniform arc
    lengths of the raw loops, by which :mod:`.fidelity` splices edge-bound vertices into
    them; :meth:`loops` can tighten the clamp sample by sample.

    Attributes
    ----------
    u : (k, 2) float ndarray
        The uniform samples of the raw loops (pixels), loop after loop.
    reach : (k,) float ndarray
        How far each may move: ``CONTOUR_MAX_SHIFT_PX``, less where it faces another sample
        (:func:`_clearance_reach`).
    """

    def __init__(self, loops_px: list[np.ndarray]):
        self.u, self.owner, q, n, self.first, self.perimeter = _uniform_samples(loops_px)
        self.gain = _band_gains(self.perimeter, self.owner, q, n)
        self.shift = _fourier_filtered(self.u, self.gain, self.first) - self.u
        self.reach = np.minimum(CONTOUR_MAX_SHIFT_PX, _clearance_reach(self.u, self.owner, q, n))

    def loops(self, limit: np.ndarray | None = None) -> list[np.ndarray]:
        """The smoothed loops, each sample's move shortened to its reach and to ``limit``
        (``(k,)`` pixels, per sample) if given."""
        reach = self.reach if limit is None else np.minimum(self.reach, limit)
        return np.split(_clamped(self.u, self.shift, reach), self.first[1:])


def _arc_length_axis(pk: _Packed) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every loop of ``pk`` closed and laid on one arc-length axis, a gap of 1 between loops.

    Returns
    -------
    xp : (N + L,) float ndarray
        Arc length of each vertex on the common axis, ascending; each loop's first point is
        repeated at the end, at ``base + perimeter``.
    fp : (N + L, 2) float ndarray
        The vertex at each ``xp``, for :func:`numpy.interp`.
    perimeter, base : (L,) float ndarray
        Each loop's length and where it starts on the axis.
    """
    n_loops = len(pk.sizes)
    seg = np.linalg.norm(pk.pts[pk.nxt] - pk.pts, axis=1)
    perimeter = np.add.reduceat(seg, pk.start)
    s_vertex = np.cumsum(seg) - seg
    s_local = s_vertex - s_vertex[pk.start][pk.owner]
    base = np.concatenate([[0.0], np.cumsum(perimeter + 1.0)[:-1]])  # a gap of 1 between loops
    # each loop closed by repeating its first point at arc length = perimeter
    n_closed = len(pk.pts) + n_loops
    at_vertex = np.arange(len(pk.pts)) + pk.owner
    at_close = pk.start + pk.sizes + np.arange(n_loops)
    xp = np.empty(n_closed)
    fp = np.empty((n_closed, 2))
    xp[at_vertex] = s_local + base[pk.owner]
    xp[at_close] = perimeter + base
    fp[at_vertex] = pk.pts
    fp[at_close] = pk.pts[pk.start]
    return xp, fp, perimeter, base


def _uniform_samples(loops_px: list[np.ndarray]):
    """Each loop sampled uniformly in arc length, about ``SMOOTH_STEP_PX`` apart.

    Returns
    -------
    u : (k, 2) float ndarray
        The samples, loop after loop, each loop's starting at its first point.
    owner, q : (k,) int ndarray
        Each sample's loop and its index on that loop.
    n : (L,) int ndarray
        Samples per loop, ``max(3, round(perimeter / SMOOTH_STEP_PX))``.
    first : (L,) int ndarray
        Index in ``u`` of each loop's first sample.
    perimeter : (L,) float ndarray
        Each loop's length in pixels.
    """
    pk = _Packed(loops_px)
    n_loops = len(loops_px)
    xp, fp, perimeter, base = _arc_length_axis(pk)
    n = np.maximum(3, np.rint(perimeter / SMOOTH_STEP_PX).astype(np.intp))
    owner = np.repeat(np.arange(n_loops), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    q = np.arange(owner.size) - first[owner]
    t = base[owner] + perimeter[owner] * q / n[owner]
    u = np.column_stack([np.interp(t, xp, fp[:, 0]), np.interp(t, xp, fp[:, 1])])
    return u, owner, q, n, first, perimeter


def _band_gains(perimeter: np.ndarray, owner: np.ndarray, q: np.ndarray,
                n: np.ndarray) -> np.ndarray:
    """``(k,)`` gain of each FFT bin: 1 for wavelengths ``>= SMOOTH_PASS_PX``, 0 for
    ``<= SMOOTH_STOP_PX``, a raised cosine in between; the mean and first harmonics
    (``|mode| <= 1``) always 1.  Arguments as :func:`_uniform_samples` returns them: bin
    ``q`` of loop ``owner`` has mode ``min(q, n - q)``."""
    k = np.minimum(q, n[owner] - q)  # |mode number| of each FFT bin
    wavelength = np.divide(perimeter[owner], k, out=np.full(k.shape, np.inf), where=k > 0)
    ramp = np.clip((wavelength - SMOOTH_STOP_PX) / (SMOOTH_PASS_PX - SMOOTH_STOP_PX), 0.0, 1.0)
    gain = 0.5 - 0.5 * np.cos(np.pi * ramp)
    gain[k <= 1] = 1.0  # centroid and best-fit ellipse always kept: a loop never vanishes
    return gain


def _fourier_filtered(u: np.ndarray, gain: np.ndarray, first: np.ndarray) -> np.ndarray:
    """``(k, 2)`` each loop's samples ``u`` (from index ``first``) filtered by its Fourier
    series, bin by bin times ``gain``: one FFT per loop."""
    z = u[:, 0] + 1j * u[:, 1]
    parts = np.split(z, first[1:])
    gains = np.split(gain, first[1:])
    z = np.concatenate([np.fft.ifft(np.fft.fft(zi) * gi) for zi, gi in zip(parts, gains)])
    return np.column_stack([z.real, z.imag])


def _clamped(u: np.ndarray, shift: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """``(k, 2)`` the samples ``u`` moved by ``shift``, each move shortened to at most its
    ``reach`` (pixels)."""
    length = np.linalg.norm(shift, axis=1)
    scale = np.minimum(1.0, reach / np.maximum(length, 1e-300))
    return u + shift * scale[:, None]


def _clearance_reach(u: np.ndarray, owner: np.ndarray, q: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``(k,)`` how far (pixels) each smoothing sample may move and keep
    ``SMOOTH_CLEARANCE_PX`` from every sample it faces: one of another loop, or of its own
    loop more than ``SMOOTH_FACING_ARC_PX`` of arc away (the far side of a slit or a neck).

    Two facing samples ``d`` apart may each move ``(d - SMOOTH_CLEARANCE_PX) / 2``, so no
    two end closer than the clearance (and none that started closer moves at all); every
    other sample gets ``inf``.  ``owner``, ``q``: each sample's loop and its index on it,
    ``n`` the samples per loop (:func:`_lowpass`'s uniform samples, ``SMOOTH_STEP_PX``
    apart).
    """
    from scipy.spatial import cKDTree

    reach = np.full(len(u), np.inf)
    r = 2.0 * CONTOUR_MAX_SHIFT_PX + SMOOTH_CLEARANCE_PX  # farther apart, no clamp needed
    pairs = cKDTree(u).query_pairs(r=r, output_type="ndarray")
    if not len(pairs):
        return reach
    i, j = pairs[:, 0], pairs[:, 1]
    same = owner[i] == owner[j]
    gap = np.abs(q[i] - q[j])
    arc = np.minimum(gap, n[owner[i]] - gap) * SMOOTH_STEP_PX
    facing = ~same | (arc > SMOOTH_FACING_ARC_PX)
    i, j = i[facing], j[facing]
    d = np.linalg.norm(u[i] - u[j], axis=1)
    allowed = np.maximum(0.0, 0.5 * (d - SMOOTH_CLEARANCE_PX))
    np.minimum.at(reach, i, allowed)
    np.minimum.at(reach, j, allowed)
    return reach
