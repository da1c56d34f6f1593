"""The flat module paths of slicerecon 0.1 (``slicerecon.metrics``, ``slicerecon.loft``, ...),
kept importable, with a :class:`DeprecationWarning`, after the modules moved into one
subpackage per stage (``docs/layout.md``).

An old path imports as a stand-in module whose attributes are looked up, on first use, in
the modules that now hold them, in order; ``from slicerecon.metrics import check_mesh``
gives :func:`slicerecon.mesh.checks.check_mesh` itself.  Setting an attribute on the
stand-in changes nothing in the new modules: patch those.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

#: Old module path -> the modules that hold its names now, searched in order.
MOVED: dict[str, tuple[str, ...]] = {
    "slicerecon.metrics": ("slicerecon.mesh.geometry", "slicerecon.mesh.checks",
                           "slicerecon.measure.geometry", "slicerecon.measure.accuracy",
                           "slicerecon.measure.angles", "slicerecon.measure.report"),
    "slicerecon.volume": ("slicerecon.io.volume",),
    "slicerecon.dicom": ("slicerecon.io.dicom", "slicerecon.io.rtstruct", "slicerecon.io.seg"),
    "slicerecon.meshio": ("slicerecon.io.meshes",),
    "slicerecon.scene": ("slicerecon.io.scene",),
    "slicerecon.morphio": ("slicerecon.io.curve_files",),
    "slicerecon.curves": ("slicerecon.contours.curves",),
    "slicerecon.ballmap": ("slicerecon.morph.ballmap", "slicerecon.morph.disks",
                           "slicerecon.morph.compatibility", "slicerecon.morph.overlaps",
                           "slicerecon.morph.relace"),
    "slicerecon.paths": ("slicerecon.morph.paths",),
    "slicerecon.morphs": ("slicerecon.morph.morphs", "slicerecon.morph.base"),
    "slicerecon.baselines": ("slicerecon.morph.baselines",),
    "slicerecon.pairing": ("slicerecon.surface.pairing",),
    "slicerecon.loft": ("slicerecon.surface.loft",),
    "slicerecon.lofting": ("slicerecon.surface.loft.builder", "slicerecon.surface.loft.strips",
                           "slicerecon.surface.loft.timing", "slicerecon.surface.loft.medial",
                           "slicerecon.surface.loft.cap_profile", "slicerecon.surface.loft.lids"),
    "slicerecon.volumetric": ("slicerecon.surface.volumetric",),
    "slicerecon.mci": ("slicerecon.surface.mci",),
    "slicerecon.measures": ("slicerecon.measure.measures",),
    "slicerecon.synthetic": ("slicerecon.data.shapes", "slicerecon.data.stacks",
                             "slicerecon.data.pairs"),
    "slicerecon.voxelize": ("slicerecon.data.voxelize",),
    "slicerecon.report": ("slicerecon.cli.report",),
}


class _Moved(types.ModuleType):
    """A stand-in for an old module path: attributes come from its new homes."""

    def __init__(self, name: str, homes: tuple[str, ...]):
        super().__init__(name, f"Moved: {name} is now {', '.join(homes)}.")
        self.__homes = homes

    def __getattr__(self, attr: str):
        if attr.startswith("__"):
            raise AttributeError(attr)
        for home in self.__homes:
            module = importlib.import_module(home)
            if hasattr(module, attr):
                return getattr(module, attr)
        raise AttributeError(f"module {self.__name__!r} (moved to {', '.join(self.__homes)}) "
                             f"has no attribute {attr!r}")

    def __dir__(self):
        names = set()
        for home in self.__homes:
            names.update(getattr(importlib.import_module(home), "__all__", ()))
        return sorted(names)


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, name, path=None, target=None):
        if name in MOVED:
            return importlib.util.spec_from_loader(name, self)
        return None

    def create_module(self, spec):
        return _Moved(spec.name, MOVED[spec.name])

    def exec_module(self, module):
        warnings.warn(f"{module.__name__} has moved to {', '.join(MOVED[module.__name__])}; "
                      "import from there (see docs/layout.md)", DeprecationWarning, stacklevel=2)


def install() -> None:
    """Put the finder of the old paths on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
