"""The loft's errors: :class:`LoftError`, for a group of contours the loft could not mesh,
and two that stay inside the loft: a treatment that cannot make its piece
(``_FallbackError``: the caller takes the next treatment) and a piece that no treatment of
the round can make (``_PieceFailed``: the rounds move it down its ladder)."""

from __future__ import annotations

from ...errors import SliceReconError

__all__ = ["LoftError"]


class LoftError(SliceReconError):
    """A group of contours the loft could not mesh (slices and treatment named)."""


class _FallbackError(RuntimeError):
    """A treatment that cannot make its piece (the caller takes the next one)."""


class _PieceFailed(LoftError):
    """One piece of the loft could not be meshed by its treatment (``key`` names it)."""

    def __init__(self, key, message):
        super().__init__(message)
        self.key = key
