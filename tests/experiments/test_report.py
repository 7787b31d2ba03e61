"""Table I arithmetic: totals, the bootstrap interval, and the written formats."""

from __future__ import annotations

import csv
import io
import json
import math

import pytest

from cropnav_gym.experiments.protocols import PAPER_PROTOCOLS
from cropnav_gym.experiments.report import (
    csv_table,
    json_ready,
    markdown_runs,
    markdown_table,
    summarise,
)

CROPNAV = PAPER_PROTOCOLS[2]


def _run(
    distance: float,
    interventions: int,
    *,
    recoveries: int = 0,
    contacts: int = 0,
    lateral: float | None = 0.02,
    in_row: float = 100.0,
    success: bool = True,
) -> dict:
    return {
        "protocol": CROPNAV.name,
        "seed": 0,
        "distance_m": distance,
        "interventions": interventions,
        "recoveries": recoveries,
        "contacts": contacts,
        "lateral_rms_m": lateral,
        "in_row_s": in_row,
        "success": success,
        "sim_time_s": 800.0,
        "m_per_intervention": distance / interventions if interventions else "inf",
    }


def test_totals_follow_the_papers_definition() -> None:
    # the paper's CropNav block: six runs of ≈ 590 m, four interventions in all -> 885 m
    runs = [
        _run(590.0, n, recoveries=r) for n, r in [(0, 1), (2, 0), (1, 5), (1, 1), (0, 11), (0, 0)]
    ]
    summary = summarise(CROPNAV, runs)
    assert summary.runs == 6
    assert summary.interventions == 4
    assert summary.recoveries == 18
    assert summary.m_per_intervention == pytest.approx(6 * 590.0 / 4)
    assert summary.m_per_intervention_low <= summary.m_per_intervention
    assert summary.m_per_intervention <= summary.m_per_intervention_high
    assert summary.paper_m_per_intervention == 885.0


def test_no_intervention_is_infinite_and_the_interval_too() -> None:
    summary = summarise(CROPNAV, [_run(580.0, 0), _run(581.0, 0)])
    assert math.isinf(summary.m_per_intervention)
    assert math.isinf(summary.m_per_intervention_low)
    assert "∞" in markdown_table([summary])


def test_interval_spreads_with_the_seeds_and_is_seeded() -> None:
    runs = [_run(580.0, n) for n in (0, 0, 0, 1, 3, 0, 2, 0)]
    first, again = summarise(CROPNAV, runs, seed=3), summarise(CROPNAV, runs, seed=3)
    assert first == again
    assert first.m_per_intervention_low < first.m_per_intervention < first.m_per_intervention_high


def test_lateral_rms_is_pooled_over_in_row_time() -> None:
    runs = [_run(100.0, 1, lateral=0.03, in_row=300.0), _run(100.0, 1, lateral=0.01, in_row=100.0)]
    summary = summarise(CROPNAV, runs)
    assert summary.lateral_rms_m == pytest.approx(math.sqrt((0.03**2 * 300 + 0.01**2 * 100) / 400))
    never = summarise(CROPNAV, [_run(10.0, 0, lateral=None, in_row=0.0)])
    assert math.isnan(never.lateral_rms_m)


def test_contacts_per_100m_and_success_rate() -> None:
    runs = [_run(200.0, 0, contacts=10, success=True), _run(300.0, 1, contacts=40, success=False)]
    summary = summarise(CROPNAV, runs)
    assert summary.contacts_per_100m == pytest.approx(10.0)
    assert summary.success_rate == pytest.approx(0.5)


def test_no_runs_is_an_error() -> None:
    with pytest.raises(ValueError, match="no runs"):
        summarise(CROPNAV, [])


def test_written_formats() -> None:
    runs = [_run(580.0, 2), _run(580.0, 0)]
    summary = summarise(CROPNAV, runs)
    rows = list(csv.DictReader(io.StringIO(csv_table([summary]))))
    assert rows[0]["protocol"] == "cropnav"
    assert float(rows[0]["m_per_intervention"]) == pytest.approx(580.0)
    table = markdown_table([summary])
    assert "| CropNav w/ recovery | 2 | 1160 |" in table
    assert "885 (6)" in table
    assert markdown_runs(runs).count("\n") == 4  # header, rule, two runs
    text = json.dumps(json_ready({"a": math.inf, "b": [math.nan, 1.0]}), allow_nan=False)
    assert json.loads(text) == {"a": "inf", "b": [None, 1.0]}
