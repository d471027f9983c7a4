"""Print training steps per second of DQN and PPO on the baseline grid.

Usage: python scripts/bench_training.py [--steps 20000] [--mode grid|physics]
"""

from __future__ import annotations

import argparse

from evac2d.training.bench import bench_training


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="timesteps per algorithm (default 20000)")
    parser.add_argument("--mode", choices=("grid", "physics"), default="grid")
    args = parser.parse_args()
    bench_training(args.steps, mode=args.mode)


if __name__ == "__main__":
    main()
