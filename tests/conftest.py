"""Shared fixtures. Importing evgrasp first selects the headless GL backend."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import evgrasp  # noqa: F401

sys.path.insert(0, str(Path(__file__).parent))

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def scene_model():
    from evgrasp.envs import build_scene

    return build_scene()
