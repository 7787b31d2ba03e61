"""Physics against closed form: Eq. (1) kinematics with motor lag, and stalks that stop a robot."""

import dataclasses
import math

import numpy as np
import pytest

from cropnav_gym.sim.field import TERRAINS, Field, FieldSpec, TerrainPatch
from cropnav_gym.sim.robot import RobotSpec
from cropnav_gym.sim.world import NEAR_ORDER_BIN, World

#: The plant reduced to Eq. (1): no traction drift and none of the effects beyond it.
STEADY = RobotSpec(
    traction_variation=0.0,
    nu_speed_gain=0.0,
    nu_turn_gain=0.0,
    mu_speed_gain=0.0,
    icr_offset=0.0,
    side_slip_gain=0.0,
    yaw_disturbance=0.0,
    motor_gain_std=0.0,
    motor_deadband=0.0,
)


def world_on(terrain: str = "soil", robot: RobotSpec = STEADY, **field) -> World:
    spec = FieldSpec(headland_terrain=terrain, headland=30.0, **field)
    return World(Field(spec, np.random.default_rng(0)), robot)


def drive(world: World, left: float, right: float, seconds: float) -> None:
    for _ in range(round(seconds / 0.1)):
        world.step(left, right, 0.1)


def lagged_distance(v: float, t: float, tau: float) -> float:
    """∫ v·(1 − e^(−s/τ)) ds from 0 to t: distance of a first-order lag from rest."""
    return v * (t - tau * (1.0 - math.exp(-t / tau)))


@pytest.mark.parametrize("terrain", ["soil", "grass", "mud"])
def test_straight_drive_distance_is_mu_v_t(terrain):
    world = world_on(terrain)
    world.reset((-25.0, 0.38, 0.0), np.random.default_rng(0))
    drive(world, 0.8, 0.8, 10.0)
    x, y, theta = world.robot.pose
    mu = STEADY.mu_nominal * TERRAINS[terrain].mu
    assert x + 25.0 == pytest.approx(lagged_distance(mu * 0.8, 10.0, STEADY.motor_tau), rel=5e-3)
    assert y == pytest.approx(0.38, abs=1e-6)
    assert theta == pytest.approx(0.0, abs=1e-6)
    assert world.robot.mu == pytest.approx(mu)


@pytest.mark.parametrize("terrain", ["soil", "wet_grass"])
def test_turn_rate_is_nu_dv_over_track_width(terrain):
    world = world_on(terrain)
    world.reset((-15.0, 0.38, 0.0), np.random.default_rng(0))
    dv = 0.4
    drive(world, 0.3 - dv / 2, 0.3 + dv / 2, 3.0)
    nu = STEADY.nu_nominal * TERRAINS[terrain].nu
    expected = nu * dv / STEADY.track_width
    assert world.robot.body.angular_velocity == pytest.approx(expected, rel=5e-3)
    turned = world.robot.pose[2]
    assert turned == pytest.approx(lagged_distance(expected, 3.0, STEADY.motor_tau), rel=5e-3)


def steady_turn(robot: RobotSpec, left: float, right: float, seconds: float = 3.0) -> World:
    world = world_on(robot=robot)
    world.reset((-15.0, 0.38, 0.0), np.random.default_rng(0))
    drive(world, left, right, seconds)
    return world


def test_yaw_efficiency_falls_with_speed_and_turn_rate():
    robot = dataclasses.replace(STEADY, nu_speed_gain=0.2, nu_turn_gain=0.1)
    left, right = 0.1, 0.5  # v = 0.3 m/s, commanded turn (v_r − v_l)/L
    world = steady_turn(robot, left, right)
    turn = (right - left) / robot.track_width
    expected = robot.nu_nominal / (1.0 + 0.2 * 0.3 + 0.1 * turn) * turn
    assert world.robot.body.angular_velocity == pytest.approx(expected, rel=1e-3)


def test_linear_traction_falls_with_speed():
    robot = dataclasses.replace(STEADY, mu_speed_gain=0.1)
    world = steady_turn(robot, 0.8, 0.8)
    speed = math.hypot(*world.robot.body.velocity)
    assert speed == pytest.approx(robot.mu_nominal * (1.0 - 0.1 * 0.8) * 0.8, rel=1e-3)


def test_an_offset_centre_of_rotation_swings_the_body_centre_on_a_circle():
    robot = dataclasses.replace(STEADY, icr_offset=0.05)
    world = steady_turn(robot, -0.3, 0.3, seconds=2.0)
    omega = world.robot.body.angular_velocity
    # lateral velocity −x_ICR·ω: the centre circles the ICR at x_ICR ahead, speed x_ICR·|ω|
    assert math.hypot(*world.robot.body.velocity) == pytest.approx(0.05 * abs(omega), rel=1e-3)
    x, y, theta = world.robot.pose
    chord = math.hypot(x + 15.0, y - 0.38)
    assert chord == pytest.approx(2.0 * 0.05 * abs(math.sin(theta / 2.0)), rel=1e-2)


def test_side_slip_drifts_outwards_in_a_turn():
    robot = dataclasses.replace(STEADY, side_slip_gain=0.05)
    world = steady_turn(robot, 0.2, 0.4)
    vx, vy = world.robot.body.velocity
    omega = world.robot.body.angular_velocity
    # the velocity was set along the heading before the last 0.01 s substep turned the body
    theta = world.robot.pose[2] - omega * 0.01
    lateral = -math.sin(theta) * vx + math.cos(theta) * vy
    forward = math.cos(theta) * vx + math.sin(theta) * vy
    assert omega > 0.0 and lateral == pytest.approx(-0.05 * forward * omega, rel=1e-3)


def test_motor_gain_mismatch_curves_a_straight_command():
    robot = dataclasses.replace(STEADY, motor_gain_std=0.05)
    world = steady_turn(robot, 0.5, 0.5)
    gain_left, gain_right = world.robot.motor_gains
    assert gain_left != gain_right
    expected = robot.nu_nominal * 0.5 * (gain_right - gain_left) / robot.track_width
    assert world.robot.body.angular_velocity == pytest.approx(expected, rel=1e-3)


def test_commands_inside_the_deadband_do_not_move_the_robot():
    robot = dataclasses.replace(STEADY, motor_deadband=0.05)
    world = steady_turn(robot, 0.04, -0.04)
    assert math.hypot(*world.robot.body.velocity) < 1e-12
    assert world.robot.body.angular_velocity == 0.0 and world.robot.wheel_left == 0.0


def test_rough_ground_yaw_disturbance_grows_with_speed_and_is_correlated():
    robot = dataclasses.replace(STEADY, yaw_disturbance=0.1, yaw_disturbance_tau=0.3)
    world = world_on(robot=robot)
    runs = []
    for episode in range(8):  # 8 × 40 s at 0.6 m/s along the 30 m headland
        world.reset((-29.0, 0.38, 0.0), np.random.default_rng(episode))
        rates = []
        for _ in range(400):
            rates.extend(world.step(0.6, 0.6, 0.1).yaw_rates)
        runs.append(np.array(rates[50:]))  # once the motors are up to speed
    rates = np.concatenate(runs)
    speed = robot.mu_nominal * 0.6
    # the commanded turn is zero: the yaw rate is the disturbance alone, σ = gain · |v|
    assert np.std(rates) == pytest.approx(0.1 * speed, rel=0.15)
    # Gauss–Markov at the 100 Hz physics rate: lag-1 autocorrelation e^(−0.01/τ)
    lag1 = np.mean([np.corrcoef(r[:-1], r[1:])[0, 1] for r in runs])
    assert lag1 == pytest.approx(math.exp(-0.01 / 0.3), abs=0.01)


def test_turn_in_place_keeps_the_centre():
    world = world_on()
    world.reset((-15.0, 0.38, 0.0), np.random.default_rng(0))
    drive(world, -0.3, 0.3, 2.0)
    x, y, _ = world.robot.pose
    assert math.hypot(x + 15.0, y - 0.38) < 1e-6


def test_robot_driven_into_a_row_is_stopped_by_the_stalks():
    world = world_on(emergence=1.0, long_gap_rate=0.0)
    start = (30.0, 0.38 + 0.76, math.radians(60.0))  # lane 1, aimed at row 2
    world.reset(start, np.random.default_rng(0))
    drive(world, 0.6, 0.6, 6.0)
    x, y, _ = world.robot.pose
    speed = math.hypot(*world.robot.body.velocity)
    assert world.contacts > 0 and world.touching > 0
    assert speed < 0.05
    # the chassis never crosses row 2 at y = 1.52 m (its half width is 0.18 m)
    assert y < 1.52
    # the wheels keep spinning: encoders cannot tell a stuck robot
    assert world.robot.wheel_left == pytest.approx(0.6, rel=1e-3)
    # a free robot would have covered ≈ 3.3 m
    assert math.hypot(x - start[0], y - start[1]) < 1.0


def test_shallow_contact_slides_along_the_row():
    world = world_on(emergence=1.0, long_gap_rate=0.0)
    world.reset((30.0, 0.38 + 0.76, math.radians(6.0)), np.random.default_rng(0))
    drive(world, 0.6, 0.6, 8.0)
    x, y, _ = world.robot.pose
    assert world.contacts > 0
    assert x - 30.0 > 2.3  # it keeps moving along the lane: 2.9 m of the 4.6 m when free
    # (with friction the caught corner yaws it towards the row, but it does not go through)
    assert y < 1.52


def test_mud_patch_slows_the_robot():
    patch = TerrainPatch(kind="mud", x=-10.0, y=0.38, radius=6.0)
    world = world_on(terrain_patches=(patch,))
    world.reset((-12.0, 0.38, 0.0), np.random.default_rng(0))
    drive(world, 0.5, 0.5, 2.0)
    assert world.robot.mu == pytest.approx(STEADY.mu_nominal * TERRAINS["mud"].mu)


def test_traction_varies_slowly_around_nominal():
    robot = RobotSpec(mu_nominal=0.8, traction_variation=0.05, traction_tau=5.0)
    world = world_on(robot=robot)
    world.reset((-25.0, 0.38, 0.0), np.random.default_rng(1))
    mus = []
    for _ in range(6000):
        world.step(0.0, 0.0, 0.1)
        mus.append(world.robot.mu)
    mus = np.array(mus) / 0.8 - 1.0
    assert np.mean(mus) == pytest.approx(0.0, abs=0.02)
    assert np.std(mus) == pytest.approx(0.05, rel=0.3)
    # Gauss–Markov: lag-1 autocorrelation e^(−dt/τ), slow rather than white
    lag1 = np.corrcoef(mus[:-1], mus[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-0.1 / 5.0), abs=0.01)


def test_imu_truth_matches_motion():
    world = world_on()
    world.reset((-20.0, 0.38, 0.0), np.random.default_rng(0))
    truth = world.step(0.5, 0.5, 0.1)
    mu = STEADY.mu_nominal
    # first substep: the lag passes 1 − e^(−dt/τ) of the 0.5 m/s command within 10 ms
    gain = 1.0 - math.exp(-0.01 / STEADY.motor_tau)
    assert truth.accels[0, 0] == pytest.approx(mu * 0.5 * gain / 0.01, rel=1e-3)
    assert np.allclose(truth.accels[:, 1], 0.0, atol=1e-9)
    assert np.allclose(truth.yaw_rates, 0.0, atol=1e-9)
    assert truth.distance == pytest.approx(world.robot.pose[0] + 20.0, rel=1e-6)


def test_acceleration_is_limited_by_traction():
    world = world_on()
    world.reset((-20.0, 0.38, 0.0), np.random.default_rng(0))
    truth = world.step(1.2, 1.2, 0.1)
    # the lag asks for ≈ 10 m/s² in the first substep; the tyres give at most grip·g
    assert truth.accels[0, 0] == pytest.approx(TERRAINS["soil"].grip * 9.81, rel=1e-6)


def test_direct_chipmunk_calls_match_the_public_api(monkeypatch):
    from cropnav_gym.sim import chipmunk

    def trajectory() -> list:
        world = world_on(robot=RobotSpec(), emergence=1.0, long_gap_rate=0.0)
        world.reset((28.0, 0.38 + 0.76, math.radians(5.0)), np.random.default_rng(0))
        out = []
        for k in range(80):  # drives, turns and rubs along row 2
            truth = world.step(0.6, 0.5 + 0.2 * math.sin(k / 7), 0.1)
            out.append((*world.pose, world.contacts, *truth.accels[-1]))
        return out

    fast = trajectory()
    monkeypatch.setattr(chipmunk, "ENABLED", False)
    assert chipmunk.handles(world_on().space) is None
    assert trajectory() == fast


def test_lidar_neighbourhood_holds_every_stalk_in_range():
    spec = FieldSpec(emergence=0.8, long_gap_rate=0.05)
    world = World(Field(spec, np.random.default_rng(4)), STEADY)
    for pose in [(-3.0, 0.4, 0.0), (45.0, 2.3, 0.3), (88.0, 4.2, 3.0)]:
        world.reset(pose, np.random.default_rng(0))
        near = world.stalks_near(10.5, refresh=2.0)
        inside = world.field.stalks_near(pose[0], pose[1], 10.5)
        got = set(zip(near.x.tolist(), near.y.tolist(), strict=True))
        want = set(map(tuple, world.field.centres[inside].tolist()))
        assert want <= got
        # nearest first, to the order's resolution
        distance = np.hypot(near.x - pose[0], near.y - pose[1])
        assert np.all(np.diff(distance) > -NEAR_ORDER_BIN)
