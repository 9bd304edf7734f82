"""``python -m fsp_ros demo`` stopped by SIGTERM as by Ctrl-C (its nodes stopped, the bag finished),
and run on the ``ROS_DOMAIN_ID`` the user set."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from ros_harness import REPOSITORY, isolated_domain

from fsp_ros.tools.processes import find_install_prefix


def child_domain(pid: int) -> str | None:
    """ROS_DOMAIN_ID in the environment of process ``pid`` (None once it has gone)."""
    try:
        environment = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except (FileNotFoundError, ProcessLookupError):
        return None
    values = [item.split(b"=", 1)[1].decode() for item in environment if item.startswith(b"ROS_DOMAIN_ID=")]
    return values[0] if values else ""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_a_signal_stops_the_demo_s_nodes_and_finishes_the_bag(tmp_path, fk_model_file, signum: int) -> None:
    bag = tmp_path / "run.mcap"
    with isolated_domain() as domain:  # sets ROS_DOMAIN_ID in this environment: the demo must use it
        demo = subprocess.Popen(
            [sys.executable, "-m", "fsp_ros", "demo", "--install", str(find_install_prefix()), "--runs", "exact",
             "--fk-model", str(fk_model_file), "--out", str(tmp_path / "out"), "--record", str(bag)],
            cwd=REPOSITORY, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "PYTHONPATH": str(REPOSITORY)},
        )
        lines: list[str] = []
        pids: list[int] = []
        try:
            assert demo.stdout is not None
            while not any(line.startswith("started ") for line in lines):
                line = demo.stdout.readline()
                assert line, "".join(lines)
                lines.append(line)
            pids += [int(pid) for pid in re.findall(r"\(pid (\d+)\)", lines[-1])]
            assert len(pids) == 5  # the demo's five node processes
            assert {child_domain(pid) for pid in pids} == {str(domain)}
            assert f"ROS_DOMAIN_ID {domain}\n" in lines
            deadline = time.monotonic() + 60.0
            while bag.stat().st_size == 0 and time.monotonic() < deadline:
                time.sleep(0.1)  # wait until the recorder wrote something, so a finished bag holds messages
            demo.send_signal(signum)
            rest, _ = demo.communicate(timeout=120)
        finally:
            if demo.poll() is None:
                demo.kill()
                demo.wait()
            for pid in pids:  # the demo's nodes, should they have outlived it (this test started them)
                if child_domain(pid) is not None:
                    os.kill(pid, signal.SIGKILL)
    output = "".join(lines) + rest
    assert demo.returncode == 130, output  # interrupted, as Ctrl-C in a shell
    assert "Traceback" not in output, output
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    with bag.open("rb") as stream:  # finished: a summary with the statistics, written by finish()
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None and summary.statistics.message_count > 0
    with bag.open("rb") as stream:
        assert sum(1 for _ in make_reader(stream).iter_messages()) == summary.statistics.message_count
    assert "recorded " in output


def test_a_ros_domain_id_that_is_no_domain_is_one_line_and_exit_2(tmp_path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "fsp_ros", "demo", "--install", str(find_install_prefix()), "--runs", "exact",
         "--out", str(tmp_path / "out")],
        cwd=REPOSITORY, capture_output=True, text=True, timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPOSITORY), "ROS_DOMAIN_ID": "300"},
    )
    assert result.returncode == 2 and "ROS_DOMAIN_ID must be an integer from 0 to 232" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
