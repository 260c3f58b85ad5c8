"""Shared pytest fixtures and environment set-up."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

# Qt without a display: napari/pytest-qt abort the process unless a platform is usable.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

REPO = Path(__file__).resolve().parents[1]
REAL_DATA = Path(os.environ.get("TISSUESTRESS_REAL_DATA", REPO.parent / "shared" / "data" / "real"))


@pytest.fixture(scope="session")
def real_data() -> Path:
    """Folder of third-party real segmentations (../shared/data/real); skip when absent."""
    if not REAL_DATA.is_dir():
        pytest.skip(f"real data folder {REAL_DATA} is absent")
    return REAL_DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
