"""A deploy log summarised: the benchmark's row for the deployed chain, latencies, events.

:func:`summarize_log` reads a log folder, judges it when its keypoints were
simulated (:func:`~hri_env.hardware.judge_log.judge_log`), and writes
``summary.json`` atomically. Its ``row`` has the keys of one run of the
benchmark's results.json (``RunRecord.as_dict``: policy, seed, the judge's
metrics, completed, steps, wall_time_s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hri_env.bench.records import RunRecord
from hri_env.hardware.judge_log import JudgedRun, judge_log
from hri_env.hardware.log import SUMMARY_FILE, read_log, write_document
from hri_env.policies.shield import shield_metrics


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def summarize_log(folder: str | Path) -> dict[str, Any]:
    """Summarise (and judge, when possible) the log in ``folder``; writes ``summary.json``."""
    judged, _ = summarize_with_timeline(folder)
    return judged


def summarize_with_timeline(folder: str | Path) -> tuple[dict[str, Any], JudgedRun | None]:
    """:func:`summarize_log` and the judged run (None when the log cannot be judged)."""
    run, records = read_log(folder)
    cycles = [r for r in records if r["k"] == "c"]
    decisions = [r for r in records if r["k"] == "d"]
    events = [r["what"] for r in records if r["k"] == "e"]
    latency = [float(r["lat_us"]) for r in decisions]
    policy_us = [float(r["pol_us"]) for r in decisions]
    finished = "task finished" in events
    stops = [e for e in events if e.startswith("stop")]
    times = [r["t"] for r in cycles if r.get("t") is not None]
    summary: dict[str, Any] = {
        "policy": run["policy"],
        "keypoints": run["keypoints"],
        "dry_run": run.get("dry_run", False),
        "fri_cycles": len(cycles),
        "decisions": len(decisions),
        "latency_p50_us": _percentile(latency, 50),
        "latency_p99_us": _percentile(latency, 99),
        "latency_max_us": max(latency) if latency else float("nan"),
        "policy_p50_us": _percentile(policy_us, 50),
        "policy_p99_us": _percentile(policy_us, 99),
        "finished": finished,
        "stops": stops,
        "events": events,
        "metrics": None,
        "row": None,
    }
    shield = None
    if any("sh" in r for r in decisions):  # a shielded policy: its interventions
        shield = shield_metrics(len(decisions), sum(int(r.get("sh", 0)) for r in decisions))
        summary["shield"] = run.get("shield")
        summary.update(shield)
    result: JudgedRun | None = None
    if run.get("keypoints_kind") == "sim" and run.get("source_start_s") is not None:
        result = judge_log(folder)
        wall = (times[-1] - times[0]) if len(times) > 1 else 0.0
        metrics = {**result.metrics, **(shield or {})}
        record = RunRecord(run["policy"], int(run["seed"]), metrics, finished, len(decisions), wall)
        summary["metrics"] = metrics
        summary["row"] = record.as_dict()
        summary["judged_time_s"] = result.judged_time_s
    write_document(folder, SUMMARY_FILE, summary)
    return summary, result
