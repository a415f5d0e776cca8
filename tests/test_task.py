"""PickPlaceTask on the real robot model and the paper cell."""

import dataclasses
import itertools

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.robot.command import Regime
from hri_env.robot.model import FLANGE_DOWN_ROTATION, FLANGE_FRAME, RobotModel
from hri_env.robot.motion import SpeedExecutor
from hri_env.robot.task import REST_WAYPOINTS, WAYPOINT_NAMES, PickPlaceTask

DT = 0.005


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def model(robot_model: RobotModel) -> RobotModel:
    return robot_model


@pytest.fixture(scope="module")
def task(cell, model):
    return PickPlaceTask.from_cell(cell, model, cycles=2)


def run_cycles(task, command):
    executor = task.make_executor()
    executor.reset(command=command)
    states = [executor.state]
    while not executor.finished:
        states.append(executor.step())
    return states


def test_waypoints_put_the_flange_down_at_grasp_and_approach(task, model, cell):
    objects = np.array(cell.layout.objects.positions_m)
    up = np.array([0.0, 0.0, 1.0])
    expected = {
        "grasp_a": objects[0] + 0.10 * up,
        "above_a": objects[0] + 0.25 * up,
        "grasp_b": objects[1] + 0.10 * up,
        "above_b": objects[1] + 0.25 * up,
    }
    for name, q in zip(WAYPOINT_NAMES, task.waypoints_rad, strict=True):
        position, rotation = model.frame_placement(q, FLANGE_FRAME)
        np.testing.assert_allclose(position, expected[name], atol=2e-4)
        # pointing down, turned about the vertical to the object's azimuth
        azimuth = np.arctan2(position[1], position[0])
        c, s = np.cos(azimuth), np.sin(azimuth)
        turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        np.testing.assert_allclose(rotation, turn @ FLANGE_DOWN_ROTATION, atol=2e-3)
    # so joint 7 does not counter-rotate joint 1 during the transfer
    above_a, above_b = task.waypoints_rad[1], task.waypoints_rad[2]
    assert abs(above_b[6] - above_a[6]) < 1e-3


def test_path_is_closed_rests_at_the_grasps_and_stays_within_limits(task, model):
    path = task.path
    np.testing.assert_allclose(path.positions(0.0), path.positions(path.length), atol=1e-12)
    assert path.rest_indices == REST_WAYPOINTS
    q = path.positions(np.linspace(0.0, path.length, 2000))
    assert np.all(q >= model.lower_limits_rad) and np.all(q <= model.upper_limits_rad)
    # the flange never goes below the grasp height (it stays clear of the objects and table)
    heights = np.array([model.ee_position(x)[2] for x in q[::10]])
    assert heights.min() >= task.object_positions_m[:, 2].max() + 0.10 - 1e-3


@pytest.mark.parametrize(("command", "limit"), [(Regime.FULL, 1.0), (Regime.REDUCED, 0.42)])
def test_cycles_within_ee_speed_and_joint_limits(task, model, cell, command, limit):
    states = run_cycles(task, command)
    q = np.array([s.q_rad for s in states])
    qdot = np.array([s.qdot_radps for s in states])
    ee = np.array([np.linalg.norm(model.ee_velocity(a, b)) for a, b in zip(q, qdot, strict=True)])
    ee_fd = np.linalg.norm(np.diff([model.ee_position(x) for x in q], axis=0), axis=1) / DT
    assert ee.max() <= limit
    assert ee.max() >= 0.99 * limit  # full speed reaches its 1.0 m/s on the transfer
    assert ee_fd.max() <= limit
    assert np.all(np.abs(qdot) <= model.velocity_limits_radps)
    # the planned motion runs at the motion limits, which bind
    accel = np.array(cell.robot.motion_acceleration_limit_radps2)
    fd_accel = np.abs((q[2:] - 2 * q[1:-1] + q[:-2]) / DT**2)
    assert np.all(fd_accel <= accel * 1.002)
    # full speed runs at the motion limits; reduced is the same trajectory time-scaled
    # by 0.42, so its accelerations are 0.42^2 of them
    scale = 1.0 if command is Regime.FULL else 0.42**2
    assert np.max(fd_accel / accel) == pytest.approx(scale, rel=0.01)
    profile = task.timing.full if command is Regime.FULL else task.timing.reduced
    # two cycles: the motion plus two grasp dwells each
    dwell = 2 * 2 * cell.timing.grasp_dwell_s
    assert states[-1].t_s == pytest.approx(2 * profile.duration_s() + dwell, abs=8 * DT)


def test_reduced_speed_binds_on_the_task(task):
    ee = np.sqrt(task.timing.reduced.sdot_sq) * task.timing.ee_gain
    assert ee.max() == pytest.approx(0.42, rel=1e-3)


def test_the_cell_reproduces_the_methods_baselines(cell, task):
    """20 cycles: 154 s at full speed and 256 s at reduced (FACTS section 7), each within 5 %."""
    for regime, method_s in ((Regime.FULL, 154.0), (Regime.REDUCED, 256.0)):
        states = run_cycles(task, regime)  # two cycles
        twenty_s = 10 * states[-1].t_s
        assert twenty_s == pytest.approx(method_s, rel=0.05), regime
        assert twenty_s == pytest.approx(method_s, rel=0.01), regime  # the fit is closer


def test_reduced_is_the_override_of_its_speed_ratio_everywhere(task):
    a, b = task.make_executor(), task.make_executor()
    a.reset(command=Regime.REDUCED)
    b.reset(command=0.42)
    while not a.finished:
        sa, sb = a.step(), b.step()
        assert (sa.s_rad, sa.sdot_radps, sa.pass_index) == (sb.s_rad, sb.sdot_radps, sb.pass_index)
    assert b.finished


def test_the_robot_dwells_at_each_grasp_whatever_the_command(task, cell):
    executor = task.make_executor()
    executor.reset(command=Regime.FULL)
    rest = task.path.rest_s[1]  # grasp_b
    while executor.state.s_rad < rest:
        executor.step()
    arrival = executor.state.t_s
    executor.set_command(Regime.FULL)
    while executor.dwelling:
        assert executor.step().s_rad == rest
    assert executor.state.t_s - arrival == pytest.approx(cell.timing.grasp_dwell_s, abs=DT)
    assert executor.step().s_rad > rest  # and goes on


def test_full_speed_cycle_is_markedly_shorter_than_reduced(cell, model, task):
    full, reduced = task.timing.full.duration_s(), task.timing.reduced.duration_s()
    assert full == pytest.approx(0.42 * reduced, rel=1e-9)  # the time-scaled trajectory
    # with the stop limit as the motion limit (one limit for both) they hardly differ
    one = PickPlaceTask(
        model,
        cell.layout.objects.positions_m,
        full_speed_mps=1.0,
        reduced_speed_mps=0.42,
        joint_acceleration_limit_radps2=cell.robot.joint_acceleration_limit_radps2,
        cycles=1,
    )
    assert full < 0.6 * one.timing.full.duration_s()


def test_stop_from_full_on_the_transfer_is_a_category_2_stop_at_the_stop_limit(cell, task):
    stop = np.array(cell.robot.joint_acceleration_limit_radps2)
    np.testing.assert_array_equal(task.timing.stop_acceleration_limits_radps2, stop)
    executor = SpeedExecutor(task.timing, planning_time_s=0.0)
    s0 = 0.45  # just after the blend above A, on the straight transfer to above B
    executor.reset(command=Regime.FULL, s_rad=s0, sdot_radps=float(task.timing.full.sdot_max(s0)))
    executor.set_command(Regime.STOP)
    states = [executor.state]
    while executor.stopped_since_s is None:
        states.append(executor.step())
    start, final = states[0], states[-1]
    assert task.segment_at(final.s_rad) == "above_a -> above_b"
    qdot = np.array([s.qdot_radps for s in states])
    t_stop = float(np.max(np.abs(start.qdot_radps) / stop))
    assert executor.stopped_since_s == pytest.approx(t_stop, abs=1e-9)
    # every joint's velocity ramps linearly to zero; the tightest one at its stop limit
    ramp = np.maximum(1.0 - np.array([s.t_s for s in states]) / t_stop, 0.0)
    np.testing.assert_allclose(qdot, ramp[:, None] * start.qdot_radps, atol=1e-9)
    rates = np.diff(qdot[:-1], axis=0) / DT
    assert np.max(np.abs(rates) / stop) == pytest.approx(1.0)
    # it ends at rest on the planned straight line
    assert final.sdot_radps == 0.0
    np.testing.assert_allclose(final.q_rad, task.path.positions(final.s_rad), atol=1e-12)
    direction = task.path.tangents(s0)
    np.testing.assert_allclose(
        final.q_rad - start.q_rad, (final.s_rad - s0) * direction, atol=1e-12
    )


def test_cycle_counting_and_progress(task):
    states = run_cycles(task, Regime.FULL)
    total = np.array([task.total_progress(s) for s in states])
    progress = np.array([task.progress(s) for s in states])
    assert total[0] == 0.0 and total[-1] == 2.0
    assert np.all(np.diff(total) >= 0.0)
    assert np.all((progress >= 0.0) & (progress <= 1.0))
    cycles = [task.cycles_completed(s) for s in states]
    assert cycles[0] == 0 and cycles[-1] == 2
    assert sorted(set(cycles)) == [0, 1, 2]
    # progress is proportional to s: a cycle's halfway mark is the middle of the path
    middle = next(s for s in states if s.s_rad >= task.cycle_length_rad / 2)
    assert task.progress(middle) == pytest.approx(0.5, abs=0.01)


def test_construction_is_deterministic(cell, model, task):
    again = PickPlaceTask.from_cell(cell, model, cycles=2)
    np.testing.assert_array_equal(again.waypoints_rad, task.waypoints_rad)
    np.testing.assert_array_equal(again.timing.full.sdot_sq, task.timing.full.sdot_sq)


def test_cell_with_one_object_is_rejected(cell, model):
    objects = dataclasses.replace(cell.layout.objects, positions_m=((0.55, 0.0, 0.025),))
    layout = dataclasses.replace(cell.layout, objects=objects)
    with pytest.raises(ValueError, match="exactly 2 objects, got 1"):
        PickPlaceTask.from_cell(dataclasses.replace(cell, layout=layout), model)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"object_positions_m": [[0.5, 0.0, 0.0]]}, "object_positions_m"),
        ({"cycles": 0}, "cycles"),
        ({"grasp_clearance_m": -0.1}, "grasp_clearance_m"),
        ({"approach_height_m": float("nan")}, "approach_height_m"),
        ({"reduced_speed_mps": 2.0}, "reduced_speed_mps"),
        ({"motion_acceleration_limit_radps2": [1.0] * 7}, "must be <= acceleration_limits"),
    ],
)
def test_bad_task_arguments_raise(model, kwargs, message):
    args = {
        "object_positions_m": [[0.55, -0.30, 0.025], [0.55, 0.30, 0.025]],
        "full_speed_mps": 1.0,
        "reduced_speed_mps": 0.42,
        "joint_acceleration_limit_radps2": [1.5] * 7,
        "motion_acceleration_limit_radps2": [5.0] * 7,
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        PickPlaceTask(model, **args)


def test_segment_names_along_the_cycle(task):
    waypoint_s = task.path.waypoint_s
    middles = 0.5 * (waypoint_s[:-1] + waypoint_s[1:])
    names = [task.segment_at(s) for s in middles]
    assert names == [f"{a} -> {b}" for a, b in itertools.pairwise(WAYPOINT_NAMES)]
    assert task.segment_at(task.cycle_length_rad) == "above_a -> grasp_a"
