"""Reference generation (paper §II.E): the state trajectories the unified MPC tracks.

Three sources, all in the world frame of the estimated pose, each sampled over the MPC's
horizon (a :class:`~cropnav_gym.stack.model.Horizon`, which the MPC's config owns) as ``N + 1``
states (p_x, p_y, θ) and ``N`` feed-forward inputs (v, ω):

- the **waypoint path**: straight lines through the mission's waypoints (paper Fig. 7),
- the **perception path**: the lane's centre line, from the LiDAR estimate (d_lane, φ),
- the **recovery path**: a buffer of the last seconds of estimated states, driven back in
  reverse — a path known to be safe because the robot has just come along it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numba
import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.geometry import wrap_angle
from cropnav_gym.stack.model import Horizon

Pose = tuple[float, float, float]

# The per-step geometry, compiled: on 20-point horizons and 30-segment paths numpy's per-call
# cost, not the arithmetic, would be most of the reference's time. Each kernel is the numpy
# expression in its docstring, in one loop.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _project(
    points: np.ndarray,
    directions: np.ndarray,
    starts: np.ndarray,
    lengths: np.ndarray,
    x: float,
    y: float,
    s_low: float,
    s_high: float,
) -> float:
    """:meth:`Polyline.project`: the arc length of the closest point among the segments that
    reach into ``[s_low, s_high]`` (clamped into it); the first segment's if none does."""
    best, best_s = math.inf, math.nan
    for k in range(lengths.shape[0]):
        dx, dy = directions[k, 0], directions[k, 1]
        t = (x - points[k, 0]) * dx + (y - points[k, 1]) * dy
        lo = min(max(s_low - starts[k], 0.0), lengths[k])
        hi = max(lo, min(max(s_high - starts[k], 0.0), lengths[k]))
        t = min(max(t, lo), hi)
        if starts[k + 1] < s_low or starts[k] > s_high:
            if k == 0:
                best_s = starts[0] + t  # np.argmin of all-inf distances picks the first
            continue
        gx, gy = points[k, 0] + t * dx - x, points[k, 1] + t * dy - y
        distance = gx * gx + gy * gy
        if distance < best:
            best, best_s = distance, starts[k] + t
    return best_s


@_jit
def _sample(
    points: np.ndarray, headings: np.ndarray, starts: np.ndarray, length: float, s: np.ndarray
) -> np.ndarray:
    """:meth:`Polyline.sample`: ``(len(s), 3)`` points and headings at the arc lengths ``s``
    clamped to ``[0, length]``."""
    out = np.empty((s.shape[0], 3))
    last = headings.shape[0] - 1
    for i in range(s.shape[0]):
        arc = min(max(s[i], 0.0), length)
        k = min(max(np.searchsorted(starts, arc, side="right") - 1, 0), last)
        t, heading = arc - starts[k], headings[k]
        out[i, 0] = points[k, 0] + t * math.cos(heading)
        out[i, 1] = points[k, 1] + t * math.sin(heading)
        out[i, 2] = heading
    return out


@_jit
def _line(x: float, y: float, heading: float, step: float, steps: int) -> np.ndarray:
    """``steps + 1`` poses ``step`` apart along the line from ``(x, y)`` at ``heading``."""
    out = np.empty((steps + 1, 3))
    c, s = math.cos(heading), math.sin(heading)
    for k in range(steps + 1):
        arc = step * k
        out[k, 0], out[k, 1], out[k, 2] = x + arc * c, y + arc * s, heading
    return out


@_jit
def _unwrapped_from(theta0: float, headings: np.ndarray) -> np.ndarray:
    """``np.unwrap(headings)``, moved by whole turns to within π of ``theta0``."""
    out = np.empty_like(headings)
    two_pi = 2.0 * math.pi
    correction = 0.0
    out[0] = headings[0]
    for i in range(1, headings.shape[0]):
        d = headings[i] - headings[i - 1]
        wrapped = (d + math.pi) % two_pi - math.pi
        if wrapped == -math.pi and d > 0.0:
            wrapped = math.pi
        if abs(d) >= math.pi:
            correction += wrapped - d
        out[i] = headings[i] + correction
    shift = two_pi * np.round((theta0 - out[0]) / two_pi)
    for i in range(out.shape[0]):
        out[i] += shift
    return out


@_jit
def _feed_forward_kernel(
    states: np.ndarray, dt: float, yaw_rate_max: float, reverse: bool
) -> np.ndarray:
    """``(±|Δp|/dt, clip(Δθ/dt, ±yaw_rate_max))`` of each step of ``states``."""
    n = states.shape[0] - 1
    out = np.empty((n, 2))
    sign = -1.0 if reverse else 1.0
    for i in range(n):
        dx, dy = states[i + 1, 0] - states[i, 0], states[i + 1, 1] - states[i, 1]
        out[i, 0] = sign * math.hypot(dx, dy) / dt
        out[i, 1] = min(max((states[i + 1, 2] - states[i, 2]) / dt, -yaw_rate_max), yaw_rate_max)
    return out


@_jit
def _track(
    theta0: float, states: np.ndarray, dt: float, yaw_rate_max: float, reverse: bool
) -> np.ndarray:
    """The headings of ``states`` unwrapped from ``theta0`` in place (:func:`_unwrapped_from`),
    and the feed-forward that drives them (:func:`_feed_forward_kernel`)."""
    states[:, 2] = _unwrapped_from(theta0, np.ascontiguousarray(states[:, 2]))
    return _feed_forward_kernel(states, dt, yaw_rate_max, reverse)


@_jit
def _lane_reference(
    x: float,
    y: float,
    heading: float,
    theta0: float,
    step: float,
    steps: int,
    dt: float,
    yaw_rate_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`perception_reference`'s states along the line (:func:`_line`) and their
    feed-forward (:func:`_track`), in one compiled call."""
    states = _line(x, y, heading, step, steps)
    return states, _track(theta0, states, dt, yaw_rate_max, False)


@dataclass(frozen=True)
class ReferenceConfig:
    """Speeds and recovery buffer (the horizon they are sampled on is the MPC's)."""

    speed: float = 0.6  # [m/s] cruise speed along the waypoint and perception paths
    turn_speed: float = 0.25  # [m/s] speed where the path turns sharply ahead (headlands)
    sharp_turn: float = math.radians(30.0)  # [rad] heading change within the horizon that slows
    yaw_rate_max: float = 1.0  # [rad/s] cap on the feed-forward yaw rate (corners jump)
    recovery_speed: float = 0.3  # [m/s] reversing speed along the recovery path
    buffer_time: float = 6.0  # [s] how much of the past the recovery buffer keeps
    recovery_distance: float = 1.5  # [m] at most this much of the buffered path is driven back
    recovery_min_distance: float = 0.4  # [m] reverse at least this far, straight if need be
    goal_tolerance: float = 0.1  # [m] the recovery ends this close to its path's end

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 0.05, 5.0)
        check_range("turn_speed", self.turn_speed, 0.05, self.speed)
        check_range("sharp_turn", self.sharp_turn, 0.0, math.pi)
        check_range("yaw_rate_max", self.yaw_rate_max, 0.01, 20.0)
        check_range("recovery_speed", self.recovery_speed, 0.05, 5.0)
        check_range("buffer_time", self.buffer_time, 0.5, 120.0)
        check_range("recovery_distance", self.recovery_distance, 0.1, 50.0)
        check_range("recovery_min_distance", self.recovery_min_distance, 0.0, 5.0)
        check_range("goal_tolerance", self.goal_tolerance, 0.01, 1.0)


@dataclass(frozen=True)
class Reference:
    """A reference over the MPC horizon."""

    states: np.ndarray  # (N + 1, 3) p_x, p_y, θ [m, m, rad], θ unwrapped along the horizon
    inputs: np.ndarray  # (N, 2) feed-forward v, ω [m/s, rad/s]
    finished: bool = False  # the path has been driven to its end (recovery)


class Polyline:
    """Arc-length parametrised straight segments."""

    def __init__(self, points: np.ndarray) -> None:
        points = np.asarray(points, dtype=np.float64)
        keep = np.r_[True, np.hypot(*np.diff(points, axis=0).T) > 1e-9]
        self.points = points[keep]
        if len(self.points) < 2:
            raise ValueError("points: a polyline needs two distinct points")
        seg = np.diff(self.points, axis=0)
        self.lengths = np.hypot(seg[:, 0], seg[:, 1])
        self.headings = np.arctan2(seg[:, 1], seg[:, 0])
        self.starts = np.r_[0.0, np.cumsum(self.lengths)]
        self.length = float(self.starts[-1])
        self._directions = np.column_stack([np.cos(self.headings), np.sin(self.headings)])

    def project(
        self, x: float, y: float, s_low: float = -math.inf, s_high: float = math.inf
    ) -> float:
        """Arc length of the closest point with arc length in [s_low, s_high]."""
        return float(
            _project(
                self.points, self._directions, self.starts, self.lengths,
                float(x), float(y), float(s_low), float(s_high),
            )
        )  # fmt: skip

    def sample(self, s: np.ndarray) -> np.ndarray:
        """(len(s), 3) points and headings at arc lengths s (clamped to the polyline)."""
        s = np.ascontiguousarray(s, dtype=np.float64).reshape(-1)
        return _sample(self.points, self.headings, self.starts, self.length, s)


def _unwrap_from(theta0: float, headings: np.ndarray) -> np.ndarray:
    """Headings made continuous and brought within π of ``theta0`` (what the MPC compares)."""
    return _unwrapped_from(float(theta0), np.ascontiguousarray(headings, dtype=np.float64))


def _feed_forward(
    states: np.ndarray, dt: float, yaw_rate_max: float, reverse: bool = False
) -> np.ndarray:
    """Feed-forward (v, ω) that drives the reference; a corner's heading jump is not a yaw
    rate the robot can follow, so ω is capped."""
    return _feed_forward_kernel(states, float(dt), float(yaw_rate_max), bool(reverse))


class WaypointPath:
    """The mission's waypoint path, followed by its arc length (progress only moves forward)."""

    def __init__(
        self, points: np.ndarray, horizon: Horizon, config: ReferenceConfig | None = None
    ) -> None:
        self.horizon = horizon
        self.config = config or ReferenceConfig()
        self.path = Polyline(points)
        self.progress = 0.0  # [m] arc length reached

    def reset(self) -> None:
        self.progress = 0.0

    def update_progress(self, pose: Pose) -> float:
        """Advance the progress with the pose's projection near the last progress."""
        s = self.path.project(pose[0], pose[1], self.progress - 1.0, self.progress + 3.0)
        self.progress = max(self.progress, s)
        return self.progress

    def reference(self, pose: Pose) -> Reference:
        cfg, n, dt = self.config, self.horizon.steps, self.horizon.dt
        s0 = self.update_progress(pose)
        horizon = n * dt
        ahead = self.path.sample(np.linspace(s0, s0 + cfg.speed * horizon, n + 1))
        turn = abs(wrap_angle(float(ahead[-1, 2] - ahead[0, 2])))
        speed = cfg.turn_speed if turn > cfg.sharp_turn else cfg.speed
        states = self.path.sample(s0 + speed * dt * np.arange(n + 1))
        inputs = _track(float(pose[2]), states, float(dt), float(cfg.yaw_rate_max), False)
        return Reference(states, inputs)

    @property
    def finished(self) -> bool:
        return self.progress >= self.path.length - 1e-6


def perception_reference(
    pose: Pose,
    d_lane: float,
    phi: float,
    horizon: Horizon,
    config: ReferenceConfig | None = None,
) -> Reference:
    """The lane's centre line ahead of the robot, from the LiDAR's (d_lane, φ).

    The lane runs at world heading ψ = θ − φ; the robot is d_lane to the left of its centre,
    so the centre line passes through the robot's position moved d_lane to the lane's right.
    """
    cfg = config or ReferenceConfig()
    x, y, theta = pose
    psi = theta - phi
    cx = x + d_lane * math.sin(psi)
    cy = y - d_lane * math.cos(psi)
    states, inputs = _lane_reference(
        cx, cy, psi, float(theta), cfg.speed * horizon.dt, horizon.steps, float(horizon.dt),
        float(cfg.yaw_rate_max),
    )  # fmt: skip
    return Reference(states, inputs)


def hold_reference(pose: Pose, horizon: Horizon) -> Reference:
    """Stay where the robot is: the pose over the whole horizon, no feed-forward (no mission to
    follow yet)."""
    states = np.tile(np.asarray(pose, dtype=np.float64), (horizon.steps + 1, 1))
    return Reference(states, np.zeros((horizon.steps, 2)))


class RecoveryPath:
    """The buffer of recent estimated poses, and the reverse drive along it after a failure."""

    def __init__(
        self, horizon: Horizon, rate: float, config: ReferenceConfig | None = None
    ) -> None:
        """Args: the MPC's horizon, the rate [Hz] of :meth:`record` (the control rate), and
        the speeds and buffer."""
        self.horizon = horizon
        self.config = config or ReferenceConfig()
        self._buffer: deque[Pose] = deque(maxlen=max(2, round(self.config.buffer_time * rate)))
        self._path: Polyline | None = None
        self._headings: np.ndarray | None = None
        self._progress = 0.0

    def reset(self) -> None:
        self._buffer.clear()
        self._path = None

    def record(self, pose: Pose) -> None:
        """Add the newest estimated pose (call every control step outside a recovery)."""
        self._buffer.append(pose)

    @property
    def active(self) -> bool:
        return self._path is not None

    def start(self, pose: Pose) -> None:
        """Freeze the buffer into a reverse path from ``pose`` back along the recorded poses."""
        cfg = self.config
        points = [pose[:2]]
        headings = [pose[2]]
        travelled = 0.0
        for past in reversed(self._buffer):
            step = math.hypot(past[0] - points[-1][0], past[1] - points[-1][1])
            if step < 0.02:
                continue  # standing still while stuck records the same pose again and again
            travelled += step
            points.append(past[:2])
            headings.append(past[2])
            if travelled >= cfg.recovery_distance:
                break
        back = cfg.recovery_min_distance - travelled
        if back > 0.02:
            # too little safe past to follow: back straight up along the heading
            x, y = points[-1]
            h = headings[-1]
            points.append((x - back * math.cos(h), y - back * math.sin(h)))
            headings.append(h)
        self._path = Polyline(np.array(points))
        self._headings = np.unwrap(np.array(headings))
        self._progress = 0.0

    def reference(self, pose: Pose) -> Reference:
        """The next stretch of the reverse drive, and whether it is done (then it stops)."""
        if self._path is None or self._headings is None:  # start() sets both
            raise RuntimeError("start() the recovery before asking for its reference")
        cfg, dt = self.config, self.horizon.dt
        path = self._path
        s = path.project(pose[0], pose[1], self._progress - 0.5, self._progress + 1.0)
        self._progress = max(self._progress, s)
        finished = self._progress >= path.length - cfg.goal_tolerance
        arc = self._progress + cfg.recovery_speed * dt * np.arange(self.horizon.steps + 1)
        states = path.sample(arc)
        # reversing, the robot faces the way it came: the recorded headings, not the path's
        states[:, 2] = _unwrap_from(pose[2], np.interp(arc, path.starts, self._headings))
        if finished:
            self._path = None
        return Reference(
            states, _feed_forward(states, dt, cfg.yaw_rate_max, reverse=True), finished
        )
