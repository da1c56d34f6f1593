"""A seeded label map of the size and variety of a whole-body CT segmentation.

:func:`body_label_map` draws about a hundred labelled objects of four kinds into one label
map ``(Z, Y, X)`` (default 300 x 512 x 512 voxels at ``dz, dy, dx = 3, 0.8, 0.8`` mm, the
grid of a whole-body CT and its segmentation):

- **organs**: smooth blobs, unions of two to four ellipsoids turned about z; one in three
  has a closed cavity inside (a nested contour that opens and closes) and one in three a
  tunnel along z (annular slices, genus 1);
- **bones**: long tubes along z with a gently curved axis and wider ends; every other one is
  hollow (a closed marrow cavity between its ends);
- **vessels**: thin curved tubes one to three voxels in radius running along z, the centre
  moving less than the radius from slice to slice; every third one branches (1 -> 2);
- **glands**: small ellipsoids spanning one to six slices.

Each object is drawn in its own bounding box (vectorised over the box, so memory is the box's,
not the map's) and placed where it overlaps no earlier object: a label's voxels are its whole
object, never clipped by another.  Labels are numbered so that the kinds are interleaved in
proportion: the first 25, 50 or 100 labels (:func:`first_labels`) hold the same mix.
Everything follows from the seed.

Conventions (``docs/conventions.md``): volumes are ``(z, y, x)``, spacing ``(dz, dy, dx)``
mm; an object's sizes are in mm, scaled with the map's physical extent (a smaller map holds a
smaller body), with floors in voxels so that every object stays drawable.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import SliceReconError

__all__ = ["BodyObject", "BODY_SHAPE", "BODY_SPACING", "KIND_SHARES", "body_label_map",
           "first_labels"]

#: The grid of a whole-body CT segmentation: ``(Z, Y, X)`` voxels and ``(dz, dy, dx)`` mm.
BODY_SHAPE = (300, 512, 512)
BODY_SPACING = (3.0, 0.8, 0.8)

#: Share of each kind among the labels, in label-numbering order of kinds.
KIND_SHARES = {"organ": 0.12, "bone": 0.14, "vessel": 0.50, "gland": 0.24}

#: Placement: tries per size, and the shrink factor between sizes.
_TRIES = 60
_SHRINK = 0.85
_SHRINKS = 8


@dataclasses.dataclass(frozen=True)
class BodyObject:
    """One labelled object of a generated map.

    Attributes
    ----------
    label : int
        Its value in the map (1 ... n).
    kind : str
        ``"organ"``, ``"bone"``, ``"vessel"`` or ``"gland"``.
    variant : str
        ``"solid"``, ``"cavity"`` or ``"tunnel"`` (organs), ``"solid"`` or ``"hollow"``
        (bones), ``"single"`` or ``"branching"`` (vessels), ``"solid"`` (glands).
    box : ((z0, z1), (y0, y1), (x0, x1)) int
        Its bounding box in voxels, half-open.
    voxels : int
        Its number of voxels (all of them carry ``label``).
    """

    label: int
    kind: str
    variant: str
    box: tuple
    voxels: int

    @property
    def name(self) -> str:
        """``"<kind>_<label>"``, e.g. ``"vessel_7"``."""
        return f"{self.kind}_{self.label}"


def _counts(n: int) -> dict:
    """How many objects of each kind ``n`` labels hold (largest remainders; every kind at
    least once from four labels on)."""
    raw = {k: s * n for k, s in KIND_SHARES.items()}
    out = {k: int(v) for k, v in raw.items()}
    for k in sorted(raw, key=lambda k: out[k] - raw[k])[: n - sum(out.values())]:
        out[k] += 1
    if n >= len(out):
        for k in out:
            if out[k] == 0:
                big = max(out, key=out.get)
                out[big] -= 1
                out[k] = 1
    return out


def _interleaved(counts: dict) -> list[tuple[str, int]]:
    """``(kind, index within the kind)`` in label order: object ``i`` of ``n_k`` sits at
    ``(i + 1/2) / n_k`` of the way, so every prefix holds the kinds in proportion."""
    order = list(KIND_SHARES)
    items = [((i + 0.5) / n, order.index(k), k, i) for k, n in counts.items() for i in range(n)]
    return [(k, i) for _, _, k, i in sorted(items)]


# ----------------------------------------------------------------- shapes in their own box
#
# Each maker returns a boolean mask in its own box (margin one empty voxel each side left to
# the placement) and the variant drawn.  ``mm`` is the physical scale of the map against a
# whole body, ``sp`` the spacing (dz, dy, dx).


def _grid(shape, sp):
    """Open grids of voxel-centre coordinates (z, y, x) mm of a box, centred on the box."""
    return [(np.arange(n) - (n - 1) / 2.0)[tuple(slice(None) if a == i else None
                                                  for a in range(3))] * d
            for i, (n, d) in enumerate(zip(shape, sp))]


def _ellipsoid_union(rng, sp, parts):
    """The union of ellipsoids ``(centre (3,) mm, radii (3,) mm, angle)`` in one box."""
    lo = np.min([c - r.max() for c, r, _ in parts], axis=0)
    hi = np.max([c + r.max() for c, r, _ in parts], axis=0)
    shape = tuple(int(np.ceil((h - l) / d)) + 1 for l, h, d in zip(lo, hi, sp))
    mid = (lo + hi) / 2.0
    z, y, x = _grid(shape, sp)
    mask = np.zeros(shape, bool)
    for c, r, ang in parts:
        cz, cy, cx = c - mid
        u = (x - cx) * np.cos(ang) + (y - cy) * np.sin(ang)
        v = -(x - cx) * np.sin(ang) + (y - cy) * np.cos(ang)
        mask |= (u / r[2]) ** 2 + (v / r[1]) ** 2 + ((z - cz) / r[0]) ** 2 < 1.0
    return mask, mid


def _organ(rng, mm, sp, index):
    floor = np.array([4.0 * sp[0], 8.0 * sp[1], 8.0 * sp[2]])
    main = np.maximum(np.array([rng.uniform(30, 100), rng.uniform(25, 60),
                                rng.uniform(25, 60)]) * mm, floor)
    parts = [(np.zeros(3), main, rng.uniform(0, np.pi))]
    for _ in range(int(rng.integers(1, 4))):
        r = np.maximum(main * rng.uniform(0.45, 0.8, 3), floor * 0.75)
        c = main * rng.uniform(-0.55, 0.55, 3)
        parts.append((c, r, rng.uniform(0, np.pi)))
    mask, mid = _ellipsoid_union(rng, sp, parts)
    variant = ("cavity", "tunnel", "solid")[index % 3]
    z, y, x = _grid(mask.shape, sp)
    cz, cy, cx = -mid
    if variant == "cavity":  # a closed ellipsoidal cavity well inside the main ellipsoid
        rc = np.maximum(main * 0.4, np.array([1.6, 2.5, 2.5]) * sp)
        mask &= ~(((z - cz) / rc[0]) ** 2 + ((y - cy) / rc[1]) ** 2
                  + ((x - cx) / rc[2]) ** 2 < 1.0)
    elif variant == "tunnel":  # a round tunnel along z through the main ellipsoid
        rt = max(0.3 * min(main[1], main[2]), 2.5 * sp[1])
        mask &= ~(((y - cy) ** 2 + (x - cx) ** 2 < rt ** 2)
                  & (np.abs(z - cz) < main[0] * 0.98))
    return mask, variant


def _centreline(rng, nz, dz, slope, periods):
    """``(nz, 2)`` in-plane offsets (y, x) mm of a curve along z, starting at 0: per axis a
    sum of two sinusoids of periods drawn from ``periods`` mm, whose slopes add up to at most
    ``slope`` mm per mm of z."""
    zz = np.arange(nz) * dz
    out = np.zeros((nz, 2))
    for a in range(2):
        om = 2 * np.pi / rng.uniform(*periods, 2)
        amp = slope / 2.0 / om * rng.uniform(0.5, 1.0, 2)
        ph = rng.uniform(0, 2 * np.pi, 2)
        out[:, a] = (amp[:, None] * np.sin(om[:, None] * zz + ph[:, None])).sum(0)
    return out - out[0]


def _tubes(sp, centres, radii):
    """Mask of tubes given per slice: ``centres`` list of ``(nz, 2)`` (y, x) mm with NaN
    where a tube is absent, ``radii`` list of ``(nz, 2)`` (ry, rx) mm, holes as negative
    radii (subtracted)."""
    pts = np.concatenate([c[~np.isnan(c[:, 0])] for c in centres])
    rmax = max(np.nanmax(np.abs(r)) for r in radii)
    lo, hi = pts.min(0) - rmax, pts.max(0) + rmax
    ny = int(np.ceil((hi[0] - lo[0]) / sp[1])) + 1
    nx = int(np.ceil((hi[1] - lo[1]) / sp[2])) + 1
    nz = len(centres[0])
    y = (lo[0] + np.arange(ny) * sp[1])[None, :, None]
    x = (lo[1] + np.arange(nx) * sp[2])[None, None, :]
    add = np.zeros((nz, ny, nx), bool)
    sub = np.zeros((nz, ny, nx), bool)
    for c, r in zip(centres, radii):
        ok = ~np.isnan(c[:, 0])
        cy = np.where(ok, c[:, 0], 0.0)[:, None, None]
        cx = np.where(ok, c[:, 1], 0.0)[:, None, None]
        ry = np.abs(r[:, 0])[:, None, None]
        rx = np.abs(r[:, 1])[:, None, None]
        inside = (((y - cy) / ry) ** 2 + ((x - cx) / rx) ** 2 < 1.0) & ok[:, None, None]
        neg = (r[:, 0] < 0)[:, None, None]
        add |= inside & ~neg
        sub |= inside & neg
    return add & ~sub


def _bone(rng, mm, sp, index):
    dz = sp[0]
    nz = max(int(rng.uniform(150, 450) * mm / dz), 8)
    r0 = max(rng.uniform(6, 14) * mm, 4.0 * sp[1])  # a marrow wall of two voxels at least
    t = np.linspace(0.0, 1.0, nz)
    ends = 1.0 + 0.5 * np.exp(-(t / 0.08) ** 2) + 0.5 * np.exp(-((1 - t) / 0.08) ** 2)
    ecc = rng.uniform(0.75, 1.0)
    r = np.column_stack([r0 * ends * ecc, r0 * ends])
    c = _centreline(rng, nz, dz, slope=0.15, periods=(300 * mm, 900 * mm))
    variant = ("hollow", "solid")[index % 2]
    centres, radii = [c], [r]
    if variant == "hollow":  # the marrow: a closed cavity of half the radius between the ends
        inner = -0.5 * np.column_stack([r0 * ecc * np.ones(nz), r0 * np.ones(nz)])
        cin = c.copy()
        cin[: max(2, nz // 8)] = np.nan
        cin[nz - max(2, nz // 8):] = np.nan
        centres.append(cin)
        radii.append(inner)
    return _tubes(sp, centres, radii), variant


def _vessel(rng, mm, sp, index):
    dz, dy = sp[0], sp[1]
    variant = ("branching", "single", "single")[index % 3]
    nz = max(int(rng.uniform(60, 700) * mm / dz), 16 if variant == "branching" else 6)
    r = rng.uniform(1.2, 3.0) * dy
    # the centre moves at most 0.7 radius from one slice to the next: the slices overlap
    slope = 0.7 * r / dz
    c = _centreline(rng, nz, dz, slope=slope, periods=(120 * mm, 500 * mm))
    rr = np.full((nz, 2), r)
    centres, radii = [c], [rr]
    if variant == "branching":  # a second tube leaves the first and drifts away from it
        k0 = int(rng.integers(nz // 5, max(nz // 5 + 1, nz // 2)))
        # eight slices at least: the branch is then three radii clear of the trunk
        n_b = max(int((nz - k0) * rng.uniform(0.5, 1.0)), 8)
        n_b = min(n_b, nz - k0)
        ang = rng.uniform(0, 2 * np.pi)
        step = np.arange(n_b) * dz * slope * 0.9
        b = np.full((nz, 2), np.nan)
        b[k0:k0 + n_b] = c[k0:k0 + n_b] + step[:, None] * np.array([np.sin(ang), np.cos(ang)])
        rb = np.full((nz, 2), r * rng.uniform(0.6, 1.0))
        centres.append(b)
        radii.append(rb)
    return _tubes(sp, centres, radii), variant


def _gland(rng, mm, sp, index):
    rz = rng.uniform(0.6, 3.0) * sp[0]  # one to six slices
    ry = max(rng.uniform(4, 15) * mm, 2.0 * sp[1])
    rx = max(rng.uniform(4, 15) * mm, 2.0 * sp[2])
    mask, _ = _ellipsoid_union(rng, sp, [(np.zeros(3), np.array([rz, ry, rx]),
                                          rng.uniform(0, np.pi))])
    if not mask.any():  # a gland between slice centres: keep its middle slice
        mask[mask.shape[0] // 2] = True
    return mask, "solid"


_MAKERS = {"organ": _organ, "bone": _bone, "vessel": _vessel, "gland": _gland}


def _trim(mask: np.ndarray) -> np.ndarray:
    """``mask`` cut to its bounding box."""
    idx = [np.flatnonzero(mask.any(axis=tuple(b for b in range(3) if b != a)))
           for a in range(3)]
    return mask[tuple(slice(i[0], i[-1] + 1) for i in idx)]


def _place(rng, labels, mask, margin: int):
    """A corner where ``mask`` fits inside ``labels`` (``margin`` voxels from each face) on
    background only, or None."""
    free = [n - s - 2 * margin for n, s in zip(labels.shape, mask.shape)]
    if min(free) < 0:
        return None
    for _ in range(_TRIES):
        lo = [margin + int(rng.integers(0, f + 1)) for f in free]
        sl = tuple(slice(a, a + s) for a, s in zip(lo, mask.shape))
        if not labels[sl][mask].any():
            return lo
    return None


def body_label_map(*, shape=BODY_SHAPE, spacing=BODY_SPACING, n_labels: int = 100,
                   seed: int = 0):
    """A label map of ``n_labels`` non-overlapping organs, bones, vessels and glands.

    Parameters
    ----------
    shape : (Z, Y, X) int
        Voxels; default :data:`BODY_SHAPE` (300 x 512 x 512).
    spacing : (dz, dy, dx) float, mm
        Default :data:`BODY_SPACING` (3 x 0.8 x 0.8).
    n_labels : int
        Objects drawn, labelled 1 ... ``n_labels`` (at most 255: the map is ``uint8``), kinds
        in the shares of :data:`KIND_SHARES`, interleaved in label order.
    seed : int
        Seed of :func:`numpy.random.default_rng`; the same seed gives the same map.

    Returns
    -------
    labels : (Z, Y, X) uint8
    objects : list of BodyObject
        In label order; each object's voxels are exactly the voxels carrying its label.

    Raises
    ------
    SliceReconError
        A bad ``shape``, ``spacing`` or ``n_labels``, or a map too small to hold the objects.

    Notes
    -----
    Object sizes are in mm, scaled by the map's physical extent against a whole body (900 mm
    along z, 410 mm across), with floors in voxels (vessels 1.2 to 3 voxels in radius, glands
    at least 2, organs at least 8 across and 4 slices along z).  Objects are drawn largest
    first (organs, bones, then glands and vessels), each at a random place where it meets
    no earlier object, one voxel from the map's faces at least; one that does not fit after
    :data:`_TRIES` places is drawn again at 0.85 of its size, up to eight times.

    Example
    -------
    >>> lab, objs = body_label_map(shape=(40, 96, 96), n_labels=8, seed=1)
    >>> lab.shape, lab.dtype.name, sorted(set(lab.ravel().tolist())) == list(range(9))
    ((40, 96, 96), 'uint8', True)
    >>> [o.kind for o in objs]
    ['vessel', 'gland', 'vessel', 'organ', 'bone', 'vessel', 'gland', 'vessel']
    """
    shape = tuple(int(s) for s in np.asarray(shape).ravel())
    sp = tuple(float(s) for s in np.asarray(spacing, float).ravel())
    if len(shape) != 3 or min(shape) < 8:
        raise SliceReconError(f"shape must be (Z, Y, X) with each at least 8; got {shape}")
    if len(sp) != 3 or not all(np.isfinite(sp)) or min(sp) <= 0:
        raise SliceReconError(f"spacing must be 3 positive mm (dz, dy, dx); got {spacing!r}")
    n_labels = int(n_labels)
    if not 1 <= n_labels <= 255:
        raise SliceReconError(f"n_labels must be 1 ... 255 (uint8 map); got {n_labels}")
    rng = np.random.default_rng(seed)
    mm = min(shape[0] * sp[0] / 900.0, shape[1] * sp[1] / 410.0, shape[2] * sp[2] / 410.0)
    order = _interleaved(_counts(n_labels))
    # each object's own generator, so its shape does not depend on the others' placement
    seeds = rng.integers(0, 2 ** 63, size=len(order))
    labels = np.zeros(shape, np.uint8)
    drawn = {}
    big_first = sorted(range(len(order)), key=lambda i: (list(KIND_SHARES).index(order[i][0])
                                                         if order[i][0] in ("organ", "bone")
                                                         else 2, i))
    for i in big_first:
        kind, index = order[i]
        orng = np.random.default_rng(seeds[i])
        scale = mm
        for _ in range(_SHRINKS + 1):
            mask, variant = _MAKERS[kind](orng, scale, sp, index)
            mask = _trim(mask)
            lo = _place(orng, labels, mask, margin=1)
            if lo is not None:
                break
            scale *= _SHRINK
        else:
            raise SliceReconError(f"a map of {shape} voxels cannot hold {n_labels} objects "
                                  f"(label {i + 1}, a {kind}, found no free place)")
        sl = tuple(slice(a, a + s) for a, s in zip(lo, mask.shape))
        labels[sl][mask] = i + 1
        drawn[i] = BodyObject(label=i + 1, kind=kind, variant=variant,
                              box=tuple((a, a + s) for a, s in zip(lo, mask.shape)),
                              voxels=int(mask.sum()))
    return labels, [drawn[i] for i in range(len(order))]


def first_labels(labels, n: int) -> np.ndarray:
    """A copy of the map ``labels`` with only labels ``1 ... n`` kept (the others set to 0).

    >>> first_labels(np.array([[[0, 1, 2, 3]]], np.uint8), 2).tolist()
    [[[0, 1, 2, 0]]]
    """
    lab = np.asarray(labels)
    return np.where(lab <= n, lab, 0).astype(lab.dtype)
