"""One call from an agent's files to a running agent and the env it was made for.

:func:`load` takes a trained agent's folder (a run folder of ``cropnav train``, or a committed
``agents/*/``), its ``model.zip``, or a YAML config of the CropNav stack
(``agents/cropnav.yaml``), and returns the agent with an env to run it on::

    agent, env = cropnav_gym.load("agents/ppo_row_follow")
    obs, info = env.reset(seed=1_000_000)
    action, _ = agent.predict(obs, deterministic=True)

A trained agent's env is built from the env id and ``env_kwargs`` its ``config.yml`` recorded:
the observation it was trained on (a row follower's grid and history) is not the registered
default, so ``gym.make(env_id)`` alone would not fit its policy. The stack's env is a benchmark
id (``CropNav-v0`` unless another is named); the stack is told each episode's mission by
``agent.reset(info)`` after every ``env.reset``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from cropnav_gym import shipped
from cropnav_gym.config import ConfigError, load_yaml
from cropnav_gym.envs.registration import ENV_IDS
from cropnav_gym.errors import UsageError

#: The model file of a trained agent's folder.
MODEL_FILE = "model.zip"
#: The recipe a trained agent's folder recorded, keyed by its env id.
CONFIG_FILE = "config.yml"
#: The env a stack config runs on when no env id is named.
STACK_ENV_ID = "CropNav-v0"


@dataclass(frozen=True)
class TrainedRun:
    """What a trained agent's folder recorded about the env it was trained on."""

    folder: Path  # the agent's folder, holding its config.yml
    env_id: str  # the registered id it was trained on
    env_kwargs: dict[str, Any]  # gym.make(env_id, **env_kwargs), as trained
    model: Path  # the model zip: the one named, else the folder's model.zip
    algo: str = "ppo"  # the algorithm its recipe names (cropnav_gym.rl.recipe.ALGOS)

    @property
    def config(self) -> Path:
        return self.folder / CONFIG_FILE


def trained_run(path: str | Path) -> TrainedRun:
    """The recorded env of a trained agent: ``path`` is its folder or a model zip in it.

    A zip named is the model (``DIR/best_model.zip`` is that model, not ``DIR/model.zip``);
    the recipe is the ``config.yml`` beside it.

    Raises:
        FileNotFoundError: no agent there (the committed agents come with the repository, not
            with the wheel).
        ConfigError: its ``config.yml`` is missing, or not one recipe keyed by a registered env
            id with a mapping of env kwargs.
    """
    path = Path(path)
    is_zip = path.suffix == ".zip" and not path.is_dir()
    folder, model = (path.parent, path) if is_zip else (path, path / MODEL_FILE)
    if not model.is_file():
        raise FileNotFoundError(
            f"no trained agent at {str(path)!r}: expected a model zip, or a folder holding "
            f"{MODEL_FILE} and {CONFIG_FILE} (the committed agents/*/ come with the "
            "repository, not the wheel; cropnav train writes runs/ppo/<env id>_seed<seed>/)"
        )
    config_path = folder / CONFIG_FILE
    if not config_path.is_file():
        raise ConfigError(
            f"{config_path}: missing; a trained agent's folder records the env it was trained "
            f"on there, beside {model.name}"
        )
    config = load_yaml(config_path)
    if len(config) != 1:
        raise ConfigError(
            f"{config_path}: expected one recipe keyed by its env id, got {list(config)}"
        )
    env_id, recipe = next(iter(config.items()))
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ConfigError(f"{config_path}: {env_id!r} is not a registered env id")
    if recipe is not None and not isinstance(recipe, dict):
        raise ConfigError(f"{config_path}: {env_id} must hold a recipe mapping")
    env_kwargs = (recipe or {}).get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict) or not all(isinstance(k, str) for k in env_kwargs):
        raise ConfigError(f"{config_path}: {env_id}.env_kwargs must be a mapping of names")
    from cropnav_gym.rl.recipe import ALGOS

    algo = (recipe or {}).get("algo", "ppo")
    if algo not in ALGOS:
        raise ConfigError(
            f"{config_path}: {env_id}.algo must be one of {list(ALGOS)}, got {algo!r}"
        )
    _check_state(folder, env_id)
    return TrainedRun(folder, env_id, dict(env_kwargs), model, algo)


def _check_state(folder: Path, env_id: str) -> None:
    """A ``state.json`` beside the agent (a training run's) must name the same env id."""
    state_path = folder / "state.json"
    if not state_path.is_file():
        return
    try:
        state = json.loads(state_path.read_bytes())
    except (OSError, ValueError):
        return  # damaged: it is training's record, which resume rebuilds; the model decides
    recorded = state.get("env_id") if isinstance(state, dict) else None
    if isinstance(recorded, str) and recorded != env_id:
        raise ConfigError(
            f"{folder / CONFIG_FILE}: names {env_id}, but the run's state.json says it trained "
            f"on {recorded}: the folder mixes two runs' files"
        )


def load(
    path: str | Path,
    *,
    env_id: str | None = None,
    render_mode: str | None = None,
    **env_kwargs: Any,
) -> tuple[Any, gym.Env]:
    """The agent at ``path`` and a new env it runs on.

    Args:
        path: a trained agent's folder or a model zip in it (the env id and kwargs come from
            the folder's ``config.yml``), or a stack config YAML (``agents/cropnav.yaml``,
            found from a wheel too).
        env_id: for a stack config, the benchmark id to run it on (default ``CropNav-v0``); for
            a trained agent, None or the id it was trained on.
        render_mode: passed to ``gym.make``.
        **env_kwargs: passed to ``gym.make`` over the recorded ones.

    Returns:
        ``(agent, env)``: the agent has ``predict(observation, state=None, episode_start=None,
        deterministic=True)``; a stack agent also needs ``agent.reset(info)`` after each
        ``env.reset``.

    Raises:
        FileNotFoundError: nothing at ``path``.
        ConfigError: an env id the agent cannot run on, an env kwarg the env does not take, a
            bad config, a damaged model zip, or a model whose spaces are not its env's (a
            ``config.yml`` of another task); the message names the file.
        UsageError: a trained agent without stable-baselines3 installed.
    """
    resolved = shipped.resolve(path)
    if resolved.suffix in (".yaml", ".yml"):
        return _load_stack(resolved, env_id, render_mode, env_kwargs)
    run = trained_run(resolved)
    if env_id is not None and env_id != run.env_id:
        raise ConfigError(
            f"env_id: {run.folder} was trained on {run.env_id}, whose observations its policy "
            f"expects; got {env_id!r}"
        )
    import importlib.util

    # only to say what is missing, before loading: QR-DQN is sb3-contrib's
    needed = ["stable_baselines3"] + (["sb3_contrib"] if run.algo == "qrdqn" else [])
    missing = [name for name in needed if importlib.util.find_spec(name) is None]
    if missing:
        raise UsageError(
            f"{run.folder} is a {run.algo} agent, which needs the rl extra ({', '.join(missing)} "
            'missing): run pip install -c constraints.txt -e ".[rl]" from the repository root'
        )
    from cropnav_gym.rl.artifacts import _load_trained

    recorded = f"{run.config} ({run.env_id}.env_kwargs)"
    env = _make(run.env_id, render_mode, run.env_kwargs, env_kwargs, recorded)
    try:
        agent = _load_trained(run.model, env.observation_space, env.action_space, run.algo)
    except BaseException:
        env.close()
        raise
    return agent, env


def _make(
    env_id: str,
    render_mode: str | None,
    recorded: dict[str, Any],
    given: dict[str, Any],
    where: str,
) -> gym.Env:
    """``gym.make(env_id, **recorded, **given)``; a keyword the env does not take is a
    ConfigError naming it and where it came from (``where``, or the call's keywords)."""
    try:
        return gym.make(env_id, render_mode=render_mode, **{**recorded, **given})
    except TypeError as error:
        match = re.search(r"keyword argument '(\w+)'", str(error))
        name = match.group(1) if match else None
        source = "load(...)'s env kwargs" if name in given or not recorded else where
        if name is None:
            raise ConfigError(f"{source}: {env_id} cannot be made with them ({error})") from None
        raise ConfigError(f"{source}: {env_id} takes no keyword argument {name!r}") from None


def _load_stack(
    path: Path, env_id: str | None, render_mode: str | None, env_kwargs: dict[str, Any]
) -> tuple[Any, gym.Env]:
    from cropnav_gym.stack.agent import CropNavAgent
    from cropnav_gym.stack.agent_config import AgentConfig

    env_id = STACK_ENV_ID if env_id is None else env_id
    if env_id not in ENV_IDS:
        raise ConfigError(
            f"env_id: the CropNav stack drives the benchmark's ids ({', '.join(ENV_IDS)}), "
            f"whose observations are the robot's sensors; got {env_id!r}"
        )
    agent = CropNavAgent(AgentConfig.from_yaml(path))
    return agent, _make(env_id, render_mode, {}, env_kwargs, "env_kwargs")
