"""A corpus of bad input: every case ends with one clear line, nothing hangs, nothing is left behind.

Classes: scenarios (ranges and combinations, also those only the map
decides), the command line (output paths, numbers, empty names, policy
files, SIGTERM), the Python API (numpy scalars and paths accepted, seeds,
modes), and the command's catch-all (bad input is one line, a bug keeps its
traceback). Command cases run through :func:`evac2d.cli.main` in this process
and assert the last stderr line names what is wrong, where and what is valid,
with no traceback and no file left in the folder (hidden partial files included).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from evac2d import cli
from evac2d.atomic import atomic_output, check_output_path
from evac2d.cli import main
from evac2d.config import ConfigError, ScenarioConfig, check_physics_fits
from evac2d.errors import InputError, OutputPathError, PolicyError, user_error_message
from evac2d.maps import load_map

REPO = Path(__file__).resolve().parents[1]
ALL_REWARDS_ZERO = {k: 0 for k in ("exit", "collide", "wall", "goal", "count_exited")}
ALL_EVACUATION_ZERO = {k: 0 for k in ("human_out", "time", "stranded", "collide", "wall", "early_exit")}


def files_under(folder: Path) -> list[str]:
    """Every file and folder below ``folder``, hidden ones too, as sorted relative paths."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def run_main(argv: list[str], capsys: pytest.CaptureFixture) -> tuple[int, list[str]]:
    """``main(argv)``'s exit code (argparse's included) and its stderr lines."""
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = int(exit_.code or 0)
    return code, capsys.readouterr().err.strip().splitlines()


def assert_one_line_error(code: int, lines: list[str], command: str, fragments: tuple[str, ...]) -> None:
    assert code == 2, lines
    assert lines, "no message"
    assert not any("Traceback" in line for line in lines), "\n".join(lines)
    last = lines[-1]
    prefix = re.match(rf"evac2d {command}( \w+)?: error: ", last)  # argparse names the sub-subcommand too
    assert prefix, last
    if not last[prefix.end():].startswith("argument "):  # argparse prints its usage above its line
        assert len(lines) == 1, "\n".join(lines)
    for fragment in fragments:
        assert fragment in last, (fragment, last)


# ------------------------------------------------------------------------------------------- scenarios

SCENARIO_CASES = [
    ("decision_dt_hangs", {"physics": {"decision_dt_s": 1e6}}, ("'physics.decision_dt_s'", "[0.01, 10]")),
    ("human_radius_2m", {"physics": {"human_radius_m": 2.0}}, ("'physics.human_radius_m'", "[0.05, 0.5]")),
    ("robot_radius_0", {"physics": {"robot_radius_m": 0.0}}, ("'physics.robot_radius_m'", "valid")),
    ("no_force", {"physics": {"max_force_n": 0.0}}, ("'physics.max_force_n'", "valid")),
    ("tau_below_substep", {"physics": {"relaxation_time_s": 0.001}}, ("'physics.relaxation_time_s'", "substep")),
    ("speed_1e300", {"physics": {"human_speed_mps": 1e300}}, ("'physics.human_speed_mps'", "[0.1, 5]")),
    ("substep_tiny", {"physics": {"substep_dt_s": 1e-9}}, ("'physics.substep_dt_s'", "[0.001, 0.05]")),
    ("substeps_too_many", {"physics": {"decision_dt_s": 10.0, "substep_dt_s": 0.001}},
     ("'physics.decision_dt_s'", "at most 1000 substeps", "10000")),
    ("rewards_all_zero", {"rewards": ALL_REWARDS_ZERO}, ("'rewards'", "every weight is 0", "at least one")),
    ("evacuation_all_zero", {"objective": "evacuate", "evacuation": ALL_EVACUATION_ZERO},
     ("'evacuation'", "every weight is 0", "at least one")),
    ("handicap_minus_1e300", {"robot_handicap": -1e300}, ("'robot_handicap'", "[-1000, 1000]")),
    ("vision_huge", {"vision": 1e9}, ("'vision'", "[0, 1000]")),
    ("collect_distance_huge", {"collect_distance": 1e9}, ("'collect_distance'", "1000")),
    ("handicap_nan", {"robot_handicap": float("nan")}, ("'robot_handicap'", "valid")),
    ("map_blank", {"map": "  "}, ("'map'", "built-in map name")),
    ("evacuate_nobody", {"objective": "evacuate", "n_humans": 0}, ("'n_humans'", "'evacuate'", "n_humans >= 1")),
]


@pytest.mark.parametrize(("values", "fragments"), [c[1:] for c in SCENARIO_CASES], ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_is_one_line_naming_key_and_range(values: dict, fragments: tuple[str, ...]) -> None:
    with pytest.raises(ConfigError) as info:
        ScenarioConfig.from_dict(values)
    message = str(info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_scenario_errors_are_input_errors() -> None:
    assert issubclass(ConfigError, InputError) and issubclass(InputError, ValueError)


def test_sensible_extremes_are_accepted() -> None:
    config = ScenarioConfig.from_dict({"physics": {"decision_dt_s": 10.0, "substep_dt_s": 0.01,
                                                   "human_radius_m": 0.25, "human_time_gap_s": 0.0},
                                       "rewards": {**ALL_REWARDS_ZERO, "goal": 0.5}, "robot_handicap": -5.0,
                                       "window": 63})
    assert config.physics.decision_dt_s == 10.0 and config.window == 63
    # the table of the objective not in use may be all 0
    assert ScenarioConfig.from_dict({"evacuation": ALL_EVACUATION_ZERO}).objective == "paper"


MAP_CASES = [
    ("robot_wider_than_door", {"physics": {"robot_radius_m": 0.6}},
     ("'physics.robot_radius_m'", "0.5 m cell", "cannot pass the door at row 0, column 1 (1 m wide)",
      "map 'baseline'", "<= 0.25")),
    ("human_wider_than_cell", {"physics": {"human_radius_m": 0.3}},
     ("'physics.human_radius_m'", "0.5 m cell", "map 'baseline'", "<= 0.25")),
    ("derived_decision_step_too_long", {"physics": {"human_speed_mps": 0.1, "substep_dt_s": 0.001}},
     ("'physics.decision_dt_s'", "one cell at free speed", "5000", "at most 1000 substeps")),
    ("generated_cells_too_small", {"map": "generated", "observation": "local", "generator": {"cell_size_m": 0.2}},
     ("'physics.robot_radius_m'", "0.2 m cell", "generated-0-", "<= 0.1")),
    ("no_decision_step_fits", {"max_cycles": 2}, ("'max_cycles'", "takes 3 turns", "max_cycles >= n_robots (3)")),
]


@pytest.mark.parametrize(("values", "fragments"), [c[1:] for c in MAP_CASES], ids=[c[0] for c in MAP_CASES])
def test_scenarios_the_physics_mode_cannot_play_fail_in_its_constructor(values: dict,
                                                                        fragments: tuple[str, ...]) -> None:
    from evac2d.envs.pettingzoo import make_env

    for kind in ("aec", "parallel"):
        with pytest.raises(ConfigError) as info:
            make_env(kind, mode="physics", **values)
        message = str(info.value)
        assert "\n" not in message
        for fragment in fragments:
            assert fragment in message, (fragment, message)
    make_env("parallel", mode="grid", **values).close()  # the grid mode has no bodies


def test_check_physics_fits_passes_the_defaults_on_every_builtin_map() -> None:
    from evac2d.maps import builtin_map_names

    for name in builtin_map_names():
        check_physics_fits(ScenarioConfig().physics, load_map(name))


# ------------------------------------------------------------------------------------------- Python API


def test_numpy_scalars_and_paths_are_taken_as_plain_values() -> None:
    config = ScenarioConfig(map=REPO / "maps" / "baseline.map", n_humans=np.int64(20), vision=np.float32(7.0),
                            n_robots=np.int32(2), map_seeds=np.array([3, 9]))
    assert config.map == str(REPO / "maps" / "baseline.map")
    assert (type(config.n_humans), type(config.vision), type(config.n_robots)) == (int, float, int)
    assert config.map_seeds == (3, 9) and all(type(v) is int for v in config.map_seeds)
    merged = ScenarioConfig.from_dict({"physics": {"human_radius_m": np.float64(0.2), "decision_dt_s": np.float32(0)},
                                       "rewards": {"goal": np.float32(0.5)}})
    assert type(merged.physics.decision_dt_s) is float and merged.rewards.goal == 0.5
    assert config == ScenarioConfig(map=str(REPO / "maps" / "baseline.map"), n_humans=20, vision=7.0, n_robots=2,
                                    map_seeds=(3, 9))
    from evac2d.envs.pettingzoo import make_env

    env = make_env("parallel", map=Path(REPO / "maps" / "two_exits.map"), n_humans=np.int64(4))
    env.reset(seed=np.int64(5))
    assert env.config.n_humans == 4


def test_numpy_bool_is_still_no_integer() -> None:
    with pytest.raises(ConfigError, match="'n_robots'"):
        ScenarioConfig(n_robots=np.bool_(True))


def test_make_with_the_other_mode_names_both_ids() -> None:
    import pettingzoo

    with pytest.raises(ConfigError) as info:
        pettingzoo.make("aec", "evac2d/Grid-v0", mode="physics")
    message = str(info.value)
    assert "mode='physics' does not fit evac2d/Grid-v0" in message and "use evac2d/Physics-v0" in message


@pytest.mark.parametrize("seed", [-1, -(2 ** 70)])
@pytest.mark.parametrize(("kind", "mode"), [("aec", "grid"), ("parallel", "grid"), ("aec", "physics"),
                                            ("parallel", "physics")])
def test_negative_seed_is_one_line_naming_seed(kind: str, mode: str, seed: int) -> None:
    from evac2d.envs.pettingzoo import make_env

    env = make_env(kind, mode=mode, n_humans=2)
    with pytest.raises(ValueError) as info:
        env.reset(seed=seed)
    assert str(info.value) == f"reset(seed={seed}): seed must be an integer >= 0 or None"
    with pytest.raises(TypeError, match=r"reset\(seed=1.5\): seed must be an integer >= 0 or None, not float"):
        env.reset(seed=1.5)
    with pytest.raises(TypeError, match="not bool"):
        env.reset(seed=True)
    env.reset(seed=np.uint8(3))


def test_load_policy_of_an_empty_spec_is_an_error() -> None:
    from evac2d.eval.policies import load_policy

    with pytest.raises(PolicyError, match="policy spec is empty"):
        load_policy("")


# ------------------------------------------------------------------------------------------- output paths


def test_atomic_output_names_the_given_path_and_leaves_nothing(tmp_path: Path) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    cases = [(blocker / "x.json", "is a file, not a folder"), (blocker / "deeper" / "x.json", "is a file"),
             (tmp_path, "it is a folder"), ("", "output path is empty")]
    for path, fragment in cases:
        with pytest.raises(OutputPathError, match=fragment):
            check_output_path(path)
        with pytest.raises(OutputPathError, match=fragment):
            with atomic_output(path):
                pass
    with pytest.raises(OutputPathError) as info:
        with atomic_output("/proc/x.mp4"):
            pass
    assert str(info.value).startswith("cannot write /proc/x.mp4: ") and "partial" not in str(info.value)
    with pytest.raises(RuntimeError):  # a failing writer: no partial file, no folder made for it
        with atomic_output(tmp_path / "new" / "deep" / "out.json") as tmp:
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    check_output_path(tmp_path / "more" / "out.json")
    assert files_under(tmp_path) == ["afile"]


def test_interrupt_while_probing_the_output_folder_leaves_nothing(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    class InterruptedOs:  # os as evac2d.atomic sees it: Ctrl-C lands between making the probe and removing it
        def __getattr__(self, name: str) -> object:
            return getattr(os, name)

        @staticmethod
        def close(fd: int) -> None:
            os.close(fd)
            raise KeyboardInterrupt

    monkeypatch.setattr("evac2d.atomic.os", InterruptedOs())
    with pytest.raises(KeyboardInterrupt):
        check_output_path(tmp_path / "new" / "out.mp4")
    assert files_under(tmp_path) == []


def test_replace_onto_a_folder_names_the_path(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    with pytest.raises(OutputPathError, match=f"cannot write {target}: it is a folder"):
        with atomic_output(target) as tmp:
            tmp.write_text("{}")
            target.mkdir()  # appears while writing
    assert files_under(tmp_path) == ["out.json"]


# ------------------------------------------------------------------------------------------- command line


@pytest.fixture(scope="module")
def policy_zips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Policy files that are not usable evac2d policies (and one that is, for the grid's paper observation)."""
    import gymnasium as gym
    from gymnasium import spaces
    from stable_baselines3 import DQN, PPO

    class Dummy(gym.Env):
        def __init__(self, action_space: spaces.Space) -> None:
            self.observation_space = spaces.Box(0, 4, (20, 20), np.uint8)
            self.action_space = action_space

    folder = tmp_path_factory.mktemp("policies")
    zips = {name: folder / f"{name}.zip" for name in ("good", "four_actions", "box_actions", "junk", "data_list",
                                                       "no_weights", "bad_weights", "not_a_zip", "bad_stats")}
    DQN("MlpPolicy", Dummy(spaces.Discrete(9)), buffer_size=10, device="cpu").save(zips["good"])
    DQN("MlpPolicy", Dummy(spaces.Discrete(4)), buffer_size=10, device="cpu").save(zips["four_actions"])
    PPO("MlpPolicy", Dummy(spaces.Box(-1, 1, (2,), np.float32)), n_steps=8, batch_size=8,
        device="cpu").save(zips["box_actions"])
    with zipfile.ZipFile(zips["junk"], "w") as archive:
        archive.writestr("hello.txt", "hi")
    with zipfile.ZipFile(zips["data_list"], "w") as archive:
        archive.writestr("data", "[1, 2]")
    with zipfile.ZipFile(zips["good"]) as good, zipfile.ZipFile(zips["no_weights"], "w") as partial, \
            zipfile.ZipFile(zips["bad_weights"], "w") as broken, zipfile.ZipFile(zips["bad_stats"], "w") as stats:
        partial.writestr("data", good.read("data"))
        for name in good.namelist():
            broken.writestr(name, b"garbage" if name.endswith(".pth") else good.read(name))
            stats.writestr(name, good.read(name))
    (folder / "bad_stats_vecnormalize.pkl").write_bytes(b"not a pickle")
    zips["not_a_zip"].write_text("hello")
    return zips


POLICY_CASES = [
    ("four_actions", ("four_actions.zip", "Discrete(4)", "Discrete(9)", "valid")),
    ("box_actions", ("box_actions.zip", "Box(", "Discrete(9)", "valid")),
    ("junk", ("junk.zip", "not a Stable-Baselines3 model file")),
    ("data_list", ("data_list.zip", "not a Stable-Baselines3 model file", "valid")),
    ("no_weights", ("no_weights.zip", "cannot load it as an SB3 DQN model", "valid")),
    ("bad_weights", ("bad_weights.zip", "cannot load it as an SB3 DQN model", "valid")),
    ("not_a_zip", ("not_a_zip.zip", "not a Stable-Baselines3 model file")),
    ("bad_stats", ("bad_stats_vecnormalize.pkl", "observation statistics", "valid")),
]


@pytest.mark.parametrize("command", ["evaluate", "render", "compare"])
@pytest.mark.parametrize(("name", "fragments"), POLICY_CASES, ids=[c[0] for c in POLICY_CASES])
def test_unusable_policy_is_refused_before_any_episode(command: str, name: str, fragments: tuple[str, ...],
                                                       policy_zips: dict[str, Path], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    def no_episode(*args: object, **kwargs: object) -> None:
        raise AssertionError("an episode ran")

    # recording first: importing it (``from evac2d.eval.evaluate import run_episode``) after evaluate's is patched
    # would bind the stand-in, and teardown would then "restore" recording to it for every later test
    monkeypatch.setattr("evac2d.viz.recording.run_episode", no_episode)
    monkeypatch.setattr("evac2d.eval.evaluate.run_episode", no_episode)
    monkeypatch.chdir(tmp_path)
    extra = {"evaluate": ["--episodes", "1", "--quiet"], "render": ["--out", "ep.gif"],
             "compare": ["--episodes", "1", "--quiet"]}[command]
    code, lines = run_main([command, "--policy", str(policy_zips[name]), *extra], capsys)
    assert_one_line_error(code, lines, command, fragments)
    assert files_under(tmp_path) == []


def test_policy_for_another_observation_is_refused_naming_the_mode(policy_zips: dict[str, Path], tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, lines = run_main(["render", "--policy", str(policy_zips["good"]), "--compare", "--out", "c.gif",
                            "--set", 'observation="local"'], capsys)
    assert_one_line_error(code, lines, "render", ("grid mode: policy good expects observations of shape (20, 20)",
                                                  "choose the observation kind"))
    assert files_under(tmp_path) == []


def cli_cases(blocker: str, folder: str, aggregate: str, log: str) -> list[tuple[str, list[str], tuple[str, ...]]]:
    """``(id, argv, fragments of the last stderr line)``; the placeholders are paths of the test's folder."""
    gen_args = ["--policy", "guide", "--episodes", "1", "--quiet"]
    return [
        ("save_under_a_file", ["evaluate", *gen_args, "--save", f"{blocker}/x.json"],
         (f"cannot write {blocker}/x.json", f"{blocker} is a file, not a folder", "valid")),
        ("out_under_a_file", ["render", "--policy", "guide", "--out", f"{blocker}/deep/x.mp4"],
         (f"cannot write {blocker}/deep/x.mp4", "is a file, not a folder")),
        ("plot_under_a_file", ["compare", *gen_args, "--plot", f"{blocker}/x.png"], ("is a file, not a folder",)),
        ("video_under_a_file", ["run", "--episodes", "1", "--video", f"{blocker}/x.mp4"], ("is a file, not a folder",)),
        ("out_in_proc", ["render", "--policy", "guide", "--out", "/proc/x.mp4"],
         ("cannot write /proc/x.mp4: folder /proc does not accept new files",)),
        ("save_onto_a_folder", ["evaluate", *gen_args, "--save", folder], (f"cannot write {folder}: it is a folder",)),
        ("out_suffix", ["render", "--out", "x.avi"], ("argument --out", ".mp4 or .gif", "'x.avi'")),
        ("out_empty", ["render", "--out", ""], ("argument --out", "is empty", "valid")),
        ("save_empty", ["evaluate", "--save", ""], ("argument --save", "is empty")),
        ("fps_inf", ["render", "--fps", "inf"], ("argument --fps", "[0.1, 120]", "'inf'")),
        ("fps_tiny", ["render", "--fps", "1e-9"], ("argument --fps", "[0.1, 120]", "'1e-9'")),
        ("fps_nan", ["render", "--fps", "nan"], ("argument --fps", "[0.1, 120]")),
        ("seed_negative_evaluate", ["evaluate", "--seed", "-1"], ("argument --seed", "integer >= 0", "'-1'")),
        ("seed_negative_render", ["render", "--seed", "-1"], ("argument --seed", "integer >= 0")),
        ("seed_negative_compare", ["compare", "--seed", "-3"], ("argument --seed", "integer >= 0")),
        ("seed_negative_run", ["run", "--seed", "-1"], ("argument --seed", "integer >= 0")),
        ("seed_not_integer", ["evaluate", "--seed", "1.5"], ("argument --seed", "integer >= 0", "'1.5'")),
        ("episodes_not_integer", ["evaluate", "--episodes", "1e3"], ("argument --episodes", "integer >= 1")),
        ("switch_after_negative", ["evaluate", "--switch-to", "guide", "--switch-after", "-2"],
         ("argument --switch-after", "integer >= 0")),
        ("trails_negative", ["render", "--trails", "-1"], ("argument --trails", "integer >= 0")),
        ("policy_empty", ["evaluate", "--policy", ""],
         ("argument --policy", "is empty", "'guide', 'shepherd' or the path")),
        ("switch_to_empty", ["evaluate", "--switch-to", "", "--switch-after", "2"], ("argument --switch-to", "empty")),
        ("map_empty", ["evaluate", "--map", ""], ("argument --map", "is empty", "built-in map name")),
        ("scenario_empty", ["render", "--scenario", ""], ("argument --scenario", "is empty")),
        ("switch_alone", ["evaluate", *gen_args, "--switch-after", "3"], ("--switch-to and --switch-after", "valid")),
        ("size_word", ["render", "--size", "big"], ("--size must look like 600x600",)),
        ("size_huge", ["render", "--size", "100000x10"], ("--size must be between 16 and 4096",)),
        ("physics_hang", ["evaluate", *gen_args, "--mode", "physics", "--set", "physics.decision_dt_s=1e6"],
         ("'physics.decision_dt_s'", "valid")),
        ("physics_body_wider_than_cell",
         ["render", "--policy", "guide", "--mode", "physics", "--set", "physics.human_radius_m=0.3"],
         ("'physics.human_radius_m'", "map 'baseline'", "valid")),
        ("physics_in_compare", ["compare", *gen_args, "--set", "physics.robot_radius_m=0.6"],
         ("'physics.robot_radius_m'", "door")),
        ("rewards_zero", ["evaluate", *gen_args, *[a for k in ALL_REWARDS_ZERO for a in ("--set", f"rewards.{k}=0")]],
         ("'rewards'", "every weight is 0")),
        ("handicap", ["evaluate", *gen_args, "--set", "robot_handicap=-1e300"], ("'robot_handicap'", "valid")),
        ("table_then_its_key", ["evaluate", *gen_args, "--set", "physics=3", "--set", "physics.vision=2"],
         ("--set physics.vision=2: --set physics=3 set it to 3 already", "valid")),
        ("key_then_its_table", ["evaluate", *gen_args, "--set", "physics.vision=2", "--set", "physics={x = 1}"],
         ("--set physics={x = 1}: --set physics.vision=2 set a key of it already", "valid")),
        ("evacuate_nobody", ["evaluate", *gen_args, "--set", "objective=evacuate", "--set", "n_humans=0"],
         ("'n_humans'", "n_humans >= 1")),
        ("physics_round_does_not_fit", ["evaluate", *gen_args, "--mode", "physics", "--max-cycles", "2"],
         ("'max_cycles'", "max_cycles >= n_robots (3)")),
        ("observation_for_other_mode", ["evaluate", *gen_args, "--set", 'observation="continuous"'],
         ("'observation'", "continuous needs the physics mode")),
        ("bars_not_an_aggregate", ["plot", "bars", log, "--out", "b.png"], ("not an aggregate",)),
        ("bars_missing_file", ["plot", "bars", "nowhere.json", "--out", "b.png"], ("nowhere.json: No such file",)),
        ("bars_unknown_metric", ["plot", "bars", aggregate, "--metrics", "speed", "--out", "b.png"],
         ("--metrics 'speed'", "valid", "steps")),
        ("curves_without_columns", ["plot", "curves", aggregate, "--out", "c.png"], ("no column",)),
        ("plot_out_suffix", ["plot", "bars", aggregate, "--out", "b.jpg"], ("argument --out", ".png")),
        ("bench_part", ["bench", "--only", "gpu"], ("--only: unknown part 'gpu'", "valid")),
        ("bench_no_part", ["bench", "--only", " , "], ("--only: no part in ' , '", "valid")),
    ]


CLI_IDS = [case[0] for case in cli_cases("B", "F", "A", "L")]


@pytest.mark.parametrize("case", CLI_IDS)
def test_bad_command_line_is_one_line_and_leaves_nothing(case: str, tmp_path: Path, capsys: pytest.CaptureFixture,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder").mkdir()
    (tmp_path / "agg.json").write_text(json.dumps({"policy": "guide", "mode": "grid", "map": "baseline", "metrics": {
        "steps": {"mean": 1.0, "std": 0.0, "ci95": 0.0, "n": 1}}}))
    (tmp_path / "log.csv").write_text("a,b\n1,2\n")
    before = files_under(tmp_path)
    cases = {c[0]: c[1:] for c in cli_cases(str(tmp_path / "afile"), str(tmp_path / "folder"),
                                            str(tmp_path / "agg.json"), str(tmp_path / "log.csv"))}
    argv, fragments = cases[case]
    code, lines = run_main(argv, capsys)
    assert_one_line_error(code, lines, argv[0], fragments)
    assert files_under(tmp_path) == before


def test_proc_output_leaves_no_partial_file_there(capsys: pytest.CaptureFixture) -> None:
    code, lines = run_main(["render", "--policy", "guide", "--out", "/proc/x.mp4"], capsys)
    assert code == 2 and ".partial" not in lines[-1]
    assert not [name for name in os.listdir("/proc") if name.startswith(".x.")]


# ------------------------------------------------------------------------------------------- catch-all


@pytest.mark.parametrize("error", [ValueError("a bug"), KeyError("a bug"), TypeError("a bug")])
def test_a_bug_in_a_handler_keeps_its_traceback(error: Exception, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture) -> None:
    def broken(args: object) -> int:
        raise error

    monkeypatch.setitem(cli.COMMANDS, "evaluate", broken)
    with pytest.raises(type(error), match="a bug"):
        main(["evaluate"])
    assert "error:" not in capsys.readouterr().err


def test_a_value_error_below_a_handler_keeps_its_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise ValueError("operands could not be broadcast together")

    monkeypatch.setattr("evac2d.eval.evaluate.evaluate", broken)
    with pytest.raises(ValueError, match="broadcast"):
        main(["evaluate", "--policy", "guide", "--episodes", "1", "--quiet"])
    monkeypatch.setattr("evac2d.maps.load_map", broken)  # the maps handler's own checks stay one line; this not
    with pytest.raises(ValueError, match="broadcast"):
        main(["maps", "show", "baseline"])


def test_a_bug_shows_its_traceback_on_the_real_command_line(tmp_path: Path) -> None:
    script = ("import sys\nfrom evac2d import cli\n"
              "def broken(args):\n    raise ValueError('a bug in a handler')\n"
              "cli.COMMANDS['render'] = broken\nsys.exit(cli.main(['render']))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                            cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert result.returncode == 1
    assert "Traceback" in result.stderr and "ValueError: a bug in a handler" in result.stderr


def test_interrupt_caught_after_an_exec_still_exits_130_under_python_m(tmp_path: Path) -> None:
    # CPython marks a KeyboardInterrupt that left an exec of a string (a dataclass being made while a module
    # is imported, say) as unhandled; a ``-m`` run then dies by SIGINT (-2) instead of returning main's 130
    (tmp_path / "interrupt_in_exec.py").write_text(
        "import sys\n"
        "from evac2d import cli\n"
        "cli.COMMANDS['run'] = lambda args: exec('raise KeyboardInterrupt')\n"
        "sys.exit(cli.main(['run']))\n")
    result = subprocess.run([sys.executable, "-m", "interrupt_in_exec"], capture_output=True, text=True,
                            cwd=tmp_path, env={**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{tmp_path}"})
    assert result.returncode == 130, result.stderr
    assert result.stderr.strip().splitlines() == ["evac2d: interrupted"]


def test_user_error_message_sorts_errors() -> None:
    assert user_error_message(FileNotFoundError(2, "No such file or directory", "x.json")) == \
        "x.json: No such file or directory"
    assert user_error_message(FileNotFoundError("policy file not found: p.zip")) == "policy file not found: p.zip"
    assert user_error_message(OSError(28, "No space left on device")) is None  # no path: not one line
    message = "invalid value for 'x': 1; valid: 2"
    assert user_error_message(ConfigError(message)) == message
    assert user_error_message(ConfigError("two\nlines")) == "two; lines"
    assert user_error_message(ValueError("a bug")) is None
    assert user_error_message(KeyError("a bug")) is None


# ------------------------------------------------------------------------------------------- signals


@pytest.mark.parametrize(("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"),
                                                      (signal.SIGINT, 130, "interrupted")])
def test_signal_during_render_leaves_no_file_and_no_partial(signum: int, code: int, word: str,
                                                             tmp_path: Path) -> None:
    out = tmp_path / "videos" / "episode.gif"
    # humans who see no exit wander until max_cycles: thousands of frames, a write of many seconds on any machine
    argv = [sys.executable, "-m", "evac2d.cli", "render", "--policy", "guide", "--out", str(out), "--size", "500x500",
            "--set", 'objective="evacuate"', "--set", "vision=0", "--set", "n_humans=30", "--set", "max_cycles=9000"]
    # a shell's background jobs inherit an ignored SIGINT, which Python then keeps: give the child the default
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                               env={**os.environ, "PYTHONPATH": str(REPO)},
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 240
        def partial_written() -> bool:  # the video's partial file, not the folder check's probe (``.episode.*.probe``)
            try:
                return any(p.name.endswith(".partial.gif") for p in out.parent.iterdir())
            except FileNotFoundError:  # not made yet, or removed with the probe
                return False

        while not partial_written():
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the partial file never appeared"
            time.sleep(0.02)
        process.send_signal(signum)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == code, err
    assert "Traceback" not in err and word in err.strip().splitlines()[-1], err
    assert files_under(tmp_path) == []  # no video, no hidden partial, not even the folder made for it
