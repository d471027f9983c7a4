"""PettingZoo's own tests for every observation kind in both modes (continuous: physics only)."""

from __future__ import annotations

import functools
import types

import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test, seed_test

from evac2d.envs.pettingzoo import make_env

CASES = [("grid", "paper"), ("grid", "paper_ego"), ("grid", "local"),
         ("physics", "paper"), ("physics", "paper_ego"), ("physics", "local"), ("physics", "continuous")]
SMALL = {"n_humans": 8, "window": 9}
"""A few humans and a small window keep the suite fast."""

pytestmark = pytest.mark.filterwarnings("ignore:reset\\(\\) ignores unknown option")  # api_test's probe


def env_fn(kind: str, mode: str, observation: str, **extra):  # type: ignore[no-untyped-def]
    return functools.partial(make_env, kind, mode, observation=observation, **SMALL, **extra)


@pytest.mark.parametrize(("mode", "observation"), CASES)
def test_api_tests(mode, observation):
    api_test(env_fn("aec", mode, observation)(), num_cycles=40)
    parallel_api_test(env_fn("parallel", mode, observation)(), num_cycles=40)


@pytest.mark.parametrize(("mode", "observation"), CASES)
def test_seed_tests(mode, observation):
    seed_test(env_fn("aec", mode, observation, exits="random_any"), num_cycles=20)
    parallel_seed_test(env_fn("parallel", mode, observation, exits="random_any"), num_cycles=20)


@pytest.mark.parametrize(("mode", "observation"), CASES)
def test_max_cycles(tmp_path, mode, observation):
    # PettingZoo counts cycles (every agent once); evac2d's max_cycles counts robot turns
    rows = ["#EE#################"] + ["#..................#"] * 13 + ["#RRRRRRRRRRRRRRRRRR#"] * 5 + ["#" * 20]
    path = tmp_path / "far.map"
    path.write_text("name: far\n\n" + "\n".join(rows) + "\n")
    n_robots = 3
    module = types.SimpleNamespace(
        env=lambda max_cycles: env_fn("aec", mode, observation, map=str(path))(max_cycles=max_cycles * n_robots),
        parallel_env=lambda max_cycles: env_fn("parallel", mode, observation, map=str(path))(
            max_cycles=max_cycles * n_robots),
    )
    max_cycles_test(module)


@pytest.mark.parametrize(("mode", "observation"), CASES)
def test_render_test(mode, observation):
    render_test(env_fn("aec", mode, observation))


EVACUATE_CASES = [("grid", "local", {}), ("physics", "local", {}), ("grid", "paper_ego", {}),
                  ("grid", "local", {"map": "generated", "map_seeds": [0, 50]}),
                  ("physics", "local", {"map": "generated", "map_seeds": [0, 50]}),
                  ("grid", "local", {"map": "generated", "map_seeds": [0, 50], "compass": True}),
                  ("physics", "local", {"compass": True}),
                  ("grid", "local", {"exit_view": True}), ("physics", "local", {"exit_view": True, "compass": True}),
                  ("grid", "local", {"exit_view": True, "claim": True}),
                  ("physics", "local", {"map": "generated", "map_seeds": [0, 50], "claim": True}),
                  ("grid", "local", {"exit_view": True, "claim": True, "claim_memory": True}),
                  ("physics", "local", {"claim": True, "claim_memory": True}),
                  ("grid", "local", {"exit_view": True, "claim": True, "shepherd_claims": True}),
                  ("physics", "local", {"map": "generated", "map_seeds": [0, 50], "claim": True,
                                        "shepherd_claims": True})]


@pytest.mark.parametrize(("mode", "observation", "extra"), EVACUATE_CASES)
def test_api_tests_with_the_evacuate_objective(mode, observation, extra):
    fields = {"objective": "evacuate", **extra}
    api_test(env_fn("aec", mode, observation, **fields)(), num_cycles=60)
    parallel_api_test(env_fn("parallel", mode, observation, **fields)(), num_cycles=60)
    seed_test(env_fn("aec", mode, observation, **fields), num_cycles=20)
    parallel_seed_test(env_fn("parallel", mode, observation, **fields), num_cycles=20)
