"""``python -m fsp_ros bench --quick``: the smoke run of every benchmark, checked for completeness.

Runs the command once as CI would (a subprocess, the install of ``make build`` for the ROS
pipeline) and checks the JSON it writes: every benchmark module present, every row filled, and the
rows and columns the benchmark table promises (IK against its baseline, FK solvers against scipy,
LM against BP training, the one-pose fast paths against the batched reference, ik_node's target ->
first command in and across processes against an echo peer, the targets it received in a stream
and a rate sweep, the controller's loop and move in each layout quiet and the split layout beside
busy processes). Timings are not asserted; they are whatever this machine gives.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest
from ros_harness import INSTALL, REPOSITORY, isolated_domain

from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.realtime import process_limits
from fsp_ros.nodes import CONTROL_LOOP, status_keys
from fsp_ros.tools.cli.bench import available

#: Generous cap: the quick run is meant to take under a minute; this only stops a hang.
HARD_TIMEOUT = 600.0


@pytest.fixture(scope="module")
def quick_bench(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, str]:
    output = tmp_path_factory.mktemp("bench") / "bench.json"
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        [str(INSTALL / "fsp_ros"), *filter(None, env.get("AMENT_PREFIX_PATH", "").split(os.pathsep))]
    )
    env["ROS_HOME"] = str(output.parent / "ros_home")
    with isolated_domain() as domain:
        env["ROS_DOMAIN_ID"] = str(domain)
        result = subprocess.run(
            [sys.executable, "-m", "fsp_ros", "bench", "--quick", "--json", str(output)],
            cwd=REPOSITORY, env=env, capture_output=True, text=True, timeout=HARD_TIMEOUT,
        )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return json.loads(output.read_text()), result.stdout


def filled(value: object) -> bool:
    if value is None or (isinstance(value, str) and not value.strip()):
        return False
    return not (isinstance(value, float) and not math.isfinite(value))


def rows_of(report: dict, name: str) -> list[dict]:
    return report["benchmarks"][name]["rows"]


def matching(rows: list[dict], column: str, text: str) -> list[dict]:
    return [row for row in rows if text.lower() in str(row.get(column, "")).lower()]


def test_every_benchmark_ran_and_printed(quick_bench: tuple[dict, str]) -> None:
    report, stdout = quick_bench
    assert report["quick"] is True
    assert {"ik", "fk", "training", "ros_pipeline"} <= set(available())
    assert sorted(report["benchmarks"]) == available()
    for name, table in report["benchmarks"].items():
        assert table["title"] and table["rows"], name
        assert f"== {table['title']} ==" in stdout


def test_every_row_is_filled(quick_bench: tuple[dict, str]) -> None:
    report, _ = quick_bench
    for name, table in report["benchmarks"].items():
        for row in table["rows"]:
            assert row, name
            empty = [column for column, value in row.items() if not filled(value)]
            assert not empty, f"{name}: {row} has empty or non-finite {empty}"


def test_ik_compares_against_the_baseline(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "ik")
    assert matching(rows, "method", "solve_inverse") and matching(rows, "method", "baseline")
    for row in rows:
        for column in ("batched poses/s", "single pose median (us)", "speed-up vs baseline (batched)"):
            assert filled(row.get(column)), (row, column)


def test_fk_compares_every_solver_with_scipy(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "fk")
    for workspace in ("nominal", "out_of_range"):
        solvers = [row for row in rows if row.get("set") == workspace]
        for method in ("hybrid", "scipy", "newton from home", "LM network"):
            (row,) = matching(solvers, "method", method)
            for column in ("converged %", "max pos err (m)", "max ori err (rad)", "batched solves/s", "throughput / peer"):
                assert filled(row.get(column)), (workspace, method, column)


def test_training_reports_time_to_the_paper_mse_and_final_mse(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "training")
    assert "normalised" in quick_bench[0]["benchmarks"]["training"]["title"]
    for method in ("LM", "BP"):
        (row,) = [row for row in rows if str(row["method"]).startswith(method)]
        for column in ("time to paper MSE (s)", "final validation MSE", "final test MSE", "wall time (s)"):
            assert filled(row.get(column)), (method, column)


def test_ros_pipeline_has_controller_latencies_in_and_across_processes_against_the_echo_peer(
    quick_bench: tuple[dict, str],
) -> None:
    rows = rows_of(quick_bench[0], "ros_pipeline")
    for peer_case, ik_case in (("echo node, one process (peer)", "ik_node, one process"),
                               ("echo node process (peer): target", "ik_node process: target")):
        (peer,) = [row for row in rows if str(row["case"]).startswith(peer_case)]
        (ik,) = [row for row in matching(rows, "case", "first command of its move") if row["case"].startswith(ik_case)]
        for row in (peer, ik):
            answered, sent = (int(part) for part in str(row["answered"]).split("/"))
            assert 0 < answered <= sent, row
            assert row["p50 (ms)"] > 0 and row["p50 (ms)"] <= row["p99 (ms)"] <= row["max (ms)"], row
        assert math.isclose(ik["p50 / peer"], ik["p50 (ms)"] / peer["p50 (ms)"], rel_tol=1e-9), ik


def test_ros_pipeline_counts_the_targets_ik_node_received_in_a_stream_and_a_sweep(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "ros_pipeline")
    (stream,) = matching(rows, "case", "1 kHz stream: ik_node process")
    assert stream["sent"] > 0 and 0 <= stream["received"] <= stream["sent"], stream
    assert stream["drops"] == stream["sent"] - stream["received"], stream
    for column in (status_keys.MOVES_STARTED, status_keys.COMMANDS_PUBLISHED, status_keys.TICKS_MISSED_TOTAL,
                   status_keys.TICK_INTERVAL_P99):
        assert filled(stream.get(column)), (stream, column)
    (sweep,) = matching(rows, "case", "rate sweep")
    tried = {float(rate.split(" Hz")[0]): int(drops) for rate, drops in
             (item.split(": ") for item in str(sweep["drops per rate tried"]).split(", "))}
    assert tried[1000.0] == stream["drops"], (sweep, stream)
    clean = [rate for rate, drops in tried.items() if drops == 0]
    assert sweep["highest sustained rate (Hz)"] == (max(clean) if clean else 0.0), sweep
    # the sweep goes on while no target is lost and stops at the first rate that loses one
    assert all(drops == 0 for drops in list(tried.values())[:-1]), sweep


def test_controller_runs_each_layout_quiet_and_the_split_one_beside_busy_processes(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "controller")
    bare = matching(rows, "case", "bare rclpy node")
    assert len(bare) == 4 and len(matching(bare, "case", "2 busy CPU processes")) == 2, rows
    for row in bare:
        assert math.isclose(row["ticks missed %"], row["ticks missed"] / (row["ticks"] + row["ticks missed"]) * 100.0)
    limits_here = process_limits()
    allowed = limits_here.sys_nice or limits_here.rtprio >= 50
    realtime_peers = matching(bare, "case", "own process with ik_node's real-time settings")
    assert len(realtime_peers) == 2, rows
    for row in realtime_peers:  # the peer got what ik_node gets: the shipped priority 50 (and CPU 1 where there is one)
        assert row["scheduling"].startswith("SCHED_FIFO priority 50" if allowed else "normal scheduling"), row
    cpus = os.cpu_count()
    for row in [*bare, *matching(rows, "case", "split")]:  # the host's steal, per CPU, as a share of time
        shares = row["host steal % per CPU"].split(", ")
        assert [share.rsplit(" ", 1)[0] for share in shares] == [f"CPU {cpu}" for cpu in range(cpus)], row
        assert all(0.0 <= float(share.rsplit(" ", 1)[1]) <= 100.0 for share in shares), row
    limits = MotionLimits()
    # the move's shortest duration the limits allow: 10 mm at the linear limits, 3 degrees at the angular one
    shortest = max(0.010 / limits.max_linear_velocity + limits.max_linear_velocity / limits.max_linear_acceleration,
                   math.radians(3.0) / limits.max_angular_velocity)
    processes = {
        "4 processes + the visualizer's": {*CONTROL_LOOP, "platform_visualizer"},
        "1 control_suite process": {"control_suite"},
        "split: ik_node + control_suite": {"ik_node", "control_suite"},
    }
    for layout, names in processes.items():
        loads = ("quiet", "2 busy CPU processes") if layout.startswith("split") else ("quiet",)
        for load in loads:
            (row,) = matching(rows, "case", f"{layout}, {load}")
            assert 0.0 <= row["ticks missed % (moving)"] <= 100.0, row
            assert 0.0 < row["interval p50 (ms)"] <= row["interval p99 (ms)"], row
            assert row["planned (s)"] >= shortest * 0.99 and row["move (s)"] >= shortest * 0.99, row
            # the move arrived: nothing halted it
            assert str(row["ik_node after the move"]).startswith("motion_state holding, halts 0, "), row
            assert math.isclose(row["move / planned"], row["move (s)"] / row["planned (s)"], rel_tol=1e-9), row
            per_process = {}
            for item in str(row["CPU % per process, rest | moving"]).split(", "):
                name, rest, _, moving = item.rsplit(" ", 3)
                per_process[name] = (float(rest), float(moving))
            assert set(per_process) == names, row
            for column, index in (("CPU % at rest", 0), ("CPU % moving", 1)):
                total = sum(values[index] for values in per_process.values())
                assert abs(total - row[column]) <= 0.5 * len(names) + 1e-9, (row, column)
                assert row[column] > 0.0, row
            assert row["ik_node scheduling"].startswith(
                "SCHED_FIFO priority 50" if allowed else "normal scheduling"), row


def test_interpreter_lock_times_each_helper_case_quiet_and_loaded(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "interpreter_lock")
    limits = process_limits()
    allowed = limits.sys_nice or limits.rtprio >= 50
    pinned = "helper one priority below, on the control thread's CPU"
    for helper in ("no helper (peer)", "helper at normal scheduling", "helper one priority below", pinned):
        for load in ("quiet", "2 busy CPU processes"):
            (row,) = [row for row in rows if row["case"] == f"{helper}, {load}"]
            assert row["periods"] > 0, row
            assert 0.0 <= row["late p50 (ms)"] <= row["late p99 (ms)"] <= row["late max (ms)"], row
            # each period does 6 slices of 40 us of Python: at least that long
            assert 0.24 <= row["work p50 (ms)"] <= row["work p99 (ms)"], row
            assert str(row["control thread"]).startswith("SCHED_FIFO 50" if allowed else "normal scheduling"), row
            cpu = max(os.sched_getaffinity(0))
            assert f"SCHED_FIFO 50 on CPU {cpu}" in str(row["control thread"]) or not allowed, row
            if helper.endswith("below") and allowed:
                assert str(row["control thread"]).endswith("helper SCHED_FIFO 49"), row
            if helper == pinned and allowed:
                assert str(row["control thread"]).endswith(f"helper SCHED_FIFO 49 on CPU {cpu}"), row
            assert (row["helper burst p50 (ms)"] == "no helper") == (helper == "no helper (peer)"), row


def test_stream_follows_the_circle_in_the_core_and_in_ik_node_behind_the_limits_bound(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "stream")
    (core,) = matching(rows, "case", "core controller alone (peer)")
    (node,) = matching(rows, "case", "ik_node, shipped layout and parameters, quiet")
    speed, lead = 2.0 * math.pi * 0.5 * 0.0005, 0.005  # the 0.5 mm, 0.5 Hz circle; ik_node's shortest lead
    bound = speed * (0.010 + lead) + speed**2 / (2.0 * MotionLimits().max_linear_acceleration)
    for row in (core, node):
        assert row["bound (um)"] == pytest.approx(bound * 1e6, rel=1e-9), row
        assert row["lag / bound"] == pytest.approx(row["mean lag (um)"] / row["bound (um)"], rel=1e-9), row
        # no follower that stops on each target can be closer (a few per cent for the sampled ends)
        assert row["lag / bound"] > 0.9, row
    assert core["lag / bound"] < 1.05 and core["targets coalesced"] == 0, core  # the core is deterministic
    assert node["targets coalesced"] >= 0 and float(str(node["planning p50 | max (ms)"]).split("|")[0]) > 0.0, node


def test_one_pose_times_each_fast_path_beside_its_batched_reference(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "one_pose")
    for case in ("solve_inverse (", "judge (", "solve_inverse + judge", "solve_forward", "Plant.settle, every mismatch off",
                 "Plant.settle, config/realistic_plant.yaml"):
        assert len([row for row in rows if str(row["case"]).startswith(case)]) == 1, (case, rows)
    for row in rows:
        fast, reference = row["fast path median (us)"], row["batched reference median (us)"]
        assert fast > 0.0 and reference > 0.0, row
        assert math.isclose(row["reference / fast"], reference / fast, rel_tol=1e-9), row
        # the two paths agree to round-off (inf where FK's status or iteration count differed)
        assert 0.0 <= row["max difference"] <= 1e-13, row
