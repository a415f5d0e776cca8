"""envs.judging: the frame judge's inputs from ground-truth samples, and its episode metrics."""

import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.envs.judging import PART_SPEED_WINDOW_S, FrameJudge, part_speeds_mps
from hri_env.geometry import CapsuleSet
from hri_env.human.body import BodyModel
from hri_env.human.skeleton import Pose, synthesize_skeleton
from hri_env.keypoints import COCO18_INDEX
from hri_env.robot.command import Regime, regime_name
from hri_env.robot.motion import JointState
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig
from hri_env.sim.ground_truth import GroundTruth

CELL = load_cell()


@pytest.fixture(scope="module")
def sim():
    return CellSimulation(CELL, SimulationConfig(cycles=1, sensor="nominal"))


@pytest.fixture(scope="module")
def human():
    body = BodyModel(1.75)
    keypoints = synthesize_skeleton(
        Pose(pelvis_xy_m=(0.9, 0.1), yaw_rad=math.pi), body.anthropometry, CELL.layout.floor_z_m
    )
    keypoints[COCO18_INDEX["l_wrist"]] = np.nan  # the left forearm and hand are absent
    return body, body.capsules(keypoints)


def moving_state(sim, s_rad=0.9):
    """A state cruising on the full profile at ``s_rad``, with its joint velocities."""
    executor = sim.task.make_executor()
    return executor.reset(
        command=Regime.FULL, s_rad=s_rad, sdot_radps=float(sim.task.timing.full.sdot_max(s_rad))
    )


def test_reaction_time_comes_from_the_sensor_in_use(sim):
    perfect = CellSimulation(CELL, SimulationConfig(cycles=1, sensor="perfect"), model=sim.model)
    assert sim.reaction_time_s == pytest.approx(0.067 + 1 / 30)  # nominal latency + a frame
    assert perfect.reaction_time_s == pytest.approx(1 / 30)
    # + t_calc and the cell's reaction jitter
    assert FrameJudge(sim).follow_time_s == pytest.approx(0.067 + 1 / 30 + 0.02 + 0.010)


def test_every_pair_gets_its_robot_and_human_speed(sim, human):
    body, capsules = human
    state = moving_state(sim)
    truth = GroundTruth(sim.model, body.names, body.regions)
    truth.reset(0.0, state.q_rad, state.qdot_radps, capsules)
    shifted = CapsuleSet(
        capsules.names, capsules.start_m - [0.02, 0, 0], capsules.end_m - [0.02, 0, 0],
        capsules.radius_m,
    )  # fmt: skip
    (sample,) = truth.advance([0.01], [state.q_rad], [state.qdot_radps], shifted, states=[state])
    assert sample.state is state
    judge_input = FrameJudge(sim).judge_input(sample, 0.01)
    pairs = sample.pairs
    np.testing.assert_array_equal(judge_input.distance_m, pairs.distance_m)
    mask = ~np.isnan(pairs.distance_m)
    robot = judge_input.pair_speeds.robot_toward(mask)
    toward = judge_input.pair_speeds.human_toward(mask)
    for n, (i, j) in enumerate(zip(*np.nonzero(mask), strict=True)):
        velocity = sim.model.point_velocity(
            state.q_rad, state.qdot_radps, pairs.links[i], pairs.robot_point_m[i, j]
        )
        assert robot[n] == pytest.approx(velocity @ pairs.normal[i, j], abs=1e-12)
        # Every part moved 2 cm along -x in 10 ms: velocity (-2, 0, 0), toward the robot
        # (along -normal) that is 2 n_x.
        assert toward[n] == pytest.approx(2.0 * pairs.normal[i, j][0], abs=1e-9)
    absent = [body.names[j] for j in np.flatnonzero(np.isnan(pairs.distance_m).all(axis=0))]
    assert absent == ["l_forearm", "l_hand"]
    speeds = part_speeds_mps(sample)
    assert np.isnan(speeds[[body.names.index(n) for n in absent]]).all()
    assert np.nanmax(np.abs(speeds - 2.0)) < 1e-9  # each present part: 2 cm in 10 ms


def test_the_judge_input_carries_the_stop_bound_of_the_samples_state(sim, human):
    body, capsules = human
    state = moving_state(sim)
    sample = GroundTruth(sim.model, body.names, body.regions).reset(
        0.0, state.q_rad, state.qdot_radps, capsules, state=state
    )
    judge = FrameJudge(sim)
    judge_input = judge.judge_input(sample, 0.0)
    travel = sim.stop_bound.travel(state, (state.command,), judge.follow_time_s)
    np.testing.assert_array_equal(judge_input.robot_travel_m, travel.link_travel_m)
    assert judge_input.stop_time_s == travel.time_s
    assert judge_input.robot_max_point_speed_mps >= state.ee_speed_mps > 0.5
    assert np.isnan(judge_input.human_speed_mps).all()  # first sample: no speed yet


def test_a_standing_robot_needs_no_pair_speeds(sim, human):
    body, capsules = human
    state = JointState(0.0, np.zeros(7), np.zeros(7), 0.0, 0.0, 0.0, 0.0, 0)
    sample = GroundTruth(sim.model, body.names, body.regions).reset(
        0.0, np.zeros(7), np.zeros(7), capsules, state=state
    )
    judge_input = FrameJudge(sim).judge_input(sample, 0.0)
    assert judge_input.pair_speeds is None and judge_input.robot_max_point_speed_mps == 0.0
    assert not FrameJudge(sim).safety_judge.assess(judge_input).violation


def test_a_sample_without_its_state_is_refused(sim, human):
    body, capsules = human
    sample = GroundTruth(sim.model, body.names, body.regions).reset(
        0.0, np.zeros(7), np.zeros(7), capsules
    )
    with pytest.raises(ValueError, match="carry their joint state"):
        FrameJudge(sim).judge_input(sample, 0.0)


def test_frame_judge_scores_a_run_and_counts_cycles(sim):
    judge = FrameJudge(sim)
    frame = sim.reset(np.random.default_rng(3))
    judge.reset(frame)
    total = 0.0
    while not frame.finished:
        frame = sim.step(Regime.FULL)
        judgement = judge.judge(frame, "full")
        total += judgement.cost_violation
        assert len(judgement.verdicts) == len(frame.ground_truth)
    metrics = judge.finish().as_dict()
    assert metrics["cycles"] == 1
    assert metrics["task_time_s"] == pytest.approx(frame.t_s)
    assert metrics["violation_time_s"] == pytest.approx(total)
    assert judge.metrics.untracked_regions == ("pelvis", "thigh", "lower_leg")
    untracked, with_untracked = (
        metrics["violation_time_untracked_s"],
        metrics["violation_time_with_untracked_s"],
    )
    assert 0.0 <= untracked <= with_untracked <= metrics["violation_time_s"]


def test_part_speeds_are_measured_over_a_quarter_second(sim):
    # A swinging foot peaks at several m/s for ~0.1 s; the approach that matters lasts the
    # stop time, so a part's speed is its displacement over at least PART_SPEED_WINDOW_S.
    judge = FrameJudge(sim)
    frame = sim.reset(np.random.default_rng(1))
    judge.reset(frame)
    for _ in range(40):
        frame = sim.step(Regime.FULL)
        judge.judge(frame, "full")
    t_ref, body_ref = judge._reference()
    sample = frame.ground_truth[-1]
    assert sample.t_s - PART_SPEED_WINDOW_S - 1 / 30 <= t_ref <= sample.t_s - PART_SPEED_WINDOW_S
    speeds = judge.judge_input(sample, 0.0, (t_ref, body_ref)).human_speed_mps
    shift = np.maximum(
        np.linalg.norm(sample.human.start_m - body_ref.start_m, axis=1),
        np.linalg.norm(sample.human.end_m - body_ref.end_m, axis=1),
    )
    np.testing.assert_allclose(speeds, shift / (sample.t_s - t_ref), rtol=1e-12)


def closed_loop(cell=None, seed=0):
    """A 1-cycle episode under a seeded random regime schedule: per-step infos, metrics."""
    import gymnasium as gym

    env = gym.make(
        "hri_env/IiwaCell-v3", cycles=1, sensor="perfect", operator="reach_into_path", cell=cell
    )
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    action, actions, infos = 2, [], []
    while True:
        if rng.random() < 0.2:
            action = int(rng.integers(0, 3))
        _, _, terminated, truncated, info = env.step(action)
        actions.append(action)
        infos.append(info)
        if terminated or truncated:
            env.close()
            return actions, infos, info["episode_metrics"]


@pytest.fixture(scope="module")
def issued_run():
    return closed_loop()


def test_a_later_command_revises_a_sample_and_its_cost_lands_on_that_step(issued_run):
    actions, infos, metrics = issued_run
    revising = [i for i, info in enumerate(infos) if info["revised_samples"]]
    assert revising, "the schedule raises the speed near the person: some sample is revised"
    for i in revising:
        # Only a new, faster command can raise an open sample's bound.
        assert actions[i] > actions[i - 1]
        assert infos[i]["violation"]
    # Each violated sample counts once: the steps' costs add up to the episode's time.
    charged = sum(info["cost_violation"] for info in infos)
    assert charged == pytest.approx(metrics["violation_time_s"], abs=1e-9)


def test_the_any_command_mode_bounds_the_issued_one_and_never_revises(issued_run, tmp_path):
    text = CELL.path.read_text()
    assert 'urdf = "../urdf/iiwa7.urdf"' in text
    text = text.replace('urdf = "../urdf/iiwa7.urdf"', f'urdf = "{CELL.robot.urdf_path}"')
    cell = tmp_path / "any.toml"
    cell.write_text(text + '\n[judge]\ncommands = "any"\n')
    _, infos, metrics = closed_loop(cell)
    assert not any(info["revised_samples"] for info in infos)
    assert metrics["violation_time_s"] >= issued_run[2]["violation_time_s"] > 0.0


def test_each_violated_step_names_a_binding_pair_inside_its_separation(issued_run):
    _, infos, _ = issued_run
    pairs = [info["binding_pair"] for info in infos]
    assert all(p is None or len(p) == 2 for p in pairs) and any(pairs)
    own = [
        info
        for info in infos
        if info["violation"] and not info["revised_samples"]  # violated by its own samples
    ]
    assert own
    for info in own:
        assert info["binding_separation_m"] < info["binding_required_separation_m"]
    calm = [info for info in infos if not info["violation"] and info["binding_pair"]]
    assert calm and all(math.isfinite(info["binding_required_separation_m"]) for info in calm)


def test_judging_frames_of_several_cells_at_once_is_judging_each_alone():
    """judge_frames over cells of three operators = each cell's judge alone, to the bit."""
    from hri_env.envs.judging import judge_frames

    operators = ("reach_into_path", "replace_object", "walk_past")
    sims = [
        CellSimulation(CELL, SimulationConfig(cycles=1, sensor="nominal", operator=operator))
        for operator in operators
    ]
    batched, alone = [FrameJudge(sim) for sim in sims], [FrameJudge(sim) for sim in sims]
    for i, sim in enumerate(sims):
        frame = sim.reset(np.random.default_rng(i))
        batched[i].reset(frame)
        alone[i].reset(frame)
    rng = np.random.default_rng(5)
    regimes = (Regime.STOP, Regime.REDUCED, Regime.FULL)
    violations = 0
    for _ in range(150):
        commands = [regimes[int(k)] for k in rng.integers(0, 3, len(sims))]
        frames = [sim.step(command) for sim, command in zip(sims, commands, strict=True)]
        names = [regime_name(command) for command in commands]
        together = judge_frames(batched, frames, names)
        for judge, frame, name, judgement in zip(alone, frames, names, together, strict=True):
            single = judge.judge(frame, name)
            assert (judgement.cost, judgement.revised, judgement.unsafe_contacts) == (
                single.cost, single.revised, single.unsafe_contacts,
            )  # fmt: skip
            for ours, theirs in zip(judgement.verdicts, single.verdicts, strict=True):
                violations += ours.violation
                for field in ("required_separation_m", "separation_margin_m", "violating_pairs"):
                    assert getattr(ours, field).tobytes() == getattr(theirs, field).tobytes()
                assert ours.relative_speed_mps.tobytes() == theirs.relative_speed_mps.tobytes()
    assert violations > 0, "the random regimes drive some cell into a violation"
    for ours, theirs in zip(batched, alone, strict=True):
        assert ours.finish().as_dict() == theirs.finish().as_dict()
