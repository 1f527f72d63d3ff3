"""Shared fixtures: the real data folder and a seeded generator."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# Tests never lean on what earlier runs left in the user's cache (rendered sets, meshes,
# features): each test process gets an empty one, as a fresh machine would.
if "GRASPLING_CACHE" not in os.environ:
    os.environ["GRASPLING_CACHE"] = tempfile.mkdtemp(prefix="graspling-test-cache-")
    atexit.register(shutil.rmtree, os.environ["GRASPLING_CACHE"], True)

# On CI (``CI`` set, as .ci/run does) the property tests draw the same examples on
# every run, so that a landing does not hang on a lucky draw; locally every run
# explores new ones (and keeps what failed in .hypothesis/).
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    _hypothesis_settings.load_profile("ci")

from tests.helpers import SHARED_DATA  # noqa: E402


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def shared_data():
    if not SHARED_DATA.exists():
        pytest.skip(f"real data folder absent: {SHARED_DATA}")
    return SHARED_DATA
