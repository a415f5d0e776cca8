"""One entry point that turns a policy name or file into a :class:`~hri_env.policies.Policy`."""

from __future__ import annotations

from pathlib import Path

from hri_env.cell import CellSpec, load_cell
from hri_env.policies.base import Policy
from hri_env.policies.constant import ConstantPolicy
from hri_env.policies.rules import OnMissing, RulePolicy
from hri_env.policies.sb3 import SB3Policy
from hri_env.policies.spec import load_policy_spec, resolve


def load(
    name_or_path: str | Path,
    cell: CellSpec | str | Path | None = None,
    *,
    on_missing: OnMissing = "ignore",
) -> Policy:
    """Load a policy by name or path.

    - a trained model (``*.zip`` with its ``.json`` metadata beside it) -> :class:`SB3Policy`;
    - a policy file without rules ("full", "reduced") -> :class:`ConstantPolicy` of its
      default regime;
    - any other policy file ("scenario1".."scenario5", or a path to a ``.toml``) ->
      :class:`RulePolicy`, its thresholds resolved against ``cell``.

    Args:
        name_or_path: A name from :func:`~hri_env.policies.spec.available_policies`, a
            policy file, or a trained model.
        cell: The cell (or its file) the rule thresholds come from; the default cell when None.
        on_missing: How rule policies treat keypoints that are not visible (see
            :class:`RulePolicy`).

    Returns:
        The policy, freshly reset.

    Raises:
        ValueError: For an unknown name (the message lists the available policies).
        ConfigError: For an invalid policy, cell or metadata file.
    """
    if Path(name_or_path).suffix == ".zip":
        return SB3Policy(name_or_path)
    spec = load_policy_spec(name_or_path)
    if not spec.rules:
        return ConstantPolicy(spec.default_regime, name=spec.name)
    if not isinstance(cell, CellSpec):
        cell = load_cell(cell)
    return RulePolicy(resolve(spec, cell), on_missing=on_missing)
