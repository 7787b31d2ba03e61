"""The paper's protocols and the stress suite."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import cropnav_gym
from cropnav_gym.envs.tasks import tasks_of
from cropnav_gym.experiments.protocols import (
    PAPER_PROTOCOLS,
    PAPER_STACK,
    TUNED_STACK,
    Protocol,
    learned_protocols,
    stress_protocols,
    suite_protocols,
    task_baselines,
)

REPO = Path(__file__).resolve().parents[2]


def test_paper_protocols_are_table_one() -> None:
    names = [p.name for p in PAPER_PROTOCOLS]
    assert names == ["gnss_only", "no_recovery", "cropnav", "cropnav_engineered", "long_path"]
    # the engineered stack's row is the benchmark's own: the paper reports no result for it
    paper = {p.name: p.paper for p in PAPER_PROTOCOLS}
    assert paper.pop("cropnav_engineered") is None
    assert [r.m_per_intervention for r in paper.values()] == [120.0, 290.0, 885.0, 2400.0]
    assert all(p.env_id in cropnav_gym.ENV_IDS for p in PAPER_PROTOCOLS)


def test_stress_suite_runs_every_scenario_file(tmp_path: Path) -> None:
    protocols = stress_protocols(REPO / "envs")
    files = sorted((REPO / "envs").glob("*.yaml"))
    assert len(files) >= 5
    assert len(protocols) == 3 * len(files)
    assert {p.scenario for p in protocols} == {str(f) for f in files}
    with pytest.raises(FileNotFoundError, match="no scenario files"):
        stress_protocols(tmp_path)


def test_unknown_suite_and_driver() -> None:
    with pytest.raises(ValueError, match="suite: unknown 'tabel'"):
        suite_protocols("tabel")
    with pytest.raises(ValueError, match="driver: unknown 'autopilot'"):
        Protocol("x", "x", "CropNav-v0", "autopilot")


def fake_agent(folder: Path, env_id: str) -> None:
    """What learned_protocols reads of an agent: a model.zip and its one-recipe config.yml."""
    folder.mkdir(parents=True)
    (folder / "model.zip").write_bytes(b"")
    (folder / "config.yml").write_text(yaml.safe_dump({env_id: {"n_timesteps": 64}}))


def test_every_learned_agent_has_the_papers_stack_and_a_hand_built_rule(tmp_path: Path) -> None:
    agents = tmp_path / "agents"
    fake_agent(agents / "ppo_supervisor", "CropNav-Supervisor-v0")
    protocols = {p.name: p for p in learned_protocols(agents)}
    for field in ("serpentine", "random"):
        learned = protocols[f"{field}/ppo_supervisor"]
        assert learned.baselines == (f"{field}/cropnav", f"{field}/cropnav-hold")
        assert protocols[f"{field}/cropnav"].driver == "cropnav"
        assert protocols[f"{field}/cropnav-hold"].driver == "cropnav-hold"
        assert protocols[f"{field}/cropnav-hold"].env_id == protocols[f"{field}/cropnav"].env_id
    assert not any(p.baselines for p in protocols.values() if p.driver.startswith("cropnav"))
    for task in tasks_of("missions"):  # every task around the stack has its hand-built rule
        rules = task_baselines(task, agents)
        assert rules[0] == PAPER_STACK and (len(rules) > 1 or task.id == "CropNav-Assist-v0")


def test_the_assist_is_compared_with_a_tuned_stack_when_there_is_one(tmp_path: Path) -> None:
    agents = tmp_path / "agents"
    fake_agent(agents / "ppo_assist", "CropNav-Assist-v0")
    alone = {p.name: p for p in learned_protocols(agents)}
    assert alone["serpentine/ppo_assist"].baselines == ("serpentine/cropnav",)
    (agents / TUNED_STACK).write_text("mpc: {}\n")
    protocols = {p.name: p for p in learned_protocols(agents)}
    assert protocols["serpentine/ppo_assist"].baselines == (
        "serpentine/cropnav",
        "serpentine/cropnav-tuned",
    )
    assert protocols["random/cropnav-tuned"].driver == f"cropnav:{agents / TUNED_STACK}"
    assert "serpentine/cropnav-hold" not in protocols  # the supervisor's rule, not the assist's


def test_a_row_follower_is_compared_with_the_stack_as_a_row_follower(tmp_path: Path) -> None:
    agents = tmp_path / "agents"
    fake_agent(agents / "ppo_row_follow", "CropNav-RowFollow-v0")
    protocols = {p.name: p for p in learned_protocols(agents)}
    stack, learned = protocols["lanes/row-follower"], protocols["lanes/ppo_row_follow"]
    assert stack.driver == "row-follower" and stack.lane and learned.lane
    assert learned.baselines == ("lanes/row-follower",)
    assert stack.env_kwargs["intervention"] == "terminate"
