"""The committed reference results: per-seed metrics of the stack, its ablations and the committed
learned agents on the standard evaluation seeds, against which ``cropnav evaluate`` pairs a
driver without rerunning them.

One JSON per protocol of the ``paper`` and ``learned`` suites (:data:`REFERENCE_SUITES`), named
``<suite>__<protocol>.json`` (a ``/`` of the protocol's name written ``__``), in the repository's
``references/`` folder (shipped in the wheel, :mod:`cropnav_gym.shipped`). Each holds the
protocol (env id, env keywords, driver, baselines), what identifies its env (:func:`env_record`:
the id's version and a digest of a reset's observation, which changes whenever the env's random
streams or its sensors change), the package version, the seeds, the step limit, the driver's
digest, provenance and every run's metrics. They are written by ``cropnav experiment SUITE
--reference-out references`` (:func:`write_references`), never by hand; :func:`check_reference`
refuses one made on another env or without the seeds asked for.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import cropnav_gym
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments.protocols import PAPER_PROTOCOLS, SERPENTINE, Protocol
from cropnav_gym.fileio import write_json_atomic

#: Version of the reference files' layout.
FORMAT = 1
#: The suites whose protocols are references: Table I's missions and the learned suite.
REFERENCE_SUITES = ("paper", "learned")
#: The paper suite's missions: env id -> mission name (the learned suite's is its protocols'
#: prefix: ``serpentine/``, ``random/``, ``lanes/``).
PAPER_MISSIONS = {SERPENTINE: "serpentine", "CropNav-LongPath-v0": "long_path"}
#: The command that writes the references of a suite, for messages.
WRITE_COMMAND = "cropnav experiment {suite} --seeds 100 --no-video --reference-out references"
#: [decimals] A reset's observation is rounded so before it is digested: the digest tells envs
#: apart whose draws differ, not the last bits of one platform's floating point.
DIGEST_DECIMALS = 3


class ReferenceError(UsageError):
    """A reference result that cannot be paired with: missing, of another env, other seeds."""


def mission_of(suite: str, protocol: Protocol) -> str:
    """The mission (where drivers are compared) of a reference suite's protocol."""
    if suite == "paper":
        return PAPER_MISSIONS[protocol.env_id]
    return protocol.name.split("/")[0]


def reference_name(suite: str, protocol: str) -> str:
    """The file name of a protocol's reference."""
    return f"{suite}__{protocol.replace('/', '__')}.json"


def observation_digest(observation: Any) -> str:
    """sha256 (hex) of an observation (an array or a dict of arrays), rounded to
    :data:`DIGEST_DECIMALS`."""
    digest = hashlib.sha256()
    items = sorted(observation.items()) if isinstance(observation, dict) else [("", observation)]
    for key, value in items:
        # + 0.0 turns a rounded -0.0 into 0.0
        rounded = np.round(np.asarray(value, dtype=np.float64), DIGEST_DECIMALS) + 0.0
        digest.update(key.encode())
        digest.update(rounded.tobytes())
    return digest.hexdigest()


def env_record(protocol: Protocol, seed: int) -> dict[str, Any]:
    """What identifies a protocol's env: its id, the id's version and the digest of its reset
    observation at ``seed``."""
    env = gym.make(protocol.env_id, **protocol.env_kwargs)
    try:
        observation, _ = env.reset(seed=seed)
        version = env.spec.version if env.spec is not None else None
    finally:
        env.close()
    return {
        "env_id": protocol.env_id,
        "version": version,
        "digest_seed": seed,
        "reset_digest": observation_digest(observation),
    }


def git_commit() -> dict[str, Any] | None:
    """The source checkout's commit and whether its tracked files differ from it; None outside
    a git checkout (a wheel)."""
    root = Path(cropnav_gym.__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        changes = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "modified": bool(changes.strip())}


def run_provenance() -> dict[str, Any]:
    """Where and how a result was made: the command, the date (UTC), the git commit, the
    machine and the dependency versions."""
    from cropnav_gym.experiments.experiment import dependency_versions

    return {
        "command": " ".join(["cropnav", *sys.argv[1:]]) if sys.argv else None,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git": git_commit(),
        "machine": {
            "system": platform.system(),
            "release": platform.release(),
            "machine": platform.machine(),
            "processor": platform.processor(),
            "cpus": os.cpu_count(),
        },
        "versions": dependency_versions(),
    }


def _folder_digest(folder: Path) -> str:
    """sha256 (hex) over a folder's files: their relative paths and bytes, in sorted order."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def driver_digest(driver: str) -> str:
    """sha256 (hex) of what a driver is: a trained agent's model file (an RLlib run's folder), a
    stack config's resolved keys, a policy's module source; for a named driver of the stack, its
    name with the default config's resolved keys."""
    from cropnav_gym.config import to_dict
    from cropnav_gym.experiments.drivers import (
        POLICY_PREFIX,
        PPO_PREFIX,
        RLLIB_PREFIX,
        STACK_PREFIX,
    )
    from cropnav_gym.experiments.experiment import config_digest
    from cropnav_gym.experiments.user_policy import source_digest
    from cropnav_gym.stack.agent_config import AgentConfig

    if driver.startswith(PPO_PREFIX):
        path = Path(driver[len(PPO_PREFIX) :])
        model = path / "model.zip" if path.is_dir() else path
        return hashlib.sha256(model.read_bytes()).hexdigest()
    if driver.startswith(RLLIB_PREFIX):
        return _folder_digest(Path(driver[len(RLLIB_PREFIX) :]))
    if driver.startswith(POLICY_PREFIX):
        return source_digest(driver[len(POLICY_PREFIX) :])
    if driver.startswith(STACK_PREFIX):
        return config_digest(to_dict(AgentConfig.from_yaml(driver[len(STACK_PREFIX) :])))
    return config_digest({"driver": driver, "config": to_dict(AgentConfig())})


def _metrics(run: dict[str, Any]) -> dict[str, Any]:
    """A run's metrics without its driven path (the references keep what pairing reads)."""
    return {key: value for key, value in run.items() if key != "trajectory"}


def write_references(
    suite: str,
    protocols: Sequence[Protocol],
    by_protocol: dict[str, list[dict[str, Any]]],
    seeds: Sequence[int],
    max_steps: int | None,
    folder: str | Path,
) -> list[Path]:
    """Write one reference per protocol of ``suite`` (its runs over ``seeds``) into
    ``folder``; returns the files written."""
    from cropnav_gym.experiments.experiment import driver_provenance
    from cropnav_gym.experiments.report import json_ready

    check_suite(suite)
    folder = Path(folder)
    provenance = run_provenance()
    written = []
    for protocol in protocols:
        record = {
            "format": FORMAT,
            "suite": suite,
            "protocol": protocol.name,
            "title": protocol.title,
            "mission": mission_of(suite, protocol),
            "env_id": protocol.env_id,
            "env_kwargs": protocol.env_kwargs,
            "driver": protocol.driver,
            "driver_digest": driver_digest(protocol.driver),
            "baselines": list(protocol.baselines),
            "lane": protocol.lane,
            "env": env_record(protocol, seeds[0]),
            "version": cropnav_gym.__version__,
            "seeds": list(seeds),
            "max_steps": max_steps,
            "provenance": {**provenance, "drivers": driver_provenance([protocol])},
            "runs": [_metrics(run) for run in by_protocol[protocol.name]],
        }
        path = folder / reference_name(suite, protocol.name)
        write_json_atomic(path, json_ready(record))
        written.append(path)
    return written


def check_suite(suite: str) -> None:
    """Raise UsageError unless ``suite`` has references (:data:`REFERENCE_SUITES`)."""
    if suite not in REFERENCE_SUITES:
        raise UsageError(
            f"--reference-out: references are of the {' and '.join(REFERENCE_SUITES)} suites, "
            f"not {suite!r}"
        )


@dataclass(frozen=True)
class Reference:
    """One reference file, read."""

    path: Path
    suite: str
    protocol: Protocol  # as it was run (the paper's figures attached for the paper suite)
    mission: str
    env: dict[str, Any]  # env_record's
    version: str  # the package's
    seeds: tuple[int, ...]
    max_steps: int | None
    driver_digest: str
    runs: list[dict[str, Any]]

    def runs_on(self, seeds: Iterable[int]) -> list[dict[str, Any]]:
        """Its runs on ``seeds`` (those it has), in the order of ``seeds``."""
        by_seed = {run["seed"]: run for run in self.runs}
        return [by_seed[seed] for seed in seeds if seed in by_seed]


def _protocol(record: dict[str, Any]) -> Protocol:
    papers = {p.name: p.paper for p in PAPER_PROTOCOLS} if record["suite"] == "paper" else {}
    kwargs = dict(record["env_kwargs"])
    scenario = kwargs.pop("scenario", None)
    return Protocol(
        record["protocol"],
        record["title"],
        record["env_id"],
        record["driver"],
        scenario=scenario,
        paper=papers.get(record["protocol"]),
        options=tuple(kwargs.items()),
        baselines=tuple(record["baselines"]),
        lane=bool(record["lane"]),
    )


def read_reference(path: Path) -> Reference:
    """One reference file.

    Raises:
        ReferenceError: it is not a reference of this layout (names the file).
    """
    try:
        record = json.loads(path.read_text())
        if record.get("format") != FORMAT:
            raise ReferenceError(
                f"{path}: reference format {record.get('format')!r}, this version reads "
                f"{FORMAT}: regenerate it ({WRITE_COMMAND.format(suite=record.get('suite'))})"
            )
        return Reference(
            path=path,
            suite=record["suite"],
            protocol=_protocol(record),
            mission=record["mission"],
            env=record["env"],
            version=record["version"],
            seeds=tuple(record["seeds"]),
            max_steps=record["max_steps"],
            driver_digest=record["driver_digest"],
            runs=record["runs"],
        )
    except (OSError, ValueError, KeyError, TypeError) as error:
        if isinstance(error, ReferenceError):
            raise
        raise ReferenceError(f"{path}: not a reference result ({error})") from None


def read_references(folder: str | Path, suite: str) -> list[Reference]:
    """Every reference of ``suite`` in ``folder`` (sorted by file name).

    Raises:
        ReferenceError: there is none: the message says how they are written.
    """
    folder = Path(folder)
    paths = sorted(folder.glob(f"{suite}__*.json")) if folder.is_dir() else []
    if not paths:
        raise ReferenceError(
            f"no reference results of the {suite} suite in {folder} yet: they are written by "
            f"'{WRITE_COMMAND.format(suite=suite)}'"
        )
    return [read_reference(path) for path in paths]


def check_reference(
    reference: Reference,
    seeds: Sequence[int],
    max_steps: int | None,
    *,
    every_seed: bool,
    env: dict[str, Any],
) -> tuple[int, ...]:
    """The seeds of ``seeds`` a run pairs on with ``reference``.

    Args:
        reference: The reference.
        seeds: The seeds of the run.
        max_steps: The run's step limit (None: whole episodes).
        every_seed: Require every seed of ``seeds`` in the reference (the standard seeds);
            else pair on those it has, at least one.
        env: :func:`env_record` of the reference's protocol now, at its ``digest_seed``.

    Raises:
        ReferenceError: the reference was made on another env (its id's version or its reset's
            digest differ), with another step limit, or without the seeds needed.
    """
    redo = f"regenerate the references ({WRITE_COMMAND.format(suite=reference.suite)})"
    name = reference.path
    if reference.env["env_id"] != env["env_id"] or reference.env["version"] != env["version"]:
        raise ReferenceError(
            f"{name}: made on {reference.env['env_id']} version {reference.env['version']}, "
            f"this is {env['env_id']} version {env['version']}: {redo}"
        )
    if reference.env["reset_digest"] != env["reset_digest"]:
        raise ReferenceError(
            f"{name}: made on another version of {env['env_id']} (package "
            f"{reference.version}; seed {env['digest_seed']} resets differently now, package "
            f"{cropnav_gym.__version__}): {redo}"
        )
    if reference.max_steps != max_steps:
        raise ReferenceError(
            f"{name}: its runs have {_limit(reference.max_steps)}, this run "
            f"{_limit(max_steps)}: give the same limit"
        )
    held = set(reference.seeds)
    common = tuple(seed for seed in seeds if seed in held)
    missing = [seed for seed in seeds if seed not in held]
    if (every_seed and missing) or not common:
        span = f"{min(reference.seeds)}–{max(reference.seeds)}" if reference.seeds else "none"
        raise ReferenceError(
            f"{name}: holds {len(reference.seeds)} seeds ({span}); this run's seeds "
            f"{seeds[0]}–{seeds[-1]} are not all among them ({len(missing)} missing): ask for "
            f"at most {len(reference.seeds)} seeds, or {redo}"
        )
    return common


def _limit(steps: int | None) -> str:
    return "whole episodes" if steps is None else f"--max-steps {steps}"
