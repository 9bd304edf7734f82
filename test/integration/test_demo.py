"""``python -m fsp_ros demo``: runs the five installed nodes, prints the table, plots, cleans up."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest
from ros_harness import REPO, colcon_install
from rosbags.rosbag2 import Reader


def _run_demo(install, model, out, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fsp_ros", "demo", "--install", str(install), "--fk-model", str(model),
         "--out", str(out), *extra],
        cwd=REPO, capture_output=True, text=True, timeout=240,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def _started_pids(output: str) -> list[int]:
    return [int(pid) for pid in re.findall(r"\(pid (\d+)\)", output)]


def _assert_all_stopped(output: str) -> None:
    pids = _started_pids(output)
    assert len(pids) == 5
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert ("stopped load_simulator (exit 0), ik_node (exit 0), fk_node (exit 0), saturation_monitor (exit 0), "
            "platform_visualizer (exit 0)") in output


def test_demo_with_compensation_reaches_the_targets(colcon_install, fk_model_file, tmp_path) -> None:
    bag = tmp_path / "run.mcap"
    result = _run_demo(colcon_install, fk_model_file, tmp_path, "--record", str(bag))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out = result.stdout
    assert "leg   command L (mm)    δ (nm)   voltage (V)   force (N)   monitor" in out
    assert out.count("FK estimate vs target") == 7
    _assert_all_stopped(out)
    png = tmp_path / "closed_loop.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    summary = json.loads((tmp_path / "closed_loop_summary.json").read_text())
    settled = summary["settled"]
    assert {entry["phase"] for entry in settled} == {"nominal", "step"}
    assert all(entry["position_error_m"] < 1e-9 for entry in settled), settled
    assert summary["nominal"]["estimates"] > 50 and summary["step"]["estimates"] > 50
    homes = [entry for entry in settled if entry["label"] == "home"]
    before, after = homes[0], homes[-1]
    assert before["disturbance_z"] == pytest.approx(0.0) and after["disturbance_z"] == pytest.approx(-200.0)
    # 200 N more on six legs inclined at cos α = 0.94: about 35.5 N more each
    assert after["mean_force"] - before["mean_force"] == pytest.approx(200 / 6 / 0.94, rel=0.01)
    assert (tmp_path / "logs" / "fk_node.log").is_file()
    with Reader(bag) as reader:  # another library than the one that wrote it
        counts = {connection.topic: connection.msgcount for connection in reader.connections}
        types = {connection.topic: connection.msgtype for connection in reader.connections}
    loop = ("/target_pose", "/leg_lengths", "/pzt_voltage", "/pzt_compensation", "/leg_length_feedback",
            "/estimated_pose", "/load_wrench", "/diagnostics", "/platform_markers", "/platform_description")
    assert all(counts.get(topic, 0) > 0 for topic in loop), counts
    assert types["/platform_markers"] == "visualization_msgs/msg/MarkerArray"
    assert f"recorded {sum(counts.values())} messages on {len(counts)} topics to {bag}" in out


def test_demo_without_compensation_misses_by_tens_of_nanometres(colcon_install, fk_model_file, tmp_path) -> None:
    result = _run_demo(colcon_install, fk_model_file, tmp_path, "--no-compensation")
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    _assert_all_stopped(result.stdout)
    summary = json.loads((tmp_path / "closed_loop_no_compensation_summary.json").read_text())
    errors = [entry["position_error_m"] for entry in summary["settled"]]
    assert all(10e-9 < error < 200e-9 for error in errors), errors
    assert (tmp_path / "closed_loop_no_compensation.png").is_file()
