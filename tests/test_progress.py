"""Long work shows progress: a bar on a terminal, log lines elsewhere, nothing under -q."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pytest
import yaml

from cropnav_gym.cli import main

ENV_ID = "CropNav-v0"
#: Two 64-step rollouts of episodes cut at 40 steps.
TINY_RECIPE: dict[str, Any] = {
    "policy": "MultiInputPolicy",
    "n_timesteps": 128,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "policy_kwargs": {"net_arch": [16]},
    "env_kwargs": {"max_episode_steps": 40},
    "eval_freq": 128,
    "n_eval_episodes": 1,
    "checkpoint_freq": 128,
}


def test_training_off_a_terminal_logs_the_steps_it_reached(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from cropnav_gym.rl import train as training

    monkeypatch.setattr(training, "PROGRESS_INTERVAL", 0.0)  # a line at every step
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(yaml.safe_dump({ENV_ID: TINY_RECIPE}))
    with caplog.at_level(logging.INFO, logger="cropnav_gym"):
        training.train(recipe, ENV_ID, tmp_path / "runs", progress=False)
    reached = [r.getMessage() for r in caplog.records if r.getMessage().startswith(f"{ENV_ID}: ")]
    assert reached and reached[-1] == f"{ENV_ID}: 128 of 128 steps"
    counts = [int(line.split()[1]) for line in reached]
    assert counts == sorted(counts) and counts[0] < 128


@pytest.mark.parametrize(("flags", "progress"), [([], None), (["-q"], False)])
def test_cropnav_q_hides_the_progress_bars(
    flags: list[str], progress: bool | None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """-q reaches the training and the dataset collection as progress=False; without it, the
    bar shows on a terminal only (None)."""
    import cropnav_gym.datasets.command as datasets
    import cropnav_gym.rl.train as training

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    seen: dict[str, Any] = {}

    def fake_train(*args: Any, **kwargs: Any) -> Path:
        seen["train"] = kwargs["progress"]
        raise SystemExit(0)  # stop before the summary, which reads a run folder

    def fake_collect(collection: Any, *, progress: bool | None = None) -> Any:
        seen["collect"] = progress
        raise SystemExit(0)

    monkeypatch.setattr(training, "train", fake_train)
    monkeypatch.setattr(datasets, "collect", fake_collect)
    with pytest.raises(SystemExit):
        main([*flags, "train", "ppo", "--env-id", ENV_ID, "--out", str(tmp_path / "runs")])
    with pytest.raises(SystemExit):
        main([*flags, "dataset", "collect", "--env-id", ENV_ID, "--episodes", "1"])
    assert seen == {"train": progress, "collect": progress}


def test_collection_off_a_terminal_logs_each_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from cropnav_gym.datasets.collection import collect, plan

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    with caplog.at_level(logging.INFO, logger="cropnav_gym"):
        collect(plan("oracle", ENV_ID, 2, max_episode_steps=30), progress=False)
    episodes = [r.getMessage() for r in caplog.records if r.getMessage().startswith("episode ")]
    assert episodes == [
        "episode 1 of 2, seed 1000000: 30 steps",
        "episode 2 of 2, seed 1000001: 30 steps",
    ]
