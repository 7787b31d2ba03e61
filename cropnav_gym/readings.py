"""The layout of sensor readings shared by the sensors, the env and the stack.

An observation is the wire format between the robot's drivers (here the simulated sensors) and
whoever reads them (the stack, the learned agents' features), so its layout is defined once,
below all of them. Nothing here imports the project, so that the stack, which must run on a
real robot without the simulator, may read it as well as the sensors that produce it.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

__all__ = [
    "GNSS_LATLON_SIZE",
    "GNSS_POSITION",
    "GNSS_SIZE",
    "GnssField",
    "GnssGeoField",
    "gnss_latlon",
]


class GnssField(IntEnum):
    """Where each field of a ``gnss`` observation lies: ``obs["gnss"][GnssField.FIX]``.

    The member names, lower-cased, are the fields' names (``east``, ``north``, ``std``,
    ``fix``, ``age``), in the observation's order.
    """

    EAST = 0  # [m] reported position, world x
    NORTH = 1  # [m] reported position, world y
    STD = 2  # [m] reported per-axis standard deviation
    FIX = 3  # [-] fix quality: 0 none, 1 single, 2 float, 3 RTK
    AGE = 4  # [s] since the newest solution


#: The length of a ``gnss`` observation.
GNSS_SIZE = len(GnssField)
#: The reported position (east, north) [m]: ``obs["gnss"][GNSS_POSITION]``.
GNSS_POSITION = slice(GnssField.EAST, GnssField.NORTH + 1)


class GnssGeoField(IntEnum):
    """Where latitude and longitude lie in the ``gnss`` observation of a receiver that reports
    them (``sensors.gnss.report: latlon``): after the :class:`GnssField` fields, which keep
    their places, so that whoever reads local metres reads them as ever.

    A float32 holds a latitude to about a metre only, so each is two float32s, the value
    rounded to float32 and the rest; :func:`gnss_latlon` adds them back in float64, to well
    under a millimetre. WGS84, of the same solution as ``east`` and ``north``.
    """

    LAT = 5  # [deg] latitude, rounded to float32
    LAT_REST = 6  # [deg] latitude − LAT
    LON = 7  # [deg] longitude, rounded to float32
    LON_REST = 8  # [deg] longitude − LON


#: The length of a ``gnss`` observation with latitude and longitude.
GNSS_LATLON_SIZE = GNSS_SIZE + len(GnssGeoField)


def gnss_latlon(reading: Sequence[float]) -> tuple[float, float]:
    """(latitude, longitude) [deg] of a ``gnss`` observation with them, in full precision."""
    lat = float(reading[GnssGeoField.LAT]) + float(reading[GnssGeoField.LAT_REST])
    lon = float(reading[GnssGeoField.LON]) + float(reading[GnssGeoField.LON_REST])
    return lat, lon
