"""Confidence intervals of the benchmark summary, against hand calculations."""

import math

import pytest

from hri_env.bench.records import RunRecord
from hri_env.bench.stats import Stat, summarize, t_interval, wilson_interval
from hri_env.bench.tables import summary_table


def test_student_t_interval_of_five_values():
    # mean 3, sample std sqrt(2.5) = 1.58114, t(0.975, 4) = 2.776445:
    # half width 2.776445 * 1.58114 / sqrt(5) = 1.96324
    stat = Stat.of([1.0, 2.0, 3.0, 4.0, 5.0])
    assert stat.interval == "t"
    assert stat.ci_low == pytest.approx(3 - 1.96324, abs=1e-5)
    assert stat.ci_high == pytest.approx(3 + 1.96324, abs=1e-5)


def test_t_interval_needs_two_runs_and_is_a_point_without_spread():
    low, high = t_interval(4.0, math.nan, 1)
    assert math.isnan(low) and math.isnan(high)
    assert Stat.of([2.0, 2.0, 2.0]).ci_low == Stat.of([2.0, 2.0, 2.0]).ci_high == 2.0


def test_wilson_interval_three_of_ten():
    # p = 0.3, z^2 = 3.841459: centre (0.3 + 0.192073) / 1.384146 = 0.355506,
    # half 1.959964 / 1.384146 * sqrt(0.021 + 0.009604) = 0.247717
    low, high = wilson_interval(3, 10)
    assert low == pytest.approx(0.355506 - 0.247717, abs=1e-5)
    assert high == pytest.approx(0.355506 + 0.247717, abs=1e-5)


def test_wilson_interval_at_the_ends_is_not_empty():
    # 0 of n: [0, z^2 / (n + z^2)]; n of n: the mirror image
    assert wilson_interval(0, 1000) == (0.0, pytest.approx(3.841459 / 1003.841459))
    assert wilson_interval(20, 20) == (pytest.approx(1 - 3.841459 / 23.841459), 1.0)
    with pytest.raises(ValueError, match="0 <= successes <= n"):
        wilson_interval(3, 2)


def test_summary_has_shares_of_runs_with_violations_and_unsafe_contacts():
    records = [
        RunRecord("p", seed, {"violations": v, "unsafe_contacts": u, "head_contacts": 0})
        for seed, (v, u) in enumerate([(0, 0), (2, 0), (0, 1), (5, 0)])
    ]
    stats = summarize(records)["p"].stats
    assert stats["episodes_with_violation"].mean == 0.5
    assert (stats["episodes_with_violation"].ci_low, stats["episodes_with_violation"].ci_high) == (
        wilson_interval(2, 4)
    )
    assert stats["episodes_with_unsafe_contact"].mean == 0.25
    assert stats["episodes_with_head_contact"].ci_high == pytest.approx(3.841459 / 7.841459)
    # the counts themselves keep their t interval on the mean: 1.75 ± t(0.975,3) 2.3629 / 2
    assert stats["violations"].ci_high - 1.75 == pytest.approx(3.182446 * 2.362908 / 2, abs=1e-5)


def test_ci_table_cells():
    records = [
        RunRecord("p", s, {"task_time_s": t, "violations": v, "unsafe_contacts": 0})
        for s, (t, v) in enumerate([(10.0, 0), (12.0, 1), (14.0, 0)])
    ]
    table = summary_table(summarize(records), ci=True)
    half = 4.302653 * 2.0 / math.sqrt(3)  # t(0.975, 2) std / sqrt(n)
    assert f"12.0 ± {half:.1f}" in table
    low, high = wilson_interval(1, 3)
    assert f"33.3 [{100 * low:.1f}, {100 * high:.1f}]" in table  # P(viol) %
    assert "0.0 [0.0, 56.1]" in table  # P(unsafe) %: 0 of 3
    assert all(len(line) <= 100 for line in table.splitlines())
