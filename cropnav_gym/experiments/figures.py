"""The paper's figures from the runs: driven paths with recovery and intervention markers
(Figs. 3–6), and our m/intervention beside the paper's; and the same paths on a map, as
GeoJSON in latitude/longitude, for a field with a geodetic origin. One run alone, as
``cropnav serpentine`` draws it, goes through the same functions (:func:`run_figure`,
:func:`run_geojson`).

A run is its record: its metrics (those of
:func:`~cropnav_gym.experiments.episode.episode_metrics`), its ``recovery_events`` and
``intervention_events``, and its ``trajectory``.

A path is drawn over the field its run drove. Where a protocol's rows and mission are the same
for every seed (a preset's fields: only the stalks, gaps and ground patches differ), every run's
path goes over one field, as in the paper's Fig. 3; where they differ by seed (randomised
fields, the single lanes), each run gets a panel of its own field, the first
:data:`MAX_PANELS` runs of the protocol (:func:`protocol_figures`).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from cropnav_gym.errors import require_extra
from cropnav_gym.experiments.report import COVERAGE, Summary, format_metres, json_ready
from cropnav_gym.fileio import write_json_atomic
from cropnav_gym.geo.episode import episode_geojson
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.plotting import counted, field_view, legend_below, plot_field, save_figure
from cropnav_gym.sim.field import Field

if TYPE_CHECKING:
    import matplotlib.figure

#: The most runs a paths figure draws on fields that differ by seed, one panel each; the
#: figure says how many of the protocol's runs it shows.
MAX_PANELS = 6


@dataclass(frozen=True)
class RunField:
    """What one run drove on: its seed's field, mission path and geodetic frame."""

    seed: int
    field: Field
    mission: np.ndarray  # (m, 2) [m] the start point and the waypoints
    frame: LocalFrame | None  # None: a generated field, which has no place on Earth

    def same_layout(self, other: RunField) -> bool:
        """The same rows and the same mission: a path of one lies on the other as it lay."""
        return self.field.plots == other.field.plots and np.array_equal(self.mission, other.mission)


def run_fields(env_id: str, env_kwargs: dict[str, Any], seeds: Sequence[int]) -> list[RunField]:
    """The field, mission path and frame of each seed of ``env_id`` made with ``env_kwargs``
    (a learning task's: its base env's), as its runs met them."""
    env = gym.make(env_id, **env_kwargs)
    fields = []
    try:
        for seed in seeds:
            _, info = env.reset(seed=int(seed))
            base = getattr(env.unwrapped, "base", env.unwrapped)  # the learning tasks wrap it
            mission = np.array(info["mission_path"][: info["mission_path_count"]], dtype=float)
            fields.append(RunField(int(seed), base.field, mission, base.scenario.mission.frame()))
    finally:
        env.close()
    return fields


def protocol_figures(
    env_id: str,
    env_kwargs: dict[str, Any],
    runs: list[dict[str, Any]],
    summary: Summary,
    target: Path,
) -> Path:
    """A protocol's paths figure ``target`` and, on a field with a geodetic origin, its runs on a
    map beside it (``target`` as ``.geojson``; removed otherwise, as a previous suite's is not
    this one's).

    The first :data:`MAX_PANELS` runs' fields tell whether the protocol's rows and mission
    differ by seed: if not, :func:`paths_figure` draws every run over the first one's field;
    if so, :func:`paths_panels` draws each of those runs over its own.
    """
    if not runs:
        raise ValueError(f"{summary.protocol}: no runs to draw")
    shown = run_fields(env_id, env_kwargs, [int(r["seed"]) for r in runs[:MAX_PANELS]])
    shared = all(f.same_layout(shown[0]) for f in shown[1:])
    if shared:
        paths_figure(shown[0].field, shown[0].mission, runs, summary, target)
    else:
        paths_panels(shown, runs, summary, target)
    geojson = target.with_suffix(".geojson")
    if shown[0].frame is None:
        geojson.unlink(missing_ok=True)
    elif shared:
        paths_geojson(shown[0].frame, shown[0].mission, runs, geojson)
    else:  # every run with its own field's mission and frame
        rest = run_fields(env_id, env_kwargs, [int(r["seed"]) for r in runs[len(shown) :]])
        runs_geojson([*shown, *rest], runs, geojson)
    return target


def _events(runs: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([[e["x"], e["y"]] for r in runs for e in r[key]], dtype=float).reshape(-1, 2)


def _trajectory(run: dict[str, Any]) -> np.ndarray:
    """(k, 2) a run record's driven path [m], NaN rows where JSON holds None (a break); none
    for a run adopted from a reference result, which keeps no path."""
    return np.array(
        [(np.nan, np.nan) if p is None else p for p in run.get("trajectory", ())], dtype=float
    ).reshape(-1, 2)


def seed_list(seeds: list[int]) -> str:
    """``"1000000–1000019"`` for consecutive seeds, else the seeds one by one."""
    ordered = sorted(seeds)
    if len(ordered) > 2 and ordered == list(range(ordered[0], ordered[-1] + 1)):
        return f"{ordered[0]}–{ordered[-1]}"
    return ", ".join(map(str, seeds))


def _headline(summary: Summary, seeds: str) -> str:
    return (
        f"{summary.title}: {summary.runs} runs (seeds {seeds})\n"
        f"{summary.distance_m:.0f} m, {counted(summary.recoveries, 'recovery', 'recoveries')}, "
        f"{counted(summary.interventions, 'intervention')}, "
        f"{format_metres(summary.m_per_intervention)} m/intervention"
    )


def run_title(run: dict[str, Any]) -> str:
    """A run's figure title: its env, seed and driver, then its metrics."""
    per = run["m_per_intervention"]
    return (
        f"{run['env_id']} seed {run['seed']}: {run['driver']}\n"
        f"{run['distance_m']:.0f} m, "
        f"{counted(run['recoveries'], 'recovery', 'recoveries')}, "
        f"{counted(run['interventions'], 'intervention')}, "
        f"{per if isinstance(per, str) else f'{per:.0f}'} m/intervention, "
        f"{counted(run['contacts'], 'plant contact')}, "
        f"success: {'yes' if run['success'] else 'no'}"
    )


def run_figure(field: Field, mission: np.ndarray, run: dict[str, Any], path: Path) -> Path:
    """One run's driven path, recoveries and interventions over the field it drove, titled by
    :func:`run_title` (``cropnav serpentine``'s plot)."""
    return _draw_paths(field, mission, [run], run_title(run), path)


def paths_figure(
    field: Field, mission: np.ndarray, runs: list[dict[str, Any]], summary: Summary, path: Path
) -> Path:
    """Every run's driven path over one field, as in the paper's Fig. 3: for a protocol whose
    rows and mission are the same for every seed (:meth:`RunField.same_layout`), drawn with
    the first run's stalks, gaps and patches."""
    title = _headline(summary, seed_list([int(r["seed"]) for r in runs]))
    return _draw_paths(field, mission, runs, title, path)


def _draw_paths(
    field: Field, mission: np.ndarray, runs: list[dict[str, Any]], title: str, path: Path
) -> Path:
    """``runs``' paths (one line, broken between runs) and events over ``field``, to ``path``."""
    pieces = []
    for r in runs:
        pieces.extend([_trajectory(r), np.full((1, 2), np.nan)])
    trajectory = np.vstack(pieces[:-1]) if pieces else None  # no break after the last run
    ax = plot_field(
        field,
        mission=mission,
        trajectory=trajectory,
        recoveries=_events(runs, "recovery_events"),
        interventions=_events(runs, "intervention_events"),
        title=title,
    )
    return save_figure(ax.figure, path)


def paths_panels(
    fields: Sequence[RunField], runs: list[dict[str, Any]], summary: Summary, path: Path
) -> Path:
    """:func:`panels_figure` written to ``path``."""
    return save_figure(panels_figure(fields, runs, summary), path)


def panels_figure(
    fields: Sequence[RunField], runs: list[dict[str, Any]], summary: Summary
) -> matplotlib.figure.Figure:
    """One panel per run of ``fields`` (the first runs of the protocol, in order), each run's
    path over its own field and mission; the title's totals are over every run."""
    require_extra("matplotlib", "the paths figure")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    by_seed = {int(r["seed"]): r for r in runs}
    drawn = [(f, by_seed[f.seed]) for f in fields]
    aspects = []
    for run_field, run in drawn:
        xmin, ymin, xmax, ymax = field_view(run_field.field, _trajectory(run), run_field.mission)
        aspects.append(float(np.clip((ymax - ymin) / max(xmax - xmin, 1e-9), 0.08, 1.0)))
    width = 12.0
    fig = Figure(
        figsize=(width, sum(width * a + 0.45 for a in aspects) + 1.4),
        dpi=150,
        layout="constrained",
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(drawn), 1, squeeze=False, height_ratios=aspects)[:, 0]
    for ax, (run_field, run) in zip(axes, drawn, strict=True):
        plot_field(
            run_field.field,
            ax,
            mission=run_field.mission,
            trajectory=_trajectory(run),
            recoveries=_events([run], "recovery_events"),
            interventions=_events([run], "intervention_events"),
            title=(
                f"seed {run_field.seed}: {run['distance_m']:.0f} m, "
                f"{counted(run['recoveries'], 'recovery', 'recoveries')}, "
                f"{counted(run['interventions'], 'intervention')}"
            ),
            legend=False,
        )
        ax.title.set_fontsize("small")
    shown = "each run over its own field (its rows or mission differ by seed)"
    if len(drawn) < len(runs):
        shown += f"; the first {len(drawn)} of {len(runs)} runs"
    seeds = seed_list([int(r["seed"]) for r in runs])
    fig.suptitle(f"{_headline(summary, seeds)}\n{shown}")
    legend_below(axes[-1], [f.field for f, _ in drawn], others=axes[:-1])
    return fig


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


def run_collection(
    frame: LocalFrame,
    mission: np.ndarray | None,
    run: dict[str, Any],
    keys: Sequence[str] = MAP_PROPERTIES,
) -> dict[str, Any]:
    """A run as a GeoJSON FeatureCollection (:func:`cropnav_gym.geo.episode.episode_geojson`): its
    driven path carrying the run's ``keys``, its events, and the mission when ``mission`` is
    given."""
    return episode_geojson(
        frame,
        _trajectory(run),
        run["recovery_events"],
        run["intervention_events"],
        mission,
        properties={key: run[key] for key in keys if key in run},
    )


def run_geojson(
    frame: LocalFrame,
    mission: np.ndarray,
    run: dict[str, Any],
    path: Path,
    keys: Sequence[str] = MAP_PROPERTIES,
) -> Path:
    """One run's :func:`run_collection`, with its mission, written to ``path``
    (``cropnav serpentine``'s map)."""
    return write_json_atomic(path, json_ready(run_collection(frame, mission, run, keys)))


def _run_features(
    frame: LocalFrame, mission: np.ndarray | None, run: dict[str, Any]
) -> list[dict[str, Any]]:
    """A run's GeoJSON features (:func:`run_collection`), each naming its seed, so that the
    runs of one map can be told apart."""
    features = run_collection(frame, mission, run)["features"]
    for feature in features:
        feature["properties"].setdefault("seed", run["seed"])
    return features


def paths_geojson(
    frame: LocalFrame, mission: np.ndarray, runs: list[dict[str, Any]], path: Path
) -> Path:
    """Every run's driven path, recoveries and interventions as one GeoJSON FeatureCollection
    in WGS84 (each feature names its run's seed), with the mission, the same for every run,
    once: for a protocol whose rows and mission are the same for every seed."""
    features = []
    for i, run in enumerate(runs):
        features.extend(_run_features(frame, mission if i == 0 else None, run))
    collection = {"type": "FeatureCollection", "features": features}
    return write_json_atomic(path, json_ready(collection))


def runs_geojson(fields: Sequence[RunField], runs: list[dict[str, Any]], path: Path) -> Path:
    """Every run's driven path, recoveries and interventions with its own mission (each feature
    naming its seed), placed by its own field's frame: for a protocol whose fields differ by
    seed, where no one mission is every run's. A field without a frame is refused."""
    by_seed = {f.seed: f for f in fields}
    features = []
    for run in runs:
        run_field = by_seed[int(run["seed"])]
        if run_field.frame is None:
            raise ValueError(f"seed {run_field.seed}: its field has no geodetic origin")
        features.extend(_run_features(run_field.frame, run_field.mission, run))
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
