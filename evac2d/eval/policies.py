"""Policies that drive robots: trained SB3 models, the scripted guides, schedules.

A policy maps one robot's observation to one of the 9 actions::

    action = policy.act(observation, robot_index, engine)

``engine`` is there for policies that read the world directly (the scripted
guides of :mod:`evac2d.guides.scripted`); learned policies use the observation
only. :func:`load_policy` turns a spec into a policy: ``"guide"`` (the
scripted guide), ``"shepherd"`` (robots that fetch and lead humans), a path
to an SB3 ``.zip`` (DQN, PPO or A2C; also the paper's legacy SB3-1.5 files),
or an RLlib policy folder (:class:`RLlibPolicy`: ``NAME.rllib``, a run folder
``NAME.run`` or one of its checkpoints; needs ``evac2d[ray]``).
"""

from __future__ import annotations

import json
import re
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from evac2d.engines.base import N_ACTIONS
from evac2d.envs.observations import KINDS, local_layout
from evac2d.errors import PolicyError, first_line
from evac2d.guides.scripted import ScriptedGuide, ShepherdGuide

__all__ = ["GUIDE_NAMES", "SHEPHERD_NAMES", "Policy", "RLlibPolicy", "SB3Policy", "ScriptedGuide", "ShepherdGuide",
           "SwitchingPolicy", "load_policy"]

GUIDE_NAMES = ("guide", "scripted")
SHEPHERD_NAMES = ("shepherd",)
PAPER_GRID_SHAPE = (20, 20)
"""The observation shape of the paper's own policies."""


class Policy(Protocol):
    """Anything that chooses a robot's action."""

    name: str

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        """The action of robot ``robot`` given its observation."""

    def reset(self) -> None:
        """Called at the start of each episode."""


class SB3Policy:
    """A trained Stable-Baselines3 model, acting deterministically.

    Args:
        model: A loaded SB3 algorithm (DQN, PPO or A2C).
        name: Shown in tables.
        deterministic: Greedy actions (the paper evaluates deterministically).
        normalizer: Optional VecNormalize whose observation statistics apply.
    """

    def __init__(self, model: Any, name: str = "sb3", deterministic: bool = True,
                 normalizer: Any = None) -> None:
        self.model = model
        self.name = name
        self.deterministic = deterministic
        self.normalizer = normalizer
        self._greedy = _greedy_network(model) if deterministic and normalizer is None else None

    def reset(self) -> None:
        """Nothing to reset: the policies are feed-forward."""

    def check_observation_space(self, space: Any) -> None:
        """Raise ``ValueError`` if the model was trained on observations unlike ``space``."""
        expected = self.model.observation_space
        if getattr(expected, "shape", None) != getattr(space, "shape", None):
            raise ValueError(f"policy {self.name} expects observations of shape {expected.shape}, the scenario "
                             f"gives {space.shape}: choose the observation kind it was trained with "
                             f"({observation_hint(expected.shape)})")

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        if self._greedy is not None:
            import torch

            with torch.no_grad():
                scores = self._greedy(torch.as_tensor(np.asarray(observation), dtype=torch.float32).unsqueeze(0))
            return int(scores.argmax(dim=1)[0])
        if self.normalizer is not None:
            observation = self.normalizer.normalize_obs(observation)
        action, _ = self.model.predict(observation, deterministic=self.deterministic)
        return int(action)


def observation_hint(shape: tuple[int, ...]) -> str:
    """The scenario settings whose observations have ``shape``, as ``--set`` options (for error messages).

    A 2-D shape is the ``paper`` (or ``paper_ego``) grid of a map that size; a
    vector is the ``local`` observation of the window whose length it is, and
    otherwise the physics mode's ``continuous`` vector.
    """
    if len(shape) == 2:
        return f'--set observation="paper" or "paper_ego", on a map of {shape[0]} x {shape[1]} cells'
    if len(shape) == 1:
        layout = local_layout(shape[0])
        if layout is not None:
            return (f'--set observation="local" --set window={layout.window}'
                    + "".join(f" --set {key}=true" for key, on in layout._asdict().items() if key != "window" and on))
        return '--set observation="continuous", in the physics mode'
    return f"valid kinds: {', '.join(KINDS)}"


def _greedy_network(model: Any) -> Callable[[Any], Any] | None:
    """The network whose argmax is ``model.predict(obs, deterministic=True)``'s action, or None.

    ``predict`` converts, checks and reshapes every observation before the
    forward pass, which costs about four times the pass itself for evac2d's
    small networks. For a DQN (Q-values) or an actor-critic policy (the
    logits of a categorical distribution) over a ``Box`` observation that SB3
    does not preprocess beyond a float conversion (no image), the greedy
    action is the argmax of one network's output, so the evaluation runs
    that network directly (``tests/eval`` checks it against ``predict``).
    """
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.dqn.policies import DQNPolicy

    policy = getattr(model, "policy", None)
    space = getattr(model, "observation_space", None)
    if not isinstance(getattr(model, "action_space", None), spaces.Discrete) or not isinstance(space, spaces.Box) \
            or is_image_space(space):
        return None
    policy.set_training_mode(False)
    if isinstance(policy, DQNPolicy):
        return policy.q_net
    if isinstance(policy, ActorCriticPolicy):
        def logits(obs: Any) -> Any:
            features = policy.extract_features(obs, policy.pi_features_extractor)
            return policy.action_net(policy.mlp_extractor.forward_actor(features))
        return logits
    return None


RLLIB_MODULE_ID = "shared_robot"
"""The module id of evac2d's RLlib runs: the one shared policy (``evac2d.training.rllib_backend.SHARED_POLICY``)."""
CHECKPOINT_DIR_RE = re.compile(r"^(?P<name>.+)_(?P<steps>\d+)_steps$")
"""The folder name of a run's Algorithm checkpoint: ``NAME_<steps>_steps``."""


def latest_rllib_checkpoint(folder: Path) -> tuple[Path, int] | None:
    """The Algorithm checkpoint with the most steps in ``folder`` (``NAME_<steps>_steps/``), or None."""
    best: tuple[int, Path] | None = None
    if not folder.is_dir():
        return None
    for path in folder.iterdir():
        match = CHECKPOINT_DIR_RE.match(path.name)
        if path.is_dir() and match and (best is None or int(match["steps"]) > best[0]):
            best = (int(match["steps"]), path)
    return None if best is None else (best[1], best[0])


class RLlibPolicy:
    """A trained RLlib RLModule (new API stack), acting greedily: argmax of ``forward_inference``'s logits.

    Observations are flattened to ``float32`` first, as
    :class:`evac2d.envs.rllib.EvacuationMultiAgentEnv` gives them in training.
    Loading needs ``torch`` and ``ray[rllib]`` but no running Ray.

    Args:
        module: A loaded ``RLModule`` (its ``observation_space`` the flat Box it was trained on).
        name: Shown in tables.
    """

    def __init__(self, module: Any, name: str = "rllib") -> None:
        import torch

        self.module = module
        self.name = name
        self._torch = torch

    @classmethod
    def load(cls, spec: str | Path, name: str | None = None) -> RLlibPolicy:
        """The policy in an RLlib folder: a module checkpoint, an Algorithm checkpoint or a run folder.

        Raises:
            PolicyError: No RLlib module in the folder, Ray missing, or the module does not load
                (one line naming the folder).
        """
        path = Path(spec)
        module_dir = rllib_module_folder(path)
        try:
            from ray.rllib.core.rl_module.rl_module import RLModule
        except ImportError as error:
            raise PolicyError(f"{path}: an RLlib policy needs Ray: pip install 'evac2d[ray]' ({error})") from None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                module = RLModule.from_checkpoint(str(module_dir.resolve()))
        except Exception as error:  # a damaged or foreign checkpoint: RLlib and torch raise anything
            raise PolicyError(f"{module_dir}: cannot load it as an RLlib RLModule "
                              f"({first_line(error, with_type=True)}); valid: a folder written by evac2d train "
                              "with backend = \"rllib\"") from error
        module.eval()
        _check_model_spaces(module, module_dir)
        return cls(module, name=name or _rllib_name(path))

    def reset(self) -> None:
        """Nothing to reset: the policies are feed-forward."""

    def check_observation_space(self, space: Any) -> None:
        """Raise ``ValueError`` if the module was trained on observations of another size than ``space``'s."""
        expected = int(np.prod(self.module.observation_space.shape))
        given = int(np.prod(getattr(space, "shape", ()) or (0,)))
        if expected != given:
            raise ValueError(f"policy {self.name} expects observations of {expected} numbers, the scenario gives "
                             f"{given} ({space.shape}): choose the observation kind and map size it was trained with")

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        torch = self._torch
        batch = torch.from_numpy(np.asarray(observation, dtype=np.float32).reshape(1, -1))
        with torch.no_grad():
            logits = self.module.forward_inference({"obs": batch})["action_dist_inputs"]
        return int(torch.argmax(logits[0]).item())


def rllib_module_folder(path: Path) -> Path:
    """The RLModule checkpoint folder behind ``path``.

    ``path`` may be the module's folder itself (``NAME.rllib``), an Algorithm
    checkpoint (``learner_group/learner/rl_module/shared_robot`` inside) or a
    run folder (``NAME.run``: its latest checkpoint).

    Raises:
        PolicyError: None of these (one line naming the folder).
    """
    inner = path / "learner_group" / "learner" / "rl_module" / RLLIB_MODULE_ID
    if inner.is_dir():  # an Algorithm checkpoint (which has a class_and_ctor_args.pkl of its own too)
        return inner
    if (path / "class_and_ctor_args.pkl").is_file() and (path / "module_state.pkl").exists():
        return path
    checkpoints = path / "checkpoints"
    if checkpoints.is_dir():
        latest = latest_rllib_checkpoint(checkpoints)
        if latest is not None:
            return rllib_module_folder(latest[0])
    raise PolicyError(f"{path}: holds no RLlib policy; valid: the NAME.rllib folder, NAME.run folder or "
                      "NAME.run/checkpoints/NAME_<steps>_steps folder of an evac2d train run with backend = \"rllib\"")


def _rllib_name(path: Path) -> str:
    for part in (path, *path.parents):
        for suffix in (".rllib", ".run"):
            if part.name.endswith(suffix):
                return part.name[: -len(suffix)]
    return path.name


class SwitchingPolicy:
    """One policy for the first ``switch_after`` rounds, another after (the paper's switching policy)."""

    def __init__(self, first: Policy, second: Policy, switch_after: int) -> None:
        if switch_after < 0:
            raise ValueError(f"switch_after must be >= 0 rounds, not {switch_after}")
        self.first, self.second, self.switch_after = first, second, switch_after
        self.name = f"{first.name}->{second.name}@{switch_after}"

    def reset(self) -> None:
        self.first.reset()
        self.second.reset()

    def check_observation_space(self, space: Any) -> None:
        """Check both policies of the schedule against the env's observation space."""
        for policy in (self.first, self.second):
            check = getattr(policy, "check_observation_space", None)
            if check is not None:
                check(space)

    def act(self, observation: np.ndarray, robot: int, engine: Any) -> int:
        policy = self.first if engine.round < self.switch_after else self.second
        return policy.act(observation, robot, engine)


def load_policy(spec: str | Path) -> Policy:
    """A policy from a spec: ``"guide"``, ``"shepherd"`` or a path to an SB3 ``.zip``.

    The paper's legacy files (SB3 1.5, gym 0.21) pickled gym spaces and
    schedules that no longer load; they are replaced by the paper's spaces
    (the 20 x 20 code grid, 9 actions) and constant schedules. A model is
    checked before it acts: its action space must be the robots'
    ``Discrete(9)`` and its observation space a ``Box`` (whether that Box fits
    a scenario is :meth:`SB3Policy.check_observation_space`).

    Args:
        spec: ``"guide"`` / ``"scripted"`` (:class:`ScriptedGuide`), ``"shepherd"``
            (:class:`ShepherdGuide`), the path of a saved SB3 model, or an RLlib folder
            (:meth:`RLlibPolicy.load`).

    Raises:
        FileNotFoundError: No such file.
        PolicyError: (a ``ValueError``) The spec is empty, the file is not an
            SB3 model of a known algorithm, does not load, or its spaces are
            not evac2d's; one line naming the file.
    """
    text = str(spec)
    if text in GUIDE_NAMES:
        return ScriptedGuide()
    if text in SHEPHERD_NAMES:
        return ShepherdGuide()
    if text.strip() == "":
        raise PolicyError(f"policy spec is empty (an unset shell variable?); valid: "
                          f"{' or '.join(GUIDE_NAMES + SHEPHERD_NAMES)}, or the path of a saved SB3 model (.zip)")
    path = Path(text)
    if path.is_dir():  # RLlib: NAME.rllib, NAME.run or a checkpoint folder
        return RLlibPolicy.load(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file not found: {path} (or use 'guide' or 'shepherd' for a scripted guide)")
    algorithm, sb3_version = _inspect_model_zip(path)
    import stable_baselines3 as sb3

    cls = getattr(sb3, algorithm)
    kwargs: dict[str, Any] = {"device": "cpu"}
    if sb3_version.startswith("1."):
        from gymnasium import spaces

        from evac2d.envs.observations import paper_space

        kwargs["custom_objects"] = {
            "observation_space": paper_space(PAPER_GRID_SHAPE),
            "action_space": spaces.Discrete(N_ACTIONS),
            "lr_schedule": _constant_zero,
            "exploration_schedule": _constant_zero,
            "replay_buffer_kwargs": {},
        }
        if algorithm == "DQN":
            kwargs["buffer_size"] = 1
    elif algorithm == "DQN":
        kwargs["buffer_size"] = 1  # evaluation needs no replay buffer
    with warnings.catch_warnings():
        # legacy files: numpy.core pickles and a truncated optimizer state, harmless for acting
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.filterwarnings("ignore", message=".*saved with SB3 < 2.4.0.*")
        warnings.filterwarnings("ignore", message=".*Could not deserialize object.*")
        try:
            model = cls.load(str(path), **kwargs)
        except Exception as error:  # a damaged or foreign file: SB3 and torch raise anything
            raise PolicyError(f"{path}: cannot load it as an SB3 {algorithm} model "
                              f"({first_line(error, with_type=True)}); valid: a .zip written by model.save() "
                              "or evac2d train") from error
    _check_model_spaces(model, path)
    normalizer = _load_normalizer(path)
    return SB3Policy(model, name=path.stem, normalizer=normalizer)


def _check_model_spaces(model: Any, path: Path) -> None:
    """Refuse a model that cannot drive evac2d robots: other actions than Discrete(9), or non-array observations."""
    from gymnasium import spaces

    action_space = getattr(model, "action_space", None)
    if not (isinstance(action_space, spaces.Discrete) and int(action_space.n) == N_ACTIONS
            and int(action_space.start) == 0):
        raise PolicyError(f"{path}: the model acts in {action_space}, but evac2d robots take Discrete({N_ACTIONS}) "
                          "(8 moves and STAY); valid: a model trained on an evac2d env")
    observation_space = getattr(model, "observation_space", None)
    if not isinstance(observation_space, spaces.Box):
        raise PolicyError(f"{path}: the model observes {observation_space}, but evac2d observations are Box "
                          "arrays; valid: a model trained on an evac2d env")


def _constant_zero(_progress: float) -> float:
    return 0.0


def _inspect_model_zip(path: Path) -> tuple[str, str]:
    """``(algorithm, sb3 version)`` of a saved model, from its zip's metadata."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
            names = archive.namelist()
            version = (archive.read("_stable_baselines3_version").decode().strip()
                       if "_stable_baselines3_version" in names else "")
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError, OSError) as error:
        raise PolicyError(f"{path}: not a Stable-Baselines3 model file ({error})") from None
    policy_class = data.get("policy_class") if isinstance(data, dict) else None
    module = policy_class.get("__module__", "") if isinstance(policy_class, dict) else ""
    if not isinstance(module, str) or not module:
        raise PolicyError(f"{path}: not a Stable-Baselines3 model file (its 'data' names no policy class); valid: "
                          "a .zip written by model.save() or evac2d train")
    for algorithm in ("dqn", "ppo", "a2c"):
        if f".{algorithm}." in module or module.endswith(f".{algorithm}"):
            return algorithm.upper(), version
    if "common.policies" in module:  # PPO and A2C share ActorCriticPolicy
        algo = "PPO" if "clip_range" in data else "A2C"
        return algo, version
    raise PolicyError(f"{path}: unknown policy class {module!r}; evac2d loads DQN, PPO and A2C models")


def _load_normalizer(path: Path) -> Any:
    """The VecNormalize statistics saved next to a model (``<stem>_vecnormalize.pkl``), if any."""
    stats = path.with_name(f"{path.stem}_vecnormalize.pkl")
    if not stats.is_file():
        return None
    import pickle

    try:
        with open(stats, "rb") as handle:
            normalizer = pickle.load(handle)
    except Exception as error:  # unpickling a foreign file raises anything
        raise PolicyError(f"{stats}: cannot load the observation statistics saved with {path.name} "
                          f"({first_line(error, with_type=True)}); valid: the file VecNormalize.save() wrote, "
                          "or none") from error
    if not hasattr(normalizer, "normalize_obs"):
        raise PolicyError(f"{stats}: holds a {type(normalizer).__name__}, not VecNormalize statistics; valid: the "
                          "file VecNormalize.save() wrote, or none")
    normalizer.training = False
    return normalizer
