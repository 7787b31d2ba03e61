"""The algorithms a recipe can train, one :class:`Algorithm` each, by the ``algo`` that names it.

PPO (stable-baselines3) on every task; SAC (stable-baselines3) for the Box tasks, whose
actions are wheel commands or residuals; QR-DQN (sb3-contrib) for the supervisor's discrete
mode choice. QR-DQN rather than RecurrentPPO for the supervisor: its features
(``CropNav-Supervisor-v1``) carry what the hold rule and the failure detector read over time
(time since the row was seen, time in the mode, μ̂'s recent minimum), so a memoryless policy
can express the rules, and a replay buffer reuses each decision of the slowest env many times;
a recurrent policy would also need its hidden state carried by every driver of the experiment
runner. Each entry says how to build and load the model, which recipe fields go to its
constructor, and what tells its saved zips apart from another algorithm's.

stable-baselines3, sb3-contrib and torch are imported inside the methods: importing this
module costs nothing.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from cropnav_gym.rl.recipe import PPO_KEYS, QRDQN_KEYS, SAC_KEYS


@dataclass(frozen=True)
class Algorithm:
    """One trainable algorithm: its model class, its recipe keys, its checkpoints."""

    name: str  # the recipe's ``algo``, the checkpoints' prefix, the zoo's --algo
    title: str  # how curves, logs and tables name it
    model_class: str  # "module:Class" of the stable-baselines3 model
    policy_base: str  # "module:Class" every policy of its models derives from
    keys: tuple[str, ...]  # recipe fields passed to the model's constructor as they are
    only_keys: tuple[str, ...]  # saved-data keys that another algorithm's zip lacks
    checked: tuple[str, ...]  # settings a checkpoint must share with the recipe to resume
    off_policy: bool  # learns from a replay buffer, which its checkpoints carry
    action_space: type[gym.Space]  # the kind of action space it acts in

    def model(self) -> Any:
        """The model class (imports stable-baselines3 or sb3-contrib)."""
        return _attribute(self.model_class)

    def policy(self) -> type:
        """The policy base class of its models."""
        return _attribute(self.policy_base)

    def setting(self, model: Any, key: str) -> Any:
        """The value of the recipe setting ``key`` in a loaded ``model``."""
        value = getattr(model, key)
        return value.frequency if key == "train_freq" else value

    def holds(self, data: dict[str, Any]) -> bool:
        """Whether a model zip's saved ``data`` is of this algorithm."""
        policy_class = data.get("policy_class")
        return (
            all(key in data for key in self.only_keys)
            and isinstance(policy_class, type)
            and issubclass(policy_class, self.policy())
        )


def _attribute(spec: str) -> Any:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


#: The settings an off-policy checkpoint must share with its recipe to be resumed.
OFF_POLICY_CHECKED = (
    "batch_size",
    "buffer_size",
    "gamma",
    "tau",
    "train_freq",
    "gradient_steps",
    "n_envs",
)

#: Every algorithm, by name (the order of :data:`cropnav_gym.rl.recipe.ALGOS`).
ALGORITHMS: dict[str, Algorithm] = {
    "ppo": Algorithm(
        name="ppo",
        title="PPO",
        model_class="stable_baselines3:PPO",
        policy_base="stable_baselines3.common.policies:ActorCriticPolicy",
        keys=PPO_KEYS,
        # what a PPO zip holds and an A2C one, of the same policy class, does not
        only_keys=("batch_size", "n_epochs", "clip_range"),
        checked=("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "n_envs"),
        off_policy=False,
        action_space=gym.Space,
    ),
    "sac": Algorithm(
        name="sac",
        title="SAC",
        model_class="stable_baselines3:SAC",
        policy_base="stable_baselines3.sac.policies:SACPolicy",
        keys=SAC_KEYS,
        only_keys=("target_entropy",),
        checked=OFF_POLICY_CHECKED,
        off_policy=True,
        action_space=gym.spaces.Box,
    ),
    "qrdqn": Algorithm(
        name="qrdqn",
        title="QR-DQN",
        model_class="sb3_contrib:QRDQN",
        policy_base="sb3_contrib.qrdqn.policies:QRDQNPolicy",
        keys=QRDQN_KEYS,
        only_keys=("exploration_final_eps",),
        checked=OFF_POLICY_CHECKED,
        off_policy=True,
        action_space=gym.spaces.Discrete,
    ),
}


def algorithm_of(data: dict[str, Any]) -> Algorithm | None:
    """The algorithm whose zip holds the saved ``data``, or None."""
    return next((algo for algo in ALGORITHMS.values() if algo.holds(data)), None)


__all__ = ["ALGORITHMS", "Algorithm", "algorithm_of"]
