"""The paper-faithful grid engine (rule set ``paper``).

Implements every rule of ``docs/paper-semantics.md``: robots act one after
another (each seeing the grid as left by the robots before it), then every
human still inside updates once, in index order (:mod:`evac2d.humans.grid_rule`).
All randomness comes from the generator passed to :meth:`GridEngine.reset`.

The engine reports what happened in each robot turn as
:class:`~evac2d.engines.base.StepEvents`; rewards are computed above it
(:class:`evac2d.rewards.RewardModel`). Turns, rounds, time and truncation are
kept by an :class:`~evac2d.engines.base.EpisodeClock`.

Objectives (``config.objective``): under ``paper`` the episode ends when every
robot is out (or at ``max_cycles`` turns). Under ``evacuate`` it ends when
every human is out; a robot that reaches an exit is done, and once the last
robot is out the humans go on by themselves (the remaining rounds are played
within the last robot's turn) until all are out or the clock runs out.

The hot path works on a flat ``bytearray`` of cell codes (index
``row * cols + col``) and per-map tables (:mod:`evac2d.engines.grid_tables`),
because this engine is stepped millions of times in training.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from evac2d.actions import ACTION_DIRECTIONS, ACTION_OFFSETS, STAY, check_action
from evac2d.buildings import BuildingPlan
from evac2d.config import ScenarioConfig
from evac2d.engines.base import (
    EMPTY,
    EXIT,
    EXITED,
    HIT_ROBOT,
    HIT_WALL,
    HUMAN,
    MOVED,
    ROBOT,
    STAYED,
    ClockViews,
    EpisodeClock,
    Snapshot,
    StepEvents,
    draw_spawn_cells,
)
from evac2d.engines.grid_tables import MapTables
from evac2d.geometry import flat_cell_centres_m
from evac2d.humans.grid_rule import GridHumans, update_humans, views_of
from evac2d.maps import GridMap

SQRT2 = math.sqrt(2.0)


class GridEngine(ClockViews):
    """The paper's grid world: robots and humans on cells.

    Args:
        config: The scenario.
        grid_map: The map; when omitted, ``config.map`` is loaded (or, for
            ``"generated"``, every episode draws a building: :mod:`evac2d.buildings`).

    Attributes:
        clock: Turns (counted toward ``max_cycles``, also turns of robots already
            done), rounds (one human update each) and simulated time.
        robot_steps: Turns taken by robots not yet done (the paper's ``steps``).
        current_robot: Index of the robot whose turn it is, -1 once the episode is over.
        count_exited: Humans that exited in the last human update.
        last_events: What happened in the last robot turn.
        robots_left_early: Robots that left while humans following them were still inside.
    """

    mode = "grid"

    def __init__(self, config: ScenarioConfig, grid_map: GridMap | None = None) -> None:
        self.config = config
        self.buildings = BuildingPlan(config, grid_map)
        self.buildings.check_capacity(config.n_robots, config.n_humans)
        self.base_map = self.buildings.base_map
        self._evacuate = config.objective == "evacuate"
        self.grid_map = self.base_map
        self.clock = EpisodeClock(config.n_robots, config.max_cycles,
                                  self.base_map.cell_size_m / config.physics.human_speed_mps, config.time_limit_s)
        self.current_robot = -1
        self.last_events = StepEvents()

    # ----------------------------------------------------------------- reset
    def reset(self, rng: np.random.Generator, robot_cells: Sequence[tuple[int, int]] | None = None,
              human_cells: Sequence[tuple[int, int]] | None = None) -> None:
        """Start an episode: doors (random-exit scenarios), then robots, then humans.

        Args:
            rng: The episode's generator; every random draw comes from it.
            robot_cells: Place the robots on these cells instead of drawing them
                (hand-built situations, tests); as many as ``n_robots``.
            human_cells: Likewise for the humans.
        """
        cfg = self.config
        self.rng = rng
        self.grid_map = self.buildings.draw(rng)
        t = MapTables.cached(self.grid_map, self.config.vision)
        self._robot_views = views_of(t, self.config.vision)
        self.t = t
        self.codes = bytearray(t.base_codes)
        self._code_view = np.frombuffer(self.codes, dtype=np.uint8).reshape(self.grid_map.shape)
        if robot_cells is None or human_cells is None:
            drawn_robots, drawn_humans = draw_spawn_cells(self.grid_map, cfg.n_robots, cfg.n_humans, rng)
        robot_pos = (drawn_robots.tolist() if robot_cells is None
                     else self._placed(robot_cells, cfg.n_robots, "robot_cells"))
        human_pos = (drawn_humans.tolist() if human_cells is None
                     else self._placed(human_cells, cfg.n_humans, "human_cells"))
        if len(set(robot_pos) | set(human_pos)) != len(robot_pos) + len(human_pos):
            raise ValueError("robot_cells and human_cells must be distinct cells")
        self.robot_pos: list[int] = [int(p) for p in robot_pos]
        self.humans = GridHumans.placed([int(p) for p in human_pos])
        for p in self.robot_pos:
            self.codes[p] = ROBOT
        for p in self.humans.pos:
            self.codes[p] = HUMAN
        self.robot_inside = [True] * cfg.n_robots
        self.robot_move = [STAY] * cfg.n_robots
        self.robot_exit_round = [-1] * cfg.n_robots
        self.d_prev = [t.reset_goal_distance[p] for p in self.robot_pos]
        self.robots_left = cfg.n_robots
        self.humans_left = cfg.n_humans
        self.count_exited = 0
        self.robot_steps = 0
        self.robots_left_early = 0
        self.clock.reset()
        self.current_robot = 0
        self.last_events = StepEvents(humans_inside=self.humans_left)
        self._offsets = [dr * t.cols + dc for dr, dc in ACTION_OFFSETS]

    def _placed(self, cells: Sequence[tuple[int, int]], expected: int, name: str) -> list[int]:
        if len(cells) != expected:
            raise ValueError(f"{name} needs {expected} cells, got {len(cells)}")
        floor = self.grid_map.floor
        for cell in cells:
            if not floor[cell]:
                raise ValueError(f"{name}: {cell} is not a floor cell")
        return [r * self.grid_map.shape[1] + c for r, c in cells]

    # ------------------------------------------------------------- episode
    @property
    def episode_over(self) -> bool:
        """True once the objective is reached or the clock ran out."""
        return self.current_robot < 0

    @property
    def objective_reached(self) -> bool:
        """``paper``: every robot is out; ``evacuate``: every human is out."""
        return self.humans_left == 0 if self._evacuate else self.robots_left == 0

    @property
    def all_robots_exited(self) -> bool:
        """True when every robot has left the building."""
        return self.robots_left == 0

    @property
    def truncated(self) -> bool:
        """True when the episode ended by the clock before its objective was reached."""
        return self.current_robot < 0 and not self.objective_reached

    def check_action(self, robot: int, action: object) -> int:
        """Validate an action for ``robot``; return it as an int (see :func:`evac2d.actions.check_action`)."""
        return check_action(robot, action)

    # ------------------------------------------------------------------ step
    def robot_turn(self, action: int) -> StepEvents:
        """Play the current robot's turn (AEC order) and advance the turn order.

        Args:
            action: One of the 9 actions, already validated (see :meth:`check_action`).

        Returns:
            What happened (also kept as :attr:`last_events`).

        Raises:
            RuntimeError: The episode is over (or :meth:`reset` was not called).
        """
        i = self.current_robot
        if i < 0:
            raise RuntimeError("the episode is over: call reset(rng) before robot_turn")
        seen = self.count_exited
        before = self.d_prev[i]
        outcome = self._move_robot(i, action)
        left_behind = 0
        if outcome == EXITED:
            left_behind = sum(1 for h, r in enumerate(self.humans.robot) if r == i and self.humans.inside[h])
            self.robots_left_early += left_behind > 0
        self.clock.count_turn()
        self.robot_steps += 1
        inside_before = self.humans_left
        round_closed = self._advance(i)
        # positional (the hot path): acting, outcome, goal before / after, humans exited seen / in the step,
        # humans inside before / after, followers left behind, contacts, episode over, round closed
        events = StepEvents([i], [outcome], [before], [self.d_prev[i]], seen, inside_before - self.humans_left,
                            inside_before, self.humans_left, [left_behind], [], self.current_robot < 0, round_closed)
        self.last_events = events
        return events

    def step_round(self, actions: Sequence[int | None]) -> list[StepEvents]:
        """One round: every robot still inside acts in index order, then the humans.

        Args:
            actions: One action per robot (ignored for robots already exited);
                validated before anything changes.

        Returns:
            The events of each turn played (a round cut by ``max_cycles`` plays fewer).
        """
        n = self.config.n_robots
        if len(actions) != n:
            raise ValueError(f"step_round needs {n} actions (one per robot), got {len(actions)}")
        if self.current_robot < 0:
            raise RuntimeError("the episode is over: call reset(rng) before step_round")
        checked = [self.check_action(i, a) if self.robot_inside[i] else None for i, a in enumerate(actions)]
        played = []
        start_round = self.clock.round
        while self.current_robot >= 0 and self.clock.round == start_round:
            played.append(self.robot_turn(checked[self.current_robot]))  # type: ignore[arg-type]
        return played

    def _advance(self, i: int) -> bool:
        """Move the turn to the next robot inside (counting turns of robots done); True if a round closed."""
        n = self.config.n_robots
        clock = self.clock
        closed = False
        while True:
            if self.robots_left == 0:
                if self._evacuate and self.humans_left:
                    closed = self._humans_alone(i) or closed
                self.current_robot = -1
                return closed
            if i == n - 1:
                self._close_round()
                closed = True
                if (self._evacuate and self.humans_left == 0) or clock.out_of_time:
                    self.current_robot = -1
                    return closed
            if clock.out_of_turns:
                self.current_robot = -1
                return closed
            i = (i + 1) % n
            if self.robot_inside[i]:
                self.current_robot = i
                return closed
            clock.count_turn()

    def _humans_alone(self, i: int) -> bool:
        """``evacuate``: the last robot is out; the humans play the rest of the episode alone."""
        n = self.config.n_robots
        closed = False
        clock = self.clock
        while self.humans_left and not clock.out_of_time:
            if i == n - 1:
                self._close_round()
                closed = True
                if not self.humans_left or clock.out_of_time:
                    break
            if clock.out_of_turns:
                break
            i = (i + 1) % n
            clock.count_turn()
        return closed

    def _close_round(self) -> None:
        robots = [j for j, alive in enumerate(self.robot_inside) if alive]
        cfg = self.config
        exited = update_humans(self.humans, self.codes, self.t, self.robot_pos, robots, self._offsets,
                               cfg.vision, cfg.robot_handicap, cfg.random_move_prob, self.rng, self.clock.round,
                               self._robot_views)
        self.humans_left -= exited
        self.count_exited = exited
        self.clock.close_round()

    def _move_robot(self, i: int, action: int) -> int:
        codes = self.codes
        p = self.robot_pos[i]
        q = p + self._offsets[action]
        code = codes[q]
        self.robot_move[i] = action
        if code == EXIT:
            codes[p] = EMPTY
            self.robot_inside[i] = False
            self.robot_exit_round[i] = self.clock.round
            self.robots_left -= 1
            return EXITED
        if code == ROBOT:  # also STAY: the target is the robot's own cell
            self.robot_move[i] = STAY
            return STAYED if self._evacuate and q == p else HIT_ROBOT
        if code != EMPTY:  # WALL or HUMAN
            self.robot_move[i] = STAY
            return HIT_WALL
        codes[p] = EMPTY
        codes[q] = ROBOT
        self.robot_pos[i] = q
        self.d_prev[i] = self.t.nearest_exit_distance[q]
        return MOVED

    # -------------------------------------------------------------- queries
    def shaping_inputs(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot ``i``'s cell and the cells of the humans inside, ``(row, col)`` floats (shaping terms)."""
        t = self.t
        q = self.robot_pos[i]
        inside = [p for p, alive in zip(self.humans.pos, self.humans.inside) if alive]
        human_rc = np.array([(t.row_of[p], t.col_of[p]) for p in inside], dtype=float).reshape(-1, 2)
        return np.array([t.row_of[q], t.col_of[q]], dtype=float), human_rc

    def code_grid(self) -> np.ndarray:
        """The paper's observation: ``(rows, cols)`` uint8 cell codes (a copy)."""
        return self._code_view.copy()

    def human_sees_exit(self, h: int) -> bool:
        """True if human ``h`` (inside) has an exit cell within vision in clear sight."""
        return self.t.best_exit[self.humans.pos[h]] >= 0

    @property
    def human_inside(self) -> list[bool]:
        """Per human, True while inside (the engine's own list: do not change it)."""
        return self.humans.inside

    @property
    def human_follows(self) -> np.ndarray:
        """``(n_humans,)`` int: the robot each human followed at its last update, -1 for an exit or nothing."""
        return np.array(self.humans.robot, dtype=np.int64)

    @property
    def human_exit_round(self) -> list[int]:
        """Per human, the round in which it exited, -1 if not."""
        return self.humans.exit_round

    @property
    def robot_xy(self) -> np.ndarray:
        """``(n_robots, 2)`` cell centres in metres (last cell if exited)."""
        return flat_cell_centres_m(np.array(self.robot_pos), self.t.cols, self.grid_map.cell_size_m)

    @property
    def human_xy(self) -> np.ndarray:
        """``(n_humans, 2)`` cell centres in metres (last cell if exited)."""
        return flat_cell_centres_m(np.array(self.humans.pos), self.t.cols, self.grid_map.cell_size_m)

    def robot_cell(self, i: int) -> tuple[int, int]:
        """``(row, col)`` of robot ``i`` (its last cell if it exited)."""
        p = self.robot_pos[i]
        return self.t.row_of[p], self.t.col_of[p]

    @property
    def robot_heading(self) -> np.ndarray:
        """``(n_robots, 2)`` unit direction ``(x, y)`` of each robot's last move, zero if it stood still."""
        return ACTION_DIRECTIONS[self.robot_move]

    def snapshot(self) -> Snapshot:
        """A read-only view of the state (positions in metres, see engines/base.py)."""
        t = self.t
        cell = self.grid_map.cell_size_m

        humans = self.humans
        target_xy = np.full((len(humans.pos), 2), np.nan)
        aimed = [h for h, q in enumerate(humans.target) if q >= 0 and humans.inside[h]]
        if aimed:
            target_xy[aimed] = flat_cell_centres_m(np.array([humans.target[h] for h in aimed]), t.cols, cell)
        return Snapshot(
            mode="grid", grid_map=self.grid_map, round=self.clock.round, turn=self.clock.turn,
            time_s=self.clock.time_s,
            robot_xy=self.robot_xy, robot_inside=np.array(self.robot_inside, dtype=bool),
            robot_heading=self.robot_heading,
            human_xy=self.human_xy, human_inside=np.array(humans.inside, dtype=bool),
            human_heading=ACTION_DIRECTIONS[humans.move].reshape(-1, 2), human_target_xy=target_xy,
            human_exit_round=np.array(humans.exit_round, dtype=np.int64),
            robot_radius_m=cell / 2, human_radius_m=cell / 2, vision_m=self.config.vision * cell,
        )
