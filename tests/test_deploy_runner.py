"""The deploy chain over real UDP on loopback: the emulator, a simulated operator, faults.

Each run: the FRI emulator (a thread, 5 ms send period), the FRI client in a
process of its own, the simulated sensor streaming datagrams, the decisions
between them, for a few seconds. The outcome of every fault: no crash, the stop commanded within the
cell's reaction time counted in emulator samples, and no motion after the
stop has run out.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from hri_env.hardware.dry_run import DryRunConfig, dry_run, parse_keypoints
from hri_env.hardware.fri.faults import FaultConfig
from hri_env.hardware.judge_log import judge_log
from hri_env.hardware.keypoint_stream import decode, encode_binary
from hri_env.hardware.log import read_log
from hri_env.hardware.policy_worker import PolicyFailure, PolicyWorker
from hri_env.hardware.runner import SELF_TEST_DECISIONS
from hri_env.hardware.watchdogs import WatchdogConfig
from hri_env.observation import MAX_STOP_TIME_S, observation_space
from hri_env.policies import load
from hri_env.robot.command import ActionKind, Regime
from hri_env.safety.metrics import EpisodeMetrics

PERIOD_MS = 5
SAMPLE_S = PERIOD_MS / 1000.0


def _config(**changes) -> DryRunConfig:
    base = {
        "policy": "scenario5",
        "sensor": "perfect",
        "cycles": 1,
        "duration_s": 2.5,
        "send_period_ms": PERIOD_MS,
        "emulator_in_thread": True,
    }
    return DryRunConfig(**{**base, **changes})


class _Hangs:
    """A policy that answers FULL, then hangs on its ``hang_at``-th call after ``warm_up``.

    Calls count across resets: a deploy runner's start-up self-test makes
    :data:`SELF_TEST_DECISIONS` calls, then resets the policy.
    """

    name = "hangs"
    action_kind = ActionKind.DISCRETE

    def __init__(self, hang_at: int, *, raises: bool = False, warm_up: int = 0) -> None:
        self.hang_at = hang_at + warm_up
        self.raises = raises
        self.calls = 0
        self.release = threading.Event()

    def reset(self, seed=None) -> None:
        pass

    def act(self, observation):
        self.calls += 1
        if self.calls >= self.hang_at:
            if self.raises:
                raise RuntimeError("boom")
            self.release.wait(5.0)
        return Regime.FULL


def _cycles(folder):
    _, records = read_log(folder)
    return records, [r for r in records if r["k"] == "c"]


def _stop_event(records):
    return next(r for r in records if r["k"] == "e" and r["what"].startswith("stop"))


def _assert_stopped_in_time(folder, fault_t: float, cell_reaction_s: float) -> dict:
    """The stop within t_r of the fault in emulator samples; at rest once it ran out."""
    records, cycles = _cycles(folder)
    stop = _stop_event(records)
    samples = sum(1 for c in cycles if fault_t < c["t"] <= stop["t"])
    assert samples <= round(cell_reaction_s / SAMPLE_S), (samples, stop["what"])
    after = [c for c in cycles if c["t"] > stop["t"] and "sd" in c]
    assert after, "the loop went on after the stop"
    # The category-2 stop brakes along the path (well under 1 s here), then holds.
    resting = [c for c in after if c["t"] > stop["t"] + 1.0]
    assert all(c["sd"] == 0.0 for c in resting)
    # Pending from the next executor step, in force once t_calc (20 ms: 4 samples) passed.
    assert all(c["cmd"] == "stop" or "stop" in c["pend"] for c in after[1:])
    assert all(c["cmd"] == "stop" for c in after[round(0.02 / SAMPLE_S) + 2 :])
    return stop


def test_parse_keypoints():
    assert parse_keypoints("sim") == ("sim", "")
    assert parse_keypoints("sim:lean_in") == ("sim", "lean_in")
    assert parse_keypoints("udp://127.0.0.1:5005") == ("udp", "127.0.0.1:5005")
    assert parse_keypoints("replay:rec.jsonl") == ("replay", "rec.jsonl")
    with pytest.raises(ValueError, match="udp://HOST:PORT"):
        parse_keypoints("tcp://x")


def test_policy_worker_deadline_and_failures(paper_cell):
    observation = observation_space().sample()
    worker = PolicyWorker(load("scenario5", paper_cell), deadline_s=0.5)
    assert worker.decide(observation) in tuple(Regime)
    hung = _Hangs(2)
    slow = PolicyWorker(hung, deadline_s=0.05)
    assert slow.decide(observation) is Regime.FULL
    failures: list[str] = []

    def decide() -> None:
        try:
            slow.decide(observation)
        except PolicyFailure as error:
            failures.append(str(error))

    thread = threading.Thread(target=decide)
    thread.start()
    time.sleep(0.08)
    hung.release.set()
    thread.join(2.0)
    assert failures == ["policy missed its 50 ms deadline"]  # the late answer never acts
    with pytest.raises(PolicyFailure, match="deadline"):  # failed for good
        slow.decide(observation)
    with pytest.raises(PolicyFailure, match="raised RuntimeError: boom"):
        PolicyWorker(_Hangs(1, raises=True)).decide(observation)

    class Nonsense(_Hangs):
        def act(self, observation):
            return 1.5  # an override beyond [0, 1]

    with pytest.raises(PolicyFailure, match="raised ValueError"):
        PolicyWorker(Nonsense(9)).decide(observation)


@pytest.mark.extras
def test_dry_run_of_a_model_trained_under_a_shield_names_that_shield(tmp_path):
    """The shipped model carries ssm_dynamic: the run's file and summary say so."""
    pytest.importorskip("stable_baselines3")
    from hri_env.hardware.summary import summarize_log
    from hri_env.resources import POLICY_DIR

    model = str(POLICY_DIR / "ppo_shielded.zip")
    session = dry_run(_config(policy=model, duration_s=1.5), tmp_path)
    assert session.outcome.stop_reason is None, session.outcome.events
    run, _ = read_log(tmp_path)
    assert (run["policy"], run["shield"]) == ("ppo_shielded+ssm_dynamic", "ssm_dynamic")
    assert summarize_log(tmp_path)["shield"] == "ssm_dynamic"


@pytest.mark.extras
def test_dry_run_under_a_shield_sends_the_shielded_commands_and_counts_them(tmp_path):
    """full under the constant reduced policy as shield: every decision is overridden."""
    from hri_env.hardware.summary import summarize_log

    session = dry_run(_config(policy="full", shield="reduced", duration_s=1.5), tmp_path)
    assert session.outcome.stop_reason is None, session.outcome.events
    run, records = read_log(tmp_path)
    assert (run["policy"], run["shield"]) == ("full+reduced", "reduced")
    decisions = [r for r in records if r["k"] == "d"]
    assert len(decisions) >= 20
    assert all(r["cmd"] == "reduced" and r["sh"] == 1 for r in decisions)
    summary = summarize_log(tmp_path)
    assert summary["shield_interventions"] == summary["shield_decisions"] == len(decisions)
    assert summary["row"]["shield_intervention_share"] == 1.0
    assert summary["metrics"]["time_full_s"] == 0.0  # never faster than the shield


class _Reads:
    """FULL, keeping every observation; declares ``observation_keys`` unless None."""

    name = "reads"
    action_kind = ActionKind.DISCRETE

    def __init__(self, keys: frozenset[str] | None) -> None:
        if keys is not None:
            self.observation_keys = keys
        self.seen: list[dict] = []

    def reset(self, seed=None) -> None:
        self.seen.clear()

    def act(self, observation) -> Regime:
        self.seen.append(observation)
        return Regime.FULL


@pytest.mark.extras
@pytest.mark.parametrize("keys", [None, frozenset({"distances_m", "visible", "time_s"})])
def test_the_runner_skips_what_no_key_the_policy_reads_needs(tmp_path, keys):
    """A rule reads distances only: no stop data, no robot velocities (about 0.4 ms cold)."""
    policy = _Reads(keys)
    session = dry_run(_config(duration_s=1.5), tmp_path, policy=policy)
    assert session.outcome.stop_reason is None, session.outcome.events
    moving = [o for o in policy.seen if o["robot_speed_fraction"][0] > 0.2]
    assert len(moving) >= 10
    unknown_stop = [bool((o["stop_time_s"] == MAX_STOP_TIME_S).all()) for o in moving]
    robot_still = [not o["robot_closing_speed_mps"].any() for o in moving]
    if keys is None:  # reads everything: the stop data and the robot's share, as always
        assert not any(unknown_stop) and not all(robot_still)
    else:
        assert all(unknown_stop) and all(robot_still)


def test_nominal_dry_run_moves_and_is_judged(tmp_path, robot_model):
    session = dry_run(_config(), tmp_path)
    outcome = session.outcome
    assert outcome.stop_reason is None, outcome.events
    assert outcome.ended_by == "duration" and outcome.events[-1] == "ended: duration"
    assert outcome.events[0].startswith("self-test: 300 decisions")
    assert outcome.decisions >= 50  # 30 Hz for 2.5 s
    fri = outcome.fri
    assert fri is not None and fri.applied == outcome.decisions
    # Each decision reached the executor within the cell's jitter, its frame shortly before.
    assert max(fri.jitter_us) < 10_000.0 and min(fri.frame_to_command_us) > min(fri.jitter_us)
    assert len(fri.reply_us) > 200 and np.median(fri.reply_us) < 2_000.0
    _, cycles = _cycles(tmp_path)
    moving = [c for c in cycles if c.get("sd", 0.0) > 0.0]
    assert len(moving) > 50
    # The measured position is the previous command (ideal tracking): joint steps within
    # the velocity limit of one sample.
    # A cycle the loaded machine missed spans several samples, and a reply that came too
    # late is applied with the next one (the guard bounds each command against the last
    # command, not against the measured position): the limit per elapsed sample, plus one.
    q = np.array([c["q"] for c in cycles])
    step = np.abs(np.diff(q, axis=0))
    samples = np.maximum(np.round(np.diff([c["t"] for c in cycles]) / SAMPLE_S), 1.0) + 1.0
    assert (step <= robot_model.velocity_limits_radps * SAMPLE_S * samples[:, None] * 1.001).all()
    judged = judge_log(tmp_path)
    assert set(judged.metrics) >= set(EpisodeMetrics(("a",), ("hand",)).as_dict()) - {
        "min_separation_hand_m"
    }
    assert judged.metrics["unsafe_contacts"] == 0
    assert judged.metrics["time_full_s"] > 1.0
    assert len(judged.timeline) > 10


def _drop_from(first: int, seen: dict):
    def frames(index: int, data: bytes) -> list[bytes]:
        if index < first:
            return [data]
        seen.setdefault("t", time.time())
        return []

    return frames


def _frozen_from(first: int, seen: dict):
    def frames(index: int, data: bytes) -> list[bytes]:
        if index < first:
            seen["data"] = data
            return [data]
        seen.setdefault("t", time.time())
        return [seen["data"]]  # the same datagram again: a frozen pipeline

    return frames


def _delayed_from(first: int, seen: dict):
    def frames(index: int, data: bytes) -> list[bytes]:
        if index < first:
            return [data]
        seen.setdefault("t", time.time())
        frame = decode(data)  # the pipeline's latency grew by 0.2 s
        return [
            encode_binary(frame.frame, frame.t_capture_s - 0.2, frame.positions_m, frame.confidence)
        ]

    return frames


@pytest.mark.extras
@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        (_drop_from, "no keypoint frame"),
        (_frozen_from, "no keypoint frame"),
        (_delayed_from, "older than 150 ms"),
    ],
)
def test_keypoint_stream_faults_stop_in_time(tmp_path, paper_cell, fault, reason):
    seen: dict = {}
    session = dry_run(_config(), tmp_path, frame_filter=fault(30, seen))
    assert session.outcome.stop_reason is not None and reason in session.outcome.stop_reason
    _assert_stopped_in_time(tmp_path, seen["t"], paper_cell.timing.reaction_time_s)


def _mangled(index: int, data: bytes) -> list[bytes]:
    if index % 7 == 3:
        return [b"HKP1" + data[4:100]]  # truncated
    if index % 5 == 1:
        frame = decode(data)
        positions = frame.positions_m.copy()
        positions[:4] = np.nan
        return [encode_binary(frame.frame, frame.t_capture_s, positions, frame.confidence)]
    if index % 4 == 2:
        return [data, data]  # duplicated
    return [data]


@pytest.mark.extras
def test_malformed_nan_and_duplicated_frames_are_missing_not_a_stop(tmp_path):
    from hri_env.hardware.summary import summarize_log

    session = dry_run(_config(), tmp_path, frame_filter=_mangled)
    assert session.outcome.stop_reason is None, session.outcome.events
    _, cycles = _cycles(tmp_path)
    assert sum(1 for c in cycles if c.get("sd", 0.0) > 0.0) > 50
    # Every datagram counted, the truncated ones as malformed (none lost without a trace).
    received = summarize_log(tmp_path)["keypoints_received"]
    sent = session.frames_sent
    truncated = sum(1 for k in range(sent) if k % 7 == 3)
    doubled = sum(1 for k in range(sent) if k % 7 != 3 and k % 5 != 1 and k % 4 == 2)
    assert received["malformed"] == truncated > 5
    assert received["datagrams"] == sent + doubled and received["duplicates"] == doubled
    assert received["errors"]


@pytest.mark.expensive
def test_reordered_frames_are_dropped(tmp_path):
    held: list[bytes] = []

    def swap(index: int, data: bytes) -> list[bytes]:
        if index % 10 == 4:
            held.append(data)
            return []
        if index % 10 == 5 and held:
            return [data, held.pop()]  # the older one arrives after the newer
        return [data]

    session = dry_run(_config(), tmp_path, frame_filter=swap)
    assert session.outcome.stop_reason is None, session.outcome.events
    assert session.outcome.decisions >= 50


@pytest.mark.extras
def test_hanging_policy_stops_in_time(tmp_path, paper_cell):
    policy = _Hangs(40, warm_up=SELF_TEST_DECISIONS)
    seen: dict = {}
    original = policy.act

    def act(observation):
        if policy.calls + 1 >= policy.hang_at:
            seen.setdefault("t", time.time())
        return original(observation)

    policy.act = act
    session = dry_run(_config(), tmp_path, policy=policy)
    policy.release.set()
    assert "missed its 20 ms deadline" in (session.outcome.stop_reason or "")
    _assert_stopped_in_time(tmp_path, seen["t"], paper_cell.timing.reaction_time_s)


@pytest.mark.extras
def test_stop_request_stops_then_exits(tmp_path, paper_cell):
    stop = threading.Event()
    seen: dict = {}

    def later(runner, emulator):
        time.sleep(1.2)
        seen["t"] = time.time()
        stop.set()

    session = dry_run(_config(duration_s=6.0), tmp_path, during=later, stop_requested=stop)
    assert "stop requested" in (session.outcome.stop_reason or "")
    records, cycles = _cycles(tmp_path)
    stop_event = _stop_event(records)
    assert stop_event["t"] - seen["t"] < paper_cell.timing.reaction_time_s
    assert cycles[-1]["sd"] == 0.0  # exited at rest
    assert cycles[-1]["t"] - seen["t"] < 3.0  # not the full 6 s


@pytest.mark.expensive
def test_emulator_restart_holds_the_robot(tmp_path):
    def restart(runner, emulator):
        time.sleep(1.0)
        emulator.restart()

    session = dry_run(_config(duration_s=4.0), tmp_path, during=restart)
    _, cycles = _cycles(tmp_path)
    assert session.outcome.events.count("session COMMANDING_ACTIVE") == 2
    # Back in commanding after the restart the robot is off the task's home: it holds.
    last_active = [c for c in cycles if c["st"] == 4][-20:]
    assert all(c["sd"] == 0.0 for c in last_active)


@pytest.mark.expensive
@pytest.mark.parametrize(
    "faults",
    [
        FaultConfig(drop=0.02, seed=1),
        FaultConfig(reorder=0.05, duplicate=0.05, seed=2),
        FaultConfig(corrupt=0.01, seed=3),
    ],
)
def test_fri_faults_follow_the_client(tmp_path, robot_model, faults):
    session = dry_run(_config(faults=faults), tmp_path)
    _, cycles = _cycles(tmp_path)
    q = np.array([c["q"] for c in cycles])
    # Never a step beyond the guard's (a lost message: the controller saw no command) per
    # elapsed sample, plus one for a reply a loaded machine sent too late.
    step = np.abs(np.diff(q, axis=0))
    samples = np.maximum(np.round(np.diff([c["t"] for c in cycles]) / SAMPLE_S), 1.0) + 1.0
    assert (step <= robot_model.velocity_limits_radps * SAMPLE_S * samples[:, None] * 1.001).all()
    if faults.corrupt:
        assert "decode error" in (session.outcome.stop_reason or "")
    stopped = session.outcome.stop_reason
    if stopped is not None:
        records, _ = _cycles(tmp_path)
        t_stop = (
            next(r["t"] for r in records if r["k"] == "e" and "stop" in r["what"])
            if any(r["k"] == "e" and "stop" in r["what"] for r in records)
            else None
        )
        after = [c for c in cycles if t_stop is not None and c["t"] > t_stop + 1.0 and "sd" in c]
        assert all(c["sd"] == 0.0 for c in after)


def test_watchdog_config_validates():
    with pytest.raises(ValueError, match="missing_frames"):
        WatchdogConfig(missing_frames=0)
    with pytest.raises(ValueError, match="max_age_s"):
        WatchdogConfig(max_age_s=float("nan"))
    assert WatchdogConfig().missing_timeout_s == pytest.approx(0.1)


@pytest.mark.extras
def test_shadow_mode_holds_the_robot_and_logs_what_the_policy_would_do(tmp_path):
    from hri_env.hardware.summary import summarize_log

    session = dry_run(_config(policy="full", shadow=True), tmp_path)
    assert session.outcome.stop_reason is None, session.outcome.events
    run, records = read_log(tmp_path)
    assert run["shadow"] is True
    decisions = [r for r in records if r["k"] == "d"]
    assert len(decisions) >= 50 and all(r["cmd"] == "full" for r in decisions)
    active = [r for r in records if r["k"] == "c" and "sd" in r]
    assert len(active) > 200
    assert all(c["sd"] == 0.0 and c["cmd"] == "stop" for c in active)  # held at home
    q = np.array([c["q"] for c in active])
    assert np.ptp(q, axis=0).max() < 1e-9  # the client commanded the position it is at
    summary = summarize_log(tmp_path)
    assert summary["shadow"] and summary["would_command"] == {"full": 1.0}
    assert summary["frame_to_command_p99_us"] > 0.0  # the would-be commands' latency


def test_a_taken_keypoint_port_is_named(tmp_path):
    import socket

    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        with pytest.raises(OSError, match=f"keypoint port 127.0.0.1:{port}: Address already"):
            dry_run(_config(keypoints=f"udp://127.0.0.1:{port}"), tmp_path)
    finally:
        taken.close()
