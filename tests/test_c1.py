"""C1 across the slices: the circular and parabolic b-morph lofts are tangent-continuous at
the slice planes; the linear one creases wherever its paths leave a contour obliquely.

Why the linear path creases, and where.  At a contour vertex ``p`` of an interior slice the
loft gives the trajectory down and the one up the same in-plane speed ``sigma`` per unit height
(the loft module's notes on C1 timing).  The tangent plane of the surface from either side
holds the contour's tangent and the trajectory's velocity ``(sigma d, 1)``, ``d`` the unit
direction of the path at ``p``; only the normal part ``sigma (d . n)`` tilts it.  The
circular and parabolic paths leave and meet the contours at right angles (``d . n = +-1`` on
both sides), so the two planes agree.  The linear path runs along the ball-map chord
``p -> q``, which makes the angle ``alpha`` with ``n``, half the angle between the normals at
``p`` and ``q``: the surface bends at ``p`` by ``|atan(sigma cos alpha_up) - atan(sigma cos
alpha_down)|``.  On the shipped shapes the chords are nearly radial (at 64 frames the
linear crease measures at most 1.2 degrees on the tilted ellipsoid, 0.2 on the sphere), which
is why ``crease_figures`` (``docs/crease.md``) cannot tell the paths apart: its mean dihedral
angles are dominated by the bending that all paths share.

The stack here (:func:`kinked_stack`) grows concentric disks and then shifts the disk 16 mm
sideways within one 4 mm slab: at the two slices of that slab the chords of the shifted slab
leave the contour up to 53 degrees off its normal while those of the concentric slab run along
it, so the linear loft creases there (up to 13 degrees from the ball-map of exact circles, 15.8
measured on the pixel contours), while it stays C1 at the slice between concentric disks.

What does not tell them apart on this stack: ``crease_figures`` (crease 2.74, 2.88 and 2.68 for
circular, parabolic and linear at the default frames; worst slice 5.39, 5.24, 5.28), and the
dihedral angles across the slice-plane edges (medians over 20-degree arcs of the contour up
to 32 degrees at the shifted slab's slices, for all three paths alike: where the motion turns
back at a slice the loft stands the surface vertical there and bends it within the first
rows, which a dihedral angle cannot tell from a crease).  What does is the angle between the
one-sided tangent planes, :func:`slicerecon.measure.angles.crease_angles`.
"""

import numpy as np
import pytest

from slicerecon.io import Volume
from slicerecon.measure.angles import crease_angles
from slicerecon.io.volume import read_volume
from slicerecon.reconstruct import reconstruct

from pathlib import Path

SYNTHETIC = Path(__file__).resolve().parents[1] / "data_synthetic"

#: In-between steps per slab: rows 1/16 of the slice spacing apart, so that the mesh's
#: own bending between rows is far below the creases measured.
FRAMES = 64
#: One-sided derivatives are taken from the surface this many rows above and below.
ROWS = 4
#: The predicate's threshold (degrees).  A C1 loft measures at most 0.34 degrees on the
#: kinked stack (what is left is the mesh's: piecewise linear between rows, 1 mm pixel
#: contours), the linear loft at least 14.8 at each of its two kinked slices: 2 degrees
#: sits six times above the one and seven times below the other.
C1_DEG = 2.0


def kinked_stack(dxy=1.0, dz=4.0):
    """Disks of radius 2, 6, 10 about the origin on slices z = 0, 4, 8, then of radius 10 and 6
    about (16, 0) on z = 12, 16, between two empty slices; 1 mm pixels.

    Returns the volume and the heights of the five slices (mm).
    """
    radii = np.array([2.0, 6.0, 10.0, 10.0, 6.0])
    centres = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [16.0, 0.0], [16.0, 0.0]])
    lo = (centres - radii[:, None]).min(axis=0) - 3.0
    hi = (centres + radii[:, None]).max(axis=0) + 3.0
    x = np.arange(lo[0], hi[0] + dxy / 2, dxy)
    y = np.arange(lo[1], hi[1] + dxy / 2, dxy)
    X, Y = np.meshgrid(x, y)  # (Y, X)
    labels = np.zeros((len(radii) + 2, len(y), len(x)), dtype=np.uint8)
    for k, (r, (cx, cy)) in enumerate(zip(radii, centres)):
        labels[k + 1] = (X - cx) ** 2 + (Y - cy) ** 2 < r * r
    vol = Volume.from_array(labels, spacing=(dz, dxy, dxy), origin=(x[0], y[0], -dz))
    return vol, dz * np.arange(len(radii))


def slice_creases(V, F, z_slices, dz):
    """The largest crease angle at each slice (degrees), every vertex of it measured."""
    delta = ROWS * dz / FRAMES
    out = []
    for z in z_slices:
        a = crease_angles(V, F, z, delta)
        assert a.size and np.isfinite(a).all(), f"slice z = {z}: some offsets not found"
        out.append(float(a.max()))
    return np.array(out)


def is_c1(V, F, z_slices, dz) -> bool:
    """The predicate: no vertex of any of the slices ``z_slices`` creases by ``C1_DEG`` or more."""
    return bool(slice_creases(V, F, z_slices, dz).max() < C1_DEG)


# --------------------------------------------------------------------------------------
# the measure on closed forms
# --------------------------------------------------------------------------------------


def rings(radius_of, zs, n=360):
    """A surface of revolution: rings of ``n`` vertices at heights ``zs`` (counter-clockwise
    from +z, the same angles on every ring), faces outward."""
    t = 2 * np.pi * np.arange(n) / n
    V = np.concatenate([np.column_stack([radius_of(z) * np.cos(t), radius_of(z) * np.sin(t),
                                         np.full(n, z)]) for z in zs])
    i, j = np.meshgrid(np.arange(len(zs) - 1), np.arange(n), indexing="ij")
    a, b = i * n + j, i * n + (j + 1) % n
    c, d = b + n, a + n
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                        np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def test_crease_angles_of_a_lampshade_and_a_sphere():
    """Two frustums meeting at z = 0 with slopes dr/dz = 0.2 below and 1.5 above bend there by
    atan(1.5) - atan(0.2) = 45 degrees: measured to 1e-4 degrees (observed 5e-6; the
    area-weighted vertex normal of this triangulation is a little off the radial direction,
    so the line meets the other rings on an edge next to their vertex).  Rings of a sphere of
    radius 10 do not bend at z = 3: below 0.01 degrees (observed 0.002; the third-order
    differences leave delta^3 |f''''| / 2, 5e-5 rad, there)."""
    zs = np.arange(-16, 17) / 16
    V, F = rings(lambda z: 10.0 + (1.5 * z if z > 0 else 0.2 * z), zs)
    a = crease_angles(V, F, 0.0, 0.25)
    assert a.shape == (360,)
    np.testing.assert_allclose(a, 45.0, atol=1e-4)
    V, F = rings(lambda z: np.sqrt(100.0 - z * z), 3.0 + zs)
    a = crease_angles(V, F, 3.0, 0.25)
    assert a.shape == (360,) and a.max() < 0.01


# --------------------------------------------------------------------------------------
# the predicate on the lofts
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kinked_lofts():
    vol, zs = kinked_stack()
    return zs, {m: reconstruct(vol, method=m, frames=FRAMES)
                for m in ("circular", "parabolic", "linear")}


@pytest.mark.parametrize("method", ["circular", "parabolic"])
def test_orthogonal_paths_are_c1_across_every_slice(kinked_lofts, method):
    """Measured at the three interior slices: circular at most 0.34, 0.25, 0.25 degrees,
    parabolic 0.34, 0.18, 0.18 (the concentric slice first, then the two of the shifted
    slab)."""
    zs, meshes = kinked_lofts
    mesh = meshes[method]
    assert mesh.info["loft"]["treatments"] == {"b-morph": 4, "smooth cap": 2}
    assert is_c1(mesh.vertices, mesh.faces, zs[1:-1], 4.0)


def test_linear_path_creases_exactly_where_its_chords_are_oblique(kinked_lofts):
    """The same stack, the same ball-map, the same b-morph slabs, the straight path: C1 at
    the slice between concentric disks (0.31 degrees at most there), not C1 at either slice
    of the shifted slab (15.8 and 14.8 degrees at the worst vertex; 18 % and 16 % of their
    vertices crease by more than 2 degrees)."""
    zs, meshes = kinked_lofts
    mesh = meshes["linear"]
    assert mesh.info["loft"]["treatments"] == {"b-morph": 4, "smooth cap": 2}
    V, F = mesh.vertices, mesh.faces
    assert not is_c1(V, F, zs[1:-1], 4.0)
    worst = slice_creases(V, F, zs[1:-1], 4.0)
    assert worst[0] < C1_DEG and worst[1] >= C1_DEG and worst[2] >= C1_DEG


def test_linear_path_is_c1_where_the_chords_are_radial():
    """The predicate flags the geometry, not the method's name: on the shipped sphere (4 mm
    slices) the ball-map chords run along the contours' normals, and the linear loft is C1
    by the same test (at most 0.21 degrees at any slice)."""
    from slicerecon.contours.slices import stack_contours

    vol = read_volume(SYNTHETIC / "sphere_dz4.tif")
    stack = stack_contours(vol, 1)
    z = np.asarray(stack.z)[stack.nonempty()]
    mesh = reconstruct(vol, method="linear", frames=FRAMES)
    assert mesh.info["loft"]["treatments"].get("shape-based", 0) == 0
    assert is_c1(mesh.vertices, mesh.faces, z[1:-1], 4.0)
