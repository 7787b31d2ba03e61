"""The trained agents committed under agents/: each loads with one call and drives its env."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym
from cropnav_gym.config import load_yaml
from cropnav_gym.envs.tasks import LEARNING_TASKS
from cropnav_gym.experiments.drivers import PolicyDriver
from cropnav_gym.rl.train import load_recipe, read_state, recipe_hash

AGENTS = Path(__file__).resolve().parents[2] / "agents"
FOLDERS = sorted(p.parent for p in AGENTS.glob("ppo_*/model.zip"))


def test_the_three_learning_tasks_have_a_committed_agent() -> None:
    env_ids = {next(iter(load_yaml(folder / "config.yml"))) for folder in FOLDERS}
    assert env_ids == {"CropNav-Supervisor-v0", "CropNav-RowFollow-v0", "CropNav-Assist-v0"}


@pytest.mark.parametrize("folder", FOLDERS, ids=[p.name for p in FOLDERS])
def test_a_committed_agent_loads_and_acts_in_its_env(folder: Path, drive) -> None:
    (env_id,) = load_yaml(folder / "config.yml")
    state = read_state(folder)
    assert state is not None and state.complete and state.env_id == env_id
    assert state.num_timesteps >= state.n_timesteps
    evaluations = json.loads((folder / "evaluations.json").read_text())
    assert evaluations["evaluations"][-1]["timesteps"] == state.num_timesteps
    assert (folder / "training_curve.png").read_bytes().startswith(b"\x89PNG")
    # small enough for the repo: the row follower, 1 732 inputs wide, is 5.8 MB with its Adam state
    assert folder.joinpath("model.zip").stat().st_size < 8_000_000
    recipe = load_yaml(folder / "config.yml")[env_id]
    if recipe.get("imitation"):  # it imitated the stack first: the report is kept beside it
        report = json.loads((folder / "imitation.json").read_text())
        assert report["env_id"] == env_id and report["phases"][0]["phase"] == "expert"

    model, loaded = cropnav_gym.load(folder)  # the env of all its recorded kwargs
    loaded.close()
    env_kwargs = recipe.get("env_kwargs") or {}
    # the observation it was trained with (a row follower's beams, frames, scan range)
    carried = LEARNING_TASKS[env_id].carried_kwargs
    env = gym.make(env_id, **{k: v for k, v in env_kwargs.items() if k in carried})
    try:
        assert model.observation_space == env.observation_space
        assert model.action_space == env.action_space
        episode = drive(env, PolicyDriver(model, folder.name), 3, seed=0)
        assert episode.steps == 3
        for action in episode.actions:
            assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))
    finally:
        env.close()


def test_recipe_hashes_match_the_shipped_recipes() -> None:
    """An agent's state names the recipe it was trained with: the one in training/ppo.yaml."""
    for folder in FOLDERS:
        (env_id,) = load_yaml(folder / "config.yml")
        state = read_state(folder)
        assert state is not None
        assert state.recipe_hash == recipe_hash(env_id, load_recipe("ppo", env_id)), folder.name
