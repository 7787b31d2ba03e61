"""Frozen versions: every registered id's episodes stay what they were when its version was
recorded in ``tests/env_versions.json``.

An id's episodes are its promise to anyone who published a figure on it: a change that moves
them (the world, a sensor, a reward, the stack inside a learning task) gets a new version of the
id (``-v1``) with a Version History entry in the env's docstring, and the old id keeps its
episodes. Each record is a digest of one seeded episode's first steps under seeded random
actions: the observations, rewards and ends, byte for byte.

A new id is recorded with ``python tests/envs/test_versions.py --record``; re-recording an
existing id is what the versioning rule forbids, and the commit that does it says why.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from cropnav_gym.envs.registration import ENVS

RECORDS = Path(__file__).resolve().parent.parent / "env_versions.json"
#: An evaluation seed, and steps enough to cross several sensor epochs and decisions.
SEED = 1_000_000
STEPS = 30


def digest(env_id: str) -> str:
    """SHA-256 over ``STEPS`` steps of ``env_id`` from ``reset(seed=SEED)`` under the action
    space's draws, the space seeded with ``SEED``."""
    env = gym.make(env_id)
    try:
        sha = hashlib.sha256()
        observation, _ = env.reset(seed=SEED)
        env.action_space.seed(SEED)
        _update(sha, observation)
        for _ in range(STEPS):
            observation, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            _update(sha, observation)
            sha.update(np.array([reward, terminated, truncated], dtype=np.float64).tobytes())
            if terminated or truncated:
                break
        return sha.hexdigest()
    finally:
        env.close()


def _update(sha: hashlib._Hash, observation: object) -> None:
    """Feed an observation (an array, or a dict of them in key order) to ``sha``."""
    if isinstance(observation, dict):
        for key in sorted(observation):
            sha.update(key.encode())
            sha.update(np.ascontiguousarray(observation[key]).tobytes())
    else:
        sha.update(np.ascontiguousarray(observation).tobytes())


def test_every_registered_id_has_a_record():
    assert set(json.loads(RECORDS.read_text())) == {record.id for record in ENVS}, (
        "record a new id with `python tests/envs/test_versions.py --record`"
    )


@pytest.mark.parametrize("env_id", [record.id for record in ENVS])
def test_an_ids_episodes_stay_as_recorded(env_id):
    recorded = json.loads(RECORDS.read_text()).get(env_id)
    if recorded is None:
        pytest.fail(f"{env_id} has no record in {RECORDS.name}")
    assert digest(env_id) == recorded, (
        f"{env_id}'s episodes changed: register the change as a new version of the id "
        "(-v1, with a Version History entry in its docstring) and keep this one as it was"
    )


def test_the_digest_sees_a_change_of_the_episode():
    """The check can fail: another seed's episode has another digest."""
    global SEED
    first = digest("CropNav-v0")
    SEED, saved = SEED + 1, SEED
    try:
        assert digest("CropNav-v0") != first
    finally:
        SEED = saved


def record() -> None:
    """Add the ids that have no record yet; existing records are kept as they are."""
    records = json.loads(RECORDS.read_text()) if RECORDS.exists() else {}
    for entry in ENVS:
        if entry.id not in records:
            records[entry.id] = digest(entry.id)
            print(f"recorded {entry.id}")
    RECORDS.write_text(json.dumps(records, indent=2, sort_keys=True) + "\n")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/envs/test_versions.py --record")
    record()
