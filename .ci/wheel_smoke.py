"""Smoke test of an installed (non-editable) cropnav-gym wheel, run from outside the repo.

Checks that ``cropnav_gym`` is imported from this interpreter's site-packages and that every
registered id — the base env's and the learning tasks' (``cropnav_gym.envs.tasks``) — makes,
resets and steps, with observations inside the observation space; that the configs shipped as
package data resolve (a scenario by name, the training recipe by name, ``agents/cropnav.yaml``
through ``cropnav_gym.load``), with no ``envs/``, ``agents/`` or ``training/`` in the working
directory.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import gymnasium as gym

import cropnav_gym
from cropnav_gym.envs.registration import RL_ENV_IDS

RANDOM_STEPS = 5


def check_installed_copy() -> Path:
    """The package folder, which must lie in site-packages, not in a source checkout."""
    package = Path(cropnav_gym.__file__).resolve().parent
    site_packages = Path(sysconfig.get_paths()["purelib"]).resolve()
    if not package.is_relative_to(site_packages):
        sys.exit(f"wheel smoke: cropnav_gym imported from {package}, not from {site_packages}")
    return package


def check_env(env_id: str) -> str:
    env = gym.make(env_id)
    try:
        obs, _ = env.reset(seed=0)
        if obs not in env.observation_space:
            raise AssertionError(f"{env_id}: reset observation outside the observation space")
        env.action_space.seed(0)
        for step in range(RANDOM_STEPS):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            if obs not in env.observation_space:
                raise AssertionError(f"{env_id}: step {step} observation outside the space")
            if terminated or truncated:
                obs, _ = env.reset()
        spec = env.spec
        detail = (
            f"lidar={obs['lidar'].shape[0]} beams" if isinstance(obs, dict) else f"obs={obs.shape}"
        )
        return (
            f"{env_id:<24} ok  max_episode_steps={spec.max_episode_steps}  "
            f"{detail}  last reward={reward:+.3f}"
        )
    finally:
        env.close()


def main() -> int:
    package = check_installed_copy()
    print(f"cropnav_gym {cropnav_gym.__version__} from {package}")
    env_ids = [*cropnav_gym.ENV_IDS, *RL_ENV_IDS]
    for env_id in env_ids:
        print(check_env(env_id), flush=True)
    print(check_stack(), flush=True)
    print(check_shipped(package), flush=True)
    print(f"wheel smoke: {len(env_ids)} ids ok, CropNav stack ok, shipped configs ok")
    return 0


def check_stack() -> str:
    """The installed CropNav stack drives a few steps of the default env."""
    from cropnav_gym.stack.agent import CropNavAgent

    env = gym.make("CropNav-v0")
    try:
        obs, info = env.reset(seed=0)
        agent = CropNavAgent()
        agent.reset(info)
        for _ in range(20):
            action, _ = agent.predict(obs)
            obs, *_ = env.step(action)
        return f"CropNavAgent             ok  mode={agent.telemetry.mode}"
    finally:
        env.close()


def check_shipped(package: Path) -> str:
    """The scenarios, the recipe and the stack's config come from the wheel's package data."""
    from cropnav_gym.rl.train import load_recipe, resolve_recipe
    from cropnav_gym.stack.agent import CropNavAgent

    for folder in ("envs", "agents", "training"):
        if Path(folder).exists():
            sys.exit(f"wheel smoke: run from a folder without {folder}/, not {Path.cwd()}")
    env = gym.make("CropNav-v0", scenario="gappy_stand")
    try:
        if env.unwrapped.base_scenario.name != "gappy_stand":
            raise AssertionError("scenario='gappy_stand' did not load envs/gappy_stand.yaml")
        env.reset(seed=0)
    finally:
        env.close()
    recipe = resolve_recipe("ppo").resolve()
    if not recipe.is_relative_to(package):
        raise AssertionError(f"recipe 'ppo' found at {recipe}, not in the installed package")
    load_recipe("ppo", "CropNav-RowFollow-v0")
    agent, env = cropnav_gym.load("agents/cropnav.yaml")
    try:
        if not isinstance(agent, CropNavAgent):
            raise AssertionError(f"load('agents/cropnav.yaml') gave a {type(agent).__name__}")
        obs, info = env.reset(seed=1_000_000)
        agent.reset(info)
        for _ in range(5):
            action, _ = agent.predict(obs)
            obs, *_ = env.step(action)
    finally:
        env.close()
    return "shipped configs          ok  gappy_stand, recipe ppo, load(agents/cropnav.yaml)"


if __name__ == "__main__":
    sys.exit(main())
