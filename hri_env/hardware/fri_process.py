"""The FRI exchange in a process of its own: receive, the executor, reply, the FRI-side watchdogs.

The deploy's decisions (tracker, observation, policy) and the 1 kHz-capable FRI loop
used to share one interpreter, and a decision holding it made replies late: on a busy
2-core machine the controller's connection quality fell to FAIR and commanding stopped.
Here the FRI loop runs in a child process of its own (``spawn``: nothing of the parent's
heap comes along): every monitoring message is answered from the latest command in the
:class:`~hri_env.hardware.exchange.CommandSlot`, and every measurement goes to the
:class:`~hri_env.hardware.exchange.RobotSlot`, neither of which ever waits for the other
process.

The FRI process watches the decisions from its side, every cycle (each latches the
client's category-2 stop, :mod:`~hri_env.hardware.watchdogs`): no keypoint frame decided
on for the missing-frame time (a stale command is a stop), a decision running past the
policy deadline, a silent decision process, and the latency from an observation to its
command reaching the executor against the cell's reaction jitter. The decision process
asks for a stop, an earlier end or the end over a pipe (:class:`FriProcess`).

In shadow mode the executor never follows a command: the robot holds at home (the
client commands the position it is at) while the decisions run and are logged.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import signal
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hri_env.cell import load_cell
from hri_env.hardware.exchange import CommandRecord, CommandSlot, RobotSlot
from hri_env.hardware.fri import messages_pb2 as pb
from hri_env.hardware.fri.bench import set_realtime
from hri_env.hardware.fri.client import FriClient
from hri_env.hardware.log import CycleLog, command_value
from hri_env.hardware.task_motion import TaskMotion
from hri_env.hardware.watchdogs import LatencyWatchdog, WatchdogConfig
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.task import PickPlaceTask

START_TIMEOUT_S = 60.0
"""Longest the FRI process may take to import, build the task and bind its port."""
KEPT_SAMPLES = 200_000
"""Latency samples an outcome keeps (17 min of replies at 5 ms)."""


@dataclass(frozen=True)
class FriSideConfig:
    """What the FRI process needs (picklable: it crosses to the child).

    Attributes:
        cell: Cell file (None: the paper cell).
        cycles: Task cycles.
        send_period_ms: The controller's send period (the executor's control period).
        version: FRI dialect.
        address: (host, port) the client listens on.
        controller_host: Accept datagrams from this host only.
        watchdogs: The watchdog limits.
        log_folder: Where the cycle records go (appended; None: nowhere).
        shadow: Hold the robot; log what the decisions command.
        realtime: Run under SCHED_FIFO.
        receive_timeout_s: Longest the client waits for a monitoring message.
        session_start_s: Wall time the session started (events count from it; 0: when
            the loop is built).
    """

    cell: str | None
    cycles: int
    send_period_ms: int
    version: str
    address: tuple[str, int]
    controller_host: str | None
    watchdogs: WatchdogConfig
    log_folder: str | None = None
    shadow: bool = False
    realtime: bool = False
    receive_timeout_s: float = 0.1
    session_start_s: float = 0.0


@dataclass
class FriOutcome:
    """What the FRI loop did.

    Attributes:
        cycles: Client steps.
        stop_reason: The latched anomaly, if any.
        finished: Every task cycle done.
        ended_by: Why the loop ended: ``duration`` (reached), ``task finished``,
            ``stopped`` (at rest after a stop request), ``idle`` (the controller ended
            the session) or ``crash`` (the FRI process died).
        applied: Decisions applied (or, in shadow mode, received).
        reply_us: The client's reply time per reply (message in to reply out).
        frame_to_command_us: Per applied decision, its frame's arrival to the command
            applied.
        jitter_us: Per applied decision, its observation to the command applied.
        realtime: Whether SCHED_FIFO was granted.

    The three series keep their last :data:`KEPT_SAMPLES` (the log has every one).
    """

    cycles: int = 0
    stop_reason: str | None = None
    finished: bool = False
    ended_by: str = "duration"
    applied: int = 0
    reply_us: deque[float] = field(default_factory=lambda: deque(maxlen=KEPT_SAMPLES))
    frame_to_command_us: deque[float] = field(default_factory=lambda: deque(maxlen=KEPT_SAMPLES))
    jitter_us: deque[float] = field(default_factory=lambda: deque(maxlen=KEPT_SAMPLES))
    realtime: bool = False


class FriLoop:
    """The FRI side of a deploy: the client stepped against the shared slots.

    Args:
        client: The FRI client (its motion a :class:`TaskMotion`).
        config: The settings.
        commands: The decisions' slot (read).
        robot: The measurements' slot (written).
        emit: Sends one message to the decision process (events, commanding active).
        log: Where the cycle records go.
        latency_budget_s: The cell's reaction jitter.
    """

    def __init__(
        self,
        client: FriClient,
        config: FriSideConfig,
        commands: CommandSlot,
        robot: RobotSlot,
        emit: Any,
        log: CycleLog | None,
        latency_budget_s: float,
    ) -> None:
        if not isinstance(client.motion, TaskMotion):
            raise TypeError("the client's motion must be a TaskMotion")
        self.client = client
        self.motion: TaskMotion = client.motion
        self.config = config
        self.commands = commands
        self.robot = robot
        self.emit = emit
        self.log = log
        self.outcome = FriOutcome()
        self.latency = LatencyWatchdog(latency_budget_s, config.watchdogs.latency_window)
        self.end_s = math.inf
        self.stopping_until: float | None = None
        self._applied_sequence = 0
        self._applied_now: dict[str, float] | None = None
        self._previous_q: np.ndarray | None = None
        self._wall_start_s = config.session_start_s or time.time()

    # ------------------------------------------------------------ events and stops

    def event(self, what: str) -> None:
        """Log one event and tell the decision process."""
        now = time.time()
        if self.log is not None:
            self.log.write({"k": "e", "t": now, "what": what, "since_s": now - self._wall_start_s})
        self.emit(("event", what))

    def stop(self, reason: str) -> None:
        """Latch the category-2 stop for an upstream reason (logged once)."""
        if self.client.anomaly is None:
            self.event(f"stop: upstream: {reason}")
        self.client.report_anomaly(reason)

    def request(self, message: tuple[Any, ...]) -> None:
        """A message from the decision process."""
        kind = message[0]
        if kind == "stop":
            self.stop(message[1])
        elif kind == "end_at":
            self.end_s = min(self.end_s, float(message[1]))
        elif kind == "end" and self.stopping_until is None:
            self.stop(message[1])
            self.stopping_until = time.perf_counter() + self.config.watchdogs.stop_grace_s

    def _watch(self, now_s: float, record: CommandRecord) -> None:
        """The FRI side's watchdogs over the decisions."""
        if self.client.anomaly is not None:
            return
        limits = self.config.watchdogs
        missing = limits.missing_timeout_s
        if record.heartbeat_s > 0.0 and now_s - record.heartbeat_s > missing:
            self.stop(f"decision process silent for {(now_s - record.heartbeat_s) * 1000:.0f} ms")
        elif now_s - record.decision_started_s > limits.policy_deadline_s:
            self.stop(f"policy missed its {limits.policy_deadline_s * 1000:g} ms deadline")
        elif math.isfinite(record.frame_received_s) and now_s - record.frame_received_s > missing:
            self.stop(f"no keypoint frame for {(now_s - record.frame_received_s) * 1000:.0f} ms")

    def _apply(self, now_s: float, record: CommandRecord) -> dict[str, float] | None:
        """Follow a new decision's command (not in shadow mode); its latencies."""
        if record.sequence == self._applied_sequence:
            return None
        self._applied_sequence = record.sequence
        if not self.config.shadow:
            self.client.set_command(record.command)
        outcome = self.outcome
        outcome.applied += 1
        in_us = (now_s - record.frame_received_s) * 1e6
        jitter_us = (now_s - record.observed_s) * 1e6
        outcome.frame_to_command_us.append(in_us)
        outcome.jitter_us.append(jitter_us)
        if self.latency.add(jitter_us * 1e-6) and self.client.anomaly is None:
            self.stop(self.latency.describe())
        return {"in_us": round(in_us, 1), "jit_us": round(jitter_us, 1)}

    def _on_message(self) -> None:
        """A monitoring message is in: the latest decision and the watchdogs, for its reply."""
        now_s = time.perf_counter()
        try:
            record = self.commands.read()
        except RuntimeError as error:  # the decision process died mid-write
            self.stop(str(error))
            return
        self._applied_now = self._apply(now_s, record)
        self._watch(now_s, record)

    # ------------------------------------------------------------ the loop

    def run(self, duration_s: float, poll: Any) -> FriOutcome:
        """Step for ``duration_s`` (or until the task is done, the session ends, a stop).

        Args:
            duration_s: Longest run.
            poll: Returns the decision process's next message, or None.
        """
        client, motion, outcome = self.client, self.motion, self.outcome
        end = time.perf_counter() + duration_s
        previous_state: int | None = None
        active_seen = False
        while True:
            now = time.perf_counter()
            if now >= min(end, self.end_s):
                break  # ended_by stays "duration"
            while (message := poll()) is not None:
                self.request(message)
            self._applied_now = None
            before = motion.state if client.session_state == pb.COMMANDING_ACTIVE else None
            latched = client.anomaly
            result = client.step(self._on_message)
            outcome.cycles += 1
            anomaly = client.anomaly
            if latched is None and anomaly is not None and not anomaly.startswith("upstream:"):
                self.event(f"stop: {anomaly}")  # the client's own
            state = result.state
            if state is not None and state != previous_state:
                self.event(f"session {pb.FRISessionState.Name(state)}")
                previous_state = state
            if state == pb.COMMANDING_ACTIVE and not active_seen:
                active_seen = True
                self.emit(("active", time.time()))
            if result.reply_us is not None:
                outcome.reply_us.append(result.reply_us)
            self._record(result.received, before, result.reply_us, self._applied_now)
            if state == pb.IDLE:
                outcome.ended_by = "idle"
                break
            if motion.finished and before is not None and before.sdot_radps == 0.0:
                outcome.finished = True
                outcome.ended_by = "task finished"
                self.event("task finished")
                break
            if self.stopping_until is not None:
                at_rest = before is None or before.sdot_radps == 0.0  # as logged
                if at_rest or time.perf_counter() > self.stopping_until:
                    outcome.ended_by = "stopped"
                    break
        outcome.stop_reason = client.anomaly
        return outcome

    def _record(
        self,
        received: bool,
        before: JointState | None,
        reply_us: float | None,
        applied: dict[str, float] | None,
    ) -> None:
        client = self.client
        measured = client.measured_rad
        if not received or measured is None:
            return
        q = np.array(measured)
        sample_s = client.sample_time_s or 0.005
        previous = self._previous_q
        qdot = (q - previous) / sample_s if previous is not None else np.zeros_like(q)
        self._previous_q = q
        session = client.session_state or 0
        self.robot.write(q, qdot, self.motion.state, session, self.motion.off_task)
        if self.log is None:
            return
        record: dict[str, object] = {
            "k": "c",
            "t": client.controller_time_s,
            "st": client.session_state,
            "q": [round(v, 9) for v in measured],
        }
        if before is not None:
            record.update(
                s=before.s_rad,
                sd=before.sdot_radps,
                pi=before.pass_index,
                qd=[round(float(v), 9) for v in before.qdot_radps],
                ee=before.ee_speed_mps,
                sf=before.speed_fraction,
                cmd=command_value(before.command),
                pend=[command_value(c) for c in before.pending],
            )
        if reply_us is not None:
            record["rep_us"] = round(reply_us, 1)
        if applied is not None:
            record.update(applied)
        self.log.write(record)


def _build(config: FriSideConfig, commands: CommandSlot, robot: RobotSlot, emit: Any) -> FriLoop:
    """The client, its task motion and the loop (binds the port: OSError when taken)."""
    cell = load_cell(config.cell)
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(
        cell, model, cycles=config.cycles, control_period_s=config.send_period_ms / 1000.0
    )
    motion = TaskMotion(task, model, cell, planning_time_s=cell.timing.planning_time_s)
    client = FriClient(
        motion,
        model=model,
        version=config.version,
        address=config.address,
        controller_host=config.controller_host,
        receive_timeout_s=config.receive_timeout_s,
    )
    log = CycleLog(config.log_folder, append=True) if config.log_folder is not None else None
    return FriLoop(client, config, commands, robot, emit, log, cell.timing.reaction_jitter_s)


def _child(connection: Any, command_raw: Any, robot_raw: Any, config: FriSideConfig) -> None:
    """The FRI process: bind, report the address, run when told, report the outcome."""
    # The parent turns Ctrl-C and SIGTERM into a stop request: this process must not die
    # of them first (it would leave the robot without replies).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    realtime = set_realtime() if config.realtime else False
    try:
        loop = _build(config, CommandSlot(command_raw), RobotSlot(robot_raw), connection.send)
    except OSError as error:
        host, port = config.address
        connection.send(("error", f"FRI port {host}:{port}: {error.strerror or error}"))
        return
    loop.outcome.realtime = realtime
    connection.send(("bound", loop.client.address))
    message = connection.recv()
    if message[0] == "run":

        def poll() -> Any:
            return connection.recv() if connection.poll() else None

        try:
            loop.run(float(message[1]), poll)
        finally:
            loop.client.close()
            if loop.log is not None:
                loop.log.close()
    connection.send(("done", asdict(loop.outcome)))


class FriProcess:
    """The FRI loop in a child process, seen from the decision process.

    Args:
        config: The FRI side's settings.

    Raises:
        OSError: The FRI port cannot be bound (the message names it).
        RuntimeError: The process did not start.
    """

    def __init__(self, config: FriSideConfig) -> None:
        context = mp.get_context("spawn")
        self.commands = CommandSlot()
        self.robot = RobotSlot()
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_child,
            args=(child, self.commands.raw, self.robot.raw, config),
            name="fri",
            daemon=True,
        )
        self._process.start()
        self._running = False
        self._queued: list[tuple[Any, ...]] = []
        self.outcome: FriOutcome | None = None
        self.events: list[str] = []
        self.active_at_s: float | None = None
        """Wall time commanding first became active (None: not yet)."""
        message = self._next(START_TIMEOUT_S)
        if message is None or message[0] == "error":
            self.close()
            raise OSError(message[1] if message else "the FRI process did not start")
        self.address: tuple[str, int] = tuple(message[1])

    def _next(self, timeout_s: float) -> tuple[Any, ...] | None:
        """The child's next startup message within ``timeout_s`` (None: none, or it died)."""
        end = time.monotonic() + timeout_s
        while not self._connection.poll(0.1):
            if not self._process.is_alive() or time.monotonic() > end:
                return None
        message: tuple[Any, ...] = self._connection.recv()
        return message

    def run(self, duration_s: float) -> None:
        """Start the loop for ``duration_s`` (the requests made so far go with it)."""
        self._connection.send(("run", duration_s))
        self._running = True
        for message in self._queued:
            self._connection.send(message)
        self._queued.clear()

    def send(self, *message: Any) -> None:
        """A request: ``("stop", reason)``, ``("end_at", perf_counter_s)``, ``("end", reason)``.

        Before :meth:`run` it waits for it (the loop then starts with it).
        """
        if not self._running:
            self._queued.append(message)
        elif self.outcome is None:
            with contextlib.suppress(OSError):  # the loop ended meanwhile: its outcome is due
                self._connection.send(message)

    def poll(self) -> list[tuple[Any, ...]]:
        """The child's messages so far: events, commanding active, the outcome at the end."""
        messages = []
        try:
            while self.outcome is None and self._connection.poll():
                message = self._connection.recv()
                messages.append(message)
                if message[0] == "event":
                    self.events.append(message[1])
                elif message[0] == "active":
                    self.active_at_s = message[1]
                elif message[0] == "done":
                    self.outcome = FriOutcome(**message[1])
        except (EOFError, OSError):
            pass
        if self.outcome is None and not self._process.is_alive():
            self.outcome = FriOutcome(stop_reason="the FRI process died", ended_by="crash")
        return messages

    @property
    def done(self) -> bool:
        """Whether the loop ended (or the process died)."""
        return self.outcome is not None

    def close(self, timeout_s: float = 3.0) -> None:
        """Wait for the process to end (or end it)."""
        if not self._running and self._process.is_alive():
            self._connection.send(("quit",))  # it waits for its run: none comes
        self._process.join(timeout=timeout_s)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=1.0)
        self._connection.close()
