"""RLlib's PPO on CropNav ids: a plain id in a remote env runner (the worker setup hook), and
a Dict env through the creator and the scaled flat observation (the ray extra; skipped
without it). One tiny iteration each: they check the wiring, not learning."""

from __future__ import annotations

import pytest

pytest.importorskip("ray.rllib")

import ray
from ray.rllib.algorithms.ppo import PPOConfig

from cropnav_gym.ray.envs import register_envs, runtime_env

pytestmark = pytest.mark.slow


def _tiny(config: PPOConfig, env_runners: int) -> PPOConfig:
    return (
        config.env_runners(num_env_runners=env_runners, rollout_fragment_length=100)
        .training(train_batch_size=100, minibatch_size=50, num_epochs=1)
        .rl_module(model_config={"fcnet_hiddens": [16]})
    )


def test_ppo_trains_one_iteration_on_a_plain_id_in_a_remote_env_runner_and_on_a_dict_env():
    ray.init(num_cpus=1, runtime_env=runtime_env(), log_to_driver=False, include_dashboard=False)
    try:
        # a plain id, made in an env-runner actor that never imported cropnav_gym itself
        config = PPOConfig().environment("CropNav-RowFollow-v0", env_config={})
        algo = _tiny(config, env_runners=1).build_algo()
        result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 100
        algo.stop()
        # CropNav-v0's Dict observation, which RLlib has no encoder for, as one scaled vector
        config = PPOConfig().environment(
            register_envs(), env_config={"env_id": "CropNav-v0", "max_episode_steps": 50}
        )
        algo = _tiny(config, env_runners=0).build_algo()
        assert algo.train()["env_runners"]["num_env_steps_sampled_lifetime"] >= 100
        algo.stop()
    finally:
        ray.shutdown()
