"""Errors that callers can catch.

Every error slicerecon raises for a user's mistake subclasses :class:`SliceReconError`,
which subclasses :class:`ValueError`.  The CLI turns any of them into one line on stderr
and exit code 2.
"""

__all__ = [
    "SliceReconError",
    "InputFileError",
    "VolumeError",
    "SpacingError",
    "MethodError",
    "LabelError",
    "CurveError",
    "CompatibilityError",
    "MeshError",
    "ContractError",
    "one_line",
]


class SliceReconError(ValueError):
    """Base class of every slicerecon error caused by input or options."""


class InputFileError(SliceReconError):
    """A file is missing, unreadable, or not in a format slicerecon reads."""


class VolumeError(SliceReconError):
    """A volume's content is not usable: 2D, empty, not integer-valued, NaN-bearing."""


class SpacingError(SliceReconError):
    """A spacing is zero, negative, non-finite or of the wrong length."""


class MethodError(SliceReconError):
    """An unknown method name, or an option a method does not take."""


class LabelError(SliceReconError):
    """A label that the volume does not contain."""


class CurveError(SliceReconError):
    """A curve array of the wrong shape or content."""


class CompatibilityError(SliceReconError):
    """Two curves that a method cannot correspond (not both loops or both strokes, ...)."""


class MeshError(SliceReconError):
    """A mesh ``(V, F)`` of the wrong shape or content (non-finite, indices out of range)."""


class ContractError(MeshError):
    """A surface that fails the contract (closed, manifold, outward, no self-intersection,
    a body in every component) and that no method could repair: nothing is written."""


def one_line(exc: BaseException) -> str:
    """An exception as one line, for a summary row, a table cell or a warning.

    A :class:`SliceReconError` gives its message (it names the file already); any other
    exception its type and message, ``"RuntimeError: ..."``.  White space, newlines
    included, is folded to single spaces.

    >>> one_line(LabelError("a.nii: no label 3"))
    'a.nii: no label 3'
    >>> one_line(RuntimeError("solver failed\\n  at step 4"))
    'RuntimeError: solver failed at step 4'
    >>> one_line(KeyError())
    'KeyError'
    """
    msg = " ".join(str(exc).split())
    if isinstance(exc, SliceReconError):
        return msg or type(exc).__name__
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__
