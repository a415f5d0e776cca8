"""The deployed chain against the controller emulator and a simulated operator, judged.

Hardware in the loop without hardware: the FRI emulator (in a child process
of its own, or a thread for tests), a simulated camera + pose estimator
streaming keypoint datagrams over UDP, and the deploy runner between them,
all on 127.0.0.1. The log is then judged on the emulator's clock
(:func:`~hri_env.hardware.judge_log.judge_log`).
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.cell import load_cell
from hri_env.hardware.fri.client import FriClient
from hri_env.hardware.fri.emulator import EmulatorConfig, FriEmulator
from hri_env.hardware.fri.faults import FaultConfig
from hri_env.hardware.keypoint_stream import KeypointReceiver, KeypointSender
from hri_env.hardware.log import RUN_FILE, CycleLog, write_document
from hri_env.hardware.runner import DeployOutcome, DeployRunner, WatchdogConfig
from hri_env.hardware.sim_source import SimulatedOperator, stream_simulated
from hri_env.hardware.task_motion import TaskMotion
from hri_env.policies import load
from hri_env.robot.model import RobotModel
from hri_env.robot.task import PickPlaceTask

DRY_RUN_SEND_PERIOD_MS = 5
"""The FRI work's default: the fastest period Python held under default scheduling here."""

FrameFilter = Callable[[int, bytes], list[bytes]]


@dataclass(frozen=True)
class DryRunConfig:
    """Settings of a dry run.

    Attributes:
        policy: Policy name or path.
        cell: Cell file (None: the paper cell).
        operator: Operator of the simulated source.
        seed: Seeds the operator and the sensor (as the benchmark's episode seed).
        sensor: ``"nominal"`` or ``"perfect"``.
        cycles: Task cycles.
        duration_s: Longest run.
        version: FRI dialect.
        send_period_ms: The emulator's send period.
        faults: FRI fault injection on the emulator's datagrams.
        encoding: Keypoint datagram encoding.
        watchdogs: The runner's limits.
        emulator_in_thread: Run the emulator in a thread of this process (tests)
            instead of a child process.
    """

    policy: str = "scenario5"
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


def _emulator_child(
    connection: Any,
    client_address: tuple[str, int],
    config: EmulatorConfig,
    cell: str | None,
    duration_s: float,
) -> None:
    """Child process: the emulator at the task's home pose, for ``duration_s``."""
    emulator = _make_emulator(client_address, config, cell)
    with emulator:
        connection.send("ready")
        emulator.run(duration_s)
        connection.send(emulator.stats.sent)


def _make_emulator(
    client_address: tuple[str, int], config: EmulatorConfig, cell_path: str | None
) -> FriEmulator:
    cell = load_cell(cell_path)
    model = RobotModel(cell.robot.urdf_path)
    home = PickPlaceTask.from_cell(cell, model, cycles=1).path.positions(0.0)
    return FriEmulator(client_address, config, model=model, home_q_rad=home)


class _Emulator:
    """The emulator in a child process or a thread, for a bounded time."""

    def __init__(self, client_address: tuple[str, int], config: DryRunConfig, run_s: float):
        emulator_config = EmulatorConfig(
            send_period_ms=config.send_period_ms, version=config.version, faults=config.faults
        )
        self.in_thread = config.emulator_in_thread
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
            args=(child, client_address, emulator_config, config.cell, run_s),
            daemon=True,
        )
        self._process.start()
        end = time.monotonic() + 60.0
        while not self._parent.poll(0.2):
            if not self._process.is_alive() or time.monotonic() > end:
                raise RuntimeError("the FRI emulator process did not start")
        self._parent.recv()

    def close(self) -> None:
        if self.in_thread:
            self._stop.set()
            self._thread.join(timeout=2.0)
            assert self.emulator is not None
            self.emulator.close()
            return
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=2.0)


@dataclass
class DryRun:
    """A dry run's parts, for tests that reach into them (the emulator in a thread)."""

    outcome: DeployOutcome
    log_folder: Path
    frames_sent: int
    emulator: FriEmulator | None


def dry_run(
    config: DryRunConfig,
    log_folder: str | Path,
    *,
    frame_filter: FrameFilter | None = None,
    policy: Any = None,
    during: Callable[[DeployRunner, FriEmulator | None], None] | None = None,
    stop_requested: threading.Event | None = None,
) -> DryRun:
    """Run the chain against the emulator and a simulated operator; log to ``log_folder``.

    Args:
        config: The settings.
        log_folder: Where ``run.json`` and ``cycles.jsonl`` go.
        frame_filter: Fault injection on the keypoint stream (frame index, datagram ->
            the datagrams to send).
        policy: A policy object instead of ``config.policy`` (tests: a hanging one).
        during: Called from a helper thread once commanding is active (fault injection).
        stop_requested: Set it to ask for the category-2 stop and exit (a signal).
    """
    cell = load_cell(config.cell)
    model = RobotModel(cell.robot.urdf_path)
    task = PickPlaceTask.from_cell(cell, model, cycles=config.cycles)
    chosen = load(config.policy, cell) if policy is None else policy
    source = SimulatedOperator(cell, config.operator, seed=config.seed, sensor=config.sensor)
    folder = Path(log_folder)
    log = CycleLog(folder)
    motion = TaskMotion(task, model, cell, planning_time_s=cell.timing.planning_time_s)
    sample_s = config.send_period_ms / 1000.0
    stop_source = threading.Event()
    run_doc: dict[str, Any] = {
        "policy": getattr(chosen, "name", config.policy),
        "cell": str(cell.path),
        "operator": config.operator,
        "seed": config.seed,
        "sensor": config.sensor,
        "cycles": config.cycles,
        "keypoints": f"sim:{config.operator}",
        "keypoints_kind": "sim",
        "fri_version": config.version,
        "send_period_ms": config.send_period_ms,
        "sample_time_s": sample_s,
        "faults": asdict(config.faults),
        "watchdogs": asdict(config.watchdogs),
        "dry_run": True,
        "source_start_s": None,
    }
    write_document(folder, RUN_FILE, run_doc)
    receiver = KeypointReceiver(max_age_s=config.watchdogs.max_age_s)
    client = FriClient(
        motion,
        model=model,
        version=config.version,
        address=("127.0.0.1", 0),
        receive_timeout_s=0.1,
    )
    sender = KeypointSender(receiver.address, source.camera, encoding=config.encoding)
    threads: list[threading.Thread] = []
    sent = [0]
    runner = DeployRunner(client, receiver, chosen, source.camera, model, config.watchdogs, log=log)
    if stop_requested is not None:
        runner.stop_requested = stop_requested
    emulator = _Emulator(client.address, config, config.duration_s + 5.0)

    def robot_q() -> np.ndarray | None:
        measured = client.measured_rad
        return None if measured is None else np.array(measured)

    def on_active(start_s: float) -> None:
        run_doc["source_start_s"] = start_s
        write_document(folder, RUN_FILE, run_doc)

        def stream() -> None:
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

        threads.append(threading.Thread(target=stream, name="keypoints", daemon=True))
        if during is not None:
            threads.append(
                threading.Thread(target=during, args=(runner, emulator.emulator), daemon=True)
            )
        for thread in threads:
            thread.start()

    runner.on_active = on_active
    try:
        outcome = runner.run(config.duration_s + 1.0)
    finally:
        stop_source.set()
        for thread in threads:
            thread.join(timeout=2.0)
        emulator.close()
        client.close()
        receiver.close()
        sender.close()
        log.close()
    return DryRun(outcome, folder, sent[0], emulator.emulator)
