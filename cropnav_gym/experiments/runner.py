"""Run protocols over seeds, in parallel worker processes, with a progress bar.

Two engines run the same tasks (:data:`ENGINES`): ``local``, this module's process pool, and
``ray``, each task a Ray task (:mod:`cropnav_gym.ray.experiments`, the ``ray`` extra), locally
or on a cluster at an address.

Every run is one (protocol, seed) task. A worker process builds each env and driver once and
reuses them for its later tasks (building the stack's casadi solvers takes a second; an episode
is reset from its seed, so reuse changes nothing). Results come back in task order whatever the
order they finish in, so the same seeds give the same table.
"""

from __future__ import annotations

import importlib
import logging
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from tqdm import tqdm

from cropnav_gym.experiments.drivers import Driver, make_driver
from cropnav_gym.experiments.episode import episode_metrics, run_episode
from cropnav_gym.experiments.protocols import Protocol

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Task:
    """One run."""

    protocol: Protocol
    seed: int
    max_steps: int | None = None
    agent: str | None = None  # the stack drivers' config YAML (None: the defaults)


#: [control steps] A run digests its first this many actions and true poses (30 s of driving,
#: into the first row): the run store's check that a stored run still behaves as now.
BEHAVIOUR_STEPS = 300


def behaviour_steps(max_steps: int | None) -> int:
    """The steps a run of at most ``max_steps`` steps digests."""
    return BEHAVIOUR_STEPS if max_steps is None else min(BEHAVIOUR_STEPS, max_steps)


#: Called with each finished run's record as it arrives (e.g. to store it on disk).
ResultHook = Callable[[dict[str, Any]], None]

#: Per-process cache: (env id, its keywords) -> env and (driver name, stack config) -> driver.
_ENVS: dict[tuple[str, str], gym.Env] = {}
_DRIVERS: dict[tuple[str, str | None], Driver] = {}


def cached_env(protocol: Protocol) -> gym.Env:
    """This process's env of ``protocol`` (made on first use, then reused)."""
    key = (protocol.env_id, repr(sorted(protocol.env_kwargs.items())))
    if key not in _ENVS:
        import cropnav_gym  # noqa: F401  (registers the ids in a fresh worker)

        _ENVS[key] = gym.make(protocol.env_id, **protocol.env_kwargs)
    return _ENVS[key]


def cached_driver(name: str, agent: str | None = None) -> Driver:
    """This process's driver ``name`` with stack config ``agent`` (made on first use)."""
    if (name, agent) not in _DRIVERS:
        _DRIVERS[name, agent] = make_driver(name, agent)
    return _DRIVERS[name, agent]


def run_task(task: Task) -> dict[str, Any]:
    """One run: the episode's metrics plus the protocol's name and the driven path."""
    protocol = task.protocol
    episode = run_episode(
        cached_env(protocol),
        task.seed,
        cached_driver(protocol.driver, task.agent),
        task.max_steps,
        progress=False,
        digest_steps=behaviour_steps(task.max_steps),
    )
    record = episode_metrics(protocol.env_id, task.seed, episode)
    record["protocol"] = protocol.name
    record["scenario"] = protocol.scenario
    # JSON has no NaN: the breaks in the path (interventions) become None
    record["trajectory"] = [
        None if x != x else [round(float(x), 3), round(float(y), 3)] for x, y in episode.trajectory
    ]
    return record


def default_workers() -> int:
    """One worker per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


#: Engine name -> "module:function" running a list of tasks, results in task order. Entry
#: points are strings, as Gymnasium's are, so that ``ray`` is imported only when it is asked
#: for (an optional dependency) and the experiments do not import the layer above them.
ENGINES: dict[str, str] = {
    "local": "cropnav_gym.experiments.runner:run_tasks_local",
    "ray": "cropnav_gym.ray.experiments:run_tasks",
}


def run_tasks(
    tasks: list[Task],
    workers: int | None = None,
    progress: bool | None = None,
    engine: str = "local",
    address: str | None = None,
    ship_package: bool = False,
    on_result: ResultHook | None = None,
) -> list[dict[str, Any]]:
    """Run every task on ``engine`` (a key of :data:`ENGINES`), results in task order.

    ``address`` is a Ray cluster's (``ray`` only; None starts Ray on this machine);
    ``ship_package`` uploads this package to Ray's workers (``ray`` only); ``on_result`` is
    called with each record as it arrives (in the order the runs finish).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine: one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "local":
        if address is not None:
            raise ValueError("address: only the ray engine joins a cluster")
        if ship_package:
            raise ValueError("ship_package: only the ray engine ships the package")
        return run_tasks_local(tasks, workers, progress, on_result)
    return _engine(engine)(
        tasks,
        workers=workers,
        progress=progress,
        address=address,
        ship_package=ship_package,
        on_result=on_result,
    )


def _engine(name: str) -> Callable[..., list[dict[str, Any]]]:
    module, _, function = ENGINES[name].partition(":")
    try:
        return getattr(importlib.import_module(module), function)
    except ModuleNotFoundError as error:
        if error.name is not None and error.name.split(".")[0] == name:
            raise ModuleNotFoundError(
                f"the {name} engine needs the {name} extra: pip install -c "
                f"constraints-{name}.txt 'cropnav-gym[{name}]' (the README)",
                name=error.name,
            ) from error
        raise


def run_tasks_local(
    tasks: list[Task],
    workers: int | None = None,
    progress: bool | None = None,
    on_result: ResultHook | None = None,
) -> list[dict[str, Any]]:
    """Run every task (in ``workers`` processes; 1 = in this process), results in task order;
    ``on_result`` is called with each record as it arrives.

    The workers are spawned: a script that calls this must guard its top level with
    ``if __name__ == "__main__":``, as :mod:`multiprocessing` requires.
    """
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    with progress_bar(len(tasks), "runs", progress) as bar:
        if workers == 1 or len(tasks) == 1:
            for index, task in enumerate(tasks):
                results[index] = run_task(task)
                report_progress(bar, results[index], on_result)
        else:
            # spawn: fresh interpreters, nothing of the parent's solvers or threads inherited
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=context) as pool:
                futures = {pool.submit(run_task, task): i for i, task in enumerate(tasks)}
                for future in as_completed(futures):
                    index = futures[future]
                    results[index] = future.result()
                    report_progress(bar, results[index], on_result)
    return [result for result in results if result is not None]


def progress_bar(total: int, desc: str, progress: bool | None) -> tqdm:
    """The runs' bar: ``progress`` True, False, or None for "on a terminal"."""
    return tqdm(
        total=total, unit="run", desc=desc, disable=None if progress is None else not progress
    )


def report_progress(bar: tqdm, record: dict[str, Any], on_result: ResultHook | None = None) -> None:
    """One finished run on the progress bar (the count and the run's headline metrics), then
    handed to ``on_result``."""
    if on_result is not None:
        on_result(record)
    bar.update(1)
    bar.set_postfix_str(
        f"{record['protocol']} seed {record['seed']}: {record['distance_m']:.0f} m, "
        f"{record['interventions']} interventions",
        refresh=False,
    )
