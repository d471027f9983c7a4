"""Why an episode ran out of time with people inside: the state of the humans left behind.

An evaluation with ``evac2d evaluate --why`` watches the last
:data:`WINDOW` rounds of every episode (the world as the shepherd reads it,
:class:`~evac2d.guides.world.Scene`) and gives each truncated episode one
cause, the first of :data:`CAUSES` that holds for some human still inside at
the end:

1. ``sees an exit``: it walks out by itself unless bodies block the door.
2. ``follows a robot near an exit``: it follows a robot while within
   :data:`NEAR_EXIT` cells of walking from an exit; the robot holds it at
   the door instead of letting it go.
3. ``follows a robot``: it is being led, farther out, when time runs out.
4. ``unattended, robots moving``: it follows nobody while some robot moves.
5. ``unattended, robots idle``: it follows nobody and no robot moved (each
   visited fewer than :data:`IDLE_CELLS` cells in the window).
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from evac2d.config import ScenarioConfig
from evac2d.eval.evaluate import make_eval_env, run_episode
from evac2d.eval.metrics import EpisodeMetrics
from evac2d.eval.policies import Policy
from evac2d.guides.world import GuideMap, Scene, read_scene
from evac2d.maps import GridMap

CAUSES = ("sees an exit", "follows a robot near an exit", "follows a robot", "unattended, robots moving",
          "unattended, robots idle")
WINDOW = 50
"""Rounds at the end of an episode that a cause is read from."""
NEAR_EXIT = 4.0
"""Walking distance to an exit (cells) within which a follower counts as held at the door."""
IDLE_CELLS = 4
"""A robot that visited fewer distinct cells over the window stood still."""


def stranding_cause(trail: Sequence[Scene], world: GuideMap, connectivity: str) -> str | None:
    """The cause (one of :data:`CAUSES`) of the humans inside at the last scene of ``trail``; None if nobody is.

    Args:
        trail: The scenes of the last rounds, oldest first.
        world: The map's tables.
        connectivity: ``"grid"`` or ``"physics"`` (physics forbids diagonal steps past wall corners).
    """
    last = trail[-1]
    left = [h for h, inside in enumerate(last.human_inside) if inside]
    if not left:
        return None
    if any(last.sees_exit[h] for h in left):
        return CAUSES[0]
    followers = [h for h in left if last.follows[h] >= 0]
    if followers:
        out = world.field(connectivity, world.exit_cells, lanes=False)
        return CAUSES[1] if any(out[last.human_cell[h]] <= NEAR_EXIT for h in followers) else CAUSES[2]
    robots = [i for i, inside in enumerate(last.robot_inside) if inside]
    moving = any(len({s.robot_cell[i] for s in trail if s.robot_inside[i]}) >= IDLE_CELLS for i in robots)
    return CAUSES[3] if moving else CAUSES[4]


@dataclass
class StrandingRecorder:
    """``on_step`` hook of :func:`~evac2d.eval.evaluate.run_episode` that keeps the last :data:`WINDOW` scenes.

    Attributes:
        world_of: The map's :class:`~evac2d.guides.world.GuideMap` from a ``GridMap`` (cached by the caller).
        trail: The scenes so far; set it to None before an episode.
        world: The tables of the map of the last scene.
    """

    world_of: Callable[[GridMap], GuideMap]
    trail: deque[Scene] | None = None
    world: GuideMap | None = None
    _map: GridMap | None = None

    def __call__(self, env: Any) -> None:
        engine = env.engine
        if self.trail is None:
            self.trail = deque(maxlen=WINDOW)
        if engine.grid_map is not self._map:  # a new map or new doors: its tables (cached by world_of)
            self._map, self.world = engine.grid_map, self.world_of(engine.grid_map)
        self.trail.append(read_scene(engine, self.world))


def evaluate_strandings(policy: Policy, config: ScenarioConfig, mode: str, episodes: int,
                        seed: int, progress: bool = False) -> tuple[list[EpisodeMetrics], list[str | None]]:
    """Evaluate like :func:`~evac2d.eval.evaluate.evaluate` and give each truncated episode its cause.

    Args:
        policy: The robots' policy.
        config: The scenario.
        mode: ``"grid"`` or ``"physics"``.
        episodes: Number of episodes (seeds ``seed`` .. ``seed + episodes - 1``).
        seed: Seed of the first episode.
        progress: Show a progress bar on stderr.

    Returns:
        The metrics of each episode (as :func:`~evac2d.eval.evaluate.evaluate` gives them) and, per
        episode, its cause, None where the episode was not truncated.
    """
    from evac2d.guides.scripted import ShepherdGuide

    env = make_eval_env(config, mode)
    recorder = StrandingRecorder(ShepherdGuide().guide_map)
    connectivity = "grid" if mode == "grid" else "physics"
    results, causes = [], []
    iterator: Any = range(episodes)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"evaluating {policy.name} ({mode})", unit="ep", leave=False)
    for k in iterator:
        recorder.trail = None
        metrics = run_episode(env, policy, seed + k, on_step=recorder)
        results.append(metrics)
        truncated = bool(metrics.truncated) and recorder.trail is not None and recorder.world is not None
        causes.append(stranding_cause(recorder.trail, recorder.world, connectivity) if truncated else None)
    env.close()
    return results, causes


def cause_counts(causes: Sequence[str | None]) -> dict[str, int]:
    """Truncated episodes per cause, most frequent first."""
    return dict(Counter(cause for cause in causes if cause is not None).most_common())


def format_strandings(causes: Sequence[str | None], seed: int, examples: int = 5) -> str:
    """Lines: the truncated episodes per cause, most frequent first, with the seeds of the first few."""
    counts = cause_counts(causes)
    total = sum(counts.values())
    lines = [f"why people were left inside: {total} of {len(causes)} episodes truncated"]
    for cause, n in counts.items():
        seeds = [seed + k for k, c in enumerate(causes) if c == cause][:examples]
        lines.append(f"  {n:5d}  {cause} (seeds {', '.join(map(str, seeds))}{', ...' if n > examples else ''})")
    return "\n".join(lines)
