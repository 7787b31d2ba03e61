"""``--engine ray``: the experiment runner's tasks as Ray tasks give the local runner's records
and tables (the ray extra; skipped without it), and the CLI checks the engine's options."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from cropnav_gym.cli import main
from cropnav_gym.experiments import PAPER_PROTOCOLS
from cropnav_gym.experiments.runner import Task, run_tasks

GNSS_ONLY, CROPNAV = (
    next(p for p in PAPER_PROTOCOLS if p.name == n) for n in ("gnss_only", "cropnav")
)
#: What differs between two runs of the same episode: the wall clock.
TIMING = {"wall_time_s", "steps_per_s"}
HAS_RAY = importlib.util.find_spec("ray") is not None


@pytest.fixture(scope="module")
def local_ray():
    """One single-CPU Ray for the module; run_tasks uses a Ray that is up and leaves it up."""
    ray = pytest.importorskip("ray")
    from cropnav_gym.ray.envs import runtime_env

    ray.init(num_cpus=1, runtime_env=runtime_env(), log_to_driver=False, include_dashboard=False)
    yield ray
    ray.shutdown()


def test_ray_tasks_give_the_local_runners_records_in_task_order(local_ray) -> None:
    tasks = [Task(GNSS_ONLY, 1, 40), Task(CROPNAV, 1, 40), Task(GNSS_ONLY, 2, 40)]
    local = run_tasks(tasks, workers=1, progress=False)
    on_ray = run_tasks(tasks, engine="ray", progress=False)
    assert local_ray.is_initialized()  # a Ray that was up stays up
    assert [(r["protocol"], r["seed"]) for r in on_ray] == [
        (t.protocol.name, t.seed) for t in tasks
    ]
    for a, b in zip(local, on_ray, strict=True):
        assert {k: v for k, v in a.items() if k not in TIMING} == {
            k: v for k, v in b.items() if k not in TIMING
        }
    assert on_ray[0]["trajectory"] != on_ray[2]["trajectory"]  # seeds differ


def test_experiment_on_ray_writes_the_local_table(local_ray, tmp_path: Path) -> None:
    common = ["-q", "experiment", "paper", "--seeds", "1", "--max-steps", "30", "--no-video"]
    common += ["--only", "cropnav"]
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    assert main([*common, "--engine", "ray", "--out", str(tmp_path / "ray")]) == 0
    for name in ("table.md", "table.csv"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()


def test_engine_options_are_checked_before_any_run(capsys) -> None:
    assert main(["experiment", "paper", "--ray-address", "auto"]) == 2
    assert "--engine ray" in capsys.readouterr().err
    assert main(["experiment", "paper", "--ray-ship-package"]) == 2
    assert "--ray-ship-package" in capsys.readouterr().err
    argv = ["experiment", "paper", "--engine", "ray", "--ray-address", "auto", "--workers", "2"]
    assert main(argv) == 2
    assert "--workers" in capsys.readouterr().err


@pytest.mark.skipif(HAS_RAY, reason="ray is installed here")
def test_engine_ray_without_the_extra_is_one_line(capsys) -> None:
    assert main(["experiment", "paper", "--engine", "ray", "--quick"]) == 2
    assert "ray extra" in capsys.readouterr().err
    with pytest.raises(ModuleNotFoundError, match="ray extra"):
        run_tasks([Task(CROPNAV, 0, 5)], engine="ray")
