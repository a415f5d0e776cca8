"""stable-baselines3 model files: save with metadata, find, infer what a bare zip holds.

Also an rl-zoo3 run folder (its model zip, and its ``vecnormalize.pkl`` for the
observation normalization). stable-baselines3 (and torch) are imported only when a model
is loaded or a ``VecNormalize`` unpickled, so the core package works without the
``[rl]`` extra.
"""

from __future__ import annotations

import json
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

from hri_env import REMOVED_ENV_IDS
from hri_env.config import ConfigError
from hri_env.fileio import atomic_path
from hri_env.model_file.metadata import (
    ALGORITHMS,
    ENV_ID_OF_ACTION_TYPE,
    METADATA_MEMBER,
    ActionType,
    ModelMetadata,
    ObservationNormalization,
    removed_env_message,
)
from hri_env.observation import observation_space
from hri_env.robot.command import Regime


def import_sb3() -> Any:
    """The ``stable_baselines3`` module.

    Raises:
        ImportError: Naming the ``[rl]`` extra, when it is not installed.
    """
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError(
            "trained models need stable-baselines3: install the [rl] extra "
            "(pip install 'hri_env[rl]')"
        ) from exc
    return stable_baselines3


def action_type_of(action_space: Any) -> ActionType | None:
    """The action type a Gymnasium action space encodes, or None if unsupported."""
    shape = getattr(action_space, "shape", None)
    if getattr(action_space, "n", None) == len(Regime) and shape == ():
        return "discrete"
    if type(action_space).__name__ == "Box" and shape == (1,):
        return "continuous"
    if type(action_space).__name__ == "Box" and shape is not None and len(shape) == 1:
        return "operator"  # a person's velocity commands (human.learned checks the size)
    return None


def save_with_metadata(model: Any, path: str | Path, metadata: ModelMetadata) -> Path:
    """Save a stable-baselines3 model with its metadata inside the zip (atomically).

    Args:
        model: A stable-baselines3 algorithm instance.
        path: Where to write the model; ``.zip`` is appended when missing.
        metadata: What the model was trained on; must match the model's action space.

    Returns:
        The path of the saved ``.zip``.

    Raises:
        ValueError: If the metadata's algorithm or action type disagrees with ``model``.
    """
    zip_path = Path(path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_name(zip_path.name + ".zip")
    if type(model).__name__ != metadata.algorithm:
        raise ValueError(
            f"metadata.algorithm is {metadata.algorithm!r} but the model is a "
            f"{type(model).__name__}"
        )
    found = action_type_of(model.action_space)
    if found != metadata.action_type:
        raise ValueError(
            f"metadata.action_type is {metadata.action_type!r} but the model's action space "
            f"{model.action_space} is {found or 'unsupported'}"
        )
    with atomic_path(zip_path) as temp:
        with temp.open("wb") as f:
            model.save(f)
        with zipfile.ZipFile(temp, "a") as archive:
            archive.writestr(METADATA_MEMBER, metadata.to_json())
    return zip_path


def zip_data(path: Path) -> dict[str, Any]:
    """The ``data`` member of an SB3 zip (its constructor arguments and spaces, JSON)."""
    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read("data"))


def infer_algorithm(path: Path) -> str:
    """The SB3 class of a bare model zip, from its policy class and saved attributes.

    PPO and A2C share their policy class; a zip with PPO's ``clip_range`` is PPO, else A2C
    (either loads the network the same). DDPG uses TD3's policies and is read as TD3.
    """
    data = zip_data(path)
    module = str(data.get("policy_class", {}).get("__module__", ""))
    for name in ("dqn", "sac", "td3"):
        if f".{name}." in module:
            return name.upper()
    return "PPO" if "clip_range" in data else "A2C"


def find_rl_zoo_model(folder: Path) -> tuple[Path, Path | None]:
    """The model zip and ``vecnormalize.pkl`` of an rl-zoo3 run folder.

    rl-zoo3 writes ``<run>/<env>.zip`` (the final model), ``<run>/best_model.zip`` and
    ``<run>/<env>/vecnormalize.pkl``; the final model is preferred.

    Raises:
        ConfigError: If the folder holds no model zip.
    """
    zips = sorted(folder.glob("*.zip"))
    final = [z for z in zips if z.stem not in ("best_model",) and not z.stem.startswith("rl_model")]
    chosen = final or [z for z in zips if z.stem == "best_model"] or zips
    if not chosen:
        raise ConfigError(folder, "<file>", "no model .zip in this folder (an rl-zoo3 run folder)")
    return chosen[0], find_vecnormalize(chosen[0])


def find_vecnormalize(zip_path: Path) -> Path | None:
    """rl-zoo3's ``vecnormalize.pkl`` for a model: beside it or in a sub-folder beside it."""
    candidates = [
        zip_path.parent / "vecnormalize.pkl",
        *sorted(zip_path.parent.glob("*/vecnormalize.pkl")),
    ]
    return next((c for c in candidates if c.is_file()), None)


def read_vecnormalize(path: Path) -> ObservationNormalization | None:
    """The observation statistics of a pickled ``VecNormalize`` (needs stable-baselines3)."""
    import_sb3()
    try:
        with path.open("rb") as f:
            vec_normalize = pickle.load(f)  # a file the user asked to load, as SB3 does
    except (OSError, pickle.UnpicklingError, EOFError) as exc:
        raise ConfigError(path, "<file>", f"cannot read VecNormalize statistics: {exc}") from None
    return ObservationNormalization.from_vec_normalize(vec_normalize)


def removed_env_of_rl_zoo_run(zip_path: Path) -> str | None:
    """The removed env id an rl-zoo3 run's names say its model trained on, else None.

    The removed ids are :data:`hri_env.REMOVED_ENV_IDS`. rl-zoo3 names the final model
    ``<env>.zip`` and the run folder ``<env>_N``, the env id's ``/`` as ``-``
    (``logs/ppo/hri_env-IiwaCell-v3_1/hri_env-IiwaCell-v3.zip``).
    """
    for env_id in REMOVED_ENV_IDS:
        name = env_id.replace("/", "-")
        if zip_path.stem == name or re.fullmatch(rf"{re.escape(name)}_\d+", zip_path.parent.name):
            return env_id
    return None


def infer_metadata(
    model: Any, zip_path: Path, normalization: ObservationNormalization | None
) -> ModelMetadata:
    """Metadata of a model without any: what its spaces and saved attributes tell.

    Raises:
        ConfigError: For a model that is no speed-modulation policy of these envs, or an
            rl-zoo3 run of a removed env id (:func:`removed_env_of_rl_zoo_run`).
    """
    removed = removed_env_of_rl_zoo_run(zip_path)
    if removed is not None:
        raise ConfigError(
            zip_path, "<file>", f"an rl-zoo3 run (by its name): {removed_env_message(removed)}"
        )
    action_type = action_type_of(model.action_space)
    if action_type is None:
        raise ConfigError(
            zip_path,
            "<file>",
            f"the model's action space {model.action_space} is neither Discrete(3) nor a "
            "Box of shape (1,): not a speed-modulation policy of this env",
        )
    keys = tuple(getattr(model.observation_space, "spaces", {}))
    known = tuple(observation_space().keys())
    if not keys or any(k not in known for k in keys):
        raise ConfigError(
            zip_path,
            "<file>",
            f"the model's observation space {model.observation_space} is not a Dict of the "
            f"env's keys ({', '.join(known)})",
        )
    seed = getattr(model, "seed", None)
    return ModelMetadata(
        algorithm=type(model).__name__ if type(model).__name__ in ALGORITHMS else "PPO",
        env_id=ENV_ID_OF_ACTION_TYPE[action_type],
        observation_keys=keys,
        action_type=action_type,
        training_seed=seed if isinstance(seed, int) else None,
        timesteps=int(getattr(model, "num_timesteps", 0)),
        cell_file="",
        normalization=normalization,
        source="inferred",
    )
