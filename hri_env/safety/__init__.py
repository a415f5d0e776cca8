"""The ground-truth safety judge (layer L4): SSM + PFL per link x body part, per sample and episode.

- :mod:`~hri_env.safety.judge`: :class:`SafetyJudge` scores one ground-truth sample
  (:class:`JudgeInput`) into a :class:`Verdict` with margins, contacts and the cost.
- :mod:`~hri_env.safety.metrics`: :class:`EpisodeMetrics` accumulates verdicts over an
  episode into the benchmark's metrics.

The judge reads ground truth only, never observations; ``docs/judge.md`` has the formulas.
"""

from hri_env.safety.judge import (
    STANDSTILL_SPEED_MPS,
    UNSAFE_CONTACT_COST,
    ContactInput,
    ContactVerdict,
    JudgeInput,
    PairSpeeds,
    SafetyJudge,
    Verdict,
    fixed_pair_speeds,
    transient_limit_mps,
)
from hri_env.safety.metrics import REGIMES, EpisodeMetrics

__all__ = [
    "REGIMES",
    "STANDSTILL_SPEED_MPS",
    "UNSAFE_CONTACT_COST",
    "ContactInput",
    "ContactVerdict",
    "EpisodeMetrics",
    "JudgeInput",
    "PairSpeeds",
    "SafetyJudge",
    "Verdict",
    "fixed_pair_speeds",
    "transient_limit_mps",
]
