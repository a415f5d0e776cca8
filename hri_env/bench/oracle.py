"""The ground-truth oracle: the fastest speed schedule the judge finds nothing unsafe in.

A privileged policy of the benchmark, never of a robot: it reads the simulator, the true
body and its future. Before each perception frame it tries the overrides of a coarse
grid, fastest first, and commands the first whose *escape* the judge clears (no
violation and no unsafe contact): that override for the frame, then a stop until the
robot stands still, simulated on a copy of the env (its operator, sensor and judge
included, so a reacting operator reacts to the copy's robot, and the judge revises the
copy's open samples as in the real run). The
stop always has an escape, the one the previous frame cleared: so, the env being
deterministic, the episode the oracle drives has no violation and no unsafe contact.

The search is greedy over a grid (:data:`OVERRIDES`) with one decision per frame; it is
not proven optimal. Its task time is an upper bound on the cell's limit for that
operator (a feasible schedule without violation or unsafe contact), full speed's a
lower bound; the report gives both.

``oracle_present`` is the same search without foresight: the escape is simulated with
the person going on as they move now (the true keypoints and their velocity over the
last frame: the present and past, as a perfect sensor shows them). The gap between the
two is what foresight is worth; unlike ``oracle`` it can be violated (the person turns
or speeds up during the escape).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hri_env.human.operator import Operator
from hri_env.observation import Observation
from hri_env.robot.command import ActionKind, Regime, SpeedCommand, regime_name

if TYPE_CHECKING:
    from hri_env.envs.cell_env import IiwaCellEnv
    from hri_env.sim.cell_sim import CellSimulation

ORACLES: tuple[str, ...] = ("oracle", "oracle_present")
"""The oracles' policy names: with foresight, and with the present only."""

OVERRIDES: tuple[float, ...] = (1.0, 0.85, 0.7, 0.55, 0.42, 0.3, 0.2, 0.1)
"""The overrides tried, fastest first; 0 (a stop) when none clears its escape."""

ESCAPE_LIMIT_S = 3.0
"""Longest simulated escape: a stop from full speed takes under 1.2 s with the
reaction; an escape still moving after this long counts as not cleared."""

DEPLOY_REFUSAL = (
    "the oracle reads the simulator's true body and its future: it benchmarks what a cell "
    "allows and cannot drive a robot"
)
"""What ``hri-env deploy`` says when asked to run an oracle."""


def is_oracle(name: str) -> bool:
    """Whether a policy argument names an oracle."""
    return name in ORACLES


@dataclass(frozen=True)
class ExtrapolatedOperator:
    """An operator that goes on as it moves now: the present and past, without the future.

    Attributes:
        keypoints_m: (18, 3) COCO-18 keypoints at ``t_s``.
        velocity_mps: (18, 3) their velocities there (from the past frame).
        t_s: The present.
        name: Its name.
        height_m: The stature of the person it stands in for.
    """

    keypoints_m: np.ndarray
    velocity_mps: np.ndarray
    t_s: float
    name: str
    height_m: float

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to draw."""

    def keypoints_at(self, t_s: float) -> np.ndarray:
        """The pose at ``t_s``: the present one moved on at the present velocity."""
        return self.keypoints_m + self.velocity_mps * (t_s - self.t_s)


@dataclass
class OracleCounts:
    """What the search did over an episode.

    Attributes:
        decisions: Frames decided.
        escapes: Escapes simulated.
        below_full: Decisions slower than full speed.
        simulated_frames: Frames simulated in escapes.
    """

    decisions: int = 0
    escapes: int = 0
    below_full: int = 0
    simulated_frames: int = 0


class GroundTruthOracle:
    """The oracle policy (see the module): bound to an env, it commands overrides.

    Args:
        foresight: Simulate escapes with the operator's true future (``oracle``), or with
            the person extrapolated from the present (``oracle_present``).
        overrides: The grid, fastest first, each in (0, 1].
    """

    action_kind = ActionKind.CONTINUOUS
    observation_keys: frozenset[str] = frozenset()
    privileged = True
    """Reads the simulator: the benchmark binds it to its env, deploy refuses it."""

    def __init__(self, *, foresight: bool = True, overrides: tuple[float, ...] = OVERRIDES):
        if not overrides or not all(0.0 < u <= 1.0 for u in overrides):
            raise ValueError(f"oracle overrides must be in (0, 1], got {overrides}")
        self.foresight = foresight
        self.overrides = tuple(sorted(overrides, reverse=True))
        self.name = ORACLES[0] if foresight else ORACLES[1]
        self.counts = OracleCounts()
        self._env: IiwaCellEnv | None = None

    def bind(self, env: Any) -> None:
        """Read ``env`` (a cell env, wrapped or not) from now on."""
        self._env = env.unwrapped

    def reset(self, seed: int | None = None) -> None:
        """Start counting a new episode; the search itself has no state."""
        self.counts = OracleCounts()

    def act(self, observation: Observation) -> SpeedCommand:
        """The fastest override of the grid whose escape the judge clears, else a stop.

        Raises:
            RuntimeError: If the oracle was not bound to an env.
        """
        if self._env is None:
            raise RuntimeError(f"{self.name} reads the simulator: bind(env) it first")
        self.counts.decisions += 1
        for override in self.overrides:
            if self._escape_clears(override):
                if override < 1.0:
                    self.counts.below_full += 1
                return override
        self.counts.below_full += 1
        return 0.0

    def counts_dict(self) -> dict[str, int]:
        """The episode's search counts, as the benchmark records them."""
        counts = self.counts
        return {
            "oracle_decisions": counts.decisions,
            "oracle_escapes": counts.escapes,
            "oracle_below_full": counts.below_full,
            "oracle_simulated_frames": counts.simulated_frames,
        }

    # ------------------------------------------------------------------ search

    def _escape_clears(self, override: float) -> bool:
        """Whether the judge finds no violation and no unsafe contact in the escape."""
        assert self._env is not None
        escape = self._env.snapshot()
        sim, judge = escape.sim, escape.judge
        if not self.foresight:
            extrapolate(sim)
        self.counts.escapes += 1
        frames = math.ceil(ESCAPE_LIMIT_S * sim.config.frame_rate_hz)
        command: SpeedCommand = override
        for _ in range(frames):
            frame = sim.step(command)
            self.counts.simulated_frames += 1
            judgement = judge.judge(frame, regime_name(command))
            if judgement.violation or judgement.unsafe_contacts:
                return False
            state = frame.robot
            if frame.finished or (
                command is Regime.STOP and state.sdot_radps == 0.0 and not state.pending
            ):
                return True
            command = Regime.STOP
        return False


def extrapolate(sim: CellSimulation) -> None:
    """Replace the copy's operator by the person going on as they move now (no future).

    The velocity is the true keypoints' over the last frame period: what a perfect
    sensor's last two frames show.
    """
    now_s = sim.last.t_s
    past_s = max(0.0, now_s - sim.config.frame_period_s)
    now = sim.operator.keypoints_at(now_s)
    past = sim.operator.keypoints_at(past_s)
    velocity = (now - past) / (now_s - past_s) if now_s > past_s else np.zeros_like(now)
    name, height_m = sim.operator.name, sim.operator.height_m
    operator: Operator = ExtrapolatedOperator(
        now, velocity, now_s, f"{name} (extrapolated)", height_m
    )
    sim.set_operator(operator)
