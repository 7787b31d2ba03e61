"""A training run's folder: its files, reading them back, and resuming from them.

:func:`cropnav_gym.rl.train.train` trains one env id's recipe into a run folder,
``<out>/<recipe stem>/<env id>_seed<seed>/`` (:func:`run_folder`)::

    config.yml          the recipe used, as ``{env id: {...}}``: itself a recipe file; its
                        ``algo`` names the algorithm
    state.json          timesteps done, seed, recipe hash, the checkpoint to resume from
    checkpoints/        <algo>_<timesteps>_steps.zip, every ``checkpoint_freq`` env steps; for
                        an off-policy algorithm (SAC, QR-DQN) with its replay buffer,
                        <algo>_<timesteps>_steps_replay_buffer.pkl, kept for the
                        KEPT_BUFFERS newest checkpoints
    evaluations.json    every evaluation: timesteps, mean and std reward, each episode's values
    episodes.json       the training episodes (VecMonitor): timesteps at their end, reward, length
    imitation.json      the imitation's report, for a recipe that imitates the stack first
    best_model.zip      the model with the best mean evaluation reward so far
    model.zip           the final model
    training_curve.png  evaluation mean ± std and the training episodes' rewards vs timesteps
    tb/<ALGO>_1/        TensorBoard event files

Every file is written atomically (a temporary file beside it, then ``os.replace``) and
``state.json`` after the files it refers to (a replay buffer before its model zip), so an
interrupted run always points at a complete checkpoint. Evaluations and checkpoints happen at
rollout boundaries, right after an update, so their timesteps are multiples of the recipe's
``rollout`` (``n_steps * n_envs`` for PPO, ``train_freq * n_envs`` off-policy); so is the final
count, the first such multiple at or above ``n_timesteps``.

Resume: a run folder whose ``state.json`` names a checkpoint of the same recipe (the same
:func:`~cropnav_gym.rl.recipe.recipe_hash`, which leaves ``n_timesteps`` out so that a run can
be extended) goes on from that checkpoint with ``reset_num_timesteps=False`` until
``n_timesteps``. Evaluations and episodes recorded after the checkpoint are dropped, since that
part of the run is redone. A run folder holding a different recipe is refused
(:func:`check_same_recipe`); ``resume=False`` deletes the previous run's files
(:func:`clear_run`) and starts over.

Damaged files (a disk that filled up, a copy cut short, a file from elsewhere) are checked for
before they are used, and each one passed over is named in a :mod:`logging` warning:

- a checkpoint is used only if it loads as a model of the recipe's algorithm (not another
  algorithm's zip, which ``PPO.load`` would accept) with the env's spaces, the recipe's rollout
  and update settings, the env steps its name and ``state.json`` say and, off-policy, an
  intact replay buffer of the env's spaces; otherwise the newest intact one of
  ``checkpoints/`` is, and with none left :class:`~cropnav_gym.errors.RunFileError` says so
  in one line (the CLI exits 2);
- a damaged ``state.json`` is rebuilt from ``config.yml`` and the newest checkpoint;
- an ``evaluations.json`` or ``episodes.json`` that is not valid JSON of the shape written
  here (lists of unequal length, say) is left out, not repaired: its records cannot be told
  apart from its damage. The resumed run writes the file anew from what it records from then
  on, so the training curve lacks the earlier points; without a best record (or with a damaged
  ``best_model.zip``) the next evaluation writes ``best_model.zip`` afresh.

stable-baselines3 and torch are imported inside the functions: importing this module costs
nothing.
"""

from __future__ import annotations

import json
import logging
import pickle
import shutil
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import yaml

from cropnav_gym.config import ConfigError, from_dict, to_dict
from cropnav_gym.errors import RunFileError
from cropnav_gym.fileio import write_atomic, write_text_atomic
from cropnav_gym.rl.algorithms import ALGORITHMS, Algorithm, algorithm_of
from cropnav_gym.rl.recipe import AnyRecipe, load_recipe, recipe_hash, recipe_identity
from cropnav_gym.version import __version__

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecEnv

logger = logging.getLogger(__name__)

#: What a run folder holds: ``resume=False`` deletes these and nothing else.
RUN_FILES = (
    "state.json",
    "config.yml",
    "evaluations.json",
    "episodes.json",
    "imitation.json",
    "best_model.zip",
    "model.zip",
    "training_curve.png",
)
RUN_FOLDERS = ("checkpoints", "tb")
#: Off-policy checkpoints whose replay buffer is kept, the newest: a buffer is the bulk of a
#: checkpoint, and two let a resume pass over a damaged newest one.
KEPT_BUFFERS = 2
#: What a checkpoint's replay buffer is called, after the zip's stem.
BUFFER_SUFFIX = "_replay_buffer.pkl"


@dataclass(frozen=True)
class RunState:
    """``state.json``: where a run stands, rewritten at every checkpoint and at the end."""

    env_id: str
    recipe_hash: str  # recipe_hash(env_id, recipe)
    seed: int
    num_timesteps: int  # [env steps] done, as of the checkpoint
    n_timesteps: int  # [env steps] the target
    checkpoint: str  # the model to resume from, relative to the run folder
    complete: bool  # the final model, evaluation and plot are written
    versions: dict[str, str] = field(default_factory=dict)  # package -> version
    plateaued: bool = False  # stopped before n_timesteps by the recipe's plateau rule


@dataclass
class History:
    """What ``evaluations.json`` and ``episodes.json`` hold."""

    evaluations: list[dict[str, Any]] = field(default_factory=list)  # one per evaluation
    best: dict[str, Any] | None = None  # timesteps, mean_reward of best_model.zip
    episode_timesteps: list[int] = field(default_factory=list)  # [env steps] at each end
    episode_rewards: list[float] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)  # [env steps]

    @classmethod
    def read(cls, run_dir: Path, upto: int, best_file: str = "best_model.zip") -> History:
        """The history in ``run_dir`` up to ``upto`` env steps, the checkpoint resumed from.

        The best model's record stays even when it is later than ``upto``, as long as its file
        (``best_file``: a zip, or a folder such as an RLlib run's ``best_module``) is there. A
        history file that is unreadable or not of the shape training writes
        (lists of unequal length, a record without its fields) is left out with a warning
        naming it: the resumed run rewrites it from what it records from then on, and without
        the best record, its next evaluation writes ``best_model.zip`` afresh.
        """
        history = cls()
        evaluations = _read_history_file(run_dir / "evaluations.json", _check_evaluations)
        if evaluations is not None:
            history.evaluations = [e for e in evaluations["evaluations"] if e["timesteps"] <= upto]
            best = evaluations.get("best")
            best_path = run_dir / best_file
            intact = best_path.is_dir() if best_path.suffix != ".zip" else _is_zip(best_path)
            if best is not None and not intact:
                logger.warning(
                    "%s is missing or damaged: the next evaluation writes it afresh", best_path
                )
                best = None
            history.best = best
        episodes = _read_history_file(run_dir / "episodes.json", _check_episodes)
        if episodes is not None:
            for t, reward, length in zip(
                episodes["timesteps"], episodes["rewards"], episodes["lengths"], strict=True
            ):
                if t <= upto:
                    history.add_episode(t, reward, length)
        return history

    def add_evaluation(
        self, timesteps: int, rewards: list[float], lengths: list[int]
    ) -> tuple[float, float]:
        """Record one evaluation's episodes at ``timesteps``; their mean and std reward."""
        mean, std = float(np.mean(rewards)), float(np.std(rewards))
        self.evaluations.append(
            {
                "timesteps": int(timesteps),
                "mean_reward": mean,
                "std_reward": std,
                "mean_length": float(np.mean(lengths)),
                "episode_rewards": [float(r) for r in rewards],
                "episode_lengths": [int(n) for n in lengths],
            }
        )
        return mean, std

    def evaluations_json(
        self, env_id: str, digest: str, n_eval_episodes: int, eval_seed: int, **extra: Any
    ) -> dict[str, Any]:
        """What ``evaluations.json`` holds (``extra``: more top-level keys, e.g. the engine)."""
        return {
            "env_id": env_id,
            **extra,
            "recipe_hash": digest,
            "n_eval_episodes": n_eval_episodes,
            "deterministic": True,
            "eval_seed": eval_seed,
            "evaluations": self.evaluations,
            "best": self.best,
        }

    def add_episode(self, timesteps: int, reward: float, length: int) -> None:
        self.episode_timesteps.append(int(timesteps))
        self.episode_rewards.append(float(reward))
        self.episode_lengths.append(int(length))

    def episodes_json(self) -> dict[str, Any]:
        return {
            "timesteps": self.episode_timesteps,
            "rewards": self.episode_rewards,
            "lengths": self.episode_lengths,
        }


def run_folder(out_dir: str | Path, recipe_name: str, env_id: str, seed: int) -> Path:
    """``<out_dir>/<recipe_name>/<env_id>_seed<seed>``."""
    return Path(out_dir) / recipe_name / f"{env_id}_seed{seed}"


def write_config(path: Path, env_id: str, config: AnyRecipe) -> None:
    """The run's ``config.yml``: its recipe keyed by env id, as rl-baselines3-zoo writes it."""
    text = yaml.safe_dump({env_id: to_dict(config)}, sort_keys=False)
    write_text_atomic(path, text)


def save_model(model: BaseAlgorithm, path: Path) -> None:
    """``model.save`` to ``path``, atomically."""

    def write(temp_name: str) -> None:
        with open(temp_name, "wb") as handle:
            model.save(handle)

    write_atomic(path, write)


def buffer_path(checkpoint: Path) -> Path:
    """Where the replay buffer of the checkpoint zip ``checkpoint`` is kept."""
    return checkpoint.with_name(checkpoint.stem + BUFFER_SUFFIX)


def save_replay_buffer(model: Any, path: Path) -> None:
    """``model.save_replay_buffer`` to ``path``, atomically."""

    def write(temp_name: str) -> None:
        with open(temp_name, "wb") as handle:
            model.save_replay_buffer(handle)

    write_atomic(path, write)


def prune_buffers(run_dir: Path, algo: str) -> None:
    """Delete the replay buffers of all but the :data:`KEPT_BUFFERS` newest checkpoints."""
    for path, _ in checkpoint_candidates(run_dir, None, algo)[KEPT_BUFFERS:]:
        buffer_path(path).unlink(missing_ok=True)


def versions() -> dict[str, str]:
    """The versions of the packages a trained model depends on, by package name."""
    import stable_baselines3
    import torch

    return {
        "cropnav_gym": __version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
    }


def read_json(path: Path) -> dict[str, Any] | None:
    """The JSON file at ``path``, None where there is none; ConfigError when it is damaged."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: not valid JSON: {error}") from None


def read_state(run_dir: Path) -> RunState | None:
    """The run folder's ``state.json``, or ``None`` when it has none."""
    data = read_json(run_dir / "state.json")
    return None if data is None else from_dict(RunState, data, "state.json")


def resume_state(run_dir: Path, env_id: str) -> RunState | None:
    """:func:`read_state`; for a damaged ``state.json``, one rebuilt from ``config.yml`` and
    the newest numbered checkpoint (which :func:`newest_usable_checkpoint` then checks).

    Raises:
        RunFileError: ``state.json`` is damaged and there is no ``config.yml`` or checkpoint to
            rebuild it from.
    """
    try:
        return read_state(run_dir)
    except ConfigError as error:
        problem = " ".join(str(error).split())
    logger.warning("%s is damaged (%s): rebuilding it from the run's files", run_dir, problem)
    numbered: list[tuple[Path, int]] = []
    try:
        config = load_recipe(run_dir / "config.yml", env_id)
    except ConfigError as error:
        config_problem = " ".join(str(error).split())
    else:
        candidates = checkpoint_candidates(run_dir, None, config.algo)
        numbered = [candidate for candidate in candidates if candidate[0].is_file()]
        config_problem = None if numbered else "no checkpoints"
    if config_problem is not None:
        raise RunFileError(
            f"{run_dir / 'state.json'} is damaged ({problem}) and cannot be rebuilt "
            f"({config_problem}); pass --no-resume (resume=False) to start over"
        )
    path, steps = numbered[0]
    return RunState(
        env_id=env_id,
        recipe_hash=recipe_hash(env_id, config),
        seed=config.seed,
        num_timesteps=steps,
        n_timesteps=config.n_timesteps,
        checkpoint=path.relative_to(run_dir).as_posix(),
        complete=False,
    )


def clear_run(run_dir: Path) -> None:
    """Delete what training writes in ``run_dir`` (:data:`RUN_FILES`, :data:`RUN_FOLDERS`)."""
    for name in RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for name in RUN_FOLDERS:
        shutil.rmtree(run_dir / name, ignore_errors=True)


def check_same_recipe(
    run_dir: Path, state: RunState, digest: str, env_id: str, config: AnyRecipe
) -> None:
    """Refuse to resume a run in ``run_dir`` that was started with another recipe.

    Raises:
        ConfigError: The recipe hash differs; the message names the recipe keys that differ.
    """
    if state.recipe_hash == digest:
        return
    previous: dict[str, Any] = {}
    config_file = run_dir / "config.yml"
    try:
        recipes = yaml.safe_load(config_file.read_bytes()) if config_file.is_file() else None
    except yaml.YAMLError:  # damaged: the message then names no keys
        recipes = None
    if isinstance(recipes, dict) and isinstance(recipes.get(state.env_id), dict):
        previous = recipes[state.env_id]
    current = {"env_id": env_id, **recipe_identity(config)}
    previous = {"env_id": state.env_id, **previous}
    differing = sorted(key for key in current if previous.get(key) != current[key])
    detail = f" (differs in: {', '.join(differing)})" if differing else ""
    raise ConfigError(
        f"{run_dir} holds a run of another recipe{detail}: resuming needs the same recipe; "
        "train into another folder, or pass --no-resume to start over"
    )


#: What loading a damaged or foreign zip raises in stable-baselines3 and torch: "No data
#: found" (an AssertionError) for a truncated zip, "wasn't a zip-file" or mismatched spaces and
#: parameters (ValueError), a missing member (KeyError), a cut-off tensor (RuntimeError).
LOAD_ERRORS = (
    AssertionError,
    ValueError,
    KeyError,
    EOFError,
    RuntimeError,
    OSError,
    zipfile.BadZipFile,
    pickle.UnpicklingError,
)

#: What a PPO zip holds and an A2C one does not, so that a zip of another algorithm, which
#: stable-baselines3's ``PPO.load`` accepts, is told apart.
PPO_ONLY_KEYS = ALGORITHMS["ppo"].only_keys


class _UnusableCheckpointError(Exception):
    """Why a checkpoint cannot be resumed from."""


def checkpoint_candidates(
    run_dir: Path, state: RunState | None, algo: str = "ppo"
) -> list[tuple[Path, int]]:
    """The zips a resume may start from, with the env steps each must hold: the one
    ``state`` names, then ``checkpoints/<algo>_<steps>_steps.zip`` newest first."""
    candidates = [] if state is None else [(run_dir / state.checkpoint, state.num_timesteps)]
    numbered = []
    for path in (run_dir / "checkpoints").glob(f"{algo}_*_steps.zip"):
        steps = path.name.removeprefix(f"{algo}_").removesuffix("_steps.zip")
        if steps.isdigit():
            numbered.append((path, int(steps)))
    numbered.sort(key=lambda candidate: candidate[1], reverse=True)
    return candidates + [c for c in numbered if c not in candidates]


def newest_usable_checkpoint(
    run_dir: Path, state: RunState, config: AnyRecipe, env: VecEnv
) -> BaseAlgorithm:
    """The first of :func:`checkpoint_candidates` that :func:`_load_usable` accepts; each
    one passed over is named in a warning.

    Raises:
        RunFileError: none is usable.
    """
    rejected = []
    algorithm = ALGORITHMS[config.algo]
    for path, steps in checkpoint_candidates(run_dir, state, algorithm.name):
        try:
            model = _load_usable(path, steps, config, env, run_dir, algorithm)
        except _UnusableCheckpointError as error:
            logger.warning("%s is not usable, passed over: %s", path, error)
            rejected.append(path.relative_to(run_dir).as_posix())
            continue
        if rejected:
            logger.warning("resuming %s from the intact %s", run_dir, path.relative_to(run_dir))
        return model
    raise RunFileError(
        f"{run_dir}: no usable checkpoint to resume from ({', '.join(rejected)} damaged, "
        "missing or of another run); pass --no-resume (resume=False) to start over"
    )


def _load_usable(
    path: Path, steps: int, config: AnyRecipe, env: VecEnv, run_dir: Path, algorithm: Algorithm
) -> BaseAlgorithm:
    """The model in ``path`` if it is one this run can go on from: a complete zip of a model of
    ``algorithm`` with ``config``'s rollout and update settings, ``steps`` env steps done, the
    spaces of ``env`` (which ``load`` checks) and, off-policy, its replay buffer beside it.

    Raises:
        _UnusableCheckpointError: what is wrong with it.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    if not path.is_file():
        raise _UnusableCheckpointError("missing")
    try:
        data, _, _ = load_from_zip_file(path, device="cpu", print_system_info=False)
        if data is None:
            raise _UnusableCheckpointError("it holds no model data")
        missing = [key for key in algorithm.only_keys if key not in data]
        if missing:
            raise _UnusableCheckpointError(
                f"not a {algorithm.title} model (no {', '.join(missing)})"
            )
        if not algorithm.holds(data):
            raise _UnusableCheckpointError(f"not a {algorithm.title} model (its policy class)")
        model = algorithm.model().load(
            path, env=env, device="cpu", tensorboard_log=str(run_dir / "tb")
        )
    except LOAD_ERRORS as error:
        reason = " ".join(str(error).split())[:200]
        raise _UnusableCheckpointError(f"{type(error).__name__}: {reason}") from None
    differing = [
        key for key in algorithm.checked if algorithm.setting(model, key) != getattr(config, key)
    ]
    if differing:
        raise _UnusableCheckpointError(
            f"another recipe's model (differs in {', '.join(differing)})"
        )
    if model.num_timesteps != steps:
        raise _UnusableCheckpointError(
            f"it holds {model.num_timesteps} env steps, its name or state.json says {steps}"
        )
    if algorithm.off_policy:
        _load_buffer(model, buffer_path(path), env)
    return model


def _load_buffer(model: Any, path: Path, env: VecEnv) -> None:
    """Load the replay buffer at ``path`` into ``model``, checked against ``env``.

    Raises:
        _UnusableCheckpointError: it is missing, damaged, or of other spaces or envs.
    """
    if not path.is_file():
        raise _UnusableCheckpointError(f"its replay buffer {path.name} is missing")
    try:
        model.load_replay_buffer(path)
    except Exception as error:  # as _damaged: unpickling damaged bytes raises anything
        reason = " ".join(str(error).split())[:200]
        raise _UnusableCheckpointError(
            f"its replay buffer {path.name} is damaged ({type(error).__name__}: {reason})"
        ) from None
    buffer = model.replay_buffer
    if (
        buffer.observation_space != env.observation_space
        or buffer.action_space != env.action_space
        or buffer.n_envs != env.num_envs
    ):
        raise _UnusableCheckpointError(
            f"its replay buffer {path.name} is of other spaces or another number of envs"
        )


def _read_history_file(path: Path, check: Callable[[Any], str | None]) -> dict[str, Any] | None:
    """``path``'s JSON if it is there and ``check`` finds nothing wrong, else ``None`` (with a
    warning naming the file and what is wrong with it, when it is there)."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        problem: str | None = f"not valid JSON ({error})"
    else:
        problem = check(data)
    if problem is not None:
        logger.warning("%s: %s; left out, the resumed run writes it anew", path, problem)
        return None
    return data


def _numbers(values: Any, kind: type | tuple[type, ...]) -> bool:
    return isinstance(values, list) and all(
        isinstance(v, kind) and not isinstance(v, bool) for v in values
    )


def _check_episodes(data: Any) -> str | None:
    """What is wrong with an ``episodes.json`` document, or ``None``."""
    if not isinstance(data, dict):
        return "not a JSON object"
    columns = {"timesteps": int, "rewards": (int, float), "lengths": int}
    for name, kind in columns.items():
        if not _numbers(data.get(name), kind):
            return f"{name!r} is not a list of numbers"
    lengths = {name: len(data[name]) for name in columns}
    if len(set(lengths.values())) > 1:
        return f"its lists differ in length ({lengths})"
    return None


def _check_evaluations(data: Any) -> str | None:
    """What is wrong with an ``evaluations.json`` document, or ``None``."""
    if not isinstance(data, dict) or not isinstance(data.get("evaluations"), list):
        return "no list of evaluations"
    fields = ("timesteps", "mean_reward", "std_reward", "episode_rewards", "episode_lengths")
    for evaluation in data["evaluations"]:
        if not isinstance(evaluation, dict) or any(name not in evaluation for name in fields):
            return f"an evaluation lacks one of {', '.join(fields)}"
        if not _numbers([evaluation["timesteps"]], int):
            return "an evaluation's timesteps are not an integer"
    best = data.get("best")
    if best is not None and not (
        isinstance(best, dict) and {"timesteps", "mean_reward"} <= set(best)
    ):
        return "its best record lacks timesteps or mean_reward"
    return None


def _is_zip(path: Path) -> bool:
    """Whether ``path`` is a zip file whose members all read back (their CRCs match)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.testzip() is None
    except (OSError, zipfile.BadZipFile):
        return False


def _load_trained(
    path: str | Path,
    observation_space: gym.Space | None = None,
    action_space: gym.Space | None = None,
    algo: str = "ppo",
) -> BaseAlgorithm:
    """A trained agent's model, for evaluation: a model zip, or a folder holding ``model.zip``.

    :func:`cropnav_gym.load` is the public loader (the agent with the env its folder recorded,
    and the algorithm its ``config.yml`` names); this reads the model it finds.

    The file named is the file loaded: ``path`` ending in ``.zip`` is that zip, whatever its
    name. The model is checked before it is returned: a zip that is cut short, damaged, of
    another algorithm than ``algo`` or without its policy, and, where ``observation_space`` and
    ``action_space`` are given (the env it is to drive), a policy made for other spaces, are
    refused. The returned model's ``predict(observation, state=None, episode_start=None,
    deterministic=True)`` is the policy interface the CropNav stack's agent also has.

    Raises:
        FileNotFoundError: no such zip.
        ConfigError: the zip is damaged, not a model of ``algo``, or for other spaces; the
            message names the file.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    algorithm = ALGORITHMS[algo]
    path = Path(path)
    zip_path = path / "model.zip" if path.is_dir() else path
    if not zip_path.is_file():
        raise FileNotFoundError(f"no trained agent at {str(zip_path)!r}")
    try:
        data, _, _ = load_from_zip_file(zip_path, device="cpu", print_system_info=False)
    except Exception as error:  # see _damaged: any error is the file's damage
        raise _damaged(zip_path, error) from None
    problem = _model_data_problem(data, algorithm)
    if problem is not None:
        raise ConfigError(f"{zip_path}: not a trained {algorithm.title} agent ({problem})")
    for what, wanted in (("observation", observation_space), ("action", action_space)):
        recorded = data[f"{what}_space"]
        if wanted is not None and recorded != wanted:
            raise ConfigError(
                f"{zip_path}: its policy is for {what}s {describe_space(recorded)}, the env "
                f"gives {describe_space(wanted)}: the model and the env (its id, its env "
                "kwargs) are of different tasks"
            )
    try:
        return algorithm.model().load(zip_path, device="cpu")
    except Exception as error:  # see _damaged: any error is the file's damage
        raise _damaged(zip_path, error) from None


def _damaged(path: Path, error: Exception) -> ConfigError:
    """The error for a model zip that stable-baselines3 or torch cannot read.

    Their loaders meet damaged bytes with whatever the parser at hand raises ("No data found"
    as an AssertionError, zlib and zipfile errors, torch's RuntimeError, JSON and pickle
    errors, a KeyError for a missing member), so any exception while reading a model file is
    the file's damage, reported with the file's name.
    """
    reason = " ".join(str(error).split())[:200]
    return ConfigError(
        f"{path}: not a readable model zip, damaged or cut short ({type(error).__name__}: {reason})"
    )


def _model_data_problem(data: Any, algorithm: Algorithm) -> str | None:
    """What is missing from a model zip's ``data`` for an agent of ``algorithm`` to act, or
    ``None``."""
    if not isinstance(data, dict):
        return "it holds no readable model data: damaged or cut short"
    missing = [key for key in algorithm.only_keys if key not in data]
    if missing:
        found = algorithm_of(data)
        of = f"a {found.title} model" if found is not None else "another algorithm's model"
        return f"no {', '.join(missing)}: {of}"
    for key in ("observation_space", "action_space", "policy_class"):
        if not isinstance(data.get(key), gym.Space if key.endswith("space") else type):
            return f"its {key} is missing or unreadable"
    if not algorithm.holds(data):
        found = algorithm_of(data)
        return f"its policy is {'another algorithm' if found is None else found.title}'s"
    return None


def describe_space(space: gym.Space) -> str:
    """A space in a few words: its type and shape, or a Dict's keys and shapes."""
    if isinstance(space, gym.spaces.Dict):
        return "{" + ", ".join(f"{k}: {describe_space(v)}" for k, v in space.spaces.items()) + "}"
    if isinstance(space, gym.spaces.Discrete):
        return f"Discrete({space.n})"
    shape = "x".join(str(n) for n in space.shape) if space.shape else "scalar"
    return f"{type(space).__name__}({shape})"
