"""JointPath geometry and the PathTiming speed profiles, on synthetic paths."""

import math

import numpy as np
import pytest

from hri_env.robot.path import (
    EE_SPEED_MARGIN,
    JointPath,
    PathTiming,
    SpeedProfile,
    acceleration_bounds,
)

# A 3-joint path: two blended corners (about 50 and 60 degrees), a reversal at waypoint 4.
WAYPOINTS = np.array(
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.8, 0.3], [3.0, 0.5, 0.9], [2.5, 0.5, 0.9]]
)
JACOBIAN = np.array([[0.5, 0.1, 0.0], [0.0, 0.3, 0.2], [0.1, 0.0, 0.2]])
ACCEL = np.array([1.5, 1.2, 2.0])
VEL = np.array([1.7, 1.2, 1.7])


def constant_jacobian(q):
    return JACOBIAN


@pytest.fixture(scope="module")
def path():
    return JointPath(WAYPOINTS, blend_radius_rad=0.3)


@pytest.fixture(scope="module")
def timing(path):
    return PathTiming(
        path,
        constant_jacobian,
        velocity_limits_radps=VEL,
        acceleration_limits_radps2=ACCEL,
        full_speed_mps=1.0,
        reduced_speed_mps=0.42,
    )


def test_straight_two_point_path_is_the_segment():
    path = JointPath([[0.0, 0.0], [3.0, 4.0]])
    assert path.length == pytest.approx(5.0)
    np.testing.assert_allclose(path.positions([0.0, 2.5, 5.0]), [[0, 0], [1.5, 2.0], [3, 4]])
    np.testing.assert_allclose(path.tangents(1.0), [0.6, 0.8])
    np.testing.assert_array_equal(path.curvatures(1.0), [0.0, 0.0])
    np.testing.assert_allclose(path.rest_s, [0.0, 5.0])


def test_blend_geometry_matches_hand_calculation():
    # a 45-degree corner gets an arc of
    # radius d / tan(theta / 2) and length R * theta, trimming d from each side.
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]], blend_radius_rad=0.2)
    theta = math.pi / 4
    radius = 0.2 / math.tan(theta / 2)
    expected = (1.0 - 0.2) + radius * theta + (math.sqrt(2.0) - 0.2)
    assert path.length == pytest.approx(expected)
    np.testing.assert_allclose(path.piece_curvatures, [0.0, 1.0 / radius, 0.0])
    # the arc is tangent to both segments and its mid point lies on the bisector
    s_mid = 0.8 + 0.5 * radius * theta
    np.testing.assert_allclose(path.waypoint_s, [0.0, s_mid, path.length])
    mid = path.positions(s_mid)
    corner_to_centre = radius / math.cos(theta / 2)
    assert np.linalg.norm(mid - [1.0, 0.0]) == pytest.approx(corner_to_centre - radius)


def test_positions_are_continuous_and_unit_speed(path):
    s = np.linspace(0.0, path.length, 40001)
    q = path.positions(s)
    tangent = path.tangents(s)
    np.testing.assert_allclose(np.linalg.norm(tangent, axis=1), 1.0, atol=1e-12)
    step = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert step.max() <= (s[1] - s[0]) * (1 + 1e-9)
    # C1 everywhere except at the rest point (waypoint 4), where the motion reverses
    jump = np.linalg.norm(np.diff(tangent, axis=0), axis=1)
    reversal = np.abs(s[1:] - path.rest_s[1]) < 2 * (s[1] - s[0])
    assert jump[~reversal].max() < 1e-3


def test_derivatives_match_finite_differences(path):
    s = np.linspace(0.01, path.length - 0.01, 997)
    h = 1e-6
    fd_tangent = (path.positions(s + h) - path.positions(s - h)) / (2 * h)
    fd_curvature = (path.tangents(s + h) - path.tangents(s - h)) / (2 * h)
    near_knot = np.min(np.abs(s[:, None] - path.piece_starts_s[None, :]), axis=1) < 2 * h
    np.testing.assert_allclose(fd_tangent[~near_knot], path.tangents(s)[~near_knot], atol=1e-6)
    np.testing.assert_allclose(fd_curvature[~near_knot], path.curvatures(s)[~near_knot], atol=1e-5)


def test_sharp_turns_become_rest_points_and_right_angles_are_blended():
    right_angle = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], blend_radius_rad=0.2)
    assert right_angle.rest_indices == (0, 2)
    np.testing.assert_allclose(right_angle.piece_curvatures, [0.0, 1.0 / 0.2, 0.0])
    sharp = JointPath([[0.0, 0.0], [1.0, 0.0], [0.0, 0.5]])  # turns by about 153 degrees
    assert sharp.rest_indices == (0, 1, 2)
    np.testing.assert_array_equal(sharp.piece_curvatures, [0.0, 0.0])


def test_segment_between_rest_points_stays_straight():
    waypoints = [[0.0, 0.0, 0.0], [0.3, -0.2, 0.5], [0.0, 0.0, 0.0]]
    path = JointPath(waypoints)
    assert path.rest_indices == (0, 1, 2)
    s = np.linspace(0.0, path.rest_s[1], 50)
    direction = np.array(waypoints[1]) / np.linalg.norm(waypoints[1])
    np.testing.assert_allclose(path.positions(s), s[:, None] * direction[None, :], atol=1e-12)


def test_scalar_point_matches_vectorized(path):
    for s in np.linspace(0.0, path.length, 57):
        piece = path.piece_index(s)
        q, tangent, curvature = path.point(s, piece)
        np.testing.assert_allclose(q, path.positions(s), atol=1e-12)
        np.testing.assert_allclose(tangent, path.tangents(s), atol=1e-12)
        expected = path.curvatures(s)
        if curvature is None:
            np.testing.assert_array_equal(expected, 0.0)
        else:
            np.testing.assert_allclose(curvature, expected, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"waypoints_rad": [[0.0, 0.0]]}, "shape"),
        ({"waypoints_rad": [[0.0, 0.0], [math.nan, 1.0]]}, "finite"),
        ({"waypoints_rad": [[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]]}, "waypoints 1 and 2 coincide"),
        ({"waypoints_rad": [[0.0, 0.0], [1.0, 1.0]], "rest_indices": [5]}, "rest index 5"),
        ({"waypoints_rad": [[0.0, 0.0], [1.0, 1.0]], "blend_radius_rad": 0.0}, "blend_radius"),
    ],
)
def test_bad_paths_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        JointPath(**kwargs)


def test_path_parameter_out_of_range_raises(path):
    with pytest.raises(ValueError, match="must lie in"):
        path.positions(path.length + 0.1)
    with pytest.raises(ValueError, match="finite"):
        path.tangents(math.nan)


def test_acceleration_bounds_straight_and_curved():
    tangent = np.array([0.6, -0.8])
    accel = np.array([1.5, 1.2])
    # straight: the tightest joint at its limit, |sddot| <= min(1.5/0.6, 1.2/0.8) = 1.5
    assert acceleration_bounds(tangent, None, 4.0, accel) == pytest.approx((-1.5, 1.5))
    # curved: qddot_j = c_j x + t_j u must stay in [-a_j, a_j]
    curvature = np.array([0.4, 0.3])
    low, high = acceleration_bounds(tangent, curvature, 2.0, accel)
    for u in (low, high):
        assert np.all(np.abs(curvature * 2.0 + tangent * u) <= accel + 1e-12)
    assert np.isclose(np.abs(curvature * 2.0 + tangent * low), accel).any()
    assert np.isclose(np.abs(curvature * 2.0 + tangent * high), accel).any()


def test_profile_respects_every_limit(timing, path):
    s = timing.s_grid
    for profile, limit in ((timing.full, 1.0), (timing.reduced, 0.42)):
        sdot = np.sqrt(profile.sdot_sq)
        qdot = timing.tangent * sdot[:, None]
        ee = np.linalg.norm(qdot @ JACOBIAN.T, axis=1)
        assert ee.max() <= limit * (1 - EE_SPEED_MARGIN) + 1e-12
        assert np.all(np.abs(qdot) <= VEL + 1e-12)
        np.testing.assert_array_equal(profile.sdot_max(path.rest_s), 0.0)
        # between grid points the path acceleration is (x_{i+1} - x_i) / (2 ds)
        sddot = np.diff(profile.sdot_sq) / (2.0 * np.diff(s))
        x = profile.sdot_sq[:-1]
        qddot = timing.curvature[:-1] * x[:, None] + timing.tangent[:-1] * sddot[:, None]
        assert np.all(np.abs(qddot) <= ACCEL * (1 + 1e-6))
    # the reduced regime is the full trajectory time-scaled by 0.42 / 1.0
    np.testing.assert_allclose(timing.reduced.sdot_sq, 0.42**2 * timing.full.sdot_sq, rtol=1e-15)
    assert timing.reduced_fraction == 0.42
    reduced_ee = np.sqrt(timing.reduced.sdot_sq) * timing.ee_gain
    full_ee = np.sqrt(timing.full.sdot_sq) * timing.ee_gain
    assert reduced_ee.max() == pytest.approx(0.42 * full_ee.max(), rel=1e-12)


def test_profile_ramps_at_the_tightest_joint_limit():
    # one straight segment: triangle profile sdot^2 = 2 a_s s with a_s = min_j a_j / |t_j|
    path = JointPath([[0.0, 0.0], [0.6, 0.8]])
    timing = PathTiming(
        path,
        lambda q: np.zeros((3, 2)) + 1e-9,
        velocity_limits_radps=[10.0, 10.0],
        acceleration_limits_radps2=[1.5, 1.2],
        full_speed_mps=1.0,
        reduced_speed_mps=0.5,
    )
    a_s = min(1.5 / 0.6, 1.2 / 0.8)
    expected = 2.0 * a_s * np.minimum(timing.s_grid, 1.0 - timing.s_grid)
    np.testing.assert_allclose(timing.full.sdot_sq, expected, atol=1e-12)
    assert timing.full.duration_s() == pytest.approx(2.0 * math.sqrt(2 * 0.5 / a_s))


def test_profiles_use_the_motion_limits_and_carry_the_stop_limits(path, timing):
    stop = [0.5, 1.2, 1.0]
    split = PathTiming(
        path,
        constant_jacobian,
        velocity_limits_radps=VEL,
        acceleration_limits_radps2=ACCEL,
        stop_acceleration_limits_radps2=stop,
        full_speed_mps=1.0,
        reduced_speed_mps=0.42,
    )
    # the stop limits do not change the planned motion
    np.testing.assert_array_equal(split.full.sdot_sq, timing.full.sdot_sq)
    np.testing.assert_array_equal(split.reduced.sdot_sq, timing.reduced.sdot_sq)
    np.testing.assert_array_equal(split.stop_acceleration_limits_radps2, stop)
    np.testing.assert_array_equal(split.acceleration_limits_radps2, ACCEL)
    # without stop limits the motion limits bound stops too (one limit for both)
    np.testing.assert_array_equal(timing.stop_acceleration_limits_radps2, ACCEL)


def test_profile_ceiling_from_ee_and_joint_velocity():
    # EE gain |J t| = 0.5 m/rad -> sdot <= 2 rad/s at 1 m/s; joint 1 limits sdot <= 0.9 / 0.6
    path = JointPath([[0.0, 0.0], [6.0, 8.0]])
    jac = np.array([[0.3, 0.4], [0.0, 0.0], [0.0, 0.0]]) / 1.0

    timing = PathTiming(
        path,
        lambda q: jac,
        velocity_limits_radps=[0.9, 10.0],
        acceleration_limits_radps2=[1.5, 1.5],
        full_speed_mps=1.0,
        reduced_speed_mps=0.25,
    )
    middle = timing.s_grid[len(timing.s_grid) // 2]
    assert float(timing.full.sdot_max(middle)) == pytest.approx(0.9 / 0.6)
    # reduced: the full trajectory time-scaled by 0.25 / 1.0
    assert float(timing.reduced.sdot_max(middle)) == pytest.approx(0.25 * 0.9 / 0.6)


def test_speed_profile_duration_needs_motion():
    profile = SpeedProfile(1.0, np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="cannot be completed"):
        profile.duration_s()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"velocity_limits_radps": [1.0, 1.0]}, "velocity_limits_radps must be 3"),
        ({"acceleration_limits_radps2": [1.0, 0.0, 1.0]}, "acceleration_limits_radps2"),
        ({"reduced_speed_mps": 1.5}, "reduced_speed_mps must be in"),
        ({"full_speed_mps": -1.0}, "full_speed_mps must be > 0"),
        ({"grid_step_rad": math.nan}, "grid_step_rad"),
        ({"centripetal_share": 1.0}, "centripetal_share"),
        ({"stop_acceleration_limits_radps2": [1.0, 1.0]}, "stop_acceleration_limits_radps2 must"),
        ({"stop_acceleration_limits_radps2": [1.0, -1.0, 1.0]}, "must be 3 finite values > 0"),
        (
            {"stop_acceleration_limits_radps2": [1.5, 1.3, 2.0]},
            r"stop_acceleration_limits_radps2 must be <= acceleration_limits_radps2 at every "
            r"joint, got 1.3 > 1.2 at index 1",
        ),
    ],
)
def test_bad_timing_raises(path, kwargs, message):
    args = {
        "velocity_limits_radps": VEL,
        "acceleration_limits_radps2": ACCEL,
        "full_speed_mps": 1.0,
        "reduced_speed_mps": 0.42,
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        PathTiming(path, constant_jacobian, **args)
