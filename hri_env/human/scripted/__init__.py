"""Scripted operators: a person who waits outside the cell and visits it now and then.

Variants (``SCRIPTED_VARIANTS``):

- ``replace_object``: walks to the table edge in front of one of the objects,
  reaches it with the hand on its side (middle of the hand at the object centre),
  dwells, retracts and walks back.
- ``lean_in``: walks to the table edge, leans the trunk and head over the table
  toward the robot with both hands on the table, dwells, straightens up, leaves.
- ``reach_across``: reaches into the robot's path between the objects and sweeps
  the hand across it to the other side of the path, then leaves.
- ``walk_past``: walks along the table edge from one side of the cell to the other
  without reaching, then returns to the standby spot.

Variants that react to the robot (``REACTING_VARIANTS``; shown the robot each frame
through ``observe_robot``, they wait at the table holding still until they see what
they wait for, then move from that moment on):

- ``lean_over``: walks round to a side edge beside the transfer path and, once the
  robot moves, leans trunk and head deep over the table into its path.
- ``reach_into_path``: at the +x edge, puts a hand and forearm into the transfer path
  at a random moment while the robot moves.
- ``handover_early``: reaches for an object as the robot's hand comes down to it,
  before the robot has let it go.

Walks and turns step (``gait.py``); no hand goes below the table top over the table
(``table.py``).

The parts, each a small public API for the next:

- :mod:`~hri_env.human.scripted.schedule`: minimum-jerk segments, :class:`Visit`;
- :mod:`~hri_env.human.scripted.primitives`: walk, turn, approach, reach, lean;
- :mod:`~hri_env.human.scripted.episode`: what one episode drew and planned;
- :mod:`~hri_env.human.scripted.variants`: one visit planner per variant;
- :mod:`~hri_env.human.scripted.operator`: :class:`ScriptedOperator`.
"""

from hri_env.human.scripted.operator import ScriptedOperator
from hri_env.human.scripted.schedule import Visit
from hri_env.presets import REACTING_VARIANTS, SCRIPTED_VARIANTS

__all__ = ["REACTING_VARIANTS", "SCRIPTED_VARIANTS", "ScriptedOperator", "Visit"]
