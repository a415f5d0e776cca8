"""Deploy a policy: live keypoints in, FRI out, watchdogs; or the dry run against the emulator.

The FRI client listens on --fri [HOST]:PORT (given a HOST, it accepts datagrams
from that controller host only); the policy acts on every keypoint frame of
--keypoints: udp://HOST:PORT (a pose estimator's datagrams, docs/hardware.md),
replay:FILE (a recording, JSON lines) or sim[:OPERATOR] (the scripted operator
through the sensor model, over UDP). The robot keypoints come from the measured
joints; the executor's positions go out every FRI sample. Any watchdog (no
keypoint frame for --missing-frames periods, a frame older than
--max-frame-age-ms, a policy that raises or misses --policy-deadline-ms) or FRI
anomaly stops the robot along its path (category 2) and holds it; Ctrl-C or
SIGTERM does the same, then exits.

--dry-run starts the controller emulator (5 ms send period) and the simulated
keypoint source itself, then judges the emulator's robot against the simulated
operator's true body with the benchmark's judge (see hri-env report). Every
cycle goes to --log DIR (cycles.jsonl; run.json, summary.json).
Exit status: 0; 1 if the robot was stopped by a watchdog or an anomaly; 2 for
bad arguments; 130 after a stop request.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hri_env.commands.arguments import add_sensor_argument, non_negative_int, positive_int

DEFAULT_LOG = Path("results/deploy")


def _fri_address(text: str) -> tuple[str | None, int]:
    host, sep, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not sep or not 1 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"expected [HOST]:PORT with a port 1-65535, got '{text}'")
    return host or None, number


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("--policy", default="scenario5", metavar="NAME|PATH", help="policy")
    parser.add_argument(
        "--shield",
        default="none",
        metavar="NAME|PATH",
        help="run the policy under this policy's shield: never faster than it (none)",
    )
    parser.add_argument("--cell", metavar="FILE", help="cell file (default: paper.toml)")
    parser.add_argument(
        "--fri",
        type=_fri_address,
        default=":30200",
        metavar="[HOST]:PORT",
        help="port the FRI client listens on, and the controller host to accept (:30200)",
    )
    parser.add_argument(
        "--listen", default="127.0.0.1", metavar="HOST", help="address the FRI client binds"
    )
    parser.add_argument("--fri-version", choices=("1", "2.5", "2.7"), default="2.7")
    parser.add_argument(
        "--keypoints",
        default="sim",
        metavar="udp://HOST:PORT|replay:FILE|sim[:OPERATOR]",
        help="keypoint source (sim)",
    )
    parser.add_argument("--duration", type=float, default=60.0, metavar="S", help="seconds (60)")
    parser.add_argument("--log", type=Path, default=DEFAULT_LOG, metavar="DIR", help="log folder")
    parser.add_argument("--dry-run", action="store_true", help="start the emulator and judge")
    parser.add_argument("--cycles", type=positive_int, default=20, help="task cycles (20)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="operator seed (0)")
    parser.add_argument("--operator", default="replace_object", help="simulated operator")
    add_sensor_argument(parser, "sensor of the simulated keypoint source (sim, --dry-run)")
    parser.add_argument(
        "--missing-frames",
        type=positive_int,
        default=3,
        metavar="N",
        help="stop after N frame periods without a keypoint frame (3)",
    )
    parser.add_argument(
        "--max-frame-age-ms",
        type=float,
        default=150.0,
        metavar="MS",
        help="stop on a frame captured longer ago on arrival (150)",
    )
    parser.add_argument(
        "--policy-deadline-ms",
        type=float,
        default=20.0,
        metavar="MS",
        help="stop when a decision takes longer (20)",
    )
    parser.add_argument(
        "--faults", default="", metavar="SPEC", help="FRI faults of the dry run's emulator"
    )
    parser.add_argument("--encoding", choices=("binary", "json"), default="binary")
    parser.add_argument(
        "--realtime", action="store_true", help="SCHED_FIFO for the FRI side (root or CAP_SYS_NICE)"
    )


def run(args: argparse.Namespace) -> int:
    """Run the session, print its outcome; judge it when the keypoints are simulated."""
    import signal
    import threading

    from hri_env.config import ConfigError
    from hri_env.hardware.dry_run import DryRunConfig, dry_run, parse_keypoints
    from hri_env.hardware.fri.bench import set_realtime
    from hri_env.hardware.fri.faults import FaultConfig
    from hri_env.hardware.runner import WatchdogConfig
    from hri_env.hardware.summary import summarize_log

    if not 0.0 < args.duration <= 24 * 3600:
        print("error: --duration must be in (0, 86400] seconds", file=sys.stderr)
        return 2
    try:
        parse_keypoints(args.keypoints)
        watchdogs = WatchdogConfig(
            missing_frames=args.missing_frames,
            max_age_s=args.max_frame_age_ms / 1000.0,
            policy_deadline_s=args.policy_deadline_ms / 1000.0,
        )
        faults = FaultConfig.parse(args.faults, seed=args.seed) if args.faults else FaultConfig()
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    host, port = args.fri
    config = DryRunConfig(
        policy=args.policy,
        shield=args.shield,
        cell=args.cell,
        operator=args.operator,
        seed=args.seed,
        sensor=args.sensor,
        cycles=args.cycles,
        duration_s=args.duration,
        version=args.fri_version,
        faults=faults,
        encoding=args.encoding,
        watchdogs=watchdogs,
        emulator=args.dry_run,
        keypoints=args.keypoints,
        fri_port=0 if args.dry_run else port,
        fri_host="127.0.0.1" if args.dry_run else args.listen,
        controller_host=host,
        source_in_process=True,
        realtime=args.realtime,
    )
    if args.realtime and not set_realtime():
        print("warning: SCHED_FIFO refused; running with default scheduling", file=sys.stderr)
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    what = "dry run against the FRI emulator" if args.dry_run else f"FRI client on port {port}"
    print(f"deploy {args.policy}: {what}, keypoints {args.keypoints}, log {args.log}", flush=True)
    try:
        session = dry_run(config, args.log, stop_requested=stop)
    except (ValueError, ConfigError, OSError, RuntimeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    outcome = session.outcome
    summary = summarize_log(args.log)
    print(
        f"{outcome.cycles} FRI cycles, {outcome.decisions} decisions, "
        f"finished: {outcome.finished}; decision latency p50 "
        f"{summary['latency_p50_us']:.0f} us, p99 {summary['latency_p99_us']:.0f} us"
    )
    for event in outcome.events:
        if event.startswith("stop"):
            print(f"  {event}")
    if "shield_interventions" in summary:
        print(
            f"shield {summary['shield']}: {summary['shield_interventions']} interventions in "
            f"{summary['shield_decisions']} decisions"
        )
    if summary.get("metrics"):
        metrics = summary["metrics"]
        print(
            f"judged: task_time_s {metrics['task_time_s']:.2f}, cycles {metrics['cycles']}, "
            f"violation_time_s {metrics['violation_time_s']:.3f}, unsafe_contacts "
            f"{metrics['unsafe_contacts']}"
        )
    if stop.is_set():
        return 130
    return 1 if outcome.stop_reason is not None else 0
