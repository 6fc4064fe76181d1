"""Shared pytest fixtures. ROS fixtures follow ROS2_ON_PYPI.md section 7 (private Context per test)."""
from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
