"""What the decision process and the FRI process share: two seqlocked slots in shared memory.

The FRI exchange runs in a process of its own (:mod:`~hri_env.hardware.fri_process`) so
that the decisions (tracker, observation, policy) never hold its interpreter. They share
two slots of float64 in shared memory (``multiprocessing.RawArray``), each written by one
side only and read by the other without a lock, as a double-buffered *seqlock*: the
writer fills the inactive buffer (its sequence number odd meanwhile), then makes it the
active one; a reader copies the active buffer and copies again if its sequence number
moved. Neither side ever waits for the other, even when one is descheduled mid-write.

- :class:`CommandSlot` (decisions -> FRI): the latest speed command, when the keypoint
  frame it rests on was received, when a decision started (the policy deadline is watched
  from the FRI side, so that a policy that hangs its process still stops the robot) and a
  heartbeat.
- :class:`RobotSlot` (FRI -> decisions): the measured joints, their velocity, the
  executor's state (:class:`~hri_env.robot.motion.JointState`) and the session.

Times are ``time.perf_counter()`` seconds: CLOCK_MONOTONIC on Linux, one clock for every
process of the machine (the receiver stamps frames with it too).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.motion import JointState
from hri_env.type_aliases import FloatArray

JOINTS: Final = 7
MAX_PENDING: Final = 8
"""Pending commands a robot slot carries (the executor's queue within the planning time)."""
READ_TIMEOUT_S: Final = 0.01
"""Longest a reader retries for a consistent copy (a write takes microseconds; a reader
retries only when the writer rewrote the active buffer during its copy)."""


def encode_command(command: SpeedCommand) -> float:
    """A command as one float: a regime as -1 - its value, an override as itself."""
    if isinstance(command, Regime):
        return -1.0 - int(command)
    return float(command)


def decode_command(value: float) -> SpeedCommand:
    """The command of :func:`encode_command`."""
    return Regime(int(-1.0 - value)) if value < 0.0 else float(value)


class _SeqlockSlot:
    """A float64 record in shared memory, double-buffered behind sequence numbers.

    Layout: ``[active buffer, seq 0, values 0..., seq 1, values 1...]``. A write goes to
    the inactive buffer (its sequence number odd while writing), then makes it the
    active one; a read copies the active buffer and checks that its sequence number
    did not move. A writer descheduled mid-write (a busy machine: tens of milliseconds)
    so never holds a reader up: the reader takes the previous record.

    Args:
        size: Floats in one record.
        raw: An existing buffer (the other process's view of the same slot).
    """

    def __init__(self, size: int, raw: Any = None) -> None:
        total = 1 + 2 * (size + 1)
        self.raw = mp.RawArray("d", total) if raw is None else raw
        view = np.frombuffer(self.raw, dtype=np.float64)
        if view.size != total:
            raise ValueError(f"slot buffer holds {view.size} floats, expected {total}")
        self._view = view
        self._size = size

    def _buffer(self, index: int) -> FloatArray:
        start = 1 + index * (self._size + 1)
        return self._view[start : start + self._size + 1]

    def _write(self, values: FloatArray) -> None:
        target = 1 - int(self._view[0])
        buffer = self._buffer(target)
        # The next sequence number goes past the other buffer's: the newest is the largest.
        sequence = max(buffer[0], self._buffer(1 - target)[0]) + 1.0
        buffer[0] = sequence  # odd: writing
        buffer[1:] = values
        buffer[0] = sequence + 1.0  # even: done
        self._view[0] = target

    def _read(self) -> tuple[float, FloatArray]:
        """(sequence number, a consistent copy of the latest complete record).

        Raises:
            RuntimeError: No consistent copy for :data:`READ_TIMEOUT_S` (a writer that
                rewrote the slot throughout).
        """
        deadline = 0.0
        while True:
            buffer = self._buffer(int(self._view[0]))
            before = buffer[0]
            values = buffer[1:].copy()
            if before % 2.0 == 0.0 and buffer[0] == before:
                return float(before), values
            now = time.perf_counter()
            if not deadline:
                deadline = now + READ_TIMEOUT_S
            elif now > deadline:
                raise RuntimeError(
                    f"shared slot: no consistent read for {READ_TIMEOUT_S * 1000:g} ms"
                )

    @property
    def sequence(self) -> int:
        """Records written so far."""
        return int(max(self._buffer(0)[0], self._buffer(1)[0])) // 2


@dataclass(frozen=True)
class CommandRecord:
    """One read of a :class:`CommandSlot`.

    Attributes:
        sequence: Commands written so far (0: none yet).
        command: The latest command (STOP before the first).
        frame_received_s: When the keypoint frame the latest decision rests on arrived
            (-inf: none yet).
        observed_s: When the latest command's observation was built (its stop data
            count the frame's age up to then; what comes after is the cell's jitter).
        decision_started_s: When the decision under way started (NaN: none under way).
        heartbeat_s: The decision process's latest sign of life (0: none yet).
    """

    sequence: int
    command: SpeedCommand
    frame_received_s: float
    observed_s: float
    decision_started_s: float
    heartbeat_s: float


class CommandSlot(_SeqlockSlot):
    """Decisions -> FRI: the latest command and the decision process's timing."""

    _SIZE: Final = 6  # count, command, frame received, observed, decision started, heartbeat

    def __init__(self, raw: Any = None) -> None:
        super().__init__(self._SIZE, raw)
        self._values = [0.0, encode_command(Regime.STOP), -math.inf, math.nan, math.nan, 0.0]
        if raw is None:
            self._write(np.array(self._values))

    def _publish(self, **changes: float) -> None:
        v = self._values
        for name, value in changes.items():
            v[self._FIELDS[name]] = value
        v[5] = time.perf_counter()
        self._write(np.array(v))

    _FIELDS: Final = {"count": 0, "command": 1, "frame": 2, "observed": 3, "started": 4}

    def frame_received(self, received_s: float) -> None:
        """A keypoint frame was accepted at ``received_s``: a decision on it starts now."""
        self._publish(frame=received_s, started=time.perf_counter())

    def command(self, command: SpeedCommand, observed_s: float) -> None:
        """The decision's command, on an observation built at ``observed_s`` (it is over)."""
        count = self._values[0] + 1.0
        self._publish(
            count=count, command=encode_command(command), observed=observed_s, started=math.nan
        )

    def decision_over(self) -> None:
        """A decision ended without a command (nothing to relate the person to yet)."""
        self._publish(started=math.nan)

    def heartbeat(self) -> None:
        """The decision process is alive (it waits for a frame)."""
        self._publish()

    def read(self) -> CommandRecord:
        """The latest command and timing, consistent."""
        _, values = self._read()
        count, command, frame_s, observed_s, started_s, heartbeat_s = values.tolist()
        return CommandRecord(
            int(count), decode_command(command), frame_s, observed_s, started_s, heartbeat_s
        )


@dataclass(frozen=True)
class RobotRecord:
    """One read of a :class:`RobotSlot`.

    Attributes:
        sequence: Measurements written so far (0: none yet).
        measured_rad: (7,) the measured joints.
        velocity_radps: (7,) their difference over the sample time.
        state: The executor's state that produced them (None while the controller holds
            the robot: not commanding).
        session_state: The FRISessionState of the latest monitoring message.
        off_task: The executor holds away from the task's path.
        written_s: When the FRI process wrote it.
    """

    sequence: int
    measured_rad: FloatArray
    velocity_radps: FloatArray
    state: JointState | None
    session_state: int
    off_task: bool
    written_s: float


class RobotSlot(_SeqlockSlot):
    """FRI -> decisions: the latest measured joints and the executor's state."""

    # count, session, off task, written, has state, measured (7), velocity (7),
    # t, q (7), qdot (7), s, sdot, ee, sf, pass, command, pending count, pending (8)
    _SIZE: Final = 5 + 2 * JOINTS + 1 + 2 * JOINTS + 6 + 1 + MAX_PENDING

    def __init__(self, raw: Any = None) -> None:
        super().__init__(self._SIZE, raw)
        self._count = 0
        self._values = np.zeros(self._SIZE)

    def write(
        self,
        measured_rad: FloatArray,
        velocity_radps: FloatArray,
        state: JointState | None,
        session_state: int,
        off_task: bool,
    ) -> None:
        """Publish one measurement (the FRI process, every received monitoring message)."""
        self._count += 1
        v = self._values
        v[0:5] = (self._count, session_state, off_task, time.perf_counter(), state is not None)
        v[5 : 5 + JOINTS] = measured_rad
        v[5 + JOINTS : 5 + 2 * JOINTS] = velocity_radps
        if state is not None:
            at = 5 + 2 * JOINTS
            v[at] = state.t_s
            v[at + 1 : at + 1 + JOINTS] = state.q_rad
            v[at + 1 + JOINTS : at + 1 + 2 * JOINTS] = state.qdot_radps
            at += 1 + 2 * JOINTS
            pending = state.pending[-MAX_PENDING:]
            v[at : at + 6] = (
                state.s_rad,
                state.sdot_radps,
                state.ee_speed_mps,
                state.speed_fraction,
                state.pass_index,
                encode_command(state.command),
            )
            v[at + 6] = len(pending)
            v[at + 7 : at + 7 + len(pending)] = [encode_command(c) for c in pending]
        self._write(v)

    def read(self) -> RobotRecord:
        """The latest measurement, consistent."""
        _, v = self._read()
        state = None
        if v[4]:
            at = 5 + 2 * JOINTS
            t_s, q = float(v[at]), v[at + 1 : at + 1 + JOINTS]
            qdot = v[at + 1 + JOINTS : at + 1 + 2 * JOINTS]
            at += 1 + 2 * JOINTS
            s, sdot, ee, sf, pass_index, command = v[at : at + 6].tolist()
            pending = tuple(decode_command(c) for c in v[at + 7 : at + 7 + int(v[at + 6])])
            state = JointState(
                t_s, q, qdot, s, sdot, ee, sf, int(pass_index), decode_command(command), pending
            )
        return RobotRecord(
            int(v[0]),
            v[5 : 5 + JOINTS],
            v[5 + JOINTS : 5 + 2 * JOINTS],
            state,
            int(v[1]),
            bool(v[2]),
            float(v[3]),
        )
