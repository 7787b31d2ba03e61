"""Every finished run of a suite kept on disk as it arrives, so an interrupted suite resumes.

A suite of a few hundred whole missions runs for an hour or more; its tables need every run.
Each run is written, atomically, to ``<results>/runs/<protocol>/<seed>.json`` the moment its
worker returns it, under its protocol's **key** (the protocol, its env id and driver, the run's
step limit and the package's version). Each record carries its own **behaviour**: the digest of
the actions its driver took and the true poses its env reached over its first
:data:`~cropnav_gym.experiments.runner.BEHAVIOUR_STEPS` steps (30 s, into the first row), taken
while it ran, at no extra cost.

A later run of the suite into the same folder reuses the stored runs whose key matches, once
their protocol is shown to behave as it did: one stored run per protocol is driven again for
its digested steps and must give the same digest. A change to the env, its random streams, the
driver or its config changes those steps, and the protocol's stored runs are run again.

A suite can also adopt the runs of committed reference results (``cropnav experiment
--reuse-references references/``) for the protocols they match, so that a learned suite with a
new agent runs only the agent: the same check stands between them and the tables.

The check is a sample of behaviour, not a proof: a change that leaves the first steps of the
checked seed alone (a rule that fires only late in a mission) keeps old runs. ``fresh=True``
(``cropnav experiment --fresh``) discards them.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

import cropnav_gym
from cropnav_gym.experiments.protocols import Protocol
from cropnav_gym.experiments.runner import behaviour_steps
from cropnav_gym.experiments.runner import cached_driver as runner_driver
from cropnav_gym.experiments.runner import cached_env as runner_env
from cropnav_gym.fileio import write_text_atomic

logger = logging.getLogger(__name__)

#: The folder, inside a results folder, of the stored runs.
RUNS = "runs"


def digest_driving(env: Any, driver: Any, seed: int, steps: int, digest: Any) -> None:
    """Feed ``digest`` (a :mod:`hashlib` object) the float64 bytes of every action ``driver``
    takes and every true pose ``env`` reaches over the first ``steps`` steps of ``seed`` (fewer
    if the episode ends): the bytes a run digests as it drives
    (:func:`~cropnav_gym.experiments.episode.run_episode`'s ``digest_steps``)."""
    observation, info = env.reset(seed=seed)
    driver.reset(info)
    for _ in range(steps):
        action = np.asarray(driver.act(observation, info), dtype=np.float64)
        digest.update(action.tobytes())
        observation, _, terminated, truncated, info = env.step(action)
        digest.update(np.asarray(info["pose"], dtype=np.float64).tobytes())
        if terminated or truncated:
            break


def behaviour_digest(protocol: Protocol, seed: int, steps: int, agent: str | None = None) -> str:
    """SHA-256 (hex) of the actions ``protocol``'s driver takes and the true poses its env
    reaches over the first ``steps`` steps of ``seed`` (:func:`digest_driving`)."""
    # the runner's per-process env and driver: a suite run in this process builds them once
    digest = hashlib.sha256()
    digest_driving(runner_env(protocol), runner_driver(protocol.driver, agent), seed, steps, digest)
    return digest.hexdigest()


def protocol_key(protocol: Protocol, max_steps: int | None) -> dict[str, Any]:
    """What a stored run of ``protocol`` must match to be considered at all."""
    return {
        "protocol": protocol.name,
        "env_id": protocol.env_id,
        "driver": protocol.driver,
        "max_steps": max_steps,
        "version": cropnav_gym.__version__,
    }


def _path(folder: Path, protocol: str, seed: int) -> Path:
    return folder / RUNS / protocol.replace("/", "__") / f"{seed}.json"


class RunStore:
    """The stored runs of one results folder.

    Args:
        folder: The results folder.
        protocols: The suite's protocols, by name.
        max_steps: The suite's step limit per run (None: whole missions).
        agent: The stack drivers' config YAML (None: the defaults).
    """

    def __init__(
        self,
        folder: Path,
        protocols: dict[str, Protocol],
        max_steps: int | None,
        agent: str | None,
    ) -> None:
        self.folder = folder
        self.protocols = protocols
        self.max_steps = max_steps
        self.agent = agent
        self.keys = {name: protocol_key(p, max_steps) for name, p in protocols.items()}

    def _read(self, protocol: str, seed: int) -> dict[str, Any] | None:
        try:
            stored = json.loads(_path(self.folder, protocol, seed).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError):
            return None  # missing, damaged or foreign: run again, and overwritten
        if not isinstance(stored, dict) or stored.get("key") != self.keys.get(protocol):
            return None
        run = stored.get("run")
        if not isinstance(run, dict) or run.get("seed") != seed or not run.get("behaviour"):
            return None
        return run

    def reusable(self, protocol: str, seeds: list[int]) -> dict[int, dict[str, Any]]:
        """The stored runs of ``protocol`` on ``seeds`` that may stand for new ones: those
        whose key matches, provided one of them, driven again now, gives its digest."""
        runs = {seed: run for seed in seeds if (run := self._read(protocol, seed)) is not None}
        if not runs:
            return {}
        seed, run = next(iter(runs.items()))
        steps = behaviour_steps(self.max_steps)
        now = behaviour_digest(self.protocols[protocol], seed, steps, self.agent)
        if now != run["behaviour"]:
            logger.warning(
                "%s behaves differently from its %d stored runs (seed %d): running them again",
                protocol,
                len(runs),
                seed,
            )
            return {}
        return runs

    def adopt(self, references: Iterable[Any]) -> int:
        """Store the runs of ``references`` (:class:`~cropnav_gym.experiments.references.
        Reference`) whose protocol is one of the suite's, run as the suite runs it (the same
        env id, driver, env kwargs and step limit, by this version of the package), on every
        seed that has no stored run yet. They are then reused like the suite's own: once one of
        them, driven again, gives its behaviour digest (:meth:`reusable`). Returns how many
        runs were adopted."""
        adopted = 0
        for reference in references:
            name = reference.protocol.name
            key = {
                **protocol_key(reference.protocol, reference.max_steps),
                "version": reference.version,
            }
            if key != self.keys.get(name) or (
                reference.protocol.env_kwargs != self.protocols[name].env_kwargs
            ):
                continue
            for run in reference.runs:
                if run.get("behaviour") and self._read(name, run["seed"]) is None:
                    self.save(run)
                    adopted += 1
        return adopted

    def save(self, record: dict[str, Any]) -> None:
        """Store one finished run (atomically: a killed suite leaves whole files only)."""
        protocol, seed = record["protocol"], record["seed"]
        text = json.dumps({"key": self.keys[protocol], "run": record}, allow_nan=True)
        write_text_atomic(_path(self.folder, protocol, seed), text)


def normalised(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` as a stored run reads back (JSON's types: lists for tuples), so that a suite
    of fresh runs and one of stored runs give the same tables."""
    return json.loads(json.dumps(record, allow_nan=True))
