"""Declarative policy files (``policies/*.toml``) and their threshold derivation.

A policy file names a default regime, a hold time and rules. Each rule says which
human keypoints (a cell group or a list), which robot keypoints (``base``, ``moving``,
``all`` or a list) and which stage distance S trigger its regime; the pair threshold is
S_kp(i, j) = h_i + S (+ reach when ``add_reach``) + r_j. The schema is in
``docs/policy-files.md``; a new file in ``policies/`` needs no code.

Example:
    >>> from hri_env.cell import load_cell
    >>> policy = resolve(load_policy_spec("scenario4"), load_cell())
    >>> rule = policy.rule(Regime.REDUCED)
    >>> round(float(rule.threshold_m[rule.human.index("r_wrist"), rule.robot.index("j4")]), 2)
    1.63
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hri_env.cell import STAGES, CellSpec, StageDistances, stage_distances
from hri_env.cell.tables import check_keys, root_table
from hri_env.config import ConfigError, Table, read_toml
from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS
from hri_env.resources import POLICY_DIR
from hri_env.robot.command import Regime
from hri_env.standard.thresholds import pair_thresholds_m

REGIME_NAMES: tuple[str, ...] = tuple(r.name.lower() for r in Regime)
"""Regime names as written in policy files, most restrictive first."""

_ROOT_KEYS = (
    "name",
    "kind",
    "description",
    "default_regime",
    "hold_time_s",
    "rules",
    "stage_factor",
)

POLICY_KINDS: tuple[str, ...] = ("rules", "ssm_dynamic")
"""What a policy file describes (its ``kind`` key; ``rules`` when absent): threshold rules
(this module), or the dynamic SSM policy (:mod:`hri_env.policies.ssm_dynamic`)."""
_RULE_KEYS = ("regime", "human", "robot", "stage", "add_reach")

KeypointSelection = str | tuple[str, ...]
"""A group name, or explicit keypoint names."""


@dataclass(frozen=True)
class RuleSpec:
    """One rule as written in the file.

    Attributes:
        regime: The regime it triggers (more restrictive than the policy's default).
        human: A human group name of the cell, or human keypoint names.
        robot: ``base``, ``moving``, ``all``, or robot keypoint names.
        stage: One of :data:`~hri_env.cell.STAGES`.
        add_reach: Add the robot's reach to S (base-only scenarios).
    """

    regime: Regime
    human: KeypointSelection
    robot: KeypointSelection
    stage: str
    add_reach: bool = False


@dataclass(frozen=True)
class PolicySpec:
    """A policy file.

    Attributes:
        name: Policy name (defaults to the file's stem).
        description: One line for tables and reports.
        default_regime: The regime when no rule triggers.
        hold_time_s: How long a less restrictive regime must be called for before it applies.
        rules: The rules; empty for a constant policy (``full``, ``reduced``).
        path: The file it was loaded from.
        stage_factor: Every rule's stage distance times this (1: the stage's own); a
            sweep of it traces a rule policy's curve of task time against violation.
    """

    name: str
    description: str
    default_regime: Regime
    hold_time_s: float
    rules: tuple[RuleSpec, ...]
    path: Path
    stage_factor: float = 1.0

    @property
    def is_constant(self) -> bool:
        """True when the policy always gives its default regime."""
        return not self.rules


@dataclass(frozen=True)
class ResolvedRule:
    """A rule with its keypoints and thresholds for one cell.

    Attributes:
        regime: The regime it triggers.
        stage: The stage name.
        separation_m: S used (the stage distance, plus the reach when ``add_reach``).
        add_reach: Whether the reach was added.
        human: Human keypoint names (rows), in HUMAN_KEYPOINTS order.
        robot: Robot keypoint names (columns), in ROBOT_KEYPOINTS order.
        human_index: (H,) indices of ``human`` into HUMAN_KEYPOINTS.
        robot_index: (R,) indices of ``robot`` into ROBOT_KEYPOINTS.
        threshold_m: (H, R) pair thresholds h_i + S + r_j (read-only).
    """

    regime: Regime
    stage: str
    separation_m: float
    add_reach: bool
    human: tuple[str, ...]
    robot: tuple[str, ...]
    human_index: NDArray[np.intp]
    robot_index: NDArray[np.intp]
    threshold_m: NDArray[np.float64]


@dataclass(frozen=True)
class ResolvedPolicy:
    """A policy file resolved against a cell.

    Attributes:
        name: Policy name.
        description: One line.
        default_regime: The regime when no rule triggers.
        hold_time_s: Hold time before a less restrictive regime applies.
        rules: The resolved rules, in file order.
        thresholds_m: Per triggerable regime, a (12, 9) read-only matrix over
            HUMAN_KEYPOINTS x ROBOT_KEYPOINTS; 0 where the pair does not trigger it, so a
            regime triggers when ``(distances_m < thresholds_m[regime]).any()``.
        stages: The cell's stage distances the thresholds came from.
    """

    name: str
    description: str
    default_regime: Regime
    hold_time_s: float
    rules: tuple[ResolvedRule, ...]
    thresholds_m: Mapping[Regime, NDArray[np.float64]]
    stages: StageDistances

    def rule(self, regime: Regime | str) -> ResolvedRule:
        """The rule that triggers ``regime``.

        Raises:
            ValueError: if no rule of this policy triggers it.
        """
        wanted = Regime.parse(regime)
        for rule in self.rules:
            if rule.regime is wanted:
                return rule
        raise ValueError(f"policy '{self.name}' has no rule for regime '{wanted.name.lower()}'")


def available_policies(kind: str | None = None) -> tuple[str, ...]:
    """Names of the policy files in :data:`POLICY_DIR` (of one ``kind`` if given), sorted."""
    names = sorted(p.stem for p in POLICY_DIR.glob("*.toml"))
    return tuple(n for n in names if kind is None or policy_kind(n) == kind)


def policy_kind(name_or_path: str | Path) -> str:
    """The ``kind`` of a policy file (:data:`POLICY_KINDS`).

    Raises:
        ValueError: for an unknown bare name.
        ConfigError: for an unreadable file or an unknown kind.
    """
    path, data, _ = read_policy_file(name_or_path)
    return Table(data, path).string("kind", "rules", choices=POLICY_KINDS)


_VARIANT = re.compile(r"^(?P<base>.+)\[(?P<key>[A-Za-z_]\w*)=(?P<value>[^\]]+)\]$")


def split_variant(name_or_path: str | Path) -> tuple[str | Path, dict[str, Any]]:
    """A policy argument and the top-level key it overrides: ``scenario5[stage_factor=0.8]``.

    The value is read as TOML (a number, a boolean, a quoted string). An argument without
    ``[KEY=VALUE]`` overrides nothing.

    Raises:
        ValueError: for a value that is not TOML.

    Example:
        >>> split_variant("scenario5[stage_factor=0.8]")
        ('scenario5', {'stage_factor': 0.8})
    """
    match = _VARIANT.match(str(name_or_path))
    if match is None:
        return name_or_path, {}
    try:
        value = tomllib.loads(f"value = {match['value']}")["value"]
    except tomllib.TOMLDecodeError:
        raise ValueError(
            f"policy '{name_or_path}': {match['value']!r} is not a TOML value (a number, "
            "true/false or a quoted string)"
        ) from None
    return match["base"], {match["key"]: value}


def read_policy_file(name_or_path: str | Path) -> tuple[Path, dict[str, Any], str]:
    """A policy argument's file, its data with the variant's override, its name's suffix.

    The suffix is the variant's ``[KEY=VALUE]``, empty without a variant.

    Raises:
        ValueError: for an unknown bare name or a bad variant value.
        ConfigError: for an unreadable file.
    """
    base, override = split_variant(name_or_path)
    path = policy_path(base)
    data = {**read_toml(path), **override}
    suffix = "".join(f"[{key}={value}]" for key, value in override.items())
    return path, data, suffix


def policy_path(name_or_path: str | Path) -> Path:
    """The file of a bare policy name (``scenario4``) or a path (anything with a suffix or a slash).

    A variant (``scenario5[stage_factor=0.8]``) is its base's file.

    Raises:
        ValueError: for an unknown bare name; the message lists the available ones.
    """
    name_or_path = split_variant(name_or_path)[0]
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or Path(text).suffix or "/" in text or "\\" in text:
        return Path(name_or_path)
    path = POLICY_DIR / f"{text}.toml"
    if not path.is_file():
        raise ValueError(
            f"unknown policy '{text}'; available: {', '.join(available_policies())} "
            "(or give the path of a .toml policy file, of a trained model .zip, or of an "
            "rl-zoo3 run folder)"
        )
    return path


def _regime(table: Table, name: str, default: str | None = None) -> Regime:
    return Regime.parse(table.string(name, default, choices=REGIME_NAMES))


def _selection(table: Table, name: str, keypoints: tuple[str, ...]) -> KeypointSelection:
    value = table.raw(name)
    if isinstance(value, str):
        if not value:
            raise table.error(name, "must be a group name or a list of keypoint names, got ''")
        return value
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise table.error(
            name, f"must be a group name or a non-empty list of keypoint names, got {value!r}"
        )
    for item in value:
        if item not in keypoints:
            raise table.error(name, f"unknown keypoint '{item}'; allowed: {', '.join(keypoints)}")
    if len(set(value)) != len(value):
        raise table.error(name, f"lists a keypoint twice: {value}")
    return tuple(k for k in keypoints if k in value)


def _rule(table: Table, default: Regime, previous: dict[Regime, str]) -> RuleSpec:
    allowed = [r.name.lower() for r in Regime if r < default]
    regime = _regime(table, "regime")
    if regime >= default:
        raise table.error(
            "regime",
            f"must be more restrictive than default_regime '{default.name.lower()}' "
            f"(allowed: {', '.join(allowed) or 'none: a stop policy has no rules'}), "
            f"got '{regime.name.lower()}'",
        )
    if regime in previous:
        raise table.error(
            "regime",
            f"'{regime.name.lower()}' already has a rule ({previous[regime]}); "
            "give each regime one rule",
        )
    previous[regime] = table.prefix
    return RuleSpec(
        regime=regime,
        human=_selection(table, "human", HUMAN_KEYPOINTS),
        robot=_selection(table, "robot", ROBOT_KEYPOINTS),
        stage=table.string("stage", choices=STAGES),
        add_reach=table.boolean("add_reach", default=False),
    )


def load_policy_spec(name_or_path: str | Path) -> PolicySpec:
    """Load and validate a policy file.

    Args:
        name_or_path: A name from :func:`available_policies` or the path of a ``.toml`` file.

    Raises:
        ValueError: for an unknown bare name (lists the available ones).
        ConfigError: for an invalid file (names the file, the key and what is allowed).
    """
    path, data, suffix = read_policy_file(name_or_path)
    kind = Table(data, path).string("kind", "rules", choices=POLICY_KINDS)
    if kind != "rules":
        raise ConfigError(path, "kind", f"is {kind!r}: the file holds no threshold rules")
    root = root_table(data, path, _ROOT_KEYS)
    root.string("kind", "rules")
    name = root.string("name", default=path.stem)
    if not name.strip():
        raise root.error("name", "must be a non-empty string")
    name += suffix
    default = _regime(root, "default_regime")
    previous: dict[Regime, str] = {}
    rules = []
    for table, data in zip(root.tables("rules"), root.raw("rules", []), strict=True):
        check_keys(data, path, table.prefix, _RULE_KEYS)
        rules.append(_rule(table, default, previous))
    hold = root.number("hold_time_s", 0.0 if not rules else None, min_value=0.0)
    factor = root.number("stage_factor", 1.0, min_value=0.0)
    if factor <= 0.0:
        raise root.error("stage_factor", f"must be > 0, got {factor}")
    return PolicySpec(
        name=name,
        description=root.string("description", default=""),
        default_regime=default,
        hold_time_s=hold,
        rules=tuple(rules),
        path=path,
        stage_factor=factor,
    )


def _names(
    spec: PolicySpec, key: str, selection: KeypointSelection, groups: Mapping[str, tuple[str, ...]]
) -> tuple[str, ...]:
    if not isinstance(selection, str):
        return selection
    if selection not in groups:
        raise ConfigError(
            spec.path, key, f"unknown group '{selection}'; the cell has: {', '.join(groups)}"
        )
    return groups[selection]


def _readonly(array: NDArray) -> NDArray:
    array.setflags(write=False)
    return array


def resolve(spec: PolicySpec, cell: CellSpec) -> ResolvedPolicy:
    """Compute the policy's pair thresholds for ``cell``.

    Raises:
        ConfigError: when a rule names a group the cell does not define (names the
            policy file and the rule's key).
    """
    stages = stage_distances(cell)
    human_index = {name: i for i, name in enumerate(HUMAN_KEYPOINTS)}
    robot_index = {name: j for j, name in enumerate(ROBOT_KEYPOINTS)}
    rules = []
    full: dict[Regime, NDArray[np.float64]] = {}
    for i, rule in enumerate(spec.rules):
        human = _names(spec, f"rules[{i}].human", rule.human, cell.human.groups)
        robot = _names(spec, f"rules[{i}].robot", rule.robot, cell.robot.groups)
        rows = _readonly(np.array([human_index[n] for n in human], dtype=np.intp))
        cols = _readonly(np.array([robot_index[n] for n in robot], dtype=np.intp))
        separation_m = spec.stage_factor * stages.stage_m(rule.stage) + (
            cell.robot.reach_m if rule.add_reach else 0.0
        )
        threshold = pair_thresholds_m(
            cell.human.radii_m[rows], separation_m, cell.robot.radii_m[cols]
        )
        matrix = np.zeros((len(HUMAN_KEYPOINTS), len(ROBOT_KEYPOINTS)))
        matrix[np.ix_(rows, cols)] = threshold
        full[rule.regime] = _readonly(matrix)
        rules.append(
            ResolvedRule(
                regime=rule.regime,
                stage=rule.stage,
                separation_m=separation_m,
                add_reach=rule.add_reach,
                human=human,
                robot=robot,
                human_index=rows,
                robot_index=cols,
                threshold_m=_readonly(threshold),
            )
        )
    return ResolvedPolicy(
        name=spec.name,
        description=spec.description,
        default_regime=spec.default_regime,
        hold_time_s=spec.hold_time_s,
        rules=tuple(rules),
        thresholds_m=MappingProxyType(dict(sorted(full.items()))),
        stages=stages,
    )
