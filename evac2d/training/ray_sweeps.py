"""Sweeps on Ray: each row (a training recipe, or any function call) as one Ray task.

``evac2d train --ray A.toml B.toml ...`` trains several recipes side by side
on a Ray cluster (a local one by default, ``--address`` / ``RAY_ADDRESS``
to join one). Each row is one Ray task that calls the same
:func:`evac2d.training.train.run_training` as ``evac2d train`` (training,
checkpoints, the card with its held-out evaluation), so a row's outputs are
those of a single run, next to its recipe; the driver gets every row's card
back, so a report can be built from the return value even when the nodes
share no file system (the files are then on the node that ran the row).

* :func:`run_rows_on_ray`: recipes in, one :class:`RowResult` per recipe
  out, in the order given. A row that fails (a bad recipe, a bug) gives a
  result with ``error`` set; the other rows go on.
* :func:`map_on_ray`: the primitive under it, for rows that are not plain
  recipes (e.g. an experiment's train-then-evaluate row): ``fn(*args)`` for
  every ``args`` as a Ray task with ``cpus_per_row`` CPUs.

On a cluster every node needs evac2d installed (``pip install
'evac2d[ray]'``) and the recipes' paths must be readable there (a shared
folder), or ship the folder with a Ray ``runtime_env``. An RLlib recipe in a
row builds its Algorithm inside the task; its env runners are further actors,
each asking for a CPU of its own, so leave CPUs free for them (or use
``env_runners = 0``, which samples inside the row's task).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evac2d.errors import user_error_message

__all__ = ["RowResult", "map_on_ray", "run_rows_on_ray", "train_row"]


@dataclass(frozen=True)
class RowResult:
    """One recipe's row of a sweep.

    Attributes:
        recipe: The recipe file.
        steps: Steps trained (0 if the row failed).
        card: The run's card (None if interrupted or failed).
        error: One line saying why the row failed, or None.
    """

    recipe: Path
    steps: int
    card: dict[str, Any] | None
    error: str | None = None


def train_row(recipe: str, resume: bool = False, overwrite: bool = False) -> RowResult:
    """Train one recipe (what each Ray task of :func:`run_rows_on_ray` runs; also callable directly)."""
    from evac2d.training.train import run_training

    path = Path(recipe)
    try:
        result = run_training(path, resume=resume, overwrite=overwrite, progress_bar=False)
    except Exception as error:  # one failing row must not end the sweep; the message says why
        message = user_error_message(error) or f"{type(error).__name__}: {error}"
        return RowResult(path, 0, None, message.splitlines()[0] if message else type(error).__name__)
    return RowResult(path, int(result.steps), result.card)


def map_on_ray(fn: Callable[..., Any], rows: Sequence[Sequence[Any]], cpus_per_row: float = 1,
               address: str | None = None) -> list[Any]:
    """``[fn(*row) for row in rows]``, each call a Ray task, run side by side; results in order.

    Args:
        fn: A function importable on the workers (a module-level function).
        rows: The arguments of each call.
        cpus_per_row: CPUs each task asks for (how many rows run at once: cluster CPUs / this).
        address: The cluster to join (see :func:`evac2d.training.rllib_backend.ray_session`).
    """
    import ray

    from evac2d.training.rllib_backend import ray_session

    with ray_session(address):
        task = ray.remote(num_cpus=cpus_per_row, max_retries=0)(fn)
        refs = [task.remote(*row) for row in rows]
        return ray.get(refs)


def run_rows_on_ray(recipes: Sequence[str | Path], resume: bool = False, overwrite: bool = False,
                    cpus_per_row: float = 1, address: str | None = None) -> list[RowResult]:
    """Train every recipe as one Ray task (see the module docs); one :class:`RowResult` each, in order.

    Args:
        recipes: Recipe files (their outputs go next to them, as with ``evac2d train``).
        resume: Continue every row from its latest checkpoint.
        overwrite: Move earlier runs aside.
        cpus_per_row: CPUs each row asks for.
        address: The cluster to join (None: ``RAY_ADDRESS``, else a local Ray).

    Raises:
        FileNotFoundError: A recipe file is missing (checked before Ray starts).
    """
    paths = [Path(recipe).resolve() for recipe in recipes]
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"recipe file not found: {path}")
    return map_on_ray(train_row, [(str(path), resume, overwrite) for path in paths], cpus_per_row, address)
