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


#: One run's record, as ``cropnav serpentine`` hands it to the figures: its metrics, its events
#: and its driven path (put back once: a NaN row).
ONE_RUN = {
    "env_id": "CropNav-v0",
    "seed": 3,
    "driver": "ground-truth oracle",
    "distance_m": 12.4,
    "recoveries": 1,
    "interventions": 1,
    "m_per_intervention": 12.4,
    "contacts": 2,
    "success": False,
    "recovery_events": [{"x": 5.0, "y": 0.4, "time": 2.0}],
    "intervention_events": [{"x": 9.0, "y": 0.4, "time": 4.0, "reason": "stuck"}],
}
ONE_TRAJECTORY = np.array(
    [[0.0, 0.38], [5.0, 0.4], [9.0, 0.4], [np.nan, np.nan], [9.5, 0.38], [12.0, 0.38]]
)


def test_one_run_is_drawn_over_its_field_titled_with_its_metrics(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import gymnasium as gym

    env = gym.make("CropNav-v0")
    _, info = env.reset(seed=3)
    mission = info["mission_path"][: info["mission_path_count"]]
    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig) or path)
    record = {**ONE_RUN, "trajectory": ONE_TRAJECTORY}
    figures.run_figure(env.unwrapped.field, mission, record, tmp_path / "run.png")
    env.close()
    (ax,) = drawn[0].axes
    assert ax.get_title() == (
        "CropNav-v0 seed 3: ground-truth oracle\n12 m, 1 recovery, 1 intervention, "
        "12 m/intervention, 2 plant contacts, success: no"
    )
    lines = {line.get_label(): np.asarray(line.get_xydata()) for line in ax.get_lines()}
    np.testing.assert_array_equal(lines["trajectory"], ONE_TRAJECTORY)  # NaN break and all
    np.testing.assert_array_equal(lines["mission"], mission)
    markers = {c.get_label(): c.get_offsets() for c in ax.collections if c.get_label()}
    np.testing.assert_array_equal(markers["recovery (1)"], [[5.0, 0.4]])
    np.testing.assert_array_equal(markers["intervention (1)"], [[9.0, 0.4]])
    assert figures.run_title({**ONE_RUN, "m_per_intervention": "inf", "success": True}).endswith(
        "inf m/intervention, 2 plant contacts, success: yes"
    )


def test_one_run_s_map_is_its_episode_with_the_metrics_asked_for(tmp_path: Path) -> None:
    from cropnav_gym.geo.episode import episode_geojson
    from cropnav_gym.geo.frame import LocalFrame

    frame, mission = LocalFrame(*ORIGIN), np.array([[0.0, 0.38], [20.0, 0.38]])
    record = {**ONE_RUN, "trajectory": ONE_TRAJECTORY}
    keys = tuple(ONE_RUN)
    written = json.loads(
        figures.run_geojson(frame, mission, record, tmp_path / "m", keys).read_text()
    )
    # what cropnav serpentine wrote before its map went through the figures: the episode's
    # collection, the driven path carrying every metric, the events no more than their own
    expected = episode_geojson(
        frame,
        ONE_TRAJECTORY,
        ONE_RUN["recovery_events"],
        ONE_RUN["intervention_events"],
        mission,
        properties=ONE_RUN,
    )
    assert written == json.loads(json.dumps(expected))
    kinds = [f["properties"]["kind"] for f in written["features"]]
    assert kinds == ["driven_path", "mission", "recovery", "intervention"]
    assert len(written["features"][0]["geometry"]["coordinates"]) == 2  # two stretches
    # by default, a map's driven path carries the map's few metrics, not the events again
    default = figures.run_collection(frame, mission, record)
    assert set(default["features"][0]["properties"]) == {"kind"} | (
        set(figures.MAP_PROPERTIES) & set(ONE_RUN)
    )
