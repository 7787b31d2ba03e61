"""``cropnav envs``: every registered id with its purpose, spaces, step limit and commands."""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import cropnav_gym
from cropnav_gym.cli.driving import DRIVABLE_IDS
from cropnav_gym.cli.purposes import ENV_PURPOSES
from cropnav_gym.cli.train import recipe_env_ids
from cropnav_gym.envs.registration import RL_ENV_IDS

HELP = "list every registered env id: its purpose, spaces, step limit and commands"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cropnav envs`` has no options."""
    del parser


def run(args: argparse.Namespace) -> int:
    """Make each registered id once and print its entry."""
    del args
    trainable = recipe_env_ids()  # the ids training/ppo.yaml has a recipe for
    for env_id in [*cropnav_gym.ENV_IDS, *RL_ENV_IDS]:
        env = gym.make(env_id)
        try:
            observation, action = env.observation_space, env.action_space
        finally:
            env.close()
        train = ["train (training/ppo.yaml)"] if env_id in trainable else []
        if env_id in DRIVABLE_IDS:
            commands = ", ".join(["serpentine", "render", *train, "experiment"])
        else:
            commands = ", ".join([*train, "its trained agents: experiment learned"])
        sys.stdout.write(
            f"{env_id}\n"
            f"  purpose      {ENV_PURPOSES[env_id]}\n"
            f"  step limit   {gym.spec(env_id).max_episode_steps}\n"
            f"  observation  {describe_space(observation)}\n"
            f"  action       {describe_space(action)}\n"
            f"  commands     {commands}\n"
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
