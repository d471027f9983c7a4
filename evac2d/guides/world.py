"""What the scripted shepherd (:mod:`evac2d.guides.scripted`) knows of the world: map tables and the scene.

:class:`GuideMap` holds the static tables of one map layout (walls and exits)
on flat cells ``row * cols + col``: the robots' moves in either mode, walking
distance fields, the paper's line of sight, each door's *lane* and *spots*.
It is built once per layout and cached by the shepherd, keyed by the layout
(not by object identity), so random-exit episodes get their own tables.

:class:`Scene` is the state the shepherd plans from, read once per round from
either engine by :func:`read_scene` (positions in cell units ``(row, col)``,
who follows whom, who sees an exit).

Moves: the grid mode moves robots as the paper does, to any of the 8
neighbours (diagonals between two wall cells allowed); in the physics mode a
body cannot squeeze diagonally between two wall cells, so a diagonal step is
allowed only when neither orthogonal neighbour is a wall.

Doors: a door's lane is the :data:`LANE_DEPTH` cells straight in front of
each of its cells; a robot there stands in the way of humans walking out, so
every step onto a lane cell costs :data:`LANE_COST` more in robot paths. Spots
are floor cells outside the lanes within reach of a door (per mode
:data:`SPOT_RADII`), where a robot waits for its followers to walk out.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evac2d.actions import ACTION_OFFSETS, STAY
from evac2d.geometry import LineOfSight, exit_view, nearest_on_lines
from evac2d.maps import GridMap

SQRT2 = math.sqrt(2.0)
CONNECTIVITIES = ("grid", "physics")
LANE_DEPTH = 3
"""A door's lane: this many cells straight in front of each door cell."""
LANE_COST = 4.0
"""Extra path cost of a step onto a lane cell."""
SPOT_RADII = {"grid": (0.0, 2.0, 3.0), "physics": (2.2, 3.0, 4.5)}
"""Per mode ``(r0, r1, r2)``: spots lie within ``[r0, r1]`` cells of a door cell, queue spots (used when the
spots are taken) within ``(r1, r2]``. Grid: a follower that sees the door prefers it to a robot standing
within 2 cells of it (the handicap), so the group walks out; physics keeps the bodies farther from the
doorway, where they would block the humans (its followers are released by walking away from them)."""
ATTRACT_COST = 4.0
"""Score of drawing a human who walks out alone to the robot."""
STEAL_COST = 6.0
"""Score of drawing a human away from the robot it follows."""


def distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Euclidean distance between two points in cell units."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


class GuideMap:
    """Static tables of one map layout (walls and exits), on flat cells ``row * cols + col``.

    Args:
        grid_map: The map with the episode's doors.

    Attributes:
        rows: Rows of the map.
        cols: Columns of the map.
        wall: Per cell, True on walls.
        floor: Per cell, True on walkable non-exit cells.
        exit_cells: Flat exit cells.
        lane: Per cell, True in a door's lane.
        spots: Per connectivity, per door, ``(spots, queue spots)``, each sorted by distance to the door.
        moves: Per connectivity, per cell, its steps ``(action, cell, length)`` onto non-wall cells.
    """

    def __init__(self, grid_map: GridMap) -> None:
        rows, cols = grid_map.shape
        self.grid_map = grid_map
        self.rows, self.cols = rows, cols
        self.wall: list[bool] = grid_map.walls.ravel().tolist()
        self.floor: list[bool] = (~grid_map.walls & ~grid_map.exits).ravel().tolist()
        self.exit_cells = tuple(r * cols + c for r, c in grid_map.exit_cells)
        self._line_of_sight = LineOfSight(grid_map.walls)
        self.moves: dict[str, list[list[tuple[int, int, float]]]] = {name: [] for name in CONNECTIVITIES}
        for p in range(rows * cols):
            r, c = divmod(p, cols)
            grid_moves, physics_moves = [], []
            for k, (dr, dc) in enumerate(ACTION_OFFSETS[:STAY]):
                rr, cc = r + dr, c + dc
                if not (0 <= rr < rows and 0 <= cc < cols) or self.wall[rr * cols + cc]:
                    continue
                step = (k, rr * cols + cc, SQRT2 if dr and dc else 1.0)
                grid_moves.append(step)
                if not (dr and dc) or not (self.wall[r * cols + cc] or self.wall[rr * cols + c]):
                    physics_moves.append(step)
            self.moves["grid"].append(grid_moves)
            self.moves["physics"].append(physics_moves)
        self.lane = [False] * (rows * cols)
        self.spots: dict[str, list[tuple[list[int], list[int]]]] = {name: [] for name in CONNECTIVITIES}
        doors = [[r * cols + c for r, c in group] for group in grid_map.exit_groups]
        for door in doors:
            self._mark_lane(door)
        for door in doors:
            self._add_spots(door)
        self._fields: dict[tuple[str, tuple[int, ...], bool], list[float]] = {}
        self._views: dict[float, tuple[list[bool], list[float]]] = {}
        self._blocked_near: list[tuple[tuple[int, int], ...] | None] = [None] * (rows * cols)

    def _mark_lane(self, door: list[int]) -> None:
        cols = self.cols
        normal = (0, 0)
        for p in door:
            r, c = divmod(p, cols)
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < self.rows and 0 <= cc < cols and self.floor[rr * cols + cc]:
                    normal = (dr, dc)
        for p in door:
            r, c = divmod(p, cols)
            for depth in range(1, LANE_DEPTH + 1):
                rr, cc = r + depth * normal[0], c + depth * normal[1]
                if 0 <= rr < self.rows and 0 <= cc < cols and self.floor[rr * cols + cc]:
                    self.lane[rr * cols + cc] = True

    def _add_spots(self, door: list[int]) -> None:
        for name, (r0, r1, r2) in SPOT_RADII.items():
            spots, queue = [], []
            for q, walkable in enumerate(self.floor):
                if not walkable or self.lane[q]:
                    continue
                d = min(self.distance(q, p) for p in door)
                if r0 - 1e-9 <= d <= r2 + 1e-9 and any(self.sees(q, p) for p in door):
                    (spots if d <= r1 + 1e-9 else queue).append((d, q))
            self.spots[name].append(([q for _, q in sorted(spots)], [q for _, q in sorted(queue)]))

    def rc(self, p: int) -> tuple[float, float]:
        """Centre of flat cell ``p`` in cell units ``(row, col)``."""
        r, c = divmod(p, self.cols)
        return r + 0.5, c + 0.5

    def distance(self, p: int, q: int) -> float:
        """Euclidean distance between the centres of two cells."""
        (r0, c0), (r1, c1) = divmod(p, self.cols), divmod(q, self.cols)
        return math.hypot(r1 - r0, c1 - c0)

    def sees(self, p: int, q: int) -> bool:
        """The paper's line of sight between two non-wall cells (False if either is a wall; computed lazily)."""
        return not (self.wall[p] or self.wall[q]) and self._line_of_sight.sees_flat(p, q)

    def clearance(self, point: tuple[float, float]) -> float:
        """Distance (cells, at most 2) from ``point`` to the nearest wall cell or the outside of the map."""
        r0, c0 = int(math.floor(point[0])), int(math.floor(point[1]))
        if 0 <= r0 < self.rows and 0 <= c0 < self.cols:
            blocked = self._blocked_near[r0 * self.cols + c0]
            if blocked is None:
                blocked = self._blocked_near[r0 * self.cols + c0] = self._blocked_around(r0, c0)
        else:
            blocked = self._blocked_around(r0, c0)
        y, x = point
        best = 2.0
        for r, c in blocked:
            dr = max(r - y, 0.0, y - (r + 1))
            dc = max(c - x, 0.0, x - (c + 1))
            best = min(best, math.hypot(dr, dc))
        return best

    def _blocked_around(self, r0: int, c0: int) -> tuple[tuple[int, int], ...]:
        """The wall cells and cells outside the map within two rings of cell ``(r0, c0)``."""
        return tuple((r, c) for r in range(r0 - 2, r0 + 3) for c in range(c0 - 2, c0 + 3)
                     if not (0 <= r < self.rows and 0 <= c < self.cols) or self.wall[r * self.cols + c])

    def exit_view(self, vision: float) -> tuple[list[bool], list[float]]:
        """Per cell: whether an exit cell is in sight within ``vision``, and the best one's distance (the paper)."""
        cached = self._views.get(vision)
        if cached is None:
            view = exit_view(self.grid_map, vision)
            cached = self._views[vision] = ((view.best_exit >= 0).ravel().tolist(), view.best_distance.ravel().tolist())
        return cached

    def field(self, connectivity: str, targets: tuple[int, ...], lanes: bool = True) -> list[float]:
        """Walking distance from every cell to the nearest of ``targets`` (``inf``: unreachable).

        Dijkstra over floor cells, 1 per straight and sqrt(2) per diagonal step
        (exits are never passed through, but may be targets); with ``lanes`` a
        step onto a lane cell costs :data:`LANE_COST` more. Cached per
        ``(connectivity, targets, lanes)``.
        """
        key = (connectivity, targets, lanes)
        cached = self._fields.get(key)
        if cached is not None:
            return cached
        if len(self._fields) > 4096:
            self._fields.clear()
        moves, floor, lane = self.moves[connectivity], self.floor, self.lane
        dist = [math.inf] * len(floor)
        heap = [(0.0, t) for t in targets]
        for t in targets:
            dist[t] = 0.0
        heapq.heapify(heap)
        target_set = set(targets)
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            extra = LANE_COST if lanes and lane[u] and u not in target_set else 0.0
            for _, v, length in moves[u]:
                if floor[v] and d + length + extra < dist[v]:
                    dist[v] = d + length + extra
                    heapq.heappush(heap, (dist[v], v))
        self._fields[key] = dist
        return dist


@dataclass
class Scene:
    """The world as the shepherd sees it at the start of a round, in cell units ``(row, col)``.

    Attributes:
        robot_rc: Robot positions (grid: cell centres).
        robot_cell: Flat cell of each robot.
        robot_inside: True while the robot is inside.
        human_rc: Human positions.
        human_cell: Flat cell of each human.
        human_inside: True while the human is inside.
        follows: Robot each human followed at the engine's last human update, -1 for none.
        sees_exit: True where the human sees an exit (the engine's rule).
        exit_distance: Distance to the best exit in sight (``inf`` if none).
        guide: Robot each human belongs to (the shepherd's bookkeeping, :meth:`ShepherdGuide._assign_guides
            <evac2d.guides.scripted.ShepherdGuide._assign_guides>`): the robot it follows, or the leading robot it
            followed last round while another robot passing by draws it for a moment; -1 for none. Defaults to
            ``follows``.
    """

    robot_rc: list[tuple[float, float]]
    robot_cell: list[int]
    robot_inside: list[bool]
    human_rc: list[tuple[float, float]]
    human_cell: list[int]
    human_inside: list[bool]
    follows: list[int]
    sees_exit: list[bool]
    exit_distance: list[float]
    guide: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.guide:
            self.guide = list(self.follows)

    def pulls(self, i: int, handicap: float, own: bool = False,
              others: bool = True) -> dict[int, tuple[float, float]]:
        """Humans robot ``i`` should not draw to itself: ``h -> (score of h's current target, cost)``.

        Those walking out alone (cost :data:`ATTRACT_COST`) and those belonging to
        another robot (:attr:`guide`, cost :data:`STEAL_COST`); a human is drawn to a robot
        ``d`` cells away in sight when ``d + handicap`` is below the score.
        With ``own``, also the robot's own followers who see an exit; without
        ``others``, not those belonging to another robot.
        """
        pulls = {}
        for h, inside in enumerate(self.human_inside):
            j = self.guide[h]
            if not inside or (j == i and not (own and self.sees_exit[h])):
                continue
            if j >= 0 and j != i and self.robot_inside[j]:
                if not others:
                    continue
                pulls[h] = (distance(self.human_rc[h], self.robot_rc[j]) + handicap, STEAL_COST)
            elif self.sees_exit[h]:
                pulls[h] = (self.exit_distance[h], ATTRACT_COST)
        return pulls


def read_scene(engine: Any, world: GuideMap) -> Scene:
    """The :class:`Scene` of either engine.

    Grid: positions, followed robots and exit sight from the engine's humans and
    tables. Physics: positions from the bodies (``engine.robot_xy``,
    ``engine.human_xy``), followed robots from the last decision step
    (``engine.human_follows``), exit sight by the follower's own rule (the door
    lines in sight from the human's cell, within vision).
    """
    if engine.mode == "grid":
        t, humans = engine.t, engine.humans
        robot_cell = list(engine.robot_pos)
        human_cell = list(humans.pos)
        return Scene(
            robot_rc=[world.rc(p) for p in robot_cell], robot_cell=robot_cell, robot_inside=list(engine.robot_inside),
            human_rc=[world.rc(p) for p in human_cell], human_cell=human_cell, human_inside=list(humans.inside),
            follows=list(humans.robot), sees_exit=[t.best_exit[p] >= 0 for p in human_cell],
            exit_distance=[t.best_exit_distance[p] for p in human_cell])
    cell = engine.grid_map.cell_size_m
    robot_xy, human_xy = engine.robot_xy, engine.human_xy

    def cells(xy: np.ndarray) -> list[int]:
        rows = np.clip((xy[:, 1] // cell).astype(np.int64), 0, world.rows - 1)
        cols = np.clip((xy[:, 0] // cell).astype(np.int64), 0, world.cols - 1)
        return (rows * world.cols + cols).tolist()

    human_cell = cells(human_xy)
    inside = engine.human_inside.tolist()
    follows = engine.human_follows.tolist()
    geometry = engine.geometry
    sees_exit, exit_distance = [False] * len(inside), [math.inf] * len(inside)
    if len(human_xy) and len(geometry.door_lines):
        _, door_distance = nearest_on_lines(human_xy, geometry.door_lines)
        r, c = np.divmod(np.array(human_cell, dtype=np.int64), world.cols)
        visible = geometry.exit_los[:, r, c].T & (door_distance <= engine.config.vision * cell)
        sees_exit = visible.any(axis=1).tolist()
        exit_distance = (np.where(visible, door_distance, np.inf).min(axis=1) / cell).tolist()
    return Scene(
        robot_rc=[(y / cell, x / cell) for x, y in robot_xy.tolist()], robot_cell=cells(robot_xy),
        robot_inside=engine.robot_inside.tolist(), human_rc=[(y / cell, x / cell) for x, y in human_xy.tolist()],
        human_cell=human_cell, human_inside=inside, follows=follows, sees_exit=sees_exit,
        exit_distance=exit_distance)
