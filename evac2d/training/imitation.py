"""Behaviour cloning from a scripted guide, before reinforcement learning (optional DAgger).

A recipe's ``[pretrain]`` table turns it on::

    [pretrain]
    demonstrator = "shepherd"   # a spec of evac2d.eval.policies.load_policy ("shepherd", "guide", a .zip)
    episodes = 300              # demonstration episodes, cycling through the recipe's scenarios
    epochs = 8                  # passes over the demonstrations
    batch_size = 512
    learning_rate = 1e-3
    value_coef = 0.5            # weight of the value loss (0: the value head is not pretrained)
    dagger_rounds = 0           # DAgger rounds after the first cloning (0: plain behaviour cloning)
    dagger_episodes = 100       # episodes per DAgger round
    dagger_epochs = 2           # passes per DAgger round's fit (default: epochs)
    max_samples = 300_000       # most (observation, action) pairs kept (the latest win)
    seed = 5_000_000            # first seed of the demonstration episodes (default: after the training seeds)
    workers = 1                 # processes playing the episodes (and torch threads of the fit)

What happens (:func:`pretrain`), on the freshly built model, before ``learn``:

1. **Demonstrations.** The demonstrator drives every robot in the recipe's
   Parallel envs (the same envs PPO trains in, grid or physics); episode
   ``k`` runs ``training_scenarios[k % len]`` reset with ``seed + k``. Every
   live robot's observation, the demonstrator's action and the robot's
   discounted return (the recipe's ``gamma``, the objective's own reward) are
   kept.
2. **Cloning.** The policy network is fitted by minibatch Adam to minimise
   ``-log pi(a_demo | obs) + value_coef * (V(obs) - return)^2``. Fitting the
   value head too matters for the RL that follows: PPO's first advantages
   then come from a critic that knows what the cloned behaviour is worth, not
   from a random one, which would otherwise push the cloned policy around at
   the start of fine-tuning.
3. **DAgger** (``dagger_rounds > 0``): each round plays ``dagger_episodes``
   episodes in which the learner acts (sampling from its policy) with
   probability ``1 - beta`` per step, ``beta = 0.5 ** round``, and the
   demonstrator labels every visited observation; the pairs are added to the
   data set and the policy is fitted again. The mixing and the learner's
   sampled actions are drawn from a generator seeded by the episode's seed,
   so an episode plays the same whoever plays it.

With ``workers > 1`` the episodes are played in that many processes (spawned,
in contiguous blocks, put back in episode order: the data set is the same as
with one), and the fits run on that many torch threads. Playing the
shepherd and stepping the engines is pure Python, one core per process.

4. **A stopped cloning resumes** (``progress``, the run folder): after each
   round the fitted weights (``pretrain_round_R.pt``) and the rounds so far
   with the generator of the fits (``pretrain_progress.json``) are written. A
   resumed run plays the finished rounds' episodes again (the same seeds, and
   the learner of each round restored from its weights: the same data set,
   bit for bit), skips their fits and goes on with the next round. Playing
   is the smaller part of a cloning (the grid recipe: about a third). The
   ``[pretrain]`` table, the discount and the training scenarios (a digest,
   :func:`scenarios_digest`) must be those of the stopped cloning.

The seeds of demonstration episodes (``[seed, seed + episodes + rounds *
dagger_episodes)``, :attr:`PretrainConfig.seeds`) are kept out of the card's
held-out evaluation seeds like the training seeds (see
:mod:`evac2d.training.recipe`). The statistics (samples, accuracy on a held-out
tenth of the demonstration episodes, losses, seconds) go into the card under
``pretrain``. PPO and A2C only: they share the actor-critic policy whose
action distribution is fitted here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evac2d.config import ConfigError, ScenarioConfig

PRETRAIN_ALGORITHMS = ("PPO", "A2C")
"""Algorithms whose policy :func:`pretrain` can fit (actor-critic policies)."""
VALIDATION_SHARE = 0.1
"""Share of the first round's demonstration episodes held out to measure the cloning's accuracy."""
PROGRESS_FILE = "pretrain_progress.json"
"""The finished rounds of a cloning, in its ``progress`` folder (see the module docs)."""


@dataclass(frozen=True)
class PretrainConfig:
    """The ``[pretrain]`` table of a recipe (see the module docs).

    Attributes:
        demonstrator: Policy spec of the demonstrator (``"shepherd"``, ``"guide"``, a path).
        episodes: Demonstration episodes of the first round.
        epochs: Passes over the data set per fit.
        batch_size: Minibatch size of the fit.
        learning_rate: Adam's learning rate of the fit.
        value_coef: Weight of the value loss (0: the value head is left alone).
        dagger_rounds: DAgger rounds after the first fit.
        dagger_episodes: Episodes per DAgger round.
        dagger_epochs: Passes over the data set in each DAgger round's fit (None: ``epochs``). Each fit goes on
            from the weights of the fit before, so fewer passes can do where the data set grows by a fraction.
        max_samples: Most pairs kept (older ones dropped first).
        seed: First seed of the demonstration episodes (None: set by the recipe).
        workers: Processes that play the episodes, and torch threads of the fits (1: all in this process).
    """

    demonstrator: str = "shepherd"
    episodes: int = 200
    epochs: int = 8
    batch_size: int = 512
    learning_rate: float = 1e-3
    value_coef: float = 0.5
    dagger_rounds: int = 0
    dagger_episodes: int = 100
    dagger_epochs: int | None = None
    max_samples: int = 300_000
    seed: int | None = None
    workers: int = 1

    def __post_init__(self) -> None:
        def require(ok: bool, key: str, valid: str) -> None:
            if not ok:
                raise ConfigError(f"invalid value for 'pretrain.{key}': {getattr(self, key)!r}; valid: {valid}")

        require(isinstance(self.demonstrator, str) and self.demonstrator != "", "demonstrator",
                "a policy spec such as 'shepherd', 'guide' or the path of a saved model")
        for key, low in (("episodes", 1), ("epochs", 0), ("batch_size", 2), ("dagger_rounds", 0),
                         ("dagger_episodes", 1), ("max_samples", 2), ("workers", 1)):
            require(_is_int(getattr(self, key)) and getattr(self, key) >= low, key, f"an integer >= {low}")
        require(_is_num(self.learning_rate) and 0 < self.learning_rate <= 1, "learning_rate", "a number in (0, 1]")
        require(_is_num(self.value_coef) and self.value_coef >= 0, "value_coef", "a number >= 0")
        require(self.seed is None or (_is_int(self.seed) and self.seed >= 0), "seed", "an integer >= 0")
        require(self.dagger_epochs is None or (_is_int(self.dagger_epochs) and self.dagger_epochs >= 0),
                "dagger_epochs", "an integer >= 0 (default: epochs)")

    @property
    def total_episodes(self) -> int:
        """Episodes over all rounds."""
        return self.episodes + self.dagger_rounds * self.dagger_episodes

    @property
    def seeds(self) -> tuple[int, int]:
        """``[first, last)`` seeds of every demonstration episode (needs ``seed``)."""
        first = int(self.seed or 0)
        return first, first + self.total_episodes

    @classmethod
    def from_table(cls, values: Any, where: str = "") -> PretrainConfig:
        """Build from a recipe's ``[pretrain]`` table.

        Raises:
            ConfigError: Not a table, an unknown key or an invalid value (naming ``where``).
        """
        if not isinstance(values, Mapping):
            raise ConfigError(f"{where}'pretrain' must be a table ([pretrain]), not {values!r}")
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(valid))
        if unknown:
            raise ConfigError(f"{where}unknown key 'pretrain.{unknown[0]}'; valid keys: {', '.join(valid)}")
        try:
            return cls(**dict(values))
        except ConfigError as error:
            raise ConfigError(f"{where}{error}") from None


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_num(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass
class Demonstrations:
    """Observations, the demonstrator's actions and discounted returns, one row per robot turn.

    Attributes:
        observations: ``(n, *obs_shape)``.
        actions: ``(n,)`` int64.
        returns: ``(n,)`` float32, discounted returns of the robot from that turn.
        episode: ``(n,)`` int64, the episode index each row came from.
        evacuated_pct: Per episode played, the share of humans who got out (what the played
            actions achieved: the demonstrator's, or with DAgger the mix).
    """

    observations: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episode: np.ndarray
    evacuated_pct: list[float] = dataclasses.field(default_factory=list)

    def __len__(self) -> int:
        return len(self.actions)

    def join(self, other: Demonstrations, max_samples: int) -> Demonstrations:
        """This data set followed by ``other``, keeping the last ``max_samples`` rows."""
        return Demonstrations.concatenate([self, other], max_samples)

    @staticmethod
    def concatenate(parts: Sequence[Demonstrations], max_samples: int | None = None) -> Demonstrations:
        """``parts`` one after the other, keeping the last ``max_samples`` rows (None: all)."""
        keep = slice(-max_samples, None) if max_samples is not None else slice(None)
        arrays = (np.concatenate([getattr(p, name) for p in parts])[keep]
                  for name in ("observations", "actions", "returns", "episode"))
        return Demonstrations(*arrays, evacuated_pct=[v for p in parts for v in p.evacuated_pct])


Actor = Callable[[np.ndarray, np.random.Generator], np.ndarray]
"""A learner acting in DAgger: observations ``(n, *obs_shape)`` and the episode's generator -> actions ``(n,)``."""
MIXING_STREAM = 0xDA66E5
"""Second word of the seed of an episode's DAgger generator (``[episode seed, MIXING_STREAM]``)."""


def collect_demonstrations(demonstrator: Any, scenarios: Sequence[ScenarioConfig], mode: str, episodes: int,
                           seed: int, gamma: float, learner: Actor | None = None, beta: float = 1.0,
                           first_episode: int = 0, workers: int = 1) -> Demonstrations:
    """Play ``episodes`` episodes driven by ``demonstrator`` (or a mix with ``learner``) and label them.

    Args:
        demonstrator: A policy (``act(observation, robot, engine)``, ``reset()``), or its spec for
            :func:`evac2d.eval.policies.load_policy`.
        scenarios: Episode ``k`` runs ``scenarios[first_episode + k]`` (cyclically).
        mode: ``"grid"`` or ``"physics"`` (Parallel envs, as in training).
        episodes: Episodes to play.
        seed: Episode ``k`` is reset with ``seed + k``.
        gamma: Discount of the returns.
        learner: DAgger: acts instead of the demonstrator with probability ``1 - beta`` per step
            (drawn, like the learner's sampling, from the episode's generator, seeded
            ``[seed + k, MIXING_STREAM]``).
        beta: Probability that the demonstrator's action is played (with a learner).
        first_episode: Index of the first episode (recorded in ``episode``).
        workers: Processes playing the episodes (the demonstrator and the learner must pickle);
            the result does not depend on it.

    Returns:
        One row per live robot turn, the demonstrator's action as the label.
    """
    if workers > 1 and episodes > 1:
        return _collect_in_processes(demonstrator, scenarios, mode, episodes, seed, gamma, learner, beta,
                                     first_episode, workers)
    from evac2d.envs.pettingzoo import EvacuationParallelEnv
    from evac2d.eval.policies import load_policy

    if isinstance(demonstrator, str):
        demonstrator = load_policy(demonstrator)
    envs = [EvacuationParallelEnv(mode=mode, scenario=s) for s in scenarios]
    observations: list[np.ndarray] = []
    actions: list[int] = []
    returns: list[float] = []
    episode_index: list[int] = []
    evacuated: list[float] = []
    for k in range(episodes):
        env = envs[(first_episode + k) % len(envs)]
        engine = env.engine
        demonstrator.reset()
        obs, _ = env.reset(seed=seed + k)
        rng = np.random.default_rng([seed + k, MIXING_STREAM])
        rows: dict[str, list[int]] = {a: [] for a in env.possible_agents}
        rewards: dict[str, list[float]] = {a: [] for a in env.possible_agents}
        while env.agents:
            labels = {a: int(demonstrator.act(obs[a], env.agent_index[a], engine)) for a in env.agents}
            played = dict(labels)
            if learner is not None and beta < 1.0 and rng.random() >= beta:
                agents = list(env.agents)
                chosen = learner(np.stack([obs[a] for a in agents]), rng)
                played = {a: int(x) for a, x in zip(agents, chosen)}
            for a in env.agents:
                rows[a].append(len(actions))
                observations.append(obs[a])
                actions.append(labels[a])
                returns.append(0.0)
                episode_index.append(first_episode + k)
            obs, step_rewards, *_ = env.step(played)
            for a in step_rewards:
                rewards[a].append(float(step_rewards[a]))
        inside = np.asarray(engine.human_inside, dtype=bool)
        evacuated.append(100.0 * float((~inside).mean()) if len(inside) else 100.0)
        for a, row_ids in rows.items():
            running = 0.0
            for row, reward in zip(reversed(row_ids), reversed(rewards[a])):
                running = reward + gamma * running
                returns[row] = running
    for env in envs:
        env.close()
    shape = envs[0].observation_space(envs[0].possible_agents[0]).shape
    return Demonstrations(
        observations=np.asarray(observations, dtype=np.float32).reshape(-1, *shape),
        actions=np.asarray(actions, dtype=np.int64),
        returns=np.asarray(returns, dtype=np.float32),
        episode=np.asarray(episode_index, dtype=np.int64),
        evacuated_pct=evacuated,
    )


def _collect_in_processes(demonstrator: Any, scenarios: Sequence[ScenarioConfig], mode: str, episodes: int,
                          seed: int, gamma: float, learner: Actor | None, beta: float, first_episode: int,
                          workers: int) -> Demonstrations:
    """:func:`collect_demonstrations` in ``workers`` spawned processes, over contiguous blocks of episodes.

    Four blocks per worker (the episodes differ in length), joined in episode order.
    """
    from evac2d.workers import process_pool

    blocks = min(episodes, 4 * workers)
    bounds = [round(b * episodes / blocks) for b in range(blocks + 1)]
    jobs = [(demonstrator, scenarios, mode, hi - lo, seed + lo, gamma, learner, beta, first_episode + lo)
            for lo, hi in zip(bounds, bounds[1:])]
    with process_pool(workers) as pool:
        try:
            parts = list(pool.map(_collect_block, jobs))
        except BaseException:  # Ctrl-C or SIGTERM: the blocks not begun are dropped, not played
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return Demonstrations.concatenate(parts)


def _collect_block(job: tuple[Any, ...]) -> Demonstrations:
    """One block of :func:`_collect_in_processes`, in a worker (torch on one thread)."""
    import torch

    torch.set_num_threads(1)
    return collect_demonstrations(*job)


def fit_policy(policy: Any, data: Demonstrations, epochs: int, batch_size: int, learning_rate: float,
               value_coef: float, rng: np.random.Generator,
               validation: Demonstrations | None = None) -> dict[str, float]:
    """Fit an SB3 actor-critic ``policy`` to the demonstrations (cross-entropy, value regression).

    Returns:
        ``{"loss", "nll", "value_mse", "accuracy", "val_accuracy"}`` of the last epoch, each minibatch measured
        on the forward pass of its step (before the step), ``val_accuracy`` after the fit (NaN without
        ``validation``).
    """
    import torch

    device = policy.device
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    obs_all = torch.as_tensor(data.observations)
    act_all = torch.as_tensor(data.actions)
    ret_all = torch.as_tensor(data.returns)
    policy.set_training_mode(True)
    stats = {"loss": math.nan, "nll": math.nan, "value_mse": math.nan, "accuracy": math.nan}
    n = len(data)
    for _ in range(epochs):
        order = torch.as_tensor(rng.permutation(n))
        sums = np.zeros(4)
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            obs, act, ret = obs_all[idx].to(device), act_all[idx].to(device), ret_all[idx].to(device)
            distribution, values = _distribution_and_values(policy, obs)
            nll = -distribution.log_prob(act).mean()
            value_mse = torch.nn.functional.mse_loss(values.flatten(), ret)
            loss = nll + value_coef * value_mse
            with torch.no_grad():
                accuracy = (distribution.distribution.probs.argmax(dim=1) == act).float().mean()
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
            optimizer.step()
            sums += len(idx) * np.array([loss.item(), nll.item(), value_mse.item(), accuracy.item()])
        stats = dict(zip(("loss", "nll", "value_mse", "accuracy"), (sums / max(n, 1)).tolist()))
    policy.set_training_mode(False)
    if n:
        with torch.no_grad():  # SB3's distribution object keeps the last one built, here with its autograd graph,
            _distribution_and_values(policy, obs_all[:1].to(device))  # which no worker process can be sent
    stats["val_accuracy"] = accuracy_of(policy, validation) if validation is not None and len(validation) else math.nan
    return stats


def _distribution_and_values(policy: Any, obs: Any) -> tuple[Any, Any]:
    """The action distribution and the values of ``obs`` in one forward pass (as SB3's ``evaluate_actions``)."""
    features = policy.extract_features(obs)
    if policy.share_features_extractor:
        latent_pi, latent_vf = policy.mlp_extractor(features)
    else:
        latent_pi = policy.mlp_extractor.forward_actor(features[0])
        latent_vf = policy.mlp_extractor.forward_critic(features[1])
    return policy._get_action_dist_from_latent(latent_pi), policy.value_net(latent_vf)


def accuracy_of(policy: Any, data: Demonstrations, batch_size: int = 4096) -> float:
    """Share of ``data``'s rows on which ``policy``'s greedy action is the demonstrator's."""
    import torch

    hits = 0
    with torch.no_grad():
        for start in range(0, len(data), batch_size):
            obs = torch.as_tensor(data.observations[start:start + batch_size]).to(policy.device)
            greedy = policy.get_distribution(obs).distribution.probs.argmax(dim=1).cpu().numpy()
            hits += int((greedy == data.actions[start:start + batch_size]).sum())
    return hits / len(data) if len(data) else math.nan


class PolicySampler:
    """A DAgger learner: samples ``policy``'s actions with the episode's generator (picklable, for workers).

    Args:
        policy: An SB3 actor-critic policy with a categorical action distribution.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def __call__(self, observations: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        import torch

        with torch.no_grad():
            obs = torch.as_tensor(observations).to(self.policy.device)
            probs = self.policy.get_distribution(obs).distribution.probs.cpu().numpy().astype(np.float64)
        cumulative = np.cumsum(probs, axis=1)
        draws = rng.random(len(probs))[:, None] * cumulative[:, -1:]
        return np.minimum((cumulative <= draws).sum(axis=1), probs.shape[1] - 1)


@contextlib.contextmanager
def _torch_threads(at_least: int) -> Iterator[None]:
    """Run the block on at least ``at_least`` torch threads (the fits use the workers' cores)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(max(before, at_least))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _progress_record(progress: Path) -> dict[str, Any] | None:
    """The progress file of a cloning in ``progress`` if it holds a finished round, else None."""
    try:
        record = json.loads((progress / PROGRESS_FILE).read_text(encoding="utf-8"))
        return record if record["rounds"] else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def finished_rounds(progress: Path) -> int:
    """How many rounds of a cloning its ``progress`` folder holds (0: none)."""
    record = _progress_record(progress)
    return len(record["rounds"]) if record else 0


def _save_round(progress: Path, policy: Any, record: dict[str, Any], rng: np.random.Generator,
                seconds: float, digest: str) -> None:
    """Write round ``rounds[-1]``'s weights, then the progress file that names it (both atomically)."""
    import torch

    from evac2d.atomic import atomic_output
    from evac2d.training.card import json_safe

    r = record["rounds"][-1]["round"]
    with atomic_output(progress / f"pretrain_round_{r}.pt") as tmp:
        torch.save(policy.state_dict(), tmp)
    state = {**record, "rng": rng.bit_generator.state, "wall_time_s": round(seconds, 1),
             "scenarios_sha256": digest}
    with atomic_output(progress / PROGRESS_FILE) as tmp:
        tmp.write_text(json.dumps(json_safe(state), allow_nan=False) + "\n", encoding="utf-8")


def _load_round(progress: Path, policy: Any, r: int) -> None:
    """Set ``policy``'s weights to those fitted in round ``r``.

    Raises:
        ConfigError: The file is missing or holds another network (one line naming it).
    """
    import torch

    path = progress / f"pretrain_round_{r}.pt"
    try:
        policy.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
    except (OSError, RuntimeError, KeyError, ValueError) as error:
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ConfigError(f"cannot resume the cloning from {path}: {first}; restore the recipe's network, or start "
                          "again with --overwrite") from None


def scenarios_digest(scenarios: Sequence[ScenarioConfig], mode: str) -> str:
    """A SHA-256 of the training scenarios and the mode, which the demonstrations depend on."""
    text = json.dumps([mode, [dataclasses.asdict(s) for s in scenarios]], default=str, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _read_progress(progress: Path, config: PretrainConfig, gamma: float, digest: str) -> dict[str, Any] | None:
    """The finished rounds of an earlier cloning in ``progress`` (None: none).

    Raises:
        ConfigError: They were made with another ``[pretrain]`` table, discount or set of training
            scenarios (one line naming what).
    """
    record = _progress_record(progress)
    if record is None:
        return None
    if record.get("scenarios_sha256") != digest:
        raise ConfigError(f"cannot resume the cloning in {progress}: the recipe's training scenarios or mode "
                          "changed since it began; put them back, or start again with --overwrite")
    # every key counts, workers too: it sets the fits' torch threads, and so their arithmetic
    for key, value in {**dataclasses.asdict(config), "gamma": gamma}.items():
        earlier = record["gamma"] if key == "gamma" else record["config"].get(key)
        if earlier != value:
            table = "the recipe's" if key == "gamma" else "[pretrain]"
            raise ConfigError(f"cannot resume the cloning in {progress}: it was made with {table} {key} = "
                              f"{earlier!r}, the recipe now says {value!r}; put it back, or start again with "
                              "--overwrite")
    return record


def pretrain(model: Any, config: PretrainConfig, scenarios: Sequence[ScenarioConfig], mode: str,
             gamma: float | None = None, log: Callable[[str], None] | None = print,
             progress: Path | None = None) -> dict[str, Any]:
    """Clone ``config.demonstrator`` into ``model``'s policy (see the module docs).

    Args:
        model: A PPO or A2C model (its ``policy`` is fitted in place).
        config: The ``[pretrain]`` table; its ``seed`` must be set.
        scenarios: The recipe's training scenarios.
        mode: ``"grid"`` or ``"physics"``.
        gamma: Discount of the value targets (default: the model's ``gamma``).
        log: Progress lines (None: quiet).
        progress: A folder for each finished round (None: none kept); rounds an
            earlier cloning finished there are replayed, not fitted again.

    Returns:
        The card's ``pretrain`` entry: the configuration, per round the samples,
        episodes, fit statistics and seconds, the total seconds (earlier runs of a
        resumed cloning included) and, when resumed, ``resumed_after_rounds``.

    Raises:
        ConfigError: The model is not an actor-critic one, or ``progress`` holds
            the rounds of another ``[pretrain]`` table, discount, network or set of training scenarios.
    """
    from stable_baselines3 import A2C, PPO

    from evac2d.eval.policies import load_policy

    if not isinstance(model, (PPO, A2C)):  # AnchoredPPO is a PPO
        raise ConfigError(f"[pretrain] needs one of {', '.join(PRETRAIN_ALGORITHMS)}, "
                          f"the recipe trains {type(model).__name__}")
    gamma = float(model.gamma if gamma is None else gamma)
    demonstrator = load_policy(config.demonstrator)  # a bad spec fails here, before any episode
    if config.workers > 1:
        demonstrator = config.demonstrator  # each worker loads its own
    first, _ = config.seeds
    rng = np.random.default_rng(first)
    start = time.perf_counter()
    rounds: list[dict[str, Any]] = []
    digest = scenarios_digest(scenarios, mode)
    earlier = _read_progress(progress, config, gamma, digest) if progress is not None else None
    done = len(earlier["rounds"]) if earlier else 0
    earlier_s = float(earlier.get("wall_time_s", 0.0)) if earlier else 0.0
    record: dict[str, Any] = {"config": dataclasses.asdict(config), "seeds": list(config.seeds), "gamma": gamma,
                              "rounds": rounds}
    if done > config.dagger_rounds:  # every round was fitted (stopped before the clone was saved): its weights
        _load_round(progress, model.policy, config.dagger_rounds)
        if log:
            log(f"pretrain: every round of the cloning in {progress} had finished; its weights are the clone")
        return {**record, "rounds": earlier["rounds"], "wall_time_s": earlier_s, "resumed_after_rounds": done}

    def finish_round() -> None:
        if progress is not None:
            _save_round(progress, model.policy, record, rng, earlier_s + time.perf_counter() - start, digest)

    tic = time.perf_counter()
    if log and done:
        log(f"pretrain: resuming after {done} finished round(s) in {progress}; playing their episodes again")
    if log:
        log(f"pretrain: collecting {config.episodes} {config.demonstrator} episodes in the {mode} mode")
    data = collect_demonstrations(demonstrator, scenarios, mode, config.episodes, first, gamma,
                                  workers=config.workers)
    demo_score = float(np.mean(data.evacuated_pct))
    n_val = int(round(config.episodes * VALIDATION_SHARE)) if config.episodes >= 10 else 0
    held_out = data.episode >= config.episodes - n_val
    validation = Demonstrations(*(x[held_out] for x in (data.observations, data.actions, data.returns, data.episode)))
    data = Demonstrations(*(x[~held_out][-config.max_samples:]
                            for x in (data.observations, data.actions, data.returns, data.episode)))
    collected = time.perf_counter() - tic
    if done:
        rounds.append(earlier["rounds"][0])
    else:
        tic = time.perf_counter()
        with _torch_threads(config.workers):
            stats = fit_policy(model.policy, data, config.epochs, config.batch_size, config.learning_rate,
                               config.value_coef, rng, validation)
        rounds.append({"round": 0, "episodes": config.episodes, "evacuated_pct": round(demo_score, 2),
                       "samples": len(data), "validation_samples": len(validation),
                       "collect_s": round(collected, 1), "fit_s": round(time.perf_counter() - tic, 1),
                       **{k: round(v, 4) for k, v in stats.items()}})
        finish_round()
        if log:
            log(f"pretrain round 0: {len(data)} pairs from {config.episodes} {config.demonstrator} episodes "
                f"({demo_score:.1f} % evacuated, {collected:.0f} s), fit {rounds[-1]['fit_s']:.0f} s, "
                f"accuracy {stats['accuracy']:.3f}, held-out {stats['val_accuracy']:.3f}")
    next_episode = config.episodes
    dagger_epochs = config.epochs if config.dagger_epochs is None else config.dagger_epochs
    for r in range(1, config.dagger_rounds + 1):
        beta = 0.5 ** r
        tic = time.perf_counter()
        if r <= done:  # the learner that played this round: the weights fitted in the round before
            _load_round(progress, model.policy, r - 1)
        more = collect_demonstrations(demonstrator, scenarios, mode, config.dagger_episodes, first + next_episode,
                                      gamma, learner=PolicySampler(model.policy), beta=beta,
                                      first_episode=next_episode, workers=config.workers)
        next_episode += config.dagger_episodes
        data = data.join(more, config.max_samples)
        collected = time.perf_counter() - tic
        if r < done:
            rounds.append(earlier["rounds"][r])
            if log:
                log(f"pretrain DAgger round {r}: played again ({len(data)} pairs, {collected:.0f} s)")
            continue
        if r == done:  # the first round to fit: the generator as the last finished fit left it
            rng.bit_generator.state = earlier["rng"]
        tic = time.perf_counter()
        with _torch_threads(config.workers):
            before = accuracy_of(model.policy, more)
            stats = fit_policy(model.policy, data, dagger_epochs, config.batch_size, config.learning_rate,
                               config.value_coef, rng, validation)
        rounds.append({"round": r, "beta": beta, "episodes": config.dagger_episodes,
                       "evacuated_pct": round(float(np.mean(more.evacuated_pct)), 2), "samples": len(data),
                       "accuracy_on_new_before_fit": round(before, 4), "collect_s": round(collected, 1),
                       "fit_s": round(time.perf_counter() - tic, 1), **{k: round(v, 4) for k, v in stats.items()}})
        finish_round()
        if log:
            log(f"pretrain DAgger round {r} (beta {beta:.2f}): {len(data)} pairs ({collected:.0f} s), "
                f"fit {rounds[-1]['fit_s']:.0f} s, accuracy on new states {before:.3f} before the fit, "
                f"held-out {stats['val_accuracy']:.3f}")
    return {**record, "wall_time_s": round(earlier_s + time.perf_counter() - start, 1),
            **({"resumed_after_rounds": done} if done else {})}
