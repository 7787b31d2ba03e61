"""Parses GeoJSON (RFC 7946): the object a file's text holds, in WGS84, its features and their
positions."""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from cropnav_gym.errors import short_repr
from cropnav_gym.geo.files import GeoFileError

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


def geojson_object(text: str) -> dict[str, Any]:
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


def geojson_features(data: dict[str, Any]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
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


def geojson_positions(coordinates: Any, where: str) -> np.ndarray:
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
