"""Deploy a policy: live keypoints in, FRI out, watchdogs; or the dry run against the emulator.

The FRI client listens on --listen HOST:PORT in a process of its own (with
--controller HOST it accepts datagrams from that host only); the policy acts on
every keypoint frame of --keypoints: udp://HOST:PORT (a pose estimator's
datagrams, docs/hardware.md), replay:FILE (a recording, JSON lines) or
sim[:OPERATOR] (the scripted operator through the sensor model, over UDP). The
robot keypoints come from the measured joints; the executor's positions go out
every FRI sample. A self-test times the decisions before commanding. Any
watchdog (no keypoint frame for --missing-frames periods, a frame older than
--max-frame-age-ms, a policy that raises or misses --policy-deadline-ms, the
decisions' latency p99 over the cell's reaction jitter) or FRI anomaly stops
the robot along its path (category 2) and holds it; Ctrl-C or SIGTERM does the
same, then exits.

--dry-run starts the controller emulator (5 ms send period) and the simulated
keypoint source itself, then judges the emulator's robot against the simulated
operator's true body with the benchmark's judge (see hri-env report). --shadow
holds the robot at home and logs what the policy would command. Every cycle
goes to --log DIR (cycles.jsonl; run.json, summary.json). The last line says
why the run ended. Exit status: 0; 1 if the robot was stopped by a watchdog or
an anomaly; 2 for bad arguments (a port in use: which one); 130 after a stop
request.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hri_env.commands.arguments import (
    add_sensor_argument,
    host_port,
    non_negative_int,
    positive_int,
)

if TYPE_CHECKING:
    from hri_env.hardware.runner import DeployOutcome

DEFAULT_LOG = Path("results/deploy")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("--policy", default="scenario5", metavar="NAME|PATH", help="policy")
    parser.add_argument(
        "--shield",
        default="none",
        metavar="NAME|PATH",
        help="run the policy under this policy's shield: never faster than it",
    )
    parser.add_argument("--cell", metavar="FILE", help="cell file (default: paper.toml)")
    parser.add_argument(
        "--listen",
        type=host_port,
        default="127.0.0.1:30200",
        metavar="HOST:PORT",
        help="address the FRI client listens on (a robot network's interface on hardware; "
        "the dry run takes any free port on 127.0.0.1)",
    )
    parser.add_argument(
        "--controller",
        metavar="HOST",
        help="accept FRI datagrams from this host only (the robot controller)",
    )
    parser.add_argument(
        "--fri-version", choices=("1", "2.5", "2.7"), default="2.7", help="FRI dialect"
    )
    parser.add_argument(
        "--keypoints",
        default="sim",
        metavar="udp://HOST:PORT|replay:FILE|sim[:OPERATOR]",
        help="keypoint source",
    )
    parser.add_argument("--duration", type=float, default=60.0, metavar="S", help="seconds")
    parser.add_argument("--log", type=Path, default=DEFAULT_LOG, metavar="DIR", help="log folder")
    parser.add_argument("--dry-run", action="store_true", help="start the emulator and judge")
    parser.add_argument(
        "--shadow",
        action="store_true",
        help="hold the robot at home; run the policy on the live keypoints and log what it "
        "would command (hri-env report shows it)",
    )
    parser.add_argument("--cycles", type=positive_int, default=20, help="task cycles")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="operator seed")
    parser.add_argument("--operator", default="replace_object", help="simulated operator")
    add_sensor_argument(parser, "sensor of the simulated keypoint source (sim, --dry-run)")
    parser.add_argument(
        "--missing-frames",
        type=positive_int,
        default=3,
        metavar="N",
        help="stop after N frame periods without a keypoint frame",
    )
    parser.add_argument(
        "--max-frame-age-ms",
        type=float,
        default=150.0,
        metavar="MS",
        help="stop on a frame captured longer ago on arrival",
    )
    parser.add_argument(
        "--policy-deadline-ms",
        type=float,
        default=20.0,
        metavar="MS",
        help="stop when a decision takes longer",
    )
    parser.add_argument(
        "--faults", default="", metavar="SPEC", help="FRI faults of the dry run's emulator"
    )
    parser.add_argument(
        "--encoding",
        choices=("binary", "json"),
        default="binary",
        help="keypoint datagram encoding of the simulated source",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="SCHED_FIFO for the FRI client's process (and the dry run's emulator) and, at a "
        "lower priority, the decisions (root or CAP_SYS_NICE)",
    )


def run(args: argparse.Namespace) -> int:
    """Run the session, print its outcome; judge it when the keypoints are simulated."""
    import signal
    import threading

    from hri_env.bench.oracle import DEPLOY_REFUSAL, is_oracle
    from hri_env.config import ConfigError
    from hri_env.hardware.dry_run import DryRunConfig, dry_run, parse_keypoints
    from hri_env.hardware.fri.bench import set_realtime
    from hri_env.hardware.fri.faults import FaultConfig
    from hri_env.hardware.runner import DECISION_PRIORITY
    from hri_env.hardware.summary import summarize_log
    from hri_env.hardware.watchdogs import WatchdogConfig

    if is_oracle(args.policy):
        print(f"error: --policy {args.policy}: {DEPLOY_REFUSAL}", file=sys.stderr)
        return 2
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
    host, port = args.listen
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
        fri_host="127.0.0.1" if args.dry_run else host,
        controller_host=args.controller,
        source_in_process=True,
        realtime=args.realtime,
        shadow=args.shadow,
    )
    if args.realtime and not set_realtime(DECISION_PRIORITY):
        print("warning: SCHED_FIFO refused; running with default scheduling", file=sys.stderr)
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    what = "dry run against the FRI emulator" if args.dry_run else f"FRI client on {host}:{port}"
    mode = ", shadow (the robot holds)" if args.shadow else ""
    print(f"deploy {args.policy}: {what}{mode}, keypoints {args.keypoints}, log {args.log}")
    sys.stdout.flush()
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
    print(f"ended: {_ended(outcome)}")
    print(
        f"{outcome.cycles} FRI cycles, {outcome.decisions} decisions; decision latency p50 "
        f"{summary['latency_p50_us']:.0f} us, p99 {summary['latency_p99_us']:.0f} us; frame "
        f"in to command applied p99 {summary['frame_to_command_p99_us']:.0f} us; FRI reply "
        f"p99 {summary['fri_reply_p99_us']:.0f} us"
    )
    keypoints = summary.get("keypoints_received") or {}
    if keypoints.get("malformed") or keypoints.get("stale"):
        print(
            f"keypoint datagrams: {keypoints['datagrams']}, malformed (dropped) "
            f"{keypoints['malformed']}, stale {keypoints['stale']}"
        )
    if "shield_interventions" in summary:
        print(
            f"shield {summary['shield']}: {summary['shield_interventions']} interventions in "
            f"{summary['shield_decisions']} decisions"
        )
    if args.shadow and summary.get("would_command"):
        shares = ", ".join(f"{k} {v:.0%}" for k, v in summary["would_command"].items())
        print(f"shadow: the policy would have commanded {shares} of its decisions")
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


def _ended(outcome: DeployOutcome) -> str:
    """Why the run ended, in words."""
    if outcome.stop_reason is not None:
        held = {"stopped": "stopped, then at rest", "duration": "held to the duration"}
        return f"stop: {outcome.stop_reason} ({held.get(outcome.ended_by, outcome.ended_by)})"
    return {
        "duration": "duration reached",
        "task finished": "every task cycle done",
        "crash": "the FRI process died",
        "idle": "the controller ended the session",
    }.get(outcome.ended_by, outcome.ended_by)
