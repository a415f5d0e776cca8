"""A policy run apart from the FRI loop, with a deadline per decision.

The policy acts in a worker thread; :meth:`PolicyWorker.decide` hands it an
observation and waits at most the deadline. A policy that raises, returns an
invalid command or misses its deadline fails the worker for good: every later
call raises :class:`PolicyFailure` at once (a late answer never acts, and a hung
thread cannot be trusted again). The thread is a daemon, so a hung policy does
not keep the process alive.
"""

from __future__ import annotations

import queue
import threading

from hri_env.observation import Observation
from hri_env.policies.base import Policy
from hri_env.robot.command import SpeedCommand, parse_command


class PolicyFailure(RuntimeError):  # noqa: N818 (a failure, not an error of the code)
    """The policy raised, answered nonsense or missed its deadline; the text says which."""


class PolicyWorker:
    """One worker thread that runs ``policy.act``.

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
        self._requests: queue.Queue[Observation | None] = queue.Queue(maxsize=1)
        self._answers: queue.Queue[tuple[int, object]] = queue.Queue()
        self._ticket = 0
        self._thread = threading.Thread(target=self._serve, name="policy", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        ticket = 0
        while True:
            observation = self._requests.get()
            if observation is None:
                return
            ticket += 1
            try:
                answer: object = parse_command(self.policy.act(observation))
            except Exception as error:
                answer = error
            self._answers.put((ticket, answer))

    def decide(self, observation: Observation) -> SpeedCommand:
        """The policy's command for ``observation``, within the deadline.

        Raises:
            PolicyFailure: the policy raised, returned an invalid command or took too long
                (now or before).
        """
        if self.failure is not None:
            raise PolicyFailure(self.failure)
        self._ticket += 1
        self._requests.put(observation)
        try:
            ticket, answer = self._answers.get(timeout=self.deadline_s)
        except queue.Empty:
            self.failure = f"policy missed its {self.deadline_s * 1000:g} ms deadline"
            raise PolicyFailure(self.failure) from None
        if ticket != self._ticket:  # cannot happen: a late answer fails the worker first
            self.failure = "policy answered out of turn"
            raise PolicyFailure(self.failure)
        if isinstance(answer, BaseException):
            self.failure = f"policy raised {type(answer).__name__}: {answer}"
            raise PolicyFailure(self.failure)
        return answer  # type: ignore[return-value]

    def close(self) -> None:
        """Ask the thread to end (a hung one is left to die with the process)."""
        try:
            self._requests.put_nowait(None)
        except queue.Full:
            return
