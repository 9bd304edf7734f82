"""``python -m fsp_ros demo``: the five installed nodes as processes against the exact plant and the
realistic one (correction off and integral); table, figure, summary, a recorded bag, clean stop."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from ros_harness import REPOSITORY
from rosbags.rosbag2 import Reader

from fsp_ros.core.platform import default_config_path, load_parameters_file

#: The demo's processes: each node in its own (the demo's layout).
PROCESSES = {"ik_node", "load_simulator", "fk_node", "saturation_monitor", "platform_visualizer"}
SHIPPED_LINEAR_VELOCITY = 0.005  # m/s, motion.max_linear_velocity of the shipped parameters


def _run_demo(install, model, out, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fsp_ros", "demo", "--install", str(install), "--fk-model", str(model),
         "--out", str(out), *extra],
        cwd=REPOSITORY, capture_output=True, text=True, timeout=420,
        env={**os.environ, "PYTHONPATH": str(REPOSITORY)},
    )


def _assert_all_stopped(output: str, runs: int) -> None:
    started = re.findall(r"^started \(processes layout\) (.*)$", output, re.M)
    assert len(started) == runs, output[-2000:]
    for line in started:
        assert set(re.findall(r"(\w+) \(pid \d+\)", line)) == PROCESSES, line
    pids = [int(pid) for pid in re.findall(r"\(pid (\d+)\)", output)]
    assert len(pids) == len(PROCESSES) * runs
    for pid in pids:
        with pytest.raises(ProcessLookupError, match="No such process"):
            os.kill(pid, 0)
    stopped = re.findall(r"^stopped (.*)$", output, re.M)
    assert len(stopped) == runs
    for line in stopped:
        assert set(re.findall(r"(\w+) \(exit 0\)", line)) == PROCESSES, line


def _table(output: str) -> list[str]:
    """The comparison table's rows (after its header and rule)."""
    lines = output.splitlines()
    header = next(index for index, line in enumerate(lines) if line.startswith("run ") and "peak V" in line)
    rows = []
    for line in lines[header + 2:]:
        if line.startswith("figure:"):
            break
        rows.append(line)
    return rows


def _runs(out) -> dict[str, dict]:
    summary = json.loads((out / "closed_loop_summary.json").read_text())
    png = out / "closed_loop.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 40_000
    return {run["run"]: run for run in summary["runs"]}


def _assert_exact(run: dict) -> None:
    """The exact plant: every steady state within 1e-9 m and 1e-8 rad (about 1 nm at the 0.1 m hinge radius)."""
    for segment in run["segments"]:  # held commands come again at hold_rate (10 Hz): a few estimates per window
        assert segment["steady_estimates"] >= 1, segment
        assert segment["max_position_m"] < 1e-9 and segment["max_angle_rad"] < 1e-8, segment


def test_demo_three_plants(colcon_install, fk_model_file, tmp_path) -> None:
    result = _run_demo(colcon_install, fk_model_file, tmp_path)
    print(result.stdout[-4000:])
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out = result.stdout
    _assert_all_stopped(out, 3)
    rows = _table(out)
    assert len(rows) == 3 and [row.split("  ")[0] for row in rows] == [
        "exact plant (paper)", "realistic plant, correction off", "realistic plant, correction integral"]
    runs = _runs(tmp_path)
    assert list(runs) == ["exact", "off", "integral"]
    _assert_exact(runs["exact"])
    realistic = default_config_path(colcon_install).with_name("realistic_plant.yaml")
    noise = float(load_parameters_file(realistic, "/**/load_simulator")["noise_std"])
    integral, off = runs["integral"], runs["off"]
    # the correction holds each steady state to the sensor's noise. The estimate is computed from the
    # noisy lengths, and forward kinematics maps leg noise sigma to about 2 sigma of position (the
    # report's Fig N1), so a perfect hold shows RMS ~2 sigma (1.2-1.35 nm seen); 5 sigma bounds it
    # with a margin and stays far below the model alone's miss (13.6 nm). fk_node estimates at 250 Hz
    # (200 a window quiet, far fewer loaded), and 10 already judge an RMS
    for segment in integral["segments"]:
        assert segment["steady_estimates"] >= 10 and segment["rms_position_m"] < 5 * noise, segment
    for segment in off["segments"]:  # the model alone misses by several times that
        assert segment["rms_position_m"] > 5e-9 and segment["settling_time_s"] is None, segment
    assert off["rms_position_m"] > 4 * integral["rms_position_m"]
    assert integral["settling_after_move_s"] is not None and integral["settling_after_load_s"] is not None
    home = np.array([0.0, 0.0, 0.270])
    targets = [home, np.array([0.001, -0.0005, 0.2705]), np.array([-0.001, 0.00075, 0.2695])]
    for run in runs.values():
        moves = [segment for segment in run["segments"] if not segment["load_change"]]
        loads = [segment for segment in run["segments"] if segment["load_change"]]
        assert len(moves) == 2 and len(loads) == 1 and loads[0]["load_step_s"] is not None
        for segment, start, end in zip(moves, targets[:-1], targets[1:], strict=True):
            # no faster than the linear speed limit allows (the angles need less time)
            assert segment["move_time_s"] >= np.linalg.norm(end - start) / SHIPPED_LINEAR_VELOCITY
        assert 0.0 < run["peak_voltage_V"] <= 150.0
    assert (tmp_path / "logs" / "fk_node.log").is_file()


def test_demo_recorded(colcon_install, fk_model_file, tmp_path) -> None:
    """One run recorded as a bag and read back with another library. The exact plant: the demo's
    own process records every topic, and against the realistic plant's 1 kHz commands a recording
    driver on a loaded 2-core machine falls behind its own script (the three plants are judged
    unrecorded above)."""
    bag = tmp_path / "run.mcap"
    result = _run_demo(colcon_install, fk_model_file, tmp_path, "--runs", "exact", "--record", str(bag))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    _assert_all_stopped(result.stdout, 1)
    with Reader(bag) as reader:  # another library than the one that wrote it
        counts = {connection.topic: connection.msgcount for connection in reader.connections}
        types = {connection.topic: connection.msgtype for connection in reader.connections}
    loop = ("/target_pose", "/leg_lengths", "/pzt_voltage", "/pzt_compensation", "/leg_length_feedback",
            "/setpoint_pose", "/estimated_wrench", "/estimated_pose", "/load_wrench", "/diagnostics",
            "/platform_markers", "/platform_description")
    assert all(counts.get(topic, 0) > 0 for topic in loop), counts
    assert counts["/target_pose"] == 3  # home and two targets, each published once
    assert types["/platform_markers"] == "visualization_msgs/msg/MarkerArray"
    assert f"recorded {sum(counts.values())} messages on {len(counts)} topics to {bag}" in result.stdout


def test_demo_without_compensation_misses_by_tens_of_nanometres(colcon_install, fk_model_file, tmp_path) -> None:
    result = _run_demo(colcon_install, fk_model_file, tmp_path, "--runs", "exact", "--no-compensation")
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    _assert_all_stopped(result.stdout, 2)
    assert len(_table(result.stdout)) == 2
    runs = _runs(tmp_path)
    _assert_exact(runs["exact"])
    errors = [segment["rms_position_m"] for segment in runs["uncompensated"]["segments"]]
    assert all(10e-9 < error < 200e-9 for error in errors), errors
    assert runs["uncompensated"]["peak_voltage_V"] == 0.0  # the stacks are left undriven
