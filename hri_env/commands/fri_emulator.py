"""Run the KUKA controller emulator: an FRI session over UDP with a client.

Like the robot controller, it sends a monitoring message every --send-period-ms
to the client's address (--client, default 127.0.0.1:30200) from a socket of
its own, rates the replies (connection quality), opens commanding once the
quality is GOOD (unless --no-auto-command), applies the commanded joint
positions to the simulated robot (starting at the task's home pose of --cell)
and answers a jump beyond the velocity limits with a safety stop. It prints
the session state and quality whenever they change and a summary at the end;
it stops after --duration seconds or on Ctrl-C with an IDLE message.
Faults (--faults drop=0.01,delay=0.02,...) are drawn from --seed.
Exit status: 0; 2 for bad arguments; 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from hri_env.commands.arguments import host_port, non_negative_int

VERSIONS = ("1", "2.5", "2.7")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--client",
        type=host_port,
        default="127.0.0.1:30200",
        metavar="HOST:PORT",
        help="where the client listens (default: %(default)s)",
    )
    parser.add_argument(
        "--bind", default="127.0.0.1", metavar="HOST", help="address of the emulator's socket"
    )
    parser.add_argument(
        "--send-period-ms", type=int, choices=(1, 2, 5, 10), default=None, help="send period"
    )
    parser.add_argument("--receive-multiplier", type=int, default=1, help="reply every n-th")
    parser.add_argument("--version", choices=VERSIONS, default="2.7", help="FRI dialect")
    parser.add_argument("--cell", metavar="FILE", help="cell file (robot and home pose)")
    parser.add_argument("--duration", type=float, default=60.0, metavar="S", help="seconds to run")
    parser.add_argument(
        "--no-auto-command",
        action="store_true",
        help="stay in MONITORING_READY instead of opening commanding by itself",
    )
    parser.add_argument(
        "--faults", default="", metavar="SPEC", help="e.g. drop=0.01,delay=0.02,delay_cycles=3"
    )
    parser.add_argument(
        "--realtime", action="store_true", help="run under SCHED_FIFO (root or CAP_SYS_NICE)"
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="fault seed")


def run(args: argparse.Namespace) -> int:
    """Run the emulator for --duration seconds."""
    from hri_env.cell import load_cell
    from hri_env.config import ConfigError
    from hri_env.hardware.fri.bench import set_realtime
    from hri_env.hardware.fri.emulator import (
        DEFAULT_SEND_PERIOD_MS,
        EmulatorConfig,
        FriEmulator,
        home_position,
    )
    from hri_env.hardware.fri.faults import FaultConfig
    from hri_env.hardware.fri.quality import QUALITY_NAMES, SESSION_STATE_NAMES
    from hri_env.robot.model import RobotModel

    if not 0.0 < args.duration <= 24 * 3600:
        print("error: --duration must be in (0, 86400] seconds", file=sys.stderr)
        return 2
    try:
        faults = FaultConfig.parse(args.faults, seed=args.seed)
        config = EmulatorConfig(
            send_period_ms=args.send_period_ms or DEFAULT_SEND_PERIOD_MS,
            receive_multiplier=args.receive_multiplier,
            version=args.version,
            auto_command=not args.no_auto_command,
            faults=faults,
        )
        cell = load_cell(args.cell)
    except (ValueError, ConfigError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    model = RobotModel(cell.robot.urdf_path)
    home = home_position(args.cell, model)
    if args.realtime and not set_realtime():
        print("warning: SCHED_FIFO refused; running with default scheduling", file=sys.stderr)
    stop = threading.Event()
    with FriEmulator(
        args.client, config, model=model, home_q_rad=home, bind_host=args.bind
    ) as emulator:
        host, port = emulator.address
        print(
            f"FRI {args.version} emulator on {host}:{port} -> client {args.client[0]}:"
            f"{args.client[1]}, every {config.send_period_ms} ms"
            + (f", faults {args.faults}" if faults.any else "")
        )
        watcher = threading.Thread(
            target=_watch,
            args=(emulator, stop, SESSION_STATE_NAMES, QUALITY_NAMES, time.monotonic()),
            daemon=True,
        )
        watcher.start()
        status = 0
        try:
            emulator.run(args.duration, stop_event=stop)
        except KeyboardInterrupt:
            emulator.stop()
            status = 130
        stop.set()
        watcher.join(timeout=1.0)
        stats = emulator.stats
        replies = sorted(stats.reply_time_s)
        p99 = replies[int(0.99 * (len(replies) - 1))] * 1e6 if replies else float("nan")
        late = stats.late_sends(config.send_period_ms / 1000.0 / 4.0)
        print(
            f"sent {stats.sent} ({late} of them late by over a quarter period: this "
            f"emulator's own), replies {stats.replies}, late or missing replies (the "
            f"client's) {stats.missed}, reply p99 {p99:.0f} µs, safety stops "
            f"{stats.safety_stops}, faults {emulator.fault_counts}"
        )
        if emulator.last_safety_reason:
            print(f"last safety stop: {emulator.last_safety_reason}")
    return status


def _watch(emulator, stop: threading.Event, states: dict, qualities: dict, start_s: float) -> None:
    """Print the session state and quality when they change (polled every 50 ms), timed."""
    last = None
    while not stop.wait(0.05):
        now = (emulator.session_state, emulator.quality, emulator.safety_state)
        if now != last:
            safety = "" if now[2] == 0 else f" safety stop ({emulator.last_safety_reason})"
            since = time.monotonic() - start_s
            print(
                f"  {since:7.2f} s  {states[now[0]]:<17} quality {qualities[now[1]]}{safety}",
                flush=True,
            )
            last = now
