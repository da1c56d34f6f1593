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
