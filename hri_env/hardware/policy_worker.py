"""A policy run apart from the FRI loop, with a deadline per decision.

The policy acts in the decision thread (never in the FRI loop);
:meth:`PolicyWorker.decide` times each call and the FRI loop asks
:meth:`PolicyWorker.overdue` every cycle, so that a call running past its
deadline stops the robot within one FRI cycle of the deadline even while the
policy still hangs. A policy that raises, returns an invalid command or misses
its deadline fails the worker for good: a late answer never acts, and every
later call raises :class:`PolicyFailure` at once.

Running the policy in the decision thread itself (rather than handing each
observation to a thread of its own) saves a thread hand-off per decision:
about 100 µs at the median and milliseconds at the 99th percentile on the
shared 2-core machine.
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
        self._started_ns: int | None = None

    def _missed(self) -> str:
        return f"policy missed its {self.deadline_s * 1000:g} ms deadline"

    def overdue(self, now_ns: int | None = None) -> str | None:
        """Why the worker failed, including a call running past its deadline now; else None."""
        started = self._started_ns
        if self.failure is None and started is not None:
            now = time.perf_counter_ns() if now_ns is None else now_ns
            if now - started > self._deadline_ns:
                self.failure = self._missed()
        return self.failure

    def decide(self, observation: Observation) -> SpeedCommand:
        """The policy's command for ``observation``, if it came within the deadline.

        Raises:
            PolicyFailure: the policy raised, returned an invalid command or took too long
                (now or before).
        """
        if self.failure is not None:
            raise PolicyFailure(self.failure)
        started = self._started_ns = time.perf_counter_ns()
        try:
            command = parse_command(self.policy.act(observation))
        except Exception as error:
            self.failure = self.failure or f"policy raised {type(error).__name__}: {error}"
            raise PolicyFailure(self.failure) from error
        finally:
            self._started_ns = None
        if self.failure is None and time.perf_counter_ns() - started > self._deadline_ns:
            self.failure = self._missed()
        if self.failure is not None:  # too late (seen here or by overdue): never acts
            raise PolicyFailure(self.failure)
        return command
