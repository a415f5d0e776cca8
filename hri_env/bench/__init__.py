"""Benchmark of speed-modulation policies (layer L6): runner, result files, plots.

- :mod:`~hri_env.bench.runner`: :class:`BenchmarkConfig` and :func:`run_benchmark`, which
  runs every policy on the same seeded episodes over worker processes (or another backend).
- :mod:`~hri_env.bench.ray_backend`: the same runs on Ray, local (127.0.0.1) or a cluster
  (the ``[ray]`` extra, imported only when used).
- :mod:`~hri_env.bench.journal`: ``runs.jsonl``, the append-only record of a sweep's
  finished runs that lets it resume.
- :mod:`~hri_env.bench.records`: per-run records and timelines.
- :mod:`~hri_env.bench.stats`: aggregation over seeds, with 95 % confidence intervals.
- :mod:`~hri_env.bench.tables`: the summary as an aligned text or markdown table.
- :mod:`~hri_env.bench.writers`: the atomic ``results.json`` and the ``results.csv`` /
  ``results.md`` texts.
- :mod:`~hri_env.bench.plots`: the task-time and timeline figures.
- :mod:`~hri_env.bench.video`: each policy's worst run, run again and written as a video.
"""

from hri_env.bench.records import RunRecord, Timeline
from hri_env.bench.runner import (
    DEFAULT_POLICIES,
    BenchmarkConfig,
    BenchmarkOutcome,
    RunFailure,
    run_benchmark,
)
from hri_env.bench.stats import PolicySummary, Stat, summarize

__all__ = [
    "DEFAULT_POLICIES",
    "BenchmarkConfig",
    "BenchmarkOutcome",
    "PolicySummary",
    "RunFailure",
    "RunRecord",
    "Stat",
    "Timeline",
    "run_benchmark",
    "summarize",
]
