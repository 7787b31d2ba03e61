"""The interface every sensor of the env implements, and the clock that schedules readings.

A sensor here is a model (its spec, ``reset(rng)`` and measurement methods on arrays, as in
each sensor's module) wrapped in :class:`Sensor`: what the env needs to carry it without
knowing which sensor it is — its rate, the range its readings saturate at (the env makes it
the observation space), ``reset(rng)``, ``measure(context)`` once per step and its newest
``observation()``. A spec that can :meth:`~SensorSpec.build` a sensor and a field of the
scenario's ``sensors`` holding it are all the env needs to observe a new sensor
(docs/sensors.md walks through one).

Nothing here imports Gymnasium or the env: a sensor declares its range as arrays, and the env
owns the spaces.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from cropnav_gym.geometry import StalkSet

__all__ = ["ReadingClock", "ReadingRange", "SenseContext", "Sensor", "SensorSetup", "SensorSpec"]


@dataclass(frozen=True)
class SensorSetup:
    """What a sensor may need to know of the robot and the simulation to be built."""

    control_period: float  # [s] the env's step: the time between two observations
    physics_rate: float  # [Hz] physics substeps (what an IMU samples)
    coord_range: float  # [m] the largest world coordinate an observation holds, per axis
    wheel_speed_max: float  # [m/s] the wheel-speed limit
    #: The field's geodetic frame, as (x, y) [m] → (latitude, longitude) [deg] WGS84; None
    #: where the field has none (a generated field without ``mission.origin``). A function,
    #: not the frame: the sensors need no geodesy library of their own.
    to_latlon: Callable[[float, float], tuple[float, float]] | None = None


@dataclass(frozen=True, eq=False)
class ReadingRange:
    """The range a sensor's observation lies in: its readings saturate at these bounds.

    Attributes:
        low: The least value of each element, float32, of the observation's shape.
        high: The greatest value of each element, float32, of the same shape.
    """

    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        if self.low.shape != self.high.shape:
            raise ValueError(f"ReadingRange: low {self.low.shape} and high {self.high.shape}")
        if self.low.dtype != np.float32 or self.high.dtype != np.float32:
            raise ValueError("ReadingRange: low and high must be float32 (as observations are)")

    @classmethod
    def uniform(cls, low: float, high: float, shape: tuple[int, ...]) -> ReadingRange:
        """The same bounds for every element of an observation of ``shape``."""
        return cls(np.full(shape, low, np.float32), np.full(shape, high, np.float32))


class SenseContext(NamedTuple):
    """The world as the sensors see it at the end of a step (or at the reset).

    Ground truth: each sensor takes what it measures and adds its own errors. A reading due
    since the previous step is taken at this pose, at its own time (exact when a sensor's
    period divides the control period, as for the defaults). A tuple, not a frozen
    dataclass: one is built every step, and a tuple is the cheaper to build.
    """

    time: float  # [s] simulated time now
    pose: tuple[float, float, float]  # true x, y [m] and heading [rad] of the body centre
    exposure: float  # [-] canopy exposure of the GNSS antenna, 0 open sky, 1 closed canopy
    clutter: float  # [-] leaf clutter seen by the LiDAR, in [0, 1]
    wheel_speeds: tuple[float, float]  # [m/s] true left and right wheel surface speeds
    #: (k,) true yaw rate [rad/s] at each physics substep of the step; None at the reset
    yaw_rates: np.ndarray | None
    #: (k, 2) true body-frame acceleration (forward, left) [m/s²] per substep; None at reset
    accels: np.ndarray | None
    #: ``stalks_near(radius, refresh)``: the stalks within ``radius`` [m] of the robot, nearest
    #: first; recomputed only when the robot has moved ``refresh`` [m] since the last query
    stalks_near: Callable[[float, float], StalkSet]


class Sensor(Protocol):
    """What the env needs of a sensor: built once from its spec, reset every episode."""

    spec: object  # the frozen parameters it was built from
    rate: float  # [Hz] how often it reads, on its own :class:`ReadingClock` in simulated time

    def reading_range(self) -> ReadingRange:
        """The bounds every observation lies in (the env's observation space)."""
        ...

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode: draws the episode's errors from ``rng``, the sensor's own
        generator (``sensors.<key>`` of :mod:`cropnav_gym.streams`): no other sensor or
        process draws from it, so what it draws moves nothing else of the episode. A sensor
        with several processes splits it into one stream each
        (:func:`cropnav_gym.streams.split`)."""
        ...

    def measure(self, context: SenseContext) -> None:
        """Takes every reading due by ``context.time`` since the last call (once per step, and
        once at the reset after :meth:`reset`)."""
        ...

    def observation(self) -> np.ndarray:
        """The newest reading, a float32 array inside :meth:`reading_range` that the caller
        owns (a copy: a sensor not due next step holds its reading)."""
        ...


class SensorSpec(Protocol):
    """A sensor's frozen parameters, which build the sensor; a field of the scenario's
    ``sensors`` holds one."""

    def build(self, setup: SensorSetup) -> Sensor:
        """The sensor these parameters describe."""
        ...


class ReadingClock:
    """When a sensor reads: at whole multiples of its period in simulated time, from 0.

    Whole multiples of the period, not a running sum, so that no drift builds up over
    hour-long episodes.
    """

    def __init__(self, rate: float) -> None:
        """Builds the clock.

        Args:
            rate: Readings per second [Hz].
        """
        self.period = 1.0 / rate  # [s]
        self._next = 0.0  # [s] when the next reading is due

    def reset(self) -> None:
        """Starts an episode: the first reading is due at time 0."""
        self._next = 0.0

    def newest(self, now: float) -> float | None:
        """The time [s] of the newest reading due by ``now``, or None when none is due since
        the last call; schedules the next one."""
        period = self.period
        if now < self._next - 1e-6 * period:
            return None
        self._next = (math.floor(now / period + 1e-6) + 1) * period
        return self._next - period

    def since_last(self, now: float) -> list[float]:
        """The times [s] of every reading due by ``now`` since the last call, oldest first
        (none when none is due); schedules the next one."""
        period = self.period
        first = self._next
        if now < first - 1e-6 * period:
            return []
        low, high = round(first / period), math.floor(now / period + 1e-6)
        self._next = (high + 1) * period
        return [k * period for k in range(low, high + 1)]
