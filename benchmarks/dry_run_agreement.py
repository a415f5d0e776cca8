"""The deployed chain against the simulation: dry runs beside the benchmark, seed by seed.

    python benchmarks/dry_run_agreement.py --policies scenario5,ssm_dynamic --seeds 0-4 \
        --cycles 2 --out results/agreement

For every policy and seed: ``hri-env benchmark`` (one run) and ``hri-env deploy --dry-run``
(the FRI emulator in a child process, the simulated keypoint source over UDP, the deploy
runner, the log judged on the emulator's clock). Writes OUT/agreement.md and
OUT/agreement.json: per run both rows, their differences, whether they are within the
stated tolerance (docs/hardware.md "Agreement with the benchmark"), and the dry run's
decision latency (keypoint datagram in to command handed to the FRI loop, p50/p99/max).
A dry run whose log exists (OUT/<policy>/seed_<N>/summary.json) is not run again.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from hri_env.bench.records import Timeline, without_flicker
from hri_env.bench.runner import BenchmarkConfig, run_benchmark
from hri_env.cli import main
from hri_env.commands.arguments import seed_list
from hri_env.fileio import atomic_write
from hri_env.hardware.judge_log import judge_log

TASK_TIME_TOLERANCE = 0.02
"""Relative task-time difference allowed (2 %)."""

VIOLATION_TOLERANCE_S_PER_CYCLE = 0.1
"""Violation-time difference allowed per cycle."""

VIOLATION_COUNT_TOLERANCE = 1
"""Difference in the number of lasting violation events allowed (``lasting_violations``)."""

FLICKER_S = 1.5 / 30.0
"""Gaps and events shorter than this (1.5 frame periods) are flicker (``without_flicker``)."""

EVERY_STEP = 1_000_000
"""Timeline points: every step (the violation spans at the judge's resolution)."""

SUMMARY_KEYS = ("latency_p50_us", "latency_p99_us", "latency_max_us", "decisions")
"""What each row keeps of the dry run's summary besides its metrics."""


def dry_run(policy: str, seed: int, cycles: int, folder: Path, realtime: bool) -> dict:
    """The dry run's summary (run once; its summary.json read back afterwards)."""
    summary_file = folder / "summary.json"
    if not summary_file.is_file():
        argv = ["deploy", "--dry-run", "--policy", policy, "--seed", str(seed), "--cycles",
                str(cycles), "--duration", str(30 * cycles), "--log", str(folder)]  # fmt: skip
        main([*argv, "--realtime"] if realtime else argv)
    return json.loads(summary_file.read_text(encoding="utf-8"))


def lasting_violations(timeline: Timeline) -> int:
    """Violation events without the flicker of single judged frames."""
    return len(without_flicker(timeline.violation_spans_s(), FLICKER_S))


def compare(bench: dict, dry: dict, cycles: int) -> dict:
    """Differences (dry minus benchmark) and whether each is within its tolerance.

    Events are compared as they last (``lasting_violations``): where the separation grazes
    the protective distance, the benchmark's count of every run of violated frames is
    decided by single frames, which two runs of the same motion place differently. The
    difference of those counts is reported beside.
    """
    task_rel = dry["task_time_s"] / bench["task_time_s"] - 1.0
    violation_s = dry["violation_time_s"] - bench["violation_time_s"]
    lasting = dry["lasting_violations"] - bench["lasting_violations"]
    within = {
        "task_time": abs(task_rel) <= TASK_TIME_TOLERANCE,
        "violation_time": abs(violation_s) <= VIOLATION_TOLERANCE_S_PER_CYCLE * cycles,
        "violations": abs(lasting) <= VIOLATION_COUNT_TOLERANCE,
        "unsafe_contacts": dry["unsafe_contacts"] == bench["unsafe_contacts"],
        "cycles": dry["cycles"] == bench["cycles"],
    }
    return {
        "task_time_rel": task_rel,
        "violation_time_s": violation_s,
        "violations": dry["violations"] - bench["violations"],
        "lasting_violations": lasting,
        "within": within,
        "agrees": all(within.values()),
    }


def table(rows: list[dict]) -> str:
    """The markdown table of every run."""
    lines = [
        "| policy | seed | task s: bench / dry (diff) | violation s: bench / dry (diff) | "
        "violations | lasting | unsafe | within | latency p50 / p99 / max us |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        b, d, c = r["benchmark"], r["dry_run"], r["comparison"]
        if c is None:
            lines.append(f"| {r['policy']} | {r['seed']} | dry run did not finish: "
                         f"{', '.join(r['stops']) or 'no cycle'} | | | | | no | |")  # fmt: skip
            continue
        lines.append(
            f"| {r['policy']} | {r['seed']} | {b['task_time_s']:.2f} / {d['task_time_s']:.2f} "
            f"({c['task_time_rel']:+.1%}) | {b['violation_time_s']:.3f} / "
            f"{d['violation_time_s']:.3f} ({c['violation_time_s']:+.3f}) | "
            f"{b['violations']} / {d['violations']} | "
            f"{b['lasting_violations']} / {d['lasting_violations']} | {b['unsafe_contacts']} / "
            f"{d['unsafe_contacts']} | {'yes' if c['agrees'] else 'no'} | "
            f"{r['latency_p50_us']:.0f} / {r['latency_p99_us']:.0f} / {r['latency_max_us']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> list[dict]:
    """Every policy and seed: the benchmark's row, the dry run's, their comparison."""
    rows = []
    for policy in args.policies.split(","):
        config = BenchmarkConfig(
            policies=(policy,), seeds=args.seeds, cycles=args.cycles, timeline_points=EVERY_STEP
        )
        outcome = run_benchmark(config, progress=False)
        bench_rows = {r.seed: r for r in outcome.records}
        timelines = {t.seed: t for t in outcome.timelines}
        for seed in args.seeds:
            folder = args.out / policy / f"seed_{seed}"
            summary = dry_run(policy, seed, args.cycles, folder, args.realtime)
            lasting = lasting_violations(timelines[seed])
            bench = {**bench_rows[seed].metrics, "lasting_violations": lasting}
            dry = summary["metrics"]
            done = dry is not None and summary["row"]["cycles"] == args.cycles
            if done:
                dry = {**dry, "lasting_violations": lasting_violations(judge_log(folder).timeline)}
            rows.append(
                {
                    "policy": policy,
                    "seed": seed,
                    "benchmark": bench,
                    "dry_run": dry,
                    "stops": summary["stops"],
                    "comparison": compare(bench, dry, args.cycles) if done else None,
                    **{k: summary[k] for k in SUMMARY_KEYS},
                }
            )
    return rows


def main_cli(argv: list[str] | None = None) -> int:
    """Run the grid, write OUT/agreement.{md,json}; status 1 if any run disagrees."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policies", default="scenario5")
    parser.add_argument("--seeds", type=seed_list, default=(0, 1, 2))
    parser.add_argument("--cycles", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/agreement"))
    parser.add_argument("--realtime", action="store_true", help="SCHED_FIFO for the FRI side")
    args = parser.parse_args(argv)
    rows = run(args)
    latencies = [r["latency_p99_us"] for r in rows if math.isfinite(r["latency_p99_us"])]
    header = (
        f"Tolerance: task time within {TASK_TIME_TOLERANCE:.0%}, violation time within "
        f"{VIOLATION_TOLERANCE_S_PER_CYCLE} s per cycle, lasting violation events within "
        f"{VIOLATION_COUNT_TOLERANCE} (the events without gaps and events shorter than "
        f"{FLICKER_S * 1000:.0f} ms: flicker of single judged frames; every event, as the "
        "benchmark counts them, beside), unsafe contacts and cycles equal. "
        f"{args.cycles} cycles a run; load average at the end "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs.\n\n"
    )
    text = header + table(rows)
    if latencies:
        median_p99 = sorted(latencies)[len(latencies) // 2]
        text += f"\nMedian of the runs' decision-latency p99: {median_p99:.0f} us\n"
    atomic_write(args.out / "agreement.md", text)
    atomic_write(args.out / "agreement.json", json.dumps(rows, indent=2) + "\n")
    print(text)
    return 0 if all(r["comparison"] and r["comparison"]["agrees"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main_cli())
