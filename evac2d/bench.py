"""Benchmarks of the grid envs (random actions, single process).

A benchmark prints figures; it asserts nothing. ``evac2d bench`` runs these
and, where available, the physics, rendering and training benchmarks.
"""

from __future__ import annotations

import time

import numpy as np

from evac2d.envs import grid_aec_env, grid_parallel_env


def bench_grid_aec(turns: int = 200_000, seed: int = 0, **scenario: object) -> float:
    """Robot turns per second of the grid AEC env under random actions."""
    env = grid_aec_env(**scenario)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 9, size=turns).tolist()
    env.reset(seed=seed)
    done_turns = 0
    start = time.perf_counter()
    episode = 0
    while done_turns < turns:
        agent = env.agent_selection
        if env.terminations[agent] or env.truncations[agent]:
            env.step(None)
            if not env.agents:
                episode += 1
                env.reset(seed=seed + episode)
            continue
        env.observe(agent)
        env.step(actions[done_turns])
        done_turns += 1
    return done_turns / (time.perf_counter() - start)


def bench_grid_parallel(steps: int = 50_000, seed: int = 0, **scenario: object) -> float:
    """Parallel steps (rounds) per second of the grid Parallel env under random actions."""
    env = grid_parallel_env(**scenario)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    episode = 0
    start = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            episode += 1
            env.reset(seed=seed + episode)
        env.step({a: int(rng.integers(9)) for a in env.agents})
    return steps / (time.perf_counter() - start)


def bench_grid(quick: bool = False) -> dict[str, float]:
    """Both grid figures, printed as they come."""
    turns = 50_000 if quick else 200_000
    aec = bench_grid_aec(turns)
    print(f"grid AEC:      {aec:>10,.0f} robot turns/s (baseline, random actions, target >= 50,000)")
    par = bench_grid_parallel(turns // 4)
    print(f"grid Parallel: {par:>10,.0f} steps/s ({par * 3:,.0f} robot moves/s)")
    return {"grid_aec_turns_per_s": aec, "grid_parallel_steps_per_s": par}
