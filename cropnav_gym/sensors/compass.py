"""Magnetic compass with a per-episode constant heading offset.

The offset stands for the mounting error and local magnetic disturbance that the paper's MHE
estimates as the parameter Δθ: its measurement model is ``θ_k − (z_θ + Δθ)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cropnav_gym.config import bounded, check_limits
from cropnav_gym.geometry import wrap_angle
from cropnav_gym.sensors.base import ReadingClock, ReadingRange, SenseContext, SensorSetup
from cropnav_gym.streams import split

__all__ = ["Compass", "CompassSensor", "CompassSpec", "wrap_angle"]

#: [rad] Noise beyond this std is drawn at this std: a wrapped normal of std σ ≥ 10 rad is
#: uniform on the circle to within exp(−σ²/2) < 1e-21, so a larger σ changes no reading's
#: distribution, while σ·z overflows to inf for σ near the float maximum.
_WRAPPED_NOISE_STD_MAX = 10.0


@dataclass(frozen=True)
class CompassSpec:
    """Parameters of the compass."""

    # [Hz] reading rate (the caller schedules readings)
    rate: float = bounded(20.0, 0.01, 1000.0)
    # [rad] offset Δθ is uniform in [-max, max]
    offset_max: float = bounded(math.radians(20.0), 0.0, math.pi)
    noise_std: float = bounded(math.radians(1.0), 0.0, math.pi)  # [rad] white heading noise

    def __post_init__(self) -> None:
        check_limits(self)

    def build(self, setup: SensorSetup) -> CompassSensor:
        """The env's compass (:class:`~cropnav_gym.sensors.base.SensorSpec`)."""
        return CompassSensor(self)


class Compass:
    """Compass that reads the heading minus a constant offset, plus noise.

    Attributes:
        spec: The compass parameters.
        offset: The episode's offset Δθ [rad] (ground truth): ``heading ≈ reading + offset``.
    """

    def __init__(self, spec: CompassSpec = CompassSpec()) -> None:
        """Builds the compass.

        Args:
            spec: The compass parameters.
        """
        self.spec = spec
        self._noise_std = min(spec.noise_std, _WRAPPED_NOISE_STD_MAX)
        self.offset = 0.0
        self._rng: np.random.Generator | None = None

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the offset, the noise.
    STREAMS = ("sensors.compass.offset", "sensors.compass.noise")

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode and draws its offset.

        Args:
            rng: The compass's generator: one draw of it roots the streams of its processes
                (:attr:`STREAMS`); the noise draws one normal per reading.
        """
        offset, self._rng = split(rng, self.STREAMS)
        self.offset = float(offset.uniform(-self.spec.offset_max, self.spec.offset_max))

    def measure(self, heading: float) -> float:
        """One compass reading.

        Args:
            heading: True heading θ [rad].

        Returns:
            ``wrap_angle(heading - offset + noise)`` [rad], in ``[-pi, pi)``.

        Raises:
            RuntimeError: If called before ``reset``.
        """
        if self._rng is None:
            raise RuntimeError("Compass.measure called before Compass.reset")
        noise = self._noise_std * self._rng.standard_normal()
        return wrap_angle(float(heading) - self.offset + noise)


class CompassSensor:
    """The :class:`Compass` as the env's sensor: the observation is the newest heading
    reading, ``(1,)`` float32 [rad] in ``[-pi, pi]``.

    Attributes:
        spec: The compass parameters.
        rate: Readings per second [Hz].
        model: The compass model (its offset Δθ as ground truth).
    """

    def __init__(self, spec: CompassSpec) -> None:
        self.spec = spec
        self.rate = spec.rate
        self.model = Compass(spec)
        self._clock = ReadingClock(spec.rate)
        self._heading = 0.0

    def reading_range(self) -> ReadingRange:
        return ReadingRange.uniform(-math.pi, math.pi, (1,))

    def reset(self, rng: np.random.Generator) -> None:
        self.model.reset(rng)
        self._clock.reset()

    def measure(self, context: SenseContext) -> None:
        if self._clock.newest(context.time) is not None:
            self._heading = self.model.measure(context.pose[2])

    def observation(self) -> np.ndarray:
        return np.array([self._heading], np.float32)
