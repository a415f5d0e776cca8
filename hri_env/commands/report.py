"""Report a deploy log: the benchmark's metrics for the deployed chain and a timeline PNG.

Reads LOG (the --log folder of hri-env deploy). A run whose keypoints were
simulated (the dry run, or --keypoints sim) is judged on the controller's clock
against the simulated operator's true body with the benchmark's judge; the row
has the keys of one run in the benchmark's results.json (task_time_s over the
completed cycles, cycles, violation_time_s, unsafe_contacts, ...). Also: the
decision latency (keypoint datagram in to command handed over, and to command
applied by the FRI process), the FRI reply time, the start-up self-test,
watchdog stops, why the run ended, the keypoint datagrams dropped, in shadow
mode what the policy would have commanded, and timeline.png in LOG. --json
prints the summary as JSON.
Exit status: 0; 2 when LOG is not a deploy log.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("log", type=Path, metavar="LOG", help="a deploy log folder")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    """Summarise, judge and plot the log."""
    import json

    from hri_env.bench.plots import plot_timeline, threshold_ranges
    from hri_env.bench.writers import jsonable
    from hri_env.cell import load_cell
    from hri_env.config import ConfigError
    from hri_env.hardware.log import read_log
    from hri_env.hardware.summary import summarize_with_timeline
    from hri_env.policies import load_policy_spec, resolve

    try:
        run_doc, _ = read_log(args.log)
        summary, judged = summarize_with_timeline(args.log)
    except (ValueError, ConfigError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if judged is not None:
        try:
            spec = load_policy_spec(run_doc["policy"])
            thresholds = threshold_ranges(resolve(spec, load_cell(run_doc["cell"])))
        except (ValueError, ConfigError, OSError):
            thresholds = {}
        plot_timeline(
            judged.timeline, thresholds, args.log / "timeline.png", description="deployed (dry run)"
        )
    if args.json:
        print(json.dumps(jsonable(summary), indent=2))
        return 0
    print(
        f"{summary['policy']}: keypoints {summary['keypoints']}, {summary['fri_cycles']} FRI cycles"
    )
    print(
        f"decision latency p50 {summary['latency_p50_us']:.0f} us, p99 "
        f"{summary['latency_p99_us']:.0f} us over {summary['decisions']} decisions; frame in "
        f"to command applied p99 {summary['frame_to_command_p99_us']:.0f} us; FRI reply p99 "
        f"{summary['fri_reply_p99_us']:.0f} us"
    )
    if summary["self_test"]:
        print(f"  {summary['self_test']}")
    for stop in summary["stops"]:
        print(f"  {stop}")
    if summary["ended_by"]:
        print(f"ended: {summary['ended_by']}")
    received = summary["keypoints_received"]
    if received:
        print(
            f"keypoint datagrams {received['datagrams']}: accepted {received['accepted']}, "
            f"malformed {received['malformed']}, duplicates {received['duplicates']}, "
            f"reordered {received['reordered']}, stale {received['stale']}"
        )
    if summary["shadow"] and summary.get("would_command"):
        shares = ", ".join(f"{k} {v:.0%}" for k, v in summary["would_command"].items())
        print(f"shadow (the robot held): the policy would have commanded {shares}")
    if summary["row"] is None:
        print("not judged: no simulated operator (keypoints from a pose estimator or a recording)")
        return 0
    width = max(len(key) for key in summary["row"])
    for key, value in summary["row"].items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {text}")
    print(f"timeline: {args.log / 'timeline.png'}")
    return 0
