"""What each registered env id is for, as ``cropnav envs`` lists it."""

from __future__ import annotations

from cropnav_gym.envs.registration import RL_ENV_IDS

#: Every registered id -> what it is for.
ENV_PURPOSES: dict[str, str] = {
    "CropNav-v0": "5 lanes of 40 m, a random 2-lane mission: the quick benchmark",
    "CropNav-Serpentine-v0": "the paper's serpentine run: 12 waypoints, 6 lanes of 90 m",
    "CropNav-LongPath-v0": "the paper's long run: 28 waypoints in two plots, about 1.2 km",
    "CropNav-RandomField-v0": "a domain-randomised field, robot and GNSS at every reset",
    # the learning tasks declare their own (cropnav_gym.envs.tasks)
    **{task.id: task.purpose for task in RL_ENV_IDS.values()},
}
