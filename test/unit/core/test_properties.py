"""Property-based tests of the ROS-free core on random valid platforms and random poses.

Platforms are the symmetric hinge layout of :func:`hinges_from_radii` with random radii, pair
angles, home height, stroke, load and PZT constants; descriptions the model rejects
(:class:`ConfigError`) are assumed away. Every property is checked against a computation written
here from first principles (explicit loops over legs, finite differences, scipy rotations).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from fsp_ros.core import rotations
from fsp_ros.core.command import CommandPolicy, Refusal, judge
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.forward import FkStatus, solve_forward
from fsp_ros.core.kinematics import check_limits, condition_number, leg_lengths, solve_inverse
from fsp_ros.core.platform import Platform, hinges_from_radii

#: Reproducible and fast on a busy machine: fixed example stream, no wall-clock deadline, no
#: example database written into the source tree.
PROPERTY = settings(
    max_examples=75,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)

EPS = np.finfo(np.float64).eps
#: Poses per drawn batch, and the pose box about home they are drawn from (m, rad).
BATCH = 8
POSITION_SPAN = 0.02
ANGLE_SPAN = math.radians(8.0)
#: Poses whose statics Jacobian is worse conditioned than this are left out of accuracy checks.
WELL_CONDITIONED = 1e4

finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def platforms(draw: st.DrawFn) -> Platform:
    """A valid platform: perturbed hinge layout, stroke about the home legs, random load and PZT."""
    base_radius = draw(st.floats(0.08, 0.25))
    platform_radius = draw(st.floats(0.05, 0.20))
    base_half = math.radians(draw(st.floats(3.0, 25.0)))
    platform_half = math.radians(draw(st.floats(3.0, 25.0)))
    home_height = draw(st.floats(0.15, 0.40))
    base, top = hinges_from_radii(base_radius, platform_radius, base_half, platform_half)
    home_legs = np.linalg.norm(np.array([0.0, 0.0, home_height]) + top - base, axis=1)
    max_voltage = draw(st.floats(20.0, 1000.0))
    try:
        return Platform(
            base_hinges=base,
            platform_hinges=top,
            home_height=home_height,
            min_length=float(home_legs.min()) * draw(st.floats(0.6, 0.95)),
            max_length=float(home_legs.max()) * draw(st.floats(1.05, 1.5)),
            mass=draw(st.floats(0.1, 200.0)),
            gravity=draw(st.floats(1.0, 20.0)),
            com=np.array(draw(st.lists(st.floats(-0.03, 0.03), min_size=3, max_size=3))),
            elastic_modulus=draw(st.floats(1e10, 2e11)),
            area=draw(st.floats(1e-6, 1e-3)),
            thickness=draw(st.floats(1e-4, 1e-2)),
            d33=draw(st.floats(1e-10, 1e-9)),
            layers=draw(st.integers(1, 20)),
            max_voltage=max_voltage,
            min_voltage=-max_voltage * draw(st.floats(0.0, 0.5)),
        )
    except ConfigError:
        assume(False)
        raise  # unreachable: assume(False) stops the example


unit_box = arrays(np.float64, (BATCH, 6), elements=st.floats(-1.0, 1.0))


def poses_about_home(platform: Platform, unit: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (N, 3), rotations (N, 3, 3) and rpy (N, 3) from a batch in the unit box."""
    positions = platform.home_position + POSITION_SPAN * unit[:, :3]
    rpy = ANGLE_SPAN * unit[:, 3:]
    return positions, Rotation.from_euler("xyz", rpy).as_matrix(), rpy


def leg_wrench(platform: Platform, positions, rotation_matrices, forces) -> np.ndarray:
    """Wrench (N, 6) the legs exert on the platform, one leg at a time: f_i u_i at p + R b_i."""
    total = np.zeros((positions.shape[0], 6))
    for n in range(positions.shape[0]):
        for i in range(6):
            arm = rotation_matrices[n] @ platform.platform_hinges[i]
            leg = positions[n] + arm - platform.base_hinges[i]
            push = forces[n, i] * leg / np.linalg.norm(leg)
            total[n, :3] += push
            total[n, 3:] += np.cross(arm, push)
    return total


def applied_wrench(platform: Platform, positions, rotation_matrices, disturbance) -> np.ndarray:
    """Gravity of m at p + R c plus the disturbance, moments about the platform origin (N, 6)."""
    weight = np.array([0.0, 0.0, -platform.mass * platform.gravity])
    total = np.array(disturbance, dtype=np.float64, copy=True)
    for n in range(positions.shape[0]):
        total[n, :3] += weight
        total[n, 3:] += np.cross(rotation_matrices[n] @ platform.com, weight)
    return total


# --- statics and compensation -------------------------------------------------------------------


@PROPERTY
@given(
    platform=platforms(),
    unit=unit_box,
    disturbance=arrays(np.float64, (BATCH, 6), elements=st.floats(-300.0, 300.0)),
)
def test_leg_forces_balance_the_applied_wrench(platform: Platform, unit, disturbance) -> None:
    positions, rotation_matrices, _ = poses_about_home(platform, unit)
    solution = solve_inverse(platform, positions, rotation_matrices, disturbance=disturbance)
    conditioned = condition_number(solution.jacobian) < WELL_CONDITIONED
    assume(conditioned.any())
    legs = leg_wrench(platform, positions, rotation_matrices, solution.forces)
    applied = applied_wrench(platform, positions, rotation_matrices, disturbance)
    # Static equilibrium: what the legs push plus what is applied sums to zero.
    scale = np.abs(applied).max(axis=1, keepdims=True) + 1.0
    residual = np.abs(legs + applied) / scale
    assert np.all(residual[conditioned] < 1e-8)
    # The Jacobian the solver returns is the one that maps forces to that leg wrench.
    mapped = np.einsum("nij,ni->nj", solution.jacobian, solution.forces)
    assert np.all(np.abs(mapped - legs)[conditioned] < 1e-9 * scale[conditioned])


@PROPERTY
@given(platform=platforms(), unit=unit_box)
def test_compensation_follows_hooke_and_the_piezo_law(platform: Platform, unit) -> None:
    positions, rotation_matrices, _ = poses_about_home(platform, unit)
    solution = solve_inverse(platform, positions, rotation_matrices)
    # Lengths are hinge distances; δ = f t / (E A); V = δ / (n d33); L = ℓ + δ.
    tops = positions[:, None, :] + np.einsum("nij,kj->nki", rotation_matrices, platform.platform_hinges)
    np.testing.assert_allclose(
        solution.lengths, np.linalg.norm(tops - platform.base_hinges, axis=2), rtol=1e-14
    )
    compression = solution.forces * platform.thickness / (platform.elastic_modulus * platform.area)
    np.testing.assert_allclose(solution.compression, compression, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(
        solution.voltages, compression / (platform.layers * platform.d33), rtol=1e-12, atol=1e-300
    )
    np.testing.assert_allclose(solution.commanded_lengths, solution.lengths + compression, rtol=1e-15)
    plain = solve_inverse(platform, positions, rotation_matrices, compensate=False)
    np.testing.assert_array_equal(plain.commanded_lengths, solution.lengths)


@PROPERTY
@given(platform=platforms(), unit=unit_box, twist=arrays(np.float64, 6, elements=st.floats(-1.0, 1.0)))
def test_jacobian_maps_a_twist_to_leg_length_rates(platform: Platform, unit, twist) -> None:
    assume(np.linalg.norm(twist) > 0.1)
    positions, rotation_matrices, _ = poses_about_home(platform, unit)
    solution = solve_inverse(platform, positions, rotation_matrices)
    step = 1e-6
    velocity, angular = twist[:3] * 0.01, twist[3:] * 0.1  # m/s, rad/s
    turn = Rotation.from_rotvec(np.outer(np.ones(BATCH), angular) * step).as_matrix()
    ahead = leg_lengths(platform, positions + velocity * step, turn @ rotation_matrices)
    turn_back = Rotation.from_rotvec(-np.outer(np.ones(BATCH), angular) * step).as_matrix()
    behind = leg_lengths(platform, positions - velocity * step, turn_back @ rotation_matrices)
    rates = (ahead - behind) / (2 * step)
    predicted = solution.jacobian @ np.concatenate([velocity, angular])
    np.testing.assert_allclose(predicted, rates, atol=1e-9)


@PROPERTY
@given(
    platform=platforms(),
    unit=unit_box,
    first=arrays(np.float64, 6, elements=st.floats(-500.0, 500.0)),
    second=arrays(np.float64, 6, elements=st.floats(-500.0, 500.0)),
    factor=st.floats(-3.0, 3.0),
)
def test_forces_are_linear_in_the_load(platform: Platform, unit, first, second, factor) -> None:
    positions, rotation_matrices, _ = poses_about_home(platform, unit)
    conditioned = condition_number(solve_inverse(platform, positions, rotation_matrices).jacobian)
    keep = conditioned < WELL_CONDITIONED
    assume(keep.any())
    positions, rotation_matrices = positions[keep], rotation_matrices[keep]

    def forces(subject: Platform, disturbance) -> np.ndarray:
        return solve_inverse(subject, positions, rotation_matrices, disturbance=disturbance).forces

    zero = np.zeros(6)
    gravity = forces(platform, zero)
    from_first = forces(platform, first) - gravity
    from_second = forces(platform, second) - gravity
    combined = forces(platform, factor * first + second) - gravity
    scale = np.abs(from_first).max() * abs(factor) + np.abs(from_second).max() + 1e-6
    # each difference inherits the round-off of the gravity forces it subtracts: kappa eps |f_gravity|
    round_off = WELL_CONDITIONED * 16 * np.finfo(float).eps * np.abs(gravity).max()
    assert np.abs(combined - (factor * from_first + from_second)).max() < 1e-9 * scale + round_off
    # Gravity alone: forces proportional to the mass (and to g).
    heavier = forces(platform.replace(mass=platform.mass * 2.5), zero)
    np.testing.assert_allclose(heavier, 2.5 * gravity, rtol=1e-10, atol=1e-12 * np.abs(gravity).max())
    stronger = forces(platform.replace(gravity=platform.gravity * 0.5), zero)
    np.testing.assert_allclose(stronger, 0.5 * gravity, rtol=1e-10, atol=1e-12 * np.abs(gravity).max())


@PROPERTY
@given(platform=platforms(), unit=unit_box, factor=st.floats(1.01, 10.0))
def test_more_load_leaves_less_headroom(platform: Platform, unit, factor) -> None:
    positions, rotation_matrices, _ = poses_about_home(platform, unit)
    light = solve_inverse(platform, positions, rotation_matrices)
    heavy_platform = platform.replace(mass=platform.mass * factor)
    heavy = solve_inverse(heavy_platform, positions, rotation_matrices)
    assume(np.all(np.isfinite(light.forces)))
    light_room = check_limits(platform, light)
    heavy_room = check_limits(heavy_platform, heavy)
    pushed = light.forces > 0  # compression grows toward F_max, V_max and L_max
    pulled = light.forces < 0  # tension grows toward V_min and L_min
    assert np.all(heavy_room.force_high[pushed] < light_room.force_high[pushed])
    assert np.all(heavy_room.voltage_high[pushed] < light_room.voltage_high[pushed])
    assert np.all(heavy_room.stroke_high[pushed] <= light_room.stroke_high[pushed])
    assert np.all(heavy_room.voltage_low[pulled] < light_room.voltage_low[pulled])
    assert np.all(heavy_room.stroke_low[pulled] <= light_room.stroke_low[pulled])
    # A leg that is out of a limit under the light load stays out under the heavier one.
    assert not np.any(~light_room.within_voltage & heavy_room.within_voltage)
    assert not np.any(~light_room.within_force & heavy_room.within_force)
    # The flags agree with a direct comparison against the limits.
    direct = (
        (heavy.voltages >= platform.min_voltage)
        & (heavy.voltages <= platform.max_voltage)
        & (heavy.forces <= heavy_platform.stiffness * heavy_platform.layers * platform.d33 * platform.max_voltage)
        & (heavy.commanded_lengths >= platform.min_length)
        & (heavy.commanded_lengths <= platform.max_length)
    )
    np.testing.assert_array_equal(heavy_room.within_all, direct)


# --- rotations ----------------------------------------------------------------------------------

quaternions = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(
    lambda q: np.linalg.norm(q) > 1e-3
)


@PROPERTY
@given(quaternion=quaternions)
def test_quaternion_matrix_round_trip(quaternion) -> None:
    unit = quaternion / np.linalg.norm(quaternion)
    matrix = rotations.quaternion_to_matrix(quaternion)
    np.testing.assert_allclose(matrix, Rotation.from_quat(unit).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(matrix @ matrix.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(matrix) == pytest.approx(1.0, abs=1e-12)
    back = rotations.matrix_to_quaternion(matrix)
    assert back[3] >= 0.0
    # q and -q are the same rotation.
    assert min(np.abs(back - unit).max(), np.abs(back + unit).max()) < 1e-12


@PROPERTY
@given(
    roll=st.floats(-math.pi + 1e-9, math.pi - 1e-9),
    pitch=st.floats(-math.pi / 2 + 1e-4, math.pi / 2 - 1e-4),
    yaw=st.floats(-math.pi + 1e-9, math.pi - 1e-9),
)
def test_rpy_round_trip(roll, pitch, yaw) -> None:
    angles = np.array([roll, pitch, yaw])
    matrix = rotations.rpy_to_matrix(angles)
    np.testing.assert_allclose(matrix, Rotation.from_euler("xyz", angles).as_matrix(), atol=1e-14)
    # Away from pitch = ±pi/2 the angles come back (the error grows as 1/cos(pitch)).
    tolerance = 1e-13 / math.cos(pitch)
    np.testing.assert_allclose(rotations.matrix_to_rpy(matrix), angles, atol=tolerance)
    via_quaternion = rotations.quaternion_to_rpy(rotations.rpy_to_quaternion(angles))
    np.testing.assert_allclose(via_quaternion, angles, atol=tolerance)


def wrapped_difference(a, b) -> np.ndarray:
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


@PROPERTY
@given(
    precession=st.floats(-math.pi + 1e-9, math.pi - 1e-9),
    nutation=st.floats(1e-4, math.pi - 1e-4),
    spin=st.floats(-math.pi + 1e-9, math.pi - 1e-9),
)
def test_zyz_round_trip_away_from_gimbal_lock(precession, nutation, spin) -> None:
    angles = np.array([precession, nutation, spin])
    matrix = rotations.zyz_to_matrix(angles)
    np.testing.assert_allclose(matrix, Rotation.from_euler("ZYZ", angles).as_matrix(), atol=1e-14)
    result = rotations.matrix_to_zyz(matrix)
    assert not result.gimbal_lock
    tolerance = 1e-13 / math.sin(nutation)
    assert np.abs(wrapped_difference(result.angles, angles)).max() < tolerance


@PROPERTY
@given(
    precession=st.floats(-math.pi, math.pi),
    flipped=st.booleans(),
    offset=st.floats(0.0, 0.9 * rotations.GIMBAL_LOCK_TOLERANCE),
    spin=st.floats(-math.pi, math.pi),
)
def test_zyz_reports_gimbal_lock_and_keeps_the_rotation(precession, flipped, offset, spin) -> None:
    nutation = math.pi - offset if flipped else offset
    matrix = rotations.zyz_to_matrix(np.array([precession, nutation, spin]))
    result = rotations.matrix_to_zyz(matrix)
    assert result.gimbal_lock
    assert result.angles[2] == 0.0
    # Only the combined z rotation is defined, and it is preserved.
    np.testing.assert_allclose(rotations.zyz_to_matrix(result.angles), matrix, atol=1e-5)
    combined = precession - spin if flipped else precession + spin
    assert abs(wrapped_difference(result.angles[0], combined)) < 1e-5


@PROPERTY
@given(
    roll=st.floats(-math.pi, math.pi),
    pitch_sign=st.sampled_from([-1.0, 1.0]),
    offset=st.floats(0.0, 1e-9),
    yaw=st.floats(-math.pi, math.pi),
)
def test_rpy_at_gimbal_lock_keeps_the_rotation(roll, pitch_sign, offset, yaw) -> None:
    # At pitch = ±pi/2 only one combination of roll and yaw is defined; the rotation must survive
    # whatever the signs of the round-off in the entries that vanish there (hence via a quaternion).
    angles = np.array([roll, pitch_sign * (math.pi / 2 - offset), yaw])
    matrix = rotations.quaternion_to_matrix(Rotation.from_euler("xyz", angles).as_quat())
    np.testing.assert_allclose(rotations.rpy_to_matrix(rotations.matrix_to_rpy(matrix)), matrix, atol=1e-5)


@PROPERTY
@given(quaternion=quaternions)
def test_any_rotation_survives_zyz_and_rpy(quaternion) -> None:
    matrix = rotations.quaternion_to_matrix(quaternion)
    np.testing.assert_allclose(rotations.zyz_to_matrix(rotations.matrix_to_zyz(matrix).angles), matrix, atol=1e-5)
    np.testing.assert_allclose(rotations.rpy_to_matrix(rotations.matrix_to_rpy(matrix)), matrix, atol=1e-5)


# --- forward kinematics -------------------------------------------------------------------------


@PROPERTY
@given(platform=platforms(), unit=unit_box)
def test_forward_inverts_inverse_kinematics(platform: Platform, unit) -> None:
    positions, rotation_matrices, rpy = poses_about_home(platform, unit)
    conditioned = condition_number(solve_inverse(platform, positions, rotation_matrices).jacobian)
    all_lengths = leg_lengths(platform, positions, rotation_matrices)
    reachable = np.all((all_lengths >= platform.min_length) & (all_lengths <= platform.max_length), axis=1)
    keep = (conditioned < WELL_CONDITIONED) & reachable
    assume(keep.any())
    lengths = all_lengths[keep]
    solution = solve_forward(platform, lengths, method="hybrid")
    assert np.all(solution.status == FkStatus.CONVERGED), [solution.reason(i) for i in range(len(solution))]
    np.testing.assert_allclose(solution.positions, positions[keep], atol=1e-9)
    np.testing.assert_allclose(solution.rotations, rotation_matrices[keep], atol=1e-8)
    np.testing.assert_allclose(solution.poses[:, 3:], rpy[keep], atol=1e-8)
    # The pose found reproduces the measured lengths (recomputed, not the solver's residual).
    np.testing.assert_allclose(
        leg_lengths(platform, solution.positions, solution.rotations), lengths, atol=1e-11
    )


@PROPERTY
@given(
    platform=platforms(),
    unit=unit_box,
    disturbance=arrays(np.float64, 6, elements=st.floats(-300.0, 300.0)),
    offset=arrays(np.float64, 6, elements=st.floats(-1e-4, 1e-4)),
)
def test_one_pose_takes_the_batch_s_path_to_round_off(platform: Platform, unit, disturbance, offset) -> None:
    """IK, the judge and FK of one pose (the float fast paths) against the same pose in a batch of eight."""
    positions, rotation_matrices, rpy = poses_about_home(platform, unit)
    batch = solve_inverse(platform, positions, rotation_matrices, disturbance=disturbance)
    verdicts = judge(platform, batch, CommandPolicy(saturation_policy="clamp"))
    lengths = leg_lengths(platform, positions, rotation_matrices)
    starts = np.hstack([positions, rpy]) + offset
    forward = solve_forward(platform, lengths, method="newton", initial=starts)
    for n in range(BATCH):
        one = solve_inverse(platform, positions[n], rotation_matrices[n], disturbance=disturbance)
        kappa = float(condition_number(batch.jacobian[n]))
        assert np.abs(one.lengths - batch.lengths[n]).max() <= 8 * EPS * np.abs(batch.lengths[n]).max()
        assert np.abs(one.jacobian - batch.jacobian[n]).max() <= 8 * EPS
        if kappa < WELL_CONDITIONED:
            assert np.abs(one.forces - batch.forces[n]).max() <= 8 * kappa * EPS * np.abs(batch.forces[n]).max()
        # the verdict of the one pose's own solution is the batch's verdict of it
        (verdict,) = judge(platform, one, CommandPolicy(saturation_policy="clamp"))
        assert type(verdict) is type(verdicts[n])
        if isinstance(verdict, Refusal):
            assert (verdict.category, verdict.leg) == (verdicts[n].category, verdicts[n].leg)  # type: ignore[union-attr]
        single = solve_forward(platform, lengths[n], method="newton", initial=starts[n])
        assert (single.status[0], single.iterations[0]) == (forward.status[n], forward.iterations[n])
        if forward.converged[n]:
            np.testing.assert_allclose(single.poses[0], forward.poses[n], rtol=0, atol=1e-14 * max(1.0, kappa / 100))


length_values = st.one_of(
    st.floats(0.15, 0.45),
    st.sampled_from([0.0, -0.27, math.nan, math.inf, -math.inf, 1e308, 5e-324, 1e-300]),
    finite,
)


@PROPERTY
@given(lengths=arrays(np.float64, (4, 6), elements=length_values))
def test_forward_is_finite_and_honest_for_any_lengths(platform: Platform, lengths) -> None:
    solution = solve_forward(platform, lengths, method="hybrid")
    assert np.all(np.isfinite(solution.poses))
    invalid = ~np.all(np.isfinite(lengths) & (lengths > 0), axis=1)
    assert np.all(solution.status[invalid] == FkStatus.INVALID_INPUT)
    assert not np.any(solution.converged[invalid])
    outside = ~invalid & ~np.all((lengths >= platform.min_length) & (lengths <= platform.max_length), axis=1)
    assert np.all(solution.status[outside] == FkStatus.OUTSIDE_STROKE)
    assert np.array_equal(solution.converged, solution.status == FkStatus.CONVERGED)
    done = solution.converged
    if done.any():
        reached = leg_lengths(platform, solution.positions[done], solution.rotations[done])
        assert np.abs(reached - lengths[done]).max() <= 1e-10
    for index in range(len(solution)):
        assert solution.reason(index)



# --- the command path under any accepted parameter set ----------------------------------------------


def decades(low: float, high: float) -> st.SearchStrategy[float]:
    """Positive doubles spread evenly over the decades between ``low`` and ``high``."""
    return st.floats(math.log10(low), math.log10(high)).map(lambda exponent: 10.0**exponent)


@st.composite
def extreme_platforms(draw: st.DrawFn) -> Platform:
    """Any platform the validation accepts, from the shipped geometry with PZT, load and limits
    drawn over many decades (zero load and stacks of 10^12 layers included)."""
    from fsp_ros.core.platform import load_platform

    shipped = load_platform()
    max_voltage = draw(st.one_of(decades(1e-6, 1e9), st.sampled_from([150.0])))
    changes = dict(
        elastic_modulus=draw(decades(1e-30, 1e30)),
        area=draw(decades(1e-30, 1e10)),
        thickness=draw(decades(1e-30, 1e10)),
        d33=draw(decades(1e-300, 1e10)),
        layers=draw(st.integers(1, 10**12)),
        mass=draw(st.one_of(st.just(0.0), decades(1e-30, 1e30))),
        gravity=draw(decades(1e-30, 1e30)),
        max_voltage=max_voltage,
        min_voltage=draw(st.sampled_from([0.0, -max_voltage, 0.5 * max_voltage])),
        min_length=shipped.min_length * draw(st.floats(0.5, 1.0)),
        max_length=shipped.max_length * draw(st.floats(1.0, 1.5)),
    )
    try:
        return shipped.replace(**changes)
    except ConfigError:
        assume(False)
        raise  # unreachable: assume(False) stops the example


def clamp_beyond_the_stroke() -> Platform:
    """Found by this property: V_min so high that clamping up to it lengthens the legs by 0.1 m."""
    from fsp_ros.core.platform import load_platform

    return load_platform().replace(d33=1e-3, min_voltage=100.0, max_voltage=150.0)


def weak_stacks_with_a_high_v_min() -> Platform:
    """Found by this property: uncompensated, a force over F_max under clamp drove the stacks to V_min."""
    from fsp_ros.core.platform import load_platform

    return load_platform().replace(elastic_modulus=1.0, area=1.0, thickness=1.0, d33=1e-3, min_voltage=75.0)


@settings(PROPERTY, max_examples=200)
@example(
    platform=weak_stacks_with_a_high_v_min(), unit=np.zeros((BATCH, 6)), span=0.02, disturbance=np.zeros(6),
    policy=("clamp", False), max_condition=1e3,
)
@example(
    platform=clamp_beyond_the_stroke(), unit=np.zeros((BATCH, 6)), span=0.02, disturbance=np.zeros(6),
    policy=("clamp", True), max_condition=1e3,
)
@given(
    platform=extreme_platforms(),
    unit=arrays(np.float64, (BATCH, 6), elements=st.floats(-1.0, 1.0)),
    span=st.sampled_from([0.02, 0.04, 0.1]),
    disturbance=arrays(np.float64, 6, elements=st.one_of(st.just(0.0), st.floats(-1e6, 1e6), st.floats(-1e300, 1e300))),
    policy=st.sampled_from([("reject", True), ("clamp", True), ("clamp", False), ("reject", False)]),
    max_condition=st.sampled_from([1e3, 1e6, 1e12]),
)
def test_every_command_is_finite_and_within_its_limits(
    platform: Platform, unit, span: float, disturbance, policy, max_condition: float
) -> None:
    """Random accepted parameter sets and random targets (up to 100 mm / 40 deg from home, loads up
    to 1e300 N) through the command path: a command is finite and inside the stroke, its voltages
    inside [V_min, V_max] (compensating) and its forces within F_max unless it says it was clamped;
    everything else is a refusal with a reason."""
    from fsp_ros.core.command import Command, CommandPolicy, Refusal, judge

    saturation_policy, compensate = policy
    positions = platform.home_position + span * unit[:, :3]
    rotations = Rotation.from_euler("xyz", (span * 7.0) * unit[:, 3:]).as_matrix()
    command_policy = CommandPolicy(compensate=compensate, saturation_policy=saturation_policy, max_condition=max_condition)
    solution = solve_inverse(platform, positions, rotations, disturbance, compensate=compensate)
    verdicts = judge(platform, solution, command_policy)
    assert len(verdicts) == BATCH
    for verdict in verdicts:
        if isinstance(verdict, Refusal):
            assert verdict.reason and len(verdict.reason) < 400
            continue
        assert isinstance(verdict, Command)
        for values in (verdict.lengths, verdict.geometric_lengths, verdict.forces, verdict.compression, verdict.voltages):
            assert values.shape == (6,) and np.all(np.isfinite(values)), verdict
        assert np.all((verdict.lengths >= platform.min_length) & (verdict.lengths <= platform.max_length)), verdict
        np.testing.assert_allclose(verdict.lengths, verdict.geometric_lengths + verdict.compression, rtol=1e-15, atol=0)
        assert verdict.condition <= max_condition
        if compensate:
            assert np.all((verdict.voltages >= platform.min_voltage) & (verdict.voltages <= platform.max_voltage))
        else:
            assert np.all(verdict.voltages == 0.0) and np.all(verdict.compression == 0.0)
        if not verdict.clamped:
            assert np.all(verdict.forces <= platform.max_force), verdict
        else:
            assert saturation_policy == "clamp"
