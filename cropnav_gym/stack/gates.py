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
:meth:`ReadingGate.admit_imu`, which adds the free-fall test). :meth:`ReadingGate.read` applies
the same range checks to a whole observation in one compiled pass and returns its
:class:`Readings`, what may reach the estimators; the outlier checks against the prediction are
the localisation's (:class:`~cropnav_gym.stack.localisation.Localiser`), which holds the
prediction.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from cropnav_gym.config import check_range
from cropnav_gym.geometry import LidarGeometry
from cropnav_gym.readings import GNSS_LATLON_SIZE, GNSS_SIZE, GnssField

__all__ = [
    "GNSS_FRESH",
    "RANGE_SLACK",
    "SENSORS",
    "WAYPOINT_MATCH",
    "GateConfig",
    "ReadingGate",
    "Readings",
]

#: Every sensor key the gate counts: the observation's readings, and ``action`` for the final
#: guard on the stack's own command.
SENSORS = ("gnss", "compass", "imu", "lidar", "odometry", "mission", "action")

#: [-] float32 observations of a saturated reading can lie a rounding above the float64 limit
RANGE_SLACK = 1.0 + 1e-6
GNSS_FRESH = 0.05  # [s] a GNSS reading younger than this arrived during the last step
WAYPOINT_MATCH = 1e-3  # [m] an observed waypoint this close to a known one is that one
_NO_WAYPOINTS = np.zeros((0, 2))  # no known mission: every waypoint in range is taken
_VALID, _OUT_OF_RANGE, _UNKNOWN = 0, 1, 2  # a mission waypoint's verdict
_EAST, _NORTH, _STD_FIELD, _QUALITY, _AGE = (int(f) for f in GnssField)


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


@dataclass(frozen=True)
class Readings:
    """One observation's readings after the validity gate: what may reach the estimators."""

    # (east, north, std, fix quality) of a valid fix, indexed by GnssField; None without one
    fix: np.ndarray | None
    fresh: bool  # the fix arrived during the last step
    compass: float | None  # [rad] a valid heading reading, None if dropped
    yaw_rates: np.ndarray  # (k,) gyro yaw rates, dropped samples predicted through
    lidar: np.ndarray  # (n_beams,) ranges, invalid beams as no return (range_max)
    waypoints: list[np.ndarray]  # the observation's valid waypoints


@numba.njit(cache=True, nogil=True)
def _all_between(values: np.ndarray, low: float, high: float) -> bool:
    """Whether every value lies in ``[low, high]`` (False for NaN)."""
    for value in values:  # noqa: SIM110 (a plain loop compiles to a tight one)
        if not (value >= low and value <= high):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _mission_verdicts(values: np.ndarray, limit: float, known: np.ndarray) -> np.ndarray:
    """The verdict on each of the observation's two waypoints ``values`` (x0, y0, x1, y1):
    out of range (not finite or beyond ``±limit``), not one of the ``known`` waypoints (when
    any are known), or valid. Compiled: it runs every step."""
    verdicts = np.zeros(2, dtype=np.int64)
    for i in range(2):
        x, y = values[2 * i], values[2 * i + 1]
        if not (abs(x) <= limit and abs(y) <= limit):
            verdicts[i] = _OUT_OF_RANGE
            continue
        if known.shape[0] == 0:
            continue
        verdicts[i] = _UNKNOWN
        for k in range(known.shape[0]):
            if math.hypot(known[k, 0] - x, known[k, 1] - y) < WAYPOINT_MATCH:
                verdicts[i] = _VALID
                break
    return verdicts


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


# where _read_verdicts writes each sensor's verdict, and the range limits it reads
_GNSS, _COMPASS, _ODOMETRY, _IMU, _LIDAR, _WAYPOINT_0, _WAYPOINT_1, _MISSION = range(8)
_COORDINATE, _STD, _HEADING, _WHEEL, _GYRO, _ACCEL, _ACCEL_NORM, _RANGE_LOW, _RANGE_HIGH = range(9)
_ACCEPTED, _DROPPED, _ABSENT = 0, 1, 2  # a reading's verdict: absent ones are not counted


@numba.njit(cache=True, nogil=True)
def _read_verdicts(
    gnss: np.ndarray,
    heading: np.ndarray,
    odometry: np.ndarray,
    samples: np.ndarray,
    ranges: np.ndarray,
    waypoints: np.ndarray,
    known: np.ndarray,
    limits: np.ndarray,
    verdicts: np.ndarray,
    good: np.ndarray,
) -> bool:
    """The range checks of a whole observation (:meth:`ReadingGate.read`) in one pass.

    Writes each sensor's verdict into ``verdicts`` (indexed ``_GNSS`` … ``_MISSION``) and
    which IMU samples are readings into ``good``; returns whether anything was dropped.
    The GNSS verdict is ``_ACCEPTED`` for a valid fix, ``_DROPPED`` for an out-of-range
    position or status, ``_ABSENT`` for no fix; the IMU's is its count of dropped samples
    (every sample when ``samples`` has not six columns); the LiDAR's whether a beam is out of
    range; the waypoints' those of :func:`_mission_verdicts` (``_MISSION`` set: not four
    values, both dropped)."""
    verdicts[:] = _ACCEPTED
    if gnss.shape[0] != GNSS_SIZE:
        verdicts[_GNSS] = _ABSENT
    else:
        coordinate = limits[_COORDINATE]
        std, quality, age = gnss[_STD_FIELD], gnss[_QUALITY], gnss[_AGE]
        position = _all_between(gnss[_EAST : _NORTH + 1], -coordinate, coordinate)
        # a std, quality and age a receiver can report
        status = (
            0.0 <= std <= limits[_STD]
            and (quality == 0.0 or quality == 1.0 or quality == 2.0 or quality == 3.0)  # none … RTK
            and 0.0 <= age < math.inf
        )
        if not (position and status):
            verdicts[_GNSS] = _DROPPED
        elif not quality > 0:
            verdicts[_GNSS] = _ABSENT
    if heading.shape[0] != 1:
        verdicts[_COMPASS] = _ABSENT
    elif not _all_between(heading, -limits[_HEADING], limits[_HEADING]):
        verdicts[_COMPASS] = _DROPPED
    if not _all_between(odometry, -limits[_WHEEL], limits[_WHEEL]):
        verdicts[_ODOMETRY] = _DROPPED
    if samples.shape[1] == 6:
        good[:] = _imu_good(samples, limits[_GYRO], limits[_ACCEL], limits[_ACCEL_NORM])
    else:  # not gyro xyz and accel xyz: no sample is a reading
        good[:] = False
    for ok in good:
        if not ok:
            verdicts[_IMU] += 1
    if not _all_between(ranges, limits[_RANGE_LOW], limits[_RANGE_HIGH]):
        verdicts[_LIDAR] = _DROPPED
    if waypoints.shape[0] != 4:
        verdicts[_MISSION] = _DROPPED
    else:
        verdicts[_WAYPOINT_0 : _WAYPOINT_1 + 1] = _mission_verdicts(
            waypoints, limits[_COORDINATE], known
        )
    dropped = verdicts[_GNSS] == _DROPPED or verdicts[_COMPASS] == _DROPPED
    dropped = dropped or verdicts[_ODOMETRY] != 0 or verdicts[_IMU] != 0
    dropped = dropped or verdicts[_LIDAR] != 0 or verdicts[_MISSION] != 0
    return dropped or verdicts[_WAYPOINT_0] != _VALID or verdicts[_WAYPOINT_1] != _VALID


class ReadingGate:
    """Admits or drops readings, counting the drops per sensor.

    Args:
        config: The ranges and thresholds.
        lidar: The LiDAR's beams, whose range limits a scan's beams are checked against.

    Attributes:
        config: The ranges and thresholds.
        rejected: Readings dropped per sensor since the gate was built (cumulative over
            episodes; :meth:`reset` keeps it). A LiDAR scan counts its dropped beams, an IMU
            batch its dropped samples, every other sensor its dropped readings.
    """

    def __init__(
        self, config: GateConfig | None = None, lidar: LidarGeometry | None = None
    ) -> None:
        self.config = config or GateConfig()
        self.lidar = lidar or LidarGeometry()
        self.rejected: Counter[str] = Counter(dict.fromkeys(SENSORS, 0))
        cfg, spec = self.config, self.lidar
        limits = np.empty(9)
        limits[_COORDINATE], limits[_STD] = cfg.coordinate_max, cfg.gnss_std_max
        limits[_HEADING] = math.pi * RANGE_SLACK
        limits[_WHEEL] = cfg.wheel_speed_range * RANGE_SLACK
        limits[_GYRO], limits[_ACCEL] = cfg.gyro_range * RANGE_SLACK, cfg.accel_range * RANGE_SLACK
        limits[_ACCEL_NORM] = cfg.accel_norm_min
        limits[_RANGE_LOW] = spec.range_min / RANGE_SLACK
        limits[_RANGE_HIGH] = spec.range_max * RANGE_SLACK
        self._limits = limits  # what _read_verdicts checks against, indexed _COORDINATE …
        self._verdicts = np.zeros(8, dtype=np.int64)  # the last observation's, _GNSS …
        self.reset()

    def reset(self, mission: np.ndarray | None = None) -> None:
        """Starts an episode: forgets the consecutive outliers (not the counts).

        Args:
            mission: ``(k, 2)`` the episode's waypoints when known (the env's reset ``info``):
                an observed waypoint that is not one of them is dropped. None: every waypoint
                in range is taken.
        """
        self._outliers: Counter[str] = Counter()
        self._mission = _NO_WAYPOINTS if mission is None else mission

    def read(self, obs: dict[str, np.ndarray], predicted_yaw_rate: float) -> Readings:
        """The observation's readings through the range checks (the outlier checks against the
        prediction are the localisation's); each drop is counted.

        Args:
            obs: One (unbatched) observation of the env.
            predicted_yaw_rate: [rad/s] the model's ν̂·ω, which an IMU batch without a valid
                sample is filled with (the EKF then predicts as without a gyro).

        Returns:
            What may reach the estimators: a fix only when valid, the compass only when in
            range, the yaw rates with dropped samples filled, the scan with invalid beams as no
            return, and the valid waypoints.
        """
        gnss = np.asarray(obs["gnss"], dtype=np.float64).reshape(-1)
        # the local fields come first in both layouts; the stack navigates in local metres
        if gnss.shape == (GNSS_LATLON_SIZE,):
            gnss = gnss[:GNSS_SIZE]
        heading = np.asarray(obs["compass"], dtype=np.float64).reshape(-1)[:1]
        odometry = np.asarray(obs["odometry"], dtype=np.float64).reshape(-1)
        samples = np.asarray(obs["imu"], dtype=np.float64)
        samples = samples.reshape(len(samples), -1) if samples.ndim else samples.reshape(1, 1)
        samples = np.ascontiguousarray(samples)
        ranges = np.asarray(obs["lidar"], dtype=np.float64).reshape(-1)
        mission = np.asarray(obs["mission"], dtype=np.float64).reshape(-1)
        verdicts, good = self._verdicts, np.empty(len(samples), dtype=np.bool_)
        if _read_verdicts(
            gnss, heading, odometry, samples, ranges, mission, self._mission, self._limits,
            verdicts, good,
        ):  # fmt: skip
            self._count(verdicts)
        fix = gnss[: GnssField.AGE].copy() if verdicts[_GNSS] == _ACCEPTED else None
        return Readings(
            fix=fix,
            fresh=fix is not None and gnss[GnssField.AGE] < GNSS_FRESH,
            compass=float(heading[0]) if verdicts[_COMPASS] == _ACCEPTED else None,
            yaw_rates=self._yaw_rates(samples, good, int(verdicts[_IMU]), predicted_yaw_rate),
            lidar=ranges if verdicts[_LIDAR] == _ACCEPTED else self._scan(ranges),
            waypoints=self._waypoints(mission, verdicts),
        )

    def _count(self, verdicts: np.ndarray) -> None:
        """Counts the drops of :func:`_read_verdicts` but the LiDAR's (:meth:`_scan` counts its
        beams)."""
        rejected = self.rejected
        for sensor, index in (("gnss", _GNSS), ("compass", _COMPASS), ("odometry", _ODOMETRY)):
            if verdicts[index] == _DROPPED:
                rejected[sensor] += 1
        rejected["imu"] += int(verdicts[_IMU])
        if verdicts[_MISSION]:
            rejected["mission"] += 2  # not two waypoints' values: both dropped
        else:
            rejected["mission"] += int(np.count_nonzero(verdicts[_WAYPOINT_0 : _WAYPOINT_1 + 1]))

    @staticmethod
    def _yaw_rates(
        samples: np.ndarray, good: np.ndarray, dropped: int, predicted: float
    ) -> np.ndarray:
        """The batch's yaw rates, a dropped sample replaced by the mean of the valid ones, or by
        the ``predicted`` rate when none is."""
        if not dropped:
            return samples[:, 2]
        if dropped == len(samples):
            return np.full(len(samples), predicted)
        rates = samples[:, 2]
        return np.where(good, rates, float(np.mean(rates[good])))

    def _scan(self, ranges: np.ndarray) -> np.ndarray:
        """The scan with every invalid beam (non-finite, below range_min, beyond range_max) as
        no return."""
        low, high = self._limits[_RANGE_LOW], self._limits[_RANGE_HIGH]
        with np.errstate(invalid="ignore"):
            valid = (ranges >= low) & (ranges <= high)
        self.rejected["lidar"] += int(len(valid) - np.count_nonzero(valid))
        return np.where(valid, ranges, self.lidar.range_max)

    @staticmethod
    def _waypoints(mission: np.ndarray, verdicts: np.ndarray) -> list[np.ndarray]:
        """The observation's valid waypoints: finite, in range and, when the mission is known,
        one of its waypoints."""
        if verdicts[_MISSION]:
            return []
        return [
            mission[2 * i : 2 * i + 2].copy()
            for i in range(2)
            if verdicts[_WAYPOINT_0 + i] == _VALID
        ]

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
            within = _all_between(values, -limit, limit)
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

    def gnss_distance(
        self, innovation: tuple[float, float] | np.ndarray, std: float, variance: float
    ) -> float:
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
