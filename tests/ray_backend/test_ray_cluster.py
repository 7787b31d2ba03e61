"""Joining a running cluster (``--ray-address``): a head and a second node, started on this
machine by Ray's own ``cluster_utils`` (two raylets, as two machines would run), take the
runner's tasks at the head's address, with the package shipped to them; the records are the
local runner's, and both nodes' CPUs are offered to the job."""

from __future__ import annotations

import pytest

pytest.importorskip("ray")

import ray
from ray.cluster_utils import Cluster

from cropnav_gym.cli import main
from cropnav_gym.experiments import PAPER_PROTOCOLS
from cropnav_gym.experiments.runner import Task, run_tasks

pytestmark = pytest.mark.slow
GNSS_ONLY, CROPNAV = (
    next(p for p in PAPER_PROTOCOLS if p.name == n) for n in ("gnss_only", "cropnav")
)
TIMING = {"wall_time_s", "steps_per_s"}


@pytest.fixture(scope="module")
def two_node_cluster():
    cluster = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False}
    )
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    yield cluster
    cluster.shutdown()


# First of the module: its one run compiles the stack's numba kernels in the shipped copy, once
# for the cluster (both nodes unpack the package into the session's one folder, and the
# kernels cache beside it), so the next test's three runs on two nodes find them compiled
# instead of compiling on both nodes at once.
def test_the_cli_joins_the_cluster_at_its_address(two_node_cluster, tmp_path) -> None:
    argv = ["-q", "experiment", "paper", "--seeds", "1", "--max-steps", "20", "--no-video"]
    argv += ["--only", "cropnav", "--engine", "ray", "--ray-address", two_node_cluster.address]
    assert main([*argv, "--ray-ship-package", "--out", str(tmp_path / "cluster")]) == 0
    local = ["-q", "experiment", "paper", "--seeds", "1", "--max-steps", "20", "--no-video"]
    assert (
        main([*local, "--only", "cropnav", "--workers", "1", "--out", str(tmp_path / "here")]) == 0
    )
    for name in ("table.md", "table.csv"):
        assert (tmp_path / "cluster" / name).read_text() == (tmp_path / "here" / name).read_text()


def test_tasks_on_a_two_node_cluster_give_the_local_records(two_node_cluster) -> None:
    tasks = [Task(GNSS_ONLY, 1, 30), Task(CROPNAV, 1, 30), Task(CROPNAV, 2, 30)]
    address = two_node_cluster.address
    on_cluster = run_tasks(tasks, engine="ray", address=address, progress=False, ship_package=True)
    assert not ray.is_initialized()  # the driver left; the cluster goes on
    local = run_tasks(tasks, workers=1, progress=False)
    for a, b in zip(local, on_cluster, strict=True):
        assert {k: v for k, v in a.items() if k not in TIMING} == {
            k: v for k, v in b.items() if k not in TIMING
        }
    ray.init(address=address, log_to_driver=False)
    try:
        alive = [node for node in ray.nodes() if node["Alive"]]
        assert len(alive) == 2 and ray.cluster_resources()["CPU"] == 2
    finally:
        ray.shutdown()
