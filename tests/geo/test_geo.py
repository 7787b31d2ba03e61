"""Geodesy and waypoint files: WGS84 ↔ the field frame against pyproj's geodesics, the
missions read from CSV and GeoJSON against the generator's own, each malformed file's error,
and an episode written back as GeoJSON."""

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from pyproj import Geod

import cropnav_gym  # noqa: F401 (registers the envs)
from cropnav_gym.config import ConfigError
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.geo.episode import episode_geojson
from cropnav_gym.geo.files import GeoFileError
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.geo.readers import read_waypoints
from cropnav_gym.sim.field import Field, FieldSpec
from cropnav_gym.sim.mission import Mission, MissionSpec

# a corn field in central Iowa
ORIGIN = (41.9, -93.6)
FRAME = LocalFrame(*ORIGIN)
GEOD = Geod(ellps="WGS84")
FIELD_SPEC = FieldSpec(rows_per_plot=(7,), row_length=90.0)
FIELD = Field(FIELD_SPEC, np.random.default_rng(0))
LOCAL = Mission.build(MissionSpec(), FIELD, np.random.default_rng(3))


def test_round_trip_is_exact_to_a_millimetre_over_two_kilometres():
    xy = np.random.default_rng(0).uniform(-2000.0, 2000.0, (500, 2))
    for frame in (FRAME, LocalFrame(*ORIGIN, bearing=33.0), LocalFrame(-35.2, 149.1)):
        lat, lon = frame.to_latlon(xy)
        np.testing.assert_allclose(frame.to_local(lat, lon), xy, rtol=0.0, atol=1e-3)


@pytest.mark.parametrize(("azimuth", "expected"), [(0.0, (0.0, 100.0)), (90.0, (100.0, 0.0))])
def test_a_point_100_m_north_or_east_on_the_ellipsoid(azimuth, expected):
    lon, lat, _ = GEOD.fwd(ORIGIN[1], ORIGIN[0], azimuth, 100.0)
    np.testing.assert_allclose(FRAME.to_local(lat, lon)[0], expected, rtol=0.0, atol=1e-3)


def test_a_bearing_turns_the_frame_to_the_rows():
    # rows running north: x is north, y (left of x) is west
    frame = LocalFrame(*ORIGIN, bearing=0.0)
    lon, lat, _ = GEOD.fwd(ORIGIN[1], ORIGIN[0], 90.0, 100.0)
    np.testing.assert_allclose(frame.to_local(lat, lon)[0], (0.0, -100.0), atol=1e-3)
    lon, lat, _ = GEOD.fwd(ORIGIN[1], ORIGIN[0], 0.0, 50.0)
    np.testing.assert_allclose(frame.to_local(lat, lon)[0], (50.0, 0.0), atol=1e-3)


def write_csv(
    path: Path,
    xy: np.ndarray,
    frame: LocalFrame = FRAME,
    header: str = "lat,lon,label",
    swap: bool = False,
) -> Path:
    lat, lon = frame.to_latlon(xy)
    if swap:
        lat, lon = lon, lat
    names = header.split(",")
    rows = []
    for i, (a, o) in enumerate(zip(lat, lon, strict=True)):
        values = {"lat": f"{a:.10f}", "lon": f"{o:.10f}", "label": f"wp{i + 1}"}
        rows.append(",".join(values[n] for n in names))
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def write_geojson(path: Path, xy: np.ndarray, line: bool = False, **extra):
    lat, lon = FRAME.to_latlon(xy)
    positions = [[float(o), float(a)] for a, o in zip(lat, lon, strict=True)]
    if line:
        data = {"type": "Feature", "geometry": {"type": "LineString", "coordinates": positions}}
    else:
        features = [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": p},
                "properties": {"label": f"wp{i + 1}"},
            }
            for i, p in enumerate(positions)
        ]
        data = {"type": "FeatureCollection", "features": features}
    path.write_text(json.dumps({**data, **extra}))
    return path


def file_mission(path: Path, **spec) -> Mission:
    spec = {"waypoints_file": str(path), "origin": ORIGIN, **spec}
    return Mission.build(MissionSpec(**spec), FIELD, np.random.default_rng(3))


@pytest.mark.parametrize(
    "write",
    [
        write_csv,
        lambda p, xy: write_csv(p, xy, header="label,lon,lat"),
        lambda p, xy: write_geojson(p.with_suffix(".geojson"), xy),
        lambda p, xy: write_geojson(p.with_suffix(".geojson"), xy, line=True),
    ],
    ids=["csv", "csv-lon-first", "geojson-points", "geojson-linestring"],
)
def test_a_waypoint_file_gives_the_generators_mission(tmp_path, write):
    mission = file_mission(write(tmp_path / "mission.csv", LOCAL.waypoints))
    assert mission.lanes == LOCAL.lanes
    np.testing.assert_allclose(mission.waypoints, LOCAL.waypoints, rtol=0.0, atol=1e-3)
    np.testing.assert_allclose(mission.start, LOCAL.start, rtol=0.0, atol=1e-3)
    assert mission.path.length == pytest.approx(LOCAL.path.length, abs=1e-2)


def test_a_file_mission_in_any_lane_order_and_bearing(tmp_path):
    # lanes 4 then 1, read in a frame whose rows run north-east
    frame = LocalFrame(*ORIGIN, bearing=45.0)
    xy = LOCAL.waypoints[[8, 9, 3, 2]]
    path = write_csv(tmp_path / "m.csv", xy, frame)
    mission = file_mission(path, row_bearing=45.0)
    assert mission.lanes == (4, 1)
    np.testing.assert_allclose(mission.waypoints, xy, atol=1e-3)


def test_labels_are_read_and_the_first_point_is_the_default_origin(tmp_path):
    points = read_waypoints(write_csv(tmp_path / "m.csv", LOCAL.waypoints[:2]))
    assert points.labels == ("wp1", "wp2")
    frame = MissionSpec(waypoints_file=str(tmp_path / "m.csv")).frame()
    assert (frame.lat, frame.lon) == (points.lat[0], points.lon[0])
    assert MissionSpec().frame() is None


def expect_error(path: Path, match: str, **spec) -> None:
    with pytest.raises(ValueError, match=match) as caught:
        file_mission(path, **spec)
    assert str(path) in str(caught.value)
    assert "waypoints_file" in str(caught.value)


def test_a_geojson_in_another_crs_is_refused(tmp_path):
    crs = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32615"}}
    path = write_geojson(tmp_path / "m.geojson", LOCAL.waypoints, crs=crs)
    expect_error(path, r"crs .*32615.* is not WGS84")
    wgs84 = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}
    path = write_geojson(tmp_path / "ok.geojson", LOCAL.waypoints, crs=wgs84)
    assert file_mission(path).lanes == LOCAL.lanes


def test_swapped_latitude_and_longitude_are_named(tmp_path):
    path = write_csv(tmp_path / "m.csv", LOCAL.waypoints, swap=True)
    expect_error(path, r"point 1 \(wp1\): latitude -93\.\d+ beyond ±90 \(latitude and longitude")
    # swapped where both numbers pass as latitudes: the points land far from the origin
    frame = LocalFrame(12.0, 41.0)
    path = write_csv(tmp_path / "s.csv", LOCAL.waypoints, frame, swap=True)
    expect_error(path, r"point 1 \(wp1\) .* km from the origin .*swapped\?", origin=(12.0, 41.0))
    path = write_csv(tmp_path / "ok.csv", LOCAL.waypoints, frame)
    assert file_mission(path, origin=(12.0, 41.0)).lanes == LOCAL.lanes


def test_a_point_outside_the_field_is_named(tmp_path):
    xy = LOCAL.waypoints.copy()
    xy[5] = (150.0, 2.0)
    expect_error(write_csv(tmp_path / "m.csv", xy), r"point 6 \(wp6\) .* outside the field")


def test_one_point_and_an_empty_file_are_refused(tmp_path):
    expect_error(write_csv(tmp_path / "one.csv", LOCAL.waypoints[:1]), r"two distinct points")
    twice = LOCAL.waypoints[[0, 0]]
    expect_error(write_csv(tmp_path / "twice.csv", twice), r"two distinct points, got 2")
    (tmp_path / "empty.csv").write_text("")
    expect_error(tmp_path / "empty.csv", r"the file is empty")
    (tmp_path / "header.csv").write_text("lat,lon\n")
    expect_error(tmp_path / "header.csv", r"holds no points")
    (tmp_path / "none.geojson").write_text('{"type": "FeatureCollection", "features": []}')
    expect_error(tmp_path / "none.geojson", r"holds no points")
    expect_error(tmp_path / "missing.csv", r"cannot read it")


def test_entry_exit_pairs_must_match_the_lanes(tmp_path):
    expect_error(write_csv(tmp_path / "odd.csv", LOCAL.waypoints[:3]), r"an even count, got 3")
    # entry of lane 0 paired with the entry of lane 1: same end of the rows, different lanes
    across = LOCAL.waypoints[[0, 3]]
    expect_error(write_csv(tmp_path / "across.csv", across), r"point 1 .* and point 2 .* not the")
    # both ends of lane 0 at the same end of the rows
    same_end = np.array([[-3.0, 0.38], [-1.0, 0.38]])
    expect_error(write_csv(tmp_path / "end.csv", same_end), r"one towards each end")


def test_malformed_contents_get_clear_errors(tmp_path):
    (tmp_path / "cols.csv").write_text("x,y\n1,2\n")
    with pytest.raises(GeoFileError, match=r"must name a lat and a lon column"):
        read_waypoints(tmp_path / "cols.csv")
    (tmp_path / "text.csv").write_text("lat,lon\n41.9,east\n")
    with pytest.raises(GeoFileError, match=r"line 2: expected numbers"):
        read_waypoints(tmp_path / "text.csv")
    (tmp_path / "poly.geojson").write_text('{"type": "Polygon", "coordinates": []}')
    with pytest.raises(GeoFileError, match=r"got type 'Polygon'"):
        read_waypoints(tmp_path / "poly.geojson")
    (tmp_path / "m.kml").write_text("<kml/>")
    with pytest.raises(GeoFileError, match=r"unknown format '\.kml'"):
        read_waypoints(tmp_path / "m.kml")


def test_the_scenario_checks_the_file_when_it_is_made(tmp_path):
    xy = LOCAL.waypoints.copy()
    xy[2] = (40.0, 30.0)
    path = write_csv(tmp_path / "bad.csv", xy)
    mission = {"waypoints_file": str(path), "origin": list(ORIGIN)}
    with pytest.raises(
        ConfigError, match=r"^scenario\.mission\.waypoints_file: .*bad\.csv: point 3"
    ):
        load_scenario("serpentine", {"mission": mission})
    with pytest.raises(ConfigError, match=r"scenario\.mission\.waypoints_file: .*randomize"):
        load_scenario("random_field", {"mission": mission})
    with pytest.raises(ConfigError, match=r"scenario\.mission\.origin: expected 2 values, got 1"):
        load_scenario("serpentine", {"mission": {"origin": [41.9]}})
    with pytest.raises(ConfigError, match=r"scenario\.mission\.origin\[0\]: latitude"):
        load_scenario("serpentine", {"mission": {"origin": [-93.6, 41.9]}})


def test_a_scenario_file_finds_its_waypoints_beside_it(tmp_path, monkeypatch):
    write_csv(tmp_path / "mission.csv", LOCAL.waypoints)
    (tmp_path / "field.yaml").write_text(
        "base: serpentine\nmission:\n  waypoints_file: mission.csv\n"
        f"  origin: [{ORIGIN[0]}, {ORIGIN[1]}]\n"
    )
    monkeypatch.chdir(Path.home() if Path.home() != tmp_path else "/")
    scenario = load_scenario("default", str(tmp_path / "field.yaml"))
    assert Path(scenario.mission.waypoints_file) == tmp_path / "mission.csv"
    env = gym.make("CropNav-Serpentine-v0", scenario=str(tmp_path / "field.yaml"))
    try:
        _, info = env.reset(seed=3)
        count = info["mission_count"]
        np.testing.assert_allclose(info["mission"][:count], LOCAL.waypoints, atol=1e-3)
    finally:
        env.close()


def test_an_episode_goes_back_on_the_map_in_lon_lat_order():
    trajectory = np.array([[0.0, 0.0], [10.0, 0.5], [np.nan, np.nan], [20.0, 1.0], [30.0, 1.0]])
    collection = episode_geojson(
        FRAME,
        trajectory,
        recoveries=[{"x": 10.0, "y": 0.5, "time": np.float64(3.0)}],
        interventions=[{"x": 20.0, "y": 1.0, "time": 9.0, "reason": "stuck"}],
        mission=LOCAL.path.points,
        properties={"seed": 3},
    )
    json.dumps(collection)  # plain JSON throughout
    path, mission, recovery, intervention = collection["features"]
    assert path["geometry"]["type"] == "MultiLineString"
    assert path["properties"] == {"kind": "driven_path", "seed": 3}
    lines = path["geometry"]["coordinates"]
    assert [len(line) for line in lines] == [2, 2]
    for line, expected in zip(lines, (trajectory[:2], trajectory[3:]), strict=True):
        lon, lat = np.array(line).T
        assert np.all(np.abs(lon - ORIGIN[1]) < 0.01)  # RFC 7946: longitude first
        np.testing.assert_allclose(FRAME.to_local(lat, lon), expected, atol=2e-3)
    assert len(mission["geometry"]["coordinates"]) == len(LOCAL.path.points)
    assert recovery["properties"] == {"kind": "recovery", "time": 3.0}
    assert intervention["properties"]["reason"] == "stuck"
    lon, lat = intervention["geometry"]["coordinates"]
    far = GEOD.inv(ORIGIN[1], ORIGIN[0], lon, lat)[2]
    assert far == pytest.approx(math.hypot(20.0, 1.0), abs=2e-3)


def test_the_example_field_comes_in_from_its_files_and_goes_back_on_the_map(tmp_path):
    from cropnav_gym.cli import main

    scenario = load_scenario("serpentine", "midwest_corn")
    assert scenario.field.rows_per_plot == (8,)
    # 1 cm of scatter on 4 vertices a row: a row's place to ≈ 5 mm, the spacing (the first to
    # the last of 8 rows over 7) to ≈ 1 mm; 3 of those
    assert scenario.field.row_spacing == pytest.approx(0.76, abs=0.003)
    # rows of different lengths (the curved northern edge): the plot spans the earliest start
    # to the latest end, each end a logged vertex to ≈ 1 cm; the shorter rows end in gaps
    assert scenario.field.row_length == pytest.approx(90.0, abs=0.03)
    gaps = {g.row: g for g in scenario.field.row_gaps}
    assert sorted(gaps) == list(range(1, 8)) and gaps[7].end - gaps[7].start == pytest.approx(
        4.0, abs=0.05
    )
    frame = scenario.mission.frame()
    out = tmp_path / "run"
    args = ["serpentine", "--scenario", "midwest_corn", "--max-steps", "20", "--out", str(out)]
    assert main(args) == 0
    collection = json.loads(out.with_name("run.geojson").read_text())
    driven = collection["features"][0]
    lon, lat = np.array(driven["geometry"]["coordinates"][0]).T
    # the robot starts 2 m before the first lane's entry: 3 + 2 m south of the rows' start
    start = frame.to_local(lat[0], lon[0])[0]
    assert start[0] == pytest.approx(-5.0, abs=0.3)
    assert start[1] == pytest.approx(0.38, abs=0.3)
    assert driven["properties"]["seed"] == 1_000_000
    # the driven path carries every metric of the run's JSON
    metrics = json.loads(out.with_name("run.json").read_text())
    assert driven["properties"] == {"kind": "driven_path", **metrics}
    # without a geodetic origin, no map
    plain = tmp_path / "plain"
    assert main(["serpentine", "--max-steps", "5", "--out", str(plain)]) == 0
    assert plain.with_name("plain.png").exists()
    assert not plain.with_name("plain.geojson").exists()


#: The geodesy package's modules, as paths in the package.
GEO_MODULES = sorted(
    f"geo/{path.name}"
    for path in (Path(__file__).resolve().parents[2] / "cropnav_gym" / "geo").glob("*.py")
)


@pytest.mark.parametrize("module", [*GEO_MODULES, "sim/planting.py", "sim/mission.py"])
def test_the_geodesy_sits_below_the_env_and_the_stack(module):
    import ast

    import cropnav_gym as package

    tree = ast.parse((Path(package.__file__).parent / module).read_text())
    imported = {
        node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
    } | {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
    }
    above = ("envs", "stack", "sensors", "rl", "experiments", "cli")
    assert not {m for m in imported if m.startswith("cropnav_gym.") and m.split(".")[1] in above}, (
        imported
    )
    if module in GEO_MODULES:
        # of the package, only the errors a user can fix (and the reader of their files)
        assert {
            m
            for m in imported
            if m.startswith("cropnav_gym") and m.split(".")[:2] != ["cropnav_gym", "geo"]
        } <= {"cropnav_gym.errors"}
        assert {m.split(".")[0] for m in imported if not m.startswith("cropnav_gym")} <= {
            "__future__",
            "csv",
            "functools",
            "io",
            "json",
            "re",
            "warnings",
            "math",
            "collections",
            "dataclasses",
            "pathlib",
            "typing",
            "numpy",
            "pyproj",
            "itertools",
            "struct",
            "shapefile",  # pyshp, for shapefile planting maps
        }


def test_the_wheel_ships_the_files_the_shipped_scenarios_read():
    import fnmatch
    import tomllib

    from cropnav_gym.config import load_yaml

    repo = Path(__file__).resolve().parents[2]
    pyproject = tomllib.loads((repo / "pyproject.toml").read_text())
    patterns = pyproject["tool"]["setuptools"]["package-data"]["cropnav_gym._data.envs"]
    named = [
        data.get(section, {}).get(key)
        for path in sorted((repo / "envs").glob("*.yaml"))
        for data in [load_yaml(path)]
        for section, key in (("mission", "waypoints_file"), ("field", "planting_map"))
    ]
    files = [name for name in named if name]
    assert files  # the example field
    for name in files:
        assert (repo / "envs" / name).is_file()
        assert any(fnmatch.fnmatch(name, pattern) for pattern in patterns), name
