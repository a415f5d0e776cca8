"""The dynamic SSM policy: a continuous speed override from the protective separation.

The method's rule policies compare distances with thresholds derived once, from
worst-case constants (human speed 1.6 m/s, the robot's stop from full speed). This
policy computes the ISO/TS 15066 protective separation every frame instead, from what
the observation says now (the method's "future work"):

- the robot's own stop, per override it might follow (``stop_time_s``, ``stop_travel_m``:
  reaction, planning and the executor's category-2 stop, bounded as the judge bounds it);
- each keypoint pair's measured closing speed, split into the robot's share and the
  human's (``robot_closing_speed_mps``);
- the PFL limit of the body region each human keypoint stands for.

For each override level of :data:`~hri_env.observation.OVERRIDE_LEVELS` and each pair
(human keypoint i, robot keypoint j) of a visible keypoint or a lost one that may be near
(its row holds the worst point of its set and the speed the set grows at, envs of version
3) the level is admissible when

- SSM: ``d_ij - h_i - r_j - margin - max(closing_ij, 0) * lookahead >= S_ij`` with
  ``S_ij = max(ISO 13855's K T, v_h T) + R_j + C + Z_d + Z_r`` (T, R_j the stop time and
  keypoint travel at that level, v_h the human's approach speed, h and r the cell's
  compensation radii), or
- PFL: the relative speed toward the part, ``level' * v_robot + v_h``, stays within its
  region's transient limit (``level'`` the larger of the level and the robot's current
  speed fraction, ``v_robot`` the cell's full speed; 0 for the base, which does not
  move). The head's limit is 0, so near the head only SSM admits motion.

The override is the fastest admissible level (a stop is always admissible), held for
``hold_time_s`` before a faster one applies. The discrete variant (``action =
"discrete"``) gives the fastest regime not faster than that override. Non-finite values
on a counted row (a NaN distance counts), or unknown stop data (the worst case of the
boxes), give a stop.

Example:
    >>> from hri_env.cell import load_cell
    >>> from hri_env.observation import StopData, make_observation
    >>> policy = DynamicSSMPolicy(load_dynamic_spec("ssm_dynamic"), load_cell())
    >>> robot = np.zeros((9, 3)); robot[:, 2] = np.linspace(0.0, 1.2, 9)
    >>> stop = StopData(np.linspace(0.1, 0.5, 11), np.outer(np.linspace(0, 0.12, 11), np.ones(9)))
    >>> far = np.full((12, 3), np.nan)  # nobody seen: full speed
    >>> policy.act(make_observation(far, far, robot, np.zeros((9, 3)), 1.0, 0.0, stop))
    1.0
    >>> near = np.tile([0.5, 0.0, 1.2], (12, 1))  # every keypoint 0.5 m from the flange
    >>> still = np.zeros((12, 3))
    >>> policy.act(make_observation(near, still, robot, np.zeros((9, 3)), 1.0, 0.1, stop))
    0.0
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np

from hri_env.cell import CellSpec
from hri_env.cell.pfl import effective_mass_kg
from hri_env.cell.tables import root_table
from hri_env.config import ConfigError
from hri_env.keypoints import HUMAN_KEYPOINTS
from hri_env.observation import (
    COLUMNS,
    DISTANCE_SENTINEL_M,
    MAX_STOP_TIME_S,
    OVERRIDE_LEVELS,
    PAIR_SHAPE,
    STOP_SHAPE,
    Observation,
    observation_values,
)
from hri_env.policies.spec import read_policy_file
from hri_env.robot.command import ActionKind, SpeedCommand, regime_within
from hri_env.standard.pfl import max_relative_speed
from hri_env.standard.ssm import iso13855_separation_m
from hri_env.type_aliases import BoolArray, FloatArray

KEYPOINT_REGIONS: dict[str, tuple[str, ...]] = {
    "nose": ("face",),
    "neck": ("neck", "chest"),
    "r_shoulder": ("upper_arm", "back_shoulders", "chest"),
    "r_elbow": ("upper_arm", "lower_arm"),
    "r_wrist": ("lower_arm", "hand"),
    "l_shoulder": ("upper_arm", "back_shoulders", "chest"),
    "l_elbow": ("upper_arm", "lower_arm"),
    "l_wrist": ("lower_arm", "hand"),
    "r_eye": ("face",),
    "l_eye": ("face",),
    "r_ear": ("skull_forehead", "face"),
    "l_ear": ("skull_forehead", "face"),
}
"""The ISO/TS 15066 regions a human keypoint's sphere reaches; its PFL limit is their
smallest. The face is the head keypoints' (nose, eyes, ears): where it is near, they are."""

_ROOT_KEYS = (
    "name",
    "kind",
    "description",
    "action",
    "hold_time_s",
    "margin_m",
    "lookahead_s",
    "pfl",
)


@dataclass(frozen=True)
class DynamicSSMSpec:
    """A ``kind = "ssm_dynamic"`` policy file.

    Attributes:
        name: Policy name (defaults to the file's stem).
        description: One line for tables and reports.
        action: ``continuous`` (an override) or ``discrete`` (a regime).
        hold_time_s: How long a faster override must be admissible before it applies.
        margin_m: Subtracted from every observed separation (sensor noise, radii).
        lookahead_s: The observed closing speed is projected this far ahead (the
            observation's age plus the time to the next decision).
        pfl: Whether PFL may admit motion where SSM does not.
        path: The file it was loaded from.
    """

    name: str
    description: str
    action: ActionKind
    hold_time_s: float
    margin_m: float
    lookahead_s: float
    pfl: bool
    path: Path


def load_dynamic_spec(name_or_path: str | Path) -> DynamicSSMSpec:
    """Load and validate a dynamic SSM policy file.

    Raises:
        ValueError: for an unknown bare name.
        ConfigError: for an invalid file (names the key and what is allowed).
    """
    path, data, suffix = read_policy_file(name_or_path)
    root = root_table(data, path, _ROOT_KEYS)
    if root.string("kind") != "ssm_dynamic":
        raise ConfigError(path, "kind", "must be 'ssm_dynamic' for a dynamic SSM policy")
    return DynamicSSMSpec(
        name=root.string("name", default=path.stem) + suffix,
        description=root.string("description", default=""),
        action=ActionKind(root.string("action", "continuous", choices=tuple(ActionKind))),
        hold_time_s=root.number("hold_time_s", 0.5, min_value=0.0),
        margin_m=root.number("margin_m", 0.05, min_value=0.0),
        lookahead_s=root.number("lookahead_s", 0.1, min_value=0.0),
        pfl=root.boolean("pfl", True),
        path=path,
    )


class WindowMinimum:
    """The smallest value fed over the last ``window_s`` seconds (a monotone queue).

    A lower value applies at once; a higher one only once every value below it has aged
    out of the window, i.e. after it has held for ``window_s``.

    Example:
        >>> hold = WindowMinimum(0.5)
        >>> [hold.update(v, t) for v, t in ((1.0, 0.0), (0.2, 0.1), (1.0, 0.2), (1.0, 0.7))]
        [1.0, 0.2, 0.2, 1.0]
    """

    def __init__(self, window_s: float) -> None:
        if not (math.isfinite(window_s) and window_s >= 0.0):
            raise ValueError(f"window_s must be a finite number >= 0, got {window_s!r}")
        self.window_s = float(window_s)
        self.reset()

    def reset(self) -> None:
        """Forget every value."""
        self._queue: deque[tuple[float, float]] = deque()
        self._last_time_s = -math.inf

    def update(self, value: float, time_s: float) -> float:
        """Feed ``value`` at ``time_s`` and return the minimum over the window.

        Raises:
            ValueError: If ``time_s`` is not finite or went back.
        """
        if not math.isfinite(time_s) or time_s < self._last_time_s:
            raise ValueError(
                f"time_s must be finite and not go back (from {self._last_time_s:g} s to "
                f"{time_s!r} s); call reset() at the start of every episode"
            )
        self._last_time_s = time_s
        queue = self._queue
        while queue and queue[-1][1] >= value:
            queue.pop()
        queue.append((time_s, value))
        while queue[0][0] < time_s - self.window_s - 1e-9:
            queue.popleft()
        return queue[0][1]


class DynamicSSMPolicy:
    """Speed override from the protective separation of every observed pair (module doc).

    Args:
        spec: The policy file.
        cell: The cell: compensation radii, C + Z_d + Z_r, the PFL body model's limits at
            the cell's effective mass, the full and reduced speeds.
    """

    def __init__(self, spec: DynamicSSMSpec, cell: CellSpec) -> None:
        self.name = spec.name
        self.spec = spec
        self.action_kind = spec.action
        self.reduced_fraction = cell.robot.reduced_speed_mps / cell.robot.full_speed_mps
        self._levels = np.array(OVERRIDE_LEVELS)
        radii = cell.human.radii_m[:, None] + cell.robot.radii_m[None, :]
        self._slack_m = radii + spec.margin_m
        ssm = cell.ssm
        self._constant_m = (
            ssm.intrusion_distance_m
            + ssm.human_position_uncertainty_m
            + ssm.robot_position_uncertainty_m
        )
        mass = effective_mass_kg(cell)
        area = cell.pfl.contact_area_cm2
        limit = {
            name: min(max_relative_speed(r, mass, area).max_relative_speed_mps for r in regions)
            for name, regions in KEYPOINT_REGIONS.items()
        }
        self.pfl_limit_mps = np.array([limit[name] for name in HUMAN_KEYPOINTS])
        """(12,) the transient contact limit each human keypoint stands for."""
        moves = np.array([name != "base" for name in COLUMNS], dtype=np.float64)
        self._robot_speed_mps = cell.robot.full_speed_mps * moves  # (9,)
        self._hold = WindowMinimum(spec.hold_time_s)

    def reset(self, seed: int | None = None) -> None:
        """Forget the held overrides; ``seed`` is ignored."""
        self._hold.reset()

    def override(self, observation: Observation) -> float:
        """The fastest admissible override for one observation, before the hold.

        Raises:
            ValueError: If the observation lacks a key or has a wrong shape.
        """
        distance, visible, closing, robot_closing, stop_time, travel, fraction = _unpack(
            observation
        )
        # Rows that count: visible ones, and lost ones that may be near (below the sentinel,
        # or NaN: unknown is near).
        counted = visible | ~(distance >= DISTANCE_SENTINEL_M).all(axis=1)
        if not counted.any():
            return 1.0
        rows = np.nonzero(counted)[0]
        pairs = (distance[rows], closing[rows], robot_closing[rows])
        if not all(np.isfinite(p).all() for p in pairs) or (stop_time >= MAX_STOP_TIME_S).any():
            return 0.0
        d, approach, robot_share = pairs
        spec = self.spec
        surface = d - self._slack_m[rows] - np.maximum(approach, 0.0) * spec.lookahead_s
        human_mps = np.maximum(approach - robot_share, 0.0)  # (n, 9)
        rest = travel[:, None, :] + self._constant_m  # (L, 1, 9)
        time = stop_time[:, None, None]
        required = np.maximum(
            iso13855_separation_m(time, rest), human_mps[None] * time + rest
        )  # (L, n, 9)
        admissible = surface[None] >= required
        if spec.pfl:
            robot = np.maximum(self._levels, fraction)[:, None, None] * self._robot_speed_mps
            relative = robot + human_mps[None]
            admissible |= relative <= self.pfl_limit_mps[rows][None, :, None]
        ok = cast(BoolArray, admissible.reshape(len(self._levels), -1).all(axis=1))  # (levels,)
        ok[0] = True
        return float(self._levels[np.nonzero(ok)[0][-1]])

    def act(self, observation: Observation) -> SpeedCommand:
        """The held override (continuous) or the fastest regime within it (discrete)."""
        override = self.override(observation)
        if "time_s" not in observation:
            raise ValueError("observation lacks key 'time_s'")
        time = np.asarray(observation["time_s"]).reshape(-1)
        if time.size != 1:
            raise ValueError(f"observation time_s must hold one value, got shape {time.shape}")
        applied = self._hold.update(override, float(time[0]))
        if self.action_kind is ActionKind.DISCRETE:
            return regime_within(applied, self.reduced_fraction)
        return applied

    def __repr__(self) -> str:
        return (
            f"DynamicSSMPolicy({self.name!r}, {self.action_kind.value}, hold_time_s="
            f"{self.spec.hold_time_s:g}, margin_m={self.spec.margin_m:g}, "
            f"lookahead_s={self.spec.lookahead_s:g})"
        )


def _unpack(
    observation: Observation,
) -> tuple[FloatArray, BoolArray, FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """The arrays the policy reads, reshaped and checked."""
    shapes = {
        "distances_m": (PAIR_SHAPE[0] * PAIR_SHAPE[1],),
        "visible": PAIR_SHAPE[:1],
        "closing_speed_mps": (PAIR_SHAPE[0] * PAIR_SHAPE[1],),
        "robot_closing_speed_mps": (PAIR_SHAPE[0] * PAIR_SHAPE[1],),
        "stop_time_s": STOP_SHAPE[:1],
        "stop_travel_m": (STOP_SHAPE[0] * STOP_SHAPE[1],),
        "robot_speed_fraction": (1,),
    }
    values = observation_values(observation, shapes, "ssm_dynamic")
    distance, visible, closing, robot_closing, stop_time, travel, fraction_array = values.values()
    fraction = float(fraction_array[0])  # NaN reads as full speed (the worst case)
    stop_time = stop_time.astype(np.float64)
    travel = travel.astype(np.float64).reshape(STOP_SHAPE)
    if not (np.isfinite(stop_time).all() and np.isfinite(travel).all()):
        stop_time = np.full(STOP_SHAPE[:1], MAX_STOP_TIME_S)  # unknown: the worst case
    return (
        distance.astype(np.float64).reshape(PAIR_SHAPE),
        visible.astype(bool),
        closing.astype(np.float64).reshape(PAIR_SHAPE),
        robot_closing.astype(np.float64).reshape(PAIR_SHAPE),
        stop_time,
        travel,
        1.0 if math.isnan(fraction) else min(max(fraction, 0.0), 1.0),
    )
