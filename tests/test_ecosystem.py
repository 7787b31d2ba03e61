"""docs/integrations.md: the clients it lists as working, and what it says of rl-baselines3-zoo
(the recipes are zoo-style, not zoo configs)."""

from __future__ import annotations

import inspect
from pathlib import Path

import gymnasium as gym
import numpy as np

from cropnav_gym.config import load_yaml

REPO = Path(__file__).resolve().parents[1]

#: The recipe keys rl_zoo3.train consumes itself before it calls ``PPO(env=..., seed=...,
#: **the rest)`` (rl_zoo3 2.9 ``ExperimentManager._preprocess_hyperparams``).
ZOO_KEYS = {
    "n_timesteps", "n_envs", "env_kwargs", "policy_kwargs", "normalize", "monitor_kwargs",
    "frame_stack", "env_wrapper", "vec_env_wrapper", "callback",
}  # fmt: skip


def _section(title: str) -> str:
    text = (REPO / "docs" / "integrations.md").read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def test_the_readme_names_every_recipe_key_that_stops_the_zoo():
    """The zoo passes what it does not consume to PPO(), and passes seed itself: each recipe key
    PPO does not take, and seed, is named in the integrations page's explanation."""
    from stable_baselines3 import PPO

    accepted = set(inspect.signature(PPO.__init__).parameters)
    section = _section("rl-baselines3-zoo")
    stopping = {"seed"}
    activations = []
    for env_id, recipe in load_yaml(REPO / "training" / "ppo.yaml").items():
        assert "seed" in recipe, env_id
        stopping |= set(recipe) - ZOO_KEYS - accepted
        activations.append((recipe.get("policy_kwargs") or {}).get("activation_fn"))
    assert stopping >= {"seed", "imitation", "eval_freq", "checkpoint_freq"}
    # the zoo evaluates policy_kwargs only when the whole of it is a string of Python
    assert "tanh" in activations
    missing = [key for key in sorted(stopping) if f"`{key}`" not in section]
    assert not missing, f"docs/integrations.md's zoo section misses {missing}"
    assert "`policy_kwargs.activation_fn`" in section


def test_sb3_contribs_recurrent_ppo_learns_and_acts_on_a_learning_task():
    import sb3_contrib

    env = gym.make("CropNav-RowFollow-v0", max_episode_steps=20)
    try:
        model = sb3_contrib.RecurrentPPO(
            "MlpLstmPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu"
        )
        model.learn(32)
        observation, _ = env.reset(seed=0)
        state, start = None, np.ones((1,), dtype=bool)
        for _ in range(3):
            action, state = model.predict(
                observation, state=state, episode_start=start, deterministic=True
            )
            assert action in env.action_space
            observation, *_ = env.step(action)
            start = np.zeros((1,), dtype=bool)
    finally:
        env.close()
