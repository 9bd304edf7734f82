"""Shared fixtures (the shipped platform, a reproducible random generator, a small trained network)
and the ``integration`` marker on every test under ``test/integration``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fsp_ros.core.platform import Platform, default_config_path, load_parameters_file, load_platform
from fsp_ros.learning.dataset import Workspace, workspaces_from_parameters

INTEGRATION = Path(__file__).resolve().parent / "integration"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the tests that need DDS, a colcon install or processes, so they can be left out."""
    for item in items:
        if INTEGRATION in Path(item.path).parents:
            item.add_marker(pytest.mark.integration)


@pytest.fixture(scope="session")
def platform() -> Platform:
    """The default platform of config/fsp_params.yaml."""
    return load_platform()


@pytest.fixture(scope="session")
def workspaces() -> dict[str, Workspace]:
    """The pose boxes of config/fsp_params.yaml (nominal, near_boundary, out_of_range)."""
    return workspaces_from_parameters(load_parameters_file(default_config_path()))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def fk_model_file(tmp_path_factory: pytest.TempPathFactory, platform: Platform):
    """A small LM network for the shipped platform (nominal workspace), saved for fk_node's model_path."""
    from fsp_ros.learning.training import train_lm

    network, _ = train_lm(platform, Workspace(0.02, np.deg2rad(5.0)), samples=300, hidden=12, epochs=40, seed=1)
    path = tmp_path_factory.mktemp("fk_model") / "fk_small.npz"
    network.save(path)
    return path
