"""Table I from the runs: per-protocol totals, spreads over seeds, Markdown, CSV and JSON; and the
paired comparisons of learned agents with their baselines, seed by seed.

One bootstrap (:func:`bootstrap_interval`, percentile, seeded) gives every interval: the spread
of a protocol's m / intervention over its runs, and the paired difference of an agent and a
baseline over their common seeds. A comparison says "beats" (:func:`beats`) only when that
interval excludes zero in the agent's favour and its events are enough for a verdict.

Every cell of a table gives the count of events behind it (``n=``): the interventions behind
m / intervention and interventions per km, the contacts behind contacts per 100 m. A rate is
only as precise as its count: a Poisson count of ``n`` has an exact 90 % interval of 5.4–17.0
at ``n = 10`` (about ±50 %), 2.0–10.5 at 5 and 0.4–6.3 at 2. Below :data:`MIN_EVENTS` events on
*both* sides of a comparison, each side's rate is known to no better than a factor of three, and
most seeds of either side have no event at all, so a bootstrap over seeds resamples a handful
of non-zero values and its interval covers less than it claims: such a comparison reads "too
few events" (:func:`verdict`), whatever its interval says. One side with ``MIN_EVENTS`` or more
(e.g. 0 against 40) is enough for the interval to be read.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cropnav_gym.experiments.protocols import Protocol

#: Bootstrap resamples for every interval (m/intervention, paired differences), and coverage.
BOOTSTRAP = 10_000
COVERAGE = 0.9
#: A comparison of a count metric (interventions, contacts) has a verdict only when at least
#: one side has this many events over the paired seeds (the module docstring says why).
MIN_EVENTS = 10
#: The metric every published comparison is read on (a PairedMetric name).
PRIMARY_METRIC = "interventions_per_km"


def bootstrap_interval(
    columns: Sequence[np.ndarray],
    statistic: Callable[..., np.ndarray],
    seed: int = 0,
    resamples: int = BOOTSTRAP,
    coverage: float = COVERAGE,
) -> tuple[float, float]:
    """The percentile bootstrap interval of ``statistic`` over the rows of ``columns``.

    The rows (runs, or seeds of a paired comparison) are resampled with replacement, the same
    rows for every column, ``resamples`` times; the interval is the ``(1 - coverage) / 2`` and
    ``(1 + coverage) / 2`` percentiles of the statistic over the resamples (nearest rank).

    Args:
        columns: Equal-length 1-D arrays, one value per row.
        statistic: Maps the resampled columns, each of shape (resamples, rows), to one value per
            resample, shape (resamples,); e.g. ``lambda x: x.mean(axis=1)``.
        seed: Seeds the resampling: the same data give the same interval.
        resamples: How many resamples.
        coverage: The interval's nominal coverage, in (0, 1).
    """
    rows = len(columns[0])
    if rows == 0 or any(len(column) != rows for column in columns):
        raise ValueError(f"bootstrap: need equal, non-zero numbers of rows, got {rows}")
    picks = np.random.default_rng(seed).integers(0, rows, size=(resamples, rows))
    values = statistic(*(np.asarray(column)[picks] for column in columns))
    tail = 100.0 * (1.0 - coverage) / 2.0
    low, high = np.percentile(values, [tail, 100.0 - tail], method="nearest")
    return float(low), float(high)


@dataclass(frozen=True)
class Summary:
    """One protocol over its runs (totals, as the paper's Table I reports them)."""

    protocol: str
    title: str
    runs: int
    distance_m: float  # total over the runs
    recoveries: int
    interventions: int
    contacts: int  # plant contacts begun, total over the runs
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
    low, high = bootstrap_interval(
        (distance, interventions),
        lambda d, n: _ratio(d.sum(axis=1), n.sum(axis=1)),
        seed=seed,
    )
    paper = protocol.paper
    return Summary(
        protocol=protocol.name,
        title=protocol.title,
        runs=len(runs),
        distance_m=float(distance.sum()),
        recoveries=int(sum(r["recoveries"] for r in runs)),
        interventions=int(interventions.sum()),
        contacts=int(sum(r["contacts"] for r in runs)),
        m_per_intervention=total,
        m_per_intervention_low=low,
        m_per_intervention_high=high,
        contacts_per_100m=100.0 * sum(r["contacts"] for r in runs) / max(distance.sum(), 1e-9),
        lateral_rms_m=pooled_lateral_rms(runs),
        success_rate=float(np.mean([r["success"] for r in runs])),
        sim_time_s=float(np.mean([r["sim_time_s"] for r in runs])),
        paper_m_per_intervention=None if paper is None else paper.m_per_intervention,
        paper_runs=None if paper is None else paper.runs,
    )


def pooled_lateral_rms(runs: list[dict[str, Any]]) -> float:
    """The lateral RMS over all the runs' in-row time together [m]; NaN when never in a row."""
    in_row = np.array([r["in_row_s"] for r in runs], dtype=float)
    rms = np.array([np.nan if r["lateral_rms_m"] is None else r["lateral_rms_m"] for r in runs])
    seen = in_row > 0.0
    if not seen.any():
        return math.nan
    return math.sqrt(float(np.sum(rms[seen] ** 2 * in_row[seen]) / np.sum(in_row[seen])))


def format_metres(value: float) -> str:
    """Metres to the metre; "∞" for infinity (no intervention)."""
    return "∞" if math.isinf(value) else f"{value:.0f}"


def markdown_table(summaries: list[Summary]) -> str:
    """Table I as Markdown: one row per protocol, the paper's figure beside ours; each rate
    with its count of events (``n=``) beside it."""
    head = (
        "| protocol | runs | distance [m] | recoveries | interventions | m / intervention "
        f"({100 * COVERAGE:.0f} % interval; interventions) | paper m / interv. (runs) "
        "| contacts / 100 m (contacts) | lateral RMS [cm] | completed |"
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
            f"{format_metres(s.m_per_intervention_high)}; n={s.interventions}) | {paper} "
            f"| {s.contacts_per_100m:.1f} (n={s.contacts}) | {lateral} "
            f"| {100 * s.success_rate:.0f} % |"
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


@dataclass(frozen=True)
class PairedMetric:
    """A per-seed metric an agent and a baseline are compared on; lower is better for all."""

    name: str  # key in summary.json
    label: str  # what the tables call it
    value: Callable[[dict[str, Any]], float | None]  # one run's value; None where undefined
    events: str | None = None  # the run's key of the events the metric counts (None: not a count)


def _interventions_per_km(run: dict[str, Any]) -> float | None:
    distance = float(run["distance_m"])
    return 1000.0 * run["interventions"] / distance if distance > 0.0 else None


def _lateral_rms_cm(run: dict[str, Any]) -> float | None:
    rms = run["lateral_rms_m"]
    return None if rms is None else 100.0 * float(rms)


def _contacts_per_100m(run: dict[str, Any]) -> float | None:
    distance = float(run["distance_m"])
    return 100.0 * run["contacts"] / distance if distance > 0.0 else None


#: The paired metrics, per seed. Interventions per km rather than m / intervention: a seed
#: without an intervention has m / intervention = ∞, so its per-seed differences are ∞ or
#: undefined, while interventions per km driven is finite for every seed that drove at all
#: (and its mean over seeds is zero exactly when m / intervention is ∞).
PAIRED_METRICS: tuple[PairedMetric, ...] = (
    PairedMetric(
        "interventions_per_km", "interventions / km", _interventions_per_km, "interventions"
    ),
    PairedMetric("lateral_rms_cm", "lateral RMS [cm]", _lateral_rms_cm),
    PairedMetric("contacts_per_100m", "contacts / 100 m", _contacts_per_100m, "contacts"),
)


@dataclass(frozen=True)
class PairedDifference:
    """One metric of an agent against a baseline over the seeds where both define it.

    ``difference`` is the mean over those seeds of (agent - baseline), seed by seed; its
    interval is the bootstrap over the seeds (:func:`bootstrap_interval`, COVERAGE).
    """

    metric: str  # PairedMetric.name
    label: str
    seeds: int  # pairs: seeds where both runs define the metric
    agent: float  # mean over those seeds; NaN without pairs
    baseline: float
    difference: float  # agent - baseline, mean over the pairs; negative: the agent is better
    low: float  # the interval of the difference
    high: float
    # the events a count metric counts over the pairs, each side (None: not a count metric)
    agent_events: int | None = None
    baseline_events: int | None = None


def too_few_events(difference: PairedDifference) -> bool:
    """Whether a count metric's comparison rests on fewer than :data:`MIN_EVENTS` events on
    both sides (never for a metric that is not a count)."""
    if difference.agent_events is None or difference.baseline_events is None:
        return False
    return max(difference.agent_events, difference.baseline_events) < MIN_EVENTS


def beats(difference: PairedDifference) -> bool:
    """Whether the agent beats the baseline on this metric: the whole interval of the paired
    difference lies below zero (every metric here is lower-is-better), on enough events
    (:func:`too_few_events`)."""
    return difference.seeds > 0 and difference.high < 0.0 and not too_few_events(difference)


def verdict(difference: PairedDifference) -> str:
    """The words a report uses: "beats" only where :func:`beats` says so; "worse" where the
    interval lies above zero; "too few events" for a count metric below :data:`MIN_EVENTS` on
    both sides; else "no clear difference" (or "no pairs")."""
    if difference.seeds == 0:
        return "no pairs"
    if too_few_events(difference):
        return "too few events"
    if beats(difference):
        return "beats"
    if difference.low > 0.0:
        return "worse"
    return "no clear difference"


@dataclass(frozen=True)
class Comparison:
    """An agent's protocol against one of its baselines, paired on their common seeds."""

    agent: str  # protocol names
    baseline: str
    agent_title: str
    baseline_title: str
    seeds: tuple[int, ...]  # common seeds
    differences: tuple[PairedDifference, ...]  # one per PAIRED_METRICS entry
    both_complete_only: bool  # the lateral RMS paired only over seeds both completed


def paired_difference(
    metric: PairedMetric,
    agent_runs: list[dict[str, Any]],
    baseline_runs: list[dict[str, Any]],
    seed: int = 0,
) -> PairedDifference:
    """``metric`` of two equally long lists of runs, paired by position (the same seeds)."""
    kept = [
        (x, y)
        for x, y in zip(agent_runs, baseline_runs, strict=True)
        if metric.value(x) is not None and metric.value(y) is not None
    ]
    events: tuple[int | None, int | None] = (None, None)
    if metric.events is not None:
        key = metric.events
        events = (sum(int(x[key]) for x, _ in kept), sum(int(y[key]) for _, y in kept))
    if not kept:
        nan = math.nan
        return PairedDifference(metric.name, metric.label, 0, nan, nan, nan, nan, nan, *events)
    agent = np.array([metric.value(x) for x, _ in kept], dtype=float)
    baseline = np.array([metric.value(y) for _, y in kept], dtype=float)
    low, high = bootstrap_interval((agent - baseline,), lambda d: d.mean(axis=1), seed=seed)
    return PairedDifference(
        metric=metric.name,
        label=metric.label,
        seeds=len(kept),
        agent=float(agent.mean()),
        baseline=float(baseline.mean()),
        difference=float((agent - baseline).mean()),
        low=low,
        high=high,
        agent_events=events[0],
        baseline_events=events[1],
    )


def compare(
    agent: Protocol,
    baseline: Protocol,
    agent_runs: list[dict[str, Any]],
    baseline_runs: list[dict[str, Any]],
    *,
    both_complete_only: bool = False,
    seed: int = 0,
) -> Comparison:
    """The paired comparison of ``agent`` with ``baseline`` on the seeds both were run on.

    Args:
        agent: The protocol compared.
        baseline: The protocol it is compared with.
        agent_runs: The agent's runs (one dict per seed, as the experiment records them).
        baseline_runs: The baseline's runs.
        both_complete_only: Pair the lateral RMS only over seeds that both runs completed (a
            lane: a stuck run's RMS measures the stalks, not the row following).
        seed: Seeds the bootstrap.
    """
    by_seed = {r["seed"]: r for r in baseline_runs}
    common = sorted(r["seed"] for r in agent_runs if r["seed"] in by_seed)
    if not common:
        raise ValueError(f"{agent.name} and {baseline.name}: no common seeds to pair")
    mine = {r["seed"]: r for r in agent_runs}
    agent_paired = [mine[s] for s in common]
    baseline_paired = [by_seed[s] for s in common]
    differences = []
    for metric in PAIRED_METRICS:
        a, b = agent_paired, baseline_paired
        if both_complete_only and metric.name == "lateral_rms_cm":
            kept = [(x, y) for x, y in zip(a, b, strict=True) if x["success"] and y["success"]]
            a, b = [x for x, _ in kept], [y for _, y in kept]
        differences.append(paired_difference(metric, a, b, seed))
    return Comparison(
        agent=agent.name,
        baseline=baseline.name,
        agent_title=agent.title,
        baseline_title=baseline.title,
        seeds=tuple(common),
        differences=tuple(differences),
        both_complete_only=both_complete_only,
    )


def _signed(value: float, digits: int) -> str:
    return "–" if math.isnan(value) else f"{value:+.{digits}f}"


def _plain(value: float, digits: int) -> str:
    return "–" if math.isnan(value) else f"{value:.{digits}f}"


def _events(count: int | None) -> str:
    return "" if count is None else f" (n={count})"


def markdown_comparisons(comparisons: list[Comparison]) -> str:
    """The paired comparisons: one row per agent, baseline and metric, the primary metric
    (:data:`PRIMARY_METRIC`) first and marked, each side's mean with its count of events."""
    head = (
        "| agent | baseline | metric | paired seeds | agent (mean; events) "
        f"| baseline (mean; events) | agent − baseline ({100 * COVERAGE:.0f} % interval) "
        "| verdict |"
    )
    lines = [head, "|" + "---|" * 8]
    for c in comparisons:
        for d in sorted(c.differences, key=lambda d: d.metric != PRIMARY_METRIC):
            interval = (
                "–"
                if d.seeds == 0
                else f"{_signed(d.difference, 2)} ({_signed(d.low, 2)} to {_signed(d.high, 2)})"
            )
            label = f"**{d.label}** (primary)" if d.metric == PRIMARY_METRIC else d.label
            lines.append(
                f"| {c.agent_title} | {c.baseline_title} | {label} | {d.seeds} "
                f"| {_plain(d.agent, 2)}{_events(d.agent_events)} "
                f"| {_plain(d.baseline, 2)}{_events(d.baseline_events)} | {interval} "
                f"| {verdict(d)} |"
            )
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class LaneComparison:
    """A learned row follower against the stack's row follower on the same lanes (seeds)."""

    agent: str  # protocol names
    baseline: str
    agent_title: str
    baseline_title: str
    lanes: int  # common seeds
    both_complete: int  # lanes both completed
    agent_median_lateral_cm: float  # median per-lane lateral RMS over the lanes both completed
    baseline_median_lateral_cm: float  # NaN when no lane was completed by both
    agent_pooled_lateral_cm: float  # over every lane's in-row time
    baseline_pooled_lateral_cm: float
    agent_completed: float  # share of lanes completed
    baseline_completed: float
    agent_interventions: int  # over the lanes
    baseline_interventions: int


def compare_lanes(
    agent: Protocol,
    baseline: Protocol,
    agent_runs: list[dict[str, Any]],
    baseline_runs: list[dict[str, Any]],
) -> LaneComparison:
    """Lane by lane: the median lateral error where both completed, pooled RMS, completion and
    interventions of each, over the seeds both were run on."""
    by_seed = {r["seed"]: r for r in baseline_runs}
    mine = [r for r in agent_runs if r["seed"] in by_seed]
    if not mine:
        raise ValueError(f"{agent.name} and {baseline.name}: no common lanes")
    theirs = [by_seed[r["seed"]] for r in mine]
    both = [
        (a, b)
        for a, b in zip(mine, theirs, strict=True)
        if a["success"]
        and b["success"]
        and a["lateral_rms_m"] is not None
        and b["lateral_rms_m"] is not None
    ]

    def median(values: list[float]) -> float:
        return 100.0 * float(np.median(values)) if values else math.nan

    return LaneComparison(
        agent=agent.name,
        baseline=baseline.name,
        agent_title=agent.title,
        baseline_title=baseline.title,
        lanes=len(mine),
        both_complete=len(both),
        agent_median_lateral_cm=median([a["lateral_rms_m"] for a, _ in both]),
        baseline_median_lateral_cm=median([b["lateral_rms_m"] for _, b in both]),
        agent_pooled_lateral_cm=100.0 * pooled_lateral_rms(mine),
        baseline_pooled_lateral_cm=100.0 * pooled_lateral_rms(theirs),
        agent_completed=float(np.mean([r["success"] for r in mine])),
        baseline_completed=float(np.mean([r["success"] for r in theirs])),
        agent_interventions=int(sum(r["interventions"] for r in mine)),
        baseline_interventions=int(sum(r["interventions"] for r in theirs)),
    )


def markdown_lanes(comparisons: list[LaneComparison]) -> str:
    """The lanes: each learned row follower beside the stack's row follower, the lanes
    completed counted beside their share."""
    head = (
        "| row follower | lanes | both completed | median lateral RMS, both completed [cm] "
        "| pooled lateral RMS [cm] | completed | interventions |"
    )
    lines = [head, "|" + "---|" * 7]
    for c in comparisons:
        for title, median, pooled, completed, interventions in (
            (
                c.baseline_title,
                c.baseline_median_lateral_cm,
                c.baseline_pooled_lateral_cm,
                c.baseline_completed,
                c.baseline_interventions,
            ),
            (
                c.agent_title,
                c.agent_median_lateral_cm,
                c.agent_pooled_lateral_cm,
                c.agent_completed,
                c.agent_interventions,
            ),
        ):
            lines.append(
                f"| {title} | {c.lanes} | {c.both_complete} | {_plain(median, 1)} "
                f"| {_plain(pooled, 1)} | {100 * completed:.0f} % "
                f"(n={round(completed * c.lanes)}) | {interventions} |"
            )
    return "\n".join(lines) + "\n"
