"""Shared fixtures. Importing evgrasp first selects the headless GL backend."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

import evgrasp  # noqa: F401

sys.path.insert(0, str(Path(__file__).parent))

# CI replays the same examples every run (a failure there is reproducible); elsewhere
# hypothesis searches afresh, which is how it finds new edge cases.
try:
    from hypothesis import settings as _hypothesis_settings
except ImportError:  # hypothesis is a test extra; plain runs of single files may lack it
    pass
else:
    _hypothesis_settings.register_profile("evgrasp-ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        _hypothesis_settings.load_profile("evgrasp-ci")

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
"""Reference data beside the project root (``../shared/data``); absent on some machines."""


@pytest.fixture(scope="session")
def evt2_sample() -> Path:
    """The real Prophesee Gen3 VGA EVT 2.0 recording (``../shared/data/evt2_sample.raw``);
    the test is skipped when it is absent. The one place test data paths come from."""
    path = SHARED_DATA / "evt2_sample.raw"
    if not path.exists():
        pytest.skip("shared/data/evt2_sample.raw not present")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def scene_model():
    from evgrasp.envs import build_scene

    return build_scene()
