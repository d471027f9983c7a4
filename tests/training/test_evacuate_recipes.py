"""The shipped evacuate recipes: their shape, a short run of that shape, held-out evaluation, the shipped policies."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evac2d.config import ScenarioConfig, resolve_scenario
from evac2d.eval.evaluate import evaluate
from evac2d.eval.metrics import aggregate
from evac2d.maps import load_map
from evac2d.training.recipe import load_recipe
from evac2d.training.train import run_training

ROOT = Path(__file__).resolve().parents[2]
POLICIES = ROOT / "policies"
HELD_OUT_MAP = Path(__file__).parent / "data" / "heldout_48x14.map"
"""A generated building (seed 1234567, outside the training seeds) 48 x 14: wider and lower than any trained on."""
HELD_OUT_SEEDS = (1_000_000, 2_000_000)
NAMES = ("evacuate_grid", "evacuate_physics")


@pytest.mark.parametrize("name", NAMES)
def test_shipped_recipe_shape(name: str) -> None:
    recipe = load_recipe(POLICIES / f"{name}.toml")
    assert recipe.algorithm == "PPO" and recipe.pretrain is not None
    assert recipe.pretrain.demonstrator == "shepherd"
    scenarios = recipe.training_scenarios
    assert all(s.objective == "evacuate" and s.observation == "local" for s in scenarios)
    generated = [s for s in scenarios if s.map == "generated"]
    built_in = {s.map for s in scenarios if s.map != "generated"}
    assert {"baseline", "two_exits", "layout_1", "layout_5"} <= built_in
    assert {s.n_robots for s in scenarios} == {1, 2, 3, 4, 5}
    assert min(s.n_humans for s in scenarios) == 5 and max(s.n_humans for s in scenarios) == 30
    assert all(s.map_seeds[1] <= HELD_OUT_SEEDS[0] for s in generated)  # training buildings never held out
    assert all(s.generator.exits == (1, 4) for s in generated)
    assert {s.generator.max_size for s in generated} >= {(40, 30)}
    # the card records the generator seeds trained on
    assert all(d["map_seeds"] == list(s.map_seeds) for d, s in zip(recipe.to_dict()["scenarios"], scenarios))


def _small_copy(name: str, folder: Path, total_steps: int = 2000, compass: bool | None = None,
                exit_view: bool | None = None, claim: bool | None = None,
                claim_memory: bool | None = None, shepherd_claims: bool | None = None,
                relative_distances: bool | None = None) -> Path:
    """The shipped recipe with few steps, a tiny pretrain on the scripted guide and small networks.

    ``compass``, ``exit_view``, ``claim``, ``claim_memory``, ``shepherd_claims`` and ``relative_distances``
    (when given) set those
    fields of the ``local`` observation in the recipe's ``[scenario]``; ``claim = false`` also turns
    ``claim_memory`` and ``shepherd_claims`` off.
    """
    text = (POLICIES / f"{name}.toml").read_text(encoding="utf-8")
    if claim is False:
        claim_memory = False if claim_memory is None else claim_memory
        shepherd_claims = False if shepherd_claims is None else shepherd_claims
    fields = {k: v for k, v in (("compass", compass), ("exit_view", exit_view), ("claim", claim),
                                ("claim_memory", claim_memory), ("shepherd_claims", shepherd_claims),
                                ("relative_distances", relative_distances))
              if v is not None}
    lines = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key in fields:
            continue
        if key == "[scenario]":
            line += "".join(f"\n{field} = {str(value).lower()}" for field, value in fields.items())
        elif key == "total_steps":
            line = f"total_steps = {total_steps}"
        elif key in ("checkpoint_interval",):
            line = f"{key} = 1000"
        elif key == "eval_episodes":
            line = "eval_episodes = 1"
        elif key == "eval_max_cycles":
            line = "eval_max_cycles = 60"
        elif key == "demonstrator":
            line = 'demonstrator = "guide"'
        elif key == "episodes":
            line = "episodes = 3"
        elif key == "dagger_episodes":
            line = "dagger_episodes = 1"
        elif key == "epochs":
            line = "epochs = 1"
        elif key == "n_steps":
            line = "n_steps = 16"
        elif key == "batch_size" and "n_steps = 16" in "\n".join(lines):
            line = "batch_size = 256"
        elif key == "policy_kwargs":
            line = "policy_kwargs = { net_arch = [16] }"
        lines.append(line)
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize("name", NAMES)
def test_short_run_of_the_recipe_shape(tmp_path: Path, name: str) -> None:
    result = run_training(_small_copy(name, tmp_path), progress_bar=False)
    card = json.loads((tmp_path / f"{name}.json").read_text())
    assert result.steps >= 2000 and not result.interrupted
    assert card["pretrain"]["rounds"][0]["samples"] > 0
    assert len(card["evaluation"]["by_scenario"]) == len(load_recipe(tmp_path / f"{name}.toml").training_scenarios)
    assert (tmp_path / f"{name}.run" / "pretrained.zip").is_file()


def test_zero_steps_with_pretrain_ships_the_cloned_policy(tmp_path: Path) -> None:
    import torch
    from stable_baselines3 import PPO

    path = _small_copy("evacuate_grid", tmp_path, total_steps=0)
    assert load_recipe(path).total_steps == 0
    result = run_training(path, progress_bar=False)
    card = json.loads((tmp_path / "evacuate_grid.json").read_text())
    assert result.steps == 0 and card["steps"] == 0 and card["pretrain"]["rounds"][0]["samples"] > 0
    assert card["evaluation"]["by_scenario"]
    shipped = PPO.load(tmp_path / "evacuate_grid.zip", device="cpu").policy.state_dict()
    cloned = PPO.load(tmp_path / "evacuate_grid.run" / "pretrained.zip", device="cpu").policy.state_dict()
    assert shipped.keys() == cloned.keys() and all(torch.equal(shipped[k], cloned[k]) for k in shipped)


def test_held_out_evaluation_on_generated_buildings_via_the_cli(tmp_path: Path) -> None:
    policy = _small_policy(tmp_path)
    out = subprocess.run(
        [sys.executable, "-m", "evac2d.cli", "evaluate", "--policy", str(policy), "--map", "generated",
         "--set", f"map_seeds=[{HELD_OUT_SEEDS[0]},{HELD_OUT_SEEDS[1]}]", "--set", "objective=evacuate",
         "--set", "max_cycles=90", "--episodes", "2", "--seed", "0", "--json",
         "--quiet"], capture_output=True, text=True, cwd=ROOT, check=True)  # the policy's local observation is picked
    summary = json.loads(out.stdout)
    metrics = summary.get("metrics", summary)
    assert metrics["evacuated_pct"]["n"] == 2 and 0 <= metrics["evacuated_pct"]["mean"] <= 100
    named = subprocess.run(
        [sys.executable, "-m", "evac2d.cli", "evaluate", "--policy", str(policy), "--map", "baseline",
         "--set", "observation=paper", "--episodes", "1", "--quiet"], capture_output=True, text=True, cwd=ROOT)
    assert named.returncode == 2 and "expects observations of shape" in named.stderr  # a kind named is kept


def _small_policy(folder: Path, compass: bool | None = None, exit_view: bool | None = None,
                  claim: bool | None = None) -> Path:
    run_training(_small_copy("evacuate_grid", folder, total_steps=600, compass=compass, exit_view=exit_view,
                             claim=claim), progress_bar=False)
    return folder / "evacuate_grid.zip"


@pytest.mark.parametrize(("compass", "exit_view", "claim"),
                         [(False, False, False), (True, False, False), (False, True, False), (False, False, True)])
def test_the_cli_reads_the_observation_fields_from_the_policy(tmp_path: Path, compass: bool, exit_view: bool,
                                                              claim: bool) -> None:
    policy = _small_policy(tmp_path, compass=compass, exit_view=exit_view, claim=claim)
    card = json.loads((tmp_path / "evacuate_grid.json").read_text())
    n = len(card["recipe"]["scenarios"])
    assert ([(s["compass"], s["exit_view"], s["claim"]) for s in card["recipe"]["scenarios"]]
            == [(compass, exit_view, claim)] * n)
    out = subprocess.run(
        [sys.executable, "-m", "evac2d.cli", "evaluate", "--policy", str(policy), "--scenario", "layout_2",
         "--set", "objective=evacuate", "--set", "max_cycles=60", "--episodes", "1", "--json", "--quiet"],
        capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary.get("metrics", summary)["evacuated_pct"]["n"] == 1
    # the other compass setting named on the command line is one clear line naming the setting that fits
    other = subprocess.run(
        [sys.executable, "-m", "evac2d.cli", "evaluate", "--policy", str(policy), "--scenario", "layout_2",
         "--set", "observation=local", "--set", f"compass={str(not compass).lower()}", "--episodes", "1",
         "--quiet"], capture_output=True, text=True, cwd=ROOT)
    assert other.returncode == 2 and "expects observations of shape" in other.stderr
    assert ("--set compass=true" in other.stderr) is compass
    assert ("--set exit_view=true" in other.stderr) is exit_view
    assert ("--set claim=true" in other.stderr) is claim


@pytest.mark.parametrize("setting", [None, "claim_memory", "shepherd_claims", "relative_distances"])
def test_the_cli_reads_the_claim_rule_from_the_policy_card(tmp_path: Path, setting: str | None) -> None:
    import argparse

    from evac2d.cli import CARD_ONLY_FIELDS, _policy_and_scenario

    assert setting is None or setting in CARD_ONLY_FIELDS
    chosen = {key: key == setting for key in CARD_ONLY_FIELDS}
    run_training(_small_copy("evacuate_grid", tmp_path, total_steps=600, claim=True, **chosen), progress_bar=False)
    policy = str(tmp_path / "evacuate_grid.zip")
    base = ScenarioConfig.from_dict({"objective": "evacuate"}, base=resolve_scenario("layout_2"))
    _, config = _policy_and_scenario(policy, base, ["grid"], argparse.Namespace(set=None))
    assert (config.observation, config.claim) == ("local", True)
    assert {key: getattr(config, key) for key in CARD_ONLY_FIELDS} == chosen
    if setting is not None:  # named on the command line, the setting wins over the card
        named = ScenarioConfig.from_dict({"objective": "evacuate"}, base=resolve_scenario("layout_2"))
        _, config = _policy_and_scenario(policy, named, ["grid"], argparse.Namespace(set=[f"{setting}=false"]))
        assert getattr(config, setting) is False
    # the card wins over the scenario: a setting the policy was not trained with is turned off
    scenario_on = ScenarioConfig.from_dict({"objective": "evacuate", "observation": "local", "exit_view": True,
                                            "claim": True, "relative_distances": True},
                                           base=resolve_scenario("layout_2"))
    _, config = _policy_and_scenario(policy, scenario_on, ["grid"], argparse.Namespace(set=None))
    assert config.relative_distances is (setting == "relative_distances")
    # without its card the policy runs with the plain deal
    (tmp_path / "evacuate_grid.json").unlink()
    _, config = _policy_and_scenario(policy, base, ["grid"], argparse.Namespace(set=None))
    assert config.claim and not any(getattr(config, key) for key in CARD_ONLY_FIELDS)


def test_held_out_map_is_of_an_untrained_size() -> None:
    grid_map = load_map(HELD_OUT_MAP)
    assert grid_map.shape == (14, 48)


@pytest.mark.parametrize("name,mode", [("evacuate_grid", "grid"), ("evacuate_grid_tuned", "grid"),
                                       ("evacuate_physics", "physics")])
def test_shipped_policy_acts_on_a_map_of_an_untrained_size(name: str, mode: str) -> None:
    path = POLICIES / f"{name}.zip"
    if not path.is_file():
        pytest.skip(f"{path} not trained yet")
    trained = load_recipe(POLICIES / f"{name}.toml").scenario  # the observation settings it was trained with
    window = {key: getattr(trained, key) for key in ("observation", "window", "compass", "exit_view", "claim")}
    scenario = ScenarioConfig.from_dict({"map": str(HELD_OUT_MAP), "objective": "evacuate", **window,
                                         "n_robots": 2, "n_humans": 6, "max_cycles": 40})
    episodes = evaluate(str(path), scenario, mode, episodes=1, seed=0)
    summary = aggregate(episodes)
    assert summary["rounds"]["mean"] >= 1
    from evac2d.eval.policies import load_policy

    policy = load_policy(path)
    obs = np.zeros(policy.model.observation_space.shape, dtype=np.float32)
    assert 0 <= policy.act(obs, 0, None) < 9


def _fine_tuning_copy(folder: Path, init: Path, learning_rate: float, net_arch: str = "[16]",
                      anchor_kl_coef: float | None = None, name: str = "evacuate_grid_tuned",
                      total_steps: int = 300) -> Path:
    """The small grid recipe without ``[pretrain]``, starting from ``init`` (``init_policy``)."""
    text = _small_copy("evacuate_grid", folder / "base", total_steps=total_steps).read_text(encoding="utf-8")
    lines, skipping = [f'init_policy = "{init}"'], False
    if anchor_kl_coef is not None:
        lines.append(f"anchor_kl_coef = {anchor_kl_coef}")
    for line in text.splitlines():
        if line.startswith("["):
            skipping = line.strip() == "[pretrain]"
        if skipping:
            continue
        key = line.split("=")[0].strip()
        if key == "anchor_kl_coef":  # the shipped recipe's; this copy sets its own (or none)
            continue
        if key == "learning_rate":
            line = f"learning_rate = {learning_rate}"
        elif key == "policy_kwargs":
            line = f"policy_kwargs = {{ net_arch = {net_arch} }}"
        lines.append(line)
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_a_run_starts_from_the_weights_of_init_policy(tmp_path: Path) -> None:
    import hashlib

    from stable_baselines3 import PPO

    from evac2d.training.train import build_env, build_model

    (tmp_path / "base").mkdir()
    init = _small_policy(tmp_path / "base")
    init_weights = PPO.load(init, device="cpu").policy.state_dict()
    result = run_training(_fine_tuning_copy(tmp_path, init, learning_rate=1e-7), progress_bar=False)
    assert result.steps >= 300
    tuned = PPO.load(tmp_path / "evacuate_grid_tuned.zip", device="cpu").policy.state_dict()
    scratch = build_model(load_recipe(tmp_path / "evacuate_grid_tuned.toml"), build_env(
        load_recipe(tmp_path / "evacuate_grid_tuned.toml"))).policy.state_dict()

    def largest_change(weights: dict) -> float:
        return max(float((weights[k] - init_weights[k]).abs().max()) for k in init_weights)

    assert largest_change(tuned) < 1e-3 < largest_change(scratch)  # a tiny step away from init, not from scratch
    card = json.loads((tmp_path / "evacuate_grid_tuned.json").read_text())
    assert card["init_policy"]["sha256"] == hashlib.sha256(init.read_bytes()).hexdigest()
    assert card["init_policy"]["card_git_commit"] == json.loads(init.with_suffix(".json").read_text())["git_commit"]
    assert "pretrain" not in card


def test_the_anchor_holds_fine_tuning_near_the_policy_it_started_from(tmp_path: Path) -> None:
    import csv

    import torch
    from stable_baselines3 import PPO

    from evac2d.training.anchored import action_distribution, anchor_kl

    (tmp_path / "base").mkdir()
    init = _small_policy(tmp_path / "base")
    start = PPO.load(init, device="cpu")
    drift = {}
    for coef in (0.0, 50.0):
        recipe = _fine_tuning_copy(tmp_path, init, learning_rate=3e-3, anchor_kl_coef=coef, name=f"tuned_{coef:g}",
                                   total_steps=1200)
        run_training(recipe, progress_bar=False)
        tuned = PPO.load(tmp_path / f"tuned_{coef:g}.zip", device="cpu")
        states = torch.as_tensor(np.random.default_rng(0).random((256, *start.observation_space.shape)),
                                 dtype=torch.float32)
        with torch.no_grad():
            drift[coef] = float(anchor_kl(start.policy, action_distribution(tuned.policy, states), states).mean())
        anchor = tmp_path / f"tuned_{coef:g}.run" / "anchor.zip"
        columns = next(csv.reader((tmp_path / f"tuned_{coef:g}.run" / "progress.csv").open()))
        if coef:
            assert anchor.is_file() and "train/anchor_kl" in columns
            assert PPO.load(anchor, device="cpu").policy.state_dict().keys() == start.policy.state_dict().keys()
        else:  # plain PPO
            assert not anchor.exists() and "train/anchor_kl" not in columns
    assert drift[50.0] < 0.5 * drift[0.0], drift


def test_a_resumed_anchored_run_keeps_its_anchor(tmp_path: Path) -> None:
    import torch
    from stable_baselines3 import PPO

    from tests.training.test_runs import FailAt

    (tmp_path / "base").mkdir()
    init = _small_policy(tmp_path / "base")
    recipe = _fine_tuning_copy(tmp_path, init, learning_rate=3e-3, anchor_kl_coef=1.0, total_steps=3000)
    with pytest.raises(RuntimeError, match="simulated crash"):
        run_training(recipe, progress_bar=False, callbacks=[FailAt(2000)])
    resumed = run_training(recipe, resume=True, progress_bar=False)
    assert resumed.card["resumed_from_steps"] > 0 and resumed.steps >= 3000
    start = PPO.load(tmp_path / "evacuate_grid_tuned.run" / "anchor.zip", device="cpu").policy.state_dict()
    anchor = resumed.model.anchor.state_dict()
    assert all(torch.equal(anchor[k], start[k]) for k in start)
    tuned = resumed.model.policy.state_dict()
    assert any(not torch.equal(tuned[k], start[k]) for k in start)


def test_a_cloned_run_is_anchored_to_its_clone(tmp_path: Path) -> None:
    import torch
    from stable_baselines3 import PPO

    recipe = _small_copy("evacuate_grid", tmp_path, total_steps=1200)  # two rollouts: the second logs a train step
    text = "\n".join(line for line in recipe.read_text(encoding="utf-8").splitlines()
                     if line.split("=")[0].strip() != "anchor_kl_coef")
    recipe.write_text("anchor_kl_coef = 1.0\n" + text + "\n", encoding="utf-8")
    result = run_training(recipe, progress_bar=False)
    assert result.steps >= 1200
    run = tmp_path / "evacuate_grid.run"
    clone = PPO.load(run / "pretrained.zip", device="cpu").policy.state_dict()
    anchor = PPO.load(run / "anchor.zip", device="cpu").policy.state_dict()
    assert all(torch.equal(anchor[k], clone[k]) for k in clone)
    assert "train/anchor_kl" in (run / "progress.csv").read_text().splitlines()[0]


def test_anchor_kl_coef_errors_name_the_key() -> None:
    from evac2d.config import ConfigError
    from evac2d.training.recipe import recipe_from_dict

    base = {"algorithm": "PPO", "mode": "grid", "total_steps": 100, "scenario": {}}
    with pytest.raises(ConfigError, match=r"'anchor_kl_coef': -1; valid: a number >= 0"):
        recipe_from_dict({**base, "anchor_kl_coef": -1})
    with pytest.raises(ConfigError, match=r"'anchor_kl_coef'.*without a \[pretrain\] table or init_policy"):
        recipe_from_dict({**base, "anchor_kl_coef": 1.0})
    with pytest.raises(ConfigError, match=r"'anchor_kl_coef'.*unless algorithm = \"PPO\""):
        recipe_from_dict({**base, "algorithm": "DQN", "anchor_kl_coef": 1.0})
    assert recipe_from_dict({**base, "anchor_kl_coef": 0}).anchor_kl_coef == 0


def test_init_policy_errors_name_the_key(tmp_path: Path) -> None:
    from evac2d.config import ConfigError

    (tmp_path / "base").mkdir()
    init = _small_policy(tmp_path / "base")
    with pytest.raises(ConfigError, match=r"'init_policy'.*holds another network"):
        run_training(_fine_tuning_copy(tmp_path, init, 1e-3, net_arch="[32]"), progress_bar=False)
    not_a_model = tmp_path / "notes.zip"
    not_a_model.write_text("not a model", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"'init_policy'.*cannot be read as a Stable-Baselines3 model"):
        run_training(_fine_tuning_copy(tmp_path, not_a_model, 1e-3), progress_bar=False, overwrite=True)
    with pytest.raises(ConfigError, match=r"'init_policy'.*that exists"):
        load_recipe(_fine_tuning_copy(tmp_path, tmp_path / "missing.zip", 1e-3))
    with_pretrain = tmp_path / "base" / "evacuate_grid.toml"
    with_pretrain.write_text(f'init_policy = "{init}"\n' + with_pretrain.read_text(encoding="utf-8"), encoding="utf-8")
    with pytest.raises(ConfigError, match=r"'init_policy'.*no \[pretrain\]"):
        load_recipe(with_pretrain)


def test_the_shipped_second_stage_started_from_the_shipped_first_stage(monkeypatch: pytest.MonkeyPatch) -> None:
    import hashlib

    path = POLICIES / "evacuate_grid_tuned.zip"
    if not path.is_file():
        pytest.skip(f"{path} not trained yet")
    monkeypatch.chdir(ROOT)  # init_policy is relative to the working directory
    recipe = load_recipe(POLICIES / "evacuate_grid_tuned.toml")
    assert recipe.init_policy == "policies/evacuate_grid.zip" and recipe.pretrain is None
    card = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    first = json.loads((POLICIES / "evacuate_grid.json").read_text(encoding="utf-8"))
    # the weights it started from are the ones shipped as the first stage, and its card names their commit
    assert card["init_policy"]["sha256"] == hashlib.sha256((POLICIES / "evacuate_grid.zip").read_bytes()).hexdigest()
    assert card["init_policy"]["card_git_commit"] == first["git_commit"]
    # the observation it runs with is the first stage's
    assert card["recipe"]["scenario"] == first["recipe"]["scenario"]
