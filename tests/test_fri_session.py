"""FRI client against the controller emulator over real UDP sockets on 127.0.0.1."""

import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("google.protobuf")

import itertools

from hri_env.cell import load_cell
from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.client import CommandGuard, FriClient
from hri_env.hardware.fri.codec import COMMAND_MESSAGE_ID, FriCodec
from hri_env.hardware.fri.emulator import EmulatorConfig, FriEmulator, home_position
from hri_env.hardware.fri.faults import FaultConfig, FaultInjector
from hri_env.hardware.fri.motion import ExecutorMotion, excursion_planner
from hri_env.robot.model import RobotModel

LOOPBACK = ("127.0.0.1", 0)
JOINT = 4


@pytest.fixture(scope="module")
def cell():
    return load_cell()


@pytest.fixture(scope="module")
def model(cell):
    return RobotModel(cell.robot.urdf_path)


@pytest.fixture(scope="module")
def home(model):
    return home_position(model=model)


def make_pair(model, cell, home, *, version="2.7", period_ms=5, timeout_s=0.02, **config):
    motion = ExecutorMotion(excursion_planner(model, cell, JOINT, 0.3))
    client = FriClient(
        motion, model=model, version=version, address=LOOPBACK, receive_timeout_s=timeout_s
    )
    emulator = FriEmulator(
        client.address,
        EmulatorConfig(send_period_ms=period_ms, version=version, **config),
        model=model,
        home_q_rad=home,
    )
    return emulator, client


def exchange(emulator, client, cycles, *, reply_timeout_s=0.05):
    """Lockstep over real sockets: the emulator sends, the client answers, the emulator reads."""
    states, commands = [], []
    for _ in range(cycles):
        sent = emulator.stats.sent
        emulator.send_cycle()
        if emulator.stats.sent == sent:  # dropped: a real client just waits for the next one
            states.append(emulator.session_state)
            continue
        result = client.step()
        emulator.poll(reply_timeout_s if result.replied else 0.0, until_reply=True)
        states.append(emulator.session_state)
        if result.command_rad is not None and result.state == pb.COMMANDING_ACTIVE:
            commands.append(result.command_rad)
    return states, np.array(commands)


@pytest.mark.parametrize("version", ["1", "2.5", "2.7"])
def test_full_session_reaches_commanding_active_and_moves_the_joint(model, cell, home, version):
    emulator, client = make_pair(model, cell, home, version=version)
    with emulator, client:
        states, commands = exchange(emulator, client, 360)
        # quality rises over the 100-reply window: READY after 90 good replies
        # (states[k]: the state after cycle k; message k rates the reply to message k - 1)
        assert states[89] == pb.MONITORING_WAIT
        assert states[90] == pb.MONITORING_READY
        assert states[91] == pb.COMMANDING_WAIT
        first_active = states.index(pb.COMMANDING_ACTIVE)
        assert first_active == 91 + 9  # the tenth correct echo of the IPO position
        assert emulator.quality == pb.EXCELLENT and emulator.stats.missed == 0
        moved = commands - home
        joint = moved[:, JOINT - 1]
        assert joint.max() > 0.29  # joint 4 goes out 0.3 rad and back ...
        assert joint[int(np.argmax(joint)) :].min() < 0.01
        assert np.allclose(np.delete(moved, JOINT - 1, axis=1), 0.0)  # ... and only joint 4
        assert np.array_equal(emulator.measured_position_rad, client.last_command_rad)
        steps = np.abs(np.diff(commands, axis=0)).max(axis=0)
        assert np.all(steps <= model.velocity_limits_radps * 0.005 + 1e-12)
        assert emulator.safety_state == pb.NORMAL_OPERATION
        assert client.stats.syncs == 1 and client.anomaly is None
        assert client.stats.decode_errors == 0 and emulator.stats.decode_errors == 0


def receive_monitoring(sock, codec, count):
    messages = []
    for _ in range(count):
        data, _ = sock.recvfrom(1500)
        messages.append(codec.decode_monitoring(data))
    return messages


@pytest.mark.parametrize("version", ["1", "2.5", "2.7"])
def test_monitoring_messages_carry_every_field_a_controller_fills(model, home, version):
    codec = FriCodec(version)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(LOOPBACK)
        sock.settimeout(1.0)
        config = EmulatorConfig(send_period_ms=2, receive_multiplier=3, version=version)
        with FriEmulator(sock.getsockname(), config, model=model, home_q_rad=home) as emulator:
            for _ in range(3):
                emulator.send_cycle()
            now = time.time()
            messages = receive_monitoring(sock, codec, 3)
    assert [m.header.sequenceCounter for m in messages] == [0, 1, 2]
    m = messages[-1]
    assert m.connectionInfo.sendPeriod == 2 and m.connectionInfo.receiveMultiplier == 3
    assert m.connectionInfo.sessionState == pb.MONITORING_WAIT
    assert m.connectionInfo.quality == pb.POOR
    assert m.robotInfo.numberOfJoints == 7 and list(m.robotInfo.driveState) == [pb.ACTIVE] * 7
    assert m.robotInfo.HasField("safetyState") and m.robotInfo.HasField("controlMode")
    assert np.allclose(m.monitorData.measuredJointPosition.value, home)
    # at rest the torque is gravity: pinocchio's inverse dynamics with zero velocity
    gravity = model.inverse_dynamics(home, np.zeros(7), np.zeros(7))
    assert np.allclose(m.monitorData.measuredTorque.value, gravity)
    assert abs(m.monitorData.timestamp.sec + m.monitorData.timestamp.nanosec * 1e-9 - now) < 1.0
    assert not m.HasField("ipoData")  # only in the commanding states
    if version == "1":
        assert np.allclose(m.monitorData.commandedJointPosition.value, home)
    else:
        pose = m.monitorData.measuredCartesianPose.element
        position_m, _ = model.frame_placement(home, "iiwa_flange")
        assert np.allclose(np.array(pose[:3]) / 1000.0, position_m)
        assert abs(np.linalg.norm(pose[3:]) - 1.0) < 1e-12
        assert m.monitorData.HasField("externalForce") == (version == "2.7")


def test_receive_multiplier_gets_one_reply_per_n_messages(model, cell, home):
    emulator, client = make_pair(model, cell, home, receive_multiplier=2)
    with emulator, client:
        states, _ = exchange(emulator, client, 240)
        assert client.stats.received == 240 and client.stats.replies == 120
        assert emulator.stats.missed == 0
        assert pb.COMMANDING_ACTIVE in states


def run_to_active(emulator, client):
    states, _ = exchange(emulator, client, 150)
    assert states[-1] == pb.COMMANDING_ACTIVE


def test_quality_drop_stops_along_the_path_then_the_session_falls_back_and_resyncs(
    model, cell, home
):
    emulator, client = make_pair(model, cell, home)
    with emulator, client:
        run_to_active(emulator, client)
        _, moving = exchange(emulator, client, 20)
        assert np.abs(moving[-1] - moving[-2]).max() > 0  # moving
        emulator.set_faults(FaultConfig(drop=0.15, seed=3))
        states, stopping = exchange(emulator, client, 400, reply_timeout_s=0.01)
        assert client.anomaly == "connection quality FAIR"
        assert set(states) == {pb.COMMANDING_ACTIVE}  # FAIR: the session goes on
        # a category-2 stop along the path: only joint 4 moves, down to zero speed, no jump
        assert np.allclose(np.delete(stopping - home, JOINT - 1, axis=1), 0.0)
        speed = np.abs(np.diff(stopping[:, JOINT - 1]))
        assert speed.max() > 1e-4 and np.all(speed[-10:] == 0.0)
        assert emulator.stats.safety_stops == 0
        emulator.set_faults(FaultConfig(drop=1.0))
        states, _ = exchange(emulator, client, 60, reply_timeout_s=0.0)
        assert states[-1] == pb.MONITORING_WAIT  # POOR: the session fell back
        held = emulator.measured_position_rad
        emulator.set_faults(FaultConfig())
        states, commands = exchange(emulator, client, 150)
        assert states[-1] == pb.COMMANDING_ACTIVE
        assert client.stats.syncs == 2  # re-synchronised to the measured position
        assert np.array_equal(commands[-1], held)  # the latched stop holds the robot
        client.release()
        _, commands = exchange(emulator, client, 30)
        assert abs(commands[-1][JOINT - 1] - held[JOINT - 1]) > 0


class BadClient:
    """A hand-made client without a guard: echoes, then commands a jump."""

    def __init__(self, version):
        self.codec = FriCodec(version)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(LOOPBACK)
        self.sock.settimeout(0.5)
        self.seq = 0

    def answer(self, jump_rad=0.0, wrong_echo_rad=0.0):
        data, sender = self.sock.recvfrom(1500)
        message = self.codec.decode_monitoring(data)
        reply = self.codec.new_command()
        reply.header.messageIdentifier = COMMAND_MESSAGE_ID
        reply.header.sequenceCounter = self.seq
        reply.header.reflectedSequenceCounter = message.header.sequenceCounter
        state = message.connectionInfo.sessionState
        if state in (pb.COMMANDING_WAIT, pb.COMMANDING_ACTIVE):
            q = list(message.ipoData.jointPosition.value)
            q[0] += wrong_echo_rad if state == pb.COMMANDING_WAIT else jump_rad
            reply.commandData.jointPosition.value.extend(q)
        self.sock.sendto(self.codec.encode(reply), sender)
        self.seq += 1
        return message


def bad_exchange(emulator, bad, cycles, **answer):
    messages = []
    for _ in range(cycles):
        emulator.send_cycle()
        messages.append(bad.answer(**answer))
        emulator.poll(0.05, until_reply=True)
    return messages


def test_a_jump_beyond_the_velocity_limit_gets_a_safety_stop_on_the_wire(model, home):
    bad = BadClient("2.7")
    config = EmulatorConfig(send_period_ms=1, version="2.7", safety_ack_s=None)
    with FriEmulator(bad.sock.getsockname(), config, model=model, home_q_rad=home) as emulator:
        messages = bad_exchange(emulator, bad, 110)
        assert messages[-1].connectionInfo.sessionState == pb.COMMANDING_ACTIVE
        # within the limit: 1.71 rad/s x 1 ms = 1.71 mrad per sample
        bad_exchange(emulator, bad, 1, jump_rad=0.0017)
        assert emulator.safety_state == pb.NORMAL_OPERATION
        bad_exchange(emulator, bad, 1, jump_rad=0.01)
        assert emulator.safety_state == pb.SAFETY_STOP_LEVEL_1
        assert "joint 1" in emulator.last_safety_reason
        assert "velocity limit" in emulator.last_safety_reason
        after = bad_exchange(emulator, bad, 3)
        assert after[0].robotInfo.safetyState == pb.SAFETY_STOP_LEVEL_1
        assert after[0].connectionInfo.sessionState == pb.MONITORING_WAIT
        assert list(after[0].robotInfo.driveState) == [pb.OFF] * 7
        assert np.isclose(after[0].monitorData.measuredJointPosition.value[0], home[0] + 0.0017)
        # no commanding until acknowledged, though the quality is excellent
        assert [m.connectionInfo.sessionState for m in bad_exchange(emulator, bad, 5)] == [
            pb.MONITORING_WAIT
        ] * 5
        emulator.acknowledge_safety_stop()
        states = [m.connectionInfo.sessionState for m in bad_exchange(emulator, bad, 3)]
        assert states == [pb.MONITORING_READY, pb.COMMANDING_WAIT, pb.COMMANDING_WAIT]
    bad.sock.close()


def test_a_wrong_echo_keeps_the_session_in_commanding_wait(model, home):
    bad = BadClient("2.5")
    config = EmulatorConfig(send_period_ms=1, version="2.5")
    with FriEmulator(bad.sock.getsockname(), config, model=model, home_q_rad=home) as emulator:
        messages = bad_exchange(emulator, bad, 130, wrong_echo_rad=1e-3)
        assert messages[-1].connectionInfo.sessionState == pb.COMMANDING_WAIT
    bad.sock.close()


def test_restart_resets_the_session_and_the_client_resyncs(model, cell, home):
    emulator, client = make_pair(model, cell, home)
    with emulator, client:
        run_to_active(emulator, client)
        exchange(emulator, client, 20)
        moved = emulator.measured_position_rad
        emulator.restart()
        states, _ = exchange(emulator, client, 5)
        assert states[0] == pb.MONITORING_WAIT and emulator.quality == pb.POOR
        assert client.stats.restarts == 1
        states, commands = exchange(emulator, client, 150)
        assert states[-1] == pb.COMMANDING_ACTIVE
        assert client.stats.syncs == 2
        # the new plan starts where the robot was left, not at home
        assert np.abs(commands[0] - moved).max() < 0.01
        assert emulator.stats.safety_stops == 0


def test_duplicates_and_reordering_never_step_the_executor_twice(model, cell, home):
    faults = FaultConfig(duplicate=0.2, reorder=0.05, seed=5)
    emulator, client = make_pair(model, cell, home, faults=faults)
    with emulator, client:
        _, commands = exchange(emulator, client, 400, reply_timeout_s=0.01)
        assert client.stats.stale > 0
        assert emulator.fault_counts["duplicate"] > 0 and emulator.fault_counts["reorder"] > 0
        assert emulator.stats.safety_stops == 0
        steps = np.abs(np.diff(commands, axis=0)).max(axis=0)
        assert np.all(steps <= model.velocity_limits_radps * 0.005 + 1e-12)


def test_a_corrupt_datagram_while_commanding_stops_the_robot(model, cell, home):
    emulator, client = make_pair(model, cell, home)
    with emulator, client:
        run_to_active(emulator, client)
        emulator.set_faults(FaultConfig(corrupt=1.0))
        exchange(emulator, client, 1, reply_timeout_s=0.01)
        assert client.stats.decode_errors == 1
        assert client.anomaly.startswith("decode error: expected FRI 2.7")


def test_an_upstream_anomaly_stops_and_holds(model, cell, home):
    emulator, client = make_pair(model, cell, home)
    with emulator, client:
        run_to_active(emulator, client)
        exchange(emulator, client, 30)
        client.report_anomaly("no keypoints for 0.5 s")
        _, commands = exchange(emulator, client, 200)
        assert np.array_equal(commands[-1], commands[-50])  # stopped and holding
        assert client.anomaly == "upstream: no keypoints for 0.5 s"
        assert emulator.session_state == pb.COMMANDING_ACTIVE


def test_receive_times_out_instead_of_blocking(model, cell):
    motion = ExecutorMotion(excursion_planner(model, cell, JOINT, 0.3))
    with FriClient(motion, model=model, address=LOOPBACK, receive_timeout_s=0.05) as client:
        start = time.monotonic()
        result = client.step()
        assert result.timed_out and not result.received
        assert time.monotonic() - start < 1.0


def test_a_connected_client_ignores_other_senders(model, cell, home):
    motion = ExecutorMotion(excursion_planner(model, cell, JOINT, 0.3))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(LOOPBACK)
        controller = ("127.0.0.1", 9)  # nobody sends from there
        with FriClient(
            motion, model=model, address=LOOPBACK, controller=controller, receive_timeout_s=0.05
        ) as client:
            config = EmulatorConfig(send_period_ms=1)
            with FriEmulator(client.address, config, model=model, home_q_rad=home) as emulator:
                emulator.send_cycle()
                assert client.step().timed_out


def test_command_guard_clamps_by_hand_numbers(model):
    guard = CommandGuard(model)
    previous = np.zeros(7)
    step = model.velocity_limits_radps * 0.001
    ok, why = guard.check(previous + 0.5 * step, previous, 0.001)
    assert why is None and np.array_equal(ok, previous + 0.5 * step)
    request = previous.copy()
    request[1] = 0.01  # 10 mrad in 1 ms: 10 rad/s on joint 2 (limit 98 deg/s = 1.71 rad/s)
    sent, why = guard.check(request, previous, 0.001)
    assert why == "joint 2 step +0.010000 rad in 1 ms exceeds its velocity limit"
    assert np.isclose(sent[1], np.deg2rad(98) * 0.001)
    at_limit = model.upper_limits_rad.copy()
    sent, why = guard.check(at_limit + 1e-4, at_limit, 0.001)
    assert "beyond its limits" in why and np.array_equal(sent, at_limit)
    sent, why = guard.check(np.full(7, np.nan), previous, 0.001)
    assert "non-finite" in why and np.array_equal(sent, previous)


def test_faults_are_seeded_and_independent():
    def pattern(config):
        injector = FaultInjector(config)
        return [len(injector.outgoing(bytes([i % 256]))) for i in range(500)], injector.counts

    a = pattern(FaultConfig(drop=0.1, duplicate=0.1, seed=1))
    assert a == pattern(FaultConfig(drop=0.1, duplicate=0.1, seed=1))
    assert a != pattern(FaultConfig(drop=0.1, duplicate=0.1, seed=2))
    drops_alone = pattern(FaultConfig(drop=0.1, seed=1))[1]["drop"]
    assert drops_alone == a[1]["drop"]  # turning duplicate on does not move the drops
    injector = FaultInjector(FaultConfig(reorder=0.3, seed=7))
    out = [d for i in range(200) for d in injector.outgoing(bytes([i]))]
    assert len(out) >= 199 and len(set(out)) == len(out)  # nothing lost but the last
    inversions = [a[0] for a, b in itertools.pairwise(out) if a[0] > b[0]]
    assert len(inversions) > 0
    assert all(a[0] == b[0] + 1 for a, b in itertools.pairwise(out) if a[0] > b[0])
    with pytest.raises(ValueError, match="unknown fault 'jitter'"):
        FaultConfig.parse("jitter=0.1")
    assert FaultConfig.parse("drop=0.01, delay=0.02", seed=4) == FaultConfig(
        drop=0.01, delay=0.02, seed=4
    )


@pytest.mark.extras
def test_real_time_threads_reach_commanding_active(model, cell, home):
    emulator, client = make_pair(model, cell, home, period_ms=5, timeout_s=0.2)
    with emulator, client:
        thread = threading.Thread(target=emulator.run, args=(2.5,))
        thread.start()
        client.run(2.6)
        thread.join(timeout=5.0)
        assert not thread.is_alive()
        client.run(0.3)  # what the emulator sent last, when a busy machine let it lag
        sessions = bytes(emulator.stats.session)
        assert pb.COMMANDING_ACTIVE in sessions
        assert client.session_state == pb.IDLE  # the emulator ended with IDLE
        assert emulator.stats.replies > 250


def test_emulator_config_is_validated():
    with pytest.raises(ValueError, match="send_period_ms must be one of"):
        EmulatorConfig(send_period_ms=3)
    with pytest.raises(ValueError, match="spin_s must be in"):
        EmulatorConfig(send_period_ms=1, spin_s=0.001)
    with pytest.raises(ValueError, match="unknown FRI version"):
        EmulatorConfig(version="3")
    with pytest.raises(ValueError, match="receive_multiplier"):
        EmulatorConfig(receive_multiplier=0)
    assert EmulatorConfig(send_period_ms=5, receive_multiplier=2).sample_time_s == 0.01


def test_an_early_restart_is_recognised_by_the_counter_back_at_zero(model, cell, home):
    emulator, client = make_pair(model, cell, home)
    with emulator, client:
        exchange(emulator, client, 10)
        emulator.restart()
        exchange(emulator, client, 3)
        assert client.stats.restarts == 1 and client.stats.stale == 0
        assert client.stats.replies == 13


def test_a_client_of_another_dialect_gets_a_clean_error_and_the_session_never_opens(
    model, cell, home
):
    emulator, client = make_pair(model, cell, home, version="2.7")
    client.codec = FriCodec("2.5")  # a 2.5 client against a 2.7 controller
    with emulator, client:
        emulator.send_cycle()
        result = client.step()
        assert result.error.startswith("expected FRI 2.5 (bare datagram) monitoring message")
        assert "saw FRI 2.7 framing" in result.error
        states, _ = exchange(emulator, client, 120)
        assert set(states) == {pb.MONITORING_WAIT}
        assert emulator.stats.replies == 0 and client.stats.decode_errors == 121


@settings(max_examples=300, deadline=None)
@given(
    requested=st.lists(st.floats(-4.0, 4.0), min_size=7, max_size=7),
    previous_fraction=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
    sample_ms=st.sampled_from([1, 2, 5]),
)
def test_the_guard_never_sends_beyond_the_limits(model, requested, previous_fraction, sample_ms):
    guard = CommandGuard(model)
    lower, upper = model.lower_limits_rad, model.upper_limits_rad
    previous = lower + np.array(previous_fraction) * (upper - lower)
    dt = sample_ms / 1000.0
    sent, why = guard.check(requested, previous.tolist(), dt)
    sent = np.array(sent)
    assert np.all(sent >= lower) and np.all(sent <= upper)
    assert np.all(np.abs(sent - previous) <= model.velocity_limits_radps * dt * (1 + 1e-9) + 1e-12)
    assert (why is None) == np.array_equal(sent, requested)


@pytest.mark.parametrize("mode", [pb.TORQUE, pb.WRENCH])
@pytest.mark.parametrize("version", ["1", "2.7"])
def test_an_overlay_opened_in_another_command_mode_is_refused(model, cell, home, mode, version):
    """A robot application that opened a torque or wrench overlay: the client never moves it."""
    emulator, client = make_pair(model, cell, home, version=version, client_command_mode=mode)
    with emulator, client:
        exchange(emulator, client, 360)
        name = pb.ClientCommandMode.Name(mode)
        assert client.anomaly is not None and f"in {name} mode" in client.anomaly
        assert "joint positions only" in client.anomaly
        np.testing.assert_allclose(emulator.measured_position_rad, home, atol=1e-12)
