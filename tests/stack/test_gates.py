"""The validity gate (:class:`~cropnav_gym.stack.gates.ReadingGate`): its one-pass read of an
observation, what it drops and how it counts the drops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cropnav_gym.geometry import LidarGeometry
from cropnav_gym.readings import GNSS_LATLON_SIZE, GnssField
from cropnav_gym.stack.gates import ReadingGate

GRAVITY = 9.81


def observation(lidar: LidarGeometry) -> dict[str, np.ndarray]:
    """A clean observation: a fresh RTK fix, a heading, ten IMU samples, an empty scan."""
    gnss = np.zeros(len(GnssField))
    gnss[GnssField.EAST], gnss[GnssField.NORTH] = 3.0, -2.0
    gnss[GnssField.STD], gnss[GnssField.FIX], gnss[GnssField.AGE] = 0.02, 3.0, 0.0
    imu = np.zeros((10, 6))
    imu[:, 2] = np.linspace(-0.2, 0.25, 10)  # yaw rates
    imu[:, 5] = GRAVITY
    return {
        "gnss": gnss.astype(np.float32),
        "compass": np.array([0.4], np.float32),
        "imu": imu.astype(np.float32),
        "odometry": np.array([0.5, 0.6], np.float32),
        "lidar": np.full(lidar.n_beams, lidar.range_max, np.float32),
        "mission": np.array([1.0, 2.0, 5.0, 2.0], np.float32),
    }


@pytest.fixture
def gate() -> ReadingGate:
    return ReadingGate()


def test_a_clean_observation_passes_whole_and_counts_nothing(gate):
    obs = observation(gate.lidar)
    readings = gate.read(obs, 0.7)
    np.testing.assert_array_equal(readings.fix, obs["gnss"][: GnssField.AGE].astype(float))
    assert readings.fresh and readings.compass == pytest.approx(0.4)
    np.testing.assert_array_equal(readings.yaw_rates, obs["imu"][:, 2].astype(float))
    assert [p.tolist() for p in readings.waypoints] == [[1.0, 2.0], [5.0, 2.0]]
    assert set(gate.rejected.values()) == {0}


def test_each_sensor_drop_is_counted_once_and_the_rest_passes(gate):
    obs = observation(gate.lidar)
    obs["compass"][0] = 7.0  # beyond ±π
    obs["odometry"][1] = math.nan
    obs["imu"][4] = 0.0  # free fall: not a reading
    obs["lidar"][:3] = (math.nan, -1.0, 0.0)
    obs["mission"][2] = 1.0e9
    readings = gate.read(obs, 0.7)
    assert readings.fix is not None and readings.compass is None
    rates = obs["imu"][:, 2].astype(float)
    fill = float(np.mean(np.delete(rates, 4)))
    np.testing.assert_array_equal(readings.yaw_rates, np.where(np.arange(10) == 4, fill, rates))
    assert np.all(readings.lidar[:3] == gate.lidar.range_max)
    assert [p.tolist() for p in readings.waypoints] == [[1.0, 2.0]]
    expected = {"gnss": 0, "compass": 1, "odometry": 1, "imu": 1, "lidar": 3, "mission": 1}
    assert {key: gate.rejected[key] for key in expected} == expected


@pytest.mark.parametrize(
    ("field", "value"),
    [(GnssField.EAST, 2.0e4), (GnssField.STD, -1.0), (GnssField.FIX, 1.5), (GnssField.AGE, -1)],
)
def test_a_fix_out_of_range_is_dropped_and_one_without_quality_is_absent(gate, field, value):
    obs = observation(gate.lidar)
    obs["gnss"][field] = value
    assert gate.read(obs, 0.0).fix is None and gate.rejected["gnss"] == 1
    obs = observation(gate.lidar)
    obs["gnss"][GnssField.FIX] = 0.0  # no fix: nothing to drop
    assert gate.read(obs, 0.0).fix is None and gate.rejected["gnss"] == 1


def test_odd_shapes_are_dropped_whole(gate):
    obs = observation(gate.lidar)
    obs["imu"] = np.zeros((10, 5))  # not gyro xyz and accel xyz
    obs["mission"] = np.zeros(3)
    readings = gate.read(obs, 0.7)
    np.testing.assert_array_equal(readings.yaw_rates, np.full(10, 0.7))
    assert readings.waypoints == []
    assert (gate.rejected["imu"], gate.rejected["mission"]) == (10, 2)


def test_the_latlon_layout_reads_its_local_fields(gate):
    obs = observation(gate.lidar)
    obs["gnss"] = np.concatenate([obs["gnss"], np.zeros(GNSS_LATLON_SIZE - len(obs["gnss"]))])
    assert gate.read(obs, 0.0).fix.tolist() == pytest.approx([3.0, -2.0, 0.02, 3.0])
