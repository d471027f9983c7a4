"""``scripts/guide_table.py``: the rows it runs, the table it prints, resuming, and the card it writes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "guide_table.py"


def run_table(out: Path, *extra: str) -> subprocess.CompletedProcess:
    command = [sys.executable, str(SCRIPT), "--mode", "grid", "--out", str(out), "--episodes", "2",
               "--buildings", "2", "--rows", "baseline,generated", "--policy", "shepherd=shepherd",
               "--policy", "guide=guide", *extra]
    return subprocess.run(command, capture_output=True, text=True, check=True, timeout=300)


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("guide_table")
    return out, run_table(out).stdout


def test_runs_every_row_of_every_policy(table: tuple[Path, str]) -> None:
    out, _ = table
    assert sorted(p.name for p in out.glob("*.json")) == [
        "guide__baseline.json", "guide__generated.json", "shepherd__baseline.json", "shepherd__generated.json"]
    baseline = json.loads((out / "shepherd__baseline.json").read_text())
    assert baseline["metrics"]["evacuated_pct"]["n"] == 2
    generated = json.loads((out / "shepherd__generated.json").read_text())
    assert generated["metrics"]["evacuated_pct"]["n"] == 2


def test_prints_one_markdown_row_per_scenario(table: tuple[Path, str]) -> None:
    out, stdout = table
    lines = [line for line in stdout.splitlines() if line.startswith("|")]
    assert lines[0].startswith("| scenario | shepherd: evacuated % / truncated % / last out (rounds)")
    rows = {line.split("|")[1].strip(): line for line in lines[2:]}
    assert set(rows) == {"baseline", "generated"}
    metrics = json.loads((out / "shepherd__baseline.json").read_text())["metrics"]
    assert f"{metrics['evacuated_pct']['mean']:.2f}" in rows["baseline"].split("|")[2]


def test_resumes_without_running_measured_rows_again(table: tuple[Path, str]) -> None:
    out, _ = table
    path = out / "guide__baseline.json"
    before = path.stat().st_mtime_ns
    stdout = run_table(out).stdout
    assert path.stat().st_mtime_ns == before
    assert "guide on baseline" not in stdout  # the progress line of a row that runs


def test_no_run_marks_missing_rows(tmp_path: Path) -> None:
    stdout = run_table(tmp_path, "--no-run").stdout
    assert not list(tmp_path.glob("*.json"))
    assert "| baseline | n/a | n/a |" in stdout


def test_card_gets_the_table_and_keeps_its_other_keys(table: tuple[Path, str], tmp_path: Path) -> None:
    out, _ = table
    card = tmp_path / "card.json"
    card.write_text(json.dumps({"name": "x", "steps": 7}))
    run_table(out, "--no-run", "--card", str(card))
    data = json.loads(card.read_text())
    assert data["name"] == "x" and data["steps"] == 7
    rows = data["evaluation_table"]["rows"]
    assert set(rows) == {"baseline", "generated"}
    assert rows["baseline"]["shepherd"]["policy"] == "shepherd"
    assert data["evaluation_table"]["generated"]["map_seeds"] == [1_000_000, 2_000_000]


def test_a_time_measured_in_one_episode_only_prints_its_mean(tmp_path: Path) -> None:
    metrics = {"evacuated_pct": {"mean": 69.0, "std": 10.0, "ci95": 2.0, "n": 100},
               "truncated": {"mean": 0.99, "std": 0.1, "ci95": 0.02, "n": 100},
               "evac_rounds": {"mean": 309.0, "std": None, "ci95": None, "n": 1}}
    (tmp_path / "one__baseline.json").write_text(json.dumps({"metrics": metrics}))
    command = [sys.executable, str(SCRIPT), "--mode", "grid", "--out", str(tmp_path), "--rows", "baseline",
               "--policy", "one=shepherd", "--no-run"]
    stdout = subprocess.run(command, capture_output=True, text=True, check=True, timeout=60).stdout
    assert "| baseline | 69.00 ± 2.00 / 99.0 / 309.0 (n = 1) |" in stdout
