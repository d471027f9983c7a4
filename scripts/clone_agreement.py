"""How often a learned guide does what the shepherd would do, by the shepherd's task.

The learned policy drives every robot (deterministic, objective
``evacuate``, ``max_cycles`` 1000, seeds ``seed .. seed + episodes - 1``);
on every robot turn the shepherd is asked for its action in the same state
(as the DAgger rounds of the cloning label the states the clone drifts into).
The script prints, per shepherd task, its share of the turns, the share on
which the two actions agree, and how often each of them stands still. A
``fetch`` turn counts as ``fetch, followed`` when humans already follow the
robot: the shepherd keeps its claim then (``KEEP_FETCHING``), which a
policy acting on one observation has to read from its observation. Two
actions that disagree may be equally good (two shortest paths), so the
agreement is a lower bound of how well the clone plays the shepherd; STAY
where the shepherd moves is lost time.

Usage::

    python scripts/clone_agreement.py --policy policies/evacuate_grid.zip --scenario layout_3 --episodes 10
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
from typing import Any

import numpy as np

from evac2d.actions import STAY
from evac2d.cli import _card_settings
from evac2d.config import ScenarioConfig, resolve_scenario
from evac2d.envs.observations import local_layout
from evac2d.errors import InputError
from evac2d.eval.evaluate import make_eval_env, run_episode
from evac2d.eval.policies import Policy, load_policy
from evac2d.guides.scripted import ShepherdGuide


@dataclasses.dataclass
class Agreement:
    """What :func:`measure` counts, per shepherd task (``fetch`` split by whether humans follow the robot).

    Attributes:
        evacuated_pct: Mean share of humans out, the learned policy driving.
        turns: Robot turns per task.
        agree: Turns on which the learned action was the shepherd's.
        policy_stays: Turns on which the learned policy chose STAY.
        shepherd_stays: Turns on which the shepherd would have chosen STAY.
    """

    evacuated_pct: float = 0.0
    turns: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)
    agree: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)
    policy_stays: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)
    shepherd_stays: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)


class Compared:
    """A policy that acts as ``learned`` and records, turn by turn, what the shepherd would have done."""

    name = "compared"

    def __init__(self, learned: Policy, report: Agreement) -> None:
        self.learned, self.shepherd, self.report = learned, ShepherdGuide(), report

    def reset(self) -> None:
        self.learned.reset()
        self.shepherd.reset()

    def check_observation_space(self, space: Any) -> None:
        check = getattr(self.learned, "check_observation_space", None)
        if check is not None:
            check(space)

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        expert = self.shepherd.act(observation, robot, engine)
        action = self.learned.act(observation, robot, engine)
        task = self.shepherd.tasks.get(robot)
        mode = task.mode if task is not None else "none"
        if mode == "fetch" and bool(np.any(np.asarray(engine.human_follows) == robot)):
            mode = "fetch, followed"
        r = self.report
        r.turns[mode] += 1
        r.agree[mode] += action == expert
        r.policy_stays[mode] += action == STAY
        r.shepherd_stays[mode] += expert == STAY
        return action


def scenario_for(policy: Policy, scenario: str, spec: str | None = None) -> ScenarioConfig:
    """``scenario`` with objective ``evacuate`` and the ``local`` settings the policy's vector length says.

    With ``spec`` (the policy's path) also the settings its card records (``claim_memory``), as ``evaluate`` does.
    """
    config = dataclasses.replace(resolve_scenario(scenario), objective="evacuate", max_cycles=1000)
    space = getattr(getattr(policy, "model", None), "observation_space", None)
    layout = local_layout(space.shape[0]) if space is not None and len(space.shape) == 1 else None
    if layout is not None:
        chosen = {"observation": "local", **layout._asdict()}
        if layout.claim and spec is not None:
            chosen.update(_card_settings(spec))
        config = ScenarioConfig.from_dict(chosen, base=config)
    return config


def measure(policy_spec: str, scenario: str, mode: str, episodes: int, seed: int,
            overrides: dict[str, Any] | None = None) -> Agreement:
    """Play the learned policy and count its agreement with the shepherd (see the module docstring)."""
    learned = load_policy(policy_spec)
    config = scenario_for(learned, scenario, policy_spec)
    if overrides:
        config = ScenarioConfig.from_dict(overrides, base=config)
    report = Agreement()
    compared = Compared(learned, report)
    env = make_eval_env(config, mode)
    try:
        for k in range(episodes):
            report.evacuated_pct += run_episode(env, compared, seed + k).evacuated_pct / episodes
    finally:
        env.close()
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="a learned policy (.zip)")
    parser.add_argument("--scenario", default="layout_3", help="preset or map (default layout_3)")
    parser.add_argument("--mode", choices=("grid", "physics"), default="grid")
    parser.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode (default 1000)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: at least 1")
    try:
        report = measure(args.policy, args.scenario, args.mode, args.episodes, args.seed)
    except (InputError, FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    total = sum(report.turns.values())
    print(f"{args.policy} on {args.scenario} ({args.mode}), {args.episodes} episodes from seed {args.seed}: "
          f"{report.evacuated_pct:.2f} % evacuated, {total} robot turns")
    print("| shepherd task | share of turns | same action | policy STAY | shepherd STAY |")
    print("|---|---|---|---|---|")
    for task, n in sorted(report.turns.items(), key=lambda item: -item[1]):
        print(f"| {task} | {100 * n / total:.1f} % | {100 * report.agree[task] / n:.1f} % | "
              f"{100 * report.policy_stays[task] / n:.1f} % | {100 * report.shepherd_stays[task] / n:.1f} % |")
    print(f"all turns: same action {100 * sum(report.agree.values()) / total:.1f} %")


if __name__ == "__main__":
    main()
