"""slicerecon: closed surfaces from segmented slice stacks, by b-morph lofting.

The public namespace is small and imports nothing heavy; pyvista, pymeshlab and
matplotlib load only inside the functions that need them.
"""

__version__ = "0.1.0"

from .errors import (  # noqa: F401
    SliceReconError,
    InputFileError,
    VolumeError,
    SpacingError,
    MethodError,
    LabelError,
    CurveError,
    CompatibilityError,
    MeshError,
)

__all__ = [
    "__version__",
    "SliceReconError",
    "InputFileError",
    "VolumeError",
    "SpacingError",
    "MethodError",
    "LabelError",
    "CurveError",
    "CompatibilityError",
    "MeshError",
]
