"""Expert datasets: episodes of a driver on an env id, written as Minari datasets.

:func:`collect` runs a driver of :mod:`cropnav_gym.experiments.drivers` (the CropNav stack, its
ablations, the oracle, or a trained agent ``ppo:<folder>``) for some episodes and writes what a
``minari.DataCollector`` records: observations, actions, rewards, terminations, truncations,
the per-step ``info`` (``record_infos``), each episode's seed, and the env's spec with its
kwargs, so that ``minari.load_dataset(id).recover_environment()`` makes the same env.

Dataset ids follow Minari's ``namespace/env_name/dataset_name-vN``: ``cropnav/<env>/<driver>-vN``,
where ``<env>`` is the env id's name (``CropNav-Serpentine-v0`` -> ``serpentine``,
``CropNav-v0`` -> ``default``) and ``<driver>`` the driver's name (``ppo:agents/ppo_row_follow``
-> ``ppo_row_follow``). Minari never overwrites a dataset: a new collection of the same env and
driver (another driver config, more episodes, a changed env) takes the next version.

Seeds come from the evaluation split (:mod:`cropnav_gym.seeds`) unless ``split="train"``:
demonstrations that a learner trains on must come from the train split, as the project's own
imitation's do; an evaluation-split dataset is for offline evaluation only.

A dataset is there whole or not at all: :func:`collect` writes it in a hidden folder of the
Minari root and renames it into place once complete; the folder of a collection that died
(``kill -9``) is removed by the next ``collect`` or ``list``. :func:`local_datasets` lists
what Minari itself passes over (a dataset folder without its files or metadata, Minari's own
temporary folders) as damaged.

Minari is an optional dependency (the ``datasets`` extra, also in ``dev``); Minari keeps its
datasets under ``~/.minari/datasets`` or ``$MINARI_DATASETS_PATH``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import re
import shutil
import signal
import tempfile
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from cropnav_gym.envs.registration import ENV_IDS
from cropnav_gym.errors import UsageError, non_negative_int, positive_int
from cropnav_gym.experiments.drivers import PPO_PREFIX, STACK_PREFIX, check_driver, make_driver
from cropnav_gym.fileio import folder_problem
from cropnav_gym.seeds import SPLITS, check_seeds, split_named

if TYPE_CHECKING:
    from minari import MinariDataset

logger = logging.getLogger(__name__)

#: [env steps] how often the collection's bar shows the running episode's step count.
PROGRESS_STEPS = 250

#: The namespace of every dataset this project writes.
NAMESPACE = "cropnav"
#: The command that installs Minari, from the repository root.
DATASETS_INSTALL = 'pip install -c constraints.txt -e ".[datasets]"'


def _minari() -> Any:
    try:
        import minari
    except ImportError:
        raise UsageError(
            f"datasets need minari, which is not installed: run {DATASETS_INSTALL} from the "
            "repository root (bash scripts/test.sh's .venv has it)"
        ) from None
    return minari


def env_name(env_id: str) -> str:
    """The ``<env>`` part of a dataset id: ``CropNav-RowFollow-v0`` -> ``rowfollow``."""
    name = re.sub(r"-v\d+$", "", env_id).removeprefix("CropNav").strip("-")
    return name.lower() or "default"


def driver_name(driver: str) -> str:
    """The ``<driver>`` part of a dataset id: the driver's name, a path driver's file stem."""
    for prefix in (PPO_PREFIX, STACK_PREFIX):
        if driver.startswith(prefix):
            stem = Path(driver[len(prefix) :].rstrip("/")).stem
            driver = stem if prefix == PPO_PREFIX else f"cropnav-{stem}"
    return re.sub(r"[^a-z0-9_-]+", "-", driver.lower()).strip("-")


def default_dataset_id(env_id: str, driver: str, version: int = 0) -> str:
    """``cropnav/<env>/<driver>-v<version>``."""
    return f"{NAMESPACE}/{env_name(env_id)}/{driver_name(driver)}-v{version}"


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
            f"({', '.join(_RAW_OBSERVATION_IDS)}), got {env_id!r}; another learning task's "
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
    _check_dataset_id(dataset_id)
    return Collection(driver, env_id, seeds, env_kwargs, dataset_id)


#: The learning tasks whose env shows a driver the base env's observation
#: (``env.unwrapped.raw_observation``): a stack driver reads it and the dataset records the
#: task's own, the pairs an imitation of the stack learns from.
_RAW_OBSERVATION_IDS = ("CropNav-RowFollow-v0",)


def _exposes_base_observation(env_id: str | None) -> bool:
    return env_id in _RAW_OBSERVATION_IDS


def _driver_view(env: gym.Env, observation: Any, benchmark: bool) -> Any:
    """What the driver reads: the env's observation on a benchmark id, else the base env's."""
    return observation if benchmark else env.unwrapped.raw_observation


def _check_dataset_id(dataset_id: str) -> None:
    _minari()
    from minari.dataset.minari_dataset import DATASET_ID_RE

    match = DATASET_ID_RE.fullmatch(dataset_id)
    if match is None or match.group("version") is None or not match.group("namespace"):
        raise UsageError(
            f"--dataset-id: {dataset_id!r} is not a Minari id with a namespace and a version "
            f"(namespace/env/name-vN, e.g. {default_dataset_id('CropNav-v0', 'cropnav')})"
        )


#: The prefix of a collection's private folder in the Minari root: Minari lists only folders
#: whose names do not start with a dot, so a dataset being written there is never seen.
STAGING_PREFIX = ".cropnav-collect-"
#: The file a collection holds locked while it runs: a staging folder whose lock is free was
#: left by a collection that died (``kill -9``, a power cut) and is removed.
STAGING_LOCK = "lock"
#: [s] How long a new collection's folder may be without its lock file.
STAGING_SETUP_TIME = 60.0


def datasets_root() -> Path:
    """Minari's local datasets folder: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    configured = os.environ.get("MINARI_DATASETS_PATH")
    if configured is not None and not configured.strip():
        raise UsageError("MINARI_DATASETS_PATH is set but empty: unset it or name a folder")
    return Path(configured) if configured else Path.home() / ".minari" / "datasets"


def _root_named(root: Path) -> str:
    where = "MINARI_DATASETS_PATH" if os.environ.get("MINARI_DATASETS_PATH") else "Minari's root"
    return f"{where} {str(root)!r}"


def _check_root(root: Path, *, write: bool) -> None:
    """The Minari root is a folder (and, to ``write``, one this process can write in)."""
    if root.exists() and not root.is_dir():
        raise UsageError(f"{_root_named(root)} is not a folder")
    if write:
        problem = folder_problem(root)
        if problem is not None:
            raise UsageError(f"cannot write datasets to {_root_named(root)}: {problem}")
    elif any(parent.exists() and not parent.is_dir() for parent in root.parents):
        raise UsageError(f"{_root_named(root)}: a parent is not a folder")


def remove_leftovers(root: Path) -> list[Path]:
    """Remove the private folders of collections that died in ``root``; returns them.

    A collection holds a lock on a file in its folder while it runs; the lock is freed by the
    kernel when the process ends, however it ends. A folder whose lock can be taken, or
    without a lock file, is a dead collection's and is removed with a warning naming it.
    """
    removed = []
    for folder in sorted(root.glob(STAGING_PREFIX + "*")):
        if not folder.is_dir() or _held(folder / STAGING_LOCK):
            continue
        shutil.rmtree(folder, ignore_errors=True)
        if folder.exists():
            logger.warning("cannot remove %s, an interrupted collection's folder", folder)
            continue
        logger.warning("removed %s, the folder of an interrupted collection", folder)
        removed.append(folder)
    return removed


def _held(lock_path: Path) -> bool:
    """Whether a running collection holds the lock at ``lock_path``."""
    try:
        import fcntl
    except ImportError:  # Windows: a running collection's open files cannot be removed anyway
        return False
    try:
        handle = os.open(lock_path, os.O_RDWR)
    except OSError:  # no lock file: dead, unless it was made a moment ago and is being set up
        return time.time() - lock_path.parent.stat().st_mtime < STAGING_SETUP_TIME
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(handle)  # closing it frees a lock taken here
    return False


@contextlib.contextmanager
def _minari_root(root: Path) -> Iterator[None]:
    """``MINARI_DATASETS_PATH`` set to ``root`` inside the block (Minari reads it at each call)."""
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


@contextlib.contextmanager
def _staging(root: Path) -> Iterator[Path]:
    """A private Minari root inside ``root`` for one collection, locked while it runs and
    removed after it, with ``MINARI_DATASETS_PATH`` pointing at it."""
    folder = Path(tempfile.mkdtemp(dir=root, prefix=STAGING_PREFIX))
    handle = os.open(folder / STAGING_LOCK, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        try:
            import fcntl
        except ImportError:
            pass
        else:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with _minari_root(folder):
            yield folder
    finally:
        os.close(handle)
        shutil.rmtree(folder, ignore_errors=True)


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
    Minari root (:data:`STAGING_PREFIX`, which Minari does not list) and moved into place by
    one rename once complete. A collection that dies leaves only that folder, which the next
    ``collect`` or ``list`` removes (:func:`remove_leftovers`).

    Raises:
        UsageError: the Minari root is not a writable folder, or something is at the
            dataset's place already (Minari never overwrites a dataset; a damaged one is
            named as such).
    """
    minari = _minari()
    root = datasets_root()
    _check_root(root, write=True)
    remove_leftovers(root)
    _check_free(root, collection.dataset_id)
    driver = make_driver(collection.driver)
    with _staging(root) as staging:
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
        _publish(staging / collection.dataset_id, root, collection.dataset_id)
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


def _check_free(root: Path, dataset_id: str) -> None:
    """Nothing is at ``dataset_id``'s place in ``root``: neither a dataset nor a damaged one."""
    target = root / dataset_id
    if not (target.exists() or target.is_symlink()):
        return
    if dataset_id in _listed(root, None):
        raise UsageError(
            f"dataset {dataset_id} exists already (Minari keeps each version): give "
            "--dataset-id with the next version, or delete it with minari.delete_dataset"
        )
    raise UsageError(
        f"dataset {dataset_id} exists already but is damaged or incomplete ({target} is not a "
        "readable Minari dataset; cropnav dataset list names its problem): delete that "
        "folder, or give --dataset-id with the next version"
    )


def _publish(staged: Path, root: Path, dataset_id: str) -> None:
    """Move the complete dataset ``staged`` to ``dataset_id``'s place in ``root``: one
    rename, so that the place holds the whole dataset or nothing."""
    from minari.namespace import create_namespace, list_local_namespaces

    target = root / dataset_id
    namespace = dataset_id.rsplit("/", 1)[0]
    with _minari_root(root):
        if namespace not in list_local_namespaces():
            create_namespace(namespace)
        _check_free(root, dataset_id)  # a collection of the same id may have ended meanwhile
    target.parent.mkdir(parents=True, exist_ok=True)
    os.rename(staged, target)  # refuses a non-empty target; _check_free refused any other
    if os.name == "posix":  # the rename made durable, as fileio.write_atomic does
        handle = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)


@dataclass(frozen=True)
class DatasetCheck:
    """One local dataset and what its check found."""

    dataset_id: str
    env_id: str | None  # the recorded env's id
    episodes: int
    steps: int
    problems: tuple[str, ...]  # empty when the dataset is sound


def check_dataset(dataset: MinariDataset) -> DatasetCheck:
    """Check that every episode's arrays agree in length, its observations and actions lie in
    the dataset's spaces, it has its seed, and the recorded env is registered."""
    problems: list[str] = []
    spec = dataset.spec.env_spec
    env_id = None if spec is None else spec.id
    if env_id is None or env_id not in gym.registry:
        problems.append(f"its env {env_id!r} is not a registered id")
    metadata = dataset.storage.get_episode_metadata(dataset.episode_indices)
    for episode, meta in zip(dataset.iterate_episodes(), metadata, strict=True):
        where = f"episode {episode.id}"
        length = len(episode.rewards)
        lengths = {len(episode.actions), len(episode.terminations), len(episode.truncations)}
        if lengths != {length}:
            problems.append(f"{where}: actions, rewards and flags differ in length")
        counts = _observation_counts(episode.observations)
        if counts != {length + 1}:
            problems.append(f"{where}: {sorted(counts)} observations for {length} steps")
            continue
        observations = _steps(episode.observations)
        if not all(obs in dataset.observation_space for obs in observations):
            problems.append(f"{where}: an observation outside the observation space")
        if not all(action in dataset.action_space for action in episode.actions):
            problems.append(f"{where}: an action outside the action space")
        if meta.get("seed") is None:
            problems.append(f"{where}: no seed recorded")
    return DatasetCheck(
        dataset.spec.dataset_id,
        env_id,
        dataset.total_episodes,
        dataset.total_steps,
        tuple(problems),
    )


def _observation_counts(observations: Any) -> set[int]:
    """How many observations were recorded (one count per key of a dict observation)."""
    if isinstance(observations, dict):
        return {count for value in observations.values() for count in _observation_counts(value)}
    return {len(observations)}


def _steps(observations: Any) -> list[Any]:
    """A recorded observation sequence (an array, or a dict of arrays) as one item per step."""
    if isinstance(observations, dict):
        keys = list(observations)
        return [
            dict(zip(keys, values, strict=True))
            for values in zip(*observations.values(), strict=True)
        ]
    return list(observations)


def local_datasets(prefix: str | None = NAMESPACE) -> list[DatasetCheck]:
    """Every local Minari dataset whose id starts with ``prefix`` (None: all), checked.

    Folders that Minari itself passes over — a dataset without its ``data/`` files or
    metadata (a collection cut short by an older release, a copy cut short), Minari's own
    temporary folders of an interrupted ``DataCollector`` — are listed too, as damaged. The
    folders of interrupted collections of this module are removed (:func:`remove_leftovers`).

    Raises:
        UsageError: the Minari root is not a folder.
    """
    minari = _minari()
    root = datasets_root()
    _check_root(root, write=False)
    if not root.is_dir():
        return []
    remove_leftovers(root)
    listed = _listed(root, prefix)
    checks = []
    for dataset_id in sorted(listed | set(_dataset_folders(root, prefix))):
        if dataset_id not in listed:
            problem = _folder_problem(root / dataset_id, dataset_id)
            checks.append(DatasetCheck(dataset_id, None, 0, 0, (problem,)))
            continue
        try:
            with _minari_root(root):
                checks.append(check_dataset(minari.load_dataset(dataset_id)))
        except Exception as err:  # a damaged file must not hide the others
            message = " ".join(str(err).split())[:200]
            checks.append(DatasetCheck(dataset_id, None, 0, 0, (f"cannot be loaded: {message}",)))
    return checks


def _listed(root: Path, prefix: str | None) -> set[str]:
    """The ids of the datasets in ``root`` that Minari can read (its warnings about the others
    are left out: :func:`local_datasets` reports those itself)."""
    with _minari_root(root), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Misconfigured dataset")
        return set(_minari().list_local_datasets(prefix=prefix))


#: A Minari dataset folder's name ends in its version.
_VERSIONED = re.compile(r".+-v\d+$")


def _dataset_folders(root: Path, prefix: str | None) -> list[str]:
    """The ids of the folders under ``root`` that are, or were meant to be, datasets: those
    holding ``data/`` or named ``<name>-vN``; and Minari's temporary collection folders
    (``tmp*`` holding ``data/``) at the top, whatever ``prefix``."""
    found = []

    def walk(folder: Path) -> None:
        for child in sorted(folder.iterdir()):
            if not child.is_dir() or child.name.startswith("."):
                continue
            if (child / "data").is_dir() or _VERSIONED.fullmatch(child.name):
                found.append(child.relative_to(root).as_posix())
            else:
                walk(child)

    start = root / prefix if prefix else root
    if start.is_dir():
        walk(start)
    if prefix:
        found += [
            child.name
            for child in root.glob("tmp*")
            if child.is_dir() and (child / "data").is_dir()
        ]
    return found


def _folder_problem(folder: Path, dataset_id: str) -> str:
    """Why Minari does not list the dataset folder ``folder``."""
    if "/" not in dataset_id and dataset_id.startswith("tmp"):
        return f"{folder} is the temporary folder of an interrupted Minari collection: delete it"
    metadata = folder / "data" / "metadata.json"
    if not metadata.is_file():
        return f"incomplete: {metadata} is missing (an interrupted collection?): delete {folder}"
    try:
        recorded = json.loads(metadata.read_bytes()).get("dataset_id")
    except (OSError, ValueError, AttributeError) as err:
        return f"{metadata} is damaged ({err}): delete {folder}"
    if recorded != dataset_id:
        return f"{metadata} names {recorded!r}, not this folder's id: a dataset moved by hand"
    return f"{folder} is not a dataset Minari can read"


def add_dataset_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav dataset`` subcommands: ``collect`` and ``list``."""
    actions = parser.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    collect_parser = actions.add_parser(
        "collect", help="drive episodes and write them as a Minari dataset"
    )
    collect_parser.add_argument(
        "--driver",
        default="cropnav",
        help="who drives: a driver of cropnav serpentine --driver, or ppo:<agent folder> "
        "(default: cropnav)",
    )
    collect_parser.add_argument(
        "--env-id",
        help=f"the env id: one of {', '.join(ENV_IDS)} or "
        f"{', '.join(_RAW_OBSERVATION_IDS)} for the stack's drivers; a trained agent's own id "
        "(the default) for ppo:<folder>",
    )
    collect_parser.add_argument(
        "--episodes",
        type=positive_int,
        required=True,
        help="episodes to drive, one per seed from --seed on",
    )
    collect_parser.add_argument(
        "--seed", type=non_negative_int, help="first episode seed (default: the split's first)"
    )
    collect_parser.add_argument(
        "--split",
        choices=list(SPLITS),
        default="eval",
        help="the seed split (cropnav_gym.seeds): eval (default) for evaluation data, train "
        "for data a learner trains on",
    )
    collect_parser.add_argument(
        "--dataset-id", help="the Minari id (default: cropnav/<env>/<driver>-v0)"
    )
    collect_parser.add_argument(
        "--env-kwargs",
        type=_mapping,
        default={},
        help="gym.make keyword arguments as a YAML mapping, recorded in the env spec, e.g. "
        "'{observation: grid, history: 2}' (a stack driver's only; a trained agent runs on "
        "its own)",
    )
    collect_parser.add_argument(
        "--max-steps",
        type=positive_int,
        help="cap each episode at this many steps (recorded in the env spec)",
    )
    list_parser = actions.add_parser("list", help="list and check the local Minari datasets")
    list_parser.add_argument(
        "--all", action="store_true", help=f"every local dataset, not only {NAMESPACE}/ ones"
    )


def _mapping(text: str) -> dict[str, Any]:
    """An argparse type: a YAML mapping (``{observation: grid, history: 2}``)."""
    import yaml

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise argparse.ArgumentTypeError(f"not YAML: {err}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a YAML mapping, got {text!r}")
    return value


def run_dataset(args: argparse.Namespace) -> int:
    """``cropnav dataset collect`` or ``cropnav dataset list``; returns the exit code."""
    _minari()
    if args.dataset_command == "collect":
        if args.env_id is None and not args.driver.startswith(PPO_PREFIX):
            raise UsageError(f"--env-id is required with --driver {args.driver}")
        collection = plan(
            args.driver,
            args.env_id,
            args.episodes,
            seed=args.seed,
            split=args.split,
            dataset_id=args.dataset_id,
            max_episode_steps=args.max_steps,
            env_kwargs=args.env_kwargs,
        )
        dataset = collect(collection, progress=False if getattr(args, "quiet", False) else None)
        print(
            f"{collection.dataset_id}: {dataset.total_episodes} episodes, "
            f"{dataset.total_steps} steps of {collection.env_id}, seeds "
            f"{collection.seeds[0]}–{collection.seeds[-1]}"
        )
        return 0
    checks = local_datasets(None if args.all else NAMESPACE)
    if not checks:
        print("no local datasets" + ("" if args.all else f" under {NAMESPACE}/"))
        return 0
    for check in checks:
        status = "ok" if not check.problems else "BAD: " + "; ".join(check.problems)
        print(
            f"{check.dataset_id:<40} {check.env_id or '?':<24} {check.episodes:>5} episodes "
            f"{check.steps:>8} steps  {status}"
        )
    return 0 if all(not check.problems for check in checks) else 1


__all__ = [
    "Collection",
    "DatasetCheck",
    "check_dataset",
    "collect",
    "default_dataset_id",
    "local_datasets",
    "plan",
]
