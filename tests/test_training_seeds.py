"""``hri-env train --seeds``: several seeds, each its own run folder, side by side on Ray."""

import importlib.util
from pathlib import Path

import pytest

from hri_env.cli import main
from hri_env.commands.arguments import seed_list

CONFIG = Path(__file__).parent.parent / "configs" / "ppo_discrete.toml"
TINY = [
    "n_envs=1",
    "env.cycles=1",
    "hyperparameters.n_steps=64",
    "hyperparameters.batch_size=32",
    "hyperparameters.n_epochs=1",
    "hyperparameters.policy_kwargs.net_arch=[8]",
    "checkpoint_every_steps=0",
    "evaluation.every_steps=0",
    "evaluation.seeds=[7]",
    "evaluation.cycles=1",
]


def test_seed_lists():
    assert seed_list("0-4") == (0, 1, 2, 3, 4)
    assert seed_list("3, 0-1") == (3, 0, 1)
    for bad, message in [("4-2", "runs backwards"), ("0-2,1", "given twice"), ("a", "ranges")]:
        with pytest.raises(Exception, match=message):
            seed_list(bad)


def test_backend_without_seeds_is_an_argument_error(capsys):
    assert main(["train", str(CONFIG), "--backend", "ray"]) == 2
    assert "--backend and --address need --seeds" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs the [ray] extra")
@pytest.mark.extras
def test_two_seeds_train_side_by_side_on_ray(local_ray, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from hri_env.policies import load

    argv = ["train", str(CONFIG), "--seeds", "0-1", "--backend", "ray", "--timesteps", "64",
            "--out", str(tmp_path), "--no-progress"]  # fmt: skip
    for override in TINY:
        argv += ["--set", override]
    assert main(argv) == 0
    out = capsys.readouterr().out
    models = [load(tmp_path / f"seed_{seed}" / "model.zip") for seed in (0, 1)]
    assert [m.metadata.training_seed for m in models] == [0, 1]
    assert all(m.metadata.timesteps == 64 for m in models)
    assert "seed 0: trained 64 steps" in out and "seed 1: trained 64 steps" in out
    # two seeds, two different initial networks: the seed reached each run
    first, second = (m.model.policy.state_dict() for m in models)
    assert any((first[k] != second[k]).any() for k in first)
