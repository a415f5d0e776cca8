"""Speed-modulation policies (layer L5).

Policy files (``policies/*.toml``) are declarative: :func:`load_policy_spec` reads one and
:func:`resolve` turns it into pair thresholds for a cell (see :mod:`hri_env.policies.spec`).
"""

from hri_env.policies.spec import (
    PolicySpec,
    ResolvedPolicy,
    ResolvedRule,
    RuleSpec,
    available_policies,
    load_policy_spec,
    policy_kind,
    resolve,
)

__all__ = [
    "PolicySpec",
    "ResolvedPolicy",
    "ResolvedRule",
    "RuleSpec",
    "available_policies",
    "load_policy_spec",
    "policy_kind",
    "resolve",
]

from hri_env.policies.base import Policy
from hri_env.policies.constant import ConstantPolicy
from hri_env.policies.loading import load
from hri_env.policies.rules import RulePolicy
from hri_env.policies.sb3 import SB3Policy
from hri_env.policies.ssm_dynamic import DynamicSSMPolicy

__all__ += ["ConstantPolicy", "DynamicSSMPolicy", "Policy", "RulePolicy", "SB3Policy", "load"]
