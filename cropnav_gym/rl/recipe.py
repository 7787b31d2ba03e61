"""The recipe: one env id's training settings, read from a recipe file in ``training/``.

A recipe file maps env ids to hyperparameters, rl-baselines3-zoo style (``training/ppo.yaml``,
``training/sac.yaml``, ``training/qrdqn.yaml``, documented in ``training/README.md``). Each
entry is trained by one algorithm, its ``algo`` key (by default the file's stem where that names
one, else ``ppo``): :class:`Recipe` for PPO, :class:`SACRecipe` for SAC, :class:`QRDQNRecipe`
for QR-DQN, each checking its hyperparameters by name. :func:`load_recipe` reads one entry into
the checked recipe of its algorithm; :func:`recipe_hash` names the run it defines, leaving
``n_timesteps`` and the stopping rule (:class:`Plateau`) out so that a run can be extended.
:mod:`cropnav_gym.rl.train` trains it.

torch is imported inside :func:`activation_class` alone (the policies' ``build``): importing this
module costs nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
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

#: The algorithms a recipe entry's ``algo`` names.
ALGOS = ("ppo", "sac", "qrdqn")

#: [transitions] the largest replay buffer: a checkpoint of an off-policy run carries its
#: buffer, and a row follower's grid observation is 1732 floats (two copies a transition).
MAX_BUFFER_SIZE = 200_000
#: [bytes] the largest replay buffer in memory and on disk, checked against the env's spaces
#: when the env is made (:func:`replay_buffer_bytes`).
MAX_BUFFER_BYTES = 2**30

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

#: Recipe fields passed to ``SAC(...)`` as they are.
SAC_KEYS = (
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "batch_size",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "ent_coef",
    "target_update_interval",
)

#: Recipe fields passed to ``QRDQN(...)`` as they are.
QRDQN_KEYS = (
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "batch_size",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "target_update_interval",
    "exploration_fraction",
    "exploration_initial_eps",
    "exploration_final_eps",
    "max_grad_norm",
)


def _check_activation(name: str) -> None:
    if name not in ACTIVATIONS:
        raise ValueError(f"activation_fn: must be one of {list(ACTIVATIONS)}, got {name!r}")


def activation_class(name: str) -> type:
    """The ``torch.nn`` class of an :data:`ACTIVATIONS` name (imports torch)."""
    import torch

    return getattr(torch.nn, ACTIVATIONS[name])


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
        _check_activation(self.activation_fn)
        check_range("log_std_init", self.log_std_init, -20.0, 2.0)

    def build(self) -> dict[str, Any]:
        """The ``policy_kwargs`` mapping for stable-baselines3 (imports torch)."""
        arch = self.net_arch
        return {
            "net_arch": list(arch) if isinstance(arch, tuple) else to_dict(arch),
            "activation_fn": activation_class(self.activation_fn),
            "ortho_init": self.ortho_init,
            "log_std_init": self.log_std_init,
        }


@dataclass(frozen=True)
class CriticArch:
    """Separate hidden layers for SAC's actor (``pi``) and its Q-functions (``qf``)."""

    pi: tuple[int, ...] = (256, 256)  # hidden layer widths [units]
    qf: tuple[int, ...] = (256, 256)  # hidden layer widths [units]

    def __post_init__(self) -> None:
        _check_layers("pi", self.pi)
        _check_layers("qf", self.qf)


@dataclass(frozen=True)
class SACPolicyKwargs:
    """SAC's networks: stable-baselines3's ``policy_kwargs`` for ``SAC``."""

    net_arch: tuple[int, ...] | CriticArch = (256, 256)  # widths, one such net each for pi, qf
    activation_fn: str = "relu"  # a key of ACTIVATIONS
    log_std_init: float = -3.0  # initial log standard deviation of the squashed Gaussian
    n_critics: int = 2  # Q-functions, the smallest of whose values is the target (clipped double Q)

    def __post_init__(self) -> None:
        if isinstance(self.net_arch, tuple):
            _check_layers("net_arch", self.net_arch)
        _check_activation(self.activation_fn)
        check_range("log_std_init", self.log_std_init, -20.0, 2.0)
        check_range("n_critics", self.n_critics, 1, 10)

    def build(self) -> dict[str, Any]:
        """The ``policy_kwargs`` mapping for stable-baselines3's SAC (imports torch)."""
        arch = self.net_arch
        return {
            "net_arch": list(arch) if isinstance(arch, tuple) else to_dict(arch),
            "activation_fn": activation_class(self.activation_fn),
            "log_std_init": self.log_std_init,
            "n_critics": self.n_critics,
        }


@dataclass(frozen=True)
class QRDQNPolicyKwargs:
    """QR-DQN's network: sb3-contrib's ``policy_kwargs`` for ``QRDQN``."""

    net_arch: tuple[int, ...] = (64, 64)  # hidden layer widths of the quantile network [units]
    activation_fn: str = "relu"  # a key of ACTIVATIONS
    n_quantiles: int = 50  # quantiles of each action's return distribution

    def __post_init__(self) -> None:
        _check_layers("net_arch", self.net_arch)
        _check_activation(self.activation_fn)
        check_range("n_quantiles", self.n_quantiles, 1, 1000)

    def build(self) -> dict[str, Any]:
        """The ``policy_kwargs`` mapping for sb3-contrib's QRDQN (imports torch)."""
        return {
            "net_arch": list(self.net_arch),
            "activation_fn": activation_class(self.activation_fn),
            "n_quantiles": self.n_quantiles,
        }


@dataclass(frozen=True)
class Plateau:
    """A recipe's ``plateau`` section: stop once the validation curve has flattened.

    The rule, read after every evaluation (the mean return of its ``n_eval_episodes``): once
    the run has reached ``min_timesteps`` and holds at least ``2 * window`` evaluations, the
    curve has flattened when the mean of the last ``window`` evaluations exceeds the mean of the
    ``window`` before them by at most ``tolerance`` times the curve's whole range so far
    (its highest evaluation less its lowest; a curve without range has flattened). It is
    scale-free, so one rule serves tasks whose returns differ by orders of magnitude, and it is
    computed from ``evaluations.json`` alone, so a resumed run reads it as the interrupted one
    would have. ``n_timesteps`` stays the cap: a curve that still rises trains on to it.
    """

    min_timesteps: int  # [env steps] the budget trained in any case
    window: int = 5  # evaluations in each of the two windows compared
    tolerance: float = 0.05  # the last window's largest gain [share of the curve's range]

    def __post_init__(self) -> None:
        check_range("min_timesteps", self.min_timesteps, 1, math.inf)
        check_range("window", self.window, 1, math.inf)
        check_range("tolerance", self.tolerance, 0.0, 1.0)

    def reached(self, evaluations: Sequence[Mapping[str, Any]]) -> bool:
        """Whether the curve of ``evaluations`` (``evaluations.json``'s records, in order)
        has flattened by the rule above."""
        if not evaluations or evaluations[-1]["timesteps"] < self.min_timesteps:
            return False
        means = [float(e["mean_reward"]) for e in evaluations]
        if len(means) < 2 * self.window:
            return False
        last = sum(means[-self.window :]) / self.window
        before = sum(means[-2 * self.window : -self.window]) / self.window
        return last - before <= self.tolerance * (max(means) - min(means))


@dataclass(frozen=True)
class RunRecipe:
    """What every algorithm's recipe holds: the run's length, envs, seed and schedule.

    ``n_timesteps`` counts env steps over all envs together, as ``num_timesteps`` does.
    """

    n_timesteps: int  # [env steps] training length, over all envs
    policy: Literal["MlpPolicy", "MultiInputPolicy"] = "MlpPolicy"  # MultiInput for Dict obs
    n_envs: int = 1  # parallel envs: SubprocVecEnv when > 1
    seed: int = 0  # torch, numpy and the envs (seed + i); evaluation seed + EVAL_SEED_OFFSET
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # gym.make(env_id, **env_kwargs)
    eval_freq: int = 10_000  # [env steps] between evaluations
    n_eval_episodes: int = 5  # episodes per evaluation, deterministic actions
    checkpoint_freq: int = 10_000  # [env steps] between checkpoints
    imitation: Imitation | None = None  # imitate the CropNav stack first (rl.imitation)
    plateau: Plateau | None = None  # stop before n_timesteps once the curve has flattened

    def __post_init__(self) -> None:
        for name in ("n_timesteps", "n_envs", "eval_freq", "n_eval_episodes"):
            check_range(name, getattr(self, name), 1, math.inf)
        check_range("checkpoint_freq", self.checkpoint_freq, 1, math.inf)
        check_range("seed", self.seed, 0, 2**31 - 1)
        imitation = 0 if self.imitation is None else self.imitation.total_episodes
        check_training_seeds(self.seed, self.n_envs, imitation)


@dataclass(frozen=True)
class Recipe(RunRecipe):
    """One env id's PPO training recipe: an entry of a recipe file.

    The PPO hyperparameters default to stable-baselines3's. ``critic_warmup`` and ``bc_coef``
    are remedies for a PPO phase that undoes its imitation. ``critic_warmup``: for that many
    updates the actor stays as imitated and only the value function learns, from the imitated
    policy's own rollouts, so that the actor's first steps follow advantages of a critic fitted
    to it. ``bc_coef``: after each PPO update, one pass over the rollout's observations pulls
    the policy's mean action towards the imitated policy's, gradient steps on their squared
    distance of ``learning_rate`` times ``bc_coef * bc_decay ** (k - 1)`` after update k
    (:meth:`bc_weight`).
    """

    algo: Literal["ppo"] = "ppo"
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
    critic_warmup: int = 0  # [PPO updates] first updates with the actor frozen (value only)
    bc_coef: float = 0.0  # weight of the pull towards the imitated policy after update 1
    # (its gradient steps are learning_rate * weight)
    bc_decay: float = 1.0  # the weight's factor from one update to the next

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("n_epochs", self.n_epochs, 1, math.inf)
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
        check_range("critic_warmup", self.critic_warmup, 0, math.inf)
        check_range("bc_coef", self.bc_coef, 0.0, math.inf)
        check_range("bc_decay", self.bc_decay, 0.0, 1.0, low_open=True)
        if self.bc_coef > 0 and self.imitation is None:
            raise ValueError(
                "bc_coef: pulls the policy towards the imitated one, which needs an imitation "
                "section"
            )

    def bc_weight(self, update: int) -> float:
        """The weight of the pull towards the imitated policy after update ``update`` (from 1)."""
        return self.bc_coef * self.bc_decay ** (update - 1)

    @property
    def rollout(self) -> int:
        """[env steps] between two updates, over all envs: where evaluations can happen."""
        return self.n_steps * self.n_envs


def _check_off_policy(recipe: SACRecipe | QRDQNRecipe) -> None:
    """The replay and update settings SAC and QR-DQN share."""
    check_range("learning_rate", recipe.learning_rate, 0.0, 1.0, low_open=True)
    check_range("buffer_size", recipe.buffer_size, 1, MAX_BUFFER_SIZE)
    check_range("learning_starts", recipe.learning_starts, 0, math.inf)
    check_range("batch_size", recipe.batch_size, 1, recipe.buffer_size)
    check_range("tau", recipe.tau, 0.0, 1.0, low_open=True)
    check_range("gamma", recipe.gamma, 0.0, 1.0)
    check_range("train_freq", recipe.train_freq, 1, math.inf)
    check_range("gradient_steps", recipe.gradient_steps, 1, math.inf)
    check_range("target_update_interval", recipe.target_update_interval, 1, math.inf)


@dataclass(frozen=True)
class SACRecipe(RunRecipe):
    """One env id's SAC recipe (Box actions): an entry of a recipe file such as ``sac.yaml``.

    The hyperparameters default to stable-baselines3's, but for ``buffer_size`` (capped at
    :data:`MAX_BUFFER_SIZE`: a checkpoint carries its replay buffer). With an ``imitation``
    section every transition of the imitation's episodes (the stack's, with DART noise, and the
    DAgger rounds') goes into the replay buffer before the first step, and with ``bc_init``
    the actor's mean action starts fitted to the stack's labels and the critics to the
    episodes' discounted returns.
    """

    algo: Literal["sac"] = "sac"
    learning_rate: float = 3.0e-4  # Adam step size, constant, of the actor, critics and α
    buffer_size: int = 100_000  # [transitions] replay buffer capacity
    learning_starts: int = 100  # [env steps] random actions before the first update
    batch_size: int = 256  # [samples] minibatch size
    tau: float = 0.005  # Polyak coefficient of the target critics
    gamma: float = 0.99  # discount per env step
    train_freq: int = 1  # [env steps per env] between updates
    gradient_steps: int = 1  # gradient steps per update
    ent_coef: float | Literal["auto"] = "auto"  # entropy weight α: fixed, or learnt ("auto")
    target_update_interval: int = 1  # [gradient steps] between target critic updates
    policy_kwargs: SACPolicyKwargs = field(default_factory=SACPolicyKwargs)
    bc_init: bool = True  # with imitation: start the actor and critics from its fits

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_off_policy(self)
        if self.ent_coef != "auto":
            check_range("ent_coef", self.ent_coef, 0.0, math.inf, low_open=True)

    @property
    def rollout(self) -> int:
        """[env steps] between two updates, over all envs: where evaluations can happen."""
        return self.train_freq * self.n_envs


@dataclass(frozen=True)
class QRDQNRecipe(RunRecipe):
    """One env id's QR-DQN recipe (discrete actions): an entry of a file such as ``qrdqn.yaml``.

    The hyperparameters default to sb3-contrib's, but for ``buffer_size`` (capped, as SAC's)
    and ``max_grad_norm`` (DQN's 10 instead of none).
    """

    algo: Literal["qrdqn"] = "qrdqn"
    learning_rate: float = 5.0e-5  # Adam step size, constant
    buffer_size: int = 100_000  # [transitions] replay buffer capacity
    learning_starts: int = 100  # [env steps] random actions before the first update
    batch_size: int = 32  # [samples] minibatch size
    tau: float = 1.0  # target network update coefficient (1: a hard copy)
    gamma: float = 0.99  # discount per env step
    train_freq: int = 4  # [env steps per env] between updates
    gradient_steps: int = 1  # gradient steps per update
    target_update_interval: int = 10_000  # [env steps] between target network updates
    exploration_fraction: float = 0.005  # share of n_timesteps over which ε falls
    exploration_initial_eps: float = 1.0  # ε of the ε-greedy actions at the start
    exploration_final_eps: float = 0.01  # and after exploration_fraction
    max_grad_norm: float = 10.0  # gradient clipping (L2 norm)
    policy_kwargs: QRDQNPolicyKwargs = field(default_factory=QRDQNPolicyKwargs)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.imitation is not None:
            raise ValueError(
                "imitation: imitates the stack's wheel commands (Box actions); QR-DQN's are "
                "discrete"
            )
        _check_off_policy(self)
        check_range("exploration_fraction", self.exploration_fraction, 0.0, 1.0)
        check_range("exploration_initial_eps", self.exploration_initial_eps, 0.0, 1.0)
        check_range("exploration_final_eps", self.exploration_final_eps, 0.0, 1.0)
        if self.exploration_final_eps > self.exploration_initial_eps:
            raise ValueError(
                "exploration_final_eps: must be at most exploration_initial_eps "
                f"({self.exploration_initial_eps}), got {self.exploration_final_eps}"
            )
        check_range("max_grad_norm", self.max_grad_norm, 0.0, math.inf, low_open=True)

    @property
    def rollout(self) -> int:
        """[env steps] between two updates, over all envs: where evaluations can happen."""
        return self.train_freq * self.n_envs


#: Any algorithm's recipe.
AnyRecipe = Recipe | SACRecipe | QRDQNRecipe
#: Each algorithm's recipe type, by the ``algo`` that names it.
RECIPES: dict[str, type[AnyRecipe]] = {"ppo": Recipe, "sac": SACRecipe, "qrdqn": QRDQNRecipe}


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


def load_recipe(recipe: str | Path, env_id: str, **overrides: Any) -> AnyRecipe:
    """``env_id``'s entry of the recipe file, with the ``overrides`` that are not ``None``.

    The entry's ``algo`` (default: the file's stem where it names an algorithm of
    :data:`ALGOS`, else ``ppo``) picks the recipe type (:data:`RECIPES`), which checks every
    key by name.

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
    algo = "ppo"
    if isinstance(entry, dict):
        entry = {**entry, **{key: value for key, value in overrides.items() if value is not None}}
        algo = entry.get("algo", path.stem if path.stem in ALGOS else "ppo")
        if algo not in RECIPES:
            raise ConfigError(
                f"{path}: {env_id}.algo: must be one of {list(RECIPES)}, got {algo!r}"
            )
        entry.setdefault("algo", algo)
    try:
        return from_dict(RECIPES[algo], entry, env_id)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from None


def recipe_hash(env_id: str, recipe: AnyRecipe) -> str:
    """16 hex digits of sha256 over the env id and the recipe without ``n_timesteps`` and
    ``plateau`` (when to stop)."""
    identity = {"env_id": env_id, **recipe_identity(recipe)}
    text = json.dumps(identity, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def recipe_identity(recipe: AnyRecipe) -> dict[str, Any]:
    """The recipe's fields that define a run: all but ``n_timesteps`` and ``plateau``, which say
    only when it stops (a run can be extended, or given a stopping rule); an unset ``imitation``,
    an imitation's unset ``dataset``, and a PPO recipe's ``algo`` and unset ``critic_warmup``,
    ``bc_coef`` and ``bc_decay`` left out, so that the recipes written before they existed keep
    their hash (and their runs stay resumable)."""
    data = to_dict(recipe)
    del data["n_timesteps"], data["plateau"]
    if data["algo"] == "ppo":
        del data["algo"]
        if data["critic_warmup"] == 0:
            del data["critic_warmup"]
        if data["bc_coef"] == 0 and data["bc_decay"] == 1:
            del data["bc_coef"], data["bc_decay"]
    if data["imitation"] is None:
        del data["imitation"]
    elif data["imitation"].get("dataset") is None:
        del data["imitation"]["dataset"]
    return data
