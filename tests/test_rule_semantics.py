"""Rule-policy semantics of scenarios 1-5 on synthetic observations (default cell numbers).

Default cell: S_p = 1.17 m, S_full->reduced + S_reduced->stop = 1.33 m, S_reduced->stop =
0.60 m, reach 0.8 m; radii: neck 0.25, nose/eyes/ears 0.10, arm keypoints 0.15; robot base
0.10, j3-j6 0.15, j7 0.11, ee 0.01. The robot keypoints sit 5 m apart, so a human keypoint
placed near one of them is far (> 5 m) from all the others; unplaced keypoints are not visible.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hri_env.cell import load_cell
from hri_env.observation import COLUMNS, DISTANCE_SENTINEL_M, ROWS, make_observation
from hri_env.policies import RulePolicy, load, load_policy_spec, resolve
from hri_env.robot.command import Regime

STOP, REDUCED, FULL = Regime.STOP, Regime.REDUCED, Regime.FULL
ROBOT_M = np.array([[5.0 * j, 0.0, 0.0] for j in range(len(COLUMNS))])


def obs(near: dict[str, tuple[str, float]] | None = None, time_s: float = 0.0) -> dict:
    """Human keypoint -> (robot keypoint, distance); every other human keypoint not visible."""
    human = np.full((len(ROWS), 3), np.nan)
    for keypoint, (robot, distance_m) in (near or {}).items():
        human[ROWS.index(keypoint)] = ROBOT_M[COLUMNS.index(robot)] + (0.0, distance_m, 0.0)
    zeros = np.zeros((len(COLUMNS), 3))
    return make_observation(human, np.zeros_like(human), ROBOT_M, zeros, 1.0, time_s)


def first_command(policy_name: str, near: dict[str, tuple[str, float]]) -> Regime:
    """The command of a fresh policy for one observation (the hold filter plays no part)."""
    return load(policy_name).act(obs(near))


# --- thresholds per scenario ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("policy", "near", "expected"),
    [
        # scenario 1: base only, stop below h + S_p + reach + r_base (neck: 0.25+1.17+0.8+0.10).
        ("scenario1", {"neck": ("base", 2.31)}, STOP),
        ("scenario1", {"neck": ("base", 2.33)}, FULL),
        ("scenario1", {"r_wrist": ("base", 2.21)}, STOP),  # 0.15 + 1.97 + 0.10 = 2.22
        ("scenario1", {"r_wrist": ("base", 2.23)}, FULL),
        ("scenario1", {"neck": ("j4", 0.2)}, FULL),  # moving keypoints do not count
        # scenario 2: base only; reduced below h + 2.13 + r, stop below h + 1.40 + r.
        ("scenario2", {"neck": ("base", 2.47)}, REDUCED),  # 2.48
        ("scenario2", {"neck": ("base", 2.49)}, FULL),
        ("scenario2", {"neck": ("base", 1.74)}, STOP),  # 1.75
        ("scenario2", {"neck": ("base", 1.76)}, REDUCED),
        ("scenario2", {"l_wrist": ("base", 1.64)}, STOP),  # 0.15 + 1.40 + 0.10 = 1.65
        ("scenario2", {"l_wrist": ("j6", 0.1)}, FULL),
        # scenario 3: moving keypoints, stop below h + S_p + r.
        ("scenario3", {"r_wrist": ("j4", 1.46)}, STOP),  # 0.15 + 1.17 + 0.15 = 1.47
        ("scenario3", {"r_wrist": ("j4", 1.48)}, FULL),
        ("scenario3", {"r_wrist": ("ee", 1.32)}, STOP),  # 0.15 + 1.17 + 0.01 = 1.33
        ("scenario3", {"r_wrist": ("ee", 1.34)}, FULL),
        ("scenario3", {"neck": ("base", 0.3)}, FULL),  # near the base only: nothing
        ("scenario3", {"neck": ("j2", 0.3)}, FULL),  # j2 is not a moving keypoint
        # scenario 4: the method's worked example, wrist and a 0.15 m robot keypoint.
        ("scenario4", {"r_wrist": ("j4", 1.0)}, REDUCED),
        ("scenario4", {"r_wrist": ("j4", 1.62)}, REDUCED),  # reduced below 1.63
        ("scenario4", {"r_wrist": ("j4", 1.64)}, FULL),
        ("scenario4", {"r_wrist": ("j4", 0.89)}, STOP),  # stop below 0.90
        ("scenario4", {"r_wrist": ("j4", 0.91)}, REDUCED),
        ("scenario4", {"l_elbow": ("j5", 0.7)}, STOP),
        ("scenario4", {"nose": ("j3", 0.7)}, STOP),
        ("scenario4", {"neck": ("base", 0.2)}, FULL),
        # scenario 5: any keypoint slows, only head keypoints stop.
        ("scenario5", {"r_wrist": ("j4", 1.0)}, REDUCED),
        ("scenario5", {"r_wrist": ("j4", 1.64)}, FULL),
        ("scenario5", {"r_wrist": ("j4", 0.1)}, REDUCED),
        ("scenario5", {"l_elbow": ("j5", 0.7)}, REDUCED),
        ("scenario5", {"nose": ("j3", 0.7)}, STOP),
        ("scenario5", {"nose": ("j3", 0.84)}, STOP),  # 0.10 + 0.60 + 0.15 = 0.85
        ("scenario5", {"nose": ("j3", 0.86)}, REDUCED),  # 0.10 + 1.33 + 0.15 = 1.58
        ("scenario5", {"r_ear": ("ee", 0.70)}, STOP),  # 0.10 + 0.60 + 0.01 = 0.71
        ("scenario5", {"r_ear": ("ee", 0.72)}, REDUCED),
    ],
)
def test_scenario_thresholds(policy, near, expected):
    assert first_command(policy, near) is expected


def test_the_threshold_itself_does_not_trigger():
    # distances_m < threshold, strictly: the worked example's 1.63 m and 0.90 m.
    assert first_command("scenario4", {"r_wrist": ("j4", 1.63)}) is FULL
    assert first_command("scenario4", {"r_wrist": ("j4", 0.90)}) is REDUCED


def test_most_restrictive_triggered_regime_wins():
    near = {"r_wrist": ("j4", 1.2), "nose": ("ee", 0.3), "neck": ("j6", 1.5)}
    assert first_command("scenario5", near) is STOP
    near["nose"] = ("ee", 1.2)
    assert first_command("scenario5", near) is REDUCED


def test_nothing_visible_gives_the_default_regime():
    for name in ("scenario1", "scenario2", "scenario3", "scenario4", "scenario5"):
        assert first_command(name, {}) is FULL


def test_invisible_keypoints_count_by_default_and_are_ignored_as_the_method_does():
    observation = obs({"neck": ("j4", 3.0)})
    observation["distances_m"].reshape(12, 9)[ROWS.index("r_wrist")] = (
        0.05  # a lost keypoint whose set comes within 5 cm (not visible)
    )
    assert load("scenario4").act(observation) is STOP  # on_missing = "worst"
    assert load("scenario4", on_missing="ignore").act(observation) is FULL
    observation["visible"][ROWS.index("r_wrist")] = 1
    assert load("scenario4", on_missing="ignore").act(observation) is STOP


# --- hold time -----------------------------------------------------------------------------


def run(policy: RulePolicy, steps: list[tuple[float, dict]]) -> list[Regime]:
    policy.reset()
    return [policy.act(obs(near, t)) for t, near in steps]


def test_release_waits_the_hold_time_and_restriction_is_immediate():
    policy = load("scenario4")  # hold_time_s = 1.0
    wrist_slow = {"r_wrist": ("j4", 1.0)}
    elbow_stop = {"l_elbow": ("j5", 0.5)}
    steps = [
        (0.0, {}),
        (0.1, wrist_slow),  # reduced at once
        (0.2, {}),  # gone: full only from 1.2
        (0.7, elbow_stop),  # stop at once, inside the hold
        (0.8, wrist_slow),  # reduced wanted from 0.8 -> applies at 1.8
        (1.2, {}),  # full wanted from 1.2 -> applies at 2.2
        (1.79, {}),
        (1.8, {}),
        (2.19, {}),
        (2.2, {}),
    ]
    assert run(policy, steps) == [
        FULL,
        REDUCED,
        REDUCED,
        STOP,
        STOP,
        STOP,
        STOP,
        REDUCED,
        REDUCED,
        FULL,
    ]


def test_hold_time_override_and_frame_rate_independence():
    spec = resolve(load_policy_spec("scenario3"), load_cell())
    for rate_hz in (15.0, 30.0, 90.0):
        policy = RulePolicy(spec, hold_time_s=0.25)
        times = np.arange(0, int(rate_hz)) / rate_hz
        commands = run(policy, [(t, {"neck": ("j3", 0.5)} if t == 0 else {}) for t in times])
        released = times[commands.index(FULL)]
        assert 0.25 + 1.0 / rate_hz - 1e-6 <= released <= 0.25 + 2.0 / rate_hz


def test_same_inputs_same_commands_after_reset():
    rng = np.random.default_rng(7)
    names = ["r_wrist", "nose", "l_elbow"]
    steps = [
        (0.05 * k, {names[k % 3]: (str(rng.choice(COLUMNS)), float(rng.uniform(0.0, 2.5)))})
        for k in range(60)
    ]
    policy = load("scenario5")
    assert run(policy, steps) == run(policy, steps)


# --- missing keypoints ---------------------------------------------------------------------


def test_on_missing_ignore_versus_hold():
    stop_then_gone = [(0.0, {"r_wrist": ("j4", 0.5)}), (0.1, {}), (0.99, {}), (1.0, {})]
    stop_then_gone += [(1.5, {}), (2.0, {})]
    ignore = load("scenario4", on_missing="ignore")
    hold = load("scenario4", on_missing="hold")
    # ignore: full wanted from 0.1 -> applies at 1.1.
    assert run(ignore, stop_then_gone) == [STOP, STOP, STOP, STOP, FULL, FULL]
    # hold: the lost wrist keeps stopping until 1.0 s after it was last seen; full at 2.0.
    assert run(hold, stop_then_gone) == [STOP, STOP, STOP, STOP, STOP, FULL]


def test_on_missing_hold_forgets_a_keypoint_that_reappears_far_away():
    steps = [(0.0, {"r_wrist": ("j4", 0.5)}), (0.1, {}), (0.2, {"r_wrist": ("j4", 3.0)})]
    steps += [(1.19, {}), (1.2, {})]
    assert run(load("scenario4", on_missing="hold"), steps) == [STOP, STOP, STOP, STOP, FULL]


def test_on_missing_hold_remembers_the_last_regime_of_each_keypoint():
    steps = [(0.0, {"r_wrist": ("j4", 1.2), "nose": ("j3", 3.0)}), (0.5, {"nose": ("j3", 3.0)})]
    steps += [(0.99, {}), (1.0, {}), (1.99, {}), (2.0, {})]
    # the wrist called for reduced, was last seen at 0.0: remembered until 1.0, full at 2.0.
    policy = load("scenario4", on_missing="hold")
    assert run(policy, steps) == [REDUCED, REDUCED, REDUCED, REDUCED, REDUCED, FULL]


# --- malformed observations and the NaN fail-safe -----------------------------------------


def test_nan_on_a_visible_row_is_rejected():
    observation = obs({"r_wrist": ("j4", 3.0)})
    observation["distances_m"].reshape(12, 9)[ROWS.index("r_wrist"), 2] = np.nan
    with pytest.raises(ValueError, match="NaN on a visible keypoint's row"):
        load("scenario4").act(observation)


@pytest.mark.parametrize(
    ("policy", "keypoint", "robot", "expected"),
    [
        ("scenario4", "r_wrist", "j4", STOP),  # distance 0 -> the stop rule
        ("scenario5", "r_wrist", "j4", REDUCED),  # a wrist at 0 m only slows scenario 5
        ("scenario5", "nose", "ee", STOP),
        ("scenario2", "neck", "base", STOP),
        ("scenario3", "neck", "base", FULL),  # scenario 3 never watches the base
    ],
)
def test_nan_on_a_hidden_row_counts_as_distance_zero(policy, keypoint, robot, expected):
    for on_missing in ("ignore", "hold"):
        observation = obs()
        observation["distances_m"].reshape(12, 9)[ROWS.index(keypoint), COLUMNS.index(robot)] = (
            np.nan
        )
        assert load(policy, on_missing=on_missing).act(observation) is expected


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("distances_m", np.zeros((9, 12), np.float32), r"distances_m must have shape \(108,\)"),
        ("visible", np.ones(11, np.int8), r"visible must have shape \(12,\)"),
        ("visible", np.full(12, 2, np.int8), "visible must hold 0 or 1 per keypoint"),
        ("visible", np.full(12, -1, np.int8), "visible must hold 0 or 1 per keypoint"),
        ("visible", np.ones(12), "visible must hold integers 0/1, got dtype float64"),
        ("time_s", np.zeros(2, np.float32), "time_s must hold one value"),
        ("time_s", np.array([np.nan], np.float32), "time_s must be finite"),
    ],
)
def test_malformed_observations_raise(key, value, message):
    observation = obs()
    observation[key] = value
    with pytest.raises(ValueError, match=message):
        load("scenario4").act(observation)


def test_boolean_visibility_flags_work_like_integers():
    observation = obs({"r_wrist": ("j4", 1.0), "nose": ("j3", 3.0)})
    expected = load("scenario4").act(observation)
    observation["visible"] = observation["visible"].astype(bool)
    assert load("scenario4").act(observation) is expected is REDUCED


def test_missing_key_and_time_going_back_raise():
    policy = load("scenario1")
    observation = obs()
    del observation["visible"]
    with pytest.raises(ValueError, match="observation lacks key 'visible'"):
        policy.act(observation)
    policy.act(obs(time_s=2.0))
    with pytest.raises(ValueError, match="went back"):
        policy.act(obs(time_s=1.0))


# --- properties ------------------------------------------------------------------------------

distance_matrices = st.lists(
    st.floats(0.0, DISTANCE_SENTINEL_M, width=32), min_size=108, max_size=108
).map(lambda v: np.array(v, np.float32).reshape(108))
masks = st.lists(st.booleans(), min_size=12, max_size=12).map(lambda v: np.array(v, np.int8))


def raw_obs(distances: np.ndarray, visible: np.ndarray) -> dict:
    return {
        "distances_m": distances,
        "visible": visible,
        "closing_speed_mps": np.zeros(108, np.float32),
        "robot_speed_fraction": np.ones(1, np.float32),
        "time_s": np.zeros(1, np.float32),
    }


POLICIES = {name: load(name) for name in ("scenario1", "scenario2", "scenario4", "scenario5")}


@settings(max_examples=60, deadline=None)
@given(distances=distance_matrices, visible=masks, scale=st.floats(0.0, 1.0))
def test_closer_is_never_less_restrictive(distances, visible, scale):
    for policy in POLICIES.values():
        policy.reset()
        before = policy.act(raw_obs(distances, visible))
        policy.reset()
        assert policy.act(raw_obs(distances * np.float32(scale), visible)) <= before


@settings(max_examples=60, deadline=None)
@given(distances=distance_matrices, visible=masks, row=st.integers(0, 11), col=st.integers(0, 8))
def test_nan_is_never_less_restrictive_than_any_distance(distances, visible, row, col):
    visible[row] = 0
    with_nan = distances.copy()
    with_nan.reshape(12, 9)[row, col] = np.nan
    for policy in POLICIES.values():
        policy.reset()
        clean = policy.act(raw_obs(distances, visible))
        policy.reset()
        assert policy.act(raw_obs(with_nan, visible)) <= clean
