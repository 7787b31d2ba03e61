"""The registered environment ids."""

from __future__ import annotations

import gymnasium as gym

ENTRY_POINT = "cropnav_gym.envs.cropnav_env:CropNavEnv"

#: id -> (preset, max_episode_steps). Step limits allow about twice the time a robot at
#: 0.5 m/s needs for the mission, so that recoveries and interventions still fit.
ENV_IDS: dict[str, tuple[str, int]] = {
    "CropNav-v0": ("default", 4_000),
    "CropNav-Serpentine-v0": ("serpentine", 24_000),
    "CropNav-LongPath-v0": ("long_path", 50_000),
    "CropNav-RandomField-v0": ("random_field", 8_000),
}

#: The learning tasks of :mod:`cropnav_gym.rl`: id -> (entry point, max_episode_steps). The
#: Supervisor env's limit counts decisions of 5 control steps: 8000 control steps, as the
#: RandomField env it runs on; the RowFollow env's lanes are at most 61 m long.
RL_ENV_IDS: dict[str, tuple[str, int]] = {
    "CropNav-Supervisor-v0": ("cropnav_gym.rl.supervisor_env:SupervisorEnv", 1_600),
    "CropNav-RowFollow-v0": ("cropnav_gym.rl.row_follow_env:RowFollowEnv", 2_500),
    "CropNav-Assist-v0": ("cropnav_gym.rl.assist_env:AssistEnv", 8_000),
}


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
    for env_id, (entry_point, max_steps) in RL_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)
