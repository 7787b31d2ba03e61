"""What the commands that drive one episode share: the env ids a driver can drive, the env,
and the driver ``--driver`` and ``--agent`` name."""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym

import cropnav_gym
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments.drivers import STACK_DRIVERS, make_driver

#: The ids a driver of :data:`~cropnav_gym.experiments.drivers.DRIVERS` can drive: the
#: benchmark's CropNavEnv ids, whose observations are the robot's sensors and whose action is
#: the wheel command.
DRIVABLE_IDS: tuple[str, ...] = tuple(cropnav_gym.ENV_IDS)


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make(env_id, **kwargs)``, checked to be a CropNavEnv that a driver can drive."""
    from cropnav_gym.envs.cropnav_env import CropNavEnv

    env = gym.make(env_id, **kwargs)
    if not isinstance(env.unwrapped, CropNavEnv):  # DRIVABLE_IDS out of step with the registry
        env.close()
        raise TypeError(f"env id {env_id!r} does not make a CropNavEnv")
    return env


def stack_driver(args: argparse.Namespace) -> Any:
    """The driver ``--driver`` names, with ``--agent``'s config if it is the stack.

    Raises:
        UsageError: ``--agent`` given for a driver that is not the stack.
    """
    if args.agent is not None and args.driver not in STACK_DRIVERS:
        raise UsageError(
            f"--agent configures the stack; --driver {args.driver} is not the stack (use one "
            f"of {', '.join(STACK_DRIVERS)})"
        )
    return make_driver(args.driver, args.agent)
