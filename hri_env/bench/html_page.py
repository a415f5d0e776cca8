"""The benchmark's report page: one self-contained HTML file, ``report.html``.

Everything is inside the file: the style, a small script that sorts the table, the
figures as ``data:`` URIs. Nothing is fetched when it is viewed, so it can be mailed or
attached to a risk assessment as it is. Its parts: what ran and any warning, the
results table (95 % intervals, sortable), the figures of the results folder (summary,
Pareto where there is one, timelines, worst-episode videos), the stress tests when the
folder holds them, the cell (derivation of the zones, the stop data, the coverage) and
the provenance (commit, command line, file hashes, seeds, machine).

Every number of the table comes from ``results.json``'s ``summary``; each cell carries
the unrounded mean as ``data-value``, which the sorting uses.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hri_env.bench.stats import COUNT
from hri_env.bench.tables import (
    DEFAULT_TABLE_KEYS,
    SHARE_COLUMNS,
    SHIELD_TABLE_KEY,
    TABLE_COLUMNS,
)
from hri_env.fileio import atomic_write

PAGE_NAME = "report.html"
"""The page's file name in the results folder."""

STRESS_FOLDER = "stress"
"""A results folder's sub-folder of stress-test runs (``stress/<operator>/results.json``,
as ``benchmarks/stress_test.py run --out RESULTS/stress`` writes them)."""

_MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg"}

_STYLE = """
body{font:14px/1.45 system-ui,sans-serif;margin:0 auto;max-width:1320px;padding:0 24px 48px;
color:#1b1b1b}
h1{font-size:24px;margin:24px 0 4px}h2{font-size:19px;margin:32px 0 8px;border-bottom:1px solid
#ccc;padding-bottom:4px}h3{font-size:15px;margin:20px 0 6px}
nav a{margin-right:14px}.meta{color:#555}
table{border-collapse:collapse;margin:8px 0 12px;font-variant-numeric:tabular-nums}
th,td{border:1px solid #ddd;padding:3px 8px;text-align:right;white-space:nowrap}
th:first-child,td.text,table.text thead th{text-align:left}
td.text{white-space:pre-line;max-width:760px}thead th{background:#f2f2f2;position:sticky;top:0}
table.sortable thead th{cursor:pointer}table.sortable thead th:hover{background:#e4e4e4}
th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
.warn{background:#fff4e0;border-left:4px solid #f0a030;padding:8px 12px;margin:8px 0}
.bad{color:#b00020;font-weight:600}figure{margin:12px 0}img{max-width:100%}
figcaption{color:#555;font-size:13px}code{font-size:13px}
.wide{overflow-x:auto}
"""

_SCRIPT = """
function cellValue(row, column) {
  const text = row.cells[column].dataset.value;
  if (text === undefined || text === "") return null;
  const number = Number(text);
  return Number.isNaN(number) ? text : number;
}
function sortBy(table, header, column) {
  const ascending = header.getAttribute("aria-sort") !== "ascending";
  for (const other of table.tHead.rows[0].cells) other.removeAttribute("aria-sort");
  header.setAttribute("aria-sort", ascending ? "ascending" : "descending");
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  rows.sort((a, b) => {
    const x = cellValue(a, column), y = cellValue(b, column);
    if (x === null || y === null) return (x === null) - (y === null);
    const order = typeof x === "number" && typeof y === "number"
      ? x - y : String(x).localeCompare(String(y));
    return ascending ? order : -order;
  });
  for (const row of rows) body.appendChild(row);
}
for (const table of document.querySelectorAll("table.sortable")) {
  Array.from(table.tHead.rows[0].cells).forEach((header, column) => {
    header.tabIndex = 0;
    header.addEventListener("click", () => sortBy(table, header, column));
    header.addEventListener("keydown", (event) => {
      if (event.key === "Enter") sortBy(table, header, column);
    });
  });
}
"""


@dataclass(frozen=True)
class PageInputs:
    """What the page shows besides ``results.json``.

    Attributes:
        document: The ``results.json`` document (``config``, ``summary``, ``results``,
            ``failures``); ``config["provenance"]`` fills the provenance section.
        folder: The results folder: its figures go onto the page.
        cell: The cell's threshold derivation (``hri-env thresholds --format json``).
        stop_figures: Each stated stopping figure with the executor's (``transition``,
            ``quantity``, ``key``, ``stated``, ``executor``, ``unit``, ``stale``).
        coverage: The body coverage of the tracked keypoints (``hri-env coverage --json``).
        warnings: What the run cannot show, as the command said it.
    """

    document: Mapping[str, Any]
    folder: Path
    cell: Mapping[str, Any]
    stop_figures: Sequence[Mapping[str, Any]] = ()
    coverage: Mapping[str, Any] = field(default_factory=dict)
    warnings: Sequence[str] = ()


def _e(value: object) -> str:
    return html.escape(str(value), quote=True)


def _number(value: float | None, fmt: str) -> str:
    """``value`` in a table column's format (COUNT: the integer, else one decimal)."""
    if value is None or not math.isfinite(value):
        return "–"
    if fmt == COUNT:
        return f"{value:.0f}" if float(value).is_integer() else f"{value:.1f}"
    if fmt == "":  # a share of episodes, in percent
        return f"{100.0 * value:.0f} %"
    return format(value, fmt)


def stat_text(stat: Mapping[str, Any] | None, fmt: str) -> str:
    """A summary statistic as the table writes it: the mean, its 95 % interval after it.

    Example:
        >>> stat_text({"mean": 3.74, "ci_low": 2.9, "ci_high": 4.58, "n": 3}, ".2f")
        '3.74 [2.90, 4.58]'
        >>> stat_text({"mean": 0.0, "ci_low": 0.0, "ci_high": 0.38, "n": 5}, "")
        '0 % [0, 38]'
    """
    if stat is None:
        return "–"
    mean = _number(stat.get("mean"), fmt)
    low, high = stat.get("ci_low"), stat.get("ci_high")
    if stat.get("n", 0) < 2 or low is None or high is None:
        return mean
    if fmt == "":
        return f"{mean} [{100.0 * low:.0f}, {100.0 * high:.0f}]"
    return f"{mean} [{_number(low, fmt)}, {_number(high, fmt)}]"


def table_columns(summary: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, str, str]]:
    """The table's (key, header, format) columns: every one some policy has.

    The printed table's first (:data:`~hri_env.bench.tables.DEFAULT_TABLE_KEYS`), then
    the others.
    """
    present = {key for stats in summary.values() for key in stats}
    columns = [c for c in (*TABLE_COLUMNS, *SHARE_COLUMNS) if c[0] in present]
    first = {key: i for i, key in enumerate(DEFAULT_TABLE_KEYS)}
    return sorted(columns, key=lambda c: first.get(c[0], len(first)))


def results_table(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """The sortable table: a row per policy, the mean and 95 % interval per column."""
    columns = table_columns(summary)
    head = "".join(
        f'<th scope="col" data-key="{_e(k)}">{_e(title)}</th>' for k, title, _ in columns
    )
    rows = []
    for policy, stats in summary.items():
        cells = [
            f'<th scope="row" class="text" data-value="{_e(policy)}">{_e(policy)}</th>',
            f'<td data-key="completed" data-value="{stats.get("completed", 0)}">'
            f"{stats.get('completed', 0)}/{stats.get('runs', 0)}</td>",
        ]
        for key, _, fmt in columns:
            stat = stats.get(key)
            mean = None if stat is None else stat.get("mean")
            value = "" if mean is None else repr(float(mean))
            cells.append(
                f'<td data-key="{_e(key)}" data-value="{value}">{_e(stat_text(stat, fmt))}</td>'
            )
        rows.append(f'<tr data-policy="{_e(policy)}">{"".join(cells)}</tr>')
    return (
        '<div class="wide"><table class="sortable" id="results">'
        f'<thead><tr><th scope="col">policy</th><th scope="col">done</th>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table></div>"
    )


def _data_uri(path: Path) -> str:
    mime = _MIME[path.suffix.lower()]
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _figure(path: Path, caption: str) -> str:
    return (
        f'<figure data-file="{_e(path.name)}"><img src="{_data_uri(path)}" alt="{_e(caption)}">'
        f"<figcaption>{_e(caption)} (<code>{_e(path.name)}</code>)</figcaption></figure>"
    )


def _simple_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """A plain table of text cells (a line break in a cell is kept)."""
    head = "".join(f'<th scope="col">{_e(h)}</th>' for h in header)
    body = "".join(
        "<tr>" + "".join(f'<td class="text">{_e(cell)}</td>' for cell in row) + "</tr>"
        for row in rows
    )
    return (
        f'<div class="wide"><table class="text"><thead><tr>{head}</tr></thead>'
        f"<tbody>{body}</tbody></table></div>"
    )


def _m(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


# -------------------------------------------------------------------- sections


def _header(inputs: PageInputs) -> str:
    config = inputs.document.get("config", {})
    seeds = config.get("seeds", [])
    runs = inputs.document.get("results", [])
    done = sum(bool(r.get("completed")) for r in runs)
    lines = [
        "<h1>hri_env benchmark report</h1>",
        f'<p class="meta">{len(config.get("policies", []))} policies x {len(seeds)} seed(s) '
        f"x {_e(config.get('cycles'))} cycles; operator <code>{_e(config.get('operator'))}"
        f"</code>, sensor <code>{_e(config.get('sensor'))}</code>, cell "
        f"<code>{_e(config.get('cell'))}</code>; {done}/{len(runs)} runs finished every "
        f"cycle; started {_e(config.get('started_utc'))} (UTC), hri_env "
        f"{_e(config.get('hri_env_version'))}</p>",
        '<nav><a href="#results-table">results</a><a href="#figures">figures</a>'
        '<a href="#timelines">timelines</a><a href="#stress">stress tests</a>'
        '<a href="#cell">cell</a><a href="#provenance">provenance</a></nav>',
    ]
    failures = inputs.document.get("failures", [])
    notes = list(inputs.warnings)
    notes += [f"run failed: policy '{f['policy']}' seed {f['seed']}" for f in failures]
    notes += [
        f"{r['policy']} seed {r['seed']} did not finish its cycles (cut off at "
        f"{r.get('task_time_s', float('nan')):.1f} s)"
        for r in runs
        if not r.get("completed")
    ]
    lines += [f'<p class="warn">{_e(note)}</p>' for note in notes]
    return "\n".join(lines)


def _results(inputs: PageInputs) -> str:
    summary = inputs.document.get("summary", {})
    shielded = any(SHIELD_TABLE_KEY in stats for stats in summary.values())
    return (
        '<h2 id="results-table">Results</h2><p>Per policy over its seeds: the mean, then its '
        "95 % confidence interval [low, high] (Student-t on the mean; for the <code>P(...) "
        "%</code> shares of episodes, Wilson). <code>x full</code> is the task time over the "
        "full-speed baseline's on the same seed; <code>viol time s</code> the judge's "
        "violation time (neither SSM nor PFL holds); <code>unsafe</code> the unsafe contact "
        "episodes, <code>robot</code> those the robot caused, <code>head</code> head contacts "
        "(admissible only with the robot at rest)"
        + ("; <code>shielded</code> the share of decisions the shield overrode" if shielded else "")
        + ". Click a column to sort.</p>"
        + results_table(summary)
    )


def _figures(inputs: PageInputs) -> str:
    folder = inputs.folder
    parts = ['<h2 id="figures">Figures</h2>']
    if (folder / "task_time.png").is_file():
        parts.append(
            _figure(
                folder / "task_time.png",
                "Task time per policy, coloured by the worst safety outcome over seeds",
            )
        )
    for path in sorted(folder.glob("pareto*.png")):
        parts.append(_figure(path, "Pareto front: task time against violation time"))
    videos = sorted(folder.glob("worst_*.gif"))
    parts.append("<h3>Worst episodes</h3>")
    if not videos:
        parts.append(
            "<p>No video in this folder: <code>--videos</code> runs each policy's worst "
            "episode (most violation time, then unsafe contacts) again and renders it.</p>"
        )
    parts += [_figure(p, f"The worst run of {p.stem.removeprefix('worst_')}") for p in videos]
    return "\n".join(parts)


def _timelines(inputs: PageInputs) -> str:
    order = {
        name: i for i, name in enumerate(inputs.document.get("config", {}).get("policies", []))
    }

    def key(path: Path) -> tuple[int, str]:
        stem = path.stem.removeprefix("timeline_")
        policy = next((p for p in sorted(order, key=len, reverse=True) if stem.startswith(p)), "")
        return order.get(policy, len(order)), stem

    paths = sorted(inputs.folder.glob("timeline_*.png"), key=key)
    parts = ['<h2 id="timelines">Timelines</h2>']
    if not paths:
        return parts[0] + "<p>No timeline was drawn (<code>--timeline-seeds</code>).</p>"
    parts.append(
        "<p>Per run: the observed distance of the closest watched pair, the ground-truth "
        "separation, the protective separation the judge required of the binding pair, "
        "the policy's thresholds, the violation spans and every contact by kind; below, the "
        "regime and the executor's speed.</p>"
    )
    parts += [
        _figure(p, p.stem.removeprefix("timeline_").replace("_seed", ", seed ")) for p in paths
    ]
    return "\n".join(parts)


def stress_documents(folder: Path) -> dict[str, dict[str, Any]]:
    """Operator folder name -> ``results.json`` of each stress-test run under ``folder``."""
    found = sorted((folder / STRESS_FOLDER).glob("*/results.json"))
    return {path.parent.name: json.loads(path.read_text(encoding="utf-8")) for path in found}


def _stress(inputs: PageInputs) -> str:
    documents = stress_documents(inputs.folder)
    head = '<h2 id="stress">Stress tests</h2>'
    if not documents:
        return (
            f"{head}<p>None in this folder: <code>benchmarks/stress_test.py run --out "
            f"{_e(inputs.folder / STRESS_FOLDER)}</code> runs them (each rule policy "
            "against each scripted, recorded and learned operator), then "
            "<code>--html</code> again shows them here.</p>"
        )
    policies = list(dict.fromkeys(p for d in documents.values() for p in d.get("summary", {})))
    rows = []
    for policy in policies:
        row: list[object] = [policy]
        for document in documents.values():
            stats = document.get("summary", {}).get(policy)
            if stats is None:
                row.append("–")
                continue
            violation = stats["violation_time_s"]["mean"]
            unsafe = stats["unsafe_contacts"]["mean"]
            row.append(f"{violation:.2f} s / {unsafe:g} ({stats['completed']}/{stats['runs']})")
        rows.append(row)
    return (
        f"{head}<p>The judge's violation time / unsafe contacts (mean over seeds; runs that "
        "finished every cycle) per policy and operator.</p>"
        + _simple_table(["policy", *documents], rows)
    )


def _cell(inputs: PageInputs) -> str:
    cell = inputs.cell
    parts = [
        '<h2 id="cell">The cell</h2>',
        f"<p>Cell file <code>{_e(cell.get('cell'))}</code>; stopping model "
        f"<code>{_e(cell.get('stopping_model'))}</code>; robot reach "
        f"{_e(cell.get('robot_reach_m'))} m.</p>",
        "<h3>Protective separation distances (ISO/TS 15066 SSM)</h3>",
    ]
    rows = []
    for name, total in cell.get("separation_m", {}).items():
        formulas = cell.get("separation_formulas", {}).get(name) or {}
        rows.append(
            [
                name,
                f"{total:.2f}",
                cell.get("separation_source", {}).get(name, ""),
                "\n".join(formulas.values()) or "stated in the cell file",
            ]
        )
    parts.append(_simple_table(["transition", "S m", "source", "derivation"], rows))
    zones = []
    for policy, regimes in cell.get("policies", {}).items():
        for regime, rule in regimes.items():
            values = [v for row in rule["threshold_m"] for v in row]
            zones.append(
                [
                    policy,
                    regime,
                    rule["stage"],
                    f"{rule['separation_m']:.2f}",
                    "yes" if rule["add_reach"] else "no",
                    f"{min(values):.2f}-{max(values):.2f}",
                    ", ".join(rule["robot"]),
                ]
            )
    if zones:
        parts.append("<h3>Zones per policy: thresholds h_i + S (+ reach) + r_j</h3>")
        parts.append(
            _simple_table(
                ["policy", "regime", "stage", "S m", "+ reach", "pair thresholds m", "robot"],
                zones,
            )
        )
    parts.append(_stop_data(inputs))
    pfl = cell.get("pfl", {})
    if pfl:
        parts.append("<h3>PFL: maximum relative transient contact speed per region</h3>")
        parts.append(
            _simple_table(
                ["region", "limit m/s", "limited by", "reduced speed within"],
                [
                    [
                        r,
                        f"{v['max_relative_speed_mps']:.3f}",
                        v["limiting"],
                        "yes" if v["reduced_speed_ok"] else "no",
                    ]
                    for r, v in pfl.items()
                ],
            )
        )
    parts.append(_coverage(inputs.coverage))
    return "\n".join(parts)


def _stop_data(inputs: PageInputs) -> str:
    if not inputs.stop_figures:
        return ""
    rows = [
        [
            f["transition"],
            f["quantity"],
            f"{f['stated']:.3f} {f['unit']}",
            f"{f['executor']:.3f} {f['unit']}",
            f["key"],
            "BELOW the executor's" if f["stale"] else "covers it",
        ]
        for f in inputs.stop_figures
    ]
    return (
        "<h3>Stop data: the cell's figures and the executor's worst case</h3>"
        "<p>The executor's worst stop over the check's trigger points of the cycle. Where "
        "the stated figure is below it, the zones rest on a figure the robot does not "
        "keep; the judge bounds every stop by the executor's own.</p>"
        + _simple_table(
            ["transition", "quantity", "stated", "executor", "cell key", "stated figure"], rows
        )
    )


def _coverage(coverage: Mapping[str, Any]) -> str:
    regions = coverage.get("regions", {})
    if not regions:
        return ""
    rows = [
        [
            region,
            _m(r["uncovered_m"]),
            _m(r["standing_uncovered_m"]),
            r["pose"],
            "yes" if r["tracked"] else "NO",
            ", ".join(r["nearest"]),
        ]
        for region, r in regions.items()
    ]
    untracked = coverage.get("untracked_regions", [])
    note = f'<p class="bad">Untracked regions: {_e(", ".join(untracked))}.</p>' if untracked else ""
    return (
        "<h3>Coverage: the body beyond the tracked keypoints' spheres</h3>"
        f"<p>The largest distance of a body surface point to the nearest keypoint sphere, "
        f"worst over the reference poses (stature {_e(coverage.get('height_m'))} m).</p>"
        + note
        + _simple_table(
            ["region", "worst m", "standing m", "worst pose", "tracked", "nearest spheres"],
            rows,
        )
    )


def _provenance(inputs: PageInputs) -> str:
    config = inputs.document.get("config", {})
    provenance = config.get("provenance", {})
    machine = config.get("machine", {})
    rows: list[list[object]] = [
        ["hri_env", config.get("hri_env_version", "")],
        ["commit", provenance.get("commit", "unknown")],
        ["command", provenance.get("command", "")],
        ["started (UTC)", config.get("started_utc", "")],
        ["seeds", ", ".join(map(str, config.get("seeds", [])))],
        ["operator", config.get("operator", "")],
        ["sensor", config.get("sensor", "")],
        ["shield", config.get("shield", "")],
        ["wall time s", f"{config.get('wall_time_s') or 0.0:.1f}"],
        ["machine", ", ".join(f"{k} {v}" for k, v in machine.items())],
    ]
    files = provenance.get("files", {})
    return (
        '<h2 id="provenance">Provenance</h2>'
        + _simple_table(["what", "value"], [[k, str(v)] for k, v in rows])
        + "<h3>Files (SHA-256, first 16 hex digits)</h3>"
        + _simple_table(
            ["role", "file", "sha256"], [[r, f["path"], f["sha256"]] for r, f in files.items()]
        )
    )


def render_page(inputs: PageInputs) -> str:
    """The whole page as one HTML string."""
    body = "\n".join(
        [
            _header(inputs),
            _results(inputs),
            _figures(inputs),
            _timelines(inputs),
            _stress(inputs),
            _cell(inputs),
            _provenance(inputs),
        ]
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        "<title>hri_env benchmark report</title>"
        f"<style>{_STYLE}</style></head><body>\n{body}\n<script>{_SCRIPT}</script>"
        "</body></html>\n"
    )


def write_page(inputs: PageInputs, path: Path | None = None) -> Path:
    """Write the page atomically (default: ``report.html`` in the results folder)."""
    return atomic_write(path or inputs.folder / PAGE_NAME, render_page(inputs))
