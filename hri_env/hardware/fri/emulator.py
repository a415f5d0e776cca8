"""A KUKA controller emulator: the robot side of an FRI session over real UDP.

It does what the Sunrise controller does for a client, as far as FACTS 6 and
docs/hardware.md describe it:

- every send period it sends a monitoring message from a socket of its own to
  the client's address, with every field a controller fills (header, robot
  info, measured/commanded positions and torques, connection info with
  sendPeriod and receiveMultiplier, IPO data in the commanding states,
  timestamps; Cartesian pose and redundancy in 2.x, external force in 2.7);
- it rates the client's replies (:mod:`~hri_env.hardware.fri.quality`) and runs
  the session state machine: MONITORING_WAIT -> MONITORING_READY when the
  quality reaches GOOD, -> COMMANDING_WAIT when commanding opens (by itself,
  as an application that starts a joint-position overlay, or on request), ->
  COMMANDING_ACTIVE after ``echo_cycles`` replies that echo the IPO position;
  back to MONITORING_WAIT when the quality is POOR (or below GOOD before
  commanding); IDLE on :meth:`FriEmulator.stop`;
- in COMMANDING_ACTIVE it moves the simulated robot to each commanded joint
  position; a command beyond the position limits, not finite, or further from
  the previous one than the velocity limits allow in one sample time is
  answered with a safety stop: ``robotInfo.safetyState`` SAFETY_STOP_LEVEL_1,
  drives OFF, the session dropped to MONITORING_WAIT and the robot held where it
  was, until the stop is acknowledged (by :meth:`FriEmulator.acknowledge_safety_stop`
  or after ``safety_ack_s``);
- the torques are pinocchio's inverse dynamics of the measured motion.

It never sends a malformed message unless the ``corrupt`` fault is on.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.codec import (
    MAX_DATAGRAM_BYTES,
    MONITORING_MESSAGE_ID,
    Dialect,
    FriCodec,
    FriDecodeError,
)
from hri_env.hardware.fri.faults import FaultConfig, FaultInjector
from hri_env.hardware.fri.quality import DEFAULT_WINDOW, QualityMeter
from hri_env.robot.model import FLANGE_FRAME, RobotModel

SEND_PERIODS_MS: tuple[int, ...] = (1, 2, 5, 10)
"""Send periods the emulator offers (the controller's typical ones)."""

DEFAULT_SEND_PERIOD_MS = 5
"""The fastest send period the Python client held on the shared project machine under
default scheduling (2 ms needs SCHED_FIFO; docs/hardware.md has the figures)."""

DEFAULT_CLIENT_ADDRESS: tuple[str, int] = ("127.0.0.1", 30200)

_HISTORY = 4096
"""Send times kept per sequence counter (ring buffer) for the reply times."""
_U32 = 1 << 32


def _newer(a: int, b: int) -> bool:
    """Whether sequence counter ``a`` comes after ``b`` (serial-number arithmetic, mod 2^32)."""
    return 0 < (a - b) % _U32 < _U32 // 2


@dataclass(frozen=True)
class EmulatorConfig:
    """How the emulated controller runs a session.

    Attributes:
        send_period_ms: Send period (1, 2, 5 or 10 ms).
        receive_multiplier: The client answers every n-th message.
        version: FRI dialect (``"1"``, ``"2.5"``, ``"2.7"``).
        auto_command: Open commanding by itself once the quality is GOOD.
        quality_window: Expected replies the quality is rated over.
        echo_cycles: Correct IPO echoes that make COMMANDING_WAIT -> ACTIVE.
        echo_tolerance_rad: Largest joint difference of a correct echo.
        safety_ack_s: A safety stop is acknowledged after this long; None: only
            by :meth:`FriEmulator.acknowledge_safety_stop`.
        velocity_tolerance: Relative slack on the velocity limits before a jump
            counts (1e-6: floating-point noise only).
        operation_mode: ``robotInfo.operationMode`` (an OperationMode value).
        client_command_mode: The overlay's ClientCommandMode the robot application
            opened (POSITION: a joint position overlay, what the project's client
            commands; TORQUE or WRENCH: an application it must refuse).
        faults: Fault injection on the outgoing datagrams.
        spin_s: In :meth:`FriEmulator.run`, busy-poll this long after each send for
            the reply instead of sleeping in ``select`` (a real controller's RTOS
            wakes in microseconds, a Python process in tens of them; spinning keeps
            the emulator's own wake-up out of the reply times). 0: never spin.
    """

    send_period_ms: int = DEFAULT_SEND_PERIOD_MS
    receive_multiplier: int = 1
    version: str = "2.7"
    auto_command: bool = True
    quality_window: int = DEFAULT_WINDOW
    echo_cycles: int = 10
    echo_tolerance_rad: float = 1e-6
    safety_ack_s: float | None = 1.0
    velocity_tolerance: float = 1e-6
    operation_mode: int = pb.AUTOMATIC_MODE
    client_command_mode: int = pb.POSITION
    faults: FaultConfig = field(default_factory=FaultConfig)
    spin_s: float = 0.0

    def __post_init__(self) -> None:
        if self.send_period_ms not in SEND_PERIODS_MS:
            raise ValueError(
                f"send_period_ms must be one of {SEND_PERIODS_MS}, got {self.send_period_ms!r}"
            )
        if not (isinstance(self.receive_multiplier, int) and 1 <= self.receive_multiplier <= 10):
            raise ValueError(f"receive_multiplier must be in 1..10, got {self.receive_multiplier}")
        Dialect.parse(self.version)
        if not (isinstance(self.echo_cycles, int) and self.echo_cycles >= 1):
            raise ValueError(f"echo_cycles must be an integer >= 1, got {self.echo_cycles!r}")
        if self.safety_ack_s is not None and not self.safety_ack_s >= 0.0:
            raise ValueError(f"safety_ack_s must be >= 0 or None, got {self.safety_ack_s}")
        if not 0.0 <= self.spin_s < self.send_period_ms / 1000.0:
            raise ValueError(f"spin_s must be in [0, send period), got {self.spin_s}")

    @property
    def sample_time_s(self) -> float:
        """Time between two commands: send period times receive multiplier."""
        return self.send_period_ms * self.receive_multiplier / 1000.0


@dataclass
class EmulatorStats:
    """What the emulator measured of a session.

    Attributes:
        sent: Monitoring messages sent (faults included).
        replies: Replies processed (the first per reflected sequence counter).
        reply_time_s: Reply time of each of them: reception minus sending of
            the monitoring message it reflects.
        missed: Expected replies that did not arrive before the next message
            went out (while a session was open).
        missed_at: Per send, 1 when it found the reply it rated missing, else 0.
        quality: FRIConnectionQuality at each send.
        session: FRISessionState at each send.
        ignored: Replies ignored as stale or duplicate.
        decode_errors: Datagrams that did not decode.
        send_late_s: How late each send was against its schedule (run() only).
        safety_stops: Safety stops triggered.
    """

    sent: int = 0
    replies: int = 0
    reply_time_s: array = field(default_factory=lambda: array("d"))
    missed: int = 0
    missed_at: bytearray = field(default_factory=bytearray)
    quality: bytearray = field(default_factory=bytearray)
    session: bytearray = field(default_factory=bytearray)
    ignored: int = 0
    decode_errors: int = 0
    send_late_s: array = field(default_factory=lambda: array("d"))
    safety_stops: int = 0

    def late_sends(self, threshold_s: float) -> int:
        """Sends more than ``threshold_s`` behind their schedule.

        The emulator's own lateness (a busy machine delayed it), apart from the client's
        late replies (:attr:`missed`).
        """
        return sum(1 for late in self.send_late_s if late > threshold_s)


class FriEmulator:
    """The controller side of an FRI session on a UDP socket of its own.

    Drive it cycle by cycle (:meth:`send_cycle`, then :meth:`poll`) or in real
    time (:meth:`run`).

    Args:
        client_address: (host, port) the monitoring messages go to.
        config: Session settings.
        model: Robot model (limits, inverse dynamics, flange pose); the default URDF
            when omitted.
        home_q_rad: Start position of the simulated robot (the task's home pose,
            :func:`home_position`); the middle of the joint ranges when omitted.
        bind_host: Address of the emulator's own socket (any free port).
    """

    # The session's state, set by _start_session (from __init__ and restart).
    _session: pb.FRISessionState.ValueType
    _safety: pb.SafetyState.ValueType
    _safety_until: float | None
    _last_reflected: int | None

    def __init__(
        self,
        client_address: tuple[str, int] = DEFAULT_CLIENT_ADDRESS,
        config: EmulatorConfig | None = None,
        *,
        model: RobotModel | None = None,
        home_q_rad: ArrayLike | None = None,
        bind_host: str = "127.0.0.1",
    ) -> None:
        self.config = config = EmulatorConfig() if config is None else config
        self.codec = FriCodec(config.version)
        self.model = RobotModel() if model is None else model
        self.client_address = client_address
        nq = self.model.nq
        home = (
            0.5 * (self.model.lower_limits_rad + self.model.upper_limits_rad)
            if home_q_rad is None
            else np.array(home_q_rad, dtype=np.float64)
        )
        if home.shape != (nq,) or not self._within_limits(home):
            raise ValueError(f"home_q_rad must be {nq} positions within the joint limits")
        self._lower = self.model.lower_limits_rad.tolist()
        self._upper = self.model.upper_limits_rad.tolist()
        self._max_step = [
            v * config.sample_time_s * (1.0 + config.velocity_tolerance) + 1e-12
            for v in self.model.velocity_limits_radps.tolist()
        ]
        self._period_s = config.send_period_ms / 1000.0
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind((bind_host, 0))
        self._socket.setblocking(False)
        self._faults = FaultInjector(config.faults)
        self._quality = QualityMeter(config.quality_window)
        self._lock = threading.Lock()
        self.stats = EmulatorStats()
        self.last_safety_reason: str | None = None
        self._q_measured = home.copy()
        self._q_previous = home.copy()
        self._qdot = np.zeros(nq)
        self._qddot = np.zeros(nq)
        self._sent_ns = [0] * _HISTORY
        self._pose_cache: dict[bytes, list[float]] = {}
        self._cycle = 0
        self._stopped = False
        self._start_session()

    # ------------------------------------------------------------ properties

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) of the emulator's socket."""
        host, port = self._socket.getsockname()[:2]
        return host, port

    @property
    def session_state(self) -> int:
        """The FRISessionState the next message reports."""
        return self._session

    @property
    def quality(self) -> int:
        """The current FRIConnectionQuality."""
        return self._quality.quality

    @property
    def safety_state(self) -> int:
        """The SafetyState on the wire."""
        return self._safety

    @property
    def measured_position_rad(self) -> np.ndarray:
        """The simulated robot's joint positions."""
        return self._q_measured.copy()

    @property
    def ipo_position_rad(self) -> np.ndarray:
        """The IPO position (where the controller holds the robot)."""
        return self._q_held.copy()

    @property
    def fault_counts(self) -> dict[str, int]:
        """How often each injected fault struck."""
        return dict(self._faults.counts)

    # ------------------------------------------------------------ requests

    def request_commanding(self) -> None:
        """Open commanding at the next chance (with ``auto_command`` off)."""
        with self._lock:
            self._commanding_requested = True

    def end_commanding(self) -> None:
        """Close commanding as the application would: back to MONITORING_READY."""
        with self._lock:
            self._commanding_requested = False
            if self._session in (pb.COMMANDING_WAIT, pb.COMMANDING_ACTIVE):
                self._drop_to(pb.MONITORING_READY)

    def acknowledge_safety_stop(self) -> None:
        """Acknowledge a safety stop (the drives come back, commanding may reopen)."""
        with self._lock:
            self._safety = pb.NORMAL_OPERATION
            self._safety_until = None

    def restart(self) -> None:
        """Restart the FRI session as a controller does: counter 0, MONITORING_WAIT, POOR."""
        with self._lock:
            self._start_session()

    def set_faults(self, faults: FaultConfig) -> None:
        """Inject other faults from now on (fresh generators from ``faults.seed``)."""
        with self._lock:
            self._faults = FaultInjector(faults)

    def stop(self) -> None:
        """End the session: one IDLE message, then the emulator sends nothing."""
        with self._lock:
            if self._stopped:
                return
            self._drop_to(pb.IDLE)
            self._send(self.codec.encode(self._compose()))
            self._stopped = True

    def close(self) -> None:
        """Close the socket."""
        self._socket.close()

    def __enter__(self) -> FriEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ session

    def _start_session(self) -> None:
        """A fresh FRI session: sequence 0, MONITORING_WAIT, quality POOR."""
        self._seq = 0
        self._client_seq = 0
        self._last_reflected = None
        self._session = pb.MONITORING_WAIT
        self._quality.reset()
        self._commanding_requested = False
        self._echo_count = 0
        self._q_held = self._q_measured.copy()
        self._q_commanded = self._q_measured.copy()
        self._safety = pb.NORMAL_OPERATION
        self._safety_until = None

    def _drop_to(self, state: pb.FRISessionState.ValueType) -> None:
        """Leave commanding: the controller takes the robot where it is."""
        self._session = state
        self._echo_count = 0
        self._q_held = self._q_measured.copy()
        self._q_commanded = self._q_measured.copy()
        if not self.config.auto_command:
            self._commanding_requested = False

    def _safety_stop(self, reason: str) -> None:
        self._safety = pb.SAFETY_STOP_LEVEL_1
        ack = self.config.safety_ack_s
        self._safety_until = None if ack is None else time.monotonic() + ack
        self.last_safety_reason = reason
        self.stats.safety_stops += 1
        self._drop_to(pb.MONITORING_WAIT)

    def _advance_session(self, quality: int) -> None:
        """One step of the session state machine, at a send."""
        if self._safety_until is not None and time.monotonic() >= self._safety_until:
            self._safety = pb.NORMAL_OPERATION
            self._safety_until = None
        state = self._session
        safe = self._safety == pb.NORMAL_OPERATION
        if state == pb.MONITORING_WAIT:
            if quality >= pb.GOOD and safe:
                self._session = pb.MONITORING_READY
        elif state == pb.MONITORING_READY:
            if quality < pb.GOOD or not safe:
                self._session = pb.MONITORING_WAIT
            elif self.config.auto_command or self._commanding_requested:
                self._session = pb.COMMANDING_WAIT
                self._echo_count = 0
                self._q_held = self._q_measured.copy()
                self._q_commanded = self._q_measured.copy()
        elif state in (pb.COMMANDING_WAIT, pb.COMMANDING_ACTIVE) and quality == pb.POOR:
            self._drop_to(pb.MONITORING_WAIT)

    # ------------------------------------------------------------ sending

    def send_cycle(self) -> None:
        """One send period: rate the last reply, advance the session, send a message."""
        with self._lock:
            if self._stopped:
                return
            missed = False
            if self._faults.restart_now():
                self._start_session()
            elif self._seq > 0 and self._seq % self.config.receive_multiplier == 0:
                last = (self._seq - 1) % _U32
                good = self._last_reflected is not None and (
                    (last - self._last_reflected) % _U32 < self.config.receive_multiplier
                )
                missed = not good
                self.stats.missed += missed
                self._quality.record(good)
            self.stats.missed_at.append(missed)
            self._update_motion()
            self._advance_session(self._quality.quality)
            message = self._compose()
            self.stats.quality.append(self._quality.quality)
            self.stats.session.append(self._session)
            for datagram in self._faults.outgoing(self.codec.encode(message)):
                self._send(datagram)
            self._sent_ns[self._seq % _HISTORY] = time.perf_counter_ns()
            self._seq = (self._seq + 1) % _U32
            self._cycle += 1

    def _send(self, datagram: bytes) -> None:
        try:
            self._socket.sendto(datagram, self.client_address)
        except (BlockingIOError, ConnectionRefusedError):
            return  # nobody listening yet (ICMP port unreachable), or a full buffer
        self.stats.sent += 1

    def _update_motion(self) -> None:
        """Measured velocity and acceleration over the last send period (backward differences)."""
        qdot = (self._q_measured - self._q_previous) / self._period_s
        self._qddot = (qdot - self._qdot) / self._period_s
        self._qdot = qdot
        self._q_previous = self._q_measured.copy()

    def _compose(self) -> Any:
        codec, message = self.codec, self.codec.new_monitoring()
        header = message.header
        header.messageIdentifier = MONITORING_MESSAGE_ID
        header.sequenceCounter = self._seq
        header.reflectedSequenceCounter = self._client_seq
        nq = self.model.nq
        info = message.robotInfo
        info.numberOfJoints = nq
        info.safetyState = self._safety
        drive = pb.ACTIVE if self._safety == pb.NORMAL_OPERATION else pb.OFF
        info.driveState.extend([drive] * nq)
        info.operationMode = self.config.operation_mode
        info.controlMode = pb.POSITION_CONTROLMODE
        q = self._q_measured
        torque = self.model.inverse_dynamics(q, self._qdot, self._qddot).tolist()
        monitor = message.monitorData
        monitor.measuredJointPosition.value.extend(q.tolist())
        monitor.measuredTorque.value.extend(torque)
        monitor.commandedTorque.value.extend(torque)
        monitor.externalTorque.value.extend([0.0] * nq)
        sec, nanosec = divmod(time.time_ns(), 1_000_000_000)
        monitor.timestamp.sec = sec % _U32
        monitor.timestamp.nanosec = nanosec
        if codec.is_v1:
            monitor.commandedJointPosition.value.extend(self._q_commanded.tolist())
        else:
            if codec.framed:
                monitor.externalForce.element.extend([0.0] * 6)
            self._pose(monitor.measuredCartesianPose, q, sec, nanosec)
            monitor.measuredRedundancyInformation.strategy = pb.E1
            monitor.measuredRedundancyInformation.value = float(q[2])
        connection = message.connectionInfo
        connection.sessionState = self._session
        connection.quality = self._quality.quality
        connection.sendPeriod = self.config.send_period_ms
        connection.receiveMultiplier = self.config.receive_multiplier
        if self._session in (pb.COMMANDING_WAIT, pb.COMMANDING_ACTIVE):
            ipo = message.ipoData
            ipo.jointPosition.value.extend(self._q_held.tolist())
            ipo.clientCommandMode = self.config.client_command_mode
            ipo.overlayType = pb.JOINT
            ipo.trackingPerformance = 1.0 if self._session == pb.COMMANDING_ACTIVE else 0.0
            if not codec.is_v1:
                self._pose(ipo.cartesianPose, self._q_held, sec, nanosec)
                ipo.redundancyInformation.strategy = pb.E1
                ipo.redundancyInformation.value = float(self._q_held[2])
        return message

    def _pose(self, target: Any, q: np.ndarray, sec: int, nanosec: int) -> None:
        """Flange pose as a 2.x QuaternionTransformation (mm, qw qx qy qz)."""
        target.name = FLANGE_FRAME
        target.element.extend(self._pose_elements(q))
        target.timestamp.sec = sec % _U32
        target.timestamp.nanosec = nanosec

    def _pose_elements(self, q: np.ndarray) -> list[float]:
        """The flange pose at ``q``: x y z in mm, qw qx qy qz (the last two are cached)."""
        key = q.tobytes()
        cached = self._pose_cache.get(key)
        if cached is None:
            position_m, rotation = self.model.frame_placement(q, FLANGE_FRAME)
            quaternion = pin.Quaternion(rotation)
            orientation = [quaternion.w, quaternion.x, quaternion.y, quaternion.z]
            cached = [*(1000.0 * position_m).tolist(), *orientation]
            if len(self._pose_cache) >= 2:
                self._pose_cache.pop(next(iter(self._pose_cache)))
            self._pose_cache[key] = cached
        return cached

    # ------------------------------------------------------------ receiving

    def poll(self, timeout_s: float = 0.0, *, until_reply: bool = False) -> int:
        """Process the replies that arrive within ``timeout_s``; returns how many.

        Args:
            timeout_s: Longest wait.
            until_reply: Return as soon as a reply to the latest message arrived.
        """
        deadline = time.perf_counter() + timeout_s
        count = 0
        while True:
            count += self._drain()
            if until_reply and self._answered_latest():
                return count
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                return count
            select.select([self._socket], [], [], remaining)

    def _answered_latest(self) -> bool:
        latest = (self._seq - 1) % _U32
        return self._last_reflected is not None and self._last_reflected == latest

    def _drain(self) -> int:
        count = 0
        while True:
            try:
                data, _ = self._socket.recvfrom(MAX_DATAGRAM_BYTES + 1)
            except (BlockingIOError, InterruptedError):
                return count
            except ConnectionRefusedError:  # an ICMP error from an earlier send
                continue
            received_ns = time.perf_counter_ns()
            with self._lock:
                self._handle(data, received_ns)
            count += 1

    def _handle(self, data: bytes, received_ns: int) -> None:
        try:
            command = self.codec.decode_command(data)
        except FriDecodeError:
            self.stats.decode_errors += 1
            return
        reflected = command.header.reflectedSequenceCounter
        if self._stopped or self._seq == 0 or not self._is_recent(reflected):
            self.stats.ignored += 1
            return
        if self._last_reflected is not None and not _newer(reflected, self._last_reflected):
            self.stats.ignored += 1
            return
        self._last_reflected = reflected
        self._client_seq = command.header.sequenceCounter
        self.stats.replies += 1
        self.stats.reply_time_s.append((received_ns - self._sent_ns[reflected % _HISTORY]) * 1e-9)
        if self._session == pb.COMMANDING_WAIT:
            self._check_echo(command)
        elif self._session == pb.COMMANDING_ACTIVE:
            self._apply(command)

    def _is_recent(self, reflected: int) -> bool:
        """Whether ``reflected`` names one of the last messages sent in this session."""
        age = (self._seq - 1 - reflected) % _U32
        return age < min(self._seq, _HISTORY)

    def _joint_command(self, command: Any) -> list[float] | None:
        values = list(command.commandData.jointPosition.value)
        return values if len(values) == self.model.nq else None

    def _check_echo(self, command: Any) -> None:
        q = self._joint_command(command)
        tolerance = self.config.echo_tolerance_rad
        held = self._q_held.tolist()
        if q is not None and all(abs(a - b) <= tolerance for a, b in zip(q, held, strict=True)):
            self._echo_count += 1
            if self._echo_count >= self.config.echo_cycles:
                self._session = pb.COMMANDING_ACTIVE
        else:
            self._echo_count = 0

    def _apply(self, command: Any) -> None:
        q = self._joint_command(command)
        if q is None:
            return  # no joint positions: the robot holds the last command
        previous = self._q_commanded.tolist()
        for j, (value, last) in enumerate(zip(q, previous, strict=True)):
            if not math.isfinite(value):
                self._safety_stop(f"joint {j + 1}: commanded position {value} is not finite")
                return
            if not self._lower[j] <= value <= self._upper[j]:
                self._safety_stop(
                    f"joint {j + 1}: commanded {value:.6f} rad outside "
                    f"[{self._lower[j]:.4f}, {self._upper[j]:.4f}]"
                )
                return
            if abs(value - last) > self._max_step[j]:
                self._safety_stop(
                    f"joint {j + 1}: commanded step {value - last:+.6f} rad in "
                    f"{self.config.sample_time_s * 1000:g} ms exceeds the velocity limit"
                )
                return
        self._q_commanded = np.array(q)
        self._q_measured = self._q_commanded.copy()

    def _within_limits(self, q: np.ndarray) -> bool:
        return bool(
            np.isfinite(q).all()
            and np.all(q >= self.model.lower_limits_rad)
            and np.all(q <= self.model.upper_limits_rad)
        )

    # ------------------------------------------------------------ real time

    def run(
        self,
        duration_s: float,
        *,
        stop_event: threading.Event | None = None,
        end_with_idle: bool = True,
    ) -> EmulatorStats:
        """Send every period for ``duration_s`` (a bounded loop), processing replies between.

        Sends are scheduled on an absolute clock; a send more than a period late
        re-bases the schedule rather than catching up in a burst.

        Args:
            duration_s: How long to run.
            stop_event: Set it to end early.
            end_with_idle: Send the IDLE message at the end (:meth:`stop`).
        """
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"duration_s must be > 0, got {duration_s}")
        period_ns = self.config.send_period_ms * 1_000_000
        spin_ns = round(self.config.spin_s * 1e9)
        cycles = round(duration_s * 1e9 / period_ns)
        start = time.perf_counter_ns()
        for k in range(cycles):
            if stop_event is not None and stop_event.is_set():
                break
            deadline = start + k * period_ns
            self._receive_until(deadline)
            late = time.perf_counter_ns() - deadline
            if late > period_ns:
                start += late  # fell behind: re-base instead of a burst
            self.stats.send_late_s.append(late * 1e-9)
            self.send_cycle()
            if spin_ns:
                self._spin_for_reply(time.perf_counter_ns() + spin_ns)
        self._receive_until(time.perf_counter_ns() + period_ns)
        if end_with_idle:
            self.stop()
        return self.stats

    def _spin_for_reply(self, end_ns: int) -> None:
        """Busy-poll the socket until the latest message is answered or ``end_ns``."""
        while not self._answered_latest() and time.perf_counter_ns() < end_ns:
            self._drain()

    def _receive_until(self, deadline_ns: int) -> None:
        while True:
            self._drain()
            remaining = deadline_ns - time.perf_counter_ns()
            if remaining <= 0:
                return
            select.select([self._socket], [], [], remaining * 1e-9)


def home_position(cell_path: str | None = None, model: RobotModel | None = None) -> np.ndarray:
    """The task's home pose: where the pick-and-place path starts (grasp A)."""
    from hri_env.cell import load_cell
    from hri_env.robot.task import PickPlaceTask

    cell = load_cell(cell_path)
    task = PickPlaceTask.from_cell(cell, model, cycles=1, check_stops=False)  # no executor
    return task.path.positions(0.0)
