"""Run the cell at a fixed speed (full or reduced every frame) and report its safety.

With --shield NAME the fixed speed runs under NAME's shield: each frame the command is
the fixed regime made no faster than that policy's command on the frame's observation
(an override when the shield gives overrides), and the report counts the frames where
the shield made it slower.

Prints the task time, the minimum true separation (the smallest surface distance
between the robot's and the operator's body capsules over every ground-truth
sample), the maximum end-effector speed (over the control-rate states) and the
time the operator spent inside S_p (total duration of the frames whose true
minimum separation was below the cell's stop_from_full distance). The sensor and
tracker run as in the env, but no policy reads them: the regime is fixed.
Exit status: 0 on success, 2 with a message on stderr for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from hri_env.cell import CellSpec, load_cell, stage_distances
from hri_env.commands.arguments import (
    add_scene_arguments,
    add_video_arguments,
    non_negative_int,
    positive_int,
)
from hri_env.config import ConfigError
from hri_env.human.replay import KeypointRecorder
from hri_env.presets import OPERATOR_NAMES
from hri_env.robot.command import Regime, SpeedCommand, regime_name

if TYPE_CHECKING:
    from hri_env.envs.judging import FrameJudge, FrameJudgement
    from hri_env.policies.shield import ShieldedPolicy
    from hri_env.sim.cell_sim import CellSimulation, FrameResult, SimulationConfig
    from hri_env.sim.report import RunSummary, RunTrace
    from hri_env.sim.video import EpisodeVideo

SPEEDS: dict[str, Regime] = {"full": Regime.FULL, "reduced": Regime.REDUCED}
"""``--speed`` value -> the regime commanded every frame."""

MAX_TIME_PER_CYCLE_S = 60.0
"""Safety net: stop a run that has not finished after this much simulated time per cycle."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument("--speed", choices=tuple(SPEEDS), default="full", help="fixed regime")
    parser.add_argument("--cycles", type=positive_int, default=20, help="task cycles (default: 20)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default: 0)")
    add_scene_arguments(parser)
    parser.add_argument(
        "--shield",
        default="none",
        metavar="NAME|FILE",
        help="run the fixed speed under this policy's shield: never faster than its command",
    )
    parser.add_argument("--plot", metavar="FILE.png", help="write the run's figure")
    parser.add_argument(
        "--record", metavar="FILE.npz", help="write the operator's true keypoints per frame"
    )
    parser.add_argument(
        "--video",
        metavar="FILE.gif|mp4",
        help="write the run as a video from the overview camera, with the closest observed "
        "pair, the regime and the judge's violations drawn on it (needs the video extra)",
    )
    add_video_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def simulate(
    cell: CellSpec,
    config: SimulationConfig,
    regime: Regime,
    seed: int,
    *,
    recorder: KeypointRecorder | None = None,
    progress: bool = False,
    judge: list[FrameJudge] | None = None,
    video: EpisodeVideo | None = None,
    shielded: ShieldedPolicy | None = None,
) -> RunTrace:
    """Run ``config`` with ``regime`` commanded every frame until every cycle is done.

    Args:
        cell: The cell.
        config: Run settings.
        regime: The fixed regime (``Regime.STOP`` would never finish and is refused).
        seed: Seed of ``numpy.random.default_rng`` that drives operator and sensor.
        recorder: Receives the operator's true keypoints of every frame.
        progress: Show a tqdm bar over cycles on stderr.
        judge: When given (an empty list), receives the run's frame judge, which scored
            every frame as the env does (its ``metrics`` hold the judge's episode metrics).
        video: When given, is offered every frame with the judge's findings on it.
        shielded: The fixed regime under a shield (``ShieldedPolicy`` of a constant
            policy); it acts on every frame's observation (reset here with ``seed``).

    Returns:
        The run's trace.

    Raises:
        ValueError: For ``Regime.STOP`` or invalid settings.
    """
    from hri_env.envs.judging import FrameJudge
    from hri_env.sim.cell_sim import CellSimulation  # the simulation, loaded only to run
    from hri_env.sim.report import RunTrace

    if regime == Regime.STOP:
        raise ValueError("a run at Regime.STOP never finishes: use full or reduced")
    sim = CellSimulation(cell, config)
    if shielded is not None:
        shielded.reset(seed)
    trace = RunTrace()
    frame = sim.reset(np.random.default_rng(seed))
    frame_judge = FrameJudge(sim)
    frame_judge.reset(frame)
    if judge is not None:
        judge.append(frame_judge)
    regime_now = regime_name(regime)
    limit_s = MAX_TIME_PER_CYCLE_S * config.cycles
    if video is not None:
        _add_to_video(video, sim, frame, regime_now, None)
    with tqdm(
        total=config.cycles, unit="cycle", disable=not progress, file=sys.stderr, leave=False
    ) as bar:
        while True:
            trace.add(frame)
            if recorder is not None:
                recorder.record(frame.t_s, frame.true_keypoints_m)
            bar.update(frame.cycles_completed - bar.n)
            if frame.finished or frame.t_s >= limit_s:
                frame_judge.finish()
                return trace
            command: SpeedCommand = regime
            if shielded is not None:  # on the env's observation of the frame
                command = shielded.act(sim.observation_of(frame))
                regime_now = regime_name(command)
            frame = sim.step(command)
            judgement = frame_judge.judge(frame, regime_now)
            if video is not None:
                _add_to_video(video, sim, frame, regime_now, judgement)


def _add_to_video(
    video: EpisodeVideo,
    sim: CellSimulation,
    frame: FrameResult,
    regime: str,
    judgement: FrameJudgement | None,
) -> None:
    from hri_env.sim.video import FrameOverlay

    overlay = FrameOverlay.of(
        frame,
        regime,
        violation=judgement is not None and judgement.violation,
        contacts=sum(len(v.contacts) for v in judgement.verdicts) if judgement else 0,
        unsafe_contacts=judgement.unsafe_contacts if judgement else 0,
    )
    video.add(frame, sim.body.capsules(frame.true_keypoints_m), overlay)


def run(args: argparse.Namespace) -> int:
    """Simulate and print; 2 with a message on stderr for bad arguments."""
    from hri_env.sim.cell_sim import SimulationConfig  # the simulation, loaded only to run
    from hri_env.sim.report import plot_run

    try:
        cell = load_cell(args.cell)
        config = SimulationConfig(cycles=args.cycles, operator=args.operator, sensor=args.sensor)
        regime = SPEEDS[args.speed]
        shielded = None
        if args.shield != "none":
            from hri_env.policies import ConstantPolicy, load
            from hri_env.policies.shield import ShieldedPolicy, reduced_fraction_of

            shield = load(args.shield, cell)
            shielded = ShieldedPolicy(
                ConstantPolicy(regime),
                shield,
                reduced_fraction_of(cell),
                action_kind=shield.action_kind,
            )
        recorder = (
            None
            if args.record is None
            else KeypointRecorder(
                source=f"hri-env simulate --speed {args.speed} --seed {args.seed} "
                f"--operator {args.operator}"
            )
        )
        judges: list[FrameJudge] = []
        video = None
        if args.video:
            from hri_env.sim.video import EpisodeVideo, missing_video_support

            problem = missing_video_support(args.video)
            if problem:
                raise ValueError(problem)
            video = EpisodeVideo(
                cell,
                size=args.video_size,
                stride=args.video_stride,
                frame_rate_hz=config.frame_rate_hz,
            )
        try:
            trace = simulate(
                cell,
                config,
                regime,
                args.seed,
                recorder=recorder,
                progress=sys.stderr.isatty(),
                judge=judges,
                video=video,
                shielded=shielded,
            )
            if video is not None:
                video.save(args.video)
        finally:
            if video is not None:
                video.close()
        if recorder is not None:
            recorder.save(args.record)
        summary = trace.summary(stage_distances(cell).stop_from_full.total_m)
        if args.plot:
            plot_run(
                trace,
                args.plot,
                protective_separation_m=summary.protective_separation_m,
                full_speed_mps=cell.robot.full_speed_mps,
                reduced_speed_mps=cell.robot.reduced_speed_mps,
                title=f"{args.speed} speed, operator {_label(args.operator)}, "
                f"{args.sensor} sensor, seed {args.seed}",
            )
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env simulate: error: {exc}", file=sys.stderr)
        return 2
    data = document(summary, args, judges[0], shielded)
    print(json.dumps(data, indent=2) if args.json else render(data), end="\n" if args.json else "")
    return 0


def _label(operator: str) -> str:
    if operator in OPERATOR_NAMES or operator.startswith("motions:"):
        return operator
    return Path(operator).name


JUDGE_KEYS = ("violation_time_s", "violations", "contacts", "unsafe_contacts")
"""The judge's episode metrics that ``simulate`` reports (the benchmark has them all)."""


def document(
    summary: RunSummary,
    args: argparse.Namespace,
    judge: FrameJudge,
    shielded: ShieldedPolicy | None = None,
) -> dict[str, Any]:
    """The JSON output: the run's settings, its summary (inf -> null), the judge's findings.

    Under a shield, ``shield`` and its counts (``shield_interventions``, ...) too.
    """
    metrics = judge.metrics.as_dict()
    shield = {"shield": args.shield, **shielded.counts()} if shielded is not None else {}
    return {
        "speed": args.speed,
        "seed": args.seed,
        "operator": args.operator,
        "sensor": args.sensor,
        "cell": args.cell,
        **summary.as_dict(),
        "separation": "min_distance_m: surface distance between robot and body capsules",
        **{key: metrics[key] for key in JUDGE_KEYS},
        "judge_reaction_time_s": judge.sim.reaction_time_s,
        "judge_reaction_jitter_s": judge.sim.cell.timing.reaction_jitter_s,
        "judge_commands": judge.sim.cell.judge.commands,
        **shield,
        "plot": args.plot,
        "record": args.record,
        "video": args.video,
    }


def render(data: dict[str, Any]) -> str:
    """The plain-text output."""

    def metres(value: float | None) -> str:
        return "inf (nobody came near)" if value is None else f"{value:.3f} m"

    lines = [
        f"{data['speed']} speed, operator {data['operator']}, {data['sensor']} sensor, "
        f"seed {data['seed']}",
        f"task time                 {data['task_time_s']:.2f} s for {data['cycles']} cycles"
        + ("" if data["finished"] else " (NOT finished: time limit)"),
        f"min true separation       {metres(data['min_separation_m'])} (surface distance)",
        f"max EE speed              {data['max_ee_speed_mps']:.3f} m/s",
        f"time inside S_p = {data['protective_separation_m']:.2f} m  "
        f"{data['time_inside_protective_separation_s']:.2f} s",
        f"judge: violation          {data['violation_time_s']:.2f} s in {data['violations']} "
        f"events; {data['unsafe_contacts']} unsafe of {data['contacts']} contacts "
        f"(reaction {data['judge_reaction_time_s']:.3f} s + jitter "
        f"{data['judge_reaction_jitter_s']:.3f} s, {data['judge_commands']} commands)",
    ]
    if "shield" in data:
        lines.append(
            f"{'shield ' + data['shield'] + ':':<25} "
            f"{data['shield_interventions']} of {data['shield_decisions']} frames slowed"
        )
    lines += [f"wrote {data[k]}" for k in ("plot", "record", "video") if data[k]]
    return "\n".join(lines) + "\n"
