"""Tests of evac2d.training.imitation: the [pretrain] table, demonstrations, cloning, runs with pretraining."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from evac2d.config import ConfigError, ScenarioConfig
from evac2d.envs.observations import local_space
from evac2d.eval.policies import ScriptedGuide
from evac2d.training import imitation
from evac2d.training.buffers import LiveSlotRolloutBuffer
from evac2d.training.extractors import LocalCnn, window_of
from evac2d.training.imitation import (
    PolicySampler,
    PretrainConfig,
    _distribution_and_values,
    accuracy_of,
    collect_demonstrations,
    fit_policy,
)
from evac2d.training.recipe import load_recipe
from evac2d.training.train import run_training
from evac2d.training.vec_env import make_vec_env

LOCAL = {"objective": "evacuate", "observation": "local", "window": 9, "max_cycles": 150}


def _recipe(folder: Path, mode: str = "grid", pretrain: str = "", total_steps: int = 600) -> Path:
    path = folder / f"bc_{mode}.toml"
    path.write_text(
        f'algorithm = "PPO"\nmode = "{mode}"\nobservation = "local"\ntotal_steps = {total_steps}\n'
        'n_envs = 2\nseed = 1\ncheckpoint_interval = 300\neval_episodes = 1\neval_max_cycles = 60\n'
        '[scenario]\nobjective = "evacuate"\nwindow = 9\nmax_cycles = 120\n'
        f'{pretrain}'
        '[hyperparameters]\nn_steps = 32\nbatch_size = 64\nn_epochs = 1\n'
        'policy_kwargs = { features_extractor_class = "LocalCnn", '
        'features_extractor_kwargs = { features_dim = 32, channels = 4 }, net_arch = [16] }\n',
        encoding="utf-8")
    return path


def test_pretrain_table_is_checked(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"pretrain\.epoch.*valid keys:.*epochs"):
        load_recipe(_recipe(tmp_path, pretrain='[pretrain]\nepoch = 3\n'))
    with pytest.raises(ConfigError, match=r"pretrain\.episodes.*integer >= 1"):
        load_recipe(_recipe(tmp_path, pretrain='[pretrain]\nepisodes = 0\n'))
    with pytest.raises(ConfigError, match=r"pretrain\.workers.*integer >= 1"):
        load_recipe(_recipe(tmp_path, pretrain='[pretrain]\nworkers = 0\n'))
    with pytest.raises(ConfigError, match=r"pretrain\.dagger_epochs.*integer >= 0 \(default: epochs\)"):
        load_recipe(_recipe(tmp_path, pretrain='[pretrain]\ndagger_epochs = -1\n'))
    assert PretrainConfig().demonstrator == "shepherd"
    with pytest.raises(ConfigError, match=r"algorithm.*'PPO' or 'A2C' with \[pretrain\]"):
        load_recipe(_dqn_recipe(tmp_path))


def _dqn_recipe(folder: Path) -> Path:
    path = folder / "dqn_bc.toml"
    path.write_text('algorithm = "DQN"\nmode = "grid"\nobservation = "local"\ntotal_steps = 600\n'
                    '[scenario]\nobjective = "evacuate"\n[pretrain]\nepisodes = 2\n', encoding="utf-8")
    return path


def test_demonstration_seeds_are_kept_out_of_the_evaluation(tmp_path: Path) -> None:
    recipe = load_recipe(_recipe(tmp_path, pretrain='[pretrain]\nepisodes = 5\ndagger_rounds = 1\n'
                                                    'dagger_episodes = 3\n'))
    assert recipe.pretrain is not None
    assert recipe.pretrain.seeds == (recipe.training_seeds[1], recipe.training_seeds[1] + 8)
    first, last = recipe.eval_seeds
    assert last <= recipe.pretrain.seeds[0] or first >= recipe.pretrain.seeds[1]
    path = _recipe(tmp_path, pretrain='[pretrain]\nepisodes = 5\nseed = 1000000\n')
    text = path.read_text().replace('eval_episodes = 1\n', 'eval_episodes = 1\neval_seed = 1000002\n')
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"eval_seed.*demonstration seeds"):
        load_recipe(path)


def test_demonstrations_label_the_demonstrator_and_discount_returns() -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 2})
    guide = ScriptedGuide()
    data = collect_demonstrations(guide, [scenario], "grid", episodes=2, seed=0, gamma=0.9)
    assert len(data) > 0 and data.observations.shape[1:] == local_space(9).shape
    assert set(np.unique(data.episode)) == {0, 1}
    assert data.actions.min() >= 0 and data.actions.max() <= 8
    # the same episode replayed gives the same labels (the guide is deterministic)
    again = collect_demonstrations(guide, [scenario], "grid", episodes=2, seed=0, gamma=0.9)
    np.testing.assert_array_equal(again.actions, data.actions)
    assert np.all(np.isfinite(data.returns))
    assert len(data.evacuated_pct) == 2 and all(0 <= v <= 100 for v in data.evacuated_pct)


def test_dagger_plays_the_learner_but_labels_with_the_demonstrator() -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 1})
    always_stay = lambda obs, rng: np.full(len(obs), 8)  # noqa: E731
    data = collect_demonstrations(ScriptedGuide(), [scenario], "grid", episodes=1, seed=0, gamma=0.99,
                                  learner=always_stay, beta=0.0)
    # the robot never moves (the learner plays STAY), so it is truncated with the guide's labels recorded
    assert len(data) == 150 and (data.actions != 8).any()


def _small_ppo(scenario: ScenarioConfig) -> PPO:
    env = make_vec_env(scenario, "grid", 1, 0)
    torch.manual_seed(0)
    return PPO("MlpPolicy", env, rollout_buffer_class=LiveSlotRolloutBuffer, device="cpu", seed=0,
               policy_kwargs={"features_extractor_class": LocalCnn,
                              "features_extractor_kwargs": {"features_dim": 32, "channels": 4}, "net_arch": [32]})


def test_dagger_episodes_are_the_same_in_worker_processes() -> None:
    scenarios = [ScenarioConfig.from_dict({**LOCAL, "n_robots": 2, "max_cycles": 60}),
                 ScenarioConfig.from_dict({**LOCAL, "n_robots": 1, "map": "generated", "map_seeds": [0, 10],
                                           "max_cycles": 60})]
    model = _small_ppo(scenarios[0])
    learner = PolicySampler(model.policy)
    args = ("shepherd", scenarios, "grid", 5, 100, 0.99)
    serial = collect_demonstrations(*args, learner=learner, beta=0.5, first_episode=3)
    parallel = collect_demonstrations(*args, learner=learner, beta=0.5, first_episode=3, workers=2)
    for name in ("observations", "actions", "returns", "episode"):
        np.testing.assert_array_equal(getattr(parallel, name), getattr(serial, name))
    assert parallel.evacuated_pct == serial.evacuated_pct
    assert sorted(set(serial.episode.tolist())) == [3, 4, 5, 6, 7]
    # the learner played: the same episodes under the shepherd alone go elsewhere
    alone = collect_demonstrations(*args, first_episode=3)
    assert len(alone) != len(serial) or not np.array_equal(alone.observations, serial.observations)


def test_the_policy_sampler_draws_from_the_policy() -> None:
    class Uniform:
        device = "cpu"

        def get_distribution(self, obs: torch.Tensor) -> object:
            probs = torch.tensor([[0.0, 0.75, 0.25]]).repeat(len(obs), 1)
            return type("D", (), {"distribution": torch.distributions.Categorical(probs=probs)})()

    actions = PolicySampler(Uniform())(np.zeros((4000, 3), dtype=np.float32), np.random.default_rng(0))
    assert set(actions.tolist()) == {1, 2}
    assert abs((actions == 1).mean() - 0.75) < 0.03
    again = PolicySampler(Uniform())(np.zeros((4000, 3), dtype=np.float32), np.random.default_rng(0))
    np.testing.assert_array_equal(actions, again)


def test_cloning_fits_the_demonstrator() -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 2})
    data = collect_demonstrations(ScriptedGuide(), [scenario], "grid", episodes=6, seed=0, gamma=0.99)
    model = _small_ppo(scenario)
    before = accuracy_of(model.policy, data)
    stats = fit_policy(model.policy, data, epochs=40, batch_size=64, learning_rate=3e-3, value_coef=0.5,
                       rng=np.random.default_rng(0))
    after = accuracy_of(model.policy, data)
    assert after > max(before + 0.3, 0.8)
    assert stats["accuracy"] > 0.7 and np.isfinite(stats["value_mse"])
    model.get_env().close()


def test_one_forward_pass_gives_the_distribution_and_values_of_evaluate_actions() -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 2})
    data = collect_demonstrations(ScriptedGuide(), [scenario], "grid", episodes=1, seed=0, gamma=0.99)
    model = _small_ppo(scenario)
    obs, act = torch.as_tensor(data.observations[:50]), torch.as_tensor(data.actions[:50])
    values, log_prob, _ = model.policy.evaluate_actions(obs, act)
    distribution, values_once = _distribution_and_values(model.policy, obs)
    assert torch.equal(distribution.log_prob(act), log_prob) and torch.equal(values_once, values)
    assert torch.equal(distribution.distribution.probs, model.policy.get_distribution(obs).distribution.probs)
    model.get_env().close()


def test_dagger_rounds_fit_dagger_epochs_from_the_weights_before(monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 1, "max_cycles": 40})
    model = _small_ppo(scenario)
    fits: list[tuple[int, int]] = []

    def recording_fit(policy, data, epochs, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        fits.append((epochs, len(data)))
        return fit_policy(policy, data, epochs, *args, **kwargs)

    monkeypatch.setattr(imitation, "fit_policy", recording_fit)
    config = PretrainConfig(demonstrator="guide", episodes=2, epochs=3, dagger_rounds=2, dagger_episodes=1,
                            dagger_epochs=1, seed=0)
    card = imitation.pretrain(model, config, [scenario], "grid", log=None)
    assert [epochs for epochs, _ in fits] == [3, 1, 1]
    assert fits[0][1] < fits[1][1] < fits[2][1]  # each round adds its pairs to the data set
    assert card["config"]["dagger_epochs"] == 1
    model.get_env().close()
    fits.clear()
    model = _small_ppo(scenario)
    imitation.pretrain(model, PretrainConfig(demonstrator="guide", episodes=2, epochs=3, dagger_rounds=1,
                                             dagger_episodes=1, seed=0), [scenario], "grid", log=None)
    assert [epochs for epochs, _ in fits] == [3, 3]  # by default every fit makes `epochs` passes
    model.get_env().close()


def test_local_cnn_reads_the_window_from_the_space() -> None:
    assert window_of(local_space(15)) == 15
    assert window_of(local_space(15, compass=True)) == 15
    import torch

    from evac2d.training.extractors import LocalCnn

    cnn = LocalCnn(local_space(9, compass=True), features_dim=32)  # the compass joins the globals
    assert cnn(torch.zeros(2, local_space(9, compass=True).shape[0])).shape == (2, 32)
    viewing = LocalCnn(local_space(9, exit_view=True), features_dim=32)  # the exit view is an eighth plane
    assert viewing.cnn[0].in_channels == 8 and cnn.cnn[0].in_channels == 7
    assert viewing(torch.zeros(2, local_space(9, exit_view=True).shape[0])).shape == (2, 32)
    with pytest.raises(ValueError, match="local"):
        window_of(local_space(15).__class__(0, 1, (100,)))


@pytest.mark.parametrize(("mode", "workers"), [("grid", 2), ("physics", 1)])
def test_training_with_pretrain_writes_the_cloned_policy_and_card(tmp_path: Path, mode: str, workers: int) -> None:
    path = _recipe(tmp_path, mode, pretrain='[pretrain]\ndemonstrator = "guide"\nepisodes = 2\nepochs = 2\n'
                                            f'dagger_rounds = 1\ndagger_episodes = 2\nworkers = {workers}\n')
    result = run_training(path, progress_bar=False)
    run = tmp_path / f"bc_{mode}.run"
    assert (run / "pretrained.zip").is_file() and PPO.load(run / "pretrained.zip", device="cpu")
    card = json.loads((tmp_path / f"bc_{mode}.json").read_text())
    assert card["pretrain"]["config"]["demonstrator"] == "guide"
    assert card["pretrain"]["config"]["workers"] == workers
    assert [r["round"] for r in card["pretrain"]["rounds"]] == [0, 1]
    assert all(0 <= r["evacuated_pct"] <= 100 for r in card["pretrain"]["rounds"])
    assert card["total_wall_time_s"] >= card["wall_time_s"]
    assert card["recipe"]["pretrain"]["seed"] == card["pretrain"]["seeds"][0]
    assert result.steps >= 600


def _fit_failing_at(fit_index: int | None, error: type[BaseException] = KeyboardInterrupt):  # noqa: ANN202
    """A stand-in for ``fit_policy`` that raises ``error`` at fit ``fit_index`` (0 first; None: never)."""
    fits = []

    def fit(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        if len(fits) == fit_index:
            raise error
        fits.append(1)
        return fit_policy(*args, **kwargs)

    return fit


def _cloning(tmp_path: Path, name: str, scenario: ScenarioConfig, config: PretrainConfig,
             monkeypatch: pytest.MonkeyPatch, stop_at_fit: int | None = None) -> tuple[PPO, dict]:
    """A cloning with its progress in ``tmp_path / name``; with ``stop_at_fit``, Ctrl-C at that fit (0 first)."""
    folder = tmp_path / name
    folder.mkdir(exist_ok=True)
    monkeypatch.setattr(imitation, "fit_policy", _fit_failing_at(stop_at_fit))
    model = _small_ppo(scenario)
    try:
        card = imitation.pretrain(model, config, [scenario], "grid", log=None, progress=folder)
    finally:
        monkeypatch.setattr(imitation, "fit_policy", fit_policy)
        model.get_env().close()
    return model, card


@pytest.mark.parametrize("stop_at_fit", [1, 2, None])
def test_a_stopped_cloning_resumes_to_the_same_weights(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       stop_at_fit: int | None) -> None:
    # stopped in the first or second DAgger fit, or after the last fit (before the run saved the clone)
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 2, "max_cycles": 40})
    config = PretrainConfig(demonstrator="shepherd", episodes=3, epochs=2, dagger_rounds=2, dagger_episodes=2,
                            seed=0)
    whole, card = _cloning(tmp_path, "whole", scenario, config, monkeypatch)
    if stop_at_fit is None:
        _cloning(tmp_path, "stopped", scenario, config, monkeypatch)
    else:
        with pytest.raises(KeyboardInterrupt):
            _cloning(tmp_path, "stopped", scenario, config, monkeypatch, stop_at_fit=stop_at_fit)
    finished = 3 if stop_at_fit is None else stop_at_fit
    assert imitation.finished_rounds(tmp_path / "stopped") == finished
    resumed, resumed_card = _cloning(tmp_path, "stopped", scenario, config, monkeypatch)
    for name, tensor in whole.policy.state_dict().items():
        assert torch.equal(tensor, resumed.policy.state_dict()[name]), name
    assert resumed_card["resumed_after_rounds"] == finished
    assert [r["samples"] for r in resumed_card["rounds"]] == [r["samples"] for r in card["rounds"]]
    assert [r["loss"] for r in resumed_card["rounds"]] == [r["loss"] for r in card["rounds"]]


def test_a_cloning_resumed_with_another_pretrain_table_is_refused(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 1, "max_cycles": 40})
    config = PretrainConfig(demonstrator="guide", episodes=2, epochs=1, dagger_rounds=1, dagger_episodes=1, seed=0)
    with pytest.raises(KeyboardInterrupt):
        _cloning(tmp_path, "run", scenario, config, monkeypatch, stop_at_fit=1)
    other = PretrainConfig(demonstrator="guide", episodes=2, epochs=3, dagger_rounds=1, dagger_episodes=1, seed=0)
    with pytest.raises(ConfigError, match=r"cannot resume the cloning in .*run: it was made with \[pretrain\] "
                                          r"epochs = 1, the recipe now says 3; put it back, or start again"):
        _cloning(tmp_path, "run", scenario, other, monkeypatch)


def test_training_interrupted_while_cloning_keeps_the_rounds_and_resumes(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    path = _recipe(tmp_path, "grid", pretrain='[pretrain]\ndemonstrator = "guide"\nepisodes = 2\nepochs = 2\n'
                                              'dagger_rounds = 2\ndagger_episodes = 1\n')
    # Ctrl-C (SIGTERM too: terminate_as_interrupt) during the second fit
    monkeypatch.setattr(imitation, "fit_policy", _fit_failing_at(1))
    stopped = run_training(path, progress_bar=False)
    run = tmp_path / "bc_grid.run"
    assert stopped.interrupted and stopped.card is None
    assert (run / "pretrain_round_0.pt").is_file() and imitation.finished_rounds(run) == 1
    assert not (tmp_path / "bc_grid.zip").exists()
    monkeypatch.setattr(imitation, "fit_policy", fit_policy)
    result = run_training(path, resume=True, progress_bar=False)
    card = json.loads((tmp_path / "bc_grid.json").read_text())
    assert card["pretrain"]["resumed_after_rounds"] == 1
    assert [r["round"] for r in card["pretrain"]["rounds"]] == [0, 1, 2]
    assert result.steps >= 600 and (run / "pretrained.zip").is_file()


def test_training_interrupted_in_its_first_fit_leaves_no_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _recipe(tmp_path, "grid", pretrain='[pretrain]\ndemonstrator = "guide"\nepisodes = 2\nepochs = 1\n')
    monkeypatch.setattr(imitation, "fit_policy", _fit_failing_at(0))
    with pytest.raises(KeyboardInterrupt):
        run_training(path, progress_bar=False)
    assert not (tmp_path / "bc_grid.run").exists()  # nothing finished: a plain run starts again
    monkeypatch.setattr(imitation, "fit_policy", fit_policy)
    assert run_training(path, progress_bar=False).steps >= 600


def test_a_fresh_run_that_fails_after_a_cloning_round_keeps_it(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    path = _recipe(tmp_path, "grid", pretrain='[pretrain]\ndemonstrator = "guide"\nepisodes = 2\nepochs = 1\n'
                                              'dagger_rounds = 1\ndagger_episodes = 1\n')
    monkeypatch.setattr(imitation, "fit_policy", _fit_failing_at(1, MemoryError))  # any failure, not only Ctrl-C
    with pytest.raises(MemoryError):
        run_training(path, progress_bar=False)
    assert imitation.finished_rounds(tmp_path / "bc_grid.run") == 1
    monkeypatch.setattr(imitation, "fit_policy", fit_policy)
    run_training(path, resume=True, progress_bar=False)
    card = json.loads((tmp_path / "bc_grid.json").read_text())
    assert card["pretrain"]["resumed_after_rounds"] == 1


def test_resuming_a_cloning_of_a_changed_network_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 1, "max_cycles": 40})
    config = PretrainConfig(demonstrator="guide", episodes=2, epochs=1, dagger_rounds=1, dagger_episodes=1, seed=0)
    with pytest.raises(KeyboardInterrupt):
        _cloning(tmp_path, "run", scenario, config, monkeypatch, stop_at_fit=1)
    env = make_vec_env(scenario, "grid", 1, 0)
    other = PPO("MlpPolicy", env, rollout_buffer_class=LiveSlotRolloutBuffer, device="cpu", seed=0,
                policy_kwargs={"net_arch": [8]})
    with pytest.raises(ConfigError, match=r"cannot resume the cloning from .*pretrain_round_0\.pt: .*restore the "
                                          r"recipe's network, or start again with --overwrite"):
        imitation.pretrain(other, config, [scenario], "grid", log=None, progress=tmp_path / "run")
    env.close()


def test_a_cloning_resumed_on_other_scenarios_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = ScenarioConfig.from_dict({**LOCAL, "n_robots": 1, "max_cycles": 40})
    config = PretrainConfig(demonstrator="guide", episodes=2, epochs=1, dagger_rounds=1, dagger_episodes=1, seed=0)
    with pytest.raises(KeyboardInterrupt):
        _cloning(tmp_path, "run", scenario, config, monkeypatch, stop_at_fit=1)
    other = ScenarioConfig.from_dict({**LOCAL, "n_robots": 1, "max_cycles": 40, "n_humans": 4})
    with pytest.raises(ConfigError, match=r"cannot resume the cloning in .*run: the recipe's training scenarios or "
                                          r"mode changed since it began; put them back, or start again"):
        _cloning(tmp_path, "run", other, config, monkeypatch)
    assert imitation.finished_rounds(tmp_path / "run") == 1  # the refused resume left the rounds as they were
