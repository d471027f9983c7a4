"""The evacuation table of issue 10: guides side by side, objective ``evacuate``, the same seeds.

Each row is one ``evac2d evaluate`` run (deterministic policy, seeds
``0..episodes-1``, ``max_cycles`` 1000), saved as ``OUT/<label>__<row>.json``;
a row whose file exists is not run again, so an interrupted table resumes.
The ``generated`` row draws one building per episode from generator seeds
``[1_000_000, 2_000_000)`` at sizes 15 x 15 to 40 x 30, none of them used in
training (the recipes train on ``[0, 10_000)``). Policies on the ``paper``
observation (20 x 20 only) skip it.

Usage::

    python scripts/guide_table.py --mode grid --out out/guides_grid \\
        --policy trained=policies/evacuate_grid.zip --policy shepherd=shepherd \\
        --policy dqn=policies/paper_baseline_dqn.zip
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from evac2d.atomic import atomic_output

ROWS = ("baseline", "two_exits", "random_exit", "layout_1", "layout_2", "layout_3", "layout_4", "layout_5",
        "generated")
HELD_OUT_MAP_SEEDS = "[1000000,2000000]"
PAPER_ONLY = ("paper_baseline_dqn", "physics_baseline_dqn")
"""Policies on the whole-map ``paper`` observation: they run on 20 x 20 maps only."""


def row_command(spec: str, mode: str, row: str, episodes: int, buildings: int, out: Path) -> list[str]:
    """The ``evac2d evaluate`` command of one row."""
    command = [sys.executable, "-m", "evac2d.cli", "evaluate", "--policy", spec, "--mode", mode,
               "--scenario", row, "--set", "objective=evacuate", "--seed", "0", "--quiet", "--save", str(out)]
    if row == "generated":
        command += ["--set", f"map_seeds={HELD_OUT_MAP_SEEDS}", "--episodes", str(buildings)]
    else:
        command += ["--episodes", str(episodes)]
    return command


def cell(metrics: dict, name: str, digits: int = 1) -> str:
    """``mean +- ci95`` of one metric; the mean and ``(n = 1)`` when one episode has it; ``-`` when none has."""
    m = metrics[name]
    if m["mean"] is None:
        return "-"
    if m["ci95"] is None:
        return f"{m['mean']:.{digits}f} (n = {m['n']})"
    return f"{m['mean']:.{digits}f} ± {m['ci95']:.{digits}f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("grid", "physics"), required=True)
    parser.add_argument("--policy", action="append", required=True, metavar="LABEL=SPEC")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--buildings", type=int, default=200)
    parser.add_argument("--rows", default=",".join(ROWS))
    parser.add_argument("--no-run", action="store_true", help="only print (and write) the rows measured so far")
    parser.add_argument("--card", type=Path, default=None,
                        help="a policy card (.json): write the table into it under 'evaluation_table'")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    policies = [p.partition("=")[::2] for p in args.policy]
    rows = args.rows.split(",")
    for row in rows:
        for label, spec in policies:
            path = args.out / f"{label}__{row}.json"
            if args.no_run or path.exists() or (row == "generated" and Path(spec).stem in PAPER_ONLY):
                continue
            print(f"{label} on {row} ({args.mode})", flush=True)
            subprocess.run(row_command(spec, args.mode, row, args.episodes, args.buildings, path), check=True)
    time_key, time_name = ("evac_rounds", "rounds") if args.mode == "grid" else ("evac_time_s", "s")
    print("| scenario | " + " | ".join(f"{label}: evacuated % / truncated % / last out ({time_name})"
                                       for label, _ in policies) + " |")
    print("|---|" + "---|" * len(policies))
    for row in rows:
        cells = []
        for label, _ in policies:
            path = args.out / f"{label}__{row}.json"
            if not path.exists():
                cells.append("n/a")
                continue
            metrics = json.loads(path.read_text())["metrics"]
            cells.append(f"{cell(metrics, 'evacuated_pct', 2)} / {100 * metrics['truncated']['mean']:.1f} / "
                         f"{cell(metrics, time_key)}")
        print(f"| {row} | " + " | ".join(cells) + " |")
    if args.card is not None:
        write_card_table(args.card, args.out, policies, rows, args)
    return 0


def write_card_table(card: Path, out: Path, policies: list[tuple[str, str]], rows: list[str],
                     args: argparse.Namespace) -> None:
    """Put every measured row's metrics into ``card`` under ``evaluation_table`` (keeps the rest of the card)."""
    data = json.loads(card.read_text())
    table = {"objective": "evacuate", "mode": args.mode, "episodes": args.episodes, "seeds": [0, args.episodes],
             "generated": {"buildings": args.buildings, "map_seeds": json.loads(HELD_OUT_MAP_SEEDS),
                           "seeds": [0, args.buildings]},
             "command": f"python scripts/guide_table.py --mode {args.mode} --out DIR --episodes {args.episodes} "
                        f"--buildings {args.buildings} "
                        + " ".join(f"--policy {label}={spec}" for label, spec in policies),
             "rows": {}}
    for row in rows:
        for label, spec in policies:
            path = out / f"{label}__{row}.json"
            if path.exists():
                table["rows"].setdefault(row, {})[label] = {"policy": spec, **json.loads(path.read_text())}
    data["evaluation_table"] = table
    with atomic_output(card) as tmp:
        tmp.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
