"""SpeedExecutor: speed limits, category-2 stops, speed changes, planning delay, determinism."""

import math

import numpy as np
import pytest

from hri_env.robot.command import Regime, parse_command
from hri_env.robot.motion import SpeedExecutor
from hri_env.robot.path import JointPath, PathTiming

# A closed 3-joint path: a long first segment where both EE limits bind, a blended
# corner, a rest point where the motion turns back, and the way home.
WAYPOINTS = np.array([[0.0, 0.0, 0.0], [2.5, 0.5, 0.0], [3.0, 2.0, 0.5], [0.0, 0.0, 0.0]])
JACOBIAN = np.array([[0.5, 0.1, 0.0], [0.0, 0.3, 0.2], [0.1, 0.0, 0.2]])
ACCEL = np.array([1.5, 1.2, 2.0])
"""Stop limits: commanded speed changes."""
MOTION = 2.0 * ACCEL
"""Motion limits: the profiles and their tracking."""
VEL = np.array([1.7, 1.2, 1.7])
DT = 0.005


def make_timing(motion):
    return PathTiming(
        JointPath(WAYPOINTS, blend_radius_rad=0.3),
        lambda q: JACOBIAN,
        velocity_limits_radps=VEL,
        acceleration_limits_radps2=motion,
        stop_acceleration_limits_radps2=ACCEL,
        full_speed_mps=1.0,
        reduced_speed_mps=0.42,
    )


@pytest.fixture(scope="module")
def timing():
    return make_timing(MOTION)


def run(executor, max_steps=20000, commands=None):
    """Step until finished; ``commands`` maps a step index to a command given before it."""
    states = [executor.state]
    for i in range(max_steps):
        if commands and i in commands:
            executor.set_command(commands[i])
        states.append(executor.step())
        if executor.finished:
            break
    return states


def arrays(states):
    q = np.array([s.q_rad for s in states])
    qdot = np.array([s.qdot_radps for s in states])
    return q, qdot


def tightest_rate(timing, s, limits=ACCEL):
    """Path acceleration at which the tightest joint reaches its limit on a straight piece."""
    return float(np.max(np.abs(timing.path.tangents(s)) / limits)) ** -1


def fd_acceleration(q, dt):
    return (q[2:] - 2.0 * q[1:-1] + q[:-2]) / dt**2


@pytest.mark.parametrize(("command", "limit"), [(Regime.FULL, 1.0), (Regime.REDUCED, 0.42)])
def test_whole_run_within_ee_joint_velocity_and_acceleration_limits(timing, command, limit):
    executor = SpeedExecutor(timing)
    executor.reset(command=command)
    states = run(executor)
    assert executor.finished
    q, qdot = arrays(states)
    ee = np.linalg.norm(qdot @ JACOBIAN.T, axis=1)
    fd_ee = np.linalg.norm(np.diff(q, axis=0) @ JACOBIAN.T, axis=1) / DT
    assert ee.max() <= limit
    assert ee.max() > 0.999 * limit  # the limit binds on the long segment
    assert fd_ee.max() <= limit
    np.testing.assert_allclose([s.ee_speed_mps for s in states], ee, atol=1e-6)
    assert np.all(np.abs(qdot) <= VEL)
    # planned motion runs at the motion limits (not the stop limits); reduced speed is the
    # same trajectory time-scaled by 0.42, so at 0.42^2 of them
    fd = np.abs(fd_acceleration(q, DT))
    assert np.all(fd <= MOTION * 1.002)
    scale = 1.0 if command is Regime.FULL else 0.42**2
    assert np.max(fd / MOTION) == pytest.approx(scale, rel=0.01)
    profile = timing.full if command is Regime.FULL else timing.reduced
    assert states[-1].t_s == pytest.approx(profile.duration_s(), abs=2 * DT)


def test_motion_limits_shorten_the_run_stop_limits_keep_the_stop(timing):
    one_limit = make_timing(ACCEL)
    assert timing.full.duration_s() < 0.9 * one_limit.full.duration_s()
    assert np.all(timing.full.sdot_sq >= one_limit.full.sdot_sq - 1e-12)
    for t in (timing, one_limit):
        np.testing.assert_array_equal(t.stop_acceleration_limits_radps2, ACCEL)
    _, _, fast = straight_stop(timing)
    _, _, slow = straight_stop(one_limit)
    # same path speed at the trigger (the cruise), same stop: it runs at the stop limits
    assert fast[0].sdot_radps == pytest.approx(slow[0].sdot_radps)
    np.testing.assert_allclose(
        [s.sdot_radps for s in fast], [s.sdot_radps for s in slow], atol=1e-12
    )


def straight_stop(timing, control_period_s=DT, trigger_s=1.2):
    """Cruise at full speed on the first straight segment, then command a stop."""
    executor = SpeedExecutor(timing, control_period_s=control_period_s)
    sdot = float(timing.full.sdot_max(trigger_s))
    executor.reset(command=Regime.FULL, s_rad=trigger_s, sdot_radps=sdot)
    steps_before = 3
    for _ in range(steps_before):
        executor.step()
    t_command = executor.state.t_s
    executor.set_command(Regime.STOP)
    states = [executor.state]
    while executor.stopped_since_s is None:
        states.append(executor.step())
    states.append(executor.step())
    return executor, t_command, states


@pytest.mark.parametrize("control_period_s", [0.005, 0.001])
def test_stop_from_full_speed_is_a_category_2_stop_on_the_path(timing, control_period_s):
    executor, t_command, states = straight_stop(timing, control_period_s)
    path = timing.path
    t_ref = t_command + executor.planning_time_s
    ref = next(s for s in states if s.t_s >= t_ref - 1e-9)
    assert ref.t_s == pytest.approx(t_ref)
    # t_stop = max_j |qdot_j| / a_j, from the reference state
    t_stop = float(np.max(np.abs(ref.qdot_radps) / ACCEL))
    assert executor.stopped_since_s == pytest.approx(ref.t_s + t_stop, abs=1e-9)
    # joint velocities ramp linearly to zero together; the tightest joint at its limit
    braking = [s for s in states if ref.t_s <= s.t_s <= executor.stopped_since_s]
    rates = np.diff([s.qdot_radps for s in braking], axis=0) / control_period_s
    expected = -ref.qdot_radps / t_stop
    np.testing.assert_allclose(rates, np.broadcast_to(expected, rates.shape), atol=1e-9)
    assert np.max(np.abs(expected) / ACCEL) == pytest.approx(1.0)  # stop limit, not motion
    # it ends at rest, ON the path, on the straight line of the first segment
    final = states[-1]
    assert final.sdot_radps == 0.0
    np.testing.assert_array_equal(final.qdot_radps, 0.0)
    np.testing.assert_allclose(final.q_rad, path.positions(final.s_rad), atol=1e-9)
    direction = WAYPOINTS[1] / np.linalg.norm(WAYPOINTS[1])
    np.testing.assert_allclose(final.q_rad, final.s_rad * direction, atol=1e-9)
    # the distance is that of a linear ramp: v t_stop / 2
    assert final.s_rad - ref.s_rad == pytest.approx(ref.sdot_radps * t_stop / 2, rel=1e-9)


def test_planning_delay_keeps_the_old_trajectory_for_t_calc(timing):
    executor, t_command, states = straight_stop(timing)
    twin = SpeedExecutor(timing)
    twin.reset(command=Regime.FULL, s_rad=1.2, sdot_radps=float(timing.full.sdot_max(1.2)))
    twin_states = [twin.state] + [twin.step() for _ in range(len(states) + 5)]
    by_time = {round(s.t_s, 9): s for s in twin_states}
    t_ref = t_command + executor.planning_time_s
    for state in states:
        twin_state = by_time[round(state.t_s, 9)]
        if state.t_s <= t_ref + 1e-9:
            assert state.s_rad == twin_state.s_rad
            assert state.sdot_radps == twin_state.sdot_radps
        else:
            assert state.sdot_radps < twin_state.sdot_radps


def test_stop_then_resume_completes_the_path(timing):
    executor = SpeedExecutor(timing)
    executor.reset(command=Regime.FULL)
    states = run(executor, commands={200: Regime.STOP, 700: Regime.FULL})
    assert executor.finished
    sdot = np.array([s.sdot_radps for s in states])
    # a stop from about 1.7 rad/s takes about 1.1 s (230 steps); rests until 700 + 4
    assert np.all(sdot[450:705] == 0.0)
    assert sdot[706] > 0.0  # moving again after the resume
    assert states[450].s_rad < timing.path.rest_s[1]  # it stopped before the rest point
    reference = SpeedExecutor(timing)
    reference.reset(command=Regime.FULL)
    assert states[-1].t_s > run(reference)[-1].t_s
    assert states[-1].s_rad == timing.path.length


def test_slow_down_at_the_tightest_joint_limit_then_follow_reduced(timing):
    executor = SpeedExecutor(timing, planning_time_s=0.0)
    executor.reset(command=Regime.FULL, s_rad=1.2, sdot_radps=float(timing.full.sdot_max(1.2)))
    executor.set_command(Regime.REDUCED)
    states = [executor.state] + [executor.step() for _ in range(200)]
    reduced = timing.reduced.sdot_max([s.s_rad for s in states])
    sdot = np.array([s.sdot_radps for s in states])
    above = np.flatnonzero(sdot > reduced + 1e-9)
    decel = np.diff(sdot[: above[-1] + 1]) / DT
    tightest = tightest_rate(timing, 1.2)
    np.testing.assert_allclose(decel, -tightest, rtol=1e-9)
    after = states[above[-1] + 2 :]
    ee = [np.linalg.norm(JACOBIAN @ s.qdot_radps) for s in after]
    assert max(ee) <= 0.42
    np.testing.assert_allclose(sdot[above[-1] + 2 :], reduced[above[-1] + 2 :], rtol=1e-6)


def stop_before_rest_point(timing, initial, distance_rad):
    """Cruise on ``initial``'s profile ``distance_rad`` before the rest point, then stop."""
    rest = float(timing.path.rest_s[1])
    s0 = rest - distance_rad
    profile = timing.full if initial is Regime.FULL else timing.reduced
    executor = SpeedExecutor(timing)
    executor.reset(command=initial, s_rad=s0, sdot_radps=float(profile.sdot_max(s0)))
    executor.set_command(Regime.STOP)
    states = [executor.state]
    while executor.stopped_since_s is None:
        states.append(executor.step())
    return executor, rest, states


def test_stop_near_a_rest_point_follows_the_planned_braking_into_it(timing):
    # the stop rate would need 0.66 rad from the cruise; the profile brakes into the rest
    # point in 0.33 rad at the motion rate: the robot follows whichever is slower
    executor, rest, states = stop_before_rest_point(timing, Regime.FULL, 0.5)
    s = np.array([st.s_rad for st in states])
    sdot = np.array([st.sdot_radps for st in states])
    assert np.all(sdot <= timing.full.sdot_max(s) * (1 + 1e-9))
    assert s[-1] == rest and sdot[-1] == 0.0  # at rest on the rest point, not past it
    a_stop, a_motion = tightest_rate(timing, rest - 0.5), tightest_rate(timing, rest - 0.5, MOTION)
    assert a_motion == pytest.approx(2.0 * a_stop)
    # hand calculation: sdot^2 falls at 2 a_stop per rad until it meets the profile's
    # sdot^2 = 2 a_motion (rest - s), then follows it to zero
    ref = states[4]  # t_calc = 0.02 s = 4 periods
    x0 = ref.sdot_radps**2
    meet = (2 * a_motion * rest - x0 - 2 * a_stop * ref.s_rad) / (2 * a_motion - 2 * a_stop)
    v_meet = math.sqrt(2 * a_motion * (rest - meet))
    expected = ref.t_s + (ref.sdot_radps - v_meet) / a_stop + v_meet / a_motion
    assert executor.stopped_since_s == pytest.approx(expected, abs=DT)
    rates = np.diff(sdot[4:]) / DT
    braking = rates[(s[5:] < meet - 0.01)]
    following = rates[(s[4:-1] > meet + 0.01) & (sdot[5:] > 0.0)]
    assert len(braking) > 20 and len(following) > 20
    np.testing.assert_allclose(braking, -a_stop, rtol=1e-9)
    np.testing.assert_allclose(following, -a_motion, rtol=1e-6)
    q, _ = arrays(states)
    assert np.all(np.abs(fd_acceleration(q, DT)) <= MOTION * 1.002)


def test_stop_from_reduced_near_a_rest_point_stays_under_the_reduced_profile(timing):
    _, rest, states = stop_before_rest_point(timing, Regime.REDUCED, 0.3)
    s = np.array([st.s_rad for st in states])
    sdot = np.array([st.sdot_radps for st in states])
    assert np.all(sdot <= timing.reduced.sdot_max(s) * (1 + 1e-9))
    assert s[-1] <= rest  # the time-scaled profile brakes gently: the stop ends first
    _, qdot = arrays(states)
    assert np.linalg.norm(qdot @ JACOBIAN.T, axis=1).max() <= 0.42


def test_leaving_a_rest_point_tracks_the_profile_at_the_motion_limits(timing):
    # resting ON a rest point the robot is on its profile: it leaves at the motion rate
    rest = float(timing.path.rest_s[1])
    executor = SpeedExecutor(timing, planning_time_s=0.0)
    executor.reset(command=Regime.STOP, s_rad=rest)
    executor.set_command(Regime.FULL)
    states = [executor.step() for _ in range(20)]
    rates = np.diff([st.sdot_radps for st in states]) / DT
    np.testing.assert_allclose(rates, tightest_rate(timing, rest + 0.01, MOTION), rtol=1e-6)


def test_override_half_halves_the_path_speed_at_steady_state(timing):
    executor = SpeedExecutor(timing, planning_time_s=0.0)
    executor.reset(command=Regime.FULL, s_rad=0.9, sdot_radps=float(timing.full.sdot_max(0.9)))
    executor.set_command(0.5)
    states = [executor.step() for _ in range(200)]
    steady = states[130:]  # slowing from about 1.7 to 0.87 rad/s takes about 0.57 s
    full = timing.full.sdot_max([s.s_rad for s in steady])
    ratio = np.array([s.sdot_radps for s in steady]) / full
    np.testing.assert_allclose(ratio, 0.5, rtol=1e-6)
    np.testing.assert_allclose([s.speed_fraction for s in steady], 0.5, rtol=1e-6)


def test_speeding_up_from_reduced_to_full(timing):
    executor = SpeedExecutor(timing, planning_time_s=0.0)
    executor.reset(
        command=Regime.REDUCED, s_rad=0.9, sdot_radps=float(timing.reduced.sdot_max(0.9))
    )
    executor.set_command(Regime.FULL)
    states = [executor.step() for _ in range(200)]
    sdot = np.array([s.sdot_radps for s in states])
    rates = np.diff(sdot) / DT
    # a speed-up after a release is a commanded change: at the stop limits
    tightest = tightest_rate(timing, 1.0)
    assert rates.max() == pytest.approx(tightest)
    assert tightest < tightest_rate(timing, 1.0, MOTION)
    full = timing.full.sdot_max([s.s_rad for s in states])
    np.testing.assert_allclose(sdot[-10:], full[-10:], rtol=1e-6)


def test_same_commands_same_trajectory_bit_for_bit(timing):
    rng = np.random.default_rng(7)
    options = [Regime.STOP, Regime.REDUCED, Regime.FULL, 0.3, 0.8]
    commands = {int(i): options[int(rng.integers(5))] for i in rng.integers(0, 3000, 60)}
    results = []
    for _ in range(2):
        executor = SpeedExecutor(timing, passes=3)
        executor.reset(command=Regime.FULL)
        results.append(arrays(run(executor, max_steps=3000, commands=commands))[0])
    np.testing.assert_array_equal(results[0], results[1])


def test_random_commands_never_break_a_limit_or_produce_nan(timing):
    rng = np.random.default_rng(3)
    executor = SpeedExecutor(timing, passes=2)
    executor.reset(command=Regime.FULL)
    states = [executor.state]
    for i in range(6000):
        if i % 5 == 0:
            choice = int(rng.integers(4))
            executor.set_command(
                [Regime.STOP, Regime.REDUCED, Regime.FULL, float(rng.uniform())][choice]
            )
        states.append(executor.step())
    q, qdot = arrays(states)
    assert np.isfinite(q).all()
    assert np.all(np.abs(qdot) <= VEL)
    assert np.all(np.abs(fd_acceleration(q, DT)) <= MOTION * 1.002)
    assert np.linalg.norm(qdot @ JACOBIAN.T, axis=1).max() <= 1.0
    sdot = np.array([s.sdot_radps for s in states])
    full = timing.full.sdot_max([s.s_rad for s in states])
    assert np.all(sdot <= full * (1 + 1e-9) + 1e-12)


def test_passes_wrap_on_a_closed_path(timing):
    executor = SpeedExecutor(timing, passes=2)
    executor.reset(command=Regime.FULL)
    states = run(executor)
    passes = np.array([s.pass_index for s in states])
    wrap = np.flatnonzero(np.diff(passes))
    assert len(wrap) == 1
    assert states[wrap[0] + 1].s_rad == 0.0
    assert states[wrap[0] + 1].sdot_radps == 0.0
    assert states[-1].pass_index == 1
    assert states[-1].s_rad == timing.path.length
    executor.step()
    assert executor.finished and executor.state.s_rad == timing.path.length


def test_open_path_cannot_repeat(straight_open_timing):
    timing = straight_open_timing
    with pytest.raises(ValueError, match="closed path"):
        SpeedExecutor(timing, passes=2)


@pytest.mark.parametrize(
    "command", [math.nan, -0.1, 1.5, math.inf, "fast", None, True, [0.5], Regime.FULL + 5]
)
def test_invalid_commands_raise(timing, command):
    executor = SpeedExecutor(timing)
    executor.reset(command=Regime.FULL)
    with pytest.raises(ValueError, match=r"regime|override"):
        executor.set_command(command)
    executor.step()
    assert np.isfinite(executor.state.q_rad).all()


def test_parse_command_accepts_names_regimes_and_overrides():
    assert parse_command("stop") is Regime.STOP
    assert parse_command(Regime.REDUCED) is Regime.REDUCED
    assert parse_command(0.25) == 0.25
    assert parse_command(np.float32(1.0)) == 1.0
    for ambiguous in (1, np.int64(0)):  # a regime index or an override? refused
        with pytest.raises(ValueError, match=r"Regime\(action\)"):
            parse_command(ambiguous)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"control_period_s": 0.0}, "control_period_s"),
        ({"planning_time_s": -0.01}, "planning_time_s"),
        ({"passes": 0}, "passes"),
        ({"passes": 1.5}, "passes"),
    ],
)
def test_bad_executor_settings_raise(timing, kwargs, message):
    with pytest.raises(ValueError, match=message):
        SpeedExecutor(timing, **kwargs)


def test_reset_validates_the_starting_state(timing):
    executor = SpeedExecutor(timing)
    with pytest.raises(ValueError, match="s_rad must be in"):
        executor.reset(s_rad=-1.0)
    with pytest.raises(ValueError, match="exceeds the full-speed profile"):
        executor.reset(s_rad=1.0, sdot_radps=10.0)
    with pytest.raises(ValueError, match="sdot_radps must be >= 0"):
        executor.reset(s_rad=1.0, sdot_radps=math.nan)
