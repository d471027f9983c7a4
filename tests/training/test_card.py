"""The card: its final evaluation runs on held-out seeds, and it records the commit and a dirty tree."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import pytest

import evac2d.training.card as card_module
from evac2d.config import ConfigError
from evac2d.training.card import EVALUATION_NOTE, final_evaluation
from evac2d.training.recipe import DEFAULT_TUNING_SEEDS, load_recipe
from evac2d.training.train import run_training
from tests.training.test_training import write_recipe


def test_card_evaluation_runs_on_held_out_seeds_apart_from_tuning_seeds(tmp_path: Path) -> None:
    from evac2d.eval.evaluate import evaluate
    from evac2d.eval.metrics import aggregate
    from evac2d.eval.policies import SB3Policy

    path = write_recipe(tmp_path, "DQN", total_steps=600, checkpoint_interval=600, eval_episodes=3)
    result = run_training(path, progress_bar=False)
    evaluation = result.card["evaluation"]
    first, last = evaluation["seeds"]
    assert (first, last) == (1_000_000, 1_000_003) and evaluation["episodes"] == 3
    assert evaluation["tuning_seeds"] == list(DEFAULT_TUNING_SEEDS) and evaluation["note"] == EVALUATION_NOTE
    tuning = range(*evaluation["tuning_seeds"])
    training = range(3, 3 + 600 + 2)  # seed 3, 2 copies: every reset seed, resumes included
    assert not set(range(first, last)) & (set(tuning) | set(training))
    recipe = load_recipe(path)
    scenario = dataclasses.replace(recipe.scenario, max_cycles=recipe.eval_max_cycles)
    again = aggregate(evaluate(SB3Policy(result.model), scenario=scenario, episodes=3, seed=first))
    assert evaluation["metrics"]["steps"]["mean"] == again["steps"]["mean"]  # those seeds, no others


def test_eval_seed_default_stays_above_a_long_run_and_explicit_values_are_kept(tmp_path: Path) -> None:
    long = write_recipe(tmp_path, "DQN", name="long", total_steps=2_500_000)
    assert load_recipe(long).eval_seeds == (3_000_000, 3_000_002)
    explicit = write_recipe(tmp_path, "DQN", name="explicit", extra="eval_seed = 50_000\n")
    assert load_recipe(explicit).eval_seeds == (50_000, 50_002)
    tuned = write_recipe(tmp_path, "DQN", name="tuned", extra="tuning_seeds = [0, 500]\n")
    recipe = load_recipe(tuned)
    assert recipe.tuning_seeds == (0, 500) and recipe.eval_seed == 1_000_000
    assert recipe.to_dict()["tuning_seeds"] == [0, 500] and recipe.to_dict()["eval_seed"] == 1_000_000


@pytest.mark.parametrize(("extra", "pattern"), [
    ("eval_seed = 10_000\n", r"'eval_seed'.*miss the tuning_seeds \[10000, 20000\)"),
    ("eval_seed = 500\n", r"'eval_seed'.*training seeds \[3, 1205\)"),
    ("eval_seed = -1\n", r"'eval_seed'.*an integer >= 0"),
    ("tuning_seeds = [20, 10]\n", r"'tuning_seeds'.*first < last"),
    ("tuning_seeds = [999_999, 1_000_001]\neval_seed = 1_000_000\n", r"'eval_seed'.*tuning_seeds"),
])
def test_eval_seeds_overlapping_tuning_or_training_seeds_are_refused(tmp_path: Path, extra: str,
                                                                     pattern: str) -> None:
    path = write_recipe(tmp_path, "DQN", extra=extra)
    with pytest.raises(ConfigError, match=pattern) as info:
        load_recipe(path)
    assert str(path) in str(info.value)


def test_final_evaluation_can_be_rerun_on_other_seeds(tmp_path: Path) -> None:
    path = write_recipe(tmp_path, "DQN", total_steps=300, checkpoint_interval=300, eval_episodes=0)
    result = run_training(path, progress_bar=False)
    evaluation = final_evaluation(result.model, load_recipe(path), episodes=2, seed=10_000)
    assert evaluation["seeds"] == [10_000, 10_002] and evaluation["metrics"]["steps"]["n"] == 2


def git(folder: Path, *args: str) -> str:
    return subprocess.run(["git", "-c", "user.name=test", "-c", "user.email=test@example.com", *args], cwd=folder,
                          check=True, capture_output=True, text=True).stdout


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_card_records_the_commit_and_whether_the_tree_was_clean(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(card_module, "CODE_FOLDER", tmp_path)  # the code and the recipe in one repository
    path = write_recipe(tmp_path, "DQN", total_steps=300, checkpoint_interval=300, eval_episodes=0)
    git(tmp_path, "init", "-q")
    git(tmp_path, "add", path.name)
    git(tmp_path, "commit", "-qm", "recipe")
    head = git(tmp_path, "rev-parse", "HEAD").strip()

    clean = run_training(path, progress_bar=False).card
    assert clean["git_commit"] == head and clean["tree_clean"] is True and clean["uncommitted"] == []
    assert "code" not in clean

    again = run_training(path, overwrite=True, progress_bar=False).card  # the earlier run's outputs are no code
    assert again["tree_clean"] is True

    (tmp_path / "notes.txt").write_text("changed\n")
    path.write_text(path.read_text().replace("seed = 3", "seed = 4"))
    dirty = run_training(path, overwrite=True, progress_bar=False).card
    assert dirty["git_commit"] == head and dirty["tree_clean"] is False
    assert any(line.endswith(path.name) and line.startswith(" M") for line in dirty["uncommitted"])
    assert "?? notes.txt" in dirty["uncommitted"]
    assert not any(".run" in line or line.endswith((".zip", ".json")) for line in dirty["uncommitted"])


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_card_records_the_code_tree_when_the_code_runs_from_another_repository(tmp_path: Path, monkeypatch,
                                                                                capsys) -> None:
    # a worktree run without PYTHONPATH imports the editable install's tree: the card must name that tree too
    recipes, code = tmp_path / "recipes", tmp_path / "code"
    recipes.mkdir()
    (code / "evac2d").mkdir(parents=True)
    path = write_recipe(recipes, "DQN", total_steps=300, checkpoint_interval=300, eval_episodes=0)
    (code / "evac2d" / "guides.py").write_text("RULE = 1\n")
    for folder in (recipes, code):
        git(folder, "init", "-q")
        git(folder, "add", ".")
        git(folder, "commit", "-qm", "first")
    code_head = git(code, "rev-parse", "HEAD").strip()
    monkeypatch.setattr(card_module, "CODE_FOLDER", code / "evac2d")

    clean = run_training(path, progress_bar=False).card
    assert clean["tree_clean"] is True and clean["code"]["git_commit"] == code_head
    assert Path(clean["code"]["path"]) == code.resolve() and clean["code"]["tree_clean"] is True
    printed = capsys.readouterr().out
    assert f"the evac2d code that runs is in {code.resolve()} (commit {code_head[:7]}, clean)" in printed

    (code / "evac2d" / "guides.py").write_text("RULE = 2\n")  # an experiment nobody committed
    dirty = run_training(path, overwrite=True, progress_bar=False).card
    assert dirty["git_commit"] == git(recipes, "rev-parse", "HEAD").strip()
    assert dirty["tree_clean"] is False and dirty["code"]["tree_clean"] is False
    assert dirty["code"]["uncommitted"] == [" M evac2d/guides.py"]
    assert "with uncommitted changes" in capsys.readouterr().out

    installed = code / ".venv" / "evac2d"  # an installed copy in another repository that does not track it
    installed.mkdir(parents=True)
    (code / ".gitignore").write_text(".venv/\n")
    git(code, "add", ".gitignore")
    git(code, "commit", "-qm", "ignore the venv")
    assert "code" not in card_module.source_state(recipes, code_folder=installed)
    assert card_module.source_state(recipes, code_folder=code / "evac2d")["code"]["tree_clean"] is False


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_card_outside_a_repository_says_unknown(tmp_path: Path, monkeypatch) -> None:
    if subprocess.run(["git", "rev-parse"], cwd=tmp_path, capture_output=True).returncode == 0:
        pytest.skip("the temporary folder is inside a git repository")
    monkeypatch.setattr(card_module, "CODE_FOLDER", tmp_path)  # code outside a repository too (an installed wheel)
    path = write_recipe(tmp_path, "DQN", total_steps=300, checkpoint_interval=300, eval_episodes=0)
    card = run_training(path, progress_bar=False).card
    assert card["git_commit"] is None and card["tree_clean"] is None and "code" not in card


def test_cards_are_strict_json():
    import json
    import math

    from evac2d.training.card import json_safe

    card = {"metrics": {"evac_rounds": {"mean": math.nan, "ci95": math.inf, "n": 0}}, "seeds": (1, 2)}
    text = json.dumps(json_safe(card), allow_nan=False)
    assert json.loads(text) == {"metrics": {"evac_rounds": {"mean": None, "ci95": None, "n": 0}}, "seeds": [1, 2]}
