"""``scripts/shepherd_pace.py``: the team argument, the rounds it measures and the row it prints."""

from __future__ import annotations

import argparse
import importlib.util
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "shepherd_pace.py"


@pytest.fixture(scope="module")
def pace():
    spec = importlib.util.spec_from_file_location("shepherd_pace", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_team_is_robots_by_humans(pace) -> None:
    assert pace.parse_team("3x10") == (3, 10)
    for bad in ("3", "x10", "0x5", "3x", "ax2"):
        with pytest.raises(argparse.ArgumentTypeError, match="ROBOTSxHUMANS"):
            pace.parse_team(bad)


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_every_episode_ends_with_everybody_out_and_its_rounds_are_counted(pace, mode: str) -> None:
    rounds, truncated = pace.last_out_rounds("baseline", 1, 2, mode, 2, 5)
    assert truncated == 0 and len(rounds) == 2
    assert all(r > 0 and float(r).is_integer() for r in rounds)


def test_prints_one_row_per_team_with_the_ratio_of_the_means(pace, capsys: pytest.CaptureFixture) -> None:
    pace.main(["--scenario", "baseline", "--team", "1x2", "--team", "2x2", "--episodes", "2", "--seed", "5"])
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("baseline")]
    assert [row[1] for row in rows] == ["1x2", "2x2"]
    for row in rows:
        grid, physics, ratio = float(row[2]), float(row[4]), float(row[6])
        assert math.isclose(ratio, physics / grid, abs_tol=0.02)
        assert row[7] == "0/0"
    grid_1x2 = pace.last_out_rounds("baseline", 1, 2, "grid", 2, 5)[0]
    assert float(rows[0][2]) == pytest.approx(sum(grid_1x2) / 2, abs=0.05)


def test_rejects_fewer_than_one_episode(pace) -> None:
    with pytest.raises(SystemExit):
        pace.main(["--episodes", "0"])


@pytest.mark.parametrize(("argv", "message"), [
    (["--scenario", "layout_9"], "unknown preset 'layout_9'"),
    (["--scenario", "baseline", "--team", "1x5000"], "n_humans = 5000 does not fit"),
])
def test_a_bad_scenario_or_team_is_one_line(pace, capsys: pytest.CaptureFixture, argv: list[str], message: str) -> None:
    with pytest.raises(SystemExit):
        pace.main([*argv, "--episodes", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert ": error: " in err[-1] and message in err[-1]
    assert not any("Traceback" in line for line in err)
