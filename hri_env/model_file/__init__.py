"""Trained-model files: the metadata inside a model's zip, and stable-baselines3 files.

A trained model is one file: ``NAME.zip`` as ``model.save`` writes it, with its metadata
(:class:`ModelMetadata`) as one more member, ``hri_env_metadata.json``. Also read: the
older layout (a side-car ``NAME.json``), a bare ``model.save`` zip and an rl-zoo3 run
folder, whose metadata is inferred (a :class:`ModelMetadataWarning` says so).

A low layer of its own: the robot's policies (:mod:`hri_env.policies.sb3`), the learned
operator (:mod:`hri_env.human.learned`) and training all read and write this format.
"""

from hri_env.model_file.metadata import (
    ACTION_TYPES,
    ALGORITHMS,
    ENV_ID_OF_ACTION_TYPE,
    METADATA_MEMBER,
    ActionType,
    ModelMetadata,
    ModelMetadataWarning,
    ObservationNormalization,
    metadata_path,
    read_metadata,
    removed_env_message,
)
from hri_env.model_file.sb3_files import (
    action_type_of,
    find_rl_zoo_model,
    find_vecnormalize,
    import_sb3,
    infer_algorithm,
    infer_metadata,
    read_vecnormalize,
    save_with_metadata,
    zip_data,
)

__all__ = [
    "ACTION_TYPES",
    "ALGORITHMS",
    "ENV_ID_OF_ACTION_TYPE",
    "METADATA_MEMBER",
    "ActionType",
    "ModelMetadata",
    "ModelMetadataWarning",
    "ObservationNormalization",
    "action_type_of",
    "find_rl_zoo_model",
    "find_vecnormalize",
    "import_sb3",
    "infer_algorithm",
    "infer_metadata",
    "metadata_path",
    "read_metadata",
    "read_vecnormalize",
    "removed_env_message",
    "save_with_metadata",
    "zip_data",
]
