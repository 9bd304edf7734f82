"""``python -m fsp_ros bench --quick``: the smoke run of every benchmark, checked for completeness.

Runs the command once as CI would (a subprocess, the install of ``make build`` for the ROS
pipeline) and checks the JSON it writes: every benchmark module present, every row filled, and the
rows and columns the benchmark table promises (IK against its baseline, FK solvers against scipy,
LM against BP training, in-process and cross-process ROS latency and rates). Timings are not
asserted; they are whatever this machine gives.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest
from ros_helpers import INSTALL, REPOSITORY, isolated_domain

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


def test_ros_pipeline_has_latencies_in_and_across_processes_and_a_rate(quick_bench: tuple[dict, str]) -> None:
    rows = rows_of(quick_bench[0], "ros_pipeline")
    in_process = matching(rows, "case", "one process")
    across = [row for row in rows if "process" in str(row["case"]) and row not in in_process]
    assert in_process and across
    for row in in_process + across:
        if "p50 (ms)" in row:
            assert filled(row["p50 (ms)"]) and filled(row["p99 (ms)"]), row
    assert any("p50 (ms)" in row for row in across), "no cross-process latency"
    rated = [row for row in rows if any("sustained" in column.lower() or "highest" in column.lower() for column in row)]
    assert rated, "no highest sustained rate in the ROS pipeline table (only a fixed 1 kHz stream)"
