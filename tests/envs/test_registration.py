"""The id records and their registration, and the Gymnasium contract on every learning-task
id: checkers, step limits, seeding, spaces, bad actions, pickling and vectorisation."""

import dataclasses
import inspect
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym
from cropnav_gym.config import load_yaml
from cropnav_gym.envs.registration import (
    BENCHMARK_ENVS,
    ENV_RECORDS,
    ENVS,
    RL_ENV_IDS,
    TASK_ENVS,
    id_table,
    register_envs,
)
from cropnav_gym.envs.tasks import LEARNING_TASKS
from cropnav_gym.rl.recipe import resolve_recipe

ENV_IDS = list(RL_ENV_IDS)


# Both env checkers run on these ids with the base ones: tests/envs/test_env.py.


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_with_a_step_limit_and_a_string_entry_point(env_id):
    spec = gym.spec(env_id)
    task = RL_ENV_IDS[env_id]
    assert spec.max_episode_steps == task.max_episode_steps
    assert spec.entry_point == task.entry_point and isinstance(spec.entry_point, str)
    assert isinstance(gym.make(env_id), gym.wrappers.TimeLimit)


@pytest.mark.parametrize("record", ENVS, ids=lambda record: record.id)
def test_each_id_is_registered_from_its_record(record):
    spec = gym.spec(record.id)
    assert spec.entry_point == record.entry_point
    assert spec.max_episode_steps == record.max_episode_steps
    assert spec.kwargs == record.kwargs


def test_the_records_are_the_tables_of_ids():
    assert len(ENV_RECORDS) == len(ENVS)  # one record per id
    assert {r.id: (r.preset, r.max_episode_steps) for r in BENCHMARK_ENVS} == cropnav_gym.ENV_IDS
    assert all(r.preset is not None for r in BENCHMARK_ENVS)
    # each learning task has its record, and each task record its learning task
    assert list(LEARNING_TASKS) == list(RL_ENV_IDS) == [r.id for r in TASK_ENVS]
    assert all(task.record is RL_ENV_IDS[task.id] for task in LEARNING_TASKS.values())


def test_the_records_name_the_commands_that_take_them():
    from cropnav_gym.cli import COMMANDS
    from cropnav_gym.envs.cropnav_env import CropNavEnv

    for record in ENVS:
        assert {command.split()[0] for command in record.commands} <= set(COMMANDS), record.id
    # train takes the ids training/ppo.yaml has a recipe for
    recipes = set(load_yaml(resolve_recipe("ppo")))
    assert {r.id for r in ENVS if "train" in r.commands} == recipes
    # serpentine and render drive the base env with the stack's drivers
    for record in ENVS:
        drives = gym.envs.registration.load_env_creator(record.entry_point) is CropNavEnv
        assert ("serpentine" in record.commands) == drives == ("render" in record.commands)


def test_the_id_table_is_markdown_with_a_row_per_record():
    lines = id_table().splitlines()
    assert lines[:2] == ["| id | purpose | step limit | commands |", "|---|---|---|---|"]
    assert len(lines) == 2 + len(ENVS)
    for line, record in zip(lines[2:], ENVS, strict=True):
        cells = [cell.strip() for cell in line.strip("|").split(" | ")]
        assert cells[0] == f"`{record.id}`" and cells[1] == record.purpose
        assert int(cells[2].replace(",", "")) == gym.spec(record.id).max_episode_steps
        assert cells[3].split(", ") == [f"`cropnav {c}`" for c in record.commands]
    # a record's bar cannot split its row
    (one,) = (record for record in ENVS if record.id == "CropNav-v0")
    barred = dataclasses.replace(one, purpose="a | b")
    assert id_table((barred,)).splitlines()[2].count(" | ") == 3


def test_registration_is_idempotent_and_keeps_the_base_table():
    register_envs()
    register_envs()
    assert set(RL_ENV_IDS).isdisjoint(cropnav_gym.ENV_IDS)
    assert all(env_id in gym.registry for env_id in [*RL_ENV_IDS, *cropnav_gym.ENV_IDS])


# Same seed, same rollout (and another seed, another episode): tests/envs/test_env.py.


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observations_stay_in_their_space(env_id, make_env, drive):
    env = make_env(env_id)
    space = env.observation_space
    assert space.dtype == np.float32
    run = drive(env, "random", 100, seed=1, until_done=False)
    for obs in [*run.observations, *(obs for obs, _ in run.resets)]:
        assert space.contains(obs), obs


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_info_passes_the_base_env_through(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    assert {"mission", "mission_path", "pose", "lane_offset", "in_row"} <= set(info)
    _, reward, _, _, info = env.step(env.action_space.sample())
    assert {"pose", "contacts", "interventions", "progress", "distance", "time"} <= set(info)
    assert reward == pytest.approx(sum(info["rewards"].values()))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_non_finite_actions_raise(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    bad = math.nan if env_id == "CropNav-Supervisor-v0" else np.array([0.2, math.nan])
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_step_before_reset_raises(env_id):
    env = gym.make(env_id).unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickled_env_continues_the_episode(env_id):
    env = gym.make(env_id)
    env.action_space.seed(2)
    env.reset(seed=2)
    for _ in range(10):
        env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        action = env.action_space.sample()
        a = env.step(action)
        b = clone.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
        np.testing.assert_array_equal(a[4]["pose"], b[4]["pose"])
    fresh = pickle.loads(pickle.dumps(gym.make(env_id)))
    obs, _ = fresh.reset(seed=2)
    assert obs in fresh.observation_space


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_async_vector_env_matches_sync(env_id):
    async_env = gym.make_vec(env_id, num_envs=2, vectorization_mode="async")
    sync_env = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync")
    try:
        obs_a, _ = async_env.reset(seed=[0, 1])
        obs_s, _ = sync_env.reset(seed=[0, 1])
        np.testing.assert_array_equal(obs_a, obs_s)
        sync_env.action_space.seed(0)
        for _ in range(5):
            actions = sync_env.action_space.sample()
            obs_a, rew_a, *_ = async_env.step(actions)
            obs_s, rew_s, *_ = sync_env.step(actions)
            np.testing.assert_array_equal(obs_a, obs_s)
            np.testing.assert_array_equal(rew_a, rew_s)
        assert obs_a.shape == (2, *sync_env.single_observation_space.shape)
    finally:
        async_env.close()
        sync_env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_render_shows_the_field(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    env.close()


# The task table (cropnav_gym.envs.tasks): one declaration per task beside its record, read by
# the learned suite and the tasks' defaults.


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_each_task_declaration_resolves_and_matches_its_env(env_id):
    task = LEARNING_TASKS[env_id]
    assert task.base_id in cropnav_gym.ENV_IDS
    env_class = gym.envs.registration.load_env_creator(task.record.entry_point)
    parameters = inspect.signature(env_class.__init__).parameters
    # what an evaluation carries over must be an argument of the env
    assert set(task.carried_kwargs) <= set(parameters), task.carried_kwargs
    if task.episodes == "missions":
        # as long as the base env's episode, counted in the task's steps
        base_limit = cropnav_gym.ENV_IDS[task.base_id][1]
        assert task.record.max_episode_steps * task.decision_steps == base_limit
        assert parameters["preset"].default == cropnav_gym.ENV_IDS[task.base_id][0]
    if "decision_period" in parameters:
        assert parameters["decision_period"].default == task.decision_steps
    else:
        assert task.decision_steps == 1


def test_task_baselines_resolve_and_begin_with_the_papers_stack(tmp_path):
    from cropnav_gym.envs.tasks import tasks_of
    from cropnav_gym.experiments.protocols import PAPER_STACK, task_baselines

    for task in tasks_of("missions"):
        assert task_baselines(task, tmp_path)[0] == PAPER_STACK


@pytest.mark.parametrize(
    "change, message",
    [
        ({"episodes": "laps"}, "episodes"),
        ({"decision_steps": 0}, "decision_steps"),
    ],
)
def test_a_bad_task_declaration_is_refused(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(LEARNING_TASKS["CropNav-Supervisor-v0"], **change)


def test_a_task_without_a_record_says_so():
    task = dataclasses.replace(LEARNING_TASKS["CropNav-Supervisor-v0"], id="CropNav-Headland-v0")
    with pytest.raises(KeyError, match="CropNav-Headland-v0: no record"):
        task.record  # noqa: B018


@pytest.mark.parametrize(
    "change, message",
    [
        ({"max_episode_steps": 2.5}, "max_episode_steps"),
        ({"max_episode_steps": True}, "max_episode_steps"),
        ({"entry_point": "cropnav_gym.envs.tasks.supervisor.SupervisorEnv"}, "entry_point"),
        ({"purpose": " "}, "purpose"),
        ({"purpose": "two\nlines"}, "purpose"),
        ({"commands": ["train"]}, "commands"),
        ({"commands": ("train", "")}, "commands"),
    ],
)
def test_a_bad_record_is_refused_naming_the_field(change, message):
    with pytest.raises(ValueError, match=f"{message}: CropNav-Supervisor-v0"):
        dataclasses.replace(RL_ENV_IDS["CropNav-Supervisor-v0"], **change)


def test_cropnav_envs_shows_each_records_purpose(capsys):
    from cropnav_gym.cli import main

    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for record in ENVS:  # the benchmark's too, until the command reads the records
        assert f"{record.id}\n  purpose      {record.purpose}\n" in out
