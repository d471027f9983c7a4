"""Observation builders: what a robot sees, for each observation kind.

* ``paper``: the whole map as the paper's ``(rows, cols)`` uint8 grid of cell
  codes (EMPTY 0, WALL 1, HUMAN 2, ROBOT 3, EXIT 4); no channel tells a robot
  which one it is. Both engines offer it (the physics engine rasterises its
  continuous positions), so a grid-trained policy runs in physics unchanged.
* ``continuous`` (physics mode): see :mod:`evac2d.engines.physics`.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from evac2d.engines.base import EXIT, Engine


def paper_space(shape: tuple[int, int]) -> spaces.Box:
    """The ``paper`` observation space for a map of ``shape``."""
    return spaces.Box(low=0, high=EXIT, shape=shape, dtype=np.uint8)


def observation_space(kind: str, engine: Engine) -> spaces.Space:
    """The observation space of ``kind`` for robots of ``engine``.

    Raises:
        ValueError: The engine does not offer this kind.
    """
    if kind == "paper":
        return paper_space(engine.grid_map.shape)
    if kind == "continuous" and hasattr(engine, "continuous_space"):
        return engine.continuous_space()
    raise ValueError(f"observation kind {kind!r} is not available in the {engine.mode} mode")


def observe(kind: str, engine: Engine, robot: int) -> np.ndarray:
    """Robot ``robot``'s observation of kind ``kind`` (a fresh array)."""
    if kind == "paper":
        return engine.code_grid()
    return engine.continuous_observation(robot)
