"""Training in a mix of scenarios: copies cycle through them, with per-copy robot counts."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from evac2d.cli import main
from evac2d.config import ConfigError, ScenarioConfig, preset
from evac2d.engines.base import STAY
from evac2d.envs.pettingzoo import EvacuationParallelEnv
from evac2d.training.recipe import load_recipe, preset_changes
from evac2d.training.runs import RunPaths
from evac2d.training.train import run_training
from evac2d.training.vec_env import DEAD_SLOT, make_vec_env
from tests.training.test_training import exit_ready_seed, write_recipe

TWO_AND_THREE = 'scenarios = ["robots_2", { n_robots = 3 }]\n'


def small_map(folder: Path, size: int = 12) -> Path:
    rows = ["#EE" + "#" * (size - 3)] + ["#" + "." * (size - 2) + "#" for _ in range(size - 2)] + ["#" * size]
    path = folder / "small.map"
    path.write_text("name: small\ncell_size: 0.5\n\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


# ----------------------------------------------------------------- the VecEnv
def test_vec_env_copies_cycle_through_scenarios_with_their_own_robot_counts() -> None:
    two, three = preset("robots_2"), preset("baseline")
    env = make_vec_env([two, three], "grid", n_copies=3, seed=5)
    assert env.robots_per_copy == [2, 3, 2] and env.slot_offsets == [0, 2, 5, 7] and env.num_envs == 7
    assert [copy.config.n_robots for copy in env.envs] == [2, 3, 2]
    with pytest.raises(AttributeError, match="different robot counts"):
        _ = env.n_robots
    obs = env.reset()
    assert obs.shape == (7, 20, 20)
    alone = EvacuationParallelEnv(mode="grid", scenario=three)
    first, _ = alone.reset(seed=5 + 1)  # copy 1 runs scenarios[1] from seed + 1
    for i, agent in enumerate(alone.possible_agents):
        assert np.array_equal(obs[2 + i], first[agent])
    assert env.seed(9) == [9, 9, 10, 10, 10, 11, 11]
    assert [id(e) for e in env.get_attr("config")] == [id(env.envs[c].config) for c in (0, 0, 1, 1, 1, 2, 2)]


def test_vec_env_runs_many_episodes_of_mixed_copies() -> None:
    env = make_vec_env([ScenarioConfig(n_robots=2, max_cycles=20), ScenarioConfig(n_robots=3, max_cycles=20)],
                       "grid", n_copies=2, seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(60):
        obs, rewards, dones, infos = env.step(rng.integers(0, 9, size=env.num_envs))
        assert obs.shape == (5, 20, 20) and rewards.shape == dones.shape == (5,) and len(infos) == 5
        ends += sum("episode" in info for info in infos)
    assert ends >= 5 * 2  # every slot ended several robot episodes, the copies reset on their own


def test_exited_robot_of_a_three_robot_copy_is_its_own_dead_slot() -> None:
    seed, action = exit_ready_seed()  # copy-0-of-baseline seed: robot 0 next to an exit
    env = make_vec_env([preset("robots_2"), preset("baseline")], "grid", n_copies=2, seed=seed - 1)
    env.reset()
    actions = np.full(env.num_envs, STAY)
    actions[2] = action  # slot 2: robot 0 of copy 1 (3 robots, reset with seed)
    _, rewards, dones, infos = env.step(actions)
    assert dones.tolist() == [False, False, True, False, False] and rewards[2] == pytest.approx(1.0)
    _, _, dones, infos = env.step(np.full(env.num_envs, STAY))
    assert infos[2][DEAD_SLOT] is True and not any(DEAD_SLOT in infos[s] for s in (0, 1, 3, 4))
    assert env.live_slots.tolist() == [True, True, False, True, True]


def test_scenarios_with_different_observation_spaces_are_refused_naming_the_scenario(tmp_path: Path) -> None:
    other = ScenarioConfig(map=str(small_map(tmp_path)), n_humans=3)
    with pytest.raises(ValueError, match=r"scenarios\[1\] \(map '.*small.map', 3 robots\) gives robot_0 the "
                                         r"observation space .*\(12, 12\).*scenarios\[0\].*\(20, 20\)"):
        make_vec_env([preset("baseline"), other], "grid", n_copies=2)
    with pytest.raises(ValueError, match=r"n_copies \(1\) is below the number of scenarios \(2\)"):
        make_vec_env([preset("baseline"), preset("robots_2")], "grid", n_copies=1)


# --------------------------------------------------------------------- recipes
def test_recipe_scenarios_are_tables_or_presets_on_top_of_the_scenario(tmp_path: Path) -> None:
    path = write_recipe(tmp_path, "DQN", extra='scenarios = ["two_exits", { preset = "robots_2", n_humans = 5 }, '
                                               '{ vision = 3.0 }]\n')
    path.write_text(path.read_text().replace("n_envs = 2", "n_envs = 3"))
    recipe = load_recipe(path)
    first, second, third = recipe.scenarios
    assert first == dataclasses.replace(recipe.scenario, map="two_exits")
    assert second == dataclasses.replace(recipe.scenario, n_robots=2, n_humans=5)
    assert third == dataclasses.replace(recipe.scenario, vision=3.0)
    assert all(s.max_cycles == 300 and s.observation == "paper" for s in recipe.scenarios)  # from [scenario]
    assert recipe.training_scenarios == recipe.scenarios
    assert [s["map"] for s in recipe.to_dict()["scenarios"]] == ["two_exits", "baseline", "baseline"]
    assert preset_changes("random_exit") == {"exits": "random_top", "goal_offset": -0.25}
    plain = load_recipe(write_recipe(tmp_path, "PPO"))
    assert plain.scenarios == () and plain.training_scenarios == (plain.scenario,)


def test_recipe_scenarios_as_array_of_tables(tmp_path: Path) -> None:
    path = write_recipe(tmp_path, "DQN")
    path.write_text(path.read_text() + '\n[[scenarios]]\npreset = "robots_2"\n\n[[scenarios]]\nn_robots = 3\n')
    assert [s.n_robots for s in load_recipe(path).scenarios] == [2, 3]


@pytest.mark.parametrize(("extra", "key"), [
    ("scenarios = []\n", "'scenarios'"),
    ("scenarios = [5]\n", "'scenarios[0]'"),
    ('scenarios = ["nope"]\n', "scenarios[0]: unknown preset 'nope'"),
    ("scenarios = [{ n_robot = 2 }]\n", "scenarios[0]: unknown scenario key 'n_robot'"),
    ("scenarios = [{ n_robots = 0 }]\n", "scenarios[0]: invalid value for 'n_robots'"),
    ('scenarios = ["robots_1", "robots_2", "baseline"]\n', "'n_envs'"),
    ("scenarios = 3\n", "'scenarios'"),
])
def test_bad_scenarios_fail_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture, extra: str,
                                          key: str) -> None:
    path = write_recipe(tmp_path, "DQN", extra=extra)
    with pytest.raises(ConfigError):
        load_recipe(path)
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err and str(path) in err, err
    assert not RunPaths.for_recipe(path).run.exists()


@pytest.mark.parametrize(("preset_value", "shown"), [('"nope"', "'nope'"), ("{ a = 1 }", "{'a': 1}"), ("-1", "-1")])
def test_bad_preset_of_the_recipe_scenario_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                          preset_value: str, shown: str) -> None:
    path = write_recipe(tmp_path, "DQN")
    text = path.read_text()
    assert 'preset = "baseline"' in text
    path.write_text(text.replace('preset = "baseline"', f"preset = {preset_value}"))
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"unknown preset {shown}" in err and f"{path} [scenario]" in err, err
    assert not RunPaths.for_recipe(path).run.exists()


def test_recipe_mixing_map_sizes_fails_naming_the_scenario_and_leaves_nothing(tmp_path: Path,
                                                                              capsys: pytest.CaptureFixture) -> None:
    small = small_map(tmp_path)
    path = write_recipe(tmp_path, "PPO", extra=f'scenarios = [{{}}, {{ map = "{small}", n_humans = 3 }}]\n')
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "scenarios[1]" in err and "observation space" in err and str(path) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name, small.name])


# ---------------------------------------------------------------- training runs
@pytest.mark.parametrize("algorithm", ["DQN", "PPO"])
def test_training_on_two_and_three_robot_scenarios(tmp_path: Path, algorithm: str) -> None:
    path = write_recipe(tmp_path, algorithm, total_steps=600, checkpoint_interval=300, eval_episodes=2,
                        extra=TWO_AND_THREE)
    result = run_training(path, progress_bar=False)
    assert result.steps >= 600 and result.model.get_env().num_envs == 5  # 2 copies: 2 + 3 robots
    by_scenario = result.card["evaluation"]["by_scenario"]
    assert [(e["scenario"], e["n_robots"]) for e in by_scenario] == [("scenarios[0]", 2), ("scenarios[1]", 3)]
    assert all(e["metrics"]["steps"]["n"] == 2 for e in by_scenario) and "metrics" not in result.card["evaluation"]
    assert [s["n_robots"] for s in result.card["recipe"]["scenarios"]] == [2, 3]
    manifest = json.loads(RunPaths.for_recipe(path).manifest.read_text())
    assert manifest["slots"] == 5


def weights_digest(model) -> str:  # type: ignore[no-untyped-def]
    digest = hashlib.sha256()
    for name, tensor in sorted(model.policy.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("algorithm", ["DQN", "PPO"])
def test_a_one_scenario_mix_trains_the_same_weights_as_the_plain_recipe(tmp_path: Path, algorithm: str) -> None:
    plain = write_recipe(tmp_path, algorithm, name="plain", total_steps=600, eval_episodes=0)
    mixed = write_recipe(tmp_path, algorithm, name="mixed", total_steps=600, eval_episodes=0,
                         extra="scenarios = [{}]\n")
    a = run_training(plain, progress_bar=False).model
    b = run_training(mixed, progress_bar=False).model
    assert weights_digest(a) == weights_digest(b)
