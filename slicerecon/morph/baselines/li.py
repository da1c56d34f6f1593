"""LI, linear interpolation (paper, section 2): uniform arc-length pairs from the best
cyclic start, straight paths.
"""

from __future__ import annotations


from ..base import (
    Morph,
)
from .common import (
    _li_pairs,
    _inputs,
    _join,
    _resampled_pieces,
    _spacing,
    _straight,
    split_at_crossings,
)

__all__ = ['linear_interpolation']


def linear_interpolation(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Linear Interpolation (LI, paper section 2): ``v_i(t) = p_i + t (q_i - p_i)``.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops, or two strokes with the same end points.
    closed, samples, names
        As for :func:`slicerecon.morph.morphs.correspond`; ``samples=None`` puts the same number of
        uniform arc-length samples on both curves, at about the b-morphs' spacing; ``False``
        keeps the vertices when both curves have as many (else both are resampled to the
        larger count).

    Returns
    -------
    Morph
        Pairs ``P_i -> Q_(i+s)`` with the best cyclic start ``s`` (:func:`best_cyclic_shift`)
        for loops that do not cross, index-wise for strokes; crossing loops are cut into stroke
        pairs (:func:`split_at_crossings`).  Straight trajectories.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = linear_interpolation(c, np.roll(c, 5, axis=0) + [5.0, 0.0], samples=False)
    >>> bool(np.allclose(mo.q - mo.p, [5.0, 0.0]))
    True
    """
    P, Q, closed, resampled = _inputs(P, Q, closed, samples, names, equal=True)
    pieces = split_at_crossings(P, Q, closed=True) if closed else None
    if pieces is None:
        p, q = _li_pairs(P, Q, closed)
        return _straight("li", p, q, closed, p, q, resampled)
    pieces = _resampled_pieces(pieces, _spacing(P, Q, closed), equal=True)
    p = _join([a for a, _ in pieces], closed)
    q = _join([b for _, b in pieces], closed)
    return _straight("li", p, q, closed, p, q, True)
