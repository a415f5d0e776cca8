"""Print the ISO/TS 15066 threshold derivation of a cell and its policies.

Every term of each stage separation distance with its formula inputs (S_p rounded and
unrounded), the PFL maximum relative speed per body region and whether the cell's
reduced speed satisfies it, and per policy the pair threshold matrix of each regime
(rows: human keypoints, columns: robot keypoints). The JSON format is documented in
docs/thresholds.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from hri_env.cell import STAGES, TRANSITIONS, CellSpec, load_cell, stage_distances
from hri_env.cell.pfl import effective_mass_kg, pfl_limits
from hri_env.commands.arguments import add_cell_argument, display_path
from hri_env.config import ConfigError
from hri_env.policies.spec import available_policies, load_policy_spec, resolve

FORMATS = ("table", "markdown", "json")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    add_cell_argument(parser)
    parser.add_argument(
        "--policy",
        metavar="NAME",
        nargs="+",
        action="extend",
        help="policy names or .toml files (default: every shipped policy file)",
    )
    parser.add_argument("--format", choices=FORMATS, default="table", help="output format")


def run(args: argparse.Namespace) -> int:
    """Print the derivation; 2 with a message on stderr for a bad cell or policy."""
    try:
        data = derivation(load_cell(args.cell), args.policy or available_policies("rules"))
    except (ConfigError, ValueError, OSError) as exc:
        print(f"hri-env thresholds: error: {exc}", file=sys.stderr)
        return 2
    if args.format == "json":
        print(json.dumps(data, indent=2))
    else:
        print(render(data, markdown=args.format == "markdown"), end="")
    return 0


def _clean(value: Any) -> Any:
    """Round floats to the nanometre so printed numbers carry no binary noise."""
    if isinstance(value, float):
        return round(value, 9)
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def derivation(cell: CellSpec, policies: Sequence[str]) -> dict[str, Any]:
    """The whole derivation as a JSON-ready dict (the ``--format json`` output).

    Args:
        cell: The cell.
        policies: Policy names or paths.

    Raises:
        ConfigError: for an invalid policy file.
        ValueError: for an unknown policy name.
    """
    stages = stage_distances(cell)
    by_name = {name: getattr(stages, name) for name in TRANSITIONS}
    reduced_mps = cell.robot.reduced_speed_mps
    pfl = {}
    for region, limit in pfl_limits(cell).items():
        pfl[region] = {
            "limiting": limit.limiting,
            "speed_from_pressure_mps": limit.speed_from_pressure_mps,
            "speed_from_force_mps": limit.speed_from_force_mps,
            "max_relative_speed_mps": limit.max_relative_speed_mps,
            "reduced_speed_ok": limit.limiting != "no_contact"
            and reduced_mps <= limit.max_relative_speed_mps,
            "contact_force_n": limit.contact_force_n,
            "transfer_energy_j": limit.transfer_energy_j,
            "reduced_mass_kg": limit.reduced_mass_kg,
        }
    info: dict[str, Any] = {}
    matrices: dict[str, Any] = {}
    for name_or_path in policies:
        spec = load_policy_spec(name_or_path)
        policy = resolve(spec, cell)
        info[policy.name] = {
            "description": policy.description,
            "default_regime": policy.default_regime.name.lower(),
            "hold_time_s": policy.hold_time_s,
            "file": display_path(spec.path),
        }
        matrices[policy.name] = {
            rule.regime.name.lower(): {
                "stage": rule.stage,
                "add_reach": rule.add_reach,
                "separation_m": rule.separation_m,
                "human": list(rule.human),
                "robot": list(rule.robot),
                "threshold_m": rule.threshold_m.tolist(),
            }
            for rule in policy.rules
        }
    return _clean(
        {
            "cell": display_path(cell.path),
            "stopping_model": cell.ssm.stopping_model.value,
            "round_to_cm": cell.ssm.round_to_cm,
            "separation_m": {n: s.total_m for n, s in by_name.items()},
            "separation_unrounded_m": {n: s.unrounded_total_m for n, s in by_name.items()},
            "separation_source": {n: s.source for n, s in by_name.items()},
            "separation_terms_m": {
                n: s.terms.as_dict() if s.terms else None for n, s in by_name.items()
            },
            "separation_terms_unrounded_m": {
                n: s.unrounded_terms.as_dict() if s.unrounded_terms else None
                for n, s in by_name.items()
            },
            "separation_formulas": {
                n: s.terms.explain() if s.terms else None for n, s in by_name.items()
            },
            "separation_formulas_unrounded": {
                n: s.unrounded_terms.explain() if s.unrounded_terms else None
                for n, s in by_name.items()
            },
            "policy_stages_m": {stage: stages.stage_m(stage) for stage in STAGES},
            "robot_reach_m": cell.robot.reach_m,
            "pfl_inputs": {
                "effective_mass": cell.pfl.effective_mass,
                "robot_effective_mass_kg": effective_mass_kg(cell),
                "moving_mass_kg": cell.robot.moving_mass_kg,
                "payload_kg": cell.robot.payload_kg,
                "contact_area_cm2": cell.pfl.contact_area_cm2,
                "reduced_speed_mps": reduced_mps,
            },
            "pfl": pfl,
            "policy_info": info,
            "policies": matrices,
        }
    )


def _m(value: float) -> str:
    """A distance with 2 to 4 decimals (1.63, 0.90, 1.1631)."""
    text = f"{value:.4f}".rstrip("0")
    return text + "0" * max(0, 2 - len(text.partition(".")[2]))


class _Writer:
    """Headings, paragraphs and tables as plain text or markdown."""

    def __init__(self, markdown: bool) -> None:
        self.markdown = markdown
        self.lines: list[str] = []

    def heading(self, text: str, level: int = 1) -> None:
        if self.markdown:
            self.lines += [f"{'#' * (level + 1)} {text}", ""]
        else:
            self.lines += [text, "=-~"[level - 1] * len(text), ""]

    def paragraph(self, *lines: str) -> None:
        prefix = "- " if self.markdown and len(lines) > 1 else ""
        self.lines += [f"{prefix}{line}" for line in lines] + [""]

    def code(self, *lines: str) -> None:
        body = [*lines] if not self.markdown else ["```", *lines, "```"]
        self.lines += [f"    {line}" if not self.markdown else line for line in body] + [""]

    def table(self, header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
        cells = [list(header), *[list(r) for r in rows]]
        widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
        if self.markdown:
            lines = [
                "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"
                for row in cells
            ]
            lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
        else:
            lines = [
                "  ".join(
                    c.rjust(w) if i else c.ljust(w)
                    for i, (c, w) in enumerate(zip(row, widths, strict=True))
                ).rstrip()
                for row in cells
            ]
            lines.insert(1, "  ".join("-" * w for w in widths))
        self.lines += [*lines, ""]


def render(data: dict[str, Any], *, markdown: bool = False) -> str:
    """The derivation as a plain-text (or markdown) report."""
    out = _Writer(markdown)
    out.heading(f"Threshold derivation for {data['cell']}")
    out.heading("Stage separation distances (ISO/TS 15066 SSM)", 2)
    out.paragraph(
        f"stopping model: {data['stopping_model']}; "
        f"terms rounded half-up to cm: {'yes' if data['round_to_cm'] else 'no'}"
    )
    for name in TRANSITIONS:
        total, source = data["separation_m"][name], data["separation_source"][name]
        formulas = data["separation_formulas"][name]
        if formulas is None:
            out.paragraph(
                f"{name}: {_m(total)} m ({source} in the cell file; "
                "a [stopping_measured] table computes it instead)"
            )
            continue
        out.paragraph(
            f"{name}: {_m(total)} m ({source}; unrounded "
            f"{_m(data['separation_unrounded_m'][name])} m)"
        )
        lines = list(formulas.values())
        if data["round_to_cm"]:
            lines.append("unrounded: " + data["separation_formulas_unrounded"][name]["total_m"])
        out.code(*lines)
    stages = data["policy_stages_m"]
    out.paragraph(
        *(f"policy stage {stage} = {_m(value)} m" for stage, value in stages.items()),
        f"robot reach (added by add_reach rules) = {_m(data['robot_reach_m'])} m",
    )
    inputs = data["pfl_inputs"]
    out.heading("PFL: maximum relative speed of a transient contact (ISO/TS 15066 Annex A)", 2)
    out.paragraph(
        f"m_r = M/2 + m_L = {inputs['moving_mass_kg']:g} kg / 2 + {inputs['payload_kg']:g} kg "
        f"= {inputs['robot_effective_mass_kg']:g} kg; contact area A = "
        f"{inputs['contact_area_cm2']:g} cm^2; reduced speed {inputs['reduced_speed_mps']:g} m/s",
        "v = F / sqrt(mu k) with F = 2 p A (pressure) or 2 F_max (force), the lower one used",
    )
    rows = []
    for region, limit in data["pfl"].items():
        no_contact = limit["limiting"] == "no_contact"
        rows.append(
            [
                region,
                limit["limiting"],
                "-" if no_contact else f"{limit['speed_from_pressure_mps']:.4f}",
                "-" if no_contact else f"{limit['speed_from_force_mps']:.4f}",
                "0 (no contact)" if no_contact else f"{limit['max_relative_speed_mps']:.4f}",
                "-" if no_contact else f"{limit['transfer_energy_j']:.3f}",
                "yes" if limit["reduced_speed_ok"] else "NO",
            ]
        )
    header = ["region", "limit", "v_p m/s", "v_F m/s", "v_max m/s", "E J", "reduced ok"]
    out.table(header, rows)
    out.heading("Policies: pair thresholds S_kp(i, j) = h_i + S (+ reach) + r_j, in m", 2)
    for name, regimes in data["policies"].items():
        meta = data["policy_info"][name]
        out.heading(f"{name}: {meta['description']}", 3)
        hold = f", hold time {meta['hold_time_s']:g} s" if regimes else ""
        out.paragraph(f"default regime {meta['default_regime']}{hold} ({meta['file']})")
        if not regimes:
            out.paragraph("no rules: the regime never changes")
        for regime, rule in regimes.items():
            reach = (
                f" {_m(stages[rule['stage']])} + reach {_m(data['robot_reach_m'])}"
                if rule["add_reach"]
                else ""
            )
            out.paragraph(
                f"{regime} when a pair is closer than its threshold; "
                f"S = {rule['stage']}{reach} = {_m(rule['separation_m'])} m"
            )
            out.table(
                ["human \\ robot", *rule["robot"]],
                [
                    [human, *(_m(v) for v in values)]
                    for human, values in zip(rule["human"], rule["threshold_m"], strict=True)
                ],
            )
    return "\n".join(out.lines).rstrip("\n") + "\n"
