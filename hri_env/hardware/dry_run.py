"""A deploy session: the runner between an FRI controller and a keypoint source.

- The dry run (``emulator=True``): hardware in the loop without hardware. The FRI
  emulator (in a child process of its own, or a thread for tests), a simulated
  camera + pose estimator streaming keypoint datagrams over UDP, and the deploy
  runner between them, all on 127.0.0.1; the log is judged afterwards on the
  emulator's clock (:func:`~hri_env.hardware.judge_log.judge_log`).
- Otherwise the client listens for a controller (a robot, or ``hri-env
  fri-emulator`` in another shell) and the keypoints come from a pose estimator
  (``udp://HOST:PORT``), a recording (``replay:FILE``) or the simulated operator
  (``sim[:OPERATOR]``, judged as the dry run).
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.cell import CellSpec, load_cell
from hri_env.hardware.fri.bench import set_realtime
from hri_env.hardware.fri.emulator import EmulatorConfig, FriEmulator
from hri_env.hardware.fri.faults import FaultConfig
from hri_env.hardware.fri.quality import COMMANDING_STATES
from hri_env.hardware.fri_process import FriProcess, FriSideConfig
from hri_env.hardware.keypoint_stream import KeypointReceiver, KeypointSender, read_recording
from hri_env.hardware.log import RUN_FILE, CycleLog, write_document
from hri_env.hardware.runner import DeployOutcome, DeployRunner
from hri_env.hardware.sim_source import (
    SimulatedOperator,
    SourceProcess,
    stream_recording,
    stream_simulated,
)
from hri_env.hardware.watchdogs import WatchdogConfig
from hri_env.observation import StopData
from hri_env.perception.lost_keypoints import lost_keypoints_for
from hri_env.perception.sensor_file import sensor_fields
from hri_env.policies import load
from hri_env.policies.loading import NO_SHIELD, load_shielded, shielded
from hri_env.policies.shield import ShieldedPolicy
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.stop_bound import StopBound, keypoint_links
from hri_env.robot.task import PickPlaceTask

DEPLOY_FRAME_RATE_HZ = 30.0
"""The keypoint sensor's frame rate the deployed stop data assumes (the method's camera)."""

EMULATOR_SLACK_S = 120.0
"""The dry run's emulator runs this much longer than the run (it starts first, before
the self-test and the session, and is stopped at the end): it never ends a run."""

DRY_RUN_SEND_PERIOD_MS = 5
"""The FRI work's default: the fastest period Python held under default scheduling here."""

FrameFilter = Callable[[int, bytes], list[bytes]]


@dataclass(frozen=True)
class DryRunConfig:
    """Settings of a dry run.

    Attributes:
        policy: Policy name or path.
        shield: The shield the policy runs under (a policy name or path), or ``none``.
        cell: Cell file (None: the paper cell).
        operator: Operator of the simulated source.
        seed: Seeds the operator and the sensor (as the benchmark's episode seed).
        sensor: A sensor preset or the path of a sensor file (``run.json`` records it
            and, as ``sensor_model``, its resolved fields).
        cycles: Task cycles.
        duration_s: Longest run.
        version: FRI dialect.
        send_period_ms: The emulator's send period.
        faults: FRI fault injection on the emulator's datagrams.
        encoding: Keypoint datagram encoding.
        watchdogs: The runner's limits.
        emulator_in_thread: Run the emulator in a thread of this process (tests)
            instead of a child process.
        emulator: Start the emulator (the dry run); else wait for a controller.
        keypoints: ``sim[:OPERATOR]``, ``udp://HOST:PORT`` or ``replay:FILE``.
        fri_port: Port the client listens on (0: any free one; the dry run).
        fri_host: Address the client listens on (a robot network's interface on hardware).
        controller_host: Accept FRI datagrams from this host only.
        realtime: Run the emulator's and the FRI client's processes under SCHED_FIFO.
        shadow: Hold the robot at home; the policy runs on the live keypoints and its
            commands are logged, not followed.
        source_in_process: Run a simulated keypoint source in a process of its own
            (as a camera pipeline runs; keeps its work off this interpreter's GIL);
            else a thread (tests that filter its frames).
    """

    policy: str = "scenario5"
    shield: str = NO_SHIELD
    cell: str | None = None
    operator: str = "replace_object"
    seed: int = 0
    sensor: str = "nominal"
    cycles: int = 20
    duration_s: float = 60.0
    version: str = "2.7"
    send_period_ms: int = DRY_RUN_SEND_PERIOD_MS
    faults: FaultConfig = field(default_factory=FaultConfig)
    encoding: str = "binary"
    watchdogs: WatchdogConfig = field(default_factory=WatchdogConfig)
    emulator_in_thread: bool = False
    emulator: bool = True
    keypoints: str = "sim"
    fri_port: int = 0
    fri_host: str = "127.0.0.1"
    controller_host: str | None = None
    source_in_process: bool = False
    realtime: bool = False
    shadow: bool = False

    @property
    def keypoints_kind(self) -> str:
        """``sim``, ``udp`` or ``replay``."""
        return parse_keypoints(self.keypoints)[0]


def task_stop_data(
    task: PickPlaceTask, model: RobotModel, cell: CellSpec, max_age_s: float, period_s: float
) -> Callable[[JointState, float], StopData]:
    """The observation's stop data on the task path, for a deployed robot.

    The returned function takes the executor's state and the age of the keypoint frame
    the decision rests on (now minus its capture time). The hazard reaches the stop
    command within that age, one frame period of the sensor (30 Hz: a hazard shows in
    the next frame), the planning time and the cell's reaction jitter, as the
    simulation's follow time is its sensor's latency, a frame period, the planning time
    and the jitter. The age is clamped to [0, ``max_age_s``]: the receiver drops older
    frames.
    """
    bound = StopBound(task.timing, model, control_period_s=period_s)
    links = keypoint_links(model, cell.robot.radii_m)
    beyond_age_s = (
        1.0 / DEPLOY_FRAME_RATE_HZ + cell.timing.planning_time_s + cell.timing.reaction_jitter_s
    )

    def stop_data(state: JointState, frame_age_s: float) -> StopData:
        age_s = min(max(frame_age_s, 0.0), max_age_s) if math.isfinite(frame_age_s) else max_age_s
        return bound.stop_data(state, age_s + beyond_age_s, links)

    return stop_data


def parse_keypoints(text: str) -> tuple[str, str]:
    """``sim[:OPERATOR]`` / ``udp://HOST:PORT`` / ``replay:FILE`` -> (kind, argument).

    Raises:
        ValueError: for anything else.
    """
    if text == "sim" or text.startswith("sim:"):
        return "sim", text[4:]
    if text.startswith("udp://") and text[6:].rpartition(":")[2].isdigit():
        return "udp", text[6:]
    if text.startswith("replay:") and len(text) > 7:
        return "replay", text[7:]
    raise ValueError(
        f"--keypoints must be sim[:OPERATOR], udp://HOST:PORT or replay:FILE, got {text!r}"
    )


def _emulator_child(
    connection: Any,
    client_address: tuple[str, int],
    config: EmulatorConfig,
    cell: str | None,
    duration_s: float,
    realtime: bool,
) -> None:
    """Child process: the emulator at the task's home pose, for ``duration_s`` or till told.

    At the end it sends its counts (:func:`emulator_counts`).
    """
    if realtime:
        set_realtime()
    emulator = _make_emulator(client_address, config, cell)
    stop = threading.Event()

    def wait_for_stop() -> None:
        with contextlib.suppress(EOFError, OSError):
            connection.recv()
        stop.set()

    with emulator:
        connection.send("ready")
        threading.Thread(target=wait_for_stop, daemon=True).start()
        emulator.run(duration_s, stop_event=stop)
        connection.send(emulator_counts(emulator, config.send_period_ms))


def emulator_counts(emulator: FriEmulator, send_period_ms: int) -> dict[str, float]:
    """What the emulator saw, its own lateness apart from the client's.

    While commanding (COMMANDING_WAIT or ACTIVE; ``commanding_sends`` of them):
    ``late_sends``, sends more than a quarter period behind schedule (the emulator,
    delayed by a busy machine); ``missed_replies``, expected replies late or missing
    (the client's, which the connection quality rates).
    """
    stats = emulator.stats
    replies = np.asarray(stats.reply_time_s) * 1e6
    # Count while commanding: before it the client is still starting (it does not reply).
    commanding = np.isin(np.frombuffer(stats.session, dtype=np.uint8), COMMANDING_STATES)
    missed = np.frombuffer(stats.missed_at, dtype=np.uint8).astype(bool)
    late = np.asarray(stats.send_late_s) > send_period_ms / 1000.0 / 4.0
    n = min(len(commanding), len(missed), len(late))
    return {
        "sent": stats.sent,
        "commanding_sends": int(commanding.sum()),
        "late_sends": int((late[:n] & commanding[:n]).sum()),
        "missed_replies": int((missed[:n] & commanding[:n]).sum()),
        "replies": stats.replies,
        "reply_p99_us": float(np.percentile(replies, 99)) if replies.size else math.nan,
    }


def _make_emulator(
    client_address: tuple[str, int], config: EmulatorConfig, cell_path: str | None
) -> FriEmulator:
    cell = load_cell(cell_path)
    model = RobotModel(cell.robot.urdf_path)
    # The emulator stands in for the robot: it needs the home pose, not the stop data.
    home = PickPlaceTask.from_cell(cell, model, cycles=1, check_stops=False).path.positions(0.0)
    return FriEmulator(client_address, config, model=model, home_q_rad=home)


class _Emulator:
    """The emulator in a child process or a thread, for a bounded time."""

    def __init__(self, client_address: tuple[str, int], config: DryRunConfig, run_s: float):
        emulator_config = EmulatorConfig(
            send_period_ms=config.send_period_ms, version=config.version, faults=config.faults
        )
        self.in_thread = config.emulator_in_thread
        self.send_period_ms = config.send_period_ms
        self.emulator: FriEmulator | None = None
        if self.in_thread:
            self.emulator = _make_emulator(client_address, emulator_config, config.cell)
            self._stop = threading.Event()
            self._thread = threading.Thread(
                target=self.emulator.run,
                args=(run_s,),
                kwargs={"stop_event": self._stop},
                daemon=True,
            )
            self._thread.start()
            return
        context = mp.get_context("spawn")
        self._parent, child = context.Pipe()
        self._process = context.Process(
            target=_emulator_child,
            args=(child, client_address, emulator_config, config.cell, run_s, config.realtime),
            daemon=True,
        )
        self._process.start()
        end = time.monotonic() + 60.0
        while not self._parent.poll(0.2):
            if not self._process.is_alive() or time.monotonic() > end:
                raise RuntimeError("the FRI emulator process did not start")
        self._parent.recv()

    def close(self) -> dict[str, float] | None:
        """End the emulator; its counts (:func:`emulator_counts`; None if it gave none)."""
        if self.in_thread:
            self._stop.set()
            self._thread.join(timeout=2.0)
            assert self.emulator is not None
            self.emulator.close()
            return emulator_counts(self.emulator, self.send_period_ms)
        counts = None
        with contextlib.suppress(OSError):
            self._parent.send("stop")
            if self._parent.poll(3.0):
                counts = self._parent.recv()
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=2.0)
        return counts


@dataclass
class DryRun:
    """A dry run's parts, for tests that reach into them (the emulator in a thread)."""

    outcome: DeployOutcome
    log_folder: Path
    frames_sent: int
    emulator: FriEmulator | None
    emulator_counts: dict[str, float] | None = None
    """The emulator's counts (:func:`emulator_counts`); None without an emulator."""


def dry_run(
    config: DryRunConfig,
    log_folder: str | Path,
    *,
    frame_filter: FrameFilter | None = None,
    policy: Any = None,
    during: Callable[[DeployRunner, FriEmulator | None], None] | None = None,
    stop_requested: threading.Event | None = None,
) -> DryRun:
    """Run a session (the dry run by default); log to ``log_folder``.

    Args:
        config: The settings.
        log_folder: Where ``run.json`` and ``cycles.jsonl`` go.
        frame_filter: Fault injection on a simulated keypoint stream (frame index,
            datagram -> the datagrams to send).
        policy: A policy object instead of ``config.policy`` (tests: a hanging one); it
            runs under ``config.shield`` too.
        during: Called from a helper thread once commanding is active (fault injection).
        stop_requested: Set it to ask for the category-2 stop and exit (a signal).

    Raises:
        ValueError: for invalid keypoint sources.
        OSError: when a socket cannot be bound.
    """
    session_start_s = time.time()
    kind, argument = parse_keypoints(config.keypoints)
    cell = load_cell(config.cell)
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(
        cell, model, cycles=config.cycles, control_period_s=config.send_period_ms / 1000.0
    )
    if policy is None:
        chosen = load_shielded(config.policy, config.shield, cell)
    elif config.shield != NO_SHIELD:
        chosen = shielded(policy, load(config.shield, cell), cell)
    else:
        chosen = policy
    operator = (argument or config.operator) if kind == "sim" else config.operator
    source = SimulatedOperator(cell, operator, seed=config.seed, sensor=config.sensor)
    folder = Path(log_folder)
    sample_s = config.send_period_ms / 1000.0
    stop_source = threading.Event()
    run_doc: dict[str, Any] = {
        "policy": getattr(chosen, "name", config.policy),
        # The shield in force: the flag's, or the one a trained model carries.
        "shield": chosen.shield.name if isinstance(chosen, ShieldedPolicy) else config.shield,
        "cell": str(cell.path),
        "operator": operator if kind == "sim" else None,
        "seed": config.seed,
        "sensor": config.sensor,
        "sensor_model": sensor_fields(source.sensor.config),
        "cycles": config.cycles,
        "keypoints": config.keypoints,
        "keypoints_kind": kind,
        "fri_version": config.version,
        "send_period_ms": config.send_period_ms,
        "sample_time_s": sample_s,
        "faults": asdict(config.faults),
        "watchdogs": asdict(config.watchdogs),
        "dry_run": config.emulator,
        "shadow": config.shadow,
        "source_start_s": None,
    }
    if kind == "udp":
        host, _, port = argument.rpartition(":")
        address = (host or "127.0.0.1", int(port))
        try:
            receiver = KeypointReceiver(address, max_age_s=config.watchdogs.max_age_s)
        except OSError as error:
            where = f"{address[0]}:{address[1]}"
            raise OSError(f"keypoint port {where}: {error.strerror or error}") from None
    else:
        receiver = KeypointReceiver(max_age_s=config.watchdogs.max_age_s)
    recording = read_recording(argument) if kind == "replay" else None
    log = CycleLog(folder)
    write_document(folder, RUN_FILE, run_doc)
    try:
        fri = FriProcess(
            FriSideConfig(
                cell=config.cell,
                cycles=config.cycles,
                send_period_ms=config.send_period_ms,
                version=config.version,
                address=(config.fri_host, config.fri_port),
                controller_host=config.controller_host,
                watchdogs=config.watchdogs,
                log_folder=str(folder),
                shadow=config.shadow,
                realtime=config.realtime,
                session_start_s=session_start_s,
            )
        )
    except (OSError, RuntimeError):
        receiver.close()
        log.close()
        raise
    run_doc["fri_address"] = list(fri.address)
    write_document(folder, RUN_FILE, run_doc)
    sender = KeypointSender(receiver.address, source.camera, encoding=config.encoding)
    threads: list[threading.Thread] = []
    sent = [0]
    runner = DeployRunner(
        fri,
        receiver,
        chosen,
        source.camera,
        model,
        config.watchdogs,
        log=log,
        stop_data=task_stop_data(task, model, cell, config.watchdogs.max_age_s, sample_s),
        lost_keypoints=lost_keypoints_for(cell, source.camera, source.sensor.config),
        latency_budget_s=cell.timing.reaction_jitter_s,
        home_rad=task.path.positions(0.0),
        send_period_s=sample_s,
        session_start_s=session_start_s,
    )
    if stop_requested is not None:
        runner.stop_requested = stop_requested
    emulator = (
        _Emulator(fri.address, config, config.duration_s + EMULATOR_SLACK_S)
        if config.emulator
        else None
    )

    def robot_q() -> np.ndarray | None:
        measured = runner.measured_rad
        return None if measured is None else np.array(measured)

    def stream(start_s: float) -> None:
        if recording is not None:
            sent[0] = stream_recording(
                recording, sender, start_s, config.duration_s, stop=stop_source
            )
        else:
            sent[0] = stream_simulated(
                source,
                sender,
                start_s,
                config.duration_s,
                stop=stop_source,
                robot_q=robot_q,
                model=model,
                frame_filter=frame_filter,
            )

    def on_active(start_s: float) -> None:
        run_doc["source_start_s"] = start_s
        write_document(folder, RUN_FILE, run_doc)
        runner.end_s = time.perf_counter() + config.duration_s
        if process is not None:
            process.start(start_s)
        elif kind != "udp":
            threads.append(threading.Thread(target=stream, args=(start_s,), daemon=True))
        if during is not None:
            held = emulator.emulator if emulator is not None else None
            threads.append(threading.Thread(target=during, args=(runner, held), daemon=True))
        for thread in threads:
            thread.start()

    process: SourceProcess | None = None
    if kind == "sim" and config.source_in_process and frame_filter is None:
        process = SourceProcess(
            receiver.address,
            str(cell.path),
            operator,
            seed=config.seed,
            sensor=config.sensor,
            encoding=config.encoding,
            duration_s=config.duration_s,
        )
        runner.robot_q_sink = process.set_robot_q
    elif kind == "sim":
        source.plan_ahead(config.duration_s)  # the thread's source, before its clock runs
    runner.on_active = on_active
    counts = None
    try:
        outcome = runner.run(config.duration_s + 1.0)
    finally:
        stop_source.set()
        for thread in threads:
            thread.join(timeout=2.0)
        if emulator is not None:
            counts = emulator.close()
            if counts is not None:
                log.write({"k": "x", "t": time.time(), **counts})
        if process is not None:
            process.close()
            sent[0] = process.sent
        fri.close()
        receiver.close()
        sender.close()
        log.close()
    held = emulator.emulator if emulator is not None else None
    return DryRun(outcome, folder, sent[0], held, counts)
