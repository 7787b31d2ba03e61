"""Wheel odometry model: per-wheel scale error and white noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cropnav_gym.sensors import Odometry, OdometrySpec

SPEC = OdometrySpec()


def test_shape_and_dtype() -> None:
    odometry = Odometry()
    odometry.reset(np.random.default_rng(0))
    speeds = odometry.measure(0.5, -0.5)
    assert speeds.shape == (2,)
    assert speeds.dtype == np.float32


def test_noise_and_scale_error_statistics() -> None:
    odometry = Odometry()
    odometry.reset(np.random.default_rng(1))
    left, right = 0.8, -0.3
    speeds = np.array([odometry.measure(left, right) for _ in range(40_000)], dtype=np.float64)
    expected = odometry.scale * [left, right]
    np.testing.assert_allclose(speeds.mean(axis=0), expected, atol=4 * SPEC.noise_std / 200)
    np.testing.assert_allclose(speeds.std(axis=0), SPEC.noise_std, rtol=0.02)
    assert abs(np.corrcoef(speeds.T)[0, 1]) < 0.03


def test_wheels_standing_still_read_pure_noise() -> None:
    odometry = Odometry()
    odometry.reset(np.random.default_rng(2))
    speeds = np.array([odometry.measure(0.0, 0.0) for _ in range(20_000)], dtype=np.float64)
    np.testing.assert_allclose(speeds.mean(axis=0), 0.0, atol=4 * SPEC.noise_std / 140)


def test_scale_errors_are_drawn_per_episode_and_wheel() -> None:
    odometry = Odometry(OdometrySpec(noise_std=0.0))
    rng = np.random.default_rng(3)
    scales = []
    for _ in range(4000):
        odometry.reset(rng)
        measured = odometry.measure(1.0, 1.0).astype(np.float64)
        np.testing.assert_allclose(measured, odometry.scale, rtol=1e-7)
        scales.append(odometry.scale)
    scales = np.array(scales)
    atol = 4 * SPEC.scale_error_std / math.sqrt(4000)
    np.testing.assert_allclose(scales.mean(axis=0), 1.0, atol=atol)
    np.testing.assert_allclose(scales.std(axis=0), SPEC.scale_error_std, rtol=0.04)
    assert abs(np.corrcoef(scales.T)[0, 1]) < 0.05


def test_same_seed_gives_identical_readings() -> None:
    def readings(seed: int) -> np.ndarray:
        odometry = Odometry()
        odometry.reset(np.random.default_rng(seed))
        return np.array([odometry.measure(0.5, 0.6) for _ in range(10)])

    np.testing.assert_array_equal(readings(4), readings(4))
    assert not np.array_equal(readings(4), readings(5))


def test_measure_requires_reset() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        Odometry().measure(0.0, 0.0)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("noise_std", {"noise_std": -0.01}),
        ("scale_error_std", {"scale_error_std": -0.01}),
        ("scale_error_std", {"scale_error_std": 1.0}),
    ],
)
def test_spec_validation_names_the_field(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=field):
        OdometrySpec(**kwargs)
