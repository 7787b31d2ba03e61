"""Imitation of the CropNav stack before PPO: the fit, DAgger's drivers, seeding, errors."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from cropnav_gym.config import ConfigError
from cropnav_gym.rl.imitation import Imitation, imitate
from cropnav_gym.stack.agent import CropNavAgent

ENV_ID = "CropNav-RowFollow-v0"
#: 4 s episodes: the robot drives from 1 m before the rows into them.
ENV_KWARGS: dict[str, Any] = {"max_episode_steps": 40, "scan_range": 3.0}
TINY = Imitation(
    episodes=3,
    action_noise=0.1,
    rounds=(1.0,),
    round_episodes=1,
    epochs=40,
    round_epochs=10,
    value_epochs=40,
    learning_rate=3.0e-3,
    batch_size=32,
)


def fresh_model(seed: int = 0) -> PPO:
    env = gym.make(ENV_ID, **ENV_KWARGS)
    return PPO("MlpPolicy", env, policy_kwargs={"net_arch": [32, 32]}, seed=seed, device="cpu")


def stack_episode(drive, seed: int) -> Any:
    """The stack's episode on ``seed`` (a seed the imitation never saw): it reads the base env's
    observation (the task's own is what the policy reads)."""
    env = gym.make(ENV_ID, **ENV_KWARGS)
    episode = drive(
        env, CropNavAgent(), seed=seed, observe=lambda env, _: env.unwrapped.raw_observation
    )
    env.close()
    assert episode.done
    return episode


def disagreement(model: PPO, episode: Any) -> float:
    """Mean squared difference of the policy's and the stack's actions along ``episode``, an
    episode the stack drove."""
    errors = [
        float(np.sum((model.predict(observation, deterministic=True)[0] - label) ** 2))
        for observation, label in zip(episode.observations[:-1], episode.actions, strict=True)
    ]
    return float(np.mean(errors))


@pytest.fixture(scope="module")
def imitated() -> tuple[PPO, dict[str, Any]]:
    model = fresh_model()
    return model, imitate(model, ENV_ID, ENV_KWARGS, TINY, seed=0)


def test_the_fit_brings_the_policy_to_the_stack(imitated, drive):
    model, report = imitated
    expert, dagger = report["phases"]
    assert expert["policy_loss"] < 0.5 * expert["policy_loss_before"]
    # on states it has not seen, the imitation acts far more like the stack than before it,
    # over a few episodes: in one (seed 7) a float fix starts the stack's estimate 0.4 m off
    # the lane and it backs up to its first waypoint, half a metre ahead, a start that the
    # imitation's three expert episodes hardly show, and that an untrained policy's near-zero
    # actions happen to match closely
    unseen = [stack_episode(drive, seed) for seed in range(7, 11)]
    imitated_error = np.mean([disagreement(model, episode) for episode in unseen])
    fresh = fresh_model()
    assert imitated_error < 0.5 * np.mean([disagreement(fresh, episode) for episode in unseen])
    assert report["value_loss"] < 0.5 * report["value_loss_before"]
    assert report["samples"] == expert["steps"] + dagger["steps"] == 4 * 40


def test_the_stack_drives_the_expert_phase_and_the_policy_its_rounds(imitated):
    _, report = imitated
    expert, dagger = report["phases"]
    assert (expert["phase"], expert["episodes"], expert["policy_episodes"]) == ("expert", 3, 0)
    assert expert["policy_completed"] is None
    assert (dagger["phase"], dagger["episodes"], dagger["policy_episodes"]) == ("dagger 1", 1, 1)


def test_same_seed_same_policy():
    tiny = Imitation(episodes=1, rounds=(1.0,), round_episodes=1, epochs=2, round_epochs=1)
    models = [fresh_model(seed) for seed in (3, 3, 4)]
    for model, seed in zip(models, (3, 3, 4), strict=True):
        imitate(model, ENV_ID, ENV_KWARGS, tiny, seed=seed)
    first, again, other = ([p.detach().clone() for p in m.policy.parameters()] for m in models)
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, other, strict=True))


def test_an_env_without_the_base_observation_is_refused():
    model = fresh_model()
    with pytest.raises(ConfigError, match="raw_observation"):
        imitate(model, "CropNav-Assist-v0", {}, TINY, seed=0)


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"episodes": 0}, "episodes"),
        ({"action_noise": 1.5}, "action_noise"),
        ({"rounds": (0.5, 1.2)}, r"rounds\[1\]"),
        ({"round_epochs": -1}, "round_epochs"),
        ({"learning_rate": 0.0}, "learning_rate"),
    ],
)
def test_bad_settings_are_named(changes, name):
    with pytest.raises(ValueError, match=name):
        Imitation(**changes)


def _dataset(monkeypatch, tmp_path, split: str = "train", env_kwargs=None, name: str = "v0"):
    """A two-episode dataset of the stack's row follower on the task (datasets.collect)."""
    from cropnav_gym.datasets.collection import collect, plan

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    kwargs = {"scan_range": 3.0} if env_kwargs is None else env_kwargs
    collection = plan(
        "row-follower",
        ENV_ID,
        2,
        split=split,
        dataset_id=f"cropnav/rowfollow/row-follower-{name}",
        max_episode_steps=40,
        env_kwargs=kwargs,
    )
    return collection, collect(collection, progress=False)


def test_the_expert_phase_can_come_from_a_minari_dataset(monkeypatch, tmp_path):
    collection, dataset = _dataset(monkeypatch, tmp_path)
    from_data = Imitation(
        episodes=2,
        rounds=(),
        epochs=20,
        value_epochs=5,
        batch_size=32,
        dataset=collection.dataset_id,
    )
    model = fresh_model()
    report = imitate(model, ENV_ID, ENV_KWARGS, from_data, seed=0)
    expert = report["phases"][0]
    assert (expert["phase"], expert["episodes"]) == ("expert", 2)
    assert expert["steps"] == report["samples"] == dataset.total_steps  # nothing driven here
    assert expert["policy_loss"] < expert["policy_loss_before"]
    # the labels were the recorded actions: the policy now acts as the stack did there
    episode = next(dataset.iterate_episodes())
    actions, _ = model.predict(episode.observations[:-1], deterministic=True)
    assert np.mean((actions - episode.actions) ** 2) < np.mean(episode.actions**2)


def test_a_dataset_that_does_not_fit_the_recipe_is_refused(monkeypatch, tmp_path):
    collection, _ = _dataset(monkeypatch, tmp_path, split="eval", name="v0")
    refused = Imitation(episodes=2, rounds=(), dataset=collection.dataset_id)
    with pytest.raises(ConfigError, match="outside the train split"):
        imitate(fresh_model(), ENV_ID, ENV_KWARGS, refused, seed=0)
    other, _ = _dataset(monkeypatch, tmp_path, env_kwargs={"scan_range": 4.0}, name="v1")
    with pytest.raises(ConfigError, match="observations would not be the policy's"):
        imitate(fresh_model(), ENV_ID, ENV_KWARGS, Imitation(dataset=other.dataset_id), seed=0)
    with pytest.raises(ConfigError, match=r"2 episodes, .* imitation\.episodes = 3"):
        imitate(
            fresh_model(),
            ENV_ID,
            {"scan_range": 4.0, "max_episode_steps": 40},
            Imitation(episodes=3, rounds=(), dataset=other.dataset_id),
            seed=0,
        )
    with pytest.raises(ConfigError, match="no such local dataset"):
        imitate(fresh_model(), ENV_ID, ENV_KWARGS, Imitation(dataset="cropnav/none/x-v0"), seed=0)


def test_a_dataset_is_part_of_the_recipes_identity_and_no_dataset_is_not():
    import dataclasses

    from cropnav_gym.rl.recipe import load_recipe, recipe_hash, recipe_identity

    recipe = load_recipe("ppo", ENV_ID)
    assert "dataset" not in recipe_identity(recipe)["imitation"]  # the committed runs' hash
    with_data = dataclasses.replace(
        recipe, imitation=dataclasses.replace(recipe.imitation, dataset="cropnav/rowfollow/x-v0")
    )
    assert recipe_hash(ENV_ID, with_data) != recipe_hash(ENV_ID, recipe)
