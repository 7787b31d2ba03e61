"""2-D scanning LiDAR (Hokuyo UST-10LX) over a field of circular stalks.

The scan is computed analytically against circles rather than by ray casting in the physics
space: the cost of pymunk's ray casts grows with the whole field, while the
stalks near the robot are a couple of thousand circles whose ray intersections are closed-form.
The kernel is compiled with numba in two passes: a vectorised one gives every stalk the few
beams it can cut, then only those stalk–beam pairs are intersected, nearest stalks first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from cropnav_gym.config import Ref, bounded, check_limits
from cropnav_gym.geometry import MAX_BEAMS, MAX_RANGE, LidarGeometry, StalkSet
from cropnav_gym.sensors.base import ReadingClock, ReadingRange, SenseContext, SensorSetup
from cropnav_gym.streams import split

__all__ = [
    "MAX_BEAMS",
    "MAX_RANGE",
    "Lidar",
    "LidarGeometry",
    "LidarSensor",
    "LidarSpec",
    "StalkSet",
]


@dataclass(frozen=True)
class LidarSpec(LidarGeometry):
    """Parameters of the scanning LiDAR; defaults are a Hokuyo UST-10LX.

    The beam geometry (``n_beams``, ``fov``, ``range_min``, ``range_max``, ``mount_x``) is the
    inherited :class:`~cropnav_gym.geometry.LidarGeometry`, what the stack is given; the fields
    here are the simulated sensor's own.
    """

    noise_std: float = bounded(0.01, 0.0, 10.0)  # [m] white range noise on real returns
    # [Hz] scan rate (the caller schedules scans)
    rate: float = bounded(40.0, 0.01, 1000.0)
    # [-] per-beam probability of a leaf hit when clutter == 1
    leaf_return_prob: float = bounded(0.06, 0.0, 1.0)
    # [m] leaf hits are uniform in [range_min, min(true, this)]
    leaf_range_max: float = bounded(2.0, Ref("range_min"), MAX_RANGE, low_open=True)
    # A leaf lying on the sensor window: a sector of beams reads inside range_min, which the
    # sensor reports as no return (range_max), until the moving robot brushes the leaf off.
    # Leaves hang into the lane and the robot drives into them, so the sector's centre is
    # drawn about the forward axis.
    # [1/s] occlusions begun per second when clutter == 1
    occlusion_rate: float = bounded(0.1, 0.0, 100.0)
    # [s] drawn uniformly per occlusion
    occlusion_duration: tuple[float, float] = bounded(
        (0.5, 3.0), 0.0, 60.0, low_open=True, ordered=True
    )
    # [rad] sector width (40°–150°), uniform
    occlusion_width: tuple[float, float] = bounded(
        (0.7, 2.6), 0.0, 2.0 * math.pi, low_open=True, ordered=True
    )
    # [rad] std of the sector centre's bearing (≈ 40°)
    occlusion_bearing_std: float = bounded(0.7, 0.0, 10.0)

    def __post_init__(self) -> None:
        check_limits(self)

    def build(self, setup: SensorSetup) -> LidarSensor:
        """The env's LiDAR (:class:`~cropnav_gym.sensors.base.SensorSpec`)."""
        return LidarSensor(self)


#: Bound on the error of :func:`_rough_bearing` [rad] (the approximation's is 0.0015 rad).
ROUGH_BEARING_ERROR = 0.002

#: [beams] Widening of every beam interval: keeps grazing hits that rounding would put outside.
_MARGIN = 1e-9
#: [beams] Intervals narrower than this are cut without branches (:func:`_cut_narrow`).
_NARROW = 3

# The kernels use NumPy's error model: a float division by zero gives inf or nan instead of
# raising, which spares a branch per division and lets the first pass vectorise.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_inline
def _rough_bearing(y: float, x: float) -> float:
    """atan2(y, x) within ROUGH_BEARING_ERROR, without libm: octant reduction and the
    approximation atan z ≈ πz/4 − z(z − 1)(0.2447 + 0.0663z) on [0, 1] (Rajan et al., 2006).
    Written with selects only, no branches, so that loops calling it vectorise."""
    ax, ay = abs(x), abs(y)
    big = max(ax, ay)
    z = min(ax, ay) / big if big > 0.0 else 0.0
    angle = 0.25 * math.pi * z - z * (z - 1.0) * (0.2447 + 0.0663 * z)
    angle = 0.5 * math.pi - angle if ay > ax else angle
    angle = math.pi - angle if x < 0.0 else angle
    return -angle if y < 0.0 else angle


@_inline
def _hidden(lo: int, hi: int, nearest: float, ranges: np.ndarray) -> bool:
    """Whether beams ``lo..hi`` (inside the scan) all read no more than ``nearest`` already."""
    for k in range(lo, hi + 1):  # noqa: SIM110 (a plain loop compiles to a tight one)
        if ranges[k] > nearest:
            return False
    return True


@_inline
def _cut_beams(
    lo: int,
    hi: int,
    cx: float,
    cy: float,
    clearance: float,
    nearest: float,
    beam_cos: np.ndarray,
    beam_sin: np.ndarray,
    ranges: np.ndarray,
) -> None:
    """Intersect the circle at (cx, cy) in the sensor frame, with ``clearance`` = |c|² − r²,
    with beams ``lo..hi`` (clipped to the scan here), lowering their ranges."""
    for k in range(max(lo, 0), min(hi, ranges.shape[0] - 1) + 1):
        if ranges[k] <= nearest:
            continue  # a nearer stalk already hides this one on this beam
        along = beam_cos[k] * cx + beam_sin[k] * cy
        discriminant = along * along - clearance
        if discriminant < 0.0:
            continue
        # t = b·c − sqrt((b·c)² − (|c|² − r²)), as a quotient to avoid cancelling two nearly
        # equal terms for stalks close to the sensor
        distance = clearance / (along + math.sqrt(discriminant))
        if distance < ranges[k]:
            ranges[k] = distance


@_inline
def _cut_narrow(
    lo: int,
    hi: int,
    cx: float,
    cy: float,
    clearance: float,
    beam_cos: np.ndarray,
    beam_sin: np.ndarray,
    ranges: np.ndarray,
) -> None:
    """:func:`_cut_beams` for an interval of fewer than ``_NARROW`` beams inside the scan,
    always over ``_NARROW`` beams and with selects instead of branches: most stalks are far
    and cut one to three beams, and whether a far stalk is hidden is a coin toss that a
    branch predictor loses; a fixed, branch-free window is cheaper than testing first."""
    top = ranges.shape[0] - 1
    for j in range(_NARROW):
        k = min(lo + j, top)
        along = beam_cos[k] * cx + beam_sin[k] * cy
        discriminant = along * along - clearance
        distance = clearance / (along + math.sqrt(max(discriminant, 0.0)))
        current = ranges[k]
        hit = (lo + j <= hi) & (discriminant >= 0.0) & (distance < current)
        ranges[k] = distance if hit else current


@_jit  # not inlined: rare, and it would crowd the hot loop
def _scan_stalk(
    cx: float,
    cy: float,
    radius: float,
    clearance: float,
    fov: float,
    beam_cos: np.ndarray,
    beam_sin: np.ndarray,
    ranges: np.ndarray,
) -> None:
    """The general case of one circle at (cx, cy) in the sensor frame: the exact angular
    half-width, and an interval that may wrap round behind a wide field of view onto the
    scan's other end. For the few stalks the vectorised bound does not cover."""
    per_radian = (beam_cos.shape[0] - 1) / fov
    distance = math.sqrt(cx * cx + cy * cy)
    half_width = math.asin(min(radius / distance, 1.0)) + ROUGH_BEARING_ERROR
    nearest = distance - radius
    bearing = _rough_bearing(cy, cx) + 0.5 * fov
    start = (bearing - half_width) * per_radian - _MARGIN  # [beams]
    stop = (bearing + half_width) * per_radian + _MARGIN
    top = ranges.shape[0] - 1
    lo, hi = math.ceil(start), math.floor(stop)
    if lo >= 0 and hi <= top and _hidden(lo, hi, nearest, ranges):
        return
    turn = 2.0 * math.pi * per_radian  # [beams] one full turn
    for shift in (0.0, turn, -turn):
        lo, hi = math.ceil(start + shift), math.floor(stop + shift)
        if hi >= 0 and lo <= top:
            _cut_beams(lo, hi, cx, cy, clearance, nearest, beam_cos, beam_sin, ranges)


@_jit
def _scan_kernel(
    origin_x: float,
    origin_y: float,
    cos_t: float,
    sin_t: float,
    xs: np.ndarray,
    ys: np.ndarray,
    radii: np.ndarray,
    range_max: float,
    fov: float,
    beam_cos: np.ndarray,
    beam_sin: np.ndarray,
    ranges: np.ndarray,
) -> None:
    """Lower ``ranges`` to the first circle hit along each beam (sensor at the origin).

    Two passes. The first, over every stalk, is straight-line arithmetic that the compiler
    vectorises: the sensor-frame centre, the nearest surface's distance and the beams the
    circle can cut, from a rough bearing widened by its error bound and an upper bound of the
    angular half-width (the bearing only picks the beams; the ranges are exact). Stalks out
    of range, holding the sensor or in the blind cone behind it get no beams. The second
    walks the stalks in the given order and intersects the beams that still read farther
    than the stalk's nearest surface, skipping a stalk whose every beam already does: given
    nearest first, most far stalks are skipped so.
    """
    n = xs.shape[0]
    per_radian = (beam_cos.shape[0] - 1) / fov
    half_fov = 0.5 * fov
    top = beam_cos.shape[0] - 1
    # the blind cone behind the sensor, of half-angle `blind`: circles wholly inside it are
    # dropped (the test is off for fields of view of 180° or less, and all round)
    blind = math.pi - half_fov
    cull_blind = 0.0 < blind < 0.5 * math.pi
    sin_blind, cos_blind = math.sin(blind), math.cos(blind)
    # an interval at least as wide as the blind cone may wrap round onto the scan's other end
    wrap_width = blind - 1e-6
    frame_x = np.empty(n)
    frame_y = np.empty(n)
    clearance = np.empty(n)
    nearest = np.empty(n)
    first = np.empty(n)  # [beam] first beam it may cut, integral; +inf for an unseen stalk
    last = np.empty(n)  # [beam] last beam it may cut, integral
    # 1.0 where the general case applies: float, as a bool array would stop the vectorising
    general = np.empty(n)
    for i in range(n):
        ex = xs[i] - origin_x
        ey = ys[i] - origin_y
        radius = radii[i]
        dist_sq = ex * ex + ey * ey
        reach = range_max + radius
        cx = cos_t * ex + sin_t * ey
        cy = cos_t * ey - sin_t * ex
        distance = math.sqrt(dist_sq)
        ratio = radius / distance
        # q(1 + q²/4) bounds asin(q) from above for q <= 1/2; beyond, the general case
        half_width = ratio * (1.0 + 0.25 * ratio * ratio) + ROUGH_BEARING_ERROR
        bearing = _rough_bearing(cy, cx) + half_fov
        behind = cull_blind & (cx * sin_blind + abs(cy) * cos_blind < -radius)
        seen = (dist_sq > radius * radius) & (dist_sq < reach * reach) & ~behind
        frame_x[i] = cx
        frame_y[i] = cy
        clearance[i] = dist_sq - radius * radius
        nearest[i] = distance - radius
        lo = math.ceil((bearing - half_width) * per_radian - _MARGIN)
        first[i] = lo if seen else math.inf
        last[i] = math.floor((bearing + half_width) * per_radian + _MARGIN)
        general[i] = 1.0 if (ratio > 0.5) | (half_width > wrap_width) else 0.0
    for i in range(n):
        if not (first[i] <= top and last[i] >= 0.0):
            continue  # unseen, or wholly outside the field of view
        if general[i] != 0.0:
            _scan_stalk(
                frame_x[i], frame_y[i], radii[i], clearance[i], fov, beam_cos, beam_sin, ranges
            )
            continue
        # no wrap-round here: clipping the interval to the scan is exact
        lo, hi = max(int(first[i]), 0), min(int(last[i]), top)
        if hi - lo < _NARROW:
            _cut_narrow(lo, hi, frame_x[i], frame_y[i], clearance[i], beam_cos, beam_sin, ranges)
        elif not _hidden(lo, hi, nearest[i], ranges):
            _cut_beams(
                lo,
                hi,
                frame_x[i],
                frame_y[i],
                clearance[i],
                nearest[i],
                beam_cos,
                beam_sin,
                ranges,
            )


@_jit
def _apply_noise(
    truth: np.ndarray,
    noise: np.ndarray,
    uniform: np.ndarray,
    leaf_prob: float,
    noise_std: float,
    range_min: float,
    range_max: float,
    leaf_range_max: float,
    ranges: np.ndarray,
) -> None:
    """Noisy, cluttered, clipped readings of the true ranges, into ``ranges``.

    ``noise`` holds one standard normal per beam, used where the beam has a real return;
    ``uniform`` one uniform per beam. A beam is a leaf return when its uniform u < leaf_prob,
    and then u / leaf_prob, itself uniform on [0, 1), places the leaf between the sensor and
    the stalk.
    """
    for k in range(truth.shape[0]):
        reading = truth[k]
        if reading < range_max:
            reading += noise_std * noise[k]
        u = uniform[k]
        if u < leaf_prob:
            top = min(truth[k], leaf_range_max)
            reading = range_min + (u / leaf_prob) * (top - range_min)
        ranges[k] = min(max(reading, range_min), range_max)


class Lidar:
    """Planar scanning LiDAR that sees circular stalks.

    Attributes:
        spec: The sensor parameters.
        angles: ``(n_beams,)`` beam angles in the sensor frame [rad], from ``-fov/2`` to
            ``+fov/2``, counter-clockwise, float64.
    """

    def __init__(self, spec: LidarSpec = LidarSpec()) -> None:
        """Builds the beam geometry.

        Args:
            spec: The sensor parameters.
        """
        self.spec = spec
        self.angles = np.linspace(-spec.fov / 2.0, spec.fov / 2.0, spec.n_beams)
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)
        self._noise_rng: np.random.Generator | None = None
        self._leaves_rng: np.random.Generator | None = None
        self._occlusion_rng: np.random.Generator | None = None

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the range noise, the
    #: leaf returns and the leaves on the window.
    STREAMS = ("sensors.lidar.noise", "sensors.lidar.leaves", "sensors.lidar.occlusion")

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode.

        Args:
            rng: The sensor's generator: one draw of it roots the streams of its processes
                (:attr:`STREAMS`), each of which draws on its own clock.
        """
        self._noise_rng, self._leaves_rng, self._occlusion_rng = split(rng, self.STREAMS)
        self._time = 0.0  # [s] simulated time of the last scan
        self._occluded_until = -math.inf  # [s] when the current leaf falls off the window
        self._occluded_beams = slice(0, 0)
        #: Every occlusion begun since the reset, as (onset [s], duration [s]): ground truth,
        #: including those that came and went between two scans the caller took.
        self.occlusions: list[tuple[float, float]] = []
        #: Every candidate onset of the leaf process so far, as (onset [s], clutter [-], taken):
        #: ground truth of the thinning (:meth:`measure`), the same times whoever drives.
        self.candidates: list[tuple[float, float, bool]] = []
        self._candidate = self._next_candidate(0.0)

    def true_ranges(
        self, pose: tuple[float, float, float], centres: np.ndarray, radii: np.ndarray
    ) -> np.ndarray:
        """Exact distance along each beam to the first stalk surface.

        Args:
            pose: ``(x, y, theta)`` of the body centre in the world [m, m, rad]; the sensor
                origin is ``mount_x`` ahead along ``theta``.
            centres: ``(n, 2)`` world positions of the stalk centres [m]; may be empty.
            radii: ``(n,)`` stalk radii [m].

        Returns:
            ``(n_beams,)`` float64 ranges [m]: distance from the sensor origin to the first
            circle along each beam, ``range_max`` where none is hit within ``range_max``.
            Circles that contain the sensor origin are ignored.
        """
        return self.scan(pose, StalkSet.from_centres(centres, radii))

    def scan(self, pose: tuple[float, float, float], stalks: StalkSet) -> np.ndarray:
        """:meth:`true_ranges` over a prepared :class:`StalkSet` (the env's hot path)."""
        spec = self.spec
        ranges = np.full(spec.n_beams, spec.range_max)
        if len(stalks):
            x, y, theta = pose
            cos_t, sin_t = math.cos(theta), math.sin(theta)
            _scan_kernel(
                x + spec.mount_x * cos_t,
                y + spec.mount_x * sin_t,
                cos_t,
                sin_t,
                stalks.x,
                stalks.y,
                stalks.radius,
                spec.range_max,
                spec.fov,
                self._cos,
                self._sin,
                ranges,
            )
        return ranges

    def measure(
        self,
        pose: tuple[float, float, float],
        centres: np.ndarray,
        radii: np.ndarray,
        clutter: float,
        time: float | None = None,
    ) -> np.ndarray:
        """One noisy scan with leaf clutter.

        Real returns get white noise; then, independently per beam with probability
        ``clutter * leaf_return_prob``, a leaf between the sensor and the first stalk replaces
        the reading with a value uniform in ``[range_min, min(true range, leaf_range_max)]``.
        Readings are clipped to ``[range_min, range_max]``; a beam with neither a stalk nor a
        leaf return reads exactly ``range_max``.

        Leaves on the window are a process in simulated time, whatever the call rate: while
        none is on, one settles at the rate ``clutter · occlusion_rate`` per second (a Poisson
        process), and stays ``occlusion_duration`` seconds, blanking a sector of
        ``occlusion_width`` to ``range_max``. It runs by thinning: candidate onsets come at
        the largest rate ``occlusion_rate`` from the process's own stream, each with a uniform
        u, a duration, a width and a bearing drawn whether or not it is taken, and a candidate
        is taken when the window is clear and u < clutter. So the candidates fall at the same
        times whoever drives, and two robots in the same clutter meet the same leaves. A call
        advances the process from the previous scan's time to ``time`` (the clutter taken as
        this call's over the interval), so occlusions that begin and end between two calls
        happen too, unseen, as they would between the scans a caller skips.

        Args:
            pose: ``(x, y, theta)`` of the body centre in the world [m, m, rad].
            centres: ``(n, 2)`` world positions of the stalk centres [m].
            radii: ``(n,)`` stalk radii [m].
            clutter: Leaf clutter level in ``[0, 1]`` (the canopy closure seen by the sensor).
            time: Simulated time of this scan [s], not before the previous one; None: one
                scan period (``1 / rate``) after the previous scan.

        Returns:
            ``(n_beams,)`` float32 ranges [m].

        Raises:
            RuntimeError: If called before ``reset``.
            ValueError: If ``clutter`` is outside ``[0, 1]`` or ``time`` goes backwards.
        """
        return self._noisy(self.true_ranges(pose, centres, radii), clutter, time)

    def _noisy(self, truth: np.ndarray, clutter: float, time: float | None) -> np.ndarray:
        if self._noise_rng is None:
            raise RuntimeError("Lidar.measure called before Lidar.reset")
        if not 0.0 <= clutter <= 1.0:
            raise ValueError(f"Lidar.measure clutter must be in [0, 1], got {clutter}")
        spec = self.spec
        leaves = self._leaves_rng
        assert leaves is not None  # reset() sets the three together
        # float32 draws: half the cost of float64, and the scan is float32 anyway. One of
        # each per beam, whatever is in view: the streams draw on the scan's clock alone.
        noise = self._noise_rng.standard_normal(spec.n_beams, dtype=np.float32)
        uniform = leaves.random(spec.n_beams, dtype=np.float32)
        ranges = np.empty(spec.n_beams, dtype=np.float32)
        _apply_noise(
            truth,
            noise,
            uniform,
            clutter * spec.leaf_return_prob,
            spec.noise_std,
            spec.range_min,
            spec.range_max,
            spec.leaf_range_max,
            ranges,
        )
        now = self._time + 1.0 / spec.rate if time is None else float(time)
        if now < self._time - 1e-9:
            raise ValueError(f"Lidar.measure time went backwards: {now} < {self._time}")
        self._advance_occlusion(now, clutter)
        if now < self._occluded_until:
            ranges[self._occluded_beams] = spec.range_max
        return ranges

    def _next_candidate(self, after: float) -> tuple[float, float, float, float, float] | None:
        """The leaf process's next candidate after ``after`` [s]: (onset [s], acceptance
        uniform, duration [s], width [rad], bearing [rad]), five draws whether or not it is
        taken; None when the process has no leaves (``occlusion_rate`` 0)."""
        spec = self.spec
        if spec.occlusion_rate <= 0.0:
            return None
        rng = self._occlusion_rng
        assert rng is not None  # drawn from reset() on
        onset = after + float(rng.exponential(1.0 / spec.occlusion_rate))
        accept = float(rng.random())
        duration = float(rng.uniform(*spec.occlusion_duration))
        width = float(rng.uniform(*spec.occlusion_width))
        bearing = float(rng.normal(0.0, spec.occlusion_bearing_std))
        return onset, accept, duration, width, bearing

    def _advance_occlusion(self, now: float, clutter: float) -> None:
        """Run the leaf-on-the-window process from the last scan's time to ``now``: every
        candidate onset by ``now`` is taken when the window is clear and its uniform is below
        ``clutter`` (thinning a Poisson process of rate ``occlusion_rate`` to
        ``clutter · occlusion_rate``)."""
        spec = self.spec
        self._time = now
        beams_per_rad = (spec.n_beams - 1) / spec.fov
        while self._candidate is not None and self._candidate[0] <= now:
            onset, accept, duration, width, bearing = self._candidate
            # no new leaf while one is on: the rate holds while the window is clear
            taken = onset >= self._occluded_until and accept < clutter
            self.candidates.append((onset, clutter, taken))
            if taken:
                centre = (bearing + 0.5 * spec.fov) * beams_per_rad
                half = 0.5 * width * beams_per_rad
                low = max(0, round(centre - half))
                self._occluded_beams = slice(low, min(spec.n_beams, round(centre + half)))
                self._occluded_until = onset + duration
                self.occlusions.append((onset, duration))
            self._candidate = self._next_candidate(onset)

    @property
    def occluded(self) -> bool:
        """Whether a leaf covers part of the window at the last scan."""
        return self._time < self._occluded_until

    @property
    def occluded_beams(self) -> slice:
        """The beams the last leaf covers (ground truth): ``range_max`` while :attr:`occluded`."""
        return self._occluded_beams

    def measure_set(
        self,
        pose: tuple[float, float, float],
        stalks: StalkSet,
        clutter: float,
        time: float | None = None,
    ) -> np.ndarray:
        """:meth:`measure` over a prepared :class:`StalkSet` (the env's hot path)."""
        return self._noisy(self.scan(pose, stalks), clutter, time)

    def points(self, ranges: np.ndarray) -> np.ndarray:
        """Returns of a scan as points in the body frame.

        Args:
            ranges: ``(n_beams,)`` ranges [m], as from ``measure`` or ``true_ranges``.

        Returns:
            ``(k, 2)`` float64 points [m] in the body frame (x forward, y left), one per beam
            with a range below ``range_max``, in beam order.
        """
        return self.spec.points(ranges)


class LidarSensor:
    """The :class:`Lidar` as the env's sensor: a scan at each multiple of its period, of the
    stalks near the robot; the observation is the newest scan (``(n_beams,)`` ranges [m],
    no return reading ``range_max``).

    Attributes:
        spec: The sensor parameters.
        rate: Scans per second [Hz].
        model: The LiDAR model (its beam geometry; the leaf occlusions as ground truth).
        scan: The newest scan, float32 [m] (None before the first).
    """

    #: [m] Stalks this far beyond the longest range are prepared for the scans ...
    _STALK_MARGIN = 0.5
    #: [m] ... and prepared afresh when the robot has moved this far.
    _STALK_REFRESH = 2.0

    def __init__(self, spec: LidarSpec) -> None:
        self.spec = spec
        self.rate = spec.rate
        self.model = Lidar(spec)
        self._clock = ReadingClock(spec.rate)
        self.scan: np.ndarray | None = None

    def reading_range(self) -> ReadingRange:
        return ReadingRange.uniform(0.0, self.spec.range_max, (self.spec.n_beams,))

    def reset(self, rng: np.random.Generator) -> None:
        self.model.reset(rng)
        self._clock.reset()
        self.scan = None

    def measure(self, context: SenseContext) -> None:
        # only the newest scan is observed; the leaf process runs in simulated time
        time = self._clock.newest(context.time)
        if time is None:
            return
        stalks = context.stalks_near(self.spec.range_max + self._STALK_MARGIN, self._STALK_REFRESH)
        self.scan = self.model.measure_set(context.pose, stalks, context.clutter, time)

    def observation(self) -> np.ndarray:
        if self.scan is None:
            raise RuntimeError("LidarSensor.observation called before LidarSensor.measure")
        return self.scan.copy()
