"""The registered environment ids."""

from __future__ import annotations

import gymnasium as gym

from cropnav_gym.envs.tasks import LEARNING_TASKS, LearningTask

ENTRY_POINT = "cropnav_gym.envs.cropnav_env:CropNavEnv"

#: id -> (preset, max_episode_steps). Step limits allow about twice the time a robot at
#: 0.5 m/s needs for the mission, so that recoveries and interventions still fit.
ENV_IDS: dict[str, tuple[str, int]] = {
    "CropNav-v0": ("default", 4_000),
    "CropNav-Serpentine-v0": ("serpentine", 24_000),
    "CropNav-LongPath-v0": ("long_path", 50_000),
    "CropNav-RandomField-v0": ("random_field", 8_000),
}

#: The learning tasks of :mod:`cropnav_gym.rl`, id -> declaration: their table,
#: :data:`cropnav_gym.envs.tasks.LEARNING_TASKS`, under the name the CLI and tests use.
RL_ENV_IDS: dict[str, LearningTask] = LEARNING_TASKS


def register_envs() -> None:
    """Register every id with Gymnasium; safe to call more than once."""
    for env_id, (preset, max_steps) in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            max_episode_steps=max_steps,
            kwargs={"preset": preset},
        )
    for env_id, task in RL_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id, entry_point=task.entry_point, max_episode_steps=task.max_episode_steps
            )
