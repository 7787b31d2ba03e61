"""Planar 6-axis IMU: gyro and accelerometer with per-episode biases and white noise.

The robot moves in the plane, so the roll and pitch rates are pure error and the vertical
accelerometer reads gravity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from cropnav_gym.config import bounded, check_limits
from cropnav_gym.sensors.base import ReadingRange, SenseContext, SensorSetup
from cropnav_gym.streams import split

__all__ = ["Imu", "ImuSensor", "ImuSpec"]


@numba.njit(cache=True, nogil=True)
def _add_truth(
    samples: np.ndarray,
    noise_std: np.ndarray,
    offset: np.ndarray,
    yaw_rates: np.ndarray,
    accels: np.ndarray,
    full_scale: np.ndarray,
) -> None:
    """Turn ``samples`` (standard normals, in place) into truth + offset + noise_std · samples,
    saturated at ±full_scale."""
    for i in range(samples.shape[0]):
        for j in range(6):
            samples[i, j] = offset[j] + noise_std[j] * samples[i, j]
        samples[i, 2] += yaw_rates[i]
        samples[i, 3] += accels[i, 0]
        samples[i, 4] += accels[i, 1]
        for j in range(6):
            samples[i, j] = min(max(samples[i, j], -full_scale[j]), full_scale[j])


@dataclass(frozen=True)
class ImuSpec:
    """Parameters of the IMU."""

    # [Hz] sample rate (the caller schedules samples)
    rate: float = bounded(100.0, 0.01, 2000.0)
    gyro_noise_std: float = bounded(0.005, 0.0, 10.0)  # [rad/s] white noise per sample
    # [rad/s] per-axis constant bias drawn per episode
    gyro_bias_std: float = bounded(0.002, 0.0, 10.0)
    accel_noise_std: float = bounded(0.05, 0.0, 100.0)  # [m/s²] white noise per sample
    # [m/s²] per-axis constant bias drawn per episode
    accel_bias_std: float = bounded(0.02, 0.0, 100.0)
    gravity: float = bounded(9.81, 0.0, 100.0)  # [m/s²] what the vertical axis reads at rest
    # [rad/s] full scale: readings saturate here
    gyro_range: float = bounded(math.radians(2000.0), 0.1, 100.0)
    # [m/s²] full scale (±16 g)
    accel_range: float = bounded(16.0 * 9.81, 1.0, 1000.0)

    def __post_init__(self) -> None:
        check_limits(self)

    def build(self, setup: SensorSetup) -> ImuSensor:
        """The env's IMU, sampling the physics substeps (:class:`ImuSensor`)."""
        return ImuSensor(self, setup)


class Imu:
    """IMU whose samples are truth + episode bias + white noise.

    Attributes:
        spec: The IMU parameters.
        bias: ``(6,)`` the episode's biases ``[gx, gy, gz, ax, ay, az]`` [rad/s, m/s²].
    """

    def __init__(self, spec: ImuSpec = ImuSpec()) -> None:
        """Builds the IMU.

        Args:
            spec: The IMU parameters.
        """
        self.spec = spec
        self._noise_std32 = np.repeat([spec.gyro_noise_std, spec.accel_noise_std], 3).astype(
            np.float32
        )
        self._bias_std = np.repeat([spec.gyro_bias_std, spec.accel_bias_std], 3)
        #: (6,) float32 saturation of each axis [rad/s, m/s²]
        self.full_scale = np.repeat([spec.gyro_range, spec.accel_range], 3).astype(np.float32)
        self.bias = np.zeros(6)
        self._offset = self._truth_offset()
        self._rng: np.random.Generator | None = None

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the biases, the noise.
    STREAMS = ("sensors.imu.bias", "sensors.imu.noise")

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode and draws its biases.

        Args:
            rng: The IMU's generator: one draw of it roots the streams of its processes
                (:attr:`STREAMS`); the noise draws six normals per sample.
        """
        bias, self._rng = split(rng, self.STREAMS)
        self.bias = self._bias_std * bias.standard_normal(6)
        self._offset = self._truth_offset()

    def _truth_offset(self) -> np.ndarray:
        """What every sample reads at rest, level: the biases plus gravity on az."""
        offset = self.bias.copy()
        offset[5] += self.spec.gravity
        return offset.astype(np.float32)

    def at_rest(self, k: int) -> np.ndarray:
        """What ``k`` noise-free samples of a level IMU at rest read, before any measurement.

        Returns:
            ``(k, 6)`` float32 rows, zero but ``az = +gravity``, saturated at the full scale as
            every sample is.
        """
        samples = np.zeros((k, 6), np.float32)
        samples[:, 5] = min(self.spec.gravity, float(self.full_scale[5]))
        return samples

    def measure(self, yaw_rates: np.ndarray, accels: np.ndarray) -> np.ndarray:
        """A batch of IMU samples.

        Args:
            yaw_rates: ``(k,)`` true yaw rate per sample [rad/s].
            accels: ``(k, 2)`` true body-frame acceleration (forward, left) per sample [m/s²].

        Returns:
            ``(k, 6)`` float32 rows ``[gx, gy, gz, ax, ay, az]`` [rad/s, m/s²]: truth (zero roll
            and pitch rates, ``az = +gravity``) + bias + white noise.

        Raises:
            RuntimeError: If called before ``reset``.
            ValueError: If the input shapes do not match.
        """
        if self._rng is None:
            raise RuntimeError("Imu.measure called before Imu.reset")
        k = np.shape(yaw_rates)[0] if np.ndim(yaw_rates) == 1 else -1
        if k < 0 or np.shape(accels) != (k, 2):
            raise ValueError(
                f"Imu.measure expects yaw_rates (k,) and accels (k, 2), got "
                f"{np.shape(yaw_rates)} and {np.shape(accels)}"
            )
        samples = self._rng.standard_normal((k, 6), dtype=np.float32)
        _add_truth(samples, self._noise_std32, self._offset, yaw_rates, accels, self.full_scale)
        return samples


class ImuSensor:
    """The :class:`Imu` as the env's sensor: it samples every ``physics_rate / rate``-th
    physics substep, and the observation is the ``(k, 6)`` float32 samples of the last step
    (gyro xyz [rad/s], accel xyz [m/s²]); at the reset, ``k`` samples of a level IMU at rest.

    Attributes:
        spec: The IMU parameters.
        rate: Samples per second [Hz].
        model: The IMU model (its biases as ground truth).
        every: The IMU samples every ``every``-th physics substep.
        samples: The samples per step, ``k``.
    """

    def __init__(self, spec: ImuSpec, setup: SensorSetup) -> None:
        self.spec = spec
        self.rate = spec.rate
        self.model = Imu(spec)
        self.every = round(setup.physics_rate / spec.rate)
        self.samples = round(setup.control_period * setup.physics_rate) // self.every
        self._batch = self.model.at_rest(self.samples)

    def reading_range(self) -> ReadingRange:
        high = np.tile(self.model.full_scale, (self.samples, 1))
        return ReadingRange(-high, high)

    def reset(self, rng: np.random.Generator) -> None:
        self.model.reset(rng)

    def measure(self, context: SenseContext) -> None:
        yaw_rates, accels, every = context.yaw_rates, context.accels, self.every
        if yaw_rates is None or accels is None:
            self._batch = self.model.at_rest(self.samples)
        elif every == 1:
            self._batch = self.model.measure(yaw_rates, accels)
        else:
            self._batch = self.model.measure(
                yaw_rates[every - 1 :: every], accels[every - 1 :: every]
            )

    def observation(self) -> np.ndarray:
        return self._batch.copy()
