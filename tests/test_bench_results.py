"""Benchmark records: aggregation by hand, atomic results.json, CSV and markdown, timelines."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re

import numpy as np
import pytest

from hri_env.bench.episodes import decimate
from hri_env.bench.records import RunRecord, Timeline, without_flicker
from hri_env.bench.runner import BenchmarkConfig, watched_pairs
from hri_env.bench.stats import COUNT, Stat, summarize
from hri_env.bench.tables import TABLE_COLUMNS, summary_table
from hri_env.bench.writers import (
    csv_text,
    jsonable,
    markdown_report,
    results_document,
    write_json,
)
from hri_env.cell import load_cell
from hri_env.fileio import atomic_write
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS


def metrics(task_time_s: float, **extra: float) -> dict[str, float]:
    base = {
        "task_time_s": task_time_s,
        "cycles": 20,
        "violations": 0,
        "violation_time_s": 0.0,
        "unsafe_contacts": 0,
        "robot_caused_unsafe_contacts": 0,
        "head_contacts": 0,
        "min_separation_m": 0.5,
        "time_stopped_s": 0.0,
        "time_reduced_s": 0.0,
        "time_full_s": task_time_s,
    }
    return {**base, **extra}


def records() -> list[RunRecord]:
    return [
        RunRecord("full", 0, metrics(100.0, violations=2, min_separation_m=0.2), True, 3000, 2.0),
        RunRecord("full", 1, metrics(110.0, violations=4, min_separation_m=0.1), True, 3300, 2.2),
        RunRecord("reduced", 0, metrics(150.0, time_reduced_s=150.0, time_full_s=0.0)),
        RunRecord("reduced", 1, metrics(176.0, time_reduced_s=176.0, time_full_s=0.0)),
        RunRecord("scenario4", 1, metrics(132.0, min_separation_m=math.inf), completed=False),
    ]


CONFIG = {
    "cycles": 20,
    "seeds": [0, 1],
    "operator": "replace_object",
    "sensor": "nominal",
    "cell": "assets/cells/paper.toml",
}


# --- aggregation -------------------------------------------------------------------------


def test_summary_by_hand():
    summary = summarize(records())
    assert list(summary) == ["full", "reduced", "scenario4"]
    reduced = summary["reduced"].stats
    assert reduced["task_time_s"].mean == pytest.approx(163.0)
    # sample std of (150, 176): |176 - 150| / sqrt(2)
    assert reduced["task_time_s"].std == pytest.approx(26.0 / math.sqrt(2.0))
    assert (reduced["task_time_s"].min, reduced["task_time_s"].max) == (150.0, 176.0)
    # ratios paired by seed: 150/100 and 176/110
    assert reduced["task_time_ratio"].mean == pytest.approx((1.5 + 1.6) / 2)
    assert reduced["task_time_ratio"].std == pytest.approx(0.1 / math.sqrt(2.0))
    full = summary["full"].stats
    assert full["task_time_ratio"].mean == 1.0
    assert full["violations"].mean == 3.0
    assert full["min_separation_m"].min == pytest.approx(0.1)
    assert summary["full"].runs == 2 and summary["full"].completed == 2


def test_ratio_uses_only_seeds_the_reference_ran_and_single_runs_have_no_std():
    scenario4 = summarize(records())["scenario4"]
    assert scenario4.stats["task_time_ratio"].mean == pytest.approx(132.0 / 110.0)
    assert scenario4.stats["task_time_ratio"].n == 1
    assert math.isnan(scenario4.stats["task_time_s"].std)
    assert scenario4.stats["min_separation_m"].mean == math.inf
    assert (scenario4.runs, scenario4.completed) == (1, 0)


def test_no_ratio_without_the_reference_policy():
    summary = summarize([r for r in records() if r.policy != "full"])
    assert "task_time_ratio" not in summary["reduced"].stats


def test_stat_of_nothing_is_an_error():
    with pytest.raises(ValueError, match="empty"):
        Stat.of([])


def test_stat_format():
    assert Stat.of([1.0, 3.0]).format(".1f") == "2.0 ± 1.4"
    assert Stat.of([2.0]).format(".2f") == "2.00"
    assert Stat.of([math.inf]).format(".2f") == "inf"


# --- tables --------------------------------------------------------------------------------


def test_text_table_rows_and_cells():
    lines = summary_table(summarize(records())).splitlines()
    assert lines[0].split()[:3] == ["policy", "done", "task"]
    assert set(lines[1]) <= {"-", " "}
    reduced = next(line for line in lines if line.startswith("reduced"))
    assert "2/2" in reduced and "163.0 ± 18.4" in reduced and "1.55 ± 0.07" in reduced
    scenario4 = next(line for line in lines if line.startswith("scenario4"))
    assert "0/1" in scenario4 and "132.0" in scenario4 and "inf" in scenario4


def test_count_cells_are_integers_when_the_seeds_agree():
    assert Stat.of([0, 0, 0]).format(COUNT) == "0"
    assert Stat.of([14, 14]).format(COUNT) == "14"
    assert Stat.of([7]).format(COUNT) == "7"
    # seeds that disagree: mean ± sample std with one decimal, even if the mean is whole
    assert Stat.of([1, 3]).format(COUNT) == "2.0 ± 1.4"
    assert Stat.of([14, 15, 15]).format(COUNT) == "14.7 ± 0.6"


def _columns(line: str) -> list[str]:
    return [cell for cell in re.split(r"\s{2,}", line.strip()) if cell]


def test_default_table_has_the_safety_columns_first_and_whole_names():
    many = [
        RunRecord(
            name,
            seed,
            metrics(
                1234.5 + 100 * seed,
                violations=[14, 15, 15][seed],
                violation_time_s=10.4 + seed,
                unsafe_contacts=2,
                robot_caused_unsafe_contacts=1,
                min_separation_m=0.012 * (seed + 1),
            ),
        )
        for name in ("full", "reduced", "scenario5", "a_policy_with_a_rather_long_file_name")
        for seed in range(3)
    ]
    lines = summary_table(summarize(many)).splitlines()
    name = "a_policy_with_a_rather_long_file_name"
    # A long name widens the table by what it needs, whole (it was cut to fit 100
    # columns, and so were names as short as "ssm_dynamic").
    short = summary_table(summarize(many[:9])).splitlines()
    widest = max(len(line) for line in lines)
    assert widest - len(name) == max(len(line) for line in short) - len("scenario5")
    assert _columns(lines[0]) == [
        "policy",
        "done",
        "task time s",
        "x full",
        "viol time s",
        "viol events",
        "unsafe",
        "robot",
        "head",
        "clamps",
        "min sep m",
    ]
    for line in lines[2:]:
        cells = _columns(line)
        assert len(cells) == 11
        assert cells[5] == "14.7 ± 0.6" and cells[6] == "2"  # counts: mean ± std, or the integer
        assert cells[7] == "1"  # of the 2 unsafe, the robot caused 1
    assert lines[-1].startswith(name + " ") and "…" not in "".join(lines)  # never cut
    wide = summary_table(summarize(many), wide=True).splitlines()
    assert len(_columns(wide[0])) == 2 + len(TABLE_COLUMNS) - 1  # no shield: no shield column
    assert "a_policy_with_a_rather_long_file_name" in wide[-1]


def test_markdown_report():
    text = markdown_report(summarize(records()), CONFIG)
    assert text.startswith("# Benchmark results\n")
    assert "20 cycles" in text and "`replace_object`" in text and "2 seed(s)" in text
    table = [line for line in text.splitlines() if line.startswith("|")]
    assert len(table) == 2 + 3
    assert table[1].replace("|", "").replace("-", "") == ""
    cells = [c.strip() for c in table[2].strip("|").split("|")]
    assert cells[:4] == ["full", "2/2", "105.0 ± 7.1", "1.00 ± 0.00"]
    # results.md keeps every column; counts as integers where the seeds agree
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert len(header) == 2 + len(TABLE_COLUMNS) - 1  # no shield: no shield column
    assert cells[header.index("unsafe")] == "0"
    assert cells[header.index("viol events")] == "3.0 ± 1.4"


def test_csv_has_one_row_per_run_and_blank_non_finite_cells():
    rows = list(csv.DictReader(io.StringIO(csv_text(records()))))
    assert len(rows) == 5
    assert list(rows[0])[:3] == ["policy", "seed", "task_time_s"]
    assert rows[1]["policy"] == "full" and rows[1]["seed"] == "1"
    assert float(rows[1]["task_time_s"]) == 110.0
    assert rows[4]["min_separation_m"] == ""
    assert rows[4]["completed"] == "False"


# --- results.json --------------------------------------------------------------------------


def test_results_json_is_strict_json_with_required_keys(tmp_path):
    recs = records()
    path = write_json(tmp_path / "results.json", results_document(recs, summarize(recs), CONFIG))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]
    text = path.read_text()
    assert "Infinity" not in text and "NaN" not in text
    data = json.loads(text)
    assert set(data) >= {"config", "summary", "results"}
    assert data["config"]["cycles"] == 20
    required = {
        "policy",
        "seed",
        "task_time_s",
        "cycles",
        "violations",
        "unsafe_contacts",
        "robot_caused_unsafe_contacts",
        "min_separation_m",
    }
    for run in data["results"]:
        assert required <= set(run)
    assert data["results"][4]["min_separation_m"] is None
    assert data["summary"]["reduced"]["task_time_s"]["mean"] == pytest.approx(163.0)
    assert data["summary"]["scenario4"]["task_time_s"]["std"] is None
    assert data["summary"]["full"]["runs"] == 2


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    path = tmp_path / "results.json"
    write_json(path, {"a": 1})
    with pytest.raises(TypeError):
        write_json(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    target = tmp_path / "folder"
    target.mkdir()
    with pytest.raises(OSError):
        atomic_write(target, "text")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "results.json"]


def test_atomic_write_replaces_content_with_usual_permissions(tmp_path):
    path = atomic_write(tmp_path / "x.csv", "one\n")
    atomic_write(path, b"two\n")
    assert path.read_text() == "two\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_compact_json(tmp_path):
    path = write_json(tmp_path / "t.json", {"a": [1.5, math.nan]}, indent=None)
    assert path.read_text() == '{"a":[1.5,null]}\n'


# --- timelines -----------------------------------------------------------------------------


def untraced(steps: int) -> dict:
    """A timeline's binding pair and contact kind fields: no pair, no contacts."""
    zeros = np.zeros(steps, np.int16)
    return {
        "binding_pair": [None] * steps,
        "binding_separation_m": np.full(steps, np.nan),
        "binding_required_m": np.full(steps, np.nan),
        "head_contacts": zeros,
        "clamp_contacts": zeros,
        "robot_caused_contacts": zeros,
    }


def test_timeline_as_dict_names_pairs_and_regimes():
    timeline = Timeline(
        "scenario4",
        0,
        np.array([0.0, 0.1]),
        np.array([2, 0], np.int8),
        np.array([1.234567, np.nan]),
        np.array([4, -1], np.int8),
        np.array([8, -1], np.int8),
        np.array([1.1, np.nan]),
        np.array([0.9, 0.8]),
        np.array([1.0, 0.5]),
        np.array([False, True]),
        np.array([0, 3], np.int16),
        np.array([0, 1], np.int16),
        binding_pair=[("iiwa_link_7", "hand"), None],
        binding_separation_m=np.array([0.51234, np.nan]),
        binding_required_m=np.array([0.7, np.nan]),
        head_contacts=np.array([0, 2], np.int16),
        clamp_contacts=np.array([0, 1], np.int16),
        robot_caused_contacts=np.array([0, 1], np.int16),
    )
    data = jsonable(timeline.as_dict())
    assert data["time_s"] == [0.0, 0.1]
    assert data["regime"] == ["full", "stop"]
    assert data["closest_watched_pair"] == [["r_wrist", "ee"], None]
    assert data["closest_watched_distance_m"] == [1.2346, None]
    assert data["violation"] == [False, True]
    assert (data["contacts"], data["unsafe_contacts"]) == ([0, 3], [0, 1])
    assert data["binding_pair"] == [["iiwa_link_7", "hand"], None]
    assert data["binding_separation_m"] == [0.5123, None]
    assert data["binding_required_separation_m"] == [0.7, None]
    assert (data["head_contacts"], data["clamp_contacts"]) == ([0, 2], [0, 1])
    assert data["robot_caused_unsafe_contacts"] == [0, 1]
    assert len(timeline) == 2


def flagged_timeline(time_s, violation) -> Timeline:
    n = len(time_s)
    zeros = np.zeros(n)
    return Timeline(
        "p",
        0,
        np.asarray(time_s, float),
        np.zeros(n, np.int8),
        zeros,
        np.zeros(n, np.int8),
        np.zeros(n, np.int8),
        zeros,
        zeros,
        zeros,
        np.asarray(violation, bool),
        np.zeros(n, np.int16),
        np.zeros(n, np.int16),
        **untraced(n),
    )


def test_violation_spans_by_hand():
    # entry i carries the time at the end of step i; a span starts where the step before ends
    t = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert flagged_timeline(t, [0, 0, 1, 1, 0, 1]).violation_spans_s() == [
        (0.2, 0.4),
        (0.5, 0.6),
    ]
    assert flagged_timeline(t, [1, 0, 0, 0, 0, 0]).violation_spans_s() == [(0.1, 0.1)]
    assert flagged_timeline(t, [0] * 6).violation_spans_s() == []


def test_flicker_is_closed_then_dropped_by_hand():
    frame = 1 / 30
    t = np.arange(1, 21) * frame
    # a violation split by one frame, one of a single frame, one of three frames
    flags = [0, 1, 1, 1, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0]
    spans = flagged_timeline(t, flags).violation_spans_s()
    assert len(spans) == 4
    kept = without_flicker(spans, 1.5 * frame)
    np.testing.assert_allclose(kept, [(t[0], t[6]), (t[12], t[15])])
    assert without_flicker(spans, 0.0) == spans
    assert without_flicker([], 0.05) == []


def test_decimate_keeps_everything_when_short():
    assert decimate(np.zeros(10), [np.arange(10.0)], 20).tolist() == list(range(10))


def test_decimate_keeps_minima_and_regime_changes():
    n = 10_000
    rng = np.random.default_rng(0)
    distance = rng.uniform(1.0, 2.0, n)
    distance[1234] = 0.05
    other = rng.uniform(1.0, 2.0, n)
    other[4321] = 0.01
    regime = np.full(n, 2)
    regime[5000:5007] = 0
    keep = decimate(regime, [distance, other], 600)
    assert len(keep) <= 600 + 4
    assert {1234, 4321, 4999, 5000, 5006, 5007, 0, n - 1} <= set(keep.tolist())
    assert np.all(np.diff(keep) > 0)


def test_decimate_keeps_violation_edges_and_every_contact_step():
    n = 9000
    regime = np.full(n, 2)
    distance = np.linspace(2.0, 1.0, n)
    violation = np.zeros(n, bool)
    violation[3001:3050] = violation[7777] = True
    contact = np.zeros(n, bool)
    contact[[17, 5000, 5001, 5002, 8998]] = True
    keep = set(decimate(regime, [distance], 300, violation=violation, contact=contact).tolist())
    assert {3000, 3001, 3049, 3050, 7776, 7777, 7778} <= keep
    assert {17, 5000, 5001, 5002, 8998} <= keep
    assert len(keep) <= 300 + 7 + 5 + 2
    # the spans of the decimated flags are those of the full series
    full = flagged_timeline(np.arange(1, n + 1) / 30.0, violation).violation_spans_s()
    index = np.array(sorted(keep))
    kept = flagged_timeline(index / 30.0 + 1 / 30.0, violation[index]).violation_spans_s()
    assert np.allclose(kept, full) and len(kept) == 2


def test_watched_pairs_follow_the_policy_rules():
    cell = load_cell()
    base_only = watched_pairs("scenario1", cell)
    assert base_only.shape == (len(HUMAN_KEYPOINTS), len(ROBOT_KEYPOINTS))
    assert base_only[:, ROBOT_KEYPOINTS.index("base")].all() and base_only.sum() == 12
    moving = watched_pairs("scenario4", cell)
    assert moving.sum() == 12 * 6 and not moving[:, :3].any()
    assert watched_pairs("full", cell).all()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"policies": ()}, "at least one policy"),
        ({"seeds": ()}, "seeds"),
        ({"seeds": (1, 1)}, "distinct"),
        ({"jobs": 0}, "jobs must be an integer >= 1"),
        ({"cycles": 0}, "cycles must be an integer >= 1"),
        ({"sensor": "x"}, "unknown sensor 'x'"),
        ({"operator": "dance"}, "unknown operator 'dance'"),
    ],
)
def test_config_rejects_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        BenchmarkConfig(**kwargs)


def test_clashing_policy_names_get_their_folders_and_are_never_cut(tmp_path):
    from hri_env.bench.runner import unique_labels

    a, b = tmp_path / "runs" / "x" / "a", tmp_path / "other" / "x" / "a"
    names = ["model+ssm_dynamic", "model+ssm_dynamic", "ssm_dynamic"]
    args = [str(a / "model.zip"), str(b / "model.zip"), "ssm_dynamic"]
    # The last folders are the same ("x/a"): three of them tell the two apart.
    assert unique_labels(args, names) == (
        "runs/x/a/model+ssm_dynamic",
        "other/x/a/model+ssm_dynamic",
        "ssm_dynamic",
    )
    assert unique_labels(["full", "scenario5"], ["full", "scenario5"]) == ("full", "scenario5")
    with pytest.raises(ValueError, match="'full' is given twice"):
        unique_labels(["full", "full"], ["full", "full"])
    same = str(a / "model.zip")
    with pytest.raises(ValueError, match="cannot be told apart"):
        unique_labels([same, f"{a}/./model.zip"], ["model", "model"])  # one file, twice


def test_policies_that_ran_alike_on_every_seed_are_named():
    from hri_env.commands.benchmark import indistinguishable

    def run(policy, seed, task_s, violation_s=0.63):
        return RunRecord(policy, seed, {"task_time_s": task_s, "violation_time_s": violation_s})

    alike = [run(p, s, 7.7 + s) for p in ("full", "scenario5") for s in range(2)]
    assert indistinguishable([*alike, run("reduced", 0, 12.8)]) == ["full", "scenario5"]
    assert indistinguishable([*alike, run("scenario4", 1, 9.0)]) == []  # one differs
    assert indistinguishable([*alike[:2], run("scenario5", 0, 7.7, 0.5)]) == []
    assert indistinguishable(alike[:2]) == []  # one policy: nothing to compare


def test_intervals_of_quantities_that_cannot_be_negative_stop_at_zero():
    runs = [
        RunRecord("p", 0, {"unsafe_contacts": 0, "min_separation_m": -0.1}),
        RunRecord("p", 1, {"unsafe_contacts": 4, "min_separation_m": 0.1}),
    ]
    stats = summarize(runs)["p"].stats
    half = 12.706204736174698 * math.sqrt(8.0) / math.sqrt(2.0)  # t(0.975, 1) std / sqrt(n)
    assert stats["unsafe_contacts"].ci_low == 0.0  # uncut: 2 - 25.4
    assert stats["unsafe_contacts"].ci_high == pytest.approx(2.0 + half)
    # a separation can be negative (a penetration): its interval is not cut
    assert stats["min_separation_m"].ci_low == pytest.approx(-12.706204736174698 * 0.1)
