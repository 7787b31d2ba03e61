"""Sensor models: each has a frozen spec, ``reset(rng)`` and measurement methods on arrays,
and a :class:`~cropnav_gym.sensors.base.Sensor` that the env observes it through."""

from cropnav_gym.readings import GNSS_POSITION, GNSS_SIZE, GnssField
from cropnav_gym.sensors.base import (
    ReadingClock,
    ReadingRange,
    SenseContext,
    Sensor,
    SensorSetup,
    SensorSpec,
)
from cropnav_gym.sensors.compass import Compass, CompassSensor, CompassSpec, wrap_angle
from cropnav_gym.sensors.gnss import (
    FIX_FLOAT,
    FIX_NONE,
    FIX_RTK,
    FIX_SINGLE,
    GNSS_AGE_MAX,
    Gnss,
    GnssReading,
    GnssSensor,
    GnssSpec,
)
from cropnav_gym.sensors.imu import Imu, ImuSensor, ImuSpec
from cropnav_gym.sensors.lidar import Lidar, LidarSensor, LidarSpec, StalkSet
from cropnav_gym.sensors.odometry import Odometry, OdometrySensor, OdometrySpec

__all__ = [
    "FIX_FLOAT",
    "FIX_NONE",
    "FIX_RTK",
    "FIX_SINGLE",
    "GNSS_AGE_MAX",
    "GNSS_POSITION",
    "GNSS_SIZE",
    "Compass",
    "CompassSensor",
    "CompassSpec",
    "Gnss",
    "GnssField",
    "GnssReading",
    "GnssSensor",
    "GnssSpec",
    "Imu",
    "ImuSensor",
    "ImuSpec",
    "Lidar",
    "LidarSensor",
    "LidarSpec",
    "Odometry",
    "OdometrySensor",
    "OdometrySpec",
    "ReadingClock",
    "ReadingRange",
    "SenseContext",
    "Sensor",
    "SensorSetup",
    "SensorSpec",
    "StalkSet",
    "wrap_angle",
]
