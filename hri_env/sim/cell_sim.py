"""The simulated cell, one perception frame at a time.

:class:`CellSimulation` composes the parts of the data path that the
environment and ``hri-env simulate`` share::

    operator -> body model -> sensor (latency, noise, occlusion) -> tracker
    task path -> executor (control rate) -> ground truth (swept check)

One call of :meth:`CellSimulation.step` runs the executor at the control rate
up to the next perception frame, samples the ground truth over that interval,
captures a sensor frame and updates the tracker. Policies and the judge stay
outside: the caller turns :class:`FrameResult` into a verdict, and into an
observation with :meth:`CellSimulation.observation_of`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple, cast

import numpy as np

from hri_env.arrays import stack_rows
from hri_env.cell import CellSpec
from hri_env.geometry import CapsuleSet
from hri_env.human.body import BodyModel
from hri_env.human.factory import make_operator
from hri_env.human.operator import (
    Operator,
    OperatorLayout,
    ReactiveOperator,
    RobotView,
    reacts_to_robot,
)
from hri_env.observation import (
    Observation,
    StopData,
    WorstPoints,
    clamped_stop_data,
    make_observation,
    observations_of,
)
from hri_env.perception.camera import CameraIntrinsics, PinholeCamera
from hri_env.perception.floor_view import FloorView
from hri_env.perception.lost_keypoints import LostConfig, LostKeypoints, lost_keypoints_for
from hri_env.perception.person_estimate import PersonEstimate, PersonEstimator
from hri_env.perception.sensor import KeypointSensor, SensorConfig
from hri_env.perception.sensor_file import sensor_model
from hri_env.presets import OPERATOR_NAMES
from hri_env.robot.command import Regime, SpeedCommand
from hri_env.robot.model import RobotModel
from hri_env.robot.motion import JointState
from hri_env.robot.stop_bound import StopBound, keypoint_links
from hri_env.robot.task import PickPlaceTask
from hri_env.sim.ground_truth import Fixture, GroundTruth, GroundTruthSample, advance_all
from hri_env.type_aliases import BoolArray, FloatArray

SENSOR_FAULT_FRAMES = 3
"""Frame periods past the sensor's latency without a frame after which it is a fault."""
_FRAMES_AHEAD = 32
"""Frame ends whose operator keypoints and body parts are evaluated in one batch."""


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of a simulated run.

    Attributes:
        cycles: Task cycles of an episode (>= 1).
        operator: An operator name (``OPERATOR_NAMES``), ``motions:DIR`` or a recording
            file path.
        sensor: A sensor preset (``SENSOR_PRESETS``: ``"perfect"``, ``"nominal"``, the
            degraded ``"dropout_90"``, ...), the path of a sensor file or a
            :class:`SensorConfig` (:func:`~hri_env.perception.sensor_file.sensor_model`);
            its ``frame_rate_hz`` is replaced by this configuration's.
        frame_rate_hz: Perception frames per second (one env step per frame).
        control_period_s: Executor period (5 ms in simulation; 1 ms works for FRI).
    """

    cycles: int = 20
    operator: str = "replace_object"
    sensor: str | SensorConfig = "nominal"
    frame_rate_hz: float = 30.0
    control_period_s: float = 0.005

    def __post_init__(self) -> None:
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 1:
            raise ValueError(f"cycles must be an integer >= 1, got {self.cycles!r}")
        if not (math.isfinite(self.frame_rate_hz) and 0.0 < self.frame_rate_hz <= 1000.0):
            raise ValueError(f"frame_rate_hz must be in (0, 1000], got {self.frame_rate_hz!r}")
        period = self.control_period_s
        if not (math.isfinite(period) and 0.0 < period <= 1.0 / self.frame_rate_hz):
            raise ValueError(
                f"control_period_s must be in (0, 1/frame_rate_hz = {1 / self.frame_rate_hz:g}],"
                f" got {period!r}"
            )
        sensor_model(self.sensor)  # a bad preset name or sensor file fails here

    @property
    def frame_period_s(self) -> float:
        """Time between perception frames."""
        return 1.0 / self.frame_rate_hz

    @property
    def reaction_time_s(self) -> float:
        """Hazard to command: the sensor's latency plus one frame period.

        A hazard shows in the first frame captured after it (up to one frame period
        later), which reaches the policy after the sensor's latency; the policy's command
        then waits the executor's planning time (not included here).
        """
        return self.sensor_config().latency_s + self.frame_period_s

    def sensor_config(self) -> SensorConfig:
        """The sensor settings, at this configuration's frame rate (a file is read again)."""
        return replace(sensor_model(self.sensor), frame_rate_hz=self.frame_rate_hz)


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What one perception frame produced.

    Attributes:
        t_s: Time at the end of the frame.
        robot: The executor's state at the end of the frame.
        robot_states: Every control-rate state of the frame, in time order.
        robot_keypoints_m: (9, 3) robot keypoints at the end of the frame.
        robot_keypoint_velocities_mps: (9, 3) their velocities.
        human_keypoints_m: (12, 3) tracked human keypoints (observation order), NaN when lost.
        human_velocities_mps: (12, 3) their velocity estimates.
        lost: The worst points of the sets the lost keypoints may be in at the frame's end
            (:mod:`~hri_env.perception.lost_keypoints`); None in a frame rebuilt from a
            deploy log (:mod:`~hri_env.hardware.judge_log`), which only the judge reads.
        keypoint_age_s: (12,) seconds since each keypoint was measured, or None (as ``lost``).
        sensor_fault: The sensor delivered no frame for longer than
            :data:`SENSOR_FAULT_FRAMES` frame periods past its latency: a fault; the next
            frame runs under a stop, whatever the policy commands.
        true_keypoints_m: (18, 3) the operator's true COCO-18 keypoints.
        ground_truth: Ground-truth samples of the frame (the frame's end last).
        cycles_completed: Task cycles completed so far.
        progress: Cycles completed plus the fraction of the current one.
        finished: Whether every cycle is done.
    """

    t_s: float
    robot: JointState
    robot_states: tuple[JointState, ...]
    robot_keypoints_m: FloatArray
    robot_keypoint_velocities_mps: FloatArray
    human_keypoints_m: FloatArray
    human_velocities_mps: FloatArray
    true_keypoints_m: FloatArray
    ground_truth: tuple[GroundTruthSample, ...]
    cycles_completed: int
    progress: float
    finished: bool
    lost: WorstPoints | None = None
    keypoint_age_s: FloatArray | None = None
    sensor_fault: bool = False


class RobotAt(NamedTuple):
    """The robot's geometry at a frame's end, as the frame's stages read it.

    Attributes:
        capsules: The collision capsules.
        keypoints_m: (9, 3) the robot keypoints.
        keypoint_velocities_mps: (9, 3) their velocities.
    """

    capsules: CapsuleSet
    keypoints_m: FloatArray
    keypoint_velocities_mps: FloatArray


def sense_cells(
    sims: Sequence[CellSimulation],
    states: Sequence[list[JointState]],
    robots: Sequence[RobotAt | None],
) -> list[FrameResult]:
    """:meth:`CellSimulation.sense` of several simulations (a vector env's cells) at once.

    Entry i is ``sims[i].sense(states[i], robots[i])`` to the last digit (which is this
    call with one simulation); their ground truths advance together
    (:func:`~hri_env.sim.ground_truth.advance_all`).
    """
    ends = [sim._frame_end(s, robot) for sim, s, robot in zip(sims, states, robots, strict=True)]
    samples = advance_all(
        [sim.ground_truth for sim in sims],
        [[state.t_s for state in s] for s in states],
        [[state.q_rad for state in s] for s in states],
        [[state.qdot_radps for state in s] for s in states],
        [human for _, _, human in ends],
        human_at=[sim._human_at for sim in sims],
        robot_capsules=[robot.capsules for robot, _, _ in ends],
        states=states,
    )
    return [
        sim._finish_frame(s, robot, keypoints, human, frame_samples)
        for sim, s, (robot, keypoints, human), frame_samples in zip(
            sims, states, ends, samples, strict=True
        )
    ]


def robot_at(model: RobotModel, states: Sequence[JointState]) -> list[RobotAt]:
    """The robot's geometry at each state, computed for all of them in one batch.

    Each cell's result is, to the last digit, what one state alone gives (the batched
    kinematics evaluate every row alike).
    """
    q = np.array([state.q_rad for state in states])
    qdot = np.array([state.qdot_radps for state in states])
    capsules = model.collision_capsules(q)
    keypoints = model.keypoint_positions(q)
    velocities = model.keypoint_velocities(q, qdot)
    return [
        RobotAt(
            CapsuleSet(capsules.names, capsules.start_m[i], capsules.end_m[i], capsules.radius_m),
            keypoints[i],
            velocities[i],
        )
        for i in range(len(states))
    ]


def operator_layout(cell: CellSpec) -> OperatorLayout:
    """Keyword arguments that place an operator in ``cell``'s layout."""
    layout = cell.layout
    return {
        "object_positions_m": np.array(layout.objects.positions_m),
        "standby_xy_m": np.array(layout.operator.standby_xy_m),
        "standby_radius_m": layout.operator.standby_radius_m,
        "table_edge_x_m": layout.approach_edge_m,
        "table_y_range_m": layout.table.y_range_m,
        "floor_z_m": layout.floor_z_m,
        "height_range_m": (layout.operator.height_min_m, layout.operator.height_max_m),
    }


def sensor_camera(cell: CellSpec) -> PinholeCamera:
    """The cell's RealSense D435 at its calibrated pose."""
    camera = cell.layout.camera
    return PinholeCamera(
        CameraIntrinsics.d435(),
        np.asarray(camera.position_m, dtype=np.float64),
        np.asarray(camera.look_at_m, dtype=np.float64),
    )


@dataclass(frozen=True, eq=False)
class CellParts:
    """The read-only parts of a cell's simulation: built once, shared by the cells of a batch.

    Attributes:
        model: The robot model.
        task: The pick-and-place task (its timed path and stop characterization).
        stop_bound: The stop bound of the task's timing.
        keypoint_links: (9, L) the capsules each robot keypoint's stop travel is taken over.
        lost_limits: The lost-keypoint limits of the sensor.
        floor_view: What the camera sees of the floor (None: nothing to reason over).
    """

    model: RobotModel
    task: PickPlaceTask
    stop_bound: StopBound
    keypoint_links: BoolArray
    lost_limits: LostConfig
    floor_view: FloorView | None

    @staticmethod
    def build(
        cell: CellSpec,
        config: SimulationConfig,
        model: RobotModel | None = None,
        task: PickPlaceTask | None = None,
    ) -> CellParts:
        """The parts of ``cell`` under ``config`` (the model and task built when None)."""
        model = RobotModel(cell.robot.urdf_path) if model is None else model
        if task is None:
            task = PickPlaceTask.from_cell(
                cell, model, cycles=config.cycles, control_period_s=config.control_period_s
            )
        if task.cycles != config.cycles:
            raise ValueError(f"task has {task.cycles} cycles, config {config.cycles}")
        lost = lost_keypoints_for(cell, sensor_camera(cell), config.sensor_config())
        return CellParts(
            model=model,
            task=task,
            stop_bound=StopBound(task.timing, model, control_period_s=config.control_period_s),
            keypoint_links=keypoint_links(model, cell.robot.radii_m),
            lost_limits=lost.config,
            floor_view=lost.view,
        )


class CellSimulation:
    """The cell's task, operator, sensor, tracker and ground truth, stepped per frame.

    Args:
        cell: The cell description.
        config: Run settings.
        model: A robot model to share (built from the cell's URDF when omitted).
        task: A task to share (built from the cell when omitted).
        parts: The read-only parts of another simulation of ``cell`` under ``config``
            (its :attr:`parts`, as a vector env's cells share them), instead of ``model``
            and ``task``.

    Raises:
        ValueError: On an unknown operator or invalid settings.
    """

    def __init__(
        self,
        cell: CellSpec,
        config: SimulationConfig | None = None,
        *,
        model: RobotModel | None = None,
        task: PickPlaceTask | None = None,
        parts: CellParts | None = None,
    ) -> None:
        self.cell = cell
        self.config = config = SimulationConfig() if config is None else config
        if parts is None:
            parts = CellParts.build(cell, config, model, task)
        elif model is not None or task is not None:
            raise ValueError("pass either parts or model and task, not both")
        self.parts = parts
        self.model = parts.model
        self.task = parts.task
        self.executor = self.task.make_executor(
            control_period_s=config.control_period_s,
            planning_time_s=cell.timing.planning_time_s,
        )
        self.operator: Operator = make_operator(config.operator, **operator_layout(cell))
        self._operators: dict[str, Operator] = {str(config.operator): self.operator}
        self.sensor = KeypointSensor(config.sensor_config(), sensor_camera(cell))
        self.perception = PersonEstimator(
            LostKeypoints(parts.lost_limits, parts.floor_view, cell.layout.floor_z_m)
        )
        self.tracker = self.perception.tracker
        self.lost_keypoints = self.perception.lost_keypoints
        self.body = BodyModel(1.75)
        self.ground_truth = GroundTruth(
            self.model, BodyModel.names, BodyModel.regions, fixtures=(Fixture.table(cell),)
        )
        self.stop_bound = parts.stop_bound
        self._follow_time_s = (
            config.reaction_time_s + self.executor.planning_time_s + cell.timing.reaction_jitter_s
        )
        self.keypoint_links = parts.keypoint_links
        """(9, L) the capsules each robot keypoint's stop travel is taken over."""
        self._t_s = 0.0
        self._newest_capture_s = 0.0
        self._frame_index = 0
        self._estimate: PersonEstimate | None = None
        self._last: FrameResult | None = None
        self._ahead: dict[float, tuple[FloatArray, CapsuleSet]] = {}
        self._reactive = reacts_to_robot(self.operator)

    def set_operator(self, operator: Operator | str | Path) -> None:
        """Use ``operator`` from the next reset on.

        Args:
            operator: An object (e.g. one an env controls) or what
                :attr:`SimulationConfig.operator` takes (a name, ``motions:DIR``,
                ``learned:PATH``, a recording file). An operator built from a name is
                kept: naming it again uses it again, as a simulation built with that
                name does episode after episode (``config.operator`` stays the name
                this simulation was built with).

        Raises:
            ValueError: On an unknown operator (the message of a simulation built with it).
        """
        if isinstance(operator, str | Path):
            name = str(operator)
            if name not in self._operators:
                self._operators[name] = make_operator(operator, **operator_layout(self.cell))
            operator = self._operators[name]
        elif not isinstance(operator, Operator):
            raise ValueError(f"operator must be an operator name or an Operator, got {operator!r}")
        self.operator = operator
        self._reactive = reacts_to_robot(operator)
        self._ahead = {}

    @property
    def operator_names(self) -> tuple[str, ...]:
        """Operator names accepted by :class:`SimulationConfig`."""
        return OPERATOR_NAMES

    @property
    def last(self) -> FrameResult:
        """The latest frame (after :meth:`reset`)."""
        if self._last is None:
            raise RuntimeError("CellSimulation.reset must be called first")
        return self._last

    @property
    def reaction_time_s(self) -> float:
        """Hazard to command (:attr:`SimulationConfig.reaction_time_s`)."""
        return self.config.reaction_time_s

    @property
    def follow_time_s(self) -> float:
        """Hazard to the start of the stop at the latest: reaction, t_calc and the jitter.

        The reaction time, the planning time t_calc and the cell's reaction jitter
        (``timing.reaction_jitter_s``).
        """
        return self._follow_time_s

    def stop_data(self, state: JointState) -> StopData:
        """The observation's stop data at ``state`` (hazard seen now: :attr:`follow_time_s`)."""
        return self.stop_bound.stop_data(state, self.follow_time_s, self.keypoint_links)

    def observation_of(self, frame: FrameResult, stop: StopData | None = None) -> Observation:
        """The observation of one of this simulation's frames (the env's observation).

        Args:
            frame: The frame.
            stop: Its stop data when the caller has them (:meth:`stop_data` of the
                frame's robot state; computed here when None).
        """
        return make_observation(
            frame.human_keypoints_m,
            frame.human_velocities_mps,
            frame.robot_keypoints_m,
            frame.robot_keypoint_velocities_mps,
            frame.robot.speed_fraction,
            frame.t_s,
            stop=self.stop_data(frame.robot) if stop is None else stop,
            lost=frame.lost,
            age_s=frame.keypoint_age_s,
        )

    def observe(self, frames: Sequence[FrameResult]) -> Observation:
        """The observations of N frames (of cells that share this simulation's parts) at once.

        Their stop data come from one call of the stop bound
        (:meth:`~hri_env.robot.stop_bound.StopBound.stop_data_many`).

        Returns:
            Each observation key as an (N, ...) array: row i is, to the last bit,
            :meth:`observation_of` frame i (:func:`~hri_env.observation.observation_row`).
        """
        stop_time_s, stop_travel_m = clamped_stop_data(
            *self.stop_bound.stop_data_many(
                np.array([frame.robot.s_rad for frame in frames]),
                np.array([frame.robot.sdot_radps for frame in frames]),
                self.follow_time_s,
                self.keypoint_links,
            )
        )
        ages = [frame.keypoint_age_s for frame in frames]
        return observations_of(
            stack_rows([frame.human_keypoints_m for frame in frames]),
            stack_rows([frame.human_velocities_mps for frame in frames]),
            stack_rows([frame.robot_keypoints_m for frame in frames]),
            stack_rows([frame.robot_keypoint_velocities_mps for frame in frames]),
            [frame.robot.speed_fraction for frame in frames],
            [frame.t_s for frame in frames],
            stop_time_s,
            stop_travel_m,
            [frame.lost for frame in frames],
            None if any(age is None for age in ages) else stack_rows(cast(list[FloatArray], ages)),
        )

    def reset(self, rng: np.random.Generator) -> FrameResult:
        """Start an episode; ``rng`` drives the operator and the sensor.

        Args:
            rng: The episode's generator (the env passes ``self.np_random``).
        """
        self.operator.reset(rng)
        self.body = BodyModel(self.operator.height_m)
        self.sensor.reset(rng)
        self.perception.reset()
        self._newest_capture_s = 0.0  # the camera streams from t = 0
        self._ahead = {}
        state = self.executor.reset()
        self._t_s = 0.0
        self._frame_index = 0
        robot = robot_at(self.model, [state])[0]
        self._show_robot(state, robot.keypoints_m, robot.capsules)
        keypoints = self.operator.keypoints_at(0.0)
        human = self.body.capsules(keypoints)
        sample = self.ground_truth.reset(
            0.0, state.q_rad, state.qdot_radps, human, robot_capsules=robot.capsules, state=state
        )
        self._perceive(0.0, keypoints, robot.capsules, human, robot.keypoints_m)
        self._last = self._result(state, (state,), robot, keypoints, (sample,))
        return self._last

    def step(self, command: SpeedCommand) -> FrameResult:
        """Run one perception frame under ``command``: :meth:`move`, then :meth:`sense`.

        Args:
            command: A :class:`~hri_env.robot.command.Regime` or an override in [0, 1].

        Returns:
            The frame's result.

        Raises:
            ValueError: On an invalid command (the robot keeps its previous command).
        """
        return self.sense(self.move(command))

    def move(self, command: SpeedCommand) -> list[JointState]:
        """The robot's half of a frame: the executor's states up to the frame's end.

        Raises:
            ValueError: On an invalid command (the robot keeps its previous command).
        """
        if self._last is None:
            raise RuntimeError("CellSimulation.reset must be called first")
        # A sensor that delivers no frames is a fault: the robot stops (as deployed).
        self.executor.set_command(Regime.STOP if self._last.sensor_fault else command)
        self._frame_index += 1
        states = self.executor.run_until(self._frame_index * self.config.frame_period_s)
        if not states:
            states.append(self.executor.state)
        return states

    def sense(self, states: list[JointState], robot: RobotAt | None = None) -> FrameResult:
        """The rest of a frame after :meth:`move`: operator, ground truth, sensor, tracker.

        Args:
            states: :meth:`move`'s states.
            robot: The robot's geometry at the last state (:func:`robot_at` of it, as a
                batch of cells computes for all of them at once); computed when None.
        """
        return sense_cells([self], [states], [robot])[0]

    def _frame_end(
        self, states: list[JointState], robot: RobotAt | None
    ) -> tuple[RobotAt, FloatArray, CapsuleSet]:
        """The robot's geometry and the operator at the frame's end (shown the robot first)."""
        end = states[-1]
        robot = robot_at(self.model, [end])[0] if robot is None else robot
        self._show_robot(end, robot.keypoints_m, robot.capsules)
        keypoints, human = self._human_at_frame_end(end.t_s)
        return robot, keypoints, human

    def _finish_frame(
        self,
        states: list[JointState],
        robot: RobotAt,
        keypoints: FloatArray,
        human: CapsuleSet,
        samples: list[GroundTruthSample],
    ) -> FrameResult:
        """The frame's perception and result, after its ground truth."""
        end = states[-1]
        self._t_s = end.t_s
        self._perceive(end.t_s, keypoints, robot.capsules, human, robot.keypoints_m)
        self._last = self._result(end, tuple(states), robot, keypoints, tuple(samples))
        return self._last

    def _show_robot(
        self, state: JointState, robot_keypoints: FloatArray, robot_caps: CapsuleSet
    ) -> None:
        """Show a reacting operator the robot at a frame end, before its keypoints there."""
        if self._reactive:
            cast(ReactiveOperator, self.operator).observe_robot(
                RobotView(
                    state.t_s, robot_keypoints, robot_caps, state.ee_speed_mps, state.speed_fraction
                )
            )

    def _human_at(self, t_s: float) -> CapsuleSet:
        return self.body.capsules(self.operator.keypoints_at(t_s))

    def _human_at_frame_end(self, t_s: float) -> tuple[FloatArray, CapsuleSet]:
        """The operator's keypoints and body parts at a frame end.

        An open-loop operator is a function of time, so a scripted one is evaluated for
        the next frame ends in one batch (``keypoints_at_times``, ``BodyModel.capsules_many``:
        bit for bit the single results, at a fraction of the cost). A frame end that was
        not predicted, and every frame of an operator that reacts to the robot (its
        future depends on robot states not seen yet), is evaluated on its own.
        """
        ahead = self._ahead.pop(t_s, None)
        if ahead is not None:
            return ahead
        batch = getattr(self.operator, "keypoints_at_times", None)
        if batch is None or self._reactive:
            keypoints = self.operator.keypoints_at(t_s)
            return keypoints, self.body.capsules(keypoints)
        times = self._frame_ends_from(t_s)
        keypoints = batch(times)
        humans = self.body.capsules_many(keypoints)
        self._ahead = dict(zip(times[1:], zip(keypoints[1:], humans[1:], strict=True), strict=True))
        return keypoints[0], humans[0]

    def _frame_ends_from(self, t_s: float) -> list[float]:
        """``t_s`` and the next frame ends, as :meth:`step` will reach them.

        The executor's time is its step count times the control period; a frame steps it
        until it is within half a period of the frame clock (the condition in :meth:`step`).
        """
        period = self.config.control_period_s
        frame_period = self.config.frame_period_s
        steps = round(t_s / period)
        times = [t_s]
        for frame in range(self._frame_index + 1, self._frame_index + _FRAMES_AHEAD):
            t_end = frame * frame_period
            while steps * period < t_end - 0.5 * period:
                steps += 1
            times.append(steps * period)
        return times

    def _perceive(
        self,
        t_s: float,
        keypoints: FloatArray,
        robot_caps: CapsuleSet,
        human: CapsuleSet,
        robot_keypoints: FloatArray,
    ) -> None:
        # Frame ends sit on the control grid, up to half a control period off the
        # sensor's frame clock: a capture is due when its clock tick falls in that band.
        if self.sensor.due(t_s + 0.5 * self.config.control_period_s):
            self.sensor.capture(
                t_s, keypoints, (robot_caps, human), (None, self.body.keypoint_parts)
            )
        for frame in self.sensor.pop_available(t_s):
            self.perception.ingest(frame)
            self._newest_capture_s = frame.t_capture_s
        self._estimate = self.perception.estimate(t_s, robot_keypoints)

    def _result(
        self,
        state: JointState,
        states: tuple[JointState, ...],
        robot: RobotAt,
        keypoints: FloatArray,
        samples: tuple[GroundTruthSample, ...],
    ) -> FrameResult:
        estimate = self._estimate
        assert estimate is not None
        task = self.task
        sensor = self.sensor.config
        silent_s = state.t_s - self._newest_capture_s - sensor.latency_s
        return FrameResult(
            t_s=state.t_s,
            robot=state,
            robot_states=states,
            robot_keypoints_m=robot.keypoints_m,
            robot_keypoint_velocities_mps=robot.keypoint_velocities_mps,
            human_keypoints_m=estimate.positions_m,
            human_velocities_mps=estimate.velocities_mps,
            true_keypoints_m=keypoints,
            ground_truth=samples,
            cycles_completed=task.cycles_completed(state),
            progress=task.total_progress(state),
            finished=self.executor.finished,
            lost=estimate.lost,
            keypoint_age_s=estimate.age_s,
            sensor_fault=silent_s > SENSOR_FAULT_FRAMES * sensor.period_s + 1e-9,
        )
