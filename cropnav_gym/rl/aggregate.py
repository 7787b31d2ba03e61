"""Statistics over training seeds with rliable: how a task's algorithms compare, not one run's.

A learned agent is one draw of its training: another seed gives another agent. Following
Agarwal et al. (2021, "Deep RL at the edge of the statistical precipice", rliable), a task's
runs are summarised per algorithm (a recipe: ``ppo``, ``sac``, ``ppo_critic_warmup``...) over
their training seeds by

- the **IQM** (interquartile mean: the mean of the middle half of the runs' scores) with a
  95 % **stratified-bootstrap** interval,
- the **probability of improvement** P(X > Y) of each algorithm over each other (the chance that
  a run of X scores above a run of Y, the Mann-Whitney U statistic over the runs), with its
  bootstrap interval,
- **performance profiles**: the share of runs scoring above each threshold τ, with intervals,

and a figure of the **learning curves**: each algorithm's validation return against env steps,
the median over its training seeds with a band from the 25th to the 75th percentile.

The scores are either each run's final validation return (the mean over its last evaluation's
episodes, ``evaluations.json``) or given per run (:class:`Scores`, e.g. each seed's agent on the
evaluation seeds of ``cropnav evaluate``: one row per run, one column per evaluation seed, the
same seeds for every run). :func:`read_runs` reads run folders of ``cropnav train``
(``<out>/<recipe>/<env id>_seed<seed>/``); :func:`aggregate` computes; :func:`write_report`
writes a markdown table per task and its figures (``cropnav aggregate``).

rliable, matplotlib and their dependencies are imported inside the functions.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cropnav_gym.config import ConfigError, load_yaml
from cropnav_gym.fileio import write_json_atomic, write_text_atomic

#: Bootstrap replications of the intervals (rliable's default is 50 000 for final scores).
REPS = 10_000
#: Coverage of every interval.
CONFIDENCE = 0.95
#: Thresholds of a performance profile: this many, from the lowest score to the highest.
PROFILE_POINTS = 51
#: The report's heading.
TITLE = "Training over seeds: IQM, probability of improvement, learning curves"
#: Seeds the bootstraps: the same runs give the same intervals.
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Run:
    """One training run, as ``evaluations.json`` and ``config.yml`` record it."""

    folder: Path
    env_id: str  # the task
    algorithm: str  # the recipe it was trained with (its folder's name), else its algo
    seed: int  # the training seed
    timesteps: np.ndarray  # [env steps] of each evaluation
    returns: np.ndarray  # each evaluation's mean return over its episodes

    @property
    def final(self) -> float:
        """The last evaluation's mean return: the final model's validation score."""
        return float(self.returns[-1])


@dataclass
class Scores:
    """Per-run scores of one task: algorithm -> (runs, columns) array (a column per
    evaluation seed, the same seeds for every run, or one column of final scores)."""

    env_id: str
    by_algorithm: dict[str, np.ndarray] = field(default_factory=dict)

    def add(self, algorithm: str, scores: Any) -> None:
        array = np.asarray(scores, dtype=float)
        if array.ndim == 1:
            array = array[:, None]
        if array.ndim != 2 or array.size == 0 or not np.all(np.isfinite(array)):
            raise ConfigError(
                f"scores of {algorithm} on {self.env_id}: expected a non-empty list of finite "
                f"numbers per run, got shape {array.shape}"
            )
        previous = self.by_algorithm.get(algorithm)
        if previous is not None:
            if previous.shape[1] != array.shape[1]:
                raise ConfigError(
                    f"scores of {algorithm} on {self.env_id}: runs with {previous.shape[1]} and "
                    f"{array.shape[1]} evaluation scores"
                )
            array = np.concatenate([previous, array])
        self.by_algorithm[algorithm] = array


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap interval."""

    estimate: float
    low: float
    high: float


@dataclass(frozen=True)
class TaskSummary:
    """What :func:`aggregate` finds for one task."""

    env_id: str
    runs: dict[str, int]  # algorithm -> runs (training seeds)
    iqm: dict[str, Interval]
    mean: dict[str, Interval]
    improvement: dict[tuple[str, str], Interval]  # (X, Y) -> P(X > Y)
    thresholds: np.ndarray  # τ of the performance profiles
    profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  # share > τ, low, high


def iqm(scores: np.ndarray) -> float:
    """The interquartile mean of all ``scores``: rliable's ``aggregate_iqm``."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(scores))


_RUN_NAME = re.compile(r"^(?P<env_id>.+)_seed(?P<seed>\d+)$")


def read_runs(folders: Iterable[str | Path]) -> list[Run]:
    """The runs in ``folders``: run folders, or folders holding run folders (``runs/``,
    ``runs/sac/``), found by their ``evaluations.json`` and ``config.yml``.

    A run's algorithm is its recipe's name, the folder above it in ``cropnav train``'s layout
    (``runs/ppo_critic_warmup/CropNav-RowFollow-v0_seed1`` is ``ppo_critic_warmup``); an agents
    folder ``<name>_seed<seed>`` is ``<name>`` (``agents/sac_assist_seed1`` is ``sac_assist``);
    any other folder (a committed ``agents/ppo_row_follow``) is named by its recipe's algo.

    Raises:
        ConfigError: a folder holds no run, a run's files are damaged, or two runs share an
            algorithm, a task and a seed.
    """
    found: list[Path] = []
    for folder in map(Path, folders):
        if (folder / "evaluations.json").is_file():
            found.append(folder)
            continue
        inside = sorted(p.parent for p in folder.glob("**/evaluations.json"))
        if not inside:
            raise ConfigError(f"{folder}: no training run (no evaluations.json in or below it)")
        found.extend(inside)
    runs = [_read_run(folder) for folder in dict.fromkeys(found)]
    seen: dict[tuple[str, str, int], Path] = {}
    for run in runs:
        key = (run.env_id, run.algorithm, run.seed)
        if key in seen:
            raise ConfigError(
                f"{run.folder} and {seen[key]}: both {run.algorithm} on {run.env_id} with seed "
                f"{run.seed}; aggregate one run per training seed"
            )
        seen[key] = run.folder
    return runs


def _read_run(folder: Path) -> Run:
    config_path = folder / "config.yml"
    try:
        config = load_yaml(config_path)
        evaluations = json.loads((folder / "evaluations.json").read_bytes())
        env_id, recipe = next(iter(config.items()))
        points = [
            (int(e["timesteps"]), float(e["mean_reward"])) for e in evaluations["evaluations"]
        ]
    except (OSError, ValueError, KeyError, TypeError, StopIteration, AttributeError) as error:
        raise ConfigError(f"{folder}: not a readable training run ({error})") from None
    if not points:
        raise ConfigError(f"{folder}: evaluations.json holds no evaluation")
    recipe = recipe if isinstance(recipe, dict) else {}
    match = _RUN_NAME.match(folder.name)
    if match is not None and match["env_id"] == env_id:  # <out>/<recipe>/<env id>_seed<seed>
        algorithm, seed = folder.parent.name, int(match["seed"])
    elif match is not None:  # an agents folder, <name>_seed<seed>
        algorithm, seed = match["env_id"], int(match["seed"])
    else:
        algorithm, seed = str(recipe.get("algo", "ppo")), int(recipe.get("seed", 0))
    points.sort()
    timesteps, returns = (np.asarray(column) for column in zip(*points, strict=True))
    return Run(folder, str(env_id), algorithm, seed, timesteps, returns.astype(float))


def final_scores(runs: Iterable[Run]) -> dict[str, Scores]:
    """Each task's final validation returns, one per run, by algorithm."""
    tasks: dict[str, Scores] = {}
    for run in sorted(runs, key=lambda r: (r.env_id, r.algorithm, r.seed)):
        tasks.setdefault(run.env_id, Scores(run.env_id)).add(run.algorithm, [run.final])
    return tasks


def read_scores(path: str | Path) -> dict[str, Scores]:
    """Per-run scores from a JSON file: ``{env id: {algorithm: [run scores, ...]}}``, a run's
    scores a number or a list (one per evaluation seed, the same seeds for every run).

    Raises:
        ConfigError: not such a file.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_bytes())
    except (OSError, ValueError) as error:
        raise ConfigError(f"{path}: not a readable JSON file ({error})") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ConfigError(f"{path}: expected {{env id: {{algorithm: [run scores]}}}}")
    tasks = {}
    for env_id, algorithms in data.items():
        scores = Scores(env_id)
        for algorithm, values in algorithms.items():
            try:
                scores.add(algorithm, values)
            except (TypeError, ValueError) as error:
                raise ConfigError(f"{path}: {env_id}.{algorithm}: {error}") from None
        tasks[env_id] = scores
    return tasks


def _rliable_estimates(score_dict: Mapping[str, Any], func: Any, reps: int) -> tuple[dict, dict]:
    """The point estimates and stratified-bootstrap intervals of ``func`` (rliable), seeded."""
    from rliable import library

    state = np.random.RandomState(BOOTSTRAP_SEED)
    # rliable's stratified bootstrap draws its resamples from numpy's global generator, not
    # from the random_state it is given: seed that too, and put it back afterwards
    saved = np.random.get_state()
    np.random.seed(BOOTSTRAP_SEED)
    try:
        with warnings.catch_warnings():
            # rliable hands arch a RandomState by the keyword arch is deprecating; the draws
            # are the same either way
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            return library.get_interval_estimates(
                score_dict,
                func,
                reps=reps,
                confidence_interval_size=CONFIDENCE,
                random_state=state,
            )
    finally:
        np.random.set_state(saved)


def _interval(point: Any, bounds: Any) -> Interval:
    low, high = np.ravel(bounds)
    return Interval(float(np.ravel(point)[0]), float(low), float(high))


def interval_estimates(
    score_dict: Mapping[str, np.ndarray], func: Any, reps: int = REPS
) -> dict[str, Interval]:
    """``func`` (an rliable aggregate, e.g. ``metrics.aggregate_iqm``) of each algorithm's
    (runs, columns) scores with its 95 % stratified-bootstrap interval, seeded."""
    points, bounds = _rliable_estimates(score_dict, func, reps)
    return {key: _interval(points[key], bounds[key]) for key in score_dict}


def aggregate(scores: Scores, reps: int = REPS, progress: bool | None = None) -> TaskSummary:
    """Rliable's interval estimates for one task's ``scores`` (see the module's description).

    Args:
        scores: the task's per-run scores, by algorithm.
        reps: bootstrap replications of each interval.
        progress: a tqdm bar over the estimates: True, False, or None for on a terminal only.
    """
    from rliable import library, metrics

    data = scores.by_algorithm
    algorithms = list(data)
    pairs = [(x, y) for x in algorithms for y in algorithms if x != y]
    everything = np.concatenate([a.ravel() for a in data.values()])
    thresholds = np.linspace(everything.min(), everything.max(), PROFILE_POINTS)
    steps = ["IQM", "mean", "profiles"] + [f"P({x} > {y})" for x, y in pairs]
    bar = tqdm(
        steps, desc=f"bootstrap {scores.env_id}", disable=None if progress is None else not progress
    )

    with bar:
        bar.set_postfix_str("IQM")
        iqms = interval_estimates(data, metrics.aggregate_iqm, reps)
        bar.update()
        means = interval_estimates(data, metrics.aggregate_mean, reps)
        bar.update()
        points, bounds = _rliable_estimates(
            data, lambda x: library.score_distributions(x, thresholds), reps
        )
        profiles = {
            key: (np.asarray(points[key]), np.asarray(bounds[key][0]), np.asarray(bounds[key][1]))
            for key in algorithms
        }
        bar.update()
        improvement = {}
        for x, y in pairs:
            point, bound = _rliable_estimates(
                {"pair": [data[x], data[y]]}, metrics.probability_of_improvement, reps
            )
            improvement[(x, y)] = _interval(point["pair"], bound["pair"])
            bar.update()
    return TaskSummary(
        scores.env_id,
        {key: len(value) for key, value in data.items()},
        iqms,
        means,
        improvement,
        thresholds,
        profiles,
    )


@dataclass(frozen=True)
class Curve:
    """An algorithm's learning curve over its training seeds."""

    timesteps: np.ndarray  # [env steps] where every seed's run has an evaluation or a later one
    median: np.ndarray
    low: np.ndarray  # 25th percentile over the seeds
    high: np.ndarray  # 75th percentile
    seeds: int


def learning_curves(runs: Iterable[Run]) -> dict[str, dict[str, Curve]]:
    """Each task's learning curves by algorithm: every run's validation returns, linearly
    interpolated onto the union of the algorithm's evaluation steps up to its shortest run,
    then the median and the interquartile band over the seeds at each step."""
    grouped: dict[str, dict[str, list[Run]]] = {}
    for run in runs:
        grouped.setdefault(run.env_id, {}).setdefault(run.algorithm, []).append(run)
    curves: dict[str, dict[str, Curve]] = {}
    for env_id, algorithms in sorted(grouped.items()):
        curves[env_id] = {}
        for algorithm, members in sorted(algorithms.items()):
            end = min(int(run.timesteps[-1]) for run in members)
            start = max(int(run.timesteps[0]) for run in members)
            grid = np.unique(np.concatenate([run.timesteps for run in members]))
            grid = grid[(grid >= start) & (grid <= end)]
            values = np.stack([np.interp(grid, run.timesteps, run.returns) for run in members])
            low, median, high = np.percentile(values, [25, 50, 75], axis=0)
            curves[env_id][algorithm] = Curve(grid, median, low, high, len(members))
    return curves


def _safe(env_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", env_id)


def _interval_text(interval: Interval) -> str:
    return f"{interval.estimate:.3g} [{interval.low:.3g}, {interval.high:.3g}]"


def summary_markdown(summary: TaskSummary, source: str) -> str:
    """One task's summary as markdown: a table of IQM and mean per algorithm, the
    probabilities of improvement, and the figures' names."""
    percent = f"{CONFIDENCE:.0%}"
    lines = [
        f"## {summary.env_id}",
        "",
        f"Scores: {source}. Intervals: {percent} stratified bootstrap over the runs (rliable).",
        "",
        f"| algorithm | runs | IQM [{percent} CI] | mean [{percent} CI] |",
        "|---|---|---|---|",
    ]
    for algorithm, runs in summary.runs.items():
        lines.append(
            f"| {algorithm} | {runs} | {_interval_text(summary.iqm[algorithm])} | "
            f"{_interval_text(summary.mean[algorithm])} |"
        )
    if summary.improvement:
        lines += ["", f"| X | Y | P(X > Y) [{percent} CI] |", "|---|---|---|"]
        for (x, y), interval in summary.improvement.items():
            lines.append(f"| {x} | {y} | {_interval_text(interval)} |")
    return "\n".join(lines) + "\n"


def write_report(
    tasks: Mapping[str, Scores],
    out: str | Path,
    runs: list[Run] | None = None,
    *,
    source: str = "each run's final validation return (evaluations.json)",
    reps: int = REPS,
    progress: bool | None = None,
    header: Callable[[str, str], str] | None = None,
) -> list[Path]:
    """Aggregate each task's scores and write, atomically, ``out/aggregate.md`` (a section per
    task with its figures; ``header(title, body)`` makes the page, e.g. with the command's
    provenance, else the title heads it),
    ``out/aggregate.json`` (the same numbers), and per task
    ``<env id>_profiles.png`` and, from ``runs``, ``<env id>_curves.png``.

    Returns:
        The files written.
    """
    out = Path(out)
    written = []
    sections = []
    numbers: dict[str, Any] = {}
    curves = learning_curves(runs) if runs else {}
    for env_id, scores in tasks.items():
        summary = aggregate(scores, reps=reps, progress=progress)
        sections.append(summary_markdown(summary, source))
        numbers[env_id] = _summary_json(summary)
        profiles = plot_profiles(summary, out / f"{_safe(env_id)}_profiles.png")
        if env_id in curves:
            path = out / f"{_safe(env_id)}_curves.png"
            written.append(plot_learning_curves(env_id, curves[env_id], path))
            sections.append(f"![{env_id}: validation return over training]({path.name})\n")
        written.append(profiles)
        sections.append(f"![{env_id}: performance profiles]({profiles.name})\n")
    body = "\n".join(sections)
    page = f"# {TITLE}\n\n{body}" if header is None else header(TITLE, body)
    written.append(write_text_atomic(out / "aggregate.md", page))
    written.append(write_json_atomic(out / "aggregate.json", numbers))
    return written


def _summary_json(summary: TaskSummary) -> dict[str, Any]:
    def interval(value: Interval) -> dict[str, float]:
        return {"estimate": value.estimate, "low": value.low, "high": value.high}

    return {
        "runs": summary.runs,
        "iqm": {k: interval(v) for k, v in summary.iqm.items()},
        "mean": {k: interval(v) for k, v in summary.mean.items()},
        "probability_of_improvement": [
            {"x": x, "y": y, **interval(v)} for (x, y), v in summary.improvement.items()
        ],
        "profiles": {
            "thresholds": summary.thresholds.tolist(),
            **{
                k: {"share": p.tolist(), "low": lo.tolist(), "high": hi.tolist()}
                for k, (p, lo, hi) in summary.profiles.items()
            },
        },
        "confidence": CONFIDENCE,
    }


def _figure(width: float, height: float) -> Any:
    from cropnav_gym.errors import require_extra

    require_extra("matplotlib", "the aggregate's figures")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_learning_curves(env_id: str, curves: Mapping[str, Curve], path: Path) -> Path:
    """Validation return vs env steps, one line per algorithm (the median over its training
    seeds) with its interquartile band; written atomically."""
    from cropnav_gym.plotting import save_figure

    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot()
    for algorithm, curve in curves.items():
        seeds = f"{curve.seeds} seed{'s' if curve.seeds != 1 else ''}"
        (line,) = ax.plot(curve.timesteps, curve.median, label=f"{algorithm} ({seeds})")
        ax.fill_between(curve.timesteps, curve.low, curve.high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("validation return")
    ax.set_title(f"{env_id}: median over training seeds, band 25th-75th percentile")
    ax.legend(frameon=False, fontsize="small")
    return save_figure(fig, path)


def plot_profiles(summary: TaskSummary, path: Path) -> Path:
    """Performance profiles: the share of runs scoring above τ, per algorithm, with its
    bootstrap band; written atomically."""
    from cropnav_gym.plotting import save_figure

    fig = _figure(6.0, 4.0)
    ax = fig.add_subplot()
    for algorithm, (share, low, high) in summary.profiles.items():
        (line,) = ax.plot(summary.thresholds, share, label=algorithm)
        ax.fill_between(summary.thresholds, low, high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("score τ")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_title(f"{summary.env_id}: performance profiles")
    ax.legend(frameon=False, fontsize="small")
    return save_figure(fig, path)


__all__ = [
    "Curve",
    "Interval",
    "Run",
    "Scores",
    "TaskSummary",
    "aggregate",
    "final_scores",
    "iqm",
    "learning_curves",
    "read_runs",
    "read_scores",
    "write_report",
]
