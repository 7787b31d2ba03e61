"""Skid-steer robot: a pymunk body driven through traction-limited joints, with motor lag.

The commanded wheel speeds pass through each motor's deadband and gain and a first-order lag;
the resulting wheel speeds give the body velocity the ground would impose without obstacles.
Its core is the paper's Eq. (1),

    v = μ·(v_l + v_r)/2,   ω = ν·(v_r − v_l)/L,

and around it the effects a field robot shows and Eq. (1) leaves out, so that the stack's model
is not the plant (each value and its source in docs/realism.md):

- the yaw efficiency ν falls with speed and with the turn rate asked for (the instantaneous
  centres of rotation of the treads move outwards: Wang et al., Sensors 15(5), 2015);
- μ falls slightly with speed (longitudinal slip grows with the traction demanded);
- side slip: a lateral body velocity −x_ICR·ω from the centre of rotation lying off the body
  centre (Kozłowski & Pazderski, 2004), plus an outward drift −k·v·ω in turns;
- rough ground: a yaw-rate disturbance, a Gauss–Markov process per physics substep whose size
  grows with speed;
- motors: a per-episode gain mismatch between the two sides and a command deadband.

That velocity is given to a kinematic "control body" joined to the chassis by a pivot joint and a
gear joint. With their error correction switched off, the joints only match velocities, and their
``max_force`` is the traction limit: on open ground the chassis moves with the control body, about
as Eq. (1) says but not exactly; when it is pushed against stalks, the contact forces win and it
slides or stops while the wheels keep spinning, which is what the MHE's μ estimate must reveal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from cropnav_gym.config import Ref, bounded, check_limits
from cropnav_gym.sim import chipmunk
from cropnav_gym.sim.field import Terrain
from cropnav_gym.streams import split

GRAVITY = 9.81  # [m/s²]


@dataclass(frozen=True)
class RobotSpec:
    """A TerraSentia-like under-canopy robot."""

    length: float = bounded(0.508, 0.1, 3.0)  # [m] chassis, along the body x axis
    width: float = bounded(0.353, 0.1, 3.0)  # [m] chassis, across
    track_width: float = bounded(0.27, 0.05, Ref("width"))  # [m] L in Eq. (1)
    mass: float = bounded(14.0, 0.5, 2000.0)  # [kg]
    # [m/s] limit of each side's wheel surface speed
    wheel_speed_max: float = bounded(1.2, 0.05, 10.0)
    # [s] first-order lag from commanded to actual wheel speed
    motor_tau: float = bounded(0.1, 0.0, 2.0)
    mu_nominal: float = bounded(0.97, 0.05, 1.0)  # [-] linear traction coefficient on soil
    # [-] angular traction coefficient on soil (skid-steer yaw slip)
    nu_nominal: float = bounded(0.85, 0.05, 1.0)
    # [-] std of the slow relative variation of μ and ν
    traction_variation: float = bounded(0.03, 0.0, 0.3)
    # [s] correlation time of that variation
    traction_tau: float = bounded(8.0, 0.1, 1000.0, low_open=True)
    # [m] rounding of the outline (tyres, bumpers): shallow hits slide
    corner_radius: float = bounded(0.06, 0.0, (Ref("length", 0.45), Ref("width", 0.45)))
    # [-] friction coefficient of the outline against a stalk: the tyres stand proud of the
    # body at the corners, and rubber on the waxy rind of a corn stalk holds at about 0.3–0.4
    chassis_friction: float = bounded(0.35, 0.0, 2.0)
    # The plant beyond Eq. (1) (module docstring; values and sources in docs/realism.md).
    # [s/m] ν / (1 + this·|v| + nu_turn_gain·|ω|): the treads' centres of rotation move out
    nu_speed_gain: float = bounded(0.15, 0.0, 10.0)
    nu_turn_gain: float = bounded(0.05, 0.0, 10.0)  # [s/rad]
    mu_speed_gain: float = bounded(0.05, 0.0, 0.5)  # [s/m] μ · (1 − this·|v|)
    # [m] x_ICR, the centre of rotation ahead of the body centre: lateral velocity −x_ICR·ω
    icr_offset: float = bounded(0.02, Ref("length", -0.5), Ref("length", 0.5))
    # [s] outward drift in turns: lateral velocity −this·v·ω
    side_slip_gain: float = bounded(0.02, 0.0, 1.0)
    # [rad/s per m/s] std of the rough-ground yaw rate, per metre per second of speed
    yaw_disturbance: float = bounded(0.05, 0.0, 5.0)
    yaw_disturbance_tau: float = bounded(0.3, 0.01, 100.0)  # [s] its correlation time
    # [-] std of each side's motor gain error, drawn per episode
    motor_gain_std: float = bounded(0.02, 0.0, 0.2)
    # [m/s] wheel commands smaller than this do not turn a motor
    motor_deadband: float = bounded(0.02, 0.0, Ref("wheel_speed_max", 0.5))

    def __post_init__(self) -> None:
        check_limits(self)


class Robot:
    """The chassis, its drive joints and its motor and traction states."""

    def __init__(self, spec: RobotSpec, space: pymunk.Space, collision_type: int) -> None:
        self.spec = spec
        moment = pymunk.moment_for_box(spec.mass, (spec.length, spec.width))
        self.body = pymunk.Body(spec.mass, moment)
        inner = (spec.length - 2.0 * spec.corner_radius, spec.width - 2.0 * spec.corner_radius)
        self.shape = pymunk.Poly.create_box(self.body, inner, radius=spec.corner_radius)
        self.shape.friction = spec.chassis_friction
        self.shape.collision_type = collision_type
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.pivot = pymunk.PivotJoint(self.control, self.body, (0.0, 0.0), (0.0, 0.0))
        self.pivot.max_bias = 0.0
        self.gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        self.gear.max_bias = 0.0
        space.add(self.body, self.shape, self.control, self.pivot, self.gear)
        self.wheel_left = 0.0  # actual wheel surface speeds [m/s]
        self.wheel_right = 0.0
        self.command_left = 0.0  # commanded wheel speeds [m/s]
        self.command_right = 0.0
        self.variation = (0.0, 0.0)  # unit Gauss–Markov states of the μ, ν variation
        self.yaw_state = 0.0  # unit Gauss–Markov state of the rough-ground yaw disturbance
        self.motor_gains = (1.0, 1.0)  # this episode's left, right motor gains
        self._terrain: Terrain | None = None
        self._traction_rng: np.random.Generator | None = None
        self._yaw_rng: np.random.Generator | None = None
        # μ, ν of the ground (terrain and drift), before the speed and turn effects
        self._ground = (spec.mu_nominal, spec.nu_nominal)
        # The coefficients Eq. (1) would need to reproduce the last substep's motion (ground
        # truth for the estimators): the ground's, lowered by speed and turn rate.
        self.mu = spec.mu_nominal
        self.nu = spec.nu_nominal

    def place(self, x: float, y: float, theta: float) -> None:
        """Put the chassis at a pose, at rest, with the motors stopped."""
        self.body.position = (x, y)
        self.body.angle = theta
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.control.position = (x, y)
        self.control.angle = theta
        self.control.velocity = (0.0, 0.0)
        self.control.angular_velocity = 0.0
        self.wheel_left = self.wheel_right = 0.0
        self.command_left = self.command_right = 0.0

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the traction drift, the
    #: motors' mismatch, the rough-ground yaw disturbance.
    STREAMS = ("robot.traction", "robot.motors", "robot.yaw")

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode: one draw of ``rng`` roots the streams of the robot's processes
        (:attr:`STREAMS`); each draws its start now, then a fixed count per step (traction)
        or per physics substep (yaw)."""
        spec = self.spec
        traction, motors, yaw = split(rng, self.STREAMS)
        self._traction_rng, self._yaw_rng = traction, yaw
        self.variation = tuple(traction.standard_normal(2).tolist())
        self.yaw_state = float(yaw.standard_normal())
        errors = np.clip(spec.motor_gain_std * motors.standard_normal(2), -0.5, 0.5)
        self.motor_gains = (1.0 + float(errors[0]), 1.0 + float(errors[1]))
        self._terrain = None

    def set_terrain(self, terrain: Terrain, dt: float) -> None:
        """True μ, ν and traction limits for the next ``dt`` seconds on ``terrain``.

        Raises:
            RuntimeError: If called before :meth:`reset`.
        """
        rng = self._traction_rng
        if rng is None:
            raise RuntimeError("Robot.set_terrain called before Robot.reset")
        spec = self.spec
        decay = math.exp(-dt / spec.traction_tau)
        kick = math.sqrt(1.0 - decay * decay)
        z_mu, z_nu = rng.standard_normal(2).tolist()
        self.variation = (
            decay * self.variation[0] + kick * z_mu,
            decay * self.variation[1] + kick * z_nu,
        )
        mu = spec.mu_nominal * terrain.mu * (1.0 + spec.traction_variation * self.variation[0])
        nu = spec.nu_nominal * terrain.nu * (1.0 + spec.traction_variation * self.variation[1])
        self._ground = (min(max(mu, 0.02), 1.0), min(max(nu, 0.02), 1.0))
        self.mu, self.nu = self._ground
        if terrain is not self._terrain:
            self._terrain = terrain
            weight = spec.mass * GRAVITY
            self.pivot.max_force = terrain.grip * weight
            # both tracks push in opposite directions at ±L/2 to yaw the chassis
            self.gear.max_force = terrain.grip * weight * 0.5 * spec.track_width

    def command(self, left: float, right: float) -> None:
        """Commanded wheel speeds [m/s], clipped to the wheel-speed limit. What the motors
        then aim for passes each one's deadband and gain (:attr:`motor_targets`)."""
        limit = self.spec.wheel_speed_max
        self.command_left = min(max(left, -limit), limit)
        self.command_right = min(max(right, -limit), limit)

    @property
    def motor_targets(self) -> tuple[float, float]:
        """The wheel speeds [m/s] the motors settle to under the current commands."""
        deadband = self.spec.motor_deadband
        gain_left, gain_right = self.motor_gains
        left = 0.0 if abs(self.command_left) < deadband else gain_left * self.command_left
        right = 0.0 if abs(self.command_right) < deadband else gain_right * self.command_right
        return left, right

    def lag_gain(self, dt: float) -> float:
        """Exact discretisation of the first-order motor lag over ``dt``."""
        tau = self.spec.motor_tau
        return 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)

    def run(self, space: pymunk.Space, n: int, dt: float) -> list[tuple[float, float, float]]:
        """Advance the motors, the ground's velocity and the physics by ``n`` substeps of ``dt``.

        Before each substep the lagged wheel speeds set the control body's velocity: the
        ground velocity of Eq. (1) along the current heading, with the effects of the module
        docstring. Returns the chassis' (vx, vy, θ) before the first substep and after each one
        (n + 1 rows).

        Raises:
            RuntimeError: If called before :meth:`reset`.
        """
        rng = self._yaw_rng
        if rng is None:
            raise RuntimeError("Robot.run called before Robot.reset")
        spec = self.spec
        raw = chipmunk.handles(space, self.body, self.control)
        gain = self.lag_gain(dt)
        target_left, target_right = self.motor_targets
        left, right = self.wheel_left, self.wheel_right
        (mu, nu), track = self._ground, spec.track_width
        mu_effective, nu_effective = mu, nu
        decay = math.exp(-dt / spec.yaw_disturbance_tau)
        kick = math.sqrt(1.0 - decay * decay)
        kicks = (kick * rng.standard_normal(n)).tolist()
        yaw_state = self.yaw_state
        if raw is not None:
            lib = chipmunk.lib
            step, get_velocity, get_angle = (
                lib.cpSpaceStep,
                lib.cpBodyGetVelocity,
                lib.cpBodyGetAngle,
            )
            set_velocity, set_angular_velocity = lib.cpBodySetVelocity, lib.cpBodySetAngularVelocity
            space_handle, body, control = raw
            v = get_velocity(body)
            theta = get_angle(body)
            trace = [(v.x, v.y, theta)]
        else:
            body, control = self.body, self.control
            vx, vy = body.velocity
            theta = body.angle
            trace = [(vx, vy, theta)]
        # the hot loop of the env's step: constants and functions as locals
        mu_speed_gain, nu_speed_gain, nu_turn_gain = (
            spec.mu_speed_gain,
            spec.nu_speed_gain,
            spec.nu_turn_gain,
        )
        rough, icr_offset, side_slip_gain = (
            spec.yaw_disturbance,
            spec.icr_offset,
            spec.side_slip_gain,
        )
        cos, sin = math.cos, math.sin
        for i in range(n):
            left += gain * (target_left - left)
            right += gain * (target_right - right)
            wheel_speed = 0.5 * (left + right)
            turn = (right - left) / track
            magnitude = abs(wheel_speed)
            mu_effective = mu * max(1.0 - mu_speed_gain * magnitude, 0.0)
            nu_effective = nu / (1.0 + nu_speed_gain * magnitude + nu_turn_gain * abs(turn))
            speed = mu_effective * wheel_speed
            # |speed| = μ_eff·|wheel speed|, as μ_eff >= 0
            omega = nu_effective * turn + rough * (mu_effective * magnitude) * yaw_state
            lateral = -(icr_offset + side_slip_gain * speed) * omega
            cos_t, sin_t = cos(theta), sin(theta)
            ground = (speed * cos_t - lateral * sin_t, speed * sin_t + lateral * cos_t)
            yaw_state = decay * yaw_state + kicks[i]
            if raw is not None:
                set_velocity(control, ground)
                set_angular_velocity(control, omega)
                step(space_handle, dt)
                v = get_velocity(body)
                theta = get_angle(body)
                trace.append((v.x, v.y, theta))
            else:
                control.velocity = ground
                control.angular_velocity = omega
                space.step(dt)
                vx, vy = body.velocity
                theta = body.angle
                trace.append((vx, vy, theta))
        self.wheel_left, self.wheel_right = left, right
        self.yaw_state = yaw_state
        self.mu, self.nu = mu_effective, nu_effective
        return trace

    @property
    def pose(self) -> tuple[float, float, float]:
        x, y = self.body.position
        return float(x), float(y), float(self.body.angle)
