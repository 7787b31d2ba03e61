"""Table I arithmetic: totals, the bootstrap interval, the written formats, and the paired
comparisons of an agent with its baselines."""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any

import numpy as np
import pytest

from cropnav_gym.experiments.protocols import PAPER_PROTOCOLS, SERPENTINE, Protocol
from cropnav_gym.experiments.report import (
    MIN_EVENTS,
    beats,
    bootstrap_interval,
    compare,
    compare_lanes,
    csv_table,
    json_ready,
    markdown_comparisons,
    markdown_lanes,
    markdown_runs,
    markdown_table,
    summarise,
    verdict,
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
    # each rate with the count of its events beside it
    assert "**580** (290–∞; n=2)" in table and "| 0.0 (n=0) |" in table
    assert markdown_runs(runs).count("\n") == 4  # header, rule, two runs
    text = json.dumps(json_ready({"a": math.inf, "b": [math.nan, 1.0]}), allow_nan=False)
    assert json.loads(text) == {"a": "inf", "b": [None, 1.0]}


def _binomial_quantile(n: int, p: float, q: float) -> int:
    """The smallest k with P(X <= k) >= q for X ~ Binomial(n, p)."""
    total = 0.0
    for k in range(n + 1):
        total += math.comb(n, k) * p**k * (1 - p) ** (n - k)
        if total >= q:
            return k
    return n


def test_bootstrap_of_a_mean_of_zeros_and_ones_is_the_binomial_quantiles() -> None:
    # a resample's mean of 10 ones among 24 values is Binomial(24, 10/24) / 24: its 5 % and
    # 95 % quantiles are 6/24 and 14/24, each 0.02 in probability from the next value, ten
    # standard errors of 10 000 resamples
    values = np.array([1.0] * 10 + [0.0] * 14)
    low, high = bootstrap_interval((values,), lambda x: x.mean(axis=1), seed=1)
    assert low == pytest.approx(_binomial_quantile(24, 10 / 24, 0.05) / 24) == 6 / 24
    assert high == pytest.approx(_binomial_quantile(24, 10 / 24, 0.95) / 24) == 14 / 24
    assert bootstrap_interval((values,), lambda x: x.mean(axis=1), seed=1) == (low, high)
    constant = np.full(7, 2.5)
    assert bootstrap_interval((constant,), lambda x: x.mean(axis=1)) == (2.5, 2.5)
    with pytest.raises(ValueError, match="bootstrap"):
        bootstrap_interval((values, values[:3]), lambda x, y: x.mean(axis=1))


def _paired_run(seed: int, interventions: int, *, lateral: float | None = 0.03, **kw: Any) -> dict:
    run = _run(500.0, interventions, lateral=lateral, **kw)
    run["seed"] = seed
    return run


AGENT = Protocol("serpentine/ppo", "serpentine: ppo (PPO)", "CropNav-Supervisor-v0", "cropnav")
BASELINE = Protocol("serpentine/cropnav", "serpentine: CropNav stack", SERPENTINE, "cropnav")


def test_a_paired_difference_has_the_agents_sign_and_beats_only_outside_zero() -> None:
    # the agent has one intervention fewer on every seed: -2 per km on each of them
    agent = [_paired_run(s, 0, lateral=0.02, contacts=s) for s in range(30)]
    baseline = [_paired_run(s, 1, lateral=0.03, contacts=s) for s in range(30)]
    comparison = compare(AGENT, BASELINE, agent, baseline)
    assert comparison.seeds == tuple(range(30))
    per_km, lateral, contacts = comparison.differences
    assert per_km.metric == "interventions_per_km" and per_km.seeds == 30
    assert per_km.difference == pytest.approx(-2.0)
    assert (per_km.low, per_km.high) == pytest.approx((-2.0, -2.0))
    assert beats(per_km) and verdict(per_km) == "beats"
    assert lateral.difference == pytest.approx(-1.0)  # [cm]
    assert verdict(contacts) == "no clear difference" and not beats(contacts)
    # the other way round it is worse, never "beats"
    reverse = compare(BASELINE, AGENT, baseline, agent).differences[0]
    assert reverse.difference == pytest.approx(2.0) and verdict(reverse) == "worse"


def test_an_interval_across_zero_is_no_win() -> None:
    # the agent is better on most seeds but much worse on a few: the mean is below zero, the
    # interval is not
    agent = [_paired_run(s, 0 if s % 6 else 4) for s in range(30)]
    baseline = [_paired_run(s, 1) for s in range(30)]
    per_km = compare(AGENT, BASELINE, agent, baseline).differences[0]
    assert per_km.difference < 0.0 < per_km.high
    assert not beats(per_km) and verdict(per_km) == "no clear difference"
    table = markdown_comparisons([compare(AGENT, BASELINE, agent, baseline)])
    row = next(line for line in table.splitlines() if "interventions / km" in line)
    assert row.startswith("| serpentine: ppo (PPO) | serpentine: CropNav stack |")
    assert row.endswith("| no clear difference |")
    # the primary metric first, marked, with both sides' counts over the 30 pairs
    assert "| **interventions / km** (primary) | 30 | 1.33 (n=20) | 2.00 (n=30) |" in row
    assert table.splitlines()[2] == row


def test_pairs_are_by_seed_and_skip_undefined_values() -> None:
    # seed 3 has no baseline run; seed 1 never was in a row for the agent: no lateral pair
    agent = [_paired_run(s, 0, lateral=None if s == 1 else 0.02) for s in (0, 1, 2, 3)]
    baseline = [_paired_run(s, 1) for s in (2, 1, 0)]  # another order
    comparison = compare(AGENT, BASELINE, agent, baseline)
    assert comparison.seeds == (0, 1, 2)
    assert [d.seeds for d in comparison.differences] == [3, 2, 3]
    with pytest.raises(ValueError, match="no common seeds"):
        compare(AGENT, BASELINE, agent[3:], baseline)


def test_lanes_compare_the_median_over_lanes_both_completed() -> None:
    lane_agent = Protocol("lanes/ppo", "lanes: ppo (PPO)", "CropNav-RowFollow-v0", "cropnav")
    lane_stack = Protocol("lanes/row-follower", "lanes: stack", "CropNav-v0", "row-follower")
    # lanes 0-2 both complete; lane 3 the stack is stuck (a large RMS that must not count)
    agent = [_paired_run(s, 0, lateral=x) for s, x in enumerate([0.02, 0.04, 0.03, 0.05])]
    stack = [_paired_run(s, 0, lateral=x) for s, x in enumerate([0.01, 0.01, 0.02])]
    stack.append(_paired_run(3, 1, lateral=0.30, success=False))
    lanes = compare_lanes(lane_agent, lane_stack, agent, stack)
    assert (lanes.lanes, lanes.both_complete) == (4, 3)
    assert lanes.agent_median_lateral_cm == pytest.approx(3.0)
    assert lanes.baseline_median_lateral_cm == pytest.approx(1.0)
    pooled = 100 * math.sqrt((2 * 0.01**2 + 0.02**2 + 0.30**2) / 4)  # equal in-row times
    assert lanes.baseline_pooled_lateral_cm == pytest.approx(pooled)
    assert (lanes.agent_completed, lanes.baseline_completed) == (1.0, 0.75)
    assert (lanes.agent_interventions, lanes.baseline_interventions) == (0, 1)
    # and the paired lateral difference uses the same three lanes
    paired = compare(lane_agent, lane_stack, agent, stack, both_complete_only=True)
    assert paired.differences[1].seeds == 3
    assert paired.differences[1].difference == pytest.approx((1 + 3 + 1) / 3)  # [cm]
    table = markdown_lanes([lanes])
    assert "| lanes: stack | 4 | 3 | 1.0 |" in table
    assert "| lanes: ppo (PPO) | 4 | 3 | 3.0 |" in table and "| 75 % (n=3) | 1 |" in table


def test_a_comparison_on_too_few_events_has_no_verdict() -> None:
    # one intervention fewer on each of 9 seeds: an interval excluding zero, on 0 against 9
    # interventions, below MIN_EVENTS on both sides: no verdict
    agent = [_paired_run(s, 0, contacts=20) for s in range(MIN_EVENTS - 1)]
    baseline = [_paired_run(s, 1, contacts=20) for s in range(MIN_EVENTS - 1)]
    per_km, _, contacts = compare(AGENT, BASELINE, agent, baseline).differences
    assert (per_km.agent_events, per_km.baseline_events) == (0, MIN_EVENTS - 1)
    assert per_km.high < 0.0
    assert verdict(per_km) == "too few events" and not beats(per_km)
    assert verdict(contacts) == "no clear difference"  # 180 contacts a side: a count enough
    # one more seed puts the baseline at MIN_EVENTS: the interval is read
    agent.append(_paired_run(MIN_EVENTS, 0))
    baseline.append(_paired_run(MIN_EVENTS, 1))
    per_km = compare(AGENT, BASELINE, agent, baseline).differences[0]
    assert per_km.baseline_events == MIN_EVENTS and verdict(per_km) == "beats"
    table = markdown_comparisons([compare(AGENT, BASELINE, agent[:3], baseline[:3])])
    assert "| 0.00 (n=0) | 2.00 (n=3) |" in table and "| too few events |" in table
    # the lateral RMS is no count: no events, never "too few"
    lateral = compare(AGENT, BASELINE, agent[:3], baseline[:3]).differences[1]
    assert lateral.agent_events is None and verdict(lateral) != "too few events"
