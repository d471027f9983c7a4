"""``scripts/shepherd_states.py``: the humans' states, the counts it prints and its bad input."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from evac2d.guides.scripted import ShepherdGuide, Task
from evac2d.guides.world import GuideMap, Scene
from tests.conftest import make_map

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "shepherd_states.py"
ROOM = ["#EE#####", "#......#", "#......#", "########"]


@pytest.fixture(scope="module")
def states():
    spec = importlib.util.spec_from_file_location("shepherd_states", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def test_a_humans_state_reads_its_exit_sight_its_robot_and_that_robots_task(states) -> None:
    world = GuideMap(make_map(ROOM))
    guide = ShepherdGuide()
    cells = [1 * world.cols + 1, 1 * world.cols + 2, 2 * world.cols + 5, 2 * world.cols + 6]
    guide.scene = Scene(robot_rc=[world.rc(2 * world.cols + 4)], robot_cell=[2 * world.cols + 4], robot_inside=[True],
                        human_rc=[world.rc(p) for p in cells], human_cell=cells, human_inside=[True] * 4,
                        follows=[-1, 0, -1, 0], sees_exit=[True, True, False, False],
                        exit_distance=[1.0, 1.0, float("inf"), float("inf")])
    guide.tasks = {0: Task("lead")}
    assert [states.human_state(guide, h) for h in range(4)] == [
        states.WALKING, states.HELD, states.ALONE, "led (robot: lead)"]
    guide.tasks = {0: Task("escort")}
    assert states.human_state(guide, 3) == "led (robot: escort)"


def test_a_robot_is_idle_while_needed_only_when_it_parks_or_escorts_and_a_needy_human_waits_unclaimed(states) -> None:
    world = GuideMap(make_map(ROOM))
    guide = ShepherdGuide()
    robots, cells = [1 * world.cols + 3, 2 * world.cols + 3], [2 * world.cols + 5, 2 * world.cols + 6]
    guide.scene = Scene(robot_rc=[world.rc(p) for p in robots], robot_cell=robots, robot_inside=[True, True],
                        human_rc=[world.rc(p) for p in cells], human_cell=cells, human_inside=[True, True],
                        follows=[-1, 0], sees_exit=[False, False], exit_distance=[float("inf")] * 2)
    guide.tasks, guide.claims = {0: Task("lead"), 1: Task("park")}, {}
    assert states.idle_while_needed(guide)  # human 0 needs a robot, robot 1 parks
    guide.tasks = {0: Task("lead"), 1: Task("escort")}
    assert states.idle_while_needed(guide)
    guide.tasks, guide.claims = {0: Task("lead"), 1: Task("fetch", human=0)}, {1: 0}
    assert not states.idle_while_needed(guide)  # claimed: robot 1 fetches it
    guide.tasks, guide.claims = {0: Task("lead"), 1: Task("park")}, {}
    guide.scene.follows = [1, 0]
    assert not states.idle_while_needed(guide)  # it follows robot 1
    guide.scene.follows, guide.scene.sees_exit = [-1, 0], [True, False]
    assert not states.idle_while_needed(guide)  # it sees an exit: it walks out alone


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_every_human_round_is_counted_once(states, mode: str) -> None:
    report = states.measure("baseline", mode, 2, 5)
    assert report.evacuated_pct == 100.0
    assert sum(report.rounds.values()) > 0 and set(report.gain) <= set(report.rounds)
    assert sum(report.lost.values()) <= report.rounds["led (robot: lead)"]
    assert report.plans > 0 and 0 <= report.idle_while_needed <= report.plans
    assert 0 < sum(report.tasks.values()) <= 3 * report.plans  # the baseline's 3 robots, once per round at most


def test_prints_the_shares_of_every_state(states, capsys: pytest.CaptureFixture) -> None:
    states.main(["--scenario", "baseline", "--episodes", "2", "--seed", "5"])
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.startswith("| ") and "%" in line]
    shares = [float(row.split(" | ")[1].rstrip(" %")) for row in rows]
    assert shares and sum(shares) == pytest.approx(100.0, abs=0.1 * len(shares))
    robot_line = next(line for line in out if line.startswith("robot-rounds per task: "))
    task_shares = [float(part.split()[-2]) for part in robot_line.split(": ", 1)[1].split(", ")]
    assert sum(task_shares) == pytest.approx(100.0, abs=0.1 * len(task_shares))
    assert any(line.startswith("rounds in which a robot parks or escorts") for line in out)


@pytest.mark.parametrize(("argv", "message"), [
    (["--scenario", "layout_9"], "unknown preset 'layout_9'"),
    (["--episodes", "0"], "--episodes 0: at least 1"),
])
def test_a_bad_scenario_or_count_is_one_line(states, capsys: pytest.CaptureFixture, argv: list[str],
                                             message: str) -> None:
    with pytest.raises(SystemExit):
        states.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert ": error: " in err[-1] and message in err[-1]
    assert not any("Traceback" in line for line in err)
