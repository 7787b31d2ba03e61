"""GNSS receiver: RTK in the open, slow multipath bias and degraded fixes under a canopy.

The slow bias, not the white noise, is what matters for row navigation: it drifts over tens of
seconds and pushes a GNSS-only robot into one side of the lane (paper Fig. 5).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from cropnav_gym.config import FieldError, Ref, bounded, check_limits
from cropnav_gym.readings import GNSS_LATLON_SIZE, GNSS_SIZE, GnssField, GnssGeoField
from cropnav_gym.sensors.base import ReadingClock, ReadingRange, SenseContext, SensorSetup
from cropnav_gym.streams import split

__all__ = [
    "FIX_FLOAT",
    "FIX_NONE",
    "FIX_RTK",
    "FIX_SINGLE",
    "GNSS_AGE_MAX",
    "Gnss",
    "GnssReading",
    "GnssSensor",
    "GnssSpec",
]

FIX_NONE, FIX_SINGLE, FIX_FLOAT, FIX_RTK = 0, 1, 2, 3
GNSS_AGE_MAX = 1.0e5  # [s] the age of a GNSS fix saturates here (no fix yet reads this)
# GnssField's indices as plain ints for the env's every step: numpy indexes with an IntEnum
# member at twice an int's cost
_EAST, _NORTH, _STD = int(GnssField.EAST), int(GnssField.NORTH), int(GnssField.STD)
_FIX, _AGE = int(GnssField.FIX), int(GnssField.AGE)
_LAT, _LAT_REST = int(GnssGeoField.LAT), int(GnssGeoField.LAT_REST)
_LON, _LON_REST = int(GnssGeoField.LON), int(GnssGeoField.LON_REST)
#: [deg] Bound of the rest of a latitude or longitude split into two float32s: half a float32
#: step at 180° is 7.6e-6°.
_REST_MAX = 1.0e-5


@dataclass(frozen=True)
class GnssSpec:
    """Parameters of the GNSS receiver."""

    # [Hz] solution rate (the caller schedules epochs)
    rate: float = bounded(5.0, 0.01, 1000.0)
    rtk_std: float = bounded(0.02, 0.0, 10.0)  # [m] per-axis white noise with an RTK fix (open sky)
    float_std: float = bounded(0.12, 0.0, 10.0)  # [m] per-axis white noise, float solution
    single_std: float = bounded(0.6, 0.0, 100.0)  # [m] per-axis white noise, single-point solution
    # [m] per-axis stationary std of the multipath bias at exposure 1
    bias_std: float = bounded(0.5, 0.0, 100.0)
    # [s] Gauss–Markov correlation time, drawn per episode in [min, max]
    bias_tau_min: float = bounded(30.0, 0.0, 1e4, low_open=True)
    bias_tau_max: float = bounded(60.0, Ref("bias_tau_min"), 1e4)  # [s]
    # [-] probability that an epoch has no solution, at exposure 1
    dropout_prob: float = bounded(0.05, 0.0, 1.0)
    # [-] reported std = optimism × the true error std
    reported_std_optimism: float = bounded(0.35, 0.0, 10.0, low_open=True)
    # what a solution reports: local: east, north [m] (the observation's 5 fields); latlon:
    # those, then latitude and longitude [deg] WGS84 (readings.GnssGeoField), which need the
    # field's geodetic origin (a planting map, a waypoint file or mission.origin)
    report: Literal["local", "latlon"] = "local"

    def __post_init__(self) -> None:
        check_limits(self)

    def build(self, setup: SensorSetup) -> GnssSensor:
        """The env's receiver, reporting within the observation's coordinate range (and in
        latitude/longitude through ``setup.to_latlon`` when ``report`` is latlon).

        Raises:
            FieldError: keyed ``report``: latlon on a field without a geodetic frame.
        """
        if self.report == "latlon":
            if setup.to_latlon is None:
                raise FieldError(
                    "report",
                    "latlon needs the field's geodetic origin: a planting map, a waypoint file "
                    "or mission.origin",
                )
            return GnssSensor(self, setup.coord_range, setup.to_latlon)
        return GnssSensor(self, setup.coord_range)


class GnssReading(NamedTuple):
    """One GNSS solution."""

    east: float  # [m] reported position, world x
    north: float  # [m] reported position, world y
    std: float  # [m] reported per-axis standard deviation
    fix: int  # one of FIX_SINGLE, FIX_FLOAT, FIX_RTK
    time: float  # [s] simulated time of the solution


class Gnss:
    """GNSS receiver with a Gauss–Markov multipath bias and exposure-driven fix quality.

    Error model, per epoch at sky exposure ``e`` in ``[0, 1]`` (0 open sky, 1 deep under a
    closed canopy)::

        position = truth + bias_std · e · b + std(fix) · n,    n ~ N(0, I₂)

    where ``b`` is a 2-D first-order Gauss–Markov process of unit stationary variance and
    correlation time ``τ`` (drawn per episode in ``[bias_tau_min, bias_tau_max]``), advanced
    exactly over the time since the previous epoch.

    Fix quality follows a noisy exposure ``ẽ = e · exp(σ·z)``, ``z ~ N(0, 1)``, ``σ = 0.25``,
    with hysteresis, because a receiver loses a fix as soon as the sky closes but needs
    sustained good sky to regain one:

    - degradation is immediate: RTK is lost when ``ẽ > 0.3``, float is lost (to single) when
      ``ẽ > 0.6``;
    - recovery is one level per epoch and needs a clearer sky: single → float when
      ``ẽ < 0.5``, float → RTK when ``ẽ < 0.2``;
    - a dropout (no solution, probability ``dropout_prob · e``) loses the solution, so the
      receiver climbs back one level per epoch: at best single, then float, then RTK.

    Under the open sky (``e = 0``) an RTK fix is never lost and any other fix is back to RTK
    within two epochs. The reported std is
    ``reported_std_optimism`` times the true per-axis error std ``sqrt((bias_std·e)² +
    std(fix)²)``, but never below ``rtk_std``: receivers under canopy are over-confident.

    A reading saturates at the receiver's output range: the position at ``±coord_range`` [m]
    per axis (the local frame it reports in), the reported std at :attr:`STD_MAX`.

    Attributes:
        spec: The receiver parameters.
        coord_range: The largest position [m] per axis it reports.
        bias: ``(2,)`` the multipath bias [m] applied to the latest epoch (ground truth).
        tau: The episode's bias correlation time [s].
        fix: The fix state after the latest epoch (``FIX_NONE`` after a dropout).
    """

    _FIX_JITTER = 0.25  # [-] log-std of the exposure that the fix logic sees
    _RTK_LOSS = 0.3  # [-] noisy exposure above which RTK is lost
    _FLOAT_LOSS = 0.6  # [-] noisy exposure above which the float solution is lost
    _FLOAT_RECOVERY = 0.5  # [-] noisy exposure below which single recovers to float
    _RTK_RECOVERY = 0.2  # [-] noisy exposure below which float recovers to RTK
    #: [m] The largest std the receiver reports: a worse solution reads as this, which is
    #: already no information at the scale of a field's lanes.
    STD_MAX = 100.0

    def __init__(self, spec: GnssSpec = GnssSpec(), coord_range: float = math.inf) -> None:
        """Builds the receiver.

        Args:
            spec: The receiver parameters.
            coord_range: The largest position [m] per axis it reports; beyond, a reading
                saturates.
        """
        if not coord_range > 0.0:
            raise ValueError(f"Gnss coord_range must be > 0 m, got {coord_range}")
        self.spec = spec
        self.coord_range = float(coord_range)
        self._fix_std = {
            FIX_RTK: spec.rtk_std,
            FIX_FLOAT: spec.float_std,
            FIX_SINGLE: spec.single_std,
        }
        self._bias_rng: np.random.Generator | None = None
        self._fix_rng: np.random.Generator | None = None
        self._state = np.zeros(2)
        self._time = 0.0
        self.bias = np.zeros(2)
        self.tau = spec.bias_tau_min
        self.fix = FIX_RTK

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the multipath bias,
    #: and the fix (position noise, fix jitter, dropouts).
    STREAMS = ("sensors.gnss.bias", "sensors.gnss.fix")

    def reset(self, rng: np.random.Generator, time: float = 0.0) -> None:
        """Starts an episode.

        The bias starts from its stationary distribution, so the statistics do not depend on
        how long the episode has run.

        Args:
            rng: The receiver's generator: one draw of it roots the streams of its processes
                (:attr:`STREAMS`), each of which draws a fixed count per epoch.
            time: Simulated time of the episode start [s].
        """
        bias, self._fix_rng = split(rng, self.STREAMS)
        self._bias_rng = bias
        self._time = float(time)
        self.tau = float(bias.uniform(self.spec.bias_tau_min, self.spec.bias_tau_max))
        self._state = bias.standard_normal(2)
        self.bias = np.zeros(2)
        self.fix = FIX_RTK

    @property
    def state(self) -> np.ndarray:
        """``(2,)`` the unit Gauss–Markov state ``b`` of the latest epoch (ground truth): the
        bias is ``bias_std · e · b``. It runs on the epochs' clock alone, so two robots of one
        seed meet the same ``b`` at the same epoch wherever they drive."""
        return self._state.copy()

    def measure(
        self, time: float, true_xy: tuple[float, float], exposure: float
    ) -> GnssReading | None:
        """One GNSS epoch.

        Args:
            time: Simulated time of this epoch [s], not before the previous one.
            true_xy: True antenna position ``(east, north)`` [m].
            exposure: Canopy exposure in ``[0, 1]`` (0 open sky, 1 deep under a closed canopy).

        Returns:
            The solution, saturated at the output range, or ``None`` for a dropout epoch.

        Raises:
            RuntimeError: If called before ``reset``.
            ValueError: If ``time`` goes backwards or ``exposure`` is outside ``[0, 1]``.
        """
        bias_rng, fix_rng = self._bias_rng, self._fix_rng
        if bias_rng is None or fix_rng is None:
            raise RuntimeError("Gnss.measure called before Gnss.reset")
        if not 0.0 <= exposure <= 1.0:
            raise ValueError(f"Gnss.measure exposure must be in [0, 1], got {exposure}")
        dt = time - self._time
        if dt < 0.0:
            raise ValueError(f"Gnss.measure time went backwards: {time} < {self._time}")
        spec = self.spec
        # Drawn unconditionally, a fixed count per epoch on each stream, so that neither
        # stream depends on which branch runs
        kicks = bias_rng.standard_normal(2)
        normals = fix_rng.standard_normal(3)  # east, north noise; the fix logic's jitter
        dropout_draw = fix_rng.random()

        # Exact discretisation of the Gauss–Markov process over dt: any epoch spacing gives the
        # same statistics.
        decay = math.exp(-dt / self.tau)
        self._state = decay * self._state + math.sqrt(1.0 - decay * decay) * kicks
        self._time = float(time)
        self.bias = (spec.bias_std * exposure) * self._state

        if dropout_draw < spec.dropout_prob * exposure:
            self.fix = FIX_NONE
            return None

        self.fix = self._next_fix(exposure * math.exp(self._FIX_JITTER * normals[2]))
        noise_std = self._fix_std[self.fix]
        true_std = math.hypot(spec.bias_std * exposure, noise_std)
        reported_std = max(spec.rtk_std, spec.reported_std_optimism * true_std)
        top = self.coord_range
        east = float(true_xy[0] + self.bias[0] + noise_std * normals[0])
        north = float(true_xy[1] + self.bias[1] + noise_std * normals[1])
        return GnssReading(
            east=min(max(east, -top), top),
            north=min(max(north, -top), top),
            std=min(reported_std, self.STD_MAX),
            fix=self.fix,
            time=float(time),
        )

    def _next_fix(self, noisy_exposure: float) -> int:
        """Fix state after this epoch, with immediate loss and hysteretic one-level recovery.

        Args:
            noisy_exposure: The exposure as the fix logic sees it this epoch [-].

        Returns:
            The new fix state.
        """
        if noisy_exposure > self._FLOAT_LOSS:
            return FIX_SINGLE
        fix = min(self.fix, FIX_FLOAT) if noisy_exposure > self._RTK_LOSS else self.fix
        if fix == FIX_NONE:
            return FIX_SINGLE
        if fix == FIX_SINGLE and noisy_exposure < self._FLOAT_RECOVERY:
            return FIX_FLOAT
        if fix == FIX_FLOAT and noisy_exposure < self._RTK_RECOVERY:
            return FIX_RTK
        return fix


class GnssSensor:
    """The :class:`Gnss` receiver as the env's sensor: every epoch since the last step runs,
    so that the bias process and the fix states advance epoch by epoch whatever the step; the
    observation shows the newest.

    The observation is ``(5,)`` float32 in the order of
    :class:`~cropnav_gym.readings.GnssField`: the newest solution's east, north, reported std
    and fix, its fix ``FIX_NONE`` after a dropout epoch (the rest held), and the age of the
    newest solution, ``GNSS_AGE_MAX`` before the first. Given ``to_latlon`` (``report:
    latlon``) it is ``(9,)``: those, then the same position's latitude and longitude as
    :class:`~cropnav_gym.readings.GnssGeoField` pairs (the origin's before the first
    solution, as east and north read 0 then).

    Attributes:
        spec: The receiver parameters.
        rate: Epochs per second [Hz].
        model: The receiver model (its bias as ground truth).
        reading: The newest solution (a placeholder of age infinity before the first).
    """

    def __init__(
        self,
        spec: GnssSpec,
        coord_range: float,
        to_latlon: Callable[[float, float], tuple[float, float]] | None = None,
    ) -> None:
        self.spec = spec
        self.rate = spec.rate
        self.model = Gnss(spec, coord_range)
        self._clock = ReadingClock(spec.rate)
        self._to_latlon = to_latlon
        self._size = GNSS_SIZE if to_latlon is None else GNSS_LATLON_SIZE
        self.reading = self._no_solution()
        self._observation = self._first_observation()

    def _first_observation(self) -> np.ndarray:
        obs = np.zeros(self._size, np.float32)
        if self._to_latlon is not None:
            self._set_latlon(obs, 0.0, 0.0)
        return obs

    def _set_latlon(self, obs: np.ndarray, east: float, north: float) -> None:
        """Write the latitude and longitude of (east, north) [m] into ``obs``, each as a
        float32 and the float32 of what rounding it left (readings.GnssGeoField)."""
        assert self._to_latlon is not None
        lat, lon = self._to_latlon(east, north)
        for value, at, rest in ((lat, _LAT, _LAT_REST), (lon, _LON, _LON_REST)):
            obs[at] = value
            obs[rest] = value - float(obs[at])

    @staticmethod
    def _no_solution() -> GnssReading:
        return GnssReading(0.0, 0.0, Gnss.STD_MAX, FIX_NONE, -math.inf)

    def reading_range(self) -> ReadingRange:
        top = self.model.coord_range
        low = np.zeros(GNSS_SIZE, np.float32)
        high = np.zeros(GNSS_SIZE, np.float32)
        low[GnssField.EAST] = low[GnssField.NORTH] = -top
        high[GnssField.EAST] = high[GnssField.NORTH] = top
        high[GnssField.STD] = Gnss.STD_MAX
        high[GnssField.FIX] = FIX_RTK
        high[GnssField.AGE] = GNSS_AGE_MAX
        if self._size == GNSS_SIZE:
            return ReadingRange(low, high)
        low = np.concatenate([low, np.array([-90, -_REST_MAX, -180, -_REST_MAX], np.float32)])
        high = np.concatenate([high, np.array([90, _REST_MAX, 180, _REST_MAX], np.float32)])
        return ReadingRange(low, high)

    def reset(self, rng: np.random.Generator) -> None:
        self.model.reset(rng, time=0.0)
        self._clock.reset()
        self.reading = self._no_solution()
        self._observation = self._first_observation()

    def measure(self, context: SenseContext) -> None:
        obs = self._observation
        x, y, _ = context.pose
        for epoch in self._clock.since_last(context.time):
            reading = self.model.measure(epoch, (x, y), context.exposure)
            if reading is None:
                obs[_FIX] = FIX_NONE
            else:
                self.reading = reading
                obs[_EAST] = reading.east
                obs[_NORTH] = reading.north
                obs[_STD] = reading.std
                obs[_FIX] = reading.fix
                if self._to_latlon is not None:
                    self._set_latlon(obs, reading.east, reading.north)
        age = context.time - self.reading.time
        obs[_AGE] = min(max(age, 0.0), GNSS_AGE_MAX)

    def observation(self) -> np.ndarray:
        return self._observation.copy()
