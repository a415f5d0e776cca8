"""Names of the built-in operators and sensor presets.

They live at the lowest layer so the ``hri-env`` parser can offer them without
importing the operator and simulation modules that build them.
"""

from typing import Final

REACTING_VARIANTS: Final[tuple[str, ...]] = ("lean_over", "reach_into_path", "handover_early")
"""Scripted variants that watch the robot (``observe_robot``) and time their move by it."""

SCRIPTED_VARIANTS: Final[tuple[str, ...]] = (
    "replace_object",
    "lean_in",
    "reach_across",
    "walk_past",
    *REACTING_VARIANTS,
)
"""Scripted operator variants (``hri_env.human.scripted``)."""

OPERATOR_NAMES: Final[tuple[str, ...]] = (*SCRIPTED_VARIANTS, "none")
"""Operator names accepted by ``make_operator`` (besides the path of a recording)."""

SENSOR_PRESETS: Final[tuple[str, ...]] = (
    "perfect",
    "nominal",
    "dropout_50",
    "dropout_90",
    "dropout_99",
    "laggy",
    "noisy",
)
"""Sensor presets (``hri_env.perception.sensor_file.sensor_model``): ``perfect`` and
``nominal`` are ``SensorConfig``'s, the others the shipped ``assets/sensors/<name>.toml``."""
