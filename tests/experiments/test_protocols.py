"""The paper's protocols and the stress suite."""

from __future__ import annotations

from pathlib import Path

import pytest

import cropnav_gym
from cropnav_gym.experiments.protocols import (
    PAPER_PROTOCOLS,
    Protocol,
    stress_protocols,
    suite_protocols,
)

REPO = Path(__file__).resolve().parents[2]


def test_paper_protocols_are_table_one() -> None:
    names = [p.name for p in PAPER_PROTOCOLS]
    assert names == ["gnss_only", "no_recovery", "cropnav", "long_path"]
    assert [p.paper.m_per_intervention for p in PAPER_PROTOCOLS] == [120.0, 290.0, 885.0, 2400.0]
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
