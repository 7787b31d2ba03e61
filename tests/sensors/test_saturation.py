"""Every sensor saturates at its range, as a real one does (closed-form cases)."""

import math

import numpy as np
import pytest

from cropnav_gym.config import FieldError
from cropnav_gym.sensors import (
    Compass,
    CompassSpec,
    Gnss,
    GnssSpec,
    Imu,
    ImuSpec,
    Odometry,
    OdometrySpec,
)
from cropnav_gym.streams import split


def test_odometry_saturates_at_its_full_scale():
    odometry = Odometry(OdometrySpec(noise_std=0.0, scale_error_std=0.0), full_scale=1.5)
    odometry.reset(np.random.default_rng(0))
    np.testing.assert_array_equal(odometry.measure(3.0, -3.0), [1.5, -1.5])
    np.testing.assert_array_equal(odometry.measure(0.5, -1.25), [0.5, -1.25])


def test_odometry_noise_draws_as_before_saturation():
    # the same streams give scale · speed + std · z, z the noise stream's normals
    spec = OdometrySpec(noise_std=0.1, scale_error_std=0.05)
    odometry = Odometry(spec)
    odometry.reset(np.random.default_rng(3))
    scale_rng, noise_rng = split(np.random.default_rng(3), Odometry.STREAMS)
    scale = 1.0 + 0.05 * scale_rng.standard_normal(2)
    expected = scale * np.array([0.4, 0.6]) + 0.1 * noise_rng.standard_normal(2)
    np.testing.assert_array_equal(odometry.measure(0.4, 0.6), expected.astype(np.float32))


def test_gnss_saturates_its_position_and_reported_std():
    # the declared extremes under a closed canopy: a single-point solution of σ 100 m with a
    # 100 m bias, reported 10x pessimistic: a true std over 100 m, reported std above 1 km
    spec = GnssSpec(
        rtk_std=10.0,
        float_std=10.0,
        single_std=100.0,
        bias_std=100.0,
        reported_std_optimism=10.0,
        dropout_prob=0.0,
    )
    gnss = Gnss(spec, coord_range=50.0)
    gnss.reset(np.random.default_rng(0))
    readings = [gnss.measure(0.2 * k, (45.0, -45.0), 1.0) for k in range(1, 200)]
    east = np.array([r.east for r in readings])
    north = np.array([r.north for r in readings])
    assert east.max() == 50.0 and north.min() == -50.0  # σ ≥ 10 m, 5 m from the range
    assert np.abs(east).max() <= 50.0 and np.abs(north).max() <= 50.0
    assert {r.std for r in readings} == {Gnss.STD_MAX}


def test_imu_at_rest_saturates_gravity():
    imu = Imu(ImuSpec(accel_range=5.0))
    rest = imu.at_rest(3)
    assert rest.dtype == np.float32
    np.testing.assert_array_equal(rest, [[0, 0, 0, 0, 0, 5.0]] * 3)
    np.testing.assert_array_equal(Imu().at_rest(1)[0, 5], np.float32(9.81))


@pytest.mark.parametrize("noise_std", [math.pi, 3.0])
def test_compass_reads_an_angle_whatever_its_noise(noise_std):
    compass = Compass(CompassSpec(noise_std=noise_std))
    compass.reset(np.random.default_rng(0))
    readings = np.array([compass.measure(0.3) for _ in range(2000)])
    assert np.isfinite(readings).all()
    assert readings.min() >= -math.pi and readings.max() < math.pi
    # a wrapped normal's mean resultant length is exp(-σ²/2) (< 0.012 here), and a sample of
    # n readings adds about 1 / sqrt(n) (0.022) to it
    assert abs(np.mean(np.exp(1j * readings))) < math.exp(-(noise_std**2) / 2) + 0.07


def test_compass_noise_beyond_its_declared_limit_is_refused():
    with pytest.raises(FieldError, match=r"noise_std: must be in \[0.0, 3.14159\]"):
        CompassSpec(noise_std=math.pi * 1.01)
