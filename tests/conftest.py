"""Shared fixtures: paths to the real data in ../shared/data (read-only) and small helpers."""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SYSID_SHARED", REPO.parent / "shared"))
DATA = SHARED / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Folder of the real plant data (never written to)."""
    if not DATA.is_dir():
        pytest.skip(f"shared data folder {DATA} not found")
    return DATA
