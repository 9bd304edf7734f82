"""The report's plant-mismatch section: its figure, and its numbers against the statics computed here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.platform import Platform
from fsp_ros.core.simulation import HoldScenario
from fsp_ros.tools.report import figures_plant, load_context
from fsp_ros.tools.report.content import Section

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The section runs the report's plant simulations (quick), many seconds of CPU.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def section(tmp_path_factory: pytest.TempPathFactory) -> tuple[Section, Path]:
    out = tmp_path_factory.mktemp("plant_report")
    return figures_plant.figure_plant_mismatch(load_context(out, True, None, 0)), out


def test_the_figure_is_written(section) -> None:
    result, out = section
    assert [figure.name for figure in result.figures] == ["plant_mismatch.png"]
    assert (out / "plant_mismatch.png").read_bytes().startswith(PNG_SIGNATURE)
    assert len(result.tables[0].rows) == sum(len(kind.quick) for kind in figures_plant.KINDS)


def test_model_only_payload_error_is_the_statics_of_the_extra_weight(section, platform: Platform) -> None:
    """Legs shorten by Δf / k with Jᵀ Δf = -Δw (the extra weight at the configured centre of mass);
    the platform moves by J⁻¹ Δℓ (J in [Δp, rotation vector])."""
    numbers = section[0].numbers
    extra = numbers["plant_payload_size"]
    offset = np.asarray(HoldScenario().target_offset)
    rotation = Rotation.from_euler("xyz", offset[3:]).as_matrix()
    position = platform.home_position + offset[:3]
    arms = platform.platform_hinges @ rotation.T
    vectors = position + arms - platform.base_hinges
    units = vectors / np.linalg.norm(vectors, axis=1)[:, None]
    jacobian = np.hstack([units, np.cross(arms, units)])
    weight = np.array([0.0, 0.0, -extra * platform.gravity])
    extra_wrench = np.concatenate([weight, np.cross(rotation @ platform.com, weight)])
    extra_forces = np.linalg.solve(jacobian.T, -extra_wrench)
    change = np.linalg.solve(jacobian, -extra_forces / platform.stiffness)
    assert numbers["plant_payload_off_position_rms"] == pytest.approx(np.linalg.norm(change[:3]), rel=1e-4)
    assert numbers["plant_payload_off_orientation_rms"] == pytest.approx(np.linalg.norm(change[3:]), rel=1e-4)


def test_the_correction_removes_what_the_model_misses(section) -> None:
    numbers = section[0].numbers
    for key in ("stiffness", "payload", "hysteresis"):
        assert numbers[f"plant_{key}_off_position_rms"] > 0.5e-9
        assert numbers[f"plant_{key}_integral_position_rms"] < numbers[f"plant_{key}_off_position_rms"] / 30.0
    noise = numbers["plant_noise_size"]
    assert 0.05 * noise < numbers["plant_noise_integral_position_rms"] < noise
    assert numbers["plant_noise_off_position_rms"] < 0.01 * noise  # the model alone ignores the sensor
    assert numbers["plant_exact_off_position_max"] < 1e-14
