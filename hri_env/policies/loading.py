"""One entry point that turns a policy name or file into a :class:`~hri_env.policies.Policy`."""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hri_env.cell import CellSpec, load_cell
from hri_env.policies.base import Policy
from hri_env.policies.constant import ConstantPolicy
from hri_env.policies.rules import OnMissing, RulePolicy
from hri_env.policies.sb3 import SB3Policy
from hri_env.policies.shield import ShieldedPolicy, reduced_fraction_of
from hri_env.policies.spec import load_policy_spec, policy_kind, policy_path, resolve
from hri_env.policies.ssm_dynamic import DynamicSSMPolicy, load_dynamic_spec

NO_SHIELD = "none"
"""The shield argument (training config, ``--shield``) that means no shield."""


class CellMismatchWarning(UserWarning):
    """A trained model is evaluated on another cell than the one it was trained on."""


def is_model_path(name_or_path: str | Path) -> bool:
    """Whether ``name_or_path`` names a trained model: a ``.zip`` or an rl-zoo3 run folder."""
    path = Path(name_or_path)
    return path.suffix == ".zip" or path.is_dir()


def same_cell_file(a: str | Path, b: str | Path) -> bool:
    """Whether two cell paths name the same cell: the same file, or files of equal content."""
    first, second = Path(a), Path(b)
    if first.resolve() == second.resolve():
        return True
    if first.is_file() and second.is_file():
        return first.read_bytes() == second.read_bytes()
    return first.name == second.name


def load(
    name_or_path: str | Path,
    cell: CellSpec | str | Path | None = None,
    *,
    on_missing: OnMissing = "worst",
    shield: bool = True,
) -> Policy:
    """Load a policy by name or path.

    - a trained model (``*.zip``, its metadata inside or a ``.json`` beside it; a bare
      ``model.save`` zip or an rl-zoo3 run folder with inferred metadata and a warning)
      -> :class:`SB3Policy`; a :class:`CellMismatchWarning` when ``cell`` is another cell
      than the model trained on;
    - a policy file without rules ("full", "reduced") -> :class:`ConstantPolicy` of its
      default regime;
    - a ``kind = "ssm_dynamic"`` file ("ssm_dynamic") -> :class:`DynamicSSMPolicy`;
    - any other policy file ("scenario1".."scenario5", or a path to a ``.toml``) ->
      :class:`RulePolicy`, its thresholds resolved against ``cell``.

    A model trained under a shield (its metadata's ``shield``) comes wrapped in it: a
    :class:`~hri_env.policies.shield.ShieldedPolicy` named ``"<model>+<shield>"``, the
    shield rebuilt from the policy file text the metadata holds; ``shield=False`` gives
    the bare model.

    Args:
        name_or_path: A name from :func:`~hri_env.policies.spec.available_policies`, a
            policy file, or a trained model.
        cell: The cell (or its file) the rule thresholds come from; the default cell when None.
        on_missing: How rule policies treat keypoints that are not visible (see
            :class:`RulePolicy`).
        shield: Wrap a model that trained under a shield in it (False: the bare model).

    Returns:
        The policy, freshly reset.

    Raises:
        ValueError: For an unknown name (the message lists the available policies).
        ConfigError: For an invalid policy, cell or metadata file.
    """
    if is_model_path(name_or_path):
        model = SB3Policy(name_or_path)
        trained_on = model.metadata.cell_file
        if trained_on:
            cell_path = cell.path if isinstance(cell, CellSpec) else load_cell(cell).path
            if not same_cell_file(trained_on, cell_path):
                warnings.warn(
                    f"model {model.name} was trained on cell {trained_on} but is evaluated on "
                    f"{cell_path}: its behaviour there is untested",
                    CellMismatchWarning,
                    stacklevel=2,
                )
        if shield and model.metadata.shield:
            cell = cell if isinstance(cell, CellSpec) else load_cell(cell)
            return ShieldedPolicy(
                model,
                rebuild_shield(model.metadata.shield, cell),
                reduced_fraction_of(cell),
                mode=model.metadata.shield["mode"],
            )
        return model
    if policy_kind(name_or_path) == "ssm_dynamic":
        return DynamicSSMPolicy(load_dynamic_spec(name_or_path), _cell(cell))
    spec = load_policy_spec(name_or_path)
    if not spec.rules:
        return ConstantPolicy(spec.default_regime, name=spec.name)
    return RulePolicy(resolve(spec, _cell(cell)), on_missing=on_missing)


SWEEP_KEYS: Mapping[str, tuple[str, ...]] = {
    "rules": ("stage_factor", "hold_time_s"),
    "ssm_dynamic": ("margin_m", "hold_time_s", "lookahead_s"),
}
"""The numeric policy-file keys a sweep can vary, per policy kind (constants have none)."""


def sweep_keys(name_or_path: str | Path) -> tuple[str, ...]:
    """The keys of :data:`SWEEP_KEYS` a policy argument has (none for models, constants).

    Raises:
        ValueError, ConfigError: As :func:`load` for a policy that does not load.
    """
    if is_model_path(name_or_path):
        return ()
    kind = policy_kind(name_or_path)
    if kind == "rules" and not load_policy_spec(name_or_path).rules:
        return ()
    return SWEEP_KEYS.get(kind, ())


def _cell(cell: CellSpec | str | Path | None) -> CellSpec:
    return cell if isinstance(cell, CellSpec) else load_cell(cell)


def shield_record(name_or_path: str | Path, cell: CellSpec | str | Path | None = None) -> dict:
    """What a model's metadata keeps of its shield: ``name``, ``source``, ``policy_file``.

    Raises:
        ValueError, ConfigError: As :func:`load` for a shield that does not load.
    """
    policy = load(name_or_path, cell)
    text = None if is_model_path(name_or_path) else policy_path(name_or_path).read_text("utf-8")
    return {"name": policy.name, "source": str(name_or_path), "policy_file": text}


def rebuild_shield(record: Any, cell: CellSpec | str | Path | None = None) -> Policy:
    """The shield of a :func:`shield_record`: from its policy file text, else its source."""
    text = record.get("policy_file")
    if text is None:
        return load(record["source"], cell)
    with tempfile.TemporaryDirectory(prefix="hri_env_shield_") as folder:
        path = Path(folder) / f"{Path(record['source']).stem or 'shield'}.toml"
        path.write_text(text, encoding="utf-8")
        return load(path, cell)


def load_shielded(
    name_or_path: str | Path,
    shield: str | Path,
    cell: CellSpec | str | Path | None = None,
) -> Policy:
    """:func:`load` the policy and wrap it in the shield ``shield`` (a policy name or path).

    A policy that already is shielded by a shield of that name (a model that carries it)
    is not wrapped twice; one shielded by another keeps its own inside the new one.
    ``shield`` :data:`NO_SHIELD` gives the policy as :func:`load` does.
    """
    cell = cell if isinstance(cell, CellSpec) else load_cell(cell)
    policy = load(name_or_path, cell)
    if str(shield) == NO_SHIELD:
        return policy
    return shielded(policy, load(shield, cell), cell)


def shielded(policy: Policy, shield: Policy, cell: CellSpec) -> Policy:
    """``policy`` wrapped in ``shield`` (not again when it already has that shield)."""
    if isinstance(policy, ShieldedPolicy) and policy.shield.name == shield.name:
        return policy
    return ShieldedPolicy(policy, shield, reduced_fraction_of(cell))
