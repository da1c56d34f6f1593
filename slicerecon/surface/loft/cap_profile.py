"""The profile of a smooth cap's trajectories in the (travel, rise) plane: a fillet that
leaves the contour at the slab's speed and levels off with no bend at either end, then a
flat run (:func:`cap_profile`), its inverse at given heights (:func:`cap_travel_at_rise`),
and both from one tabulation (:class:`CapProfile`)."""

from __future__ import annotations

import numpy as np

__all__ = ["cap_profile", "cap_travel_at_rise", "CapProfile"]


#: Nodes of the fillet's tabulated angle integral (trapezoid rule, linear in between):
#: positions to about 1e-6 of the fillet length, directions to 1.5 alpha / 1024.
_FILLET_NODES = 1025


def cap_profile(tau: np.ndarray, reach: np.ndarray, height: float, lead: np.ndarray):
    """In-plane travel and rise of cap trajectories at profile parameters ``tau``, ``(k, r)`` each.

    The profile in the (travel, rise) plane leaves the contour with in-plane speed
    ``v = lead / height`` per unit rise (matching the slab on the other side of the
    contour), turns until it is horizontal at ``rise = height``, and runs flat to
    ``travel = reach``: a fillet and a plateau.  The fillet's angle above the horizontal
    falls from its start ``alpha`` (``tan alpha = height / lead``) as
    ``alpha (1 - 3x^2 + 2x^3)`` of its arc-length fraction ``x``, so its curvature
    ``6 alpha x (1 - x) / S`` is zero where it leaves the contour and where it meets the
    plateau: the cap continues the slab's direction with no bend at the contour (the slab's
    own curvature there is small), and bends most halfway up.  Where the fillet would need
    more travel than ``reach`` (a nearly flat start on a small region) the profile is the
    cubic Bezier with control points ``(0, 0)``, ``(lead, height)`` twice and
    ``(reach, height)``: monotone in both travel and rise, and also with no curvature at
    either end.
    ``tau`` is the fraction of the profile's arc length.

    Parameters
    ----------
    tau : (r,) float in [0, 1]
    reach : (k,) float
        Distance from each contour vertex to the point it closes to.
    height : float
        Height of the cap (mm).
    lead : (k,) float
        ``v * height``, clipped to ``[0, reach]``.
    """
    return _profile_at(_fillet_tables(reach, height, lead), tau)


def cap_travel_at_rise(rise, reach: np.ndarray, height: float, lead: np.ndarray) -> np.ndarray:
    """In-plane travel of the :func:`cap_profile` curves where they reach heights ``rise``.

    The inverse that horizontal rows need: a row at one height crosses each vertex's
    profile where that profile has risen so far, so each vertex keeps its own start
    direction (the slab's) however its fillet differs from its neighbours'.

    Parameters
    ----------
    rise : (r,) float in [0, height)
        Heights of the rows above the contour (mm).
    reach, height, lead
        As :func:`cap_profile`.

    Returns
    -------
    (k, r) float
        The travel of each vertex's profile at each height: on the fillet, or on the cubic
        Bezier where the fillet does not fit; the profile rises strictly until ``height``,
        so the travel is unique.
    """
    return _travel_at_rise(_fillet_tables(reach, height, lead), rise)


class CapProfile:
    """The :func:`cap_profile` curves of ``k`` vertices with their fillets tabulated once:
    :meth:`at` is :func:`cap_profile`, :meth:`travel_at_rise` is :func:`cap_travel_at_rise`
    (a dome's rows need both, the second at heights the first gives)."""

    def __init__(self, reach: np.ndarray, height: float, lead: np.ndarray):
        self._tables = _fillet_tables(reach, height, lead)

    def at(self, tau):
        """Travel and rise ``(k, r)`` at the profile parameters ``tau``."""
        return _profile_at(self._tables, tau)

    def travel_at_rise(self, rise):
        """Travel ``(k, r)`` where the profiles reach the heights ``rise``."""
        return _travel_at_rise(self._tables, rise)


def _profile_at(tables, tau):
    t = np.asarray(tau, dtype=float)[None, :]
    R, c, H, gx, gy, S, ext, fillet = tables
    total = S + np.maximum(R - ext, 0.0)
    sarc = t * total
    # the fillet's tabulated positions at arc-length fraction min(sarc / S, 1)
    q = np.clip(sarc / S, 0.0, 1.0) * (_FILLET_NODES - 1)
    travel_f, rise_f = _tabulated(gx, gy, S, q)
    travel_f = travel_f + np.maximum(sarc - S, 0.0)
    # where the fillet does not fit: the cubic Bezier through (0, 0), (lead, height) twice
    # and (reach, height), whose curvature is zero at both ends too
    travel_q = 3 * t * (1 - t) * c + t ** 3 * R
    rise_q = H * (1 - (1 - t) ** 3) + 0.0 * R
    travel = np.where(fillet, travel_f, travel_q)
    rise = np.where(fillet, np.minimum(rise_f, H), rise_q)
    return travel, rise


def _travel_at_rise(tables, rise):
    y = np.clip(np.asarray(rise, dtype=float)[None, :], 0.0, None)
    R, c, H, gx, gy, S, ext, fillet = tables
    yy = np.minimum(y, H)
    # fillet: the node interval of each vertex's tabulated rise S gy that holds the height
    target = yy / S                                                  # (k, r) per unit length
    # one sorted search for all vertices: each vertex's table shifted by its own offset
    # (its rises per unit length lie in [0, 1], so an offset of 2 per vertex keeps them apart)
    offset = 2.0 * np.arange(len(gy))[:, None]
    j = np.searchsorted((gy + offset).ravel(), (target + offset).ravel(), side="left")
    j = j.reshape(target.shape) - _FILLET_NODES * np.arange(len(gy))[:, None]
    j = np.clip(j, 1, _FILLET_NODES - 1)
    g0, g1 = np.take_along_axis(gy, j - 1, 1), np.take_along_axis(gy, j, 1)
    w = np.clip(np.divide(target - g0, g1 - g0, out=np.zeros_like(target), where=g1 > g0), 0, 1)
    travel_f = S * ((1 - w) * np.take_along_axis(gx, j - 1, 1) + w * np.take_along_axis(gx, j, 1))
    # Bezier: rise = H (1 - (1 - t)^3) inverted
    t = 1.0 - np.cbrt(np.clip(1.0 - yy / H, 0.0, 1.0))
    travel_q = 3 * t * (1 - t) * c + t ** 3 * R
    return np.where(fillet, travel_f, travel_q)


def _fillet_tables(reach, height, lead):
    """The cap profile's fillet per vertex: ``(R, c, H, gx, gy, S, ext, fillet)``: reach and
    lead as columns, the height, the fillet's tabulated travel and rise per unit length
    ``(k, _FILLET_NODES)``, its length and travel ``(k, 1)``, and where it fits."""
    R = np.asarray(reach, dtype=float)[:, None]
    c = np.clip(np.asarray(lead, dtype=float)[:, None], 0.0, R)
    H = float(height)
    alpha = np.arctan2(H, c)  # (k, 1), start angle above the horizontal
    x = np.linspace(0.0, 1.0, _FILLET_NODES)[None, :]
    theta = alpha * (1.0 - x * x * (3.0 - 2.0 * x))
    from scipy.integrate import cumulative_trapezoid

    dx = x[0, 1] - x[0, 0]
    gx, gy = (cumulative_trapezoid(g, dx=dx, axis=1, initial=0.0)  # per unit fillet length
              for g in (np.cos(theta), np.sin(theta)))
    S = H / np.maximum(gy[:, -1:], 1e-300)                      # fillet length
    ext = S * gx[:, -1:]                                       # its travel
    return R, c, H, gx, gy, S, ext, ext <= R


def _tabulated(gx, gy, S, q):
    """Travel and rise of the tabulated fillets at fractional node positions ``q``."""
    j = np.minimum(np.floor(q).astype(np.intp), _FILLET_NODES - 2)
    w = q - j
    travel = S * ((1 - w) * np.take_along_axis(gx, j, 1) + w * np.take_along_axis(gx, j + 1, 1))
    rise = S * ((1 - w) * np.take_along_axis(gy, j, 1) + w * np.take_along_axis(gy, j + 1, 1))
    return travel, rise
