"""SB3 buffers that leave out the transitions of exited robots ("dead slots").

:class:`~evac2d.training.vec_env.ParallelVecEnv` flags every transition of a
robot that has already exited with ``info["dead_slot"] = True`` (reward 0,
``done = True``). These buffers make sure such transitions never train the
shared network:

* :class:`LiveSlotReplayBuffer` (DQN, ``replay_buffer_class``): ``add()``
  stores only the live slots' transitions. It keeps transitions in one flat
  column (``n_envs = 1`` internally), so ``buffer_size`` counts transitions.
* :class:`LiveSlotRolloutBuffer` (PPO/A2C, ``rollout_buffer_class``): SB3's
  on-policy loop does not pass ``infos`` to the rollout buffer, so
  :class:`~evac2d.training.callbacks.DeadSlotCallback` hands it the flags of
  each step (:meth:`LiveSlotRolloutBuffer.mark_dead`) just before SB3 adds
  the step. Dead samples still sit in the buffer (with reward 0 and
  ``done = True``, so GAE never crosses them) but :meth:`get` leaves them out
  of every minibatch: they have zero weight in the policy, value and entropy
  losses and in the advantage normalisation. Without the callback every
  sample counts as live.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples

from evac2d.training.vec_env import DEAD_SLOT


def dead_mask(infos: list[dict[str, Any]]) -> np.ndarray:
    """``(len(infos),)`` True where the transition is flagged as a dead slot."""
    return np.array([bool(info.get(DEAD_SLOT, False)) for info in infos], dtype=bool)


class LiveSlotReplayBuffer(ReplayBuffer):
    """A replay buffer that skips dead-slot transitions (see module docs).

    Args:
        buffer_size: Capacity in transitions (not divided by ``n_envs``).
        observation_space: Observation space.
        action_space: Action space.
        device: PyTorch device.
        n_envs: Slots of the VecEnv (transitions arrive ``n_envs`` at a time).
        optimize_memory_usage: Must be False (transitions of different slots
            are interleaved, so the next observation is not the next row).
        handle_timeout_termination: Bootstrap through ``TimeLimit.truncated``.

    Raises:
        ValueError: ``optimize_memory_usage`` is True.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: Any = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True) -> None:
        if optimize_memory_usage:
            raise ValueError("LiveSlotReplayBuffer does not support optimize_memory_usage=True "
                             "(hyperparameter 'optimize_memory_usage' must be false)")
        super().__init__(buffer_size, observation_space, action_space, device=device, n_envs=1,
                         optimize_memory_usage=False, handle_timeout_termination=handle_timeout_termination)
        self.n_slots = n_envs
        self.skipped = 0
        """Dead-slot transitions dropped so far."""

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Store the transitions of the live slots, one row each."""
        live = np.flatnonzero(~dead_mask(infos))
        self.skipped += len(infos) - len(live)
        if len(live) == 0:
            return
        if len(live) > self.buffer_size:
            live = live[-self.buffer_size:]
        k = len(live)
        rows = (self.pos + np.arange(k)) % self.buffer_size
        obs = np.asarray(obs).reshape((-1, *self.obs_shape))
        next_obs = np.asarray(next_obs).reshape((-1, *self.obs_shape))
        self.observations[rows, 0] = obs[live]
        self.next_observations[rows, 0] = next_obs[live]
        self.actions[rows, 0] = np.asarray(action).reshape((-1, self.action_dim))[live]
        self.rewards[rows, 0] = np.asarray(reward).reshape(-1)[live]
        self.dones[rows, 0] = np.asarray(done).reshape(-1)[live]
        if self.handle_timeout_termination:
            self.timeouts[rows, 0] = [bool(infos[i].get("TimeLimit.truncated", False)) for i in live]
        end = self.pos + k
        if end >= self.buffer_size:
            self.full = True
        self.pos = end % self.buffer_size


class LiveSlotRolloutBuffer(RolloutBuffer):
    """A rollout buffer whose minibatches hold only live-slot samples (see module docs)."""

    def reset(self) -> None:
        super().reset()
        self.dead = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        self._pending_dead: np.ndarray | None = None

    def mark_dead(self, mask: np.ndarray) -> None:
        """Flag the slots of the step about to be added (``mask[s]`` True: dead slot)."""
        self._pending_dead = np.asarray(mask, dtype=bool).reshape(self.n_envs)

    def add(self, *args: Any, **kwargs: Any) -> None:
        if self._pending_dead is not None:
            self.dead[self.pos] = self._pending_dead
            self._pending_dead = None
        super().add(*args, **kwargs)

    @property
    def n_live(self) -> int:
        """Live samples in the buffer."""
        return int((~self.dead[:self.pos] if not self.full else ~self.dead).sum())

    def get(self, batch_size: int | None = None) -> Generator[RolloutBufferSamples, None, None]:
        """Minibatches over the live samples only, in random order (all samples if none is live)."""
        assert self.full, "the rollout buffer must be full before get()"
        live = np.flatnonzero(~self.swap_and_flatten(self.dead))
        if len(live) == 0:
            live = np.arange(self.buffer_size * self.n_envs)
        indices = live[np.random.permutation(len(live))]
        if not self.generator_ready:
            for name in ("observations", "actions", "values", "log_probs", "advantages", "returns"):
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self.generator_ready = True
        if batch_size is None:
            batch_size = len(indices)
        for start in range(0, len(indices), batch_size):
            yield self._get_samples(indices[start:start + batch_size])
