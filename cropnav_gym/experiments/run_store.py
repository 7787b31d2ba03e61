"""Every finished run of a suite kept on disk as it arrives, so an interrupted suite resumes.

A suite of a few hundred whole missions runs for an hour or more; its tables need every run.
Each run is written, atomically, to ``<results>/runs/<protocol>/<seed>.json`` the moment its
worker returns it, beside the **behaviour key** of its protocol: a digest of the actions the
protocol's driver takes and the true poses the env reaches over the first
:data:`BEHAVIOUR_STEPS` steps of the protocol's first seed, with the run's step limit and the
package's version. A later run of the suite into the same folder reuses every stored run whose
key still holds and runs the rest; a change to the env, its random streams, the driver or its
config changes the key (the first steps differ), so stale runs are run again, not reused.

The key is a sample of behaviour, not a proof: a change that leaves the first steps of the
first seed alone (a rule that fires only late in a mission) keeps old runs. ``fresh=True``
(``cropnav experiment --fresh``) discards them.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

import cropnav_gym
from cropnav_gym.experiments.protocols import Protocol
from cropnav_gym.experiments.runner import cached_driver as runner_driver
from cropnav_gym.experiments.runner import cached_env as runner_env
from cropnav_gym.fileio import write_text_atomic

logger = logging.getLogger(__name__)

#: The folder, inside a results folder, of the stored runs.
RUNS = "runs"
#: Control steps of the first seed that a protocol's behaviour key digests (30 s of driving).
BEHAVIOUR_STEPS = 300


def digest_driving(env: Any, driver: Any, seed: int, steps: int, digest: Any) -> None:
    """Feed ``digest`` (a :mod:`hashlib` object) the float64 bytes of every action ``driver``
    takes and every true pose ``env`` reaches over the first ``steps`` steps of ``seed`` (fewer
    if the episode ends)."""
    observation, info = env.reset(seed=seed)
    driver.reset(info)
    for _ in range(steps):
        action = np.asarray(driver.act(observation, info), dtype=np.float64)
        digest.update(action.tobytes())
        observation, _, terminated, truncated, info = env.step(action)
        digest.update(np.asarray(info["pose"], dtype=np.float64).tobytes())
        if terminated or truncated:
            break


def behaviour_digest(
    protocol: Protocol, seed: int, steps: int = BEHAVIOUR_STEPS, agent: str | None = None
) -> str:
    """SHA-256 (hex) of the actions ``protocol``'s driver takes and the true poses its env
    reaches over the first ``steps`` steps of ``seed`` (:func:`digest_driving`)."""
    # the runner's per-process env and driver: a suite run in this process builds them once
    digest = hashlib.sha256()
    digest_driving(runner_env(protocol), runner_driver(protocol.driver, agent), seed, steps, digest)
    return digest.hexdigest()


def _path(folder: Path, protocol: str, seed: int) -> Path:
    return folder / RUNS / protocol.replace("/", "__") / f"{seed}.json"


class RunStore:
    """The stored runs of one results folder, keyed per protocol.

    Args:
        folder: The results folder.
        keys: Protocol name -> its key (:func:`protocol_key`).
    """

    def __init__(self, folder: Path, keys: dict[str, dict[str, Any]]) -> None:
        self.folder = folder
        self.keys = keys

    def load(self, protocol: str, seed: int) -> dict[str, Any] | None:
        """The stored run of ``protocol`` on ``seed`` if its key still holds, else None (a
        damaged or foreign file is ignored, and overwritten by the new run)."""
        path = _path(self.folder, protocol, seed)
        try:
            stored = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        if not isinstance(stored, dict) or stored.get("key") != self.keys.get(protocol):
            return None
        run = stored.get("run")
        if not isinstance(run, dict) or run.get("seed") != seed:
            return None
        return run

    def save(self, record: dict[str, Any]) -> None:
        """Store one finished run (atomically: a killed suite leaves whole files only)."""
        protocol, seed = record["protocol"], record["seed"]
        text = json.dumps({"key": self.keys[protocol], "run": record}, allow_nan=True)
        write_text_atomic(_path(self.folder, protocol, seed), text)


def protocol_key(
    protocol: Protocol, seeds: tuple[int, ...], max_steps: int | None, agent: str | None
) -> dict[str, Any]:
    """What a stored run of ``protocol`` must match to be reused."""
    steps = BEHAVIOUR_STEPS if max_steps is None else min(BEHAVIOUR_STEPS, max_steps)
    return {
        "protocol": protocol.name,
        "env_id": protocol.env_id,
        "driver": protocol.driver,
        "max_steps": max_steps,
        "version": cropnav_gym.__version__,
        "behaviour": behaviour_digest(protocol, seeds[0], steps, agent),
    }


def normalised(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` as a stored run reads back (JSON's types: lists for tuples), so that a suite
    of fresh runs and one of stored runs give the same tables."""
    return json.loads(json.dumps(record, allow_nan=True))
