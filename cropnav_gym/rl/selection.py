"""A run's policy chosen among its checkpoints on validation episodes.

Training keeps a checkpoint every ``checkpoint_freq`` env steps and evaluates the policy on a
few validation episodes as it goes (``n_eval_episodes``, 3 to 5): enough to draw a curve and
stop on a plateau, too few to tell one checkpoint from the next. :func:`select` drives every
checkpoint of a run (from ``min_timesteps`` on, every ``every``-th) through the same
``episodes`` validation episodes — seeds ``seed + VALIDATION_SEED_OFFSET + i`` of the train
split, the same for every checkpoint, so the comparison is paired — with deterministic actions,
and picks the highest mean return (the later checkpoint on a tie). No evaluation seed is
touched: the choice cannot look at the results it is then judged on.

It writes ``selection.json`` into the run folder (each checkpoint's returns, written after
every checkpoint, so an interrupted selection resumes where it stopped) and copies the chosen
model to ``selected_model.zip``; ``cropnav select RUN`` is the command.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cropnav_gym.config import ConfigError
from cropnav_gym.fileio import write_atomic, write_json_atomic
from cropnav_gym.seeds import TRAIN, VALIDATION_SEED_OFFSET, split_of

logger = logging.getLogger(__name__)

SELECTION_FILE = "selection.json"
SELECTED_MODEL = "selected_model.zip"


@dataclass(frozen=True)
class Scored:
    """One checkpoint's validation returns."""

    checkpoint: str  # its path inside the run folder
    timesteps: int  # [env steps]
    returns: tuple[float, ...]  # one per validation episode, in seed order

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))


@dataclass(frozen=True)
class Selection:
    """Every scored checkpoint, in training order, and the chosen one."""

    run_dir: Path
    seeds: tuple[int, ...]
    scored: tuple[Scored, ...]

    @property
    def chosen(self) -> Scored:
        return max(self.scored, key=lambda s: (s.mean, s.timesteps))


def checkpoints(run_dir: Path, algo: str, final_timesteps: int) -> list[tuple[Path, int]]:
    """The run's checkpoints (``checkpoints/<algo>_<steps>_steps.zip``) and its final
    ``model.zip`` (at ``final_timesteps``, ``state.json``'s count, where it is not a
    checkpoint's), oldest first."""
    from cropnav_gym.rl.artifacts import checkpoint_candidates

    found = {steps: path for path, steps in checkpoint_candidates(run_dir, None, algo)}
    final = run_dir / "model.zip"
    if final.is_file() and final_timesteps not in found:
        found[final_timesteps] = final
    return [(found[steps], steps) for steps in sorted(found)]


def validation_seeds(recipe_seed: int, episodes: int) -> tuple[int, ...]:
    """``episodes`` validation seeds of a run with ``recipe_seed``: train split only.

    Raises:
        ConfigError: they would reach the evaluation split.
    """
    first = recipe_seed + VALIDATION_SEED_OFFSET
    seeds = tuple(range(first, first + episodes))
    if split_of(seeds[-1]) is not TRAIN:
        raise ConfigError(
            f"--episodes {episodes}: the validation seeds {first}–{seeds[-1]} of a run seeded "
            f"{recipe_seed} reach the evaluation split; take fewer episodes"
        )
    return seeds


def _episode_return(model: Any, env: Any, seed: int) -> float:
    observation, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(observation, deterministic=True)
        observation, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


def _stored(path: Path, seeds: tuple[int, ...]) -> dict[str, Scored]:
    """The scores of an earlier selection with the same seeds (an interrupted one's)."""
    from cropnav_gym.rl.artifacts import read_json

    data = read_json(path)
    if not isinstance(data, dict) or data.get("seeds") != list(seeds):
        return {}
    stored = {}
    for row in data.get("checkpoints", []):
        try:
            scored = Scored(str(row["checkpoint"]), int(row["timesteps"]), tuple(row["returns"]))
        except (KeyError, TypeError, ValueError):
            return {}
        if len(scored.returns) == len(seeds):
            stored[scored.checkpoint] = scored
    return stored


def _write(selection: Selection) -> None:
    rows = [
        {"checkpoint": s.checkpoint, "timesteps": s.timesteps, "mean": s.mean, "returns": s.returns}
        for s in selection.scored
    ]
    chosen = selection.chosen
    write_json_atomic(
        selection.run_dir / SELECTION_FILE,
        {
            "episodes": len(selection.seeds),
            "seeds": list(selection.seeds),
            "rule": "highest mean validation return; the later checkpoint on a tie",
            "chosen": {
                "checkpoint": chosen.checkpoint,
                "timesteps": chosen.timesteps,
                "mean": chosen.mean,
            },
            "checkpoints": rows,
        },
    )


def select(
    run_dir: str | Path,
    episodes: int = 20,
    *,
    min_timesteps: int = 0,
    every: int = 1,
    on_checkpoint: Callable[[Scored], None] | None = None,
) -> Selection:
    """Score the run's checkpoints on ``episodes`` validation episodes and choose one; write
    ``selection.json`` and ``selected_model.zip`` into ``run_dir``.

    Args:
        run_dir: a ``cropnav train`` run folder, finished or not (``config.yml``, ``state.json``,
            ``checkpoints/``, ``model.zip`` once finished).
        episodes: validation episodes per checkpoint, the same seeds for each.
        min_timesteps: checkpoints before this many env steps are left out.
        every: every ``every``-th of the remaining checkpoints, counted from the newest (which
            is always in).
        on_checkpoint: called with each checkpoint's scores as they come.

    Raises:
        ConfigError: no run there, or no checkpoint at or after ``min_timesteps``; a damaged
            model or recipe names its file.
        ValueError: ``episodes`` or ``every`` below 1.
    """
    import gymnasium as gym

    from cropnav_gym.rl.artifacts import _load_trained, read_state
    from cropnav_gym.rl.recipe import load_recipe

    if episodes < 1 or every < 1:
        raise ValueError(f"episodes and every must be at least 1, got {episodes} and {every}")
    run_dir = Path(run_dir)
    state = read_state(run_dir)
    if state is None or not (run_dir / "config.yml").is_file():
        raise ConfigError(
            f"{run_dir}: not a training run (no state.json and config.yml of cropnav train)"
        )
    recipe = load_recipe(run_dir / "config.yml", state.env_id)
    seeds = validation_seeds(recipe.seed, episodes)
    candidates = [
        c for c in checkpoints(run_dir, recipe.algo, state.num_timesteps) if c[1] >= min_timesteps
    ]
    if not candidates:
        raise ConfigError(f"{run_dir}: no checkpoint at or after {min_timesteps} env steps")
    candidates = candidates[::-1][::every][::-1]
    stored = _stored(run_dir / SELECTION_FILE, seeds)
    scored: list[Scored] = []
    env = gym.make(state.env_id, **recipe.env_kwargs)
    try:
        for path, steps in candidates:
            name = path.relative_to(run_dir).as_posix()
            result = stored.get(name)
            if result is None:
                model = _load_trained(path, env.observation_space, env.action_space, recipe.algo)
                returns = tuple(_episode_return(model, env, seed) for seed in seeds)
                result = Scored(name, steps, returns)
            scored.append(result)
            _write(Selection(run_dir, seeds, tuple(scored)))
            logger.info("%s at %d steps: mean return %.2f", name, steps, result.mean)
            if on_checkpoint is not None:
                on_checkpoint(result)
    finally:
        env.close()
    selection = Selection(run_dir, seeds, tuple(scored))
    source = run_dir / selection.chosen.checkpoint
    write_atomic(run_dir / SELECTED_MODEL, lambda tmp: shutil.copyfile(source, tmp))
    return selection
