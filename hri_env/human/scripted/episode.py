"""One episode of a scripted person: body, schedule, the visits so far, an open wait."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final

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
