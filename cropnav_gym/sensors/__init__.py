"""Sensor models: each has a frozen spec, ``reset(rng)`` and measurement methods on arrays."""

from cropnav_gym.sensors.compass import Compass, CompassSpec, wrap_angle
from cropnav_gym.sensors.gnss import (
    FIX_FLOAT,
    FIX_NONE,
    FIX_RTK,
    FIX_SINGLE,
    Gnss,
    GnssReading,
    GnssSpec,
)
from cropnav_gym.sensors.imu import Imu, ImuSpec
from cropnav_gym.sensors.lidar import Lidar, LidarSpec, StalkSet
from cropnav_gym.sensors.odometry import Odometry, OdometrySpec

__all__ = [
    "FIX_FLOAT",
    "FIX_NONE",
    "FIX_RTK",
    "FIX_SINGLE",
    "Compass",
    "CompassSpec",
    "Gnss",
    "GnssReading",
    "GnssSpec",
    "Imu",
    "ImuSpec",
    "Lidar",
    "LidarSpec",
    "Odometry",
    "OdometrySpec",
    "StalkSet",
    "wrap_angle",
]
