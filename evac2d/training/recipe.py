"""Training recipes: one TOML file describes one training run.

A recipe file looks like this (``policies/paper_baseline_dqn.toml``, plus the
optional ``tuning_seeds``, ``eval_seed`` and ``[[scenarios]]``)::

    algorithm = "DQN"            # "DQN", "PPO" or "A2C" (Stable-Baselines3)
    mode = "grid"                # "grid" or "physics"
    observation = "paper"        # goes into the scenario
    total_steps = 800_000        # SB3 timesteps: robot turns over all slots
    n_envs = 8                   # parallel env copies (each has n_robots slots)
    seed = 0
    checkpoint_interval = 50_000 # steps between checkpoints
    eval_episodes = 500          # final evaluation (deterministic policy)
    eval_max_cycles = 1000       # max_cycles of the final evaluation
    tuning_seeds = [10_000, 20_000]  # [first, last): seeds to tune on (the default)
    eval_seed = 1_000_000        # first seed of the card's evaluation (default: see below)

    [scenario]                   # ScenarioConfig fields, or preset = "..."
    preset = "baseline"
    max_cycles = 10000

    [hyperparameters]            # keyword arguments of the SB3 constructor
    learning_rate = 1e-4
    policy_kwargs = { net_arch = [64, 64] }

    [[scenarios]]                # optional: a mix; env copy c runs scenarios[c % len]
    preset = "robots_2"          # each on top of [scenario] (a preset: its changes)
    [[scenarios]]
    n_robots = 3

``algorithm``, ``mode``, ``total_steps`` and ``[scenario]`` are required (an
empty file is refused rather than run with defaults). Unknown keys and
invalid values fail with :class:`~evac2d.config.ConfigError`, one line
naming the file, the key and what is valid: the top-level keys here, every
hyperparameter in :mod:`evac2d.training.hyperparameters` (names must be
arguments of the algorithm's ``__init__`` that have a rule there).

**A mix of scenarios.** ``scenarios`` (a list; ``[[scenarios]]`` tables or
inline ``scenarios = ["two_exits", { n_humans = 20 }]``) trains one network
in several scenarios at once: env copy ``c`` runs ``scenarios[c %
len(scenarios)]``, so ``n_envs`` must be at least ``len(scenarios)`` (a
multiple of it gives every scenario the same number of copies). Each entry is
a table of :class:`~evac2d.config.ScenarioConfig` fields applied on top of
``[scenario]``, or a preset name, which stands for that preset's changes from
the defaults applied on top of ``[scenario]`` (``"two_exits"`` is the
recipe's scenario in the two-exit building, ``max_cycles`` and all); a table
may start from a preset too (``preset = "robots_2"``, then its own fields).
The scenarios may differ in ``n_robots`` (copies then have different slot
counts) but must give one observation space (for ``observation = "paper"``:
maps of one size); otherwise building the env fails naming the scenario. The
card's final evaluation then runs ``eval_episodes`` in each scenario.
Without ``scenarios`` every copy runs ``[scenario]``.

**Seeds.** Tuning a recipe (comparing hyperparameters by their evaluation)
uses episodes from ``tuning_seeds = [first, last)`` (default ``[10000,
20000)``), as would any periodic evaluation during training. The card's final
evaluation runs ``eval_episodes`` episodes with seeds ``eval_seed,
eval_seed + 1, ...``: a held-out range that must miss the tuning seeds and
every seed the training envs are reset with (``[seed, seed + total_steps +
n_envs)``, resumes included), so the card's figures are not the ones the recipe
was tuned on. By default ``eval_seed`` is the first multiple of 1,000,000 at or
above both (1,000,000 for the shipped recipes).

**Backends.** ``backend = "sb3"`` (the default) trains with
Stable-Baselines3 as described here; ``backend = "rllib"`` trains RLlib's
PPO on a Ray cluster (a local one by default), with an ``[rllib]`` table and
RLlib's hyperparameter names: see :mod:`evac2d.training.rllib_settings`.

**Replay buffer (DQN).** ``buffer_size`` counts transitions (one robot turn
each). Without it the buffer holds ``min(total_steps, 200_000)``
(:data:`DEFAULT_REPLAY_BUFFER_CAP`), never SB3's default of a million
(which with the 400-byte paper grid checkpoints 800 MB); the size used is
always passed to SB3 and recorded in the card.
"""

from __future__ import annotations

import dataclasses
import inspect
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from evac2d.config import ConfigError, ScenarioConfig, preset
from evac2d.training.hyperparameters import POLICIES, allowed_hyperparameters, check_hyperparameters
from evac2d.training.imitation import PRETRAIN_ALGORITHMS, PretrainConfig
from evac2d.training.rllib_settings import BACKENDS, SB3_ONLY_KEYS, RLlibSettings, check_rllib_hyperparameters

ALGORITHMS = ("DQN", "PPO", "A2C")
MODES = ("grid", "physics")
REQUIRED_KEYS = ("algorithm", "mode", "total_steps", "scenario")
"""Keys every recipe file must hold."""
DEFAULT_TUNING_SEEDS = (10_000, 20_000)
"""``tuning_seeds`` without the key: ``[first, last)`` of the episodes a recipe is tuned on."""
HELD_OUT_SEED_STEP = 1_000_000
"""The default ``eval_seed`` is the first multiple of this above the tuning and training seeds."""
DEFAULT_REPLAY_BUFFER_CAP = 200_000
"""DQN's replay buffer without ``buffer_size``: ``min(total_steps, DEFAULT_REPLAY_BUFFER_CAP)`` transitions."""
RESERVED_HYPERPARAMETERS = {
    "policy": "the recipe's 'policy' key",
    "env": "the recipe (scenario, mode, n_envs)",
    "seed": "the recipe's 'seed' key",
    "tensorboard_log": "run_training (the run folder)",
    "_init_setup_model": "Stable-Baselines3",
    "replay_buffer_class": "run_training (LiveSlotReplayBuffer)",
    "rollout_buffer_class": "run_training (LiveSlotRolloutBuffer)",
}
"""Constructor arguments a recipe may not set, and who sets them."""


def algorithm_class(name: str) -> type:
    """The Stable-Baselines3 class of ``name`` (``"DQN"``, ``"PPO"``, ``"A2C"``)."""
    import stable_baselines3

    if name not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {name!r}; valid: {', '.join(ALGORITHMS)}")
    return getattr(stable_baselines3, name)


def valid_hyperparameters(algorithm: str) -> list[str]:
    """Names a recipe's ``[hyperparameters]`` table may hold for ``algorithm``.

    Arguments of the SB3 constructor that a recipe may set and that have a
    rule in :mod:`evac2d.training.hyperparameters`.
    """
    params = inspect.signature(algorithm_class(algorithm).__init__).parameters
    names = [p for p in params if p != "self" and p not in RESERVED_HYPERPARAMETERS
             and params[p].kind not in (inspect.Parameter.VAR_KEYWORD, inspect.Parameter.VAR_POSITIONAL)]
    return allowed_hyperparameters(algorithm, names)


@dataclass(frozen=True)
class TrainingRecipe:
    """One training run.

    Attributes:
        scenario: The training scenario (``observation`` already applied).
        scenarios: A mix of training scenarios (resolved on top of ``scenario``); empty: ``scenario`` only.
        mode: ``"grid"`` or ``"physics"``.
        algorithm: ``"DQN"``, ``"PPO"`` or ``"A2C"``.
        policy: SB3 policy name (``"MlpPolicy"``).
        hyperparameters: Keyword arguments of the SB3 constructor (read-only mapping).
        total_steps: SB3 timesteps to train (one per robot slot per step); 0 with ``pretrain``: no RL,
            the cloned policy is the run's policy.
        n_envs: Parallel env copies; the VecEnv has ``n_envs * n_robots`` slots.
        seed: Seed of the run (env copy ``c`` starts from ``seed + c``).
        checkpoint_interval: Steps between checkpoints.
        eval_episodes: Episodes of the final evaluation (0: none).
        eval_max_cycles: ``max_cycles`` of the final evaluation (the paper: 1000).
        torch_threads: Threads of torch (``torch.set_num_threads``); 0 leaves torch's default.
        tuning_seeds: ``[first, last)`` seeds of the episodes the recipe is tuned on.
        eval_seed: First seed of the card's evaluation (None: the default rule of the module docs;
            resolved on construction).
        max_wall_time_s: Stop learning once this many seconds have passed since the run
            started (pretraining included) and finish the run as if ``total_steps`` were
            reached (policy, card); 0: no limit. The card records the steps done.
        pretrain: Behaviour cloning before RL (the ``[pretrain]`` table, see
            :mod:`evac2d.training.imitation`); None: RL only. Its ``seed`` defaults to
            the end of the training seeds.
        init_policy: Path of a saved SB3 model (``.zip``, relative to the working directory) whose
            weights the run starts from instead of random ones: fine-tuning a shipped policy with
            other hyperparameters. Its network must fit the recipe's (observation and action
            spaces, ``net_arch``); not with ``[pretrain]``. The card records its SHA-256 and commit.
        anchor_kl_coef: PPO only, with ``[pretrain]`` or ``init_policy``: weight of a KL penalty that
            holds the policy near the one RL starts from (:mod:`evac2d.training.anchored`); 0: plain PPO.
        backend: ``"sb3"`` (Stable-Baselines3) or ``"rllib"`` (RLlib on Ray).
        rllib: The ``[rllib]`` table (:class:`~evac2d.training.rllib_settings.RLlibSettings`);
            set for ``backend = "rllib"`` only (defaults filled in).
        source: The recipe file, if loaded from one.
    """

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    scenarios: tuple[ScenarioConfig, ...] = ()
    mode: str = "grid"
    algorithm: str = "DQN"
    policy: str = "MlpPolicy"
    hyperparameters: Mapping[str, Any] = field(default_factory=dict)
    total_steps: int = 100_000
    n_envs: int = 8
    seed: int = 0
    checkpoint_interval: int = 50_000
    eval_episodes: int = 100
    eval_max_cycles: int = 1000
    torch_threads: int = 1
    tuning_seeds: tuple[int, int] = DEFAULT_TUNING_SEEDS
    eval_seed: int | None = None
    max_wall_time_s: float = 0.0
    pretrain: PretrainConfig | None = None
    init_policy: str | None = None
    anchor_kl_coef: float = 0.0
    backend: str = "sb3"
    rllib: RLlibSettings | None = None
    source: Path | None = None

    def __post_init__(self) -> None:
        where = f"{self.source}: " if self.source else ""

        def require(ok: bool, key: str, valid: str) -> None:
            if not ok:
                raise ConfigError(f"{where}invalid value for {key!r}: {getattr(self, key)!r}; valid: {valid}")

        require(isinstance(self.scenario, ScenarioConfig), "scenario", "a [scenario] table")
        require(self.backend in BACKENDS, "backend", " or ".join(repr(b) for b in BACKENDS))
        if self.backend == "rllib" and self.rllib is None:
            object.__setattr__(self, "rllib", RLlibSettings())
        require(self.rllib is None or (self.backend == "rllib" and isinstance(self.rllib, RLlibSettings)), "rllib",
                "an [rllib] table, with backend = \"rllib\" only")
        if isinstance(self.scenarios, list):
            object.__setattr__(self, "scenarios", tuple(self.scenarios))
        require(isinstance(self.scenarios, tuple) and all(isinstance(v, ScenarioConfig) for v in self.scenarios),
                "scenarios", "a list of scenarios")
        require(self.mode in MODES, "mode", " or ".join(repr(m) for m in MODES))
        if self.backend == "sb3":
            require(self.algorithm in ALGORITHMS, "algorithm", ", ".join(repr(a) for a in ALGORITHMS))
        require(self.policy in POLICIES, "policy", " or ".join(repr(p) for p in POLICIES))
        steps_low = 0 if self.pretrain is not None else 1  # 0 with [pretrain]: the cloned policy is the result
        for key, low in (("total_steps", steps_low), ("n_envs", 1), ("checkpoint_interval", 1),
                         ("eval_episodes", 0), ("eval_max_cycles", 1), ("torch_threads", 0)):
            value = getattr(self, key)
            require(isinstance(value, int) and not isinstance(value, bool) and value >= low, key,
                    f"an integer >= {low}" + (" (0 only with a [pretrain] table)" if key == "total_steps" else ""))
        require(isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0, "seed",
                "an integer >= 0")
        require(self.n_envs >= len(self.scenarios), "n_envs",
                f"an integer >= the number of scenarios ({len(self.scenarios)}), so that every scenario runs")
        most_robots = max(s.n_robots for s in self.training_scenarios)
        require(self.mode != "physics" or self.eval_max_cycles >= most_robots, "eval_max_cycles",
                f"an integer >= n_robots ({most_robots}) in the physics mode, where a decision step takes a turn "
                "of every robot")
        require(isinstance(self.max_wall_time_s, (int, float)) and not isinstance(self.max_wall_time_s, bool)
                and 0 <= self.max_wall_time_s < float("inf"), "max_wall_time_s",
                "a number of seconds >= 0 (0: no limit)")
        require(self.pretrain is None or isinstance(self.pretrain, PretrainConfig), "pretrain", "a [pretrain] table")
        require(self.init_policy is None or (isinstance(self.init_policy, str) and self.init_policy.endswith(".zip")
                                             and Path(self.init_policy).is_file()),
                "init_policy", "the path of a saved Stable-Baselines3 model (.zip) that exists")
        require(self.init_policy is None or self.pretrain is None, "init_policy",
                "no [pretrain] table with it (the run starts from the saved model's weights, not from a clone)")
        require(isinstance(self.anchor_kl_coef, (int, float)) and not isinstance(self.anchor_kl_coef, bool)
                and 0 <= self.anchor_kl_coef < float("inf"), "anchor_kl_coef", "a number >= 0 (0: plain PPO)")
        require(self.anchor_kl_coef == 0 or (self.algorithm == "PPO" and self.backend == "sb3"), "anchor_kl_coef",
                "0 unless algorithm = \"PPO\" (the KL penalty to the anchor is a term of PPO's loss)")
        require(self.anchor_kl_coef == 0 or self.pretrain is not None or self.init_policy is not None,
                "anchor_kl_coef", "0 without a [pretrain] table or init_policy (the anchor is the policy RL "
                "starts from: the clone or the saved model)")
        if self.pretrain is not None:
            require(self.algorithm in PRETRAIN_ALGORITHMS, "algorithm",
                    f"{' or '.join(repr(a) for a in PRETRAIN_ALGORITHMS)} with [pretrain] (behaviour cloning fits "
                    "an actor-critic policy)")
            if self.pretrain.seed is None:
                object.__setattr__(self, "pretrain", dataclasses.replace(self.pretrain, seed=self.training_seeds[1]))
        self._resolve_seeds(require)
        if not isinstance(self.hyperparameters, Mapping):
            raise ConfigError(f"{where}[hyperparameters] must be a table")
        if self.backend == "rllib":
            require(not self.scenarios, "scenarios", "none with backend = \"rllib\"")
            require(self.pretrain is None, "pretrain", "none with backend = \"rllib\"")
            check_rllib_hyperparameters(self.algorithm, self.hyperparameters, where)
            object.__setattr__(self, "hyperparameters", MappingProxyType(dict(self.hyperparameters)))
            return
        valid = valid_hyperparameters(self.algorithm)
        for key in self.hyperparameters:
            if key in RESERVED_HYPERPARAMETERS:
                raise ConfigError(f"{where}hyperparameter {key!r} cannot be set in a recipe; it is set by "
                                  f"{RESERVED_HYPERPARAMETERS[key]}")
            if key not in valid:
                raise ConfigError(f"{where}unknown {self.algorithm} hyperparameter {key!r}; valid: {', '.join(valid)}")
        check_hyperparameters(self.algorithm, self.policy, self.hyperparameters, self.total_steps, where)
        object.__setattr__(self, "hyperparameters", MappingProxyType(dict(self.hyperparameters)))

    def _resolve_seeds(self, require: Any) -> None:
        seeds = self.tuning_seeds
        if isinstance(seeds, list):
            object.__setattr__(self, "tuning_seeds", seeds := tuple(seeds))
        require(isinstance(seeds, tuple) and len(seeds) == 2 and all(_is_int(v) and v >= 0 for v in seeds)
                and seeds[0] < seeds[1], "tuning_seeds", "[first, last): two integers >= 0 with first < last")
        training = self.training_seeds
        used = [("tuning_seeds", seeds), ("training seeds", training)]
        if self.pretrain is not None:
            used.append(("demonstration seeds (pretrain)", self.pretrain.seeds))
        default = -(-max(b for _, (_, b) in used) // HELD_OUT_SEED_STEP) * HELD_OUT_SEED_STEP
        if self.eval_seed is None:
            object.__setattr__(self, "eval_seed", default)
        first = self.eval_seed
        require(_is_int(first) and first >= 0, "eval_seed", f"an integer >= 0 (default {default})")
        last = first + self.eval_episodes
        overlaps = [f"{name} [{a}, {b})" for name, (a, b) in used if first < b and a < last]
        require(not overlaps, "eval_seed", f"a first seed whose {self.eval_episodes} episodes [{first}, {last}) "
                f"miss the {' and the '.join(overlaps)} (default {default})")

    @property
    def training_scenarios(self) -> tuple[ScenarioConfig, ...]:
        """The scenarios the env copies cycle through: ``scenarios``, else ``(scenario,)``."""
        return self.scenarios or (self.scenario,)

    @property
    def training_seeds(self) -> tuple[int, int]:
        """``[first, last)`` of every seed a training env copy can be reset with (first resets and resumes)."""
        return self.seed, self.seed + self.total_steps + self.n_envs

    @property
    def eval_seeds(self) -> tuple[int, int]:
        """``[first, last)`` seeds of the card's evaluation episodes."""
        assert self.eval_seed is not None  # resolved on construction
        return self.eval_seed, self.eval_seed + self.eval_episodes

    @property
    def replay_buffer_size(self) -> int | None:
        """DQN's replay buffer in transitions: ``buffer_size``, else ``min(total_steps, 200_000)``; None for PPO/A2C."""
        if self.algorithm != "DQN":
            return None
        return int(self.hyperparameters.get("buffer_size", min(self.total_steps, DEFAULT_REPLAY_BUFFER_CAP)))

    @property
    def name(self) -> str:
        """The run's name: the recipe file's stem (``"recipe"`` without a file)."""
        return self.source.stem if self.source else "recipe"

    def sb3_kwargs(self) -> dict[str, Any]:
        """The hyperparameters as SB3 takes them (lists to tuples, activation names to classes)."""
        kwargs = {key: _to_sb3(key, value) for key, value in self.hyperparameters.items()}
        policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
        activation = policy_kwargs.get("activation_fn")
        if isinstance(activation, str):
            import torch.nn

            if not hasattr(torch.nn, activation):  # checked at construction; kept for hand-built mappings
                raise ConfigError(f"{self.source or 'recipe'}: unknown policy_kwargs.activation_fn {activation!r}; "
                                  "valid: a torch.nn module name such as 'ReLU' or 'Tanh'")
            policy_kwargs["activation_fn"] = getattr(torch.nn, activation)
        extractor = policy_kwargs.get("features_extractor_class")
        if isinstance(extractor, str):
            from evac2d.training.extractors import EXTRACTORS

            policy_kwargs["features_extractor_class"] = EXTRACTORS[extractor]  # the name was checked at load
        if policy_kwargs:
            kwargs["policy_kwargs"] = policy_kwargs
        if self.algorithm == "DQN":
            kwargs["buffer_size"] = self.replay_buffer_size
        return kwargs

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for the policy card): the recipe with its resolved scenario."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values["scenario"] = self.scenario.to_dict()
        values["scenarios"] = [scenario.to_dict() for scenario in self.scenarios]
        values["hyperparameters"] = _plain(dict(self.hyperparameters))
        values["source"] = str(self.source) if self.source else None
        values["tuning_seeds"] = list(self.tuning_seeds)
        values["pretrain"] = dataclasses.asdict(self.pretrain) if self.pretrain is not None else None
        values["rllib"] = self.rllib.to_dict() if self.rllib is not None else None
        return values


TOP_LEVEL_KEYS = ("algorithm", "anchor_kl_coef", "backend", "checkpoint_interval", "eval_episodes",
                  "eval_max_cycles", "eval_seed", "hyperparameters", "init_policy", "max_wall_time_s", "mode",
                  "n_envs", "observation", "policy", "pretrain", "rllib", "scenario", "scenarios", "seed",
                  "torch_threads", "total_steps", "tuning_seeds")


def recipe_from_dict(values: Mapping[str, Any], source: Path | None = None) -> TrainingRecipe:
    """Build a recipe from the plain values of a recipe file.

    Raises:
        ConfigError: Unknown key or invalid value, naming the key and ``source``.
    """
    where = f"{source}: " if source else ""
    values = dict(values)
    if not values:
        raise ConfigError(f"{where}empty recipe; a recipe needs at least {', '.join(REQUIRED_KEYS)} "
                          "(see policies/paper_baseline_dqn.toml)")
    unknown = sorted(set(values) - set(TOP_LEVEL_KEYS))
    if unknown:
        raise ConfigError(f"{where}unknown recipe key {unknown[0]!r}; valid keys: {', '.join(TOP_LEVEL_KEYS)}")
    missing = [key for key in REQUIRED_KEYS if key not in values]
    if missing:
        raise ConfigError(f"{where}missing recipe key {missing[0]!r}; required keys: {', '.join(REQUIRED_KEYS)}")
    backend = values.get("backend", "sb3")
    if backend not in BACKENDS:
        raise ConfigError(f"{where}invalid value for 'backend': {backend!r}; valid: "
                          f"{' or '.join(repr(b) for b in BACKENDS)}")
    if backend == "rllib":
        for key, instead in SB3_ONLY_KEYS.items():
            if key in values:
                raise ConfigError(f"{where}recipe key {key!r} is for backend = \"sb3\"; with backend = \"rllib\" "
                                  f"use {instead}")
        values["rllib"] = RLlibSettings.from_table(values.get("rllib", {}), where)
    elif "rllib" in values:
        raise ConfigError(f"{where}an [rllib] table needs backend = \"rllib\" (the recipe's backend is "
                          f"{values.get('backend', 'sb3')!r})")
    scenario_values = values.pop("scenario", {})
    if not isinstance(scenario_values, Mapping):
        raise ConfigError(f"{where}'scenario' must be a table ([scenario])")
    scenario_values = dict(scenario_values)
    if "observation" in values:
        if "observation" in scenario_values:
            raise ConfigError(f"{where}'observation' is given both at the top level and in [scenario]")
        scenario_values["observation"] = values.pop("observation")
    scenario = ScenarioConfig.from_dict(scenario_values, source=f"{source or 'recipe'} [scenario]")
    scenarios = resolve_scenarios(values.pop("scenarios"), scenario, source) if "scenarios" in values else ()
    hyperparameters = values.pop("hyperparameters", {})
    if not isinstance(hyperparameters, Mapping):
        raise ConfigError(f"{where}'hyperparameters' must be a table ([hyperparameters]), not {hyperparameters!r}")
    if "pretrain" in values:
        values["pretrain"] = PretrainConfig.from_table(values["pretrain"], where)
    return TrainingRecipe(scenario=scenario, scenarios=scenarios, hyperparameters=hyperparameters, source=source,
                          **values)


def preset_changes(name: Any, source: str = "") -> dict[str, Any]:
    """What preset ``name`` changes from the default scenario (nested tables: the changed keys only).

    Raises:
        ConfigError: Unknown preset (naming ``source``).
    """
    try:
        values = preset(name).to_dict()
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}" if source else str(error)) from None
    default = ScenarioConfig().to_dict()
    changes: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            changed = {k: v for k, v in value.items() if v != default[key][k]}
            if changed:
                changes[key] = changed
        elif value != default[key]:
            changes[key] = value
    return changes


def resolve_scenarios(entries: Any, base: ScenarioConfig, source: Path | None = None) -> tuple[ScenarioConfig, ...]:
    """The ``scenarios`` of a recipe, each resolved on top of ``base`` (see the module docs).

    Raises:
        ConfigError: Not a non-empty list, an entry neither a table nor a preset name, or an
            invalid scenario; the message names ``scenarios[k]`` and the file.
    """
    where = f"{source}: " if source else ""
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{where}invalid value for 'scenarios': {entries!r}; valid: a non-empty list of tables of "
                          "scenario fields (on top of [scenario]) or preset names")
    resolved = []
    for k, entry in enumerate(entries):
        label = f"{source or 'recipe'} scenarios[{k}]"
        if isinstance(entry, str):
            entry = {"preset": entry}
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where}invalid value for 'scenarios[{k}]': {entry!r}; valid: a table of scenario "
                              "fields or a preset name")
        entry = dict(entry)
        changes = preset_changes(entry.pop("preset"), label) if "preset" in entry else {}
        for key, value in entry.items():
            if isinstance(value, Mapping) and isinstance(changes.get(key), dict):
                changes[key] = {**changes[key], **value}
            else:
                changes[key] = value
        resolved.append(ScenarioConfig.from_dict(changes, base=base, source=label))
    return tuple(resolved)


def load_recipe(path: str | Path) -> TrainingRecipe:
    """Load a recipe TOML file.

    Raises:
        FileNotFoundError: No such file.
        ConfigError: Malformed TOML, unknown key or invalid value (naming the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recipe file not found: {path}")
    try:
        values = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: malformed TOML: {error}") from None
    return recipe_from_dict(values, source=path)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _to_sb3(key: str, value: Any) -> Any:
    if key == "train_freq" and isinstance(value, list):
        return tuple(value)
    if isinstance(value, Mapping):
        return {k: _to_sb3(k, v) for k, v in value.items()}
    return value


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)
