"""Train stable-baselines3 agents (PPO, SAC, QR-DQN) from the recipes in ``training/``.

:func:`train` trains one env id's recipe (:mod:`cropnav_gym.rl.recipe`) with the algorithm it
names (:mod:`cropnav_gym.rl.algorithms`) into a run folder whose files, resume and damage
checks :mod:`cropnav_gym.rl.artifacts` describes; the training curve is drawn by
:func:`cropnav_gym.plotting.plot_training_curve` and ``cropnav train`` is the command line's
(:mod:`cropnav_gym.cli`). Evaluations and checkpoints happen at rollout boundaries, right after
an update, so their timesteps are multiples of the recipe's ``rollout`` (``n_steps * n_envs``
for PPO, ``train_freq * n_envs`` off-policy); so is the final count, the first such multiple at
or above ``n_timesteps``, unless the recipe's ``plateau`` rule
(:class:`~cropnav_gym.rl.recipe.Plateau`) finds the validation curve flat at an evaluation
before it: the run then ends there, its final model the policy that evaluation scored. An
off-policy checkpoint carries its replay buffer, so that a resumed SAC or QR-DQN run goes on
learning from what it had collected.

Three remedies for an RL phase that falls below the imitation it starts from are recipe
options: PPO's ``critic_warmup`` (the actor frozen for the first updates, while the value
function learns the imitated policy's returns), PPO's ``bc_coef`` and ``bc_decay`` (after each
update a decaying pull of the policy's mean action towards the imitated policy's, on the
rollout's observations, gradient steps of ``learning_rate`` times the weight:
:func:`pull_towards`) and SAC's ``imitation`` (the imitation's episodes
in the replay buffer before the first step, the actor and critics fitted to them with
``bc_init``).

The recipe's and the run folder's names are re-exported here (``from cropnav_gym.rl.train
import Recipe, load_recipe, train``), as users have imported them from this module; a trained
agent is loaded with :func:`cropnav_gym.load`.

stable-baselines3 and torch are imported inside the functions: importing this module, as the
``cropnav`` parser does, costs nothing.
"""

from __future__ import annotations

import logging
import time
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from cropnav_gym.config import ConfigError, to_dict
from cropnav_gym.errors import RunFileError
from cropnav_gym.fileio import write_json_atomic
from cropnav_gym.plotting import plot_training_curve
from cropnav_gym.rl.algorithms import ALGORITHMS, Algorithm
from cropnav_gym.rl.artifacts import (
    RUN_FILES,
    RUN_FOLDERS,
    History,
    RunState,
    buffer_path,
    check_same_recipe,
    clear_run,
    newest_usable_checkpoint,
    prune_buffers,
    read_state,
    resume_state,
    run_folder,
    save_model,
    save_replay_buffer,
    versions,
    write_config,
)
from cropnav_gym.rl.imitation import Episode, imitate, mean_action, prefill_replay_buffer
from cropnav_gym.rl.recipe import (
    ACTIVATIONS,
    EVAL_SEED_OFFSET,
    MAX_BUFFER_BYTES,
    PPO_KEYS,
    RECIPE_DIRS,
    AnyRecipe,
    NetArch,
    PolicyKwargs,
    Recipe,
    load_recipe,
    recipe_hash,
    resolve_recipe,
)

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

__all__ = [
    "ACTIVATIONS",
    "EVAL_SEED_OFFSET",
    "PPO_KEYS",
    "RECIPE_DIRS",
    "RUN_FILES",
    "RUN_FOLDERS",
    "History",
    "NetArch",
    "PolicyKwargs",
    "Recipe",
    "RunState",
    "clear_run",
    "cropnav_ids",
    "load_recipe",
    "make_vec_env",
    "pull_towards",
    "read_state",
    "recipe_hash",
    "replay_buffer_bytes",
    "resolve_recipe",
    "run_folder",
    "save_model",
    "segment_seed",
    "set_actor_frozen",
    "train",
]

logger = logging.getLogger(__name__)

#: [s] how often training logs the steps reached when it shows no bar (not on a terminal).
PROGRESS_INTERVAL = 30.0


def train(
    recipe: str | Path,
    env_id: str,
    out_dir: str | Path,
    *,
    timesteps: int | None = None,
    seed: int | None = None,
    resume: bool = True,
    n_envs: int | None = None,
    callback: BaseCallback | None = None,
    torch_threads: int = 1,
    progress: bool | None = None,
) -> Path:
    """Train ``env_id``'s recipe from ``recipe`` (a file, or a name in ``training/``), with
    the algorithm the recipe names.

    Args:
        recipe: the recipe file, or its stem (``"ppo"``, ``"sac"``, ``"qrdqn"``) in
            :data:`RECIPE_DIRS`.
        env_id: the registered env id, also the recipe file's key.
        out_dir: parent of the run folder (see :func:`run_folder`).
        timesteps: overrides ``n_timesteps`` [env steps], the total to reach, not more steps.
        seed: overrides ``seed``.
        resume: go on from the run folder's checkpoint if it holds one of the same recipe;
            ``False`` deletes the previous run's files first.
        n_envs: overrides ``n_envs``.
        callback: an extra stable-baselines3 callback for ``learn``.
        torch_threads: torch's intra-op threads in this process (``torch.set_num_threads``).
            One by default: the policies are small MLPs, the env workers want the other
            cores, and two trainings side by side with torch's default (a thread per core,
            spinning while they wait) ran at a tenth of their speed.
        progress: a tqdm bar over the env steps on stderr: True, False, or None for on a
            terminal only. Without the bar, the steps reached are logged (INFO) every
            :data:`PROGRESS_INTERVAL` seconds.

    Returns:
        The run folder.

    Raises:
        ConfigError: a bad recipe, an unknown env id, an algorithm that cannot act in the
            env's action space, a replay buffer over :data:`MAX_BUFFER_BYTES` for the env's
            spaces, or a run folder of a different recipe.
    """
    path = resolve_recipe(recipe)
    config = load_recipe(path, env_id, n_timesteps=timesteps, seed=seed, n_envs=n_envs)
    if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
        raise ConfigError(f"torch_threads: must be an integer >= 1, got {torch_threads!r}")
    if env_id not in gym.registry:
        raise ConfigError(f"unknown env id {env_id!r}; CropNav ids: {', '.join(cropnav_ids())}")
    run_dir = run_folder(out_dir, path.stem, env_id, config.seed)
    digest = recipe_hash(env_id, config)
    if not resume:
        if (run_dir / "state.json").exists():
            logger.warning("not resuming: deleting the previous run in %s", run_dir)
        state = None
    else:
        state = resume_state(run_dir, env_id)
    if state is not None:
        check_same_recipe(run_dir, state, digest, env_id, config)
        if state.complete and (state.num_timesteps >= config.n_timesteps or state.plateaued):
            logger.info(
                "%s: already trained for %d steps%s",
                run_dir,
                state.num_timesteps,
                " (its validation curve flattened)" if state.plateaued else "",
            )
            return run_dir
    import torch

    torch.set_num_threads(torch_threads)
    try:  # in-process, before the training envs: a bad env_kwargs fails here, readably
        eval_env = make_vec_env(env_id, 1, config.env_kwargs)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{path}: {env_id}.env_kwargs: {error}") from None
    try:
        _check_policy(config, eval_env)
        _check_algorithm(config, eval_env)
        if state is None:  # also what a run that never reached a checkpoint left behind
            clear_run(run_dir)
        write_config(run_dir / "config.yml", env_id, config)
        _train(run_dir, env_id, config, digest, state, eval_env, callback, progress)
    finally:
        eval_env.close()
    return run_dir


def _train(
    run_dir: Path,
    env_id: str,
    config: AnyRecipe,
    digest: str,
    state: RunState | None,
    eval_env: VecEnv,
    callback: BaseCallback | None,
    progress: bool | None = None,
) -> None:
    from stable_baselines3.common.callbacks import CallbackList

    algorithm = ALGORITHMS[config.algo]
    env = make_vec_env(env_id, config.n_envs, config.env_kwargs)
    try:
        if state is None:
            model = _new_model(run_dir, config, env)
            history = History()
            if config.imitation is not None:
                episodes: list[Episode] | None = [] if algorithm.off_policy else None
                report = imitate(
                    model,
                    env_id,
                    config.env_kwargs,
                    config.imitation,
                    config.seed,
                    fit=getattr(config, "bc_init", True),
                    episodes=episodes,
                )
                if episodes is not None:
                    report["replay_buffer"] = prefill_replay_buffer(model, episodes)
                write_json_atomic(run_dir / "imitation.json", {"env_id": env_id, **report})
        else:
            model = _load_checkpoint(run_dir, state, config, env)
            history = History.read(run_dir, model.num_timesteps)
        logger.info(
            "%s: %s %s from %d to %d steps, %d env(s), recipe %s",
            run_dir,
            "training" if state is None else "resuming",
            algorithm.title,
            model.num_timesteps,
            config.n_timesteps,
            config.n_envs,
            digest,
        )
        bar = tqdm(
            total=config.n_timesteps,
            initial=model.num_timesteps,
            unit="step",
            desc=env_id,
            disable=None if progress is None else not progress,
            mininterval=0.5,
        )
        run = _Run(run_dir, env_id, config, digest, eval_env, history, model.num_timesteps, bar)
        if getattr(config, "bc_coef", 0.0) > 0:
            run.teacher = _imitated_policy(run_dir, model, state is None)
        # the imitation's policy is evaluated at 0 steps, and a resume goes on from it
        run.start_checkpoint = state is None and config.imitation is not None
        callbacks = [_callback(run)] + ([callback] if callback is not None else [])
        # learn(0), on a resume that has no steps left, still sets up the logger for finish().
        remaining = max(config.n_timesteps - model.num_timesteps, 0)
        with bar, logging_redirect_tqdm():
            model.learn(
                remaining,
                callback=CallbackList(callbacks),
                reset_num_timesteps=state is None,
                tb_log_name=algorithm.title.replace("-", ""),
            )
        run.finish(model)
    finally:
        env.close()


def cropnav_ids() -> list[str]:
    """The registered CropNav env ids."""
    return [env_id for env_id in gym.registry if env_id.startswith("CropNav")]


def _check_policy(config: Recipe, env: VecEnv) -> None:
    if isinstance(env.observation_space, gym.spaces.Dict) and config.policy != "MultiInputPolicy":
        raise ConfigError(
            f"policy: the env's observations are a Dict, which needs MultiInputPolicy, "
            f"got {config.policy!r}"
        )


def _check_algorithm(config: AnyRecipe, env: VecEnv) -> None:
    """The recipe's algorithm acts in the env's action space, and its replay buffer fits."""
    algorithm = ALGORITHMS[config.algo]
    space = env.action_space
    if not isinstance(space, algorithm.action_space):
        raise ConfigError(
            f"algo: {algorithm.title} acts in {algorithm.action_space.__name__} action spaces, "
            f"the env's is {space}"
        )
    if not isinstance(config, Recipe):  # off-policy: a replay buffer, which checkpoints carry
        size = replay_buffer_bytes(config.buffer_size, env.observation_space, space)
        if size > MAX_BUFFER_BYTES:
            raise ConfigError(
                f"buffer_size: {config.buffer_size} transitions of this env take "
                f"{size / 2**20:.0f} MiB, over the {MAX_BUFFER_BYTES / 2**20:.0f} MiB a "
                "checkpoint may carry; lower it"
            )


def replay_buffer_bytes(buffer_size: int, observation: gym.Space, action: gym.Space) -> int:
    """[bytes] stable-baselines3's replay buffer of ``buffer_size`` transitions: observations
    and next observations, actions, rewards, done and timeout flags."""
    if isinstance(observation, gym.spaces.Dict):
        spaces = list(observation.spaces.values())
    else:
        spaces = [observation]
    observed = sum(int(np.prod(s.shape)) * np.dtype(s.dtype).itemsize for s in spaces)
    acted = int(np.prod(action.shape or (1,))) * np.dtype(action.dtype).itemsize
    return buffer_size * (2 * observed + acted + 4 + 4 + 4)


def _make_env(env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    return gym.make(env_id, **env_kwargs)


def make_vec_env(env_id: str, n_envs: int, env_kwargs: dict[str, Any]) -> VecEnv:
    """``n_envs`` copies of ``env_id`` under a VecMonitor: SubprocVecEnv when more than one."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    makers = [partial(_make_env, env_id, env_kwargs) for _ in range(n_envs)]
    return VecMonitor(SubprocVecEnv(makers) if n_envs > 1 else DummyVecEnv(makers))


def _new_model(run_dir: Path, config: AnyRecipe, env: VecEnv) -> BaseAlgorithm:
    """A fresh model of the recipe's algorithm; ``seed`` seeds torch, numpy, the action space
    and the envs (seed + i)."""
    algorithm = ALGORITHMS[config.algo]
    return algorithm.model()(
        config.policy,
        env,
        policy_kwargs=config.policy_kwargs.build(),
        tensorboard_log=str(run_dir / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=0,
        **{key: getattr(config, key) for key in algorithm.keys},
    )


def _imitated_policy(run_dir: Path, model: BaseAlgorithm, fresh: bool) -> Any:
    """The imitated policy that ``bc_coef`` pulls towards, frozen: a copy of ``model``'s on a
    fresh run (it has just imitated), else the one of the run's 0-step checkpoint.

    Raises:
        RunFileError: a resumed run whose 0-step checkpoint is missing or damaged.
    """
    import copy

    from stable_baselines3 import PPO

    if fresh:
        teacher = copy.deepcopy(model.policy)
    else:
        path = run_dir / "checkpoints" / "ppo_0_steps.zip"
        try:
            teacher = PPO.load(path, device="cpu").policy
        except Exception as error:  # as artifacts._damaged: any error is the file's damage
            raise RunFileError(
                f"{path}: the imitated policy that bc_coef pulls towards is missing or damaged "
                f"({type(error).__name__}); pass --no-resume (resume=False) to start over"
            ) from None
    teacher.set_training_mode(False)
    for parameter in teacher.parameters():
        parameter.requires_grad_(False)
    return teacher


def pull_towards(
    model: BaseAlgorithm,
    teacher: Any,
    observations: np.ndarray,
    step_size: float,
    batch_size: int,
    generator: Any,
) -> tuple[float, float]:
    """One pass over ``observations`` in minibatches, each a gradient step of ``step_size`` on
    the squared distance between the policy's mean action and ``teacher``'s, summed over the
    action's dimensions and averaged over the minibatch.

    Plain gradient steps, not Adam's: Adam's steps do not scale with the loss, and a decaying
    weight must shrink them. A zero ``step_size`` leaves the policy as it is.

    Returns:
        The mean squared distance before the pass and after it.
    """
    import torch

    inputs = torch.as_tensor(observations, dtype=torch.float32)
    parameters = [p for p in model.policy.parameters() if p.requires_grad]
    optimizer = torch.optim.SGD(parameters, lr=step_size)
    with torch.no_grad():
        target = teacher.action_net(teacher.mlp_extractor(teacher.extract_features(inputs))[0])

    def distance() -> float:
        with torch.no_grad():
            return float(((mean_action(model, inputs) - target) ** 2).sum(dim=1).mean())

    before = distance()
    for batch in torch.randperm(len(inputs), generator=generator).split(batch_size):
        loss = ((mean_action(model, inputs[batch]) - target[batch]) ** 2).sum(dim=1).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return before, distance()


def _load_checkpoint(
    run_dir: Path, state: RunState, config: AnyRecipe, env: VecEnv
) -> BaseAlgorithm:
    model = newest_usable_checkpoint(run_dir, state, config, env)
    model.set_random_seed(segment_seed(config.seed, model.num_timesteps))
    return model


def segment_seed(seed: int, start: int) -> int:
    """The seed of the training stretch that starts at ``start`` env steps.

    The recipe's seed on a fresh run; on a resume a seed drawn from (seed, start), so that the
    resumed envs do not replay the run's first episodes and the run stays reproducible. Drawn
    below the validation offset, so that the resumed envs' seeds (it + i) stay in the training
    split and off the validation episodes of a run seeded at 0.
    """
    if start == 0:
        return seed
    return int(np.random.SeedSequence([seed, start]).generate_state(1)[0] % EVAL_SEED_OFFSET)


class _Run:
    """A run's bookkeeping: evaluations, checkpoints, episodes, progress; then the end."""

    def __init__(
        self,
        run_dir: Path,
        env_id: str,
        config: AnyRecipe,
        digest: str,
        eval_env: VecEnv,
        history: History,
        start: int,
        bar: tqdm,
    ) -> None:
        self.run_dir = run_dir
        self.env_id = env_id
        self.config = config
        self.digest = digest
        self.eval_env = eval_env
        self.history = history
        self.bar = bar
        self.last_report = time.monotonic()  # [s] the last progress line, without the bar
        evaluations = history.evaluations
        self.last_evaluation = evaluations[-1]["timesteps"] if evaluations else 0  # [env steps]
        self.last_checkpoint = start  # [env steps]
        self.start_checkpoint = False  # evaluate and checkpoint as training starts
        self.algorithm: Algorithm = ALGORITHMS[config.algo]
        self.teacher: Any = None  # the imitated policy bc_coef pulls towards
        self.pending: np.ndarray | None = None  # the last rollout's observations, for the pull
        self.plateaued = False  # the plateau rule found the curve flat: stop the run

    def at_start(self, model: BaseAlgorithm) -> None:
        """As ``learn`` starts (its logger set up): the start's evaluation and checkpoint."""
        if self.start_checkpoint:
            self.evaluate(model)
            self.checkpoint(model)

    def before_update(self, model: BaseAlgorithm) -> None:
        """At the end of a rollout, before its update: PPO's actor frozen while the recipe's
        ``critic_warmup`` updates last (counted from the env steps, so a resume agrees)."""
        warmup = getattr(self.config, "critic_warmup", 0)
        if warmup:
            updates = model.num_timesteps // self.config.rollout  # this one included
            set_actor_frozen(model, updates <= warmup)
        if self.teacher is not None:  # the buffer is cleared before the next rollout
            observations = model.rollout_buffer.observations
            self.pending = observations.reshape(-1, *observations.shape[2:]).copy()

    def pull(self, model: BaseAlgorithm) -> None:
        """After an update: the pull towards the imitated policy on its rollout's observations,
        weighted as the recipe says for this update."""
        if self.pending is None:
            return
        import torch

        assert isinstance(self.config, Recipe)
        update = model.num_timesteps // self.config.rollout
        weight = self.config.bc_weight(update)
        generator = torch.Generator().manual_seed(self.config.seed * 1_000_003 + update)
        step_size = self.config.learning_rate * weight
        before, after = pull_towards(
            model, self.teacher, self.pending, step_size, self.config.batch_size, generator
        )
        self.pending = None
        model.logger.record("train/bc_weight", weight)
        model.logger.record("train/bc_distance_before", before)
        model.logger.record("train/bc_distance", after)

    def after_update(self, model: BaseAlgorithm) -> None:
        """At the start of a rollout: the pull towards the imitated policy, then evaluate and
        checkpoint when they are due."""
        self.pull(model)
        steps = model.num_timesteps
        if steps - self.last_evaluation >= self.config.eval_freq:
            self.evaluate(model)
        if steps - self.last_checkpoint >= self.config.checkpoint_freq:
            self.checkpoint(model)

    def on_step(self, num_timesteps: int, infos: list[dict[str, Any]]) -> None:
        for info in infos:
            episode = info.get("episode")
            if episode is not None:
                self.history.add_episode(num_timesteps, episode["r"], episode["l"])
        self.bar.update(num_timesteps - self.bar.n)
        if self.bar.disable and time.monotonic() - self.last_report >= PROGRESS_INTERVAL:
            self.last_report = time.monotonic()
            logger.info("%s: %d of %d steps", self.env_id, num_timesteps, self.config.n_timesteps)

    def evaluate(self, model: BaseAlgorithm) -> None:
        """``n_eval_episodes`` deterministic episodes, the same seeds every time."""
        from stable_baselines3.common.evaluation import evaluate_policy

        self.eval_env.seed(self.config.seed + EVAL_SEED_OFFSET)
        rewards, lengths = evaluate_policy(
            model,
            self.eval_env,
            n_eval_episodes=self.config.n_eval_episodes,
            deterministic=True,
            return_episode_rewards=True,
        )
        steps = model.num_timesteps
        mean, std = self.history.add_evaluation(steps, list(rewards), list(lengths))
        model.logger.record("eval/mean_reward", mean)
        model.logger.record("eval/mean_ep_length", float(np.mean(lengths)))
        best = self.history.best
        if best is None or mean > best["mean_reward"]:
            save_model(model, self.run_dir / "best_model.zip")
            self.history.best = {"timesteps": steps, "mean_reward": mean}
        write_json_atomic(self.run_dir / "evaluations.json", self._evaluations_json())
        self.last_evaluation = steps
        logger.info("evaluation at %d steps: reward %.2f ± %.2f", steps, mean, std)
        plateau = self.config.plateau
        early = steps < self.config.n_timesteps
        if plateau is not None and early and plateau.reached(self.history.evaluations):
            self.plateaued = True
            logger.info(
                "%s: the validation curve flattened at %d steps (the last %d evaluations gained "
                "at most %.0f %% of its range): stopping",
                self.env_id,
                steps,
                plateau.window,
                100 * plateau.tolerance,
            )

    def checkpoint(self, model: BaseAlgorithm) -> None:
        """The model (and, off-policy, its replay buffer first) at the current step."""
        name = f"checkpoints/{self.algorithm.name}_{model.num_timesteps}_steps.zip"
        if self.algorithm.off_policy:
            save_replay_buffer(model, buffer_path(self.run_dir / name))
        save_model(model, self.run_dir / name)
        write_json_atomic(self.run_dir / "episodes.json", self.history.episodes_json())
        self._write_state(model.num_timesteps, name, complete=False)
        if self.algorithm.off_policy:
            prune_buffers(self.run_dir, self.algorithm.name)
        self.last_checkpoint = model.num_timesteps
        logger.info("checkpoint %s", self.run_dir / name)

    def finish(self, model: BaseAlgorithm) -> None:
        """The final evaluation (unless one was just made), model, history, plot, state.

        A run the plateau rule stopped ends at the evaluation that found the curve flat: the
        env step stable-baselines3 takes before it reads the stop changes no weight, so the
        model saved is the policy that evaluation scored, and the state counts its steps.
        """
        evaluations = self.history.evaluations
        if self.plateaued:
            model.num_timesteps = evaluations[-1]["timesteps"]
        else:
            self.pull(model)
            if not evaluations or evaluations[-1]["timesteps"] != model.num_timesteps:
                self.evaluate(model)
                model.logger.dump(model.num_timesteps)
        save_model(model, self.run_dir / "model.zip")
        write_json_atomic(self.run_dir / "evaluations.json", self._evaluations_json())
        write_json_atomic(self.run_dir / "episodes.json", self.history.episodes_json())
        title = f"{self.algorithm.title} on {self.env_id}, seed {self.config.seed}"
        if self.config.imitation is not None:
            title += " (at 0 steps: the imitation of the stack)"
        plot_training_curve(self.history, title, self.run_dir / "training_curve.png")
        self._write_state(model.num_timesteps, "model.zip", complete=True)

    def _evaluations_json(self) -> dict[str, Any]:
        config = self.config
        return self.history.evaluations_json(
            self.env_id, self.digest, config.n_eval_episodes, config.seed + EVAL_SEED_OFFSET
        )

    def _write_state(self, num_timesteps: int, checkpoint: str, *, complete: bool) -> None:
        state = RunState(
            plateaued=complete and self.plateaued,
            env_id=self.env_id,
            recipe_hash=self.digest,
            seed=self.config.seed,
            num_timesteps=num_timesteps,
            n_timesteps=self.config.n_timesteps,
            checkpoint=checkpoint,
            complete=complete,
            versions=versions(),
        )
        write_json_atomic(self.run_dir / "state.json", to_dict(state))


def set_actor_frozen(model: BaseAlgorithm, frozen: bool) -> None:
    """Freeze (or free) a PPO policy's actor: its own layers, its action head and log std.

    With the actor's parameters out of the gradient, PPO's update moves the value function
    alone (Adam passes over parameters without a gradient). The features extractor is the
    actor's too only where it is not shared (``share_features_extractor=False``).
    """
    policy = model.policy
    parts = [policy.mlp_extractor.policy_net, policy.action_net]
    if not policy.share_features_extractor:
        parts.append(policy.pi_features_extractor)
    parameters = [p for part in parts for p in part.parameters()]
    log_std = getattr(policy, "log_std", None)  # Gaussian actions only
    if log_std is not None:
        parameters.append(log_std)
    for parameter in parameters:
        parameter.requires_grad_(not frozen)


def _callback(run: _Run) -> BaseCallback:
    """A stable-baselines3 callback that hands the training loop's events to ``run``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class RunCallback(BaseCallback):
        def _on_training_start(self) -> None:
            run.at_start(self.model)

        def _on_rollout_start(self) -> None:
            run.after_update(self.model)

        def _on_rollout_end(self) -> None:
            run.before_update(self.model)

        def _on_step(self) -> bool:
            run.on_step(self.model.num_timesteps, self.locals["infos"])
            return not run.plateaued  # False ends learn() before the next update

    return RunCallback()
