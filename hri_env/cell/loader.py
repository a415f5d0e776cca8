"""Load and validate a cell file (TOML) into a :class:`~hri_env.cell.spec.CellSpec`.

Every bad value raises :class:`~hri_env.config.ConfigError` naming the file, the
dotted key and what is allowed; unknown keys are rejected. The schema is in
``docs/cell-files.md``.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import MappingProxyType
from typing import Any

from hri_env.cell.spec import (
    APPROACH_SIDES,
    JUDGE_COMMAND_MODES,
    STOP_DATA,
    TRANSITIONS,
    CameraLayout,
    CellSpec,
    HumanSpec,
    JudgeSpec,
    LayoutSpec,
    MeasuredStopping,
    ObjectsLayout,
    OperatorLayout,
    PflSpec,
    RobotSpec,
    SsmSpec,
    StopMeasurement,
    TableLayout,
    TimingSpec,
)
from hri_env.cell.tables import name_table, root_table, sub_table
from hri_env.config import Table, read_toml
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.resources import DEFAULT_CELL_PATH
from hri_env.standard.ssm import StoppingModel

EFFECTIVE_MASS_MODELS: tuple[str, ...] = ("half_moving_mass",)
"""How the PFL robot effective mass is obtained (``half_moving_mass``: M/2 + m_L)."""

_ROBOT_KEYS = (
    "full_speed_mps",
    "reduced_speed_mps",
    "reach_m",
    "moving_mass_kg",
    "payload_kg",
    "joint_acceleration_limit_radps2",
    "motion_acceleration_limit_radps2",
    "urdf",
    "keypoints",
    "moving",
    "base",
)
_SSM_KEYS = (
    "stopping_model",
    "round_to_cm",
    "intrusion_distance_m",
    "human_position_uncertainty_m",
    "robot_position_uncertainty_m",
    "stopping_time_full_s",
    "stopping_time_reduced_s",
    "deceleration_mps2",
    "full_to_reduced_m",
    "reduced_to_stop_m",
    "stop_data",
)
_ROOT_KEYS = ("robot", "human", "timing", "ssm", "pfl", "layout", "stopping_measured", "judge")
_N_JOINTS = 7


def load_cell(path: str | Path | None = None) -> CellSpec:
    """Load a cell file.

    Args:
        path: The TOML file; None loads :data:`DEFAULT_CELL_PATH`.

    Returns:
        The validated cell.

    Raises:
        ConfigError: on a missing file, a syntax error or any invalid value.
    """
    path = Path(DEFAULT_CELL_PATH if path is None else path)
    root = root_table(read_toml(path), path, _ROOT_KEYS)
    robot = _robot(sub_table(root, "robot", _ROBOT_KEYS), path)
    timing = _timing(
        sub_table(
            root,
            "timing",
            (
                "reaction_time_s",
                "computation_time_s",
                "planning_time_s",
                "grasp_dwell_s",
                "reaction_jitter_s",
            ),
        )
    )
    measured = _measured(root) if root.has("stopping_measured") else None
    return CellSpec(
        path=path,
        robot=robot,
        human=_human(sub_table(root, "human", ("speed_mps", "keypoints", "groups"))),
        timing=timing,
        ssm=_ssm(sub_table(root, "ssm", _SSM_KEYS), timing, robot, measured is not None),
        pfl=_pfl(sub_table(root, "pfl", ("contact_area_cm2", "effective_mass"))),
        layout=_layout(
            sub_table(root, "layout", ("floor_z_m", "table", "objects", "camera", "operator"))
        ),
        stopping_measured=measured,
        judge=_judge(root),
    )


def _judge(root: Table) -> JudgeSpec:
    if not root.has("judge"):
        return JudgeSpec()
    table = sub_table(root, "judge", ("commands",))
    return JudgeSpec(
        commands=table.string("commands", default="issued", choices=JUDGE_COMMAND_MODES)
    )


def _radii(table: Table, names: tuple[str, ...]) -> tuple[float, ...]:
    return tuple(table.number(name, min_value=0.0) for name in names)


def _keypoint_list(table: Table, name: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    """A non-empty list of distinct keypoint names from ``allowed``, in ``allowed`` order."""
    values = table.strings(name)
    if not values:
        raise table.error(name, f"must list at least one keypoint of {', '.join(allowed)}")
    for value in values:
        if value not in allowed:
            raise table.error(name, f"unknown keypoint '{value}'; allowed: {', '.join(allowed)}")
    if len(set(values)) != len(values):
        raise table.error(name, f"lists a keypoint twice: {values}")
    return tuple(n for n in allowed if n in values)


def _robot(table: Table, path: Path) -> RobotSpec:
    full = table.number("full_speed_mps", min_value=0.0, min_exclusive=True)
    reduced = table.number("reduced_speed_mps", min_value=0.0, min_exclusive=True)
    if reduced > full:
        raise table.error(
            "reduced_speed_mps", f"must be <= robot.full_speed_mps ({full:g}), got {reduced:g}"
        )
    accel = _joint_limits(table, "joint_acceleration_limit_radps2")
    motion = accel
    if table.has("motion_acceleration_limit_radps2"):
        motion = _joint_limits(table, "motion_acceleration_limit_radps2")
        for i, (value, stop) in enumerate(zip(motion, accel, strict=True)):
            if value < stop:
                raise table.error(
                    "motion_acceleration_limit_radps2",
                    "every value must be >= robot.joint_acceleration_limit_radps2 at the same "
                    f"joint (the stop limit), got {value:g} < {stop:g} at index {i}",
                )
    urdf = table.string("urdf")
    if not urdf.strip():
        raise table.error("urdf", "must be a non-empty path (relative to the cell file)")
    base = table.string("base", choices=ROBOT_KEYPOINTS)
    return RobotSpec(
        full_speed_mps=full,
        reduced_speed_mps=reduced,
        reach_m=table.number("reach_m", min_value=0.0, min_exclusive=True),
        moving_mass_kg=table.number("moving_mass_kg", min_value=0.0, min_exclusive=True),
        payload_kg=table.number("payload_kg", min_value=0.0),
        joint_acceleration_limit_radps2=accel,
        motion_acceleration_limit_radps2=motion,
        urdf_path=(path.parent / urdf).resolve(),
        keypoint_radius_m=_radii(sub_table(table, "keypoints", ROBOT_KEYPOINTS), ROBOT_KEYPOINTS),
        moving=_keypoint_list(table, "moving", ROBOT_KEYPOINTS),
        base=base,
    )


def _joint_limits(table: Table, key: str) -> tuple[float, ...]:
    """Seven positive per-joint values."""
    values = table.vector(key, _N_JOINTS)
    for i, value in enumerate(values):
        if value <= 0.0:
            raise table.error(key, f"every value must be > 0, got {value:g} at index {i}")
    return values


def _human(table: Table) -> HumanSpec:
    speed = table.number("speed_mps", min_value=0.0, min_exclusive=True)
    radii = _radii(sub_table(table, "keypoints", HUMAN_KEYPOINTS), HUMAN_KEYPOINTS)
    groups_table = table.table("groups", required=False)
    groups: dict[str, tuple[str, ...]] = {}
    for name in name_table(table, "groups", required=False):
        members = _keypoint_list(groups_table, name, HUMAN_KEYPOINTS)
        if name == "all" and members != HUMAN_KEYPOINTS:
            raise groups_table.error(name, "group 'all' must list every keypoint (or be omitted)")
        groups[name] = members
    groups.setdefault("all", HUMAN_KEYPOINTS)
    return HumanSpec(speed_mps=speed, keypoint_radius_m=radii, groups=MappingProxyType(groups))


def _timing(table: Table) -> TimingSpec:
    return TimingSpec(
        reaction_time_s=table.number("reaction_time_s", min_value=0.0),
        computation_time_s=table.number("computation_time_s", min_value=0.0),
        planning_time_s=table.number("planning_time_s", min_value=0.0),
        grasp_dwell_s=(
            table.number("grasp_dwell_s", min_value=0.0) if table.has("grasp_dwell_s") else 0.0
        ),
        reaction_jitter_s=(
            table.number("reaction_jitter_s", min_value=0.0)
            if table.has("reaction_jitter_s")
            else TimingSpec.reaction_jitter_s
        ),
    )


def _check_ramp(
    table: Table, key: str, time_s: float | None, speed_mps: float, decel: float
) -> None:
    """Constant deceleration: the stopping time must cover the ramp v / a."""
    if time_s is not None and time_s < speed_mps / decel:
        raise table.error(
            key,
            f"must be >= v / ssm.deceleration_mps2 = {speed_mps:g} / {decel:g} "
            f"= {speed_mps / decel:.6g} s (stopping_model 'constant_deceleration'), got {time_s:g}",
        )


def _ssm(table: Table, timing: TimingSpec, robot: RobotSpec, has_measured: bool) -> SsmSpec:
    model = StoppingModel(table.string("stopping_model", choices=[m.value for m in StoppingModel]))
    if model is StoppingModel.MEASURED and not has_measured:
        raise table.error(
            "stopping_model",
            "'measured' needs a [stopping_measured] table (hri-env characterize-stop writes one)",
        )
    decel = table.optional_number("deceleration_mps2", min_value=0.0, min_exclusive=True)
    if model is StoppingModel.CONSTANT_DECELERATION and decel is None:
        raise table.error(
            "deceleration_mps2", "required (> 0) by stopping_model 'constant_deceleration'"
        )
    stop_full = table.number("stopping_time_full_s", min_value=0.0, min_exclusive=True)
    if stop_full < timing.computation_time_s:
        raise table.error(
            "stopping_time_full_s",
            f"must be >= timing.computation_time_s ({timing.computation_time_s:g}), "
            f"got {stop_full:g}",
        )
    stop_reduced = table.optional_number(
        "stopping_time_reduced_s", min_value=0.0, min_exclusive=True
    )
    if model is StoppingModel.CONSTANT_DECELERATION and decel is not None:
        _check_ramp(table, "stopping_time_full_s", stop_full, robot.full_speed_mps, decel)
        _check_ramp(table, "stopping_time_reduced_s", stop_reduced, robot.reduced_speed_mps, decel)
    if (stop_reduced is None) == (not table.has("reduced_to_stop_m")):
        raise table.error(
            "reduced_to_stop_m",
            "give exactly one of ssm.reduced_to_stop_m (stated, > 0) "
            "and ssm.stopping_time_reduced_s (computed, > 0)",
        )
    return SsmSpec(
        stopping_model=model,
        round_to_cm=table.boolean("round_to_cm"),
        intrusion_distance_m=table.number("intrusion_distance_m", min_value=0.0),
        human_position_uncertainty_m=table.number("human_position_uncertainty_m", min_value=0.0),
        robot_position_uncertainty_m=table.number("robot_position_uncertainty_m", min_value=0.0),
        stopping_time_full_s=stop_full,
        stopping_time_reduced_s=stop_reduced,
        deceleration_mps2=decel,
        full_to_reduced_m=table.number("full_to_reduced_m", min_value=0.0, min_exclusive=True),
        reduced_to_stop_m=table.optional_number(
            "reduced_to_stop_m", min_value=0.0, min_exclusive=True
        ),
        stop_data=table.string("stop_data", default="measured", choices=STOP_DATA),
    )


def _measured(root: Table) -> MeasuredStopping:
    table = sub_table(root, "stopping_measured", (*TRANSITIONS, "source"))
    values = {}
    for name in TRANSITIONS:
        stop = sub_table(table, name, ("time_s", "distance_m"))
        values[name] = StopMeasurement(
            time_s=stop.number("time_s", min_value=0.0, min_exclusive=True),
            distance_m=stop.number("distance_m", min_value=0.0),
        )
    return MeasuredStopping(**values, source=table.string("source", default=""))


def _pfl(table: Table) -> PflSpec:
    return PflSpec(
        contact_area_cm2=table.number("contact_area_cm2", min_value=0.0, min_exclusive=True),
        effective_mass=table.string("effective_mass", choices=EFFECTIVE_MASS_MODELS),
    )


def _point(table: Table, key: str, value: Any, length: int) -> tuple[float, ...]:
    ok = isinstance(value, list) and len(value) == length
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok or not all(math.isfinite(v) for v in value):
        raise table.error(key, f"must be a list of {length} finite numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _inside(point: tuple[float, ...], table_layout: TableLayout) -> bool:
    (x0, x1), (y0, y1) = table_layout.x_range_m, table_layout.y_range_m
    return x0 <= point[0] <= x1 and y0 <= point[1] <= y1


def _layout(table: Table) -> LayoutSpec:
    floor = table.number("floor_z_m")
    if floor >= 0.0:
        raise table.error("floor_z_m", f"must be < 0 (below the table top at z = 0), got {floor:g}")
    t = sub_table(table, "table", ("center_xy_m", "size_xy_m"))
    size = t.vector("size_xy_m", 2)
    if min(size) <= 0.0:
        raise t.error("size_xy_m", f"both sizes must be > 0, got {list(size)}")
    table_layout = TableLayout(center_xy_m=t.vector("center_xy_m", 2), size_xy_m=size)
    if not _inside((0.0, 0.0), table_layout):
        raise t.error("center_xy_m", "the table must hold the robot base (x = y = 0)")
    return LayoutSpec(
        floor_z_m=floor,
        table=table_layout,
        objects=_objects(sub_table(table, "objects", ("positions_m", "size_m")), table_layout),
        camera=_camera(sub_table(table, "camera", ("position_m", "look_at_m"))),
        operator=_operator(
            sub_table(
                table,
                "operator",
                (
                    "standby_xy_m",
                    "standby_radius_m",
                    "approach_side",
                    "height_min_m",
                    "height_max_m",
                ),
            ),
            table_layout,
        ),
    )


def _objects(table: Table, table_layout: TableLayout) -> ObjectsLayout:
    raw = table.raw("positions_m")
    if not isinstance(raw, list) or len(raw) != 2:
        raise table.error(
            "positions_m",
            f"must list the 2 task objects as [x, y, z] points (the pick-and-place task "
            f"moves between two), got {raw!r}",
        )
    positions = []
    for i, value in enumerate(raw):
        point = _point(table, f"positions_m[{i}]", value, 3)
        if not _inside(point, table_layout) or point[2] < 0.0:
            raise table.error(
                f"positions_m[{i}]",
                f"must lie on the table (x, y inside it, z >= 0), got {list(point)}",
            )
        positions.append(point)
    return ObjectsLayout(
        positions_m=tuple(positions),
        size_m=table.number("size_m", min_value=0.0, min_exclusive=True),
    )


def _camera(table: Table) -> CameraLayout:
    position = table.vector("position_m", 3)
    look_at = table.vector("look_at_m", 3)
    if math.dist(position, look_at) < 1e-6:
        raise table.error(
            "look_at_m", f"must differ from layout.camera.position_m, got {list(look_at)}"
        )
    return CameraLayout(position_m=position, look_at_m=look_at)


def _operator(table: Table, table_layout: TableLayout) -> OperatorLayout:
    standby = table.vector("standby_xy_m", 2)
    radius = table.number("standby_radius_m", min_value=0.0)
    (x0, x1), (y0, y1) = table_layout.x_range_m, table_layout.y_range_m
    gap = math.hypot(
        max(x0 - standby[0], 0.0, standby[0] - x1), max(y0 - standby[1], 0.0, standby[1] - y1)
    )
    if gap <= radius:
        raise table.error(
            "standby_xy_m",
            f"the standby area (radius {radius:g} m) must lie off the table, got {list(standby)}",
        )
    height_min = table.number("height_min_m", min_value=0.5, max_value=2.5)
    height_max = table.number("height_max_m", min_value=0.5, max_value=2.5)
    if height_max < height_min:
        raise table.error(
            "height_max_m",
            f"must be >= layout.operator.height_min_m ({height_min:g}), got {height_max:g}",
        )
    return OperatorLayout(
        standby_xy_m=standby,
        standby_radius_m=radius,
        approach_side=table.string("approach_side", choices=APPROACH_SIDES),
        height_min_m=height_min,
        height_max_m=height_max,
    )
