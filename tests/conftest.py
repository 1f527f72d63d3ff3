"""Shared fixtures: the real data folder and a seeded generator."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from tests.helpers import SHARED_DATA  # noqa: E402


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def shared_data():
    if not SHARED_DATA.exists():
        pytest.skip(f"real data folder absent: {SHARED_DATA}")
    return SHARED_DATA
