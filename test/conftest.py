"""Shared fixtures: the shipped platform and a reproducible random generator."""

from __future__ import annotations

import numpy as np
import pytest

from fsp_ros.platform import Platform, load_platform


@pytest.fixture(scope="session")
def platform() -> Platform:
    """The default platform of config/fsp_params.yaml."""
    return load_platform()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)
