"""evac2d: robot-guided emergency evacuation with multi-agent reinforcement learning.

Importing the package registers the PettingZoo env ids ``evac2d/Grid-v0`` and
``evac2d/Physics-v0`` (AEC and Parallel).
"""

from evac2d.config import ConfigError, ScenarioConfig, load_scenario, preset
from evac2d.envs import make_env, register_envs
from evac2d.maps import GridMap, MapError, load_map

__version__ = "0.1.0"
__all__ = ["ConfigError", "GridMap", "MapError", "ScenarioConfig", "load_map", "load_scenario", "make_env",
           "preset", "__version__"]

register_envs()
