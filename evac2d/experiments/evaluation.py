"""Evaluating the rows: 500 episodes each (the first 100 are the paper's figure), cached, in parallel.

Every row of every mode is evaluated with the deterministic policy over
``CI_EPISODES`` episodes with seeds ``EVAL_SEED ...`` and the evaluation
``max_cycles`` of its recipe (1000). The first ``PAPER_EPISODES`` of them are
the paper's figure (it reported 100 episodes); all of them give the mean with
its 95 % CI. Every row sees the same seeds (paired comparisons), and the seeds
lie above every training seed of the recipes (training seeds are
``[seed, seed + total_steps + n_envs)``, at most 1.6 million here).

The per-episode metrics are stored in ``DIR/evaluations/MODE/HASH.json``,
where ``HASH`` is the sha256 of what the evaluation depends on (the policies'
sha256, the switch, the scenario, the episodes and seeds): an evaluation is
done once and reused by every row and every later run that asks for it (the
baseline is a row of Tables I, II and III).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evac2d.atomic import atomic_output
from evac2d.experiments.rows import Row
from evac2d.experiments.training import runs_dir
from evac2d.training.card import file_hash
from evac2d.workers import process_pool

EVAL_SEED = 2_000_000
"""First seed of every row's evaluation episodes."""
PAPER_EPISODES = 100
"""Episodes of the paper's figure (the first of the evaluation's episodes)."""
CI_EPISODES = 500
"""Episodes of the figure with a 95 % CI."""
QUICK_EPISODES = (2, 3)
"""``--quick``: (paper, CI) episodes."""
QUICK_MAX_CYCLES = 45
"""``--quick``: evaluation ``max_cycles``."""


@dataclass(frozen=True)
class EvaluationSpec:
    """One evaluation: which policies, where, how many episodes (plain values: it goes to other processes)."""

    policy: str
    first_policy: str | None
    switch_after_rounds: int
    recipe: str
    eval_map: str | None
    mode: str
    episodes: int
    seed: int
    max_cycles: int | None

    def key(self) -> str:
        """sha256 of everything the result depends on."""
        values = dataclasses.asdict(self)
        values["policy"] = file_hash(Path(self.policy))
        values["first_policy"] = file_hash(Path(self.first_policy)) if self.first_policy else None
        values["recipe"] = file_hash(Path(self.recipe))
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode("utf-8")).hexdigest()


def row_spec(row: Row, mode: str, out: Path, quick: bool) -> EvaluationSpec:
    """The evaluation of ``row`` in ``mode`` (its policies trained under ``DIR/runs/MODE``)."""
    folder = runs_dir(out, mode)
    return EvaluationSpec(
        policy=str(folder / f"{row.recipe}.zip"),
        first_policy=str(folder / f"{row.first_recipe}.zip") if row.first_recipe else None,
        switch_after_rounds=row.switch_after_rounds, recipe=str(folder / f"{row.recipe}.toml"),
        eval_map=row.eval_map, mode=mode, episodes=QUICK_EPISODES[1] if quick else CI_EPISODES, seed=EVAL_SEED,
        max_cycles=QUICK_MAX_CYCLES if quick else None)


def run_evaluation(spec: EvaluationSpec) -> list[dict[str, float]]:
    """Play ``spec``'s episodes; per-episode metrics (see :mod:`evac2d.eval.metrics`)."""
    import torch

    from evac2d.eval.evaluate import evaluate
    from evac2d.eval.policies import SwitchingPolicy, load_policy
    from evac2d.training.recipe import load_recipe

    torch.set_num_threads(1)
    recipe = load_recipe(spec.recipe)
    scenario = recipe.scenario
    if spec.eval_map is not None:
        matching = [s for s in recipe.training_scenarios if s.map == spec.eval_map]
        scenario = matching[0] if matching else dataclasses.replace(scenario, map=spec.eval_map)
    scenario = dataclasses.replace(scenario, max_cycles=spec.max_cycles or recipe.eval_max_cycles)
    policy: Any = load_policy(spec.policy)
    if spec.first_policy is not None:
        policy = SwitchingPolicy(load_policy(spec.first_policy), policy, spec.switch_after_rounds)
    episodes = evaluate(policy, scenario=scenario, mode=spec.mode, episodes=spec.episodes, seed=spec.seed)
    return [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in e.as_dict().items()}
            for e in episodes]


def evaluate_rows(rows: Sequence[Row], modes: Sequence[str], out: Path, quick: bool, jobs: int,
                  log: Callable[[str], None] = print) -> dict[tuple[str, str], list[dict[str, float]]]:
    """Per-episode metrics of every row in every mode: ``{(mode, row.key): [episode metrics]}``.

    Evaluations already stored (same key) are read back; the rest run, ``jobs`` at a time.
    """
    specs = {(mode, row.key): row_spec(row, mode, out, quick) for mode in modes for row in rows}
    keys = {index: spec.key() for index, spec in specs.items()}
    store = {index: out / "evaluations" / index[0] / f"{keys[index][:24]}.json" for index in specs}
    todo: dict[str, tuple[EvaluationSpec, Path]] = {}
    for index, spec in specs.items():
        if not _stored(store[index], keys[index]):
            todo.setdefault(keys[index], (spec, store[index]))
    if todo:
        log(f"evaluating {len(todo)} policies ({specs[next(iter(specs))].episodes} episodes each)")

    def save(key: str, spec: EvaluationSpec, path: Path, episodes: list[dict[str, float]]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as tmp:
            tmp.write_text(json.dumps({"key": key, "spec": dataclasses.asdict(spec), "episodes": episodes}) + "\n",
                           encoding="utf-8")
        log(f"evaluated {Path(spec.policy).stem}{' on ' + spec.eval_map if spec.eval_map else ''} "
            f"({spec.mode}{', switching' if spec.first_policy else ''})")

    if jobs <= 1 or len(todo) <= 1:
        for key, (spec, path) in todo.items():
            save(key, spec, path, run_evaluation(spec))
    else:
        with process_pool(jobs) as pool:
            futures = {pool.submit(run_evaluation, spec): (key, spec, path) for key, (spec, path) in todo.items()}
            try:
                for future in as_completed(futures):
                    key, spec, path = futures[future]
                    save(key, spec, path, future.result())
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    return {index: json.loads(store[index].read_text(encoding="utf-8"))["episodes"] for index in specs}


def _stored(path: Path, key: str) -> bool:
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("key") == key
    except (OSError, ValueError):
        return False
