"""Smoke tests of the ``evac2d`` command: help, each subcommand, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from evac2d.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "evac2d.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("command", ["run", "evaluate", "compare", "maps", "render", "plot", "train", "bench"])
def test_help_of_every_subcommand(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    assert f"usage: evac2d {command}" in capsys.readouterr().out


def test_evaluate_json_has_every_metric(capsys):
    assert main(["evaluate", "--policy", "guide", "--episodes", "3", "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for name in ("steps", "rounds", "exited_pct", "exited_paper_pct", "exit_round_mean", "exit_round_max",
                 "robots_inside", "truncated"):
        assert set(summary[name]) == {"mean", "std", "ci95", "n"}
    assert summary["steps"]["n"] == 3


def test_evaluate_csv_and_table(capsys):
    assert main(["evaluate", "--policy", "guide", "--map", "two_exits", "--episodes", "2", "--csv", "--quiet",
                 "--set", "n_humans=4"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("episode,seed,steps") and len(lines) == 3


def test_maps_list_and_show(capsys):
    assert main(["maps", "list"]) == 0
    assert "layout_3" in capsys.readouterr().out
    assert main(["maps", "show", "baseline"]) == 0
    assert "#EE#################" in capsys.readouterr().out


def test_wrong_arguments_give_one_line_errors(tmp_path):
    broken = tmp_path / "broken.map"
    broken.write_text("name: b\n\n#EE##\n#.?.#\n#####\n")
    cases = [
        (["evaluate", "--map", str(broken), "--episodes", "1"], f"{broken}:4:3: unknown cell character"),
        (["evaluate", "--set", "n_humanz=3", "--episodes", "1"], "unknown scenario key 'n_humanz'"),
        (["evaluate", "--policy", "nowhere.zip", "--episodes", "1"], "policy file not found"),
        (["evaluate", "--scenario", "no_such_preset", "--episodes", "1"], "unknown preset"),
        (["render", "--size", "big"], "--size must look like 600x600"),
    ]
    for args, fragment in cases:
        result = run_cli(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert "Traceback" not in result.stderr
        last = result.stderr.strip().splitlines()[-1]
        assert fragment in last, (args, result.stderr)
    result = run_cli("evaluate", "--episodes", "0")
    assert result.returncode == 2 and "must be >= 1" in result.stderr and "Traceback" not in result.stderr


def test_compare_prints_both_modes(capsys):
    assert main(["compare", "--policy", "guide", "--episodes", "2", "--json", "--quiet"]) == 0
    tables = json.loads(capsys.readouterr().out)
    assert set(tables) == {"grid", "physics"} and tables["physics"]["steps"]["n"] == 2


def test_render_compare_gif_and_plots(tmp_path, capsys):
    import imageio.v2 as imageio

    gif = tmp_path / "side.gif"
    assert main(["render", "--policy", "guide", "--compare", "--out", str(gif), "--size", "120x100"]) == 0
    frames = imageio.mimread(gif)
    assert frames[0].shape[:2] == (100, 2 * 120 + 4)
    saved = tmp_path / "guide.json"
    assert main(["evaluate", "--policy", "guide", "--episodes", "2", "--quiet", "--save", str(saved)]) == 0
    bars = tmp_path / "bars.png"
    assert main(["plot", "bars", str(saved), "--out", str(bars)]) == 0
    log = tmp_path / "progress.csv"
    log.write_text("time/total_timesteps,rollout/ep_rew_mean\n100,-3.0\n200,-1.0\n300,0.5\n")
    curves = tmp_path / "curves.png"
    assert main(["plot", "curves", str(log), "--out", str(curves)]) == 0
    assert bars.stat().st_size > 1000 and curves.stat().st_size > 1000


def test_plot_curves_of_a_run_that_trained_by_cloning_alone(tmp_path, capsys):
    run = tmp_path / "clone.run"
    run.mkdir()
    (run / "progress.csv").write_text("")  # no RL: SB3's logger wrote no row
    rounds = [{"round": 0, "samples": 100, "accuracy": 0.5, "val_accuracy": 0.4, "evacuated_pct": 95.0},
              {"round": 1, "samples": 150, "accuracy": 0.6, "val_accuracy": 0.42, "evacuated_pct": 93.0}]
    (run / "pretrain.json").write_text(json.dumps({"rounds": rounds}))
    curves = tmp_path / "cloning.png"
    assert main(["plot", "curves", str(run), "--out", str(curves)]) == 0
    assert curves.stat().st_size > 1000
    log = tmp_path / "progress.csv"
    log.write_text("time/total_timesteps,rollout/ep_rew_mean\n100,-3.0\n")
    assert main(["plot", "curves", str(run), str(log), "--out", str(tmp_path / "mixed.png")]) == 2
    assert "cloning-only runs (clone.run) or RL logs, not both" in capsys.readouterr().err
    (run / "pretrain.json").write_text("{}")
    assert main(["plot", "curves", str(run), "--out", str(tmp_path / "bad.png")]) == 2
    assert "pretrain.json: not a pretraining record" in capsys.readouterr().err


def test_the_demo_puts_the_paper_dqn_beside_the_evacuation_guides(capsys, tmp_path):
    video = tmp_path / "demo.gif"
    assert main(["run", "--episodes", "2", "--video", str(video)]) == 0
    out = capsys.readouterr().out
    assert "paper DQN, paper objective" in out and "shepherd, evacuate" in out
    row = next(line for line in out.splitlines() if line.startswith("evacuated_pct"))
    assert row.split()[-2] == "100.00"  # the shepherd gets everybody out of the baseline room in both episodes
    assert video.is_file() and " in grid beside " in out and " in physics (" in out
    if "trained guide, evacuate" in out:  # the shipped evacuation guides are the ones filmed, each in its mode
        assert "evacuate_grid_tuned in grid beside evacuate_physics in physics" in out
