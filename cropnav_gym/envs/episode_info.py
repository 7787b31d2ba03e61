"""Assembles the CropNav info's parts: its reward terms and intervention codes, the truth about
the robot, and the episode's mission padded to a fixed shape."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cropnav_gym.sim.mission import MAX_WAYPOINTS
from cropnav_gym.sim.world import World

#: The reward terms of ``info["rewards"]``, in order.
REWARD_TERMS: tuple[str, ...] = ("progress", "contact", "intervention", "completion")


#: ``info["intervention"]`` codes: ``INTERVENTION_REASONS[code]`` is the reason's name.
INTERVENTION_REASONS: tuple[str, ...] = ("none", "stuck", "lost")
INTERVENTION_NONE, INTERVENTION_STUCK, INTERVENTION_LOST = range(len(INTERVENTION_REASONS))


def padded(points: np.ndarray, rows: int) -> np.ndarray:
    """``points`` (k, 2) in a (rows, 2) float64 array whose rows after the k-th repeat the last
    point: the padded polyline draws and measures as the points themselves (no NaN, which
    compares unequal to itself and would make equal infos differ)."""
    padded = np.empty((rows, 2))
    padded[: len(points)] = points
    padded[len(points) :] = points[-1]
    return padded


def mission_info(waypoints: np.ndarray, path_points: np.ndarray) -> dict[str, Any]:
    """The episode's constants of the info: its waypoints and mission path, each padded to a
    fixed shape, with their counts."""
    return {
        "mission": padded(waypoints, MAX_WAYPOINTS),
        "mission_count": len(waypoints),
        "mission_path": padded(path_points, MAX_WAYPOINTS + 1),
        "mission_path_count": len(path_points),
    }


def robot_info(world: World) -> dict[str, Any]:
    """The truth about the robot in the info: its pose, velocity and traction, and where it
    is among the rows."""
    robot = world.robot
    x, y, theta = world.pose
    vx, vy = robot.body.velocity
    lane = world.site.lane
    return {
        "pose": np.array([x, y, theta]),
        "velocity": np.array(
            [vx * math.cos(theta) + vy * math.sin(theta), robot.body.angular_velocity]
        ),
        "mu": robot.mu,
        "nu": robot.nu,
        "plot": -1 if lane is None else lane.plot,
        "lane": -1 if lane is None else lane.lane,
        "lane_offset": math.nan if lane is None else float(lane.lateral_offset),
        "in_row": False if lane is None else bool(lane.in_row),
    }
