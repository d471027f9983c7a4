"""Scenario configuration: validation, presets, TOML loading."""

from __future__ import annotations

import dataclasses

import pytest

from evac2d.config import ConfigError, ScenarioConfig, load_scenario, preset, preset_names, resolve_scenario


def test_defaults_are_the_papers():
    config = ScenarioConfig()
    assert (config.map, config.n_robots, config.n_humans) == ("baseline", 3, 10)
    assert (config.vision, config.random_move_prob, config.robot_handicap) == (7.0, 0.25, 2.0)
    weights = config.rewards
    assert (weights.exit, weights.collide, weights.wall, weights.goal, weights.count_exited) == (1, 1, 1, 1, 1)
    assert (weights.penalty, weights.collect, weights.num_follow, weights.hum_dist) == (0, 0, 0, 0)
    assert config.max_cycles == 1000
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.n_humans = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"n_humans": -1}, "'n_humans'"),
        ({"random_move_prob": 1.5}, "'random_move_prob'"),
        ({"exits": "sideways"}, "map, random_top, random_any"),
        ({"max_cycles": 0}, "'max_cycles'"),
        ({"rewards": {"goal": -1}}, "'rewards.goal'"),
        ({"physics": {"substep_dt_s": 0.5}}, "'physics.substep_dt_s'"),
        ({"n_robots": 2.5}, "'n_robots'"),
    ],
)
def test_out_of_range_values_name_the_key(values, fragment):
    with pytest.raises(ConfigError, match=fragment):
        ScenarioConfig.from_dict(values)


def test_unknown_keys_name_the_key_and_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown scenario key 'n_humanz'.*n_humans"):
        ScenarioConfig.from_dict({"n_humanz": 3})
    with pytest.raises(ConfigError, match=r"unknown key 'rewards\.goal_weight'"):
        ScenarioConfig.from_dict({"rewards": {"goal_weight": 1}})


def test_presets_cover_the_papers_experiments():
    names = preset_names()
    for name in ("baseline", "two_exits", "random_exit", "increased_vision", "humans_20", "robots_5",
                 *(f"layout_{i}" for i in range(1, 6))):
        assert name in names
    assert preset("two_exits").map == "two_exits"
    randomized = preset("random_exit")
    assert randomized.exits == "random_top" and randomized.goal_offset == -0.25
    with pytest.raises(ConfigError, match="unknown preset 'nope'"):
        preset("nope")


def test_toml_loading(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('preset = "two_exits"\nn_humans = 20\n[rewards]\ncollect = 0.5\n')
    config = load_scenario(path)
    assert (config.map, config.n_humans, config.rewards.collect, config.rewards.goal) == ("two_exits", 20, 0.5, 1.0)
    path.write_text("n_humans = 20\nvisoin = 3\n")
    with pytest.raises(ConfigError, match=rf"{path}: unknown scenario key 'visoin'"):
        load_scenario(path)
    path.write_text("n_humans = \n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_scenario(path)


def test_a_map_file_given_as_the_scenario_is_the_default_scenario_on_that_map(tmp_path):
    path = tmp_path / "office.map"
    path.write_text("name: office\ncell_size: 0.5\n\n#E#\n#.#\n###\n")
    assert resolve_scenario(str(path)) == ScenarioConfig(map=str(path))
    assert resolve_scenario(path) == ScenarioConfig(map=str(path))
