"""The scripted shepherd: it evacuates a small room in both modes, claims are unique, no wall steps, determinism."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from evac2d.config import ScenarioConfig
from evac2d.engines.base import EMPTY, EXIT, STAY
from evac2d.engines.grid import GridEngine
from evac2d.engines.physics import PhysicsEngine
from evac2d.eval.metrics import episode_metrics
from evac2d.eval.policies import load_policy
from evac2d.geometry import MAX_TABLE_CELLS
from evac2d.guides import scripted as guides_module
from evac2d.guides.scripted import ScriptedGuide, ShepherdGuide, Task
from evac2d.guides.world import GuideMap, Scene
from evac2d.maps import HUMAN, ROBOT, WALL, load_map
from tests.conftest import make_map

# A room split by a wall with a two-cell passage: nobody below the wall sees the door.
ROOM = [
    "#EE###########",
    "#............#",
    "#............#",
    "#######..#####",
    "#............#",
    "#............#",
    "#............#",
    "#............#",
    "##############",
]


def room_config(**fields) -> ScenarioConfig:
    values = {"n_robots": 2, "n_humans": 5, "objective": "evacuate", "max_cycles": 600}
    values.update(fields)
    return ScenarioConfig.from_dict(values)


def play(engine, policy, seed: int, on_plan=None) -> list[int]:
    """Play one episode of ``policy``; returns every action taken. ``on_plan(engine)`` runs after each act."""
    engine.reset(np.random.default_rng(seed))
    policy.reset()
    actions = []
    while not engine.episode_over:
        if engine.mode == "grid":
            action = policy.act(None, engine.current_robot, engine)
            actions.append(action)
            if on_plan:
                on_plan(engine, action)
            engine.robot_turn(action)
        else:
            step = [policy.act(None, i, engine) if inside else None for i, inside in enumerate(engine.robot_inside)]
            actions += [a for a in step if a is not None]
            if on_plan:
                on_plan(engine, step)
            engine.step_round(step)
    return actions


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_shepherd_evacuates_a_small_room(mode):
    grid_map = make_map(ROOM)
    engine_cls = GridEngine if mode == "grid" else PhysicsEngine
    engine = engine_cls(room_config(), grid_map)
    guide = ShepherdGuide()
    for seed in range(3):
        play(engine, guide, seed)
        metrics = episode_metrics(engine)
        assert metrics.evacuated_pct == 100.0, f"{mode} seed {seed}: {metrics}"
        assert not engine.truncated


def test_scripted_guide_alone_strands_the_humans_behind_the_wall():
    # the baseline the shepherd improves on: robots that walk straight out leave the needy behind
    engine = GridEngine(room_config(), make_map(ROOM))
    play(engine, ScriptedGuide(), 0)
    assert episode_metrics(engine).humans_stranded > 0


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_claims_are_unique_and_only_for_humans_who_need_a_robot(mode):
    config = ScenarioConfig.from_dict({"map": "layout_3", "objective": "evacuate", "n_humans": 15,
                                       "max_cycles": 300})
    engine = GridEngine(config) if mode == "grid" else PhysicsEngine(config)
    guide = ShepherdGuide()
    seen_claims = 0

    def check(_engine, _action) -> None:
        nonlocal seen_claims
        claimed = list(guide.claims.values())
        assert len(claimed) == len(set(claimed)), guide.claims
        scene = guide.scene
        for robot, human in guide.claims.items():
            assert scene.robot_inside[robot] and scene.human_inside[human]
            assert not scene.sees_exit[human] and scene.follows[human] < 0
            task = guide.tasks[robot]
            assert task.mode == "yield" or (task.mode == "fetch" and task.human == human)  # yield: for a round
        seen_claims += len(claimed)

    for seed in range(2):
        play(engine, guide, seed, on_plan=check)
    assert seen_claims > 0  # the check saw robots fetching


def test_grid_shepherd_never_steps_into_a_wall_a_body_or_a_door_it_does_not_mean_to_leave_by():
    for name in ("layout_1", "layout_3", "layout_5"):
        engine = GridEngine(ScenarioConfig.from_dict({"map": name, "objective": "evacuate", "max_cycles": 400}))
        guide = ShepherdGuide()

        def check(engine: GridEngine, action: int) -> None:
            if action == STAY:
                return
            i = engine.current_robot
            r, c = engine.robot_cell(i)
            dr, dc = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))[action]
            code = engine.code_grid()[r + dr, c + dc]
            assert code in (EMPTY, EXIT), f"{name}: robot {i} at {(r, c)} action {action} onto code {code}"
            if code == EXIT:
                assert guide.tasks[i].mode == "leave"

        for seed in range(3):
            play(engine, guide, seed, on_plan=check)


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_shepherd_is_deterministic(mode):
    config = ScenarioConfig.from_dict({"map": "layout_3", "objective": "evacuate", "max_cycles": 240})
    runs = []
    for _ in range(2):
        engine = GridEngine(config) if mode == "grid" else PhysicsEngine(config)
        runs.append(play(engine, ShepherdGuide(), 7))
    assert runs[0] == runs[1]
    # one instance over two episodes acts as two fresh ones (reset() forgets the episode)
    engine = GridEngine(config) if mode == "grid" else PhysicsEngine(config)
    guide = ShepherdGuide()
    play(engine, guide, 3)
    assert play(engine, guide, 7) == runs[0]


def test_paper_objective_robots_leave_once_nobody_needs_them():
    # the paper's episode ends with the last robot out: humans who see the door may still be walking to it
    # then (evacuated_pct below 100), but nobody who needs a robot is left behind
    for seed in range(4):
        engine = GridEngine(room_config(objective="paper", max_cycles=900), make_map(ROOM))
        play(engine, ShepherdGuide(), seed)
        assert engine.all_robots_exited and not engine.truncated, seed
        assert episode_metrics(engine).exited_paper_pct == 100.0, seed


def test_map_tables_are_cached_by_layout_not_by_object():
    guide = ShepherdGuide()
    first, again = load_map("layout_1"), load_map("layout_1")
    assert first is not again
    assert guide.guide_map(first) is guide.guide_map(again)
    moved_door = first.with_exits((((0, 5), (0, 6)),))
    assert guide.guide_map(moved_door) is not guide.guide_map(first)


def test_spots_stay_out_of_the_door_lanes():
    world = GuideMap(load_map("baseline"))
    assert world.lane[1 * 20 + 1] and world.lane[3 * 20 + 2] and not world.lane[1 * 20 + 3]
    for mode in ("grid", "physics"):
        for spots, queue in world.spots[mode]:
            assert spots and not any(world.lane[q] for q in spots + queue)
    assert world.spots["grid"][0][0][0] == 1 * 20 + 3  # beside the door, within 2 cells of it


def test_physics_paths_never_squeeze_diagonally_between_walls():
    world = GuideMap(make_map(["#E##E#", "#.#..#", "##...#", "######"]))  # each part has its own door
    cell = 1 * 6 + 1
    grid_steps = {q for _, q, _ in world.moves["grid"][cell]}
    physics_steps = {q for _, q, _ in world.moves["physics"][cell]}
    assert 2 * 6 + 2 in grid_steps  # the paper lets a robot through the diagonal gap
    assert 2 * 6 + 2 not in physics_steps  # a body does not fit


def test_clearance_is_the_distance_to_the_nearest_wall_cell_or_the_outside_capped_at_two():
    world = GuideMap(make_map(["#####E##", "#......#", "#......#", "#..#...#", "#......#",
                               "#......#", "#......#", "########"]))  # a pillar at (3, 3)
    assert world.clearance((1.5, 1.5)) == pytest.approx(0.5)  # the middle of a cell beside the corner
    assert world.clearance((3.5, 2.8)) == pytest.approx(0.2)  # 0.2 cells left of the pillar
    assert world.clearance((4.5, 4.5)) == pytest.approx(math.hypot(0.5, 0.5))  # diagonal to the pillar's corner
    assert world.clearance((6.2, 5.5)) == pytest.approx(0.8)  # the bottom wall, row 7
    assert world.clearance((-0.5, 3.5)) == 0.0  # outside the map
    open_floor = GuideMap(make_map(["####E####"] + ["#" + "." * 7 + "#"] * 7 + ["#" * 9]))
    assert open_floor.clearance((4.5, 4.5)) == 2.0  # the cap: no wall within two rings


def test_shepherd_plans_on_a_hall_larger_than_any_quadratic_table():
    # 78 x 58 = 4524 free cells: more than visibility_table accepts (MAX_TABLE_CELLS), so the map tables must not
    # build one; the line of sight is computed pair by pair, as the engines do.
    rows = ["#E" + "#" * 78] + ["#" + "." * 78 + "#"] * 58 + ["#" * 80]
    rows[30] = "#" + "." * 9 + "#" + "." * 68 + "#"  # a pillar at (30, 10)
    grid_map = make_map(rows)
    assert int((~grid_map.walls).sum()) > MAX_TABLE_CELLS
    world = GuideMap(grid_map)
    assert world.sees(1 * 80 + 1, 58 * 80 + 78)  # corner to corner
    assert not world.sees(30 * 80 + 8, 30 * 80 + 12)  # through the pillar
    assert not world.sees(0, 1 * 80 + 1)  # a wall cell sees nothing
    engine = GridEngine(room_config(max_cycles=30), grid_map)
    actions = play(engine, ShepherdGuide(), 0)
    assert len(actions) == 30 and any(a != STAY for a in actions)


def test_load_policy_names_the_scripted_guides():
    assert isinstance(load_policy("shepherd"), ShepherdGuide)
    assert load_policy("shepherd").name == "shepherd"
    assert isinstance(load_policy("guide"), ScriptedGuide)
    assert isinstance(load_policy("scripted"), ScriptedGuide)


def test_shepherd_through_the_cli(capsys):
    from evac2d.cli import main

    assert main(["evaluate", "--policy", "shepherd", "--set", "objective=evacuate", "--episodes", "2",
                 "--quiet", "--json"]) == 0
    assert '"evacuated_pct"' in capsys.readouterr().out


# Two rooms joined by a two-cell passage; the robots stand above it, the needy humans below.
WIDE = [
    "#EE################",
    "#.................#",
    "#.................#",
    "########..#########",
    "#.................#",
    "#.................#",
    "#.................#",
    "###################",
]


def hand_scene(world: GuideMap, robots: list[tuple[int, int]], humans: list[tuple[int, int]],
               follows: list[int]) -> Scene:
    """A grid :class:`Scene` with robots and humans on the given cells, nobody seeing an exit."""
    robot_cell = [r * world.cols + c for r, c in robots]
    human_cell = [r * world.cols + c for r, c in humans]
    return Scene(robot_rc=[world.rc(p) for p in robot_cell], robot_cell=robot_cell, robot_inside=[True] * len(robots),
                 human_rc=[world.rc(p) for p in human_cell], human_cell=human_cell,
                 human_inside=[True] * len(humans), follows=follows, sees_exit=[False] * len(humans),
                 exit_distance=[math.inf] * len(humans))


def hand_codes(world: GuideMap, scene: Scene) -> list[int]:
    """The code grid of a hand-built scene."""
    codes = [WALL if wall else EMPTY for wall in world.wall]
    for p in world.exit_cells:
        codes[p] = EXIT
    for p in scene.human_cell:
        codes[p] = HUMAN
    for p in scene.robot_cell:
        codes[p] = ROBOT
    return codes


def test_a_human_drawn_away_for_a_moment_stays_with_the_robot_leading_it():
    world = GuideMap(make_map(WIDE))
    vision = room_config().vision
    # human 0 followed robot 0, which leads it; robot 1 passes by and draws it this round
    guide = ShepherdGuide()
    guide._guides = {0: 0}
    guide.tasks = {0: Task("lead"), 1: Task("fetch")}
    scene = hand_scene(world, [(1, 5), (2, 9)], [(2, 7)], follows=[1])
    guide._assign_guides(world, vision, scene)
    assert scene.guide == [0] and scene.follows == [1]
    assert 0 not in scene.pulls(0, 2.0) and 0 in scene.pulls(1, 2.0)  # its leader draws it back, the other does not
    # a leader out of sight (behind the wall) or not leading any more lets it go
    for leader_cell, task in (((5, 3), "lead"), ((1, 5), "fetch")):
        guide._guides = {0: 0}
        guide.tasks = {0: Task(task), 1: Task("fetch")}
        scene = hand_scene(world, [leader_cell, (2, 9)], [(2, 7)], follows=[1])
        guide._assign_guides(world, vision, scene)
        assert scene.guide == [1], (leader_cell, task)


def test_robots_fetch_from_different_clusters():
    # robot 0 is nearest to the left pair; robot 1 is nearer to the left pair than to the lone human on
    # the right, but robot 0 collects the pair on its way back, so robot 1 fetches the lone one
    world_map = make_map(WIDE)
    guide = ShepherdGuide()
    world = guide.guide_map(world_map)
    scene = hand_scene(world, [(1, 8), (1, 9)], [(5, 3), (5, 5), (5, 16)], follows=[-1, -1, -1])
    guide._plan(SimpleNamespace(mode="grid", config=room_config(n_humans=3)), world, scene)
    assert guide.claims[0] in (0, 1) and guide.claims[1] == 2, guide.claims
    assert {guide.tasks[0].mode, guide.tasks[1].mode} == {"fetch"}


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_a_robot_fetches_the_human_deep_inside_first(monkeypatch, mode):
    # the robot above the passage: one needy human just below it, one at the far end of the lower room;
    # it fetches the far one first (the near one is on its way back), plain nearest pairs would take the near one
    world_map = make_map(WIDE)
    engine = SimpleNamespace(mode=mode, config=room_config(n_humans=2))
    for weight, claimed in ((None, 1), (0.0, 0)):
        if weight is not None:
            monkeypatch.setattr(guides_module, "FAR_WEIGHT", weight)
        guide = ShepherdGuide()
        world = guide.guide_map(world_map)
        scene = hand_scene(world, [(2, 9)], [(4, 9), (6, 16)], follows=[-1, -1])
        guide._plan(engine, world, scene)
        assert guide.claims == {0: claimed}, (weight, guide.claims)


@pytest.mark.parametrize("engine_mode", ["grid", "physics"])
def test_a_fetching_robot_that_humans_join_on_the_way_keeps_its_claim(monkeypatch, engine_mode):
    # robot 0 went below the passage to fetch human 1 at the far end of the lower room; human 0 joined it on the
    # way. It goes on to human 1 (KEEP_FETCHING); otherwise a robot with a group claims only humans
    # near it and not deeper inside, so it would turn back with human 0 and leave human 1 for another trip
    world_map = make_map(WIDE)
    engine = SimpleNamespace(mode=engine_mode, config=room_config(n_robots=1, n_humans=2))
    for keep, mode in ((None, "fetch"), (False, "lead")):
        if keep is not None:
            monkeypatch.setattr(guides_module, "KEEP_FETCHING", keep)
        guide = ShepherdGuide()
        world = guide.guide_map(world_map)
        guide.claims = {0: 1}
        guide.tasks = {0: Task("fetch", (6 * world.cols + 17,), 1)}
        scene = hand_scene(world, [(4, 8)], [(4, 10), (6, 17)], follows=[0, -1])
        guide._plan(engine, world, scene)
        assert guide.tasks[0].mode == mode and guide.tasks[0].dependents == [0], (keep, guide.tasks)
        assert guide.claims == ({0: 1} if mode == "fetch" else {}), (keep, guide.claims)


def test_grid_robots_idle_beyond_the_first_leave():
    # one needy human below the wall, three robots above it: one fetches, one parks, the third leaves
    # (IDLE_ROBOTS); with nobody needy, one robot parks beside the door and the others leave
    world_map = make_map(WIDE)
    engine = SimpleNamespace(mode="grid", config=room_config(n_robots=3, n_humans=1))
    guide = ShepherdGuide()
    world = guide.guide_map(world_map)
    scene = hand_scene(world, [(1, 5), (1, 9), (1, 13)], [(6, 3)], follows=[-1])
    guide._plan(engine, world, scene)
    modes = [guide.tasks[i].mode for i in range(3)]
    assert sorted(modes) == ["fetch", "leave", "park"], modes
    idle = [i for i in range(3) if modes[i] != "fetch"]
    assert modes[idle[0]] == "park" and modes[idle[1]] == "leave", modes
    assert guides_module.IDLE_ROBOTS["grid"] == 1
    guide = ShepherdGuide()
    scene = hand_scene(world, [(1, 5), (1, 9), (1, 13)], [], follows=[])
    guide._plan(engine, world, scene)
    assert [guide.tasks[i].mode for i in range(3)] == ["park", "leave", "leave"], guide.tasks
    # the one that parks is the one nearest an exit, whatever its index (a robot sees that in its window)
    guide = ShepherdGuide()
    scene = hand_scene(world, [(1, 13), (1, 17), (1, 4)], [], follows=[])
    guide._plan(engine, world, scene)
    assert [guide.tasks[i].mode for i in range(3)] == ["leave", "leave", "park"], guide.tasks


def test_a_grid_robot_fetching_does_not_wait_for_followers_falling_out_of_sight(monkeypatch):
    # robot 0 stands above the passage on its way down to human 1; its follower (human 0) is off to the side in the
    # upper room. Stepping into the passage loses sight of the follower: in the grid the robot steps in anyway
    # (FETCH_WAITS; the follower stays where it is and is collected on the way back), a waiting one does not
    world_map = make_map(WIDE)
    config = room_config(n_robots=1, n_humans=2)
    for waits in (False, True):
        monkeypatch.setitem(guides_module.FETCH_WAITS, "grid", waits)
        guide = ShepherdGuide()
        world = guide.guide_map(world_map)
        scene = hand_scene(world, [(2, 9)], [(2, 3), (6, 16)], follows=[0, -1])
        codes = hand_codes(world, scene)
        engine = SimpleNamespace(mode="grid", config=config)
        task = Task("fetch", (scene.human_cell[1],), 1, [0])
        action, cell = guide._choose_move(engine, world, scene, 0, task, codes, "grid")
        assert (cell // world.cols == 3) == (not waits), (waits, action, divmod(cell, world.cols))


def test_a_grid_robot_leading_collects_only_humans_close_to_it(monkeypatch):
    # robot 0 leads human 0 out of the lower room; needy human 1 stands 2 or 4 cells nearer the passage. A leading
    # robot claims it only within COLLECT_RADIUS (grid 3 cells): it turns aside for the near one only
    world_map = make_map(WIDE)
    engine = SimpleNamespace(mode="grid", config=room_config(n_robots=1, n_humans=2))
    assert guides_module.COLLECT_RADIUS["grid"] == 3.0
    for radius, column, claimed in ((3.0, 12, True), (3.0, 10, False), (6.0, 10, True)):
        monkeypatch.setitem(guides_module.COLLECT_RADIUS, "grid", radius)
        guide = ShepherdGuide()
        world = guide.guide_map(world_map)
        scene = hand_scene(world, [(5, 14)], [(6, 14), (5, column)], follows=[0, -1])
        guide._plan(engine, world, scene)
        assert (guide.claims == {0: 1}) == claimed, (radius, column, guide.claims)
        assert guide.tasks[0].mode == ("fetch" if claimed else "lead"), (radius, column, guide.tasks)


# A one-cell passage between two rooms; nobody in the lower room sees the door.
PASSAGE = [
    "#EE#######",
    "#........#",
    "#........#",
    "#........#",
    "#........#",
    "#........#",
    "####.#####",
    "####.#####",
    "#........#",
    "#........#",
    "##########",
]


@pytest.mark.parametrize("passes", [False, True])
def test_a_physics_robot_pushes_its_own_follower_through_a_passage_only_with_pass_followers(monkeypatch, passes):
    # robot 0 leads human 0 out of the lower room; the human stands in the one-cell passage, the robot's only way
    # up. Without PASS_FOLLOWERS no move gets the robot nearer the door; with it the robot drives onto its cell
    monkeypatch.setitem(guides_module.PASS_FOLLOWERS, "physics", passes)
    guide = ShepherdGuide()
    world = guide.guide_map(make_map(PASSAGE))
    scene = hand_scene(world, [(8, 4)], [(7, 4)], follows=[0])
    scene.guide = [0]
    engine = SimpleNamespace(mode="physics", config=room_config(n_robots=1, n_humans=1))
    task = Task("lead", world.exit_cells, -1, [0])
    _, cell = guide._choose_move(engine, world, scene, 0, task, hand_codes(world, scene), "physics")
    assert (cell == scene.human_cell[0]) == passes, divmod(cell, world.cols)
    out = world.field("physics", world.exit_cells, lanes=False)
    assert (out[cell] < out[scene.robot_cell[0]]) == passes


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_a_leading_robot_pacing_beside_a_passage_counts_as_stalled_in_physics(mode):
    # robot 0 leads human 0 and steps back and forth between two cells of the lower room at the same walking
    # distance from the door. The grid counts a round stalled only when the robot keeps its cell; physics
    # (STALL_BY_PROGRESS) in every round it gets no nearer the door, so after STALL_LIMIT rounds it stops waiting
    guide = ShepherdGuide()
    world = guide.guide_map(make_map(PASSAGE))
    engine = SimpleNamespace(mode=mode, config=room_config(n_robots=1, n_humans=1))
    out = world.field("grid" if mode == "grid" else "physics", world.exit_cells, lanes=False)
    left, right = 8 * world.cols + 3, 8 * world.cols + 5
    assert out[left] == out[right]
    stalls = []
    for k in range(6):
        scene = hand_scene(world, [divmod((left, right)[k % 2], world.cols)], [(9, 4)], follows=[0])
        guide._plan(engine, world, scene)
        assert guide.tasks[0].mode == "lead"
        stalls.append(guide._stall[0])
    assert stalls == ([0] * 6 if mode == "grid" else [0, 1, 2, 3, 4, 5])


@pytest.mark.parametrize("no_crossing", [False, True])
def test_a_physics_robot_does_not_claim_a_human_behind_another_robots_group(monkeypatch, no_crossing):
    # robot 1 leads human 1 up through the passage; robot 0 waits above, and the needy human 0 is at the far end
    # of the lower room. Walking to it robot 0 would meet human 1 on the way (the nearest robot in sight takes a
    # follower with it), so with NO_CROSSING it claims nobody until the group is out; robot 1 has a group and
    # collects only humans near it
    monkeypatch.setitem(guides_module.NO_CROSSING, "physics", no_crossing)
    guide = ShepherdGuide()
    world = guide.guide_map(make_map(WIDE))
    scene = hand_scene(world, [(1, 3), (4, 9)], [(6, 16), (5, 11)], follows=[-1, 1])
    guide._plan(SimpleNamespace(mode="physics", config=room_config(n_humans=2)), world, scene)
    assert guide.claims == ({} if no_crossing else {0: 0}), guide.claims
    assert guide.tasks[1].mode == "lead" and guide.tasks[1].dependents == [1]
    assert guide.tasks[0].mode == ("park" if no_crossing else "fetch")
    # once the group has passed it (human 1 nearer the door than robot 0) it goes
    scene = hand_scene(world, [(2, 8), (1, 3)], [(6, 16), (1, 5)], follows=[-1, 1])
    guide._plan(SimpleNamespace(mode="physics", config=room_config(n_humans=2)), world, scene)
    assert guide.claims == {0: 0}, guide.claims


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_an_idle_physics_robot_walks_behind_the_fetching_one(mode):
    # one needy human at the far end of the lower room: robot 0 (nearer) fetches it; robot 1 has nothing to do.
    # In physics it escorts robot 0 (ESCORT: it walks toward it and waits within APPROACH cells in sight); in the
    # grid it parks (or leaves, IDLE_ROBOTS)
    guide = ShepherdGuide()
    world = guide.guide_map(make_map(WIDE))
    engine = SimpleNamespace(mode=mode, config=room_config(n_humans=1))
    scene = hand_scene(world, [(2, 9), (1, 3)], [(6, 16)], follows=[-1])
    guide._plan(engine, world, scene)
    assert guide.claims == {0: 0} and guide.tasks[0].mode == "fetch"
    if mode == "grid":
        assert guide.tasks[1].mode in ("park", "leave")
        return
    assert guide.tasks[1].mode == "escort" and guide.tasks[1].targets == (scene.robot_cell[0],)
    connectivity = "physics"
    to_fetcher = world.field(connectivity, (scene.robot_cell[0],))
    _, cell = guide._choose_move(engine, world, scene, 1, guide.tasks[1], hand_codes(world, scene), connectivity)
    assert to_fetcher[cell] < to_fetcher[scene.robot_cell[1]]
    # within APPROACH cells of the fetcher and in sight: it waits there
    scene = hand_scene(world, [(2, 9), (2, 7)], [(6, 16)], follows=[-1])
    guide._plan(engine, world, scene)
    assert guide.tasks[1].mode == "escort"
    _, cell = guide._choose_move(engine, world, scene, 1, guide.tasks[1], hand_codes(world, scene), connectivity)
    assert cell == scene.robot_cell[1]
