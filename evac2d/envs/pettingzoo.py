"""PettingZoo environments over the engines, and their registration.

``import evac2d`` registers:

* ``evac2d/Grid-v0`` (AEC and Parallel): the paper's grid world.
* ``evac2d/Physics-v0`` (AEC and Parallel): the pymunk physics mode.

Keyword arguments of the constructors are :class:`~evac2d.config.ScenarioConfig`
fields (``map="two_exits"``, ``n_humans=20``, ``observation="local"``, ...),
plus ``scenario`` (a preset name or a TOML path to start from) and
``render_mode``::

    env = pettingzoo.make("aec", "evac2d/Grid-v0", map="two_exits", n_humans=20)

The mode is part of the id; ``mode=`` given to an entry point must agree with
it (``make_env(kind, mode=...)`` picks the entry point from the mode).

Conventions shared by every env here:

* ``state()`` / ``state_space``: the whole map as the paper's code grid
  (``Box(0, 4, (rows, cols), uint8)``), whatever the observation kind.
* Order: ``step``, ``observe`` and ``state`` before the first ``reset``, and
  ``step`` once the episode is over (no agents left), raise ``RuntimeError``
  saying to call ``reset()``.
* ``reset(seed=s)`` seeds the episode generator with ``s`` and every agent's
  action space with its own seed derived from ``(s, agent index)``, so agents
  sample different actions and copies seeded ``s`` and ``s + 1`` share no
  stream. ``reset(options=...)``: the envs take no reset options; an unknown
  key is reported with a warning (not an error: PettingZoo's own
  ``api_test`` passes ``options={"options": 1}``), options that are not a
  mapping raise ``TypeError``. A seed must be an integer >= 0 (numpy
  integers too): another type raises ``TypeError``, a negative one ``ValueError``.
* A scenario that cannot work raises :class:`~evac2d.config.ConfigError` from
  the constructor, one line naming the key: an invalid field, an observation
  kind the mode lacks, a random door the map has no place for, and in the
  physics mode a body wider than a cell or door of the map
  (:func:`~evac2d.config.check_physics_fits`) or ``max_cycles`` below
  ``n_robots`` (no decision step fits); so does ``mode=`` given to an
  entry point whose id fixes the other mode.
* Pickling and ``copy.deepcopy`` go through the constructor arguments
  (Gymnasium's ``EzPickle``, as PettingZoo's own envs do): the copy is a fresh
  env with the same scenario, not yet reset; the state of a running episode
  is not carried over. This is what vector-env libraries need to spawn copies.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from evac2d.actions import check_action
from evac2d.config import ConfigError, ScenarioConfig, resolve_scenario
from evac2d.engines.base import EXITED, N_ACTIONS, WALL, StepEvents
from evac2d.envs import observations as kinds
from evac2d.rewards import NO_TERMS, RewardModel

RENDER_MODES = ["human", "ansi", "rgb_array"]
"""``human`` prints the text picture to stdout (no display is needed); ``ansi`` returns it."""
RESET_OPTIONS: tuple[str, ...] = ()
"""Keys ``reset(options=...)`` understands (none yet)."""
ENV_IDS = {"grid": "evac2d/Grid-v0", "physics": "evac2d/Physics-v0"}


def make_config(scenario: Any = None, **fields: Any) -> ScenarioConfig:
    """A scenario from a preset/TOML/config ``scenario`` and field overrides."""
    return ScenarioConfig.from_dict(fields, base=resolve_scenario(scenario))


def make_engine(mode: str, config: ScenarioConfig):  # type: ignore[no-untyped-def]
    """The engine of ``mode`` (``"grid"`` or ``"physics"``) for ``config``.

    Raises:
        ConfigError: Unknown mode; the map cannot hold the scenario (the engine's
            own checks, e.g. no place for a random door); in the physics mode a
            body that does not fit the map (:func:`~evac2d.config.check_physics_fits`)
            or ``max_cycles`` below ``n_robots`` (no decision step fits).
        MapError: The map file is malformed or cannot hold the bodies.
    """
    if mode not in ENV_IDS:
        raise ConfigError(f"invalid mode {mode!r}; valid: {', '.join(ENV_IDS)}")
    try:
        if mode == "grid":
            from evac2d.engines.grid import GridEngine

            return GridEngine(config)
        from evac2d.engines.physics import PhysicsEngine

        return PhysicsEngine(config)
    except ValueError as error:
        if type(error) is not ValueError:  # ConfigError, MapError: already say where
            raise
        # the engines' constructors raise plain ValueError only for a map that cannot host the scenario
        raise ConfigError(f"scenario on map {config.map!r}: {error}") from error


def check_seed(seed: Any) -> int | None:
    """``seed`` of ``reset(seed=...)`` as an ``int`` (numpy integers accepted), or None.

    Raises:
        TypeError: Neither None nor an integer.
        ValueError: A negative integer.
    """
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"reset(seed={seed!r}): seed must be an integer >= 0 or None, not {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"reset(seed={seed!r}): seed must be an integer >= 0 or None")
    return int(seed)


def robot_name(i: int) -> str:
    """The agent id of robot ``i``."""
    return f"robot_{i}"


def agent_seed(seed: int, index: int) -> int:
    """The action-space seed of agent ``index`` after ``reset(seed=seed)``: distinct per agent and per seed."""
    return int(np.random.SeedSequence(entropy=int(seed), spawn_key=(int(index),)).generate_state(1)[0])


def check_reset_options(options: Any) -> None:
    """Validate ``reset(options=...)``: None or a mapping; unknown keys give a warning.

    Raises:
        TypeError: ``options`` is neither None nor a mapping.
    """
    if options is None:
        return
    if not isinstance(options, Mapping):
        raise TypeError(f"reset(options=...) must be a dict or None, not {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in RESET_OPTIONS)
    if unknown:
        valid = ", ".join(RESET_OPTIONS) or "none"
        warnings.warn(f"reset() ignores unknown option(s) {unknown}; valid options: {valid} "
                      "(set the scenario with constructor keywords)", UserWarning, stacklevel=4)


def _not_reset(what: str) -> RuntimeError:
    return RuntimeError(f"{what} called before reset(); call env.reset() first")


def _episode_over() -> RuntimeError:
    return RuntimeError("step() called after the episode ended (no agents left); call env.reset() to start a new one")


class _EvacuationMixin(EzPickle):
    """What the AEC and Parallel envs share: config, engine, spaces, seeding, state, rendering."""

    mode = "grid"

    def _setup(self, render_mode: str | None, scenario: Any, fields: dict[str, Any]) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, not {render_mode!r}")
        self.render_mode = render_mode
        self.config = make_config(scenario, **fields)
        self.engine = make_engine(self.mode, self.config)
        self.possible_agents = [robot_name(i) for i in range(self.config.n_robots)]
        self.agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self._rng: np.random.Generator | None = None
        self._renderer = None
        self._has_reset = False
        self.engine.reset(np.random.default_rng(0))  # builds map tables; spaces need the map
        self.reward_model = RewardModel(self.config, float(max(self.engine.grid_map.shape)))
        self._team_reward = self.config.objective != "paper"
        self._shaping = self.engine.shaping_inputs if self.reward_model.needs_shaping else None
        kind = self.config.observation
        try:  # their ValueErrors are documented checks of the observation kind against mode and map
            self._observer = kinds.make_observer(kind, self.engine)
            # one space object per agent, so that seeding one agent's space leaves the others alone
            self.observation_spaces = {a: kinds.observation_space(kind, self.engine) for a in self.possible_agents}
        except ValueError as error:
            raise ConfigError(f"invalid value for 'observation': {error}") from error
        self.action_spaces = {a: spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        self.state_space = kinds.paper_space(self.engine.buildings.max_shape)

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def _reset_engine(self, seed: int | None, options: dict | None) -> None:
        seed = check_seed(seed)
        check_reset_options(options)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            for i, agent in enumerate(self.possible_agents):
                self.action_spaces[agent].seed(agent_seed(seed, i))
        elif self._rng is None:
            self._rng = np.random.default_rng()
        self.engine.reset(self._rng)
        self._renderer = None
        self._has_reset = True

    def _score(self, events: list[StepEvents], inside_before: list[bool]) -> tuple[list[float], list[dict]]:
        """Per-robot rewards and terms of the engine steps ``events`` (summed over a grid round)."""
        model = self.reward_model
        shaping = self._shaping
        if len(events) == 1:
            return model.rewards(events[0], inside_before, shaping)
        n = len(inside_before)
        total = [0.0] * n
        terms: list[dict] = [{} for _ in range(n)]
        inside = list(inside_before)
        for ev in events:
            values, step_terms = model.rewards(ev, inside, shaping)
            for i in range(n):
                total[i] += values[i]
                for name, value in step_terms[i].items():
                    terms[i][name] = terms[i].get(name, 0.0) + value
            for k, i in enumerate(ev.acting):
                if ev.outcome[k] == EXITED:
                    inside[i] = False
        return total, terms

    def _infos(self, agents: list[str], terms: list[dict], events: list[StepEvents]) -> dict[str, dict]:
        """``infos``: each agent's reward terms, and in the physics mode the bodies it touched."""
        index = self.agent_index
        if self.mode == "grid":
            return {agent: {"reward_terms": terms[index[agent]]} for agent in agents}
        infos: dict[str, dict] = {}
        contacts: dict[int, list[int]] = {}
        for ev in events:
            for k, i in enumerate(ev.acting):
                if ev.contacts:
                    contacts[i] = ev.contacts[k]
        for agent in agents:
            i = index[agent]
            infos[agent] = {"reward_terms": terms[i], "contacts": contacts.get(i, [])}
        return infos

    def _observe(self, agent: str) -> np.ndarray:
        return self._observer(self.agent_index[agent])

    def state(self) -> np.ndarray:
        """The global state: the paper's code grid of the whole map (see ``state_space``).

        Generated buildings smaller than the largest are padded with WALL at the bottom and right.
        """
        if not self._has_reset:
            raise _not_reset("state()")
        codes = self.engine.code_grid()
        rows, cols = self.state_space.shape
        if codes.shape != (rows, cols):
            codes = np.pad(codes, ((0, rows - codes.shape[0]), (0, cols - codes.shape[1])), constant_values=WALL)
        return codes

    def snapshot(self):  # type: ignore[no-untyped-def]
        """The engine's snapshot of the current state (for metrics and frames)."""
        return self.engine.snapshot()

    def render(self) -> str | np.ndarray | None:
        """A text (``ansi``, ``human``) or RGB (``rgb_array``) picture of the current state."""
        if self.render_mode is None:
            return None
        from evac2d.viz import render as rendering

        snapshot = self.engine.snapshot()
        if self.render_mode == "human":
            print(rendering.render_ansi(snapshot))
            return None
        if self.render_mode == "ansi":
            return rendering.render_ansi(snapshot)
        if self._renderer is None:
            self._renderer = rendering.FrameRenderer(snapshot.grid_map)
        return self._renderer.render(snapshot)

    def close(self) -> None:
        self._renderer = None


class GridAECEnv(_EvacuationMixin, AECEnv):
    """The paper's grid world, robots acting one after another (AEC), id ``evac2d/Grid-v0``.

    **Description.** Guide robots and humans on a grid (20 x 20 in the paper).
    Humans follow the nearest exit or robot they can see (exits preferred);
    robots are the agents and learn to lead humans out. The rules are those
    of the paper's reference implementation (``docs/paper-semantics.md``).

    **Agents.** ``robot_0`` ... ``robot_{n-1}`` (``n_robots``, default 3),
    acting in index order; each observes the grid as left by the robots
    before it. After the last robot of a round, every human inside moves once.

    **Action space.** ``Discrete(9)`` for every agent: 0 UP, 1 UP-RIGHT,
    2 RIGHT, 3 DOWN-RIGHT, 4 DOWN, 5 DOWN-LEFT, 6 LEFT, 7 UP-LEFT, 8 STAY.
    Anything else raises ``ValueError`` and leaves the state unchanged.

    **Observation space** (keyword ``observation``; every agent has the same
    space; details in :mod:`evac2d.envs.observations`):

    * ``paper`` (default): ``Box(0, 4, (rows, cols), uint8)``, the whole map's
      cell codes EMPTY 0, WALL 1, HUMAN 2, ROBOT 3, EXIT 4; the same for
      every robot (the paper's, byte for byte).
    * ``paper_ego``: ``Box(0, 5, (rows, cols), uint8)``, the same grid with
      the observer's own cell coded 5.
    * ``local``: ``Box(0, 1, (7 * window**2 + 8,), float32)`` (the last two
      entries in [-1, 1]): a ``window`` x ``window`` window (default 15)
      centred on the observer, planes wall, exit, humans, other robots, exit
      distance, distance to the nearest needy human (one who sees no exit),
      own followers (cells outside the map are wall), then humans still
      inside, needy humans and own followers (fractions), time used
      (fraction of ``max_cycles``), own position over the map's width and
      height, own heading. Same shape on every map
      (:mod:`evac2d.envs.observations`).
    * ``continuous``: physics mode only (``ValueError`` here).

    **State space.** ``state()``: ``Box(0, 4, (rows, cols), uint8)``, the
    ``paper`` grid of the whole map.

    **Rewards** (:mod:`evac2d.rewards`; each step's terms in
    ``infos[agent]["reward_terms"]``). Objective ``paper``: the weighted mean
    of the applying terms (exit, collide, wall, goal, count_exited, penalty,
    shaping terms), clipped to [-1, 1]. Objective ``evacuate``: a team reward,
    the sum of ``human_out`` (+1 per human out, to every robot inside),
    ``time`` (-0.01 per step), ``stranded`` (-1 per human inside at the end),
    ``collide`` / ``wall`` (-0.05 per contact step; STAY is no collision) and
    ``early_exit`` (-0.2 per human inside when the robot leaves); weights in
    the scenario's ``[evacuation]`` table.

    **Starting state.** Robots, then humans, on uniformly random free cells
    (of their spawn regions), drawn from the generator seeded at ``reset``.

    **Episode end.** A robot terminates when it exits. Objective ``paper``:
    the episode ends when every robot is out; ``evacuate``: when every human
    is out (the robots inside terminate), and once the last robot is out the
    humans play the remaining rounds alone within its turn. All robots inside
    are truncated when ``max_cycles`` robot turns are counted (or
    ``time_limit_s`` is reached); as in the paper, the count includes the
    turns of robots already done, so ``max_cycles`` is in robot turns, not
    PettingZoo cycles (``max_cycles = cycles * n_robots``).

    **Arguments.** Every :class:`~evac2d.config.ScenarioConfig` field as a
    keyword, ``scenario`` (preset name or TOML path) and ``render_mode``
    (``"human"`` prints text, ``"ansi"`` returns it, ``"rgb_array"`` returns an
    H x W x 3 uint8 frame drawn with matplotlib's Agg backend). ``reset``
    takes ``seed`` and no options. Order, seeding and pickling: see
    :mod:`evac2d.envs.pettingzoo`.

    **Version history.**

    * v0: first release. Later additions that leave the ``paper`` default
      unchanged: the ``paper_ego`` and ``local`` observation kinds,
      ``state()``, order errors, pickling, and one seeded action space per
      agent (sampled actions after ``reset(seed=...)`` differ from the first
      release, episodes do not).
    """

    metadata = {"name": "evac2d_grid_v0", "render_modes": RENDER_MODES, "is_parallelizable": True,
                "render_fps": 10}

    def __init__(self, render_mode: str | None = None, scenario: Any = None, **fields: Any) -> None:
        EzPickle.__init__(self, render_mode=render_mode, scenario=scenario, **fields)
        AECEnv.__init__(self)
        self._setup(render_mode, scenario, fields)
        self.agents: list[str] = []

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        self._reset_engine(seed, options)
        self.agents = list(self.possible_agents)
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos: dict[str, dict] = {a: {"reward_terms": NO_TERMS} for a in self.agents}
        self._rewarded: list[str] = []
        self.agent_selection = robot_name(self.engine.current_robot)

    def observe(self, agent: str) -> np.ndarray:
        if not self._has_reset:
            raise _not_reset("observe()")
        return self._observe(agent)

    def step(self, action: Any) -> None:
        if not self._has_reset:
            raise _not_reset("step()")
        if not self.agents:
            raise _episode_over()
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        engine = self.engine
        index = self.agent_index[agent]
        checked = check_action(index, action)
        cumulative = self._cumulative_rewards
        cumulative[agent] = 0.0
        inside_before = list(engine.robot_inside) if self._team_reward else engine.robot_inside
        events = engine.robot_turn(checked)
        rewards, infos = self.rewards, self.infos
        for a in self._rewarded:  # the last step's rewards and terms end with it
            if a in rewards:
                rewards[a] = 0.0
                infos[a]["reward_terms"] = NO_TERMS
        names = self.possible_agents
        self._rewarded = rewarded = []
        for i, value, terms in self.reward_model.rewarded(events, inside_before, self._shaping):
            a = names[i]
            if a in rewards:
                rewards[a] = value
                infos[a]["reward_terms"] = terms
                rewarded.append(a)
                cumulative[a] += value  # PettingZoo's _accumulate_rewards: the others got 0
        ended = not engine.robot_inside[index]
        if ended:
            self.terminations[agent] = True
        if engine.current_robot < 0:
            ended = True
            over = self.terminations if engine.objective_reached else self.truncations
            for a in self.agents:
                if not self.terminations[a]:
                    over[a] = True
        else:
            self.agent_selection = names[engine.current_robot]
        if ended:  # only this step can end agents: the dead step first (PettingZoo's _deads_step_first)
            self._deads_step_first()


class EvacuationParallelEnv(_EvacuationMixin, ParallelEnv):
    """The evacuation world with all robots acting at once (Parallel API), grid or physics mode.

    **Description.** Guide robots lead humans out of a building; humans follow
    the nearest exit or robot they can see (exits preferred).

    * Grid mode (``evac2d/Grid-v0``): all robots observe the grid as the
      round starts; their moves are then resolved in index order, as in
      :class:`GridAECEnv`, and the humans move.
    * Physics mode (``evac2d/Physics-v0``): robots and humans are pymunk
      circles (defaults: radius 0.25 m / 0.2 m) in metres and seconds, walls
      are segments. One step lasts the time a human at free speed needs for
      one cell (one grid round), in substeps of at most 0.05 s; all commands
      apply together. Humans follow the paper's rule in continuous form.

    **Agents.** ``robot_0`` ... ``robot_{n-1}`` (``n_robots``, default 3);
    an agent leaves ``agents`` after the step in which it exits or is truncated.

    **Action space.** ``Discrete(9)`` for every agent, in the order of
    :class:`GridAECEnv`. Physics mode: velocity commands, the 8 compass
    directions at the robot's maximum speed or stop, toward which a
    relaxation force drives the body.

    **Observation space** (keyword ``observation``; every agent has the same
    space; details in :mod:`evac2d.envs.observations`):

    * ``paper`` (default): ``Box(0, 4, (rows, cols), uint8)``, the paper's code
      grid (rasterised in the physics mode, so grid policies run unchanged).
    * ``paper_ego``: ``Box(0, 5, (rows, cols), uint8)``, the same grid with
      the observer's own cell coded 5.
    * ``local``: ``Box(0, 1, (7 * window**2 + 8,), float32)`` (heading entries
      in [-1, 1]): egocentric ``window`` x ``window`` planes (wall, exit,
      humans, other robots, exit distance, needy distance, own followers;
      outside the map is wall) and eight global numbers, as in :class:`GridAECEnv`; in the physics mode the planes are
      the raster ``floor(position / cell_size)`` around the observer's cell.
    * ``continuous`` (physics only): ``Box(-1, 1, (58,), float32)``: own
      position and velocity, then the 4 nearest doors, 4 nearest robots and
      10 nearest humans as offsets with presence flags.

    **State space.** ``state()``: ``Box(0, 4, (rows, cols), uint8)``, the
    ``paper`` grid of the whole map.

    **Rewards** as in :class:`GridAECEnv` (objectives ``paper`` and
    ``evacuate``, each step's terms in ``infos[agent]["reward_terms"]``).
    In the physics mode ``collide`` and ``wall`` apply in every decision step
    in contact, and STAY is no collision; ``infos[agent]["contacts"]`` lists
    the bodies touched (robot indices, ``n_robots + h`` for human ``h``, -1
    for walls). Robots that did not act in a step get 0.

    **Starting state.** Robots, then humans, on uniformly random free cells
    (centres, in the physics mode), drawn from the generator seeded at ``reset``.

    **Episode end.** A robot terminates when it exits; under ``evacuate`` all
    robots inside terminate once every human is out. The robots inside are
    truncated when ``max_cycles`` robot turns are counted (a grid round cut
    short ends the episode; a physics decision step is played only when all
    of its ``n_robots`` turns fit, see :class:`~evac2d.engines.base.EpisodeClock`).
    The episode is over when ``agents`` is empty.

    **Arguments.** ``mode`` (``"grid"`` or ``"physics"``), ``render_mode``,
    ``scenario`` and every :class:`~evac2d.config.ScenarioConfig` field as a
    keyword, as in :class:`GridAECEnv`.

    **Version history.** As :class:`GridAECEnv`.
    """

    metadata = {"name": "evac2d_v0", "render_modes": RENDER_MODES, "render_fps": 10}

    def __init__(self, mode: str = "grid", render_mode: str | None = None, scenario: Any = None,
                 **fields: Any) -> None:
        if mode not in ENV_IDS:
            raise ConfigError(f"invalid mode {mode!r}; valid: {', '.join(ENV_IDS)}")
        EzPickle.__init__(self, mode=mode, render_mode=render_mode, scenario=scenario, **fields)
        self.mode = mode
        self.metadata = {**self.metadata, "name": f"evac2d_{mode}_v0"}
        self._setup(render_mode, scenario, fields)
        self.agents: list[str] = []

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self._reset_engine(seed, options)
        self.agents = list(self.possible_agents)
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self._has_reset:
            raise _not_reset("step()")
        if not self.agents:
            raise _episode_over()
        unknown = [a for a in actions if a not in self.agents]
        if unknown:
            raise ValueError(f"actions given for {unknown[0]!r}, which is not a live agent; "
                             f"live agents: {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action given for live agent {missing[0]!r}")
        engine = self.engine
        per_robot: list[Any] = [None] * self.config.n_robots
        for agent, action in actions.items():
            per_robot[self.agent_index[agent]] = action
        inside_before = [bool(v) for v in engine.robot_inside]
        events = engine.step_round(per_robot)
        values, terms = self._score(events, inside_before)
        acting = self.agents
        over = engine.episode_over
        reached = over and engine.objective_reached
        rewards = {a: float(values[self.agent_index[a]]) for a in acting}
        terminations = {a: reached or not engine.robot_inside[self.agent_index[a]] for a in acting}
        truncations = {a: over and not terminations[a] for a in acting}
        observations = {a: self._observe(a) for a in acting}
        infos = self._infos(acting, terms, events)
        self.agents = [a for a in acting if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos


class PhysicsAECEnv(parallel_to_aec_wrapper, EzPickle):
    """The physics mode with robots choosing one after another (AEC), id ``evac2d/Physics-v0``.

    PettingZoo's ``parallel_to_aec`` over :class:`EvacuationParallelEnv` in the
    physics mode, with this package's order errors and pickling. Robots choose
    in index order, each observing the state at the start of the step; their
    commands apply together when the last robot inside has chosen.
    Description, agents, spaces (observation kinds ``paper``, ``paper_ego``,
    ``local``, ``continuous``), ``state()``, rewards, starting state and
    episode end as in :class:`EvacuationParallelEnv` (physics mode); the
    reward of a step is seen by every robot after the last one chose.

    **Arguments.** ``render_mode``, ``scenario`` and every
    :class:`~evac2d.config.ScenarioConfig` field as a keyword.

    **Version history.** As :class:`GridAECEnv` (before, the AEC physics env
    was the bare ``parallel_to_aec`` wrapper).
    """

    def __init__(self, render_mode: str | None = None, scenario: Any = None, **fields: Any) -> None:
        EzPickle.__init__(self, render_mode=render_mode, scenario=scenario, **fields)
        parallel_to_aec_wrapper.__init__(self, EvacuationParallelEnv("physics", render_mode, scenario, **fields))
        self.agents: list[str] = []

    def observe(self, agent: str) -> np.ndarray:
        if not self.env._has_reset:
            raise _not_reset("observe()")
        return super().observe(agent)

    def step(self, action: Any) -> None:
        if not self.env._has_reset:
            raise _not_reset("step()")
        if not self.agents:
            raise _episode_over()
        super().step(action)


def _fixed_mode(kwargs: dict[str, Any], mode: str) -> dict[str, Any]:
    """``kwargs`` without ``mode``, which must be ``mode`` when given (the id fixes it)."""
    given = kwargs.pop("mode", mode)
    if given != mode:
        other = "physics" if mode == "grid" else "grid"
        raise ConfigError(f"mode={given!r} does not fit {ENV_IDS[mode]}, which is the {mode} mode; "
                         f"use {ENV_IDS[other]} for the {other} mode (or evac2d.make_env(kind, mode=...))")
    return kwargs


def grid_aec_env(**kwargs: Any) -> AECEnv:
    """The grid-mode AEC env (entry point of ``evac2d/Grid-v0``)."""
    return GridAECEnv(**_fixed_mode(kwargs, "grid"))


def grid_parallel_env(**kwargs: Any) -> ParallelEnv:
    """The grid-mode Parallel env (entry point of ``evac2d/Grid-v0``)."""
    return EvacuationParallelEnv(mode="grid", **_fixed_mode(kwargs, "grid"))


def physics_parallel_env(**kwargs: Any) -> ParallelEnv:
    """The physics-mode Parallel env (entry point of ``evac2d/Physics-v0``)."""
    return EvacuationParallelEnv(mode="physics", **_fixed_mode(kwargs, "physics"))


def physics_aec_env(**kwargs: Any) -> AECEnv:
    """The physics-mode AEC env (entry point of ``evac2d/Physics-v0``), see :class:`PhysicsAECEnv`."""
    return PhysicsAECEnv(**_fixed_mode(kwargs, "physics"))


def make_env(kind: str, mode: str = "grid", **kwargs: Any) -> AECEnv | ParallelEnv:
    """An env of ``kind`` (``"aec"`` or ``"parallel"``) and ``mode``."""
    table = {("aec", "grid"): grid_aec_env, ("parallel", "grid"): grid_parallel_env,
             ("aec", "physics"): physics_aec_env, ("parallel", "physics"): physics_parallel_env}
    if (kind, mode) not in table:
        raise ValueError(f"kind must be 'aec' or 'parallel' and mode 'grid' or 'physics', not {kind!r}, {mode!r}")
    return table[kind, mode](**kwargs)


def register_envs() -> None:
    """Register the evac2d env ids with PettingZoo (done on ``import evac2d``)."""
    import pettingzoo

    for kind in ("aec", "parallel"):
        for mode, env_id in ENV_IDS.items():
            registry = pettingzoo.aec_registry if kind == "aec" else pettingzoo.parallel_registry
            if env_id not in registry:
                pettingzoo.register(kind, env_id, entry_point=f"evac2d.envs.pettingzoo:{mode}_{kind}_env")


register_envs()
