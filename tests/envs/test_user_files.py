"""Files a user gives — planting maps (GeoJSON, shapefiles), waypoint files (CSV, GeoJSON) and
scenario YAML — met where a user meets them, at ``gym.make`` and on the command line.

Whatever a file holds (nothing, random bytes, another encoding, JSON of the wrong shape at any
level, absurd nesting or size, geometry the field's layout cannot take), the env is made from it
or ``gym.make`` raises one :class:`ConfigError` that names the scenario key, the file and what is
wrong; no other error escapes, and no file is written or changed.
"""

import codecs
import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import shapefile
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym import shipped
from cropnav_gym.config import MAX_YAML_BYTES, ConfigError
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.sim.mission import MAX_WAYPOINTS

ENVS = shipped.folder("envs")
#: The example field's map and mission (envs/midwest_corn.yaml): eight rows running north.
MAP = json.loads((ENVS / "midwest_corn_rows.geojson").read_text())
MISSION = (ENVS / "midwest_corn_mission.csv").read_text()
WGS84_PRJ = (
    'GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],'
    'PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]]'
)
MAP_KEY = "scenario.field.planting_map"
WAYPOINTS_KEY = "scenario.mission.waypoints_file"

# each example writes files into one tmp_path, emptied first
EXAMPLES = settings(
    max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture], deadline=None
)


def snapshot(folder: Path) -> dict[Path, bytes]:
    return {path: path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


def clear(folder: Path) -> None:
    for path in sorted(folder.rglob("*"), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()


def make(scenario, folder: Path) -> str | None:
    """Make the env from ``scenario`` (and reset it once); None when it is made, else the
    ConfigError's message. Nothing under ``folder`` may be written or changed."""
    before = snapshot(folder)
    try:
        env = gym.make("CropNav-v0", scenario=scenario)
    except ConfigError as error:
        message = str(error)
    else:
        try:
            env.reset(seed=0)
        finally:
            env.close()
        message = None
    assert snapshot(folder) == before, "a file was written or changed"
    return message


def refused(scenario, folder: Path, key: str, file: Path, what: str = "") -> str:
    """``gym.make`` refuses ``scenario`` with a ConfigError naming ``key``, ``file`` and,
    as a regex, ``what``."""
    message = make(scenario, folder)
    assert message is not None, f"{file} was accepted"
    assert key in message and str(file) in message, message
    if what:
        assert re.search(what, message), message
    return message


def map_scenario(path: Path) -> dict:
    return {"base": "serpentine", "field": {"planting_map": str(path)}}


def waypoint_scenario(path: Path, folder: Path) -> dict:
    """The example field's map with the waypoint file ``path`` as its mission."""
    rows = folder / "rows.geojson"
    if not rows.exists():
        rows.write_text(json.dumps(MAP))
    return {
        "base": "serpentine",
        "field": {"planting_map": str(rows)},
        "mission": {"waypoints_file": str(path)},
    }


def write_shapefile(folder: Path, name: str = "rows", shape_type: int = shapefile.POLYLINE):
    with shapefile.Writer(str(folder / name), shapeType=shape_type) as writer:
        writer.field("row", "N")
        for k, feature in enumerate(MAP["features"]):
            line = feature["geometry"]["coordinates"]
            if shape_type == shapefile.POINT:
                writer.point(*line[0])
            else:
                writer.line([line])
            writer.record(k + 1)
    (folder / f"{name}.prj").write_text(WGS84_PRJ)
    return folder / f"{name}.shp"


def test_the_example_files_make_the_env(tmp_path):
    """The cases below are refused for what they change, not for what they start from."""
    rows = tmp_path / "rows.geojson"
    rows.write_text(json.dumps(MAP))
    mission = tmp_path / "mission.csv"
    mission.write_text(MISSION)
    assert make(waypoint_scenario(mission, tmp_path), tmp_path) is None
    assert make(map_scenario(write_shapefile(tmp_path)), tmp_path) is None


# --- planting maps: GeoJSON ------------------------------------------------------------------


def _features(*features):
    return {"type": "FeatureCollection", "features": list(features)}


def _row(coordinates, **properties):
    return {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coordinates},
        "properties": properties,
    }


ROW = MAP["features"][0]["geometry"]["coordinates"]
MALFORMED_MAPS = {
    "empty": ("", "the file is empty"),
    "blank": ("  \n\t\n", "the file is empty"),
    "truncated": (json.dumps(MAP)[:777], "not valid JSON"),
    "not an object": ("[1, 2]", "expected a GeoJSON object, got list"),
    "a number": ("3", "expected a GeoJSON object, got int"),
    "no type": ("{}", "got type None"),
    "unknown type": ('{"type": "Shape"}', "got type 'Shape'"),
    "type not a string": ('{"type": ["FeatureCollection"]}', r"got type \['FeatureCollection'\]"),
    "features missing": ('{"type": "FeatureCollection"}', "needs a list of features, got None"),
    "features an object": (json.dumps({**MAP, "features": {}}), "needs a list of features"),
    "features numbers": (json.dumps(_features(1, 2, 3)), "feature 0: expected an object, got 1"),
    "features strings": (json.dumps(_features("a", "b")), "feature 0: expected an object"),
    "feature of no type": (
        json.dumps(_features({"geometry": {"type": "LineString", "coordinates": ROW}})),
        "feature 0: expected type 'Feature', got None",
    ),
    "feature a geometry": (
        json.dumps(_features({"type": "LineString", "coordinates": ROW})),
        "feature 0: expected type 'Feature', got 'LineString'",
    ),
    "geometry null": (
        json.dumps(_features({"type": "Feature", "geometry": None, "properties": {}})),
        "feature 0: has no geometry",
    ),
    "geometry missing": (json.dumps(_features({"type": "Feature"})), "feature 0: has no geometry"),
    "geometry a list": (
        json.dumps(_features({"type": "Feature", "geometry": [1]})),
        r"feature 0: its geometry must be an object, got \[1\]",
    ),
    "geometry a point": (
        json.dumps(
            _features({"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0]}})
        ),
        "feature 0: expected a LineString, got type 'Point'",
    ),
    "coordinates missing": (
        json.dumps(_features({"type": "Feature", "geometry": {"type": "LineString"}})),
        "line 1: expected a list of",
    ),
    "coordinates a string": (json.dumps(_features(_row("abc"))), "got 'abc'"),
    "coordinates too deep": (
        json.dumps(_features(_row([ROW]))),
        r"expected \[lon, lat\] positions",
    ),
    "coordinates too shallow": (
        json.dumps(_features(_row(ROW[0]))),
        "expected .lon, lat. positions",
    ),
    "coordinates strings": (
        json.dumps(_features(_row([["-93.6", "41.9"], ["-93.6", "41.91"]]))),
        "positions",
    ),
    "coordinates booleans": (json.dumps(_features(_row([[True, False], [1, 2]]))), "positions"),
    "coordinates NaN": (json.dumps(MAP).replace(str(ROW[1][0]), "NaN", 1), "NaN is not a number"),
    "coordinates Infinity": (json.dumps(MAP).replace(str(ROW[1][0]), "-Infinity", 1), "Infinity"),
    "coordinates overflowing": (json.dumps(MAP).replace(str(ROW[1][0]), "-1e999", 1), "finite"),
    "an integer of 5000 digits": (
        json.dumps(MAP).replace(str(ROW[1][0]), "9" * 5000, 1),
        "not valid JSON",
    ),
    "one point": (json.dumps(_features(_row(ROW[:1]), *MAP["features"][1:])), "two or more points"),
    "properties a list": (
        json.dumps(_features({**MAP["features"][0], "properties": [1]}, *MAP["features"][1:])),
        r"feature 0: properties must be an object, got \[1\]",
    ),
    "crs a string": (json.dumps({**MAP, "crs": "EPSG:4326"}), "crs 'EPSG:4326' is not WGS84"),
    "crs properties a list": (
        json.dumps({**MAP, "crs": {"type": "name", "properties": [1]}}),
        "is not WGS84",
    ),
    "gaps of strings": (
        json.dumps(_features(_row(ROW, gaps=[["1", "2"]]), *MAP["features"][1:])),
        "row 1: gaps: a list of",
    ),
    "gaps overflowing": (
        json.dumps(_features(_row(ROW, gaps=[[1, 10**400]]), *MAP["features"][1:])),
        "row 1: gaps: a list of",
    ),
    "nested 100 000 deep": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    "a MultiLineString of numbers": (
        json.dumps({"type": "MultiLineString", "coordinates": 5}),
        "a MultiLineString's coordinates are a list of lines",
    ),
    "no lines": (json.dumps({"type": "MultiLineString", "coordinates": []}), "holds no lines"),
}


@pytest.mark.parametrize("case", list(MALFORMED_MAPS))
def test_a_malformed_geojson_map_is_refused_naming_it(tmp_path, case):
    text, what = MALFORMED_MAPS[case]
    path = tmp_path / "rows.geojson"
    path.write_text(text)
    refused(map_scenario(path), tmp_path, MAP_KEY, path, what)


ENCODED = {
    "utf-16": ("utf-16", "not UTF-8 text: UTF-16 .*: save it as UTF-8"),
    "utf-32": ("utf-32", "not UTF-8 text: UTF-32 .*: save it as UTF-8"),
    "latin-1": ("latin-1", r"not UTF-8 text \(invalid .* at byte \d+, line \d+\)"),
    "cp1252": ("cp1252", "not UTF-8 text"),
    "shift_jis": ("shift_jis", "not UTF-8 text"),
}


@pytest.mark.parametrize("case", list(ENCODED))
def test_a_map_or_mission_not_in_utf8_is_refused_naming_the_encoding(tmp_path, case):
    encoding, what = ENCODED[case]
    text = json.dumps({**MAP, "name": "Maïs — 玉米"}, ensure_ascii=False)
    path = tmp_path / "rows.geojson"
    path.write_bytes(text.encode(encoding, errors="replace"))
    refused(map_scenario(path), tmp_path, MAP_KEY, path, what)
    mission = tmp_path / "mission.csv"
    mission.write_bytes(MISSION.replace("lane1", "玉米 ä 1").encode(encoding, errors="replace"))
    path.write_text(json.dumps(MAP))
    scenario = {**waypoint_scenario(mission, tmp_path), "field": {"planting_map": str(path)}}
    refused(scenario, tmp_path, WAYPOINTS_KEY, mission, what)


def test_utf8_with_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "rows.geojson"
    path.write_bytes(codecs.BOM_UTF8 + json.dumps(MAP).encode())
    mission = tmp_path / "mission.csv"
    mission.write_bytes(codecs.BOM_UTF8 + MISSION.encode())
    scenario = {**waypoint_scenario(mission, tmp_path), "field": {"planting_map": str(path)}}
    assert make(scenario, tmp_path) is None


def test_a_map_names_its_crs_in_any_of_wgs84s_names_or_another_format_is_refused(tmp_path):
    path = tmp_path / "rows.geojson"
    for name in ("urn:ogc:def:crs:EPSG:6.6:4326", "urn:ogc:def:crs:OGC:1.3:CRS84", " EPSG:4326 "):
        path.write_text(json.dumps({**MAP, "crs": {"type": "name", "properties": {"name": name}}}))
        assert make(map_scenario(path), tmp_path) is None, name
    mercator = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}}
    path.write_text(json.dumps({**MAP, "crs": mercator}))
    refused(map_scenario(path), tmp_path, MAP_KEY, path, "is not WGS84")
    other = tmp_path / "rows.csv"
    other.write_text(MISSION)
    refused(map_scenario(other), tmp_path, MAP_KEY, other, "unknown format '.csv': expected GeoJ")


def test_a_binary_an_oversized_or_an_odd_file_is_refused(tmp_path):
    path = tmp_path / "rows.geojson"
    path.write_bytes(json.dumps(MAP).encode().replace(b" ", b"\0", 1))
    refused(map_scenario(path), tmp_path, MAP_KEY, path, "NUL character .*: a binary file")
    with path.open("wb") as handle:  # sparse: large on the disk's books, nothing written
        handle.truncate(33 * 2**20)
    refused(map_scenario(path), tmp_path, MAP_KEY, path, r"34,603,008 bytes, more than the")
    path.unlink()
    refused(map_scenario(path), tmp_path, MAP_KEY, path, "cannot read it: No such file")
    path.mkdir()
    refused(map_scenario(path), tmp_path, MAP_KEY, path, "it is a directory")
    message = make({"base": "serpentine", "field": {"planting_map": " "}}, tmp_path)
    assert message is not None and "scenario.field.planting_map: the path is empty" in message


# --- planting maps: geometry no field holds --------------------------------------------------


FRAME = LocalFrame(41.9, -93.6, bearing=0.0)  # rows north


def _map_of(rows: list[np.ndarray], gaps: dict[int, list] | None = None) -> dict:
    """A FeatureCollection of rows given in the field frame, (n, 2) [m] each."""
    features = []
    for i, row in enumerate(rows):
        lat, lon = FRAME.to_latlon(row)
        coordinates = [[float(o), float(a)] for a, o in zip(lat, lon, strict=True)]
        properties = {"gaps": gaps[i]} if gaps and i in gaps else {}
        features.append(_row(coordinates, **properties))
    return _features(*features)


def _rows(count: int, length: float = 60.0, spacing: float = 0.76, points: int = 3) -> list:
    along = np.linspace(0.0, length, points)
    return [np.column_stack([along, np.full(points, k * spacing)]) for k in range(count)]


def _slanted(rows: list, row: int, degrees: float) -> list:
    turn = np.radians(degrees)
    rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    rows = [r.copy() for r in rows]
    rows[row] = (rows[row] - rows[row][0]) @ rotation.T + rows[row][0]
    return rows


GEOMETRY = {
    "a row 3° off parallel": (_slanted(_rows(8), 3, 3.0), r"row 4 is not straight and parallel"),
    "a row 30° off parallel": (_slanted(_rows(8), 0, 30.0), r"row 1 is not straight and parallel"),
    "rows of 2500 m": (
        _rows(4, length=2500.0),
        r"no field holds its layout .*: field\.row_length: must be in \[2\.0, 2000\.0\], got 2500",
    ),
    "250 rows in a plot": (
        _rows(250, length=5.0),
        r"no field holds its layout .*: field\.rows_per_plot\[0\]: must be in \[2, 200\]",
    ),
    "too many seeds": (
        _rows(150, length=1900.0),
        r"its layout \(planted field\.plant_spacing 0\.17 apart\): field: would plant 1,676,550",
    ),
    "rows 0.2 m apart": (_rows(5, spacing=0.2), r"field\.row_spacing: must be in \[0\.4, 2\.0\]"),
    "rows 5 m apart": (_rows(5, spacing=5.0), r"field\.row_spacing: must be in \[0\.4, 2\.0\]"),
    "one row": (_rows(1), "needs two or more rows, got 1"),
    "a plot of one row": ([*_rows(4), _rows(6)[5] + [0.0, 3.0]], "a plot of one row"),
    "two rows on one line": ([*_rows(4), _rows(1)[0] + [70.0, 0.0]], "two rows lie on one line"),
    "a row of no length": (
        [*_rows(3), np.array([[5.0, 2.28], [5.0, 2.28], [5.0, 2.28]])],
        r"row 4 is 0\.00 m long along the rows",
    ),
    "a row across the others": (
        [*_rows(3), np.array([[5.0, 2.28], [5.0, 9.0]])],
        r"row 4 is 0\.\d\d m long along the rows",
    ),
    "a row turning back": (
        [*_rows(3), np.array([[0.0, 2.28], [60.0, 2.28], [20.0, 2.28]])],
        r"row 4 turns back on itself: its point 3 lies 40\.00 m behind",
    ),
    "uneven spacing": ([*_rows(3), _rows(4)[3] + [0.0, 0.3]], "uneven row spacing"),
    "a row 12 km off": ([*_rows(3), _rows(4)[3] + [0.0, 12_000.0]], r"row 4 lies 12\.0 km"),
}


@pytest.mark.parametrize("case", list(GEOMETRY))
def test_geometry_the_layout_cannot_take_is_refused_naming_the_map(tmp_path, case):
    rows, what = GEOMETRY[case]
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps(_map_of(rows)))
    message = refused(map_scenario(path), tmp_path, MAP_KEY, path, what)
    # the keys the map sets are the map's: not named as if the user had written them
    assert not message.startswith("scenario.field.row_length"), message


def test_a_map_of_more_lanes_than_a_mission_drives_names_the_map_until_the_lanes_are_set(tmp_path):
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps(_map_of(_rows(40, length=30.0))))
    refused(
        map_scenario(path),
        tmp_path,
        MAP_KEY,
        path,
        r"its 39 lanes .*set mission\.n_lanes, at most 32",
    )
    mission = {"mission": {"n_lanes": 33}}  # the user's own key: named as theirs
    message = make({**map_scenario(path), **mission}, tmp_path)
    assert message is not None and message.startswith("scenario.mission.n_lanes: 33 lanes"), message
    assert make({**map_scenario(path), "mission": {"n_lanes": 3}}, tmp_path) is None


def test_swapped_latitude_and_longitude_are_named(tmp_path):
    swapped = json.loads(json.dumps(MAP))
    for feature in swapped["features"]:
        feature["geometry"]["coordinates"] = [p[::-1] for p in feature["geometry"]["coordinates"]]
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps(swapped))
    refused(map_scenario(path), tmp_path, MAP_KEY, path, r"latitude -93\.\d+ beyond ±90")


# --- planting maps: shapefiles ---------------------------------------------------------------


def test_shapefiles_without_their_parts_are_refused_naming_the_part(tmp_path):
    for part in (".shx", ".dbf", ".prj"):
        shp = write_shapefile(tmp_path)
        shp.with_suffix(part).unlink()
        refused(map_scenario(shp), tmp_path, MAP_KEY, shp, rf"no rows\{part} beside it")
        clear(tmp_path)


def test_other_shapes_no_records_and_a_foreign_index_are_refused(tmp_path):
    points = write_shapefile(tmp_path, "points", shapefile.POINT)
    refused(map_scenario(points), tmp_path, MAP_KEY, points, "got shape type POINT")
    with shapefile.Writer(str(tmp_path / "none"), shapeType=shapefile.POLYLINE) as writer:
        writer.field("row", "N")
    (tmp_path / "none.prj").write_text(WGS84_PRJ)
    none = tmp_path / "none.shp"
    refused(map_scenario(none), tmp_path, MAP_KEY, none, "holds no lines")
    rows = write_shapefile(tmp_path)
    with shapefile.Writer(str(tmp_path / "five"), shapeType=shapefile.POLYLINE) as writer:
        writer.field("row", "N")
        for k, feature in enumerate(MAP["features"][:5]):
            writer.line([feature["geometry"]["coordinates"]])
            writer.record(k)
    for part in (".shx", ".dbf"):
        rows.with_suffix(part).write_bytes((tmp_path / f"five{part}").read_bytes())
        refused(map_scenario(rows), tmp_path, MAP_KEY, rows, "another shapefile")
        write_shapefile(tmp_path)
    (tmp_path / "rows.prj").write_text('LOCAL_CS["a site grid"]')
    refused(map_scenario(rows), tmp_path, MAP_KEY, rows, r"rows\.prj: not a coordinate system")


@given(data=st.data())
@EXAMPLES
def test_a_shapefile_part_cut_short_or_overwritten_is_refused(tmp_path, data):
    clear(tmp_path)
    shp = write_shapefile(tmp_path)
    part = shp.with_suffix(data.draw(st.sampled_from([".shp", ".shx", ".dbf"]), label="part"))
    whole = part.read_bytes()
    if data.draw(st.booleans(), label="cut"):
        damaged = whole[: data.draw(st.integers(0, len(whole) - 1), label="length")]
    else:
        damaged = data.draw(st.binary(min_size=0, max_size=400), label="bytes")
    part.write_bytes(damaged)
    refused(map_scenario(shp), tmp_path, MAP_KEY, shp)


# --- planting maps: any structure, any bytes -------------------------------------------------

JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8)
    | st.sampled_from(["Feature", "FeatureCollection", "LineString", "MultiLineString", "Point"]),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(
                ["type", "features", "geometry", "coordinates", "properties", "crs", "gaps"]
            )
            | st.text(max_size=5),
            inner,
            max_size=4,
        )
    ),
    max_leaves=12,
)

#: Where a value replaces the map's own: every level of a GeoJSON FeatureCollection.
LEVELS = [
    (),
    ("type",),
    ("features",),
    ("features", 2),
    ("features", 2, "type"),
    ("features", 2, "geometry"),
    ("features", 2, "geometry", "type"),
    ("features", 2, "geometry", "coordinates"),
    ("features", 2, "geometry", "coordinates", 1),
    ("features", 2, "geometry", "coordinates", 1, 0),
    ("features", 2, "properties"),
    ("features", 2, "properties", "gaps"),
    ("crs",),
]


def _replaced(document, level: tuple, value):
    if not level:
        return value
    document = json.loads(json.dumps(document))
    holder = document
    for key in level[:-1]:
        holder = holder[key]
    holder[level[-1]] = value
    return document


@given(level=st.sampled_from(LEVELS), value=JSON)
@EXAMPLES
def test_any_json_at_any_level_of_a_map_is_read_or_refused_naming_it(tmp_path, level, value):
    clear(tmp_path)
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps(_replaced(MAP, level, value)))
    message = make(map_scenario(path), tmp_path)
    if message is not None:
        assert MAP_KEY in message and str(path) in message, message


@given(content=st.binary(max_size=300), suffix=st.sampled_from([".geojson", ".json", ".csv"]))
@EXAMPLES
def test_random_bytes_as_a_map_or_a_mission_are_refused_naming_them(tmp_path, content, suffix):
    clear(tmp_path)
    path = tmp_path / f"file{suffix}"
    path.write_bytes(content)
    if suffix != ".csv":
        refused(map_scenario(path), tmp_path, MAP_KEY, path)
    refused(waypoint_scenario(path, tmp_path), tmp_path, WAYPOINTS_KEY, path)


@given(cut=st.integers(0, len(json.dumps(MAP)) - 1))
@EXAMPLES
def test_a_map_cut_short_anywhere_is_refused(tmp_path, cut):
    clear(tmp_path)
    path = tmp_path / "rows.geojson"
    path.write_text(json.dumps(MAP)[:cut])
    refused(map_scenario(path), tmp_path, MAP_KEY, path)


# --- waypoint files --------------------------------------------------------------------------

LINES = MISSION.splitlines()
MALFORMED_MISSIONS = {
    "empty": ("", "the file is empty"),
    "commas only": (",,,\n,,\n", "holds no header"),
    "header only": (LINES[0] + "\n", "holds no points"),
    "no lat column": ("x,y,label\n" + "\n".join(LINES[1:]), "must name a lat and a lon column"),
    "semicolons": (MISSION.replace(",", ";"), "must name a lat and a lon column, comma-separated"),
    "no header": ("\n".join(LINES[1:]), "must name a lat and a lon column"),
    "a word for a number": (MISSION.replace(LINES[3].split(",")[1], "west", 1), "line 4: expected"),
    "NaN": (MISSION.replace(LINES[3].split(",")[0], "nan", 1), "point 3 .*must be finite"),
    "inf": (MISSION.replace(LINES[3].split(",")[0], "inf", 1), "point 3 .*must be finite"),
    "a line cut short": (MISSION[: MISSION.index(LINES[5]) + 15], r"line 6: 2 values where .* 3"),
    "one point": ("\n".join(LINES[:2]), "needs at least two distinct points, got 1"),
    "an odd count": ("\n".join(LINES[:4]), "an even count, got 3"),
    "a stray quote": (MISSION.replace(",", ',"', 1) + "\n" + "x" * 200_000, "not a CSV file"),
    "a point across the field": (
        MISSION.replace(LINES[2].split(",")[1], "-93.6919", 1),
        "are not the entry and exit of one lane",
    ),
    "a point 100 km off": (
        MISSION.replace(LINES[4].split(",")[0], "42.9", 1),
        r"point 4 \(lane2-exit\) .* km from the origin",
    ),
}


@pytest.mark.parametrize("case", list(MALFORMED_MISSIONS))
def test_a_malformed_waypoint_file_is_refused_naming_it(tmp_path, case):
    text, what = MALFORMED_MISSIONS[case]
    path = tmp_path / "mission.csv"
    path.write_text(text)
    refused(waypoint_scenario(path, tmp_path), tmp_path, WAYPOINTS_KEY, path, what)


def _points(lines: list[str]) -> dict:
    features = []
    for line in lines:
        lat, lon, label = line.split(",")
        point = {"type": "Point", "coordinates": [float(lon), float(lat)]}
        features.append({"type": "Feature", "geometry": point, "properties": {"label": label}})
    return _features(*features)


POINTS = _points(LINES[1:])
MALFORMED_POINTS = {
    "a feature a number": (_features(*POINTS["features"][:3], 7), "feature 3: expected an object"),
    "a line among points": (
        _features(*POINTS["features"][:3], MAP["features"][0]),
        "feature 3: expected a Point",
    ),
    "a point of one number": (
        _replaced(POINTS, ("features", 1, "geometry", "coordinates"), [1.0]),
        "feature 1: expected .lon, lat. positions",
    ),
    "a point of strings": (
        _replaced(POINTS, ("features", 1, "geometry", "coordinates"), ["-93", "41"]),
        "feature 1: expected .lon, lat. positions",
    ),
    "properties a string": (
        _replaced(POINTS, ("features", 1, "properties"), "wp2"),
        "feature 1: properties must be an object",
    ),
    "a Polygon": ({"type": "Polygon", "coordinates": [[ROW]]}, "got type 'Polygon'"),
}


@pytest.mark.parametrize("case", list(MALFORMED_POINTS))
def test_a_malformed_geojson_mission_is_refused_naming_it(tmp_path, case):
    document, what = MALFORMED_POINTS[case]
    path = tmp_path / "mission.geojson"
    path.write_text(json.dumps(document))
    refused(waypoint_scenario(path, tmp_path), tmp_path, WAYPOINTS_KEY, path, what)


@given(pairs=st.integers(1, 40), geojson=st.booleans())
@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_a_mission_of_more_than_64_waypoints_is_refused_at_make(tmp_path, pairs, geojson):
    """The example's seven lanes driven again and again: up to 32 lanes an episode carries."""
    clear(tmp_path)
    body = LINES[1:]
    lines = [body[k % len(body)] for k in range(2 * pairs)]
    if geojson:
        path = tmp_path / "mission.geojson"
        path.write_text(json.dumps(_points(lines)))
    else:
        path = tmp_path / "mission.csv"
        path.write_text("\n".join([LINES[0], *lines]))
    message = make(waypoint_scenario(path, tmp_path), tmp_path)
    if 2 * pairs <= MAX_WAYPOINTS:
        assert message is None, message
    else:
        assert message is not None and WAYPOINTS_KEY in message and str(path) in message
        assert f"holds {2 * pairs} waypoints, more than the 64" in message, message


def test_rows_from_waypoints_name_the_waypoint_file(tmp_path):
    path = tmp_path / "mission.csv"
    path.write_text("\n".join([LINES[0], *(LINES[1:] * 5)]))
    scenario = {
        "base": "serpentine",
        "field": {"rows_from": "waypoints", "row_spacing": 0.76},
        "mission": {"waypoints_file": str(path)},
    }
    refused(scenario, tmp_path, WAYPOINTS_KEY, path, "holds 70 waypoints")
    path.write_text(MISSION)
    scenario["field"]["row_spacing"] = 50.0  # the user's own key: named as theirs
    message = make(scenario, tmp_path)
    assert message is not None and message.startswith("scenario.field.row_spacing: must be in")


# --- scenario YAML ---------------------------------------------------------------------------

BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)
MALFORMED_YAML = {
    "empty": ("", "holds no keys"),
    "comments only": ("# nothing here\n", "holds no keys"),
    "a list": ("- base: serpentine\n", "the top level must be a mapping, got list"),
    "a string": ("serpentine\n", "the top level must be a mapping, got str"),
    "tabs": ("field:\n\trow_spacing: 0.7\n", "not valid YAML"),
    "a key twice": ("field:\n  emergence: 0.9\nfield:\n  row_spacing: 0.7\n", "a second time"),
    "billion laughs": (BOMB + "field:\n  row_gaps: *i\n", "aliases are expanded"),
    "an alias of itself": ("field: &a\n  row_gaps: [*a]\n", "aliases are expanded"),
    "nested 5000 deep": ("field: " + "[" * 5000, "not valid YAML"),
    "binary": ("field: !!binary aGVsbG8=\n", "scenario.field: expected a mapping"),
    "a date": ("name: 2024-05-01\n", r"scenario\.name: expected a string"),
    "NUL": ("field:\n  emergence: 0.9\0\n", "not valid YAML|NUL"),
}


@pytest.mark.parametrize("case", list(MALFORMED_YAML))
def test_a_malformed_scenario_file_is_refused_naming_it(tmp_path, case):
    text, what = MALFORMED_YAML[case]
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    message = refused(str(path), tmp_path, "", path, what)
    assert message.startswith(str(path)), message


def test_a_section_left_empty_keeps_the_presets_keys(tmp_path):
    """``field:`` with its keys commented out changes nothing (not the section's defaults)."""
    path = tmp_path / "scenario.yaml"
    path.write_text("base: default\nfield:\n#  row_length: 60\nsensors:\n  gnss:\n")
    env = gym.make("CropNav-v0", scenario=str(path))
    try:
        field = env.unwrapped.scenario.field
        assert (field.rows_per_plot, field.row_length) == ((6,), 40.0)  # the default preset's
    finally:
        env.close()


@pytest.mark.parametrize(
    ("content", "what"),
    [
        ("base: serpentine # maïs\n".encode("latin-1"), "not UTF-8 text"),
        ("base: serpentine\n".encode("utf-16"), "not UTF-8 text: UTF-16"),
        (b"base: serpentine\n#" + b"x" * MAX_YAML_BYTES, r"bytes, more than the 2,097,152 read"),
    ],
)
def test_a_scenario_file_in_another_encoding_or_too_large_is_refused(tmp_path, content, what):
    path = tmp_path / "scenario.yaml"
    path.write_bytes(content)
    refused(str(path), tmp_path, "", path, what)


def test_a_scenario_files_map_problem_names_the_scenario_the_key_and_the_map(tmp_path):
    (tmp_path / "rows.geojson").write_text(json.dumps(_features(1, 2)))
    path = tmp_path / "scenario.yaml"
    path.write_bytes(codecs.BOM_UTF8 + b"base: serpentine\nfield:\n  planting_map: rows.geojson\n")
    message = refused(str(path), tmp_path, MAP_KEY, tmp_path / "rows.geojson", "feature 0")
    assert message.startswith(f"{path}: {MAP_KEY}: "), message


@given(
    content=st.binary(max_size=200)
    | st.text(max_size=200).map(lambda t: t.encode("utf-8"))
    | st.builds(
        lambda data: yaml.safe_dump(data, allow_unicode=True).encode("utf-8"),
        st.dictionaries(
            st.sampled_from(["base", "field", "mission", "robot", "name", "randomize"]),
            JSON,
            max_size=3,
        ),
    )
)
@EXAMPLES
def test_any_scenario_file_is_read_or_refused_naming_it(tmp_path, content):
    clear(tmp_path)
    path = tmp_path / "scenario.yaml"
    path.write_bytes(content)
    message = make(str(path), tmp_path)
    if message is not None:
        assert message.startswith(str(path)), message


# --- on the command line ---------------------------------------------------------------------


@pytest.mark.parametrize("case", ["a slanted row", "a scenario file in Latin-1"])
def test_the_cli_reports_a_bad_file_in_one_line_and_writes_nothing(tmp_path, case):
    rows = tmp_path / "rows.geojson"
    rows.write_text(json.dumps(_map_of(_slanted(_rows(8), 3, 3.0))))
    scenario = tmp_path / "scenario.yaml"
    if case == "a slanted row":
        scenario.write_text("field:\n  planting_map: rows.geojson\n")
        expected = f"{scenario}: {MAP_KEY}: {rows}: row 4 is not straight"
    else:
        scenario.write_bytes("name: maïs\n".encode("latin-1"))
        expected = f"{scenario}: not UTF-8 text"
    out = tmp_path / "out"
    result = subprocess.run(
        [
            sys.executable,
            *("-m", "cropnav_gym.cli", "serpentine", "--env-id", "CropNav-v0"),
            *("--scenario", str(scenario), "--out", f"{out}/"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"cropnav serpentine: error: {expected}"), lines[0]
    assert not [path for path in out.rglob("*") if path.is_file()]
