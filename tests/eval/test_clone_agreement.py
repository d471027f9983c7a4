"""``scripts/clone_agreement.py``: a learned guide's actions against the shepherd's, and its bad input."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "clone_agreement.py"
ROOT = SCRIPT.parents[1]


@pytest.fixture(scope="module")
def agreement():
    spec = importlib.util.spec_from_file_location("clone_agreement", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


@pytest.mark.parametrize("mode", ["grid", "physics"])
def test_the_shepherd_agrees_with_itself_on_every_turn(agreement, mode: str) -> None:
    report = agreement.measure("shepherd", "baseline", mode, 2, 5)
    assert report.evacuated_pct == 100.0
    assert sum(report.turns.values()) > 0
    assert report.agree == report.turns
    assert report.policy_stays == report.shepherd_stays


def test_the_straight_to_the_exit_guide_disagrees_where_the_shepherd_fetches(agreement) -> None:
    report = agreement.measure("guide", "layout_3", "grid", 2, 5)
    fetch = report.turns["fetch"] + report.turns["fetch, followed"]
    assert fetch > 0
    assert report.agree["fetch"] + report.agree["fetch, followed"] < fetch
    assert all(0 <= report.agree[t] <= n and 0 <= report.policy_stays[t] <= n for t, n in report.turns.items())


def test_reads_the_local_settings_from_a_learned_policy(agreement) -> None:
    from evac2d.eval.policies import load_policy

    config = agreement.scenario_for(load_policy(ROOT / "policies" / "evacuate_grid.zip"), "layout_1")
    assert (config.observation, config.window, config.exit_view, config.claim, config.objective) == (
        "local", 15, True, True, "evacuate")


def test_prints_a_row_per_task(agreement, capsys: pytest.CaptureFixture) -> None:
    agreement.main(["--policy", "guide", "--scenario", "baseline", "--episodes", "1", "--seed", "3"])
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.startswith("| ") and "%" in line]
    shares = [float(row.split(" | ")[1].rstrip(" %")) for row in rows]
    assert shares and sum(shares) == pytest.approx(100.0, abs=0.1 * len(shares))
    assert out[-1].startswith("all turns: same action ")


@pytest.mark.parametrize(("argv", "message"), [
    (["--policy", "guide", "--scenario", "layout_9"], "unknown preset 'layout_9'"),
    (["--policy", "guide", "--episodes", "0"], "--episodes 0: at least 1"),
    (["--policy", "nowhere.zip"], "nowhere.zip"),
])
def test_a_bad_policy_scenario_or_count_is_one_line(agreement, capsys: pytest.CaptureFixture, argv: list[str],
                                                    message: str) -> None:
    with pytest.raises(SystemExit):
        agreement.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert ": error: " in err[-1] and message in err[-1]
    assert not any("Traceback" in line for line in err)
