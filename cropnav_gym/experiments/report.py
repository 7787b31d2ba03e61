"""Table I from the runs: per-protocol totals, spreads over seeds, Markdown, CSV and JSON."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cropnav_gym.experiments.protocols import Protocol

#: Bootstrap resamples for the spread of m/intervention, and the interval's coverage.
BOOTSTRAP = 2000
COVERAGE = 0.9


@dataclass(frozen=True)
class Summary:
    """One protocol over its runs (totals, as the paper's Table I reports them)."""

    protocol: str
    title: str
    runs: int
    distance_m: float  # total over the runs
    recoveries: int
    interventions: int
    m_per_intervention: float  # total distance / total interventions; inf without any
    m_per_intervention_low: float  # bootstrap interval over runs (COVERAGE)
    m_per_intervention_high: float
    contacts_per_100m: float
    lateral_rms_m: float  # pooled over the runs' in-row steps; NaN when never in a row
    success_rate: float  # missions completed
    sim_time_s: float  # mean per run
    paper_m_per_intervention: float | None
    paper_runs: int | None


def _ratio(distance: np.ndarray, interventions: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(interventions > 0, distance / np.maximum(interventions, 1), np.inf)


def summarise(protocol: Protocol, runs: list[dict[str, Any]], seed: int = 0) -> Summary:
    """The summary of one protocol's runs; the bootstrap draws from ``seed``."""
    if not runs:
        raise ValueError(f"{protocol.name}: no runs to summarise")
    distance = np.array([r["distance_m"] for r in runs], dtype=float)
    interventions = np.array([r["interventions"] for r in runs], dtype=float)
    total = float(_ratio(np.array([distance.sum()]), np.array([interventions.sum()]))[0])
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(runs), size=(BOOTSTRAP, len(runs)))
    resampled = _ratio(distance[picks].sum(axis=1), interventions[picks].sum(axis=1))
    tail = 100.0 * (1.0 - COVERAGE) / 2.0
    low, high = (float(v) for v in np.percentile(resampled, [tail, 100.0 - tail], method="nearest"))
    in_row = np.array([r["in_row_s"] for r in runs], dtype=float)
    rms = np.array([np.nan if r["lateral_rms_m"] is None else r["lateral_rms_m"] for r in runs])
    seen = in_row > 0.0
    lateral = (
        math.sqrt(float(np.sum(rms[seen] ** 2 * in_row[seen]) / np.sum(in_row[seen])))
        if seen.any()
        else math.nan
    )
    paper = protocol.paper
    return Summary(
        protocol=protocol.name,
        title=protocol.title,
        runs=len(runs),
        distance_m=float(distance.sum()),
        recoveries=int(sum(r["recoveries"] for r in runs)),
        interventions=int(interventions.sum()),
        m_per_intervention=total,
        m_per_intervention_low=low,
        m_per_intervention_high=high,
        contacts_per_100m=100.0 * sum(r["contacts"] for r in runs) / max(distance.sum(), 1e-9),
        lateral_rms_m=lateral,
        success_rate=float(np.mean([r["success"] for r in runs])),
        sim_time_s=float(np.mean([r["sim_time_s"] for r in runs])),
        paper_m_per_intervention=None if paper is None else paper.m_per_intervention,
        paper_runs=None if paper is None else paper.runs,
    )


def format_metres(value: float) -> str:
    """Metres to the metre; "∞" for infinity (no intervention)."""
    return "∞" if math.isinf(value) else f"{value:.0f}"


def markdown_table(summaries: list[Summary]) -> str:
    """Table I as Markdown: one row per protocol, the paper's figure beside ours."""
    head = (
        "| protocol | runs | distance [m] | recoveries | interventions | m / intervention "
        f"({100 * COVERAGE:.0f} % interval) | paper m / interv. (runs) | contacts / 100 m "
        "| lateral RMS [cm] | completed |"
    )
    lines = [head, "|" + "---|" * 10]
    for s in summaries:
        paper = (
            "–"
            if s.paper_m_per_intervention is None
            else f"{s.paper_m_per_intervention:.0f} ({s.paper_runs})"
        )
        lateral = "–" if math.isnan(s.lateral_rms_m) else f"{100 * s.lateral_rms_m:.1f}"
        lines.append(
            f"| {s.title} | {s.runs} | {s.distance_m:.0f} | {s.recoveries} | {s.interventions} "
            f"| **{format_metres(s.m_per_intervention)}** "
            f"({format_metres(s.m_per_intervention_low)}–"
            f"{format_metres(s.m_per_intervention_high)}) | {paper} | {s.contacts_per_100m:.1f} "
            f"| {lateral} | {100 * s.success_rate:.0f} % |"
        )
    return "\n".join(lines) + "\n"


def markdown_runs(runs: list[dict[str, Any]]) -> str:
    """Every run, as the paper's table lists them."""
    lines = [
        "| protocol | seed | distance [m] | recoveries | interventions | m / interv. "
        "| contacts | completed |",
        "|" + "---|" * 8,
    ]
    for r in runs:
        per = r["m_per_intervention"]
        lines.append(
            f"| {r['protocol']} | {r['seed']} | {r['distance_m']:.0f} | {r['recoveries']} "
            f"| {r['interventions']} | {'–' if per == 'inf' else f'{per:.0f}'} "
            f"| {r['contacts']} | {'yes' if r['success'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def csv_table(summaries: list[Summary]) -> str:
    """The summaries as CSV (inf and NaN written as such)."""
    buffer = io.StringIO()
    fields = list(asdict(summaries[0])) if summaries else []
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for s in summaries:
        writer.writerow(asdict(s))
    return buffer.getvalue()


def json_ready(value: Any) -> Any:
    """``value`` with inf and NaN floats replaced by "inf" and None (strict JSON)."""
    if isinstance(value, float):
        if math.isnan(value):
            return None
        return "inf" if math.isinf(value) else value
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value
