"""Policies: the scripted guide, loading by spec, the switching schedule."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from evac2d.config import ScenarioConfig
from evac2d.engines.grid import GridEngine
from evac2d.eval.evaluate import evaluate_summary
from evac2d.eval.policies import ScriptedGuide, SwitchingPolicy, load_policy


class Constant:
    def __init__(self, action: int) -> None:
        self.action, self.name, self.calls = action, f"always_{action}", 0

    def reset(self) -> None:
        pass

    def act(self, observation, robot, engine) -> int:
        self.calls += 1
        return self.action


def test_guide_walks_the_shortest_path_out():
    engine = GridEngine(ScenarioConfig(n_humans=0, map="layout_1"))
    engine.reset(np.random.default_rng(0), robot_cells=[(12, 10), (18, 1), (18, 18)], human_cells=[])
    guide = ScriptedGuide()
    while not engine.episode_over:
        engine.robot_turn(guide.act(engine.code_grid(), engine.current_robot, engine))
    assert engine.all_robots_exited
    # out of the U-shaped cup, through the one-cell passage at (6,16), to the door: no wasted turns
    assert engine.robot_steps < 3 * 30


def test_switching_policy_hands_over_after_k_rounds():
    first, second = Constant(8), Constant(0)
    policy = SwitchingPolicy(first, second, switch_after=3)
    engine = GridEngine(ScenarioConfig(n_humans=0))
    engine.reset(np.random.default_rng(0), robot_cells=[(10, 5), (10, 10), (10, 15)], human_cells=[])
    while engine.round < 5:
        engine.robot_turn(policy.act(None, engine.current_robot, engine))
    assert first.calls == 3 * 3 and second.calls == 2 * 3
    with pytest.raises(ValueError, match="switch_after"):
        SwitchingPolicy(first, second, -1)


def test_cli_switching_schedule(capsys):
    from evac2d.cli import main

    assert main(["evaluate", "--policy", "guide", "--switch-to", "guide", "--switch-after", "5", "--episodes", "2",
                 "--quiet"]) == 0
    assert "guide->guide@5" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["evaluate", "--switch-to"])


def test_load_policy_specs(tmp_path):
    assert isinstance(load_policy("guide"), ScriptedGuide)
    with pytest.raises(FileNotFoundError, match="policy file not found"):
        load_policy(tmp_path / "none.zip")
    bogus = tmp_path / "bogus.zip"
    bogus.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model"):
        load_policy(bogus)


def test_guide_is_a_floor_in_both_modes():
    for mode in ("grid", "physics"):
        summary = evaluate_summary("guide", "baseline", mode=mode, episodes=5, seed=0)
        assert summary["robots_inside"]["mean"] == 0.0   # every robot walks out


def test_policy_observation_mismatch_is_a_clear_error():
    from evac2d.shipped import shipped_policy_path

    path = shipped_policy_path("paper_baseline_dqn")
    assert path is not None, "the shipped grid policy is missing from policies/"
    with pytest.raises(ValueError, match=r"expects observations of shape \(20, 20\), the scenario gives \(58,\)"):
        evaluate_summary(path, ScenarioConfig(observation="continuous"), mode="physics", episodes=1)
    # the same line when an episode is played directly, not a shape error from inside the network
    from evac2d.eval.evaluate import make_eval_env, run_episode

    env = make_eval_env(ScenarioConfig(observation="local"), "grid")
    with pytest.raises(ValueError, match=r"expects observations of shape \(20, 20\), the scenario gives.*"
                       r'observation="paper" or "paper_ego", on a map of 20 x 20 cells'):
        run_episode(env, load_policy(path), seed=0)
    # the hint names the kind and window that fit the policy, here the shipped guide's local window
    guide = shipped_policy_path("evacuate_grid")
    assert guide is not None, "the shipped evacuation guide is missing from policies/"
    with pytest.raises(ValueError, match=r'the scenario gives \(20, 20\).*observation="local" --set window=15'):
        run_episode(make_eval_env(ScenarioConfig(), "grid"), load_policy(guide), seed=0)


@pytest.mark.parametrize("algorithm", ["PPO", "DQN", "A2C"])
def test_greedy_network_gives_predicts_action(algorithm: str) -> None:
    import stable_baselines3 as sb3
    from gymnasium import spaces

    from evac2d.eval.policies import SB3Policy

    class Room(gym.Env):
        observation_space = spaces.Box(0.0, 1.0, (7 * 5 * 5 + 8,), np.float32)
        action_space = spaces.Discrete(9)

    model = getattr(sb3, algorithm)("MlpPolicy", Room(), seed=3, device="cpu")
    fast, slow = SB3Policy(model), SB3Policy(model)
    slow._greedy = None  # the plain model.predict path
    assert fast._greedy is not None
    rng = np.random.default_rng(0)
    for obs in rng.random((200, *Room.observation_space.shape), dtype=np.float32):
        assert fast.act(obs, 0, None) == slow.act(obs, 0, None)


def test_paper_policy_runs_its_network_directly_and_scores_the_same() -> None:
    shipped = Path(__file__).resolve().parents[2] / "policies" / "paper_baseline_dqn.zip"
    fast, slow = load_policy(shipped), load_policy(shipped)
    slow._greedy = None
    assert fast._greedy is not None
    a, b = (evaluate_summary(p, "baseline", "grid", episodes=5, seed=0) for p in (fast, slow))
    assert a == b
