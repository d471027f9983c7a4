"""Result plots as PNG files (matplotlib Agg, no pyplot): learning curves and metric bars.

* :func:`plot_learning_curves`: mean episodic reward against training steps,
  several runs on one chart (the paper's Fig. 4 / 5). Runs come as arrays or as
  Stable-Baselines3 ``progress.csv`` files (:func:`load_progress_csv`).
* :func:`plot_cloning_curves`: the behaviour-cloning rounds of a run
  (``NAME.run/pretrain.json``): training and held-out accuracy, and the share
  evacuated in each round's episodes, against the demonstration pairs so far.
* :func:`plot_metric_bars`: one bar chart per metric, one bar per policy or
  condition, with 95 % confidence intervals, from aggregate metric tables of the
  form ``{metric: {"mean": float, "std": float, "ci95": float, "n": int}}``.

PNGs are written to a temporary file and renamed onto the final name, so a
failed plot never leaves a truncated image.
"""

from __future__ import annotations

import csv
import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from evac2d.atomic import atomic_output

STEPS_COLUMN = "time/total_timesteps"
REWARD_COLUMN = "rollout/ep_rew_mean"

RunSeries = tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]
"""``(steps, mean episodic reward)`` of one run."""


def load_progress_csv(path: str | Path, steps_column: str = STEPS_COLUMN,
                      reward_column: str = REWARD_COLUMN) -> tuple[np.ndarray, np.ndarray]:
    """Read steps and mean episodic reward from an SB3 CSV log (``progress.csv``).

    Rows whose reward (or step) cell is empty or not a finite number are
    skipped (SB3 writes rows before the first episode ends without a reward).

    Args:
        path: The CSV file.
        steps_column: Column of the step counts.
        reward_column: Column of the mean episodic reward.

    Returns:
        ``(steps, rewards)`` as float arrays of equal length, in file order.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: A column is missing (the message lists the file's columns).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"progress CSV not found: {path}")
    steps: list[float] = []
    rewards: list[float] = []
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        columns = reader.fieldnames or []
        for column in (steps_column, reward_column):
            if column not in columns:
                raise ValueError(f"{path}: no column {column!r}; columns: {', '.join(columns) or '(none)'}")
        for row in reader:
            step, reward = _to_float(row.get(steps_column)), _to_float(row.get(reward_column))
            if step is not None and reward is not None:
                steps.append(step)
                rewards.append(reward)
    return np.asarray(steps, dtype=float), np.asarray(rewards, dtype=float)


def plot_learning_curves(runs: Mapping[str, RunSeries] | Sequence[str | Path], path: str | Path, *,
                         title: str | None = None, xlabel: str = "steps",
                         ylabel: str = "mean episodic reward", smooth: int = 1,
                         width_px: int = 800, height_px: int = 500, dpi: int = 100) -> Path:
    """Plot mean episodic reward against steps, several runs on one chart.

    Args:
        runs: ``{label: (steps, rewards)}``, or paths of SB3 ``progress.csv``
            files (each labelled by its folder name, else its file stem).
        path: Destination ``.png``.
        title: Chart title.
        xlabel: X-axis label.
        ylabel: Y-axis label.
        smooth: Width of a trailing moving average (1: raw values).
        width_px: Image width in pixels.
        height_px: Image height in pixels.
        dpi: Image resolution.

    Returns:
        The written path.

    Raises:
        ValueError: ``runs`` is empty, a run's arrays differ in length, or an
            argument is out of range.
    """
    series = _as_series(runs)
    if not series:
        raise ValueError("runs must hold at least one run")
    if not isinstance(smooth, int) or smooth < 1:
        raise ValueError(f"smooth must be an integer >= 1, not {smooth!r}")
    figure = _figure(width_px, height_px, dpi)
    ax = figure.add_subplot(1, 1, 1)
    for label, (steps, rewards) in series.items():
        steps_arr, rewards_arr = np.asarray(steps, dtype=float), np.asarray(rewards, dtype=float)
        if steps_arr.shape != rewards_arr.shape or steps_arr.ndim != 1:
            raise ValueError(f"runs[{label!r}]: steps and rewards must be 1-D of one length, "
                             f"not {steps_arr.shape} and {rewards_arr.shape}")
        ax.plot(steps_arr, _moving_average(rewards_arr, smooth), label=label, linewidth=1.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    figure.tight_layout()
    return _save_png(figure, path)


def plot_cloning_curves(runs: Mapping[str, Sequence[Mapping[str, float]]], path: str | Path, *,
                        width_px: int = 1000, height_px: int = 420, dpi: int = 100) -> Path:
    """Plot behaviour cloning and DAgger rounds, several runs on one chart.

    Args:
        runs: ``{label: rounds}``, each round a record of ``pretrain.json``
            (``samples``, ``accuracy``, ``val_accuracy``, ``evacuated_pct``).
        path: Destination ``.png``.
        width_px: Image width in pixels.
        height_px: Image height in pixels.
        dpi: Image resolution.

    Returns:
        The written path.

    Raises:
        ValueError: ``runs`` is empty, a run has no round, or a round lacks a field.
    """
    if not runs:
        raise ValueError("runs must hold at least one run")
    figure = _figure(width_px, height_px, dpi)
    accuracy_ax, evacuated_ax = figure.add_subplot(1, 2, 1), figure.add_subplot(1, 2, 2)
    for index, (label, rounds) in enumerate(runs.items()):
        if not rounds:
            raise ValueError(f"runs[{label!r}] has no round")
        try:
            samples = [float(r["samples"]) for r in rounds]
            columns = {key: [float(r[key]) for r in rounds] for key in ("accuracy", "val_accuracy", "evacuated_pct")}
        except KeyError as missing:
            raise ValueError(f"runs[{label!r}]: a round has no {missing}") from None
        color = f"C{index % 10}"
        accuracy_ax.plot(samples, columns["accuracy"], "o--", color=color, label=f"{label}: training")
        accuracy_ax.plot(samples, columns["val_accuracy"], "o-", color=color, label=f"{label}: held out")
        evacuated_ax.plot(samples, columns["evacuated_pct"], "o-", color=color, label=label)
    accuracy_ax.set_ylabel("accuracy (the demonstrator's action)")
    evacuated_ax.set_ylabel("evacuated % in the round's episodes")
    for ax in (accuracy_ax, evacuated_ax):
        ax.set_xlabel("demonstration pairs (round 0: cloning, then DAgger)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    figure.tight_layout()
    return _save_png(figure, path)


def plot_metric_bars(tables: Mapping[str, Mapping[str, Mapping[str, float]]], metrics: Sequence[str],
                     path: str | Path, *, title: str | None = None, columns: int | None = None,
                     width_px: int | None = None, height_px: int = 400, dpi: int = 100) -> Path:
    """Bar charts with 95 % confidence intervals, one panel per metric.

    Args:
        tables: ``{policy_or_condition: {metric: {"mean", "std", "ci95", "n"}}}``.
            A condition lacking a metric gets no bar in that panel.
        metrics: Metrics to plot, one panel each, in this order.
        path: Destination ``.png``.
        title: Figure title.
        columns: Panels per row (default: all in one row, at most 4).
        width_px: Image width (default: 320 px per panel column).
        height_px: Height of one row of panels in pixels.
        dpi: Image resolution.

    Returns:
        The written path.

    Raises:
        ValueError: ``tables`` or ``metrics`` is empty, a metric is in no
            table, or an entry lacks ``"mean"``.
    """
    if not tables:
        raise ValueError("tables must hold at least one policy or condition")
    if not metrics:
        raise ValueError("metrics must name at least one metric")
    for metric in metrics:
        if not any(metric in table for table in tables.values()):
            known = sorted({m for table in tables.values() for m in table})
            raise ValueError(f"metrics: {metric!r} is in no table; known metrics: {', '.join(known)}")
    columns = columns or min(len(metrics), 4)
    if columns < 1:
        raise ValueError(f"columns must be >= 1, not {columns}")
    rows = math.ceil(len(metrics) / columns)
    width_px = width_px or 320 * columns
    figure = _figure(width_px, height_px * rows, dpi)
    names = list(tables)
    colors = [f"C{i % 10}" for i in range(len(names))]
    for index, metric in enumerate(metrics):
        ax = figure.add_subplot(rows, columns, index + 1)
        means, errors = [], []
        for name in names:
            entry = tables[name].get(metric)
            if entry is None:
                means.append(np.nan)
                errors.append(0.0)
                continue
            if "mean" not in entry:
                raise ValueError(f"tables[{name!r}][{metric!r}] has no 'mean'; keys: {', '.join(entry)}")
            means.append(float(entry["mean"]))
            ci = entry.get("ci95", 0.0)
            errors.append(float(ci) if ci is not None and math.isfinite(float(ci)) else 0.0)
        positions = np.arange(len(names))
        ax.bar(positions, np.nan_to_num(means), yerr=errors, color=colors, capsize=4,
               edgecolor="black", linewidth=0.5)
        for pos, mean in zip(positions, means):
            if math.isnan(mean):
                ax.text(pos, 0.0, "n/a", ha="center", va="bottom", fontsize="small")
        labels = [textwrap.fill(name, 14) for name in names]
        ax.set_xticks(positions, labels, rotation=30 if len(names) > 3 else 0,
                      ha="right" if len(names) > 3 else "center", fontsize="small")
        ax.set_title(metric, fontsize="medium")
        ax.grid(True, axis="y", alpha=0.3)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return _save_png(figure, path)


def _as_series(runs: Mapping[str, RunSeries] | Sequence[str | Path]) -> dict[str, RunSeries]:
    if isinstance(runs, Mapping):
        return dict(runs)
    if isinstance(runs, (str, Path)):
        runs = [runs]
    series: dict[str, RunSeries] = {}
    for csv_path in runs:
        csv_path = Path(csv_path)
        label = csv_path.parent.name if csv_path.stem == "progress" and csv_path.parent.name else csv_path.stem
        base, k = label, 2
        while label in series:
            label, k = f"{base} ({k})", k + 1
        series[label] = load_progress_csv(csv_path)
    return series


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(values) == 0:
        return values
    cumulative = np.cumsum(np.insert(values, 0, 0.0))
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    starts = np.arange(1, len(values) + 1) - counts
    return (cumulative[1:] - cumulative[starts]) / counts


def _to_float(cell: str | None) -> float | None:
    if cell is None or not cell.strip():
        return None
    try:
        value = float(cell)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _figure(width_px: int, height_px: int, dpi: int) -> Figure:
    for name, value in (("width_px", width_px), ("height_px", height_px), ("dpi", dpi)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, not {value!r}")
    figure = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def _save_png(figure: Figure, path: str | Path) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"path {str(path)!r} must end in .png")
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format="png", dpi=figure.dpi)
    return path


def fundamental_diagram_plot(points: Sequence[tuple[float, ...]], path: str | Path) -> Path:
    """Write speed-density points against Weidmann's curve and its +-15 % band to a PNG.

    Args:
        points: ``(density /m2, speed m/s, ...)`` measured (RiMEA 4 of :mod:`evac2d.validation`).
        path: The PNG to write (atomically).
    """
    from evac2d.validation import JAM_SPEED_MPS, WEIDMANN_JAM, weidmann_speed  # here: plots import no engine

    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"path {str(path)!r} must end in .png")
    figure = Figure(figsize=(6.4, 4.4), dpi=100)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(1, 1, 1)
    rho = np.linspace(0.3, WEIDMANN_JAM, 200)
    v = weidmann_speed(rho)
    ax.plot(rho, v, color="black", label="Weidmann (1993)")
    ax.fill_between(rho, 0.85 * v, 1.15 * v, color="0.85", label="+-15 %")
    if len(points):
        data = np.array([p[:2] for p in points], dtype=float)
        ax.plot(data[:, 0], data[:, 1], "o", color="tab:red", label="evac2d physics (RiMEA 4)")
    ax.axhline(JAM_SPEED_MPS, color="tab:blue", linestyle=":", linewidth=1, label=f"{JAM_SPEED_MPS:g} m/s")
    ax.set_xlabel("density (persons/m$^2$)")
    ax.set_ylabel("speed (m/s)")
    ax.set_xlim(0, 5.6)
    ax.set_ylim(-0.05, 1.65)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    ax.set_title("Speed against density in a corridor")
    figure.tight_layout()
    return _save_png(figure, path)
