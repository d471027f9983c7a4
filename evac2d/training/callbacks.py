"""SB3 callbacks of evac2d's training: dead-slot flags, progress bar, checkpoints.

* :class:`DeadSlotCallback` hands each step's dead-slot flags to a
  :class:`~evac2d.training.buffers.LiveSlotRolloutBuffer` (PPO/A2C).
* :class:`TqdmProgressCallback`: a tqdm bar with steps/s and time remaining
  (SB3's own ``progress_bar`` needs ``rich``).
* :class:`PeriodicCheckpointCallback`: a complete policy every
  ``interval`` steps, plus (off-policy) the replay buffer, only the latest.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from evac2d.atomic import atomic_output
from evac2d.training.buffers import LiveSlotRolloutBuffer, dead_mask

CHECKPOINT_RE = re.compile(r"^(?P<name>.+)_(?P<steps>\d+)_steps\.zip$")
"""Checkpoint file names: ``<name>_<steps>_steps.zip``."""
REPLAY_RE = re.compile(r"^(?P<name>.+)_replay_buffer_(?P<steps>\d+)_steps\.pkl$")
"""Replay buffer file names: ``<name>_replay_buffer_<steps>_steps.pkl``."""


class DeadSlotCallback(BaseCallback):
    """Flags dead-slot samples in a :class:`LiveSlotRolloutBuffer` (no-op for other buffers)."""

    def _on_step(self) -> bool:
        buffer = getattr(self.model, "rollout_buffer", None)
        if isinstance(buffer, LiveSlotRolloutBuffer):
            buffer.mark_dead(dead_mask(self.locals["infos"]))
        return True


class TqdmProgressCallback(BaseCallback):
    """A tqdm progress bar over the run's total steps, with throughput and time remaining."""

    def __init__(self, mininterval: float = 1.0) -> None:
        super().__init__()
        self.mininterval = mininterval
        self._bar: Any = None
        self._shown = 0

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        total = int(getattr(self.model, "_total_timesteps", 0)) or None
        self._shown = int(self.model.num_timesteps)
        self._bar = tqdm(total=total, initial=self._shown, unit="step", unit_scale=True,
                         mininterval=self.mininterval, dynamic_ncols=True, desc="training")

    def _on_step(self) -> bool:
        if self._bar is not None:
            now = int(self.model.num_timesteps)
            self._bar.update(now - self._shown)
            self._shown = now
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def save_checkpoint(model: BaseAlgorithm, folder: Path, name: str) -> Path:
    """Save ``model`` as ``folder/<name>_<steps>_steps.zip`` (atomically).

    Off-policy models also save their replay buffer as
    ``<name>_replay_buffer_<steps>_steps.pkl``; older replay buffers are deleted.

    Returns:
        The checkpoint's path.
    """
    folder.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    path = folder / f"{name}_{steps}_steps.zip"
    with atomic_output(path) as tmp:
        model.save(tmp)
    if isinstance(model, OffPolicyAlgorithm) and getattr(model, "replay_buffer", None) is not None:
        buffer_path = folder / f"{name}_replay_buffer_{steps}_steps.pkl"
        with atomic_output(buffer_path) as tmp:
            model.save_replay_buffer(tmp)
        for old in folder.glob(f"{name}_replay_buffer_*_steps.pkl"):
            if old != buffer_path:
                old.unlink(missing_ok=True)
    return path


def latest_checkpoint(folder: Path) -> tuple[Path, int, Path | None] | None:
    """The checkpoint with the most steps in ``folder``: ``(zip, steps, replay buffer or None)``.

    The replay buffer is returned only if it was saved at the same step count.
    """
    best: tuple[int, Path] | None = None
    for path in folder.glob("*_steps.zip"):
        match = CHECKPOINT_RE.match(path.name)
        if match and (best is None or int(match["steps"]) > best[0]):
            best = (int(match["steps"]), path)
    if best is None:
        return None
    steps, path = best
    name = CHECKPOINT_RE.match(path.name)["name"]  # type: ignore[index]
    buffer_path = folder / f"{name}_replay_buffer_{steps}_steps.pkl"
    return path, steps, buffer_path if buffer_path.exists() else None


class PeriodicCheckpointCallback(BaseCallback):
    """Saves a checkpoint (see :func:`save_checkpoint`) every ``interval`` steps.

    Args:
        folder: Where checkpoints go.
        name: File name stem (the recipe's name).
        interval: Steps between checkpoints, counted from the run's start (also after a resume).
    """

    def __init__(self, folder: Path, name: str, interval: int) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.name = name
        self.interval = int(interval)
        self._next = 0
        self.saved: list[Path] = []

    def _on_training_start(self) -> None:
        steps = int(self.model.num_timesteps)
        self._next = (steps // self.interval + 1) * self.interval

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self._next:
            self.saved.append(save_checkpoint(self.model, self.folder, self.name))
            self._next = (int(self.model.num_timesteps) // self.interval + 1) * self.interval
        return True
