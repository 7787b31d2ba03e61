"""A pure-pursuit driver that reads the simulator's ground-truth pose: an oracle, not a policy.

It shows what a perfectly localised robot does on a mission and serves as the scripted driver
of the demo and of the tests. It cheats (it reads ``info["pose"]``); the CropNav stack and the
learned agents see only the observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.sim.mission import MissionPath


@dataclass(frozen=True)
class OracleConfig:
    """The pure-pursuit oracle's settings."""

    speed: float = 0.6  # [m/s] cruise speed
    lookahead: float = 0.7  # [m] pure-pursuit look-ahead distance
    track_width: float = 0.27  # [m]
    wheel_speed_max: float = 1.2  # [m/s] action scale of the env
    turn_in_place: float = math.radians(70.0)  # [rad] beyond this heading error, turn on the spot

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 0.0, 5.0, low_open=True)
        check_range("lookahead", self.lookahead, 0.05, 10.0)


class OraclePursuit:
    """Pure pursuit of the mission path from the true pose."""

    def __init__(self, config: OracleConfig | None = None) -> None:
        self.config = config or OracleConfig()
        self.path: MissionPath | None = None
        self.progress = 0.0

    def reset(self, info: dict[str, Any]) -> None:
        """Start an episode on the mission path of ``info`` (the env's, padded to a fixed size
        and counted by ``mission_path_count``, or any (m, 2) array of points)."""
        points = info["mission_path"]
        self.path = MissionPath(points[: info.get("mission_path_count", len(points))])
        self.progress = 0.0

    def act(self, info: dict[str, Any]) -> np.ndarray:
        """Wheel-speed action in [-1, 1]² towards the look-ahead point."""
        if self.path is None:
            raise RuntimeError("call reset(info) with the info of env.reset() first")
        cfg = self.config
        x, y, theta = (float(v) for v in info["pose"])
        s, _ = self.path.project(x, y, self.progress - 1.0, self.progress + 3.0)
        self.progress = max(self.progress, s, float(info.get("progress", 0.0)))
        gx, gy, _ = self.path.point_at(self.progress + cfg.lookahead)
        alpha = math.atan2(gy - y, gx - x) - theta
        alpha = (alpha + math.pi) % (2.0 * math.pi) - math.pi
        if abs(alpha) > cfg.turn_in_place:
            v, omega = 0.0, math.copysign(1.5, alpha)
        else:
            distance = max(math.hypot(gx - x, gy - y), 1e-3)
            v = cfg.speed * max(0.3, math.cos(alpha))
            omega = 2.0 * v * math.sin(alpha) / distance
        half = 0.5 * cfg.track_width * omega
        action = np.array([v - half, v + half]) / cfg.wheel_speed_max
        return np.clip(action, -1.0, 1.0).astype(np.float32)
