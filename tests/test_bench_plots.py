"""Benchmark figures: threshold ranges by hand, non-empty PNGs of sensible size."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from hri_env.bench.plots import (
    CONTACT_MARKERS,
    REQUIRED_COLOR,
    binding_label,
    contact_kinds,
    pareto_front,
    plot_pareto,
    plot_task_time,
    plot_timeline,
    threshold_ranges,
)
from hri_env.bench.records import RunRecord, Timeline
from hri_env.bench.stats import summarize
from hri_env.cell import load_cell
from hri_env.policies import load_policy_spec, resolve

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def synthetic_timeline(policy: str = "scenario4", n: int = 600) -> Timeline:
    t = np.arange(n) / 30.0
    distance = 1.0 + 0.8 * np.cos(t / 3.0)
    regime = np.where(distance < 0.9, 0, np.where(distance < 1.6, 1, 2)).astype(np.int8)
    distance[100:110] = np.nan
    speed = np.choose(regime, [0.0, 0.42, 1.0])
    violation = np.zeros(n, bool)
    third = n // 3
    violation[third : third + n // 20] = violation[2 * third : 2 * third + 5] = True
    contacts = np.zeros(n, np.int16)
    contacts[[third + 1, third + 2, 3 * n // 4]] = 2
    unsafe = np.zeros(n, np.int16)
    unsafe[third + 2] = 1
    head = np.zeros(n, np.int16)
    head[3 * n // 4] = 1
    binding = distance - 0.3
    pairs = [("iiwa_link_7", "hand") if v else ("iiwa_link_4", "chest") for v in violation]
    return Timeline(
        policy,
        0,
        t,
        regime,
        distance,
        np.full(n, 4, np.int8),
        np.full(n, 8, np.int8),
        distance - 0.05,
        distance - 0.3,
        speed,
        violation,
        contacts,
        unsafe,
        binding_pair=pairs,
        binding_separation_m=binding,
        binding_required_m=np.where(violation, binding + 0.2, binding - 0.2),
        head_contacts=head,
        clamp_contacts=np.zeros(n, np.int16),
        robot_caused_contacts=unsafe,
    )


def test_threshold_ranges_by_hand():
    cell = load_cell()
    # scenario 4 reduced: S = 0.73 + 0.60; h in [0.10 (head), 0.25 (neck)], r in [0.01 (ee),
    # 0.15]; stop: S = 0.60
    ranges = threshold_ranges(resolve(load_policy_spec("scenario4"), cell))
    assert list(ranges) == ["stop", "reduced"]
    assert ranges["reduced"] == pytest.approx((0.10 + 1.33 + 0.01, 0.25 + 1.33 + 0.15))
    assert ranges["stop"] == pytest.approx((0.10 + 0.60 + 0.01, 0.25 + 0.60 + 0.15))
    # scenario 1: base only (r = 0.10), S = S_p 1.17 + reach 0.8
    ranges = threshold_ranges(resolve(load_policy_spec("scenario1"), cell))
    assert ranges == {"stop": pytest.approx((0.10 + 1.97 + 0.10, 0.25 + 1.97 + 0.10))}
    assert threshold_ranges(resolve(load_policy_spec("full"), cell)) == {}


def test_task_time_plot_is_a_png(tmp_path):
    records = [
        RunRecord(
            p, s, {"task_time_s": t + s, "violations": v, "unsafe_contacts": u, "head_contacts": 0}
        )
        for p, t, v, u in [
            ("full", 100.0, 5, 2),
            ("reduced", 160.0, 1, 0),
            ("scenario4", 130.0, 0, 0),
        ]
        for s in range(3)
    ]
    path = plot_task_time(summarize(records), tmp_path / "task_time.png")
    width, height = png_size(path)
    assert 600 <= width <= 2000 and 400 <= height <= 1200
    assert path.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["task_time.png"]


def test_task_time_plot_of_equal_seeds(tmp_path):
    # the mean of three 0.1 s rounds above 0.1: error bars must not go negative
    records = [RunRecord("full", s, {"task_time_s": 0.1}) for s in range(3)]
    path = plot_task_time(summarize(records), tmp_path / "task_time.png")
    assert png_size(path)[0] >= 600


def test_timeline_plot_is_a_png(tmp_path):
    thresholds = threshold_ranges(resolve(load_policy_spec("scenario4"), load_cell()))
    path = plot_timeline(
        synthetic_timeline(),
        thresholds,
        tmp_path / "timeline_scenario4.png",
        description="pairwise, two thresholds",
    )
    width, height = png_size(path)
    assert (width, height) == (1440, 672)
    assert path.stat().st_size > 20_000


def _pixels(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def _has_colour(pixels: np.ndarray, hex_colour: str, tolerance: int = 6) -> int:
    rgb = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(pixels - rgb).max(axis=2) <= tolerance).sum())


def test_timeline_plot_marks_violations_and_contacts(tmp_path):
    timeline = synthetic_timeline()
    quiet = Timeline(
        **{
            **timeline.__dict__,
            "violation": np.zeros(len(timeline), bool),
            "contacts": np.zeros(len(timeline), np.int16),
            "unsafe_contacts": np.zeros(len(timeline), np.int16),
            "head_contacts": np.zeros(len(timeline), np.int16),
            "robot_caused_contacts": np.zeros(len(timeline), np.int16),
            "binding_required_m": np.full(len(timeline), np.nan),
        }
    )
    marked = _pixels(plot_timeline(timeline, {}, tmp_path / "marked.png"))
    plain = _pixels(plot_timeline(quiet, {}, tmp_path / "plain.png"))
    # each contact kind's marker colour is drawn only where there is one (legend included)
    for kind in ("unsafe contact, robot-caused", "head contact, robot at rest"):
        assert _has_colour(marked, CONTACT_MARKERS[kind][1]) > 20
        assert _has_colour(plain, CONTACT_MARKERS[kind][1]) == 0
    # the judge's required separation is drawn where it is known
    assert _has_colour(marked, REQUIRED_COLOR, tolerance=2) > 200
    assert _has_colour(plain, REQUIRED_COLOR, tolerance=2) < 50  # the dotted d line only
    # the violation spans change pixels over about 35 of 600 steps of the plot's width
    changed_columns = np.flatnonzero((marked != plain).any(axis=2).sum(axis=0) > 200)
    assert 30 <= len(changed_columns) <= 200


def test_timeline_plot_without_thresholds_or_visible_keypoints(tmp_path):
    timeline = synthetic_timeline("full", 50)
    blind = Timeline(**{**timeline.__dict__, "distance_m": np.full(50, np.nan)})
    path = plot_timeline(blind, {}, tmp_path / "timeline_full.png")
    assert png_size(path) == (1440, 672)


def test_a_head_contact_at_rest_is_not_shown_as_unsafe_and_violation_time_leads():
    from hri_env.bench.plots import bar_annotation, outcome

    def summary(**metrics):
        base = {"task_time_s": 10.0, "violation_time_s": 0.9, "violations": 4}
        return summarize([RunRecord("p", s, {**base, **metrics}) for s in range(2)])["p"]

    at_rest = summary(unsafe_contacts=0, head_contacts=2)
    assert outcome(at_rest) == "head contact, robot at rest"
    assert bar_annotation(at_rest) == ["viol 0.90 s", "4 events", "unsafe 0", "head 2"]
    assert outcome(summary(unsafe_contacts=1, head_contacts=1)) == "unsafe contacts"
    assert outcome(summary(unsafe_contacts=0, head_contacts=0)) == "violations"
    assert "head" not in " ".join(bar_annotation(summary(unsafe_contacts=0, head_contacts=0)))


def test_contact_kinds_take_each_step_by_its_worst_contact():
    timeline = synthetic_timeline(n=8)
    timeline = Timeline(
        **{
            **timeline.__dict__,
            "contacts": np.array([0, 1, 2, 1, 1, 3, 1, 0], np.int16),
            "unsafe_contacts": np.array([0, 0, 1, 1, 0, 2, 1, 0], np.int16),
            "robot_caused_contacts": np.array([0, 0, 0, 1, 0, 1, 1, 0], np.int16),
            "head_contacts": np.array([0, 0, 0, 1, 1, 0, 0, 0], np.int16),
            "clamp_contacts": np.array([0, 0, 0, 0, 0, 1, 0, 0], np.int16),
        }
    )
    kinds = {
        label: np.flatnonzero(where).tolist() for label, where in contact_kinds(timeline).items()
    }
    assert kinds == {
        "admissible contact": [1],
        "head contact, robot at rest": [4],  # step 3's head contact is robot-caused
        "unsafe contact, the person's speed": [2],
        "unsafe contact, robot-caused": [3, 6],
        "clamp": [5],
    }


def test_a_violation_span_is_named_by_its_most_frequent_binding_pair():
    timeline = synthetic_timeline(n=10)
    pairs = [("iiwa_link_7", "hand")] * 3 + [("iiwa_link_6", "face")] * 4 + [None] * 3
    timeline = Timeline(**{**timeline.__dict__, "binding_pair": pairs})
    t = timeline.time_s
    assert binding_label(timeline, t[0], t[6]) == "link_6 x face"
    assert binding_label(timeline, t[0], t[2]) == "link_7 x hand"
    assert binding_label(timeline, t[7], t[9]) is None


def test_the_pareto_plot_marks_the_oracle_and_unsafe_policies(tmp_path):
    def runs(policy, task, violation, unsafe):
        return [
            RunRecord(
                policy,
                seed,
                {
                    "task_time_s": task + seed,
                    "violation_time_s": violation,
                    "unsafe_contacts": unsafe,
                },
            )
            for seed in range(3)
        ]

    records = runs("full", 10.0, 5.0, 1) + runs("scenario5", 20.0, 1.0, 0)
    records += runs("oracle", 14.0, 0.0, 0) + runs("slow", 30.0, 2.0, 0)
    summaries = summarize(records)
    pixels = _pixels(plot_pareto(summaries, tmp_path / "pareto.png", title="operator x"))
    assert _has_colour(pixels, "#d4a017") > 30  # the oracle's star (and its legend entry)
    assert _has_colour(pixels, "#b00020") > 20  # full's unsafe contact: a red cross
    without = {k: v for k, v in summaries.items() if k != "oracle"}
    plain = _pixels(plot_pareto(without, tmp_path / "plain.png"))
    assert _has_colour(plain, "#d4a017") == 0
    ratios = [
        (s.stats["task_time_ratio"].mean, s.stats["violation_time_s"].mean)
        for s in summaries.values()
    ]
    assert [list(summaries)[i] for i in pareto_front(ratios)] == ["full", "oracle"]
