"""The FRI process and the decisions, apart: the shared slots and the FRI side's watchdogs."""

from __future__ import annotations

import math
import multiprocessing as mp
import time

import numpy as np
import pytest

from hri_env.hardware.exchange import (
    CommandRecord,
    CommandSlot,
    RobotSlot,
    decode_command,
    encode_command,
)
from hri_env.hardware.fri_process import FriLoop, FriProcess, FriSideConfig, _build
from hri_env.hardware.watchdogs import LatencyWatchdog, WatchdogConfig
from hri_env.robot.command import Regime
from hri_env.robot.motion import JointState


def test_commands_cross_as_one_float_each():
    for command in (Regime.STOP, Regime.REDUCED, Regime.FULL, 0.0, 0.35, 1.0):
        assert decode_command(encode_command(command)) == command
    assert isinstance(decode_command(encode_command(Regime.FULL)), Regime)


def test_the_slots_carry_commands_and_the_executor_state_to_another_view():
    commands = CommandSlot()
    other = CommandSlot(commands.raw)  # what the other process maps
    first = other.read()
    assert first.sequence == 0 and first.command is Regime.STOP
    assert first.frame_received_s == -math.inf and first.heartbeat_s == 0.0
    commands.frame_received(12.5)
    under_way = other.read()
    assert under_way.frame_received_s == 12.5 and math.isfinite(under_way.decision_started_s)
    commands.command(0.4, 12.6)
    done = other.read()
    assert (done.sequence, done.command, done.observed_s) == (1, 0.4, 12.6)
    assert math.isnan(done.decision_started_s) and done.heartbeat_s > 0.0

    robot = RobotSlot()
    state = JointState(
        2.0, np.arange(7.0), np.ones(7), 0.5, 0.25, 0.1, 0.9, 3, Regime.REDUCED, (Regime.STOP, 0.3)
    )
    robot.write(np.arange(7.0) * 2, np.full(7, 3.0), state, 4, False)
    read = RobotSlot(robot.raw).read()
    assert read.sequence == 1 and read.session_state == 4 and not read.off_task
    np.testing.assert_array_equal(read.measured_rad, np.arange(7.0) * 2)
    assert read.state is not None
    assert read.state.pending == (Regime.STOP, 0.3) and read.state.command is Regime.REDUCED
    np.testing.assert_array_equal(read.state.q_rad, state.q_rad)
    assert read.state.pass_index == 3 and read.state.speed_fraction == 0.9
    robot.write(np.zeros(7), np.zeros(7), None, 2, True)  # the controller holds the robot
    held = RobotSlot(robot.raw).read()
    assert held.state is None and held.off_task and held.sequence == 2


def _writer(raw, count: int) -> None:
    """Writes as fast as the FRI process could (a pause of 20 us between writes, not 5 ms)."""
    slot = RobotSlot(raw)
    for k in range(1, count + 1):
        slot.write(np.full(7, float(k)), np.full(7, float(k)), None, 1, False)
        until = time.perf_counter() + 20e-6
        while time.perf_counter() < until:
            pass


def test_a_reader_never_sees_a_torn_write_of_another_process():
    robot = RobotSlot()
    process = mp.get_context("spawn").Process(target=_writer, args=(robot.raw, 20_000))
    process.start()
    reads, last = 0, 0
    deadline = time.monotonic() + 60.0
    while process.is_alive() and time.monotonic() < deadline:
        record = robot.read()
        if record.sequence:
            # Every field of one write holds that write's number: a torn read would mix two.
            assert (record.measured_rad == record.sequence).all(), record
            assert (record.velocity_radps == record.sequence).all()
            assert record.sequence >= last
            last = record.sequence
            reads += 1
    process.join(5.0)
    assert process.exitcode == 0 and reads > 100
    assert robot.read().sequence == 20_000


def test_the_latency_watchdog_trips_on_a_p99_over_budget():
    dog = LatencyWatchdog(0.010, window=300)
    assert not any(dog.add(0.004) for _ in range(300))
    assert not any(dog.add(0.020) for _ in range(3))  # 1 % of 300: still the p99
    assert dog.add(0.020)  # the fourth: the p99 is over the budget
    assert dog.describe() == "latency p99 over the 10 ms budget: 4 of the last 300 commands later"
    unknown = LatencyWatchdog(0.010, window=100)
    assert [unknown.add(math.nan) for _ in range(2)] == [False, True]  # NaN counts as late
    for _ in range(300):  # the late ones leave the window
        dog.add(0.004)
    assert not dog.add(0.004)
    with pytest.raises(ValueError, match="budget"):
        LatencyWatchdog(0.0)
    with pytest.raises(ValueError, match="latency_window"):
        WatchdogConfig(latency_window=50)


@pytest.fixture()
def loop():
    """An FRI loop on a real client (loopback, any port), not stepped."""
    config = FriSideConfig(
        cell=None,
        cycles=1,
        send_period_ms=5,
        version="2.7",
        address=("127.0.0.1", 0),
        controller_host=None,
        watchdogs=WatchdogConfig(),
    )
    events: list = []
    built = _build(config, CommandSlot(), RobotSlot(), events.append)
    built.events = events
    yield built
    built.client.close()


def _record(now: float, **changes) -> CommandRecord:
    fields = {
        "sequence": 1,
        "command": Regime.FULL,
        "frame_received_s": now - 0.02,
        "observed_s": now - 0.01,
        "decision_started_s": math.nan,
        "heartbeat_s": now - 0.005,
    }
    return CommandRecord(**{**fields, **changes})


def test_the_fri_side_passes_a_live_decision_process(loop: FriLoop):
    now = time.perf_counter()
    loop._watch(now, _record(now))
    assert loop.client.anomaly is None


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"frame_received_s": -0.15}, "no keypoint frame for 150 ms"),  # a stale command
        ({"decision_started_s": -0.025}, "policy missed its 20 ms deadline"),
        ({"heartbeat_s": -0.2}, "decision process silent for 200 ms"),
    ],
)
def test_each_fri_side_watchdog_stops_the_robot(loop: FriLoop, changes, reason):
    now = time.perf_counter()
    record = _record(now, **{key: now + value for key, value in changes.items()})
    loop._watch(now, record)
    assert loop.client.anomaly == f"upstream: {reason}"
    assert ("event", f"stop: upstream: {reason}") in loop.events


def test_no_frame_yet_is_a_hold_not_a_stop(loop: FriLoop):
    now = time.perf_counter()
    loop._watch(now, _record(now, frame_received_s=-math.inf, sequence=0))
    assert loop.client.anomaly is None  # armed by the first frame; the robot holds till then


def test_late_commands_trip_the_latency_watchdog(loop: FriLoop):
    now = time.perf_counter()
    for k in range(1, 301):  # 7 ms from observation to the executor: within the 10 ms
        loop._apply(now, _record(now, sequence=k, observed_s=now - 0.007))
    assert loop.client.anomaly is None and loop.outcome.applied == 300
    for k in range(301, 305):  # 15 ms, four times in 300: the p99 is over
        loop._apply(now, _record(now, sequence=k, observed_s=now - 0.015))
    assert loop.client.anomaly is not None and "latency p99 over the 10 ms" in loop.client.anomaly
    assert loop.outcome.jitter_us[-1] == pytest.approx(15_000.0)


def test_a_decision_is_applied_once(loop: FriLoop):
    now = time.perf_counter()
    assert loop._apply(now, _record(now, sequence=1)) is not None
    assert loop._apply(now, _record(now, sequence=1)) is None  # the same one: nothing new
    assert loop.outcome.applied == 1


def test_a_taken_fri_port_is_named():
    import socket

    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    config = FriSideConfig(None, 1, 5, "2.7", ("127.0.0.1", port), None, WatchdogConfig())
    try:
        with pytest.raises(OSError, match=f"FRI port 127.0.0.1:{port}: Address already in use"):
            FriProcess(config)
    finally:
        taken.close()
