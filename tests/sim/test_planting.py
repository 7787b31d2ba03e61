"""Planting maps: rows as GeoJSON lines read into the generator's layout, the same stalks as
the generated field for the same seed, and each map the layout cannot hold refused."""

import json
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod

from cropnav_gym.config import ConfigError, from_dict
from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.sim.field import Field, FieldSpec

ORIGIN = (41.9, -93.6)
GEOD = Geod(ellps="WGS84")


def rows_of(field: Field, points: int = 2) -> list[np.ndarray]:
    """Each row of a generated field as ``points`` points along it, (points, 2) [m]."""
    rows = []
    for p in field.plots:
        x = np.linspace(p.x0, p.x1, points)
        for j in range(p.n_rows):
            rows.append(np.column_stack([x, p.y0 + j * p.spacing + p.offset(x)]))
    return rows


def write_map(path: Path, rows: list[np.ndarray], frame: LocalFrame, **extra) -> Path:
    features = []
    for row in rows:
        lat, lon = frame.to_latlon(row)
        coordinates = [[float(o), float(a)] for a, o in zip(lat, lon, strict=True)]
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coordinates},
                "properties": {},
            }
        )
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features, **extra}))
    return path


SPEC = FieldSpec(
    rows_per_plot=(5, 4), row_length=60.0, row_spacing=0.76, plot_gap=10.0, emergence=0.85
)
GENERATED = Field(SPEC, np.random.default_rng(0))


@pytest.mark.parametrize("bearing", [90.0, 23.5, 301.0])
def test_a_map_of_the_generators_rows_reproduces_its_stalks(tmp_path, bearing):
    frame = LocalFrame(*ORIGIN, bearing=bearing)
    # rows drawn in any order and either way along: the map's order is not the field's
    rows = [row[::-1] if i % 2 else row for i, row in enumerate(rows_of(GENERATED))][::-1]
    path = write_map(tmp_path / "rows.geojson", rows, frame)
    override = {"field": {"planting_map": str(path), "emergence": 0.85}}
    scenario = load_scenario("serpentine", override)
    # a resolved scenario rebuilds from its dict, as a subprocess env rebuilds it
    assert from_dict(Scenario, scenario.to_dict(), "scenario") == scenario
    field = scenario.field
    assert (field.rows_per_plot, field.row_spacing, field.row_length, field.plot_gap) == (
        (5, 4),
        0.76,
        60.0,
        10.0,
    )
    assert GEOD.inv(ORIGIN[1], ORIGIN[0], scenario.mission.origin[1], scenario.mission.origin[0])[
        2
    ] == pytest.approx(0.0, abs=1e-3)
    assert scenario.mission.row_bearing == pytest.approx(bearing, abs=1e-4)
    for seed in (0, 7):
        mapped = Field(field, np.random.default_rng(seed))
        generated = Field(SPEC, np.random.default_rng(seed))
        np.testing.assert_array_equal(mapped.centres, generated.centres)
        np.testing.assert_array_equal(mapped.radii, generated.radii)


@pytest.mark.parametrize("radius", [150.0, -64.5])
def test_a_map_of_rows_on_an_arc_reproduces_the_generators_arc(tmp_path, radius):
    spec = FieldSpec(rows_per_plot=(6,), row_length=80.0, curve="arc", curve_radius=radius)
    generated = Field(spec, np.random.default_rng(0))
    frame = LocalFrame(*ORIGIN, bearing=200.0)
    path = write_map(tmp_path / "arc.geojson", rows_of(generated, points=41), frame)
    scenario = load_scenario("serpentine", {"field": {"planting_map": str(path)}})
    assert (scenario.field.curve, scenario.field.curve_radius) == ("arc", radius)
    assert scenario.field.rows_per_plot == (6,)
    assert scenario.mission.row_bearing == pytest.approx(200.0, abs=1e-4)
    mapped = Field(scenario.field, np.random.default_rng(5))
    np.testing.assert_array_equal(mapped.centres, Field(spec, np.random.default_rng(5)).centres)


def test_a_scenario_file_reads_its_map_beside_it(tmp_path):
    write_map(tmp_path / "rows.geojson", rows_of(GENERATED), LocalFrame(*ORIGIN))
    (tmp_path / "f.yaml").write_text(
        "base: serpentine\nfield:\n  planting_map: rows.geojson\n  row_spacing: 0.76\n"
    )
    scenario = load_scenario("default", str(tmp_path / "f.yaml"))
    assert scenario.field.rows_per_plot == (5, 4)
    assert Path(scenario.field.planting_map) == tmp_path / "rows.geojson"


def expect_error(path: Path, match: str, **field) -> None:
    with pytest.raises(ConfigError, match=match) as caught:
        load_scenario("serpentine", {"field": {"planting_map": str(path), **field}})
    assert str(path) in str(caught.value)


def test_maps_the_layout_cannot_hold_are_refused(tmp_path):
    frame = LocalFrame(*ORIGIN)
    rows = rows_of(GENERATED)
    curved = [*rows[:2], np.array([[0.0, 1.52], [30.0, 1.9], [60.0, 1.52]]), *rows[3:]]
    expect_error(
        write_map(tmp_path / "curved.geojson", curved, frame),
        r"scenario\.field\.planting_map: .*row \d+ is not on the arc of radius",
    )
    arc = Field(
        FieldSpec(rows_per_plot=(3,), curve="arc", curve_radius=64.5), np.random.default_rng(0)
    )
    sparse = write_map(tmp_path / "sparse.geojson", rows_of(arc, points=5), frame)
    expect_error(sparse, r"row \d is not on the arc of radius 64\.5 m .*\(a point \d+\.\d+ m off")
    arc_rows = rows_of(arc, points=41)
    staggered = [arc_rows[0], arc_rows[1] + [[1.0, 0.0]], arc_rows[2]]
    expect_error(
        write_map(tmp_path / "stagger.geojson", staggered, frame),
        r"rows on an arc must start together: .*row 2 the most",
    )
    uneven = [rows[0], rows[1], rows[2] + [[0.0, 0.2], [0.0, 0.2]], rows[3], rows[4]]
    expect_error(write_map(tmp_path / "uneven.geojson", uneven, frame), r"uneven row spacing")
    lonely = [*rows[:5], rows[5]]
    expect_error(write_map(tmp_path / "lonely.geojson", lonely, frame), r"a plot of one row")
    expect_error(write_map(tmp_path / "one.geojson", rows[:1], frame), r"two or more rows, got 1")
    crs = {"type": "name", "properties": {"name": "EPSG:3857"}}
    expect_error(write_map(tmp_path / "crs.geojson", rows, frame, crs=crs), r"is not WGS84")
    (tmp_path / "empty.geojson").write_text("")
    expect_error(tmp_path / "empty.geojson", r"the file is empty")
    points = {"type": "Point", "coordinates": [ORIGIN[1], ORIGIN[0]]}
    (tmp_path / "point.geojson").write_text(json.dumps(points))
    expect_error(tmp_path / "point.geojson", r"expected a LineString, got type 'Point'")


def test_keys_the_map_sets_may_not_disagree(tmp_path):
    path = write_map(tmp_path / "rows.geojson", rows_of(GENERATED), LocalFrame(*ORIGIN))
    expect_error(path, r"scenario\.field\.row_length: 90\.0 differs from 60\.0", row_length=90.0)
    with pytest.raises(ConfigError, match=r"scenario\.mission\.origin: .* m from the start"):
        load_scenario(
            "serpentine",
            {"field": {"planting_map": str(path)}, "mission": {"origin": [41.9001, -93.6]}},
        )
    with pytest.raises(ConfigError, match=r"scenario\.field\.planting_map: .*no randomize"):
        load_scenario("random_field", {"field": {"planting_map": str(path)}})


def _with_gaps(path: Path, gaps: dict[int, object]) -> Path:
    """The map at ``path`` with ``gaps`` properties on the rows (file order) given."""
    data = json.loads(path.read_text())
    for i, value in gaps.items():
        data["features"][i]["properties"]["gaps"] = value
    path.write_text(json.dumps(data))
    return path


def test_a_gap_in_the_map_is_a_gap_in_the_stalks(tmp_path):
    frame = LocalFrame(*ORIGIN, bearing=37.0)
    rows = rows_of(GENERATED)
    # file order reversed, and the second row in the file drawn backwards
    drawn = [row[::-1] if i == 1 else row for i, row in enumerate(rows[::-1])]
    path = write_map(tmp_path / "rows.geojson", drawn, frame)
    last, second_last = len(rows) - 1, len(rows) - 2
    # file row 1 is the field's last row; file row 2 its second last, drawn from x = 60 m
    _with_gaps(path, {0: [[10.0, 12.5], [40, 41]], 1: [[5.0, 8.0]]})
    scenario = load_scenario("serpentine", {"field": {"planting_map": str(path)}})
    gaps = [(g.row, g.start, g.end) for g in scenario.field.row_gaps]
    assert gaps == [(second_last, 52.0, 55.0), (last, 10.0, 12.5), (last, 40.0, 41.0)]
    assert from_dict(Scenario, scenario.to_dict(), "scenario") == scenario
    spec = scenario.field
    plain = FieldSpec(**{**spec.__dict__, "row_gaps": (), "planting_map": None})
    for seed in (0, 3):
        mapped = Field(spec, np.random.default_rng(seed))
        generated = Field(plain, np.random.default_rng(seed))
        s = generated.centres[:, 0]  # rows start at x = 0 and run along +x
        hole = np.zeros(generated.n_stalks, bool)
        for row, start, end in gaps:
            inside = (generated.row_ids == row) & (s >= start) & (s <= end)
            assert inside.sum() >= 5  # the generated field has stalks there
            hole |= inside
        # the mapped field is the generated one less the stalks in the gaps: the same draws
        np.testing.assert_array_equal(mapped.centres, generated.centres[~hole])
        np.testing.assert_array_equal(mapped.row_ids, generated.row_ids[~hole])


def test_rows_of_different_lengths_are_a_field_with_a_curved_edge(tmp_path):
    """Straight rows ending along a curve (a field's edge): one plot from the earliest start
    to the latest end, each row's missing stretch a gap, the rest of the seed's field as the
    generator draws it."""
    frame = LocalFrame(*ORIGIN, bearing=12.0)
    rows = rows_of(GENERATED)  # 9 rows of 60 m in two plots, starting at x = 0
    cut = {2: (0.0, 3.5), 3: (1.2, 2.0), 6: (4.0, 0.0)}  # row: (shorter at start, at end)
    edged = [
        np.array([[row[0, 0] + cut.get(i, (0.0, 0.0))[0], row[0, 1]],
                  [row[-1, 0] - cut.get(i, (0.0, 0.0))[1], row[-1, 1]]])
        for i, row in enumerate(rows)
    ]  # fmt: skip
    path = write_map(tmp_path / "edge.geojson", edged, frame)
    scenario = load_scenario("serpentine", {"field": {"planting_map": str(path)}})
    spec = scenario.field
    assert (spec.rows_per_plot, spec.row_length) == ((5, 4), 60.0)
    assert GEOD.inv(ORIGIN[1], ORIGIN[0], scenario.mission.origin[1], scenario.mission.origin[0])[
        2
    ] == pytest.approx(0.0, abs=1e-3)  # the plot still starts where the longest rows do
    gaps = [(g.row, g.start, g.end) for g in spec.row_gaps]
    assert gaps == [(2, 56.5, 60.0), (3, 0.0, 1.2), (3, 58.0, 60.0), (6, 0.0, 4.0)]
    plain = FieldSpec(**{**spec.__dict__, "row_gaps": (), "planting_map": None})
    for seed in (0, 4):
        mapped = Field(spec, np.random.default_rng(seed))
        generated = Field(plain, np.random.default_rng(seed))
        s = generated.centres[:, 0]
        hole = np.zeros(generated.n_stalks, bool)
        for row, start, end in gaps:
            hole |= (generated.row_ids == row) & (s >= start) & (s <= end)
        np.testing.assert_array_equal(mapped.centres, generated.centres[~hole])
        for row, (head, tail) in cut.items():  # each row's stalks lie within its own ends
            along = mapped.centres[mapped.row_ids == row, 0]
            assert along.min() >= head - 0.02 and along.max() <= 60.0 - tail + 0.02


@pytest.mark.parametrize(
    ("gaps", "match"),
    [
        ({2: "10-12"}, r"row 3: gaps: a list of \[start_m, end_m\]"),
        ({2: [[10.0]]}, r"row 3: gaps: a list of .*got \[10\.0\]"),
        ({2: [[12.0, 10.0]]}, r"row 3: gap \[12\.0, 10\.0\] must have 0 <= start < end"),
        ({0: [[50.0, 70.0]]}, r"row 1: gap \[50\.0, 70\.0\] must .*length 60\.00 m"),
        ({0: [[-1, 2]]}, r"row 1: gap \[-1, 2\] must have 0 <= start"),
    ],
)
def test_malformed_gaps_are_refused_naming_the_file_and_row(tmp_path, gaps, match):
    path = write_map(tmp_path / "rows.geojson", rows_of(GENERATED), LocalFrame(*ORIGIN))
    expect_error(_with_gaps(path, gaps), match)


def test_gaps_on_a_feature_of_several_rows_are_refused(tmp_path):
    frame = LocalFrame(*ORIGIN)
    lines = []
    for row in rows_of(GENERATED):
        lat, lon = frame.to_latlon(row)
        lines.append([[float(o), float(a)] for a, o in zip(lat, lon, strict=True)])
    feature = {
        "type": "Feature",
        "geometry": {"type": "MultiLineString", "coordinates": lines},
        "properties": {"gaps": [[1.0, 2.0]]},
    }
    path = tmp_path / "multi.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    expect_error(path, r"row 1: gaps belong to one row")


def test_row_gaps_beyond_the_field_are_refused():
    with pytest.raises(ConfigError, match=r"scenario\.field\.row_gaps\[0\]\.row: 9 beyond"):
        load_scenario("serpentine", {"field": {"row_gaps": [{"row": 9, "start": 1, "end": 2}]}})
    with pytest.raises(ConfigError, match=r"scenario\.field\.row_gaps\[0\]\.end: must be in"):
        load_scenario("serpentine", {"field": {"row_gaps": [{"row": 1, "start": 3, "end": 2}]}})


REPO = Path(__file__).resolve().parents[2]
MISSION = str(REPO / "envs" / "midwest_corn_mission.csv")


def from_waypoints(**field) -> Scenario:
    override = {
        "field": {"rows_from": "waypoints", **field},
        "mission": {"waypoints_file": MISSION},
    }
    return load_scenario("serpentine", override)


def test_rows_from_the_waypoints_and_a_row_spacing_give_the_maps_field():
    import gymnasium as gym

    mapped = load_scenario("serpentine", str(REPO / "envs" / "midwest_corn.yaml"))
    derived = from_waypoints(row_spacing=0.76)
    assert derived.field.rows_per_plot == mapped.field.rows_per_plot == (8,)
    assert derived.field.row_spacing == 0.76
    # rows from waypoints are one rectangle, as long as the median lane: the example's rows end
    # along a curved edge (the map's end gaps), and a lane ends where its longer row does.
    # The recorded waypoints scatter by about 2 cm: the rows they give, by as much
    full = mapped.field.row_length
    ends = [
        full - sum(g.end - g.start for g in mapped.field.row_gaps if g.row == k and g.end >= full)
        for k in range(8)
    ]
    lanes = [max(ends[k], ends[k + 1]) for k in range(7)]
    assert derived.field.row_length == pytest.approx(float(np.median(lanes)), abs=0.05)
    turn = (derived.mission.row_bearing - mapped.mission.row_bearing + 180.0) % 360.0 - 180.0
    assert turn == pytest.approx(0.0, abs=0.02)  # north: 359.998° and 0.001° are 0.003° apart
    far = GEOD.inv(*mapped.mission.origin[::-1], *derived.mission.origin[::-1])[2]
    assert far < 0.05
    assert from_dict(Scenario, derived.to_dict(), "scenario") == derived
    env = gym.make("CropNav-Serpentine-v0", scenario=derived)
    _, info = env.reset(seed=0)
    env.close()
    assert info["mission_count"] == 14  # the seven lanes of the recorded mission


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ({}, r"scenario\.field\.rows_from: waypoints needs field\.row_spacing, given"),
        ({"row_spacing": 0.5}, r"mission\.waypoints_file: .*mission\.csv: points 3 and 4 lie "),
        ({"row_spacing": 0.76, "planting_map": "rows.geojson"}, r"field\.rows_from: .*use one"),
    ],
)
def test_rows_from_waypoints_are_refused_with_what_is_wrong(override, match):
    with pytest.raises(ConfigError, match=match):
        from_waypoints(**override)


def test_rows_from_waypoints_need_a_waypoint_file_of_pairs(tmp_path):
    with pytest.raises(ConfigError, match=r"field\.rows_from: waypoints needs the recorded"):
        load_scenario("serpentine", {"field": {"rows_from": "waypoints", "row_spacing": 0.76}})
    odd = tmp_path / "odd.csv"
    odd.write_text("\n".join(Path(MISSION).read_text().splitlines()[:4]) + "\n")
    with pytest.raises(ConfigError, match=r"odd\.csv: rows from waypoints need .*got 3"):
        load_scenario(
            "serpentine",
            {
                "field": {"rows_from": "waypoints", "row_spacing": 0.76},
                "mission": {"waypoints_file": str(odd)},
            },
        )


def write_shapefile(path: Path, rows: list[np.ndarray], frame: LocalFrame, epsg: int | None):
    """The rows as a shapefile of polylines, in EPSG ``epsg`` (None: no .prj beside it)."""
    import shapefile
    from pyproj import CRS, Transformer

    lat, lon = zip(*(frame.to_latlon(row) for row in rows), strict=True)
    to_crs = Transformer.from_crs("EPSG:4326", f"EPSG:{epsg or 4326}", always_xy=True)
    with shapefile.Writer(str(path), shapeType=shapefile.POLYLINE) as writer:
        writer.field("row", "N")
        for k, (la, lo) in enumerate(zip(lat, lon, strict=True)):
            x, y = to_crs.transform(lo, la)
            writer.line([list(zip(x, y, strict=True))])
            writer.record(k + 1)
    if epsg is not None:
        path.with_suffix(".prj").write_text(CRS.from_epsg(epsg).to_wkt("WKT1_ESRI"))
    return path


@pytest.mark.parametrize("epsg", [4326, 32615])  # WGS84, and UTM zone 15N (central Iowa)
def test_a_shapefile_planting_map_gives_the_geojson_maps_field(tmp_path, epsg):
    frame = LocalFrame(*ORIGIN, bearing=25.0)
    rows = rows_of(GENERATED)
    geojson = write_map(tmp_path / "rows.geojson", rows, frame)
    shp = write_shapefile(tmp_path / "rows.shp", rows, frame, epsg)
    from_json = load_scenario("serpentine", {"field": {"planting_map": str(geojson)}})
    from_shp = load_scenario("serpentine", {"field": {"planting_map": str(shp)}})
    a, b = from_json.field, from_shp.field
    assert (a.rows_per_plot, a.row_spacing, a.row_length, a.plot_gap) == (
        b.rows_per_plot,
        b.row_spacing,
        b.row_length,
        b.plot_gap,
    )
    assert b.rows_per_plot == (5, 4) and b.row_length == 60.0
    assert from_shp.mission.row_bearing == pytest.approx(25.0, abs=1e-4)
    far = GEOD.inv(*from_json.mission.origin[::-1], *from_shp.mission.origin[::-1])[2]
    assert far < 1e-3  # [m]
    np.testing.assert_array_equal(
        Field(a, np.random.default_rng(2)).centres, Field(b, np.random.default_rng(2)).centres
    )


def test_shapefiles_that_cannot_be_placed_or_read_are_refused(tmp_path):
    import shapefile

    frame = LocalFrame(*ORIGIN)
    bare = write_shapefile(tmp_path / "bare.shp", rows_of(GENERATED), frame, None)
    expect_error(bare, r"no bare\.prj beside it")
    (tmp_path / "bare.prj").write_text("not a coordinate system")
    expect_error(bare, r"bare\.prj: not a coordinate system PROJ knows")
    with shapefile.Writer(str(tmp_path / "points.shp"), shapeType=shapefile.POINT) as writer:
        writer.field("n", "N")
        writer.point(ORIGIN[1], ORIGIN[0])
        writer.record(1)
    (tmp_path / "points.prj").write_text((tmp_path / "bare.prj").read_text())
    write_shapefile(tmp_path / "ok.shp", rows_of(GENERATED), frame, 4326)
    (tmp_path / "points.prj").write_text((tmp_path / "ok.prj").read_text())
    expect_error(tmp_path / "points.shp", r"expected polylines .*got shape type POINT")
    (tmp_path / "broken.shp").write_bytes(b"\0" * 10)
    for suffix in (".shx", ".dbf", ".prj"):
        (tmp_path / f"broken{suffix}").write_bytes((tmp_path / f"ok{suffix}").read_bytes())
    expect_error(tmp_path / "broken.shp", r"cannot read it as a shapefile")
