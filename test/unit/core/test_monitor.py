"""Saturation levels below, near and over each limit, and for silence (STALE)."""

from __future__ import annotations

import numpy as np
import pytest

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.monitor import Input, Level, MonitorSettings, assess, headroom, levels, usage, worst

SETTINGS = MonitorSettings(warn_fraction=0.9, stale_timeout=1.0)


def _inputs(platform, voltage=None, force=None, length=None, voltage_age=0.1, legs_age=0.1):
    """Fresh inputs with leg 1 set to the given values, the other legs at home-like values."""
    volts = np.full(6, 0.5 * platform.max_voltage)
    forces = np.full(6, 0.5 * platform.max_force)
    lengths = np.full(6, 0.5 * (platform.min_length + platform.max_length))
    if voltage is not None:
        volts[0] = voltage
    if force is not None:
        forces[0] = force
    if length is not None:
        lengths[0] = length
    return {
        "pzt_voltage": Input({"voltage": volts}, voltage_age),
        "leg_lengths": Input({"force": forces, "length": lengths}, legs_age),
    }


def test_usage_and_headroom_by_hand() -> None:
    assert usage(77.1, 0.0, 150.0, two_sided=False) == pytest.approx(0.514)
    assert usage(0.21, 0.2, 0.38, two_sided=True) == pytest.approx(0.17 / 0.18)
    assert usage(0.37, 0.2, 0.38, two_sided=True) == pytest.approx(0.17 / 0.18)
    assert headroom(140.0, 0.0, 150.0) == pytest.approx(10.0)
    assert headroom(160.0, 0.0, 150.0) == pytest.approx(-10.0)
    assert headroom(0.21, 0.2, 0.38) == pytest.approx(0.01)


def test_levels_vectorised() -> None:
    values = np.array([[10.0, 134.9, 135.0, 150.0, 150.01, -0.01]])
    expected = [[0, 0, 1, 1, 2, 2]]
    assert levels(values, 0.0, 150.0, 0.9, two_sided=False).tolist() == expected
    assert levels(np.nan, 0.0, 150.0, 0.9, two_sided=False) == Level.ERROR


@pytest.mark.parametrize(
    ("quantity", "value_of", "expected"),
    [
        ("voltage", lambda p: 0.5 * p.max_voltage, Level.OK),
        ("voltage", lambda p: 0.95 * p.max_voltage, Level.WARN),
        ("voltage", lambda p: 1.01 * p.max_voltage, Level.ERROR),
        ("voltage", lambda p: p.min_voltage - 1.0, Level.ERROR),
        ("force", lambda p: 0.8 * p.max_force, Level.OK),
        ("force", lambda p: 0.92 * p.max_force, Level.WARN),
        ("force", lambda p: p.max_force + 0.5, Level.ERROR),
        ("length", lambda p: p.min_length + 0.5 * (p.max_length - p.min_length), Level.OK),
        ("length", lambda p: p.max_length - 0.05 * (p.max_length - p.min_length), Level.WARN),
        ("length", lambda p: p.min_length + 0.05 * (p.max_length - p.min_length), Level.WARN),
        ("length", lambda p: p.max_length + 1e-6, Level.ERROR),
        ("length", lambda p: float("nan"), Level.ERROR),
    ],
)
def test_leg_levels_below_near_and_over_each_limit(platform, quantity, value_of, expected) -> None:
    report = assess(platform, _inputs(platform, **{quantity: value_of(platform)}), SETTINGS)
    assert report.legs[0].level == expected
    assert all(leg.level == Level.OK for leg in report.legs[1:])
    assert report.level == expected
    if expected != Level.OK:
        assert quantity in report.legs[0].message
        assert "leg 1" in report.message


def test_values_carry_headroom_in_printed_units(platform) -> None:
    report = assess(platform, _inputs(platform, voltage=140.0, length=0.3), SETTINGS)
    values = report.legs[0].values
    assert values["voltage_V"] == pytest.approx(140.0)
    assert values["voltage_headroom_V"] == pytest.approx(platform.max_voltage - 140.0)
    assert values["length_mm"] == pytest.approx(300.0)
    assert values["length_headroom_mm"] == pytest.approx((platform.max_length - 0.3) * 1e3)


def test_silence_is_stale(platform) -> None:
    never = assess(platform, {
        "pzt_voltage": Input({}, None), "leg_lengths": Input({}, None),
    }, SETTINGS)
    assert never.level == Level.STALE
    assert all(leg.level == Level.STALE and "never received" in leg.message for leg in never.legs)
    old = assess(platform, _inputs(platform, voltage_age=2.5), SETTINGS)
    assert all(leg.level == Level.STALE and "pzt_voltage" in leg.message for leg in old.legs)


def test_error_outranks_stale_which_outranks_warn(platform) -> None:
    stale_and_error = assess(platform, _inputs(platform, force=platform.max_force * 2, voltage_age=5.0), SETTINGS)
    assert stale_and_error.legs[0].level == Level.ERROR
    assert stale_and_error.legs[1].level == Level.STALE
    assert stale_and_error.level == Level.ERROR
    assert worst([Level.WARN, Level.STALE, Level.OK]) == Level.STALE
    assert worst([]) == Level.OK


def test_summary_counts_the_legs(platform) -> None:
    report = assess(platform, _inputs(platform, voltage=0.95 * platform.max_voltage), SETTINGS)
    assert report.message.startswith("legs: 5 OK, 1 WARN")


@pytest.mark.parametrize("settings", [dict(warn_fraction=1.0), dict(warn_fraction=0.4), dict(stale_timeout=0.0)])
def test_settings_validation(settings) -> None:
    name, value = next(iter(settings.items()))
    with pytest.raises(ConfigError, match=rf"^{name} must be .*, got {value}$"):
        MonitorSettings(**settings)
