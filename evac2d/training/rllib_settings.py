"""What an RLlib recipe (``backend = "rllib"``) may say, checked without importing Ray.

An RLlib recipe is a training recipe (:mod:`evac2d.training.recipe`) with::

    backend = "rllib"
    algorithm = "PPO"              # RLlib's PPO, new API stack
    mode = "grid"                  # or "physics"
    observation = "local"
    total_steps = 100_000          # robot turns (agent steps), as for SB3 recipes

    [rllib]                        # scaling: who samples
    env_runners = 2                # remote EnvRunner actors (0: sample in the driver)
    num_envs_per_runner = 1        # env copies per runner (vectorised)
    rollout_fragment_length = "auto"

    [hyperparameters]              # PPO's learning hyperparameters (RLlib names)
    lr = 3e-4
    gamma = 0.99
    train_batch_size = 4000        # agent steps per training iteration
    minibatch_size = 256
    num_epochs = 10
    fcnet_hiddens = [64, 64]       # the model: hidden layers of policy and value nets

Without a key RLlib's own default applies. ``n_envs``, ``policy``,
``scenarios`` and ``[pretrain]`` are Stable-Baselines3 keys and are refused
in an RLlib recipe, naming the key and what to use instead. Every check
here raises :class:`~evac2d.config.ConfigError`, one line naming the file,
the key and what is valid.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from evac2d.config import ConfigError

BACKENDS = ("sb3", "rllib")
RLLIB_ALGORITHMS = ("PPO",)
SB3_ONLY_KEYS = {
    "n_envs": "[rllib] env_runners and num_envs_per_runner",
    "policy": "[hyperparameters] fcnet_hiddens / fcnet_activation (the model)",
    "scenarios": "one [scenario] (a mix of scenarios is not supported with backend = \"rllib\")",
    "pretrain": "nothing (behaviour cloning is Stable-Baselines3 only)",
    "init_policy": "nothing (starting from a saved Stable-Baselines3 model is Stable-Baselines3 only)",
    "anchor_kl_coef": "nothing (the KL penalty to the anchor is Stable-Baselines3 PPO only)",
}
"""Top-level recipe keys refused with ``backend = "rllib"``, and what to use instead."""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and value == value \
        and abs(value) != float("inf")


def _int_at_least(low: int) -> tuple[Callable[[Any], bool], str]:
    return (lambda v: _is_int(v) and v >= low), f"an integer >= {low}"


def _number_in(low: float, high: float, low_open: bool = False) -> tuple[Callable[[Any], bool], str]:
    def ok(v: Any) -> bool:
        return _is_number(v) and (v > low if low_open else v >= low) and v <= high

    return ok, f"a number in {'(' if low_open else '['}{low:g}, {high:g}]"


ACTIVATIONS = ("tanh", "relu", "linear", "swish", "elu")

HYPERPARAMETER_RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "lr": _number_in(0.0, 1.0, low_open=True),
    "gamma": _number_in(0.0, 1.0),
    "lambda_": _number_in(0.0, 1.0),
    "train_batch_size": _int_at_least(1),
    "minibatch_size": _int_at_least(1),
    "num_epochs": _int_at_least(1),
    "entropy_coeff": _number_in(0.0, 1.0),
    "clip_param": _number_in(0.0, 10.0, low_open=True),
    "vf_clip_param": _number_in(0.0, 1e6, low_open=True),
    "vf_loss_coeff": _number_in(0.0, 1e3),
    "grad_clip": _number_in(0.0, 1e6, low_open=True),
    "kl_coeff": _number_in(0.0, 1e3),
    "fcnet_hiddens": ((lambda v: isinstance(v, list) and len(v) >= 1 and all(_is_int(n) and 1 <= n <= 4096
                                                                              for n in v)),
                      "a non-empty list of layer widths, integers in [1, 4096]"),
    "fcnet_activation": ((lambda v: v in ACTIVATIONS), " or ".join(repr(a) for a in ACTIVATIONS)),
    "vf_share_layers": ((lambda v: isinstance(v, bool)), "true or false"),
}
"""PPO hyperparameters an RLlib recipe may set, each with its check and what is valid."""

MODEL_KEYS = ("fcnet_hiddens", "fcnet_activation", "vf_share_layers")
"""Hyperparameters that go into the RLModule's model config rather than ``training()``."""


@dataclass(frozen=True)
class RLlibSettings:
    """The ``[rllib]`` table: how many samplers, and how they sample.

    Attributes:
        env_runners: Remote EnvRunner actors (RLlib's ``num_env_runners``); 0 samples in the driver.
        num_envs_per_runner: Env copies each runner steps (``num_envs_per_env_runner``).
        rollout_fragment_length: Steps per sample call per env copy, or ``"auto"`` (from the batch size).
    """

    env_runners: int = 0
    num_envs_per_runner: int = 1
    rollout_fragment_length: int | str = "auto"

    KEYS = ("env_runners", "num_envs_per_runner", "rollout_fragment_length")

    @classmethod
    def from_table(cls, table: Any, where: str = "") -> RLlibSettings:
        """The settings of a recipe's ``[rllib]`` table.

        Raises:
            ConfigError: Not a table, an unknown key or an invalid value (one line naming the key).
        """
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}'rllib' must be a table ([rllib]), not {table!r}")
        for key in table:
            if key not in cls.KEYS:
                raise ConfigError(f"{where}unknown [rllib] key {key!r}; valid: {', '.join(cls.KEYS)}")
        values = dict(table)
        for key, low in (("env_runners", 0), ("num_envs_per_runner", 1)):
            if key in values and not (_is_int(values[key]) and values[key] >= low):
                raise ConfigError(f"{where}invalid value for [rllib] {key!r}: {values[key]!r}; valid: an integer "
                                  f">= {low}")
        fragment = values.get("rollout_fragment_length", "auto")
        if not (fragment == "auto" or (_is_int(fragment) and fragment >= 1)):
            raise ConfigError(f"{where}invalid value for [rllib] 'rollout_fragment_length': {fragment!r}; valid: "
                              "\"auto\" or an integer >= 1")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for the card)."""
        return {key: getattr(self, key) for key in self.KEYS}


def check_rllib_hyperparameters(algorithm: str, hyperparameters: Mapping[str, Any], where: str = "") -> None:
    """Check an RLlib recipe's ``[hyperparameters]``.

    Raises:
        ConfigError: An algorithm RLlib recipes do not offer, an unknown name, an invalid value,
            or ``minibatch_size`` above ``train_batch_size`` (one line naming the key).
    """
    if algorithm not in RLLIB_ALGORITHMS:
        raise ConfigError(f"{where}invalid value for 'algorithm': {algorithm!r} with backend = \"rllib\"; valid: "
                          f"{', '.join(repr(a) for a in RLLIB_ALGORITHMS)}")
    for key, value in hyperparameters.items():
        if key not in HYPERPARAMETER_RULES:
            raise ConfigError(f"{where}unknown RLlib {algorithm} hyperparameter {key!r}; valid: "
                              f"{', '.join(HYPERPARAMETER_RULES)}")
        ok, valid = HYPERPARAMETER_RULES[key]
        if not ok(value):
            raise ConfigError(f"{where}invalid value for hyperparameter {key!r}: {value!r}; valid: {valid}")
    batch, minibatch = hyperparameters.get("train_batch_size"), hyperparameters.get("minibatch_size")
    if batch is not None and minibatch is not None and minibatch > batch:
        raise ConfigError(f"{where}invalid value for hyperparameter 'minibatch_size': {minibatch!r}; valid: at most "
                          f"train_batch_size ({batch})")
