"""The pymunk world: a field's stalks as static circles, the robot, substeps and contacts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import pymunk

from cropnav_gym.geometry import StalkSet
from cropnav_gym.sim.field import Field
from cropnav_gym.sim.robot import Robot, RobotSpec

ROBOT_TYPE = 1
#: [m] Resolution of the nearest-first order of :meth:`World.stalks_near`.
NEAR_ORDER_BIN = 0.05
STALK_TYPE = 2


@dataclass
class StepTruth:
    """What happened during one control period, sampled at every physics substep."""

    yaw_rates: np.ndarray  # (k,) [rad/s]
    accels: np.ndarray  # (k, 2) body-frame acceleration, forward and left [m/s²]
    new_contacts: int  # chassis–stalk contacts that began during the period
    distance: float  # [m] path length driven by the chassis centre


class World:
    """A field and a robot in a pymunk space, advanced in fixed physics substeps."""

    def __init__(self, field: Field, robot_spec: RobotSpec, physics_rate: float = 100.0) -> None:
        self.field = field
        self.physics_dt = 1.0 / physics_rate
        self.space = pymunk.Space()
        self.space.iterations = 10
        # pymunk's default slop (0.1) is meant for pixels; in metres it would let the chassis
        # sink 10 cm into a row before contacts push back
        self.space.collision_slop = 0.0005
        static = self.space.static_body
        shapes = []
        for (x, y), r in zip(field.centres, field.radii, strict=True):
            shape = pymunk.Circle(static, float(r), (float(x), float(y)))
            shape.friction = 1.0  # pymunk multiplies the two: the chassis's is the coefficient
            shape.collision_type = STALK_TYPE
            shapes.append(shape)
        self.space.add(*shapes)
        self.robot = Robot(robot_spec, self.space, ROBOT_TYPE)
        self.space.on_collision(
            ROBOT_TYPE, STALK_TYPE, begin=_count_contact, separate=_end_contact, data=self
        )
        self.contacts = 0  # contacts begun since the world was built or reset
        self.touching = 0  # stalks touching the chassis right now
        self.time = 0.0  # [s]
        self._ticks = 0  # physics substeps since the reset
        self.pose = (0.0, 0.0, 0.0)  # the robot's pose, refreshed every step
        self.site = field.site(0.0, 0.0)  # conditions at the robot, refreshed every step
        self._near_centre = (math.inf, math.inf)
        self._near_radius = 0.0
        self._near = StalkSet(np.zeros(0), np.zeros(0), np.zeros(0))

    def reset(self, pose: tuple[float, float, float], rng: np.random.Generator) -> None:
        """Starts an episode at ``pose``; ``rng`` is the robot's generator (its processes
        split it into streams of their own, :meth:`Robot.reset`)."""
        self.robot.reset(rng)
        self.place(pose)
        self.contacts = 0
        self.time = 0.0
        self._ticks = 0

    def place(self, pose: tuple[float, float, float]) -> None:
        """Teleport the robot (the simulated person carrying it)."""
        self.robot.place(*pose)
        self.space.reindex_shapes_for_body(self.robot.body)
        self._update_site()

    def step(self, left: float, right: float, duration: float) -> StepTruth:
        """Drive with wheel-speed commands [m/s] for ``duration`` seconds, rounded to a whole
        number of physics substeps (at least one)."""
        robot = self.robot
        n = max(1, round(duration / self.physics_dt))
        dt = self.physics_dt
        robot.set_terrain(self.site.terrain, duration)
        robot.command(left, right)
        contacts_before = self.contacts
        trace = np.array(robot.run(self.space, n, dt))
        distance, yaw_rates, accels = _substep_kinematics(trace, dt)
        self._ticks += n
        # a count of substeps, not a running sum: no drift over hour-long episodes, so that the
        # sensors' schedules stay on their periods
        self.time = self._ticks * dt
        self._update_site()
        return StepTruth(yaw_rates, accels, self.contacts - contacts_before, distance)

    def _update_site(self) -> None:
        body = self.robot.body
        x, y = body.position
        self.pose = (float(x), float(y), float(body.angle))  # the robot's pose after the step
        self.site = self.field.site(x, y)

    def stalks_near(self, radius: float, refresh: float = 1.0) -> StalkSet:
        """The stalks within ``radius`` of the robot, nearest first (to ``NEAR_ORDER_BIN``),
        prepared for LiDAR scans; recomputed only when the robot has moved ``refresh`` m since
        the last query."""
        x, y, _ = self.pose
        cx, cy = self._near_centre
        if (x - cx) ** 2 + (y - cy) ** 2 > refresh * refresh or radius > self._near_radius:
            field = self.field
            idx = field.stalks_near(x, y, radius + refresh)
            offsets = field.centres[idx] - (x, y)
            # nearest first, to NEAR_ORDER_BIN: the LiDAR kernel then skips far stalks already
            # hidden. Binned distances sort as small integers, which numpy sorts by radix,
            # cheaper than a sort of floats.
            bins = np.sqrt(np.einsum("ij,ij->i", offsets, offsets)) / NEAR_ORDER_BIN
            keys = np.minimum(bins, np.iinfo(np.int16).max).astype(np.int16)
            idx = idx[np.argsort(keys, kind="stable")]
            centres = field.centres[idx]
            self._near = StalkSet(centres[:, 0], centres[:, 1], field.radii[idx])
            self._near_centre = (x, y)
            self._near_radius = radius
        return self._near


@numba.njit(cache=True, nogil=True)
def _substep_kinematics(trace: np.ndarray, dt: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Distance, yaw rates and body-frame accelerations from (vx, vy, θ) before and after
    each substep. Chipmunk moves a body with the velocity it had before the substep's
    impulses and turns it by ω·dt, so the distance and the yaw rates are exact."""
    n = trace.shape[0] - 1
    yaw_rates = np.empty(n)
    accels = np.empty((n, 2))
    distance = 0.0
    for i in range(n):
        vx, vy = trace[i, 0], trace[i, 1]
        distance += math.sqrt(vx * vx + vy * vy) * dt
        theta = trace[i + 1, 2]
        yaw_rates[i] = (theta - trace[i, 2]) / dt
        ax = (trace[i + 1, 0] - vx) / dt
        ay = (trace[i + 1, 1] - vy) / dt
        c, s = math.cos(theta), math.sin(theta)
        accels[i, 0] = c * ax + s * ay
        accels[i, 1] = c * ay - s * ax
    return distance, yaw_rates, accels


def _count_contact(arbiter: pymunk.Arbiter, space: pymunk.Space, world: World) -> None:
    world.contacts += 1
    world.touching += 1


def _end_contact(arbiter: pymunk.Arbiter, space: pymunk.Space, world: World) -> None:
    world.touching = max(0, world.touching - 1)
