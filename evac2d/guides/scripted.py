"""Scripted guide policies: the straight-to-the-exit guide and the shepherd.

Both read the world through the engine (``act(observation, robot, engine)``)
and work in either mode; both are deterministic.

* :class:`ScriptedGuide` (``"guide"``): every robot walks the shortest path out.
* :class:`ShepherdGuide` (``"shepherd"``): the robots fetch the humans who
  cannot see an exit and lead them to a door.

The shepherd plans once per round (:meth:`ShepherdGuide._plan`):

1. *Needy* humans are inside and see no exit. A robot's *group* are the humans
   following it at the engine's last human update (physics: only the needy
   ones; followers who see an exit are shaken off, they walk slower than a
   robot), its *dependents* the needy ones among them.
2. Claims: every round the needy humans nobody follows are dealt to the
   robots, nearest pairs (walking distance, less :data:`FAR_WEIGHT` times the
   human's walking distance out: the deep ones first) first, a robot keeping its own
   claim unless another is :data:`CLAIM_STICKINESS` cells nearer; a robot with
   a group takes only humans within :data:`COLLECT_RADIUS` that are not
   farther from the exit than itself, except that a robot keeps the
   claim it was fetching when humans join it on the way
   (:data:`KEEP_FETCHING`). In physics a robot does not claim a human while a
   follower of another robot stands between them (:data:`NO_CROSSING`).
   One claim per robot, one robot per human.
3. Tasks: ``fetch`` the claimed human (walk toward it; within :data:`APPROACH`
   cells and in sight, wait for it to follow; in the grid it does not wait
   for followers falling out of sight, :data:`FETCH_WAITS`), ``lead`` the
   group to a free spot beside a door (:mod:`evac2d.guides.world`; a follower who sees the
   door from there prefers it to the robot and walks out), ``escort``
   (physics, :data:`ESCORT`) walk behind the nearest fetching robot instead of
   parking, ``park`` on a free spot when there is nothing to do (a beacon for
   anyone who sees it; the grid robot in the doorway would block it, the spots
   are beside it), ``leave``
   (step onto an exit) when nobody inside is needy and the robot has no spot
   (grid, ``evacuate``), when it is idle beyond the :data:`IDLE_ROBOTS` nearest an exit
   (grid, even while somebody is needy), or at once (physics, where a body
   near the door is in the way, and the ``paper`` objective, whose episode
   ends when the robots are out). A robot standing on the next cells of a
   robot with priority (leading before fetching before the rest) steps off its
   path (``yield``).

Each robot then picks a move (:meth:`ShepherdGuide._choose_move`): STAY or a
free neighbour cell (physics: also one its own follower holds, which it pushes
along, :data:`PASS_FOLLOWERS`), scored by its walking distance to the goal and by the
predicted next move of each follower under the paper's rule (lost sight,
trailing, walking distance out, released to the exit), and by the humans it
would draw away from an exit or another robot. In the grid that move is the
action. In physics the robot steers toward the chosen cell's centre from its
continuous position: of the 9 actions it takes the one whose velocity after
the decision step (first-order lag of the relaxation force) is nearest the
desired one, avoiding predicted wall overlap.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evac2d.actions import ACTION_DIRECTIONS, ACTION_OFFSETS, STAY
from evac2d.geometry import exit_distance_field, nearest_exit_distance
from evac2d.guides.world import GuideMap, Scene, distance, read_scene
from evac2d.maps import EMPTY, EXIT, GridMap

COLLECT_RADIUS = {"grid": 3.0, "physics": 6.0}
"""Per mode: a robot with a group claims another needy human only this close (walking distance, cells).
Grid: a leading robot that turns aside for humans 4-6 cells off its way loses time and lets its group straggle
in the passages (layout_3, seeds 100000+: 3.9 % of episodes truncated at 6 cells, 0.5 % at 3; 0, 2 and 3 cells
are alike); physics unchanged (not tuned)."""
COVER_COST = 15.0
"""A claim on a needy human within :data:`COLLECT_RADIUS` of another robot's claim counts this much farther
(walking distance, cells): that robot collects it, the others had better fetch someone else."""
CLAIM_STICKINESS = 3.0
"""A robot keeps its claim unless another robot is this much nearer (walking distance, cells)."""
APPROACH = 3.0
"""A fetching robot stops this close (cells) to its human when in sight, and waits for it to follow."""
FAR_WEIGHT = 1.5
"""A claim counts this much nearer per cell its human walks out (walking distance), so the robots
fetch the humans deep inside first (the last one out sets the evacuation time) and collect the nearer ones on
the way back. Physics: with :data:`KEEP_FETCHING`, 100 episodes, seeds 1000..1099: layout_1 84.00 % evacuated
against 82.00 % with nearest pairs, layout_3 80.70 % against 78.90 %, episodes truncated 62 and 70 % against
79 and 87 %; 0.75 or 3.0 instead of 1.5 gave 82.60 / 78.40 and 83.20 / 81.80."""
LEAD_MAX = {"grid": 2.5, "physics": 5.0}
"""Per mode: a leading robot waits when its nearest follower would trail more than this (cells); physics
followers brake as they near the robot (at (distance - gap) / 0.5 s with at most 64 bodies, the brake time of
:class:`~evac2d.humans.follower.FollowerModel`), so they keep up only from farther.
Grid: a follower at most a diagonal-and-a-step (sqrt 5) behind; humans move at random a quarter of the time,
and a robot pulling ahead only spreads its group out in the passages."""
KEEP_FETCHING = True
"""A fetching robot that humans join on its way keeps its claim (without it, a robot with a group claims
only humans near it and not deeper inside, so it turns back with whoever it met and the deep human waits for the
next trip). The deep humans set the evacuation time (layout_3's lower room). Physics: only together with
:data:`FAR_WEIGHT` (before :data:`NO_CROSSING` and :data:`ESCORT` either alone or both lost on layout_3)."""
FETCH_WAITS = {"grid": False, "physics": True}
"""Per mode: whether a fetching robot waits for followers who would lose sight of it (:data:`LOST_COST`). Grid:
it goes on; a human who sees no robot and no exit stays where it is (but for its random moves), and the robot
collects it on the way back. Waiting at a passage (layout_3) held a robot and its group there for good."""
IDLE_ROBOTS: dict[str, int | None] = {"grid": 1, "physics": None}
"""Per mode: at most this many robots with nothing to do park (those nearest an exit by walking distance, then the
lowest index: a rule a robot can read from its own window, so a policy cloned from the shepherd can learn it); the
others leave (None: all park). Grid: a parked robot is one more body and beacon in the way of the groups the others
lead, and one robot waiting beside the door is beacon enough; physics robots with nothing to do leave anyway unless
somebody is needy (not tuned)."""
NO_CROSSING = {"grid": False, "physics": True}
"""Per mode: a robot does not claim a needy human while a follower of another robot stands between them (at least
a cell nearer the human by walking distance than the robot, and farther from an exit). Physics: a human follows
the nearest robot in sight, so a robot walking past a group coming out takes it back in with it, and the robot
that would pass backed off in front of the group instead (layout_3: the group's leader waited for the followers
drawn away, the robot in front held those who saw the door), for tens of rounds; now it waits for the group to
come out (200 episodes, seeds 5000..5199: layout_3 76.50 % evacuated against 70.60 %, layout_1 81.15 % against
81.00 %)."""
ESCORT = {"grid": False, "physics": True}
"""Per mode: a robot that would park while another one fetches walks behind the nearest fetching robot, within
:data:`APPROACH` cells, instead of waiting beside a door (with :data:`NO_CROSSING`, 200 episodes, seeds
5000..5199: layout_1 83.45 % evacuated against 81.15 %, layout_3 77.50 % against 76.50 %): the robots come back
with the group together, and a follower who loses sight of one robot may see another."""
TRAIL_COST = 2.0
"""Score per cell the nearest follower would trail beyond :data:`LEAD_MAX` (the others queue behind it)."""
LOST_COST = 20.0
"""Score of a follower that would lose sight of its robot."""
STALL_LIMIT = 3
"""After this many rounds standing still, a leading robot accepts losing sight of followers."""
STALL_BY_PROGRESS = {"grid": False, "physics": True}
"""Per mode: a leading robot counts as standing still in every round it gets no nearer an exit (by half a cell
more than ever in this lead), not only in those it stays in its cell. Physics: a robot pacing between the cells
beside a passage while its followers crowd it never reached :data:`STALL_LIMIT` (layout_1, 60 episodes, seeds
1000..1059, with :data:`PASS_FOLLOWERS`: 79.33 % evacuated against 76.50 % without)."""
PASS_FOLLOWERS = {"grid": False, "physics": True}
"""Per mode: a robot may drive onto a cell one of its own followers holds, pushing it along. Physics: a follower
within its 0.71 m gap of the robot stands still, and in a one-cell passage or its mouth it held the robot there
(layout_1: 76.50 % evacuated against 70.67 %, same seeds; with :data:`STALL_BY_PROGRESS`, 500 episodes, seeds
0..499: 81.50 % against 74.50 %, layout_3 unchanged); grid: a human's cell is never free."""
ROBOT_WEIGHT = 0.5
"""Weight of a leading robot's own walking distance against its followers'."""
GIVE_WAY_RADIUS = 4
"""A robot giving way looks this many steps around for a cell off the other robot's path."""
SPOT_QUEUE_COST = 6.0
"""A queue spot counts this much farther than a spot."""
KEEP_GAP = math.sqrt(2.0) + 1e-9
"""Humans never end a move within this distance of the robot they follow (the paper's rule)."""
_RANK = {"lead": 3, "fetch": 2, "escort": 1}


class ScriptedGuide:
    """Each robot walks the shortest path to the nearest exit (a distance field).

    The field counts moves (8 directions, walls block). Among the moves that
    lower the field, the guide takes the one ending nearest to an exit (straight
    lines over zig-zags); in the grid mode it only steps onto free or exit
    cells, and stays when none is free.
    """

    name = "guide"

    def __init__(self) -> None:
        self._fields: dict[tuple[bytes, tuple], tuple[np.ndarray, np.ndarray]] = {}

    def reset(self) -> None:
        """Nothing to reset: the guide has no memory."""

    def _field(self, engine: Any) -> tuple[np.ndarray, np.ndarray]:
        grid_map = engine.grid_map
        key = (grid_map.walls.tobytes(), grid_map.exit_cells)  # random-exit episodes change the doors
        if key not in self._fields:
            if len(self._fields) > 64:
                self._fields.clear()
            self._fields[key] = (exit_distance_field(grid_map), nearest_exit_distance(grid_map))
        return self._fields[key]

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        moves, straight = self._field(engine)
        r, c = engine.robot_cell(robot)
        codes = engine.code_grid() if engine.mode == "grid" else None
        best_action, best_key = STAY, (moves[r, c] if moves[r, c] >= 0 else math.inf, math.inf)
        for action, (dr, dc) in enumerate(ACTION_OFFSETS[:STAY]):
            rr, cc = r + dr, c + dc
            if not (0 <= rr < moves.shape[0] and 0 <= cc < moves.shape[1]) or moves[rr, cc] < 0:
                continue
            if codes is not None and codes[rr, cc] not in (EMPTY, EXIT):
                continue
            key = (moves[rr, cc], straight[rr, cc])
            if key < best_key:
                best_action, best_key = action, key
        return best_action


@dataclass
class Task:
    """One robot's job for a round.

    Attributes:
        mode: ``"fetch"``, ``"lead"``, ``"escort"``, ``"park"``, ``"leave"`` or ``"yield"``.
        targets: Flat cells the robot walks to (its goal field's zeros).
        human: The claimed human (``fetch``), else -1.
        dependents: Needy humans following the robot.
    """

    mode: str
    targets: tuple[int, ...] = ()
    human: int = -1
    dependents: list[int] = field(default_factory=list)


class ShepherdGuide:
    """Robots fetch the humans who see no exit and lead them to a door (see the module docstring).

    One instance drives the robots of one engine at a time; :meth:`reset` starts
    an episode (it also notices a new episode by the round counter going back).

    Attributes:
        claims: Robot -> the human it fetches, this round.
        tasks: Robot -> its :class:`Task`, this round.
    """

    name = "shepherd"

    def __init__(self) -> None:
        self._maps: dict[tuple[bytes, tuple], GuideMap] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the episode: claims, tasks, waiting counters."""
        self.claims: dict[int, int] = {}
        self.tasks: dict[int, Task] = {}
        self.scene: Scene | None = None
        self._stall: dict[int, int] = {}
        self._guides: dict[int, int] = {}
        self._last_cell: dict[int, int] = {}
        self._nearest_out: dict[int, float] = {}
        self._planned_round = -1
        self._codes: list[int] = []
        self._episode = -1

    def guide_map(self, grid_map: GridMap) -> GuideMap:
        """The (cached) tables of a map layout, keyed by its walls and exits."""
        key = (grid_map.walls.tobytes(), grid_map.exit_cells)
        world = self._maps.get(key)
        if world is None:
            if len(self._maps) > 64:
                self._maps.clear()
            world = self._maps[key] = GuideMap(grid_map)
        return world

    def plan(self, engine: Any) -> GuideMap:
        """Claims and tasks of this round (:attr:`claims`, :attr:`tasks`), planned at its first call.

        A new episode of ``engine`` (its clock counts them) starts afresh, also without :meth:`reset`.

        Returns:
            The map's tables.
        """
        world = self.guide_map(engine.grid_map)
        if engine.clock.episode != self._episode:  # a new episode, also one begun without reset()
            self.reset()
            self._episode = engine.clock.episode
        if engine.round != self._planned_round or self.scene is None:
            self.scene = read_scene(engine, world)
            self._plan(engine, world, self.scene)
            self._planned_round = engine.round
            if engine.mode != "grid":
                self._codes = engine.code_grid().ravel().tolist()
        return world

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        world = self.plan(engine)
        task = self.tasks.get(robot)
        if task is None:
            return STAY
        if engine.mode == "grid":
            return self._choose_move(engine, world, self.scene, robot, task, engine.codes, "grid")[0]
        return self._steer(engine, world, self.scene, robot, task)

    # ------------------------------------------------------------ planning
    def _plan(self, engine: Any, world: GuideMap, s: Scene) -> None:
        """Claims and a :class:`Task` for every robot inside (see the module docstring)."""
        connectivity = "grid" if engine.mode == "grid" else "physics"
        n_h = len(s.human_cell)
        robots = [i for i, inside in enumerate(s.robot_inside) if inside]
        self._assign_guides(world, engine.config.vision, s)
        needy = [s.human_inside[h] and not s.sees_exit[h] for h in range(n_h)]
        group = {i: [h for h in range(n_h) if s.human_inside[h] and s.guide[h] == i
                     and (needy[h] or connectivity == "grid")] for i in robots}
        out = world.field(connectivity, world.exit_cells, lanes=False)
        previous, self.claims = self.claims, {}

        def crosses_group(i: int, to_human: list[float]) -> bool:
            mine, my_out = to_human[s.robot_cell[i]], out[s.robot_cell[i]]
            return any(to_human[s.human_cell[m]] + 1.0 < mine and out[s.human_cell[m]] > my_out
                       for j in robots if j != i for m in group[j])

        def may_claim(i: int, h: int) -> bool:
            to_human = world.field(connectivity, (s.human_cell[h],))
            if NO_CROSSING[connectivity] and crosses_group(i, to_human):
                return False
            d = to_human[s.robot_cell[i]]
            if d == math.inf or not group[i]:
                return d < math.inf
            if (KEEP_FETCHING and previous.get(i) == h
                    and self.tasks.get(i, Task("park")).mode == "fetch"):  # it was fetching h last round
                return True  # humans joined it on the way: it goes on to the one it was fetching
            return d <= COLLECT_RADIUS[connectivity] and out[s.human_cell[h]] <= out[s.robot_cell[i]] + 1.0

        pairs = []
        for h in range(n_h):
            if needy[h] and s.guide[h] < 0:
                to_human = world.field(connectivity, (s.human_cell[h],))
                far = FAR_WEIGHT * out[s.human_cell[h]] if out[s.human_cell[h]] < math.inf else 0.0
                pairs += [(to_human[s.robot_cell[i]] - far - (CLAIM_STICKINESS if previous.get(i) == h else 0.0),
                           i, h) for i in robots if may_claim(i, h)]
        covered: set[int] = set()  # needy humans near a claimed one: its robot collects them on the way
        while pairs:
            _, i, h = min((cost + (COVER_COST if h in covered else 0.0), i, h) for cost, i, h in pairs)
            self.claims[i] = h
            to_claim = world.field(connectivity, (s.human_cell[h],))
            covered.update(x for x in range(n_h)
                           if needy[x] and to_claim[s.human_cell[x]] <= COLLECT_RADIUS[connectivity])
            pairs = [pair for pair in pairs if pair[1] != i and pair[2] != h]
        anyone_needy = any(needy)
        leave_when_idle = connectivity != "grid" or engine.config.objective == "paper"
        tasks: dict[int, Task] = {}
        for i in robots:
            dependents = [h for h in group[i] if needy[h]]
            if i in self.claims:
                tasks[i] = Task("fetch", (s.human_cell[self.claims[i]],), self.claims[i], dependents)
            elif group[i]:
                tasks[i] = Task("lead", (), -1, dependents)
            elif leave_when_idle and not anyone_needy:
                tasks[i] = Task("leave", world.exit_cells)
            else:
                tasks[i] = Task("park")
        if ESCORT[connectivity]:
            self._escort(world, connectivity, s, tasks)
        idle_max = IDLE_ROBOTS[connectivity]
        if idle_max is not None:
            idle = sorted((i for i in robots if tasks[i].mode == "park"), key=lambda i: (out[s.robot_cell[i]], i))
            for i in idle[idle_max:]:
                tasks[i] = Task("leave", world.exit_cells)
        taken: set[int] = set()
        for i in sorted((i for i in robots if not tasks[i].targets), key=lambda i: (tasks[i].mode != "lead", i)):
            leading = tasks[i].mode == "lead"
            spot = self._choose_spot(world, connectivity, s.robot_cell[i], taken, leading or anyone_needy)
            if spot >= 0:
                taken.add(spot)
                tasks[i].targets = (spot,)
            elif leading:  # every spot taken: queue toward the nearest door's first spot
                options = [(world.field(connectivity, (spots[0],))[s.robot_cell[i]], spots[0])
                           for spots, _ in world.spots[connectivity] if spots]
                tasks[i].targets = (min(options)[1],) if options else world.exit_cells
            elif anyone_needy:  # somebody may still need it: stand by where it is
                tasks[i].targets = (s.robot_cell[i],)
            else:
                tasks[i] = Task("leave", world.exit_cells)
        self._give_way(world, connectivity, s, tasks)
        for i in robots:
            if STALL_BY_PROGRESS[connectivity]:
                nearest = self._nearest_out.get(i, math.inf) if tasks[i].mode == "lead" else math.inf
                moved = out[s.robot_cell[i]] < nearest - 0.5
                self._nearest_out[i] = out[s.robot_cell[i]] if moved else nearest
            else:
                moved = s.robot_cell[i] != self._last_cell.get(i)
            self._stall[i] = 0 if moved or tasks[i].mode != "lead" else self._stall.get(i, 0) + 1
            self._last_cell[i] = s.robot_cell[i]
        self.tasks = tasks

    @staticmethod
    def _escort(world: GuideMap, connectivity: str, s: Scene, tasks: dict[int, Task]) -> None:
        """Robots that would park walk behind the nearest fetching robot they can reach (:data:`ESCORT`)."""
        fetchers = [j for j, task in tasks.items() if task.mode == "fetch"]
        if not fetchers:
            return
        for i, task in tasks.items():
            if task.mode != "park":
                continue
            cost, j = min((world.field(connectivity, (s.robot_cell[j],))[s.robot_cell[i]], j) for j in fetchers)
            if cost < math.inf:
                tasks[i] = Task("escort", (s.robot_cell[j],))

    def _assign_guides(self, world: GuideMap, vision: float, s: Scene) -> None:
        """Fill ``s.guide``: the robot each human belongs to, kept from round to round.

        A human belongs to the robot it follows, except when it followed a
        leading robot last round and now follows another one that passes by:
        while the leading robot is inside and in sight within ``vision``, the
        human stays its own (the passer-by goes on with its task, and the human
        turns back to its leader once the passer-by has gone). A robot would
        otherwise turn round to lead a human another robot was bringing out,
        and the other would go off to fetch someone else.
        """
        guide = list(s.follows)
        for h, j in enumerate(s.follows):
            i = self._guides.get(h, -1)
            if (j >= 0 and i >= 0 and i != j and s.human_inside[h] and s.robot_inside[i]
                    and self.tasks.get(i, Task("park")).mode == "lead"
                    and distance(s.human_rc[h], s.robot_rc[i]) <= vision
                    and world.sees(s.human_cell[h], s.robot_cell[i])):
                guide[h] = i
        s.guide = guide
        self._guides = {h: i for h, i in enumerate(guide) if i >= 0}

    @staticmethod
    def _choose_spot(world: GuideMap, connectivity: str, cell: int, taken: set[int], queue: bool) -> int:
        """The free spot nearest to walk to (queue spots, only with ``queue``, count more), or -1."""
        best, best_cost = -1, math.inf
        for spots, queue_spots in world.spots[connectivity]:
            for extra, cells in ((0.0, spots), (SPOT_QUEUE_COST, queue_spots if queue else [])):
                for q in cells:
                    cost = world.field(connectivity, (q,))[cell] + extra
                    if q not in taken and cost < best_cost:
                        best, best_cost = q, cost
        return best

    def _give_way(self, world: GuideMap, connectivity: str, s: Scene, tasks: dict[int, Task]) -> None:
        """A robot within a cell of the next cells of a robot with priority steps off its path.

        Priority: leading, then fetching, then the rest; more dependents first,
        then the lower index. The robot giving way walks to the nearest cell
        (within :data:`GIVE_WAY_RADIUS` steps) at least 1.5 cells from the
        other's path, preferring cells other than its own next one.
        """
        paths = {i: self._path(world, connectivity, s.robot_cell[i], task) for i, task in tasks.items()}
        order = sorted(tasks, key=lambda i: (_RANK.get(tasks[i].mode, 0), len(tasks[i].dependents), -i),
                       reverse=True)
        for a, first in enumerate(order):
            for second in order[a + 1:]:
                if "yield" in (tasks[first].mode, tasks[second].mode):
                    continue
                mine = s.robot_cell[second]
                if min((world.distance(mine, q) for q in paths[first][1:]), default=math.inf) > 1.0:
                    continue
                blocked = paths[first]
                options = []
                queue, seen = deque([(mine, 0)]), {mine}
                while queue:
                    u, depth = queue.popleft()
                    if min(world.distance(u, q) for q in blocked) >= 1.5:
                        options.append((depth, paths[second][-1] != u, u))
                    elif depth < GIVE_WAY_RADIUS:
                        for _, v, _ in world.moves[connectivity][u]:
                            if world.floor[v] and v not in seen:
                                seen.add(v)
                                queue.append((v, depth + 1))
                if options:
                    tasks[second] = Task("yield", (min(options)[2],), -1, tasks[second].dependents)

    @staticmethod
    def _path(world: GuideMap, connectivity: str, cell: int, task: Task, steps: int = 4) -> list[int]:
        """The robot's cell and its next ``steps`` cells down its goal's field."""
        path = [cell]
        if not task.targets:
            return path
        field_ = world.field(connectivity, task.targets)
        for _ in range(steps):
            u = path[-1]
            step = min(((field_[v], v) for _, v, _ in world.moves[connectivity][u] if world.floor[v]), default=None)
            if step is None or step[0] >= field_[u]:
                break
            path.append(step[1])
        return path

    # ---------------------------------------------------------------- moves
    def _choose_move(self, engine: Any, world: GuideMap, s: Scene, i: int, task: Task, codes: Any,
                     connectivity: str) -> tuple[int, int]:
        """The move ``(action, cell)`` (STAY: the robot's own cell) that scores best.

        Candidates are STAY and the neighbour cells that are EMPTY in ``codes``
        (a robot never steps into a wall, a robot or a human other than its own
        followers, and onto those only with :data:`PASS_FOLLOWERS`; ``leave``
        steps onto an exit at once). A candidate scores the robot's walking distance
        to its goal (weighted :data:`ROBOT_WEIGHT` when leading) plus, for each
        follower, the outcome of its next move toward the robot as the paper's
        rule makes it (:meth:`_predict`): nothing if it will prefer an exit
        this round, :data:`LOST_COST` if it loses sight of the robot (not for a
        fetching robot unless :data:`FETCH_WAITS`; plus its
        walking distance out when leading), when leading its walking distance
        out after the move (halved where it will then prefer an exit), and
        :data:`TRAIL_COST` per cell the nearest follower trails beyond
        :data:`LEAD_MAX`. Drawing a human away from an exit or another robot
        costs :data:`~evac2d.guides.world.ATTRACT_COST` /
        :data:`~evac2d.guides.world.STEAL_COST` (not for an escort). A robot without followers
        blocked by bodies takes a short detour over free cells.
        """
        p = s.robot_cell[i]
        moves = world.moves[connectivity][p]
        field_ = world.field(connectivity, task.targets)
        leaving = task.mode == "leave"
        if leaving:
            for k, q, _ in moves:
                if codes[q] == EXIT:
                    return k, q
        vision, handicap = engine.config.vision, engine.config.robot_handicap
        # an escort comes to help: drawing another robot's followers costs it nothing
        pull = s.pulls(i, handicap, own=connectivity == "physics", others=task.mode != "escort")
        group = [h for h, inside in enumerate(s.human_inside) if inside and s.guide[h] == i and h not in pull]
        if task.mode in ("fetch", "escort"):
            at = s.human_rc[task.human] if task.mode == "fetch" else world.rc(task.targets[0])
            if distance(s.robot_rc[i], at) <= APPROACH and world.sees(p, task.targets[0]):
                field_ = [0.0] * len(field_)  # arrived: stand still unless the followers gain by a move
        sees, exit_distance = world.exit_view(vision)
        out = world.field(connectivity, world.exit_cells, lanes=False)
        leading = task.mode == "lead"
        weight = ROBOT_WEIGHT if leading else 1.0
        waits = task.mode != "fetch" or FETCH_WAITS[connectivity]
        lost_cost = LOST_COST if waits and self._stall.get(i, 0) < STALL_LIMIT else 0.0
        lead_max = LEAD_MAX[connectivity]
        best, best_score = (STAY, p), math.inf
        followed = {s.human_cell[h] for h in group} if PASS_FOLLOWERS[connectivity] else set()
        for k, q in [(STAY, p)] + [(k, q) for k, q, _ in moves if codes[q] == EMPTY or q in followed]:
            score = weight * field_[q]
            nearest = math.inf
            for h in group:
                x = s.human_cell[h]
                d = world.distance(x, q)
                if leading and s.sees_exit[h] and d + handicap >= s.exit_distance[h]:
                    nearest = 0.0
                    continue  # it walks out this round
                if d > vision or not world.sees(x, q):
                    score += lost_cost + (out[x] if leading else 0.0)
                    continue
                y = self._predict(world, codes, x, p, q)
                d = world.distance(y, q)
                nearest = min(nearest, d)
                if d > vision - 1.0:
                    score += TRAIL_COST * (d - vision + 1.0)
                if leading:
                    released = sees[y] and d + handicap >= exit_distance[y]
                    score += 0.5 * out[y] if released else out[y]
            if lead_max < nearest < math.inf:
                score += TRAIL_COST * (nearest - lead_max)
            for h, (current, cost) in pull.items():
                x = s.human_cell[h]
                d = world.distance(x, q)
                if d + handicap < current and d <= vision and world.sees(x, q):
                    score += cost
            if score < best_score - 1e-9:
                best, best_score = (k, q), score
        if best[0] == STAY and not group and field_[p] > 0.0 and not (leaving and field_[p] <= math.sqrt(2.0)):
            return self._detour(world, codes, p, field_, connectivity)
        return best

    @staticmethod
    def _predict(world: GuideMap, codes: Any, x: int, robot_from: int, robot_to: int) -> int:
        """Where the paper's rule moves a human at ``x`` following a robot that moved to ``robot_to``."""
        tr, tc = divmod(robot_to, world.cols)
        xr, xc = divmod(x, world.cols)
        best_cell, best_d = x, math.hypot(tr - xr, tc - xc)
        for _, y, _ in world.moves["grid"][x]:
            code = EMPTY if y == robot_from else codes[y]
            if y == robot_to or (code != EMPTY and code != EXIT):
                continue
            yr, yc = divmod(y, world.cols)
            d = math.hypot(tr - yr, tc - yc)
            if KEEP_GAP < d < best_d:
                best_cell, best_d = y, d
        return best_cell

    @staticmethod
    def _detour(world: GuideMap, codes: Any, p: int, field_: list[float], connectivity: str,
                depth: int = 8) -> tuple[int, int]:
        """First move of the shortest walk over free cells to a cell nearer the goal than ``p`` (or STAY)."""
        here = field_[p]
        first = {p: (STAY, p)}
        queue = deque([(p, 0)])
        best, best_value = (STAY, p), here
        while queue:
            u, d = queue.popleft()
            if d >= depth:
                continue
            for k, v, _ in world.moves[connectivity][u]:
                if v in first or codes[v] != EMPTY:
                    continue
                first[v] = (k, v) if u == p else first[u]
                if field_[v] < here and field_[v] + d + 1 < best_value:
                    best, best_value = first[v], field_[v] + d + 1
                queue.append((v, d + 1))
        return best

    def _steer(self, engine: Any, world: GuideMap, s: Scene, i: int, task: Task) -> int:
        """Physics: the action that drives the robot toward the centre of the cell :meth:`_choose_move` picks.

        The desired velocity points at that centre: full speed for a move,
        slowing to a stop at the centre for STAY. The action is the one whose
        velocity after the decision step (first-order lag of the relaxation
        force, time constant ``relaxation_time_s``) is nearest to it, with a
        penalty where the predicted position overlaps a wall.
        """
        k, q = self._choose_move(engine, world, s, i, task, self._codes, "physics")
        params = engine.params
        cell_m = engine.grid_map.cell_size_m
        pos, aim = s.robot_rc[i], world.rc(q)
        vmax = params.robot_max_speed_mps / cell_m
        tau, dt = params.relaxation_time_s, engine.decision_dt_s
        d_row, d_col = aim[0] - pos[0], aim[1] - pos[1]
        norm = math.hypot(d_row, d_col)
        speed = vmax if k != STAY else min(vmax, norm / (2.0 * tau))
        want = (0.0, 0.0) if norm < 1e-6 else (d_row / norm * speed, d_col / norm * speed)
        vx, vy = engine.robot_velocity[i].tolist()
        v0 = (vy / cell_m, vx / cell_m)
        decay = math.exp(-dt / tau)
        drift = tau * (1.0 - decay)
        radius = params.robot_radius_m / cell_m
        best, best_cost = STAY, math.inf
        for action in range(len(ACTION_DIRECTIONS)):
            ux, uy = ACTION_DIRECTIONS[action]
            u = (uy * vmax, ux * vmax)
            v1 = (u[0] + (v0[0] - u[0]) * decay, u[1] + (v0[1] - u[1]) * decay)
            p1 = (pos[0] + u[0] * dt + (v0[0] - u[0]) * drift, pos[1] + u[1] * dt + (v0[1] - u[1]) * drift)
            cost = (v1[0] - want[0]) ** 2 + (v1[1] - want[1]) ** 2 + 50.0 * max(0.0, radius - world.clearance(p1))
            if cost < best_cost - 1e-12:
                best, best_cost = action, cost
        return best
