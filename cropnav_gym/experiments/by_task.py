"""The learned suite read by task: can learning beat the hand-built stack on this decision?

For each learning task on each of the learned suite's fields (the serpentine, random fields,
the lanes), :func:`task_verdicts` gathers what the learning issue asks the README to state:

- the task's **privileged oracle** (the same decision taken from the simulator's truth): how far
  the decision could reach;
- its **strongest baseline**: of the hand-built baselines every agent of the task is paired
  with, the one with the best mean per-seed score;
- each trained agent (one per algorithm and training seed) against that baseline, paired seed
  by seed (:class:`~cropnav_gym.experiments.report.PairedDifference`, its verdict);
- per algorithm, the **IQM over its training seeds** of the agents' mean per-seed scores with
  a 95 % stratified-bootstrap interval (rliable, :mod:`cropnav_gym.rl.aggregate`), and whether
  *every* seed's agent beats the strongest baseline (the learning issue's target).

The score is interventions per km on the fields and, on the lanes, where the stack rarely
needs a person, the lateral RMS over the lanes both completed. Lower is better for both.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cropnav_gym.experiments.protocols import TASK_ORACLES, Protocol
from cropnav_gym.experiments.report import (
    PAIRED_METRICS,
    Comparison,
    PairedDifference,
    beats,
    verdict,
)

#: The score each field's agents are read on (a :data:`PAIRED_METRICS` name).
FIELD_METRICS = {"lanes": "lateral_rms_cm"}
DEFAULT_METRIC = "interventions_per_km"

_SEEDED = re.compile(r"^(?P<name>.+)_seed(?P<seed>\d+)$")


@dataclass(frozen=True)
class Reference:
    """A hand-built driver or the oracle on the task's field: its mean per-seed score."""

    protocol: str
    title: str
    score: float  # mean over its runs where the metric is defined
    events: int | None  # the events a count metric counts (None: not a count)


@dataclass(frozen=True)
class AgentVerdict:
    """One trained agent against its task's strongest baseline."""

    protocol: str
    title: str
    algorithm: str  # its folder's name without ``_seed<N>``
    seed: int | None  # its training seed, where its folder's name says it
    difference: PairedDifference  # agent − strongest baseline, per seed
    verdict: str  # :func:`~cropnav_gym.experiments.report.verdict`

    @property
    def beats(self) -> bool:
        return beats(self.difference)


@dataclass(frozen=True)
class AlgorithmVerdict:
    """An algorithm's agents on a task over its training seeds."""

    algorithm: str
    seeds: int
    iqm: float  # IQM of the agents' mean per-seed scores
    low: float  # its 95 % stratified-bootstrap interval
    high: float
    beating: int  # agents that beat the strongest baseline

    @property
    def every_seed_beats(self) -> bool:
        return self.beating == self.seeds


@dataclass(frozen=True)
class TaskVerdict:
    """A learning task on one field."""

    field: str  # the protocols' prefix: serpentine, random, lanes
    env_id: str
    metric: str  # a PAIRED_METRICS name
    label: str
    oracle: Reference | None
    baselines: tuple[Reference, ...]  # the strongest first
    agents: tuple[AgentVerdict, ...]
    algorithms: tuple[AlgorithmVerdict, ...]

    @property
    def strongest(self) -> Reference:
        return self.baselines[0]


def _reference(
    protocol: Protocol, runs: list[dict[str, Any]], metric: str, lane: bool
) -> Reference:
    """A protocol's mean per-seed score (on the lanes, the lateral RMS over completed ones)."""
    paired = next(m for m in PAIRED_METRICS if m.name == metric)
    kept = [r for r in runs if paired.value(r) is not None and (r["success"] or not lane)]
    score = float(np.mean([paired.value(r) for r in kept])) if kept else float("nan")
    events = None if paired.events is None else sum(int(r[paired.events]) for r in kept)
    return Reference(protocol.name, protocol.title, score, events)


def _algorithm_and_seed(protocol: Protocol) -> tuple[str, int | None]:
    folder = protocol.name.split("/", 1)[1]
    match = _SEEDED.match(folder)
    return (folder, None) if match is None else (match["name"], int(match["seed"]))


def task_verdicts(
    protocols: Sequence[Protocol],
    by_protocol: dict[str, list[dict[str, Any]]],
    comparisons: Sequence[Comparison],
    reps: int = 10_000,
) -> list[TaskVerdict]:
    """Every (field, task) of the learned suite's trained agents, read as the module says.

    Args:
        protocols: The suite's protocols; a trained agent's is the one whose env id is a
            learning task's (:data:`~cropnav_gym.experiments.protocols.TASK_ORACLES`) and has
            baselines.
        by_protocol: Each protocol's runs.
        comparisons: The suite's paired comparisons (each agent against each baseline).
        reps: Bootstrap replications of each IQM's interval.
    """
    named = {p.name: p for p in protocols}
    paired = {(c.agent, c.baseline): c for c in comparisons}
    groups: dict[tuple[str, str], list[Protocol]] = {}
    for protocol in protocols:
        if protocol.env_id in TASK_ORACLES and protocol.baselines:
            field = protocol.name.split("/", 1)[0]
            groups.setdefault((field, protocol.env_id), []).append(protocol)
    verdicts = []
    for (field, env_id), agents in groups.items():
        metric = FIELD_METRICS.get(field, DEFAULT_METRIC)
        label = next(m.label for m in PAIRED_METRICS if m.name == metric)
        lane = agents[0].lane
        references = [
            _reference(named[name], by_protocol[name], metric, lane) for name in agents[0].baselines
        ]
        references.sort(key=lambda r: (np.isnan(r.score), r.score))
        strongest = references[0]
        oracle_name = f"{field}/{TASK_ORACLES[env_id].key}"
        oracle = (
            _reference(named[oracle_name], by_protocol[oracle_name], metric, lane)
            if oracle_name in named
            else None
        )
        agent_verdicts = []
        for protocol in agents:
            algorithm, seed = _algorithm_and_seed(protocol)
            comparison = paired[(protocol.name, strongest.protocol)]
            difference = next(d for d in comparison.differences if d.metric == metric)
            agent_verdicts.append(
                AgentVerdict(
                    protocol.name, protocol.title, algorithm, seed, difference, verdict(difference)
                )
            )
        verdicts.append(
            TaskVerdict(
                field,
                env_id,
                metric,
                label,
                oracle,
                tuple(references),
                tuple(agent_verdicts),
                _algorithms(agent_verdicts, reps),
            )
        )
    return verdicts


def _algorithms(agents: list[AgentVerdict], reps: int) -> tuple[AlgorithmVerdict, ...]:
    """Each algorithm's IQM over its agents' mean per-seed scores, with rliable's interval."""
    from cropnav_gym.rl.aggregate import interval_estimates

    by_algorithm: dict[str, list[AgentVerdict]] = {}
    for agent in agents:
        by_algorithm.setdefault(agent.algorithm, []).append(agent)
    scores = {
        name: np.array([[a.difference.agent] for a in members], dtype=float)
        for name, members in by_algorithm.items()
        if all(np.isfinite(a.difference.agent) for a in members)
    }
    from rliable import metrics

    iqms = interval_estimates(scores, metrics.aggregate_iqm, reps) if scores else {}
    out = []
    for name, members in by_algorithm.items():
        iqm = iqms.get(name)
        nan = float("nan")
        out.append(
            AlgorithmVerdict(
                name,
                len(members),
                nan if iqm is None else iqm.estimate,
                nan if iqm is None else iqm.low,
                nan if iqm is None else iqm.high,
                sum(a.beats for a in members),
            )
        )
    return tuple(out)


def _score(value: float, events: int | None) -> str:
    text = "–" if np.isnan(value) else f"{value:.2f}"
    return text if events is None else f"{text} (n={events})"


def _difference(d: PairedDifference) -> str:
    if np.isnan(d.difference):
        return "–"
    return f"{d.difference:+.2f} ({d.low:+.2f} to {d.high:+.2f})"


def _untitled(title: str, field: str) -> str:
    """A protocol's title without its field's prefix (``serpentine: ``): the section names it."""
    return title.removeprefix(f"{field}: ")


def markdown_task_verdicts(verdicts: Sequence[TaskVerdict]) -> str:
    """The verdicts as the results page's "By task" section (empty without any)."""
    if not verdicts:
        return ""
    lines = [
        "\n## By task\n",
        "Each learning task on each field: its privileged oracle (the decision from the "
        "simulator's truth), its strongest hand-built baseline (of those its agents are paired "
        "with, the best mean per-seed score), each algorithm's IQM over its training seeds' "
        "agents with a 95 % stratified-bootstrap interval (rliable), and each agent against "
        'the strongest baseline, paired seed by seed. Lower is better; "beats" as above.\n',
    ]
    for task in verdicts:
        lines.append(f"\n### {task.field}: {task.env_id}, {task.label}\n")
        lines.append("| reference | mean per seed |\n|---|---|")
        if task.oracle is not None:
            oracle = task.oracle
            title = _untitled(oracle.title, task.field)
            lines.append(f"| {title} | {_score(oracle.score, oracle.events)} |")
        for i, reference in enumerate(task.baselines):
            role = "**strongest baseline**: " if i == 0 else "baseline: "
            title = _untitled(reference.title, task.field)
            lines.append(f"| {role}{title} | {_score(reference.score, reference.events)} |")
        lines.append(
            "\n| algorithm | training seeds | IQM over seeds (95 % interval) "
            "| seeds beating the strongest baseline |\n|---|---|---|---|"
        )
        for algorithm in task.algorithms:
            interval = (
                "–"
                if np.isnan(algorithm.iqm)
                else f"{algorithm.iqm:.2f} ({algorithm.low:.2f} to {algorithm.high:.2f})"
            )
            every = " (every seed)" if algorithm.every_seed_beats else ""
            lines.append(
                f"| {algorithm.algorithm} | {algorithm.seeds} | {interval} "
                f"| {algorithm.beating} of {algorithm.seeds}{every} |"
            )
        lines.append(
            "\n| agent | training seed | mean per seed | − strongest baseline (90 % interval) "
            "| verdict |\n|---|---|---|---|---|"
        )
        for agent in task.agents:
            d = agent.difference
            lines.append(
                f"| {_untitled(agent.title, task.field)} "
                f"| {'–' if agent.seed is None else agent.seed} "
                f"| {_score(d.agent, d.agent_events)} | {_difference(d)} | {agent.verdict} |"
            )
    return "\n".join(lines) + "\n"
