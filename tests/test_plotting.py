"""Field overview plot and atomic figure saving."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cropnav_gym.plotting import plot_field, save_figure
from cropnav_gym.sim.field import Field, FieldSpec, TerrainPatch


@pytest.fixture(scope="module")
def field() -> Field:
    return Field(FieldSpec(), np.random.default_rng(0))


def serpentine(field: Field) -> np.ndarray:
    plot = field.plots[0]
    points = [(-4.0, plot.lane_centre_y(0, plot.x0))]
    for lane in range(plot.n_lanes):
        ends = (plot.x0 - 1.0, plot.x1 + 1.0)
        for x in ends if lane % 2 == 0 else ends[::-1]:
            points.append((x, plot.lane_centre_y(lane, x)))
    return np.array(points)


def test_overview_with_trajectory_and_markers(field: Field, tmp_path: Path) -> None:
    mission = serpentine(field)
    trajectory = np.concatenate([np.linspace(a, b, 50) for a, b in itertools.pairwise(mission)])
    ax = plot_field(
        field,
        mission=mission,
        trajectory=trajectory,
        recoveries=trajectory[[40, 200]],
        interventions=trajectory[[300]],
        title="serpentine",
    )
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    for expected in ("mission", "trajectory", "recovery (2)", "intervention (1)", "soil", "grass"):
        assert expected in labels
    assert ax.get_aspect() == 1.0
    # the view: the plots with a headland margin and every point drawn, not the world's grass
    plot = field.plots[0]
    (x_low, x_high), (y_low, y_high) = ax.get_xlim(), ax.get_ylim()
    assert x_low <= min(plot.x0 - 3.0, mission[:, 0].min()) and x_high >= plot.x1 + 3.0
    assert y_low <= plot.y0 - 3.0 and y_high >= plot.y1 + 3.0
    assert y_high - y_low < 1.2 * (plot.y1 - plot.y0 + 6.0)  # no wide band of grass
    _, ymin, _, ymax = field.bounds
    assert y_high - y_low < ymax - ymin
    assert ax.get_title() == "serpentine"
    width, height = ax.figure.get_size_inches()
    assert width > 2.0 * height  # a long, thin field gets a wide figure

    path = save_figure(ax.figure, tmp_path / "figures" / "overview.png")
    assert path == tmp_path / "figures" / "overview.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 20_000


def test_every_stalk_is_plotted(field: Field) -> None:
    ax = plot_field(field)
    offsets = [len(c.get_offsets()) for c in ax.collections]
    assert field.n_stalks in offsets


def test_two_plot_curved_field_with_patches(tmp_path: Path) -> None:
    spec = FieldSpec(
        rows_per_plot=(7, 5),
        curve="sine",
        curve_amplitude=1.0,
        terrain_patches=(TerrainPatch("mud", -4.0, 2.0, 2.0),),
    )
    two = Field(spec, np.random.default_rng(3))
    ax = plot_field(two, title="two plots")
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert "mud" in labels
    path = save_figure(ax.figure, tmp_path / "two.png")
    assert path.stat().st_size > 20_000


def test_draws_on_a_given_axes(field: Field) -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    left, right = fig.subplots(1, 2)
    assert plot_field(field, right) is right
    assert len(left.collections) == 0 and len(right.collections) > 0


def test_trajectory_may_leave_the_field(field: Field) -> None:
    trajectory = np.array([[0.0, 0.0], [130.0, -30.0], [np.nan, np.nan], [1.0, 1.0]])
    ax = plot_field(field, trajectory=trajectory)
    assert ax.get_xlim()[1] >= 130.0 and ax.get_ylim()[0] <= -30.0


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("trajectory", np.zeros((5, 3))),
        ("trajectory", np.zeros(6)),
        ("mission", np.zeros((2, 2, 2))),
        ("recoveries", np.zeros((3, 1))),
        ("interventions", [1.0, 2.0]),
    ],
)
def test_bad_shapes_raise_naming_the_argument(field: Field, name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        plot_field(field, **{name: value})


def test_save_figure_is_atomic(field: Field, tmp_path: Path) -> None:
    ax = plot_field(field)
    target = tmp_path / "overview.svg"
    save_figure(ax.figure, target)
    save_figure(ax.figure, target)  # overwriting is fine
    assert [p.name for p in tmp_path.iterdir()] == ["overview.svg"]
    assert target.read_text().lstrip().startswith("<?xml")


def test_failed_save_keeps_the_old_file_and_leaves_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "figure.png"
    target.write_bytes(b"old")

    class Broken:
        def savefig(self, name: str, **kwargs: object) -> None:
            Path(name).write_bytes(b"half")
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(Broken(), target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]


def test_import_does_not_load_matplotlib() -> None:
    code = "import sys, cropnav_gym.plotting; sys.exit('matplotlib' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
