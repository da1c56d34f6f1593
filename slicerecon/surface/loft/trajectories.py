"""The 2D trajectories of a b-morph slab: one path of section 4.2 per ball-map pair
(:func:`slicerecon.morph.paths.make_path`), straight for the pairs of a re-laced stretch."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class _Trajectories:
    """One 2D path per ball-map pair: lengths, unit directions at both ends, evaluation."""

    path: object

    @property
    def length(self):
        return self.path.length

    @property
    def d0(self):
        return self.path.direction(0.0)

    @property
    def d1(self):
        return self.path.end_dir()

    def at(self, frac):
        """(k, R) uniform arc-length fractions -> (k, R, 2) points."""
        return self.path.point_along(np.clip(frac, 0.0, 1.0))


def _paths(bm, method: str, repaired=None):
    """Trajectories of a ball-map's pairs along the paths of ``method`` (section 4.2).

    ``repaired`` marks pairs of a re-laced stretch (:func:`slicerecon.morph.relace.repair_lacing`):
    they have no disk and travel straight.
    """
    from ...morph.paths import make_path

    if repaired is not None and repaired.all():
        return _Trajectories(make_path("linear", bm.p, bm.m, bm.q, normal=bm.normal_p))
    if repaired is None or not repaired.any():
        return _Trajectories(make_path(method, bm.p, bm.m, bm.q, normal=bm.normal_p))
    ok = ~repaired
    return _MixedTrajectories(
        ok, make_path(method, bm.p[ok], bm.m[ok], bm.q[ok], normal=bm.normal_p[ok]),
        make_path("linear", bm.p[repaired], bm.m[repaired], bm.q[repaired],
                  normal=bm.normal_p[repaired]))


class _MixedTrajectories:
    """The b-morph paths for the good pairs, straight ones for the re-laced pairs."""

    def __init__(self, ok, good, straight):
        self.ok, self.good, self.straight = ok, good, straight

    def _merge(self, a, b):
        out = np.empty((len(self.ok),) + np.shape(a)[1:], dtype=float)
        out[self.ok], out[~self.ok] = a, b
        return out

    @property
    def length(self):
        return self._merge(self.good.length, self.straight.length)

    @property
    def d0(self):
        return self._merge(self.good.direction(0.0), self.straight.direction(0.0))

    @property
    def d1(self):
        return self._merge(self.good.end_dir(), self.straight.end_dir())

    def at(self, frac):
        f = np.clip(frac, 0.0, 1.0)
        return self._merge(self.good.point_along(f[self.ok]), self.straight.point_along(f[~self.ok]))
