"""The scripted operator: a person who waits outside the cell and visits it now and then.

At ``reset`` the operator draws its stature, standby spot and a private random
generator; visits are then planned one at a time as simulated time reaches them, each
by its variant's planner (:mod:`~hri_env.human.scripted.variants`) as a chain of
minimum-jerk segments (:mod:`~hri_env.human.scripted.schedule`), so ``keypoints_at`` is
a closed-form evaluation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hri_env.human.anthropometry import (
    MAX_ARM_ACCEL_MPS2,
    MAX_HAND_SPEED_MPS,
    MAX_HEIGHT_M,
    MAX_WALKING_SPEED_MPS,
    MIN_HEIGHT_M,
    Anthropometry,
)
from hri_env.human.gait import Gait
from hri_env.human.operator import RobotView, check_time
from hri_env.human.scripted.episode import Episode
from hri_env.human.scripted.primitives import FACING_CELL_RAD, Primitives
from hri_env.human.scripted.schedule import Schedule, Visit
from hri_env.human.scripted.variants import PLANNERS
from hri_env.human.skeleton import YAW, synthesize_skeleton
from hri_env.human.table import TableTop
from hri_env.keypoints import COCO18_INDEX
from hri_env.presets import REACTING_VARIANTS, SCRIPTED_VARIANTS
from hri_env.type_aliases import FloatArray


def _check_value(name: str, value: float, low: float, high: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and low <= v <= high):
        raise ValueError(f"{name} must be within [{low:g}, {high:g}], got {value}")
    return v


def _check_range(
    name: str, value: tuple[float, float], low: float, high: float
) -> tuple[float, float]:
    if len(value) != 2:
        raise ValueError(f"{name} must be (min, max), got {value}")
    lo, hi = (float(v) for v in value)
    if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo <= hi <= high):
        raise ValueError(
            f"{name} must be (min, max) with {low:g} <= min <= max <= {high:g}, got {value}"
        )
    return lo, hi


class ScriptedOperator:
    """A scripted person visiting the cell (:mod:`hri_env.human.scripted` lists the variants).

    Args:
        variant: One of ``SCRIPTED_VARIANTS``.
        object_positions_m: (K, 3) centres of the task objects, base frame.
        standby_xy_m: (x, y) of the standby point on the floor, outside the cell.
        table_edge_x_m: x of the table edge the operator works from.
        floor_z_m: Height of the floor in the base frame.
        standby_radius_m: The standby spot is drawn in the half-disc of this radius
            behind the standby point (away from the cell).
        table_y_range_m: (min, max) y of the table edge.
        table_top_z_m: Height of the table top.
        height_range_m: Stature range, drawn uniformly per episode.
        walking_speed_range_mps: Peak walking speed range, drawn per walk.
        hand_speed_range_mps: Peak hand (elbow, wrist) speed range, drawn per visit.
        walking_accel_max_mps2: Acceleration cap of trunk and head while walking.
        arm_accel_max_mps2: Acceleration cap of elbows and wrists.
        first_visit_range_s: Wait before the first visit, drawn per episode.
        interval_range_s: Wait at the standby spot between visits, drawn per visit.
        dwell_range_s: Time at the target, drawn per visit.

    Raises:
        ValueError: A value out of range, an unknown variant, or an object out of reach
            from the table edge for the shortest operator.
    """

    def __init__(
        self,
        variant: str = "replace_object",
        *,
        object_positions_m: FloatArray,
        standby_xy_m: FloatArray,
        table_edge_x_m: float,
        floor_z_m: float,
        standby_radius_m: float = 0.3,
        table_y_range_m: tuple[float, float] = (-0.6, 0.6),
        table_top_z_m: float = 0.0,
        height_range_m: tuple[float, float] = (1.55, 1.95),
        walking_speed_range_mps: tuple[float, float] = (1.0, 1.6),
        hand_speed_range_mps: tuple[float, float] = (1.2, 1.9),
        walking_accel_max_mps2: float = 4.0,
        arm_accel_max_mps2: float = 25.0,
        first_visit_range_s: tuple[float, float] = (1.0, 5.0),
        interval_range_s: tuple[float, float] = (5.0, 15.0),
        dwell_range_s: tuple[float, float] = (0.5, 2.0),
    ) -> None:
        if variant not in SCRIPTED_VARIANTS:
            hint = " (use NoOperator or make_operator('none'))" if variant == "none" else ""
            raise ValueError(
                f"unknown scripted variant {variant!r}{hint}: "
                f"expected one of {', '.join(SCRIPTED_VARIANTS)}"
            )
        self._variant = variant
        objects = np.asarray(object_positions_m, dtype=float)
        if objects.ndim != 2 or objects.shape[1] != 3 or len(objects) == 0:
            raise ValueError(
                f"object_positions_m must have shape (K, 3), K >= 1, got {objects.shape}"
            )
        standby = np.asarray(standby_xy_m, dtype=float)
        if standby.shape != (2,):
            raise ValueError(f"standby_xy_m must be (x, y), got shape {standby.shape}")
        scalars = {
            "table_edge_x_m": table_edge_x_m,
            "floor_z_m": floor_z_m,
            "table_top_z_m": table_top_z_m,
        }
        for name, value in scalars.items():
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if not (np.isfinite(objects).all() and np.isfinite(standby).all()):
            raise ValueError("object_positions_m and standby_xy_m must be finite")
        if not (math.isfinite(standby_radius_m) and standby_radius_m >= 0.0):
            raise ValueError(f"standby_radius_m must be >= 0, got {standby_radius_m}")
        if standby[0] <= table_edge_x_m + 0.5:
            raise ValueError(
                f"standby_xy_m x ({standby[0]:g}) must be beyond the table edge "
                f"(table_edge_x_m + 0.5 = {table_edge_x_m + 0.5:g}): the operator works from +x"
            )
        if not floor_z_m < table_top_z_m:
            raise ValueError(
                f"floor_z_m ({floor_z_m}) must be below table_top_z_m ({table_top_z_m})"
            )
        self._standby = standby
        self._standby_radius_m = float(standby_radius_m)
        self._heights = _check_range("height_range_m", height_range_m, MIN_HEIGHT_M, MAX_HEIGHT_M)
        self._first_visit = _check_range("first_visit_range_s", first_visit_range_s, 0.0, math.inf)
        self._intervals = _check_range("interval_range_s", interval_range_s, 0.0, math.inf)
        self.primitives = Primitives(
            objects_m=objects,
            edge_x_m=float(table_edge_x_m),
            floor_z_m=float(floor_z_m),
            table_top_z_m=float(table_top_z_m),
            table_y_m=_check_range("table_y_range_m", table_y_range_m, -math.inf, math.inf),
            walk_speeds_mps=_check_range(
                "walking_speed_range_mps", walking_speed_range_mps, 0.1, MAX_WALKING_SPEED_MPS
            ),
            hand_speeds_mps=_check_range(
                "hand_speed_range_mps", hand_speed_range_mps, 0.1, MAX_HAND_SPEED_MPS
            ),
            walk_accel_mps2=_check_value(
                "walking_accel_max_mps2", walking_accel_max_mps2, 0.1, MAX_ARM_ACCEL_MPS2
            ),
            arm_accel_mps2=_check_value(
                "arm_accel_max_mps2", arm_accel_max_mps2, 1.0, MAX_ARM_ACCEL_MPS2
            ),
            dwells_s=_check_range("dwell_range_s", dwell_range_s, 0.0, math.inf),
        )
        """The motion primitives in this layout (what the visit planners build on)."""
        if variant in ("replace_object", "handover_early"):
            self.primitives.check_objects_reachable(self._heights)
        self._episode: Episode | None = None
        self._cache: tuple[int, FloatArray] | None = None

    @property
    def name(self) -> str:
        """The variant name."""
        return self._variant

    @property
    def reacts_to_robot(self) -> bool:
        """Whether the variant watches the robot (``REACTING_VARIANTS``)."""
        return self._variant in REACTING_VARIANTS

    @property
    def table(self) -> TableTop:
        """The table top the hands keep out of."""
        return self.primitives.table

    @property
    def height_m(self) -> float:
        """Stature drawn at the last reset (the middle of the range before the first)."""
        if self._episode is None:
            return 0.5 * (self._heights[0] + self._heights[1])
        return self._episode.body.height_m

    @property
    def visits(self) -> tuple[Visit, ...]:
        """Visits planned so far (they are planned as simulated time reaches them)."""
        return () if self._episode is None else tuple(self._episode.visits)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw stature and standby spot, and plan the wait before the first visit.

        Takes one draw from ``rng`` to seed a private generator, so the operator's
        episode does not depend on what else consumes ``rng``.
        """
        own = np.random.default_rng(int(rng.integers(0, 2**63)))
        body = Anthropometry(float(own.uniform(*self._heights)))
        radius = self._standby_radius_m * math.sqrt(own.uniform())
        bearing = own.uniform(-0.5 * math.pi, 0.5 * math.pi)
        standby_spot = self._standby + radius * np.array([math.cos(bearing), math.sin(bearing)])
        pose = self.primitives.rest_at(standby_spot, FACING_CELL_RAD)
        schedule = Schedule(body, self.primitives.floor_z_m, pose)
        schedule.hold(own.uniform(*self._first_visit))
        self._episode = Episode(body, schedule, own, standby_spot, self._intervals)
        self._cache = None

    def observe_robot(self, view: RobotView) -> None:
        """See the robot at ``view.t_s``; a reacting variant that waits for it may start.

        The move starts at ``view.t_s``: keypoints of earlier times do not change.
        Open-loop variants ignore the robot.
        """
        t = check_time(view.t_s)
        if not self.reacts_to_robot:
            return
        episode = self._require_reset()
        self._extend(t)
        wait = episode.wait
        if wait is not None and wait.since_s <= t < episode.schedule.end_s and wait.trigger(view):
            episode.schedule.cut_last_hold(t)
            episode.wait = None
            wait.resume(t)

    def _extend(self, t_s: float) -> None:
        """Plan until the schedule covers ``t_s``; a wait that runs out gives up there."""
        episode = self._require_reset()
        while t_s >= episode.schedule.end_s:
            wait = episode.wait
            if wait is None:
                visit = PLANNERS[self._variant](self.primitives, episode)
                if visit is not None:
                    episode.finish(visit)
            else:
                episode.wait = None
                wait.resume(None)

    def plan_until(self, t_s: float) -> None:
        """Plan now every visit up to ``t_s`` that :meth:`keypoints_at` would plan later.

        A visit is planned in one go (tens of milliseconds) when time first reaches it; a
        real-time caller (the simulated camera of a dry run) plans ahead, so that no frame
        waits for it. The keypoints stay those of planning as time goes (the operator
        draws from its own generator); a wait still open at ``t_s`` is given up there, as
        ``keypoints_at(t_s)`` would, so a caller that shows a reacting variant the robot
        plans by observing it instead.
        """
        self._extend(check_time(t_s))

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) keypoints at ``t_s`` seconds after reset (plans visits as needed)."""
        t = check_time(t_s)
        schedule = self._require_reset().schedule
        self._extend(t)
        index, s, pose = schedule.pose_at(t)
        segment = schedule.segments[index]
        if segment.delta is None:
            return self._held(index, pose, schedule).copy()
        keypoints = synthesize_skeleton(pose, schedule.body, self.primitives.floor_z_m)
        return keypoints if segment.gait is None else segment.gait.apply(keypoints, s, pose[YAW])

    def keypoints_at_times(self, times_s: Sequence[float]) -> FloatArray:
        """(N, 18, 3) keypoints at several times: :meth:`keypoints_at` of each, bit for bit.

        The poses of moving segments go through one batched skeleton evaluation (the same
        arithmetic as a single pose), which costs about as much as two single ones: for
        callers that know the times ahead (the cell simulation's frame ends).
        """
        times = [check_time(t) for t in times_s]
        schedule = self._require_reset().schedule
        self._extend(max(times, default=0.0))
        out = np.empty((len(times), len(COCO18_INDEX), 3))
        moving_rows: list[int] = []
        moving_poses: list[FloatArray] = []
        stepping: list[tuple[int, Gait, float, float]] = []
        for row, t in enumerate(times):
            index, s, pose = schedule.pose_at(t)
            segment = schedule.segments[index]
            if segment.delta is None:
                out[row] = self._held(index, pose, schedule)
            else:
                moving_rows.append(row)
                moving_poses.append(pose)
                if segment.gait is not None:
                    stepping.append((row, segment.gait, s, float(pose[YAW])))
        if moving_rows:
            out[moving_rows] = synthesize_skeleton(
                np.array(moving_poses), schedule.body, self.primitives.floor_z_m
            )
        moves: dict[int, list[tuple[int, float, float]]] = {}
        gaits: dict[int, Gait] = {}
        for row, gait, s, yaw in stepping:
            moves.setdefault(id(gait), []).append((row, s, yaw))
            gaits[id(gait)] = gait
        for key, steps in moves.items():  # each move's rows in one call
            rows, s_values, yaws = (np.array(column) for column in zip(*steps, strict=True))
            out[rows] = gaits[key].apply_many(out[rows], s_values, yaws)
        return out

    def _held(self, index: int, pose: FloatArray, schedule: Schedule) -> FloatArray:
        """Keypoints of the held pose of segment ``index`` (cached while it lasts)."""
        if self._cache is None or self._cache[0] != index:
            self._cache = (
                index,
                synthesize_skeleton(pose, schedule.body, self.primitives.floor_z_m),
            )
        return self._cache[1]

    def _require_reset(self) -> Episode:
        if self._episode is None:
            raise RuntimeError("call reset(rng) before using the operator")
        return self._episode
