"""Gymnasium environments of the iiwa 7 cell: a policy modulates the robot's speed.

One step is one perception frame (30 Hz by default); inside it the executor runs
at the control rate and the ground truth misses no contact that sampling at the
control rate would see (docs/ground-truth.md).
The observation is :func:`hri_env.observation.make_observation` of the tracked
keypoints (see that module for the keys and the row/column order, also in
``env.metadata["observation_rows"]`` and ``["observation_columns"]``).

Reward is task progress: 1.0 per completed cycle, spread along the path.
Cost follows the safe-RL convention: ``info["cost"]`` is the judge's cost of the
step (violation time plus a penalty per unsafe contact), with its terms beside it.
``info["binding_pair"]`` names the (robot link, body part) pair that binds the judge in
the step (a violated pair where there is one, else the smallest margin d - S at the
step's end), with its true separation and the protective separation the judge required
of it (``binding_separation_m``, ``binding_required_separation_m``); ``head_contacts``,
``clamp_contacts`` and ``robot_caused_unsafe_contacts`` count the step's contact samples
of those kinds beside ``contacts`` and ``unsafe_contacts``.

``reset(options={"operator": X})`` switches the operator (a name or an object) for that
episode and the following ones; the only option (:data:`RESET_OPTIONS`).

Example:
    >>> import gymnasium as gym
    >>> import hri_env
    >>> env = gym.make("hri_env/IiwaCell-v3", cycles=1, sensor="perfect")
    >>> obs, info = env.reset(seed=0)
    >>> obs["distances_m"].shape  # 12 human x 9 robot keypoints, row-major
    (108,)
    >>> _ = env.reset(seed=0, options={"operator": "lean_in"})
    >>> env.unwrapped.operator.name
    'lean_in'
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from hri_env.cell import CellSpec, load_cell
from hri_env.envs.judging import FrameJudge, FrameJudgement, binding_info
from hri_env.geometry import CapsuleSet
from hri_env.human.operator import Operator
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.observation import (
    COLUMNS,
    ROWS,
    ClosestPair,
    Observation,
    closest_pairs,
    observation_row,
    observation_space,
)
from hri_env.robot.command import ActionKind, SpeedCommand, decode_action, regime_name
from hri_env.robot.motion import JointState
from hri_env.sim.cell_sim import (
    CellParts,
    CellSimulation,
    FrameResult,
    RobotAt,
    SimulationConfig,
    sense_cells,
)

DEFAULT_TIME_LIMIT_PER_CYCLE_S = 60.0
"""Default truncation: this many simulated seconds per task cycle."""

RESET_OPTIONS: tuple[str, ...] = ("operator",)
"""The keys of ``reset(options=...)`` (:meth:`IiwaCellEnv.reset`)."""


@dataclass(frozen=True, eq=False)
class EnvSnapshot:
    """An env's episode state (:meth:`IiwaCellEnv.snapshot`); its parts are copies."""

    sim: CellSimulation
    judge: FrameJudge
    np_random: np.random.Generator | None
    frame: FrameResult
    progress: float


def _unchanging(sim: CellSimulation) -> dict[int, Any]:
    """A ``deepcopy`` memo that shares what never changes in a run of ``sim``."""
    parts = sim.parts
    shared: list[object] = [
        sim.cell,
        parts,
        *(getattr(parts, field.name) for field in dataclasses.fields(parts)),
        sim.executor.path,
        sim.executor.timing,
    ]
    return {id(item): item for item in shared}


class IiwaCellEnv(gym.Env[Observation, Any], EzPickle):
    """The cell with a discrete speed regime as action: 0 stop, 1 reduced, 2 full.

    Args:
        cell: A cell file path or a loaded :class:`CellSpec`; None is the paper cell.
        cycles: Task cycles of an episode; the episode terminates when they are done.
        operator: Operator name (``replace_object``, ``lean_in``, ``reach_across``,
            ``walk_past``, ``none``, ...), ``motions:DIR`` (BVH clips of a folder),
            ``learned:PATH`` (a ``train-operator`` model) or a recording file; a reset
            option switches it (:meth:`reset`).
        sensor: A sensor preset (``hri_env.presets.SENSOR_PRESETS``: ``"nominal"``,
            ``"perfect"``, ``"dropout_90"``, ...) or the path of a sensor file (TOML,
            ``docs/perception.md``).
        frame_rate_hz: Perception frames (env steps) per second.
        control_period_s: Executor period inside a step.
        max_episode_time_s: Truncate after this simulated time (default: 60 s per cycle).
        render_mode: None or ``"rgb_array"`` (TinyRenderer, from the overview pose).
        render_camera: ``"overview"`` or ``"sensor"``.
        parts: The read-only parts of another env's simulation of the same cell and
            settings (``env.sim.parts``) to share, as a vector env's cells do; not pickled.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (Gymnasium convention)
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "observation_rows": ROWS,
        "observation_columns": COLUMNS,
    }

    def __init__(
        self,
        cell: str | Path | CellSpec | None = None,
        cycles: int = 20,
        operator: str = "replace_object",
        sensor: str = "nominal",
        frame_rate_hz: float = 30.0,
        control_period_s: float = 0.005,
        max_episode_time_s: float | None = None,
        render_mode: str | None = None,
        render_camera: str = "overview",
        *,
        parts: CellParts | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if render_camera not in ("overview", "sensor"):
            raise ValueError(f"render_camera must be 'overview' or 'sensor', got {render_camera!r}")
        # Pickles as its configuration (an unpickled env needs reset like a new one); a
        # loaded cell travels as its file path.
        EzPickle.__init__(
            self,
            cell=cell if not isinstance(cell, CellSpec) else cell.path,
            cycles=cycles,
            operator=operator,
            sensor=sensor,
            frame_rate_hz=frame_rate_hz,
            control_period_s=control_period_s,
            max_episode_time_s=max_episode_time_s,
            render_mode=render_mode,
            render_camera=render_camera,
        )
        self.cell = cell if isinstance(cell, CellSpec) else load_cell(cell)
        config = SimulationConfig(
            cycles=cycles,
            operator=operator,
            sensor=sensor,
            frame_rate_hz=frame_rate_hz,
            control_period_s=control_period_s,
        )
        self.sim = CellSimulation(self.cell, config, parts=parts)
        if max_episode_time_s is None:
            max_episode_time_s = DEFAULT_TIME_LIMIT_PER_CYCLE_S * cycles
        if not (math.isfinite(max_episode_time_s) and max_episode_time_s > 0.0):
            raise ValueError(f"max_episode_time_s must be > 0, got {max_episode_time_s!r}")
        self.max_episode_time_s = float(max_episode_time_s)
        self.render_mode = render_mode
        self.render_camera = render_camera
        self.metadata = {**self.metadata, "render_fps": round(frame_rate_hz)}
        self.observation_space = cast("gym.spaces.Space[Observation]", observation_space())
        self.action_space = self._make_action_space()
        self.frame_judge = FrameJudge(self.sim)
        self._world: Any = None
        self._frame: FrameResult | None = None
        self._progress = 0.0

    # ------------------------------------------------------------------ spaces

    action_kind = ActionKind.DISCRETE
    """How actions encode commands (``robot.command.decode_action``)."""

    def _make_action_space(self) -> gym.Space:
        return gym.spaces.Discrete(3)

    def command_of(self, action: Any) -> SpeedCommand:
        """The executor command of an action (raises ValueError when invalid)."""
        return decode_action(self.action_kind, action)

    # ------------------------------------------------------------------- state

    @property
    def operator(self) -> Operator:
        """The operator of the current episode (set by the ``operator`` reset option)."""
        return self.sim.operator

    @property
    def frame_rate_hz(self) -> float:
        """Perception frames (env steps) per second."""
        return self.sim.config.frame_rate_hz

    @property
    def last_frame(self) -> FrameResult:
        """The simulation's latest frame (of the last reset or step)."""
        if self._frame is None:
            raise RuntimeError("reset() must be called before last_frame")
        return self._frame

    def human_capsules(self, frame: FrameResult) -> CapsuleSet:
        """The operator's body capsules at ``frame``'s true keypoints (what renders show)."""
        return self.sim.body.capsules(frame.true_keypoints_m)

    # --------------------------------------------------------------- episodes

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start an episode; the same seed gives the same episode, bit for bit.

        Args:
            seed: Seeds the env's generator, which drives the operator and the sensor.
            options: ``{"operator": X}`` switches the operator for this episode and the
                following ones, until another ``operator`` option: X is anything the
                constructor's ``operator=`` takes or an
                :class:`~hri_env.human.operator.Operator` object. With a seed, the
                episode is the one an env built with ``operator=X`` gives for that seed.
                An operator built from a name is kept for when it is named again.

        Raises:
            ValueError: On an option other than :data:`RESET_OPTIONS`, or an unknown
                operator (the constructor's message).
        """
        options = options or {}
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {', '.join(map(repr, unknown))}: "
                f"expected {', '.join(RESET_OPTIONS)}"
            )
        if "operator" in options:
            self.sim.set_operator(options["operator"])
        super().reset(seed=seed)
        frame = self.sim.reset(self.np_random)
        self.frame_judge.reset(frame)
        self._frame = frame
        self._progress = frame.progress
        batch = self.sim.observe([frame])
        return observation_row(batch, 0), self._info(frame, closest_pairs(batch)[0], "stop", None)

    def step(self, action: Any) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Run one perception frame with the action's speed command."""
        if self._frame is None:
            raise RuntimeError("reset() must be called before step()")
        return self.step_command(self.command_of(action))

    def step_command(
        self, command: SpeedCommand
    ) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """:meth:`step` with the executor command itself (a vector env's fail-safe stop)."""
        frame = self.advance(command)
        judgement = self.frame_judge.judge(frame, regime_name(command))
        batch = self.sim.observe([frame])
        closest = closest_pairs(batch)[0]
        return self.finish_step(command, frame, observation_row(batch, 0), closest, judgement)

    def advance(self, command: SpeedCommand) -> FrameResult:
        """The first half of a step: the simulation's frame under ``command``.

        :meth:`finish_step` then gives the step's result from its judgement and
        observation (which a vector env computes for all its cells at once:
        :func:`~hri_env.envs.judging.judge_frames`, :meth:`CellSimulation.observe`).
        """
        return self.sense(self.move(command))

    def move(self, command: SpeedCommand) -> list[JointState]:
        """The robot's part of :meth:`advance`: the executor's states of the frame."""
        if self._frame is None:
            raise RuntimeError("reset() must be called before step()")
        return self.sim.move(command)

    def sense(self, states: list[JointState], robot: RobotAt | None = None) -> FrameResult:
        """The rest of :meth:`advance` (``robot``: the geometry a batch computed, or None)."""
        return sense_envs([self], [states], [robot])[0]

    def finish_step(
        self,
        command: SpeedCommand,
        frame: FrameResult,
        obs: Observation,
        closest: ClosestPair,
        judgement: FrameJudgement,
    ) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """The second half of a step: its result from the frame seen and judged.

        Args:
            command: The step's command.
            frame: :meth:`advance`'s frame.
            obs: The frame's observation (:meth:`CellSimulation.observe`).
            closest: Its closest observed pair (:func:`closest_pairs`).
            judgement: Its judgement by :attr:`frame_judge` (``judge``, or
                :func:`~hri_env.envs.judging.judge_frames` for a vector env's cells).
        """
        regime = regime_name(command)
        reward, self._progress = frame.progress - self._progress, frame.progress
        terminated = frame.finished
        truncated = not terminated and frame.t_s >= self.max_episode_time_s
        info = self._info(frame, closest, regime, judgement)
        if terminated or truncated:
            info["episode_metrics"] = self.frame_judge.finish().as_dict()
        return obs, float(reward), terminated, truncated, info

    def _info(
        self,
        frame: FrameResult,
        closest: ClosestPair,
        regime: str,
        judgement: FrameJudgement | None,
    ) -> dict[str, Any]:
        distance, h, r = closest
        seen = h >= 0
        cost_violation = judgement.cost_violation if judgement else 0.0
        cost_contact = judgement.cost_contact if judgement else 0.0
        return {
            "time_s": frame.t_s,
            "sensor_fault": frame.sensor_fault,
            "cost": cost_violation + cost_contact,
            "cost_violation": cost_violation,
            "cost_contact": cost_contact,
            "violation": judgement.violation if judgement else False,
            "revised_samples": judgement.revised if judgement else 0,
            "unsafe_contacts": judgement.unsafe_contacts if judgement else 0,
            "contacts": sum(len(v.contacts) for v in judgement.verdicts) if judgement else 0,
            "regime": regime,
            "speed_fraction": frame.robot.speed_fraction,
            "ee_speed_mps": frame.robot.ee_speed_mps,
            "min_observed_pair_distance_m": distance,
            "closest_observed_pair": (HUMAN_KEYPOINTS[h], ROBOT_KEYPOINTS[r]) if seen else None,
            "min_true_separation_m": frame.ground_truth[-1].min_distance_m,
            **binding_info(judgement, self.sim.model.link_names, self.sim.body.names),
            "cycles_completed": frame.cycles_completed,
        }

    # ------------------------------------------------------ snapshot, restore

    def snapshot(self) -> EnvSnapshot:
        """A copy of the episode's whole state, to go back to (:meth:`restore`).

        The simulation (executor, operator, sensor, tracker, lost sets, ground truth), the
        judge and its metrics, the generator and the progress are copied; the parts that
        never change in a run (the cell, the simulation's
        :class:`~hri_env.sim.cell_sim.CellParts`, the executor's timed path) are shared.
        An oracle's look-ahead steps the snapshot's ``sim`` and ``judge`` themselves.

        Raises:
            RuntimeError: Before :meth:`reset`.
        """
        if self._frame is None:
            raise RuntimeError("reset() must be called before snapshot()")
        state = (self.sim, self.frame_judge, self._np_random, self._frame, self._progress)
        return EnvSnapshot(*copy.deepcopy(state, _unchanging(self.sim)))

    def restore(self, snapshot: EnvSnapshot) -> None:
        """Go back to ``snapshot``'s state: the next steps are those that followed it.

        The snapshot is copied again, so it can be restored any number of times.
        """
        twin = copy.deepcopy(snapshot, _unchanging(snapshot.sim))
        self.sim, self.frame_judge = twin.sim, twin.judge
        self._np_random, self._frame, self._progress = twin.np_random, twin.frame, twin.progress

    # --------------------------------------------------------------- rendering

    def render(self) -> np.ndarray | None:
        """An RGB image of the cell (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from hri_env.sim.render import render_rgb  # PyBullet world only when rendering
        from hri_env.sim.world import BulletWorld

        if self._world is None:
            self._world = BulletWorld.from_cell(self.cell)
        frame = self._frame
        if frame is not None:
            self._world.set_robot_joint_positions(frame.robot.q_rad)
            self._world.set_human(self.human_capsules(frame))
        return render_rgb(self._world, camera=self.render_camera)

    def close(self) -> None:
        """Release the PyBullet world used for rendering."""
        if self._world is not None:
            self._world.close()
            self._world = None


def sense_envs(
    envs: Sequence[IiwaCellEnv],
    states: Sequence[list[JointState]],
    robots: Sequence[RobotAt | None],
) -> list[FrameResult]:
    """:meth:`IiwaCellEnv.sense` of several envs (a vector env's cells) at once.

    Their simulations sense together (:func:`~hri_env.sim.cell_sim.sense_cells`).
    """
    for env in envs:
        if env._frame is None:
            raise RuntimeError("reset() must be called before step()")
    frames = sense_cells([env.sim for env in envs], states, robots)
    for env, frame in zip(envs, frames, strict=True):
        env._frame = frame
    return frames


class IiwaCellContinuousEnv(IiwaCellEnv):
    """The cell with a continuous speed override in [0, 1] as action (``Box(0, 1, (1,))``)."""

    action_kind = ActionKind.CONTINUOUS

    def _make_action_space(self) -> gym.Space:
        return gym.spaces.Box(0.0, 1.0, (1,), np.float32)
