"""Plans a collection (:func:`plan`) and drives its episodes into one Minari dataset
(:func:`collect`)."""

from __future__ import annotations

import logging
import os
import signal
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from cropnav_gym.datasets.ids import check_dataset_id, default_dataset_id
from cropnav_gym.datasets.root import check_root, datasets_root, require_minari
from cropnav_gym.datasets.staging import check_free, publish, remove_leftovers, staging_folder
from cropnav_gym.envs.registration import ENV_IDS
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments.drivers import PPO_PREFIX, check_driver, make_driver
from cropnav_gym.seeds import SPLITS, check_seeds, split_named

if TYPE_CHECKING:
    from minari import MinariDataset

logger = logging.getLogger(__name__)


#: [env steps] how often the collection's bar shows the running episode's step count.
PROGRESS_STEPS = 250


@dataclass(frozen=True)
class Collection:
    """What to collect: who drives, on which env, which episodes."""

    driver: str  # a driver name of cropnav_gym.experiments.drivers (cropnav, oracle, ppo:<dir>)
    env_id: str  # the registered id driven
    seeds: tuple[int, ...]  # one episode per seed, all in one split
    env_kwargs: dict[str, Any]  # gym.make(env_id, **env_kwargs), recorded in the dataset
    dataset_id: str


def plan(
    driver: str,
    env_id: str | None,
    episodes: int,
    *,
    seed: int | None = None,
    split: str = "eval",
    dataset_id: str | None = None,
    max_episode_steps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> Collection:
    """Check the arguments of :func:`collect` and fix what it will do.

    Raises:
        UsageError: an unknown driver or split, a driver that cannot drive the env, seeds
            outside the split, a malformed dataset id.
    """
    try:
        check_driver(driver)
        chosen = split_named(split)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if episodes <= 0:
        raise UsageError(f"episodes: must be a positive integer, got {episodes}")
    if env_kwargs and driver.startswith(PPO_PREFIX):
        raise UsageError(
            "--env-kwargs: a trained agent runs on the env kwargs it was trained with, which "
            "its config.yml recorded"
        )
    env_kwargs = dict(env_kwargs or {})
    if driver.startswith(PPO_PREFIX):
        from cropnav_gym.loading import trained_run

        try:
            run = trained_run(driver[len(PPO_PREFIX) :])
        except FileNotFoundError as err:
            raise UsageError(f"--driver: {err}") from None
        if env_id not in (None, run.env_id):
            raise UsageError(
                f"--env-id: {run.folder} was trained on {run.env_id}, whose observations its "
                f"policy expects; got {env_id}"
            )
        env_id, env_kwargs = run.env_id, run.env_kwargs
    elif env_id not in ENV_IDS and not _exposes_base_observation(env_id):
        raise UsageError(
            f"--env-id: the driver {driver!r} drives the benchmark's ids ({', '.join(ENV_IDS)}) "
            "and the learning tasks that expose the base env's observation "
            f"({', '.join(RAW_OBSERVATION_IDS)}), got {env_id!r}; another learning task's "
            "dataset takes a trained agent, --driver ppo:<agent folder>"
        )
    if max_episode_steps is not None:
        if max_episode_steps <= 0:
            raise UsageError(f"max_episode_steps: must be positive, got {max_episode_steps}")
        env_kwargs = {**env_kwargs, "max_episode_steps": max_episode_steps}
    start = SPLITS[chosen.name].start if seed is None else seed
    seeds = tuple(range(start, start + episodes))
    try:
        check_seeds(seeds, chosen, "--seed")
    except ValueError as err:
        raise UsageError(str(err)) from None
    dataset_id = default_dataset_id(env_id, driver) if dataset_id is None else dataset_id
    check_dataset_id(dataset_id)
    return Collection(driver, env_id, seeds, env_kwargs, dataset_id)


#: The learning tasks whose env shows a driver the base env's observation
#: (``env.unwrapped.raw_observation``): a stack driver reads it and the dataset records the
#: task's own, the pairs an imitation of the stack learns from.
RAW_OBSERVATION_IDS = ("CropNav-RowFollow-v0",)


def _exposes_base_observation(env_id: str | None) -> bool:
    return env_id in RAW_OBSERVATION_IDS


def _driver_view(env: gym.Env, observation: Any, benchmark: bool) -> Any:
    """What the driver reads: the env's observation on a benchmark id, else the base env's."""
    return observation if benchmark else env.unwrapped.raw_observation


def _hook(point: str) -> None:
    """Tests stop a collection at ``point`` (``$CROPNAV_DATASET_TEST_STOP``) to show that an
    interrupted one leaves no dataset behind: the process kills itself there, as ``kill -9``."""
    if os.environ.get("CROPNAV_DATASET_TEST_STOP") == point:
        os.kill(os.getpid(), signal.SIGKILL)


def collect(collection: Collection, *, progress: bool | None = None) -> MinariDataset:
    """Drive ``collection``'s episodes and write them as a Minari dataset; returns it loaded.

    ``progress``: a tqdm bar over the episodes on stderr, its postfix the running episode's
    steps; None shows it on a terminal only. Without the bar each episode is logged (INFO).

    The dataset is there whole or not at all: it is written in a private folder of the
    Minari root (:data:`~cropnav_gym.datasets.staging.STAGING_PREFIX`, which Minari does not
    list) and moved into place by one rename once complete. A collection that dies leaves only
    that folder, which the next ``collect`` or ``list`` removes
    (:func:`~cropnav_gym.datasets.staging.remove_leftovers`).

    Raises:
        UsageError: the Minari root is not a writable folder, or something is at the
            dataset's place already (Minari never overwrites a dataset; a damaged one is
            named as such).
    """
    minari = require_minari()
    root = datasets_root()
    check_root(root, write=True)
    remove_leftovers(root)
    check_free(root, collection.dataset_id)
    driver = make_driver(collection.driver)
    with staging_folder(root) as staging:
        env = minari.DataCollector(
            gym.make(collection.env_id, **collection.env_kwargs), record_infos=True
        )
        try:
            steps = _drive(env, driver, collection, progress)
            _hook("before-save")
            logger.info("writing the dataset %s", collection.dataset_id)
            split = next(s for s in SPLITS.values() if collection.seeds[0] in s)
            with warnings.catch_warnings():
                # Minari asks for a code permalink and an author email, which a local
                # collection does not have; the description says what made the data.
                warnings.filterwarnings("ignore", message=r".*(code_permalink|author_email)")
                env.create_dataset(
                    dataset_id=collection.dataset_id,
                    eval_env=env.spec,
                    algorithm_name=driver.label,
                    author="cropnav-gym",
                    description=(
                        f"{driver.label} on {collection.env_id}: {len(collection.seeds)} "
                        f"episodes, seeds {collection.seeds[0]}–{collection.seeds[-1]} of the "
                        f"{split}, recorded with cropnav dataset collect --driver "
                        f"{collection.driver}"
                    ),
                )
        finally:
            env.close()
        _hook("before-move")
        publish(staging / collection.dataset_id, root, collection.dataset_id)
    _hook("after-move")
    logger.info(
        "wrote %s: %d episodes, %d steps", collection.dataset_id, len(collection.seeds), steps
    )
    return minari.load_dataset(collection.dataset_id)


def _drive(env: Any, driver: Any, collection: Collection, progress: bool | None) -> int:
    """Run every episode of ``collection`` through the DataCollector ``env``; the steps."""
    # a stack driver on a learning task reads the base env's observation (every sensor)
    benchmark = collection.env_id in ENV_IDS or collection.driver.startswith(PPO_PREFIX)
    steps = 0
    bar = tqdm(
        collection.seeds,
        desc="episodes",
        unit="ep",
        disable=None if progress is None else not progress,
    )
    for index, seed in enumerate(bar):
        observation, info = env.reset(seed=seed)
        driver.reset(info)
        done = False
        episode_steps = 0
        while not done:
            seen = _driver_view(env, observation, benchmark)
            action = np.asarray(driver.act(seen, info), dtype=env.action_space.dtype)
            observation, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            steps += 1
            episode_steps += 1
            if episode_steps % PROGRESS_STEPS == 0:  # a long episode moves the bar too
                bar.set_postfix_str(f"seed {seed}: {episode_steps} steps")
        if bar.disable:
            logger.info(
                "episode %d of %d, seed %d: %d steps",
                index + 1,
                len(collection.seeds),
                seed,
                episode_steps,
            )
        _hook("after-episode")
    return steps
