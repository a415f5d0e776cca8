"""Benchmark of speed-modulation policies (layer L6): runner, result files, plots.

- :mod:`~hri_env.bench.runner`: :class:`BenchmarkConfig` and :func:`run_benchmark`, which
  runs every policy on the same seeded episodes over worker processes.
- :mod:`~hri_env.bench.results`: per-run records, timelines, aggregation over seeds and
  the atomic ``results.json`` / ``results.csv`` / ``results.md`` writers.
- :mod:`~hri_env.bench.plots`: the task-time and timeline figures.
- :mod:`~hri_env.bench.video`: each policy's worst run, run again and written as a video.
"""

from hri_env.bench.results import PolicySummary, RunRecord, Stat, Timeline, summarize
from hri_env.bench.runner import (
    DEFAULT_POLICIES,
    BenchmarkConfig,
    BenchmarkOutcome,
    RunFailure,
    run_benchmark,
)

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
