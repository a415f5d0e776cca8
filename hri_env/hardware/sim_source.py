"""A simulated camera + pose estimator that streams keypoint datagrams in real time.

The scripted operator (or a recording) through the body model and the cell's
:class:`~hri_env.perception.sensor.KeypointSensor` (latency, noise, occlusion
by the robot's links and the person's own body), sent over UDP exactly as a
RealSense + pose-estimator process would: each frame when it becomes available
(capture + latency), stamped with its capture time on the wall clock.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from hri_env.cell import CellSpec
from hri_env.geometry import CapsuleSet
from hri_env.hardware.keypoint_stream import KeypointSender, replay_datagrams
from hri_env.human.body import BodyModel
from hri_env.human.factory import make_operator
from hri_env.perception.sensor import KeypointFrame, KeypointSensor
from hri_env.perception.sensor_file import sensor_model
from hri_env.robot.model import RobotModel
from hri_env.sim.cell_sim import operator_layout, sensor_camera
from hri_env.type_aliases import FloatArray

_START_S = 60.0
"""Longest the source may take to start (imports, the cell), besides planning."""

_PLAN_S_PER_MOTION_S = 0.01
"""Planning time allowed per second of motion (about 3 ms measured: a visit in 30-70 ms,
one every 20-30 s)."""

_BEFORE_START_STREAM = 1
"""Second entry of the seed of the sensor that takes the frames from before t = 0."""

RobotPosition = Callable[[], FloatArray | None]
"""The robot's current joint positions (for occlusion by its links), None if unknown."""


class SimulatedOperator:
    """The operator, its body and the sensor on one clock (seconds since ``start``).

    Args:
        cell: The cell (layout, camera pose).
        operator: An operator name, ``motions:DIR`` or a recording file.
        seed: Seeds the operator and the sensor as ``np.random.default_rng(seed)``.
        sensor: A sensor preset or the path of a sensor file
            (:func:`~hri_env.perception.sensor_file.sensor_model`).
        frame_rate_hz: Capture rate.
    """

    def __init__(
        self,
        cell: CellSpec,
        operator: str = "replace_object",
        *,
        seed: int = 0,
        sensor: str = "nominal",
        frame_rate_hz: float = 30.0,
    ) -> None:
        config = replace(sensor_model(sensor), frame_rate_hz=frame_rate_hz)
        self.camera = sensor_camera(cell)
        self.sensor = KeypointSensor(config, self.camera)
        self.operator = make_operator(operator, **operator_layout(cell))
        rng = np.random.default_rng(seed)
        self.operator.reset(rng)
        self.sensor.reset(rng)
        self.body = BodyModel(self.operator.height_m)
        self._seed = seed

    def plan_ahead(self, duration_s: float) -> None:
        """Plan the operator's motion for ``duration_s`` before streaming starts.

        A scripted operator plans each visit when time first reaches it, 30-70 ms in one
        go on the 2-core machine: in real time that held a frame back for two to four
        frame periods, past the deploy loop's missing-frame watchdog (100 ms). Operators
        that plan nothing (recordings, clips) ignore it.
        """
        plan = getattr(self.operator, "plan_until", None)
        if plan is not None:
            plan(duration_s)

    def capture(self, t_s: float, robot: CapsuleSet | None) -> None:
        """The sensor captures the person as at ``t_s``, hidden by ``robot`` too if given."""
        self._capture(self.sensor, t_s, self.keypoints_at(t_s), robot)

    def _capture(
        self, sensor: KeypointSensor, t_s: float, keypoints: FloatArray, robot: CapsuleSet | None
    ) -> None:
        human = self.body.capsules(keypoints)
        parts = self.body.keypoint_parts
        if robot is None:
            sensor.capture(t_s, keypoints, (human,), (parts,))
        else:
            sensor.capture(t_s, keypoints, (robot, human), (None, parts))

    def frames_before_start(self, robot: CapsuleSet | None) -> list[KeypointFrame]:
        """The frames a camera streaming before t = 0 still delivers after it.

        Those captured at the frame clock's ticks before 0 that become available at or
        after 0 (two at 30 Hz with the nominal 67 ms), showing the person as at t = 0 (who
        stood still before). A sensor of their own takes them, so that the frames from t =
        0 on are, draw for draw, those of the simulation's sensor started at 0. Without
        them the deployed robot, which holds until its first frame, started a latency
        behind the person: 70 ms behind the benchmark's robot, which starts at t = 0.
        """
        config = self.sensor.config
        period_s = 1.0 / config.frame_rate_hz
        count = math.floor(config.latency_s / period_s + 1e-9)
        sensor = KeypointSensor(config, self.camera)
        sensor.reset(np.random.default_rng((self._seed, _BEFORE_START_STREAM)))
        keypoints = self.keypoints_at(0.0)
        for k in range(count):
            self._capture(sensor, k * period_s, keypoints, robot)  # shifted before 0 below
        shift_s = count * period_s
        return [
            replace(f, t_capture_s=f.t_capture_s - shift_s, t_available_s=f.t_available_s - shift_s)
            for f in sensor.pop_available(math.inf)
        ]

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) true COCO-18 keypoints at ``t_s``."""
        return self.operator.keypoints_at(t_s)

    def human_at(self, t_s: float) -> CapsuleSet:
        """The true body parts at ``t_s`` (what the judge measures against)."""
        return self.body.capsules(self.operator.keypoints_at(t_s))


def stream_simulated(
    source: SimulatedOperator,
    sender: KeypointSender,
    start_s: float,
    duration_s: float,
    *,
    stop: threading.Event,
    robot_q: RobotPosition | None = None,
    model: RobotModel | None = None,
    frame_filter: Callable[[int, bytes], list[bytes]] | None = None,
) -> int:
    """Capture and send frames in real time until ``duration_s`` or ``stop``; frames sent.

    As a camera that was already streaming: the first frames are those captured before
    t = 0 that become available after it (:meth:`SimulatedOperator.frames_before_start`).

    Args:
        source: The simulated operator and sensor; its clock starts at ``start_s``.
        sender: Where the datagrams go.
        start_s: Wall time (``time.time()``) of the source's t = 0.
        duration_s: Seconds to stream.
        stop: Set to end early.
        robot_q: Robot joint positions for occlusion by its links (with ``model``).
        model: The robot model (its collision capsules).
        frame_filter: Fault injection: frame index and datagram -> the datagrams to
            send instead (none, one, several).
    """
    sensor = source.sensor

    def robot() -> CapsuleSet | None:
        q = robot_q() if robot_q is not None else None
        return None if q is None or model is None else model.collision_capsules(q)

    early = deque(source.frames_before_start(robot()))
    index = 0
    end_s = start_s + duration_s
    while not stop.is_set():
        now = time.time()
        if now >= end_s:
            break
        t = now - start_s
        if sensor.due(t):
            # A camera exposes on its own frame clock: the person as at the tick, not as
            # at the moment this loop got round to it (which a busy machine delays).
            source.capture(sensor.next_capture_s, robot())
        ready = []
        while early and early[0].t_available_s <= t:
            ready.append(early.popleft())
        for frame in ready + sensor.pop_available(t):
            data = sender.datagram(frame, start_s + frame.t_capture_s)
            for out in frame_filter(index, data) if frame_filter else (data,):
                sender.send_bytes(out)
            index += 1
        # Each frame goes out when it becomes available (capture + latency), as in the
        # simulation: polling every 5 ms had sent them 0-5 ms late, 72 ms old at the median.
        wake = min(sensor.next_capture_s, sensor.next_available_s)
        if early:
            wake = min(wake, early[0].t_available_s)
        stop.wait(max(start_s + wake - time.time(), 0.0))
    return index


def stream_recording(
    recording: list[tuple[float, bytes]],
    sender: KeypointSender,
    start_s: float,
    duration_s: float,
    *,
    stop: threading.Event,
) -> int:
    """Replay a keypoint recording (:func:`read_recording`) in real time, looping; frames sent."""
    sent = 0
    for t_send, data in replay_datagrams(recording, start_s, loop=True):
        if t_send >= start_s + duration_s or stop.is_set():
            break
        delay = t_send - time.time()
        if delay > 0 and stop.wait(delay):
            break
        sender.send_bytes(data)
        sent += 1
    return sent


def _source_child(
    connection: Any,
    target: tuple[str, int],
    cell_path: str,
    operator: str,
    seed: int,
    sensor: str,
    encoding: str,
    shared_q: Any,
    duration_s: float,
) -> None:
    """Child process: the simulated camera + pose estimator, started by a go with t = 0."""
    from hri_env.cell import load_cell

    cell = load_cell(cell_path)
    model = RobotModel(cell.robot.urdf_path)
    source = SimulatedOperator(cell, operator, seed=seed, sensor=sensor)
    source.plan_ahead(duration_s)

    def robot_q() -> FloatArray | None:
        q = np.frombuffer(shared_q.get_obj(), dtype=np.float64).copy()
        return None if np.isnan(q).any() else q

    with KeypointSender(target, source.camera, encoding=encoding) as sender:
        connection.send("ready")
        start_s = connection.recv()
        stop = threading.Event()
        sent = stream_simulated(
            source, sender, start_s, duration_s, stop=stop, robot_q=robot_q, model=model
        )
        connection.send(sent)


class SourceProcess:
    """The simulated camera + pose estimator in a process of its own, as a real one runs.

    The robot's joint positions (for occlusion by its links) reach it through shared
    memory (:meth:`set_robot_q`). :meth:`start` gives its clock's t = 0.

    Args:
        target: The receiver's (host, port).
        cell_path: The cell file.
        operator: Operator name.
        seed: Seeds the operator and the sensor.
        sensor: Sensor preset or sensor file.
        encoding: Datagram encoding.
        duration_s: Seconds to stream once started.
    """

    def __init__(
        self,
        target: tuple[str, int],
        cell_path: str,
        operator: str,
        *,
        seed: int,
        sensor: str,
        encoding: str,
        duration_s: float,
    ) -> None:
        context = mp.get_context("spawn")
        self._q = context.Array("d", [float("nan")] * 7)
        self._view = np.frombuffer(memoryview(self._q.get_obj()), dtype=np.float64)
        self._parent, child = context.Pipe()
        self._process = context.Process(
            target=_source_child,
            args=(child, target, cell_path, operator, seed, sensor, encoding, self._q, duration_s),
            daemon=True,
        )
        self._process.start()
        end = time.monotonic() + _START_S + _PLAN_S_PER_MOTION_S * duration_s
        while not self._parent.poll(0.2):
            if not self._process.is_alive() or time.monotonic() > end:
                raise RuntimeError("the simulated keypoint source did not start")
        self._parent.recv()
        self.sent = 0

    def set_robot_q(self, q_rad: FloatArray) -> None:
        """The robot's measured joint positions (one write, no lock: occlusion only)."""
        self._view[:] = q_rad

    def start(self, start_s: float) -> None:
        """Start streaming; ``start_s`` (``time.time()``) is the source's t = 0."""
        self._parent.send(start_s)

    def close(self, timeout_s: float = 2.0) -> None:
        """Wait for the end (or end it)."""
        if self._parent.poll(timeout_s):
            self.sent = self._parent.recv()
        self._process.join(timeout=1.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=1.0)
