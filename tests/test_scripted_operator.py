"""Scripted operators: speed limits, reaching, timing, determinism, validation."""

import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.human import (
    OPERATOR_NAMES,
    SCRIPTED_VARIANTS,
    Anthropometry,
    BodyModel,
    HumanState,
    NoOperator,
    Operator,
    ReplayOperator,
    ScriptedOperator,
    grasp_points,
    make_operator,
    save_recording,
)
from hri_env.human.anthropometry import REFERENCE_HEIGHT_M
from hri_env.human.replay import Recording
from hri_env.human.scripted import REACTING_VARIANTS
from hri_env.keypoints import COCO18_INDEX as K
from hri_env.robot.command import Regime
from hri_env.sim.cell_sim import CellSimulation, SimulationConfig

OBJECTS = np.array([[0.55, -0.30, 0.025], [0.55, 0.30, 0.025]])
LAYOUT = {
    "object_positions_m": OBJECTS,
    "standby_xy_m": np.array([2.6, 0.0]),
    "table_edge_x_m": 1.3,
    "floor_z_m": -0.75,
}
DT_S = 0.005
RUN_S = 60.0


def _run(variant: str, seed: int, run_s: float = RUN_S, dt_s: float = DT_S):
    if variant in REACTING_VARIANTS:
        op, t, kp, _ = run_beside_robot(variant, seed, run_s, dt_s)
        return op, t, kp
    op = ScriptedOperator(variant, **LAYOUT)
    op.reset(np.random.default_rng(seed))
    t = np.arange(0.0, run_s, dt_s)
    return op, t, np.array([op.keypoints_at(x) for x in t])


def run_beside_robot(variant: str, seed: int, run_s: float, dt_s: float):
    """A reacting variant in the paper cell beside the robot running at full speed.

    Returns the operator, the sample times, its keypoints there (asked for after the
    frame that covers them, as the cell simulation does) and the frames.
    """
    sim = CellSimulation(load_cell(), SimulationConfig(cycles=40, operator=variant))
    frames = [sim.reset(np.random.default_rng(seed))]
    t = np.arange(0.0, run_s, dt_s)
    kp = np.empty((len(t), 18, 3))
    i = 0
    while i < len(t):
        while i < len(t) and t[i] <= frames[-1].t_s:
            kp[i] = sim.operator.keypoints_at(t[i])
            i += 1
        if i < len(t):
            frames.append(sim.step(Regime.FULL))
    return sim.operator, t, kp, frames


@pytest.fixture(scope="module", params=SCRIPTED_VARIANTS)
def run(request):
    return _run(request.param, seed=11)


def _speeds(keypoints: np.ndarray, dt_s: float) -> np.ndarray:
    return np.linalg.norm(np.diff(keypoints, axis=0), axis=-1) / dt_s


def test_walking_speed_never_exceeds_1_6(run):
    op, _, kp = run
    assert len(op.visits) >= 2
    pelvis = 0.5 * (kp[:, K["r_hip"]] + kp[:, K["l_hip"]])
    assert np.linalg.norm(np.diff(pelvis, axis=0), axis=-1).max() / DT_S <= 1.6
    assert _speeds(kp[:, K["neck"]], DT_S).max() <= 1.6
    trunk_and_head = [K[n] for n in ("nose", "neck", "r_shoulder", "l_shoulder", "r_ear", "l_ear")]
    assert _speeds(kp[:, trunk_and_head], DT_S).max() <= 1.6
    # They did walk: somewhere close to the limit range, not creeping.
    assert _speeds(kp[:, K["neck"]], DT_S).max() > 0.8


def test_hand_speed_and_acceleration_stay_human(run):
    _, _, kp = run
    wrists = kp[:, [K["r_wrist"], K["l_wrist"]]]
    assert _speeds(wrists, DT_S).max() <= 2.0 + 0.01
    assert _speeds(kp[:, [K["r_elbow"], K["l_elbow"]]], DT_S).max() <= 2.0 + 0.01
    accel = np.linalg.norm(np.diff(wrists, 2, axis=0), axis=-1) / DT_S**2
    assert accel.max() <= 50.0


def test_segment_lengths_match_the_drawn_height(run):
    op, _, kp = run
    h = op.height_m
    assert 1.55 <= h <= 1.95
    sample = kp[:: len(kp) // 50]
    for side in ("r", "l"):
        upper = np.linalg.norm(
            sample[:, K[f"{side}_shoulder"]] - sample[:, K[f"{side}_elbow"]], axis=1
        )
        fore = np.linalg.norm(sample[:, K[f"{side}_elbow"]] - sample[:, K[f"{side}_wrist"]], axis=1)
        np.testing.assert_allclose(upper, 0.186 * h)
        np.testing.assert_allclose(fore, 0.146 * h)
    np.testing.assert_allclose(
        np.linalg.norm(sample[:, K["r_shoulder"]] - sample[:, K["l_shoulder"]], axis=1), 0.259 * h
    )


def test_hands_never_enter_the_table_top(run):
    """No hand capsule (body model) is below the table surface over the table's footprint."""
    op, _, kp = run
    body = BodyModel(op.height_m)
    edge_x, (y_low, y_high) = LAYOUT["table_edge_x_m"], (-0.6, 0.6)
    hands = [body.names.index("r_hand"), body.names.index("l_hand")]
    worst = np.inf
    for capsules in body.capsules_many(kp[::2]):
        for h in hands:
            a, b = capsules.start_m[h], capsules.end_m[h]
            points = a + (b - a) * np.linspace(0.0, 1.0, 11)[:, None]
            over = (points[:, 0] <= edge_x) & (points[:, 1] >= y_low) & (points[:, 1] <= y_high)
            if over.any():
                worst = min(worst, (points[over, 2] - capsules.radius_m[h]).min())
    assert worst >= -0.002
    if op.name not in ("walk_past",):
        assert worst < 0.2  # a hand did go over the table (on it, or reaching above it)


def test_legs_step_with_planted_feet_instead_of_gliding(run):
    op, _, kp = run
    body = Anthropometry(op.height_m)
    pelvis = 0.5 * (kp[:, K["r_hip"]] + kp[:, K["l_hip"]])
    walking = np.linalg.norm(np.diff(pelvis[:, :2], axis=0), axis=-1) / DT_S > 0.3
    assert walking.sum() * DT_S > 2.0
    floor_ankle_z = LAYOUT["floor_z_m"] + body.ankle_height_m
    for side in ("r", "l"):
        ankle = kp[:, K[f"{side}_ankle"]]
        speed = _speeds(ankle, DT_S)
        planted = speed < 1e-9
        # While the body walks, each foot stands still for a good share of the time ...
        assert planted[walking].mean() > 0.35
        # ... on the floor, and swings (faster than the body) the rest of the time.
        np.testing.assert_allclose(ankle[1:][planted, 2], floor_ankle_z, atol=1e-9)
        assert speed[walking].max() > 1.2 * _speeds(pelvis, DT_S)[walking].max()
        # The legs keep their lengths: the knee bends instead.
        thigh = np.linalg.norm(kp[:, K[f"{side}_hip"]] - kp[:, K[f"{side}_knee"]], axis=1)
        shank = np.linalg.norm(kp[:, K[f"{side}_knee"]] - ankle, axis=1)
        np.testing.assert_allclose(thigh, body.thigh_m, atol=1e-6)
        np.testing.assert_allclose(shank, body.shank_m, atol=1e-6)
    # The pelvis sinks by at most the gait's drop while walking.
    assert pelvis[:, 2].max() - pelvis[:, 2].min() <= 0.04 * op.height_m / REFERENCE_HEIGHT_M + 1e-9


def test_visits_are_ordered(run):
    op, _, _ = run
    previous_end = 0.0
    for visit in op.visits:
        assert (
            previous_end <= visit.start_s < visit.dwell_start_s <= visit.dwell_end_s < visit.end_s
        )
        previous_end = visit.end_s
        assert visit.variant == op.name


@pytest.mark.parametrize("seed", range(20))
def test_operator_starts_outside_the_cell(seed):
    op = ScriptedOperator("replace_object", **LAYOUT)
    op.reset(np.random.default_rng(seed))
    kp = op.keypoints_at(0.0)
    assert np.linalg.norm(kp[K["neck"]]) > 2.5
    pelvis = 0.5 * (kp[K["r_hip"]] + kp[K["l_hip"]])
    # The standby spot lies in the half-disc of radius 0.3 m behind [2.6, 0].
    offset = pelvis[:2] - LAYOUT["standby_xy_m"]
    assert np.linalg.norm(offset) <= 0.3 + 1e-12 and offset[0] >= 0.0
    # Facing the cell: the nose is nearer the robot than the neck.
    assert kp[K["nose"], 0] < kp[K["neck"], 0]


def test_replace_object_puts_the_hand_at_the_chosen_object():
    op, t, kp = _run("replace_object", seed=2, run_s=150.0, dt_s=0.02)
    body = Anthropometry(op.height_m)
    hands = grasp_points(kp, body)
    assert len(op.visits) >= 3
    chosen = set()
    previous_end = 0.0
    for visit in op.visits:
        if visit.end_s > t[-1]:
            break
        assert visit.object_index is not None
        chosen.add(visit.object_index)
        # The grasp target is the object, raised (by < 6 cm) where the hand would dip into
        # the table top.
        lift = visit.target_m - OBJECTS[visit.object_index]
        np.testing.assert_array_equal(lift[:2], 0.0)
        assert 0.0 <= lift[2] < 0.06
        hand = 0 if visit.arm == "right" else 1
        # The hand on the object's side: right hand (+y when facing the robot) for +y objects.
        assert (visit.arm == "right") == (visit.target_m[1] > 0)
        during = (t >= visit.dwell_start_s) & (t <= visit.dwell_end_s)
        assert during.any()
        error = np.linalg.norm(hands[during, hand] - visit.target_m, axis=1)
        assert error.max() < 0.03
        # While waiting before the visit the hands are far from every object.
        waiting = (t > previous_end) & (t < visit.start_s)
        assert waiting.any()
        far = np.linalg.norm(hands[waiting][:, :, None] - OBJECTS[None, None], axis=-1)
        assert far.min() > 1.0
        previous_end = visit.end_s
    assert chosen == {0, 1}


def test_lean_in_brings_the_head_over_the_table():
    op, t, kp = _run("lean_in", seed=3, run_s=40.0, dt_s=0.02)
    visit = op.visits[0]
    during = (t >= visit.dwell_start_s) & (t <= visit.dwell_end_s)
    assert (kp[during, K["nose"], 0] < LAYOUT["table_edge_x_m"]).all()
    # The trunk stays outside the table: the hips never pass the edge.
    assert (kp[:, K["r_hip"], 0] > LAYOUT["table_edge_x_m"]).all()


def test_reach_across_sweeps_the_hand_through_the_path_between_the_objects():
    op, t, kp = _run("reach_across", seed=4, run_s=40.0, dt_s=0.02)
    body = Anthropometry(op.height_m)
    visit = op.visits[0]
    hand = grasp_points(kp, body)[:, 0 if visit.arm == "right" else 1]
    visiting = (t >= visit.start_s) & (t <= visit.end_s)
    over_path = visiting & (hand[:, 0] < 0.75) & (np.abs(hand[:, 1]) < 0.3)
    assert over_path.any()
    y_over_path = hand[over_path, 1]
    assert y_over_path.min() < 0.0 < y_over_path.max()


def test_walk_past_walks_along_the_edge_without_reaching():
    op, t, kp = _run("walk_past", seed=5, run_s=40.0, dt_s=0.02)
    visit = op.visits[0]
    assert (kp[:, [K["r_wrist"], K["l_wrist"]], 0] > LAYOUT["table_edge_x_m"]).all()
    passing = (t >= visit.dwell_start_s) & (t <= visit.dwell_end_s)
    y = kp[passing, K["neck"], 1]
    assert y.min() < -0.6 and y.max() > 0.6
    assert (kp[passing, K["neck"], 0] < LAYOUT["table_edge_x_m"] + 0.7).all()


@pytest.mark.parametrize("variant", SCRIPTED_VARIANTS)
def test_same_seed_same_keypoints_bit_for_bit(variant):
    _, _, a = _run(variant, seed=7, run_s=20.0, dt_s=0.04)  # a visit or two
    _, _, b = _run(variant, seed=7, run_s=20.0, dt_s=0.04)
    assert np.array_equal(a, b)
    _, _, c = _run(variant, seed=8, run_s=20.0, dt_s=0.04)
    assert not np.array_equal(a, c)


def test_keypoints_do_not_depend_on_the_query_times_or_other_rng_users():
    a = ScriptedOperator(**LAYOUT)
    b = ScriptedOperator(**LAYOUT)
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    a.reset(rng_a)
    b.reset(rng_b)
    rng_b.normal(size=100)  # another component draws from the shared generator
    fine = np.arange(0.0, 30.0, 0.01)
    coarse = fine[::3]
    ka = [a.keypoints_at(x) for x in coarse]
    kb = [b.keypoints_at(x) for x in fine]
    for i, x in enumerate(ka):
        assert np.array_equal(x, kb[3 * i])
    # Going back in time is allowed and gives the same values.
    assert np.array_equal(a.keypoints_at(coarse[10]), ka[10])


@pytest.mark.parametrize("variant", ["replace_object", "walk_past", "handover_early"])
def test_planning_ahead_plans_once_and_keeps_the_keypoints_bit_for_bit(variant):
    lazy, ahead = ScriptedOperator(variant, **LAYOUT), ScriptedOperator(variant, **LAYOUT)
    lazy.reset(np.random.default_rng(4))
    ahead.reset(np.random.default_rng(4))
    ahead.plan_until(60.0)
    planned = ahead.visits
    assert len(planned) >= 2  # a visit every 20-30 s
    times = np.arange(0.0, 60.0, 1.0 / 30.0)
    expected = [lazy.keypoints_at(t) for t in times]
    got = [ahead.keypoints_at(t) for t in times]
    assert ahead.visits == planned  # the same objects: nothing left to plan on the frame path
    assert all(np.array_equal(a, b) for a, b in zip(got, expected, strict=True))
    assert [v.start_s for v in lazy.visits] == [v.start_s for v in planned]
    with pytest.raises(ValueError, match="t_s"):
        ahead.plan_until(math.nan)


@pytest.mark.parametrize("variant", SCRIPTED_VARIANTS)
def test_batched_keypoints_and_capsules_equal_single_ones_bit_for_bit(variant):
    single, batched = ScriptedOperator(variant, **LAYOUT), ScriptedOperator(variant, **LAYOUT)
    single.reset(np.random.default_rng(5))
    batched.reset(np.random.default_rng(5))
    times = np.arange(0.0, 40.0, 0.035)
    expected = np.array([single.keypoints_at(t) for t in times])
    chunks = [times[i : i + 32] for i in range(0, len(times), 32)]
    got = np.concatenate([batched.keypoints_at_times(chunk) for chunk in chunks])
    assert np.array_equal(got, expected)
    assert batched.keypoints_at_times([]).shape == (0, 18, 3)
    body = BodyModel(single.height_m)
    for keypoints, capsules in zip(expected[:200], body.capsules_many(got[:200]), strict=True):
        one = body.capsules(keypoints)
        assert np.array_equal(capsules.start_m, one.start_m)
        assert np.array_equal(capsules.end_m, one.end_m)
    missing = got[:3].copy()
    missing[1, K["l_elbow"]] = np.nan  # one set misses a keypoint: each on its own
    for keypoints, capsules in zip(missing, body.capsules_many(missing), strict=True):
        np.testing.assert_array_equal(capsules.end_m, body.capsules(keypoints).end_m)
    with pytest.raises(ValueError, match=r"shape \(N, 18, 3\)"):
        body.capsules_many(got[0])
    with pytest.raises(ValueError, match="t_s"):
        batched.keypoints_at_times([1.0, -1.0])


def test_reset_restarts_the_episode():
    op = ScriptedOperator("lean_in", **LAYOUT)
    op.reset(np.random.default_rng(1))
    first = [op.keypoints_at(x) for x in np.arange(0, 20, 0.1)]
    op.reset(np.random.default_rng(1))
    again = [op.keypoints_at(x) for x in np.arange(0, 20, 0.1)]
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))


def test_use_before_reset_and_bad_times_fail_clearly():
    op = ScriptedOperator(**LAYOUT)
    with pytest.raises(RuntimeError, match="reset"):
        op.keypoints_at(0.0)
    assert op.height_m == pytest.approx(1.75)
    op.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="t_s"):
        op.keypoints_at(-1.0)
    with pytest.raises(ValueError, match="t_s"):
        op.keypoints_at(math.nan)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"variant": "dance"}, "expected one of replace_object"),
        ({"variant": "none"}, "NoOperator"),
        ({"height_range_m": (1.2, 2.5)}, "height_range_m"),
        ({"walking_speed_range_mps": (1.0, 2.0)}, "walking_speed_range_mps"),
        ({"hand_speed_range_mps": (2.0, 1.5)}, "hand_speed_range_mps"),
        ({"arm_accel_max_mps2": 80.0}, "arm_accel_max_mps2"),
        ({"interval_range_s": (-1.0, 3.0)}, "interval_range_s"),
        ({"standby_xy_m": np.array([1.5, 0.0])}, "beyond the table edge"),
        ({"object_positions_m": np.zeros(3)}, r"shape \(K, 3\)"),
        ({"object_positions_m": np.array([[-0.4, 0.0, 0.025]])}, "out of reach"),
        ({"floor_z_m": 0.5}, "below table_top_z_m"),
    ],
)
def test_invalid_configuration_is_rejected(kwargs, message):
    args = {**LAYOUT, **kwargs}
    with pytest.raises(ValueError, match=message):
        ScriptedOperator(**args)


def test_make_operator_by_name_and_by_path(tmp_path):
    for name in SCRIPTED_VARIANTS:
        op = make_operator(name, **LAYOUT)
        assert isinstance(op, ScriptedOperator) and op.name == name
        assert isinstance(op, Operator)
    none = make_operator("none", **LAYOUT)
    assert isinstance(none, NoOperator) and "none" in OPERATOR_NAMES
    path = tmp_path / "walk.npz"
    save_recording(path, Recording(np.array([0.0]), np.zeros((1, 18, 3)), np.ones((1, 18))))
    replay = make_operator(str(path), **LAYOUT)
    assert isinstance(replay, ReplayOperator) and replay.name == "replay:walk.npz"
    with pytest.raises(ValueError, match="expected one of replace_object, lean_in") as info:
        make_operator("jump", **LAYOUT)
    assert "recording" in str(info.value)
    with pytest.raises(ValueError, match=r"missing\.npz"):
        make_operator(tmp_path / "missing.npz")


def test_no_operator_is_nobody():
    op = NoOperator()
    op.reset(np.random.default_rng(0))
    kp = op.keypoints_at(12.0)
    assert kp.shape == (18, 3) and np.isnan(kp).all()
    state = HumanState.of(op, BodyModel(op.height_m), 12.0)
    assert not state.present.any()
    assert np.isnan(state.body.start_m).all()


def test_human_state_bundles_keypoints_and_parts():
    op = ScriptedOperator(**LAYOUT)
    op.reset(np.random.default_rng(0))
    model = BodyModel(op.height_m)
    state = HumanState.of(op, model, 3.0)
    assert state.present.all()
    assert state.regions == model.regions
    np.testing.assert_array_equal(state.keypoints_m, op.keypoints_at(3.0))


def test_a_gait_put_into_many_skeletons_is_each_skeleton_alone():
    op = make_operator("walk_past", **LAYOUT)
    op.reset(np.random.default_rng(2))
    op.plan_until(30.0)
    gaits = [seg for seg in op._episode.schedule.segments if seg.gait is not None]
    assert gaits
    segment = gaits[0]
    s = np.linspace(0.0, 1.0, 41)
    poses = segment.start + np.outer(s, segment.delta)
    from hri_env.human.skeleton import YAW, synthesize_skeleton

    glided = synthesize_skeleton(poses, op._episode.schedule.body, LAYOUT["floor_z_m"])
    before = glided.copy()
    yaw = poses[:, YAW]
    many = segment.gait.apply_many(glided, s, yaw)
    np.testing.assert_array_equal(glided, before)  # the input is not changed
    for k in range(len(s)):
        np.testing.assert_array_equal(many[k], segment.gait.apply(glided[k], s[k], yaw[k]))
    assert not np.array_equal(many[:, K["r_ankle"]], glided[:, K["r_ankle"]])  # it stepped
