"""Rule policies: the method's scenarios, built from policy files.

Each step, a regime is *triggered* when a human keypoint i of one of its rules is strictly
closer than the pair threshold T[i, j] to one of the rule's robot keypoints j: a visible
keypoint by its distance, a lost one (envs of version 3) by the distance to the worst point
of the set it may be in (``on_missing = "worst"``, the default). The
most restrictive triggered regime is the target, the policy's default regime when nothing
triggers. A :class:`ReleaseFilter` then lets a more restrictive target act at once and a
less restrictive one only after it has held for ``hold_time_s``.

All rules of one regime are merged into one (12, 9) threshold matrix at construction
(0 where no rule of that regime watches the pair), so :meth:`RulePolicy.act` is a few
vectorised comparisons.
"""

from __future__ import annotations

import math
from typing import Literal, cast

import numpy as np
from numpy.typing import NDArray

from hri_env.observation import COLUMNS, ROWS, Observation
from hri_env.policies.spec import ResolvedPolicy
from hri_env.robot.command import ActionKind, Regime

OnMissing = Literal["worst", "ignore", "hold"]
ON_MISSING: tuple[str, ...] = ("worst", "ignore", "hold")

TIME_TOLERANCE_S = 1.0e-6
"""Slack on hold-time comparisons, so float32 time stamps do not add a frame of delay."""

_SHAPE = (len(ROWS), len(COLUMNS))
_PAIRS = len(ROWS) * len(COLUMNS)
_HIDE_M = np.array([[np.inf], [0.0]], dtype=np.float32)
"""Added to a row's distances: +inf when the keypoint is not visible (index 0), 0 when it is."""


class ReleaseFilter:
    """Apply restrictive regimes at once; release to less restrictive ones after a hold.

    The output at time t is the most restrictive target seen in the window
    [t - hold_time_s, t] (since the last :meth:`reset`): a less restrictive regime takes
    effect only once the target has stayed at least that permissive for ``hold_time_s``.

    Args:
        hold_time_s: How long a less restrictive target must hold before it is applied.

    Raises:
        ValueError: If ``hold_time_s`` is not a finite number >= 0.
    """

    def __init__(self, hold_time_s: float) -> None:
        if not (math.isfinite(hold_time_s) and hold_time_s >= 0.0):
            raise ValueError(f"hold_time_s must be a finite number >= 0, got {hold_time_s!r}")
        self.hold_time_s = float(hold_time_s)
        self.reset()

    def reset(self) -> None:
        """Start a new episode: the first target is applied as is."""
        # _since[level]: since when the target has been >= level (None: it is not now).
        self._since: list[float | None] = [-math.inf] * len(Regime)
        self._last_time_s = -math.inf
        self._last_target: Regime | None = None
        self._applied: Regime | None = None

    def update(self, target: Regime, time_s: float) -> Regime:
        """Feed the target at ``time_s`` and return the regime to apply.

        Raises:
            ValueError: If ``time_s`` is not finite or is earlier than the previous call's.
        """
        if not math.isfinite(time_s):
            raise ValueError(f"observation time_s must be finite, got {time_s}")
        if time_s < self._last_time_s:
            raise ValueError(
                f"observation time_s went back from {self._last_time_s:g} s to {time_s:g} s; "
                "call reset() at the start of every episode"
            )
        self._last_time_s = time_s
        if target == self._last_target == self._applied:
            return target  # steady state: nothing pending
        self._last_target = target
        applied = Regime.STOP
        release_at_s = time_s - self.hold_time_s + TIME_TOLERANCE_S
        for level in range(Regime.STOP + 1, len(Regime)):
            if level > target:
                self._since[level] = None
                continue
            since = self._since[level]
            if since is None:
                since = self._since[level] = time_s
            if since <= release_at_s:
                applied = Regime(level)
        self._applied = applied
        return applied


class RulePolicy:
    """A rule policy (scenarios 1-5 and user policy files).

    Args:
        resolved: The policy file resolved against a cell (thresholds in metres).
        on_missing: What a keypoint that is not visible does. "worst" (default, fail
            safe): its row counts as the observation gives it, the distance to the worst
            point of the set a lost keypoint may be in (the sentinel for nobody), and a
            NaN counts as 0. "ignore" (the method): only visible keypoints count, so a
            lost keypoint is nobody. "hold": as "ignore", but a keypoint that was
            triggering when it disappeared keeps triggering its last regime until it has
            been missing for the hold time.
        hold_time_s: Overrides the policy file's hold time.

    Raises:
        ValueError: If ``on_missing`` or ``hold_time_s`` is invalid.
    """

    action_kind = ActionKind.DISCRETE
    observation_keys: frozenset[str] = frozenset({"distances_m", "visible", "time_s"})

    def __init__(
        self,
        resolved: ResolvedPolicy,
        *,
        on_missing: OnMissing = "worst",
        hold_time_s: float | None = None,
    ) -> None:
        if on_missing not in ON_MISSING:
            raise ValueError(
                f"on_missing must be one of {', '.join(ON_MISSING)}, got {on_missing!r}"
            )
        self.name = resolved.name
        self.default_regime = Regime.parse(resolved.default_regime)
        self.on_missing = on_missing
        hold = resolved.hold_time_s if hold_time_s is None else hold_time_s
        self._filter = ReleaseFilter(hold)
        self.hold_time_s = self._filter.hold_time_s
        self.regimes: tuple[Regime, ...] = tuple(sorted(resolved.thresholds_m))
        """Regimes the rules can trigger, most restrictive first."""
        stack = [np.asarray(resolved.thresholds_m[r], dtype=np.float64) for r in self.regimes]
        self.thresholds_m: NDArray[np.float32] = np.array(stack, dtype=np.float32).reshape(
            (len(self.regimes), *_SHAPE)
        )
        """(regimes, 12, 9) pair thresholds, 0 where a pair does not trigger the regime.

        float32 like the observation's distances, so a distance that equals its threshold
        (both rounded the same way) does not trigger."""
        self._watched = self.thresholds_m > 0.0
        self._limits = np.where(self._watched, self.thresholds_m, np.float32(-np.inf))
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Clear the hold timer and the memory of missing keypoints; ``seed`` is ignored."""
        self._filter.reset()
        self._last_level = np.full(len(ROWS), len(self.regimes), dtype=np.intp)
        self._last_seen_s = np.full(len(ROWS), -math.inf)
        self._remembering = False

    def act(self, observation: Observation) -> Regime:
        """Return the regime for one observation.

        Raises:
            ValueError: If the observation is malformed (missing keys, wrong shapes, a
                ``visible`` entry other than 0/1, NaN distances on visible rows, non-finite
                or decreasing time). A NaN on a row that is not visible counts as distance 0
                (fail safe).
        """
        distances, visible, time_s = _unpack(observation)
        if self.on_missing == "worst":
            masked = distances  # every row counts; NaN stays NaN (close where watched)
        else:
            try:
                masked = distances + _HIDE_M[visible]  # rows not visible -> +inf
            except IndexError:
                raise ValueError("observation visible must hold 0 or 1 per keypoint") from None
        # NaN compares False, so a pair that is not `beyond` is close or NaN. Regimes are
        # stacked most restrictive first, so the first such pair gives the target.
        beyond = masked >= self._limits
        first = int(beyond.argmin())
        quiet = bool(beyond.ravel()[first])  # nothing close, no NaN anywhere
        if self.on_missing == "hold" and (self._remembering or not quiet):
            close, seen = self._close_pairs(distances, beyond, visible != 0)
            close_rows = cast("NDArray[np.bool_]", close.any(axis=2))  # an array, not a scalar
            level = self._hold_level(close_rows, seen, time_s)
        elif quiet:
            level = len(self.regimes)
        elif not np.isnan(distances).any():
            level = first // _PAIRS
        else:
            close, _ = self._close_pairs(distances, beyond, visible != 0)
            first = int(close.argmax())
            level = first // _PAIRS if close.ravel()[first] else len(self.regimes)
        target = self.regimes[level] if level < len(self.regimes) else self.default_regime
        return self._filter.update(target, time_s)

    def _close_pairs(
        self, distances: NDArray, beyond: NDArray[np.bool_], visible: NDArray[np.bool_]
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """(regimes, 12, 9) pairs below their threshold, and the rows that count as seen.

        Raises:
            ValueError: On NaN in a visible row. NaN elsewhere is distance 0 (fail safe).
        """
        close = ~beyond
        nan = np.isnan(distances)
        if nan.any():
            if (nan & visible[:, None]).any():
                raise ValueError("observation distances_m holds NaN on a visible keypoint's row")
            close &= ~nan | self._watched
            visible = visible | nan.any(axis=1)
        return close, visible

    def _hold_level(
        self, row_hits: NDArray[np.bool_], seen: NDArray[np.bool_], time_s: float
    ) -> int:
        """Most restrictive level from seen rows and remembered missing ones."""
        none = len(self.regimes)
        row_level = np.where(row_hits.any(axis=0), row_hits.argmax(axis=0), none)
        self._last_level = np.where(seen, row_level, self._last_level)
        self._last_seen_s = np.where(seen, time_s, self._last_seen_s)
        remembered = time_s - self._last_seen_s < self.hold_time_s - TIME_TOLERANCE_S
        level = int(np.where(seen | remembered, self._last_level, none).min())
        self._remembering = bool((self._last_level < none).any())
        return level

    def __repr__(self) -> str:
        return (
            f"RulePolicy({self.name!r}, default={self.default_regime.name.lower()}, "
            f"hold_time_s={self.hold_time_s:g}, on_missing={self.on_missing!r})"
        )


def _unpack(observation: Observation) -> tuple[NDArray, NDArray[np.integer], float]:
    """Distances, visibility flags (integers) and time of an observation, with shape checks."""
    try:
        distances = np.asarray(observation["distances_m"])
        visible = np.asarray(observation["visible"])
        time = np.asarray(observation["time_s"])
    except KeyError as exc:
        raise ValueError(f"observation lacks key {exc.args[0]!r}") from None
    if distances.shape != (_SHAPE[0] * _SHAPE[1],):
        raise ValueError(
            f"observation distances_m must have shape ({_SHAPE[0] * _SHAPE[1]},), "
            f"got {distances.shape}"
        )
    distances = distances.reshape(_SHAPE)
    if visible.shape != _SHAPE[:1]:
        raise ValueError(f"observation visible must have shape {_SHAPE[:1]}, got {visible.shape}")
    if visible.dtype.kind not in "biu":
        raise ValueError(f"observation visible must hold integers 0/1, got dtype {visible.dtype}")
    if visible.dtype.kind != "b" and (visible & ~1).any():  # anything but 0 and 1 (-1 too)
        raise ValueError("observation visible must hold 0 or 1 per keypoint")
    if time.size != 1:
        raise ValueError(f"observation time_s must hold one value, got shape {time.shape}")
    return (
        distances,
        visible.view(np.int8) if visible.dtype.kind == "b" else visible,
        float(time.reshape(-1)[0]),
    )
