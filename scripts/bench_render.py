"""Benchmark frame rendering and video writing; prints figures.

Usage::

    python scripts/bench_render.py [--frames 334] [--size 600] [--out DIR]

Figures: frames per second of :meth:`evac2d.render.FrameRenderer.render`
alone at the given size for grid and physics snapshots, and the wall time of
a whole episode video (engine steps + rendering + H.264 encoding) of
``--frames`` frames: 334 rounds of the baseline scenario are its 1,000 robot
turns with 3 robots. Grid snapshots come from the grid engine with random
actions when it is available, otherwise (and always for physics) from
:func:`evac2d.render.demo_snapshots`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from evac2d.engines.base import N_ACTIONS, Snapshot  # noqa: E402
from evac2d.maps import load_map  # noqa: E402
from evac2d.render import FrameRenderer, demo_snapshots  # noqa: E402
from evac2d.video import write_video  # noqa: E402


def grid_episode(n_frames: int, seed: int = 0) -> tuple[Iterator[Snapshot], str]:
    """Snapshots of random-action rounds of the baseline grid scenario, and their source."""
    try:
        from evac2d.config import preset
        from evac2d.engines.grid import GridEngine
    except ImportError:
        grid_map = load_map("baseline")
        return iter(demo_snapshots(grid_map, n_frames, "grid", rng=np.random.default_rng(seed))), "synthetic"

    def generate() -> Iterator[Snapshot]:
        config = preset("baseline")
        engine = GridEngine(config)
        rng = np.random.default_rng(seed)
        engine.reset(rng)
        yield engine.snapshot()
        for _ in range(n_frames - 1):
            if engine.episode_over:
                engine.reset(rng)
            engine.step_round(rng.integers(N_ACTIONS, size=config.n_robots).tolist())
            yield engine.snapshot()

    return generate(), "GridEngine"


def render_fps(snapshots: list[Snapshot], width_px: int, height_px: int) -> float:
    """Frames per second of rendering ``snapshots`` with one renderer (after one warm-up frame)."""
    renderer = FrameRenderer(snapshots[0], width_px, height_px)
    renderer.render(snapshots[0])
    start = time.perf_counter()
    for snapshot in snapshots:
        renderer.render(snapshot)
    return len(snapshots) / (time.perf_counter() - start)


def bench_render(n_frames: int = 334, width_px: int = 600, height_px: int = 600,
                 out_dir: str | Path | None = None) -> dict[str, float]:
    """Measure rendering and video writing; print and return the figures.

    Args:
        n_frames: Frames per measurement (334 rounds = 1,000 turns of 3 robots).
        width_px: Frame width.
        height_px: Frame height.
        out_dir: Where to write the benchmark video (default: a temporary folder).

    Returns:
        ``grid_render_fps``, ``physics_render_fps``, ``video_seconds`` (engine +
        render + encode of one ``n_frames`` mp4), ``video_fps`` and ``video_mb``.
    """
    grid_snaps, source = grid_episode(n_frames)
    grid_list = list(grid_snaps)
    physics_list = demo_snapshots(load_map("baseline"), n_frames, "physics")
    figures: dict[str, float] = {
        "grid_render_fps": render_fps(grid_list, width_px, height_px),
        "physics_render_fps": render_fps(physics_list, width_px, height_px),
    }
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        path = folder / "bench_grid_episode.mp4"
        start = time.perf_counter()
        snapshots, _ = grid_episode(n_frames)
        renderer: FrameRenderer | None = None

        def frames() -> Iterator[np.ndarray]:
            nonlocal renderer
            for snapshot in snapshots:
                renderer = renderer or FrameRenderer(snapshot, width_px, height_px)
                yield renderer.render(snapshot)

        write_video(frames(), path, fps=10)
        figures["video_seconds"] = time.perf_counter() - start
        figures["video_fps"] = n_frames / figures["video_seconds"]
        figures["video_mb"] = path.stat().st_size / 1e6
    print(f"render {width_px}x{height_px}: grid {figures['grid_render_fps']:.1f} frames/s "
          f"({source}), physics {figures['physics_render_fps']:.1f} frames/s (synthetic)")
    print(f"episode video: {n_frames} frames in {figures['video_seconds']:.2f} s "
          f"({figures['video_fps']:.1f} frames/s end to end, {figures['video_mb']:.2f} MB mp4)")
    return figures


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=334, help="frames per measurement")
    parser.add_argument("--size", type=int, default=600, help="frame width and height in pixels")
    parser.add_argument("--out", type=Path, default=None, help="keep the benchmark video in this folder")
    args = parser.parse_args(argv)
    bench_render(args.frames, args.size, args.size, args.out)


if __name__ == "__main__":
    main()
