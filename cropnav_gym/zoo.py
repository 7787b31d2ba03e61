r"""rl-baselines3-zoo on this project: its ``train`` on the recipes, its ``enjoy`` on our agents.

The zoo takes its hyperparameters from a YAML file or from a Python module with a
``hyperparams`` mapping (``-conf``). ``training/ppo.yaml`` is not the zoo's format — it has keys
the zoo would pass on to ``PPO(...)`` (``seed``, ``eval_freq``, ``imitation``...) and names the
activation as a string —, so this module is the zoo's view of it::

    python -m rl_zoo3.train --algo ppo --env CropNav-Supervisor-v0 \
        -conf cropnav_gym.zoo --gym-packages cropnav_gym --seed 0

:data:`hyperparams` holds every recipe of the shipped ``training/ppo.yaml`` as the zoo reads
one: the PPO hyperparameters, ``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs`` (the
torch activation class, not its name) and ``env_kwargs``. The recipe keys the zoo has no
hyperparameter for are left out; :data:`ZOO_FLAGS` says where each goes instead (``seed`` is
the zoo's ``--seed``...). ``imitation`` has no zoo counterpart: under the zoo the row follower
trains by PPO from scratch, which is not how the committed one was made.

:func:`export_agent` writes a trained agent's folder (``agents/ppo_row_follow``, a run of
``cropnav train``) in the zoo's layout, so that ``rl_zoo3.enjoy`` runs it with the env kwargs
it was trained with::

    cropnav zoo export agents/ppo_row_follow --out zoo
    python -m rl_zoo3.enjoy --algo ppo --env CropNav-RowFollow-v0 --folder zoo \
        --gym-packages cropnav_gym --no-render -n 500
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import yaml

from cropnav_gym.config import load_yaml
from cropnav_gym.fileio import write_text_atomic
from cropnav_gym.loading import TrainedRun, load, trained_run
from cropnav_gym.rl.recipe import load_recipe, resolve_recipe

__all__ = ["ZOO_FLAGS", "check_agent", "export_agent", "zoo_hyperparams"]

#: The recipe keys that are not zoo hyperparameters, and the zoo's way of setting each.
ZOO_FLAGS = {
    "seed": "--seed",
    "eval_freq": "--eval-freq",
    "n_eval_episodes": "--eval-episodes",
    "checkpoint_freq": "--save-freq",
    "imitation": None,  # no counterpart: the zoo trains PPO alone
    "plateau": None,  # no counterpart: the zoo trains to n_timesteps
}


def zoo_hyperparams(recipe: str | Path = "ppo") -> dict[str, dict[str, Any]]:
    """Every env id's recipe in ``recipe`` (a recipe file or a shipped name: ``ppo``, ``sac``,
    ``qrdqn``) as the zoo's hyperparameters for its algorithm; imports torch (the activation
    classes)."""
    from cropnav_gym.rl.algorithms import ALGORITHMS

    path = resolve_recipe(recipe)
    entries = {}
    for env_id in load_yaml(path):
        loaded = load_recipe(path, env_id)
        entry: dict[str, Any] = {
            "n_timesteps": loaded.n_timesteps,
            "policy": loaded.policy,
            "n_envs": loaded.n_envs,
            **{key: getattr(loaded, key) for key in ALGORITHMS[loaded.algo].keys},
            "policy_kwargs": loaded.policy_kwargs.build(),
        }
        if loaded.env_kwargs:
            entry["env_kwargs"] = dict(loaded.env_kwargs)
        entries[str(env_id)] = entry
    return entries


def __getattr__(name: str) -> Any:
    """``hyperparams``, built on first use (the zoo's ``-conf cropnav_gym.zoo`` reads it)."""
    if name == "hyperparams":
        value = zoo_hyperparams()
        globals()["hyperparams"] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_agent(folder: str | Path) -> None:
    """Load the trained agent in ``folder`` as :func:`cropnav_gym.load` does, on the env its
    ``config.yml`` records, and let it go: a damaged or mismatched agent is never exported.

    Raises:
        FileNotFoundError: no agent there.
        ConfigError: a damaged ``config.yml`` or model zip, or a model of another task.
    """
    _, env = load(folder)
    env.close()


def export_agent(
    folder: str | Path,
    out: str | Path,
    run_id: int = 1,
    *,
    link: bool = False,
    checked: bool = False,
) -> Path:
    """Write the trained agent in ``folder`` in the zoo's layout under ``out``.

    ``out/<algo>/<env id>_<run_id>/`` (``ppo``, ``sac``, ``qrdqn``: the agent's recipe's
    algorithm, the zoo's ``--algo``) gets the model as ``<env id>.zip`` and, in ``<env id>/``,
    the zoo's ``config.yml`` (the recipe's policy, no normalisation, the env kwargs the agent
    was trained with) and ``args.yml`` (the env id, the seed and the same env kwargs: the zoo's
    enjoy reads them from either). An existing export of the same env id and run id is
    replaced. ``link`` makes the model a relative symbolic link to the agent's ``model.zip``
    instead of a copy (the repository's ``agents/ppo/`` is such a view of the committed
    agents, so that ``--folder agents`` finds them).

    The agent is checked first (:func:`check_agent`; ``checked``: the caller has done so), and
    the export is written in a hidden folder beside its place and renamed into it, so that the
    place holds a whole export, the previous one or nothing, never a part.

    Returns:
        The run folder written.

    Raises:
        FileNotFoundError: no agent in ``folder``.
        ConfigError: the agent is damaged (its model zip, its ``config.yml``) or its model is
            not for the env it records.
    """
    if not checked:
        check_agent(folder)
    run = trained_run(folder)
    recipe = load_yaml(run.config)[run.env_id] or {}
    target = Path(out) / run.algo / f"{run.env_id}_{run_id}"
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}."))
    try:
        _write_export(run, recipe, staging, target, link)
        _replace_folder(staging, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def _write_export(
    run: TrainedRun, recipe: dict[str, Any], folder: Path, target: Path, link: bool
) -> None:
    """The export of ``run`` into ``folder``, which becomes ``target``."""
    stats = folder / run.env_id
    stats.mkdir()
    model_path = folder / f"{run.env_id}.zip"
    if link:  # relative to where the link will live, not to the staging folder
        model_path.symlink_to(os.path.relpath(run.model.resolve(), target.resolve()))
    else:
        shutil.copyfile(run.model, model_path)
    config = {
        "policy": recipe.get("policy", "MlpPolicy"),
        "n_envs": 1,
        "normalize": False,
        "n_timesteps": recipe.get("n_timesteps", 0),
        "env_kwargs": run.env_kwargs,
    }
    arguments = {
        "algo": run.algo,
        "env": run.env_id,
        "seed": recipe.get("seed", 0),
        "env_kwargs": run.env_kwargs or None,
        "gym_packages": ["cropnav_gym"],
    }
    write_text_atomic(stats / "config.yml", yaml.safe_dump(config, sort_keys=False))
    write_text_atomic(stats / "args.yml", yaml.safe_dump(arguments, sort_keys=False))


def _replace_folder(new: Path, target: Path) -> None:
    """Put the folder ``new`` at ``target``, moving a previous ``target`` aside first and
    deleting it after, so that ``target`` is never a mix of the two."""
    old = None
    if target.exists() or target.is_symlink():
        old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old."))
        os.replace(target, old / target.name)
    os.replace(new, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
