"""Training what the experiments need: reuse what is done, resume what was interrupted, run in parallel.

Recipe ``NAME`` of mode ``MODE`` trains in ``DIR/runs/MODE/``: the recipe
text (:func:`evac2d.experiments.recipes.run_recipe_text`) goes to
``NAME.toml``, ``evac2d train`` writes ``NAME.zip``, ``NAME.json`` and
``NAME.run/`` beside it, and a finished training is recorded in
``NAME.done.json`` (the recipe's and the policy's sha256, steps, wall time).

* **Reuse.** A recipe whose ``NAME.done.json`` holds the sha256 of the recipe
  text of this run and of the ``NAME.zip`` on disk is not trained again.
* **Resume.** A run folder with a checkpoint, left by the same recipe text, is
  continued (``--resume``); a run folder left by another text (or that cannot
  be resumed) is moved aside and the recipe trained afresh (``--overwrite``).
* **Parallel.** With ``jobs > 1`` each training is a separate process
  (``python -m evac2d.cli train``, its output in ``NAME.log``), at most
  ``jobs`` at once; with ``jobs = 1`` trainings run in this process one after
  another. Ctrl-C or SIGTERM stops every training with a checkpoint (the
  children are sent SIGTERM, which ``evac2d train`` turns into a checkpoint);
  the next run resumes them.
* **Ray.** With ``ray`` each training is one Ray task
  (:func:`evac2d.training.ray_sweeps.map_on_ray`, one CPU each), on a local
  Ray or the cluster at ``address`` (``RAY_ADDRESS``), so a cluster trains the
  rows side by side. The tasks write to ``DIR`` as above, so on a cluster of
  several nodes ``DIR`` must be a shared folder.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evac2d.atomic import atomic_output
from evac2d.experiments.recipes import recipe_hash, run_recipe_text
from evac2d.training.card import file_hash
from evac2d.training.runs import RunPaths, holds_files

POLL_S = 1.0
"""How often the parent looks at its children (seconds)."""


@dataclass(frozen=True)
class TrainingJob:
    """One recipe of one mode, where it trains and how it starts."""

    name: str
    mode: str
    recipe: Path
    text: str
    resume: bool
    overwrite: bool

    @property
    def paths(self) -> RunPaths:
        """What ``evac2d train`` writes for the recipe: policy, card, run folder (:class:`RunPaths`)."""
        return RunPaths.for_recipe(self.recipe)

    @property
    def policy(self) -> Path:
        """The policy ``evac2d train`` writes."""
        return self.paths.policy

    @property
    def card(self) -> Path:
        """The card ``evac2d train`` writes."""
        return self.paths.card

    @property
    def done(self) -> Path:
        """The record of a finished training."""
        return self.recipe.with_name(self.name + ".done.json")

    @property
    def log(self) -> Path:
        """The output of a training in its own process."""
        return self.recipe.with_name(self.name + ".log")


def runs_dir(out: Path, mode: str) -> Path:
    """``DIR/runs/MODE``."""
    return out / "runs" / mode


def read_done(path: Path) -> dict[str, Any] | None:
    """A ``NAME.done.json`` record, or None if absent or unreadable."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def is_done(folder: Path, name: str, text: str) -> bool:
    """Whether recipe ``name`` with recipe text ``text`` is trained in ``folder`` (see the module docs)."""
    record = read_done(folder / f"{name}.done.json")
    policy = folder / f"{name}.zip"
    return (record is not None and record.get("recipe_sha256") == recipe_hash(text) and policy.is_file()
            and record.get("policy_sha256") == file_hash(policy))


def plan_training(names: Sequence[str], mode: str, quick: bool, out: Path,
                  source: Path | None = None) -> tuple[list[TrainingJob], list[str]]:
    """What to train of ``names`` in ``mode``, writing each recipe text into ``DIR/runs/MODE``.

    Args:
        names: Recipe stems.
        mode: ``"grid"`` or ``"physics"``.
        quick: Shrink every recipe to a smoke test.
        out: Output folder of the experiments.
        source: Folder of the recipes (default ``policies/paper``).

    Returns:
        ``(jobs, reused)``: the trainings to run, and the names already done.
    """
    folder = runs_dir(out, mode)
    folder.mkdir(parents=True, exist_ok=True)
    jobs: list[TrainingJob] = []
    reused: list[str] = []
    for name in names:
        text = run_recipe_text(name, mode, quick, source)
        if is_done(folder, name, text):
            reused.append(name)
            continue
        recipe = folder / f"{name}.toml"
        same_text = recipe.is_file() and recipe.read_text(encoding="utf-8") == text
        paths = RunPaths.for_recipe(recipe)
        has_checkpoint = paths.checkpoints.is_dir() and any(paths.checkpoints.glob("*_steps.zip"))
        if not same_text:
            with atomic_output(recipe) as tmp:
                tmp.write_text(text, encoding="utf-8")
        resume = same_text and has_checkpoint
        jobs.append(TrainingJob(name, mode, recipe, text, resume=resume,
                                overwrite=holds_files(paths.run) and not resume))
    return jobs, reused


def train_all(jobs: Sequence[TrainingJob], n_parallel: int, log: Callable[[str], None] = print,
              ray: bool = False, address: str | None = None) -> None:
    """Run ``jobs``, ``n_parallel`` at a time, or each as a Ray task (see the module docs).

    Args:
        jobs: The trainings.
        n_parallel: Processes at once (without ``ray``).
        log: Where progress lines go.
        ray: Run every training as a Ray task instead (``n_parallel`` is then the cluster's business).
        address: With ``ray``: the cluster to join (None: ``RAY_ADDRESS``, else a local Ray).

    Raises:
        KeyboardInterrupt: Ctrl-C or SIGTERM stopped the trainings (each saved a checkpoint).
        RuntimeError: A training failed (naming it and its log).
    """
    if ray:
        _train_on_ray(jobs, log, address)
        return
    if n_parallel <= 1:
        for job in jobs:
            _train_here(job, log)
        return
    _train_in_processes(jobs, n_parallel, log)


def _train_here(job: TrainingJob, log: Callable[[str], None]) -> None:
    from evac2d.config import ConfigError
    from evac2d.training.train import run_training

    log(f"training {job.mode}/{job.name}{' (resuming)' if job.resume else ''}")
    start = time.perf_counter()
    try:
        result = run_training(job.recipe, resume=job.resume, overwrite=job.overwrite, progress_bar=False)
    except (FileNotFoundError, ConfigError) as error:
        if not job.resume:
            raise
        log(f"cannot resume {job.mode}/{job.name} ({error}); training it afresh")
        result = run_training(job.recipe, overwrite=True, progress_bar=False)
    if result.interrupted:
        raise KeyboardInterrupt
    _record_done(job, time.perf_counter() - start, log)


def train_job_task(job: TrainingJob) -> str | None:
    """One training as a Ray task: ``None`` when done, else one line saying why it failed."""
    lines: list[str] = []
    try:
        _train_here(job, lines.append)
    except KeyboardInterrupt:
        return f"training {job.mode}/{job.name} was interrupted (it saved a checkpoint)"
    except Exception as error:  # noqa: BLE001 - reported to the driver as one line
        return f"training {job.mode}/{job.name} failed: {type(error).__name__}: {error}"
    return None


def _train_on_ray(jobs: Sequence[TrainingJob], log: Callable[[str], None], address: str | None) -> None:
    if not jobs:
        return
    from evac2d.training.ray_sweeps import map_on_ray

    log(f"training {len(jobs)} policies as Ray tasks: {', '.join(f'{j.mode}/{j.name}' for j in jobs)}")
    # absolute paths: a task runs in the folder its node's Ray was started in
    rows = [(dataclasses.replace(job, recipe=job.recipe.resolve()),) for job in jobs]
    errors = [e for e in map_on_ray(train_job_task, rows, 1, address) if e is not None]
    for job in jobs:
        record = read_done(job.done)
        if record is not None and record.get("recipe_sha256") == recipe_hash(job.text):
            log(f"trained {job.mode}/{job.name}: {record.get('steps')} steps in {record.get('wall_time_s')} s (Ray)")
    if errors:
        raise RuntimeError("; ".join(errors))


def _command(job: TrainingJob, resume: bool, overwrite: bool) -> list[str]:
    command = [sys.executable, "-m", "evac2d.cli", "train", str(job.recipe)]
    if resume:
        command.append("--resume")
    elif overwrite:
        command.append("--overwrite")
    return command


def _train_in_processes(jobs: Sequence[TrainingJob], n_parallel: int, log: Callable[[str], None]) -> None:
    pending = list(jobs)
    running: dict[subprocess.Popen[bytes], tuple[TrainingJob, float, bool]] = {}
    terminated: list[bool] = []
    previous = _sigterm_as_interrupt(terminated)
    try:
        while pending or running:
            while pending and len(running) < n_parallel:
                job = pending.pop(0)
                running[_launch(job, job.resume, job.overwrite, log)] = (job, time.time(), job.resume)
            time.sleep(POLL_S)
            for process in [p for p in running if p.poll() is not None]:
                job, started, resumed = running.pop(process)
                if _finished(job, started) and process.returncode == 0:
                    _record_done(job, time.time() - started, log)
                elif resumed and process.returncode != 0:
                    log(f"cannot resume {job.mode}/{job.name} (see {job.log}); training it afresh")
                    running[_launch(job, False, True, log)] = (job, time.time(), False)
                else:
                    raise RuntimeError(f"training {job.mode}/{job.name} failed (exit code {process.returncode}); "
                                       f"see {job.log}")
    except BaseException as error:
        # Ctrl-C reached the children too (one process group): they are saving checkpoints already.
        # Otherwise (SIGTERM to this process, a failure) tell them: evac2d train saves a checkpoint on SIGTERM.
        ctrl_c = isinstance(error, KeyboardInterrupt) and not terminated
        for process in running:
            if process.poll() is None and not ctrl_c:
                process.send_signal(signal.SIGTERM)
        for process in running:
            process.wait()
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _launch(job: TrainingJob, resume: bool, overwrite: bool, log: Callable[[str], None]) -> subprocess.Popen[bytes]:
    log(f"training {job.mode}/{job.name}{' (resuming)' if resume else ''} in its own process; log: {job.log}")
    with job.log.open("ab") as handle:
        return subprocess.Popen(_command(job, resume, overwrite), stdout=handle, stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _finished(job: TrainingJob, started: float) -> bool:
    """Whether the child wrote a card of a finished run (an interrupted run writes none)."""
    return job.card.is_file() and job.card.stat().st_mtime >= started - 1 and job.policy.is_file()


def _sigterm_as_interrupt(terminated: list[bool]) -> Any:
    """SIGTERM raises KeyboardInterrupt (and is noted in ``terminated``) while the children run."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def interrupt(_signum: int, _frame: object) -> None:
        terminated.append(True)
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, interrupt)


def _record_done(job: TrainingJob, wall_s: float, log: Callable[[str], None]) -> None:
    card = json.loads(job.card.read_text(encoding="utf-8")) if job.card.is_file() else {}
    record = {"name": job.name, "mode": job.mode, "recipe_sha256": recipe_hash(job.text),
              "policy_sha256": file_hash(job.policy), "steps": card.get("steps"),
              "training_wall_time_s": card.get("wall_time_s"), "wall_time_s": round(wall_s, 1),
              "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    with atomic_output(job.done) as tmp:
        tmp.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    for buffer in job.paths.checkpoints.glob("*_replay_buffer_*_steps.pkl"):
        buffer.unlink(missing_ok=True)  # only a resume needs it; a finished row is never resumed
    log(f"trained {job.mode}/{job.name}: {record['steps']} steps in {wall_s:.0f} s")
