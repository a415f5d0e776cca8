"""A deploy log summarised: the benchmark's row for the deployed chain, latencies, events.

Latencies: ``latency_*`` datagram in to command handed over (the decisions);
``frame_to_command_*`` datagram in to command applied by the FRI process;
``jitter_p99_us`` observation to command applied (what the stop data leave to the
cell's reaction jitter); ``fri_reply_*`` the client's reply time. ``would_command``:
the share of decisions per command (in shadow mode, what the policy would have done);
``keypoints_received``: the receiver's counts (malformed datagrams dropped, ...);
``ended_by``: why the run ended.

:func:`summarize_log` reads a log folder, judges it when its keypoints were
simulated (:func:`~hri_env.hardware.judge_log.judge_log`), and writes
``summary.json`` atomically. Its ``row`` has the keys of one run of the
benchmark's results.json (``RunRecord.as_dict``: policy, seed, the judge's
metrics, completed, steps, wall_time_s).
"""

from __future__ import annotations

from collections import Counter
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
    reply_us = [float(r["rep_us"]) for r in cycles if r.get("rep_us") is not None]
    applied_us = [float(r["in_us"]) for r in cycles if r.get("in_us") is not None]
    jitter_us = [float(r["jit_us"]) for r in cycles if r.get("jit_us") is not None]
    finished = "task finished" in events
    stops = [e for e in events if e.startswith("stop")]
    ended = [e.removeprefix("ended: ") for e in events if e.startswith("ended: ")]
    times = [r["t"] for r in cycles if r.get("t") is not None]
    received = next((r for r in records if r["k"] == "r"), None)
    emulator = next((r for r in records if r["k"] == "x"), None)
    summary: dict[str, Any] = {
        "policy": run["policy"],
        "keypoints": run["keypoints"],
        "dry_run": run.get("dry_run", False),
        "shadow": run.get("shadow", False),
        "fri_cycles": len(cycles),
        "decisions": len(decisions),
        "latency_p50_us": _percentile(latency, 50),
        "latency_p99_us": _percentile(latency, 99),
        "latency_max_us": max(latency) if latency else float("nan"),
        "policy_p50_us": _percentile(policy_us, 50),
        "policy_p99_us": _percentile(policy_us, 99),
        "frame_to_command_p50_us": _percentile(applied_us, 50),
        "frame_to_command_p99_us": _percentile(applied_us, 99),
        "jitter_p99_us": _percentile(jitter_us, 99),
        "fri_reply_p50_us": _percentile(reply_us, 50),
        "fri_reply_p99_us": _percentile(reply_us, 99),
        "self_test": next((e for e in events if e.startswith("self-test")), None),
        "keypoints_received": None
        if received is None
        else {key: value for key, value in received.items() if key not in ("k", "t")},
        "emulator": None
        if emulator is None
        else {key: value for key, value in emulator.items() if key not in ("k", "t")},
        "finished": finished,
        "ended_by": ended[-1] if ended else None,
        "stops": stops,
        "events": events,
        "metrics": None,
        "row": None,
    }
    if decisions:
        counts = Counter(str(r["cmd"]) for r in decisions)
        summary["would_command"] = {key: n / len(decisions) for key, n in sorted(counts.items())}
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
