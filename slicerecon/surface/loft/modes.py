"""The loft's string modes, checked against their registries: the b-morph paths
(:data:`BMORPHS`; the baseline morphs of :data:`slicerecon.morph.morphs.MORPHS` sweep slabs
too) and the ways a region closes (:data:`CAP_MODES`)."""

from __future__ import annotations

__all__ = ["BMORPHS", "CAP_MODES"]


CAP_MODES = ("smooth", "flat", "none")


#: The b-morph paths a loft can sweep its slabs along; any baseline morph of
#: :data:`slicerecon.morph.morphs.MORPHS` can sweep them too (``baseline`` treatment).
BMORPHS = ("circular", "linear", "parabolic")


def _check_modes(method: str, cap: str) -> bool:
    """Whether ``method`` is a baseline morph (else it is a b-morph path).

    Raises
    ------
    MethodError
        ``method`` is neither a b-morph path nor a baseline morph, or ``cap`` is not one of
        :data:`CAP_MODES`; the message lists the valid names.
    """
    from ...errors import MethodError
    from ...morph.morphs import MORPHS

    baseline = method not in BMORPHS
    if baseline and (method not in MORPHS or MORPHS[method].family != "baseline"):
        raise MethodError(f"unknown loft morph {method!r}; choose one of "
                          f"{', '.join([*BMORPHS, *(n for n, m in MORPHS.items() if m.family == 'baseline')])}")
    if cap not in CAP_MODES:
        raise MethodError(f"unknown cap {cap!r}; choose one of {', '.join(CAP_MODES)}")
    return baseline
