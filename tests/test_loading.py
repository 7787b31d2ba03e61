"""cropnav_gym.load: an agent's files to the agent and the env it runs on."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym
from cropnav_gym.config import ConfigError
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments.drivers import PolicyDriver
from cropnav_gym.stack.agent import CropNavAgent

REPO = Path(__file__).resolve().parents[1]
AGENTS = sorted(path.parent for path in (REPO / "agents").glob("ppo_*/model.zip"))
STEPS = 4


def _run(drive, agent, env: gym.Env, steps: int = STEPS) -> None:
    """``agent`` on ``env`` for ``steps`` steps, driven as the experiments drive a policy: every
    action lies in the action space and every observation in the observation space."""
    episode = drive(env, PolicyDriver(agent, "loaded"), steps, seed=1_000_000)
    assert episode.steps == steps
    for action in episode.actions:
        assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))
    for observation in episode.observations:
        assert observation in env.observation_space


@pytest.mark.parametrize("folder", AGENTS, ids=[path.name for path in AGENTS])
def test_every_committed_agent_runs_on_the_env_load_gives_it(folder, drive):
    agent, env = cropnav_gym.load(folder)
    try:
        assert agent.observation_space == env.observation_space
        _run(drive, agent, env)
    finally:
        env.close()


def test_the_row_follower_needs_its_recorded_kwargs_not_the_registered_default():
    agent, env = cropnav_gym.load(REPO / "agents" / "ppo_row_follow")
    default = gym.make(env.spec.id)
    try:
        assert agent.observation_space != default.observation_space
        assert env.spec.kwargs["observation"] == "grid"
        assert env.spec.kwargs["history"] == 2
        assert env.spec.kwargs["scenario"] == {"intervention": {"stuck_window": 5.0}}
    finally:
        default.close()
        env.close()


def test_a_model_zip_and_its_folder_load_the_same_env():
    folder = REPO / "agents" / "ppo_supervisor"
    _, from_folder = cropnav_gym.load(folder)
    _, from_zip = cropnav_gym.load(folder / "model.zip")
    try:
        assert from_folder.spec == from_zip.spec
    finally:
        from_folder.close()
        from_zip.close()


def test_a_trained_run_folder_elsewhere_loads(tmp_path, drive):
    folder = tmp_path / "CropNav-Assist-v0_seed0"
    shutil.copytree(REPO / "agents" / "ppo_assist", folder)
    agent, env = cropnav_gym.load(folder)
    try:
        assert env.spec.id == "CropNav-Assist-v0"
        _run(drive, agent, env, steps=2)
    finally:
        env.close()


def test_the_stack_yaml_loads_from_outside_the_repo(tmp_path, monkeypatch, drive):
    monkeypatch.chdir(tmp_path)
    agent, env = cropnav_gym.load("agents/cropnav.yaml", env_id="CropNav-Serpentine-v0")
    try:
        assert isinstance(agent, CropNavAgent)
        assert env.spec.id == "CropNav-Serpentine-v0"
        _run(drive, agent, env)
    finally:
        env.close()


def test_env_kwargs_override_the_recorded_ones():
    _, env = cropnav_gym.load(REPO / "agents" / "ppo_row_follow", max_episode_steps=7)
    try:
        assert env.spec.max_episode_steps == 7
        assert env.spec.kwargs["observation"] == "grid"
    finally:
        env.close()


def test_a_trained_agent_on_another_id_is_refused():
    with pytest.raises(ConfigError, match="trained on CropNav-Supervisor-v0"):
        cropnav_gym.load(REPO / "agents" / "ppo_supervisor", env_id="CropNav-v0")


def test_the_stack_on_a_learning_task_is_refused():
    with pytest.raises(ConfigError, match="benchmark's ids"):
        cropnav_gym.load(REPO / "agents" / "cropnav.yaml", env_id="CropNav-RowFollow-v0")


def test_a_folder_without_an_agent_says_where_agents_come_from(tmp_path):
    with pytest.raises(FileNotFoundError, match="come with the repository"):
        cropnav_gym.load(tmp_path)


def test_a_config_of_several_recipes_is_refused(tmp_path):
    shutil.copy(REPO / "agents" / "ppo_supervisor" / "model.zip", tmp_path / "model.zip")
    shutil.copy(REPO / "training" / "ppo.yaml", tmp_path / "config.yml")
    with pytest.raises(ConfigError, match="expected one recipe"):
        cropnav_gym.load(tmp_path)


def test_a_trained_agent_without_stable_baselines3_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # its import raises ImportError
    with pytest.raises(UsageError, match=r"needs the rl extra"):
        cropnav_gym.load(REPO / "agents" / "ppo_assist")
