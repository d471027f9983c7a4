"""Features extractors for Stable-Baselines3 policies on evac2d's observations.

:class:`LocalCnn` reads the flat ``local`` observation (see
:mod:`evac2d.envs.observations`): it splits it with
:func:`~evac2d.envs.observations.split_local` into the
``window`` x ``window`` planes of ``LOCAL_CHANNELS`` and the ``LOCAL_GLOBALS``, runs a small CNN
over the planes and concatenates its output with the globals. Because the
observation stays a flat ``Box``, it is used with ``MlpPolicy`` (SB3's
``CnnPolicy`` wants a uint8 image)::

    [hyperparameters]
    policy_kwargs = { features_extractor_class = "LocalCnn",
                      features_extractor_kwargs = { features_dim = 256 } }

A recipe names the extractor by its key in :data:`EXTRACTORS`;
:meth:`evac2d.training.recipe.TrainingRecipe.sb3_kwargs` turns the name into
the class. The window side is read from the observation space's length, so
the extractor needs no argument for it.

Why a CNN: the planes are spatial (walls, doors, humans, the exit-distance
gradient) and the same pattern means the same thing anywhere in the window;
weight sharing over positions generalises to buildings the policy has never
seen better than a dense layer over 1,000+ inputs, at a similar cost per
sample (two strided 3 x 3 convolutions).
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from evac2d.envs.observations import LocalLayout, local_channels, local_layout, local_planes_size, split_local


def window_of(space: spaces.Box) -> int:
    """The window side of a ``local`` observation space (from its length)."""
    return layout_of(space).window


def layout_of(space: spaces.Box) -> LocalLayout:
    """The window, compass, exit view and claim of a ``local`` observation space (from its length).

    Raises:
        ValueError: The space is not a flat ``local`` observation space.
    """
    if len(space.shape) != 1:
        raise ValueError(f"LocalCnn needs the flat 'local' observation, got a space of shape {space.shape}; "
                         "valid: observation = 'local'")
    layout = local_layout(space.shape[0])
    if layout is None:
        raise ValueError(f"LocalCnn needs the flat 'local' observation, got a vector of {space.shape[0]} entries; "
                         "valid: observation = 'local'")
    return layout


class LocalCnn(BaseFeaturesExtractor):
    """A small CNN over the ``local`` planes, concatenated with the global numbers.

    Layers: 3 x 3 convolution (``channels``, padding 1), then two 3 x 3
    convolutions of stride 2 (``2 * channels``), ReLU after each, flattened,
    joined with the globals and mapped to ``features_dim`` by a linear layer
    with ReLU.

    Args:
        observation_space: The flat ``local`` observation space.
        features_dim: Size of the output.
        channels: Channels of the first convolution.
    """

    def __init__(self, observation_space: spaces.Box, features_dim: int = 256, channels: int = 16) -> None:
        super().__init__(observation_space, features_dim)
        layout = layout_of(observation_space)
        self.window = layout.window
        n_channels = len(local_channels(layout.exit_view, layout.claim))
        self.cnn = nn.Sequential(
            nn.Conv2d(n_channels, channels, 3, padding=1), nn.ReLU(),
            nn.Conv2d(channels, 2 * channels, 3, stride=2), nn.ReLU(),
            nn.Conv2d(2 * channels, 2 * channels, 3, stride=2), nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flat = self.cnn(torch.zeros(1, n_channels, self.window, self.window)).shape[1]
        n_globals = observation_space.shape[0] - local_planes_size(self.window, layout.exit_view, layout.claim)
        self.linear = nn.Sequential(nn.Linear(n_flat + n_globals, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        planes, globals_ = split_local(observations, self.window)
        return self.linear(torch.cat([self.cnn(planes), globals_], dim=1))


EXTRACTORS: dict[str, type[BaseFeaturesExtractor]] = {"LocalCnn": LocalCnn}
"""Features extractors a recipe may name in ``policy_kwargs.features_extractor_class``."""
