"""Judge a dry run's log: the emulator's robot against the simulated operator's true body.

The log holds, per FRI cycle, the controller's timestamp, the measured joints
and the executor state that produced them; ``run.json`` holds the operator,
its seed and the wall time its clock started. The operator is a function of
time (it does not react to the robot), so rebuilding it from the seed and
judging afterwards, on the controller's clock, is the judgement of the run:
the ground truth (:class:`~hri_env.sim.ground_truth.GroundTruth`) and the one
:class:`~hri_env.envs.judging.FrameJudge` of the simulation, over the
emulator's samples grouped into perception frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hri_env.bench.records import Timeline
from hri_env.cell import load_cell
from hri_env.envs.judging import FrameJudge, binding_info
from hri_env.hardware.log import parse_command_value, read_log
from hri_env.hardware.sim_source import SimulatedOperator
from hri_env.robot.command import Regime, regime_name
from hri_env.robot.motion import JointState
from hri_env.safety.metrics import MetricValue
from hri_env.sim.cell_sim import CellSimulation, FrameResult, SimulationConfig
from hri_env.sim.ground_truth import GroundTruthSample

_REGIMES = ("stop", "reduced", "full")


@dataclass(frozen=True)
class JudgedRun:
    """The judge's metrics of a dry run and its timeline.

    Attributes:
        metrics: ``EpisodeMetrics.as_dict()`` keys (a row of the benchmark's
            results.json); ``task_time_s`` runs to the end of the task, or, when the
            run ended before, to the last completed cycle (NaN: none completed).
        timeline: One entry per judged frame.
        judged_time_s: Time judged (from the operator's start to the log's end).
    """

    metrics: dict[str, MetricValue]
    timeline: Timeline
    judged_time_s: float


def _state(record: dict[str, Any], t_s: float, last: JointState | None) -> JointState:
    q = np.array(record["q"], dtype=np.float64)
    if "s" in record:
        return JointState(
            t_s,
            q,
            np.array(record["qd"], dtype=np.float64),
            float(record["s"]),
            float(record["sd"]),
            float(record["ee"]),
            float(record["sf"]),
            int(record["pi"]),
            parse_command_value(record["cmd"]),
            tuple(parse_command_value(c) for c in record["pend"]),
        )
    s = last.s_rad if last is not None else 0.0
    index = last.pass_index if last is not None else 0
    return JointState(t_s, q, np.zeros_like(q), s, 0.0, 0.0, 0.0, index, Regime.STOP, ())


def _frame(
    sim: CellSimulation, state: JointState, samples: list[GroundTruthSample], cycles: int
) -> FrameResult:
    nan = np.full((12, 3), np.nan)
    return FrameResult(
        t_s=state.t_s,
        robot=state,
        robot_states=(state,),
        robot_keypoints_m=sim.model.keypoint_positions(state.q_rad),
        robot_keypoint_velocities_mps=sim.model.keypoint_velocities(state.q_rad, state.qdot_radps),
        human_keypoints_m=nan,
        human_velocities_mps=nan,
        true_keypoints_m=np.full((18, 3), np.nan),
        ground_truth=tuple(samples),
        cycles_completed=cycles,
        progress=float(cycles),
        finished=cycles >= sim.task.cycles,
    )


def judge_log(folder: str | Path) -> JudgedRun:
    """Judge the dry run logged in ``folder``.

    Raises:
        ValueError: for a log without a simulated operator (a run on hardware) or
            without any cycle after the operator started.
    """
    run, records = read_log(folder)
    source_start = run.get("source_start_s")
    if run.get("keypoints_kind") != "sim" or source_start is None:
        raise ValueError(
            f"{folder}: no simulated operator to judge against (keypoints "
            f"{run.get('keypoints')!r}); only a dry run or --keypoints sim can be judged"
        )
    cell = load_cell(run["cell"])
    sample_s = float(run["sample_time_s"])
    config = SimulationConfig(
        cycles=int(run["cycles"]),
        operator=run["operator"],
        sensor=run["sensor"],
        control_period_s=sample_s,
    )
    sim = CellSimulation(cell, config)
    source = SimulatedOperator(cell, run["operator"], seed=int(run["seed"]), sensor=run["sensor"])
    decisions = [(r["t"] - source_start, r.get("dmin")) for r in records if r["k"] == "d"]
    states: list[JointState] = []
    last: JointState | None = None
    for record in records:
        if record["k"] != "c" or record.get("t") is None:
            continue
        t_s = float(record["t"]) - source_start
        if t_s < 0.0 or (states and t_s <= states[-1].t_s):
            continue
        last = _state(record, t_s, last)
        states.append(last)
    if len(states) < 2:
        raise ValueError(f"{folder}: fewer than two FRI cycles after the operator started")

    judge = FrameJudge(sim)
    truth = sim.ground_truth
    first = states[0]
    sample = truth.reset(
        first.t_s, first.q_rad, first.qdot_radps, source.human_at(first.t_s), state=first
    )
    judge.reset(_frame(sim, first, [sample], 0))
    per_frame = max(1, round(config.frame_period_s / sample_s))
    times, regimes, separation, speed = [], [], [], []
    violation: list[bool] = []
    contacts: list[int] = []
    unsafe: list[int] = []
    traced: list[dict[str, Any]] = []
    task_time_s, cycles = math.nan, 0
    start = 1
    while start < len(states):
        regime = regime_name(states[start].command)
        stop = start + 1
        while (
            stop < len(states)
            and stop - start < per_frame
            and regime_name(states[stop].command) == regime
        ):
            stop += 1
        chunk = states[start:stop]
        end = chunk[-1]
        samples = truth.advance(
            [s.t_s for s in chunk],
            [s.q_rad for s in chunk],
            [s.qdot_radps for s in chunk],
            source.human_at(end.t_s),
            human_at=source.human_at,
            states=chunk,
        )
        done = sim.task.cycles_completed(end)
        judgement = judge.judge(_frame(sim, end, samples, done), regime)
        violation.append(judgement.violation)
        contacts.append(sum(len(v.contacts) for v in judgement.verdicts))
        unsafe.append(judgement.unsafe_contacts)
        traced.append(binding_info(judgement, sim.model.link_names, sim.body.names))
        if done > cycles:
            cycles = done
            task_time_s = end.t_s - first.t_s  # the judged time so far
        times.append(end.t_s)
        regimes.append(_REGIMES.index(regime))
        separation.append(samples[-1].min_distance_m)
        speed.append(end.speed_fraction)
        start = stop
    metrics = judge.finish().as_dict()
    judged = float(metrics["task_time_s"])
    finished = any(r["k"] == "e" and r["what"] == "task finished" for r in records)
    # As the benchmark: the episode's time when every cycle is done (the last dwell
    # included), else the time at the last completed cycle.
    metrics["task_time_s"] = judged if finished else task_time_s
    timeline = Timeline(
        policy=str(run["policy"]),
        seed=int(run["seed"]),
        time_s=np.array(times),
        regime=np.array(regimes, dtype=np.int8),
        distance_m=_observed_at(decisions, times),
        human_index=np.full(len(times), -1, dtype=np.int8),
        robot_index=np.full(len(times), -1, dtype=np.int8),
        observed_min_m=_observed_at(decisions, times),
        true_separation_m=np.where(np.isfinite(separation), separation, np.nan),
        speed_fraction=np.array(speed),
        violation=np.array(violation, dtype=bool),
        contacts=np.array(contacts, dtype=np.int16),
        unsafe_contacts=np.array(unsafe, dtype=np.int16),
        binding_pair=[step["binding_pair"] for step in traced],
        binding_separation_m=np.array([step["binding_separation_m"] for step in traced]),
        binding_required_m=np.array([step["binding_required_separation_m"] for step in traced]),
        head_contacts=np.array([step["head_contacts"] for step in traced], dtype=np.int16),
        clamp_contacts=np.array([step["clamp_contacts"] for step in traced], dtype=np.int16),
        robot_caused_contacts=np.array(
            [step["robot_caused_unsafe_contacts"] for step in traced], dtype=np.int16
        ),
    )
    return JudgedRun(metrics, timeline, judged)


def _observed_at(decisions: list[tuple[float, float | None]], times: list[float]) -> np.ndarray:
    """The closest observed pair of the latest decision before each time (NaN: none)."""
    if not decisions:
        return np.full(len(times), np.nan)
    at = np.array([t for t, _ in decisions])
    value = np.array([np.nan if d is None else d for _, d in decisions], dtype=np.float64)
    index = np.searchsorted(at, times, side="right") - 1
    out = np.where(index >= 0, value[np.maximum(index, 0)], np.nan)
    out[out >= 10.0] = np.nan  # the sentinel: nobody visible
    return out
