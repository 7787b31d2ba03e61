"""``cropnav envs``: every registered id with its purpose, spaces, step limit and commands."""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.envs.registration import ENVS

HELP = "list every registered env id: its purpose, spaces, step limit and commands"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cropnav envs`` has no options."""
    del parser


def run(args: argparse.Namespace) -> int:
    """Make each registered id once and print its entry (its record, :data:`ENVS`, and the
    spaces the env it makes has)."""
    del args
    for record in ENVS:
        env = gym.make(record.id)
        try:
            observation, action = env.observation_space, env.action_space
        finally:
            env.close()
        sys.stdout.write(
            f"{record.id}\n"
            f"  purpose      {record.purpose}\n"
            f"  step limit   {gym.spec(record.id).max_episode_steps}\n"
            f"  observation  {describe_space(observation)}\n"
            f"  action       {describe_space(action)}\n"
            f"  commands     {', '.join(record.commands)}\n"
        )
    return 0


def describe_space(space: gym.Space) -> str:
    """A space in a few words: a Dict as its keys' spaces, a Box as its shape and dtype."""
    if isinstance(space, gym.spaces.Dict):
        return "Dict(" + ", ".join(f"{k}: {describe_space(v)}" for k, v in space.items()) + ")"
    if isinstance(space, gym.spaces.Box):
        low, high = np.unique(space.low), np.unique(space.high)
        bounds = f"{low[0]:g}, {high[0]:g}, " if low.size == high.size == 1 else ""
        return f"Box({bounds}{space.shape}, {space.dtype})"
    return str(space)
