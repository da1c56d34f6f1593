"""2D morphs between two curves, behind one registry with one signature.

A morph is a set of corresponded pairs ``(p_i, q_i)``, ordered along both curves, and one
trajectory per pair from ``p_i`` (time 0) to ``q_i`` (time 1).  The in-between curve at time
``t`` is the polyline through the trajectory points at ``t``, in the order of the pairs.  The
b-morphs of section 4 (``linear``, ``circular``, ``parabolic``) use the ball-map
correspondence (:mod:`slicerecon.morph.ballmap`) and the paths of section 4.2
(:mod:`slicerecon.morph.paths`), each travelled at uniform arc-length speed.  Other morphs (the
baselines of section 2) join :data:`MORPHS` with the same signature: a function
``correspond(P, Q, *, closed, samples) -> Morph``.

Coordinates are in the units of the input curves (millimetres for slice contours), loops
counter-clockwise unless given otherwise (both loops of a pair are made to turn the same way).
"""

from __future__ import annotations

import numpy as np

from ..errors import MethodError
from .base import (
    DEFAULT_MIN_SAMPLES,
    Morph,
    MorphSpec,
    SampledPaths,
    _prepare,
    infer_closed,
)
from .baselines import BASELINES
from .compatibility import check_compatibility
from .paths import make_path

__all__ = ["Morph", "MorphSpec", "MORPHS", "SampledPaths", "register", "correspond", "morph",
           "infer_closed", "DEFAULT_MIN_SAMPLES"]


MORPHS: dict[str, MorphSpec] = {}


def register(spec: MorphSpec) -> MorphSpec:
    """Add a morph to :data:`MORPHS` (a name may be registered once)."""
    if spec.name in MORPHS:
        raise MethodError(f"morph {spec.name!r} is already registered")
    MORPHS[spec.name] = spec
    return spec


def _bmorph_factory(kind: str):
    def corr(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
        P, Q, closed = _prepare(P, Q, closed, samples, names)
        resampled = not (samples is False or samples == 0)
        verdict = check_compatibility(P, Q, closed=closed, names=names)
        bm = verdict.ball_map
        path = make_path(kind, bm.p, bm.m, bm.q, normal=bm.normal_p)
        return Morph(method=kind, P=bm.P, Q=bm.Q, closed=bm.closed, p=bm.p, q=bm.q, path=path,
                     path_kind=kind, compatibility=verdict, ball=bm, resampled=resampled)

    corr.__name__ = f"correspond_{kind}"
    corr.__doc__ = f"Ball-map correspondence with {kind} paths (paper, section 4)."
    return corr


for _kind, _desc in (("linear", "linear b-morph: ball-map pairs, straight paths p-q (section 4.2)"),
                     ("circular", "circular b-morph: arcs orthogonal to both curves (section 4.2)"),
                     ("parabolic", "parabolic b-morph: quadratic Bezier p, m, q (section 4.2)")):
    register(MorphSpec(_kind, _bmorph_factory(_kind), "b-morph", _desc))
for _spec_ in BASELINES:
    register(_spec_)


def _spec(method: str) -> MorphSpec:
    if method not in MORPHS:
        raise MethodError(f"unknown morph {method!r}; valid morphs: {', '.join(sorted(MORPHS))}")
    return MORPHS[method]


def correspond(P, Q, *, method: str = "circular", closed=None, samples=None,
               names=("P", "Q")) -> Morph:
    """Correspondence and trajectories between two curves.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with the same end points, ``(x, y)`` in the same units.
    method : str
        A name in :data:`MORPHS`: ``"linear"``, ``"circular"`` (default) or ``"parabolic"``
        for the b-morphs, and any registered baseline.
    closed : bool, (bool, bool) or None
        Loops or strokes; ``None`` infers it (:func:`infer_closed`).
    samples : int, None or False
        ``None`` (default): resample both curves uniformly in arc length at a common spacing,
        the finer of the inputs' mean spacings and at most ``1 / DEFAULT_MIN_SAMPLES`` of each
        curve's length, so that the polygon artefacts of the ball-map (fans at convex vertices,
        collapse at reflex ones) are small; an int: that many samples on each curve;
        ``False``: use the vertices as given.
    names : (str, str)
        Names of the curves in error messages.

    Returns
    -------
    Morph

    Raises
    ------
    MethodError
        Unknown method (the message lists the valid ones).
    CurveError, CompatibilityError
        Bad curves (see :func:`slicerecon.morph.ballmap.prepare_pair`).

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = correspond(2 * c, c, method="circular", samples=False)
    >>> half = np.linalg.norm(mo.trajectory(0.5), axis=1)   # half way between radii 2 and 1
    >>> bool(np.abs(half - 1.5).max() < 1e-3)
    True
    """
    return _spec(method).correspond(P, Q, closed=closed, samples=samples, names=names)


def morph(P, Q, t, *, method: str = "circular", closed=None, samples=None) -> np.ndarray:
    """The in-between curve at time ``t`` (``P`` at 0, ``Q`` at 1).

    Parameters
    ----------
    P, Q, method, closed, samples
        As for :func:`correspond`.
    t : float or (T,) array_like of float in [0, 1]

    Returns
    -------
    (k, 2) float, or (T, k, 2) for an array ``t``: the trajectory points in the order of the
    pairs (a loop if the inputs are loops).
    """
    return correspond(P, Q, method=method, closed=closed, samples=samples).trajectory(t)
