"""The FRI client: the PC side of a session, what KUKA's client SDK does.

Per monitoring message (FACTS 6):

- it replies to every ``receiveMultiplier``-th one, to the sender's address (or
  only to and from a given controller address), with the reflected sequence
  counter and its own counter (0, 1, 2, ... per command sent); in IDLE it sends
  nothing;
- MONITORING_WAIT / MONITORING_READY: it monitors (1.x echoes
  ``commandedJointPosition``, 2.x sends a header-only reply);
- COMMANDING_WAIT: it echoes ``ipoData.jointPosition``;
- COMMANDING_ACTIVE: it sends the joint positions of its
  :class:`~hri_env.hardware.fri.motion.ExecutorMotion`, stepped once per sample
  time, through the command guard.

Safety behaviour:

- the receive never blocks for longer than ``receive_timeout_s``;
- the command guard never sends a position beyond the joint limits, or further
  from the previous command than the velocity limits allow in one sample time:
  such a position is clamped and counts as an anomaly;
- while commanding is possible (COMMANDING_WAIT or ACTIVE), any anomaly latches
  a category-2 stop along the path through the executor, which then holds: a
  quality below GOOD, a safety state other than NORMAL_OPERATION, a decode
  error, a receive timeout, a guard violation, or one reported from upstream
  (:meth:`FriClient.report_anomaly`: keypoints or the policy failing).
  :meth:`FriClient.release` resumes;
- when the session leaves COMMANDING_ACTIVE the controller has the robot: the
  client drops its plan and re-synchronises to the measured position before it
  may command again.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.codec import (
    COMMAND_MESSAGE_ID,
    MAX_DATAGRAM_BYTES,
    FriCodec,
    FriDecodeError,
)
from hri_env.hardware.fri.motion import ExecutorMotion
from hri_env.hardware.fri.quality import COMMANDING_STATES, QUALITY_NAMES, SESSION_STATE_NAMES
from hri_env.robot.command import SpeedCommand
from hri_env.robot.model import RobotModel

DEFAULT_PORT = 30200
_U32 = 1 << 32
_REORDER_WINDOW = 64
"""An older sequence counter within this many is a late duplicate; further back, a restart."""
_SYNC_TOLERANCE_RAD = 1e-9


@dataclass
class ClientStats:
    """What the client saw of a session."""

    received: int = 0
    replies: int = 0
    timeouts: int = 0
    decode_errors: int = 0
    stale: int = 0
    restarts: int = 0
    guard_violations: int = 0
    syncs: int = 0
    anomalies: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class StepResult:
    """The outcome of one :meth:`FriClient.step`.

    Attributes:
        received: Whether a monitoring message was received and decoded.
        state: Its FRISessionState (None without one).
        quality: Its FRIConnectionQuality (None without one).
        replied: Whether a command message was sent.
        command_rad: The joint positions sent, if any.
        timed_out: Nothing arrived within the receive timeout.
        error: The decode error, if the datagram was malformed.
        reply_us: Reception of the message to the reply sent (microseconds), if replied.
    """

    received: bool
    state: pb.FRISessionState.ValueType | None = None
    quality: int | None = None
    replied: bool = False
    command_rad: list[float] | None = None
    timed_out: bool = False
    error: str | None = None
    reply_us: float | None = None


def _max_difference(a: Any, b: Sequence[float]) -> float:
    """Largest absolute difference of two joint vectors (inf for different lengths)."""
    values = a.tolist() if isinstance(a, np.ndarray) else list(a)
    if len(values) != len(b):
        return math.inf
    return max(abs(x - y) for x, y in zip(values, b, strict=True))


class CommandGuard:
    """Keeps joint commands within the position limits and the per-sample velocity limit.

    Plain Python on 7 floats: about ten times faster than numpy at this size.

    Args:
        model: The robot (its position and velocity limits).
        slack: Relative slack on the velocity limit (floating-point noise).
    """

    def __init__(self, model: RobotModel, slack: float = 1e-9) -> None:
        self.lower: list[float] = model.lower_limits_rad.tolist()
        self.upper: list[float] = model.upper_limits_rad.tolist()
        self.velocity: list[float] = (model.velocity_limits_radps * (1.0 + slack)).tolist()

    def _within(
        self, requested: Sequence[float], previous: Sequence[float], sample_time_s: float
    ) -> bool:
        lower, upper, velocity = self.lower, self.upper, self.velocity
        for j, value in enumerate(requested):
            if not lower[j] <= value <= upper[j]:
                return False
            if abs(value - previous[j]) > velocity[j] * sample_time_s:
                return False
        return True

    def check(
        self, requested: Sequence[float], previous: Sequence[float], sample_time_s: float
    ) -> tuple[list[float], str | None]:
        """The position to send and, if ``requested`` had to be changed, why."""
        if not math.isfinite(sum(requested)):
            return list(previous), f"non-finite joint command {list(requested)}"
        if self._within(requested, previous, sample_time_s):
            return list(requested), None
        safe, why = [], None
        for j, (value, last) in enumerate(zip(requested, previous, strict=True)):
            step = self.velocity[j] * sample_time_s
            bounded = min(max(value, last - step, self.lower[j]), last + step, self.upper[j])
            if bounded != value and why is None:
                if not self.lower[j] <= value <= self.upper[j]:
                    why = f"joint {j + 1} command {value:.6f} rad beyond its limits"
                else:
                    why = (
                        f"joint {j + 1} step {value - last:+.6f} rad in "
                        f"{sample_time_s * 1000:g} ms exceeds its velocity limit"
                    )
            safe.append(bounded)
        return safe, why


class FriClient:
    """The PC side of an FRI session on a UDP socket.

    Args:
        motion: The source of joint positions in COMMANDING_ACTIVE.
        model: The robot (limits for the guard); the default URDF when omitted.
        version: FRI dialect.
        address: (host, port) to listen on (the controller sends there).
        controller: When given, connect to this (host, port): datagrams from
            elsewhere are ignored, as KUKA's client does given a hostname.
        controller_host: When given (and ``controller`` is not), datagrams from
            other hosts are ignored (the controller's port is its own choice).
        receive_timeout_s: Longest a :meth:`step` waits for a message.
    """

    def __init__(
        self,
        motion: ExecutorMotion,
        *,
        model: RobotModel | None = None,
        version: str = "2.7",
        address: tuple[str, int] = ("127.0.0.1", DEFAULT_PORT),
        controller: tuple[str, int] | None = None,
        controller_host: str | None = None,
        receive_timeout_s: float = 0.1,
    ) -> None:
        if not (math.isfinite(receive_timeout_s) and receive_timeout_s > 0.0):
            raise ValueError(f"receive_timeout_s must be > 0, got {receive_timeout_s}")
        self.motion = motion
        self.model = RobotModel() if model is None else model
        self.codec = FriCodec(version)
        self.guard = CommandGuard(self.model)
        self.stats = ClientStats()
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind(address)
        self._connected = controller is not None
        if controller is not None:
            self._socket.connect(controller)
        self.receive_timeout_s = receive_timeout_s
        self._controller_host = controller_host
        self._state: pb.FRISessionState.ValueType | None = None
        self._quality: int | None = None
        self._last_seq: int | None = None
        self._send_seq = 0
        self._counter = 0
        self._last_command: list[float] | None = None
        self._anomaly: str | None = None
        self._sample_time_s: float | None = None
        self.measured_rad: list[float] | None = None
        """The measured joint positions of the latest monitoring message."""
        self.controller_time_s: float | None = None
        """Its ``monitorData.timestamp`` (the controller's clock, seconds since the epoch)."""

    # ------------------------------------------------------------ properties

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the client listens on."""
        host, port = self._socket.getsockname()[:2]
        return host, port

    @property
    def session_state(self) -> pb.FRISessionState.ValueType | None:
        """The FRISessionState of the latest monitoring message."""
        return self._state

    @property
    def quality(self) -> int | None:
        """The FRIConnectionQuality of the latest monitoring message."""
        return self._quality

    @property
    def sample_time_s(self) -> float | None:
        """Send period x receive multiplier of the latest monitoring message."""
        return self._sample_time_s

    @property
    def anomaly(self) -> str | None:
        """The latched anomaly that stopped the robot, or None."""
        return self._anomaly

    @property
    def last_command_rad(self) -> np.ndarray | None:
        """The latest joint positions commanded in COMMANDING_ACTIVE."""
        return None if self._last_command is None else np.array(self._last_command)

    def describe(self) -> str:
        """One line: session state, quality, anomaly."""
        state = SESSION_STATE_NAMES.get(self._state, "-") if self._state is not None else "-"
        quality = QUALITY_NAMES.get(self._quality, "-") if self._quality is not None else "-"
        return f"{state} {quality}" + (f" stopped: {self._anomaly}" if self._anomaly else "")

    def prepare(self, start_rad: np.ndarray, sample_time_s: float) -> None:
        """Plan ahead from where the robot is expected to be (planning takes milliseconds).

        If the first monitoring messages report another position, the client
        plans again from that one.
        """
        self.motion.sync(np.asarray(start_rad, dtype=np.float64), sample_time_s, stopped=False)
        self._sample_time_s = sample_time_s
        self.stats.syncs += 1

    # ------------------------------------------------------------ upstream

    def set_command(self, command: SpeedCommand | str) -> None:
        """A policy's regime or override for the motion."""
        self.motion.set_command(command)

    def report_anomaly(self, reason: str) -> None:
        """Keypoints or the policy failed upstream: stop along the path and hold."""
        self._latch(f"upstream: {reason}", always=True)

    def release(self) -> None:
        """Clear a latched anomaly; the motion follows its command again."""
        self._anomaly = None
        self.motion.release()

    def _latch(self, reason: str, *, always: bool = False) -> None:
        if not (always or self._state in COMMANDING_STATES):
            return
        if self._anomaly is None:
            self._anomaly = reason
            self.stats.anomalies.append(reason)
        self.motion.stop()

    # ------------------------------------------------------------ the cycle

    def step(self, on_message: Callable[[], None] | None = None) -> StepResult:
        """Receive the next new monitoring message (at most ``receive_timeout_s``) and answer it.

        Duplicates and late (reordered) messages are skipped within the same wait.

        Args:
            on_message: Called once a new message is in, before the reply is computed
                (the latest command and the watchdogs then count for this reply).
        """
        deadline = time.monotonic() + self.receive_timeout_s
        while True:
            remaining = deadline - time.monotonic()
            try:
                if remaining <= 0.0:
                    raise TimeoutError
                self._socket.settimeout(remaining)
                if self._connected:
                    data, sender = self._socket.recv(MAX_DATAGRAM_BYTES + 1), None
                else:
                    data, sender = self._socket.recvfrom(MAX_DATAGRAM_BYTES + 1)
                    if self._controller_host is not None and sender[0] != self._controller_host:
                        continue
            except TimeoutError:
                self.stats.timeouts += 1
                self._latch(f"no monitoring message for {self.receive_timeout_s:g} s")
                return StepResult(received=False, timed_out=True)
            except ConnectionRefusedError:  # ICMP from an earlier send (connected socket)
                continue
            received_ns = time.perf_counter_ns()
            try:
                message = self.codec.decode_monitoring(data)
            except FriDecodeError as error:
                self.stats.decode_errors += 1
                self._latch(f"decode error: {error}")
                return StepResult(received=False, error=str(error))
            if not self._is_stale(message.header.sequenceCounter):
                if on_message is not None:
                    on_message()
                result = self._handle(message, sender)
                if result.replied:
                    reply_us = (time.perf_counter_ns() - received_ns) / 1000.0
                    result = replace(result, reply_us=reply_us)
                return result

    def run(self, duration_s: float) -> ClientStats:
        """Step for ``duration_s`` of wall time (a bounded loop)."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.step()
        return self.stats

    def _is_stale(self, seq: int) -> bool:
        """A duplicate or late message (skipped); a counter back at 0 or far behind: a restart."""
        if self._last_seq is None:
            return False
        if seq == 0 and self._last_seq != 0:  # a new session starts counting at 0
            self._restarted()
            return False
        behind = (self._last_seq - seq) % _U32
        if behind < _REORDER_WINDOW:  # already answered a later one
            self.stats.stale += 1
            return True
        if behind < _U32 // 2:
            self._restarted()
        return False

    def _handle(self, message: Any, sender: tuple[str, int] | None) -> StepResult:
        self._last_seq = message.header.sequenceCounter
        self.stats.received += 1
        connection = message.connectionInfo
        state, quality = connection.sessionState, connection.quality
        previous, self._state, self._quality = self._state, state, quality
        nq = self.model.nq
        measured = list(message.monitorData.measuredJointPosition.value)
        if len(measured) != nq or not math.isfinite(sum(measured)):
            self._latch(f"measured position {measured}: expected {nq} finite values")
            return StepResult(received=True, state=state, quality=quality)
        self.measured_rad = measured
        stamp = message.monitorData.timestamp
        self.controller_time_s = stamp.sec + stamp.nanosec * 1e-9
        if previous == pb.COMMANDING_ACTIVE and state != pb.COMMANDING_ACTIVE:
            self.motion.invalidate()  # the controller has the robot now
            self._last_command = None
        if state in COMMANDING_STATES:
            if quality < pb.GOOD:
                self._latch(f"connection quality {QUALITY_NAMES.get(quality, quality)}")
            if message.robotInfo.safetyState != pb.NORMAL_OPERATION:
                self._latch(f"safety state {message.robotInfo.safetyState}")
            ipo = message.ipoData
            mode, overlay = ipo.clientCommandMode, ipo.overlayType
            if (ipo.HasField("clientCommandMode") and mode != pb.POSITION) or (
                ipo.HasField("overlayType") and overlay != pb.JOINT
            ):
                self._latch(
                    f"the robot application opened a {pb.OverlayType.Name(overlay)} overlay "
                    f"in {pb.ClientCommandMode.Name(mode)} mode; this client commands joint "
                    "positions only (FRIJointOverlay, ClientCommandMode.POSITION)"
                )
        period_ms = connection.sendPeriod or 1
        multiplier = max(connection.receiveMultiplier, 1)
        self._sample_time_s = period_ms * multiplier / 1000.0
        if state != pb.COMMANDING_ACTIVE and state != pb.IDLE:
            self._resync(measured)
        if state == pb.IDLE:
            self._counter = 0
            return StepResult(received=True, state=state, quality=quality)
        self._counter += 1
        if self._counter < multiplier:
            return StepResult(received=True, state=state, quality=quality)
        self._counter = 0
        reply, command = self._reply(message, state, measured)
        self._send(reply, sender)
        return StepResult(
            received=True, state=state, quality=quality, replied=True, command_rad=command
        )

    def _restarted(self) -> None:
        """The controller restarted its session (the sequence counter went back)."""
        self.stats.restarts += 1
        self.motion.invalidate()
        self._last_command = None
        self._counter = 0

    def _resync(self, measured: list[float]) -> None:
        """Plan from the measured position unless the plan already starts there, unused."""
        start = self.motion.start_rad
        if (
            self._last_command is None
            and start is not None
            and _max_difference(start, measured) <= _SYNC_TOLERANCE_RAD
        ):
            return
        assert self._sample_time_s is not None
        start_rad = np.array(measured)
        self.motion.sync(start_rad, self._sample_time_s, stopped=self._anomaly is not None)
        self._last_command = None
        self.stats.syncs += 1

    def _reply(
        self, message: Any, state: int, measured: list[float]
    ) -> tuple[Any, list[float] | None]:
        reply = self.codec.new_command()
        header = reply.header
        header.messageIdentifier = COMMAND_MESSAGE_ID
        header.sequenceCounter = self._send_seq
        header.reflectedSequenceCounter = message.header.sequenceCounter
        command = None
        if state == pb.COMMANDING_WAIT:
            command = list(message.ipoData.jointPosition.value)
        elif state == pb.COMMANDING_ACTIVE:
            command = self._active_command(list(message.ipoData.jointPosition.value))
        elif self.codec.is_v1:
            commanded = list(message.monitorData.commandedJointPosition.value)
            command = commanded if commanded else measured
        if command is not None:
            reply.commandData.jointPosition.value.extend(command)
        return reply, command

    def _active_command(self, ipo: list[float]) -> list[float]:
        """The next executor position, through the guard."""
        assert self._sample_time_s is not None
        previous = self._last_command
        if previous is None:  # the first command of this plan: it must start at the IPO position
            start = self.motion.start_rad
            if start is None or _max_difference(start, ipo) > _SYNC_TOLERANCE_RAD:
                stopped = self._anomaly is not None
                self.motion.sync(np.array(ipo), self._sample_time_s, stopped=stopped)
                self.stats.syncs += 1
            previous = ipo
        requested = self.motion.next_position().tolist()
        command, violation = self.guard.check(requested, previous, self._sample_time_s)
        if violation is not None:
            self.stats.guard_violations += 1
            self._latch(f"command guard: {violation}")
        self._last_command = command
        return command

    def _send(self, reply: Any, sender: tuple[str, int] | None) -> None:
        data = self.codec.encode(reply)
        try:
            if sender is None:
                self._socket.send(data)
            else:
                self._socket.sendto(data, sender)
        except ConnectionRefusedError:
            return
        self._send_seq = (self._send_seq + 1) % _U32
        self.stats.replies += 1

    def close(self) -> None:
        """Close the socket."""
        self._socket.close()

    def __enter__(self) -> FriClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
