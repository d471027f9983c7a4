"""Every bad recipe gets one clear line naming the file and the key, before anything trains or is written."""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from evac2d.cli import main
from evac2d.config import ConfigError
from evac2d.training.recipe import (
    DEFAULT_REPLAY_BUFFER_CAP,
    RESERVED_HYPERPARAMETERS,
    algorithm_class,
    load_recipe,
    valid_hyperparameters,
)
from tests.training.test_training import write_recipe


def set_line(key: str, value: str) -> Callable[[str], str]:
    """Replace the line ``key = ...`` (it must exist)."""
    def edit(text: str) -> str:
        new, n = re.subn(rf"^{re.escape(key)} = .*$", f"{key} = {value}", text, count=1, flags=re.M)
        assert n == 1, f"no line {key!r} to replace"
        return new
    return edit


def add_hyperparameter(line: str) -> Callable[[str], str]:
    """Append ``line`` to the [hyperparameters] table (the last table of the file)."""
    return lambda text: text + line + "\n"


def add_top(line: str) -> Callable[[str], str]:
    """Insert a top-level ``line`` at the start of the file."""
    return lambda text: line + "\n" + text


def drop_line(key: str) -> Callable[[str], str]:
    return lambda text: re.sub(rf"^{re.escape(key)} = .*\n", "", text, flags=re.M)


BAD_RECIPES: list[tuple[str, str, Callable[[str], str], str]] = [
    # (case id, algorithm, edit of a valid recipe, text the message must contain: the key)
    ("learning_rate_string", "DQN", set_line("learning_rate", '"fast"'), "hyperparameters.learning_rate"),
    ("learning_rate_negative", "PPO", add_hyperparameter("learning_rate = -1e-3"), "hyperparameters.learning_rate"),
    ("net_arch_string", "DQN", set_line("policy_kwargs", '{ net_arch = "64" }'), "policy_kwargs.net_arch"),
    ("net_arch_zero_width", "PPO", set_line("policy_kwargs", "{ net_arch = [64, 0] }"), "policy_kwargs.net_arch"),
    ("policy_kwargs_unknown", "DQN", set_line("policy_kwargs", "{ net_archs = [64] }"), "policy_kwargs.net_archs"),
    ("activation_unknown", "PPO", set_line("policy_kwargs", '{ activation_fn = "Relu" }'), "activation_fn"),
    ("optimizer_kwargs_unknown", "DQN", set_line("policy_kwargs", "{ optimizer_kwargs = { foo = 1 } }"),
     "optimizer_kwargs"),
    ("cnn_on_grid_observation", "DQN", add_top('policy = "CnnPolicy"'), "'policy'"),
    ("policy_unknown", "DQN", add_top('policy = "MultiInputPolicy"'), "'policy'"),
    ("ppo_n_steps_zero", "PPO", set_line("n_steps", "0"), "hyperparameters.n_steps"),
    ("a2c_n_steps_float", "A2C", set_line("n_steps", "8.0"), "hyperparameters.n_steps"),
    ("dqn_batch_size_zero", "DQN", set_line("batch_size", "0"), "hyperparameters.batch_size"),
    ("ppo_batch_size_zero", "PPO", set_line("batch_size", "0"), "hyperparameters.batch_size"),
    ("ppo_batch_size_one", "PPO", set_line("batch_size", "1"), "hyperparameters.batch_size"),
    ("gamma_five", "DQN", add_hyperparameter("gamma = 5"), "hyperparameters.gamma"),
    ("gae_lambda_negative", "PPO", add_hyperparameter("gae_lambda = -0.1"), "hyperparameters.gae_lambda"),
    ("final_eps_above_one", "DQN", add_hyperparameter("exploration_final_eps = 1.5"), "exploration_final_eps"),
    ("final_eps_above_initial", "DQN", add_hyperparameter("exploration_initial_eps = 0.1\nexploration_final_eps = 0.2"),
     "exploration_final_eps"),
    ("train_freq_episode", "DQN", set_line("train_freq", '[4, "episode"]'), "hyperparameters.train_freq"),
    ("learning_starts_beyond_run", "DQN", set_line("learning_starts", "5000"), "hyperparameters.learning_starts"),
    ("buffer_size_zero", "DQN", set_line("buffer_size", "0"), "hyperparameters.buffer_size"),
    ("optimize_memory_usage", "DQN", add_hyperparameter("optimize_memory_usage = true"), "optimize_memory_usage"),
    ("dqn_n_step_returns", "DQN", add_hyperparameter("n_steps = 3"), "hyperparameters.n_steps"),
    ("use_sde", "PPO", add_hyperparameter("use_sde = true"), "hyperparameters.use_sde"),
    ("clip_range_zero", "PPO", add_hyperparameter("clip_range = 0"), "hyperparameters.clip_range"),
    ("device_unknown", "A2C", add_hyperparameter('device = "gpu"'), "hyperparameters.device"),
    ("unknown_hyperparameter", "PPO", add_hyperparameter("exploration_fraction = 0.3"), "exploration_fraction"),
    ("hyperparameters_not_a_table", "DQN",
     lambda text: text.replace("[scenario]", "hyperparameters = 5\n[scenario]").split("[hyperparameters]")[0],
     "hyperparameters"),
    ("total_steps_zero", "DQN", set_line("total_steps", "0"), "total_steps"),
    ("total_steps_negative", "PPO", set_line("total_steps", "-100"), "total_steps"),
    ("total_steps_missing", "DQN", drop_line("total_steps"), "total_steps"),
    ("n_envs_zero", "DQN", set_line("n_envs", "0"), "n_envs"),
    ("algorithm_unknown", "DQN", set_line("algorithm", '"SAC"'), "algorithm"),
    ("mode_unknown", "DQN", set_line("mode", '"hex"'), "mode"),
    ("scenario_missing", "DQN",
     lambda text: re.sub(r"\[scenario\]\npreset = \"baseline\"\nmax_cycles = 300\n\n", "", text), "scenario"),
    ("scenario_key_unknown", "DQN", set_line("max_cycles", "300\nmax_cycle = 3"), "max_cycle"),
    ("observation_not_in_mode", "DQN", set_line("observation", '"continuous"'), "observation"),
    ("physics_eval_round_does_not_fit", "DQN",
     lambda text: set_line("eval_max_cycles", "2")(set_line("mode", '"physics"')(text)), "eval_max_cycles"),
    ("eval_seed_in_tuning_seeds", "DQN", add_top("eval_seed = 10_000"), "eval_seed"),
    ("tuning_seeds_not_a_range", "PPO", add_top("tuning_seeds = 5"), "tuning_seeds"),
    ("empty_file", "DQN", lambda text: "", "empty recipe"),
    ("comments_only", "DQN", lambda text: "# nothing here\n", "empty recipe"),
    ("malformed_toml", "DQN", lambda text: text + "gamma = \n", "malformed TOML"),
]


def outputs(folder: Path, name: str) -> list[Path]:
    """Everything under the recipe's output name: NAME.zip, NAME.json, NAME.run*."""
    return sorted(p for p in folder.iterdir() if p.name.startswith(name + ".") and p.suffix != ".toml")


@pytest.mark.parametrize(("algorithm", "edit", "key"), [case[1:] for case in BAD_RECIPES],
                         ids=[case[0] for case in BAD_RECIPES])
def test_bad_recipe_fails_with_one_line_naming_file_and_key(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                             algorithm: str, edit: Callable[[str], str],
                                                             key: str) -> None:
    path = write_recipe(tmp_path, algorithm, name="bad")
    path.write_text(edit(path.read_text(encoding="utf-8")), encoding="utf-8")
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert key in lines[0] and str(path) in lines[0], lines[0]
    assert re.search(r"valid|required|needs|must|malformed", lines[0]), lines[0]  # says what would be right
    assert outputs(tmp_path, path.stem) == []


def test_every_hyperparameter_sb3_accepts_has_a_rule() -> None:
    for algorithm in ("DQN", "PPO", "A2C"):
        params = inspect.signature(algorithm_class(algorithm).__init__).parameters
        accepted = {p for p in params if p != "self" and p not in RESERVED_HYPERPARAMETERS
                    and params[p].kind is not inspect.Parameter.VAR_KEYWORD}
        assert set(valid_hyperparameters(algorithm)) == accepted, algorithm


def test_shipped_recipes_pass_every_check() -> None:
    for path in sorted((Path(__file__).parents[2] / "policies").glob("*.toml")):
        load_recipe(path)


def test_replay_buffer_defaults_to_the_run_size_capped(tmp_path: Path) -> None:
    small = write_recipe(tmp_path, "DQN", name="small")
    small.write_text(set_line("buffer_size", "1200")(small.read_text()).replace("buffer_size = 1200\n", ""))
    assert load_recipe(small).replay_buffer_size == 1200  # total_steps
    assert load_recipe(small).sb3_kwargs()["buffer_size"] == 1200
    big = write_recipe(tmp_path, "DQN", name="big", total_steps=5_000_000)
    big.write_text(big.read_text().replace("buffer_size = 5000\n", ""))
    assert load_recipe(big).replay_buffer_size == DEFAULT_REPLAY_BUFFER_CAP
    explicit = write_recipe(tmp_path, "DQN", name="explicit")
    assert load_recipe(explicit).replay_buffer_size == 5000
    assert load_recipe(write_recipe(tmp_path, "PPO")).replay_buffer_size is None


def test_resume_after_changing_the_algorithm_fails_with_one_line(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture) -> None:
    from evac2d.training.train import RunPaths, run_training
    from tests.training.test_training import InterruptAt

    path = write_recipe(tmp_path, "DQN", name="switch", total_steps=1500, checkpoint_interval=400, eval_episodes=0)
    run_training(path, progress_bar=False, callbacks=[InterruptAt(500)])
    checkpoints = sorted(RunPaths.for_recipe(path).checkpoints.iterdir())
    (tmp_path / "ppo").mkdir()
    ppo = write_recipe(tmp_path / "ppo", "PPO", name="switch")  # the same run name, now PPO
    path.write_text(ppo.read_text())
    assert main(["train", str(path), "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "algorithm = 'DQN'" in err and "'PPO'" in err and "--overwrite" in err
    assert sorted(RunPaths.for_recipe(path).checkpoints.iterdir()) == checkpoints  # nothing touched


def test_resume_of_a_run_without_manifest_reads_the_algorithm_from_the_checkpoint(tmp_path: Path) -> None:
    from evac2d.training.train import RunPaths, run_training
    from tests.training.test_training import InterruptAt

    path = write_recipe(tmp_path, "PPO", name="old", total_steps=1500, checkpoint_interval=400, eval_episodes=0)
    run_training(path, progress_bar=False, callbacks=[InterruptAt(500)])
    RunPaths.for_recipe(path).manifest.unlink()
    (tmp_path / "dqn").mkdir()
    path.write_text(write_recipe(tmp_path / "dqn", "DQN", name="old").read_text())
    with pytest.raises(ConfigError, match=r"algorithm = 'PPO'.*'DQN'"):
        run_training(path, resume=True, progress_bar=False)
