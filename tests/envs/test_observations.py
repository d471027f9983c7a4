"""Observation kinds: paper_ego and local content on hand-built grids, shapes, both modes."""

from __future__ import annotations

import numpy as np
import pytest

from evac2d.actions import STAY
from evac2d.config import ConfigError, ScenarioConfig
from evac2d.engines.base import HUMAN, ROBOT
from evac2d.engines.grid import GridEngine
from evac2d.engines.physics import PhysicsEngine
from evac2d.envs.observations import (
    CLAIM_GLOBALS,
    COMPASS_GLOBALS,
    EGO,
    LOCAL_CHANNELS,
    LOCAL_GLOBALS,
    LocalLayout,
    LocalObserver,
    local_layout,
    local_size,
    local_space,
    make_observer,
    observation_space,
    split_local,
)
from evac2d.envs.pettingzoo import physics_parallel_env
from evac2d.guides.scripted import ShepherdGuide
from tests.conftest import make_map

WALL_P, EXIT_P, HUMAN_P, ROBOT_P, DIST_P, NEEDY_P, FOLLOWER_P, VIEW_P = range(8)
CLAIM_P = -1
"""The claim plane comes last."""

ROOM = [
    "#EE######",
    "#.......#",
    "#.......#",
    "#...#...#",
    "#.......#",
    "#.......#",
    "#########",
]
"""7 x 9; the farthest floor cell (5, 7) is 5 moves from the door."""


def grid_engine(rows: list[str], robot_cells, human_cells, window: int = 5, max_cycles: int = 100,
                random_move_prob: float = 0.25, vision: float = 7.0, compass: bool = False,
                exit_view: bool = False, claim: bool = False, claim_memory: bool = False,
                shepherd_claims: bool = False, relative_distances: bool = False) -> GridEngine:
    config = ScenarioConfig(n_robots=len(robot_cells), n_humans=len(human_cells), window=window,
                            max_cycles=max_cycles, observation="local", random_move_prob=random_move_prob,
                            vision=vision, compass=compass, exit_view=exit_view, claim=claim,
                            claim_memory=claim_memory, shepherd_claims=shepherd_claims,
                            relative_distances=relative_distances)
    engine = GridEngine(config, grid_map=make_map(rows))
    engine.reset(np.random.default_rng(0), robot_cells=robot_cells, human_cells=human_cells)
    return engine


def planes_and_globals(engine, robot: int):  # type: ignore[no-untyped-def]
    obs = LocalObserver(engine)(robot)
    assert obs.shape == (local_size(engine.config.window),) and obs.dtype == np.float32
    assert local_space(engine.config.window).contains(obs)
    return split_local(obs, engine.config.window)


def test_local_window_content_at_the_border():
    engine = grid_engine(ROOM, robot_cells=[(1, 1), (3, 3)], human_cells=[(2, 2), (5, 7)])
    planes, g = planes_and_globals(engine, 0)
    assert planes.shape == (len(LOCAL_CHANNELS), 5, 5)
    # window rows -1..3, cols -1..3; row -1 and col -1 are outside the map: wall
    expected_walls = np.array([[1, 1, 1, 1, 1],
                               [1, 1, 0, 0, 1],
                               [1, 1, 0, 0, 0],
                               [1, 1, 0, 0, 0],
                               [1, 1, 0, 0, 0]])
    assert np.array_equal(planes[WALL_P], expected_walls)
    expected_exits = np.zeros((5, 5))
    expected_exits[1, 2:4] = 1
    assert np.array_equal(planes[EXIT_P], expected_exits)
    # distance: moves to the door over the map's largest (5); 1 on walls and outside
    dist = planes[DIST_P]
    assert dist[1, 2] == 0.0 and dist[1, 3] == 0.0            # the exit cells
    assert dist[2, 2] == pytest.approx(1 / 5)                 # own cell (1, 1)
    assert dist[4, 4] == pytest.approx(3 / 5)                 # cell (3, 3)
    assert np.all(dist[expected_walls == 1] == 1.0)
    assert np.all((dist >= 0) & (dist <= 1))
    # the human at (2, 2) is at window (3, 3); the one at (5, 7) is out of view
    assert np.argwhere(planes[HUMAN_P]).tolist() == [[3, 3]]
    # the other robot at (3, 3) is at window (4, 4); the observer is not drawn
    assert np.argwhere(planes[ROBOT_P]).tolist() == [[4, 4]]
    assert dict(zip(LOCAL_GLOBALS, g.tolist())) == pytest.approx(
        {"humans_inside": 1.0, "time_used": 0.0, "needy": 0.5, "followers": 0.0, "x": 1.5 / 9, "y": 1.5 / 7,
         "heading_x": 0.0, "heading_y": 0.0})
    # (5, 7) sees no door within vision 7 (7.07 cells to (0, 2)): needy, 6 moves from the own cell, 4 from (1, 3)
    assert planes[NEEDY_P][2, 4] == pytest.approx(4 / 10)    # scale: twice the largest exit distance
    assert planes[NEEDY_P][2, 2] == pytest.approx(6 / 10)
    assert np.all(planes[NEEDY_P][expected_walls == 1] == 1.0)
    assert not planes[FOLLOWER_P].any()                       # nobody has chosen a robot yet


def test_relative_distances_read_the_planes_from_the_observer_cell():
    # the same state as above, with the distance planes read from the robot's cell (1, 1), 1/14 per move
    engine = grid_engine(ROOM, robot_cells=[(1, 1), (3, 3)], human_cells=[(2, 2), (5, 7)], relative_distances=True)
    planes, _ = planes_and_globals(engine, 0)
    absolute, _ = planes_and_globals(grid_engine(ROOM, robot_cells=[(1, 1), (3, 3)], human_cells=[(2, 2), (5, 7)]), 0)
    walls = planes[WALL_P] == 1
    dist, needy = planes[DIST_P], planes[NEEDY_P]
    assert dist[2, 2] == pytest.approx(0.5) and needy[2, 2] == pytest.approx(0.5)    # the observer's cell
    assert dist[1, 2] == pytest.approx(0.5 - 1 / 14)           # the exit, one move nearer
    assert dist[4, 4] == pytest.approx(0.5 + 2 / 14)           # (3, 3): 3 moves from the door, 2 more than (1, 1)
    assert needy[2, 4] == pytest.approx(0.5 - 2 / 14)          # (1, 3): 4 moves from the needy human, 2 fewer
    assert np.all(dist[walls] == 1.0) and np.all(needy[walls] == 1.0)
    for plane in (WALL_P, EXIT_P, HUMAN_P, ROBOT_P, FOLLOWER_P):
        assert np.array_equal(planes[plane], absolute[plane])  # the other planes are unchanged
    # a plane that is at its far end stays 1: nobody needy
    nobody = grid_engine(ROOM, robot_cells=[(1, 1)], human_cells=[(2, 2)], relative_distances=True)
    assert np.all(planes_and_globals(nobody, 0)[0][NEEDY_P] == 1.0)
    # the farthest floor cell (5, 7), 1 in the absolute plane, is read like any other
    farthest = grid_engine(ROOM, robot_cells=[(5, 7)], human_cells=[(1, 1)], relative_distances=True)
    dist = planes_and_globals(farthest, 0)[0][DIST_P]
    assert dist[2, 2] == pytest.approx(0.5) and dist[1, 1] == pytest.approx(0.5 - 1 / 14)  # (4, 6): 4 moves
    beside = grid_engine(ROOM, robot_cells=[(4, 6)], human_cells=[(1, 1)], relative_distances=True)
    assert planes_and_globals(beside, 0)[0][DIST_P][3, 3] == pytest.approx(0.5 + 1 / 14)  # (5, 7), not a wall


def test_relative_distances_clip_beyond_the_span():
    # a long corridor: cells more than 7 moves from the observer's are clipped at 0 and 1
    corridor = ["#E" + "#" * 20, "#" + "." * 20 + "#", "#" * 22]
    engine = grid_engine(corridor, robot_cells=[(1, 10)], human_cells=[(1, 20)], window=21,
                         relative_distances=True)
    planes, _ = planes_and_globals(engine, 0)
    row = planes[DIST_P][10]                                   # the corridor row; window col 10 is the robot
    assert row[10] == pytest.approx(0.5)
    assert row[3] == pytest.approx(0.0) and row[2] == pytest.approx(0.0)
    assert row[17] == pytest.approx(1.0) and row[16] == pytest.approx(0.5 + 6 / 14)
    assert np.all(np.diff(row[1:21]) >= 0)


def test_needy_distance_and_follower_planes_after_a_round():
    # vision 3: the human at (5, 7) sees no door; robot 0 at (4, 5) is in its sight, robot 1 at (1, 1) is not
    engine = grid_engine(ROOM, robot_cells=[(4, 5), (1, 1)], human_cells=[(5, 7), (1, 3)], vision=3.0,
                         random_move_prob=0.0)
    engine.step_round([STAY, STAY])
    assert engine.human_follows.tolist()[0] == 0
    planes, g = planes_and_globals(engine, 0)
    r, c = np.argwhere(planes[FOLLOWER_P]).tolist()[0]
    human_r, human_c = engine.t.row_of[engine.humans.pos[0]], engine.t.col_of[engine.humans.pos[0]]
    assert (r - 2 + 4, c - 2 + 5) == (human_r, human_c)       # window centre (2, 2) is the robot's cell (4, 5)
    assert planes[NEEDY_P][r, c] == 0.0                       # the needy human's own cell
    assert g[LOCAL_GLOBALS.index("followers")] == pytest.approx(0.5)
    assert g[LOCAL_GLOBALS.index("needy")] == pytest.approx(0.5)
    other, g1 = planes_and_globals(engine, 1)
    assert not other[FOLLOWER_P].any() and g1[LOCAL_GLOBALS.index("followers")] == 0.0
    # robot 1's window (rows -1..3, cols -1..3) is far from the needy human: the plane still slopes toward it
    assert other[NEEDY_P][2, 4] < other[NEEDY_P][2, 2] < 1.0


def test_compass_points_down_the_needy_and_exit_planes():
    # robot 0 at (1, 5); the human at (5, 7) is needy (see above), the one at (2, 2) sees the door
    engine = grid_engine(ROOM, robot_cells=[(1, 5), (4, 1)], human_cells=[(5, 7), (2, 2)], compass=True)
    obs = LocalObserver(engine)(0)
    assert obs.shape == (local_size(5, compass=True),) == (local_size(5) + len(COMPASS_GLOBALS),)
    assert local_space(5, compass=True).contains(obs)
    assert local_layout(obs.shape[0]) == (5, True, False, False)
    assert local_layout(local_size(5)) == (5, False, False, False)
    planes, g = split_local(obs, 5)
    assert g.shape == (len(LOCAL_GLOBALS) + len(COMPASS_GLOBALS),)
    compass = dict(zip(COMPASS_GLOBALS, g[len(LOCAL_GLOBALS):].tolist()))
    # needy: (2, 4), (2, 5) and (2, 6) are all 3 moves from (5, 7), one less than (1, 5): the first of the
    # actions' order wins, DOWN_RIGHT; x along the columns, y down the rows
    assert (compass["needy_x"], compass["needy_y"]) == pytest.approx((2 ** -0.5, 2 ** -0.5))
    # exit: (2, 4) and (1, 4) are 2 moves from the door (0, 2), (1, 5) is 3: DOWN_LEFT comes before LEFT
    assert (compass["exit_x"], compass["exit_y"]) == pytest.approx((-(2 ** -0.5), 2 ** -0.5))
    # the same planes as without the compass: it only appends
    plain = grid_engine(ROOM, robot_cells=[(1, 5), (4, 1)], human_cells=[(5, 7), (2, 2)])
    assert np.array_equal(LocalObserver(plain)(0), obs[: local_size(5)])
    # robot 1 at (4, 1), 6 moves from the needy human: UP_RIGHT (3, 2) is the first at 5; UP (3, 1) is 3 moves
    # from the door, one less than (4, 1)
    _, g1 = split_local(LocalObserver(engine)(1), 5)
    assert g1[len(LOCAL_GLOBALS):].tolist() == pytest.approx([2 ** -0.5, -(2 ** -0.5), 0.0, -1.0])


def test_compass_is_zero_where_nothing_is_downhill():
    # nobody needy (the only human sees the door), and the robot stands on the cell next to the door
    engine = grid_engine(ROOM, robot_cells=[(1, 1)], human_cells=[(2, 2)], compass=True)
    _, g = split_local(LocalObserver(engine)(0), 5)
    assert g[len(LOCAL_GLOBALS):].tolist()[:2] == [0.0, 0.0]
    assert g[len(LOCAL_GLOBALS):].tolist()[2:] == pytest.approx([0.0, -1.0])   # UP onto the door (0, 1)


def test_physics_compass_points_to_the_lowest_neighbour_of_the_planes():
    env = physics_parallel_env(observation="local", compass=True, window=7, n_humans=25, objective="evacuate")
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(6):
        env.step({a: int(rng.integers(8)) for a in env.agents})
        for agent in env.agents:
            planes, g = split_local(env._observe(agent), 7)
            for plane, (x, y) in ((planes[NEEDY_P], g[8:10]), (planes[DIST_P], g[10:12])):
                lower = [(plane[3 + dr, 3 + dc], (dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
                         if (dr, dc) != (0, 0) and plane[3 + dr, 3 + dc] < plane[3, 3]]
                if not lower:
                    assert (x, y) == (0.0, 0.0)
                    continue
                dr, dc = int(np.rint(y)), int(np.rint(x))               # 0.71 for a diagonal rounds to 1
                assert plane[3 + dr, 3 + dc] == min(value for value, _ in lower)
                assert np.hypot(x, y) == pytest.approx(1.0)
                checked += 1
    assert checked > 10


def test_exit_view_plane_marks_the_cells_that_see_a_door():
    # ROOM's door is (0, 1)-(0, 2); the paper's line of sight from row 1 beyond column 3 crosses the top wall, and
    # the pillar (3, 4) hides (4, 4) and (4, 5)
    engine = grid_engine(ROOM, robot_cells=[(2, 5), (5, 1)], human_cells=[(5, 7)], exit_view=True)
    obs = LocalObserver(engine)(0)
    assert obs.shape == (local_size(5, exit_view=True),) == (local_size(5) + 25,)
    assert local_space(5, exit_view=True).contains(obs)
    assert local_layout(obs.shape[0]) == LocalLayout(5, False, True)
    planes, g = split_local(obs, 5)
    assert planes.shape == (len(LOCAL_CHANNELS) + 1, 5, 5) and g.shape == (len(LOCAL_GLOBALS),)
    view = planes[VIEW_P]  # window rows 0..4, cols 3..7 around (2, 5)
    assert view.tolist() == [[0, 0, 0, 0, 0],   # row 0: walls
                             [1, 0, 0, 0, 0],   # row 1 along the wall: only (1, 3) sees the door
                             [1, 1, 1, 1, 0],   # row 2 sees it, except (2, 7)
                             [1, 0, 1, 1, 1],   # the pillar (3, 4) is wall
                             [1, 0, 0, 1, 0]]   # (4, 4) and (4, 5) behind the pillar, and (4, 7)
    # only appended: the other planes and the globals are those without it
    plain = grid_engine(ROOM, robot_cells=[(2, 5), (5, 1)], human_cells=[(5, 7)])
    plain_planes, plain_g = split_local(LocalObserver(plain)(0), 5)
    assert np.array_equal(planes[:len(LOCAL_CHANNELS)], plain_planes) and np.array_equal(g, plain_g)
    # outside the map: 0
    corner, _ = split_local(LocalObserver(engine)(1), 5)   # robot 1 at (5, 1): rows 3..7, cols -1..3
    assert corner[VIEW_P].tolist() == [[0, 0, 1, 1, 1]] * 3 + [[0] * 5] * 2   # col -1 outside, col 0 and row 6
                                                                          # walls, row 7 outside


def test_every_local_layout_has_its_own_length():
    lengths = {}
    for window in range(5, 64, 2):
        for compass in (False, True):
            for view in (False, True):
                for claim in (False, True):
                    size = local_size(window, compass, view, claim)
                    assert local_layout(size) == LocalLayout(window, compass, view, claim)
                    lengths.setdefault(size, []).append((window, compass, view, claim))
    assert all(len(v) == 1 for v in lengths.values())


def test_claim_plane_deals_each_unattended_human_to_the_nearest_free_robot():
    # vision 1.5: nobody sees the door or a robot two cells away. After a round of standing still the human at
    # (5, 7) follows robot 2 beside it, so robot 2 leads a group and claims nobody; the humans at (2, 6) and
    # (1, 4) follow nobody. (1, 4) is 3 moves from robot 0 at (1, 1) and 4 from robot 1 at (5, 2): robot 0's.
    # (2, 6) is 5 moves from robot 0 and 4 from robot 1 (nearer still, 3, to robot 2, which is not free): robot 1's.
    engine = grid_engine(ROOM, robot_cells=[(1, 1), (5, 2), (5, 6)], human_cells=[(5, 7), (2, 6), (1, 4)],
                         vision=1.5, random_move_prob=0.0, claim=True)
    engine.step_round([STAY, STAY, STAY])
    assert engine.human_follows.tolist() == [2, -1, -1]
    observer = LocalObserver(engine)
    obs = [observer(i) for i in range(3)]
    assert obs[0].shape == (local_size(5, claim=True),) == (local_size(5) + 25 + len(CLAIM_GLOBALS),)
    assert all(local_space(5, claim=True).contains(o) for o in obs)
    assert local_layout(obs[0].shape[0]) == LocalLayout(5, False, False, True)
    planes, g = zip(*(split_local(o, 5) for o in obs))
    assert planes[0].shape == (len(LOCAL_CHANNELS) + 1, 5, 5) and g[0].shape == (len(LOCAL_GLOBALS) + 1,)
    assert [float(x[-1]) for x in g] == pytest.approx([1 / 3, 1 / 3, 0.0])
    scale = 2.0 * 5  # twice the largest exit distance
    # robot 0 at (1, 1): window rows -1..3, cols -1..3; its human (1, 4) is one column right of the window;
    # outside the map and on walls 1 (10 moves here), the doors (0, 1) and (0, 2) are floor
    assert planes[0][CLAIM_P] == pytest.approx(np.array([
        [10, 10, 10, 10, 10],
        [10, 10, 3, 2, 10],
        [10, 10, 3, 2, 1],
        [10, 10, 3, 2, 1],
        [10, 10, 3, 2, 2]]) / scale)
    # robot 1 at (5, 2): window rows 3..7, cols 0..4; its human (2, 6) is 4 moves away, 3 from (3, 3), 2 from (4, 4)
    assert planes[1][CLAIM_P][2, 2] == pytest.approx(4 / scale)
    assert planes[1][CLAIM_P][0, 3] == pytest.approx(3 / scale) and planes[1][CLAIM_P][1, 4] == pytest.approx(2 / scale)
    assert planes[1][CLAIM_P][0, 4] == 1.0                           # the pillar (3, 4)
    assert np.all(planes[2][CLAIM_P] == 1.0)                         # robot 2 leads: no claim
    # the other planes and globals are those without the claim
    plain = grid_engine(ROOM, robot_cells=[(1, 1), (5, 2), (5, 6)], human_cells=[(5, 7), (2, 6), (1, 4)],
                        vision=1.5, random_move_prob=0.0)
    plain.step_round([STAY, STAY, STAY])
    plain_planes, plain_g = split_local(LocalObserver(plain)(0), 5)
    assert np.array_equal(planes[0][:len(LOCAL_CHANNELS)], plain_planes) and np.array_equal(g[0][:-1], plain_g)


@pytest.mark.parametrize("memory", [False, True])
def test_claim_memory_keeps_the_claim_of_a_robot_humans_join(memory):
    # vision 1.5. Before the first round nobody follows anyone: robot 0 at (1, 1) is the nearest free robot to
    # both humans, (2, 1) beside it and (1, 4) 3 moves away (robot 1 at (5, 2) is 4 from it). In that round
    # (2, 1) starts to follow robot 0; (1, 4) sees nobody and stays unattended.
    engine = grid_engine(ROOM, robot_cells=[(1, 1), (5, 2)], human_cells=[(2, 1), (1, 4)], vision=1.5,
                         random_move_prob=0.0, claim=True, claim_memory=memory)
    observer = LocalObserver(engine)
    before = [split_local(observer(i), 5)[1][-1] for i in range(2)]
    assert before == pytest.approx([2 / 2, 0.0])
    engine.step_round([STAY, STAY])
    assert engine.human_follows.tolist() == [0, -1]
    planes, g = zip(*(split_local(observer(i), 5) for i in range(2)))
    keeper, other = (0, 1) if memory else (1, 0)
    assert [float(g[keeper][-1]), float(g[other][-1])] == pytest.approx([1 / 2, 0.0])
    assert np.all(planes[other][CLAIM_P] == 1.0) and np.any(planes[keeper][CLAIM_P] < 1.0)
    # without the memory the same scene is dealt anew to the free robot 1 (robot 0 leads (2, 1))
    fresh = grid_engine(ROOM, robot_cells=[(1, 1), (5, 2)], human_cells=[(2, 1), (1, 4)], vision=1.5,
                        random_move_prob=0.0, claim=True, claim_memory=memory)
    fresh.step_round([STAY, STAY])
    assert [float(split_local(LocalObserver(fresh)(i), 5)[1][-1]) for i in range(2)] == pytest.approx([0.0, 1 / 2])


def test_claim_memory_starts_afresh_each_episode():
    engine = grid_engine(ROOM, robot_cells=[(1, 1), (5, 2)], human_cells=[(2, 1), (1, 4)], vision=1.5,
                         random_move_prob=0.0, claim=True, claim_memory=True)
    observer = LocalObserver(engine)
    observer(0)
    engine.step_round([STAY, STAY])
    engine.step_round([STAY, STAY])
    observer(0)  # robot 0 keeps (1, 4)
    engine.reset(np.random.default_rng(0), robot_cells=[(1, 1), (5, 2)], human_cells=[(2, 1), (1, 4)])
    engine.step_round([STAY, STAY])  # the first observation of this episode: (2, 1) already follows robot 0
    assert [float(split_local(observer(i), 5)[1][-1]) for i in range(2)] == pytest.approx([0.0, 1 / 2])


def test_shepherd_claims_show_the_human_the_shepherd_sends_each_robot_to():
    # vision 1.5, nobody follows anyone. Humans at (1, 4) and (1, 5) are 3 and 4 moves from robot 0 at (1, 1)
    # and 4 and 4 from robot 1 at (5, 2): the deal to the nearest free robot gives robot 0 both and robot 1
    # none; the shepherd claims one human per robot, nearest pairs first: (1, 4) for robot 0, (1, 5) for robot 1.
    cells = dict(robot_cells=[(1, 1), (5, 2)], human_cells=[(1, 4), (1, 5)], vision=1.5, random_move_prob=0.0)
    dealt = LocalObserver(grid_engine(ROOM, claim=True, **cells))
    assert [float(split_local(dealt(i), 5)[1][-1]) for i in range(2)] == pytest.approx([1.0, 0.0])
    engine = grid_engine(ROOM, claim=True, shepherd_claims=True, **cells)
    observer = LocalObserver(engine)
    planes, g = zip(*(split_local(observer(i), 5) for i in range(2)))
    assert [float(x[-1]) for x in g] == pytest.approx([1 / 2, 1 / 2])  # one claimed human of two each
    scale = 2.0 * 5
    assert planes[0][CLAIM_P][2, 2] == pytest.approx(3 / scale) and planes[0][CLAIM_P][1, 3] == pytest.approx(2 / scale)
    assert planes[1][CLAIM_P][2, 2] == pytest.approx(4 / scale) and planes[1][CLAIM_P][1, 3] == pytest.approx(3 / scale)
    # the other planes are those of the deal
    assert np.array_equal(planes[0][:CLAIM_P], split_local(dealt(0), 5)[0][:CLAIM_P])
    # the plane follows the plan of a shepherd that saw the same episode, round by round
    shepherd = ShepherdGuide()
    for _ in range(4):
        shepherd.plan(engine)
        for robot in range(2):
            assert (split_local(observer(robot), 5)[1][-1] > 0) == (robot in shepherd.claims)
        engine.step_round([STAY, STAY])
    # a new episode starts afresh (no claim kept from the last one): as a new observer of the same state sees it
    swapped = dict(cells, robot_cells=[(5, 2), (1, 1)])
    engine.reset(np.random.default_rng(0), robot_cells=swapped["robot_cells"], human_cells=swapped["human_cells"])
    new = LocalObserver(grid_engine(ROOM, claim=True, shepherd_claims=True, **swapped))
    for robot in range(2):
        assert np.array_equal(observer(robot), new(robot))
    # also after a reset that played no round (the round counter does not go back)
    engine.reset(np.random.default_rng(0), robot_cells=cells["robot_cells"], human_cells=cells["human_cells"])
    new = LocalObserver(grid_engine(ROOM, claim=True, shepherd_claims=True, **cells))
    for robot in range(2):
        assert np.array_equal(observer(robot), new(robot))


def test_shepherd_claims_need_the_claim_and_exclude_the_memory():
    with pytest.raises(ConfigError, match=r"'shepherd_claims'.*claim is false; valid: claim = true"):
        ScenarioConfig(observation="local", shepherd_claims=True)
    with pytest.raises(ConfigError, match=r"'shepherd_claims'.*claim_memory is true too.*valid: one of them"):
        ScenarioConfig(observation="local", claim=True, claim_memory=True, shepherd_claims=True)
    with pytest.raises(ConfigError, match=r"'shepherd_claims'.*observation is 'paper'"):
        ScenarioConfig(shepherd_claims=True)


def test_claim_memory_needs_the_claim():
    with pytest.raises(ConfigError, match=r"'claim_memory'.*claim is false; valid: claim = true"):
        ScenarioConfig(observation="local", claim_memory=True)


def test_claim_needs_the_local_observation():
    with pytest.raises(ConfigError, match=r"'claim'.*observation is 'paper'; valid: observation = 'local'"):
        ScenarioConfig(claim=True)


def test_exit_view_needs_the_local_observation():
    with pytest.raises(ConfigError, match=r"'exit_view'.*observation is 'paper'; valid: observation = 'local'"):
        ScenarioConfig(exit_view=True)
    with pytest.raises(ConfigError, match=r"'exit_view': 'yes'; valid: true or false"):
        ScenarioConfig(observation="local", exit_view="yes")


def test_relative_distances_need_the_local_observation():
    with pytest.raises(ConfigError, match=r"'relative_distances'.*observation is 'paper'; valid: observation = 'local'"):
        ScenarioConfig(relative_distances=True)
    with pytest.raises(ConfigError, match=r"'relative_distances': 'no'; valid: true or false"):
        ScenarioConfig(observation="local", relative_distances="no")


def test_compass_needs_the_local_observation():
    with pytest.raises(ConfigError, match=r"'compass'.*observation is 'paper'; valid: observation = 'local'"):
        ScenarioConfig(compass=True)
    with pytest.raises(ConfigError, match=r"'compass': 1; valid: true or false"):
        ScenarioConfig(observation="local", compass=1)


def test_local_window_in_the_middle_and_after_moves():
    engine = grid_engine(ROOM, robot_cells=[(4, 4), (1, 6)], human_cells=[(2, 3), (5, 7)], max_cycles=10)
    planes, _ = planes_and_globals(engine, 0)
    # window rows 2..6, cols 2..6: the pillar at (3, 4) and the bottom wall row
    walls = np.zeros((5, 5))
    walls[1, 2] = 1
    walls[4, :] = 1
    assert np.array_equal(planes[WALL_P], walls)
    assert not planes[EXIT_P].any()
    assert np.argwhere(planes[HUMAN_P]).tolist() == [[0, 1]]
    assert not planes[ROBOT_P].any()                          # robot 1 at (1, 6) is outside the window
    engine.robot_turn(2)                                      # robot 0 moves RIGHT to (4, 5)
    planes, g = planes_and_globals(engine, 0)
    assert planes[WALL_P][1, 1] == 1                          # the pillar, one column further left
    assert g[1] == pytest.approx(1 / 10)                      # one robot turn of max_cycles = 10
    assert g[4] == pytest.approx(5.5 / 9)
    assert (g[6], g[7]) == (1.0, 0.0)                         # heading: right


def test_local_humans_fraction_counts_only_humans_inside():
    rows = ["#E###", "#...#", "#...#", "#####"]
    engine = grid_engine(rows, robot_cells=[(2, 3)], human_cells=[(1, 1), (2, 1)], random_move_prob=0.0)
    _, g = planes_and_globals(engine, 0)
    assert g[0] == 1.0
    engine.robot_turn(8)                  # the round ends: the human beside the door steps out
    assert list(engine.human_inside) == [False, True]
    planes, g = planes_and_globals(engine, 0)
    assert g[0] == 0.5
    assert planes[HUMAN_P].sum() == 1


def test_grid_fast_path_matches_the_raster_of_positions():
    config = ScenarioConfig(n_robots=4, n_humans=30, window=9)
    engine = GridEngine(config)
    engine.reset(np.random.default_rng(3))
    observer = LocalObserver(engine)
    rng = np.random.default_rng(0)
    for _ in range(60):
        if engine.episode_over:
            break
        for robot in range(4):
            observer(robot)                               # (keeps the observer's map current)
            a = np.zeros((5, 9, 9), dtype=np.float32)
            b = np.zeros((5, 9, 9), dtype=np.float32)
            r0, c0 = engine.robot_cell(robot)
            n_codes = observer._planes_from_codes(a, r0, c0)
            n_positions = observer._planes_from_positions(b, robot, r0, c0)
            if engine.robot_inside[robot]:
                assert n_codes == n_positions
                assert np.array_equal(a, b)
        engine.robot_turn(int(rng.integers(9)))


@pytest.mark.parametrize(("kind", "extra"), [("paper", {}), ("paper_ego", {}), ("local", {}),
                                           ("local", {"exit_view": True, "claim": True, "compass": True}),
                                           ("local", {"exit_view": True, "claim": True,
                                                      "relative_distances": True})])
def test_grid_and_physics_observe_the_same_at_reset(kind, extra):
    # both engines draw the same spawn cells from the same seed; at reset every
    # physics body sits at its cell centre, so the rasters must agree exactly
    config = ScenarioConfig(observation=kind, n_humans=15, window=7, **extra)
    grid, physics = GridEngine(config), PhysicsEngine(config)
    for engine in (grid, physics):
        engine.reset(np.random.default_rng(11))
    for robot in range(3):
        assert np.array_equal(make_observer(kind, grid)(robot), make_observer(kind, physics)(robot))


def test_physics_local_planes_are_the_floor_raster_around_the_robot():
    env = physics_parallel_env(observation="local", window=7, n_humans=25)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(6):
        env.step({a: int(rng.integers(8)) for a in env.agents})
    engine = env.engine
    cell = engine.grid_map.cell_size_m
    for robot in range(3):
        if not engine.robot_inside[robot]:
            continue
        planes, g = split_local(env._observe(f"robot_{robot}"), 7)
        own = np.floor(engine.robot_xy[robot] / cell).astype(int)    # (col, row)
        for plane, xy, mask in ((HUMAN_P, engine.human_xy, engine.human_inside),
                                (ROBOT_P, engine.robot_xy, engine.robot_inside & (np.arange(3) != robot))):
            expected = np.zeros((7, 7))
            for x, y in xy[mask]:
                c, r = int(np.floor(x / cell)) - own[0] + 3, int(np.floor(y / cell)) - own[1] + 3
                if 0 <= r < 7 and 0 <= c < 7:
                    expected[r, c] = 1
            assert np.array_equal(planes[plane], expected)
        width, height = engine.grid_map.size_m
        assert g[4:6] == pytest.approx(engine.robot_xy[robot] / (width, height), abs=1e-6)
        assert np.allclose(g[6:8], engine.robot_heading[robot])


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_local_shape_is_the_same_on_maps_of_any_size(tmp_path, mode):
    rows = ["#" * 30] + ["#" + "." * 28 + "#"] * 10 + ["#" * 13 + "EE" + "#" * 15]
    path = tmp_path / "wide.map"
    path.write_text("name: wide\n\n" + "\n".join(rows) + "\n")
    from evac2d.envs.pettingzoo import make_env

    shapes = set()
    for map_name in ("baseline", str(path)):
        env = make_env("parallel", mode, map=map_name, observation="local", window=11)
        observations, _ = env.reset(seed=0)
        assert env.engine.grid_map.shape in {(20, 20), (12, 30)}
        for agent, obs in observations.items():
            assert env.observation_space(agent).contains(obs)
            shapes.add(obs.shape)
        observations, *_ = env.step({a: 4 for a in env.agents})
        shapes.update(o.shape for o in observations.values())
    assert shapes == {(local_size(11),)}


def test_split_local_works_on_batches_and_names_a_wrong_size():
    batch = np.arange(2 * 3 * local_size(5), dtype=np.float32).reshape(2, 3, -1)
    planes, g = split_local(batch, 5)
    assert planes.shape == (2, 3, len(LOCAL_CHANNELS), 5, 5) and g.shape == (2, 3, len(LOCAL_GLOBALS))
    assert planes[1, 2, 0, 0, 0] == batch[1, 2, 0] and g[0, 0, -1] == batch[0, 0, -1]
    with pytest.raises(ValueError, match=r"local_size\(window=7\)"):
        split_local(batch, 7)


def test_unknown_kind_and_continuous_in_grid_mode_are_clear_errors():
    engine = GridEngine(ScenarioConfig())
    engine.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="one of paper, paper_ego, local, continuous"):
        observation_space("egocentric", engine)
    with pytest.raises(ValueError, match="continuous needs the physics mode"):
        observation_space("continuous", engine)


# ---------------------------------------------------------------- paper_ego
@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_paper_stays_the_code_grid_and_paper_ego_marks_only_the_own_cell(mode):
    from evac2d.envs.pettingzoo import make_env

    paper = make_env("parallel", mode, observation="paper")
    ego = make_env("parallel", mode, observation="paper_ego")
    paper_obs, _ = paper.reset(seed=4)
    ego_obs, _ = ego.reset(seed=4)
    assert ego.observation_space("robot_0").high.max() == EGO
    for i, agent in enumerate(ego.possible_agents):
        code_grid = paper.engine.code_grid()
        assert paper_obs[agent].tobytes() == code_grid.tobytes() and paper_obs[agent].dtype == np.uint8
        diff = np.argwhere(ego_obs[agent] != paper_obs[agent])
        assert diff.tolist() == [list(ego.engine.robot_cell(i))]
        assert paper_obs[agent][tuple(diff[0])] == ROBOT and ego_obs[agent][tuple(diff[0])] == EGO
        assert ego.observation_space(agent).contains(ego_obs[agent])
    assert (ego_obs["robot_0"] == HUMAN).sum() == 10


def _split_room_map(tmp_path) -> str:
    """A room whose two robot spawn cells lie in the top and in the bottom half."""
    rows = ["#EE#################"] + ["#..................#"] * 18 + ["#" * 20]
    rows[2] = "#....R.............#"
    rows[17] = "#.............R....#"
    path = tmp_path / "split.map"
    path.write_text("name: split\n\n" + "\n".join(rows) + "\n")
    return str(path)


def _upper_half_goes_up(obs: np.ndarray) -> int:
    """A deterministic shared policy on paper_ego: UP in the upper half of the map, else DOWN."""
    rows = np.argwhere(obs == EGO)[:, 0]
    return 0 if len(rows) and rows[0] < obs.shape[0] // 2 else 4


def test_paper_ego_lets_one_policy_tell_physics_robots_apart(tmp_path):
    torch = pytest.importorskip("torch")
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    map_path = _split_room_map(tmp_path)
    paper = physics_parallel_env(map=map_path, n_robots=2, observation="paper")
    ego = physics_parallel_env(map=map_path, n_robots=2, observation="paper_ego")
    paper_obs, _ = paper.reset(seed=0)
    ego_obs, _ = ego.reset(seed=0)
    assert np.array_equal(paper_obs["robot_0"], paper_obs["robot_1"])      # paper: no way to tell
    assert not np.array_equal(ego_obs["robot_0"], ego_obs["robot_1"])
    actions = {a: _upper_half_goes_up(o) for a, o in ego_obs.items()}
    assert sorted(actions.values()) == [0, 4]
    # a (randomly initialised) SB3 MlpPolicy on the space: different action distributions
    torch.manual_seed(0)
    policy = ActorCriticPolicy(ego.observation_space("robot_0"), spaces.Discrete(9), lambda _: 1e-3)
    with torch.no_grad():
        probs = [policy.get_distribution(policy.obs_to_tensor(ego_obs[a])[0]).distribution.probs
                 for a in ("robot_0", "robot_1")]
    assert not torch.allclose(probs[0], probs[1])
    action, _ = policy.predict(ego_obs["robot_0"], deterministic=True)
    assert ego.action_space("robot_0").contains(int(action))


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_local_observations_fit_the_projects_vec_env_and_buffers(mode):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.policies import ActorCriticPolicy

    from evac2d.training.buffers import LiveSlotReplayBuffer
    from evac2d.training.vec_env import make_vec_env

    venv = make_vec_env(ScenarioConfig(observation="local", window=7, n_humans=6), mode=mode, n_copies=2)
    assert venv.observation_space == local_space(7)
    buffer = LiveSlotReplayBuffer(50, venv.observation_space, venv.action_space, device="cpu", n_envs=venv.num_envs)
    obs = venv.reset()
    assert obs.shape == (6, local_size(7)) and obs.dtype == np.float32
    for _ in range(3):
        actions = np.full(venv.num_envs, 4)
        next_obs, rewards, dones, infos = venv.step(actions)
        buffer.add(obs, next_obs, actions, rewards, dones, infos)
        obs = next_obs
    assert buffer.sample(4).observations.shape == (4, local_size(7))
    policy = ActorCriticPolicy(venv.observation_space, venv.action_space, lambda _: 1e-3)  # MlpPolicy
    actions, _ = policy.predict(obs, deterministic=True)
    assert actions.shape == (6,)


def test_claim_plane_is_the_same_from_the_all_pairs_table_and_from_single_fields(monkeypatch):
    from evac2d.envs import observations

    def run() -> list[np.ndarray]:
        config = ScenarioConfig(map="layout_3", n_robots=3, n_humans=20, window=9, observation="local", claim=True,
                                objective="evacuate")
        engine = GridEngine(config)
        engine.reset(np.random.default_rng(5))
        observer, rng, seen = LocalObserver(engine), np.random.default_rng(1), []
        for turn in range(300):
            seen.append(observer(turn % 3))
            engine.robot_turn(int(rng.integers(9)))
        return seen

    table = run()
    monkeypatch.setattr(observations, "_ALL_PAIRS_MAX", 0)  # every map is "large": one field per cell
    single = run()
    assert all(np.array_equal(a, b) for a, b in zip(table, single))
    claimed = observations.CLAIM_GLOBALS.index("claimed") - len(observations.CLAIM_GLOBALS)
    assert any(o[claimed] > 0 for o in table) and any(o[claimed] == 0 for o in table)
