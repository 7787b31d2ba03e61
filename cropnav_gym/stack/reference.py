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

import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.geometry import wrap_angle
from cropnav_gym.stack.model import Horizon

Pose = tuple[float, float, float]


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

    def project(
        self, x: float, y: float, s_low: float = -math.inf, s_high: float = math.inf
    ) -> float:
        """Arc length of the closest point with arc length in [s_low, s_high]."""
        a = self.points[:-1]
        d = np.column_stack([np.cos(self.headings), np.sin(self.headings)])
        t = np.einsum("ij,ij->i", np.array([x, y]) - a, d)
        lo = np.clip(s_low - self.starts[:-1], 0.0, self.lengths)
        hi = np.clip(s_high - self.starts[:-1], 0.0, self.lengths)
        t = np.clip(t, lo, np.maximum(lo, hi))
        gap = a + t[:, None] * d - (x, y)
        dist = np.einsum("ij,ij->i", gap, gap)
        # segments entirely outside the window are not candidates
        outside = (self.starts[1:] < s_low) | (self.starts[:-1] > s_high)
        dist[outside] = np.inf
        k = int(np.argmin(dist))
        return float(self.starts[k] + t[k])

    def sample(self, s: np.ndarray) -> np.ndarray:
        """(len(s), 3) points and headings at arc lengths s (clamped to the polyline)."""
        s = np.clip(s, 0.0, self.length)
        k = np.clip(np.searchsorted(self.starts, s, side="right") - 1, 0, len(self.lengths) - 1)
        t = s - self.starts[k]
        heading = self.headings[k]
        return np.column_stack(
            [
                self.points[k, 0] + t * np.cos(heading),
                self.points[k, 1] + t * np.sin(heading),
                heading,
            ]
        )


def _unwrap_from(theta0: float, headings: np.ndarray) -> np.ndarray:
    """Headings made continuous and brought within π of ``theta0`` (what the MPC compares)."""
    unwrapped = np.unwrap(headings)
    return unwrapped + 2.0 * math.pi * np.round((theta0 - unwrapped[0]) / (2.0 * math.pi))


def _feed_forward(
    states: np.ndarray, dt: float, yaw_rate_max: float, reverse: bool = False
) -> np.ndarray:
    """Feed-forward (v, ω) that drives the reference; a corner's heading jump is not a yaw
    rate the robot can follow, so ω is capped."""
    step = np.diff(states, axis=0)
    v = np.hypot(step[:, 0], step[:, 1]) / dt
    omega = np.clip(step[:, 2] / dt, -yaw_rate_max, yaw_rate_max)
    return np.column_stack([-v if reverse else v, omega])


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
        states[:, 2] = _unwrap_from(pose[2], states[:, 2])
        return Reference(states, _feed_forward(states, dt, cfg.yaw_rate_max))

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
    s = cfg.speed * horizon.dt * np.arange(horizon.steps + 1)
    states = np.column_stack([cx + s * math.cos(psi), cy + s * math.sin(psi), np.full(s.size, psi)])
    states[:, 2] = _unwrap_from(theta, states[:, 2])
    return Reference(states, _feed_forward(states, horizon.dt, cfg.yaw_rate_max))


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
