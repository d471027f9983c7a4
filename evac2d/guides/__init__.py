"""Scripted guides: the straight-to-the-exit guide and the shepherd, and what they know of the world.

Pure Python over an engine (no PettingZoo, SB3 or matplotlib), below the envs
and the evaluation: the evaluation runs them as policies
(:mod:`evac2d.eval.policies`), and the ``local`` observation runs the
shepherd's planner for its ``shepherd_claims`` plane
(:mod:`evac2d.envs.observations`).

* :mod:`evac2d.guides.world`: map tables (distance fields, line of sight,
  door spots) and the scene of one round.
* :mod:`evac2d.guides.scripted`: :class:`ScriptedGuide` and :class:`ShepherdGuide`.
"""

from evac2d.guides.scripted import ScriptedGuide, ShepherdGuide

__all__ = ["ScriptedGuide", "ShepherdGuide"]
