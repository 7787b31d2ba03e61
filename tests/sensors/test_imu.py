"""IMU model: truth + per-episode bias + white noise, shapes and dtypes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cropnav_gym.sensors import Imu, ImuSpec
from cropnav_gym.streams import split

SPEC = ImuSpec()
NOISE_STD = np.repeat([SPEC.gyro_noise_std, SPEC.accel_noise_std], 3)
BIAS_STD = np.repeat([SPEC.gyro_bias_std, SPEC.accel_bias_std], 3)


def test_shape_and_dtype() -> None:
    imu = Imu()
    imu.reset(np.random.default_rng(0))
    samples = imu.measure(np.zeros(10), np.zeros((10, 2)))
    assert samples.shape == (10, 6)
    assert samples.dtype == np.float32
    assert imu.measure(np.zeros(0), np.zeros((0, 2))).shape == (0, 6)
    assert imu.bias.shape == (6,)


def test_samples_are_truth_plus_bias_plus_noise() -> None:
    imu = Imu()
    imu.reset(np.random.default_rng(1))
    n = 50_000
    rng = np.random.default_rng(2)
    yaw_rates = rng.uniform(-1.0, 1.0, n)
    accels = rng.uniform(-2.0, 2.0, (n, 2))
    samples = imu.measure(yaw_rates, accels).astype(np.float64)

    truth = np.zeros((n, 6))
    truth[:, 2] = yaw_rates
    truth[:, 3:5] = accels
    truth[:, 5] = SPEC.gravity
    error = samples - truth
    # float32 rounding of a ~10 m/s² value is ~5e-7, far below the tolerances.
    np.testing.assert_allclose(error.mean(axis=0), imu.bias, rtol=0, atol=4 * NOISE_STD.max() / 200)
    np.testing.assert_allclose(error.std(axis=0), NOISE_STD, rtol=0.02)
    assert samples[:, 5].mean() == pytest.approx(SPEC.gravity + imu.bias[5], abs=1e-3)
    # Axes are independent.
    correlation = np.corrcoef(error.T) - np.eye(6)
    assert np.abs(correlation).max() < 0.02


def test_biases_are_constant_within_an_episode() -> None:
    imu = Imu(ImuSpec(gyro_noise_std=0.0, accel_noise_std=0.0))
    imu.reset(np.random.default_rng(3))
    first = imu.measure(np.zeros(5), np.zeros((5, 2)))
    second = imu.measure(np.zeros(7), np.zeros((7, 2)))
    expected = (imu.bias + np.array([0, 0, 0, 0, 0, SPEC.gravity])).astype(np.float32)
    np.testing.assert_array_equal(first, np.broadcast_to(expected, (5, 6)))
    np.testing.assert_array_equal(second, np.broadcast_to(expected, (7, 6)))


def test_biases_are_drawn_per_episode_with_the_spec_std() -> None:
    imu = Imu()
    rng = np.random.default_rng(4)
    biases = []
    for _ in range(4000):
        imu.reset(rng)
        biases.append(imu.bias)
    biases = np.array(biases)
    np.testing.assert_allclose(biases.mean(axis=0), 0.0, atol=4 * BIAS_STD.max() / math.sqrt(4000))
    np.testing.assert_allclose(biases.std(axis=0), BIAS_STD, rtol=0.04)


def test_one_rng_call_per_measure() -> None:
    """Exactly k × 6 float32 normals are drawn from the noise stream: the samples are a direct
    draw's, two batches read as one batch of both sizes, and the biases come from a stream of
    their own."""
    imu = Imu()
    imu.reset(np.random.default_rng(5))
    first = imu.measure(np.zeros(9), np.zeros((9, 2)))
    second = imu.measure(np.zeros(4), np.zeros((4, 2)))
    bias, noise = split(np.random.default_rng(5), Imu.STREAMS)
    np.testing.assert_array_equal(imu.bias, BIAS_STD * bias.standard_normal(6))
    at_rest = imu.bias + np.array([0.0, 0.0, 0.0, 0.0, 0.0, SPEC.gravity])
    expected = at_rest + NOISE_STD * noise.standard_normal((9, 6), dtype=np.float32)
    np.testing.assert_allclose(first, expected, rtol=1e-6, atol=1e-6)
    whole = Imu()
    whole.reset(np.random.default_rng(5))
    np.testing.assert_array_equal(
        np.concatenate([first, second]), whole.measure(np.zeros(13), np.zeros((13, 2)))
    )


def test_same_seed_gives_identical_samples() -> None:
    def samples(seed: int) -> np.ndarray:
        imu = Imu()
        imu.reset(np.random.default_rng(seed))
        return imu.measure(np.linspace(0, 1, 10), np.ones((10, 2)))

    np.testing.assert_array_equal(samples(7), samples(7))
    assert not np.array_equal(samples(7), samples(8))


def test_measure_rejects_bad_calls() -> None:
    imu = Imu()
    with pytest.raises(RuntimeError, match="reset"):
        imu.measure(np.zeros(3), np.zeros((3, 2)))
    imu.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="accels"):
        imu.measure(np.zeros(3), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="yaw_rates"):
        imu.measure(np.zeros((3, 1)), np.zeros((3, 2)))


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("rate", {"rate": 0.0}),
        ("gyro_noise_std", {"gyro_noise_std": -0.001}),
        ("gyro_bias_std", {"gyro_bias_std": -1.0}),
        ("accel_noise_std", {"accel_noise_std": math.nan}),
        ("accel_bias_std", {"accel_bias_std": -0.02}),
        ("gravity", {"gravity": -9.81}),
    ],
)
def test_spec_validation_names_the_field(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=field):
        ImuSpec(**kwargs)


def test_readings_saturate_at_full_scale() -> None:
    imu = Imu(ImuSpec(gyro_range=1.0, accel_range=20.0))
    imu.reset(np.random.default_rng(0))
    samples = imu.measure(np.array([5.0, -5.0, 0.0]), np.array([[100.0, -100.0]] * 3))
    assert samples[0, 2] == pytest.approx(1.0) and samples[1, 2] == pytest.approx(-1.0)
    assert samples[0, 3] == pytest.approx(20.0) and samples[0, 4] == pytest.approx(-20.0)
    assert abs(samples[2, 2]) < 0.1
