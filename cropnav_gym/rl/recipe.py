"""The recipe: one env id's PPO training settings, read from a recipe file in ``training/``.

A recipe file maps env ids to hyperparameters, rl-baselines3-zoo style (``training/ppo.yaml``,
documented in ``training/README.md``). :func:`load_recipe` reads one entry into a checked
:class:`Recipe`; :func:`recipe_hash` names the run it defines, leaving ``n_timesteps`` out so
that a run can be extended. :mod:`cropnav_gym.rl.train` trains it.

torch is imported inside :meth:`PolicyKwargs.build` alone: importing this module costs nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from cropnav_gym import shipped
from cropnav_gym.config import ConfigError, check_range, from_dict, load_yaml, to_dict
from cropnav_gym.rl.imitation import Imitation
from cropnav_gym.seeds import VALIDATION_SEED_OFFSET, check_training_seeds

#: Where a recipe given by name (``ppo``) is looked for: ``training/`` in the working
#: directory, then the shipped one (the wheel's copy, or the source checkout's).
RECIPE_DIRS = (Path("training"), shipped.folder("training"))

#: The evaluation episodes are seeded from ``seed + EVAL_SEED_OFFSET``, far from the training
#: envs' ``seed + i`` and inside the train split (:mod:`cropnav_gym.seeds`), and the same
#: episodes are replayed at every evaluation.
EVAL_SEED_OFFSET = VALIDATION_SEED_OFFSET

#: ``policy_kwargs.activation_fn`` names -> ``torch.nn`` classes.
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}

#: Recipe fields passed to ``PPO(...)`` as they are.
PPO_KEYS = (
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
)


def _check_layers(name: str, layers: tuple[int, ...]) -> None:
    if not layers or any(width < 1 for width in layers):
        raise ValueError(f"{name}: must be a non-empty list of positive widths, got {list(layers)}")


@dataclass(frozen=True)
class NetArch:
    """Separate hidden layers for the policy (``pi``) and the value function (``vf``)."""

    pi: tuple[int, ...] = (64, 64)  # hidden layer widths [units]
    vf: tuple[int, ...] = (64, 64)  # hidden layer widths [units]

    def __post_init__(self) -> None:
        _check_layers("pi", self.pi)
        _check_layers("vf", self.vf)


@dataclass(frozen=True)
class PolicyKwargs:
    """The networks: stable-baselines3's ``policy_kwargs``."""

    net_arch: tuple[int, ...] | NetArch = (64, 64)  # hidden widths, one such net each for pi, vf
    activation_fn: str = "tanh"  # a key of ACTIVATIONS
    ortho_init: bool = True  # orthogonal weight initialisation
    log_std_init: float = 0.0  # initial log standard deviation of the Gaussian actions

    def __post_init__(self) -> None:
        if isinstance(self.net_arch, tuple):
            _check_layers("net_arch", self.net_arch)
        if self.activation_fn not in ACTIVATIONS:
            raise ValueError(
                f"activation_fn: must be one of {list(ACTIVATIONS)}, got {self.activation_fn!r}"
            )
        check_range("log_std_init", self.log_std_init, -20.0, 2.0)

    def build(self) -> dict[str, Any]:
        """The ``policy_kwargs`` mapping for stable-baselines3 (imports torch)."""
        import torch

        arch = self.net_arch
        return {
            "net_arch": list(arch) if isinstance(arch, tuple) else to_dict(arch),
            "activation_fn": getattr(torch.nn, ACTIVATIONS[self.activation_fn]),
            "ortho_init": self.ortho_init,
            "log_std_init": self.log_std_init,
        }


@dataclass(frozen=True)
class Recipe:
    """One env id's PPO training recipe: an entry of a recipe file.

    The PPO hyperparameters default to stable-baselines3's. ``n_timesteps`` counts env steps
    over all envs together, as ``PPO.num_timesteps`` does.
    """

    n_timesteps: int  # [env steps] training length, over all envs
    policy: Literal["MlpPolicy", "MultiInputPolicy"] = "MlpPolicy"  # MultiInput for Dict obs
    n_envs: int = 1  # parallel envs: SubprocVecEnv when > 1
    seed: int = 0  # torch, numpy and the envs (seed + i); evaluation seed + EVAL_SEED_OFFSET
    learning_rate: float = 3.0e-4  # Adam step size, constant
    n_steps: int = 2048  # [env steps per env] rollout length between updates
    batch_size: int = 64  # [samples] minibatch size
    n_epochs: int = 10  # passes over each rollout
    gamma: float = 0.99  # discount per env step
    gae_lambda: float = 0.95  # GAE λ
    clip_range: float = 0.2  # PPO's ε
    ent_coef: float = 0.0  # entropy bonus weight
    vf_coef: float = 0.5  # value loss weight
    max_grad_norm: float = 0.5  # gradient clipping (L2 norm)
    policy_kwargs: PolicyKwargs = field(default_factory=PolicyKwargs)
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # gym.make(env_id, **env_kwargs)
    eval_freq: int = 10_000  # [env steps] between evaluations
    n_eval_episodes: int = 5  # episodes per evaluation, deterministic actions
    checkpoint_freq: int = 10_000  # [env steps] between checkpoints
    imitation: Imitation | None = None  # imitate the CropNav stack before PPO (rl.imitation)

    def __post_init__(self) -> None:
        for name in ("n_timesteps", "n_envs", "n_epochs", "eval_freq", "n_eval_episodes"):
            check_range(name, getattr(self, name), 1, math.inf)
        check_range("checkpoint_freq", self.checkpoint_freq, 1, math.inf)
        check_range("seed", self.seed, 0, 2**31 - 1)
        imitation = 0 if self.imitation is None else self.imitation.total_episodes
        check_training_seeds(self.seed, self.n_envs, imitation)
        # SB3 normalises advantages over each minibatch: it needs two samples or more.
        check_range("n_steps", self.n_steps, 2, math.inf)
        check_range("batch_size", self.batch_size, 2, math.inf)
        if self.batch_size > self.n_steps * self.n_envs:
            raise ValueError(
                f"batch_size: must be at most a rollout, n_steps * n_envs = "
                f"{self.n_steps * self.n_envs}, got {self.batch_size}"
            )
        check_range("learning_rate", self.learning_rate, 0.0, 1.0, low_open=True)
        check_range("gamma", self.gamma, 0.0, 1.0)
        check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_range("clip_range", self.clip_range, 0.0, 1.0, low_open=True)
        check_range("ent_coef", self.ent_coef, 0.0, 1.0)
        check_range("vf_coef", self.vf_coef, 0.0, math.inf)
        check_range("max_grad_norm", self.max_grad_norm, 0.0, math.inf, low_open=True)


def resolve_recipe(recipe: str | Path) -> Path:
    """The recipe file: ``recipe`` itself, or ``<name>.yaml`` in :data:`RECIPE_DIRS`."""
    path = Path(recipe)
    if path.is_file():
        return path
    if path.suffix == "" and path.parent == Path("."):
        candidates = [
            folder / f"{path.name}{ext}" for folder in RECIPE_DIRS for ext in (".yaml", ".yml")
        ]
        for candidate in candidates:
            if candidate.is_file():
                return candidate
        looked = ", ".join(str(folder / f"{path.name}.yaml") for folder in RECIPE_DIRS)
        raise ConfigError(f"recipe {str(recipe)!r} not found: no such file, nor {looked}")
    raise ConfigError(f"recipe file not found: {str(recipe)!r}")


def load_recipe(recipe: str | Path, env_id: str, **overrides: Any) -> Recipe:
    """``env_id``'s entry of the recipe file, with the ``overrides`` that are not ``None``.

    Raises :class:`ConfigError` naming the file and the key (``CropNav-v0.gamma``) when a key is
    unknown, a value has the wrong type or is out of range, or the env id has no entry.
    """
    path = resolve_recipe(recipe)
    try:
        recipes = load_yaml(path)
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML: {error}") from None
    if env_id not in recipes:
        known = ", ".join(map(str, recipes)) or "none"
        raise ConfigError(f"{path}: no recipe for env id {env_id!r}; it has: {known}")
    entry = recipes[env_id]
    if isinstance(entry, dict):
        entry = {**entry, **{key: value for key, value in overrides.items() if value is not None}}
    try:
        return from_dict(Recipe, entry, env_id)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from None


def recipe_hash(env_id: str, recipe: Recipe) -> str:
    """16 hex digits of sha256 over the env id and the recipe without ``n_timesteps``."""
    identity = {"env_id": env_id, **recipe_identity(recipe)}
    text = json.dumps(identity, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def recipe_identity(recipe: Recipe) -> dict[str, Any]:
    """The recipe's fields that define a run: all but ``n_timesteps``; an unset ``imitation``,
    and an imitation's unset ``dataset``, left out, so that the recipes written before they
    existed keep their hash (and their runs stay resumable)."""
    data = to_dict(recipe)
    del data["n_timesteps"]
    if data["imitation"] is None:
        del data["imitation"]
    elif data["imitation"].get("dataset") is None:
        del data["imitation"]["dataset"]
    return data
