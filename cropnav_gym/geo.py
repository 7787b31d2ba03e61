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
import itertools
import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS, Geod, Transformer
from pyproj.exceptions import CRSError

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

_GEOD = Geod(ellps="WGS84")


class GeoFileError(ValueError):
    """A waypoint or map file that cannot be read as WGS84 points; the message says why."""


def _read_text(path: Path) -> str:
    """The text of ``path`` (UTF-8, a byte-order mark allowed), not empty."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as error:
        raise GeoFileError(f"cannot read it: {error.strerror or error}") from None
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
        GeoFileError: the file is missing, empty or malformed, names another CRS, has a
            coordinate out of range or a point over :data:`MAX_DISTANCE` from the origin
            (latitude and longitude swapped, most likely).
    """
    path = Path(path)
    text = _read_text(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        lat, lon, labels = _read_csv(text)
    elif suffix in (".geojson", ".json"):
        lat, lon, labels = _read_geojson(text)
    else:
        raise GeoFileError(f"unknown format {suffix!r}: expected .csv, .geojson or .json")
    if not lat:
        raise GeoFileError("holds no points")
    _check_coordinates(lat, lon, labels, origin)
    return Waypoints(np.array(lat), np.array(lon), tuple(labels))


_LAT_NAMES = ("lat", "latitude")
_LON_NAMES = ("lon", "lng", "long", "longitude")


def _read_csv(text: str) -> tuple[list[float], list[float], list[str]]:
    rows = [row for row in csv.reader(text.splitlines()) if any(cell.strip() for cell in row)]
    header = [cell.strip().lower() for cell in rows[0]]
    try:
        i_lat = next(header.index(n) for n in _LAT_NAMES if n in header)
        i_lon = next(header.index(n) for n in _LON_NAMES if n in header)
    except StopIteration:
        raise GeoFileError(
            f"the header {rows[0]} must name a lat and a lon column (and optionally label)"
        ) from None
    i_label = header.index("label") if "label" in header else None
    lat, lon, labels = [], [], []
    for line, row in enumerate(rows[1:], start=2):
        try:
            lat.append(float(row[i_lat]))
            lon.append(float(row[i_lon]))
        except (IndexError, ValueError):
            raise GeoFileError(
                f"line {line}: expected numbers for lat and lon, got {row}"
            ) from None
        labels.append(row[i_label].strip() if i_label is not None and i_label < len(row) else "")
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
    properties and index; or of an ESRI shapefile (``.shp``, as planters export), each part of
    each polyline a line, its record's fields the properties, in the coordinate system its
    ``.prj`` declares (WGS84, or any other PROJ knows: UTM, a state plane), converted to WGS84.

    Raises:
        GeoFileError: as :func:`read_lines`, and properties that are not an object.
    """
    path = Path(path)
    if path.suffix.lower() == ".shp":
        return _read_shapefile_lines(path)
    text = _read_text(path)
    data = _geojson_object(text)
    if data.get("type") == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise GeoFileError("a FeatureCollection needs a list of features")
    elif data.get("type") == "Feature":
        features = [data]
    else:
        features = [{"geometry": data}]
    lines: list[Line] = []
    for i, feature in enumerate(features):
        geometry = (feature or {}).get("geometry") or {}
        properties = (feature or {}).get("properties") or {}
        if not isinstance(properties, dict):
            raise GeoFileError(f"feature {i}: properties must be an object, got {properties!r}")
        kind = geometry.get("type")
        if kind == "LineString":
            parts = [geometry.get("coordinates")]
        elif kind == "MultiLineString" and isinstance(geometry.get("coordinates"), list):
            parts = geometry["coordinates"]
        else:
            raise GeoFileError(f"feature {i}: expected a LineString, got type {kind!r}")
        for part in parts:
            positions = _positions(part, f"line {len(lines) + 1}")
            if len(positions) < 2:
                raise GeoFileError(f"line {len(lines) + 1}: needs two or more points")
            lon, lat = (list(v) for v in zip(*positions, strict=True))
            _check_coordinates(lat, lon, [f"line {len(lines) + 1}"] * len(lat), None)
            lines.append(Line(np.array(lat), np.array(lon), properties, i))
    if not lines:
        raise GeoFileError("holds no lines")
    return lines


#: pyshp's shape types of lines: POLYLINE, POLYLINEZ, POLYLINEM (their z and m are ignored)
_SHAPEFILE_LINES = {3: "POLYLINE", 13: "POLYLINEZ", 23: "POLYLINEM"}


def _read_shapefile_lines(path: Path) -> list[Line]:
    """The lines of a shapefile (see :func:`read_line_features`)."""
    import shapefile  # pyshp

    prj = path.with_suffix(".prj")
    if not prj.is_file():
        raise GeoFileError(
            f"no {prj.name} beside it: a shapefile's coordinate system is in its .prj file, "
            "without which its coordinates cannot be placed"
        )
    try:
        crs = CRS.from_wkt(prj.read_text(encoding="utf-8", errors="replace"))
    except CRSError as error:
        raise GeoFileError(f"{prj.name}: not a coordinate system PROJ knows: {error}") from None
    try:
        reader = shapefile.Reader(str(path))
    except (shapefile.ShapefileException, OSError, struct.error, ValueError) as error:
        # (a truncated file fails in pyshp's header unpacking: struct.error)
        raise GeoFileError(f"cannot read it as a shapefile: {error}") from None
    with reader:
        if reader.shapeType not in _SHAPEFILE_LINES:
            raise GeoFileError(
                f"expected polylines (one per row), got shape type {reader.shapeTypeName}"
            )
        to_wgs84 = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        lines: list[Line] = []
        for i, item in enumerate(reader.iterShapeRecords()):
            shape, properties = item.shape, dict(item.record.as_dict())
            if not shape.points:  # a null shape: a record without a line
                continue
            bounds = [*shape.parts, len(shape.points)]
            for start, stop in itertools.pairwise(bounds):
                points = np.asarray(shape.points[start:stop], dtype=np.float64)
                if len(points) < 2:
                    raise GeoFileError(f"line {len(lines) + 1}: needs two or more points")
                lon, lat = to_wgs84.transform(points[:, 0], points[:, 1])
                lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
                _check_coordinates(
                    list(lat), list(lon), [f"line {len(lines) + 1}"] * len(lat), None
                )
                lines.append(Line(lat, lon, properties, i))
    if not lines:
        raise GeoFileError("holds no lines")
    return lines


def _read_geojson(text: str) -> tuple[list[float], list[float], list[str]]:
    data = _geojson_object(text)
    kind = data.get("type")
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise GeoFileError("a FeatureCollection needs a list of features")
    elif kind == "Feature":
        features = [data]
    elif kind in ("Point", "LineString"):
        features = [{"type": "Feature", "geometry": data, "properties": {}}]
    else:
        raise GeoFileError(
            f"expected a FeatureCollection of Points or one LineString, got type {kind!r}"
        )
    geometries = [(f.get("geometry") or {}, f.get("properties") or {}) for f in features]
    kinds = {g.get("type") for g, _ in geometries}
    lat, lon, labels = [], [], []
    if kinds == {"LineString"} and len(geometries) == 1:
        for point in _positions(geometries[0][0].get("coordinates"), "the LineString"):
            lon.append(point[0])
            lat.append(point[1])
            labels.append("")
        return lat, lon, labels
    if kinds - {"Point"}:
        raise GeoFileError(
            f"expected Point features or one LineString, got {sorted(map(str, kinds))}"
        )
    for i, (geometry, properties) in enumerate(geometries):
        (point,) = _positions([geometry.get("coordinates")], f"feature {i}")
        lon.append(point[0])
        lat.append(point[1])
        labels.append(str(properties.get("label", properties.get("name", ""))))
    return lat, lon, labels


def _geojson_object(text: str) -> dict[str, Any]:
    """The GeoJSON object a file's text holds, in WGS84 (any other CRS refused)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise GeoFileError(f"not valid JSON: {error}") from None
    if not isinstance(data, dict):
        raise GeoFileError("expected a GeoJSON object")
    _check_crs(data)
    return data


def _check_crs(data: dict[str, Any]) -> None:
    crs = data.get("crs")
    if crs is None:
        return
    name = crs.get("properties", {}).get("name") if isinstance(crs, dict) else None
    if not isinstance(name, str) or name.strip().lower() not in WGS84_NAMES:
        raise GeoFileError(
            f"its crs {json.dumps(crs)} is not WGS84: GeoJSON holds WGS84 longitude/latitude "
            "(RFC 7946); reproject the file to EPSG:4326 / CRS84"
        )


def _positions(coordinates: Any, where: str) -> list[tuple[float, float]]:
    if not isinstance(coordinates, list):
        raise GeoFileError(f"{where}: expected a list of coordinates")
    points = []
    for position in coordinates:
        if (
            not isinstance(position, list)
            or len(position) < 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in position)
        ):
            raise GeoFileError(f"{where}: expected [lon, lat] positions, got {position!r}")
        points.append((float(position[0]), float(position[1])))
    return points


def _check_coordinates(
    lat: Sequence[float],
    lon: Sequence[float],
    labels: Sequence[str],
    origin: tuple[float, float] | None,
) -> None:
    def name(i: int) -> str:
        return f"point {i + 1}" + (f" ({labels[i]})" if labels[i] else "")

    for i, (la, lo) in enumerate(zip(lat, lon, strict=True)):
        if not (math.isfinite(la) and math.isfinite(lo)):
            raise GeoFileError(f"{name(i)}: coordinates must be finite, got ({la}, {lo})")
        if not -90.0 <= la <= 90.0:
            hint = " (latitude and longitude swapped?)" if -90.0 <= lo <= 90.0 else ""
            raise GeoFileError(f"{name(i)}: latitude {la} beyond ±90{hint}")
        if not -180.0 <= lo <= 180.0:
            raise GeoFileError(f"{name(i)}: longitude {lo} beyond ±180")
    ref_lat, ref_lon = origin if origin is not None else (lat[0], lon[0])
    what = "the origin" if origin is not None else "the first point"
    for i, (la, lo) in enumerate(zip(lat, lon, strict=True)):
        far = distance(ref_lat, ref_lon, la, lo)
        if far > MAX_DISTANCE:
            raise GeoFileError(
                f"{name(i)} ({la}, {lo}) lies {far / 1000.0:.1f} km from {what} "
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
