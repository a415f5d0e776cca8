"""The frame judge: every ground-truth sample of a simulated frame, judged and scored.

One :class:`FrameJudge` serves the env, ``hri-env simulate`` and the benchmark (through
the env), and the hardware runner's judged logs: it maps each sample (which carries its
own joint state) onto the judge's input, with the stop bound of that state for every
link, and adds the verdicts to the episode's metrics.

A stop triggered by a hazard at a sample takes effect a follow time later (reaction,
planning, the cell's reaction jitter and a control period). Until then the robot follows
whatever it is commanded, and in closed loop the policy keeps commanding, on frames older
than the hazard. So a sample's bound covers the commands in force or pending at any
state of that window (the cell's ``[judge] commands = "issued"``, the default), or any
command at all (``"any"``: full speed, which judges the cell independently of the
policy). A sample is judged when it arrives with the commands known so far; a later
frame's command that raises its bound revises the verdict, and the cost of the revision
lands on that frame (the step whose command caused it). The episode's metrics take each
sample once, with its final verdict, when its window has closed: :meth:`FrameJudge.finish`
closes the last ones at the episode's end.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np

from hri_env.arrays import stack_rows
from hri_env.geometry import CapsuleSet
from hri_env.human.coverage import untracked_regions
from hri_env.keypoints import HUMAN_KEYPOINTS
from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.stop_bound import StopBound
from hri_env.safety.judge import CLAMP, ContactInput, JudgeInput, SafetyJudge, Verdict
from hri_env.safety.metrics import EpisodeMetrics
from hri_env.sim.cell_sim import CellSimulation, FrameResult
from hri_env.sim.ground_truth import GroundTruthSample, human_normal_speeds
from hri_env.type_aliases import BoolArray, FloatArray

PART_SPEED_WINDOW_S = 0.25
"""The window over which a part's measured speed is taken (its displacement over at least
this long). The approach that matters lasts the stop time (0.5-1.1 s); a swinging foot
peaks at 2-6 m/s for about 0.1 s while the person walks at 1-1.6 m/s, and a reaching
hand (0.3-0.5 s) still shows its speed over a quarter second."""


Moment = tuple[GroundTruthSample, float, "tuple[float, CapsuleSet] | None"]
"""A sample to judge, its time span and the ``(t_s, body)`` its part speeds are measured
from (None: the sample before)."""


@dataclass(frozen=True, slots=True)
class FrameJudgement:
    """The judge's findings over one frame.

    Attributes:
        verdicts: One verdict per ground-truth sample, in time order, with the commands
            known at the frame's end.
        cost_violation: Violation time charged to the frame: its violated samples' and
            that of earlier samples its commands revised to violated.
        cost_contact: Cost of the contact episodes that became unsafe in the frame.
        violation: Whether any sample of the frame was violated, or revised to violated.
        unsafe_contacts: Unsafe contacts seen in the frame.
        revised: Earlier samples the frame's commands revised to violated.
    """

    verdicts: tuple[Verdict, ...]
    cost_violation: float
    cost_contact: float
    violation: bool
    unsafe_contacts: int
    revised: int = 0

    @property
    def cost(self) -> float:
        """``info["cost"]``: violation plus contact cost."""
        return self.cost_violation + self.cost_contact

    def binding(self) -> BindingPair | None:
        """The link x part pair closest to (or furthest past) its protective separation.

        Over the frame's violated samples where there are any (the pair of the one with
        the smallest margin), else at its last sample; None when no part is present.
        """
        candidates = [v for v in self.verdicts if v.violation] or list(self.verdicts[-1:])
        best: BindingPair | None = None
        for verdict in candidates:
            pair = verdict.binding_pair()
            if pair is None:
                continue
            found = BindingPair(
                *pair,
                distance_m=float(verdict.pair_distance_m[pair]),
                required_m=float(verdict.required_separation_m[pair]),
            )
            if best is None or found.margin_m < best.margin_m:
                best = found
        return best

    def contact_kinds(self) -> dict[str, int]:
        """Contact samples of the frame by kind: ``head``, ``clamp``, ``robot_caused``.

        The kinds overlap (a head contact while the robot moves is also robot-caused);
        ``robot_caused`` counts unsafe contacts only.
        """
        contacts = [c for v in self.verdicts for c in v.contacts]
        return {
            "head": sum(c.head for c in contacts),
            "clamp": sum(c.kind == CLAMP for c in contacts),
            "robot_caused": sum(c.robot_caused for c in contacts),
        }


@dataclass(frozen=True, slots=True)
class BindingPair:
    """The link x part pair that binds in a frame, as the judge saw it.

    Attributes:
        link: Robot collision capsule index (``RobotModel.link_names`` order).
        part: Body part index (the judge's part order).
        distance_m: The pair's true separation d_lp.
        required_m: The protective separation S_lp the judge required of it.
    """

    link: int
    part: int
    distance_m: float
    required_m: float

    @property
    def margin_m(self) -> float:
        """d_lp - S_lp (< 0: SSM fails for the pair)."""
        return self.distance_m - self.required_m


def binding_info(
    judgement: FrameJudgement | None, link_names: Sequence[str], part_names: Sequence[str]
) -> dict[str, Any]:
    """The step's ``info`` keys of the binding pair and of the contact kinds.

    Args:
        judgement: The step's judgement (None at reset: no pair, no contacts).
        link_names: The robot model's name of each collision capsule.
        part_names: The judge's body part names.
    """
    binding = judgement.binding() if judgement else None
    kinds = judgement.contact_kinds() if judgement else {}
    return {
        "binding_pair": (link_names[binding.link], part_names[binding.part]) if binding else None,
        "binding_separation_m": binding.distance_m if binding else math.nan,
        "binding_required_separation_m": binding.required_m if binding else math.nan,
        "head_contacts": kinds.get("head", 0),
        "clamp_contacts": kinds.get("clamp", 0),
        "robot_caused_unsafe_contacts": kinds.get("robot_caused", 0),
    }


class FrameJudge:
    """Judges a :class:`CellSimulation`'s frames from ground truth and keeps the metrics.

    Args:
        sim: The simulation whose frames are judged (its model, stop bound, body parts,
            sensor reaction time and planning time). The regions its body model builds
            from none of the observed keypoints (``HUMAN_KEYPOINTS``) are the metrics'
            untracked regions.

    Example:
        >>> from hri_env.cell import load_cell
        >>> from hri_env.robot.command import Regime
        >>> from hri_env.sim.cell_sim import SimulationConfig
        >>> sim = CellSimulation(load_cell(), SimulationConfig(cycles=1, sensor="perfect"))
        >>> judge = FrameJudge(sim)
        >>> judge.reset(sim.reset(np.random.default_rng(0)))
        >>> judgement = judge.judge(sim.step(Regime.FULL), "full")
        >>> judgement.violation, round(judge.follow_time_s, 4)  # frame, t_calc, 10 ms jitter
        (False, 0.0633)
    """

    def __init__(self, sim: CellSimulation) -> None:
        self.sim = sim
        names, regions = sim.body.names, sim.body.regions
        self.safety_judge = SafetyJudge(sim.cell, names, regions)
        self.metrics = EpisodeMetrics(names, regions, untracked_regions(sim.body, HUMAN_KEYPOINTS))
        """The episode's metrics: samples whose window closed (all after :meth:`finish`)."""
        self.follow_time_s = sim.follow_time_s
        """Hazard to the start of the stop: latency + one frame + t_calc + the jitter."""
        self.any_command = sim.cell.judge.commands == "any"
        """Whether a sample's bound assumes any command until its stop (else the issued)."""
        self._bound: StopBound = sim.stop_bound
        self._model: RobotModel = sim.model
        self._window_s = self.follow_time_s + self._bound.control_period_s
        self._last_t_s = 0.0
        self._cycles = 0
        self._history: deque[tuple[float, CapsuleSet]] = deque()
        self._open: deque[_OpenSample] = deque()
        self._last_commands: tuple[SpeedCommand, ...] = ()

    def reset(self, frame: FrameResult) -> None:
        """Start an episode at the simulation's first frame (not judged: it spans no time)."""
        self.safety_judge.reset()
        self.metrics.reset()
        self._last_t_s = frame.t_s
        self._cycles = frame.cycles_completed
        self._history = deque((s.t_s, s.human) for s in frame.ground_truth)
        self._open = deque()
        self._last_commands = ()

    def judge(self, frame: FrameResult, regime: str) -> FrameJudgement:
        """Judge every ground-truth sample of ``frame``; revise the open ones it affects.

        Args:
            frame: The frame, after the previous one judged.
            regime: The regime the frame counts as (``stop``, ``reduced`` or ``full``).
        """
        return judge_frames([self], [frame], [regime])[0]

    def _moments(self, frame: FrameResult) -> list[Moment]:
        """Each sample of ``frame`` with its time span and part-speed reference, in order.

        The part speeds' history and the last sample's time advance here (they depend on
        the samples alone, not on any verdict).
        """
        moments = []
        for sample in frame.ground_truth:
            moments.append((sample, sample.t_s - self._last_t_s, self._reference()))
            self._last_t_s = sample.t_s
            self._remember(sample)
        return moments

    def _conclude(
        self,
        frame: FrameResult,
        regime: str,
        inputs: list[tuple[GroundTruthSample, JudgeInput, float]],
        verdicts: list[Verdict],
    ) -> FrameJudgement:
        """The frame's judgement from its samples' inputs and SSM and PFL verdicts.

        Sample by sample in time order: the windows that closed go to the metrics, a new
        command revises the open samples, then the sample's contacts complete its verdict.
        """
        entries: list[_OpenSample] = []
        cost_violation = cost_contact = 0.0
        unsafe = revised = 0
        for (sample, judge_input, cap_sq), separation in zip(inputs, verdicts, strict=True):
            state = _state_of(sample)
            self._close_before(sample.t_s - self._window_s)
            commands = (state.command, *state.pending)
            if commands != self._last_commands:  # a new command enters the open windows
                self._last_commands = commands
                for entry in self._open:
                    revision = self._revise(entry, commands)
                    if revision:
                        revised += 1
                        cost_violation += revision
            verdict = self.safety_judge.with_contacts(separation, judge_input)
            entry = _OpenSample(sample, judge_input, verdict, regime, cap_sq)
            self._open.append(entry)
            entries.append(entry)
            cost_violation += verdict.violation_cost
            cost_contact += verdict.contact_cost
            unsafe += len(verdict.unsafe_contacts)
        if frame.cycles_completed > self._cycles:
            self.metrics.complete_cycle(frame.cycles_completed - self._cycles)
            self._cycles = frame.cycles_completed
        final = tuple(entry.verdict for entry in entries)  # as revised by the later states
        return FrameJudgement(
            verdicts=final,
            cost_violation=cost_violation,
            cost_contact=cost_contact,
            violation=revised > 0 or any(v.violation for v in final),
            unsafe_contacts=unsafe,
            revised=revised,
        )

    def finish(self) -> EpisodeMetrics:
        """Close every open sample (the episode ended): the metrics are then complete."""
        self._close_before(math.inf)
        return self.metrics

    def _close_before(self, t_s: float) -> None:
        """Record the open samples older than ``t_s`` (their window has passed)."""
        while self._open and self._open[0].sample.t_s < t_s:
            entry = self._open.popleft()
            self.metrics.record(entry.verdict, entry.regime)

    def _commands(self, commands: tuple[SpeedCommand, ...]) -> tuple[SpeedCommand, ...]:
        """The commands a bound allows: ``commands``, and full speed in the ``any`` mode."""
        return (Regime.FULL, *commands) if self.any_command else commands

    def _cap_sq(self, state: JointState, commands: tuple[SpeedCommand, ...]) -> float:
        """The follow phase's speed cap at ``state`` under ``commands`` (and any, in that mode)."""
        return self._bound.speed_cap_sq(state, self._commands(commands), self.follow_time_s)

    def _revise(self, entry: _OpenSample, commands: tuple[SpeedCommand, ...]) -> float:
        """Raise an open sample's bound to ``commands`` too; the violation time it adds."""
        state = _state_of(entry.sample)
        cap_sq = max(entry.cap_sq, self._cap_sq(state, commands))
        if cap_sq <= entry.cap_sq:
            return 0.0
        entry.cap_sq = cap_sq
        travel = self._bound.travel_under_cap(state, cap_sq, self.follow_time_s)
        entry.judge_input = replace(
            entry.judge_input, robot_travel_m=travel.link_travel_m, stop_time_s=travel.time_s
        )
        was = entry.verdict.violation
        entry.verdict = self.safety_judge.reassess(entry.judge_input, entry.verdict)
        return entry.verdict.violation_cost if entry.verdict.violation and not was else 0.0

    def _reference(self) -> tuple[float, CapsuleSet] | None:
        """The oldest body kept: at least :data:`PART_SPEED_WINDOW_S` back once there is one."""
        return self._history[0] if self._history else None

    def _remember(self, sample: GroundTruthSample) -> None:
        history = self._history
        history.append((sample.t_s, sample.human))
        while len(history) > 1 and history[1][0] <= sample.t_s - PART_SPEED_WINDOW_S:
            history.popleft()

    def judge_input(
        self,
        sample: GroundTruthSample,
        dt_s: float,
        reference: tuple[float, CapsuleSet] | None = None,
    ) -> JudgeInput:
        """The judge's view of one sample: pair distances, the stop bound, measured speeds.

        Args:
            sample: The ground-truth sample (carrying its joint state).
            dt_s: The time span it stands for.
            reference: ``(t_s, body)`` the part speeds are measured from; None uses the
                sample before (``sample.previous_human``).

        Raises:
            ValueError: If the sample carries no joint state.
        """
        return self._input_and_cap(sample, dt_s, reference)[0]

    def _input_and_cap(
        self,
        sample: GroundTruthSample,
        dt_s: float,
        reference: tuple[float, CapsuleSet] | None,
    ) -> tuple[JudgeInput, float]:
        """:meth:`judge_input` and the speed cap of its bound (the sample's own commands)."""
        return self._inputs_and_caps([(sample, dt_s, reference)])[0]

    def _inputs_and_caps(self, moments: Sequence[Moment]) -> list[tuple[JudgeInput, float]]:
        """:meth:`_input_and_cap` of each moment, the stop bounds and part speeds at once.

        The moments may be other judges' (a vector env's cells) that share this one's
        stop bound, follow time and robot model.
        """
        states = [_state_of(sample) for sample, _, _ in moments]
        bounds = self._bound.travel_and_cap_many(
            states,
            [self._commands((state.command, *state.pending)) for state in states],
            self.follow_time_s,
        )
        present = [sample.min_distance_m != math.inf for sample, _, _ in moments]
        seen = [moment for moment, here in zip(moments, present, strict=True) if here]
        measured = iter(part_speeds_many([(sample, reference) for sample, _, reference in seen]))
        point_bounds = iter(part_speeds_many([(sample, None) for sample, _, _ in seen]))
        out = []
        for (sample, dt_s, _), state, (travel, cap_sq), here in zip(
            moments, states, bounds, present, strict=True
        ):
            moving = state.sdot_radps > 0.0
            judge_input = JudgeInput(
                t_s=sample.t_s,
                dt_s=dt_s,
                distance_m=sample.pairs.distance_m,
                robot_travel_m=travel.link_travel_m,
                stop_time_s=travel.time_s,
                robot_max_point_speed_mps=_max_point_speed(sample, state) if moving else 0.0,
                human_speed_mps=next(measured) if here else None,
                part_point_speed_bound_mps=next(point_bounds) if here else None,
                pair_speeds=SamplePairSpeeds(self._model, sample, state)
                if moving and here
                else None,
                contacts=tuple(
                    ContactInput(
                        part=c.part,
                        robot_normal_speed_mps=c.robot_normal_speed_mps,
                        human_speed_mps=c.human_speed_mps,
                        region=c.region,
                        pinned_against=c.pinned_against,
                        closing_speed_mps=c.closing_speed_mps,
                    )
                    for c in sample.contacts
                ),
            )
            out.append((judge_input, cap_sq))
        return out


def judge_frames(
    judges: Sequence[FrameJudge], frames: Sequence[FrameResult], regimes: Sequence[str]
) -> list[FrameJudgement]:
    """Each judge's judgement of its frame, the SSM and PFL of every sample in one batch.

    ``judges[i].judge(frames[i], regimes[i])`` for every i (which is this call with one
    judge), to the last digit: the judges (a vector env's cells) must judge the same cell
    with the same body parts, sensor and robot, since the batch goes through the first
    one's stop bound, follow time and :class:`~hri_env.safety.judge.SafetyJudge`; each
    keeps its own history, windows, contact episodes and metrics.
    """
    if not judges:
        return []
    moments = [judge._moments(frame) for judge, frame in zip(judges, frames, strict=True)]
    first = judges[0]
    flat = [moment for cell in moments for moment in cell]
    inputs = first._inputs_and_caps(flat)
    verdicts = first.safety_judge.separation_verdicts([judge_input for judge_input, _ in inputs])
    judgements, start = [], 0
    for judge, frame, regime, cell in zip(judges, frames, regimes, moments, strict=True):
        end = start + len(cell)
        cell_inputs = [
            (sample, judge_input, cap_sq)
            for (sample, _, _), (judge_input, cap_sq) in zip(cell, inputs[start:end], strict=True)
        ]
        judgements.append(judge._conclude(frame, regime, cell_inputs, verdicts[start:end]))
        start = end
    return judgements


@dataclass(slots=True, eq=False)
class _OpenSample:
    """A judged sample whose stop window is open: later commands may revise its verdict.

    Attributes:
        sample: The ground-truth sample.
        judge_input: The judge's input, with the bound of the commands known so far.
        verdict: The verdict on it.
        regime: The regime its frame counts as.
        cap_sq: The follow phase's squared speed cap the bound was taken at.
    """

    sample: GroundTruthSample
    judge_input: JudgeInput
    verdict: Verdict
    regime: str
    cap_sq: float


def _state_of(sample: GroundTruthSample) -> JointState:
    if sample.state is None:
        raise ValueError("FrameJudge needs ground-truth samples that carry their joint state")
    return sample.state


def _max_point_speed(sample: GroundTruthSample, state: JointState) -> float:
    """The fastest of the robot's points closest to the parts and its end effector."""
    velocity = sample.part_robot_velocity_mps
    fastest_sq = float(np.fmax.reduce((velocity * velocity).sum(axis=1)))  # skips NaN
    return max(math.sqrt(fastest_sq) if fastest_sq == fastest_sq else 0.0, state.ee_speed_mps)


def part_speeds_mps(
    sample: GroundTruthSample, reference: tuple[float, CapsuleSet] | None = None
) -> FloatArray:
    """(P,) measured speed of each part: its faster end's displacement since ``reference``.

    Args:
        sample: The ground-truth sample.
        reference: ``(t_s, body)`` to measure from; None: the sample before.

    Returns:
        NaN without a reference, and where the part is absent now or was then.
    """
    return part_speeds_many([(sample, reference)])[0]


def part_speeds_many(
    measured: Sequence[tuple[GroundTruthSample, tuple[float, CapsuleSet] | None]],
) -> list[FloatArray]:
    """:func:`part_speeds_mps` of each ``(sample, reference)``, the displacements at once."""
    out: list[FloatArray | None] = [None] * len(measured)
    rows: list[tuple[int, CapsuleSet, CapsuleSet, float]] = []
    for k, (sample, reference) in enumerate(measured):
        if reference is None:
            reference = sample.previous_human
        dt_s = math.nan if reference is None else sample.t_s - reference[0]
        if reference is None or dt_s <= 0.0:
            out[k] = np.full(len(sample.human.names), np.nan)
        else:
            rows.append((k, reference[1], sample.human, dt_s))
    if rows:
        shift = _end_shift_m(
            stack_rows([before.start_m for _, before, _, _ in rows]),
            stack_rows([before.end_m for _, before, _, _ in rows]),
            stack_rows([after.start_m for _, _, after, _ in rows]),
            stack_rows([after.end_m for _, _, after, _ in rows]),
        )
        speeds = shift / np.array([dt_s for _, _, _, dt_s in rows])[:, None]
        for row, (k, _, _, _) in enumerate(rows):
            out[k] = speeds[row]
    return cast("list[FloatArray]", out)


def _end_shift_m(
    before_start: FloatArray, before_end: FloatArray, after_start: FloatArray, after_end: FloatArray
) -> FloatArray:
    """(..., P) the larger of each capsule's two end displacements, of (..., P, 3) ends."""
    start = after_start - before_start
    end = after_end - before_end
    return np.sqrt(np.maximum((start * start).sum(axis=-1), (end * end).sum(axis=-1)))


@dataclass(frozen=True, slots=True)
class SamplePairSpeeds:
    """The :class:`~hri_env.safety.judge.PairSpeeds` of a ground-truth sample.

    Robot speeds from the model's velocity fields at the pairs' closest robot points;
    part speeds by finite difference from the sample before (NaN on the first).
    """

    model: RobotModel
    sample: GroundTruthSample
    state: JointState

    def robot_toward(self, mask: BoolArray) -> FloatArray:
        """Speed of each masked pair's closest robot point along its normal."""
        pairs = self.sample.pairs
        rows, columns = np.nonzero(mask)
        velocity = self.model.capsule_point_velocities(
            self.state.q_rad, self.state.qdot_radps, rows, pairs.robot_point_m[rows, columns]
        )
        return (velocity * pairs.normal[rows, columns]).sum(axis=1)

    def human_toward(self, mask: BoolArray) -> FloatArray:
        """Speed of each masked pair's part point toward the robot, along the normal."""
        sample = self.sample
        rows, columns = np.nonzero(mask)
        if sample.previous_human is None:
            return np.full(len(rows), np.nan)
        before_t_s, before = sample.previous_human
        return human_normal_speeds(
            sample.t_s - before_t_s,
            sample.human,
            before,
            columns,
            sample.pairs.human_point_m[rows, columns],
            sample.pairs.normal[rows, columns],
        )
