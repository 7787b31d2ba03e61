"""Expert datasets: cropnav dataset collect writes Minari datasets that replay exactly."""

from __future__ import annotations

import sys
from pathlib import Path

import minari
import numpy as np
import pytest

from cropnav_gym.cli import main
from cropnav_gym.datasets.checks import check_dataset
from cropnav_gym.datasets.collection import collect, plan
from cropnav_gym.datasets.ids import default_dataset_id
from cropnav_gym.errors import UsageError
from cropnav_gym.seeds import EVAL, TRAIN

REPO = Path(__file__).resolve().parents[2]
STEPS = 12  # per episode: short, truncated episodes


@pytest.fixture(autouse=True)
def datasets_path(tmp_path, monkeypatch):
    """Minari's local datasets, in a folder of the test's own."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return tmp_path / "datasets"


def _flat(observations) -> dict[str, np.ndarray]:
    return observations if isinstance(observations, dict) else {"obs": observations}


def test_the_stack_round_trips_through_minari(drive):
    """Collect, load, recover the env and replay the recorded actions from the recorded seeds:
    the same observations, rewards and infos' rewards, step for step."""
    dataset = collect(plan("cropnav", "CropNav-v0", 2, max_episode_steps=STEPS), progress=False)
    dataset = minari.load_dataset(dataset.spec.dataset_id)
    assert dataset.total_episodes == 2
    assert check_dataset(dataset).problems == ()
    env = dataset.recover_environment()
    try:
        assert env.spec.id == "CropNav-v0" and env.spec.max_episode_steps == STEPS
        metadata = list(dataset.storage.get_episode_metadata(dataset.episode_indices))
        assert [meta["seed"] for meta in metadata] == [EVAL.start, EVAL.start + 1]
        for episode, meta in zip(dataset.iterate_episodes(), metadata, strict=True):
            recorded = _flat(episode.observations)
            assert len(episode.actions) == STEPS
            assert set(episode.infos) >= {"mission", "rewards", "intervention"}
            actions = iter(episode.actions)
            replay = drive(
                env, lambda obs, info, actions=actions: next(actions), STEPS, seed=meta["seed"]
            )
            assert replay.steps == STEPS
            assert replay.rewards == pytest.approx(list(episode.rewards), abs=1e-6)
            for step, observation in enumerate(replay.observations):
                for key, values in recorded.items():
                    np.testing.assert_array_equal(
                        _flat(observation)[key], values[step], err_msg=f"{key} {step}"
                    )
    finally:
        env.close()


def test_a_trained_agent_collects_on_its_own_env():
    folder = REPO / "agents" / "ppo_supervisor"
    collection = plan(f"ppo:{folder}", None, 1, split="train", max_episode_steps=3)
    assert collection.env_id == "CropNav-Supervisor-v0"
    assert collection.dataset_id == "cropnav/supervisor/ppo_supervisor-v0"
    assert collection.seeds == (TRAIN.start,)
    dataset = collect(collection, progress=False)
    assert dataset.total_steps == 3
    assert check_dataset(dataset).problems == ()


def test_seeds_come_from_the_evaluation_split_unless_train_is_asked():
    assert plan("oracle", "CropNav-v0", 3).seeds == (EVAL.start, EVAL.start + 1, EVAL.start + 2)
    assert plan("oracle", "CropNav-v0", 2, split="train", seed=7).seeds == (7, 8)
    with pytest.raises(UsageError, match="outside the train split"):
        plan("oracle", "CropNav-v0", 2, split="train", seed=TRAIN.stop - 1)
    with pytest.raises(UsageError, match="outside the eval split"):
        plan("oracle", "CropNav-v0", 1, seed=5)


@pytest.mark.parametrize(
    ("env_id", "driver", "expected"),
    [
        ("CropNav-v0", "cropnav", "cropnav/default/cropnav-v0"),
        ("CropNav-Serpentine-v0", "no-recovery", "cropnav/serpentine/no-recovery-v0"),
        (
            "CropNav-RowFollow-v0",
            "ppo:agents/ppo_row_follow/",
            "cropnav/rowfollow/ppo_row_follow-v0",
        ),
        ("CropNav-v0", "cropnav:agents/rules/grace.yaml", "cropnav/default/cropnav-grace-v0"),
    ],
)
def test_dataset_ids_name_the_env_and_the_driver(env_id, driver, expected):
    assert default_dataset_id(env_id, driver) == expected


def test_a_stack_driver_on_a_learning_task_is_refused_unless_it_shows_the_base_observation():
    with pytest.raises(UsageError, match="benchmark's ids"):
        plan("cropnav", "CropNav-Supervisor-v0", 1)
    with pytest.raises(UsageError, match="benchmark's ids"):
        plan("row-follower", "CropNav-Assist-v0", 1)
    plan("row-follower", "CropNav-RowFollow-v0", 1)  # it does: the stack reads every sensor


def test_the_stacks_row_follower_collects_the_tasks_observations_with_its_kwargs():
    """The pairs an imitation learns from: the task's own observations (here the grid the
    committed row follower sees), the stack's actions on the base env's."""
    kwargs = {"observation": "grid", "history": 2}
    collection = plan(
        "row-follower", "CropNav-RowFollow-v0", 1, split="train", max_episode_steps=STEPS,
        env_kwargs=kwargs,
    )  # fmt: skip
    dataset = collect(collection, progress=False)
    assert check_dataset(dataset).problems == ()
    assert dataset.spec.env_spec.kwargs == kwargs
    assert dataset.observation_space.shape == (2 * (18 * 48 + 2),)
    env = dataset.recover_environment()
    episode = next(dataset.iterate_episodes())
    observation, _ = env.reset(seed=TRAIN.start)
    np.testing.assert_array_equal(observation, episode.observations[0])
    assert np.abs(episode.actions).max() > 0.1  # the stack drove
    env.close()
    with pytest.raises(UsageError, match="env kwargs it was trained with"):
        plan(f"ppo:{REPO / 'agents' / 'ppo_assist'}", None, 1, env_kwargs={"history": 2})


def test_a_trained_agent_on_another_id_is_refused():
    with pytest.raises(UsageError, match="trained on CropNav-Assist-v0"):
        plan(f"ppo:{REPO / 'agents' / 'ppo_assist'}", "CropNav-v0", 1)


def test_the_cli_collects_lists_and_refuses_to_overwrite(capsys):
    args = ["dataset", "collect", "--driver", "oracle", "--env-id", "CropNav-v0"]
    args += ["--episodes", "2", "--max-steps", "4", "--dataset-id", "cropnav/default/test-v1"]
    assert main(args) == 0
    assert "cropnav/default/test-v1: 2 episodes, 8 steps" in capsys.readouterr().out
    assert main(["dataset", "list"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("cropnav/default/test-v1") and line.endswith("ok")
    assert main(args) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert "exists already" in error


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--env-id", "CropNav-Assist-v0"], "benchmark's ids"),
        (["--env-id", "CropNav-v0", "--env-kwargs", "[1, 2]"], "must be a YAML mapping"),
        (["--env-id", "CropNav-v0", "--dataset-id", "no version!"], "not a Minari id"),
        (["--env-id", "CropNav-v0", "--driver", "bulldozer"], "unknown 'bulldozer'"),
        (["--env-id", "CropNav-v0", "--split", "test"], "invalid choice"),
        ([], "--env-id is required"),
    ],
)
def test_cli_mistakes_get_one_line_and_exit_2(extra, message, capsys):
    assert main(["dataset", "collect", "--episodes", "1", *extra]) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert error.startswith("cropnav dataset: error:") and message in error


def test_list_reports_a_damaged_dataset(datasets_path, capsys):
    collect(plan("oracle", "CropNav-v0", 1, max_episode_steps=2), progress=False)
    (data,) = datasets_path.glob("cropnav/default/oracle-v0/data/*.hdf5")
    data.write_bytes(b"not an HDF5 file")
    assert main(["dataset", "list"]) == 1
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("cropnav/default/oracle-v0") and "BAD: cannot be loaded" in line


def test_without_minari_the_command_says_what_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "minari", None)  # import minari raises ImportError
    assert main(["dataset", "list"]) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert "need minari" in error and ".[datasets]" in error
