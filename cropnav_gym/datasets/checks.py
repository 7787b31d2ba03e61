"""Lists the local datasets, those Minari passes over too, and checks each one episode by
episode."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from cropnav_gym.datasets.root import (
    NAMESPACE,
    check_root,
    datasets_root,
    listed_ids,
    minari_root,
    require_minari,
)
from cropnav_gym.datasets.staging import remove_leftovers

if TYPE_CHECKING:
    from minari import MinariDataset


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
    folders of interrupted collections are removed
    (:func:`~cropnav_gym.datasets.staging.remove_leftovers`).

    Raises:
        UsageError: the Minari root is not a folder.
    """
    minari = require_minari()
    root = datasets_root()
    check_root(root, write=False)
    if not root.is_dir():
        return []
    remove_leftovers(root)
    listed = listed_ids(root, prefix)
    checks = []
    for dataset_id in sorted(listed | set(_dataset_folders(root, prefix))):
        if dataset_id not in listed:
            problem = _folder_problem(root / dataset_id, dataset_id)
            checks.append(DatasetCheck(dataset_id, None, 0, 0, (problem,)))
            continue
        try:
            with minari_root(root):
                checks.append(check_dataset(minari.load_dataset(dataset_id)))
        except Exception as err:  # a damaged file must not hide the others
            message = " ".join(str(err).split())[:200]
            checks.append(DatasetCheck(dataset_id, None, 0, 0, (f"cannot be loaded: {message}",)))
    return checks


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
