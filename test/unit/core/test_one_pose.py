"""The one-pose fast paths against the batched reference, and against statics and geometry computed here.

``solve_inverse``, ``judge``, ``solve_forward`` and ``reach`` take one pose on Python floats; a batch
of two poses (the pose itself and another) goes the batched way, and so do the ``*_batch``
functions, whatever the size. Tolerances of agreement, and why:

- judge on the same solution: exactly equal (the same elementwise IEEE operations, the same SVD);
- IK lengths, unit vectors and Jacobian: ``8 ε`` relative to the largest entry (the only difference
  is the order of numpy's 3-term matrix products against the written-out sums: a few ulps);
- IK forces: ``8 κ ε`` relative, κ the statics Jacobian's condition number (a solve amplifies the
  ulps of its matrix by at most κ);
- FK and plant poses: ``1e-14`` (m, rad): both paths run the same iteration to round-off of the
  ~0.3 m lengths (1 ulp = 5.6e-17 m); ulp-level differences of the geometry move the result by at
  most κ (≤ 1e3 here) times that. Status, convergence flags, iteration counts and reasons are equal.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import Command, CommandPolicy, Refusal, judge, judge_batch
from fsp_ros.core.forward import (
    DEFAULT_TOLERANCE,
    MATRIX_TRAP_EXAMPLE,
    FkStatus,
    solve_forward,
    solve_forward_batch,
)
from fsp_ros.core.hysteresis import HysteresisShape
from fsp_ros.core.kinematics import condition_number, solve_inverse, solve_inverse_batch
from fsp_ros.core.plant import Plant, PlantMismatch, reach, reach_batch
from fsp_ros.core.platform import Platform

EPS = np.finfo(np.float64).eps
POSE_TOLERANCE = 1e-14  # m, rad
IK_FIELDS = ("lengths", "unit_vectors", "jacobian", "external_wrench", "commanded_lengths")
#: A pose inside the stroke, away from home.
POSE = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])
#: Leg lengths inside the stroke that no pose reaches (test_forward.py).
UNREACHABLE = np.array([0.20, 0.38, 0.20, 0.38, 0.20, 0.38])


def random_poses(platform: Platform, rng: np.random.Generator, count: int, span: float = 0.02,
                 angle: float = 0.09) -> np.ndarray:
    return platform.home_pose + rng.uniform(-1.0, 1.0, size=(count, 6)) * [span, span, span, angle, angle, angle]


def rotation(pose: np.ndarray) -> np.ndarray:
    return Rotation.from_euler("xyz", pose[3:]).as_matrix()


def pair(one: np.ndarray, other: np.ndarray) -> np.ndarray:
    return np.stack([one, other])


def independent_lengths(platform: Platform, pose: np.ndarray) -> np.ndarray:
    return np.linalg.norm(pose[:3] + platform.platform_hinges @ rotation(pose).T - platform.base_hinges, axis=1)


def independent_statics(platform: Platform, pose: np.ndarray, disturbance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The statics Jacobian and the external wrench of one pose, from scipy's rotation and np.cross."""
    matrix = rotation(pose)
    arms = platform.platform_hinges @ matrix.T
    legs = pose[:3] + arms - platform.base_hinges
    units = legs / np.linalg.norm(legs, axis=1)[:, None]
    weight = np.array([0.0, 0.0, -platform.weight])
    gravity = np.r_[weight, np.cross(matrix @ platform.com, weight)]
    return np.hstack([units, np.cross(arms, units)]), gravity + disturbance


# --- inverse kinematics ---------------------------------------------------------------------------


def assert_ik_agrees(one, reference, index: int = 0) -> None:
    kappa = float(condition_number(reference.jacobian[index]))
    for name in IK_FIELDS:
        expected = getattr(reference, name)[index]
        scale = np.abs(expected).max()
        np.testing.assert_allclose(getattr(one, name).reshape(expected.shape), expected, rtol=0, atol=8 * EPS * scale,
                                   err_msg=name)
    for name in ("forces", "compression", "voltages"):
        expected = getattr(reference, name)[index]
        np.testing.assert_allclose(getattr(one, name).reshape(6), expected, rtol=0,
                                   atol=8 * kappa * EPS * np.abs(expected).max(), err_msg=name)


def test_inverse_one_pose_agrees_with_the_batch_for_random_poses_and_loads(platform: Platform,
                                                                          rng: np.random.Generator) -> None:
    poses = random_poses(platform, rng, 300)
    loads = rng.normal(scale=[50, 50, 100, 5, 5, 5], size=(300, 6))
    for pose, other, load in zip(poses, poses[::-1], loads, strict=True):
        for compensate in (True, False):
            one = solve_inverse(platform, pose[:3], rotation(pose), load, compensate=compensate)
            assert one.forces.shape == (6,) and one.jacobian.shape == (6, 6) and one.unit_vectors.shape == (6, 3)
            batch = solve_inverse(platform, pair(pose[:3], other[:3]), pair(rotation(pose), rotation(other)),
                                  pair(load, load), compensate=compensate)
            assert_ik_agrees(one, batch)
        one_of_a_batch = solve_inverse(platform, pose[None, :3], rotation(pose)[None], load)
        assert one_of_a_batch.forces.shape == (1, 6) and one_of_a_batch.jacobian.shape == (1, 6, 6)
        assert_ik_agrees(one_of_a_batch, solve_inverse_batch(platform, pose[None, :3], rotation(pose)[None], load))


def test_inverse_one_pose_balances_the_wrench_and_matches_the_geometry(platform: Platform,
                                                                       rng: np.random.Generator) -> None:
    for pose in random_poses(platform, rng, 50):
        load = rng.normal(scale=[50, 50, 100, 5, 5, 5])
        one = solve_inverse(platform, pose[:3], rotation(pose), load)
        jacobian, wrench = independent_statics(platform, pose, load)
        np.testing.assert_allclose(one.lengths, independent_lengths(platform, pose), rtol=0, atol=1e-15)
        np.testing.assert_allclose(one.jacobian, jacobian, rtol=0, atol=1e-14)
        np.testing.assert_allclose(jacobian.T @ one.forces, -wrench, rtol=0, atol=1e-11 * np.abs(one.forces).max())
        np.testing.assert_allclose(one.commanded_lengths, one.lengths + one.forces / platform.stiffness, rtol=0, atol=1e-16)


def test_inverse_of_degenerate_poses_is_the_batch_s(platform: Platform) -> None:
    pose = POSE.copy()
    # leg 1's platform hinge on its base hinge (exactly, unrotated): a zero length, NaN units (numpy's
    # division, where floats would raise)
    zero_leg = platform.base_hinges[0] - platform.platform_hinges[0]
    cases = [(np.array([np.nan, 0.0, 0.28]), rotation(pose)), (zero_leg, np.eye(3)),
             (pose[:3], np.full((3, 3), np.inf))]
    for position, matrix in cases:
        with np.errstate(all="ignore"):
            one = solve_inverse(platform, position, matrix)
            reference = solve_inverse_batch(platform, position, matrix)
        for name in (*IK_FIELDS, "forces", "voltages"):
            np.testing.assert_array_equal(getattr(one, name), getattr(reference, name), err_msg=name)
    with np.errstate(all="ignore"):
        zero = solve_inverse(platform, zero_leg, np.eye(3))
    assert np.isnan(zero.unit_vectors[0]).all() and zero.lengths[0] == 0.0


# --- the judge ------------------------------------------------------------------------------------


def assert_same_verdict(one, reference) -> None:
    assert type(one) is type(reference), (one, reference)
    if isinstance(reference, Refusal):
        assert one == reference
        return
    assert one.condition == reference.condition and one.clamped == reference.clamped
    for name in ("lengths", "geometric_lengths", "forces", "compression", "voltages"):
        np.testing.assert_array_equal(getattr(one, name), getattr(reference, name), err_msg=name)


POLICIES = [CommandPolicy(compensate=c, saturation_policy=s) for c in (True, False) for s in ("reject", "clamp")]


def judged_both_ways(platform: Platform, pose: np.ndarray, load, policy: CommandPolicy, correction=None):
    with np.errstate(all="ignore"):
        solution = solve_inverse(platform, pose[:3], rotation(pose), load, compensate=policy.compensate)
        (one,) = judge(platform, solution, policy, correction)
        (reference,) = judge_batch(platform, solution, policy, correction)
    return one, reference


def test_judge_one_pose_gives_the_batch_s_verdict_exactly(platform: Platform, rng: np.random.Generator) -> None:
    categories = set()
    poses = random_poses(platform, rng, 200, span=0.03, angle=0.15)
    poses[::5, 2] += 0.1  # every fifth beyond the stroke
    for index, pose in enumerate(poses):
        # loads from nothing to beyond what the stacks can carry: commands, saturations and refusals
        load = rng.normal(scale=[30, 30, 60, 3, 3, 3]) * (1.0 if index % 2 else 25.0)
        correction = rng.normal(scale=2e-8, size=6) if index % 3 else None
        for policy in POLICIES:
            one, reference = judged_both_ways(platform, pose, load, policy, correction)
            assert_same_verdict(one, reference)
            categories.add(reference.category if isinstance(reference, Refusal) else
                           "clamped" if reference.clamped else "command")
    assert {"command", "clamped", "saturation", "stroke"} <= categories, categories


def test_judge_refusals_agree_with_their_reasons(platform: Platform) -> None:
    twisted = POSE + [0, 0, 0, 0, 0, 1.4]  # a large twist about z: the statics Jacobian is ill conditioned
    kappa = float(condition_number(solve_inverse(platform, twisted[:3], rotation(twisted)).jacobian))
    strict = [CommandPolicy(compensate=c, max_condition=0.5 * kappa) for c in (True, False)]
    cases = {
        "singular": (twisted, None, None),
        "load": (POSE, np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]), None),  # NaN forces
        "load, PZT share beyond the stroke": (POSE, np.array([0.0, 0.0, -1e13, 0.0, 0.0, 0.0]), None),
        "stroke": (POSE + [0, 0, 0.2, 0, 0, 0], None, None),
        "a NaN correction": (POSE, None, np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])),  # a NaN share: "load"
        "saturation": (POSE, np.array([0.0, 0.0, -2000.0, 0.0, 0.0, 0.0]), None),
    }
    seen = {}
    for name, (pose, load, correction) in cases.items():
        for policy in (strict if name == "singular" else POLICIES):
            one, reference = judged_both_ways(platform, pose, load, policy, correction)
            assert_same_verdict(one, reference)
            seen.setdefault(name, set()).add(getattr(reference, "category", "command"))
    assert seen["singular"] == {"singular"} and seen["load"] == {"load"}
    assert seen["load, PZT share beyond the stroke"] >= {"load"}
    assert seen["stroke"] == {"stroke"}
    assert seen["a NaN correction"] == {"load", "command"}  # uncompensated commands ignore the correction
    assert {"saturation", "command"} <= seen["saturation"] | {"command"}
    (nan_leg,) = judge(platform, solve_inverse(platform, POSE[:3], rotation(POSE)), CommandPolicy(),
                       np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    assert isinstance(nan_leg, Refusal) and nan_leg.leg == 1  # the NaN leg is named, as the batch names it


def test_judge_one_pose_command_is_length_plus_compression(platform: Platform, rng: np.random.Generator) -> None:
    correction = rng.normal(scale=1e-8, size=6)
    solution = solve_inverse(platform, POSE[:3], rotation(POSE))
    (command,) = judge(platform, solution, CommandPolicy(), correction)
    assert isinstance(command, Command)
    np.testing.assert_allclose(command.lengths, independent_lengths(platform, POSE) + solution.forces / platform.stiffness
                               + correction, rtol=0, atol=1e-15)
    np.testing.assert_allclose(command.voltages, command.compression / (platform.layers * platform.d33), rtol=1e-15)


# --- forward kinematics ---------------------------------------------------------------------------


def assert_fk_agrees(one, reference, index: int = 0) -> None:
    assert len(one) == 1
    assert int(one.status[0]) == int(reference.status[index])
    assert bool(one.converged[0]) == bool(reference.converged[index])
    assert int(one.iterations[0]) == int(reference.iterations[index])
    assert one.reason(0) == reference.reason(index) or not one.converged[0]
    np.testing.assert_allclose(one.poses[0], reference.poses[index], rtol=0, atol=POSE_TOLERANCE)
    if np.isfinite(reference.residual[index]):
        assert abs(one.residual[0] - reference.residual[index]) <= 1e-15
    else:
        assert one.residual[0] == reference.residual[index]


@pytest.mark.parametrize("method", ["newton", "hybrid"])
def test_forward_one_pose_agrees_with_the_batch_from_near_and_far_starts(
        platform: Platform, rng: np.random.Generator, method: str) -> None:
    poses = random_poses(platform, rng, 150)
    others = random_poses(platform, rng, 150)
    for pose, other in zip(poses, others, strict=True):
        lengths = independent_lengths(platform, pose)
        other_lengths = independent_lengths(platform, other)
        for start in (pose + rng.normal(scale=1e-6, size=6), pose + rng.normal(scale=1e-3, size=6), None):
            one = solve_forward(platform, lengths, method=method, initial=start)
            starts = None if start is None else pair(start, other)
            assert_fk_agrees(one, solve_forward(platform, pair(lengths, other_lengths), method=method, initial=starts))
            assert one.converged[0]
            # independent: the lengths of the pose found are the lengths asked for
            np.testing.assert_allclose(independent_lengths(platform, one.poses[0]), lengths, rtol=0, atol=1e-15)
            np.testing.assert_allclose(one.poses[0], pose, rtol=0, atol=1e-11)


def test_forward_one_pose_with_a_network_guess_agrees_with_the_batch(platform: Platform, fk_model_file,
                                                                     rng: np.random.Generator) -> None:
    from fsp_ros.learning.network import FkNetwork

    network = FkNetwork.load(fk_model_file, platform)
    for pose in random_poses(platform, rng, 40, span=0.015, angle=0.06):
        lengths = independent_lengths(platform, pose)
        one = solve_forward(platform, lengths, network=network)
        assert one.converged[0]
        assert_fk_agrees(one, solve_forward_batch(platform, lengths[None], network=network))


def test_forward_one_pose_flags_and_failures_are_the_batch_s(platform: Platform) -> None:
    inside = independent_lengths(platform, POSE)
    nan_leg = inside.copy()
    nan_leg[2] = np.nan
    negative = inside.copy()
    negative[4] = -0.3
    outside = inside + [0, 0, 0.5, 0, 0, 0]
    cases = [
        (nan_leg, "hybrid", None, 30, FkStatus.INVALID_INPUT),
        (negative, "newton", None, 30, FkStatus.INVALID_INPUT),
        (inside, "newton", np.full(6, np.nan), 30, FkStatus.INVALID_INPUT),
        (outside, "hybrid", POSE, 30, FkStatus.OUTSIDE_STROKE),
        (UNREACHABLE, "newton", None, 30, FkStatus.MAX_ITERATIONS),
        (UNREACHABLE, "hybrid", None, 30, FkStatus.MAX_ITERATIONS),
        (independent_lengths(platform, MATRIX_TRAP_EXAMPLE), "newton", None, 30, FkStatus.MATRIX_TRAP),
        (inside, "newton", POSE + 1e-4, 1, FkStatus.MAX_ITERATIONS),  # a budget of one step is not enough
        (inside, "newton", POSE, 0, FkStatus.CONVERGED),  # converged at the start: no step, one polish
    ]
    for lengths, method, start, budget, status in cases:
        one = solve_forward(platform, lengths, method=method, initial=start, max_iterations=budget)
        reference = solve_forward_batch(platform, pair(lengths, inside), method=method,
                                        initial=None if start is None else pair(start, POSE), max_iterations=budget)
        assert FkStatus(int(one.status[0])) is status, (status, one.reason(0))
        assert_fk_agrees(one, reference)
        assert one.reason(0) == reference.reason(0)
        assert np.all(np.isfinite(one.poses))


# --- the plant ------------------------------------------------------------------------------------


def assert_reach_agrees(one, reference, index: int = 0) -> None:
    assert one.reasons[0] == reference.reasons[index]
    assert bool(one.converged[0]) == bool(reference.converged[index])
    np.testing.assert_allclose(one.poses[0], reference.poses[index], rtol=0, atol=POSE_TOLERANCE)
    for name in ("lengths", "compression"):
        np.testing.assert_allclose(getattr(one, name)[0], getattr(reference, name)[index], rtol=0, atol=1e-15)
    scale = np.abs(reference.forces[index]).max()
    np.testing.assert_allclose(one.forces[0], reference.forces[index], rtol=0, atol=1e-12 * scale)


def test_reach_one_pose_agrees_with_the_batch_and_balances_the_load(platform: Platform,
                                                                   rng: np.random.Generator) -> None:
    poses = random_poses(platform, rng, 150)
    for index, pose in enumerate(poses):
        command = solve_inverse(platform, pose[:3], rotation(pose)).commanded_lengths
        load = rng.normal(scale=[30, 30, 60, 3, 3, 3])
        stiffness = platform.stiffness * rng.uniform(0.9, 1.1, size=6) if index % 2 else None
        start = pose + rng.normal(scale=1e-6, size=6)
        for exact, tolerance in ((True, DEFAULT_TOLERANCE), (False, 1e-13)):
            one = reach(platform, command, load, initial=start, stiffness=stiffness, exact=exact, tolerance=tolerance)
            reference = reach_batch(platform, pair(command, command), load, initial=pair(start, pose),
                                    stiffness=stiffness, exact=exact, tolerance=tolerance)
            assert_reach_agrees(one, reference)
            assert one.converged[0]
        # independent: the legs at the reached pose are the commands less their compression, and carry the load
        reached = one.poses[0]
        jacobian, wrench = independent_statics(platform, reached, load)
        forces = np.linalg.solve(jacobian.T, -wrench)
        k = platform.stiffness if stiffness is None else stiffness
        np.testing.assert_allclose(independent_lengths(platform, reached) + forces / k, command, rtol=0, atol=1e-15)


def test_reach_one_pose_failures_are_the_batch_s(platform: Platform) -> None:
    command = solve_inverse(platform, POSE[:3], rotation(POSE)).commanded_lengths
    nan_command = command.copy()
    nan_command[1] = np.nan
    zero_leg = np.r_[platform.base_hinges[0] - platform.platform_hinges[0], 0.0, 0.0, 0.0]  # leg 1 exactly 0 m
    cases = [
        (nan_command, POSE, None),  # no equilibrium: "singular pose"
        (command + 0.3, POSE, None),  # beyond the stroke
        (command, np.full(6, np.nan), None),  # a start the floats do not take
        (command, zero_leg, None),
        (command, POSE, np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0])),  # a NaN load
    ]
    for lengths, start, load in cases:
        with np.errstate(all="ignore"):
            one = reach(platform, lengths, load, initial=start)
            reference = reach_batch(platform, pair(lengths, command), load, initial=pair(start, POSE))
        assert one.reasons[0] == reference.reasons[0] and not one.converged[0]
        np.testing.assert_allclose(one.poses[0], reference.poses[0], rtol=0, atol=POSE_TOLERANCE)


def test_plant_settle_matches_the_batch_along_a_move(platform: Platform) -> None:
    """The load simulator's sequence: command, settle (warm start from the last equilibrium), measure."""
    mismatch = PlantMismatch(stiffness_scale=(0.92, 1.05, 0.95, 1.08, 0.94, 1.03), mass_offset=10.0,
                             com_offset=(0.004, 0.003, 0.0), hysteresis=HysteresisShape(0.12, 10, 0.25),
                             actuator_time_constant=1e-3)
    plant = Plant(platform, mismatch)
    load = np.array([5.0, -3.0, -40.0, 0.2, 0.1, 0.0])
    previous = None
    for step in range(60):
        pose = POSE + [2e-6 * np.sin(step / 10), 2e-6 * np.cos(step / 10), 0, 0, 0, 1e-5 * step]
        solution = solve_inverse(platform, pose[:3], rotation(pose))
        plant.command(solution.commanded_lengths, solution.voltages, step * 1e-3)
        state = plant.settle(load)
        assert state.converged[0], state.reasons
        free = plant.free_lengths()
        start = pose if previous is None else previous
        reference = reach_batch(plant.true_platform, pair(free, free), load, initial=pair(start, start),
                                stiffness=plant.stiffness)
        np.testing.assert_allclose(state.poses[0], reference.poses[0], rtol=0, atol=POSE_TOLERANCE)
        previous = state.poses[0]
