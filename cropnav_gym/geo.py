"""Geodesy: WGS84 latitude/longitude ↔ a field's local frame, and waypoint files.

A field's frame is local metres on the plane tangent to the WGS84 ellipsoid at an origin
(east-north-up, ENU), turned so that its x axis runs along the rows: :class:`LocalFrame`.
With the rows' bearing at 90° (east, the default) the field frame is ENU itself, x east and
y north. The conversion is PROJ's geodetic → geocentric → topocentric pipeline, exact to well
under a millimetre over a field; heights are taken on the ellipsoid (a field is flat here).

Waypoint files (:func:`read_waypoints`) hold latitude/longitude points as the paper's robot
records them, one at each row entry and exit:

- CSV with a header naming the columns ``lat`` and ``lon`` (or ``latitude``/``longitude``,
  ``lng``), in either order, and optionally ``label``;
- GeoJSON (RFC 7946: longitude first) with Point features, or one LineString (as a geometry
  or a feature), in WGS84 (a ``crs`` member, if any, must name CRS84 or EPSG:4326).

:func:`episode_geojson` turns an episode's driven path, recoveries and interventions back
into a GeoJSON FeatureCollection in latitude/longitude, for QGIS or any web map.
"""

from __future__ import annotations

import csv
import functools
import io
import itertools
import json
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS, Geod, Transformer
from pyproj.exceptions import ProjError

from cropnav_gym.errors import UnreadableFileError, read_user_text, short_repr

#: [m] Farthest a waypoint may lie from the origin (or from the first waypoint): a field is
#: far smaller, so a point beyond it almost always means latitude and longitude swapped.
MAX_DISTANCE = 1.0e4

#: ``crs`` names that mean WGS84 longitude/latitude (GeoJSON's only CRS since RFC 7946).
WGS84_NAMES = frozenset(
    {
        "urn:ogc:def:crs:ogc:1.3:crs84",
        "urn:ogc:def:crs:ogc::crs84",
        "urn:ogc:def:crs:epsg::4326",
        "epsg:4326",
        "crs84",
        "wgs84",
    }
)

#: [bytes] Largest waypoint file, GeoJSON map or shapefile part read: a map of 200 rows of
#: 2 km logged every metre is ≈ 12 MB of GeoJSON.
MAX_FILE_BYTES = 32 * 2**20
#: [bytes] Largest ``.prj`` read (a coordinate system's WKT is under a kilobyte or two).
MAX_PRJ_BYTES = 2**16

_GEOD = Geod(ellps="WGS84")


class GeoFileError(ValueError):
    """A waypoint or map file that cannot be read as WGS84 points; the message says why."""


def _read_text(path: Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of ``path`` (UTF-8, a byte-order mark allowed), not empty."""
    try:
        text = read_user_text(path, max_bytes)
    except UnreadableFileError as error:
        raise GeoFileError(str(error)) from None
    if not text.strip():
        raise GeoFileError("the file is empty")
    return text


@dataclass(frozen=True)
class LocalFrame:
    """A field's frame: metres on the tangent plane at an origin, x along the rows' bearing.

    Attributes:
        lat: [deg] latitude of the origin (WGS84).
        lon: [deg] longitude of the origin (WGS84).
        bearing: [deg] direction of the frame's x axis, clockwise from north (90 = east).
    """

    lat: float
    lon: float
    bearing: float = 90.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat) and -90.0 <= self.lat <= 90.0):
            raise ValueError(f"lat: must be in [-90, 90], got {self.lat!r}")
        if not (math.isfinite(self.lon) and -180.0 <= self.lon <= 180.0):
            raise ValueError(f"lon: must be in [-180, 180], got {self.lon!r}")
        if not math.isfinite(self.bearing):
            raise ValueError(f"bearing: must be a finite number, got {self.bearing!r}")

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors (east, north) of the frame's x and y axes (y 90° left of x)."""
        b = math.radians(self.bearing)
        return np.array([math.sin(b), math.cos(b)]), np.array([-math.cos(b), math.sin(b)])

    def to_local(self, lat: Any, lon: Any) -> np.ndarray:
        """(n, 2) field-frame points [m] of latitudes and longitudes [deg] (arrays or scalars)."""
        lat = np.atleast_1d(np.asarray(lat, dtype=np.float64))
        lon = np.atleast_1d(np.asarray(lon, dtype=np.float64))
        east, north, _ = _topocentric(self.lat, self.lon).transform(lon, lat, np.zeros_like(lat))
        enu = np.column_stack([east, north])
        x_axis, y_axis = self._axes()
        return np.column_stack([enu @ x_axis, enu @ y_axis])

    def to_latlon(self, xy: Any) -> tuple[np.ndarray, np.ndarray]:
        """(latitudes, longitudes) [deg] of (n, 2) field-frame points [m] on the ellipsoid."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        x_axis, y_axis = self._axes()
        enu = np.outer(xy[:, 0], x_axis) + np.outer(xy[:, 1], y_axis)
        transformer = _topocentric(self.lat, self.lon)
        # the tangent plane rises above the ellipsoid away from the origin (≈ 8 cm at 1 km):
        # lower each point along the up axis until it lies on the ellipsoid, as it was measured
        up = np.zeros(len(xy))
        for _ in range(3):
            lon, lat, height = transformer.transform(enu[:, 0], enu[:, 1], up, direction="INVERSE")
            up = up - height
        return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)

    def latlon_of(self, x: float, y: float) -> tuple[float, float]:
        """(latitude, longitude) [deg] of one field-frame point (x, y) [m]."""
        lat, lon = self.to_latlon([[x, y]])
        return float(lat[0]), float(lon[0])


@functools.lru_cache(maxsize=32)
def _topocentric(lat: float, lon: float) -> Transformer:
    """PROJ pipeline: (lon, lat [deg], h [m]) → (east, north, up) [m] at (lat, lon, h = 0)."""
    return Transformer.from_pipeline(
        "+proj=pipeline "
        "+step +proj=unitconvert +xy_in=deg +xy_out=rad "
        "+step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat!r} +lon_0={lon!r} +h_0=0"
    )


def distance(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """[m] Geodesic distance on the WGS84 ellipsoid."""
    return float(_GEOD.inv(lon1, lat1, lon2, lat2)[2])


@dataclass(frozen=True)
class Waypoints:
    """Points read from a waypoint file, in file order."""

    lat: np.ndarray  # (n,) [deg]
    lon: np.ndarray  # (n,) [deg]
    labels: tuple[str, ...]  # one per point; "" where the file gives none


def read_waypoints(path: str | Path, origin: tuple[float, float] | None = None) -> Waypoints:
    """Read a CSV or GeoJSON waypoint file (see the module docstring) and check its points.

    Args:
        path: a ``.csv`` file, or a ``.geojson``/``.json`` file.
        origin: (lat, lon) [deg] the points must lie near; None: near the first point.

    Raises:
        GeoFileError: the file is missing, empty, over :data:`MAX_FILE_BYTES`, not UTF-8 text
            or malformed, names another CRS, has a coordinate out of range or a point over
            :data:`MAX_DISTANCE` from the origin (latitude and longitude swapped, most likely).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".geojson", ".json"):
        raise GeoFileError(f"unknown format {suffix!r}: expected .csv, .geojson or .json")
    text = _read_text(path)
    if suffix == ".csv":
        lat, lon, labels = _read_csv(text)
    else:
        lat, lon, labels = _read_geojson(text)
    if not lat:
        raise GeoFileError("holds no points")
    _check_coordinates(lat, lon, labels, origin)
    return Waypoints(np.array(lat), np.array(lon), tuple(labels))


_LAT_NAMES = ("lat", "latitude")
_LON_NAMES = ("lon", "lng", "long", "longitude")


def _read_csv(text: str) -> tuple[list[float], list[float], list[str]]:
    try:
        rows = [row for row in csv.reader(io.StringIO(text)) if any(cell.strip() for cell in row)]
    except csv.Error as error:  # a field over csv's size limit, a stray quote or line break
        raise GeoFileError(f"not a CSV file: {error}") from None
    if not rows:
        raise GeoFileError("holds no header: its first line must name a lat and a lon column")
    header = [cell.strip().lower() for cell in rows[0]]
    try:
        i_lat = next(header.index(n) for n in _LAT_NAMES if n in header)
        i_lon = next(header.index(n) for n in _LON_NAMES if n in header)
    except StopIteration:
        raise GeoFileError(
            f"the header {short_repr(rows[0])} (its first line) must name a lat and a lon "
            "column, comma-separated (and optionally label)"
        ) from None
    i_label = header.index("label") if "label" in header else None
    lat, lon, labels = [], [], []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) < len(header):
            raise GeoFileError(
                f"line {line}: {len(row)} values where the header names {len(header)} columns "
                f"(cut short?): {short_repr(row)}"
            )
        try:
            lat.append(float(row[i_lat]))
            lon.append(float(row[i_lon]))
        except ValueError:
            raise GeoFileError(
                f"line {line}: expected numbers for lat and lon, got {short_repr(row)}"
            ) from None
        labels.append(row[i_label].strip() if i_label is not None else "")
    return lat, lon, labels


def read_lines(path: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The LineStrings of a GeoJSON file, in file order, as (latitudes, longitudes) [deg].

    The file holds LineString features (a FeatureCollection), one MultiLineString, or
    LineString geometries, in WGS84.

    Raises:
        GeoFileError: the file is missing, empty, not GeoJSON, names another CRS, holds no
            lines, a line of fewer than two points or a coordinate out of range.
    """
    return [(line.lat, line.lon) for line in read_line_features(path)]


@dataclass(frozen=True)
class Line:
    """One line of a GeoJSON file, with the properties of the feature that holds it."""

    lat: np.ndarray  # (n,) [deg]
    lon: np.ndarray  # (n,) [deg]
    properties: dict[str, Any]  # the feature's ({} for a bare geometry)
    feature: int  # index of that feature in the file (a MultiLineString's lines share one)


def read_line_features(path: str | Path) -> list[Line]:
    """The lines of a GeoJSON file as :func:`read_lines` reads them, each with its feature's
    properties and index; or of an ESRI shapefile (``.shp``, as planters export, with its
    ``.shx``, ``.dbf`` and ``.prj`` beside it), each part of each polyline a line, its record's
    fields the properties, in the coordinate system its ``.prj`` declares (WGS84, or any other
    PROJ knows: UTM, a state plane), converted to WGS84.

    Raises:
        GeoFileError: as :func:`read_lines`; a feature that is not an object, without a
            geometry or with properties that are not an object; a shapefile without its
            companions, cut short or damaged, or of other shapes than polylines.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".shp":
        return _read_shapefile_lines(path)
    if suffix in (".shx", ".dbf", ".prj", ".cpg"):
        raise GeoFileError(f"a shapefile's {suffix} part: name its .shp file")
    if suffix not in (".geojson", ".json"):
        raise GeoFileError(
            f"unknown format {suffix!r}: expected GeoJSON (.geojson, .json) or a shapefile (.shp)"
        )
    lines: list[Line] = []
    for i, (geometry, properties) in enumerate(_features(_geojson_object(_read_text(path)))):
        kind = geometry.get("type")
        coordinates = geometry.get("coordinates")
        if kind == "LineString":
            parts = [coordinates]
        elif kind == "MultiLineString":
            if not isinstance(coordinates, list):
                raise GeoFileError(
                    f"feature {i}: a MultiLineString's coordinates are a list of lines, got "
                    f"{short_repr(coordinates)}"
                )
            parts = coordinates
        else:
            raise GeoFileError(f"feature {i}: expected a LineString, got type {short_repr(kind)}")
        for part in parts:
            where = f"line {len(lines) + 1}"
            positions = _positions(part, where)
            if len(positions) < 2:
                raise GeoFileError(f"{where}: needs two or more points, got {len(positions)}")
            lon, lat = positions[:, 0].copy(), positions[:, 1].copy()
            _check_coordinates(lat, lon, [where] * len(lat), None)
            lines.append(Line(lat, lon, properties, i))
    if not lines:
        raise GeoFileError("holds no lines")
    return lines


#: pyshp's shape types of lines: POLYLINE, POLYLINEZ, POLYLINEM (their z and m are ignored)
_SHAPEFILE_LINES = {3: "POLYLINE", 13: "POLYLINEZ", 23: "POLYLINEM"}
_NULL_SHAPE = 0


def _companion(path: Path, suffix: str) -> Path | None:
    """The file beside a shapefile's ``.shp`` with ``suffix`` (either case), if there is one."""
    for candidate in (path.with_suffix(suffix), path.with_suffix(suffix.upper())):
        if candidate.is_file():
            return candidate
    return None


def _read_shapefile_lines(path: Path) -> list[Line]:
    """The lines of a shapefile (see :func:`read_line_features`)."""
    import shapefile  # pyshp

    if not path.is_file():
        _read_text(path)  # names why: missing, a directory, not a file
    shx, dbf = _companion(path, ".shx"), _companion(path, ".dbf")
    if shx is None or dbf is None:
        missing = [f"{path.stem}{s}" for s, found in ((".shx", shx), (".dbf", dbf)) if not found]
        raise GeoFileError(
            f"no {' or '.join(missing)} beside it: a shapefile is its .shp with its .shx (the "
            "index) and its .dbf (the records), all three needed"
        )
    prj = _companion(path, ".prj")
    if prj is None:
        raise GeoFileError(
            f"no {path.stem}.prj beside it: a shapefile's coordinate system is in its .prj "
            "file, without which its coordinates cannot be placed"
        )
    try:
        crs = CRS.from_wkt(_read_text(prj, MAX_PRJ_BYTES))
        to_wgs84 = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    except GeoFileError as error:
        raise GeoFileError(f"{prj.name}: {error}") from None
    except ProjError as error:  # CRSError among them
        raise GeoFileError(f"{prj.name}: not a coordinate system PROJ knows: {error}") from None
    for part in (path, shx, dbf):
        size = part.stat().st_size
        if size > MAX_FILE_BYTES:
            raise GeoFileError(
                f"{part.name} is {size:,} bytes, more than the {MAX_FILE_BYTES:,} read"
            )
    shapes, records, indexed = _shapefile_contents(shapefile, path, shx, dbf)
    if not len(shapes) == len(records) == indexed:
        raise GeoFileError(
            f"its parts disagree: {len(shapes)} shapes in {path.name}, {indexed} in its .shx "
            f"and {len(records)} records in its .dbf (a part cut short, or from another "
            "shapefile?)"
        )
    lines: list[Line] = []
    for i, ((starts, points), properties) in enumerate(zip(shapes, records, strict=True)):
        if not points:  # a null shape: a record without a line
            continue
        if starts[:1] != [0] or any(b <= a for a, b in itertools.pairwise(starts)):
            raise GeoFileError(f"record {i + 1}: its parts {short_repr(starts)} are damaged")
        if starts[-1] >= len(points):
            raise GeoFileError(f"record {i + 1}: a part starts past its {len(points)} points")
        for start, stop in itertools.pairwise([*starts, len(points)]):
            where = f"line {len(lines) + 1}"
            xy = np.asarray(points[start:stop], dtype=np.float64)
            if len(xy) < 2:
                raise GeoFileError(f"{where}: needs two or more points, got {len(xy)}")
            lon, lat = to_wgs84.transform(xy[:, 0], xy[:, 1])
            lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
            _check_coordinates(list(lat), list(lon), [where] * len(lat), None)
            lines.append(Line(lat, lon, properties, i))
    if not lines:
        raise GeoFileError("holds no lines")
    return lines


def _shapefile_contents(
    shapefile: Any, shp: Path, shx: Path, dbf: Path
) -> tuple[list[tuple[list[int], list[tuple[float, float]]]], list[dict[str, Any]], int]:
    """Each shape of a polyline shapefile as (its parts' first points, its (x, y) points),
    each record's fields, and the number of shapes its index holds.

    The shapes are read from the ``.shp`` to its end, not through the index, so that the
    index is checked against them rather than trusted.

    Raises:
        GeoFileError: the parts cannot be read (cut short, damaged, random bytes), or hold
            other shapes than polylines.
    """
    indexed = _shx_count(shp, shx)
    try:
        with (
            warnings.catch_warnings(),
            open(shp, "rb") as shp_file,
            open(dbf, "rb") as dbf_file,
        ):
            # a header that declares another size than the file's: cut short or padded
            warnings.simplefilter("error", shapefile.PossiblyCorruptFileHeader)
            reader = shapefile.Reader(shp=shp_file, dbf=dbf_file, encodingErrors="replace")
            with reader:
                kind = reader.shapeType
                if kind not in _SHAPEFILE_LINES:
                    name = shapefile.SHAPETYPE_LOOKUP.get(kind, short_repr(kind))
                    raise GeoFileError(f"expected polylines (one per row), got shape type {name}")
                shapes = []
                for k, shape in enumerate(reader.iterShapes()):
                    if shape.shapeType not in (kind, _NULL_SHAPE):
                        raise GeoFileError(
                            f"record {k + 1} is of shape type {short_repr(shape.shapeType)}, "
                            f"not the {_SHAPEFILE_LINES[kind]} its header declares (damaged?)"
                        )
                    points = getattr(shape, "points", None) or []
                    starts = [int(v) for v in getattr(shape, "parts", None) or []]
                    shapes.append((starts, [(float(x), float(y)) for x, y, *_ in points]))
                records = [dict(record.as_dict()) for record in reader.iterRecords()]
    except GeoFileError:
        raise
    except Exception as error:
        # pyshp parses the binary parts as they come: a damaged one fails anywhere in it, with
        # whatever Python error its parsing meets (struct.error, KeyError, its own ...)
        raise GeoFileError(
            f"cannot read it as a shapefile (cut short or damaged?): "
            f"{type(error).__name__}: {short_repr(str(error))}"
        ) from None
    return shapes, records, indexed


def _shx_count(shp: Path, shx: Path) -> int:
    """The number of shapes a shapefile's index (``.shx``) holds, each entry checked against
    the record of the ``.shp`` it points at: after a 100-byte header (file code 9994 in bytes
    0 to 4, the file's length in 16-bit words in bytes 24 to 28, then the ``.shp``'s own
    version, shape type and bounding box), 8 bytes per record, its offset and length in
    16-bit words, as each ``.shp`` record's 8-byte header gives them.

    Raises:
        GeoFileError: the index is cut short, padded, damaged or another shapefile's.
    """
    index, shapes = shx.read_bytes(), shp.read_bytes()

    def word(data: bytes, at: int) -> int:
        return int.from_bytes(data[at : at + 4], "big") * 2  # 16-bit words, in bytes

    if len(shapes) < 100 or word(shapes, 0) != 2 * 9994:
        raise GeoFileError("cannot read it as a shapefile: no .shp header (cut short or damaged?)")
    count, rest = divmod(len(index) - 100, 8)
    if count < 0 or rest or word(index, 0) != 2 * 9994 or word(index, 24) != len(index):
        raise GeoFileError(
            f"its {shx.name} is damaged: {len(index):,} bytes, not a 100-byte header that "
            "declares them followed by 8 bytes per shape (cut short?)"
        )
    if index[28:100] != shapes[28:100]:  # the version, shape type and bounding box
        raise GeoFileError(
            f"its {shx.name} is damaged or another shapefile's: its header differs from "
            f"{shp.name}'s (shape type, bounding box)"
        )
    at = 100
    for k in range(count):
        offset, length = word(index, 100 + 8 * k), word(index, 104 + 8 * k)
        if offset != at or at + 8 > len(shapes) or word(shapes, at + 4) != length:
            raise GeoFileError(
                f"its {shx.name} does not index {shp.name}: entry {k + 1} gives a record of "
                f"{length} bytes at byte {offset}, where the record at byte {at} differs "
                "(damaged, or another shapefile's index?)"
            )
        at += 8 + length
    if at != len(shapes):
        raise GeoFileError(
            f"its {shx.name} indexes {count} records ending at byte {at:,}, but {shp.name} is "
            f"{len(shapes):,} bytes (damaged, or another shapefile's index?)"
        )
    return count


def _read_geojson(text: str) -> tuple[list[float], list[float], list[str]]:
    features = _features(_geojson_object(text))
    lat, lon, labels = [], [], []
    if len(features) == 1 and features[0][0].get("type") == "LineString":
        for point in _positions(features[0][0].get("coordinates"), "the LineString"):
            lon.append(float(point[0]))
            lat.append(float(point[1]))
            labels.append("")
        return lat, lon, labels
    for i, (geometry, properties) in enumerate(features):
        kind = geometry.get("type")
        if kind != "Point":
            raise GeoFileError(
                f"feature {i}: expected a Point (or the file one LineString), got type "
                f"{short_repr(kind)}"
            )
        (point,) = _positions([geometry.get("coordinates")], f"feature {i}")
        lon.append(float(point[0]))
        lat.append(float(point[1]))
        label = properties.get("label", properties.get("name", ""))
        labels.append(label if isinstance(label, str) else short_repr(label))
    return lat, lon, labels


def _geojson_object(text: str) -> dict[str, Any]:
    """The GeoJSON object a file's text holds, in WGS84 (any other CRS refused)."""
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as error:
        raise GeoFileError(f"not valid JSON: {error}") from None
    except RecursionError:
        raise GeoFileError("not GeoJSON: nested too deeply") from None
    except ValueError as error:  # NaN or Infinity, an integer of thousands of digits
        raise GeoFileError(f"not valid JSON: {error}") from None
    if not isinstance(data, dict):
        raise GeoFileError(f"expected a GeoJSON object, got {type(data).__name__}")
    _check_crs(data)
    return data


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON holds")


#: GeoJSON's geometry types (RFC 7946 §3.1).
_GEOMETRY_TYPES = (
    "Point",
    "MultiPoint",
    "LineString",
    "MultiLineString",
    "Polygon",
    "MultiPolygon",
    "GeometryCollection",
)


def _features(data: dict[str, Any]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """(geometry, properties) of each feature of a GeoJSON object, in file order: those of a
    FeatureCollection, a Feature's own, or a bare geometry's with no properties.

    Raises:
        GeoFileError: naming the feature whose structure is not GeoJSON's: not an object, of
            another type, without a geometry, a geometry or properties not an object.
    """
    kind = data.get("type")
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise GeoFileError(
                f"a FeatureCollection needs a list of features, got {short_repr(features)}"
            )
    elif kind == "Feature":
        features = [data]
    elif kind in _GEOMETRY_TYPES:
        return [(data, {})]
    else:
        raise GeoFileError(
            f"expected a GeoJSON FeatureCollection, Feature or geometry, got type "
            f"{short_repr(kind)}"
        )
    found = []
    for i, feature in enumerate(features):
        if not isinstance(feature, dict):
            raise GeoFileError(f"feature {i}: expected an object, got {short_repr(feature)}")
        if feature.get("type") != "Feature":
            raise GeoFileError(
                f"feature {i}: expected type 'Feature', got {short_repr(feature.get('type'))}"
            )
        geometry = feature.get("geometry")
        if geometry is None:
            raise GeoFileError(f"feature {i}: has no geometry")
        if not isinstance(geometry, dict):
            raise GeoFileError(
                f"feature {i}: its geometry must be an object, got {short_repr(geometry)}"
            )
        properties = feature.get("properties")
        if properties is None:
            properties = {}
        if not isinstance(properties, dict):
            raise GeoFileError(
                f"feature {i}: properties must be an object, got {short_repr(properties)}"
            )
        found.append((geometry, properties))
    return found


def _check_crs(data: dict[str, Any]) -> None:
    crs = data.get("crs")
    if crs is None:
        return
    properties = crs.get("properties") if isinstance(crs, dict) else None
    name = properties.get("name") if isinstance(properties, dict) else None
    # "urn:ogc:def:crs:EPSG:6.6:4326": the registry's version changes nothing
    plain = re.sub(r"^(urn:ogc:def:crs:(?:epsg|ogc)):[\d.]*:", r"\1::", str(name).strip().lower())
    if not isinstance(name, str) or plain not in WGS84_NAMES:
        raise GeoFileError(
            f"its crs {short_repr(crs)} is not WGS84: GeoJSON holds WGS84 longitude/latitude "
            "(RFC 7946); reproject the file to EPSG:4326 / CRS84"
        )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _positions(coordinates: Any, where: str) -> np.ndarray:
    """(n, 2) [lon, lat] of a GeoJSON list of positions (a third number, a height, ignored).

    Raises:
        GeoFileError: naming the first position that is not a list of two or more numbers,
            or a number no float holds.
    """
    if not isinstance(coordinates, list):
        raise GeoFileError(
            f"{where}: expected a list of [lon, lat] positions, got {short_repr(coordinates)}"
        )
    if not coordinates:
        return np.zeros((0, 2))
    # one pass over the types, then numpy: a map holds hundreds of thousands of positions
    if all(type(position) is list and len(position) >= 2 for position in coordinates):
        kinds = {type(value) for position in coordinates for value in position}
        if kinds <= {int, float}:
            try:
                return np.array([position[:2] for position in coordinates], dtype=np.float64)
            except OverflowError:
                pass  # an integer past any float: named below
    for position in coordinates:
        if (
            not isinstance(position, list)
            or len(position) < 2
            or not all(_is_number(v) for v in position)
        ):
            raise GeoFileError(
                f"{where}: expected [lon, lat] positions, got {short_repr(position)}"
            )
        try:
            float(position[0]), float(position[1])
        except OverflowError:
            raise GeoFileError(
                f"{where}: a coordinate out of range in {short_repr(position)}"
            ) from None
    return np.array([position[:2] for position in coordinates], dtype=np.float64)


def _check_coordinates(
    lat: Sequence[float] | np.ndarray,
    lon: Sequence[float] | np.ndarray,
    labels: Sequence[str],
    origin: tuple[float, float] | None,
) -> None:
    def name(i: int) -> str:
        label = labels[i] if len(labels[i]) <= 60 else f"{labels[i][:57]}..."
        return f"point {i + 1}" + (f" ({label})" if label else "")

    lat_a = np.asarray(lat, dtype=np.float64)
    lon_a = np.asarray(lon, dtype=np.float64)
    bad = np.flatnonzero(~(np.isfinite(lat_a) & np.isfinite(lon_a)))
    if bad.size:
        i = int(bad[0])
        raise GeoFileError(f"{name(i)}: coordinates must be finite, got ({lat[i]}, {lon[i]})")
    bad = np.flatnonzero(np.abs(lat_a) > 90.0)
    if bad.size:
        i = int(bad[0])
        hint = " (latitude and longitude swapped?)" if abs(lon[i]) <= 90.0 else ""
        raise GeoFileError(f"{name(i)}: latitude {lat[i]} beyond ±90{hint}")
    bad = np.flatnonzero(np.abs(lon_a) > 180.0)
    if bad.size:
        i = int(bad[0])
        raise GeoFileError(f"{name(i)}: longitude {lon[i]} beyond ±180")
    ref_lat, ref_lon = origin if origin is not None else (lat[0], lon[0])
    what = "the origin" if origin is not None else "the first point"
    far = np.asarray(
        _GEOD.inv(np.full(lat_a.shape, ref_lon), np.full(lat_a.shape, ref_lat), lon_a, lat_a)[2]
    )
    bad = np.flatnonzero(~(far <= MAX_DISTANCE))
    if bad.size:
        i = int(bad[0])
        raise GeoFileError(
            f"{name(i)} ({lat[i]}, {lon[i]}) lies {far[i] / 1000.0:.1f} km from {what} "
            f"({ref_lat}, {ref_lon}), more than {MAX_DISTANCE / 1000.0:.0f} km "
            "(latitude and longitude swapped?)"
        )


def episode_geojson(
    frame: LocalFrame,
    trajectory: np.ndarray,
    recoveries: Sequence[dict[str, Any]] = (),
    interventions: Sequence[dict[str, Any]] = (),
    mission: np.ndarray | None = None,
    properties: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """An episode as a GeoJSON FeatureCollection in WGS84 (RFC 7946: [lon, lat]).

    Args:
        frame: the field's frame.
        trajectory: (k, 2) driven path [m]; NaN rows (where the robot was put back) split it,
            so the path is a MultiLineString of the stretches driven.
        recoveries: where each recovery began: dicts with ``x``, ``y`` [m] and more properties.
        interventions: where each intervention happened, alike.
        mission: (m, 2) the mission path [m], or None.
        properties: properties of the driven path's feature (say the run's metrics).
    """
    trajectory = np.asarray(trajectory, dtype=np.float64).reshape(-1, 2)
    stretches: list[list[np.ndarray]] = []
    current: list[np.ndarray] = []
    for point in trajectory:
        if np.isnan(point).any():
            stretches.append(current)
            current = []
        else:
            current.append(point)
    stretches.append(current)
    features = [
        {
            "type": "Feature",
            "geometry": {
                "type": "MultiLineString",
                "coordinates": [_lonlat(frame, np.array(s)) for s in stretches if len(s) >= 2],
            },
            "properties": {"kind": "driven_path", **(properties or {})},
        }
    ]
    if mission is not None and len(mission) >= 2:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": _lonlat(frame, mission)},
                "properties": {"kind": "mission"},
            }
        )
    for kind, events in (("recovery", recoveries), ("intervention", interventions)):
        for event in events:
            (position,) = _lonlat(frame, np.array([[event["x"], event["y"]]]))
            extra = {k: _plain(v) for k, v in event.items() if k not in ("x", "y")}
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": position},
                    "properties": {"kind": kind, **extra},
                }
            )
    return {"type": "FeatureCollection", "features": features}


def _lonlat(frame: LocalFrame, xy: np.ndarray) -> list[list[float]]:
    # 1e-8 deg ≈ 1 mm: RFC 7946 §11.2 advises no more precision than the data has
    lat, lon = frame.to_latlon(xy)
    return [[round(float(o), 8), round(float(a), 8)] for a, o in zip(lat, lon, strict=True)]


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value
