"""The paper's figures from the runs: driven paths with recovery and intervention markers
(Figs. 3–6), and our m/intervention beside the paper's; and the same paths on a map, as
GeoJSON in latitude/longitude, for a field with a geodetic origin."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from cropnav_gym.errors import require_extra
from cropnav_gym.experiments.report import COVERAGE, Summary, format_metres, json_ready
from cropnav_gym.fileio import write_json_atomic
from cropnav_gym.geo import LocalFrame, episode_geojson
from cropnav_gym.plotting import counted, plot_field, save_figure
from cropnav_gym.sim.field import Field


def _events(runs: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([[e["x"], e["y"]] for r in runs for e in r[key]], dtype=float).reshape(-1, 2)


def _trajectory(run: dict[str, Any]) -> np.ndarray:
    """(k, 2) a run record's driven path [m], NaN rows where JSON holds None (a break)."""
    return np.array(
        [(np.nan, np.nan) if p is None else p for p in run["trajectory"]], dtype=float
    ).reshape(-1, 2)


def seed_list(seeds: list[int]) -> str:
    """``"1000000–1000019"`` for consecutive seeds, else the seeds one by one."""
    ordered = sorted(seeds)
    if len(ordered) > 2 and ordered == list(range(ordered[0], ordered[-1] + 1)):
        return f"{ordered[0]}–{ordered[-1]}"
    return ", ".join(map(str, seeds))


def paths_figure(
    field: Field, mission: np.ndarray, runs: list[dict[str, Any]], summary: Summary, path: Path
) -> Path:
    """Every run's driven path over the field of the first run's seed (the rows lie in the
    same place for every seed; stalks, gaps and patches differ), as in the paper's Fig. 3."""
    pieces = []
    for r in runs:
        pieces.extend([_trajectory(r), np.full((1, 2), np.nan)])
    trajectory = np.vstack(pieces) if pieces else None
    seeds = seed_list([int(r["seed"]) for r in runs])
    title = (
        f"{summary.title}: {summary.runs} runs (seeds {seeds})\n"
        f"{summary.distance_m:.0f} m, {counted(summary.recoveries, 'recovery', 'recoveries')}, "
        f"{counted(summary.interventions, 'intervention')}, "
        f"{format_metres(summary.m_per_intervention)} m/intervention"
    )
    ax = plot_field(
        field,
        mission=mission,
        trajectory=trajectory,
        recoveries=_events(runs, "recovery_events"),
        interventions=_events(runs, "intervention_events"),
        title=title,
    )
    return save_figure(ax.figure, path)


#: Run metrics a map's driven-path feature carries (the events are features of their own).
MAP_PROPERTIES = (
    "protocol",
    "seed",
    "driver",
    "distance_m",
    "recoveries",
    "interventions",
    "m_per_intervention",
    "contacts",
    "lateral_rms_m",
    "success",
)


def paths_geojson(
    frame: LocalFrame, mission: np.ndarray, runs: list[dict[str, Any]], path: Path
) -> Path:
    """Every run's driven path, recoveries and interventions as one GeoJSON FeatureCollection
    in WGS84 (:func:`cropnav_gym.geo.episode_geojson` per run; each feature names its run's
    seed), with the mission of the first run's seed once."""
    features = []
    for i, run in enumerate(runs):
        collection = episode_geojson(
            frame,
            _trajectory(run),
            run["recovery_events"],
            run["intervention_events"],
            mission if i == 0 else None,
            properties={key: run[key] for key in MAP_PROPERTIES if key in run},
        )
        for feature in collection["features"]:
            feature["properties"].setdefault("seed", run["seed"])
        features.extend(collection["features"])
    collection = {"type": "FeatureCollection", "features": features}
    return write_json_atomic(path, json_ready(collection))


def comparison_figure(summaries: list[Summary], path: Path) -> Path:
    """m/intervention per protocol, ours (with the bootstrap interval) beside the paper's."""
    require_extra("matplotlib", "the comparison figure")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.2), dpi=150, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = np.arange(len(summaries))
    finite = [s.m_per_intervention for s in summaries if math.isfinite(s.m_per_intervention)]
    top = 2.0 * max([*finite, *(s.paper_m_per_intervention or 0.0 for s in summaries), 100.0])
    ours = np.array([min(s.m_per_intervention, top) for s in summaries])
    low = np.array([min(s.m_per_intervention_low, top) for s in summaries])
    high = np.array([min(s.m_per_intervention_high, top) for s in summaries])
    ax.bar(x - 0.2, ours, 0.4, label="simulation (this benchmark)", color="#3b7d3b")
    ax.errorbar(
        x - 0.2, ours, yerr=[ours - low, high - ours], fmt="none", ecolor="black", capsize=3
    )
    paper = np.array([s.paper_m_per_intervention or np.nan for s in summaries])
    ax.bar(x + 0.2, paper, 0.4, label="paper, Table I (field robot)", color="#c9a227")
    for xi, s in zip(x, summaries, strict=True):
        if math.isinf(s.m_per_intervention):
            ax.text(xi - 0.2, top, "no\nintervention", ha="center", va="top", fontsize=7)
    ax.set_yscale("log")
    ax.set_xticks(x, [textwrap.fill(s.title, 24) for s in summaries], fontsize=7)
    ax.set_ylabel("metres per intervention")
    ax.set_title(f"Metres per intervention (bars: {100 * COVERAGE:.0f} % bootstrap over seeds)")
    ax.legend(fontsize=8)
    return save_figure(fig, path)
