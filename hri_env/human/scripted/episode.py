"""One episode of a scripted person: body, schedule, the visits so far, an open wait."""

from __future__ import annotations

import copy
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from hri_env.human.anthropometry import Anthropometry
from hri_env.human.operator import RobotView
from hri_env.human.scripted.schedule import Schedule, Visit
from hri_env.type_aliases import FloatArray

MAX_WAIT_S: Final = 10.0
"""A reacting variant that has not seen what it waits for gives up and moves anyway."""


@dataclass(frozen=True)
class Wait:
    """A reacting variant standing still until it sees what it waits for.

    Attributes:
        since_s: Start of the wait (the schedule holds from here to the give-up time).
        trigger: Whether a view of the robot starts the move.
        resume: Plans the rest of the visit from the end of the schedule; called with
            the time of the view that triggered it, or None when the wait ran out.
    """

    since_s: float
    trigger: Callable[[RobotView], bool]
    resume: Callable[[float | None], None]

    def __deepcopy__(self, memo: dict[int, Any]) -> Wait:
        """A copy whose callables act on the copied episode, not on this one.

        They are closures over the planner's episode, schedule and generator; a plain
        deep copy shares functions, so a copied operator (the oracle simulates ahead on
        copies) would resume the original's schedule.
        """
        return Wait(
            self.since_s, copied_closure(self.trigger, memo), copied_closure(self.resume, memo)
        )


def copied_closure(function: Callable[..., Any], memo: dict[int, Any]) -> Callable[..., Any]:
    """``function`` with every variable it closes over deep-copied (within ``memo``).

    A closure among them is copied the same way; a function without closure is shared.
    """
    if not isinstance(function, types.FunctionType) or not function.__closure__:
        return function
    if id(function) in memo:
        return memo[id(function)]
    cells = tuple(types.CellType() for _ in function.__closure__)
    twin = types.FunctionType(
        function.__code__, function.__globals__, function.__name__, function.__defaults__, cells
    )
    twin.__kwdefaults__ = function.__kwdefaults__
    memo[id(function)] = twin  # before the contents: a closure may reach itself
    for cell, source in zip(cells, function.__closure__, strict=True):
        try:
            content = source.cell_contents
        except ValueError:  # a variable not bound yet
            continue
        if isinstance(content, types.FunctionType):
            cell.cell_contents = copied_closure(content, memo)
        else:
            cell.cell_contents = copy.deepcopy(content, memo)
    return twin


@dataclass(eq=False)
class Episode:
    """What a scripted person drew at reset and has planned since.

    Attributes:
        body: The stature drawn for the episode.
        schedule: The motion planned so far.
        rng: The person's private generator.
        standby_xy_m: (2,) the standby spot drawn for the episode.
        interval_range_s: Wait at the standby spot between visits, drawn per visit.
        visits: The visits planned so far.
        wait: The wait of a reacting variant still open, or None.
    """

    body: Anthropometry
    schedule: Schedule
    rng: np.random.Generator
    standby_xy_m: FloatArray
    interval_range_s: tuple[float, float]
    visits: list[Visit] = field(default_factory=list)
    wait: Wait | None = None

    def finish(self, visit: Visit) -> None:
        """Record a visit and wait at the standby spot until the next one."""
        self.visits.append(visit)
        self.schedule.hold(self.rng.uniform(*self.interval_range_s))

    def wait_for(
        self, trigger: Callable[[RobotView], bool], resume: Callable[[float | None], None]
    ) -> None:
        """Stand still until ``trigger`` holds for a view of the robot (at most ``MAX_WAIT_S``)."""
        self.wait = Wait(self.schedule.end_s, trigger, resume)
        self.schedule.hold(MAX_WAIT_S)
