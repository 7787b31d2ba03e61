"""A run's policy chosen among its checkpoints on the same validation episodes: every checkpoint
scored on seeds of the train split, the best copied, an interrupted selection resumed."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

from cropnav_gym.cli import main
from cropnav_gym.config import ConfigError
from cropnav_gym.rl import selection as selection_module
from cropnav_gym.rl.artifacts import _load_trained
from cropnav_gym.rl.selection import SELECTED_MODEL, SELECTION_FILE, select, validation_seeds
from cropnav_gym.rl.train import train
from cropnav_gym.seeds import TRAIN, VALIDATION_SEED_OFFSET, split_of

ENV_ID = "CropNav-v0"
#: Three rollouts of 128 env steps, a checkpoint after each of the first two; 60-step episodes.
RECIPE = {
    "policy": "MultiInputPolicy",
    "n_envs": 1,
    "n_timesteps": 384,
    "seed": 3,
    "learning_rate": 3.0e-3,
    "n_steps": 128,
    "batch_size": 64,
    "n_epochs": 2,
    "policy_kwargs": {"net_arch": [16, 16]},
    "env_kwargs": {"intervention": "terminate", "max_episode_steps": 60},
    "eval_freq": 128,
    "n_eval_episodes": 1,
    "checkpoint_freq": 128,
}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("selection")
    recipe = root / "smoke.yaml"
    recipe.write_text(yaml.safe_dump({ENV_ID: RECIPE}))
    return train(recipe, ENV_ID, root / "runs")


def test_every_checkpoint_is_scored_on_the_same_validation_seeds_and_the_best_copied(
    run: Path,
) -> None:
    chosen = select(run, 3)
    assert [s.checkpoint for s in chosen.scored] == [
        "checkpoints/ppo_128_steps.zip",
        "checkpoints/ppo_256_steps.zip",
        "model.zip",
    ]
    assert [s.timesteps for s in chosen.scored] == [128, 256, 384]
    first = 3 + VALIDATION_SEED_OFFSET
    assert chosen.seeds == (first, first + 1, first + 2) and split_of(chosen.seeds) is TRAIN
    best = max(chosen.scored, key=lambda s: (s.mean, s.timesteps))
    assert chosen.chosen == best
    assert (run / SELECTED_MODEL).read_bytes() == (run / best.checkpoint).read_bytes()
    # a checkpoint's returns are its deterministic episodes on those seeds, as driven again
    env = gym.make(ENV_ID, intervention="terminate", max_episode_steps=60)
    model = _load_trained(run / "checkpoints/ppo_256_steps.zip", algo="ppo")
    again = [selection_module._episode_return(model, env, seed) for seed in chosen.seeds]
    env.close()
    assert tuple(again) == chosen.scored[1].returns
    written = json.loads((run / SELECTION_FILE).read_text())
    assert written["seeds"] == list(chosen.seeds)
    assert written["chosen"]["checkpoint"] == best.checkpoint
    assert [row["returns"] for row in written["checkpoints"]] == [
        list(s.returns) for s in chosen.scored
    ]


def test_a_second_selection_reuses_the_stored_scores_and_a_narrower_one_skips(
    run: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = select(run, 3)

    def no_loading(*args: object, **kwargs: object) -> None:
        raise AssertionError("a stored checkpoint was driven again")

    monkeypatch.setattr("cropnav_gym.rl.artifacts._load_trained", no_loading)
    assert select(run, 3).scored == first.scored
    later = select(run, 3, min_timesteps=200, every=2)  # 256 and 384; every 2nd from the newest
    assert [s.timesteps for s in later.scored] == [384]


def test_seeds_that_would_reach_the_evaluation_split_are_refused() -> None:
    assert validation_seeds(0, 2) == (VALIDATION_SEED_OFFSET, VALIDATION_SEED_OFFSET + 1)
    with pytest.raises(ConfigError, match="reach the evaluation split"):
        validation_seeds(749_990, 20)


def test_the_command_prints_the_table_and_a_missing_run_is_one_line(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["select", str(run), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert out.count("**chosen**") == 1 and "| model.zip" in out
    assert main(["select", str(tmp_path / "nothing")]) == 2
    assert "not a training run" in capsys.readouterr().err
