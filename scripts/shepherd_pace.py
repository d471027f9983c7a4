"""How the shepherd's time to the last human out grows with robots and humans, grid against physics.

For each scenario and each ``robots x humans`` team, the shepherd plays the
same seeds in both modes with a time limit long enough that everybody gets
out (``max_cycles`` = robots x 3000 turns), so the figure is the pace and not
a truncation count. It prints, per team, the mean and median rounds until the
last human is out in each mode and the physics / grid ratio of the means
(a physics round is one decision step, the time a human at free speed needs
for one cell). Episodes that still end truncated are counted and left out of
the means.

Usage::

    python scripts/shepherd_pace.py --scenario layout_1 --team 1x1 --team 1x10 --team 3x10 --episodes 20
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics

from evac2d.config import resolve_scenario
from evac2d.errors import InputError
from evac2d.eval.evaluate import make_eval_env, run_episode
from evac2d.guides.scripted import ShepherdGuide


def parse_team(text: str) -> tuple[int, int]:
    """``"3x10"`` -> ``(3, 10)``: robots and humans."""
    robots, sep, humans = text.partition("x")
    if not sep or not robots.isdigit() or not humans.isdigit() or int(robots) < 1:
        raise argparse.ArgumentTypeError(f"--team {text!r}: expected ROBOTSxHUMANS, for instance 3x10")
    return int(robots), int(humans)


def last_out_rounds(scenario: str, robots: int, humans: int, mode: str, episodes: int,
                    seed: int) -> tuple[list[float], int]:
    """Rounds until the last human is out, per episode that ended with everybody out, and the truncated count."""
    config = dataclasses.replace(resolve_scenario(scenario), objective="evacuate", n_robots=robots,
                                 n_humans=humans, max_cycles=robots * 3000)
    env = make_eval_env(config, mode)
    guide = ShepherdGuide()
    rounds, truncated = [], 0
    try:
        for k in range(episodes):
            metrics = run_episode(env, guide, seed + k)
            if metrics.truncated:
                truncated += 1
            else:
                rounds.append(metrics.evac_rounds)
    finally:
        env.close()
    return rounds, truncated


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="preset or map (repeatable; default layout_1, layout_3)")
    parser.add_argument("--team", action="append", type=parse_team,
                        help="ROBOTSxHUMANS (repeatable; default 1x1, 1x10, 3x10)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per team and mode (default 20)")
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode (default 1000)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: at least 1")
    scenarios = args.scenario or ["layout_1", "layout_3"]
    teams = args.team or [(1, 1), (1, 10), (3, 10)]
    try:
        for scenario in scenarios:
            resolve_scenario(scenario)
        report(scenarios, teams, args.episodes, args.seed)
    except InputError as error:
        parser.error(str(error))


def report(scenarios: list[str], teams: list[tuple[int, int]], episodes: int, seed: int) -> None:
    """Print the table: one row per scenario and team."""
    print(f"shepherd, objective evacuate, seeds {seed}..{seed + episodes - 1}: "
          "rounds until the last human is out")
    print(f"{'scenario':<12} {'team':>6} {'grid mean':>10} {'median':>7} {'physics mean':>13} {'median':>7} "
          f"{'ratio':>6} {'truncated g/p':>14}")
    for scenario in scenarios:
        for robots, humans in teams:
            grid, grid_truncated = last_out_rounds(scenario, robots, humans, "grid", episodes, seed)
            physics, physics_truncated = last_out_rounds(scenario, robots, humans, "physics", episodes, seed)
            (g, g_median), (p, p_median) = mean_and_median(grid), mean_and_median(physics)
            print(f"{scenario:<12} {f'{robots}x{humans}':>6} {g:>10.1f} {g_median:>7.1f} {p:>13.1f} "
                  f"{p_median:>7.1f} {p / g:>6.2f} {f'{grid_truncated}/{physics_truncated}':>14}", flush=True)


def mean_and_median(values: list[float]) -> tuple[float, float]:
    """Mean and median of ``values``; NaN for both when there are none."""
    if not values:
        return math.nan, math.nan
    return statistics.fmean(values), statistics.median(values)


if __name__ == "__main__":
    main()
