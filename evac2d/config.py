"""Scenario configuration: one frozen, validated object, presets, TOML loading.

A :class:`ScenarioConfig` holds every parameter of the paper's experiments
(and of the physics mode). Build one from keyword arguments
(:meth:`ScenarioConfig.from_dict`), from a preset (:func:`preset`) or from a
TOML file (:func:`load_scenario`). Unknown keys, out-of-range values and
combinations that cannot work (all reward weights 0, a physics decision step
of millions of substeps) fail with :class:`ConfigError`, one line naming the
key and what is valid. Numpy scalars (``np.int64(20)``, ``np.float32(7.0)``)
are taken as the Python numbers they hold, a :class:`pathlib.Path` map as its
text. What depends on the map (a body wider than a cell or a door) is known
only once the map is loaded: :func:`check_physics_fits`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from evac2d.errors import InputError
from evac2d.mapgen import GeneratorParams

MAX_DISTANCE_CELLS = 1000.0
"""Largest ``vision``, ``collect_distance`` and ``|robot_handicap|``, in cells: more than any map spans."""
MAX_SUBSTEPS = 1000
"""Most physics substeps per decision step (``decision_dt_s / substep_dt_s``); more is a hang, not a model."""
MAX_DECISION_DT_S = 10.0
"""Longest physics decision step, in seconds (also when ``decision_dt_s = 0`` derives it from the map)."""


class ConfigError(InputError):
    """An unknown key or an invalid value in a configuration."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (paper-semantics.md, "Robot move and reward").

    A term whose weight is 0 drops out of the weighted mean.
    """

    exit: float = 1.0
    collide: float = 1.0
    wall: float = 1.0
    penalty: float = 0.0
    goal: float = 1.0
    count_exited: float = 1.0
    collect: float = 0.0
    num_follow: float = 0.0
    hum_dist: float = 0.0

    def __post_init__(self) -> None:
        _check_weights(self, "rewards", math.inf, "a finite number >= 0")


@dataclass(frozen=True)
class EvacuationRewards:
    """Weights of the team reward of the ``evacuate`` objective (see :mod:`evac2d.rewards`).

    Every robot inside receives the team terms of a step plus its own contact terms::

        R = human_out * (humans out this step) - time (every step)
            - stranded * (humans inside, on the last step only)
            - collide * (hit a robot or human) - wall * (hit a wall)
            - early_exit * (humans inside when this robot leaves)

    Attributes:
        human_out: Paid for each human who gets out.
        time: Charged every decision step (per robot inside).
        stranded: Charged for each human still inside when the episode ends.
        collide: Charged for a robot's contact with a robot or a human.
        wall: Charged for a robot's contact with a wall.
        early_exit: Charged per human still inside when a robot leaves the building.
    """

    human_out: float = 1.0
    time: float = 0.01
    stranded: float = 1.0
    collide: float = 0.05
    wall: float = 0.05
    early_exit: float = 0.2

    def __post_init__(self) -> None:
        _check_weights(self, "evacuation", 100.0, "a finite number in [0, 100]")


@dataclass(frozen=True)
class PhysicsParams:
    """Parameters of the physics mode, SI units.

    Attributes:
        human_radius_m: Radius of a human body.
        robot_radius_m: Radius of a robot body.
        human_mass_kg: Mass of a human body.
        robot_mass_kg: Mass of a robot body.
        human_speed_mps: Mean desired (free) walking speed of humans (Weidmann 1993: 1.34 m/s).
        human_speed_std_mps: Standard deviation of the per-human desired speed
            (normal, clipped to [0.5, 2.0] x mean); 0 gives every human the mean.
            Default 0.26 m/s, the spread of free walking speeds behind Weidmann's
            fundamental diagram (Weidmann 1993).
        robot_max_speed_mps: Speed of a robot's velocity command.
        relaxation_time_s: Time constant of the driving force toward a robot's
            commanded velocity (social force model's tau).
        max_force_n: Cap on the driving force's magnitude.
        decision_dt_s: Simulated time per decision step; 0 means the time a
            human at free speed needs for one cell (one grid round).
        substep_dt_s: Largest physics substep.
        human_relaxation_time_s: Time constant of the driving force toward a human's
            desired velocity. The collision-free speed model is first order (its
            velocity applies at once); 0.05 s, the largest substep, is as close to
            that as the integration allows without the force overshooting.
        human_time_gap_s: Time gap ``T`` of the humans' collision-free speed model
            (Tordeux, Chraibi and Seyfried 2016, :mod:`evac2d.humans.csm`): a human
            walks no faster than the free space to the nearest body in front divided
            by this time; 0 disables the speed rule. Published default 1 s (JuPedSim);
            0.65 s here, calibrated on Weidmann's fundamental diagram (RiMEA 4).
        human_neighbour_repulsion: Strength ``a`` of the model's direction term
            turning a human away from its neighbours; 0: none. Default 8 (JuPedSim).
        human_neighbour_range_m: Range ``D`` of that repulsion. Default 0.1 m (JuPedSim).
        human_wall_repulsion: Strength ``a_w`` of the repulsion from walls; 0: none.
            Published default 5 (JuPedSim); 0 here: pymunk's walls are rigid and people
            pressed against a door frame would be turned away from it (see
            :mod:`evac2d.humans.csm`).
        human_wall_range_m: Range ``D_w`` of the repulsion from walls. Default 0.02 m (JuPedSim).

    Robots drive no faster than :attr:`ROBOT_SPEED_LIMIT_MPS` (3 m/s).
    """

    human_radius_m: float = 0.2
    robot_radius_m: float = 0.25
    human_mass_kg: float = 80.0
    robot_mass_kg: float = 80.0
    human_speed_mps: float = 1.34
    human_speed_std_mps: float = 0.26
    robot_max_speed_mps: float = 1.34
    relaxation_time_s: float = 0.5
    max_force_n: float = 2000.0
    decision_dt_s: float = 0.0
    substep_dt_s: float = 0.05
    human_time_gap_s: float = 0.65
    human_relaxation_time_s: float = 0.05
    human_neighbour_repulsion: float = 8.0
    human_neighbour_range_m: float = 0.1
    human_wall_repulsion: float = 0.0
    human_wall_range_m: float = 0.02

    ROBOT_SPEED_LIMIT_MPS = 3.0  # not annotated: a class constant, not a field
    """Top speed a robot may be commanded (``robot_max_speed_mps``), in m/s.

    About a running human's speed and twice that of typical indoor service
    robots (about 1.5 m/s). It is also what the physics integration handles
    safely: at the largest substep (0.05 s) a robot moves at most 0.15 m per
    substep, less than the radius of any body, so pymunk's contact solver never
    has a body skip past a wall or deep into another body. At 20 m/s a robot
    moves 1 m per substep: the wall safety net fires and bodies nearly pass
    through each other (the stress test in ``tests/test_validation.py``).
    """

    def __post_init__(self) -> None:
        _coerce_numbers(self)
        for f in fields(self):
            value = getattr(self, f.name)
            _require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
                     f"physics.{f.name}", value, "a finite number")
        _check_physics_ranges(self)


PHYSICS_RANGES: dict[str, tuple[float, float, str]] = {
    "human_radius_m": (0.05, 0.5, "metres; an adult is about 0.2"),
    "robot_radius_m": (0.05, 1.0, "metres"),
    "human_mass_kg": (1.0, 1000.0, "kg"),
    "robot_mass_kg": (1.0, 1000.0, "kg"),
    "human_speed_mps": (0.1, 5.0, "m/s; walking is about 1.34"),
    "human_speed_std_mps": (0.0, 2.0, "m/s; 0: every human at the mean"),
    "robot_max_speed_mps": (0.1, PhysicsParams.ROBOT_SPEED_LIMIT_MPS,
                            "m/s; faster robots tunnel through walls and bodies"),
    "relaxation_time_s": (0.05, 10.0, "seconds; not below the largest substep, or the driving force overshoots"),
    "max_force_n": (1.0, 1e6, "newtons"),
    "decision_dt_s": (0.01, MAX_DECISION_DT_S, "seconds; or 0: one cell at free speed"),
    "substep_dt_s": (0.001, 0.05, "seconds"),
    "human_time_gap_s": (0.0, 10.0, "seconds; 0: no speed-headway rule"),
    "human_relaxation_time_s": (0.05, 10.0, "seconds; not below the largest substep, or the driving force "
                                            "overshoots"),
    "human_neighbour_repulsion": (0.0, 100.0, "0: no repulsion"),
    "human_neighbour_range_m": (0.001, 1.0, "metres"),
    "human_wall_repulsion": (0.0, 100.0, "0: no repulsion"),
    "human_wall_range_m": (0.001, 1.0, "metres"),
}
"""Valid ``[low, high]`` of each :class:`PhysicsParams` field (``decision_dt_s`` may also be 0)."""


def _check_physics_ranges(params: PhysicsParams) -> None:
    """The ranges of :data:`PHYSICS_RANGES` and the substep count; fields not listed need only be finite."""
    for name, (low, high, unit) in PHYSICS_RANGES.items():
        value = getattr(params, name)
        if name == "decision_dt_s" and value == 0:
            continue
        _require(low <= value <= high, f"physics.{name}", value, f"a number in [{low:g}, {high:g}] ({unit})")
    if params.decision_dt_s > 0:
        _check_substeps(params.decision_dt_s, params, "")


def _check_substeps(decision_dt_s: float, params: PhysicsParams, why: str) -> None:
    substeps = math.ceil(decision_dt_s / params.substep_dt_s - 1e-9)
    _require(substeps <= MAX_SUBSTEPS, "physics.decision_dt_s", params.decision_dt_s,
             f"at most {MAX_SUBSTEPS} substeps per decision step, but {why}{decision_dt_s:g} s / physics.substep_dt_s "
             f"{params.substep_dt_s:g} s makes {substeps}; raise substep_dt_s or shorten the decision step")


EXIT_MODES = ("map", "random_top", "random_any")
OBSERVATION_KINDS = ("paper", "paper_ego", "local", "continuous")
OBJECTIVES = ("paper", "evacuate")
GENERATED_MAP = "generated"
"""``map = "generated"``: every episode draws a building from the map generator (``map_seeds``)."""
RULE_SETS = ("paper",)


LOCAL_ONLY_FIELDS = ("compass", "exit_view", "claim", "claim_memory", "shepherd_claims", "relative_distances")
"""The true-or-false scenario fields that add to the ``local`` observation (and need it)."""


@dataclass(frozen=True)
class ScenarioConfig:
    """Every parameter of one evacuation scenario.

    Attributes:
        map: Built-in map name or path to a ``.map`` file.
        n_robots: Number of guide robots (the agents).
        n_humans: Number of humans.
        exits: ``"map"`` uses the map's doors; ``"random_top"`` places one
            random 2-cell door in the top wall per episode (the paper's
            randomized-exit experiment); ``"random_any"`` on any wall.
        vision: Human vision radius in cells.
        random_move_prob: Probability that a human moves at random in a round.
        robot_handicap: Added to a robot's distance when a human chooses whom
            to follow (exits are preferred).
        collect_distance: Radius in cells of the shaping terms ``collect`` and
            ``num_follow``.
        rewards: Weights of the reward terms.
        goal_offset: Added to the ``goal`` term (the paper's R_goalnew uses -0.25).
        max_cycles: Episode truncation, counted in robot turns (every robot's
            turn counts, also of robots already done), as in the paper.
        observation: ``"paper"`` (the whole uint8 code grid, the same for every
            robot), ``"paper_ego"`` (the same grid, the observer's cell marked),
            ``"local"`` (an egocentric window of ``window`` x ``window`` cells,
            any map size, both modes) or ``"continuous"`` (physics mode only);
            see :mod:`evac2d.envs.observations`.
        objective: ``"paper"`` (the episode ends when every robot is out; the
            paper's reward) or ``"evacuate"`` (it ends when every human is out;
            team reward of :class:`EvacuationRewards`; needs ``n_humans >= 1``).
        evacuation: Weights of the ``evacuate`` objective's reward.
        window: Side in cells of the ``local`` observation's window (odd).
        compass: Append to the ``local`` observation the directions of the moves down its
            ``needy_distance`` and ``exit_distance`` planes (4 numbers; ``local`` only).
        exit_view: Add to the ``local`` observation a plane of the cells from which an exit is
            in sight within vision (``local`` only).
        claim: Add to the ``local`` observation a plane of the walking distance to the unattended
            humans the observer claims (it is the nearest free robot to them) and their number
            (``local`` only).
        claim_memory: With ``claim``, a robot that humans now follow keeps the humans it claimed
            at the last deal while they are unattended, as the shepherd's fetching robot keeps
            its claim when humans join it on the way (``local`` only).
        shepherd_claims: With ``claim``, the claim plane shows the human the scripted shepherd's
            planner sends the observer to (at most one; :class:`evac2d.guides.scripted.ShepherdGuide`,
            its claims with their depth, stickiness and memory) instead of the deal to the
            nearest free robot (``local`` only; not with ``claim_memory``).
        relative_distances: The ``local`` observation's distance planes are read from the
            observer's cell: 0.5 there, :data:`~evac2d.envs.observations.RELATIVE_SPAN` cells
            nearer 0 and farther 1 (``local`` only).
        map_seeds: ``[first, last)`` generator seeds of ``map = "generated"``;
            each episode draws one seed from the range.
        time_limit_s: Physics mode: truncate after this much simulated time
            (0: no limit besides ``max_cycles``).
        generator: Options of the map generator (:class:`evac2d.mapgen.GeneratorParams`)
            for ``map = "generated"``: sizes, rooms, exits, obstacle density.
        rules: Rule set of the grid engine; ``"paper"`` reproduces the paper.
        physics: Parameters of the physics mode.
    """

    map: str = "baseline"
    n_robots: int = 3
    n_humans: int = 10
    exits: str = "map"
    vision: float = 7.0
    random_move_prob: float = 0.25
    robot_handicap: float = 2.0
    collect_distance: float = 7.0
    rewards: RewardWeights = field(default_factory=RewardWeights)
    goal_offset: float = 0.0
    max_cycles: int = 1000
    observation: str = "paper"
    rules: str = "paper"
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    objective: str = "paper"
    evacuation: EvacuationRewards = field(default_factory=EvacuationRewards)
    window: int = 15
    compass: bool = False
    exit_view: bool = False
    claim: bool = False
    claim_memory: bool = False
    shepherd_claims: bool = False
    relative_distances: bool = False
    map_seeds: tuple[int, int] = (0, 1000)
    time_limit_s: float = 0.0
    generator: GeneratorParams = field(default_factory=GeneratorParams)

    def __post_init__(self) -> None:
        _coerce_numbers(self)
        if isinstance(self.map, os.PathLike):
            object.__setattr__(self, "map", os.fspath(self.map))
        _require(isinstance(self.map, str) and self.map.strip() != "", "map", self.map,
                 "a built-in map name or a path to a .map file")
        _require(_is_int(self.n_robots) and 1 <= self.n_robots <= 64, "n_robots", self.n_robots,
                 "an integer in [1, 64]")
        _require(_is_int(self.n_humans) and 0 <= self.n_humans <= 10_000, "n_humans", self.n_humans,
                 "an integer in [0, 10000]")
        _require(self.exits in EXIT_MODES, "exits", self.exits, f"one of {', '.join(EXIT_MODES)}")
        _require(_is_num(self.vision) and 0 <= self.vision <= MAX_DISTANCE_CELLS, "vision", self.vision,
                 f"a number in [0, {MAX_DISTANCE_CELLS:g}] (cells)")
        _require(_is_num(self.random_move_prob) and 0 <= self.random_move_prob <= 1, "random_move_prob",
                 self.random_move_prob, "a number in [0, 1]")
        _require(_is_num(self.robot_handicap) and abs(self.robot_handicap) <= MAX_DISTANCE_CELLS, "robot_handicap",
                 self.robot_handicap, f"a number in [-{MAX_DISTANCE_CELLS:g}, {MAX_DISTANCE_CELLS:g}] (cells)")
        _require(_is_num(self.collect_distance) and 0 < self.collect_distance <= MAX_DISTANCE_CELLS,
                 "collect_distance", self.collect_distance, f"a number in (0, {MAX_DISTANCE_CELLS:g}] (cells)")
        _require(isinstance(self.rewards, RewardWeights), "rewards", self.rewards, "a table of reward weights")
        _require(_is_num(self.goal_offset) and -1 <= self.goal_offset <= 1, "goal_offset", self.goal_offset,
                 "a number in [-1, 1]")
        _require(_is_int(self.max_cycles) and self.max_cycles >= 1, "max_cycles", self.max_cycles,
                 "an integer >= 1 (robot turns)")
        _require(self.observation in OBSERVATION_KINDS, "observation", self.observation,
                 f"one of {', '.join(OBSERVATION_KINDS)}")
        _require(self.rules in RULE_SETS, "rules", self.rules, f"one of {', '.join(RULE_SETS)}")
        _require(isinstance(self.physics, PhysicsParams), "physics", self.physics, "a table of physics parameters")
        _require(self.objective in OBJECTIVES, "objective", self.objective, f"one of {', '.join(OBJECTIVES)}")
        _require(isinstance(self.evacuation, EvacuationRewards), "evacuation", self.evacuation,
                 "a table of evacuation reward weights")
        _require(_is_int(self.window) and 5 <= self.window <= 63 and self.window % 2 == 1, "window", self.window,
                 "an odd integer in [5, 63] (cells)")
        for key in LOCAL_ONLY_FIELDS:
            value = getattr(self, key)
            _require(isinstance(value, (bool, np.bool_)), key, value, "true or false")
            if value and self.observation != "local":
                raise ConfigError(f"invalid value for {key!r}: true, but it is a part of the 'local' observation "
                                  f"and the observation is {self.observation!r}; valid: observation = 'local', "
                                  f"or {key} = false")
        if self.claim_memory and not self.claim:
            raise ConfigError("invalid value for 'claim_memory': true, but it keeps the claims of the claim plane "
                              "and claim is false; valid: claim = true, or claim_memory = false")
        if self.shepherd_claims and not self.claim:
            raise ConfigError("invalid value for 'shepherd_claims': true, but it chooses the claims of the claim "
                              "plane and claim is false; valid: claim = true, or shepherd_claims = false")
        if self.shepherd_claims and self.claim_memory:
            raise ConfigError("invalid value for 'shepherd_claims': true, but claim_memory is true too and the "
                              "shepherd keeps its own claims; valid: one of them")
        seeds = self.map_seeds
        if isinstance(seeds, (list, tuple, np.ndarray)):
            object.__setattr__(self, "map_seeds", seeds := tuple(_plain_number(v) for v in seeds))
        _require(isinstance(seeds, tuple) and len(seeds) == 2 and all(_is_int(v) and v >= 0 for v in seeds)
                 and seeds[0] < seeds[1], "map_seeds", self.map_seeds,
                 "[first, last): two integers >= 0 with first < last")
        _require(isinstance(self.generator, GeneratorParams), "generator", self.generator,
                 "a table of map generator options")
        _require(_is_num(self.time_limit_s) and self.time_limit_s >= 0, "time_limit_s", self.time_limit_s,
                 "a number >= 0 (seconds; 0: no limit)")
        if self.objective == "evacuate" and self.n_humans == 0:
            raise ConfigError("invalid value for 'n_humans': 0, but the 'evacuate' objective ends when every human "
                              "is out, so the episode would be over before it starts; valid: n_humans >= 1, or "
                              "objective = 'paper'")
        weights = self.rewards if self.objective == "paper" else self.evacuation
        table = "rewards" if self.objective == "paper" else "evacuation"
        if not any(getattr(weights, f.name) for f in fields(weights)):
            raise ConfigError(f"invalid value for {table!r}: every weight is 0, so every reward of the "
                              f"{self.objective!r} objective is 0 and robots learn nothing; valid: at least one "
                              f"{table}.* weight > 0 ({', '.join(f.name for f in fields(weights))})")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], base: ScenarioConfig | None = None,
                  source: str = "") -> ScenarioConfig:
        """Build a configuration from plain values, on top of ``base``.

        ``rewards`` and ``physics`` may be mappings (merged over the base's) or
        the dataclasses themselves. A ``preset`` key names the base preset.

        Raises:
            ConfigError: Unknown key or invalid value; the message names it.
        """
        prefix = f"{source}: " if source else ""
        values = dict(values)
        if "preset" in values:
            name = values.pop("preset")
            if base is not None:
                raise ConfigError(f"{prefix}'preset' cannot be combined with a base configuration")
            try:
                base = preset(name)
            except ConfigError as error:
                raise ConfigError(f"{prefix}{error}") from None
        base = base or cls()
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - valid)
        if unknown:
            raise ConfigError(f"{prefix}unknown scenario key {unknown[0]!r}; valid keys: "
                              f"preset, {', '.join(sorted(valid))}")
        changes: dict[str, Any] = {}
        for key, value in values.items():
            if key == "rewards":
                value = _merge_table(RewardWeights, base.rewards, value, "rewards", prefix)
            elif key == "physics":
                value = _merge_table(PhysicsParams, base.physics, value, "physics", prefix)
            elif key == "evacuation":
                value = _merge_table(EvacuationRewards, base.evacuation, value, "evacuation", prefix)
            elif key == "generator":
                value = _merge_table(GeneratorParams, base.generator, value, "generator", prefix)
            changes[key] = value
        try:
            return dataclasses.replace(base, **changes)
        except ConfigError as error:
            raise ConfigError(f"{prefix}{error}") from None

    def to_dict(self) -> dict[str, Any]:
        """Plain values, as a TOML file would hold them."""
        values = dataclasses.asdict(self)
        values["map_seeds"] = list(self.map_seeds)
        values["generator"] = {k: list(v) if isinstance(v, tuple) else v for k, v in values["generator"].items()}
        return values


def _merge_table(cls: type, base: Any, value: Any, name: str, prefix: str) -> Any:
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise ConfigError(f"{prefix}{name} must be a table, not {value!r}")
    valid = {f.name for f in fields(cls)}
    unknown = sorted(set(value) - valid)
    if unknown:
        raise ConfigError(f"{prefix}unknown key '{name}.{unknown[0]}'; valid keys: {', '.join(sorted(valid))}")
    try:
        return dataclasses.replace(base, **dict(value))
    except (ConfigError, ValueError) as error:  # GeneratorParams raises ValueError naming the field
        raise ConfigError(f"{prefix}{error}") from None


def _plain_number(value: Any) -> Any:
    """A numpy scalar as the Python number it holds (``np.int64(20)`` -> ``20``); anything else as is."""
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def _coerce_numbers(instance: Any) -> None:
    """Replace numpy scalars among a frozen dataclass's fields by Python numbers (validation sees plain values)."""
    for f in fields(instance):
        value = getattr(instance, f.name)
        plain = _plain_number(value)
        if plain is not value:
            object.__setattr__(instance, f.name, plain)


def check_physics_fits(params: PhysicsParams, grid_map: Any) -> None:
    """Raise :class:`ConfigError` if the physics mode cannot work on ``grid_map`` with ``params``.

    The checks the map's cell size decides: every body fits on one cell
    (walls are flush with wall cells, so a body wider than a cell cannot stand
    between two walls or pass a one-cell corridor; doors are at least a cell
    wide, so it then fits every door; the message names a door it cannot
    pass too), and a decision step of ``decision_dt_s = 0`` (one cell at free
    speed) stays within :data:`MAX_DECISION_DT_S` and :data:`MAX_SUBSTEPS`.
    Called on the way from a scenario to a physics engine
    (:func:`evac2d.envs.pettingzoo.make_engine`).

    Args:
        params: The physics parameters.
        grid_map: The loaded map (:class:`evac2d.maps.GridMap`: ``cell_size_m``,
            ``exit_groups``, ``name``); for generated buildings, the plan's base map.

    Raises:
        ConfigError: One line naming the ``physics.*`` key, the map and the valid bound on it.
    """
    cell = float(grid_map.cell_size_m)
    where = f"map {grid_map.name!r}"
    bodies = (("robot", "robot_radius_m", params.robot_radius_m), ("human", "human_radius_m", params.human_radius_m))
    doors = sorted((len(group) * cell, k) for k, group in enumerate(grid_map.exit_groups))
    for who, name, radius in bodies:
        width = 2.0 * radius
        if width <= cell + 1e-9:  # a door is at least one cell wide: fitting a cell, it fits every door
            continue
        door = ""
        if doors and width > doors[0][0] + 1e-9:
            door_m, k = doors[0]
            r, c = grid_map.exit_groups[k][0]
            door = f" and cannot pass the door at row {r}, column {c} ({door_m:g} m wide)"
        raise ConfigError(f"invalid value for 'physics.{name}': {radius!r}; a {who} {width:g} m wide does not fit "
                          f"on a {cell:g} m cell of {where}{door} (walls are flush with wall cells, so it cannot "
                          f"stand between two walls or pass a one-cell corridor); valid: physics.{name} <= "
                          f"{cell / 2:g} on this map")
    if params.decision_dt_s == 0:
        decision_dt_s = cell / params.human_speed_mps
        why = (f"decision_dt_s = 0 means one cell at free speed on {where}, {cell:g} m / physics.human_speed_mps "
               f"{params.human_speed_mps:g} m/s = ")
        _require(decision_dt_s <= MAX_DECISION_DT_S, "physics.decision_dt_s", params.decision_dt_s,
                 f"a decision step of at most {MAX_DECISION_DT_S:g} s, but {why}{decision_dt_s:g} s; set "
                 f"physics.decision_dt_s in [0.01, {MAX_DECISION_DT_S:g}] or a faster human_speed_mps")
        _check_substeps(decision_dt_s, params, why)


def _check_weights(table: Any, name: str, high: float, valid: str) -> None:
    """Every field of a weights table (numpy scalars coerced) is a finite number in ``[0, high]``."""
    _coerce_numbers(table)
    for f in fields(table):
        value = getattr(table, f.name)
        _require(_is_num(value) and 0 <= value <= high, f"{name}.{f.name}", value, valid)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_num(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _require(ok: bool, key: str, value: Any, valid: str) -> None:
    if not ok:
        raise ConfigError(f"invalid value for {key!r}: {value!r}; valid: {valid}")


_PRESETS: dict[str, dict[str, Any]] = {
    "baseline": {},
    "two_exits": {"map": "two_exits"},
    "random_exit": {"exits": "random_top", "goal_offset": -0.25},
    "random_exit_any": {"exits": "random_any", "goal_offset": -0.25},
    "increased_vision": {"vision": 10.0},
    "humans_5": {"n_humans": 5},
    "humans_20": {"n_humans": 20},
    "humans_30": {"n_humans": 30},
    "robots_1": {"n_robots": 1},
    "robots_2": {"n_robots": 2},
    "robots_5": {"n_robots": 5},
    **{f"layout_{i}": {"map": f"layout_{i}"} for i in range(1, 6)},
    "evacuate": {"objective": "evacuate"},
    "generated": {"map": GENERATED_MAP, "observation": "local", "objective": "evacuate"},
}


def preset_names() -> list[str]:
    """Names of the built-in presets (the paper's experiments)."""
    return list(_PRESETS)


def preset(name: str) -> ScenarioConfig:
    """The configuration of one of the paper's experiments.

    Raises:
        ConfigError: Unknown preset name, or not a string.
    """
    if not isinstance(name, str) or name not in _PRESETS:
        raise ConfigError(f"unknown preset {name!r}; valid presets: {', '.join(_PRESETS)}")
    return ScenarioConfig.from_dict(_PRESETS[name], base=ScenarioConfig())


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Load a scenario from a TOML file (top-level keys are the fields).

    An optional ``preset = "two_exits"`` key starts from that preset;
    ``[rewards]`` and ``[physics]`` tables override single weights/parameters.

    Raises:
        ConfigError: Malformed TOML, unknown key or invalid value (naming the file).
        FileNotFoundError: No such file.
    """
    path = Path(path)
    try:
        values = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: malformed TOML: {error}") from None
    return ScenarioConfig.from_dict(values, source=str(path))


def resolve_scenario(spec: str | Path | ScenarioConfig | None) -> ScenarioConfig:
    """Turn a preset name, a TOML path, a ``.map`` path (the default scenario on it) or a configuration into a
    configuration."""
    if spec is None:
        return ScenarioConfig()
    if isinstance(spec, ScenarioConfig):
        return spec
    text = str(spec)
    if text.endswith(".map"):
        return ScenarioConfig(map=text)  # a map file: the default scenario on that map
    if text.endswith(".toml") or Path(text).is_file():
        return load_scenario(text)
    return preset(text)
