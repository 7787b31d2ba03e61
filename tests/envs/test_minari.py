"""Minari records episodes of every registered id, infos included."""

import gymnasium as gym
import minari
import numpy as np
import pytest

import cropnav_gym
from cropnav_gym.envs.registration import RL_ENV_IDS
from cropnav_gym.sim.mission import MAX_WAYPOINTS

ALL_IDS = [*cropnav_gym.ENV_IDS, *RL_ENV_IDS]
STEPS = 6  # per episode: short episodes, each truncated


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:.*is set to None:UserWarning")  # the dataset's metadata
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_data_collector_records_infos(env_id, tmp_path, monkeypatch, drive):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = minari.DataCollector(gym.make(env_id, max_episode_steps=STEPS), record_infos=True)
    try:
        runs = [drive(env, "random", seed=seed) for seed in (0, 1)]
        counts = [run.infos[0]["mission_count"] for run in runs]
        dataset = env.create_dataset(
            dataset_id=f"test/{env_id.lower()}/random-v0", eval_env=env_id, algorithm_name="random"
        )
    finally:
        env.close()
    assert dataset.total_episodes == 2
    for episode, count in zip(dataset.iterate_episodes(), counts, strict=True):
        steps = len(episode.actions)
        assert steps == STEPS or episode.terminations[-1]
        infos = episode.infos
        assert infos["mission"].shape == (steps + 1, MAX_WAYPOINTS, 2)  # reset and each step
        np.testing.assert_array_equal(infos["mission_count"], count)
        assert infos["rewards"]["progress"][0] == 0.0
        assert infos["intervention"].dtype.kind == "i"
