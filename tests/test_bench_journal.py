"""The sweep's run journal (runs.jsonl): exact round trip, torn lines, identities."""

import json
import math

import numpy as np
import pytest

from hri_env.bench.journal import JournalError, RunJournal
from hri_env.bench.records import RunRecord, Timeline
from hri_env.bench.writers import jsonable

IDENTITY = {"operator": "none", "cell": "/c.toml", "sensor": "perfect", "cycles": 2}


def timeline(seed: int) -> Timeline:
    n = 4
    return Timeline(
        policy="scenario5",
        seed=seed,
        time_s=np.array([0.1, 0.2, 0.3, 0.4]),
        regime=np.array([2, 1, 0, 2], dtype=np.int8),
        distance_m=np.array([1.0, np.nan, 0.5, 0.25]),
        human_index=np.array([0, -1, 3, 3], dtype=np.int8),
        robot_index=np.array([8, -1, 2, 2], dtype=np.int8),
        observed_min_m=np.array([1.0, np.nan, 0.5, 0.1 + 0.2]),
        true_separation_m=np.linspace(1.0, 0.1, n),
        speed_fraction=np.array([1.0, 0.5, 0.0, 1.0]),
        violation=np.array([False, True, True, False]),
        contacts=np.array([0, 0, 1, 0], dtype=np.int16),
        unsafe_contacts=np.array([0, 0, 1, 0], dtype=np.int16),
        binding_pair=[("iiwa_link_7", "hand"), None, ("iiwa_link_6", "face"), None],
        binding_separation_m=np.array([0.9, np.nan, 0.4, np.nan]),
        binding_required_m=np.array([1.2, np.nan, 0.5, np.nan]),
        head_contacts=np.array([0, 0, 1, 0], dtype=np.int16),
        clamp_contacts=np.zeros(n, dtype=np.int16),
        robot_caused_contacts=np.array([0, 0, 1, 0], dtype=np.int16),
    )


def record(seed: int, policy: str = "scenario5") -> RunRecord:
    metrics = {
        "task_time_s": 10.0 + seed / 3,
        "min_separation_m": math.inf,
        "max_contact_speed_ratio": np.float64(0.1 + 0.2),
        "cycles": np.int64(2),
        "violations": 3,
    }
    return RunRecord(policy, seed, metrics, completed=seed % 2 == 0, steps=120, wall_time_s=1.25)


def test_records_and_timelines_come_back_exactly(tmp_path):
    journal = RunJournal(tmp_path / "runs.jsonl", IDENTITY)
    journal.append(record(0), timeline(0))
    journal.append(record(1, "full"))
    runs = RunJournal(tmp_path / "runs.jsonl", dict(IDENTITY)).load()
    assert set(runs) == {("scenario5", 0), ("full", 1)}
    back, line = runs[("scenario5", 0)]
    assert back == record(0)  # inf, 0.1 + 0.2 and numpy scalars survive
    assert runs[("full", 1)] == (record(1, "full"), None)
    names = ("time_s", "regime", "distance_m", "observed_min_m", "violation", "contacts")
    for name in (*names, "binding_required_m", "head_contacts", "robot_caused_contacts"):
        expected = getattr(timeline(0), name)
        assert getattr(line, name).dtype == expected.dtype
        np.testing.assert_array_equal(getattr(line, name), expected)
    assert jsonable(line.as_dict()) == jsonable(timeline(0).as_dict())  # NaN as null


def test_a_timeline_journaled_before_the_binding_pair_loads_untraced(tmp_path):
    path = tmp_path / "runs.jsonl"
    RunJournal(path, IDENTITY).append(record(0), timeline(0))
    entry = json.loads(path.read_text().splitlines()[-1])
    for key in ("binding_pair", "binding_separation_m", "binding_required_m", "head_contacts"):
        del entry["timeline"][key]
    lines = path.read_text().splitlines()
    path.write_text("\n".join([*lines[:-1], json.dumps(entry)]) + "\n")
    _, line = RunJournal(path, IDENTITY).load()[("scenario5", 0)]
    assert line.binding_pair == [None] * 4
    assert np.isnan(line.binding_required_m).all()
    np.testing.assert_array_equal(line.head_contacts, np.zeros(4))
    np.testing.assert_array_equal(line.robot_caused_contacts, [0, 0, 1, 0])


def test_a_torn_last_line_is_ignored_and_cut_before_the_next_append(tmp_path):
    path = tmp_path / "runs.jsonl"
    journal = RunJournal(path, IDENTITY)
    journal.append(record(0))
    whole = path.read_bytes()
    journal.append(record(1))
    path.write_bytes(path.read_bytes()[: len(whole) + 25])  # killed while writing seed 1
    assert set(journal.load()) == {("scenario5", 0)}
    journal.append(record(2))
    assert path.read_bytes().count(b"\n") == 2
    assert set(journal.load()) == {("scenario5", 0), ("scenario5", 2)}


def test_a_broken_line_before_the_last_is_an_error(tmp_path):
    path = tmp_path / "runs.jsonl"
    journal = RunJournal(path, IDENTITY)
    journal.append(record(0))
    path.write_text("{not json\n" + path.read_text())
    with pytest.raises(JournalError, match=r"runs.jsonl:1: not a run record"):
        journal.load()


def test_runs_of_another_operator_or_cycle_count_are_not_loaded(tmp_path):
    path = tmp_path / "runs.jsonl"
    RunJournal(path, {**IDENTITY, "operator": "lean_in"}).append(record(0))
    RunJournal(path, {**IDENTITY, "cycles": 20}).append(record(1))
    RunJournal(path, IDENTITY).append(record(2))
    assert set(RunJournal(path, IDENTITY).load()) == {("scenario5", 2)}
    assert set(RunJournal(path, {**IDENTITY, "operator": "lean_in"}).load()) == {("scenario5", 0)}


def test_runs_are_keyed_by_file_contents_not_paths(tmp_path):
    """A moved cell or policy file resumes; an edited one runs again."""
    import shutil

    from hri_env.bench.runner import BenchmarkConfig
    from hri_env.commands.benchmark import _journal
    from hri_env.resources import CELL_DIR, POLICY_DIR

    cell = shutil.copy(CELL_DIR / "paper.toml", tmp_path / "paper.toml")
    policy = shutil.copy(POLICY_DIR / "scenario5.toml", tmp_path / "mine.toml")

    def journal(cell_file, out):
        config = BenchmarkConfig(policies=(str(policy),), seeds=(0,), cycles=2, cell=cell_file)
        return _journal(out, config, {str(policy): "mine"})

    journal(str(CELL_DIR / "paper.toml"), tmp_path).append(RunRecord("mine", 0, {"x": 1.0}))
    moved = tmp_path / "moved"
    moved.mkdir()
    shutil.copy(tmp_path / "runs.jsonl", moved / "runs.jsonl")
    assert set(journal(cell, moved).load()) == {("mine", 0)}  # same bytes elsewhere: resumes

    with open(policy, "a", encoding="utf-8") as f:
        f.write("\n# edited\n")
    assert journal(cell, moved).load() == {}  # the policy changed: run again
