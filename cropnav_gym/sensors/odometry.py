"""Wheel encoders: measured wheel surface speeds.

They read the wheels, not the ground: a robot stuck against a stalk keeps reporting spinning
wheels, which is why the paper drives its MHE with commands rather than encoders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cropnav_gym.config import bounded, check_limits
from cropnav_gym.sensors.base import ReadingClock, ReadingRange, SenseContext, SensorSetup
from cropnav_gym.streams import split

__all__ = ["Odometry", "OdometrySensor", "OdometrySpec"]


@dataclass(frozen=True)
class OdometrySpec:
    """Parameters of the wheel encoders."""

    noise_std: float = bounded(0.01, 0.0, 10.0)  # [m/s] white noise per reading and wheel
    # [-] per-wheel constant scale error (tyre radius) per episode
    scale_error_std: float = bounded(0.01, 0.0, 1.0, high_open=True)
    # [Hz] readings per second (the caller schedules them)
    rate: float = bounded(50.0, 0.01, 1000.0)

    def __post_init__(self) -> None:
        check_limits(self)

    def build(self, setup: SensorSetup) -> OdometrySensor:
        """The env's encoders, whose full scale is twice the wheel-speed limit (room for a
        scale error and the motors' overshoot)."""
        return OdometrySensor(self, full_scale=2.0 * setup.wheel_speed_max)


class Odometry:
    """Wheel-speed encoders with a per-wheel scale error and white noise.

    Attributes:
        spec: The encoder parameters.
        scale: ``(2,)`` the episode's scale factors ``[left, right]`` [-] (ground truth).
    """

    def __init__(self, spec: OdometrySpec = OdometrySpec(), full_scale: float = math.inf) -> None:
        """Builds the encoders.

        Args:
            spec: The encoder parameters.
            full_scale: The largest speed the encoders report [m/s]; a reading beyond it
                saturates there, as a counter that overflows its sampling window would.
        """
        if not full_scale > 0.0:
            raise ValueError(f"Odometry full_scale must be > 0 m/s, got {full_scale}")
        self.spec = spec
        self.full_scale = float(full_scale)
        self.scale = np.ones(2)
        self._rng: np.random.Generator | None = None

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the scale errors, the
    #: noise.
    STREAMS = ("sensors.odometry.scale", "sensors.odometry.noise")

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode and draws the wheels' scale errors.

        Args:
            rng: The encoders' generator: one draw of it roots the streams of its processes
                (:attr:`STREAMS`); the noise draws two normals per reading.
        """
        scale, self._rng = split(rng, self.STREAMS)
        self.scale = 1.0 + self.spec.scale_error_std * scale.standard_normal(2)

    def measure(self, wheel_left: float, wheel_right: float) -> np.ndarray:
        """One encoder reading.

        Args:
            wheel_left: True left wheel surface speed [m/s].
            wheel_right: True right wheel surface speed [m/s].

        Returns:
            ``(2,)`` float32 measured wheel surface speeds ``[left, right]`` [m/s], saturated
            at ``±full_scale``.

        Raises:
            RuntimeError: If called before ``reset``.
        """
        if self._rng is None:
            raise RuntimeError("Odometry.measure called before Odometry.reset")
        std = self.spec.noise_std
        noise_left, noise_right = self._rng.standard_normal(2)
        scale_left, scale_right = self.scale
        top = self.full_scale
        # saturated in float64: float32 rounding is monotonic, so the float32 reading stays
        # within the float32 full scale
        left = min(max(scale_left * wheel_left + std * noise_left, -top), top)
        right = min(max(scale_right * wheel_right + std * noise_right, -top), top)
        return np.array((left, right), np.float32)


class OdometrySensor:
    """The :class:`Odometry` encoders as the env's sensor: the observation is the newest
    reading, ``(2,)`` float32 wheel surface speeds ``[left, right]`` [m/s].

    Attributes:
        spec: The encoder parameters.
        rate: Readings per second [Hz].
        model: The encoder model (its scale errors as ground truth).
    """

    def __init__(self, spec: OdometrySpec, full_scale: float) -> None:
        self.spec = spec
        self.rate = spec.rate
        self.model = Odometry(spec, full_scale=full_scale)
        self._clock = ReadingClock(spec.rate)
        self._speeds = np.zeros(2, np.float32)

    def reading_range(self) -> ReadingRange:
        top = self.model.full_scale
        return ReadingRange.uniform(-top, top, (2,))

    def reset(self, rng: np.random.Generator) -> None:
        self.model.reset(rng)
        self._clock.reset()

    def measure(self, context: SenseContext) -> None:
        if self._clock.newest(context.time) is not None:
            self._speeds = self.model.measure(*context.wheel_speeds)

    def observation(self) -> np.ndarray:
        return self._speeds.copy()
