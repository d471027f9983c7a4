"""The engine contract shared by both engines: the protocol, Snapshot, StepEvents, EpisodeClock.

An engine reports what happened in a step as :class:`StepEvents` (who acted,
how each robot's move turned out, goal distances, contacts, humans who left);
:class:`evac2d.rewards.RewardModel` turns those events into reward terms and
values, the same way for both engines. One :class:`EpisodeClock` owns turns,
rounds, simulated time and truncation for both.

Coordinates: the world frame is in metres with ``x`` to the right along
columns and ``y`` downward along rows, origin at the map's top-left corner.
The centre of cell ``(row, col)`` is at ``((col + 0.5) * cell, (row + 0.5) * cell)``.
Grid and physics snapshots use the same frame, so observations, metrics and
frames are computed the same way for both modes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from evac2d.actions import ACTION_NAMES, ACTION_OFFSETS, N_ACTIONS, STAY, check_action
from evac2d.config import ScenarioConfig
from evac2d.geometry import cell_centres_m
from evac2d.maps import EMPTY, EXIT, HUMAN, ROBOT, WALL, GridMap, MapError, static_codes

__all__ = ["ACTION_NAMES", "ACTION_OFFSETS", "EMPTY", "EXIT", "HUMAN", "N_ACTIONS", "ROBOT", "STAY", "WALL",
           "EXITED", "HIT_ROBOT", "HIT_WALL", "MOVED", "STAYED", "ClockViews", "Engine", "EpisodeClock", "Snapshot",
           "StepEvents", "cell_centres_m", "check_action", "draw_spawn_cells", "static_codes"]

# How a robot's action turned out in a step (StepEvents.outcome).
MOVED = 0
"""The robot moved, or (physics) stood still without contact: the move terms apply."""
EXITED = 1
"""The robot reached an exit and left the building."""
HIT_ROBOT = 2
"""Grid: the action pointed at a robot (STAY included). Physics: in contact with a robot or a human."""
HIT_WALL = 3
"""Grid: the action pointed at a wall or a human. Physics: in contact with a wall."""
STAYED = 4
"""The robot chose STAY. Grid, ``paper`` objective: a collision with itself (the paper's rule)."""
OUTCOME_NAMES = ("moved", "exited", "hit_robot", "hit_wall", "stayed")


class EpisodeClock:
    """Turns, rounds, simulated time and truncation, the same for both engines.

    ``max_cycles`` counts robot turns, as in the paper: every robot's turn,
    also of robots already done. A round is one turn of every robot followed
    by one human update (grid), or one decision step of all robots at once
    (physics, ``n_robots`` turns). The grid stops after exactly ``max_cycles``
    turns, mid-round if needed (the humans of a cut round do not move); the
    physics mode plays a decision step only when all its turns fit, so both
    modes play the same number of complete rounds (``max_cycles // n_robots``)
    and the physics mode never overshoots. ``time_limit_s`` (0: none) also
    truncates, in either mode, once the simulated time reaches it.

    Args:
        n_robots: Robots (turns per round).
        max_cycles: Truncation in robot turns.
        round_time_s: Simulated seconds per round.
        time_limit_s: Truncation in simulated seconds (0: none).

    Attributes:
        episode: Resets so far (1 after the first): tells an observer that keeps state over an episode
            that a new one began, also after a reset that played no turn.
    """

    def __init__(self, n_robots: int, max_cycles: int, round_time_s: float, time_limit_s: float = 0.0) -> None:
        self.n_robots = n_robots
        self.max_cycles = max_cycles
        self.round_time_s = round_time_s
        self.time_limit_s = time_limit_s
        self.episode = 0
        self.reset()

    def reset(self) -> None:
        """Back to turn 0, round 0, time 0; count the episode."""
        self.episode += 1
        self.turn = 0
        self.round = 0
        self.time_s = 0.0

    def count_turn(self) -> None:
        """One robot turn (grid), also the turn of a robot already done."""
        self.turn += 1

    def close_round(self, turns: int = 0, time_s: float | None = None) -> None:
        """A round ended: add ``turns`` robot turns (physics: ``n_robots``) and its time."""
        self.turn += turns
        self.round += 1
        self.time_s = self.round * self.round_time_s if time_s is None else time_s

    @property
    def out_of_turns(self) -> bool:
        """True once ``max_cycles`` robot turns are counted (grid: no further turn)."""
        return self.turn >= self.max_cycles

    @property
    def round_fits(self) -> bool:
        """True when a whole round (``n_robots`` turns) fits before ``max_cycles`` (physics)."""
        return self.turn + max(self.n_robots, 1) <= self.max_cycles

    @property
    def out_of_time(self) -> bool:
        """True once the simulated time reaches ``time_limit_s`` (never without a limit)."""
        return self.time_limit_s > 0 and self.time_s >= self.time_limit_s - 1e-9

    @property
    def fraction_used(self) -> float:
        """Share of the episode's budget used, in [0, 1] (turns or time, whichever is further)."""
        used = self.turn / self.max_cycles
        if self.time_limit_s > 0:
            used = max(used, self.time_s / self.time_limit_s)
        return min(1.0, used)


class ClockViews:
    """``turn``, ``round`` and ``time_s`` of an engine, read from its :class:`EpisodeClock` (``self.clock``)."""

    clock: EpisodeClock

    @property
    def turn(self) -> int:
        """Robot turns counted toward ``max_cycles``."""
        return self.clock.turn

    @property
    def round(self) -> int:
        """Rounds (grid: one human update each; physics: decision steps) completed."""
        return self.clock.round

    @property
    def time_s(self) -> float:
        """Simulated time in seconds."""
        return self.clock.time_s


@dataclass(slots=True)
class StepEvents:
    """What happened in one engine step, for the reward model, infos and metrics.

    A grid step is one robot turn (with the human update when it closes the
    round); a physics step is one decision step of all robots.

    Attributes:
        acting: Indices of the robots that acted.
        outcome: Per acting robot, one of MOVED, EXITED, HIT_ROBOT, HIT_WALL.
        goal_before: Per acting robot, distance in cells to the nearest exit
            measured after its previous move (the ``goal`` term's ``d_prev``).
        goal_after: Per acting robot, the same distance after this step.
        humans_exited_seen: Humans who exited in the human update before this
            step (the paper's ``count_exited`` that robots see in their reward).
        humans_exited: Humans who exited during this step.
        humans_inside_before: Humans inside at the start of the step.
        humans_inside: Humans inside after the step.
        followers_left_behind: Per acting robot that EXITED, humans inside who
            were following it when it left.
        contacts: Physics: per acting robot, the bodies (robot indices, then
            ``n_robots + h`` for human ``h``) and ``-1`` for walls it touched.
        episode_over: True when the episode ended with this step.
        round_closed: True when this step closed a round (humans moved).
    """

    acting: list[int] = field(default_factory=list)
    outcome: list[int] = field(default_factory=list)
    goal_before: list[float] = field(default_factory=list)
    goal_after: list[float] = field(default_factory=list)
    humans_exited_seen: int = 0
    humans_exited: int = 0
    humans_inside_before: int = 0
    humans_inside: int = 0
    followers_left_behind: list[int] = field(default_factory=list)
    contacts: list[list[int]] = field(default_factory=list)
    episode_over: bool = False
    round_closed: bool = False

@dataclass(frozen=True)
class Snapshot:
    """A read-only view of an engine's state after a step.

    Arrays are copies; changing them does not change the engine.

    Attributes:
        mode: ``"grid"`` or ``"physics"``.
        grid_map: The episode's map (with the episode's doors).
        round: Decision steps (rounds) completed.
        turn: Robot turns counted toward ``max_cycles``.
        time_s: Simulated time in seconds (grid: rounds times the time a human
            at free speed needs for one cell).
        robot_xy: ``(n_robots, 2)`` positions in metres (last position if exited).
        robot_inside: ``(n_robots,)`` True while the robot is in the building.
        robot_heading: ``(n_robots, 2)`` unit direction of the last move, zero if it stood still.
        human_xy: ``(n_humans, 2)`` positions in metres.
        human_inside: ``(n_humans,)`` True while the human is in the building.
        human_heading: ``(n_humans, 2)`` unit direction of the last move, zero if still.
        human_target_xy: ``(n_humans, 2)`` position of the target each human
            follows (exit cell or robot), NaN without a target.
        human_exit_round: ``(n_humans,)`` round in which each human exited, -1 if not.
        robot_radius_m: Body radius of robots (grid: half a cell).
        human_radius_m: Body radius of humans (grid: half a cell).
        vision_m: Human vision radius in metres.
    """

    mode: str
    grid_map: GridMap
    round: int
    turn: int
    time_s: float
    robot_xy: np.ndarray
    robot_inside: np.ndarray
    robot_heading: np.ndarray
    human_xy: np.ndarray
    human_inside: np.ndarray
    human_heading: np.ndarray
    human_target_xy: np.ndarray
    human_exit_round: np.ndarray
    robot_radius_m: float
    human_radius_m: float
    vision_m: float

    @property
    def humans_exited(self) -> int:
        """Number of humans that have left the building."""
        return int((~self.human_inside).sum())

    @property
    def robots_inside(self) -> int:
        """Number of robots still in the building."""
        return int(self.robot_inside.sum())


class Engine(Protocol):
    """What both engines offer to envs, observations, metrics and rendering."""

    mode: str
    config: ScenarioConfig
    grid_map: GridMap
    clock: EpisodeClock
    robot_steps: int
    last_events: StepEvents

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode; every random draw comes from ``rng``."""

    def step_round(self, actions: list[int | None]) -> list[StepEvents]:
        """One round: every robot inside acts, then the humans (grid: one entry per turn), or all at once (physics)."""

    @property
    def episode_over(self) -> bool:
        """True once the episode has ended (objective reached or truncated)."""

    @property
    def truncated(self) -> bool:
        """True when the episode ended by the clock rather than by its objective."""

    def snapshot(self) -> Snapshot:
        """A read-only view of the current state."""

    def code_grid(self) -> np.ndarray:
        """The paper's ``(rows, cols)`` uint8 grid of cell codes (a copy)."""

    @property
    def human_follows(self) -> np.ndarray:
        """``(n_humans,)`` int: the robot each human chose to follow at the last human update, -1 for none."""


def draw_spawn_cells(grid_map: GridMap, n_robots: int, n_humans: int,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Flat cell indices (``row * cols + col``) of robots, then humans, drawn as the paper does.

    Robots first, uniformly on their spawn region's floor, then humans on the
    free cells of theirs; no two bodies share a cell.

    Raises:
        MapError: Too few free cells for the humans once the robots stand.
    """
    free_robot = np.flatnonzero((grid_map.robot_spawn & grid_map.floor).ravel())
    robot_cells = rng.choice(free_robot, size=n_robots, replace=False)
    free_human = np.flatnonzero((grid_map.human_spawn & grid_map.floor).ravel())
    free_human = np.setdiff1d(free_human, robot_cells, assume_unique=True)
    if len(free_human) < n_humans:
        raise MapError(grid_map.source, None, None,
                       f"{len(free_human)} human spawn cells left by the robots for {n_humans} humans")
    return robot_cells, rng.choice(free_human, size=n_humans, replace=False)
