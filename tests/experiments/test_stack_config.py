"""One stack config: the runners load it (``--agent PATH``), and every results folder records
the config resolved from it, its digest and the dependency versions."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import cropnav_gym
from cropnav_gym.cli import main
from cropnav_gym.config import to_dict
from cropnav_gym.experiments.drivers import STACK_DRIVERS, make_driver
from cropnav_gym.experiments.experiment import config_digest
from cropnav_gym.stack.agent_config import AgentConfig

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def slow_stack(tmp_path: Path) -> Path:
    """A sparse override: the shipped file with the cruise speed halved."""
    path = tmp_path / "slow_stack.yaml"
    text = (ROOT / "agents" / "cropnav.yaml").read_text()
    assert "  speed: 0.6" in text
    path.write_text(text.replace("  speed: 0.6", "  speed: 0.3"))
    return path


def test_every_stack_driver_takes_the_config(slow_stack: Path) -> None:
    for name in STACK_DRIVERS:
        driver = make_driver(name, str(slow_stack))
        assert driver.agent.config.reference.speed == 0.3, name
        assert "slow_stack.yaml" in driver.label, name
    assert make_driver("cropnav").agent.config.reference.speed == 0.6
    # an ablation applies on top of the file's config
    assert not make_driver("gnss-only", str(slow_stack)).agent.config.supervisor.row_following


def test_serpentine_drives_the_stack_the_agent_option_names(
    tmp_path: Path, slow_stack: Path
) -> None:
    def run(*extra: str) -> dict:
        out = tmp_path / f"run{len(extra)}"
        args = ["-q", "serpentine", "--env-id", "CropNav-v0", "--seed", "3", "--max-steps", "60"]
        assert main([*args, "--out", str(out), *extra]) == 0
        return json.loads(out.with_name(out.name + ".json").read_text())

    default, slow = run(), run("--agent", str(slow_stack))
    assert "slow_stack.yaml" in slow["driver"] and "slow_stack.yaml" not in default["driver"]
    assert slow["distance_m"] < default["distance_m"]


def test_agent_option_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], slow_stack: Path
) -> None:
    old = tmp_path / "old.yaml"
    old.write_text("control_mu_min: 0.5\n")
    render = ["render", "--env-id", "CropNav-v0", "--steps", "1", "--out", str(tmp_path / "f")]
    assert main([*render, "--agent", str(old)]) == 2
    assert "agent.control_mu_min: moved to mpc.mu_floor" in capsys.readouterr().err
    # the oracle is not the stack: a stack config for it is a mistake, said so
    assert main([*render, "--driver", "oracle", "--agent", str(slow_stack)]) == 2
    assert "--agent configures the stack" in capsys.readouterr().err
    assert main([*render, "--agent", str(slow_stack)]) == 0
    experiment = ["experiment", "paper", "--quick", "--no-video", "--out", str(tmp_path / "x")]
    assert main([*experiment, "--agent", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err


def test_results_folder_records_the_resolved_config_its_hash_and_versions(
    tmp_path: Path, slow_stack: Path
) -> None:
    out = tmp_path / "results"
    args = ["-q", "experiment", "paper", "--quick", "--max-steps", "10", "--workers", "1"]
    args += ["--no-video", "--only", "cropnav", "--out", str(out), "--agent", str(slow_stack)]
    assert main(args) == 0
    provenance = json.loads((out / "provenance.json").read_text())
    resolved = to_dict(AgentConfig.from_yaml(slow_stack))
    assert provenance["agent"]["path"] == str(slow_stack)
    assert provenance["agent"]["config"] == resolved  # every key, the override applied
    assert provenance["agent"]["config"]["reference"]["speed"] == 0.3
    assert provenance["agent"]["sha256"] == config_digest(resolved)
    assert provenance["agent"]["sha256"] != config_digest(to_dict(AgentConfig()))
    versions = provenance["versions"]
    assert {"python", "cropnav_gym", "numpy", "casadi", "pymunk", "gymnasium"} <= set(versions)
    assert versions["cropnav_gym"] == cropnav_gym.__version__
    # the runs themselves were driven with it (in the workers, through the task)
    runs = json.loads((out / "runs.json").read_text())["runs"]
    assert runs and all("slow_stack.yaml" in run["driver"] for run in runs)


def test_the_defaults_are_recorded_without_an_agent_option(tmp_path: Path) -> None:
    from cropnav_gym.experiments.experiment import stack_provenance

    provenance = stack_provenance(None)
    assert provenance["agent"]["path"] is None
    assert provenance["agent"]["config"] == to_dict(AgentConfig())


def test_provenance_identifies_each_trained_agent_and_stack_config(tmp_path) -> None:
    import hashlib

    from cropnav_gym.experiments.experiment import driver_provenance
    from cropnav_gym.experiments.protocols import Protocol

    tuned = tmp_path / "tuned.yaml"
    tuned.write_text("mpc:\n  r: [1.0, 0.2]\n")
    agent = Path(__file__).resolve().parents[2] / "agents" / "ppo_supervisor"
    protocols = [
        Protocol("a/stack", "the stack", "CropNav-v0", "cropnav"),
        Protocol("a/tuned", "tuned", "CropNav-v0", f"cropnav:{tuned}"),
        Protocol("a/ppo", "ppo", "CropNav-Supervisor-v0", f"ppo:{agent}"),
    ]
    records = driver_provenance(protocols)
    assert set(records) == {"a/tuned", "a/ppo"}  # a named driver needs no file identified
    assert (
        records["a/tuned"]["sha256"]
        == config_digest(to_dict(AgentConfig.from_yaml(tuned)))
        != config_digest(to_dict(AgentConfig()))
    )
    state = json.loads((agent / "state.json").read_text())
    ppo = records["a/ppo"]
    assert ppo["recipe_hash"] == state["recipe_hash"] and ppo["timesteps"] == state["num_timesteps"]
    assert ppo["model_sha256"] == hashlib.sha256((agent / "model.zip").read_bytes()).hexdigest()
