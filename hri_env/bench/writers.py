"""The result files' contents: ``results.json`` (strict JSON), ``results.csv``, ``results.md``.

:func:`write_json` writes atomically (a temporary file in the same folder, then
``os.replace``), so a reader never sees half a ``results.json``; the CSV and markdown
texts are written with :func:`hri_env.fileio.atomic_write`. Non-finite numbers (an
``inf`` minimum separation that was never measured, an infinite contact speed ratio
after a head contact) are written as JSON ``null`` so the files stay strict JSON.

Example:
    >>> jsonable({"min_separation_m": float("inf"), "violations": np.int64(2)})
    {'min_separation_m': None, 'violations': 2}
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.bench.records import RunRecord
from hri_env.bench.stats import PolicySummary
from hri_env.bench.tables import summary_table
from hri_env.fileio import atomic_write


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays turned into Python and non-finite floats into None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def results_document(
    records: Sequence[RunRecord],
    summaries: Mapping[str, PolicySummary],
    config: Mapping[str, Any],
) -> dict[str, Any]:
    """The ``results.json`` document: ``config``, ``summary`` per policy, ``results`` per run.

    Args:
        records: Per-run records, in the order of ``results``.
        summaries: Per policy, its aggregate (:func:`~hri_env.bench.stats.summarize`).
        config: What ran (the benchmark's settings and provenance).
    """
    return jsonable(
        {
            "config": dict(config),
            "summary": {name: s.as_dict() for name, s in summaries.items()},
            "results": [r.as_dict() for r in records],
        }
    )


def write_json(path: str | Path, document: Any, *, indent: int | None = 2) -> Path:
    """Write ``document`` as strict JSON (non-finite numbers as null), atomically.

    Args:
        path: The file.
        document: Anything :func:`jsonable` accepts.
        indent: Indentation; None writes compact JSON (no spaces, no newlines).
    """
    separators = (",", ":") if indent is None else None
    text = json.dumps(jsonable(document), indent=indent, separators=separators, allow_nan=False)
    text += "\n"
    return atomic_write(path, text)


def csv_text(records: Sequence[RunRecord]) -> str:
    """One CSV row per run; columns are the union of every record's keys, in first-seen order.

    Empty cells are values a run does not have or that are not finite.

    Args:
        records: Per-run records, one row each in this order.
    """
    rows = [jsonable(r.as_dict()) for r in records]
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def markdown_report(
    summaries: Mapping[str, PolicySummary], config: Mapping[str, Any], *, ci: bool = False
) -> str:
    """``results.md``: a line describing the run, then the summary as a markdown table.

    With ``ci`` the cells are 95 % confidence intervals (as ``summary_table(ci=True)``).

    Args:
        summaries: Per policy, its aggregate (:func:`~hri_env.bench.stats.summarize`).
        config: What ran: ``cycles``, ``operator``, ``sensor``, ``seeds``, ``cell`` and
            ``shield`` are named in the introduction.
        ci: Cells with confidence intervals (a sweep).
    """
    seeds = config.get("seeds", [])
    if ci:
        cells = (
            "Cells are mean ± half width of the 95 % Student-t confidence interval of the "
            "mean; `P(...) %` columns are the share of episodes with at least one violation, "
            "unsafe or head contact, with its 95 % Wilson interval [low, high] in percent; "
            "`x full` is the task time over the full-speed baseline's on the same seed; "
            "`done` counts runs that finished every cycle."
        )
    else:
        cells = (
            "Cells are mean ± sample std over seeds; `x full` is the task time over the "
            "full-speed baseline's on the same seed; `done` counts runs that finished every "
            "cycle. Counts (events, contacts, cycles) are an integer where every seed gave the "
            "same one, else mean ± std with one decimal."
        )
    intro = (
        f"Benchmark: {config.get('cycles')} cycles, operator `{config.get('operator')}`, "
        f"sensor `{config.get('sensor')}`, {len(seeds)} seed(s), cell `{config.get('cell')}`. "
        + cells
        + (
            f" Policies ran under the shield `{config['shield']}`; `shielded` is the share "
            "of decisions where it made the command slower."
            if config.get("shield", "none") != "none"
            else ""
        )
    )
    table = summary_table(summaries, markdown=True, ci=ci)
    return f"# Benchmark results\n\n{intro}\n\n{table}"
