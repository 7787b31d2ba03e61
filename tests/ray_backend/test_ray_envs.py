"""cropnav_gym.ray.envs: the scaled flat observation (no Ray needed) and the ids in Ray's
workers (the ray extra; skipped without it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.ray.envs import ScaledFlatObservation, env_creator, make_env, runtime_env


def test_scaled_flat_observation_maps_each_declared_range_onto_minus_one_one() -> None:
    env = ScaledFlatObservation(gym.make("CropNav-v0"))
    inner = env.unwrapped.observation_space
    assert env.observation_space == gym.spaces.Box(-1.0, 1.0, (gym.spaces.flatdim(inner),))
    observation, _ = env.reset(seed=3)
    assert observation.dtype == np.float32 and observation.shape == env.observation_space.shape
    for _ in range(5):
        observation, *_ = env.step(np.array([0.5, 0.0], np.float32))
    assert np.all(np.abs(observation) <= 1.0 + 1e-6)
    # the LiDAR block by hand: Dict keys in order, lidar after compass, gnss and imu
    offset = sum(int(np.prod(inner[key].shape)) for key in ("compass", "gnss", "imu"))
    lidar = observation[offset : offset + inner["lidar"].shape[0]]
    low, high = inner["lidar"].low, inner["lidar"].high
    scaled_back = (lidar.astype(np.float64) + 1.0) / 2.0 * (high - low) + low
    assert scaled_back.min() >= 0.0 and scaled_back.max() <= 10.0 + 1e-4
    assert np.ptp(scaled_back) > 1.0  # stalks at several ranges, not one constant
    env.close()


def test_scaled_flat_observation_is_exactly_the_affine_map_of_the_flat_one() -> None:
    base = gym.make("CropNav-Serpentine-v0")
    env = ScaledFlatObservation(gym.make("CropNav-Serpentine-v0"))
    raw, _ = base.reset(seed=1000000)
    scaled, _ = env.reset(seed=1000000)
    flat = gym.spaces.flatten_space(base.observation_space)
    expected = (gym.spaces.flatten(base.observation_space, raw) - (flat.low + flat.high) / 2) / (
        (flat.high - flat.low) / 2
    )
    np.testing.assert_allclose(scaled, expected.astype(np.float32), rtol=1e-6, atol=1e-7)
    base.close()
    env.close()


def test_make_env_leaves_a_box_observation_alone_and_the_creator_reads_env_config() -> None:
    assert not isinstance(make_env("CropNav-RowFollow-v0"), ScaledFlatObservation)
    assert isinstance(make_env("CropNav-v0"), ScaledFlatObservation)
    assert isinstance(
        env_creator({"env_id": "CropNav-v0", "scaled": False}).observation_space,
        gym.spaces.Dict,
    )
    with pytest.raises(KeyError, match="env_id"):
        env_creator({})


def test_every_id_is_registered_in_a_ray_worker() -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, runtime_env=runtime_env(), log_to_driver=False, include_dashboard=False)
    try:
        # defined here so that cloudpickle ships it by value: it imports gymnasium only
        @ray.remote
        def spaces_in_worker(env_id: str) -> tuple[int, ...]:
            import gymnasium

            return gymnasium.make(env_id).observation_space.shape

        @ray.remote
        def creator_in_worker(env_id: str) -> tuple[int, ...]:
            return env_creator({"env_id": env_id}).observation_space.shape

        row_follow = gym.make("CropNav-RowFollow-v0").observation_space.shape
        assert ray.get(spaces_in_worker.remote("CropNav-RowFollow-v0")) == row_follow
        flat = (gym.spaces.flatdim(gym.make("CropNav-v0").observation_space),)
        assert ray.get(creator_in_worker.remote("CropNav-v0")) == flat
    finally:
        ray.shutdown()
