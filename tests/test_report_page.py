"""The benchmark's report page: results.json's numbers, no network, a real browser's view.

The browser tests run headless Chromium (tests/chromium.py); without one they skip and
say how to install it. ``.ci/run`` installs Debian's ``chromium`` so that CI runs them.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from hri_env.bench.html_page import PAGE_NAME, PageInputs, render_page, stat_text
from hri_env.bench.journal import digest
from hri_env.cli import main
from tests.chromium import INSTALL_HINT, Chromium, find_chromium

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """A real benchmark with --html: two policies, two seeds, one cycle of lean_over."""
    out = tmp_path_factory.mktemp("report")
    argv = ["benchmark", "--policies", "full,scenario5", "--operator", "lean_over"]
    argv += ["--seeds", "2", "--cycles", "1", "--jobs", "1", "--out", str(out), "--html"]
    assert main(argv) == 0
    return out


class TableCells(HTMLParser):
    """Per policy row of the results table: key -> (data-value, text)."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: dict[str, dict[str, tuple[str, str]]] = {}
        self.images: list[str] = []
        self.links: list[str] = []
        self._row: str | None = None
        self._cell: tuple[str, str] | None = None
        self._text = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = {k: v or "" for k, v in attrs}
        if tag == "img":
            self.images.append(attributes["src"])
        for name in ("href", "src"):
            if name in attributes and tag != "img":
                self.links.append(attributes[name])
        if tag == "tr" and "data-policy" in attributes:
            self._row = attributes["data-policy"]
            self.rows[self._row] = {}
        if tag == "td" and self._row is not None and "data-key" in attributes:
            self._cell = (attributes["data-key"], attributes["data-value"])
            self._text = ""

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._text += data

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None and self._row is not None:
            key, value = self._cell
            self.rows[self._row][key] = (value, self._text)
            self._cell = None
        if tag == "tr":
            self._row = None


def parsed(folder: Path) -> tuple[TableCells, dict]:
    page = TableCells()
    page.feed((folder / PAGE_NAME).read_text(encoding="utf-8"))
    return page, json.loads((folder / "results.json").read_text(encoding="utf-8"))


def test_every_table_figure_is_results_json_s(report):
    page, document = parsed(report)
    summary = document["summary"]
    assert set(page.rows) == set(summary) == {"full", "scenario5"}
    for policy, cells in page.rows.items():
        assert cells["completed"][0] == str(summary[policy]["completed"])
        for key, (value, _text) in cells.items():
            if key == "completed":
                continue
            stat = summary[policy][key]
            assert float(value) == stat["mean"], (policy, key)
        # by hand: the task time's mean and 95 % interval at one decimal
        stat = summary[policy]["task_time_s"]
        low, high = stat["ci_low"], stat["ci_high"]
        assert cells["task_time_s"][1] == f"{stat['mean']:.1f} [{low:.1f}, {high:.1f}]"
    assert len(page.rows["full"]) > 15  # every column, not the printed table's few


def test_the_page_holds_every_figure_and_needs_no_network(report):
    page, _ = parsed(report)
    figures = [*sorted(report.glob("timeline_*.png")), report / "task_time.png"]
    figures.append(report / "pareto.png")
    assert len(page.images) == len(figures) == 6
    assert all(src.startswith("data:image/png;base64,") for src in page.images)
    assert all(link.startswith("#") for link in page.links)  # in-page anchors only
    text = (report / PAGE_NAME).read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text and "<link" not in text


def test_provenance_names_the_commit_command_and_file_hashes(report):
    _, document = parsed(report)
    provenance = document["config"]["provenance"]
    head = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    assert provenance["commit"].removesuffix("+dirty") == head
    assert provenance["command"].startswith("hri-env benchmark --policies full,scenario5")
    assert provenance["command"].endswith("--html")
    files = provenance["files"]
    assert files["cell"]["sha256"] == digest(REPO / "assets" / "cells" / "paper.toml")
    assert files["policy scenario5 (rules)"]["sha256"] == digest(
        REPO / "policies" / "scenario5.toml"
    )
    text = (report / PAGE_NAME).read_text(encoding="utf-8")
    for entry in files.values():
        assert entry["sha256"] in text


def test_the_page_says_what_the_run_cannot_show(report):
    text = (report / PAGE_NAME).read_text(encoding="utf-8")
    # one cycle of a reacting operator: full and scenario 5 run alike (issue 28)
    assert '<p class="warn">full, scenario5 gave the same task and violation time' in text
    # the paper cell's stated stop data are below the executor's: said on the page
    assert "BELOW the executor&#x27;s" in text
    assert "Untracked regions: pelvis, thigh, lower_leg." in text


def test_stress_tests_in_the_folder_get_their_table(report, tmp_path):
    folder = tmp_path / "results"
    shutil.copytree(report, folder)
    for operator in ("lean_over", "walk_past"):
        (folder / "stress" / operator).mkdir(parents=True)
        shutil.copy(report / "results.json", folder / "stress" / operator / "results.json")
    document = json.loads((report / "results.json").read_text())
    text = render_page(PageInputs(document, folder, cell={}))
    stress = text[text.index('id="stress"') : text.index('id="cell"')]
    violation = document["summary"]["full"]["violation_time_s"]["mean"]
    assert '<th scope="col">lean_over</th><th scope="col">walk_past</th>' in stress
    assert f"{violation:.2f} s / " in stress


def test_statistic_text_by_hand():
    assert stat_text({"mean": 3.0, "ci_low": 1.5, "ci_high": 4.5, "n": 3}, "count") == (
        "3 [1.5, 4.5]"
    )
    assert stat_text({"mean": 0.25, "ci_low": 0.1, "ci_high": 0.5, "n": 4}, "") == ("25 % [10, 50]")
    assert stat_text({"mean": 7.0, "n": 1, "ci_low": None, "ci_high": None}, ".2f") == "7.00"
    assert stat_text(None, ".2f") == "–"


# --------------------------------------------------------------------- in a browser

CHROMIUM = find_chromium()
needs_browser = pytest.mark.skipif(CHROMIUM is None, reason=INSTALL_HINT)


@needs_browser
def test_chromium_loads_the_page_without_an_error_and_shows_results_json(report):
    assert CHROMIUM is not None
    _, document = parsed(report)
    summary = document["summary"]
    with Chromium(CHROMIUM) as browser:
        browser.open(report / PAGE_NAME)
        assert browser.console_errors() == []
        urls = browser.requested_urls()
        assert urls and all(url.startswith(("file:", "data:")) for url in urls), urls
        assert browser.evaluate(
            "Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)"
        )
        shown = browser.evaluate(
            """Array.from(document.querySelectorAll('#results tbody tr')).map(row => [
                row.dataset.policy,
                Object.fromEntries(Array.from(row.querySelectorAll('td[data-key]'))
                    .map(td => [td.dataset.key, Number(td.dataset.value)]))])"""
        )
        for policy, values in shown:
            for key, value in values.items():
                expected = summary[policy][key]
                assert value == (expected if key == "completed" else expected["mean"])
        # click "viol time s" twice: rows sorted by the violation time, descending
        order = browser.evaluate(
            """(() => {
                const header = document.querySelector('#results th[data-key=violation_time_s]');
                header.click(); header.click();
                return [header.getAttribute('aria-sort'), Array.from(
                    document.querySelectorAll('#results tbody tr')).map(r => r.dataset.policy)];
            })()"""
        )
        by_violation = sorted(summary, key=lambda p: -summary[p]["violation_time_s"]["mean"])
        assert order == ["descending", by_violation]
        assert browser.console_errors() == []
