"""A policy run with a deadline per decision.

The policy acts in the decision process (never in the FRI process). The FRI process
watches the deadline from its side every cycle, from when the decision started
(:class:`~hri_env.hardware.exchange.CommandSlot`), so that a call running past it stops
the robot within one FRI cycle of the deadline even while the policy still hangs;
:meth:`PolicyWorker.decide` times each call too. A policy that raises, returns an
invalid command or misses its deadline fails the worker for good: a late answer never
acts, and every later call raises :class:`PolicyFailure` at once.
"""

from __future__ import annotations

import time

from hri_env.observation import Observation
from hri_env.policies.base import Policy
from hri_env.robot.command import SpeedCommand, parse_command


class PolicyFailure(RuntimeError):  # noqa: N818 (a failure of the policy, not of this code)
    """The policy raised, answered nonsense or missed its deadline; the text says which."""


class PolicyWorker:
    """Runs ``policy.act`` under a deadline.

    Args:
        policy: The policy (reset before use by the caller).
        deadline_s: Longest a decision may take.
    """

    def __init__(self, policy: Policy, deadline_s: float = 0.02) -> None:
        if not deadline_s > 0.0:
            raise ValueError(f"deadline_s must be > 0, got {deadline_s}")
        self.policy = policy
        self.deadline_s = deadline_s
        self.failure: str | None = None
        self._deadline_ns = round(deadline_s * 1e9)

    def _missed(self) -> str:
        return f"policy missed its {self.deadline_s * 1000:g} ms deadline"

    def decide(self, observation: Observation) -> SpeedCommand:
        """The policy's command for ``observation``, if it came within the deadline.

        Raises:
            PolicyFailure: the policy raised, returned an invalid command or took too long
                (now or before).
        """
        if self.failure is not None:
            raise PolicyFailure(self.failure)
        started = time.perf_counter_ns()
        try:
            command = parse_command(self.policy.act(observation))
        except Exception as error:
            self.failure = f"policy raised {type(error).__name__}: {error}"
            raise PolicyFailure(self.failure) from error
        if time.perf_counter_ns() - started > self._deadline_ns:
            self.failure = self._missed()
            raise PolicyFailure(self.failure)  # too late: never acts
        return command
