"""Dry runs on a busy computer: does the deploy hold its timing with CPU-bound work beside it?

    python benchmarks/deploy_under_load.py --runs 20 --load 2 --duration 30 --out DIR

Starts ``--load`` CPU-bound processes (a busy loop each: the pose estimator, a build,
a browser), then runs ``hri-env deploy --dry-run`` ``--runs`` times in turn with the
policies of ``--policies`` in rotation, each as the command runs it (the emulator, the
simulated camera and the FRI client in processes of their own, the decisions here).
Per run: why it ended, the stop if any, the decisions' latency (datagram in to
command handed over), frame in to command applied, observation to command applied
(against the cell's reaction jitter), the FRI client's reply time, and the emulator's
own late sends apart from the client's late or missing replies (the emulator runs in
Python on the same machine). Writes ``DIR/deploy_under_load.json`` and ``.md`` (medians
over runs of each run's p50/p99) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from hri_env.fileio import atomic_write
from hri_env.hardware.dry_run import DryRunConfig, dry_run
from hri_env.hardware.fri.bench import set_realtime
from hri_env.hardware.runner import DECISION_PRIORITY

DEFAULT_POLICIES = "scenario5,ssm_dynamic,policies/ppo_shielded.zip"


def _spin() -> None:
    """A CPU-bound process (the load)."""
    while True:
        pass


def _p(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def one_run(
    policy: str, duration_s: float, seed: int, folder: Path, *, realtime: bool = False
) -> dict[str, Any]:
    """One dry run as ``hri-env deploy --dry-run [--realtime]`` runs it; its figures."""
    config = DryRunConfig(
        policy=policy,
        seed=seed,
        duration_s=duration_s,
        cycles=20,
        source_in_process=True,
        realtime=realtime,
    )
    session = dry_run(config, folder)
    outcome = session.outcome
    fri = outcome.fri
    counts = session.emulator_counts or {}
    return {
        "policy": policy,
        "seed": seed,
        "ended_by": outcome.ended_by,
        "stop_reason": outcome.stop_reason,
        "complete": outcome.stop_reason is None
        and outcome.ended_by in ("duration", "task finished"),
        "decisions": outcome.decisions,
        "fri_cycles": outcome.cycles,
        "decision_p50_us": _p(outcome.latencies_us, 50),
        "decision_p99_us": _p(outcome.latencies_us, 99),
        "self_test_p99_us": _p(outcome.self_test_us, 99),
        "frame_to_command_p99_us": _p(fri.frame_to_command_us, 99) if fri else math.nan,
        "jitter_p99_us": _p(fri.jitter_us, 99) if fri else math.nan,
        "fri_reply_p50_us": _p(fri.reply_us, 50) if fri else math.nan,
        "fri_reply_p99_us": _p(fri.reply_us, 99) if fri else math.nan,
        "emulator_late_sends": counts.get("late_sends", math.nan),
        "client_missed_replies": counts.get("missed_replies", math.nan),
        "emulator_sent": counts.get("sent", math.nan),
    }


COLUMNS = (
    "decision_p50_us",
    "decision_p99_us",
    "frame_to_command_p99_us",
    "jitter_p99_us",
    "fri_reply_p99_us",
    "emulator_late_sends",
    "client_missed_replies",
)


def table(runs: list[dict[str, Any]], load: int, realtime: bool) -> str:
    """Per policy: runs complete, stops, and the medians over its runs."""
    scheduling = "--realtime" if realtime else "default scheduling"
    lines = [
        f"Dry runs with {load} CPU-bound processes beside them ({os.cpu_count()} cores, "
        f"{scheduling}); medians over runs of each run's figure (us, counts).",
        "",
        "| policy | runs | complete | stops | " + " | ".join(COLUMNS) + " |",
        "|---" * (4 + len(COLUMNS)) + "|",
    ]
    for policy in dict.fromkeys(r["policy"] for r in runs):
        mine = [r for r in runs if r["policy"] == policy]
        stops = sorted({r["stop_reason"] for r in mine if r["stop_reason"]})
        cells = [f"{np.nanmedian([r[c] for r in mine]):.0f}" for c in COLUMNS]
        complete = sum(r["complete"] for r in mine)
        lines.append(
            f"| {policy} | {len(mine)} | {complete} | {'; '.join(stops) or '-'} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=20, help="dry runs (default: 20)")
    parser.add_argument("--load", type=int, default=2, help="CPU-bound processes (default: 2)")
    parser.add_argument("--duration", type=float, default=30.0, help="seconds a run (30)")
    parser.add_argument("--policies", default=DEFAULT_POLICIES, help="in rotation")
    parser.add_argument("--out", type=Path, default=Path("results/deploy_under_load"))
    parser.add_argument(
        "--realtime", action="store_true", help="as deploy --realtime (SCHED_FIFO; root)"
    )
    args = parser.parse_args()
    if args.realtime and not set_realtime(DECISION_PRIORITY):
        parser.error("--realtime: SCHED_FIFO refused (root or CAP_SYS_NICE)")
    policies = args.policies.split(",")
    spinners = [
        mp.get_context("spawn").Process(target=_spin, daemon=True) for _ in range(args.load)
    ]
    for spinner in spinners:
        spinner.start()
    runs = []
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for k in tqdm(range(args.runs), desc="dry runs", unit="run"):
                policy = policies[k % len(policies)]
                folder = Path(scratch) / f"run{k}"
                runs.append(one_run(policy, args.duration, k, folder, realtime=args.realtime))
    finally:
        for spinner in spinners:
            spinner.terminate()
    args.out.mkdir(parents=True, exist_ok=True)
    document = {
        "load": args.load,
        "duration_s": args.duration,
        "realtime": args.realtime,
        "runs": runs,
    }
    atomic_write(args.out / "deploy_under_load.json", json.dumps(document, indent=2) + "\n")
    text = table(runs, args.load, args.realtime)
    atomic_write(args.out / "deploy_under_load.md", text)
    print(text)


if __name__ == "__main__":
    main()
