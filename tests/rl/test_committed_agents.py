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
TRAINING = AGENTS.parent / "training"
FOLDERS = sorted(p.parent for p in AGENTS.glob("*/model.zip"))


def test_the_three_learning_tasks_have_a_committed_agent() -> None:
    env_ids = {next(iter(load_yaml(folder / "config.yml"))) for folder in FOLDERS}
    assert {"CropNav-RowFollow-v0", "CropNav-Assist-v0"} <= env_ids
    assert env_ids & {"CropNav-Supervisor-v0", "CropNav-Supervisor-v1"}
    assert env_ids <= set(LEARNING_TASKS)


@pytest.mark.parametrize("folder", FOLDERS, ids=[p.name for p in FOLDERS])
def test_a_committed_agent_loads_and_acts_in_its_env(folder: Path, drive) -> None:
    (env_id,) = load_yaml(folder / "config.yml")
    state = read_state(folder)
    assert state is not None and state.complete and state.env_id == env_id
    # trained to its budget, or stopped on a flat validation curve past its minimum
    if state.plateaued:
        recipe_plateau = load_yaml(folder / "config.yml")[env_id]["plateau"]
        assert state.num_timesteps >= recipe_plateau["min_timesteps"]
    else:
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


def _shipped_hashes(env_id: str, seed: int) -> dict[str, str]:
    """The hash of ``env_id``'s recipe, at ``seed``, in each shipped recipe file that has one."""
    hashes = {}
    for path in sorted(TRAINING.glob("*.yaml")):
        if env_id in load_yaml(path):
            hashes[path.stem] = recipe_hash(env_id, load_recipe(path, env_id, seed=seed))
    return hashes


def test_recipe_hashes_match_the_shipped_recipes() -> None:
    """An agent's state names the recipe it was trained with: one in training/, at its seed;
    a folder named ``<recipe>_..._seed<N>`` by that recipe's."""
    for folder in FOLDERS:
        (env_id,) = load_yaml(folder / "config.yml")
        state = read_state(folder)
        assert state is not None
        hashes = _shipped_hashes(env_id, state.seed)
        assert state.recipe_hash in hashes.values(), folder.name
        if folder.name.endswith(f"_seed{state.seed}"):
            stems = [stem for stem, value in hashes.items() if value == state.recipe_hash]
            assert any(folder.name.startswith(stem + "_") for stem in stems), (folder.name, stems)
