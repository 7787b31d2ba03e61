"""Holds what every reader of geo files shares: its error, its size limits, a file's text, the
check of the points read, and the line it returns."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cropnav_gym.errors import UnreadableFileError, read_user_text
from cropnav_gym.geo.frame import GEOD

#: [m] Farthest a waypoint may lie from the origin (or from the first waypoint): a field is
#: far smaller, so a point beyond it almost always means latitude and longitude swapped.
MAX_DISTANCE = 1.0e4


#: [bytes] Largest waypoint file, GeoJSON map or shapefile part read: a map of 200 rows of
#: 2 km logged every metre is ≈ 12 MB of GeoJSON.
MAX_FILE_BYTES = 32 * 2**20
#: [bytes] Largest ``.prj`` read (a coordinate system's WKT is under a kilobyte or two).
MAX_PRJ_BYTES = 2**16


class GeoFileError(ValueError):
    """A waypoint or map file that cannot be read as WGS84 points; the message says why."""


def read_text(path: Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of ``path`` (UTF-8, a byte-order mark allowed), not empty."""
    try:
        text = read_user_text(path, max_bytes)
    except UnreadableFileError as error:
        raise GeoFileError(str(error)) from None
    if not text.strip():
        raise GeoFileError("the file is empty")
    return text


@dataclass(frozen=True)
class Line:
    """One line of a GeoJSON file, with the properties of the feature that holds it."""

    lat: np.ndarray  # (n,) [deg]
    lon: np.ndarray  # (n,) [deg]
    properties: dict[str, Any]  # the feature's ({} for a bare geometry)
    feature: int  # index of that feature in the file (a MultiLineString's lines share one)


def check_coordinates(
    lat: Sequence[float] | np.ndarray,
    lon: Sequence[float] | np.ndarray,
    labels: Sequence[str],
    origin: tuple[float, float] | None,
) -> None:
    """Check that each point (named by its label) has finite coordinates on the globe and lies
    within :data:`MAX_DISTANCE` of ``origin`` (lat, lon), or of the first point when None.

    Raises:
        GeoFileError: naming the first point that does not, and how.
    """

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
        GEOD.inv(np.full(lat_a.shape, ref_lon), np.full(lat_a.shape, ref_lat), lon_a, lat_a)[2]
    )
    bad = np.flatnonzero(~(far <= MAX_DISTANCE))
    if bad.size:
        i = int(bad[0])
        raise GeoFileError(
            f"{name(i)} ({lat[i]}, {lon[i]}) lies {far[i] / 1000.0:.1f} km from {what} "
            f"({ref_lat}, {ref_lon}), more than {MAX_DISTANCE / 1000.0:.0f} km "
            "(latitude and longitude swapped?)"
        )
