"""slicerecon: closed surfaces from segmented slice stacks, by b-morph lofting.

The package has one subpackage per stage of the flow (``docs/layout.md``): :mod:`.io`
(every input format into one Volume; mesh writers), :mod:`.contours`, :mod:`.morph`
(ball-map, paths, morphs), :mod:`.surface` (pairing, the loft, volumetric methods, the
method registry), :mod:`.mesh` (the Mesh type and its checks), :mod:`.measure`,
:mod:`.data` (stacks with known truth) and :mod:`.cli`; :func:`slicerecon.reconstruct.reconstruct`
is the one call from a Volume to a Mesh.

The public namespace is small and imports nothing heavy: the names below load their
module on first use.
"""

__version__ = "0.1.0"

from . import _moved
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

_moved.install()

#: Public name -> the module that holds it, imported on first use.
_LAZY = {
    "read_volume": "slicerecon.io",
    "Volume": "slicerecon.io",
    "write_mesh": "slicerecon.io",
    "read_mesh": "slicerecon.io",
    "stack_contours": "slicerecon.contours",
    "ball_map": "slicerecon.morph.ballmap",
    "correspond": "slicerecon.morph.morphs",
    "loft_stack": "slicerecon.surface.loft",
    "METHODS": "slicerecon.surface.methods",
    "check_mesh": "slicerecon.mesh.checks",
    "mesh_report": "slicerecon.measure.report",
    "surface_distance": "slicerecon.measure.accuracy",
}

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
    *_LAZY,
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'slicerecon' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
