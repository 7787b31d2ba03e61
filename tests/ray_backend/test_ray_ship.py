"""``--ray-ship-package``: the workers import an uploaded copy of this package (``runtime_env``
``py_modules``), package data included, and the runner's records on it are the local ones."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("ray")

import ray

import cropnav_gym
from cropnav_gym.experiments import PAPER_PROTOCOLS
from cropnav_gym.experiments.protocols import Protocol
from cropnav_gym.experiments.runner import Task, run_tasks
from cropnav_gym.ray.envs import runtime_env

CROPNAV = next(p for p in PAPER_PROTOCOLS if p.name == "cropnav")
#: The oracle on the stack's env: a run of the shipped env, sensors and runner whose numba
#: kernels compile in seconds in a fresh Ray's unpacked copy (the stack's take a minute or more;
#: tests/ray_backend/test_ray_cluster.py runs the stack on a shipped copy).
ORACLE = Protocol("oracle", "oracle", CROPNAV.env_id, "oracle")
TIMING = {"wall_time_s", "steps_per_s"}


def test_workers_import_the_uploaded_package_with_its_package_data() -> None:
    def where_cropnav_gym_is() -> tuple[str, str]:
        """In a Ray worker: the imported package's folder, and a preset scenario's file."""
        import cropnav_gym
        from cropnav_gym.shipped import scenario_file

        return str(Path(cropnav_gym.__file__).parent), str(scenario_file("gappy_stand"))

    env = runtime_env(ship_package=True)
    ray.init(num_cpus=1, runtime_env=env, log_to_driver=False, include_dashboard=False)
    try:
        package, scenario = ray.get(ray.remote(where_cropnav_gym_is).remote())
    finally:
        ray.shutdown()
    here = Path(cropnav_gym.__file__).parent.resolve()
    assert Path(package).resolve() != here and "runtime_resources" in package
    assert Path(scenario).name == "gappy_stand.yaml" and Path(scenario).is_relative_to(package)


def test_runs_on_the_shipped_package_give_the_local_records() -> None:
    task = Task(ORACLE, 1, 20)
    (shipped,) = run_tasks([task], workers=1, progress=False, engine="ray", ship_package=True)
    (local,) = run_tasks([task], workers=1, progress=False)
    assert shipped["steps"] == 20
    assert {k: v for k, v in shipped.items() if k not in TIMING} == {
        k: v for k, v in local.items() if k not in TIMING
    }


def test_shipping_needs_a_ray_this_call_starts() -> None:
    ray.init(num_cpus=1, log_to_driver=False, include_dashboard=False)
    try:
        with pytest.raises(ValueError, match="ship_package"):
            run_tasks([Task(CROPNAV, 1, 5)], progress=False, engine="ray", ship_package=True)
    finally:
        ray.shutdown()
