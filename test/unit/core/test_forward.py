"""Newton and hybrid forward kinematics (no network): IK∘FK round trips, finite differences, flags."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import LegLengthError
from fsp_ros.core.forward import (
    DEFAULT_TOLERANCE,
    MATRIX_TRAP_EXAMPLE,
    TRAP_CONDITION,
    FkStatus,
    newton_trace,
    pose_jacobian,
    solve_forward,
)
from fsp_ros.learning.dataset import make_test_sets, pose_lengths, sample_poses

#: Leg lengths inside the stroke that no pose reaches (scipy least_squares from 30 random starts
#: stays above 6e-2 m residual).
UNREACHABLE = np.array([0.20, 0.38, 0.20, 0.38, 0.20, 0.38])
POSE_NEAR_HOME = np.array([0.004, 0.002, 0.268, 0.01, -0.02, 0.015])


def independent_lengths(platform, pose):
    rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
    return np.linalg.norm(pose[:3] + platform.platform_hinges @ rotation.T - platform.base_hinges, axis=1)


def orientation_error(a, b):
    """Angle (rad) of the rotation between two rpy triples, computed with scipy."""
    relative = Rotation.from_euler("xyz", a).inv() * Rotation.from_euler("xyz", b)
    return relative.magnitude()


def test_pose_jacobian_matches_central_differences(platform, workspaces):
    poses = sample_poses(platform, workspaces["out_of_range"], 20, np.random.default_rng(4))
    analytic = pose_jacobian(platform, poses)
    step = 1e-6
    for k in range(6):
        delta = np.zeros(6)
        delta[k] = step
        numeric = (pose_lengths(platform, poses + delta) - pose_lengths(platform, poses - delta)) / (2 * step)
        assert np.allclose(analytic[:, :, k], numeric, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["nominal", "near_boundary", "out_of_range"])
def test_newton_from_home_recovers_test_set_poses(platform, workspaces, name):
    test_set = make_test_sets(platform, workspaces)[name]
    solution = solve_forward(platform, test_set.lengths, method="newton")
    assert np.all(solution.converged)
    assert np.all(solution.status == FkStatus.CONVERGED)
    assert np.max(np.abs(solution.positions - test_set.poses[:, :3])) <= 1e-9
    angles = [orientation_error(a, b) for a, b in zip(solution.poses[:, 3:], test_set.poses[:, 3:], strict=False)]
    assert max(angles) <= 1e-9
    recomputed = np.array([
        np.max(np.abs(independent_lengths(platform, pose) - lengths))
        for pose, lengths in zip(solution.poses, test_set.lengths, strict=True)
    ])
    assert np.all(recomputed <= DEFAULT_TOLERANCE + 1e-15)
    assert np.allclose(solution.residual, recomputed, rtol=0, atol=1e-15)
    assert np.all((solution.iterations >= 1) & (solution.iterations <= 10))


def test_hybrid_without_network_round_trips_10000_nominal_poses(platform, workspaces):
    poses = sample_poses(platform, workspaces["nominal"], 10000, np.random.default_rng(11))
    solution = solve_forward(platform, pose_lengths(platform, poses))
    assert solution.converged.all()
    assert np.max(np.abs(solution.poses - poses)) <= 1e-9


def test_results_carry_conversions_consistent_with_scipy(platform, workspaces):
    poses = sample_poses(platform, workspaces["near_boundary"], 5, np.random.default_rng(2))
    solution = solve_forward(platform, pose_lengths(platform, poses))
    expected = Rotation.from_euler("xyz", poses[:, 3:])
    assert np.allclose(solution.rotations, expected.as_matrix(), atol=1e-9)
    quaternions = expected.as_quat()
    quaternions *= np.sign(quaternions[:, 3:4])
    assert np.allclose(solution.quaternions, quaternions, atol=1e-9)
    assert np.allclose(solution.condition, [np.linalg.cond(j) for j in pose_jacobian(platform, solution.poses)])
    assert solution.reason(0).startswith("converged in ")


def test_single_set_of_lengths_and_wrapped_angles(platform):
    pose = np.array([0.005, -0.004, 0.275, 0.02, -0.03, 0.04])
    start = pose + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2 * np.pi]) + 1e-4
    solution = solve_forward(platform, independent_lengths(platform, pose), method="newton", initial=start)
    assert solution.poses.shape == (1, 6)
    assert np.all(np.abs(solution.poses[0, 3:]) <= np.pi)
    assert np.allclose(solution.poses[0], pose, rtol=0, atol=1e-11)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -0.29, 0.0])
def test_invalid_lengths_are_flagged_with_finite_output(platform, bad):
    good = pose_lengths(platform, platform.home_pose[None])[0]
    lengths = np.vstack([good, good])
    lengths[1, 3] = bad
    solution = solve_forward(platform, lengths)
    assert solution.status.tolist() == [FkStatus.CONVERGED, FkStatus.INVALID_INPUT]
    assert solution.converged.tolist() == [True, False]
    assert np.all(np.isfinite(solution.poses))
    assert solution.residual[1] == np.inf
    assert "leg 4" in solution.reason(1)


def test_lengths_outside_the_stroke_fail_with_finite_output(platform):
    far = platform.home_pose + np.array([0.0, 0.0, 0.12, 0.0, 0.0, 0.0])  # legs beyond max_length
    lengths = independent_lengths(platform, far)
    assert np.all(lengths > platform.max_length)
    solution = solve_forward(platform, lengths)
    assert solution.status[0] == FkStatus.OUTSIDE_STROKE
    assert not solution.converged[0]
    assert np.all(np.isfinite(solution.poses))
    assert "outside the stroke" in solution.reason(0)


def test_lengths_outside_the_stroke_get_no_damped_fallback(platform):
    # Positive, so valid input, but no pose reaches them: Newton's estimate is all they cost.
    solution = solve_forward(platform, np.full(6, 5e-324), method="hybrid", max_iterations=30)
    assert solution.status[0] == FkStatus.OUTSIDE_STROKE
    assert solution.iterations[0] <= 30
    assert np.all(np.isfinite(solution.poses))


def test_unreachable_lengths_fail_with_their_true_residual(platform):
    solution = solve_forward(platform, UNREACHABLE)
    assert not solution.converged[0]
    assert solution.status[0] in (FkStatus.MAX_ITERATIONS, FkStatus.MATRIX_TRAP)
    assert np.all(np.isfinite(solution.poses))
    recomputed = np.max(np.abs(independent_lengths(platform, solution.poses[0]) - UNREACHABLE))
    assert solution.residual[0] == pytest.approx(recomputed, rel=1e-12)
    assert solution.residual[0] > 1e-3
    assert "not converged" in solution.reason(0) or "trap" in solution.reason(0)


def test_matrix_trap_example_traps_newton_and_hybrid_escapes(platform):
    lengths = independent_lengths(platform, MATRIX_TRAP_EXAMPLE)
    assert np.all((lengths > platform.min_length) & (lengths < platform.max_length))
    newton = solve_forward(platform, lengths, method="newton")
    assert newton.status[0] == FkStatus.MATRIX_TRAP and not newton.converged[0]
    assert np.all(np.isfinite(newton.poses))
    singular_values = np.linalg.svd(pose_jacobian(platform, newton.poses)[0], compute_uv=False)
    assert singular_values[-1] > 0 and singular_values[0] / singular_values[-1] > TRAP_CONDITION
    assert "trap" in newton.reason(0)
    trace = newton_trace(platform, lengths)
    assert trace[0][0] == pytest.approx(np.max(np.abs(independent_lengths(platform, platform.home_pose) - lengths)))
    assert min(r for r, _ in trace) > 1e-3 and max(k for _, k in trace) > TRAP_CONDITION
    hybrid = solve_forward(platform, lengths)
    assert hybrid.converged[0]
    assert np.max(np.abs(hybrid.poses[0] - MATRIX_TRAP_EXAMPLE)) <= 1e-9


def test_newton_trace_converges_quadratically_near_home(platform):
    pose = platform.home_pose + np.array([0.01, -0.01, 0.005, 0.03, 0.02, -0.04])
    trace = newton_trace(platform, independent_lengths(platform, pose))
    residuals = [r for r, _ in trace]
    assert residuals[-1] <= DEFAULT_TOLERANCE
    assert all(b < a for a, b in itertools.pairwise(residuals))
    # Quadratic: r_{k+1} / r_k^2 stays bounded while r_k is well above round-off.
    ratios = [b / a**2 for a, b in itertools.pairwise(residuals) if a > 1e-7]
    assert len(ratios) >= 2 and max(ratios) < 100.0


def test_malformed_calls_raise(platform):
    with pytest.raises(LegLengthError, match=re.escape("leg lengths must be (6,) or (N, 6) in m, got shape (5,)")):
        solve_forward(platform, np.ones(5))
    with pytest.raises(LegLengthError, match="unknown forward-kinematics method 'quasi'"):
        solve_forward(platform, np.full(6, 0.29), method="quasi")
    with pytest.raises(LegLengthError, match="network"):
        solve_forward(platform, np.full(6, 0.29), method="lm")
    with pytest.raises(LegLengthError, match=re.escape("initial poses must be (6,) or (2, 6), got shape (3, 6)")):
        solve_forward(platform, np.full((2, 6), 0.29), initial=np.zeros((3, 6)))


def test_bad_tolerance_or_iteration_cap_raise(platform):
    lengths = np.full(6, 0.29)
    for tolerance in (0.0, -1e-12, float("nan")):
        with pytest.raises(LegLengthError, match="tolerance"):
            solve_forward(platform, lengths, tolerance=tolerance)
    with pytest.raises(LegLengthError, match="max_iterations"):
        solve_forward(platform, lengths, max_iterations=-1)


def test_iteration_cap_zero_returns_the_start_unchanged(platform):
    start = platform.home_pose + 1e-3
    lengths = independent_lengths(platform, POSE_NEAR_HOME)
    solution = solve_forward(platform, lengths, method="newton", initial=start, max_iterations=0)
    assert np.array_equal(solution.poses[0], start)
    assert solution.status[0] == FkStatus.MAX_ITERATIONS and solution.iterations[0] == 0
    assert "not converged after 0 iterations" in solution.reason(0)
