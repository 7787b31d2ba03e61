"""``cropnav train --engine rllib``: a recipe of ``training/`` on RLlib's PPO.

:func:`ppo_config` maps a :class:`~cropnav_gym.rl.recipe.Recipe` onto ``PPOConfig``; the keys
without an RLlib counterpart are refused when set away from what RLlib does anyway
(:data:`REFUSED`), never dropped in silence. :func:`train_rllib` trains in a run folder of
the stable-baselines3 trainer's layout, ``<out>/<recipe>/<env id>_seed<seed>_rllib``:

- ``checkpoint/``: RLlib's checkpoint, replaced atomically (written beside it, then renamed)
  every ``checkpoint_freq`` env steps and at the end; a run goes on from it (resume).
- ``rllib.json`` (:data:`~cropnav_gym.experiments.drivers.RLLIB_RUN_FILE`): env steps and
  iterations done, the recipe's hash, env id and env kwargs
  (what :class:`RLlibPolicy` needs to rebuild the observation).
- ``tensorboard/``: the mean episode return and the env steps per iteration, and each
  evaluation's mean reward and episode length.
- ``evaluations.json``: the stable-baselines3 trainer's file: ``n_eval_episodes`` deterministic
  episodes every ``eval_freq`` env steps (at 0 and at the end too), the first seeded
  ``seed + EVAL_SEED_OFFSET`` and the rest going on from it, as stable-baselines3's
  ``evaluate_policy`` on one seeded env does: the same episodes as an SB3 run of that recipe.
- ``best_module/``: the RLModule of the best evaluation so far (``best_model.zip``'s
  counterpart; ``rllib:<run>/best`` is not a driver yet, the run's ``checkpoint`` is).
- ``episodes.json``: each iteration's mean training-episode return and length at its env
  steps (RLlib reports means per iteration, not each episode), and ``training_curve.png``.

Not done: the imitation phase (refused).
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from cropnav_gym.config import ConfigError
from cropnav_gym.experiments.drivers import RLLIB_RUN_FILE
from cropnav_gym.fileio import write_json_atomic
from cropnav_gym.plotting import plot_training_curve
from cropnav_gym.ray.envs import ENV_NAME, ScaledFlatObservation, register_envs, start_ray
from cropnav_gym.rl.artifacts import History
from cropnav_gym.rl.recipe import (
    EVAL_SEED_OFFSET,
    NetArch,
    Recipe,
    load_recipe,
    recipe_hash,
    resolve_recipe,
)
from cropnav_gym.rl.train import cropnav_ids

logger = logging.getLogger(__name__)

#: Recipe field -> ``PPOConfig.training`` keyword, values as they are.
TRAINING_KEYS = {
    "learning_rate": "lr",
    "batch_size": "minibatch_size",
    "n_epochs": "num_epochs",
    "gamma": "gamma",
    "gae_lambda": "lambda_",
    "clip_range": "clip_param",
    "ent_coef": "entropy_coeff",
    "vf_coef": "vf_loss_coeff",
    "max_grad_norm": "grad_clip",
}
#: Recipe field -> why RLlib cannot take it; refused unless it holds the default given.
REFUSED: dict[str, tuple[Any, str]] = {
    "imitation": (None, "the stack's imitation phase runs on stable-baselines3 only"),
    "log_std_init": (0.0, "RLlib's Gaussian starts at log std 0 (no initial value to set)"),
}
#: ``policy_kwargs.activation_fn`` -> RLlib's ``fcnet_activation``.
ACTIVATIONS = {"tanh": "tanh", "relu": "relu", "elu": "elu"}


@dataclass(frozen=True)
class RunState:
    """What ``rllib.json`` holds."""

    env_steps: int  # [env steps] sampled so far, over all env runners
    iterations: int  # RLlib training iterations so far
    recipe_hash: str
    env_id: str
    env_kwargs: dict[str, Any]
    lidar_encoder: str = "mlp"  # a key of LIDAR_ENCODERS


#: ``lidar_encoder`` -> what reads the observation: RLlib's default MLP over the scaled flat
#: vector, or :class:`~cropnav_gym.ray.modules.LidarConvModule` (a Dict env with ``lidar``).
LIDAR_ENCODERS = ("mlp", "conv1d")


def ppo_config(recipe: Recipe, env_id: str, lidar_encoder: str = "mlp") -> Any:
    """``recipe`` as RLlib's ``PPOConfig`` on ``env_id`` (through :func:`env_creator
    <cropnav_gym.ray.envs.env_creator>`: a Dict observation comes scaled flat).

    ``n_envs`` env runners of one env each collect ``n_steps`` steps per env and update, as the
    stable-baselines3 trainer does (``train_batch_size = n_steps * n_envs``). ``ortho_init``
    has no switch in RLlib, which initialises its own way: documented, not refused.

    ``lidar_encoder="conv1d"`` reads the LiDAR with 1-D convolutions and the other keys with
    the recipe's MLP (:mod:`cropnav_gym.ray.modules`); ``"mlp"`` is RLlib's default module.

    Raises:
        ConfigError: a recipe key that RLlib cannot honour, naming it, or a ``lidar_encoder``
            for an env without a LiDAR key.
    """
    from ray.rllib.algorithms.ppo import PPOConfig

    kwargs = recipe.policy_kwargs
    values = {"imitation": recipe.imitation, "log_std_init": kwargs.log_std_init}
    for key, (default, why) in REFUSED.items():
        if values[key] != default:
            raise ConfigError(f"{env_id}.{key}: not for --engine rllib: {why}")
    if kwargs.activation_fn not in ACTIVATIONS:
        raise ConfigError(
            f"{env_id}.policy_kwargs.activation_fn: RLlib takes {', '.join(ACTIVATIONS)}, got "
            f"{kwargs.activation_fn!r}"
        )
    arch = kwargs.net_arch
    if isinstance(arch, NetArch) and arch.pi != arch.vf:
        raise ConfigError(
            f"{env_id}.policy_kwargs.net_arch: RLlib's default module takes one hidden stack "
            f"for both the policy and the value net, got pi {list(arch.pi)}, vf {list(arch.vf)}"
        )
    hidden = list(arch.pi if isinstance(arch, NetArch) else arch)
    training = {rllib: getattr(recipe, field) for field, rllib in TRAINING_KEYS.items()}
    if lidar_encoder not in LIDAR_ENCODERS:
        raise ConfigError(
            f"lidar_encoder: one of {', '.join(LIDAR_ENCODERS)}, got {lidar_encoder!r}"
        )
    module: dict[str, Any] = {
        "model_config": {
            "fcnet_hiddens": hidden,
            "fcnet_activation": ACTIVATIONS[kwargs.activation_fn],
            "vf_share_layers": False,
        }
    }
    if lidar_encoder == "conv1d":
        from cropnav_gym.ray.modules import lidar_module_spec

        env = gym.make(env_id, **recipe.env_kwargs)
        try:
            module = {"rl_module_spec": lidar_module_spec(env, hiddens=tuple(hidden))}
        except ValueError as error:
            raise ConfigError(f"{env_id}: lidar_encoder conv1d: {error}") from None
        finally:
            env.close()
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"env_id": env_id, **recipe.env_kwargs})
        .env_runners(
            num_env_runners=recipe.n_envs,
            num_envs_per_env_runner=1,
            rollout_fragment_length=recipe.n_steps,
        )
        .training(train_batch_size=recipe.n_steps * recipe.n_envs, **training)
        .rl_module(**module)
        .debugging(seed=recipe.seed)
    )


def run_folder(out_dir: str | Path, recipe_name: str, env_id: str, seed: int) -> Path:
    """``<out_dir>/<recipe_name>/<env_id>_seed<seed>_rllib``, beside the SB3 trainer's."""
    return Path(out_dir) / recipe_name / f"{env_id}_seed{seed}_rllib"


def train_rllib(
    recipe: str | Path,
    env_id: str,
    out_dir: str | Path,
    *,
    timesteps: int | None = None,
    seed: int | None = None,
    n_envs: int | None = None,
    resume: bool = True,
    address: str | None = None,
    ship_package: bool = False,
    lidar_encoder: str = "mlp",
) -> Path:
    """Train ``env_id``'s recipe on RLlib until ``n_timesteps`` env steps; the run folder.

    ``address`` joins a running Ray cluster; None starts Ray here with one CPU per env runner.
    A Ray already up in this process is used as it is. ``ship_package`` uploads this
    ``cropnav_gym`` to the workers (:func:`~cropnav_gym.ray.envs.runtime_env`).

    Raises:
        ConfigError: a bad recipe or one RLlib cannot honour, an unknown id, or a run folder
            of another recipe.
    """
    import ray

    path = resolve_recipe(recipe)
    config = load_recipe(path, env_id, n_timesteps=timesteps, seed=seed, n_envs=n_envs)
    if env_id not in gym.registry:
        raise ConfigError(f"unknown env id {env_id!r}; CropNav ids: {', '.join(cropnav_ids())}")
    digest = recipe_hash(env_id, config)
    if lidar_encoder != "mlp":  # another network: another run, never resumed from an MLP's
        digest = f"{digest}-{lidar_encoder}"
    run = run_folder(out_dir, path.stem, env_id, config.seed)
    ppo = ppo_config(config, env_id, lidar_encoder)
    state = _start(run, digest, resume)
    started = start_ray(config.n_envs, address, ship_package)
    register_envs()
    from torch.utils.tensorboard import SummaryWriter

    algo = ppo.build_algo()
    try:
        if state is not None:
            algo.restore_from_path(str((run / "checkpoint").resolve()))
            logger.info("resuming %s at %d env steps", run, state.env_steps)
        steps, iterations = (0, 0) if state is None else (state.env_steps, state.iterations)
        history = History() if state is None else History.read(run, steps, BEST_MODULE)
        evaluator = _Evaluator(run, env_id, config, digest, history)
        next_checkpoint = (steps // config.checkpoint_freq + 1) * config.checkpoint_freq
        with SummaryWriter(str(run / "tensorboard")) as writer:
            if not history.evaluations:
                evaluator.evaluate(algo.get_module(), steps, writer)
            while steps < config.n_timesteps:
                result = algo.train()
                iterations += 1
                runners = result.get("env_runners", {})
                sampled = int(runners.get("num_env_steps_sampled", 0))
                steps += sampled
                episode_return = float(runners.get("episode_return_mean", math.nan))
                if not math.isnan(episode_return):
                    writer.add_scalar("rollout/ep_rew_mean", episode_return, steps)
                    length = float(runners.get("episode_len_mean", math.nan))
                    history.add_episode(steps, episode_return, 0 if math.isnan(length) else length)
                writer.add_scalar("time/env_steps_per_iteration", sampled, steps)
                logger.info("iteration %d: %d env steps", iterations, steps)
                done = steps >= config.n_timesteps
                if done or steps - evaluator.last >= config.eval_freq:
                    evaluator.evaluate(algo.get_module(), steps, writer)
                if steps >= next_checkpoint or done:
                    write_json_atomic(run / "episodes.json", _episodes_json(history))
                    _checkpoint(
                        algo,
                        run,
                        RunState(
                            steps,
                            iterations,
                            digest,
                            env_id,
                            dict(config.env_kwargs),
                            lidar_encoder,
                        ),
                    )
                    next_checkpoint = (steps // config.checkpoint_freq + 1) * config.checkpoint_freq
        title = f"RLlib PPO on {env_id}, seed {config.seed}"
        label = "training: each iteration's mean episode return (stochastic actions)"
        plot_training_curve(history, title, run / "training_curve.png", label)
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    return run


#: The best evaluation's RLModule, in the run folder.
BEST_MODULE = "best_module"


class _Evaluator:
    """The periodic deterministic evaluations on fixed seeds, written as the stable-baselines3
    trainer writes them (``evaluations.json``), and the best module so far."""

    def __init__(
        self, run: Path, env_id: str, config: Recipe, digest: str, history: History
    ) -> None:
        self.run = run
        self.env_id = env_id
        self.config = config
        self.digest = digest
        self.history = history
        evaluations = history.evaluations
        self.last = evaluations[-1]["timesteps"] if evaluations else 0  # [env steps]

    def evaluate(self, module: Any, steps: int, writer: Any) -> None:
        config = self.config
        seed = config.seed + EVAL_SEED_OFFSET
        rewards, lengths = evaluate_module(
            module, self.env_id, config.env_kwargs, seed=seed, episodes=config.n_eval_episodes
        )
        mean, std = self.history.add_evaluation(steps, rewards, lengths)
        writer.add_scalar("eval/mean_reward", mean, steps)
        writer.add_scalar("eval/mean_ep_length", float(np.mean(lengths)), steps)
        best = self.history.best
        if best is None or mean > best["mean_reward"]:
            _replace_folder(self.run / BEST_MODULE, module.save_to_path)
            self.history.best = {"timesteps": steps, "mean_reward": mean}
        document = self.history.evaluations_json(
            self.env_id, self.digest, config.n_eval_episodes, seed, engine="rllib"
        )
        write_json_atomic(self.run / "evaluations.json", document)
        self.last = steps
        logger.info("evaluation at %d steps: reward %.2f ± %.2f", steps, mean, std)


def evaluate_module(
    module: Any, env_id: str, env_kwargs: dict[str, Any], *, seed: int, episodes: int
) -> tuple[list[float], list[int]]:
    """``episodes`` deterministic episodes of an RLModule on ``env_id``: each episode's return
    and length. The first reset is seeded ``seed``, the later ones go on from its generator."""
    env = gym.make(env_id, **env_kwargs)
    act = _ModuleActor(module, env)
    rewards: list[float] = []
    lengths: list[int] = []
    try:
        for episode in range(episodes):
            observation, _ = env.reset(seed=seed if episode == 0 else None)
            total, length, done = 0.0, 0, False
            while not done:
                observation, reward, terminated, truncated, _ = env.step(act(observation))
                total += float(reward)
                length += 1
                done = terminated or truncated
            rewards.append(total)
            lengths.append(length)
    finally:
        env.close()
    return rewards, lengths


def _episodes_json(history: History) -> dict[str, Any]:
    return {"kind": "the mean of each RLlib iteration's episodes", **history.episodes_json()}


def _replace_folder(path: Path, write: Any) -> None:
    """``write(folder)`` into a fresh folder beside ``path``, then swap it in: an interruption
    leaves the old folder or the new one, not half of one."""
    fresh = path.with_name(path.name + ".tmp")
    old = path.with_name(path.name + ".old")
    for leftover in (fresh, old):
        if leftover.exists():
            shutil.rmtree(leftover)
    write(str(fresh.resolve()))
    if path.exists():
        os.replace(path, old)
    os.replace(fresh, path)
    if old.exists():
        shutil.rmtree(old)


def _start(run: Path, digest: str, resume: bool) -> RunState | None:
    """The state to resume from (None: a fresh run; the folder is emptied unless resuming)."""
    state_file = run / RLLIB_RUN_FILE
    if resume and state_file.is_file() and (run / "checkpoint").is_dir():
        state = RunState(**json.loads(state_file.read_text()))
        if state.recipe_hash != digest:
            raise ConfigError(
                f"{run}: a run of another recipe (hash {state.recipe_hash}, this one {digest}); "
                "pass --no-resume to start over"
            )
        return state
    if run.exists():
        shutil.rmtree(run)
    run.mkdir(parents=True)
    return None


def _checkpoint(algo: Any, run: Path, state: RunState) -> None:
    """Replace ``run/checkpoint`` and ``rllib.json`` so that an interruption leaves the old
    pair or the new checkpoint with the old state (which resumes a little early), never half
    a checkpoint."""
    _replace_folder(run / "checkpoint", algo.save_to_path)
    write_json_atomic(run / RLLIB_RUN_FILE, state.__dict__)


class RLlibPolicy:
    """An RLlib run's policy with stable-baselines3's ``predict`` signature, so that the
    experiment runner drives with it (``rllib:<run folder>``).

    Deterministic actions are the mode: the Gaussian's mean, clipped to the action space, or
    the most likely discrete action. A Dict observation is scaled flat as in training.
    """

    def __init__(self, run: str | Path) -> None:
        from ray.rllib.core.rl_module.rl_module import RLModule

        run = Path(run)
        if not (run / RLLIB_RUN_FILE).is_file():
            raise FileNotFoundError(f"{run}: no {RLLIB_RUN_FILE}, not a cropnav RLlib run folder")
        self.state = RunState(**json.loads((run / RLLIB_RUN_FILE).read_text()))
        module_path = run / "checkpoint" / "learner_group" / "learner" / "rl_module"
        self.module = RLModule.from_checkpoint(str((module_path / "default_policy").resolve()))
        env = gym.make(self.state.env_id, **self.state.env_kwargs)
        self._act = _ModuleActor(self.module, env)
        self.action_space = env.action_space
        env.close()

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        return self._act(observation), None


class _ModuleActor:
    """An RLModule's deterministic action for one observation of ``env``: the Gaussian's mean,
    clipped to the action space, or the most likely discrete action; a Dict observation scaled
    flat as in training."""

    def __init__(self, module: Any, env: gym.Env) -> None:
        import torch

        self.module = module
        self.action_space = env.action_space
        self._torch = torch
        self._scaler = (
            ScaledFlatObservation(env)
            if isinstance(env.observation_space, gym.spaces.Dict)
            else None
        )

    def __call__(self, observation: Any) -> np.ndarray:
        if self._scaler is not None:
            observation = self._scaler.observation(observation)
        obs = self._torch.as_tensor(np.asarray(observation, np.float32)[None])
        with self._torch.no_grad():
            logits = self.module.forward_inference({"obs": obs})["action_dist_inputs"][0]
        logits = logits.numpy()
        if isinstance(self.action_space, gym.spaces.Discrete):
            return np.asarray(int(np.argmax(logits)))
        size = int(np.prod(self.action_space.shape))
        mean = logits[:size].reshape(self.action_space.shape)
        return np.clip(mean, self.action_space.low, self.action_space.high)
