"""The experiment runner's tasks as Ray tasks (``cropnav experiment --engine ray``).

Each (protocol, seed) :class:`~cropnav_gym.experiments.runner.Task` runs as one Ray task
through the same :func:`~cropnav_gym.experiments.runner.run_task` the local process pool calls,
so a Ray worker keeps the same per-process cache of envs and drivers, and the records are the
local runner's, bit for bit. Results come back in task order, whichever finishes first.

Ray is started here with ``num_cpus=workers`` (this machine only) unless ``address`` names a
running cluster (``ray start --head`` prints it; ``"auto"`` finds one on this node). A Ray
session that is already up in this process is used as it is and left running.
"""

from __future__ import annotations

import logging
from typing import Any

import ray

from cropnav_gym.experiments.runner import (
    ResultHook,
    Task,
    default_workers,
    progress_bar,
    report_progress,
    run_task,
)
from cropnav_gym.ray.envs import start_ray

logger = logging.getLogger(__name__)

# A run is one single-threaded episode: one CPU each, as the local pool's processes.
_run_task = ray.remote(num_cpus=1)(run_task)


def run_tasks(
    tasks: list[Task],
    workers: int | None = None,
    progress: bool | None = None,
    address: str | None = None,
    ship_package: bool = False,
    on_result: ResultHook | None = None,
) -> list[dict[str, Any]]:
    """Run every task on Ray; results in task order, each also handed to ``on_result`` as it
    arrives.

    ``workers`` is the number of CPUs a local Ray is started with (default: one per CPU this
    process may use); with ``address``, the cluster's own CPUs decide and ``workers`` must be
    None. ``ship_package`` uploads this ``cropnav_gym`` to the workers
    (:func:`~cropnav_gym.ray.envs.runtime_env`).
    """
    if address is not None and workers is not None:
        raise ValueError("workers: a cluster at an address has its own CPUs; give one or other")
    workers = default_workers() if workers is None and address is None else workers
    if workers is not None and workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    started = start_ray(workers, address, ship_package)
    if started:
        logger.info("ray: %s CPUs", ray.cluster_resources().get("CPU"))
    try:
        return _gather(tasks, progress, on_result)
    finally:
        if started:
            ray.shutdown()


def _gather(
    tasks: list[Task], progress: bool | None, on_result: ResultHook | None
) -> list[dict[str, Any]]:
    index_of = {_run_task.remote(task): i for i, task in enumerate(tasks)}
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    pending = list(index_of)
    with progress_bar(len(tasks), "runs (ray)", progress) as bar:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                record = ray.get(ref)
                results[index_of[ref]] = record
                report_progress(bar, record, on_result)
    return [result for result in results if result is not None]
