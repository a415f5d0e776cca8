"""The FRI latency benchmark: the client against the emulator, in two processes, in real time.

The emulator runs in a child process (its own interpreter, so the two never
share a GIL) and measures what a controller sees: for every monitoring message
the reply time (reception of the reply minus sending of the message) and
whether the reply came before the next message went out. The client runs in
this process with its SpeedExecutor moving joint 4 out and back.

Both sides freeze the garbage collector's view of the objects built during
set-up (``gc.freeze``), so a collection never walks the model and the numpy
arrays in the middle of a cycle.
"""

from __future__ import annotations

import gc
import io
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.fileio import atomic_write
from hri_env.hardware.fri import messages_pb2 as pb

BENCH_JOINT = 4
BENCH_AMPLITUDE_RAD = 0.3


@dataclass(frozen=True)
class BenchResult:
    """Figures of one benchmark run at one send period.

    Attributes:
        send_period_ms: Send period.
        version: FRI dialect.
        duration_s: Emulator run time.
        cycles: Monitoring messages sent.
        replies: Replies received.
        missed: Cycles whose reply did not arrive before the next message.
        missed_active: Those of them while the session was COMMANDING_ACTIVE.
        reply_p50_us, reply_p99_us, reply_max_us: Reply time percentiles.
        send_late_p99_us: 99th percentile of how late the emulator sent (its own jitter).
        active_fraction: Share of cycles in COMMANDING_ACTIVE.
        quality_fractions: Share of cycles at each quality (name -> fraction).
        client_anomalies: Anomalies the client latched.
        load_before, load_after: 1-minute load average before and after.
        realtime: Whether both processes ran under SCHED_FIFO.
        spin_us: How long the emulator busy-polled for each reply.
    """

    send_period_ms: int
    version: str
    duration_s: float
    cycles: int
    replies: int
    missed: int
    missed_active: int
    reply_p50_us: float
    reply_p99_us: float
    reply_max_us: float
    send_late_p99_us: float
    active_fraction: float
    quality_fractions: dict[str, float]
    client_anomalies: list[str]
    load_before: float
    load_after: float
    realtime: bool
    spin_us: float = 0.0

    @property
    def holds(self) -> bool:
        """0 missed cycles while commanding and p99 reply time under 300 µs."""
        return self.missed_active == 0 and self.reply_p99_us < 300.0


REALTIME_PRIORITY = 20
"""SCHED_FIFO priority of both processes with ``realtime`` (1-99; the kernel keeps 5 % of
each second for other tasks: sched_rt_runtime_us)."""


def _pin(cpu: int | None) -> None:
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})


def set_realtime(priority: int = REALTIME_PRIORITY) -> bool:
    """Run this process under SCHED_FIFO, as FRI clients on a real-time host do.

    Processes it starts later run under default scheduling (SCHED_RESET_ON_FORK): a
    child that should be real-time asks for it itself, and no busy child inherits a
    priority that starves the machine.

    Returns:
        Whether it worked (it needs root or CAP_SYS_NICE, and Linux).
    """
    try:
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (AttributeError, PermissionError, OSError):
        return False
    return True


def _emulator_main(
    connection: Any,
    client_address: tuple[str, int],
    period_ms: int,
    version: str,
    duration_s: float,
    cell_path: str | None,
    cpu: int | None,
    realtime: bool,
    spin_s: float,
) -> None:
    """Child process: build the emulator, wait for the go, run, send back the figures."""
    from hri_env.cell import load_cell
    from hri_env.hardware.fri.emulator import EmulatorConfig, FriEmulator, home_position
    from hri_env.robot.model import RobotModel

    _pin(cpu)
    cell = load_cell(cell_path)
    model = RobotModel(cell.robot.urdf_path)
    home = home_position(cell_path, model)
    config = EmulatorConfig(send_period_ms=period_ms, version=version, spin_s=spin_s)
    with FriEmulator(client_address, config, model=model, home_q_rad=home) as emulator:
        gc.collect()
        gc.freeze()
        connection.send((home.tolist(), set_realtime() if realtime else False))
        connection.recv()  # go
        stats = emulator.run(duration_s)
        connection.send(
            {
                "sent": stats.sent,
                "replies": stats.replies,
                "missed": stats.missed,
                "reply_time_s": np.frombuffer(stats.reply_time_s, dtype=np.float64).copy(),
                "quality": np.frombuffer(bytes(stats.quality), dtype=np.uint8).copy(),
                "session": np.frombuffer(bytes(stats.session), dtype=np.uint8).copy(),
                "send_late_s": np.frombuffer(stats.send_late_s, dtype=np.float64).copy(),
                "missed_at": np.frombuffer(bytes(stats.missed_at), dtype=np.uint8).copy(),
            }
        )


def run_bench(
    period_ms: int,
    duration_s: float,
    *,
    version: str = "2.7",
    cell_path: str | None = None,
    cpu: int | None = None,
    port: int = 0,
    realtime: bool = False,
    spin_s: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> tuple[BenchResult, dict[str, np.ndarray]]:
    """Run the client against the emulator for ``duration_s`` at ``period_ms``.

    Args:
        period_ms: Send period.
        duration_s: How long the emulator sends.
        version: FRI dialect.
        cell_path: Cell file (robot, speeds, home pose).
        cpu: Pin both processes to this CPU.
        port: Client port (0: any free one).
        realtime: Run both processes under SCHED_FIFO (:func:`set_realtime`).
        spin_s: The emulator busy-polls this long for each reply
            (:attr:`~hri_env.hardware.fri.emulator.EmulatorConfig.spin_s`).
        progress: Called with the elapsed seconds about once a second.

    Returns:
        The figures and the raw series (reply times, quality and session per cycle).
    """
    from hri_env.cell import load_cell
    from hri_env.hardware.fri.client import FriClient
    from hri_env.hardware.fri.motion import ExecutorMotion, excursion_planner
    from hri_env.robot.model import RobotModel

    cell = load_cell(cell_path)
    model = RobotModel(cell.robot.urdf_path)
    motion = ExecutorMotion(excursion_planner(model, cell, BENCH_JOINT, BENCH_AMPLITUDE_RAD))
    load_before = os.getloadavg()[0]
    with FriClient(
        motion, model=model, version=version, address=("127.0.0.1", port), receive_timeout_s=0.5
    ) as client:
        context = mp.get_context("spawn")
        options = (cpu, realtime, spin_s)
        parent, child = context.Pipe()
        process = context.Process(
            target=_emulator_main,
            args=(child, client.address, period_ms, version, duration_s, cell_path, *options),
            daemon=True,
        )
        process.start()
        emulator_realtime = client_realtime = False
        try:
            _wait_for(parent, process, 60.0, "did not start")
            home_list, emulator_realtime = parent.recv()
            client.prepare(np.array(home_list), period_ms / 1000.0)
            _pin(cpu)
            client_realtime = set_realtime() if realtime else False
            gc.collect()
            gc.freeze()
            parent.send("go")
            start = time.monotonic()
            end, report = start + duration_s + 5.0, start + 1.0
            while (now := time.monotonic()) < end:
                if client.step().state == pb.IDLE:
                    break
                if progress is not None and now >= report:
                    progress(now - start)
                    report += 1.0
            _wait_for(parent, process, 30.0, "sent no results")
            raw = parent.recv()
        finally:
            gc.unfreeze()
            process.join(timeout=10.0)
            if process.is_alive():
                process.terminate()
            if client_realtime:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    realtime_used = bool(emulator_realtime and client_realtime)
    result = _summarise(raw, period_ms, version, duration_s, client, load_before, realtime_used)
    return replace(result, spin_us=spin_s * 1e6), raw


def _wait_for(connection: Any, process: Any, timeout_s: float, what: str) -> None:
    """Wait for the child's next message; fail early if it died."""
    end = time.monotonic() + timeout_s
    while not connection.poll(0.2):
        if not process.is_alive():
            raise RuntimeError(f"the emulator process exited ({process.exitcode}) and {what}")
        if time.monotonic() > end:
            raise RuntimeError(f"the emulator process {what} within {timeout_s:g} s")


def _summarise(
    raw: dict[str, Any],
    period_ms: int,
    version: str,
    duration_s: float,
    client: Any,
    load_before: float,
    realtime: bool,
) -> BenchResult:
    from hri_env.hardware.fri.quality import QUALITY_NAMES

    replies = raw["reply_time_s"] * 1e6
    quality, session = raw["quality"], raw["session"]
    cycles = len(session)
    active = session == pb.COMMANDING_ACTIVE
    was_active = np.concatenate([[False], active[:-1]])  # cycle k rates the reply to k - 1
    missed_active = int(np.count_nonzero(raw["missed_at"].astype(bool) & was_active))
    return BenchResult(
        send_period_ms=period_ms,
        version=version,
        duration_s=duration_s,
        cycles=int(raw["sent"]),
        replies=int(raw["replies"]),
        missed=int(raw["missed"]),
        missed_active=missed_active,
        reply_p50_us=float(np.percentile(replies, 50)) if replies.size else float("nan"),
        reply_p99_us=float(np.percentile(replies, 99)) if replies.size else float("nan"),
        reply_max_us=float(replies.max()) if replies.size else float("nan"),
        send_late_p99_us=float(np.percentile(raw["send_late_s"] * 1e6, 99)),
        active_fraction=float(active.mean()) if cycles else 0.0,
        quality_fractions={
            name: float((quality == value).mean()) for value, name in QUALITY_NAMES.items()
        },
        client_anomalies=list(client.stats.anomalies),
        load_before=load_before,
        load_after=os.getloadavg()[0],
        realtime=realtime,
    )


def save_plot(result: BenchResult, raw: dict[str, np.ndarray], path: str | Path) -> Path:
    """Reply time per reply and quality per cycle, as a PNG (written atomically)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from hri_env.hardware.fri.quality import QUALITY_NAMES, SESSION_STATE_NAMES

    figure = Figure(figsize=(9, 7))
    FigureCanvasAgg(figure)
    top, middle, bottom = figure.subplots(3, 1, height_ratios=(3, 1, 1))
    replies = raw["reply_time_s"] * 1e6
    top.plot(np.arange(replies.size), replies, ".", markersize=1.5, color="#1f77b4")
    for value, label, style, where in (
        (result.reply_p99_us, "p99", "--", "bottom"),
        (300.0, "300 µs aim", ":", "top"),
        (result.send_period_ms * 1000.0, "send period", "-", "bottom"),
    ):
        top.axhline(value, linestyle=style, color="#444444", linewidth=1)
        top.annotate(label, (replies.size, value), fontsize=8, va=where, ha="right")
    top.set_yscale("log")
    top.set_ylabel("reply time (µs)")
    top.set_xlabel("reply")
    top.set_title(
        f"FRI {result.version} at {result.send_period_ms} ms: p50 {result.reply_p50_us:.0f} µs, "
        f"p99 {result.reply_p99_us:.0f} µs, max {result.reply_max_us:.0f} µs, "
        f"missed {result.missed} ({result.missed_active} while commanding)"
        + (", SCHED_FIFO" if result.realtime else ""),
        fontsize=9,
    )
    t_s = np.arange(raw["quality"].size) * result.send_period_ms / 1000.0
    middle.step(t_s, raw["quality"], where="post", color="#2ca02c")
    middle.set_yticks(list(QUALITY_NAMES), list(QUALITY_NAMES.values()), fontsize=7)
    middle.set_ylabel("quality", fontsize=8)
    bottom.step(t_s, raw["session"], where="post", color="#ff7f0e")
    bottom.set_yticks(list(SESSION_STATE_NAMES), list(SESSION_STATE_NAMES.values()), fontsize=7)
    bottom.set_ylabel("session", fontsize=8)
    bottom.set_xlabel("time (s)")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return atomic_write(path, buffer.getvalue())


def result_dict(result: BenchResult) -> dict[str, Any]:
    """The figures as a JSON-ready dict, with ``holds``."""
    return {**asdict(result), "holds": result.holds}
