"""Where the shepherd's humans spend their time: states, pace per state, and where followers are lost.

Every round, every human inside is in one state: ``needy, alone`` (sees no
exit, follows nobody), ``led (robot: TASK)`` (sees no exit, follows a
robot whose shepherd task is ``lead``, ``fetch``, ``escort``, ...), ``held``
(sees an exit but follows a robot) or ``walking out`` (sees an exit, follows
nobody). The script prints, per state, its share of the human-rounds and how
many cells nearer an exit (walking distance) a human in it gets per round,
and the cells (in 3 x 3 blocks) where a follower of a leading robot became
needy and alone: where groups lose people. For the robots it prints the share
of robot-rounds per shepherd task and the share of rounds in which a robot
parks or escorts while a needy human nobody follows waits unclaimed (a robot
with nothing to do while somebody needs one). Objective ``evacuate``,
``max_cycles`` 1000, seeds ``seed .. seed + episodes - 1``.

Usage::

    python scripts/shepherd_states.py --scenario layout_3 --mode physics --episodes 10 --seed 1000
"""

from __future__ import annotations

import argparse
import collections
import dataclasses

from evac2d.config import resolve_scenario
from evac2d.errors import InputError
from evac2d.eval.evaluate import make_eval_env, run_episode
from evac2d.guides.scripted import ShepherdGuide

ALONE, HELD, WALKING = "needy, alone", "held", "walking out"


def human_state(guide: ShepherdGuide, h: int) -> str:
    """The state of human ``h`` in the shepherd's last scene (see the module docstring)."""
    s = guide.scene
    if s.sees_exit[h]:
        return HELD if s.follows[h] >= 0 else WALKING
    if s.follows[h] < 0:
        return ALONE
    task = guide.tasks.get(s.follows[h])
    return f"led (robot: {task.mode if task else 'done'})"


def idle_while_needed(guide: ShepherdGuide) -> bool:
    """Whether in the shepherd's last plan a robot parks or escorts while a needy human nobody follows is unclaimed."""
    s = guide.scene
    claimed = set(guide.claims.values())
    waiting = any(inside and not s.sees_exit[h] and s.follows[h] < 0 and h not in claimed
                  for h, inside in enumerate(s.human_inside))
    return waiting and any(task.mode in ("park", "escort") for task in guide.tasks.values())


@dataclasses.dataclass
class StateReport:
    """What :func:`measure` counts over the episodes.

    Attributes:
        evacuated_pct: Mean share of humans out.
        rounds: Human-rounds spent in each state.
        gain: Cells nearer an exit (walking distance) gained in each state, summed over its human-rounds.
        lost: Per 3 x 3 block (its top-left cell), times a leading robot's follower was left needy and alone.
        tasks: Robot-rounds spent in each shepherd task.
        plans: Rounds planned.
        idle_while_needed: Rounds in which :func:`idle_while_needed` held.
    """

    evacuated_pct: float
    rounds: collections.Counter[str]
    gain: collections.Counter[str]
    lost: collections.Counter[tuple[int, int]]
    tasks: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)
    plans: int = 0
    idle_while_needed: int = 0


def measure(scenario: str, mode: str, episodes: int, seed: int) -> StateReport:
    """Play the shepherd for ``episodes`` episodes and count its humans' states (see the module docstring)."""
    config = dataclasses.replace(resolve_scenario(scenario), objective="evacuate", max_cycles=1000)
    env = make_eval_env(config, mode)
    guide = ShepherdGuide()
    report = StateReport(0.0, collections.Counter(), collections.Counter(), collections.Counter())
    last: dict[int, tuple[str, float]] = {}
    counted_plan: object = None

    def on_step(_env: object) -> None:
        nonlocal counted_plan
        s = guide.scene
        if s is None:
            return
        world = guide.guide_map(env.engine.grid_map)
        out = world.field("grid" if mode == "grid" else "physics", world.exit_cells, lanes=False)
        if guide.tasks is not counted_plan:  # a new plan (the shepherd makes a new dict each round)
            counted_plan = guide.tasks
            report.plans += 1
            report.tasks.update(task.mode for task in guide.tasks.values())
            report.idle_while_needed += idle_while_needed(guide)
        for h, inside in enumerate(s.human_inside):
            if not inside:
                continue
            state = human_state(guide, h)
            before = last.get(h)
            if before is not None:
                report.rounds[before[0]] += 1
                report.gain[before[0]] += before[1] - out[s.human_cell[h]]
                if before[0] == "led (robot: lead)" and state == ALONE:
                    r, c = divmod(s.human_cell[h], world.cols)
                    report.lost[(r // 3 * 3, c // 3 * 3)] += 1
            last[h] = (state, out[s.human_cell[h]])

    try:
        for k in range(episodes):
            last.clear()
            report.evacuated_pct += run_episode(env, guide, seed + k, on_step).evacuated_pct / episodes
    finally:
        env.close()
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="layout_3", help="preset or map (default layout_3)")
    parser.add_argument("--mode", choices=("grid", "physics"), default="physics")
    parser.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode (default 1000)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: at least 1")
    try:
        report = measure(args.scenario, args.mode, args.episodes, args.seed)
    except InputError as error:
        parser.error(str(error))
    total = sum(report.rounds.values())
    print(f"{args.scenario} ({args.mode}), {args.episodes} episodes from seed {args.seed}: "
          f"{report.evacuated_pct:.2f} % evacuated, {total / args.episodes:.1f} human-rounds per episode")
    print("| state | share of human-rounds | cells nearer an exit per round |")
    print("|---|---|---|")
    for state, n in report.rounds.most_common():
        print(f"| {state} | {100 * n / total:.1f} % | {report.gain[state] / n:.2f} |")
    print(f"followers of a leading robot left needy and alone: {sum(report.lost.values()) / args.episodes:.1f} "
          "per episode; where (top-left cell of a 3 x 3 block: times): "
          + ", ".join(f"({r}, {c}): {n}" for (r, c), n in report.lost.most_common(5)))
    robot_rounds = sum(report.tasks.values())
    if robot_rounds:
        print("robot-rounds per task: " + ", ".join(f"{task} {100 * n / robot_rounds:.1f} %"
                                                    for task, n in report.tasks.most_common()))
    if report.plans:
        print(f"rounds in which a robot parks or escorts while a needy human nobody follows waits unclaimed: "
              f"{100 * report.idle_while_needed / report.plans:.1f} %")


if __name__ == "__main__":
    main()
