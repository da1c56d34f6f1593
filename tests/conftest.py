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


# CI runs the hypothesis properties on a fixed set of examples (derandomized), so that a
# submission passes or fails on its own merits; a developer's run explores new examples
# each time (and keeps the failures it finds in .hypothesis/).
import os as _os

from hypothesis import settings as _settings

_settings.register_profile("ci", derandomize=True, print_blob=True)
if _os.environ.get("CI"):
    _settings.load_profile("ci")
