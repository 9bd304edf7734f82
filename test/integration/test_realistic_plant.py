"""The four node processes against the mismatched plant of ``config/realistic_plant.yaml`` (stiffness,
payload, hysteresis, lag, a noisy, quantising, late sensor streaming at 1 kHz): with the integral
correction the estimate holds the target within 3x the sensor noise (RMS), without it misses by
several times that (about 7 nm of pose with this plant; the legs' corrections are 10-15 nm)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from ros_harness import Harness, ros_context, target_message

from fsp_ros.core.platform import default_config_path, load_parameters_file
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import stamp_seconds
from fsp_ros.tools.processes import NodeProcesses

START = 120.0  # s; four Python processes starting on a loaded 2-core machine
NODES = ("ik_node", "load_simulator", "fk_node", "saturation_monitor")
TARGET = np.array([0.002, -0.001, 0.271, 0.004, -0.003, 0.006])
WINDOW = 1.0  # s of estimates judged per mode
#: ik_node's status values printed (those whose key holds one of these words)
REPORTED = ("estimated", "correction", "halts", "following_error", "motion_state")


def _distance(pose: PoseStamped) -> float:
    """The pose's position's distance from the target's, m."""
    p = pose.pose.position
    return float(np.linalg.norm(np.array([p.x, p.y, p.z]) - TARGET[:3]))


def _errors(estimates: list[PoseStamped], start: float, end: float) -> np.ndarray:
    return np.array([_distance(e) for e in estimates if start <= stamp_seconds(e.header.stamp) <= end])


def test_the_correction_holds_a_mismatched_plant_to_its_sensor_noise(colcon_install, fk_model_file, tmp_path) -> None:
    realistic = default_config_path(colcon_install).with_name("realistic_plant.yaml")
    noise = float(load_parameters_file(realistic, "/**/load_simulator")["noise_std"])
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, tmp_path / "logs") as nodes:
        nodes.start("ik_node")
        nodes.start("load_simulator", ["--params-file", str(realistic)])
        nodes.start("fk_node", ["-p", f"model_path:={fk_model_file}"])
        nodes.start("saturation_monitor")
        rig = Harness(context)
        try:
            estimates = rig.collect(PoseStamped, "estimated_pose", 5000)
            setpoints = rig.collect(PoseStamped, "setpoint_pose", 5000)
            targets = rig.publisher(PoseStamped, "target_pose")
            seen = {f"/{name}" for name in NODES}
            assert rig.spin_until(lambda: seen <= set(rig.diagnostics) and not nodes.exited(), START), (
                nodes.exited(), {n: nodes.log_tail(n) for n in NODES})
            rig.wait_connected(targets, "estimated_pose", timeout=START)
            targets.publish(target_message(TARGET, 1.0))
            # a status saying "holding" may still be the one from before the target arrived: wait for the
            # setpoint to stop on the target first
            assert rig.spin_until(lambda: bool(setpoints) and _distance(setpoints[-1]) < 1e-12, timeout=60.0)
            status = rig.fresh_status("/ik_node", lambda s: any(v.key == status_keys.MOTION_STATE and v.value == "holding"
                                                                  for v in s.values), timeout=60.0)
            settled = rig.now() + 0.5
            rig.spin_until(lambda: rig.now() > settled + WINDOW, timeout=30.0)
            held = _errors(estimates, settled, settled + WINDOW)
            switched = rig.set_parameter("ik_node", "feedback_correction", "off")
            rig.spin_until(lambda: rig.now() > switched + 0.5 + WINDOW, timeout=30.0)
            missed = _errors(estimates, switched + 0.5, switched + 0.5 + WINDOW)
            status = rig.fresh_status("/ik_node")
        finally:
            rig.close()
    rms = float(np.sqrt(np.mean(held**2)))
    print(f"mismatched plant, sensor noise {noise * 1e9:.2f} nm: integral holds the estimate at RMS "
          f"{rms * 1e9:.3f} nm (median {np.median(held) * 1e9:.3f}, max {np.max(held) * 1e9:.3f} nm, "
          f"{held.size} estimates); off misses by {np.median(missed) * 1e9:.1f} nm (median, {missed.size} estimates)")
    print("ik_node's status with the correction off:", {v.key: v.value for v in status.values
                                                         if any(word in v.key for word in REPORTED)})
    assert held.size > 100 and missed.size > 100
    assert rms < 3 * noise
    assert np.median(missed) > 5e-9 and np.median(missed) > 4 * rms
