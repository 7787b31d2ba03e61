"""Vector envs on every registered id, and the one info structure that makes them possible."""

import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym
from cropnav_gym.config import ConfigError
from cropnav_gym.envs.episode_info import (
    INTERVENTION_LOST,
    INTERVENTION_NONE,
    INTERVENTION_REASONS,
    INTERVENTION_STUCK,
    REWARD_TERMS,
)
from cropnav_gym.envs.registration import RL_ENV_IDS
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.sim.mission import MAX_WAYPOINTS, MissionPath
from cropnav_gym.stack.agent import CropNavAgent

ROOT = Path(__file__).resolve().parents[2]

ALL_IDS = [*cropnav_gym.ENV_IDS, *RL_ENV_IDS]
SEEDS = [0, 1, 2, 3]  # CropNav-RandomField-v0 draws missions of 3, 3, 2 and 2 lanes from them


def structure(info: dict) -> dict:
    """Each key's type, and for an array its shape and dtype; nested for a dict."""
    out = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = structure(value)
        elif isinstance(value, np.ndarray):
            out[key] = (np.ndarray, value.shape, value.dtype)
        else:
            out[key] = type(value)
    return out


def assert_plain(info: dict) -> None:
    """Only numbers: Python int, float or bool scalars and numeric arrays, no empty dict."""
    for key, value in info.items():
        if isinstance(value, dict):
            assert value, key
            assert_plain(value)
        elif isinstance(value, np.ndarray):
            assert value.dtype.kind in "biuf", key
        else:
            assert type(value) in (int, float, bool), (key, type(value))


def episode_infos(run) -> list[dict]:
    """Every info of a rollout: the resets' and the steps'."""
    return [*run.infos, *(info for _, info in run.resets)]


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_info_is_one_structure_at_reset_and_every_step(env_id, make_env, drive):
    infos = episode_infos(drive(make_env(env_id), "random", 30, until_done=False))
    first = structure(infos[0])
    for info in infos:
        assert structure(info) == first
        assert_plain(info)
    assert set(first["rewards"]) >= set(REWARD_TERMS)
    assert all(value == 0.0 for value in infos[0]["rewards"].values())
    assert infos[0]["intervention"] == INTERVENTION_NONE
    assert first["mission"] == (np.ndarray, (MAX_WAYPOINTS, 2), np.dtype(np.float64))
    assert first["mission_path"] == (np.ndarray, (MAX_WAYPOINTS + 1, 2), np.dtype(np.float64))


def test_info_keeps_its_structure_through_interventions(make_env, drive):
    # a stuck robot in "place" mode, then a lost one: both reasons, as codes, same structure
    env = make_env(scenario={"intervention": {"stuck_window": 1.0}})
    infos = episode_infos(drive(env, "random", 60, until_done=False))
    reasons = {info["intervention"] for info in infos}
    assert {INTERVENTION_NONE, INTERVENTION_STUCK} <= reasons
    assert all(structure(info) == structure(infos[0]) for info in infos)
    reverse = np.array([-1.0, -1.0], np.float32)  # off the mission path
    info = drive(make_env(intervention="terminate"), reverse, 100).info
    assert info["intervention"] == INTERVENTION_LOST
    assert INTERVENTION_REASONS[info["intervention"]] == "lost"
    assert structure(info) == structure(infos[0])


def test_the_padded_mission_holds_the_episodes_mission():
    env = gym.make("CropNav-LongPath-v0")
    _, info = env.reset(seed=0)
    mission = env.unwrapped.mission
    count, path_count = info["mission_count"], info["mission_path_count"]
    assert count == 28 and path_count == 29
    np.testing.assert_array_equal(info["mission"][:count], mission.waypoints)
    np.testing.assert_array_equal(info["mission_path"][:path_count], mission.path.points)
    # padded with the last point: the padded path is the same polyline
    np.testing.assert_array_equal(info["mission"][count:], mission.waypoints[[-1] * (64 - count)])
    assert MissionPath(info["mission_path"]).length == pytest.approx(mission.path.length)
    *_, step_info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(step_info["mission"], info["mission"])
    step_info["mission"][0] = 0.0  # a caller's edit of one info leaves the next alone
    *_, next_info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(next_info["mission"], info["mission"])


def test_a_mission_longer_than_the_info_carries_is_a_config_error_at_make():
    every_lane = {"pattern": "serpentine", "n_lanes": 0}  # 39 lanes of 40 rows
    with pytest.raises(ConfigError, match=r"scenario\.mission\.n_lanes: 39 lanes make 78"):
        gym.make("CropNav-v0", scenario={"field": {"rows_per_plot": [40]}, "mission": every_lane})


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_make_vec_with_different_seeds(env_id, mode):
    # episodes of 4 steps: the sub-envs reset themselves within the run (Gymnasium's next-step
    # autoreset hands on a reset info among step infos)
    envs = gym.make_vec(
        env_id,
        num_envs=len(SEEDS),
        vectorization_mode=mode,
        wrappers=[lambda env: gym.wrappers.TimeLimit(env, 4)],
    )
    try:
        envs.action_space.seed(0)
        _, info = envs.reset(seed=SEEDS)
        assert info["mission"].shape == (len(SEEDS), MAX_WAYPOINTS, 2)
        for i, seed in enumerate(SEEDS):
            single = gym.make(env_id)
            _, alone = single.reset(seed=seed)
            single.close()
            assert info["mission_count"][i] == alone["mission_count"]
            np.testing.assert_array_equal(info["mission"][i], alone["mission"])
        if env_id in ("CropNav-RandomField-v0", "CropNav-Supervisor-v0", "CropNav-Assist-v0"):
            assert len(set(info["mission_count"])) > 1  # the case that could not batch
        for _ in range(10):
            *_, info = envs.step(envs.action_space.sample())
            assert info["mission"].shape == (len(SEEDS), MAX_WAYPOINTS, 2)
            assert set(info["rewards"]) >= set(REWARD_TERMS)
            assert info["intervention"].dtype == np.int64
    finally:
        envs.close()


@pytest.mark.filterwarnings("ignore::UserWarning:gymnasium.vector.async_vector_env")  # its log
def test_async_close_returns_after_a_sub_env_failed(tmp_path):
    # a worker's error reaches the caller as the env's own error (rebuilt from its message,
    # as Gymnasium does), and close() still returns: here the recorded mission's file is gone
    # between make and reset
    for path in ROOT.glob("envs/midwest_corn*"):
        shutil.copy(path, tmp_path)
    envs = gym.make_vec(
        "CropNav-Serpentine-v0",
        num_envs=2,
        vectorization_mode="async",
        scenario=str(tmp_path / "midwest_corn.yaml"),
    )
    (tmp_path / "midwest_corn_mission.csv").unlink()
    with pytest.raises(ValueError, match=r"midwest_corn_mission\.csv: cannot read it"):
        envs.reset(seed=0)
    envs.close()
    assert envs.closed


def test_the_stack_and_the_oracle_read_the_counted_mission():
    env = gym.make("CropNav-v0")
    _, info = env.reset(seed=0)
    waypoints = info["mission"][: info["mission_count"]]
    agent = CropNavAgent()
    agent.reset(info)
    np.testing.assert_array_equal(agent.waypoints, waypoints)
    oracle = OraclePursuit()
    oracle.reset(info)
    np.testing.assert_array_equal(oracle.path.points, env.unwrapped.mission.path.points)
