"""What ``hri-env benchmark`` records of where its results come from, and its report page.

:func:`provenance` goes into ``results.json`` (``config.provenance``): the commit of the
checkout that ran, the command line, and a hash of every file the results rest on (the
cell, its URDF, each policy and model, the shield, a sensor or recording file).
:func:`write_report_page` gathers the cell's side of ``report.html`` (the derivation of
the zones, the stop data against the executor's, the body coverage) and writes it.
"""

from __future__ import annotations

import shlex
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hri_env.bench.html_page import PageInputs, write_page
from hri_env.bench.journal import digest
from hri_env.bench.oracle import is_oracle
from hri_env.bench.runner import has_rules
from hri_env.cell import CellSpec
from hri_env.commands.arguments import display_path
from hri_env.policies.loading import NO_SHIELD, is_model_path
from hri_env.policies.spec import policy_kind, policy_path

PACKAGE_DIR = Path(__file__).resolve().parents[1]


def git_commit(folder: Path = PACKAGE_DIR) -> str:
    """The commit of the git checkout ``folder`` is in (``+dirty`` with tracked changes).

    ``unknown (...)`` when it is not in one (an installed wheel) or git is missing.
    """
    try:
        head = subprocess.run(
            ["git", "-C", str(folder), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        changes = subprocess.run(
            ["git", "-C", str(folder), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    return f"{head}+dirty" if changes else head


def _file(path: str | Path) -> dict[str, str]:
    return {"path": display_path(Path(path)), "sha256": digest(path)}


def provenance(
    argv: Sequence[str] | None,
    cell: CellSpec,
    policy_args: Sequence[str],
    labels: Mapping[str, str],
    *,
    sensor: str,
    operator: str,
    shield: str = NO_SHIELD,
) -> dict[str, Any]:
    """The ``provenance`` of ``results.json``: commit, command line, file hashes.

    Args:
        argv: The command line (None: unknown, e.g. called from Python).
        cell: The cell that ran.
        policy_args: The policy arguments (names, policy files or models).
        labels: Policy argument -> the name its runs are recorded under.
        sensor: The sensor preset or file.
        operator: The operator name, ``motions:DIR``, ``learned:MODEL`` or recording.
        shield: The shield's name or file (``none``: none).
    """
    files = {"cell": _file(cell.path), "robot URDF": _file(cell.robot.urdf_path)}
    for arg in policy_args:
        if is_oracle(arg):
            continue  # code, not a file: the commit names it
        path = Path(arg) if is_model_path(arg) else policy_path(arg)
        kind = "model" if is_model_path(arg) else policy_kind(arg)
        files[f"policy {labels[arg]} ({kind})"] = _file(path)
    if shield != NO_SHIELD:
        files["shield"] = _file(policy_path(shield))
    if Path(sensor).is_file():
        files["sensor"] = _file(sensor)
    source = operator.partition(":")[2] if ":" in operator else operator
    if source and Path(source).exists():
        files["operator"] = _file(source)
    command = shlex.join(argv) if argv else "unknown (not run from the command line)"
    return {"commit": git_commit(), "command": command, "files": files}


def write_report_page(
    document: Mapping[str, Any],
    out: Path,
    cell: CellSpec,
    timing: Any,
    policy_args: Sequence[str],
    warnings: Sequence[str] = (),
) -> Path:
    """Write ``out/report.html`` for a benchmark's ``results.json`` document.

    Args:
        document: The ``results.json`` document.
        out: The results folder (its figures go onto the page).
        cell: The cell.
        timing: The cell task's timed path (``CellSimulation.task.timing``), for the
            executor's stop figures.
        policy_args: The policy arguments: their rule files give the zones.
        warnings: What the run cannot show, as the command said it.
    """
    from hri_env.commands.coverage import DEFAULT_HEIGHT_M, coverage_report
    from hri_env.commands.thresholds import derivation
    from hri_env.human.body import BodyModel
    from hri_env.keypoints import HUMAN_KEYPOINTS
    from hri_env.robot.stop_data import stop_figures

    rules = [arg for arg in policy_args if has_rules(arg)]
    figures = [
        {
            "transition": f.transition,
            "quantity": f.quantity,
            "key": f.key,
            "stated": f.stated_value,
            "executor": f.executor_value,
            "unit": f.unit,
            "stale": f.stale,
        }
        for f in stop_figures(cell, timing)
    ]
    inputs = PageInputs(
        document=document,
        folder=out,
        cell=derivation(cell, rules),
        stop_figures=figures,
        coverage=coverage_report(BodyModel(DEFAULT_HEIGHT_M), HUMAN_KEYPOINTS, cell.human.radii_m),
        warnings=tuple(warnings),
    )
    return write_page(inputs)
