"""Reads waypoint files and line maps as checked WGS84 points.

Waypoint files (:func:`read_waypoints`) hold latitude/longitude points as the paper's robot
records them, one at each row entry and exit:

- CSV with a header naming the columns ``lat`` and ``lon`` (or ``latitude``/``longitude``,
  ``lng``), in either order, and optionally ``label``;
- GeoJSON (RFC 7946: longitude first) with Point features, or one LineString (as a geometry
  or a feature), in WGS84 (a ``crs`` member, if any, must name CRS84 or EPSG:4326).

Line maps (:func:`read_line_features`) hold the rows as GeoJSON LineStrings or as the
polylines of a shapefile (:mod:`cropnav_gym.geo.shapefiles`).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cropnav_gym.errors import short_repr
from cropnav_gym.geo.files import GeoFileError, Line, check_coordinates, read_text
from cropnav_gym.geo.geojson import geojson_features, geojson_object, geojson_positions
from cropnav_gym.geo.shapefiles import read_shapefile_lines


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
        GeoFileError: the file is missing, empty, over
            :data:`~cropnav_gym.geo.files.MAX_FILE_BYTES`, not UTF-8 text or malformed,
            names another CRS, has a coordinate out of range or a point over
            :data:`~cropnav_gym.geo.files.MAX_DISTANCE` from the origin (latitude and
            longitude swapped, most likely).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".geojson", ".json"):
        raise GeoFileError(f"unknown format {suffix!r}: expected .csv, .geojson or .json")
    text = read_text(path)
    if suffix == ".csv":
        lat, lon, labels = _read_csv(text)
    else:
        lat, lon, labels = _read_geojson(text)
    if not lat:
        raise GeoFileError("holds no points")
    check_coordinates(lat, lon, labels, origin)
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
        return read_shapefile_lines(path)
    if suffix in (".shx", ".dbf", ".prj", ".cpg"):
        raise GeoFileError(f"a shapefile's {suffix} part: name its .shp file")
    if suffix not in (".geojson", ".json"):
        raise GeoFileError(
            f"unknown format {suffix!r}: expected GeoJSON (.geojson, .json) or a shapefile (.shp)"
        )
    lines: list[Line] = []
    for i, (geometry, properties) in enumerate(geojson_features(geojson_object(read_text(path)))):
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
            positions = geojson_positions(part, where)
            if len(positions) < 2:
                raise GeoFileError(f"{where}: needs two or more points, got {len(positions)}")
            lon, lat = positions[:, 0].copy(), positions[:, 1].copy()
            check_coordinates(lat, lon, [where] * len(lat), None)
            lines.append(Line(lat, lon, properties, i))
    if not lines:
        raise GeoFileError("holds no lines")
    return lines


def _read_geojson(text: str) -> tuple[list[float], list[float], list[str]]:
    features = geojson_features(geojson_object(text))
    lat, lon, labels = [], [], []
    if len(features) == 1 and features[0][0].get("type") == "LineString":
        for point in geojson_positions(features[0][0].get("coordinates"), "the LineString"):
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
        (point,) = geojson_positions([geometry.get("coordinates")], f"feature {i}")
        lon.append(float(point[0]))
        lat.append(float(point[1]))
        label = properties.get("label", properties.get("name", ""))
        labels.append(label if isinstance(label, str) else short_repr(label))
    return lat, lon, labels
