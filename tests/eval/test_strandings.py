"""Why people were left inside: the causes of truncated episodes (evac2d.eval.strandings)."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import pytest

from evac2d.config import resolve_scenario
from evac2d.eval.evaluate import evaluate
from evac2d.eval.strandings import CAUSES, IDLE_CELLS, evaluate_strandings, format_strandings, stranding_cause
from evac2d.guides.scripted import ScriptedGuide
from evac2d.guides.world import GuideMap, Scene
from tests.conftest import make_map

ROOM = [
    "#E########",
    "#........#",
    "#........#",
    "#........#",
    "#........#",
    "#........#",
    "##########",
]


def scene(world: GuideMap, robots: list[tuple[int, int]], humans: list[tuple[int, int]], follows: list[int],
          sees_exit: list[bool] | None = None, inside: list[bool] | None = None) -> Scene:
    """A grid scene on hand-picked cells."""
    robot_cell = [r * world.cols + c for r, c in robots]
    human_cell = [r * world.cols + c for r, c in humans]
    sees = sees_exit or [False] * len(humans)
    return Scene(robot_rc=[world.rc(p) for p in robot_cell], robot_cell=robot_cell, robot_inside=[True] * len(robots),
                 human_rc=[world.rc(p) for p in human_cell], human_cell=human_cell,
                 human_inside=inside or [True] * len(humans), follows=follows, sees_exit=sees,
                 exit_distance=[1.0 if s else math.inf for s in sees])


@pytest.fixture
def world() -> GuideMap:
    return GuideMap(make_map(ROOM))


def test_nobody_left_has_no_cause(world):
    assert stranding_cause([scene(world, [(1, 1)], [(5, 8)], [-1], inside=[False])], world, "grid") is None


def test_a_human_who_sees_an_exit_comes_first(world):
    last = scene(world, [(1, 2)], [(1, 3), (5, 8)], [0, -1], sees_exit=[True, False])
    assert stranding_cause([last], world, "grid") == CAUSES[0] == "sees an exit"


def test_a_follower_held_near_the_door_and_one_led_from_far(world):
    near = scene(world, [(1, 2)], [(2, 2)], [0])  # 2 cells of walking from the exit (0, 1)
    far = scene(world, [(5, 6)], [(5, 8)], [0])  # 7 cells
    assert stranding_cause([near], world, "grid") == "follows a robot near an exit"
    assert stranding_cause([far], world, "grid") == "follows a robot"


def test_unattended_humans_with_idle_or_moving_robots(world):
    still = [scene(world, [(1, 2)], [(5, 8)], [-1]) for _ in range(10)]
    # the robot wanders over IDLE_CELLS - 1 cells: still idle
    wander = [scene(world, [(1, 2 + k % (IDLE_CELLS - 1))], [(5, 8)], [-1]) for k in range(10)]
    walking = [scene(world, [(1, 1 + k)], [(5, 8)], [-1]) for k in range(IDLE_CELLS)]
    assert stranding_cause(still, world, "grid") == "unattended, robots idle"
    assert stranding_cause(wander, world, "grid") == "unattended, robots idle"
    assert stranding_cause(walking, world, "grid") == "unattended, robots moving"


def test_format_counts_the_causes_most_frequent_first():
    text = format_strandings([None, CAUSES[2], CAUSES[4], CAUSES[2], None], seed=10)
    lines = text.splitlines()
    assert lines[0] == "why people were left inside: 3 of 5 episodes truncated"
    assert lines[1].split()[:1] == ["2"] and "follows a robot (seeds 11, 13)" in lines[1]
    assert "unattended, robots idle (seeds 12)" in lines[2]


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_the_walk_to_the_exit_leaves_the_humans_it_never_fetches(mode):
    """The straight-to-the-exit guide on layout_1 leaves people behind: same metrics as evaluate, a cause each."""
    config = dataclasses.replace(resolve_scenario("layout_1"), objective="evacuate", max_cycles=90)
    metrics, causes = evaluate_strandings(ScriptedGuide(), config, mode, episodes=2, seed=3)
    same = evaluate("guide", config, mode, 2, 3)
    assert [json.dumps(m.as_dict()) for m in metrics] == [json.dumps(m.as_dict()) for m in same]  # NaN-safe
    assert [c is None for c in causes] == [not m.truncated for m in metrics]
    assert all(c in CAUSES for c in causes if c is not None)
    assert any(c is not None for c in causes)


def test_the_cli_prints_the_causes(tmp_path):
    command = [sys.executable, "-m", "evac2d.cli", "evaluate", "--policy", "guide", "--scenario", "layout_1",
               "--set", "objective=evacuate", "--max-cycles", "60", "--episodes", "2", "--quiet", "--why"]
    text = subprocess.run(command, capture_output=True, text=True, check=True).stdout
    assert "why people were left inside: 2 of 2 episodes truncated" in text
    summary = json.loads(subprocess.run(command + ["--json"], capture_output=True, text=True, check=True).stdout)
    assert sum(summary["why"].values()) == 2 and set(summary["why"]) <= set(CAUSES)
