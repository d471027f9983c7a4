"""The physics engine: robots and humans as pymunk bodies in continuous space.

Same map, configuration and small interface as the grid engine
(:mod:`evac2d.engines.grid`): :meth:`PhysicsEngine.reset` with a
``numpy.random.Generator``, :meth:`PhysicsEngine.step_round` (one decision step
for all robots at once), :meth:`PhysicsEngine.snapshot` and
:meth:`PhysicsEngine.code_grid`. It imports no PettingZoo.

World (:mod:`evac2d.engines.physics.world`, turned into a pymunk space by
:mod:`evac2d.engines.physics.bodies`): walls are thick static segments flush
with the wall cells, the outside of the map is closed. Units are SI; the map's ``cell_size_m`` scales
everything; positions are in the frame of :mod:`evac2d.engines.base`.

One decision step lasts ``decision_dt_s`` (0: the time a human at free speed
needs for one cell, one grid round) and is integrated in ``n_substeps`` equal
physics substeps of at most ``substep_dt_s``. Robots: the controller
(:mod:`evac2d.engines.physics.controller`) turns each action into a velocity command, and a
relaxation force ``m (v_cmd - v) / tau`` (capped) is applied every substep.
Humans: the continuous follower rule (:mod:`evac2d.humans.follower`) chooses
targets once per decision step and walks them there by the collision-free
speed model (:mod:`evac2d.humans.csm`); the same force, with its own time
constant ``PhysicsParams.human_relaxation_time_s``, drives them toward their
desired velocity; pymunk resolves collisions. Validated against RiMEA tests
1, 4, 6, 9 and 12 and bottleneck flows (``evac2d validate``). Forces, positions and
velocities pass through pymunk's batch API, no per-body Python loop.

Exits: a body whose centre is in an exit cell after a substep has exited (a
lookup in the map's cell kinds, no pymunk shape); it is removed from the space right after that
``space.step`` (never inside a callback), counted once. Safety net: a centre
found in a wall cell or off the map is put back where it was before the
substep (counted in :attr:`PhysicsEngine.wall_repairs`; the tests require 0).

Each decision step is reported as :class:`~evac2d.engines.base.StepEvents`
(rewards are computed above the engine, by :class:`evac2d.rewards.RewardModel`):
a robot's outcome is EXITED (its centre entered an exit cell), HIT_ROBOT (it
touched a robot or a human at any substep: read from pymunk's arbiters after
every substep, so a contact that lasts is reported every step), HIT_WALL (it touched a wall and no body),
else STAYED (action STAY) or MOVED. The touched bodies are in
``StepEvents.contacts``. A rejected call (an invalid action, a wrong count)
changes nothing, no counter included.

Objectives and the clock as in the grid engine (:mod:`evac2d.engines.grid`):
a decision step is played only when all of its ``n_robots`` turns fit within
``max_cycles`` (:class:`~evac2d.engines.base.EpisodeClock`); under
``evacuate`` the humans go on alone, within the last step, once every robot
is out.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np
import pymunk
import pymunk.batch as batch

from evac2d.actions import STAY
from evac2d.buildings import BuildingPlan
from evac2d.config import ConfigError, ScenarioConfig, check_physics_fits
from evac2d.engines.base import (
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
    check_action,
    draw_spawn_cells,
    static_codes,
)
from evac2d.engines.physics.bodies import (
    HUMAN_FILTER,
    HUMAN_TYPE,
    ROBOT_FILTER,
    ROBOT_TYPE,
    build_space,
    has_line_of_sight,
)
from evac2d.engines.physics.controller import check_actions, relaxation_force, velocity_commands
from evac2d.engines.physics.world import WorldGeometry
from evac2d.geometry import cells_of_points, exit_view, flat_cell_centres_m
from evac2d.humans.follower import FollowerModel, HumanDecisions
from evac2d.maps import GridMap

SQRT2 = math.sqrt(2.0)
GEOMETRY_CACHE_SIZE = 32
"""Door layouts / buildings whose static world an engine keeps."""
_READ = batch.BodyFields.BODY_ID | batch.BodyFields.POSITION | batch.BodyFields.VELOCITY
_CONTACTS = batch.ArbiterFields.BODY_A_ID | batch.ArbiterFields.BODY_B_ID | batch.ArbiterFields.CONTACT_COUNT
_FLOOR_CELL, _WALL_CELL, _EXIT_CELL = 0, 1, 2
_MOVED_FRACTION = 0.05
"""A body moved in a step when it covered more than this fraction of a cell (headings)."""


class PhysicsEngine(ClockViews):
    """Robots and humans as circles in a pymunk world.

    Args:
        config: The scenario (``config.physics`` holds the physical parameters).
        grid_map: The map; loaded from ``config.map`` when omitted.
        n_robots: Overrides ``config.n_robots``; 0 is allowed here (pedestrian
            validation scenarios without robots), the configuration requires >= 1.

    Raises:
        ConfigError: A body does not fit the map (:func:`~evac2d.config.check_physics_fits`), or
            ``max_cycles`` is below the number of robots (no decision step fits).

    Attributes:
        config: The scenario.
        grid_map: The episode's map (with the episode's doors).
        geometry: The episode's static world.
        space: The pymunk space (rebuilt at every reset).
        n_robots: Number of robots.
        n_humans: Number of humans.
        decision_dt_s: Simulated time of one decision step.
        n_substeps: Physics substeps per decision step.
        clock: Turns (``n_robots`` per decision step), rounds (decision steps) and simulated time.
        robot_steps: Turns taken by robots not yet done, summed (the paper's ``steps``).
        robot_inside, human_inside: True while the body is in the building.
        robot_exit_round, human_exit_round: Round (0-based) in which the body exited, -1 if not.
        human_exit_time_s: Simulated time at which each human exited, NaN if not.
        count_exited: Humans that exited in the last decision step.
        last_events: What happened in the last decision step.
        robots_left_early: Robots that left while humans following them were still inside.
        wall_repairs: Times a centre was found in a wall cell and put back (should stay 0).
    """

    mode = "physics"

    def __init__(self, config: ScenarioConfig, grid_map: GridMap | None = None,
                 n_robots: int | None = None) -> None:
        if n_robots is not None and (isinstance(n_robots, bool) or not isinstance(n_robots, int)
                                     or not 0 <= n_robots <= 64):
            raise ValueError(f"n_robots must be an integer in [0, 64], got {n_robots!r}")
        self.config = config
        self.params = config.physics
        self.buildings = BuildingPlan(config, grid_map)
        self.base_map = self.buildings.base_map
        self.n_robots = config.n_robots if n_robots is None else n_robots
        self.n_humans = config.n_humans
        self.buildings.check_capacity(self.n_robots, self.n_humans)
        check_physics_fits(self.params, self.base_map)
        p = self.params
        cell = self.base_map.cell_size_m
        self.decision_dt_s = p.decision_dt_s if p.decision_dt_s > 0 else cell / p.human_speed_mps
        self.n_substeps = max(1, math.ceil(self.decision_dt_s / p.substep_dt_s - 1e-9))
        self.substep_dt_s = self.decision_dt_s / self.n_substeps
        self._geometries: OrderedDict[tuple, WorldGeometry] = OrderedDict()
        n_bodies = self.n_robots + self.n_humans
        self._mass = np.concatenate([np.full(self.n_robots, p.robot_mass_kg), np.full(self.n_humans, p.human_mass_kg)])
        self._radius = np.concatenate([np.full(self.n_robots, p.robot_radius_m),
                                       np.full(self.n_humans, p.human_radius_m)])
        self._read = batch.Buffer()
        self._write = batch.Buffer()
        self._arbiters = batch.Buffer()
        self._pos = np.zeros((n_bodies, 2))
        self._vel = np.zeros((n_bodies, 2))
        self._alive = np.zeros(n_bodies, dtype=bool)
        self.grid_map = self.base_map
        self._evacuate = config.objective == "evacuate" or self.n_robots == 0  # no robots: a crowd simulation
        self.clock = EpisodeClock(self.n_robots, config.max_cycles, self.decision_dt_s, config.time_limit_s)
        if not self.clock.round_fits:
            raise ConfigError(f"invalid value for 'max_cycles': {config.max_cycles}, but a decision step of the "
                              f"physics mode moves all {self.n_robots} robots at once and takes {self.n_robots} "
                              f"turns, so none would fit; valid: max_cycles >= n_robots ({self.n_robots}) in the "
                              "physics mode")
        self.last_events = StepEvents()
        self.wall_repairs = 0
        self._reset_done = False
        self._friction = 0.0

    # ----------------------------------------------------------------- reset
    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode: doors (random-exit scenarios), then robots, then humans.

        Draws, in order: the door slot (random exits), the robots' cells, the
        humans' cells (distinct, uniformly random on the spawn regions' floor),
        the humans' desired speeds (when ``human_speed_std_mps > 0``).
        """
        cfg, p = self.config, self.params
        self.rng = rng
        self.grid_map = self.buildings.draw(rng)
        geometry = self._geometry_for(self.grid_map)
        self.geometry = geometry
        grid_map = self.grid_map
        cols = grid_map.shape[1]
        robot_cells, human_cells = draw_spawn_cells(grid_map, self.n_robots, self.n_humans, rng)
        cells = np.concatenate([robot_cells, human_cells]).astype(np.int64)
        cell = grid_map.cell_size_m
        self._pos = flat_cell_centres_m(cells, cols, cell)
        self._vel = np.zeros_like(self._pos)
        if p.human_speed_std_mps > 0:
            speeds = rng.normal(p.human_speed_mps, p.human_speed_std_mps, size=self.n_humans)
            self.human_speed_mps = np.clip(speeds, 0.5 * p.human_speed_mps, 2.0 * p.human_speed_mps)
        else:
            self.human_speed_mps = np.full(self.n_humans, p.human_speed_mps)
        self._build_world()
        self.humans = FollowerModel(geometry, vision_m=cfg.vision * cell, handicap_m=cfg.robot_handicap * cell,
                                    random_move_prob=cfg.random_move_prob, gap_m=SQRT2 * cell,
                                    speed_mps=self.human_speed_mps, time_gap_s=p.human_time_gap_s,
                                    body_radius_m=self._radius, relaxation_time_s=p.human_relaxation_time_s, model=p,
                                    substep_dt_s=self.substep_dt_s)
        n_r = self.n_robots
        self.robot_exit_round = np.full(n_r, -1, dtype=np.int64)
        self.human_exit_round = np.full(self.n_humans, -1, dtype=np.int64)
        self.human_exit_time_s = np.full(self.n_humans, np.nan)
        self._heading = np.zeros_like(self._pos)
        self._human_target = np.full((self.n_humans, 2), np.nan)
        self._d_prev = self._goal_distance(self._pos[:n_r])
        self.count_exited = 0
        self.robot_steps = 0
        self.robots_left_early = 0
        self.clock.reset()
        self._time_s = 0.0
        self.wall_repairs = 0
        self.last_events = StepEvents(humans_inside=self.n_humans)
        self._decisions: HumanDecisions | None = None
        self._v_target = np.zeros_like(self._pos)
        self._tau = np.concatenate([np.full(n_r, p.relaxation_time_s),
                                    np.full(self.n_humans, p.human_relaxation_time_s)])
        self._gain = (self._mass / self._tau)[:, None]
        self._max_force2 = p.max_force_n ** 2
        self._inv_cell = 1.0 / cell
        kind = np.where(grid_map.walls, _WALL_CELL, _FLOOR_CELL)
        kind[grid_map.exits] = _EXIT_CELL
        # a margin of wall round the map: a centre off the map reads as wall (clipped into the margin)
        self._cell_kind = np.pad(kind, 1, constant_values=_WALL_CELL).ravel().astype(np.int8)
        rows, cols = grid_map.shape
        self._kind_max = np.array([cols + 1, rows + 1], dtype=float)
        self._kind_stride = np.array([1, cols + 2], dtype=np.int64)
        self._base_codes = static_codes(grid_map)
        self._code_grid: np.ndarray | None = None  # the current state's code grid, once per step
        self._reset_done = True

    def _geometry_for(self, grid_map: GridMap) -> WorldGeometry:
        """The static world of ``grid_map``, built once per layout (the last :data:`GEOMETRY_CACHE_SIZE` kept)."""
        key = grid_map.layout_key
        geometry = self._geometries.get(key)
        if geometry is None:
            vision_m = self.config.vision * grid_map.cell_size_m
            geometry = self._geometries[key] = WorldGeometry.build(grid_map, self.params.human_radius_m, vision_m)
            while len(self._geometries) > GEOMETRY_CACHE_SIZE:
                self._geometries.popitem(last=False)
        else:
            self._geometries.move_to_end(key)
        return geometry

    def _build_world(self) -> None:
        """A fresh space with the cached static world and one body per robot and human."""
        space, self._wall_shapes = build_space(self.geometry)
        self._bodies: list[pymunk.Body] = []
        self._shapes: list[pymunk.Shape] = []
        for i, (x, y) in enumerate(self._pos):
            is_robot = i < self.n_robots
            body = pymunk.Body(float(self._mass[i]), math.inf)
            body.position = (float(x), float(y))
            shape = pymunk.Circle(body, float(self._radius[i]))
            shape.collision_type = ROBOT_TYPE if is_robot else HUMAN_TYPE
            shape.filter = ROBOT_FILTER if is_robot else HUMAN_FILTER
            shape.friction = self._friction
            shape.elasticity = 0.0
            space.add(body, shape)
            self._bodies.append(body)
            self._shapes.append(shape)
        self._ids = np.array([b.id for b in self._bodies], dtype=np.uintp)
        self._id_order = np.argsort(self._ids)
        self._alive = np.ones(len(self._bodies), dtype=bool)
        self._touched: list[set[int]] = [set() for _ in range(self.n_robots)]
        self._robot_ids = self._ids[: self.n_robots].copy()
        self._index_of_id = {int(body_id): k for k, body_id in enumerate(self._ids.tolist())}
        self._index_of_id[int(space.static_body.id)] = -1  # the walls
        self.space = space
        self._refresh_records()

    def _refresh_records(self) -> None:
        """Map the batch API's records (native body order) to body indices."""
        self._read.clear()
        batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, self._read)
        record_ids = np.frombuffer(self._read.int_buf(), dtype=np.uintp)
        sorted_ids = self._ids[self._id_order]
        where = np.clip(np.searchsorted(sorted_ids, record_ids), 0, max(len(sorted_ids) - 1, 0))
        if len(sorted_ids):
            agent = np.where(sorted_ids[where] == record_ids, self._id_order[where], -1)
        else:
            agent = np.full(len(record_ids), -1)
        self._record_rows = np.flatnonzero(agent >= 0)
        self._record_bodies = agent[self._record_rows].astype(np.int64)
        n = len(self._bodies)
        self._records_in_order = bool(len(self._record_bodies) == n
                                      and (self._record_rows == np.arange(n)).all()
                                      and (self._record_bodies == np.arange(n)).all())
        self._force_records = np.zeros(2 * len(record_ids))
        self._write.set_float_buf(self._force_records)
        self._force = np.zeros((n, 2))
        self._force_view = self._force_records[: 2 * n].reshape(n, 2) if self._records_in_order else self._force
        self._previous = np.zeros((n, 2))

    # ------------------------------------------------------------ properties
    @property
    def robot_inside(self) -> np.ndarray:
        """``(n_robots,)`` True while the robot is in the building (a copy)."""
        return self._alive[: self.n_robots].copy()

    @property
    def human_inside(self) -> np.ndarray:
        """``(n_humans,)`` True while the human is in the building (a copy)."""
        return self._alive[self.n_robots:].copy()

    @property
    def human_follows(self) -> np.ndarray:
        """``(n_humans,)`` int: the robot each human chose at the last decision step, -1 for none (a copy)."""
        decisions = self._decisions
        if decisions is None:
            return np.full(self.n_humans, -1, dtype=np.int64)
        return decisions.robot.astype(np.int64)

    @property
    def all_robots_exited(self) -> bool:
        """True when every robot has left the building (vacuously with no robots)."""
        return not self._alive[: self.n_robots].any()

    @property
    def objective_reached(self) -> bool:
        """``paper``: every robot is out; ``evacuate``: every human is out."""
        alive = self._alive
        return not alive[self.n_robots:].any() if self._evacuate else not alive[: self.n_robots].any()

    @property
    def out_of_clock(self) -> bool:
        """True when no further decision step fits in ``max_cycles`` or the time limit is reached."""
        return not self.clock.round_fits or self.clock.out_of_time

    @property
    def episode_over(self) -> bool:
        """True once the objective is reached or the clock ran out."""
        return self.objective_reached or self.out_of_clock

    @property
    def truncated(self) -> bool:
        """True when the episode ended by the clock before its objective was reached."""
        return self.out_of_clock and not self.objective_reached

    @property
    def robot_xy(self) -> np.ndarray:
        """``(n_robots, 2)`` positions in metres (last position if exited; a copy)."""
        return self._pos[: self.n_robots].copy()

    @property
    def human_xy(self) -> np.ndarray:
        """``(n_humans, 2)`` positions in metres (last position if exited; a copy)."""
        return self._pos[self.n_robots:].copy()

    @property
    def robot_velocity(self) -> np.ndarray:
        """``(n_robots, 2)`` velocities in m/s (zero once exited; a copy)."""
        return self._vel[: self.n_robots].copy()

    @property
    def human_velocity(self) -> np.ndarray:
        """``(n_humans, 2)`` velocities in m/s (zero once exited; a copy; RiMEA 4 measures them)."""
        return self._vel[self.n_robots:].copy()

    def check_action(self, robot: int, action: object) -> int:
        """Validate an action for ``robot``; return it as an int (see :func:`evac2d.engines.base.check_action`)."""
        return check_action(robot, action)

    # ------------------------------------------------------------------ step
    def step_round(self, actions: Sequence[int | None]) -> list[StepEvents]:
        """One decision step for all robots at once, humans included.

        Args:
            actions: One action per robot; ``None`` (or anything) for robots
                already exited. All are validated before anything changes.

        Returns:
            ``[events]`` of the step (a list, as the grid engine returns one entry per turn).

        Raises:
            RuntimeError: Called before :meth:`reset`, or after the episode ended.
            ValueError: Wrong number of actions or an invalid action (names the robot).
        """
        if not self._reset_done:
            raise RuntimeError("call reset(rng) before step_round")
        if self.episode_over:
            raise RuntimeError("the episode is over: call reset(rng) before step_round")
        n_r = self.n_robots
        was_inside = self._alive[:n_r].copy()
        checked = check_actions(actions, was_inside)
        self.robot_steps += int(was_inside.sum())
        seen = self.count_exited
        humans_before = int(self._alive[n_r:].sum())
        v_cmd = velocity_commands(checked, self.params.robot_max_speed_mps)
        v_cmd[~was_inside] = 0.0
        exited_now = self._play_step(v_cmd)
        acting = np.flatnonzero(was_inside).tolist()
        d_now = self._goal_distance(self._pos[:n_r]) if n_r else np.zeros(0)
        decisions = self._decisions
        outcome, contacts, left_behind = [], [], []
        for i in acting:
            touched = sorted(self._touched[i])
            contacts.append(touched)
            left = 0
            if exited_now[i]:
                outcome.append(EXITED)
                if decisions is not None:
                    left = int(((decisions.robot == i) & self._alive[n_r:]).sum())
            elif any(k >= 0 for k in touched):
                outcome.append(HIT_ROBOT)
            elif touched:
                outcome.append(HIT_WALL)
            else:
                outcome.append(STAYED if checked[i] == STAY else MOVED)
            left_behind.append(left)
            self.robots_left_early += left > 0
        goal_before = [float(self._d_prev[i]) for i in acting]
        self._d_prev = d_now
        if self._evacuate and n_r and not self._alive[:n_r].any():
            while self._alive[n_r:].any() and not self.out_of_clock:
                self._play_step(np.zeros((n_r, 2)))
        humans_after = int(self._alive[n_r:].sum())
        events = StepEvents(
            acting=acting, outcome=outcome, goal_before=goal_before, goal_after=[float(d_now[i]) for i in acting],
            humans_exited_seen=seen, humans_exited=humans_before - humans_after,
            humans_inside_before=humans_before, humans_inside=humans_after,
            followers_left_behind=left_behind, contacts=contacts, episode_over=self.episode_over,
            round_closed=True,
        )
        self.last_events = events
        return [events]

    def _play_step(self, v_cmd: np.ndarray) -> np.ndarray:
        """Integrate one decision step with robot commands ``v_cmd``; returns who exited in it."""
        n_r = self.n_robots
        decisions = self._decide_humans()
        self._decisions = decisions
        start_pos = self._pos.copy()
        for touched in self._touched:
            touched.clear()
        exited_before = ~self._alive
        self._v_target[:n_r] = v_cmd
        for _ in range(self.n_substeps):
            self._substep(decisions)
        self._code_grid = None  # the bodies moved
        exited_now = ~self._alive & ~exited_before
        moved = self._pos - start_pos
        dist = np.sqrt((moved * moved).sum(axis=1))
        heading = np.divide(moved, dist[:, None], out=np.zeros_like(moved), where=dist[:, None] > 1e-12)
        heading[dist <= _MOVED_FRACTION * self.grid_map.cell_size_m] = 0.0
        self._heading = heading
        self.count_exited = int(exited_now[n_r:].sum())
        self.clock.close_round(turns=n_r, time_s=self._time_s)
        return exited_now

    def _decide_humans(self) -> HumanDecisions:
        n_h = self.n_humans
        rng = self.rng
        draws = rng.random(2 * n_h)
        space = self.space
        n_r = self.n_robots
        decisions = self.humans.decide(
            self._pos[n_r:], self._alive[n_r:], self._pos[:n_r], self._alive[:n_r],
            lambda a, b: has_line_of_sight(space, a, b), draws,
            self.code_grid() if (draws[:n_h] < self.config.random_move_prob).any() else None)
        self._human_target = decisions.target_xy
        return decisions

    def _substep(self, decisions: HumanDecisions) -> None:
        n_r = self.n_robots
        v_target = self._v_target  # the robots' part is set once per step (_play_step)
        v_target[n_r:] = self.humans.desired_velocity(decisions, self._pos[n_r:], self._pos[:n_r])
        in_order = self._records_in_order
        # in record order, the force goes straight into the batch buffer
        force = self._force_view if in_order else self._force
        np.subtract(v_target, self._vel, out=force)
        force *= self._gain
        if np.einsum("ij,ij->i", force, force).max(initial=0.0) > self._max_force2:
            force[:] = relaxation_force(self._mass, v_target, self._vel, self._tau, self.params.max_force_n)
        if not in_order:
            self._force_records.reshape(-1, 2)[self._record_rows] = force[self._record_bodies]
        batch.set_space_bodies(self.space, batch.BodyFields.FORCE, self._write)
        previous = self._previous
        np.copyto(previous, self._pos)
        self.space.step(self.substep_dt_s)
        self._time_s += self.substep_dt_s
        if self.n_robots:
            self._record_robot_contacts()
        self._read.clear()
        batch.get_space_bodies(self.space, _READ, self._read)
        data = np.frombuffer(self._read.float_buf(), dtype=float).reshape(-1, 4)
        if self._records_in_order:
            n = len(self._pos)
            self._pos[:] = data[:n, :2]
            self._vel[:] = data[:n, 2:]
        else:
            data = data[self._record_rows]
            bodies = self._record_bodies
            self._pos[bodies] = data[:, :2]
            self._vel[bodies] = data[:, 2:]
        self._check_positions(previous)

    def _record_robot_contacts(self) -> None:
        """Add the bodies (or -1 for a wall) each robot touches after this substep to ``_touched``.

        Read through pymunk's batch API (every touching pair at once), not
        collision callbacks, so a contact that lasts counts at every substep.
        """
        buffer = self._arbiters
        buffer.clear()
        batch.get_space_arbiters(self.space, _CONTACTS, buffer)
        pairs = np.frombuffer(buffer.int_buf(), dtype=np.uintp).reshape(-1, 3)
        if not len(pairs):
            return
        if len(pairs) > 64:  # crowds: keep the pairs with a robot in numpy first
            robots = self._robot_ids
            mine = (pairs[:, 0:1] == robots[None, :]).any(axis=1) | (pairs[:, 1:2] == robots[None, :]).any(axis=1)
            pairs = pairs[mine]
        index = self._index_of_id
        touched = self._touched
        for a, b, count in pairs.tolist():
            if not count:
                continue
            i, j = index.get(a, -1), index.get(b, -1)
            if 0 <= i < self.n_robots:
                touched[i].add(j)
            if 0 <= j < self.n_robots:
                touched[j].add(i)

    def _check_positions(self, previous: np.ndarray) -> None:
        """Repair centres in walls or off the map; remove bodies whose centre is in an exit."""
        ij = np.floor(self._pos * self._inv_cell + 1.0)  # (col, row) + 1: the padded table's cell
        np.fmin(np.fmax(ij, 0.0, out=ij), self._kind_max, out=ij)  # fmax: a NaN centre reads as the margin
        kind = self._cell_kind[ij.astype(np.int64) @ self._kind_stride]
        kind *= self._alive
        if not kind.any():  # the usual case: nobody in a wall or an exit
            return
        alive = self._alive
        bad = kind == _WALL_CELL
        if bad.any():
            for i in np.flatnonzero(bad):
                body = self._bodies[i]
                body.position = (float(previous[i, 0]), float(previous[i, 1]))
                body.velocity = (0.0, 0.0)
                self._pos[i] = previous[i]
                self._vel[i] = 0.0
            self.wall_repairs += int(bad.sum())
        leaving = alive & (kind == _EXIT_CELL)
        if leaving.any():
            n_r = self.n_robots
            for i in np.flatnonzero(leaving):
                self.space.remove(self._bodies[i], self._shapes[i])
                self._alive[i] = False
                self._vel[i] = 0.0
                if i < n_r:
                    self.robot_exit_round[i] = self.clock.round
                else:
                    self.human_exit_round[i - n_r] = self.clock.round
                    self.human_exit_time_s[i - n_r] = self._time_s
            self._refresh_records()

    # --------------------------------------------------------------- rewards
    def _goal_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance in cells from each point to the nearest exit cell centre."""
        centres = self.geometry.exit_centres
        d = xy[:, None, :] - centres[None, :, :]
        return np.sqrt((d * d).sum(axis=2)).min(axis=1) / self.grid_map.cell_size_m

    def shaping_inputs(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot ``i``'s position and the positions of the humans inside, in cells ``(row, col)`` (shaping terms)."""
        n_r = self.n_robots
        cell = self.grid_map.cell_size_m
        humans = self._pos[n_r:][self._alive[n_r:]] / cell
        return self._pos[i, ::-1] / cell, humans[:, ::-1]

    # -------------------------------------------------------------- views
    def code_grid(self) -> np.ndarray:
        """The paper's ``(rows, cols)`` uint8 code grid rasterised from the centres (a copy).

        A body's cell is ``floor(position / cell_size)``; a robot wins over a human.
        """
        codes = self._code_grid
        if codes is None:  # rasterised once per state: every robot's ``paper`` view and the random moves share it
            codes = self._base_codes.copy()
            n_r = self.n_robots
            cell = self.grid_map.cell_size_m
            for part, code in ((slice(n_r, None), HUMAN), (slice(0, n_r), ROBOT)):
                xy = self._pos[part][self._alive[part]]
                if len(xy):
                    codes[cells_of_points(xy, cell, codes.shape)] = code
            self._code_grid = codes
        return codes.copy()

    def _cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        """``(row, col)`` of the cell holding point ``xy`` (clipped to the map)."""
        r, c = cells_of_points(xy, self.grid_map.cell_size_m, self.grid_map.shape)
        return int(r[0]), int(c[0])

    def robot_cell(self, i: int) -> tuple[int, int]:
        """``(row, col)`` of the cell holding robot ``i``'s centre (its last cell if it exited)."""
        return self._cell_of(self._pos[i])

    def human_sees_exit(self, h: int) -> bool:
        """True if human ``h``'s cell sees an exit cell within vision (the paper's rule, for metrics)."""
        view = exit_view(self.grid_map, self.config.vision)
        return bool(view.best_exit[self._cell_of(self._pos[self.n_robots + h])] >= 0)

    def snapshot(self) -> Snapshot:
        """A read-only view of the current state (copies)."""
        n_r = self.n_robots
        p = self.params
        return Snapshot(
            mode="physics", grid_map=self.grid_map, round=self.round, turn=self.turn, time_s=self.time_s,
            robot_xy=self._pos[:n_r].copy(), robot_inside=self.robot_inside.copy(),
            robot_heading=self._heading[:n_r].copy(),
            human_xy=self._pos[n_r:].copy(), human_inside=self.human_inside.copy(),
            human_heading=self._heading[n_r:].copy(),
            human_target_xy=np.where(self.human_inside[:, None], self._human_target, np.nan),
            human_exit_round=self.human_exit_round.copy(),
            robot_radius_m=p.robot_radius_m, human_radius_m=p.human_radius_m,
            vision_m=self.config.vision * self.grid_map.cell_size_m,
        )

    # ------------------------------------------- read-only views for observations
    # (evac2d.envs.observations; no step logic here)
    @property
    def robot_heading(self) -> np.ndarray:
        """``(n_robots, 2)`` unit direction ``(x, y)`` of each robot's last move, zero if it stood still (a copy)."""
        return self._heading[: self.n_robots].copy()
