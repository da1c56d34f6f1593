"""Shared fixtures: where the shipped and the real data live."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "data_synthetic"
SHARED = ROOT.parent / "shared"
REAL = SHARED / "data_real"


@pytest.fixture(scope="session")
def real_data() -> Path:
    """``../shared/data_real``; skips the test when it is absent."""
    if not REAL.is_dir():
        pytest.skip("../shared/data_real is not present")
    return REAL


@pytest.fixture(scope="session")
def noise_stack():
    """A factory of noisy binary stacks: ``make(seed, *, slices, side, sigma, pixel)``
    thresholds Gaussian noise smoothed by ``sigma`` pixels (0.6 of it across slices) at a
    random quantile from 0.5 to 0.85 (many objects, holes, branches and specks on every
    slice), ``slices`` and ``side`` the ranges of the slice count and the image sides, at
    2, 4, 6.5 or 8 mm slices and pixels of ``pixel`` mm (dy and dx drawn apart)."""
    import numpy as np
    from scipy import ndimage

    from slicerecon.io.volume import Volume

    def make(seed, *, slices=(2, 12), side=(15, 110), sigma=(0.8, 5.0), pixel=(0.4, 1.2)):
        rng = np.random.default_rng(seed)
        nz, ny, nx = int(rng.integers(*slices)), int(rng.integers(*side)), int(rng.integers(*side))
        sig = float(rng.uniform(*sigma))
        f = ndimage.gaussian_filter(rng.standard_normal((3 * nz, ny, nx)),
                                    (0.6 * sig, sig, sig))[::3]
        lab = (f > np.quantile(f, rng.uniform(0.5, 0.85))).astype(np.uint8)
        spacing = (float(rng.choice([2.0, 4.0, 6.5, 8.0])), float(rng.uniform(*pixel)),
                   float(rng.uniform(*pixel)))
        return Volume.from_array(lab, spacing=spacing)

    return make


# CI runs the hypothesis properties on a fixed set of examples (derandomized), so that a
# submission passes or fails on its own merits; a developer's run explores new examples
# each time (and keeps the failures it finds in .hypothesis/).
import os as _os

from hypothesis import settings as _settings

_settings.register_profile("ci", derandomize=True, print_blob=True)
if _os.environ.get("CI"):
    _settings.load_profile("ci")
