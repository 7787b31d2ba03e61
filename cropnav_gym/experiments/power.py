"""What a paired comparison can detect: the power table of an experiment's runs.

A paired comparison (:func:`~cropnav_gym.experiments.report.compare`) reads the mean over seeds
of one metric's per-seed difference between an agent and its baseline, with a bootstrap interval
at :data:`~cropnav_gym.experiments.report.COVERAGE`. For ``n`` seeds whose differences spread
with standard deviation ``sd``, a true difference ``delta`` gives an interval that excludes zero
with probability ``power`` when

    delta >= (z[1 - alpha / 2] + z[power]) * sd / sqrt(n),    alpha = 1 - COVERAGE

(the normal approximation of the paired test that the bootstrap interval inverts). That
threshold, the minimal detectable difference (MDD), is what :func:`power_rows` reports for the
standard seed count, per comparison and metric, from the spread of a run's own per-seed
differences. A comparison whose observed difference lies below its MDD and whose interval holds
zero says little: "no clear difference" there is a lack of power, not evidence of equality.

The interventions behind a rate set its precision too: a Poisson count ``k`` has a relative
90 % half-width of about ``1.645 / sqrt(k)``, ±52 % at 10 events and ±16 % at 100.

    python -m cropnav_gym.experiments.power results/paper results/learned --out power.md
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np

from cropnav_gym.experiments.report import COVERAGE, PAIRED_METRICS, PairedMetric

#: The power at which the minimal detectable difference is quoted.
POWER = 0.8
#: The seed count a headline table rests on (DESIGN.md §5: ≥ 100 evaluation seeds a protocol).
STANDARD_SEEDS = 100


def detectable_difference(
    sd: float, seeds: int, power: float = POWER, coverage: float = COVERAGE
) -> float:
    """The smallest true mean difference a paired interval of ``coverage`` over ``seeds``
    seeds excludes from zero with probability ``power``, for per-seed differences of standard
    deviation ``sd`` (the formula of the module docstring)."""
    if seeds < 2:
        raise ValueError(f"seeds: need at least 2 for a spread, got {seeds}")
    if not 0.0 < power < 1.0 or not 0.0 < coverage < 1.0:
        raise ValueError(f"power and coverage must lie in (0, 1), got {power}, {coverage}")
    normal = NormalDist()
    z = normal.inv_cdf(0.5 + coverage / 2.0) + normal.inv_cdf(power)
    return z * sd / math.sqrt(seeds)


def count_half_width(events: int, coverage: float = COVERAGE) -> float:
    """The relative half-width of the ``coverage`` interval of a Poisson count of ``events``
    (normal approximation); inf without events."""
    if events <= 0:
        return math.inf
    return NormalDist().inv_cdf(0.5 + coverage / 2.0) / math.sqrt(events)


@dataclass(frozen=True)
class PowerRow:
    """One comparison's metric: the spread of its per-seed differences and what it detects."""

    agent: str  # protocol names
    baseline: str
    metric: str  # PairedMetric.label
    pairs: int  # seeds where both runs define the metric
    agent_events: int  # interventions over those seeds (the primary metric's count)
    baseline_events: int
    difference: float  # observed mean difference, agent - baseline
    sd: float  # standard deviation of the per-seed differences
    detectable_now: float  # the MDD at the seeds this run had
    detectable_standard: float  # the MDD at `standard` seeds
    standard: int


def _pairs(
    metric: PairedMetric, agent_runs: list[dict[str, Any]], baseline_runs: list[dict[str, Any]]
) -> tuple[np.ndarray, list[tuple[dict[str, Any], dict[str, Any]]]]:
    by_seed = {run["seed"]: run for run in baseline_runs}
    kept, differences = [], []
    for run in agent_runs:
        other = by_seed.get(run["seed"])
        if other is None:
            continue
        a, b = metric.value(run), metric.value(other)
        if a is not None and b is not None:
            differences.append(a - b)
            kept.append((run, other))
    return np.array(differences, dtype=float), kept


def power_rows(
    runs: Sequence[dict[str, Any]],
    pairs: Sequence[tuple[str, str]],
    standard: int = STANDARD_SEEDS,
    power: float = POWER,
) -> list[PowerRow]:
    """The power of every paired comparison ``(agent, baseline)`` (protocol names) over
    ``runs`` (an experiment's ``runs.json`` entries), one row per metric of
    :data:`~cropnav_gym.experiments.report.PAIRED_METRICS`; a comparison with fewer than two
    pairs on a metric is left out."""
    by_protocol: dict[str, list[dict[str, Any]]] = {}
    for run in runs:
        by_protocol.setdefault(run["protocol"], []).append(run)
    rows = []
    for agent, baseline in pairs:
        if agent not in by_protocol or baseline not in by_protocol:
            raise ValueError(f"power: no runs of {agent if agent not in by_protocol else baseline}")
        for metric in PAIRED_METRICS:
            differences, kept = _pairs(metric, by_protocol[agent], by_protocol[baseline])
            if len(differences) < 2:
                continue
            sd = float(np.std(differences, ddof=1))
            rows.append(
                PowerRow(
                    agent=agent,
                    baseline=baseline,
                    metric=metric.label,
                    pairs=len(differences),
                    agent_events=sum(int(a["interventions"]) for a, _ in kept),
                    baseline_events=sum(int(b["interventions"]) for _, b in kept),
                    difference=float(differences.mean()),
                    sd=sd,
                    detectable_now=detectable_difference(sd, len(differences), power),
                    detectable_standard=detectable_difference(sd, standard, power),
                    standard=standard,
                )
            )
    return rows


def markdown_power(rows: Sequence[PowerRow], power: float = POWER) -> str:
    """The power table as Markdown, one row per comparison and metric."""
    if not rows:
        return "No paired comparison with two or more pairs.\n"
    standard = rows[0].standard
    head = (
        "| agent | baseline | metric | pairs | interventions (agent / baseline) "
        "| observed difference | sd of per-seed differences "
        f"| detectable now ({100 * power:.0f} % power) "
        f"| detectable at {standard} seeds |"
    )
    lines = [head, "|" + "---|" * 9]
    for row in rows:
        lines.append(
            f"| {row.agent} | {row.baseline} | {row.metric} | {row.pairs} "
            f"| {row.agent_events} / {row.baseline_events} | {row.difference:+.2f} "
            f"| {row.sd:.2f} | {row.detectable_now:.2f} | {row.detectable_standard:.2f} |"
        )
    return "\n".join(lines) + "\n"


def _load_folder(folder: Path) -> tuple[list[dict[str, Any]], list[tuple[str, str]]]:
    """An experiment folder's runs and the comparisons its summary recorded."""
    runs_file, summary_file = folder / "runs.json", folder / "summary.json"
    for path in (runs_file, summary_file):
        if not path.is_file():
            raise ValueError(f"{path}: not found (an experiment's results folder holds it)")
    runs = json.loads(runs_file.read_text(encoding="utf-8"))["runs"]
    summary = json.loads(summary_file.read_text(encoding="utf-8"))
    pairs = [(c["agent"], c["baseline"]) for c in summary.get("comparisons", [])]
    return runs, pairs


def main(argv: Sequence[str] | None = None) -> int:
    """Write the power table of experiment folders (their runs.json and summary.json)."""
    parser = argparse.ArgumentParser(
        prog="python -m cropnav_gym.experiments.power", description=main.__doc__
    )
    parser.add_argument("folders", nargs="+", type=Path, help="experiment results folders")
    parser.add_argument(
        "--seeds", type=int, default=STANDARD_SEEDS, help="the standard seed count (%(default)s)"
    )
    parser.add_argument("--out", type=Path, help="write the Markdown here (default: stdout)")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error(f"--seeds: need at least 2, got {args.seeds}")
    sections = []
    try:
        for folder in args.folders:
            runs, pairs = _load_folder(folder)
            rows = power_rows(runs, pairs, standard=args.seeds)
            seeds = sorted({run["seed"] for run in runs})
            sections.append(
                f"### {folder.name}: seeds {seeds[0]}–{seeds[-1]} ({len(seeds)})\n\n"
                + markdown_power(rows)
            )
    except (ValueError, KeyError, json.JSONDecodeError) as error:
        print(f"power: error: {error}", file=sys.stderr)
        return 2
    text = "\n".join(sections)
    if args.out is None:
        sys.stdout.write(text)
    else:
        from cropnav_gym.fileio import write_text_atomic

        write_text_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
