"""Recording episodes as videos: snapshots during play, frames after.

The episode is played first while the snapshot of every round is kept (they
are small); frames are drawn from the snapshots afterwards, so rendering never
runs inside an env's ``step`` and the video is streamed to disk frame by frame.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from evac2d.config import ScenarioConfig
from evac2d.engines.base import Snapshot
from evac2d.eval.evaluate import make_eval_env, run_episode
from evac2d.eval.metrics import EpisodeMetrics
from evac2d.eval.policies import Policy, load_policy


def record_snapshots(config: ScenarioConfig, mode: str, policy: Policy | str | Path,
                     seed: int) -> tuple[list[Snapshot], EpisodeMetrics]:
    """Play one episode and keep the snapshot after reset and after every round."""
    env = make_eval_env(config, mode)
    if not hasattr(policy, "act"):
        policy = load_policy(policy)
    snapshots: list[Snapshot] = []
    metrics = run_episode(env, policy, seed, on_step=lambda e: snapshots.append(e.snapshot()))
    return snapshots, metrics


def frames_from_snapshots(snapshots: list[Snapshot], width_px: int, height_px: int,
                          **overlays: Any) -> Iterator[np.ndarray]:
    """Frames of an episode, drawn with one renderer (one figure per episode)."""
    from evac2d.viz.render import FrameRenderer

    renderer = FrameRenderer(snapshots[0], width_px=width_px, height_px=height_px, **overlays)
    for snapshot in snapshots:
        yield renderer.render(snapshot)


def side_by_side_frames(episodes: list[list[Snapshot]], width_px: int, height_px: int,
                        **overlays: Any) -> Iterator[np.ndarray]:
    """Frames of several episodes next to each other; shorter ones hold their last frame."""
    from evac2d.viz.render import compose_side_by_side

    streams = [frames_from_snapshots(s, width_px, height_px, **overlays) for s in episodes]
    length = max(len(s) for s in episodes)
    last: list[np.ndarray | None] = [None] * len(streams)
    for _ in range(length):
        for k, stream in enumerate(streams):
            last[k] = next(stream, last[k])
        yield compose_side_by_side([f for f in last if f is not None])


def render_episode_video(config: ScenarioConfig, path: str | Path, policy: Policy | str | Path = "guide",
                         mode: str = "grid", seed: int = 0, fps: float = 10, width_px: int = 600,
                         height_px: int = 600, compare: bool = False,
                         **overlays: Any) -> tuple[Path, dict[str, EpisodeMetrics], int]:
    """Play an episode and write it as ``.mp4`` or ``.gif``.

    Args:
        config: The scenario.
        path: Output file; the suffix chooses the format.
        policy: Policy, ``"guide"`` or a saved model's path.
        mode: ``"grid"`` or ``"physics"`` (ignored with ``compare``).
        seed: Seed of the episode.
        fps: Frames per second of the video.
        width_px: Width of one episode's frame.
        height_px: Height of one episode's frame.
        compare: Grid and physics side by side, same map, policy and seed.
        **overlays: Renderer options (``show_vision``, ``show_targets``, ``trail_length``).

    Returns:
        The written path, the metrics per mode, and the number of frames.
    """
    modes = ["grid", "physics"] if compare else [mode]
    return render_mode_videos({m: (config, policy) for m in modes}, path, seed, fps, width_px, height_px,
                              **overlays)


def render_mode_videos(runs: dict[str, tuple[ScenarioConfig, Policy | str | Path]], path: str | Path,
                       seed: int = 0, fps: float = 10, width_px: int = 600, height_px: int = 600,
                       **overlays: Any) -> tuple[Path, dict[str, EpisodeMetrics], int]:
    """Play one episode per mode, each with its own scenario and policy, and write them side by side.

    Args:
        runs: Mode (``"grid"``, ``"physics"``) -> ``(scenario, policy)``, in the order of the panels; one
            entry gives a plain video.
        path: Output file; the suffix chooses the format.
        seed: Seed of every episode.
        fps, width_px, height_px, overlays: As :func:`render_episode_video`.

    Returns:
        The written path, the metrics per mode, and the number of frames.
    """
    from evac2d.viz.video import write_video

    episodes: list[list[Snapshot]] = []
    metrics: dict[str, EpisodeMetrics] = {}
    for m, (config, policy) in runs.items():
        snapshots, metrics[m] = record_snapshots(config, m, policy, seed)
        episodes.append(snapshots)
    if len(episodes) > 1:
        frames = side_by_side_frames(episodes, width_px, height_px, **overlays)
    else:
        frames = frames_from_snapshots(episodes[0], width_px, height_px, **overlays)
    written = write_video(frames, path, fps=fps)
    return written, metrics, max(len(e) for e in episodes)
