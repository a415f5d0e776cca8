"""The ``hri-env`` parser: only the command that runs is imported; plain help texts."""

import argparse
import json
import re
import subprocess
import sys

import pytest

from hri_env.cli import SUBCOMMANDS, build_parser, main
from hri_env.commands.arguments import HelpFormatter, plain_text

HEAVY = (
    "pybullet",
    "pinocchio",
    "filterpy",
    "torch",
    "stable_baselines3",
    "matplotlib",
    "scipy",
    "numba",
)
"""Modules that a parser, --help or the thresholds command must not load."""

SCRIPT = """
import contextlib, io, json, sys
from hri_env.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        rc = main(sys.argv[1:])
    except SystemExit as exc:
        rc = exc.code
loaded = sorted({name.split('.')[0] for name in sys.modules} & set(HEAVY))
print(json.dumps({"rc": rc, "loaded": loaded, "stdout": out.getvalue()}))
"""


def _run_cli(args: list[str]) -> dict:
    code = f"HEAVY = {HEAVY!r}\n{SCRIPT}"
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.parametrize(
    "args", [["thresholds"], ["--help"], *([name, "--help"] for name in SUBCOMMANDS)]
)
def test_parsing_and_thresholds_load_no_heavy_module(args):
    result = _run_cli(args)
    assert result["rc"] == 0
    assert result["stdout"].strip()
    assert result["loaded"] == []


def test_running_a_robot_model_command_does_load_them():
    # The same check sees the robot model's modules once a command needs them.
    result = _run_cli(["derive-radii", "--samples", "16", "--configurations", "0"])
    assert result["rc"] == 0
    assert "pinocchio" in result["loaded"]


def test_an_unknown_command_lists_the_known_ones(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser([]).parse_args(["nope"])
    assert exc.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err


def _sub_parser(name: str) -> argparse.ArgumentParser:
    parser = build_parser([name])
    (subparsers,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return subparsers.choices[name]


@pytest.mark.parametrize("name", list(SUBCOMMANDS))
def test_help_is_plain_words_with_every_default(name):
    sub_parser = _sub_parser(name)
    text = sub_parser.format_help()
    assert "``" not in text and not re.search(r":[a-z]+:`", text), text
    formatter = HelpFormatter(prog=f"hri-env {name}")
    for action in sub_parser._actions:
        default = action.default
        # No default to show: none, a flag, an empty string (0 is a default: shown).
        nothing = default is None or default is False or default == "" or default == ()
        if action.option_strings and not nothing and default is not argparse.SUPPRESS:
            shown = formatter._get_help_string(action) % {"default": default}
            assert "default" in shown, f"{name} {action.option_strings[0]}: {shown}"
            assert str(default) in shown or "default: the" in shown, shown
            assert shown.count("default") == 1, f"{name}: shown twice: {shown}"


def test_speed_help_names_the_profile_output_in_full():
    text = " ".join(_sub_parser("speed").format_help().split())
    assert "cProfile one simulation run into FILE and print its top 15 functions" in text
    assert "- simulation: CellSimulation at full speed" in text


def test_plain_text_strips_roles_and_literals():
    text = (
        "A :class:`~hri_env.sim.cell_sim.CellSimulation`, :func:`hri_env.policies.load` and ``x``."
    )
    assert plain_text(text) == "A CellSimulation, hri_env.policies.load and x."


def test_version_prints_the_package_version(capsys):
    import hri_env

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"hri-env {hri_env.__version__}"
