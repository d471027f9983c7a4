"""Running episodes of a policy and collecting metrics.

Grid mode runs through the AEC env (the paper's turn order: each robot acts
on the grid as left by the robots before it); physics mode through the
Parallel env. Episode ``k`` of an evaluation is reset with ``seed + k``, so
an evaluation is reproducible and two policies can be compared on the same
episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from evac2d.config import ScenarioConfig, resolve_scenario
from evac2d.envs.pettingzoo import EvacuationParallelEnv, GridAECEnv
from evac2d.eval.metrics import EpisodeMetrics, aggregate, episode_metrics
from evac2d.eval.policies import Policy, load_policy


def run_episode(env: GridAECEnv | EvacuationParallelEnv, policy: Policy, seed: int,
                on_step: Callable[[Any], None] | None = None) -> EpisodeMetrics:
    """Play one episode of ``policy`` in ``env`` and return its metrics.

    Args:
        env: A grid AEC env or a Parallel env (either mode).
        policy: The policy of every robot (parameter sharing).
        seed: Seed of the episode's reset.
        on_step: Called with the env after reset, after every round and once
            more at the end if the episode ended within a round (the grid's last
            robot leaving, or ``max_cycles`` mid-round), so the last call always
            sees the final state; never called inside the env's step.

    Raises:
        ValueError: ``policy`` was trained on observations unlike ``env``'s
            (one line naming the shapes and the observation kind to choose).
    """
    check = getattr(policy, "check_observation_space", None)  # learned policies know their space
    if check is not None:
        check(env.observation_space(env.possible_agents[0]))
    policy.reset()
    engine = env.engine
    if isinstance(env, GridAECEnv):
        env.reset(seed=seed)
        if on_step:
            on_step(env)
        last_round = engine.round
        recorded_turn = engine.turn
        for agent in env.agent_iter():
            if env.terminations[agent] or env.truncations[agent]:
                env.step(None)
                continue
            env.step(policy.act(env.observe(agent), env.agent_index[agent], engine))
            if on_step and engine.round != last_round:
                last_round = engine.round
                recorded_turn = engine.turn
                on_step(env)
        if on_step and engine.turn != recorded_turn:
            on_step(env)
    else:
        observations, _ = env.reset(seed=seed)
        if on_step:
            on_step(env)
        while env.agents:
            actions = {a: policy.act(observations[a], env.agent_index[a], engine) for a in env.agents}
            observations, *_ = env.step(actions)
            if on_step:
                on_step(env)
    return episode_metrics(engine)


def make_eval_env(config: ScenarioConfig, mode: str = "grid",
                  render_mode: str | None = None) -> GridAECEnv | EvacuationParallelEnv:
    """The env an evaluation runs in: grid AEC or physics Parallel."""
    if mode == "grid":
        return GridAECEnv(scenario=config, render_mode=render_mode)
    return EvacuationParallelEnv(mode=mode, scenario=config, render_mode=render_mode)


def evaluate(policy: Policy | str | Path, scenario: ScenarioConfig | str | None = None, mode: str = "grid",
             episodes: int = 100, seed: int = 0, progress: bool = False) -> list[EpisodeMetrics]:
    """Evaluate a policy over ``episodes`` episodes (seeds ``seed`` .. ``seed + episodes - 1``).

    Args:
        policy: A policy, ``"guide"`` or the path of a saved model.
        scenario: A configuration, preset name or TOML path (default: baseline).
        mode: ``"grid"`` or ``"physics"``.
        episodes: Number of episodes.
        seed: Seed of the first episode.
        progress: Show a progress bar on stderr.

    Returns:
        The metrics of each episode; :func:`evac2d.eval.metrics.aggregate` summarises them.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, not {episodes}")
    config = resolve_scenario(scenario)
    env = make_eval_env(config, mode)
    if not hasattr(policy, "act"):
        policy = load_policy(policy)
    iterator = range(episodes)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"evaluating {policy.name} ({mode})", unit="ep", leave=False)
    results = [run_episode(env, policy, seed + k) for k in iterator]
    env.close()
    return results


def evaluate_summary(policy: Policy | str | Path, scenario: ScenarioConfig | str | None = None,
                     mode: str = "grid", episodes: int = 100, seed: int = 0,
                     progress: bool = False) -> dict[str, dict[str, float]]:
    """:func:`evaluate`, aggregated (mean, std, 95 % CI, n per metric)."""
    return aggregate(evaluate(policy, scenario, mode, episodes, seed, progress))
