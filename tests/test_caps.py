"""The caps' heights from the data (slicerecon.surface.loft.caps.cap_height): closed forms,
a pixel sphere's poles, and the lens of a region on one slice."""

import numpy as np
import pytest

from slicerecon.contours.slices import stack_contours
from slicerecon.io.labelmap import Volume
from slicerecon.reconstruct import reconstruct
from slicerecon.surface.loft.caps import CAP_FILL, _first_zero, cap_height
from slicerecon.surface.pairing import pair_stack


def sphere_areas(R, z):
    return np.pi * (R * R - np.asarray(z, float) ** 2)


def test_the_parabola_through_three_sections_of_a_sphere_finds_its_pole_exactly():
    # a sphere's section area is exactly quadratic in z: the tip beyond z = 18 is at 20
    R, dz = 20.0, 4.0
    areas = sphere_areas(R, [18.0, 14.0, 10.0])
    assert _first_zero(list(areas), dz) == pytest.approx(2.0, rel=1e-9)
    # the line through the last two (the parabola's first order) lies beyond it: the
    # secant is less steep than the section's slope at its last slice
    line = _first_zero(list(areas[:2]), dz)
    assert line == pytest.approx(dz * areas[0] / (areas[1] - areas[0]), rel=1e-12) and line > 2.0
    # a section that does not shrink has no zero ahead
    assert _first_zero([10.0, 10.0], dz) is None and _first_zero([10.0, 8.0, 6.0], dz) is None


def _sphere_stack(R=20.0, dz=4.0, zc=21.3, centre=(24.7, 25.2)):
    zs = np.arange(0.0, 2 * zc + dz, dz)
    Y, X = np.mgrid[0:50, 0:50]
    lab = np.zeros((len(zs), 50, 50), np.uint8)
    for k, z in enumerate(zs):
        r2 = R * R - (z - zc) ** 2
        if r2 > 0:
            lab[k] = (X - centre[0]) ** 2 + (Y - centre[1]) ** 2 < r2
    return Volume.from_array(lab, spacing=(dz, 1.0, 1.0)), zs, zc, R


def test_cap_heights_of_a_pixel_sphere_land_on_its_poles():
    """Measured: 1.315 mm against 1.300 at the top, 2.684 against 2.700 at the bottom (the
    contours' areas are the pixels' to a few tenths of a pixel)."""
    vol, zs, zc, R = _sphere_stack()
    st = stack_contours(vol, 1)
    groups = pair_stack(st)
    ne = st.nonempty()
    top, bottom = int(ne[-1]), int(ne[0])
    h_top = cap_height(st, groups, top, [0], True, frames=8)
    h_bottom = cap_height(st, groups, bottom, [0], False, frames=8)
    assert h_top == pytest.approx(zc + R - zs[top], abs=0.05)
    assert h_bottom == pytest.approx(zs[bottom] - (zc - R), abs=0.05)
    # and kept a loft step inside the gap whatever the estimate
    for h in (h_top, h_bottom):
        assert 4.0 / 8 <= h <= 4.0 - 4.0 / 8


def test_a_region_on_one_slice_is_a_lens_of_its_area_times_the_spacing():
    """Two caps of 3/4 dz each, whose quarter-ellipse profile fills CAP_FILL = 2/3 of its
    cylinder: area times dz, less what the caps' steps cut off (measured 0.959)."""
    assert 2 * CAP_FILL * 0.75 == pytest.approx(1.0)
    yy, xx = np.mgrid[0:40, 0:40]
    lab = np.zeros((3, 40, 40), np.uint8)
    lab[1] = (xx - 19.6) ** 2 + (yy - 20.3) ** 2 < 100
    vol = Volume.from_array(lab, spacing=(4.0, 1.0, 1.0))
    mesh = reconstruct(vol, method="circular")
    area = sum(c.area for c in stack_contours(vol, 1)[1])
    V, F = mesh.vertices, mesh.faces
    volume = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0
    assert volume == pytest.approx(area * 4.0, rel=0.06)
    # no longer a blade: it reaches 3/4 of the spacing above and below the slice
    assert np.ptp(V[:, 2]) == pytest.approx(2 * 0.75 * 4.0, rel=0.05)
