"""Summary tables: the per-policy summary as aligned text (the terminal) or markdown.

Example:
    >>> from hri_env.bench.records import RunRecord
    >>> from hri_env.bench.stats import summarize
    >>> runs = [RunRecord("full", 0, {"task_time_s": 100.0, "violations": 0}),
    ...     RunRecord("full", 1, {"task_time_s": 110.0, "violations": 1})]
    >>> for line in summary_table(summarize(runs)).splitlines():  # its first columns
    ...     print(line[:72])
    policy  done  task time s       x full  viol time s  viol events  unsafe
    ------  ----  -----------  -----------  -----------  -----------  ------
    full     2/2  105.0 ± 7.1  1.00 ± 0.00            -    0.5 ± 0.7       -
"""

from __future__ import annotations

from collections.abc import Mapping

from hri_env.bench.stats import COUNT, PolicySummary

TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("task_time_s", "task time s", ".1f"),
    ("task_time_ratio", "x full", ".2f"),
    ("time_stopped_s", "stopped s", ".1f"),
    ("time_reduced_s", "reduced s", ".1f"),
    ("time_full_s", "full s", ".1f"),
    ("min_separation_m", "min sep m", ".3f"),
    ("violation_time_s", "viol time s", ".2f"),
    ("violation_time_untracked_s", "untracked s", ".2f"),
    ("violations", "viol events", COUNT),
    ("unsafe_contacts", "unsafe", COUNT),
    ("robot_caused_unsafe_contacts", "robot", COUNT),
    ("head_contacts", "head", COUNT),
    ("clamp_contacts", "clamps", COUNT),
    ("contacts", "contacts", COUNT),
    ("admissible_contacts", "admissible", COUNT),
    ("max_contact_speed_ratio", "max v/v_PFL", ".2f"),
    ("cycles", "cycles", COUNT),
    ("shield_intervention_share", "shielded", ".0%"),
)
"""Every summary table column (``--wide`` and ``results.md``): (statistic key, header,
number format or :data:`~hri_env.bench.stats.COUNT`)."""

DEFAULT_TABLE_KEYS: tuple[str, ...] = (
    "task_time_s",
    "task_time_ratio",
    "violation_time_s",
    "violations",
    "unsafe_contacts",
    "robot_caused_unsafe_contacts",
    "head_contacts",
    "clamp_contacts",
    "min_separation_m",
)
"""The columns of the printed table by default, in this order, after ``policy`` and
``done``: what a safety engineer reads first (``unsafe``: the unsafe contact episodes,
``robot``: those of them the robot caused, ``head``: head contact episodes, admissible
only with the robot at rest, ``clamps``: clamping episodes)."""

RATIO_KEY = "task_time_ratio"
"""The ``x full`` statistic (absent when the reference policy did not run)."""

SHIELD_TABLE_KEY = "shield_intervention_share"
"""The column (share of decisions a shield overrode) that the default table adds when a
policy ran under a shield."""

SHARE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("episodes_with_violation", "P(viol) %", ""),
    ("episodes_with_unsafe_contact", "P(unsafe) %", ""),
    ("episodes_with_robot_caused_unsafe_contact", "P(robot) %", ""),
    ("episodes_with_head_contact", "P(head) %", ""),
)
"""The columns of the shares of :data:`~hri_env.bench.stats.SHARE_OF`, in the
tables with confidence intervals."""

CI_TABLE_KEYS: tuple[str, ...] = (
    "task_time_s",
    "task_time_ratio",
    "violation_time_s",
    "unsafe_contacts",
    "episodes_with_violation",
    "episodes_with_unsafe_contact",
)
"""The printed table's columns with confidence intervals (a sweep, ``--episodes``)."""


def summary_table(
    summaries: Mapping[str, PolicySummary],
    *,
    markdown: bool = False,
    wide: bool = False,
    ci: bool = False,
) -> str:
    """The summary as an aligned text table (or a markdown table), one row per policy.

    Cells are ``mean ± std`` over seeds (just the mean for one seed; counts as in
    :meth:`~hri_env.bench.stats.Stat.format`); ``done`` counts the runs that
    finished all cycles. The text table has the :data:`DEFAULT_TABLE_KEYS` columns (and
    ``shielded``, the share of decisions a shield overrode, when a policy ran under one;
    then without ``x full`` when no policy has it, as under ``--shield``, where ``full``
    ran shielded). A policy's name is never shortened: a long one widens the table, as
    the plots show it whole. ``wide`` (and ``markdown``) give every column of
    :data:`TABLE_COLUMNS`. With ``ci`` cells are ``mean ± half width of
    the 95 % interval`` and shares ``p [low, high]`` in percent (``Stat.format``): the
    :data:`CI_TABLE_KEYS` columns, or with ``wide`` and ``markdown`` every column and the
    :data:`SHARE_COLUMNS`.

    Args:
        summaries: Per policy, its aggregate (:func:`~hri_env.bench.stats.summarize`).
        markdown: A markdown table with every column instead of aligned text.
        wide: Every column and full policy names in the text table.
        ci: Cells with 95 % confidence intervals instead of the standard deviation.
    """
    shielded = any(SHIELD_TABLE_KEY in s.stats for s in summaries.values())
    every = TABLE_COLUMNS + SHARE_COLUMNS if ci else TABLE_COLUMNS
    if wide or markdown:
        columns = tuple(c for c in every if shielded or c[0] != SHIELD_TABLE_KEY)
    else:
        by_key = {key: (key, title, spec) for key, title, spec in every}
        keys = (CI_TABLE_KEYS if ci else DEFAULT_TABLE_KEYS) + (
            (SHIELD_TABLE_KEY,) if shielded else ()
        )
        if shielded and not any(RATIO_KEY in s.stats for s in summaries.values()):
            keys = tuple(k for k in keys if k != RATIO_KEY)  # all '-': room for the names
        columns = tuple(by_key[key] for key in keys)
    header = ["policy", "done", *(title for _, title, _ in columns)]
    rows = []
    for name, summary in summaries.items():
        cells = [name, f"{summary.completed}/{summary.runs}"]
        for key, _, spec in columns:
            stat = summary.stats.get(key)
            cells.append(stat.format(spec, ci=ci) if stat is not None else "-")
        rows.append(cells)
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    if markdown:
        lines = [
            "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"
            for r in [header, *rows]
        ]
        lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
        return "\n".join(lines) + "\n"
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in [header, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n"
