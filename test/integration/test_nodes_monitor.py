"""saturation_monitor over DDS: levels below, near and over each limit, STALE on silence, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from ros_harness import harness, level, overrides, stamp, status_values
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import joint_state_message, leg_array_message
from fsp_ros.nodes.saturation_monitor import SaturationMonitor

OK, WARN, ERROR, STALE = 0, 1, 2, 3
NAME = "/saturation_monitor"


class MonitorRig:
    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(SaturationMonitor(
            context=rig.context, parameter_overrides=overrides(diagnostics_period=0.1, **parameters)
        ))
        self.voltages = rig.publisher(Float64MultiArray, "pzt_voltage")
        self.legs = rig.publisher(JointState, "leg_lengths")
        rig.wait_connected(self.voltages, self.legs)

    def send(self, voltages, lengths, forces) -> None:
        received = (self.node.voltages_received, self.node.legs_received)
        self.voltages.publish(leg_array_message(np.asarray(voltages, dtype=float)))
        self.legs.publish(joint_state_message(stamp(1.0), np.asarray(lengths, dtype=float), np.asarray(forces, dtype=float)))
        assert self.rig.spin_until(lambda: self.node.voltages_received != received[0]
                                   and self.node.legs_received != received[1])

    def levels(self) -> list[int]:
        """Levels of leg_1..leg_6 from statuses published after the inputs arrived."""
        updates = self.rig.diagnostic_updates
        assert self.rig.spin_until(lambda: self.rig.diagnostic_updates >= updates + 2)
        return [level(self.rig.diagnostics[f"{NAME}: leg_{i}"]) for i in range(1, 7)]


def _nominal(platform):
    return (
        np.full(6, 0.5 * platform.max_voltage),
        np.full(6, 0.5 * (platform.min_length + platform.max_length)),
        np.full(6, 0.5 * platform.max_force),
    )


@pytest.mark.parametrize(
    ("index", "value_of", "expected"),
    [
        (0, lambda p: 0.80 * p.max_voltage, OK),
        (0, lambda p: 0.95 * p.max_voltage, WARN),
        (0, lambda p: 1.02 * p.max_voltage, ERROR),
        (1, lambda p: p.min_length + 0.5 * (p.max_length - p.min_length), OK),
        (1, lambda p: p.max_length - 0.02 * (p.max_length - p.min_length), WARN),
        (1, lambda p: p.min_length - 1e-3, ERROR),
        (2, lambda p: 0.85 * p.max_force, OK),
        (2, lambda p: 0.97 * p.max_force, WARN),
        (2, lambda p: 1.1 * p.max_force, ERROR),
    ],
)
def test_levels_below_near_and_over_each_limit(platform, index, value_of, expected) -> None:
    with harness() as rig:
        monitor = MonitorRig(rig)
        inputs = [array.copy() for array in _nominal(platform)]
        inputs[index][3] = value_of(platform)
        monitor.send(*inputs)
        assert monitor.levels() == [OK, OK, OK, expected, OK, OK]
        summary = rig.diagnostics[f"{NAME}: legs"]
        assert level(summary) == expected
        leg = status_values(rig.diagnostics[f"{NAME}: leg_4"])
        quantity = ("voltage_V", "length_mm", "force_N")[index]
        scale = 1e3 if index == 1 else 1.0
        assert float(leg[quantity]) == pytest.approx(value_of(platform) * scale, rel=1e-5)
        assert any("headroom" in key for key in leg)


def test_silence_is_stale_and_fresh_data_clears_it(platform) -> None:
    with harness() as rig:
        monitor = MonitorRig(rig, stale_timeout=0.3)
        assert monitor.levels() == [STALE] * 6
        assert "never received" in rig.diagnostics[f"{NAME}: leg_1"].message
        monitor.send(*_nominal(platform))
        assert monitor.levels() == [OK] * 6
        status = rig.fresh_status(f"{NAME}: legs", lambda s: level(s) == STALE)
        assert "ago" in status.message


@pytest.mark.parametrize("case", ["voltage_size", "voltage_nan", "force_size", "names"])
def test_bad_inputs_are_counted_and_do_not_change_the_levels(platform, case: str) -> None:
    with harness() as rig:
        monitor = MonitorRig(rig)
        monitor.send(*_nominal(platform))
        voltages, lengths, forces = _nominal(platform)
        if case.startswith("voltage"):
            message = leg_array_message(voltages)
            message.data = [1.0] * 5 if case == "voltage_size" else [float("nan")] * 6
            monitor.voltages.publish(message)
        else:
            message = joint_state_message(stamp(2.0), lengths, forces * 3.0)
            if case == "force_size":
                message.effort = [1.0] * 7
            else:
                message.name = ["a", "b", "c", "d", "e", "f"]
            monitor.legs.publish(message)
        assert rig.spin_until(lambda: sum(monitor.node.rejections.values()) == 1)
        assert monitor.levels() == [OK] * 6
        status = rig.fresh_status(NAME, lambda s: status_keys.LAST_REJECTION in status_values(s))
        assert status_values(status)[status_keys.REJECTED_TOTAL] == "1"
