"""`reconstruct`: one label of a volume to a closed surface in the input's physical frame.

The methods are those of the registry (:mod:`slicerecon.surface.methods`, re-exported here:
:data:`METHODS`, :func:`check_method`, :func:`register`); every one returns a mesh in the
frame, and :func:`reconstruct` moves it into the input's physical frame, so every method
leaves as the same :class:`~slicerecon.mesh.base.Mesh` and is measured by the same code.
"""

from __future__ import annotations

import time

import numpy as np

from .errors import LabelError
from .mesh.base import Mesh, flip_faces
from .mesh.checks import contract_check, written_vertices
from .surface.methods import (DEFAULT_METHOD, METHODS, LoftFallbackWarning, MethodSpec,
                              check_method, register)

__all__ = ["MethodSpec", "METHODS", "DEFAULT_METHOD", "register", "reconstruct",
           "check_method", "LoftFallbackWarning"]


def reconstruct(volume, *, label: int = 1, method: str = DEFAULT_METHOD, **options) -> Mesh:
    """Reconstruct the surface of one label of a volume.

    Parameters
    ----------
    volume : Volume
        The segmented stack.
    label : int
        Which label to reconstruct (a binary mask is label 1).
    method : str
        A name from :data:`METHODS` (``slicerecon methods`` lists them).
    **options
        Passed to the method.

    Returns
    -------
    Mesh
        Vertices in mm in the input's physical frame (float64), faces outward, checked as
        every output file holds them (rounded to float32,
        :func:`~slicerecon.mesh.checks.written_vertices`) by
        :func:`~slicerecon.mesh.checks.contract_check`; ``info`` records the
        method that made the surface (``method``), the label, options and the time taken,
        the label's name and colour where the volume has them (``label_name``, ``color``),
        and the frame where the volume states one (``space``: ``"LPS"``; none for a TIFF).
        Where a loft method could not loft the label and a volumetric method made it,
        ``method`` is that method's (``sbi`` or ``mc``), ``method_requested`` the loft
        asked for and ``loft_failed`` why.

    Raises
    ------
    ContractError
        The surface fails the contract (:func:`~slicerecon.mesh.checks.contract_check`)
        and the method has no fallback (a volumetric method; a loft falls back to
        ``sbi``, then ``mc``).

    Examples
    --------
    >>> from slicerecon.io.volume import read_volume
    >>> mesh = reconstruct(read_volume("data_synthetic/sphere_dz4.tif"), method="mc")
    >>> mesh.info["method"], mesh.faces.shape[1]
    ('mc', 3)
    """
    spec = check_method(method)
    present = volume.labels_present()
    if int(label) not in set(present.tolist()):
        where = f"{volume.path}: " if volume.path else ""
        raise LabelError(f"{where}label {label} is not in the volume; labels present: "
                         f"{', '.join(str(int(v)) for v in present[:20])}"
                         + (" ..." if len(present) > 20 else ""))
    t0 = time.perf_counter()
    out = spec.func(volume, int(label), **options)
    seconds = time.perf_counter() - t0
    V, F = out[0], out[1]
    extra = dict(out[2]) if len(out) > 2 else {}
    V = volume.to_physical(V)
    if np.linalg.det(np.asarray(volume.direction, dtype=float)) < 0:
        F = flip_faces(F)
    made_by = extra.pop("made_by", method)
    # the contract on the vertices as every output file holds them (float32); a loft (or
    # its fallback) tested the self-intersections of these very values already.
    # check=False: the method's surface unchecked, as asked for
    if options.get("check", True):
        where = f"{volume.path}: " if volume.path else ""
        contract_check(written_vertices(V), F, pixel=min(volume.spacing[1:]),
                       closed=options.get("cap") != "none",
                       self_intersections=spec.kind != "loft",
                       subject=f"{where}label {label}: the {made_by} surface")
    info = {"method": made_by, "label": int(label), "options": dict(options),
            "seconds": seconds, **extra}
    if made_by != method:
        info["method_requested"] = method
    if getattr(volume, "assumed", ()):
        info["assumed"] = list(volume.assumed)  # what the reader assumed, for a quiet run
    name = volume.label_names.get(int(label)) if volume.label_names else None
    if name:
        info["label_name"] = name
    if int(label) in volume.label_colors:
        info["color"] = volume.label_colors[int(label)]
    if volume.space is not None:
        info["space"] = volume.space
    return Mesh(np.ascontiguousarray(V), np.ascontiguousarray(F), info)
