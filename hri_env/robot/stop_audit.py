"""Audit of the stop bound: real category-2 stops in a closed loop against the judge's bound.

A seeded random command schedule (full, reduced, stop and overrides, changed at random
perception frames) drives the executor over task cycles, so the robot is caught
accelerating, decelerating, with commands pending (a command waits the planning time
t_calc) and at the end of a grasp dwell. From trigger states spread over every stretch
kind and phase of that run, real stops are rolled out the way the closed loop does
them: the policy keeps commanding (on frames older than the hazard) until the stop is
given, the reaction time plus the cell's reaction jitter after the trigger, and the
robot then brakes to rest. Two roll-outs per trigger: the schedule's own commands
(``"schedule"``), and full speed given at the trigger (``"full"``, the worst a policy
can do).

Three bounds (:data:`MODES`) are held against them, each with the follow time the judge
uses (:class:`~hri_env.robot.stop_bound.StopBound` adds one control period):

- ``"issued"``: the command in force, the pending ones and those the schedule issues
  until the stop is given; reaction + planning + jitter. Against the schedule roll-out.
- ``"any"``: full speed besides the command in force and the pending ones; reaction +
  planning + jitter. Against both roll-outs.
- ``"held"``: the judge's former assumption, the command in force and the pending ones
  only, without jitter; against both roll-outs. A reference that shows what it misses
  (issue 25, finding 1); it does not set the audit's verdict.

The real path of every collision capsule is measured on points of its surface (its axis
ends, points at its radius around the axis at both ends and its two tips), fixed in the
link's frame, so a link's spin about its own axis counts (:class:`SurfacePaths`).
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState, SpeedExecutor
from hri_env.robot.path import JointPath
from hri_env.robot.stop_bound import StopBound
from hri_env.robot.task import PickPlaceTask
from hri_env.type_aliases import FloatArray

SEGMENT_KINDS: tuple[str, ...] = ("straight", "blend", "grasp")
"""Stretches: straight pieces, blends, and the approach/retreat at the grasps."""

PHASES: tuple[str, ...] = (
    "accelerating",
    "decelerating",
    "steady",
    "pending",
    "dwell_exit",
    "rest",
)
"""What the robot does at a trigger (the first that applies, from ``dwell_exit`` on):
``dwell_exit``: resting at a grasp, the dwell ending before the stop would begin;
``pending``: a command waits for the planning time; ``accelerating``, ``decelerating``,
``steady``: the path speed over the period that ended at the trigger; ``rest``: at rest
otherwise (under a stop, or early in a dwell)."""

MODES: tuple[str, ...] = ("issued", "any", "held")
"""The bounds audited, in report order."""

JUDGE_MODES: tuple[str, ...] = ("issued", "any")
"""The judge's own modes (``[judge] commands``): a negative margin in one fails the audit."""

ROLLOUTS: tuple[str, ...] = ("schedule", "full")
"""Real stops per trigger: the schedule's commands until the stop, or full speed from the
trigger on."""

MODE_ROLLOUTS: dict[str, tuple[str, ...]] = {
    "issued": ("schedule",),
    "any": ROLLOUTS,
    "held": ROLLOUTS,
}
"""The roll-outs each mode's bound must cover."""

MODE_DESCRIPTIONS: dict[str, str] = {
    "issued": "command in force, pending and issued until the stop; reaction + planning + jitter",
    "any": "full speed possible until the stop; reaction + planning + jitter",
    "held": "former judge: command in force and pending only, no jitter (reference)",
}

SCHEDULE_CYCLES = 4
"""Task cycles the random schedule runs over (triggers come from them)."""

SURFACE_DIRECTIONS = 8
"""Points at a capsule's radius around its axis, at each axis end."""

SURFACE_GRID_STEP_RAD = 0.001
"""Spacing along the path of the tabulated surface-point positions."""

PATH_NOISE_M = 1e-9
"""A surface point's path below this is rounding, not motion."""

_CHANGE_PROBABILITY = 0.12
"""Chance per frame that the schedule changes its command (a hold of ~0.28 s on average)."""

_MAX_STEPS = 1_000_000
_TIME_TOL_S = 1e-9


# ------------------------------------------------------------------ the schedule


@dataclass(frozen=True)
class CommandSchedule:
    """Commands a policy gives at perception frames, keyed by the control step they fall on.

    The command of frame k is given at the first control instant of the frame's end
    (``k / frame_rate_hz``, as the simulation steps the executor), before that step.

    Attributes:
        control_period_s: The executor's period.
        commands: Control step index -> the command given there.
    """

    control_period_s: float
    commands: dict[int, SpeedCommand]

    @classmethod
    def random(
        cls,
        seed: int,
        *,
        duration_s: float,
        frame_rate_hz: float,
        control_period_s: float,
        change_probability: float = _CHANGE_PROBABILITY,
    ) -> CommandSchedule:
        """A seeded schedule: at each frame the command changes with ``change_probability``.

        A new command is full (30 %), reduced (20 %), stop (20 %) or an override drawn
        uniformly in [0.1, 1] (30 %); the first frame always gives one.
        """
        rng = random.Random(seed)
        commands: dict[int, SpeedCommand] = {}
        frames = math.ceil(duration_s * frame_rate_hz) + 1
        for frame in range(frames):
            if frame and rng.random() >= change_probability:
                continue
            draw = rng.random()
            command: SpeedCommand
            if draw < 0.3:
                command = Regime.FULL
            elif draw < 0.5:
                command = Regime.REDUCED
            elif draw < 0.7:
                command = Regime.STOP
            else:
                command = round(rng.uniform(0.1, 1.0), 3)
            t = frame / frame_rate_hz
            step = max(math.ceil((t - 0.5 * control_period_s) / control_period_s - 1e-9), 0)
            commands[step] = command
        return cls(control_period_s=control_period_s, commands=commands)

    def issued(self, first_step: int, stop_step: int) -> tuple[SpeedCommand, ...]:
        """The commands given at steps ``first_step <= i < stop_step``, in order."""
        return tuple(self.commands[i] for i in range(first_step, stop_step) if i in self.commands)


# ------------------------------------------------------------ capsule surfaces


class SurfacePaths:
    """Paths of points on the collision capsules' surfaces along the task's joint path.

    Per capsule: its two axis ends, :data:`SURFACE_DIRECTIONS` points at its radius
    around the axis at each end, and the two tips of its end caps (a lone sphere: its
    centre and six points at its radius), all fixed in the link's frame. The robot
    stays on its path (q = q(s), s never decreases), so a point's path from ``s0`` to
    ``s1`` is its arc along the path: chords on a fine grid of s, exact at both ends.

    Args:
        path: The task's joint path (closed: a stop may run into the next pass).
        model: The robot model.
        directions: Points around the axis at each end.
        grid_step_rad: Spacing of the tabulated positions.
    """

    def __init__(
        self,
        path: JointPath,
        model: RobotModel,
        *,
        directions: int = SURFACE_DIRECTIONS,
        grid_step_rad: float = SURFACE_GRID_STEP_RAD,
    ) -> None:
        if directions < 1:
            raise ValueError(f"directions must be >= 1, got {directions}")
        self.path = path
        self.model = model
        self.length_rad = path.length
        home = np.zeros(model.nq)
        capsules = model.collision_capsules(home)
        moving = model.capsule_joint_count > 0
        self.capsule_count = len(capsules)
        self.moving: np.ndarray = moving
        """(L,) whether each capsule moves at all (the fixed base does not)."""
        self._links = sorted({model.link_names[i] for i in np.flatnonzero(moving)})
        local: list[FloatArray] = []
        owner: list[int] = []
        link_of: list[int] = []
        for i in np.flatnonzero(moving).tolist():
            name = model.link_names[i]
            origin, rotation = model.frame_placement(home, name)
            start = rotation.T @ (capsules.start_m[i] - origin)
            end = rotation.T @ (capsules.end_m[i] - origin)
            points = _surface_points(start, end, float(capsules.radius_m[i]), directions)
            local.append(points)
            owner += [i] * len(points)
            link_of += [self._links.index(name)] * len(points)
        self._local = np.concatenate(local)  # (P, 3) in the owning link's frame
        self._owner = np.array(owner)
        self._link_of = np.array(link_of)
        self.point_count = len(self._owner)
        count = max(2, math.ceil(path.length / grid_step_rad) + 1)
        self._grid = np.linspace(0.0, path.length, count)
        self._grid_list: list[float] = self._grid.tolist()
        self._cells = count - 1
        positions = np.stack([self.positions(q) for q in path.positions(self._grid)], axis=1)
        self._grid_positions = positions  # (P, N + 1, 3)
        chords = np.linalg.norm(np.diff(positions, axis=1), axis=2)
        self._cumulative = np.concatenate(
            (np.zeros((self.point_count, 1)), np.cumsum(chords, axis=1)), axis=1
        )  # (P, N + 1)

    def positions(self, q: FloatArray) -> FloatArray:
        """(P, 3) the surface points in the base frame at ``q``."""
        frames = [self.model.frame_placement(q, name) for name in self._links]
        origin = np.array([f[0] for f in frames])[self._link_of]
        rotation = np.array([f[1] for f in frames])[self._link_of]
        return origin + np.einsum("pij,pj->pi", rotation, self._local)

    def _at(self, s: float) -> FloatArray:
        """(P, 3) the points at unrolled path parameter ``s`` (any pass)."""
        lap = math.floor(s / self.length_rad)
        local = min(max(s - lap * self.length_rad, 0.0), self.length_rad)
        return self.positions(self.path.positions(local))

    def _grid_index(self, s: float, *, after: bool) -> int:
        """Unrolled grid index at or after (before) ``s``."""
        lap = math.floor(s / self.length_rad)
        local = min(max(s - lap * self.length_rad, 0.0), self.length_rad)
        if after:
            i = int(np.searchsorted(self._grid, local, side="left"))
        else:
            i = int(np.searchsorted(self._grid, local, side="right")) - 1
        return lap * self._cells + i

    def _grid_point(self, k: int) -> tuple[FloatArray, FloatArray]:
        """(P, 3) positions and (P,) cumulative arc at unrolled grid index ``k``."""
        lap, i = divmod(k, self._cells)
        return self._grid_positions[:, i], self._cumulative[:, i] + lap * self._cumulative[:, -1]

    def point_paths(self, s_from: float, s_to: float) -> FloatArray:
        """(P,) each point's path while the path parameter runs from ``s_from`` to ``s_to``.

        Both are unrolled (``s + pass * length``), ``s_from <= s_to``.
        """
        if s_to < s_from:
            raise ValueError(f"s_to {s_to!r} is before s_from {s_from!r}")
        first = self._at(s_from)
        if s_to == s_from:
            return np.zeros(self.point_count)
        last = self._at(s_to)
        a = self._grid_index(s_from, after=True)
        b = self._grid_index(s_to, after=False)
        if a > b:
            return np.linalg.norm(last - first, axis=1)
        pa, ca = self._grid_point(a)
        pb, cb = self._grid_point(b)
        return np.linalg.norm(pa - first, axis=1) + (cb - ca) + np.linalg.norm(last - pb, axis=1)

    def capsule_paths(self, s_from: float, s_to: float) -> FloatArray:
        """(L,) per capsule the longest path of its surface points (0 for a fixed one).

        Paths below :data:`PATH_NOISE_M` are rounding (a joint that holds still is
        interpolated at slightly different values) and count 0.
        """
        result = np.zeros(self.capsule_count)
        np.maximum.at(result, self._owner, self.point_paths(s_from, s_to))
        result[result < PATH_NOISE_M] = 0.0
        return result


def _surface_points(
    start: FloatArray, end: FloatArray, radius: float, directions: int
) -> FloatArray:
    """Points of a capsule's surface (and its axis ends) in the frame the ends are given in."""
    axis = end - start
    norm = float(np.linalg.norm(axis))
    points = [start, end]
    if norm < 1e-12:
        for unit in np.vstack((np.eye(3), -np.eye(3))):
            points.append(start + radius * unit)
        return np.array(points)
    u = axis / norm
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    for centre in (start, end):
        for k in range(directions):
            angle = 2.0 * math.pi * k / directions
            points.append(centre + radius * (math.cos(angle) * e1 + math.sin(angle) * e2))
    points += [start - radius * u, end + radius * u]
    return np.array(points)


# ------------------------------------------------------------------ roll-outs


@dataclass(frozen=True, slots=True)
class RealStop:
    """A rolled-out stop.

    Attributes:
        time_s: Trigger to rest.
        end_s_rad: Where it came to rest (unrolled from the trigger's pass).
        travel_m: (L,) the longest path of each capsule's surface points.
    """

    time_s: float
    end_s_rad: float
    travel_m: FloatArray


def roll_out_stop(
    trigger: SpeedExecutor,
    stop_after_s: float,
    *,
    schedule: CommandSchedule | None = None,
    first: SpeedCommand | None = None,
) -> tuple[float, float]:
    """Run on from a trigger until the stop is given ``stop_after_s`` later, then to rest.

    Args:
        trigger: The executor at the trigger (cloned, left as it is).
        stop_after_s: Trigger to the stop command (given at the first control instant
            at or after it; it takes effect after the planning time).
        schedule: The commands to keep giving until then (None: none).
        first: A command given at the trigger instead of the schedule's (e.g. full
            speed); the schedule is then not followed.

    Returns:
        ``(time to rest, unrolled path parameter at rest)``.
    """
    executor = trigger.clone()
    state = executor.state
    t0, pass0 = state.t_s, state.pass_index
    dt = executor.control_period_s
    step = round(t0 / dt)
    length = executor.path.length
    if first is not None:
        executor.set_command(first)
        schedule = None
    stopping = False
    for _ in range(_MAX_STEPS):
        if not stopping and executor.state.t_s >= t0 + stop_after_s - _TIME_TOL_S:
            executor.set_command(Regime.STOP)
            stopping = True
        elif not stopping and schedule is not None and step in schedule.commands:
            executor.set_command(schedule.commands[step])
        state = executor.step()
        step += 1
        if stopping and executor.command is Regime.STOP and state.sdot_radps == 0.0:
            stopped = executor.stopped_since_s
            end_t = state.t_s if stopped is None else stopped
            end_s = state.s_rad + (state.pass_index - pass0) * length
            return max(end_t - t0, 0.0), end_s
    raise RuntimeError("the stop did not complete")


def stop_step(t0_s: float, stop_after_s: float, control_period_s: float) -> int:
    """The control step at which a stop ``stop_after_s`` after a trigger at ``t0_s`` is given."""
    return math.ceil((t0_s + stop_after_s - _TIME_TOL_S) / control_period_s)


# ------------------------------------------------------------------ triggers


@dataclass(frozen=True, slots=True)
class Trigger:
    """A trigger state of the schedule's run and what it is.

    Attributes:
        executor: The executor at the trigger (clone it before stepping).
        step: Its control step index.
        kind: One of :data:`SEGMENT_KINDS`.
        phase: One of :data:`PHASES`.
    """

    executor: SpeedExecutor
    step: int
    kind: str
    phase: str


def segment_kind(task: PickPlaceTask, state: JointState) -> str:
    """The kind of stretch the state is on (grasp approach/retreat first, then blend/straight)."""
    if "grasp" in task.segment_at(state.s_rad):
        return "grasp"
    piece = task.path.piece_index(state.s_rad)
    return "blend" if task.path.piece_curvatures[piece] > 0.0 else "straight"


def schedule_triggers(
    task: PickPlaceTask,
    schedule: CommandSchedule,
    *,
    planning_time_s: float,
    window_s: float,
    cycles: int,
) -> list[Trigger]:
    """Every state of the schedule's run over ``cycles`` passes, labelled.

    Args:
        task: The task; its cycles must exceed ``cycles`` (a stop may run into the next).
        schedule: The commands.
        planning_time_s: The executor's t_calc.
        window_s: Trigger to the start of the stop (a dwell ending within it is an exit).
        cycles: Passes to collect triggers from.
    """
    if task.cycles <= cycles:
        raise ValueError(f"the task needs more than {cycles} cycles, has {task.cycles}")
    executor = task.make_executor(
        control_period_s=schedule.control_period_s, planning_time_s=planning_time_s
    )
    executor.reset(command=Regime.STOP)
    states: list[tuple[SpeedExecutor, bool, float]] = []
    previous = 0.0
    for step in range(_MAX_STEPS):
        if step in schedule.commands:
            executor.set_command(schedule.commands[step])
        state = executor.step()
        if state.pass_index >= cycles:
            break
        states.append((executor.clone(), executor.dwelling, previous))
        previous = state.sdot_radps
    else:
        raise RuntimeError("the schedule's run did not complete its cycles")
    dt = schedule.control_period_s
    window_steps = window_s / dt + 1.0
    triggers = []
    dwell_end = len(states)
    for index in range(len(states) - 1, -1, -1):
        clone, dwelling, before = states[index]
        if not dwelling:
            dwell_end = index
        state = clone.state
        v = state.sdot_radps
        if dwelling and dwell_end - index <= window_steps:
            phase = "dwell_exit"
        elif state.pending:
            phase = "pending"
        elif v == 0.0:
            phase = "rest"
        elif v > before * (1.0 + 1e-9):
            phase = "accelerating"
        elif v < before * (1.0 - 1e-9):
            phase = "decelerating"
        else:
            phase = "steady"
        triggers.append(Trigger(clone, index + 1, segment_kind(task, state), phase))
    triggers.reverse()
    return triggers


def pick_triggers(triggers: Sequence[Trigger], points: int) -> list[Trigger]:
    """Up to ``points`` triggers per (kind, phase), evenly spread over the run."""
    picked = []
    for kind in SEGMENT_KINDS:
        for phase in PHASES:
            pool = [t for t in triggers if t.kind == kind and t.phase == phase]
            if not pool:
                continue
            picks = np.unique(np.linspace(0, len(pool) - 1, points).round().astype(int))
            picked += [pool[i] for i in picks.tolist()]
    picked.sort(key=lambda t: t.step)
    return picked


# ------------------------------------------------------------------ the audit


@dataclass(frozen=True, slots=True)
class AuditPoint:
    """One trigger: the bounds of every mode and the real stops.

    Attributes:
        kind: One of :data:`SEGMENT_KINDS`.
        phase: One of :data:`PHASES`.
        segment: The task stretch, e.g. ``"above_b -> grasp_b"``.
        t_s: Trigger time in the schedule's run.
        s_rad: Path parameter at the trigger.
        speed_fraction: Path speed over the full profile at the trigger.
        command: The command in force.
        pending: The commands pending.
        issued: The commands the schedule gives until the stop.
        bounds: Mode -> ``(time_s, (L,) travel_m)``.
        real: Roll-out -> the real stop.
    """

    kind: str
    phase: str
    segment: str
    t_s: float
    s_rad: float
    speed_fraction: float
    command: SpeedCommand
    pending: tuple[SpeedCommand, ...]
    issued: tuple[SpeedCommand, ...]
    bounds: dict[str, tuple[float, FloatArray]] = field(repr=False)
    real: dict[str, RealStop] = field(repr=False)


def command_label(command: SpeedCommand) -> str:
    """``full``, ``reduced``, ``stop`` or the override, e.g. ``0.5``."""
    return command.name.lower() if isinstance(command, Regime) else f"{command:g}"


def audit_modes(
    task: PickPlaceTask,
    bound: StopBound,
    *,
    reaction_time_s: float,
    planning_time_s: float,
    jitter_s: float,
    points: int = 30,
    seed: int = 0,
    frame_rate_hz: float = 30.0,
    cycles: int = SCHEDULE_CYCLES,
    surfaces: SurfacePaths | None = None,
) -> list[AuditPoint]:
    """Roll out real stops from a random schedule's triggers and bound them in every mode.

    Args:
        task: The task (more than ``cycles`` cycles).
        bound: The stop bound of the task's timing (its control period is the executor's).
        reaction_time_s: Hazard to the stop command (the sensor's latency plus one frame).
        planning_time_s: The executor's t_calc.
        jitter_s: How much later the real stop is given (the cell's reaction jitter).
        points: Triggers per stretch kind and phase (:func:`pick_triggers`).
        seed: The schedule's seed.
        frame_rate_hz: The policy's command rate.
        cycles: Task cycles the schedule runs over.
        surfaces: The capsule surface paths (built here when omitted).

    Raises:
        ValueError: On points < 1, a negative time or a task with too few cycles.
    """
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"points must be an integer >= 1, got {points!r}")
    for name, value in (
        ("reaction_time_s", reaction_time_s),
        ("planning_time_s", planning_time_s),
        ("jitter_s", jitter_s),
    ):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    dt = bound.control_period_s
    surfaces = SurfacePaths(task.path, task.model) if surfaces is None else surfaces
    timing = task.timing
    # Ample for every cycle under the mix of commands (a fifth of them stops).
    duration_s = 10.0 * cycles * (timing.reduced.duration_s() + 3.0 * task.grasp_dwell_s + 1.0)
    schedule = CommandSchedule.random(
        seed, duration_s=duration_s, frame_rate_hz=frame_rate_hz, control_period_s=dt
    )
    stop_after_s = reaction_time_s + jitter_s
    judge_follow_s = reaction_time_s + planning_time_s + jitter_s
    held_follow_s = reaction_time_s + planning_time_s
    everything = schedule_triggers(
        task,
        schedule,
        planning_time_s=planning_time_s,
        window_s=judge_follow_s,
        cycles=cycles,
    )
    result = []
    for trigger in pick_triggers(everything, points):
        state = trigger.executor.state
        held = (state.command, *state.pending)
        issued = schedule.issued(trigger.step, stop_step(state.t_s, stop_after_s, dt))
        bounds = {}
        for mode, commands, follow in (
            ("issued", (*held, *issued), judge_follow_s),
            ("any", (Regime.FULL, *held), judge_follow_s),
            ("held", held, held_follow_s),
        ):
            travel = bound.travel(state, commands, follow)
            bounds[mode] = (travel.time_s, travel.link_travel_m)
        real = {}
        for name, first in (("schedule", None), ("full", Regime.FULL)):
            time_s, end_s = roll_out_stop(
                trigger.executor, stop_after_s, schedule=schedule, first=first
            )
            real[name] = RealStop(time_s, end_s, surfaces.capsule_paths(state.s_rad, end_s))
        result.append(
            AuditPoint(
                kind=trigger.kind,
                phase=trigger.phase,
                segment=task.segment_at(state.s_rad),
                t_s=state.t_s,
                s_rad=state.s_rad,
                speed_fraction=state.speed_fraction,
                command=state.command,
                pending=state.pending,
                issued=issued,
                bounds=bounds,
                real=real,
            )
        )
    return result


def _where(point: AuditPoint, rollout: str) -> dict[str, Any]:
    return {
        "kind": point.kind,
        "phase": point.phase,
        "segment": point.segment,
        "t_s": round(point.t_s, 6),
        "s_rad": round(point.s_rad, 6),
        "speed_fraction": round(point.speed_fraction, 4),
        "command": command_label(point.command),
        "pending": [command_label(c) for c in point.pending],
        "issued": [command_label(c) for c in point.issued],
        "rollout": rollout,
    }


def summarize_mode(
    points: Sequence[AuditPoint],
    mode: str,
    link_names: Sequence[str],
    moving: Iterable[bool],
    rollouts: Sequence[str] | None = None,
) -> dict[str, Any]:
    """A mode's margins (bound minus real) and bound/real ratios over the triggers.

    The travel margin and ratios are over the capsules that really travel in a stop (a
    fixed base, or a link whose joints hold still, cannot beat a bound >= 0); a time
    ratio needs a real stop time above zero.

    Args:
        points: The audited triggers.
        mode: One of :data:`MODES`.
        link_names: Per capsule.
        moving: Per capsule, whether it moves.
        rollouts: The roll-outs the bound must cover (default :data:`MODE_ROLLOUTS`).
    """
    if not points:
        raise ValueError("no trigger points to summarize")
    rollouts = MODE_ROLLOUTS[mode] if rollouts is None else tuple(rollouts)
    moving_index = [i for i, m in enumerate(moving) if m]
    worst_travel: tuple[float, int, int, str] = (math.inf, -1, -1, "")
    worst_time: tuple[float, int, str] = (math.inf, -1, "")
    ratios: list[float] = []
    time_ratios: list[float] = []
    per_link: dict[int, list[float]] = {i: [] for i in moving_index}
    per_link_ratio: dict[int, list[float]] = {i: [] for i in moving_index}
    violations = dict.fromkeys(rollouts, 0)
    violated_triggers = 0
    for p_index, point in enumerate(points):
        bound_time, bound_travel = point.bounds[mode]
        violated = False
        for rollout in rollouts:
            real = point.real[rollout]
            margins = bound_travel - real.travel_m
            time_margin = bound_time - real.time_s
            bad = time_margin < 0.0
            for i in moving_index:
                if real.travel_m[i] <= 0.0:
                    continue  # nothing travelled: the bound (>= 0) holds
                margin = float(margins[i])
                per_link[i].append(margin)
                bad = bad or margin < 0.0
                if margin < worst_travel[0]:
                    worst_travel = (margin, p_index, i, rollout)
                ratio = float(bound_travel[i] / real.travel_m[i])
                ratios.append(ratio)
                per_link_ratio[i].append(ratio)
            if time_margin < worst_time[0]:
                worst_time = (time_margin, p_index, rollout)
            if real.time_s > 0.0:
                time_ratios.append(bound_time / real.time_s)
            violations[rollout] += bad
            violated = violated or bad
        violated_triggers += violated
    if worst_travel[1] < 0:
        raise ValueError("no capsule travelled in any stop")
    margin, p_index, link, rollout = worst_travel
    at_travel = _where(points[p_index], rollout) | {"link": link_names[link]}
    time_margin, t_index, t_rollout = worst_time
    return {
        "bound": MODE_DESCRIPTIONS[mode],
        "rollouts": list(rollouts),
        "sets_exit_status": mode in JUDGE_MODES,
        "min_travel_margin_m": margin,
        "min_travel_margin_link": link_names[link],
        "min_travel_margin_at": at_travel,
        "min_time_margin_s": time_margin,
        "min_time_margin_at": _where(points[t_index], t_rollout),
        "min_ratio": min(ratios) if ratios else None,
        "median_ratio": float(np.median(ratios)) if ratios else None,
        "min_time_ratio": min(time_ratios) if time_ratios else None,
        "median_time_ratio": float(np.median(time_ratios)) if time_ratios else None,
        "violations": {"triggers": violated_triggers, **violations},
        "links": {
            link_names[i]: {
                "min_margin_m": min(per_link[i]) if per_link[i] else None,
                "min_ratio": min(per_link_ratio[i]) if per_link_ratio[i] else None,
                "median_ratio": float(np.median(per_link_ratio[i])) if per_link_ratio[i] else None,
            }
            for i in moving_index
        },
    }


def summarize(
    points: Sequence[AuditPoint], link_names: Sequence[str], moving: Iterable[bool]
) -> dict[str, Any]:
    """Every mode's summary (:func:`summarize_mode`), the trigger counts and the longest stop."""
    moving = list(moving)
    return {
        "triggers": len(points),
        "per_kind": {kind: sum(p.kind == kind for p in points) for kind in SEGMENT_KINDS},
        "per_phase": {phase: sum(p.phase == phase for p in points) for phase in PHASES},
        "max_real_time_s": max(r.time_s for p in points for r in p.real.values()),
        "modes": {mode: summarize_mode(points, mode, link_names, moving) for mode in MODES},
    }


def mode_margin(summary: dict[str, Any]) -> float:
    """A mode summary's smallest margin: travel (m) or time (s), whichever is lower."""
    return min(float(summary["min_travel_margin_m"]), float(summary["min_time_margin_s"]))
