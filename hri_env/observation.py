"""The observation every policy sees, in simulation and on hardware alike.

An observation is a dict of numpy arrays (the Gymnasium ``Dict`` space below):

- ``distances_m`` (108,) float32: the 12 x 9 matrix of distances between each
  observed human keypoint (rows, :data:`~hri_env.keypoints.HUMAN_KEYPOINTS`) and
  each robot keypoint (columns, :data:`~hri_env.keypoints.ROBOT_KEYPOINTS`),
  flattened row-major (``pair_matrix`` gives the (12, 9) view); rows of
  keypoints that are not visible hold :data:`DISTANCE_SENTINEL_M`.
- ``visible`` (12,) int8: 1 where the human keypoint is currently tracked.
- ``closing_speed_mps`` (108,) float32: rate at which each pair's distance
  shrinks (positive = approaching), same layout; 0 where not visible.

The pair matrices are flat because stable-baselines3's policies (and its env
checker) expect 1-D vectors; the layout is fixed and named in the env metadata.
- ``robot_closing_speed_mps`` (108,) float32: the robot's share of each
  pair's closing speed (its keypoint's velocity toward the human keypoint);
  ``closing_speed_mps - robot_closing_speed_mps`` is the human's share.
- ``robot_speed_fraction`` (1,) float32: the executor's path speed as a
  fraction of the full-speed path speed at the current path point.
- ``stop_time_s`` (11,) float32: for each override of :data:`OVERRIDE_LEVELS`,
  a bound on the time until the robot is at rest if a stop is triggered now and
  the robot follows that override until the stop begins (reaction, planning and
  the executor's category-2 stop: :class:`~hri_env.robot.stop_bound.StopBound`).
- ``stop_travel_m`` (99,) float32: (11, 9) row-major, the matching bound on the
  path of the robot's surface near each robot keypoint until then.
- ``time_s`` (1,) float32: seconds since reset (policies use it for hold times).
- ``keypoint_age_s`` (12,) float32: seconds since each human keypoint was last measured
  (the box's top when never).

A keypoint the tracker has lost is not "nobody there" (:class:`WorstPoints`): its rows
hold the distance to the worst (closest) point of the set it may be in, and its closing
speed the speed that set grows at plus the robot's share toward that point; ``visible``
stays 0. Rows of keypoints never measured, or of a person gone
(:mod:`hri_env.perception.lost_keypoints`), hold the sentinel.

Where the stop data is unknown (:meth:`StopData.unknown`), both hold the
largest values of their boxes: a policy reading them assumes the worst.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hri_env.arrays import stack_rows
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS

DISTANCE_SENTINEL_M = 10.0
"""Distance reported for a keypoint that is not visible (beyond the sensor's range)."""

MAX_CLOSING_SPEED_MPS = 20.0
"""Bound of the closing-speed box; estimates beyond it are clipped."""

MAX_TIME_S = 1.0e6
"""Bound of the time box (about 11.5 days)."""

MAX_STOP_TIME_S = 10.0
"""Bound of the stop-time box; also the value of an unknown stop time."""

MAX_STOP_TRAVEL_M = 10.0
"""Bound of the stop-travel box; also the value of an unknown travel."""

OVERRIDE_LEVELS: tuple[float, ...] = tuple(round(0.1 * k, 1) for k in range(11))
"""The speed overrides the stop data is given for: 0.0, 0.1, ..., 1.0."""

_TINY_M = 1e-300

ROWS: tuple[str, ...] = HUMAN_KEYPOINTS
COLUMNS: tuple[str, ...] = ROBOT_KEYPOINTS

Observation = dict[str, NDArray]

AGE_KEY = "keypoint_age_s"
"""The key of the keypoints' ages (envs of version 3 and later)."""

PAIR_SHAPE: tuple[int, int] = (len(ROWS), len(COLUMNS))

STOP_SHAPE: tuple[int, int] = (len(OVERRIDE_LEVELS), len(COLUMNS))

STOP_KEYS: tuple[str, ...] = ("stop_time_s", "stop_travel_m")
"""The keys that hold the stop data."""

ROBOT_MOTION_KEYS: tuple[str, ...] = ("closing_speed_mps", "robot_closing_speed_mps")
"""The keys that depend on the robot keypoints' velocities."""


@dataclass(frozen=True, eq=False)
class WorstPoints:
    """The worst point of each lost human keypoint's set, per robot keypoint.

    Attributes:
        distance_m: (12, 9) distance from each robot keypoint to the set's closest point;
            NaN on rows that are not lost (tracked, never measured, or gone).
        offset_m: (12, 9, 3) vector from the robot keypoint to that point (zero where the
            robot keypoint is inside the set); NaN like ``distance_m``.
        lost: (12,) rows that hold a set.
        growth_mps: (12,) speed at which each row's set grows (its approach speed).
    """

    distance_m: NDArray
    offset_m: NDArray
    lost: NDArray[np.bool_]
    growth_mps: NDArray


@dataclass(frozen=True)
class StopData:
    """What the robot still does if a stop is triggered now, per override it follows until then.

    Attributes:
        time_s: (11,) bound on the time until rest, per :data:`OVERRIDE_LEVELS` entry.
        travel_m: (11, 9) bound on the path of the robot's surface near each robot
            keypoint (``COLUMNS``) until rest.
    """

    time_s: NDArray
    travel_m: NDArray

    def __post_init__(self) -> None:
        time = np.asarray(self.time_s, dtype=np.float64)
        travel = np.asarray(self.travel_m, dtype=np.float64)
        if time.shape != STOP_SHAPE[:1] or travel.shape != STOP_SHAPE:
            raise ValueError(
                f"StopData needs time_s {STOP_SHAPE[:1]} and travel_m {STOP_SHAPE}, "
                f"got {time.shape} and {travel.shape}"
            )
        time, travel = clamped_stop_data(time, travel)
        object.__setattr__(self, "time_s", time)
        object.__setattr__(self, "travel_m", travel)

    @classmethod
    def unknown(cls) -> StopData:
        """The worst case the boxes hold: the policy must assume the robot cannot stop."""
        return cls(np.full(STOP_SHAPE[0], MAX_STOP_TIME_S), np.full(STOP_SHAPE, MAX_STOP_TRAVEL_M))


def observation_values(
    observation: Mapping[str, ArrayLike], shapes: Mapping[str, tuple[int, ...]], needed_by: str
) -> dict[str, NDArray]:
    """The observation's values of ``shapes``' keys, in that order, each of its shape.

    Raises:
        ValueError: If a key is missing or a value has another shape (``needed_by``: who
            reads it, for the message).
    """
    values = {}
    for key, shape in shapes.items():
        if key not in observation:
            raise ValueError(f"observation lacks key {key!r} that {needed_by} needs")
        value = np.asarray(observation[key])
        if value.shape != shape:
            raise ValueError(f"observation {key} must have shape {shape}, got {value.shape}")
        values[key] = value
    return values


def pair_matrix(values: NDArray) -> NDArray:
    """The (12, 9) view of a flat pair vector (``distances_m``, ``closing_speed_mps``)."""
    return np.asarray(values).reshape(PAIR_SHAPE)


def closest_pair(
    distances_m: NDArray, visible: NDArray, watched: NDArray | None = None
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
    """The closest visible (and watched) keypoint pair of each observation, batched.

    The one place where "the closest observed pair" is computed: the env's info, the
    benchmark's timelines and ``hri-env simulate`` use it.

    Args:
        distances_m: (..., 108) flat or (..., 12, 9) pair distances (``distances_m``).
        visible: (..., 12) the ``visible`` mask.
        watched: Optional (12, 9) mask of the pairs that count (a policy's rules).

    Returns:
        The distance (inf where no pair counts), and the human and robot keypoint
        indices of the pair (-1 there), each of the leading shape.

    Example:
        >>> d = np.full(PAIR_SHAPE, 5.0); d[3, 2] = 1.5; d[0, 0] = 0.5
        >>> seen = np.ones(12); seen[0] = 0
        >>> closest_pair(d, seen)
        (array(1.5), array(3), array(2))
    """
    from hri_env.observation_kernel import closest  # numba: never loaded by a parser

    distance = np.asarray(distances_m, dtype=np.float64)
    lead = distance.shape[: -1 if distance.shape[-1] == PAIR_SHAPE[0] * PAIR_SHAPE[1] else -2]
    distance = distance.reshape((-1, *PAIR_SHAPE))
    counts = np.asarray(visible, dtype=bool).reshape((-1, PAIR_SHAPE[0]))[..., :, None]
    if watched is not None:
        counts = counts & np.asarray(watched, dtype=bool)
    counts = np.ascontiguousarray(np.broadcast_to(counts, distance.shape))
    rows = len(distance)
    best = np.empty(rows)
    human = np.empty(rows, dtype=np.intp)
    robot = np.empty(rows, dtype=np.intp)
    closest(distance, counts, best, human, robot)
    return best.reshape(lead), human.reshape(lead), robot.reshape(lead)


ClosestPair = tuple[float, int, int]
"""A closest observed pair: its distance (inf: none), human and robot keypoint index (-1)."""


def closest_pairs(batch: Observation) -> list[ClosestPair]:
    """The closest visible pair of each row of a batch of observations (:func:`closest_pair`)."""
    distance, human, robot = closest_pair(batch["distances_m"], batch["visible"])
    return list(zip(distance.tolist(), human.tolist(), robot.tolist(), strict=True))


def observation_space() -> gym.spaces.Dict:
    """The Gymnasium space of :func:`make_observation`'s result (given the ages)."""
    n_h, n_r = len(ROWS), len(COLUMNS)
    return gym.spaces.Dict(
        {
            "distances_m": gym.spaces.Box(0.0, DISTANCE_SENTINEL_M, (n_h * n_r,), np.float32),
            "visible": gym.spaces.MultiBinary(n_h),
            "closing_speed_mps": gym.spaces.Box(
                -MAX_CLOSING_SPEED_MPS, MAX_CLOSING_SPEED_MPS, (n_h * n_r,), np.float32
            ),
            "robot_closing_speed_mps": gym.spaces.Box(
                -MAX_CLOSING_SPEED_MPS, MAX_CLOSING_SPEED_MPS, (n_h * n_r,), np.float32
            ),
            "robot_speed_fraction": gym.spaces.Box(0.0, 1.0, (1,), np.float32),
            "stop_time_s": gym.spaces.Box(0.0, MAX_STOP_TIME_S, STOP_SHAPE[:1], np.float32),
            "stop_travel_m": gym.spaces.Box(
                0.0, MAX_STOP_TRAVEL_M, (STOP_SHAPE[0] * STOP_SHAPE[1],), np.float32
            ),
            "time_s": gym.spaces.Box(0.0, MAX_TIME_S, (1,), np.float32),
            AGE_KEY: gym.spaces.Box(0.0, MAX_TIME_S, (n_h,), np.float32),
        }
    )


def make_observation(
    human_positions_m: NDArray,
    human_velocities_mps: NDArray,
    robot_positions_m: NDArray,
    robot_velocities_mps: NDArray,
    robot_speed_fraction: float,
    time_s: float,
    stop: StopData | None = None,
    lost: WorstPoints | None = None,
    age_s: NDArray | None = None,
) -> Observation:
    """Build an observation from keypoints in the robot base frame.

    Args:
        human_positions_m: (12, 3) observed human keypoints in ``ROWS`` order;
            a row with any NaN counts as not visible.
        human_velocities_mps: (12, 3) their velocity estimates (NaN allowed where
            not visible; a visible keypoint with a NaN velocity gets zero velocity).
        robot_positions_m: (9, 3) robot keypoints in ``COLUMNS`` order.
        robot_velocities_mps: (9, 3) their velocities.
        robot_speed_fraction: Current path speed over the full-speed path speed.
        time_s: Seconds since reset.
        stop: The robot's stop data now; None: unknown (:meth:`StopData.unknown`).
        lost: The worst points of the lost keypoints' sets (their rows replace the
            sentinel); None: no sets (a keypoint that is not visible holds the sentinel).
        age_s: (12,) seconds since each keypoint was measured (``keypoint_age_s``);
            None: the observation has no such key (the envs, the benchmark and deploy
            always give both).

    Returns:
        The observation dict, every value inside :func:`observation_space`.

    Raises:
        ValueError: on wrong shapes or non-finite robot state.
    """
    human_p = np.asarray(human_positions_m, dtype=np.float64)
    human_v = np.asarray(human_velocities_mps, dtype=np.float64)
    robot_p = np.asarray(robot_positions_m, dtype=np.float64)
    robot_v = np.asarray(robot_velocities_mps, dtype=np.float64)
    n_h, n_r = len(ROWS), len(COLUMNS)
    for name, arr, rows in (
        ("human_positions_m", human_p, n_h),
        ("human_velocities_mps", human_v, n_h),
        ("robot_positions_m", robot_p, n_r),
        ("robot_velocities_mps", robot_v, n_r),
    ):
        if arr.shape != (rows, 3):
            raise ValueError(f"{name} must have shape ({rows}, 3), got {arr.shape}")
    stop = _UNKNOWN_STOP if stop is None else stop
    batch = observations_of(
        human_p[None],
        human_v[None],
        robot_p[None],
        robot_v[None],
        [float(robot_speed_fraction)],
        [float(time_s)],
        stop.time_s[None],
        stop.travel_m[None],
        [lost],
        None if age_s is None else np.asarray(age_s, dtype=np.float64)[None],
    )
    return observation_row(batch, 0)


def observation_row(batch: Observation, row: int) -> Observation:
    """Row ``row`` of a batch of observations (:func:`observations_of`): views of its arrays."""
    return {key: value[row] for key, value in batch.items()}


def observations_of(
    human_positions_m: NDArray,
    human_velocities_mps: NDArray,
    robot_positions_m: NDArray,
    robot_velocities_mps: NDArray,
    robot_speed_fraction: Sequence[float],
    time_s: Sequence[float],
    stop_time_s: NDArray,
    stop_travel_m: NDArray,
    lost: Sequence[WorstPoints | None],
    age_s: NDArray | None,
) -> Observation:
    """:func:`make_observation` of N cells in one call: each value an (N, ...) array.

    Row i is, to the last bit, :func:`make_observation` of row i of every argument (which
    is this batch's N = 1 case). The arguments are as there with a leading cell axis (the
    fractions and times as floats), their shapes unchecked (the caller's: a simulation's
    frames); the stop data as :meth:`~hri_env.robot.stop_bound.StopBound.stop_data_many`
    gives them, (N, 11) times and (N, 11, 9) travels, already in their boxes
    (:func:`clamped_stop_data`, or a :class:`StopData`'s).

    Raises:
        ValueError: On non-finite robot keypoints.
    """
    from hri_env.observation_kernel import pairs  # numba: never loaded by a parser

    robot_p = np.asarray(robot_positions_m, dtype=np.float64)
    robot_v = np.asarray(robot_velocities_mps, dtype=np.float64)
    if not math.isfinite(robot_p.sum() + robot_v.sum()):  # NaN or inf anywhere
        raise ValueError("robot keypoint positions and velocities must be finite")
    cells, n_pairs = len(robot_p), len(ROWS) * len(COLUMNS)
    visible = np.empty((cells, len(ROWS)), dtype=np.bool_)
    distance = np.empty((cells, n_pairs), dtype=np.float32)
    closing = np.empty((cells, n_pairs), dtype=np.float32)
    robot_share = np.empty((cells, n_pairs), dtype=np.float32)
    pairs(
        np.asarray(human_positions_m, dtype=np.float64),
        np.asarray(human_velocities_mps, dtype=np.float64),
        robot_p,
        robot_v,
        DISTANCE_SENTINEL_M,
        MAX_CLOSING_SPEED_MPS,
        _TINY_M,
        visible,
        distance,
        closing,
        robot_share,
    )
    sets = [(i, points) for i, points in enumerate(lost) if points and points.lost.any()]
    if sets:
        _write_lost_rows(sets, robot_v, distance, closing, robot_share)
    observation: Observation = {
        "distances_m": distance,
        "visible": visible.astype(np.int8),
        "closing_speed_mps": closing,
        "robot_closing_speed_mps": robot_share,
        "robot_speed_fraction": _clamped_column(robot_speed_fraction, 1.0),
        "stop_time_s": np.asarray(stop_time_s).astype(np.float32),
        "stop_travel_m": np.asarray(stop_travel_m).astype(np.float32).reshape(cells, -1),
        "time_s": _clamped_column(time_s, MAX_TIME_S),
    }
    if age_s is not None:
        age = np.fmin(np.asarray(age_s, dtype=np.float64), MAX_TIME_S)  # NaN: the top too
        observation[AGE_KEY] = np.maximum(age, 0.0).astype(np.float32)
    return observation


def _write_lost_rows(
    sets: list[tuple[int, WorstPoints]],
    robot_v: NDArray,
    distance: NDArray,
    closing: NDArray,
    robot_share: NDArray,
) -> None:
    """Overwrite the pair rows of the lost keypoints of the cells ``sets`` names."""
    from hri_env.observation_kernel import lost_rows  # numba: never loaded by a parser

    every = len(sets) == len(distance)
    cells = [i for i, _ in sets]
    points = [points for _, points in sets]
    rows = (distance, closing, robot_share)
    if not every:
        rows = (distance[cells], closing[cells], robot_share[cells])
    lost_rows(
        stack_rows([np.asarray(p.lost, dtype=np.bool_) for p in points]),
        stack_rows([np.asarray(p.offset_m, dtype=np.float64) for p in points]),
        stack_rows([np.asarray(p.distance_m, dtype=np.float64) for p in points]),
        stack_rows([np.asarray(p.growth_mps, dtype=np.float64) for p in points]),
        robot_v if every else robot_v[cells],
        DISTANCE_SENTINEL_M,
        MAX_CLOSING_SPEED_MPS,
        *rows,
    )
    if not every:
        distance[cells], closing[cells], robot_share[cells] = rows


def clamped_stop_data(time_s: ArrayLike, travel_m: ArrayLike) -> tuple[NDArray, NDArray]:
    """Stop times and travels (of any leading shape) clamped to their boxes.

    Raises:
        ValueError: If any is not finite.
    """
    time = np.asarray(time_s, dtype=np.float64)
    travel = np.asarray(travel_m, dtype=np.float64)
    if not (np.isfinite(time).all() and np.isfinite(travel).all()):
        raise ValueError("StopData must be finite")
    # The ufuncs, not np.clip: this runs on every decision, and np.clip's wrapper costs more.
    return (
        np.minimum(np.maximum(time, 0.0), MAX_STOP_TIME_S),
        np.minimum(np.maximum(travel, 0.0), MAX_STOP_TRAVEL_M),
    )


def _clamped_column(values: Sequence[float], top: float) -> NDArray:
    """(N, 1) float32 of ``min(max(v, 0.0), top)`` of each value (Python's, which keeps -0.0)."""
    return np.array([[min(max(value, 0.0), top)] for value in values], dtype=np.float32)


_UNKNOWN_STOP = StopData.unknown()
