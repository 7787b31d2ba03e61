"""The paths figures draw each run over the field it drove: one field for every run where the
rows and mission are the same for every seed, a panel per run where they differ."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cropnav_gym.experiments import figures
from cropnav_gym.experiments.figures import panels_figure, protocol_figures, run_fields
from cropnav_gym.experiments.protocols import Protocol
from cropnav_gym.experiments.report import summarise
from cropnav_gym.experiments.runner import Task, run_task

SEEDS = (1_000_000, 1_000_001, 1_000_002)
ORIGIN = (41.98512, -93.69175)


def runs_of(protocol: Protocol, seeds: tuple[int, ...], steps: int) -> list[dict]:
    return [run_task(Task(protocol, seed, steps)) for seed in seeds]


def finite(points: np.ndarray) -> np.ndarray:
    return points[np.all(np.isfinite(points), axis=1)]


@pytest.fixture(scope="module")
def random_runs() -> tuple[Protocol, list[dict]]:
    protocol = Protocol("random/oracle", "random: oracle", "CropNav-RandomField-v0", "oracle")
    return protocol, runs_of(protocol, SEEDS, 150)


def test_runs_on_fields_that_differ_by_seed_get_a_panel_each_over_their_own_field(
    random_runs: tuple[Protocol, list[dict]], tmp_path: Path
) -> None:
    protocol, runs = random_runs
    fields = run_fields(protocol.env_id, protocol.env_kwargs, SEEDS)
    assert not fields[0].same_layout(fields[1])  # the case under test: rows drawn per seed
    fig = panels_figure(fields, runs, summarise(protocol, runs))
    assert len(fig.axes) == len(runs)
    for ax, run_field, run in zip(fig.axes, fields, runs, strict=True):
        assert str(run_field.seed) in ax.get_title()
        # the panel's stalks are its own seed's field
        stalks = next(c for c in ax.collections if len(c.get_offsets()) == run_field.field.n_stalks)
        np.testing.assert_array_equal(stalks.get_offsets(), run_field.field.centres)
        (line,) = [line for line in ax.get_lines() if line.get_label() == "trajectory"]
        drawn = finite(np.asarray(line.get_xydata(), dtype=float))
        driven = finite(np.array([p for p in run["trajectory"] if p is not None], dtype=float))
        np.testing.assert_array_equal(drawn, driven)
        xmin, ymin, xmax, ymax = run_field.field.bounds
        assert drawn[:, 0].min() >= xmin and drawn[:, 0].max() <= xmax
        assert drawn[:, 1].min() >= ymin and drawn[:, 1].max() <= ymax
        (mission,) = [line for line in ax.get_lines() if line.get_label() == "mission"]
        np.testing.assert_array_equal(mission.get_xydata(), run_field.mission)

    target = tmp_path / "random__oracle.png"
    protocol_figures(protocol.env_id, protocol.env_kwargs, runs, summarise(protocol, runs), target)
    assert target.stat().st_size > 0 and not target.with_suffix(".geojson").exists()


def test_a_figure_of_many_runs_draws_the_first_few_and_says_so(
    random_runs: tuple[Protocol, list[dict]], monkeypatch: pytest.MonkeyPatch
) -> None:
    protocol, runs = random_runs
    monkeypatch.setattr(figures, "MAX_PANELS", 2)
    drawn = []
    monkeypatch.setattr(
        figures, "paths_panels", lambda fields, *args: drawn.append([f.seed for f in fields])
    )
    summary = summarise(protocol, runs)
    protocol_figures(protocol.env_id, protocol.env_kwargs, runs, summary, Path("unused.png"))
    assert drawn == [list(SEEDS[:2])]
    fields = run_fields(protocol.env_id, protocol.env_kwargs, SEEDS[:2])
    fig = panels_figure(fields, runs, summary)
    assert len(fig.axes) == 2 and "the first 2 of 3 runs" in fig.texts[0].get_text()


def test_runs_on_one_layout_share_one_field(monkeypatch: pytest.MonkeyPatch) -> None:
    protocol = Protocol("cropnav", "serpentine", "CropNav-Serpentine-v0", "oracle")
    fields = run_fields(protocol.env_id, protocol.env_kwargs, SEEDS[:2])
    assert fields[0].same_layout(fields[1])
    assert not np.array_equal(fields[0].field.centres, fields[1].field.centres)  # stalks differ
    runs = runs_of(protocol, SEEDS[:2], 30)
    chosen = []
    monkeypatch.setattr(figures, "paths_figure", lambda *args: chosen.append("one field"))
    monkeypatch.setattr(figures, "paths_panels", lambda *args: chosen.append("panels"))
    protocol_figures(
        protocol.env_id, protocol.env_kwargs, runs, summarise(protocol, runs), Path("unused.png")
    )
    assert chosen == ["one field"]


def test_the_map_of_runs_on_fields_that_differ_by_seed_gives_each_run_its_own_mission(
    tmp_path: Path,
) -> None:
    scenario = {"mission": {"origin": list(ORIGIN)}}
    protocol = Protocol(
        "random/oracle",
        "random: oracle",
        "CropNav-RandomField-v0",
        "oracle",
        options=(("scenario", scenario),),
    )
    runs = runs_of(protocol, SEEDS[:2], 40)
    target = tmp_path / "random__oracle.png"
    protocol_figures(protocol.env_id, protocol.env_kwargs, runs, summarise(protocol, runs), target)
    collection = json.loads(target.with_suffix(".geojson").read_text())
    missions = [f for f in collection["features"] if f["properties"]["kind"] == "mission"]
    assert [f["properties"]["seed"] for f in missions] == list(SEEDS[:2])
    fields = run_fields(protocol.env_id, protocol.env_kwargs, SEEDS[:2])
    assert not fields[0].same_layout(fields[1])
    for feature, run_field in zip(missions, fields, strict=True):
        assert run_field.frame is not None
        lon, lat = np.array(feature["geometry"]["coordinates"]).T
        local = np.asarray(run_field.frame.to_local(lat, lon)).reshape(-1, 2)
        np.testing.assert_allclose(local, run_field.mission, atol=1e-3)
