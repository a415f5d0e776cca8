"""The benchmark results' public names in one place, re-exported from their own modules.

- :mod:`~hri_env.bench.records`: :class:`RunRecord` and :class:`Timeline`, what one run
  leaves behind, and :func:`without_flicker` for a timeline's violation spans.
- :mod:`~hri_env.bench.stats`: :class:`Stat` (mean, spread, 95 % confidence interval),
  :class:`PolicySummary` and :func:`summarize`, the aggregation over seeds.
- :mod:`~hri_env.bench.tables`: :func:`summary_table`, the summary as aligned text or
  markdown.
- :mod:`~hri_env.bench.writers`: the contents of ``results.json`` (strict JSON, written
  atomically), ``results.csv`` and ``results.md``.

Code in ``hri_env.bench`` imports from those modules; this one keeps every name that
``bench/results.py`` had before it was split importable as ``hri_env.bench.results.X``.

Example:
    >>> records = [RunRecord("full", 0, {"task_time_s": 100.0}), RunRecord("reduced", 0,
    ...     {"task_time_s": 150.0})]
    >>> summarize(records)["reduced"].stats["task_time_ratio"].mean
    1.5
"""

from hri_env.bench.records import (
    RECORD_KEYS,
    REGIME_NAMES,
    TIMELINE_DECIMALS,
    MetricValue,
    RunRecord,
    Timeline,
    without_flicker,
)
from hri_env.bench.stats import (
    CONFIDENCE,
    COUNT,
    REFERENCE_POLICY,
    SHARE_OF,
    Z_95,
    PolicySummary,
    Stat,
    summarize,
    t_interval,
    wilson_interval,
)
from hri_env.bench.tables import (
    CI_TABLE_KEYS,
    DEFAULT_TABLE_KEYS,
    RATIO_KEY,
    SHARE_COLUMNS,
    SHIELD_TABLE_KEY,
    TABLE_COLUMNS,
    TABLE_WIDTH,
    summary_table,
)
from hri_env.bench.writers import (
    csv_text,
    jsonable,
    markdown_report,
    results_document,
    write_json,
)

__all__ = [
    "CI_TABLE_KEYS",
    "CONFIDENCE",
    "COUNT",
    "DEFAULT_TABLE_KEYS",
    "RATIO_KEY",
    "RECORD_KEYS",
    "REFERENCE_POLICY",
    "REGIME_NAMES",
    "SHARE_COLUMNS",
    "SHARE_OF",
    "SHIELD_TABLE_KEY",
    "TABLE_COLUMNS",
    "TABLE_WIDTH",
    "TIMELINE_DECIMALS",
    "Z_95",
    "MetricValue",
    "PolicySummary",
    "RunRecord",
    "Stat",
    "Timeline",
    "csv_text",
    "jsonable",
    "markdown_report",
    "results_document",
    "summarize",
    "summary_table",
    "t_interval",
    "wilson_interval",
    "without_flicker",
    "write_json",
]
