"""Converts WGS84 latitude/longitude to a field's local metres and back, and measures geodesic
distance.

A field's frame is local metres on the plane tangent to the WGS84 ellipsoid at an origin
(east-north-up, ENU), turned so that its x axis runs along the rows: :class:`LocalFrame`.
With the rows' bearing at 90° (east, the default) the field frame is ENU itself, x east and
y north. The conversion is PROJ's geodetic → geocentric → topocentric pipeline, exact to well
under a millimetre over a field; heights are taken on the ellipsoid (a field is flat here).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pyproj import Geod, Transformer

#: The WGS84 ellipsoid's geodesics (distances between latitude/longitude points).
GEOD = Geod(ellps="WGS84")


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
    return float(GEOD.inv(lon1, lat1, lon2, lat2)[2])
