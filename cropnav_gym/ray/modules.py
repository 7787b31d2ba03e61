"""A per-key encoder for RLlib: a 1-D convolution over the LiDAR scan, an MLP over the rest.

RLlib's default module for the scaled flat observation (:class:`~cropnav_gym.ray.envs.
ScaledFlatObservation`) is one MLP whose first layer sees 1 081 LiDAR ranges as unrelated
inputs. A scan is a signal over the bearing: neighbouring beams see the same stalk, and a row
at 30° left looks the same shifted to 25°. :class:`LidarConvModule` reads the LiDAR slice of the
flat vector with a small stack of strided 1-D convolutions (shared weights along the bearing,
so a few thousand parameters instead of 1 081 × 64), pools it to a fixed length, and joins the
result with the other keys (GNSS, compass, IMU, odometry, mission) for the policy and value
MLPs. :func:`lidar_module_spec` builds it for a Dict env, with the LiDAR's place in the
flattened vector taken from the env's own space.

The policy head gives what RLlib's default distributions take: a Gaussian's means and log
stds for a Box action (``TorchDiagGaussian``), logits for a Discrete one. Policy and value have
their own convolutions and MLPs (``vf_share_layers`` False, as the default module's).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import ValueFunctionAPI
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.core.rl_module.torch import TorchRLModule
from torch import nn

#: (output channels, kernel width, stride) per convolution: 1 081 beams -> 269 -> 133 -> 65.
DEFAULT_CONV = ((16, 9, 4), (32, 5, 2), (32, 5, 2))
#: The scan's features after the convolutions are average-pooled to this many bearings.
DEFAULT_POOLED = 8
DEFAULT_HIDDENS = (64, 64)


def lidar_slice(space: gym.spaces.Dict, key: str = "lidar") -> tuple[int, int]:
    """Where ``space[key]`` lies in Gymnasium's ``flatten`` of the Dict ``space``: the start and
    stop indices.

    Raises:
        ValueError: ``space`` is not a Dict with a 1-D Box under ``key``.
    """
    if not isinstance(space, gym.spaces.Dict) or key not in space.spaces:
        raise ValueError(f"a per-key LiDAR encoder needs a Dict observation with {key!r}")
    start = 0
    for name, sub in space.spaces.items():
        size = gym.spaces.flatdim(sub)
        if name == key:
            if not (isinstance(sub, gym.spaces.Box) and len(sub.shape) == 1):
                raise ValueError(f"observation {key!r}: a 1-D Box, got {sub}")
            return start, start + size
        start += size
    raise AssertionError("unreachable")


def lidar_module_spec(
    env: gym.Env,
    conv: tuple[tuple[int, int, int], ...] = DEFAULT_CONV,
    hiddens: tuple[int, ...] = DEFAULT_HIDDENS,
    pooled: int = DEFAULT_POOLED,
) -> RLModuleSpec:
    """The :class:`LidarConvModule` spec for ``env`` (the env itself, before the scaled flat
    wrapper), for ``PPOConfig().rl_module(rl_module_spec=...)``."""
    start, stop = lidar_slice(env.observation_space)
    return RLModuleSpec(
        module_class=LidarConvModule,
        model_config={
            "lidar": [start, stop],
            "conv": [list(layer) for layer in conv],
            "hiddens": list(hiddens),
            "pooled": pooled,
        },
    )


class _Tower(nn.Module):
    """Convolutions over the scan, pooled, joined with the other inputs, then an MLP."""

    def __init__(
        self, size: int, lidar: tuple[int, int], conv: Any, pooled: int, hiddens: Any, out: int
    ) -> None:
        super().__init__()
        self.start, self.stop = lidar
        layers: list[nn.Module] = []
        channels = 1
        for out_channels, kernel, stride in conv:
            layers += [nn.Conv1d(channels, out_channels, kernel, stride), nn.Tanh()]
            channels = out_channels
        layers += [nn.AdaptiveAvgPool1d(pooled), nn.Flatten()]
        self.scan = nn.Sequential(*layers)
        width = channels * pooled + size - (self.stop - self.start)
        mlp: list[nn.Module] = []
        for hidden in hiddens:
            mlp += [nn.Linear(width, hidden), nn.Tanh()]
            width = hidden
        self.mlp = nn.Sequential(*mlp)
        self.head = nn.Linear(width, out)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        scan = self.scan(obs[:, None, self.start : self.stop])
        rest = torch.cat([obs[:, : self.start], obs[:, self.stop :]], dim=1)
        return self.head(self.mlp(torch.cat([scan, rest], dim=1)))


class LidarConvModule(TorchRLModule, ValueFunctionAPI):
    """PPO's policy and value over a flat observation with a LiDAR slice (``model_config``:
    ``lidar`` [start, stop], ``conv``, ``pooled``, ``hiddens``; see :func:`lidar_module_spec`)."""

    def setup(self) -> None:
        config = self.model_config
        (size,) = self.observation_space.shape
        start, stop = config["lidar"]
        if not 0 <= start < stop <= size:
            raise ValueError(f"model_config lidar: [{start}, {stop}) outside an input of {size}")
        if isinstance(self.action_space, gym.spaces.Discrete):
            outputs = int(self.action_space.n)
        else:
            outputs = 2 * int(np.prod(self.action_space.shape))  # means, then log stds
        parts = (size, (start, stop), config["conv"], config["pooled"], config["hiddens"])
        self.pi = _Tower(*parts, outputs)
        self.vf = _Tower(*parts, 1)

    def _forward(self, batch: dict[str, Any], **kwargs: Any) -> dict[str, Any]:
        return {Columns.ACTION_DIST_INPUTS: self.pi(batch[Columns.OBS])}

    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        return self.vf(batch[Columns.OBS]).squeeze(-1)
