"""Figures with matplotlib: the top-down overview of a whole field (ground, stalks, mission,
driven path) and a training run's curve.

Figures are built as :class:`matplotlib.figure.Figure` objects on an Agg canvas, never through
pyplot, so plotting needs no display and leaves no global state behind. matplotlib is imported
inside the functions: importing this module costs nothing.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from cropnav_gym.errors import require_extra
from cropnav_gym.fileio import write_atomic

if TYPE_CHECKING:
    import matplotlib.axes
    import matplotlib.figure

    from cropnav_gym.sim.field import Field


class TrainingHistory(Protocol):
    """What :func:`plot_training_curve` reads of a run's history
    (:class:`cropnav_gym.rl.artifacts.History`, which this module, below the learning layer,
    does not import)."""

    evaluations: list[dict[str, Any]]  # timesteps, mean_reward, std_reward, episode_rewards
    episode_timesteps: list[int]  # [env steps] at each training episode's end
    episode_rewards: list[float]


#: Ground colours, the same as the top-down renderer's.
TERRAIN_COLOURS: dict[str, str] = {
    "soil": "#765e44",
    "grass": "#627c46",
    "wet_grass": "#4c6a52",
    "gravel": "#928e84",
    "mud": "#544234",
}
STALK_COLOUR = "#cedd70"
MISSION_COLOUR = "#1f5fa8"
TRAJECTORY_COLOUR = "#ffc21a"
RECOVERY_COLOUR = "#3ec1d3"
INTERVENTION_COLOUR = "#e0301e"


def _points(name: str, value: np.ndarray | None) -> np.ndarray | None:
    """``value`` as a float (k, 2) array, None kept; anything else raises naming ``name``."""
    if value is None:
        return None
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 1 and array.size == 0:
        return np.zeros((0, 2))
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name}: expected a (k, 2) array of x, y points, got shape {array.shape}")
    return array


def _figure_size(width: float, height: float) -> tuple[float, float]:
    """Inches for a field ``width`` × ``height`` metres: 12 in wide, height from the aspect."""
    fig_width = 12.0
    plot_height = fig_width * height / max(width, 1e-9)
    return fig_width, float(np.clip(plot_height, 2.0, 12.0) + 1.6)  # room for title and legend


#: [m] the ground shown around the planted plots: the headland the robot turns on, not the
#: whole world's grass, so that a long, thin field fills the figure
VIEW_MARGIN = 3.0


def field_view(field: Field, *arrays: np.ndarray | None) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of the plot: the plots and patches with :data:`VIEW_MARGIN`
    around them, widened to every point drawn (a path may leave the field), 2 % padding per axis."""
    boxes = []
    for plot in field.plots:
        xs = np.linspace(plot.x0, plot.x1, 2 if plot.curve == "straight" else 200)
        offset = np.asarray(plot.offset(xs), dtype=np.float64)
        ys = np.concatenate([plot.y0 + offset, plot.y1 + offset])
        boxes.append([[plot.x0 - VIEW_MARGIN, ys.min() - VIEW_MARGIN]])
        boxes.append([[plot.x1 + VIEW_MARGIN, ys.max() + VIEW_MARGIN]])
    if not boxes:  # no plots: the whole ground
        xmin, ymin, xmax, ymax = field.bounds
        boxes = [[[xmin, ymin]], [[xmax, ymax]]]
    points = np.concatenate(
        [np.asarray(box, dtype=np.float64) for box in boxes]
        + [a for a in arrays if a is not None and len(a)]
    )
    points = points[np.all(np.isfinite(points), axis=1)]
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.02 * (high - low)  # per axis: a long field's length must not pad its width
    return (low[0] - pad[0], low[1] - pad[1], high[0] + pad[0], high[1] + pad[1])


def counted(count: int, noun: str, plural: str | None = None) -> str:
    """``"1 recovery"``, ``"3 recoveries"``: a count with its noun in the right number."""
    return f"{count} {noun if count == 1 else plural or noun + 's'}"


def plot_field(
    field: Field,
    ax: matplotlib.axes.Axes | None = None,
    *,
    mission: np.ndarray | None = None,
    trajectory: np.ndarray | None = None,
    recoveries: np.ndarray | None = None,
    interventions: np.ndarray | None = None,
    title: str | None = None,
    stalk_size: float = 0.3,
    legend: bool = True,
) -> matplotlib.axes.Axes:
    """Draw the field top-down, with the mission and what the robot did on it.

    The view is the planted plots with :data:`VIEW_MARGIN` of headland around them, widened to
    every point drawn.

    Args:
        field: the generated field.
        ax: axes to draw on; a new Agg figure sized from the field's aspect ratio when None.
        mission: (m, 2) mission path [m] (start point + waypoints), drawn dashed.
        trajectory: (k, 2) driven path [m], drawn solid; NaN rows break the line.
        recoveries: (k, 2) where recoveries started [m].
        interventions: (k, 2) where interventions happened [m].
        title: axes title.
        stalk_size: scatter marker area of a stalk [pt²].
        legend: draw the legend below the axes (:func:`legend_below`); a figure of several
            fields draws one for all of them instead.

    Returns:
        The axes; ``ax.figure`` is its figure.

    Raises:
        ValueError: a point array is not (k, 2), or ``stalk_size`` is not positive.
    """
    mission = _points("mission", mission)
    trajectory = _points("trajectory", trajectory)
    recoveries = _points("recoveries", recoveries)
    interventions = _points("interventions", interventions)
    if not np.isfinite(stalk_size) or stalk_size <= 0.0:
        raise ValueError(f"stalk_size: must be a positive marker area, got {stalk_size!r}")

    require_extra("matplotlib", "a field plot")
    from matplotlib.patches import Circle, Polygon, Rectangle

    xmin, ymin, xmax, ymax = field.bounds
    view = field_view(field, mission, trajectory, recoveries, interventions)
    if ax is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        size = _figure_size(view[2] - view[0], view[3] - view[1])
        fig = Figure(figsize=size, dpi=150, layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()

    spec = field.spec
    ax.add_patch(
        Rectangle(
            (xmin, ymin),
            xmax - xmin,
            ymax - ymin,
            facecolor=TERRAIN_COLOURS[spec.headland_terrain],
            edgecolor="none",
            zorder=0,
        )
    )
    for plot in field.plots:
        xs = np.linspace(plot.x0, plot.x1, 2 if plot.curve == "straight" else 200)
        offset = np.asarray(plot.offset(xs), dtype=np.float64)
        outline = np.concatenate(
            [
                np.column_stack([xs, plot.y0 + offset]),
                np.column_stack([xs[::-1], plot.y1 + offset[::-1]]),
            ]
        )
        ax.add_patch(
            Polygon(
                outline, facecolor=TERRAIN_COLOURS[spec.plot_terrain], edgecolor="none", zorder=1
            )
        )
    for patch in field.patches:
        ax.add_patch(
            Circle(
                (patch.x, patch.y),
                patch.radius,
                facecolor=TERRAIN_COLOURS[patch.kind],
                edgecolor="none",
                zorder=2,
            )
        )
    if field.n_stalks:
        ax.scatter(
            field.centres[:, 0],
            field.centres[:, 1],
            s=stalk_size,
            c=STALK_COLOUR,
            marker="o",
            linewidths=0,
            rasterized=True,
            zorder=3,
        )

    if mission is not None and len(mission):
        ax.plot(
            mission[:, 0],
            mission[:, 1],
            linestyle=(0, (5, 3)),
            color=MISSION_COLOUR,
            linewidth=1.2,
            marker="o",
            markersize=3,
            label="mission",
            zorder=4,
        )
    if trajectory is not None and len(trajectory):
        ax.plot(
            trajectory[:, 0],
            trajectory[:, 1],
            color=TRAJECTORY_COLOUR,
            linewidth=1.0,
            label="trajectory",
            zorder=5,
        )
    markers = (
        (recoveries, "recovery", "^", 36, RECOVERY_COLOUR, 6),
        (interventions, "intervention", "X", 48, INTERVENTION_COLOUR, 7),
    )
    for points, name, marker, size, colour, zorder in markers:
        if points is not None and len(points):
            ax.scatter(
                points[:, 0],
                points[:, 1],
                s=size,
                marker=marker,
                c=colour,
                edgecolors="black",
                linewidths=0.6,
                label=f"{name} ({len(points)})",
                zorder=zorder,
            )

    if legend:
        legend_below(ax, [field])

    ax.set_xlim(view[0], view[2])
    ax.set_ylim(view[1], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    if title:
        ax.set_title(title)
    return ax


def legend_below(
    ax: matplotlib.axes.Axes,
    fields: list[Field],
    others: Sequence[matplotlib.axes.Axes] = (),
) -> None:
    """The legend of the lines and markers of ``ax`` (and of ``others``, each named once and
    without its count) and of the ground of ``fields``, below ``ax`` (under its tick labels
    and axis label, whatever its height)."""
    from matplotlib.patches import Patch
    from matplotlib.transforms import offset_copy

    kinds = [
        kind
        for field in fields
        for kind in (
            field.spec.plot_terrain,
            field.spec.headland_terrain,
            *(patch.kind for patch in field.patches),
        )
    ]
    ground = [
        Patch(color=TERRAIN_COLOURS[k], label=k.replace("_", " ")) for k in dict.fromkeys(kinds)
    ]
    named: dict[str, Any] = {}
    for axes in (ax, *others):
        for handle, label in zip(*axes.get_legend_handles_labels(), strict=True):
            named.setdefault(label.split(" (")[0] if len(others) else label, handle)
    handles = list(named.values())
    ax.legend(
        handles=handles + ground,
        labels=list(named) + [patch.get_label() for patch in ground],
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        bbox_transform=offset_copy(ax.transAxes, ax.figure, y=-34.0, units="points"),
        ncol=min(len(handles) + len(ground), 8),
        frameon=False,
        fontsize="small",
    )


def save_figure(fig: matplotlib.figure.Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` to ``path`` atomically, creating parent folders; the format follows the suffix.

    The figure goes to a temporary file in the same folder first and is moved into place with
    :func:`os.replace`, so a reader never sees a half-written file.
    """
    path = Path(path)
    fmt = path.suffix[1:].lower() or "png"
    return write_atomic(path, lambda name: fig.savefig(name, format=fmt, bbox_inches="tight"))


def plot_training_curve(
    history: TrainingHistory,
    title: str,
    path: Path,
    training_label: str = "training episodes (stochastic actions)",
) -> None:
    """Evaluation mean reward ± std and the training episodes' rewards vs timesteps, as a PNG
    (a training run's ``training_curve.png``). ``training_label`` names the grey points (an
    RLlib run's are each iteration's mean episode return)."""
    require_extra("matplotlib", "a training curve")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.0), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if history.episode_timesteps:
        ax.plot(
            history.episode_timesteps,
            history.episode_rewards,
            ".",
            markersize=4,
            alpha=0.4,
            color="0.45",
            label=training_label,
        )
    evaluations = history.evaluations
    steps = np.array([e["timesteps"] for e in evaluations], dtype=float)
    mean = np.array([e["mean_reward"] for e in evaluations])
    std = np.array([e["std_reward"] for e in evaluations])
    n_episodes = len(evaluations[-1]["episode_rewards"]) if evaluations else 0
    ax.plot(steps, mean, "o-", color="C0", label=f"evaluation mean, {n_episodes} episodes")
    ax.fill_between(steps, mean - std, mean + std, color="C0", alpha=0.25, label="± std")
    ax.set_xlabel("timesteps [env steps]")
    ax.set_ylabel("episode reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    save_figure(fig, path)
