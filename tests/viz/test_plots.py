"""Result plots (evac2d.viz.plots)."""

from __future__ import annotations

import numpy as np
import pytest

from evac2d.viz.plots import load_progress_csv, plot_cloning_curves, plot_learning_curves, plot_metric_bars

PROGRESS_CSV = (
    "time/fps,rollout/ep_rew_mean,time/total_timesteps,train/loss\n"
    "100,,2048,\n"
    "110,-3.5,4096,0.5\n"
    "120,nan,6144,0.4\n"
    "121,-1.25,8192,0.3\n"
)


def png_size(path) -> tuple[int, int]:
    from PIL import Image

    with Image.open(path) as image:
        assert image.format == "PNG"
        return image.size


def test_load_progress_csv_skips_rows_without_reward(tmp_path):
    path = tmp_path / "progress.csv"
    path.write_text(PROGRESS_CSV)
    steps, rewards = load_progress_csv(path)
    np.testing.assert_array_equal(steps, [4096, 8192])
    np.testing.assert_array_equal(rewards, [-3.5, -1.25])


def test_load_progress_csv_names_missing_column(tmp_path):
    path = tmp_path / "progress.csv"
    path.write_text("time/fps,time/total_timesteps\n1,2\n")
    with pytest.raises(ValueError, match=r"rollout/ep_rew_mean.*time/fps"):
        load_progress_csv(path)
    with pytest.raises(FileNotFoundError):
        load_progress_csv(tmp_path / "missing.csv")


def test_learning_curves_from_arrays_and_csv(tmp_path):
    steps = np.arange(0, 10_000, 500)
    runs = {"ppo": (steps, np.tanh(steps / 5000)), "random": (steps, np.zeros(len(steps)))}
    out = plot_learning_curves(runs, tmp_path / "curves.png", title="baseline", smooth=3,
                               width_px=640, height_px=400)
    assert out.stat().st_size > 0 and png_size(out) == (640, 400)

    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "progress.csv").write_text(PROGRESS_CSV)
    out = plot_learning_curves([tmp_path / "a" / "progress.csv", tmp_path / "b" / "progress.csv"],
                               tmp_path / "plots" / "from_csv.png")
    assert png_size(out) == (800, 500)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["from_csv.png"]


def test_learning_curves_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="runs"):
        plot_learning_curves({}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="runs\\['bad'\\]"):
        plot_learning_curves({"bad": ([1, 2, 3], [1, 2])}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="png"):
        plot_learning_curves({"ok": ([1, 2], [1, 2])}, tmp_path / "x.jpg")


CLONING_ROUNDS = [
    {"round": 0, "samples": 1000, "accuracy": 0.45, "val_accuracy": 0.37, "evacuated_pct": 92.8},
    {"round": 1, "beta": 0.5, "samples": 1500, "accuracy": 0.54, "val_accuracy": 0.38, "evacuated_pct": 91.6},
]


def test_cloning_curves(tmp_path):
    out = plot_cloning_curves({"physics": CLONING_ROUNDS, "grid": CLONING_ROUNDS[:1]}, tmp_path / "cloning.png",
                              width_px=900, height_px=400)
    assert png_size(out) == (900, 400)


def test_cloning_curves_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="runs"):
        plot_cloning_curves({}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="runs\\['empty'\\] has no round"):
        plot_cloning_curves({"empty": []}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="'val_accuracy'"):
        plot_cloning_curves({"bad": [{"samples": 1, "accuracy": 0.5, "evacuated_pct": 90.0}]}, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_metric_bars(tmp_path):
    def agg(mean: float) -> dict:
        return {"mean": mean, "std": 0.1 * mean, "ci95": 0.05 * mean, "n": 20}

    tables = {
        "ppo": {"evacuation_rate": agg(0.9), "mean_exit_round": agg(120.0)},
        "scripted": {"evacuation_rate": agg(0.7), "mean_exit_round": agg(160.0)},
        "none": {"evacuation_rate": agg(0.2)},
    }
    out = plot_metric_bars(tables, ["evacuation_rate", "mean_exit_round"], tmp_path / "bars.png",
                           title="baseline", height_px=300)
    assert out.stat().st_size > 0 and png_size(out) == (640, 300)
    with pytest.raises(ValueError, match="'nope'"):
        plot_metric_bars(tables, ["nope"], tmp_path / "bad.png")
    with pytest.raises(ValueError, match="metrics"):
        plot_metric_bars(tables, [], tmp_path / "bad.png")
