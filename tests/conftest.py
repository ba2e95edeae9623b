"""Shared pytest fixtures. Real data is read from ../shared/data (override with SIMMF_SHARED_DATA)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest
import torch

matplotlib.use("Agg")
# Tiny test models run faster single-threaded; with several threads on a loaded 2-core machine the
# spin-waiting made them 10-50x slower.
torch.set_num_threads(1)

SHARED_DATA = Path(os.environ.get("SIMMF_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


def shared_data_dir(name: str) -> Path:
    """Path of a real-data folder, or skip the test with the reason when it is absent."""
    p = SHARED_DATA / name
    if not p.is_dir():
        pytest.skip(f"real data folder {p} not present (set SIMMF_SHARED_DATA to the shared/data directory)")
    return p


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data directory {SHARED_DATA} not present (set SIMMF_SHARED_DATA)")
    return SHARED_DATA
