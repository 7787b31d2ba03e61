"""The learned suite by task: oracle, strongest baseline, IQM over seeds, every-seed verdict."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy import stats

from cropnav_gym.experiments.by_task import markdown_task_verdicts, task_verdicts
from cropnav_gym.experiments.experiment import comparisons_of
from cropnav_gym.experiments.protocols import Protocol

pytest.importorskip("rliable")

TASK = "CropNav-Supervisor-v1"
SEEDS = range(1_000_000, 1_000_040)


def _runs(name: str, per_km: float, rng: np.random.Generator) -> list[dict[str, Any]]:
    """Runs of 1 km each whose interventions are Poisson with mean ``per_km``."""
    return [
        {
            "protocol": name,
            "seed": seed,
            "distance_m": 1000.0,
            "interventions": int(rng.poisson(per_km)),
            "contacts": int(rng.poisson(5.0)),
            "lateral_rms_m": 0.02,
            "success": True,
        }
        for seed in SEEDS
    ]


@pytest.fixture(scope="module")
def suite() -> tuple[tuple[Protocol, ...], dict[str, list[dict[str, Any]]]]:
    rng = np.random.default_rng(3)
    baselines = ("f/cropnav", "f/cropnav-hold")
    protocols = [
        Protocol("f/cropnav", "f: the paper's stack", "CropNav-Serpentine-v0", "cropnav"),
        Protocol("f/cropnav-hold", "f: the hold rule", "CropNav-Serpentine-v0", "cropnav-hold"),
        Protocol("f/oracle-supervisor", "f: oracle", "CropNav-Serpentine-v0", "oracle-supervisor"),
    ]
    rates = {"f/cropnav": 3.0, "f/cropnav-hold": 1.5, "f/oracle-supervisor": 0.5}
    # PPO's four seeds far below the hold rule; QR-DQN's two at the paper's stack's rate
    for algo, seed, rate in [("ppo_sv1", s, 0.2 + 0.05 * s) for s in range(4)] + [
        ("qrdqn_sv1", s, 3.0) for s in range(2)
    ]:
        name = f"f/{algo}_seed{seed}"
        protocols.append(
            Protocol(name, f"f: {name[2:]} (X)", TASK, f"ppo:{name}", baselines=baselines)
        )
        rates[name] = rate
    by_protocol = {p.name: _runs(p.name, rates[p.name], rng) for p in protocols}
    return tuple(protocols), by_protocol


def test_the_strongest_baseline_oracle_iqm_and_every_seed_verdict(suite) -> None:
    protocols, by_protocol = suite
    comparisons, _ = comparisons_of(protocols, by_protocol)
    (task,) = task_verdicts(protocols, by_protocol, comparisons, reps=2000)
    assert (task.field, task.env_id, task.metric) == ("f", TASK, "interventions_per_km")

    def mean(name: str) -> float:
        return float(np.mean([r["interventions"] for r in by_protocol[name]]))  # 1 km each

    assert task.strongest.protocol == "f/cropnav-hold"
    assert task.strongest.score == pytest.approx(mean("f/cropnav-hold"))
    assert [b.protocol for b in task.baselines] == ["f/cropnav-hold", "f/cropnav"]
    assert task.oracle is not None and task.oracle.score == pytest.approx(
        mean("f/oracle-supervisor")
    )
    assert task.oracle.events == sum(r["interventions"] for r in by_protocol["f/oracle-supervisor"])

    ppo, qrdqn = task.algorithms
    assert (ppo.algorithm, ppo.seeds, qrdqn.algorithm, qrdqn.seeds) == (
        "ppo_sv1",
        4,
        "qrdqn_sv1",
        2,
    )
    agent_means = [mean(f"f/ppo_sv1_seed{s}") for s in range(4)]
    assert ppo.iqm == pytest.approx(stats.trim_mean(agent_means, 0.25))  # the middle two
    assert ppo.low <= ppo.iqm <= ppo.high
    assert ppo.beating == 4 and ppo.every_seed_beats
    assert qrdqn.beating == 0 and not qrdqn.every_seed_beats
    for agent in task.agents:
        assert agent.difference.baseline == pytest.approx(task.strongest.score)
        assert agent.verdict == ("beats" if agent.algorithm == "ppo_sv1" else "worse")
    assert [a.seed for a in task.agents] == [0, 1, 2, 3, 0, 1]

    text = markdown_task_verdicts([task])
    assert "### f: CropNav-Supervisor-v1, interventions / km" in text
    assert "| **strongest baseline**: the hold rule |" in text
    assert "| ppo_sv1 | 4 |" in text and "| 4 of 4 (every seed) |" in text
    assert "| qrdqn_sv1 | 2 |" in text and "| 0 of 2 |" in text


def test_no_trained_agent_no_section(suite) -> None:
    protocols, by_protocol = suite
    baselines = tuple(p for p in protocols if not p.baselines)
    comparisons, _ = comparisons_of(baselines, by_protocol)
    assert task_verdicts(baselines, by_protocol, comparisons) == []
    assert markdown_task_verdicts([]) == ""
