"""ik_node and ``python -m fsp_ros ik`` judge a shared set of poses alike: same verdict, same reason.

Both call the one judge (:func:`fsp_ros.core.command.judge`); this checks the wiring on each side:
the node's parameters and the CLI's reading of the same parameters file give the same policy.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from ros_harness import REPOSITORY, harness, target_message
from test_nodes_ik import IkRig

from fsp_ros.core.command import REFUSALS

HOME = [0.0, 0.0, 0.270, 0.0, 0.0, 0.0]
#: refusal category ("" where a command is sent) -> (pose [x y z roll pitch yaw], force [Fx Fy Fz] N)
CASES = {
    "": ([0.004, -0.003, 0.272, 0.01, -0.02, 0.03], [0.0, 0.0, -100.0]),
    "singular": ([0.0, 0.0, 0.300, 0.0, 0.0, 1.5664], [0.0, 0.0, 0.0]),
    "stroke": ([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    "load": (HOME, [1.7e308, 1.7e308, -1.7e308]),  # leg forces overflow
    "absurd load": (HOME, [0.0, 0.0, -1e308]),  # finite forces, compression longer than the stroke
    "saturation": (HOME, [0.0, 0.0, -2000.0]),
}


def cli_verdict(pose: list[float], force: list[float], policy: str) -> tuple[str, str, dict | None]:
    """(outcome or refusal category, reason, JSON report) of the CLI for one case."""
    result = subprocess.run(
        [sys.executable, "-m", "fsp_ros", "ik", "--pose", *map(str, pose), "--load-force", *map(str, force),
         "--saturation-policy", policy, "--json"],
        cwd=REPOSITORY, capture_output=True, text=True, timeout=60,
    )
    if result.returncode == 2:
        reason = result.stderr.strip().removeprefix("error: ")
        return "refused", reason, None
    report = json.loads(result.stdout)
    return report["outcome"], report["reason"], report


@pytest.mark.parametrize("policy", ["reject", "clamp"])
def test_node_and_cli_agree_on_every_case(policy: str) -> None:
    with harness() as rig:
        ik = IkRig(rig, saturation_policy=policy, feedback_correction="off")
        for index, (name, (pose, force)) in enumerate(CASES.items()):
            outcome, reason, report = cli_verdict(pose, force, policy)
            ik.set_wrench(np.r_[force, 0.0, 0.0, 0.0])
            before, published, moves = Counter(ik.node.rejections), len(ik.lengths), ik.node.controller.moves
            ik.send(target_message(np.array(pose), 100.0 + index))
            assert rig.spin_until(lambda b=before, m=moves: ik.node.rejections != b or ik.node.controller.moves > m), name
            refused_as = [c for c in REFUSALS if ik.node.rejections[c] > before[c]]
            if outcome == "refused":
                assert ik.node.controller.moves == moves, f"{name}: ik_node moved to a pose the CLI refused"
                assert refused_as == [name.removeprefix("absurd ")], (name, refused_as)
                assert ik.node.last_rejection.endswith(reason), (name, ik.node.last_rejection, reason)
            else:
                assert report is not None and not refused_as, name
                clamped = policy == "clamp" and name == "saturation"
                assert name == "" or clamped, f"{name}: the CLI sent what it should have refused"
                expected = [leg["commanded_length"] for leg in report["legs"]]
                # the move ends on the CLI's command
                assert rig.spin_until(lambda e=expected: len(ik.lengths) > published and np.allclose(
                    ik.lengths[-1].position, e, rtol=0, atol=1e-15) and len(ik.voltages) == len(ik.lengths)), name
                message = ik.lengths[-1]
                np.testing.assert_allclose(message.position, expected, rtol=0, atol=1e-15)
                np.testing.assert_allclose(ik.voltages[-1].data, [leg["voltage"] for leg in report["legs"]], atol=1e-9)
                assert outcome == ("clamped" if clamped else "command"), name
                assert (reason == "") == (outcome == "command"), name
