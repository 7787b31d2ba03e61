"""The validity gate every reading passes before it reaches an estimator.

A reading is dropped when it is not finite, when it lies outside what the sensor can physically
report, or when it is an outlier against the stack's own prediction (a GNSS fix or a compass
heading too far from the EKF's estimate given their noise). Each drop is counted per sensor, so
the telemetry says what was thrown away; a dropped reading is never replaced by a guess here —
the estimators predict through it as through a missing reading.

The outlier tests compare a reading with a prediction, and a prediction can be wrong (the robot
was carried, or the estimate went astray). A sensor whose readings have been outliers at
``outlier_lockout`` consecutive epochs is believed again: :meth:`ReadingGate.outlier` then
accepts and says so, and the stack restarts its estimators from the readings.

The gate is one mechanism for every sensor: :meth:`ReadingGate.admit` takes the reading's values,
its physical range and, for the outlier test, a normalised innovation; the sensor-specific part
is only which range and which innovation (and, for a batch of IMU samples,
:meth:`ReadingGate.admit_imu`, which adds the free-fall test).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from cropnav_gym.config import check_range

__all__ = ["RANGE_SLACK", "SENSORS", "GateConfig", "ReadingGate"]

#: Every sensor key the gate counts: the observation's readings, and ``action`` for the final
#: guard on the stack's own command.
SENSORS = ("gnss", "compass", "imu", "lidar", "odometry", "mission", "action")

#: [-] float32 observations of a saturated reading can lie a rounding above the float64 limit
RANGE_SLACK = 1.0 + 1e-6


@dataclass(frozen=True)
class GateConfig:
    """Physical ranges of the readings and the outlier thresholds of the validity gate."""

    coordinate_max: float = 1.0e4  # [m] |east|, |north| of a fix or a waypoint
    gnss_std_max: float = 100.0  # [m] largest reported std a receiver gives
    # A fix farther from the EKF's position than max(gnss_gate_min, gnss_gate·σ) is an outlier,
    # σ² = (reported std)² + the EKF's position variance. The floor is wide because a receiver
    # under the canopy carries a slow bias its std does not report (≈ 1.5 m at 3σ).
    gnss_gate: float = 5.0  # [-] σ's
    gnss_gate_min: float = 3.0  # [m]
    # A compass heading (plus Δθ̂) farther from the EKF's heading than
    # max(compass_gate_min, compass_gate·σ) is an outlier, σ² = compass_std² + the EKF's
    # heading variance.
    compass_gate: float = 5.0  # [-] σ's
    compass_gate_min: float = 0.5  # [rad] ≈ 30°
    compass_std: float = 0.03  # [rad] the compass's noise as the gate assumes it
    gyro_range: float = math.radians(2000.0)  # [rad/s] the IMU's full scale
    accel_range: float = 16.0 * 9.81  # [m/s²] the IMU's full scale (±16 g)
    # A ground robot is never in free fall: a sample whose acceleration norm is below this is
    # not a reading (an all-zero IMU sample reads 0 where the vertical axis reads gravity).
    accel_norm_min: float = 0.5 * 9.81  # [m/s²]
    wheel_speed_range: float = 2.4  # [m/s] largest wheel speed the odometry reports
    # Consecutive outlier epochs of one sensor after which the prediction, not the sensor, is
    # taken to be wrong.
    outlier_lockout: int = 5  # [-] (1 s of 5 Hz fixes)

    def __post_init__(self) -> None:
        check_range("coordinate_max", self.coordinate_max, 1.0, 1.0e7)
        check_range("gnss_std_max", self.gnss_std_max, 0.0, 1.0e4, low_open=True)
        for name in ("gnss_gate", "compass_gate"):
            check_range(name, getattr(self, name), 1.0, 100.0)
        check_range("gnss_gate_min", self.gnss_gate_min, 0.0, 1.0e4, low_open=True)
        check_range("compass_gate_min", self.compass_gate_min, 0.0, math.pi, low_open=True)
        check_range("compass_std", self.compass_std, 0.0, math.pi, low_open=True)
        check_range("gyro_range", self.gyro_range, 0.0, 1.0e3, low_open=True)
        check_range("accel_range", self.accel_range, 0.0, 1.0e4, low_open=True)
        check_range("accel_norm_min", self.accel_norm_min, 0.0, self.accel_range)
        check_range("wheel_speed_range", self.wheel_speed_range, 0.0, 100.0, low_open=True)
        if isinstance(self.outlier_lockout, bool) or not isinstance(self.outlier_lockout, int):
            raise ValueError(f"outlier_lockout: must be an integer, got {self.outlier_lockout!r}")
        check_range("outlier_lockout", self.outlier_lockout, 1, 10_000)


@numba.njit(cache=True, nogil=True)
def _within_limit(values: np.ndarray, limit: float) -> bool:
    """``np.all(np.abs(values) <= limit)`` for one limit (False for NaN)."""
    for value in values:  # noqa: SIM110 (a plain loop compiles to a tight one)
        if not abs(value) <= limit:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _imu_good(
    samples: np.ndarray, gyro_limit: float, accel_limit: float, accel_norm_min: float
) -> np.ndarray:
    """Which ``(k, 6)`` IMU samples (gyro xyz, accel xyz) are readings: every value within its
    range, and an acceleration norm of at least ``accel_norm_min``."""
    good = np.empty(samples.shape[0], dtype=np.bool_)
    for i in range(samples.shape[0]):
        ok = True
        norm = 0.0
        for a in range(3):
            ok = ok and abs(samples[i, a]) <= gyro_limit and abs(samples[i, 3 + a]) <= accel_limit
            norm += samples[i, 3 + a] * samples[i, 3 + a]
        good[i] = ok and not math.sqrt(norm) < accel_norm_min
    return good


class ReadingGate:
    """Admits or drops readings, counting the drops per sensor.

    Attributes:
        config: The ranges and thresholds.
        rejected: Readings dropped per sensor since the gate was built (cumulative over
            episodes; :meth:`reset` keeps it). A LiDAR scan counts its dropped beams, an IMU
            batch its dropped samples, every other sensor its dropped readings.
    """

    def __init__(self, config: GateConfig | None = None) -> None:
        self.config = config or GateConfig()
        self.rejected: Counter[str] = Counter(dict.fromkeys(SENSORS, 0))
        self.reset()

    def reset(self) -> None:
        """Starts an episode: forgets the consecutive outliers (not the counts)."""
        self._outliers: Counter[str] = Counter()

    def admit(self, sensor: str, values: ArrayLike, limit: np.ndarray | float) -> bool:
        """Whether every value is finite and within ``±limit``; counts one drop if not.

        Args:
            sensor: The sensor's key in :data:`SENSORS`.
            values: The reading's values.
            limit: Their physical range, per value or for all.

        Returns:
            True when the reading may reach an estimator.
        """
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if isinstance(limit, float):  # every caller's case: compiled, no temporaries
            within = _within_limit(values, limit)
        else:
            within = bool(np.all(np.abs(values) <= limit))
        if within:  # False for NaN as well as for too large
            return True
        self.rejected[sensor] += 1
        return False

    def admit_imu(self, samples: np.ndarray) -> np.ndarray:
        """Sample by sample :meth:`admit` of a batch of IMU samples, counting each drop.

        A sample is dropped when a value is not finite or beyond the IMU's full scale
        (``gyro_range``, ``accel_range``) or when its acceleration norm is below
        ``accel_norm_min`` (a ground robot is never in free fall: an all-zero sample).

        Args:
            samples: ``(k, 6)`` gyro xyz [rad/s], accel xyz [m/s²].

        Returns:
            ``(k,)`` bool, True where a sample may reach an estimator.
        """
        cfg = self.config
        good = _imu_good(
            np.ascontiguousarray(samples, dtype=np.float64), cfg.gyro_range * RANGE_SLACK,
            cfg.accel_range * RANGE_SLACK, cfg.accel_norm_min,
        )  # fmt: skip
        self.rejected["imu"] += int(len(good) - np.count_nonzero(good))
        return good

    def outlier(self, sensor: str, distance: float) -> bool:
        """Whether a valid reading is an outlier, given its distance from the prediction in
        units of its gate (> 1: outside); counts the drop.

        Args:
            sensor: The sensor's key.
            distance: ``|innovation| / gate`` [-].

        Returns:
            True when the reading is to be dropped; False when it is inside the gate, or when
            this sensor has been an outlier at ``outlier_lockout`` consecutive epochs (see
            :meth:`locked_out`).
        """
        if distance <= 1.0:
            self._outliers[sensor] = 0
            return False
        self._outliers[sensor] += 1
        if self._outliers[sensor] > self.config.outlier_lockout:
            return False
        self.rejected[sensor] += 1
        return True

    def locked_out(self, sensor: str) -> bool:
        """Whether the last :meth:`outlier` call let a reading through only because the sensor
        disagreed with the prediction for too long (the prediction is then to be restarted)."""
        return self._outliers[sensor] > self.config.outlier_lockout

    def clear(self, sensor: str) -> None:
        """Forgets the consecutive outliers of a sensor (its prediction was restarted)."""
        self._outliers[sensor] = 0

    def gnss_distance(self, innovation: np.ndarray, std: float, variance: float) -> float:
        """A fix's distance from the EKF position in units of its gate.

        Args:
            innovation: ``(2,)`` fix minus the estimated position [m].
            std: The receiver's reported per-axis std [m].
            variance: The EKF's per-axis position variance (the larger) [m²].
        """
        cfg = self.config
        gate = max(cfg.gnss_gate_min, cfg.gnss_gate * math.sqrt(std * std + variance))
        return math.hypot(float(innovation[0]), float(innovation[1])) / gate

    def compass_distance(self, innovation: float, variance: float) -> float:
        """A compass heading's distance from the EKF heading in units of its gate.

        Args:
            innovation: Compass + Δθ̂ minus the estimated heading, wrapped [rad].
            variance: The EKF's heading variance [rad²].
        """
        cfg = self.config
        sigma = math.sqrt(cfg.compass_std**2 + variance)
        return abs(innovation) / max(cfg.compass_gate_min, cfg.compass_gate * sigma)
