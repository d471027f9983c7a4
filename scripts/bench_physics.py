"""Benchmark of the physics engine: prints figures, asserts nothing.

Three figures (the issue's speed targets in brackets):

* baseline scenario (3 robots, 10 humans, baseline map), random actions:
  decision steps per second (>= 1,000);
* a crowd of 1,000 humans in a 30 m x 20 m room with four 1 m doors (3
  robots with random actions, vision over the whole room): real-time factor,
  simulated seconds per wall-clock second (>= 5);
* the same room with 100 humans: cost per simulated second of 1,000 humans
  over that of 100 humans (<= 12, no worse than linear).

Run ``python scripts/bench_physics.py``; :func:`bench_physics` returns the
figures as a dict for the CLI.
"""

from __future__ import annotations

import time

import numpy as np

from evac2d.config import PhysicsParams, ScenarioConfig
from evac2d.engines.physics import PhysicsEngine
from evac2d.maps import GridMap, parse_map


def crowd_room_map(width_m: float = 30.0, height_m: float = 20.0, cell_size_m: float = 0.5) -> GridMap:
    """A ``width_m x height_m`` room (inside the walls) with a 1 m door in the middle of each wall."""
    cols = round(width_m / cell_size_m) + 2
    rows = round(height_m / cell_size_m) + 2
    door = max(1, round(1.0 / cell_size_m))
    grid = [["#"] * cols] + [["#"] + ["."] * (cols - 2) + ["#"] for _ in range(rows - 2)] + [["#"] * cols]
    c0, r0 = cols // 2 - door // 2, rows // 2 - door // 2
    for k in range(door):
        grid[0][c0 + k] = grid[rows - 1][c0 + k] = "E"
        grid[r0 + k][0] = grid[r0 + k][cols - 1] = "E"
    text = (f"name: crowd_room\ndescription: {width_m:g} m x {height_m:g} m room, four 1 m doors\n"
            f"cell_size: {cell_size_m:g}\n\n" + "\n".join("".join(row) for row in grid) + "\n")
    return parse_map(text, source="<crowd_room>")


def _random_actions(engine: PhysicsEngine, rng: np.random.Generator) -> list[int | None]:
    draws = rng.integers(0, 9, size=engine.n_robots)
    return [int(a) if inside else None for a, inside in zip(draws, engine.robot_inside)]


def bench_baseline(steps: int = 3000, seed: int = 0) -> dict[str, float]:
    """Decision steps per second (wall clock and CPU time) of the baseline scenario, random actions.

    Episodes end at ``max_cycles`` or when all robots exited; the resets are included.
    """
    engine = PhysicsEngine(ScenarioConfig())
    rng = np.random.default_rng(seed)
    engine.reset(rng)
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        engine.step_round(_random_actions(engine, rng))
        if engine.episode_over:
            engine.reset(rng)
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return {"steps_per_s": steps / wall, "steps_per_cpu_s": steps / cpu}


def bench_crowd(n_humans: int, sim_seconds: float = 20.0, seed: int = 0) -> dict[str, float]:
    """Simulate ``sim_seconds`` of the crowd room; returns wall time per simulated second and more."""
    grid_map = crowd_room_map()
    config = ScenarioConfig(map="crowd_room", n_robots=3, n_humans=n_humans, vision=200.0,
                            random_move_prob=0.0, max_cycles=10**9, physics=PhysicsParams())
    engine = PhysicsEngine(config, grid_map=grid_map)
    rng = np.random.default_rng(seed)
    engine.reset(rng)
    steps = max(1, round(sim_seconds / engine.decision_dt_s))
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        engine.step_round(_random_actions(engine, rng))
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return {
        "cpu_s": cpu,
        "cpu_per_sim_s": cpu / engine.time_s,
        "humans": float(n_humans),
        "sim_s": engine.time_s,
        "wall_s": wall,
        "cost_per_sim_s": wall / engine.time_s,
        "real_time_factor": engine.time_s / wall,
        "humans_exited": float((~engine.human_inside).sum()),
        "wall_repairs": float(engine.wall_repairs),
    }


def bench_physics(baseline_steps: int = 3000, crowd_sim_seconds: float = 20.0) -> dict[str, float]:
    """All figures: baseline steps/s, 1,000-human real-time factor, cost ratio 1,000 vs 100 humans.

    Wall-clock figures, plus CPU-time ones (``*_cpu``), steadier on a shared machine.
    """
    baseline = bench_baseline(baseline_steps)
    crowd_1000 = bench_crowd(1000, crowd_sim_seconds)
    crowd_100 = bench_crowd(100, crowd_sim_seconds)
    return {
        "baseline_steps_per_s": baseline["steps_per_s"],
        "baseline_steps_per_s_cpu": baseline["steps_per_cpu_s"],
        "crowd_1000_real_time_factor_cpu": 1.0 / crowd_1000["cpu_per_sim_s"],
        "cost_ratio_1000_vs_100_cpu": crowd_1000["cpu_per_sim_s"] / crowd_100["cpu_per_sim_s"],
        "crowd_1000_real_time_factor": crowd_1000["real_time_factor"],
        "crowd_1000_exited": crowd_1000["humans_exited"],
        "crowd_100_real_time_factor": crowd_100["real_time_factor"],
        "cost_ratio_1000_vs_100": crowd_1000["cost_per_sim_s"] / crowd_100["cost_per_sim_s"],
        "wall_repairs": crowd_1000["wall_repairs"] + crowd_100["wall_repairs"],
    }


def main() -> None:
    """Print the figures."""
    figures = bench_physics()
    print(f"baseline (3 robots, 10 humans): {figures['baseline_steps_per_s']:.0f} decision steps/s "
          f"({figures['baseline_steps_per_s_cpu']:.0f} per CPU second; target >= 1000)")
    print(f"1000 humans, 30 m x 20 m, four 1 m doors: {figures['crowd_1000_real_time_factor']:.1f}x real time "
          f"({figures['crowd_1000_real_time_factor_cpu']:.1f}x by CPU time; target >= 5), "
          f"{figures['crowd_1000_exited']:.0f} exited in 20 s")
    print(f"100 humans, same room: {figures['crowd_100_real_time_factor']:.1f}x real time")
    print(f"cost per simulated second, 1000 vs 100 humans: {figures['cost_ratio_1000_vs_100']:.1f}x "
          f"({figures['cost_ratio_1000_vs_100_cpu']:.1f}x by CPU time; target <= 12)")
    print(f"wall repairs: {figures['wall_repairs']:.0f}")


if __name__ == "__main__":
    main()
