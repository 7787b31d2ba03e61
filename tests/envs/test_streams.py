"""Common random numbers: every random process of an episode draws from a stream of its own.

Driven by the ground-truth oracle (it reads ``info["pose"]``, so its path does not depend on
any sensor): a change of one process's parameter changes that process alone, bit for bit, and
two policies on one seed meet the same field, start, GNSS bias process, leaf candidates, robot
disturbances and sensor errors at the same simulated time.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401 (registers the ids)
from cropnav_gym import streams
from cropnav_gym.experiments.drivers import OracleDriver
from cropnav_gym.oracle import OracleConfig
from cropnav_gym.readings import GnssField
from cropnav_gym.sensors import Compass, Gnss, Imu, Lidar, Odometry
from cropnav_gym.sim.field import Field
from cropnav_gym.sim.mission import Mission
from cropnav_gym.sim.robot import Robot

SEED = 11
STEPS = 300  # 30 simulated seconds: into the first lane and well along it
SENSORS = ("lidar", "gnss", "compass", "imu", "odometry")


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in extra.items():
        merged[key] = _merge(merged[key], value) if isinstance(value, dict) else value
    return merged


def _truth(env: gym.Env, driver: OracleDriver) -> dict[str, Any]:
    """The ground truth of the processes after a step: the states the env reports."""
    env_u = env.unwrapped
    return {
        "gnss_state": env_u.gnss.state,
        "exposure": env_u.world.site.exposure,
        "clutter": env_u.world.site.clutter,
        "occluded": env_u.lidar.occluded,
        "variation": env_u.world.robot.variation,
        "yaw_state": env_u.world.robot.yaw_state,
    }


def rollout(drive, scenario: dict[str, Any], speed: float = 0.6, steps: int = STEPS) -> dict:
    """The oracle's episode on ``SEED``: every step's observation and the ground truth of the
    processes, keyed by name."""
    env = gym.make("CropNav-v0", scenario=scenario)
    env_u = env.unwrapped
    run = drive(env, OracleDriver(OracleConfig(speed=speed)), steps, seed=SEED, record=_truth)
    assert run.steps == steps and not run.done
    record = {key: [obs[key] for obs in run.observations[1:]] for key in SENSORS}
    record.update(
        {key: [info[key] for info in run.infos[1:]] for key in ("time", "pose", "gnss_bias")}
    )
    record.update({key: [truth[key] for truth in run.records] for key in run.records[0]})
    field = env_u.field
    result = {key: np.array(values) for key, values in record.items()}
    result.update(
        centres=field.centres,
        radii=field.radii,
        patches=field.patches,
        lanes=env_u.mission.lanes,
        start=env_u.mission.start,
        candidates=list(env_u.lidar.candidates),
        occlusions=list(env_u.lidar.occlusions),
        motor_gains=env_u.world.robot.motor_gains,
        imu_bias=env_u.imu.bias.copy(),
        compass_offset=env_u.compass.offset,
        odometry_scale=env_u.odometry.scale.copy(),
        gnss_tau=env_u.gnss.tau,
    )
    env.close()
    return result


@pytest.fixture(scope="module")
def baseline(drive) -> dict:
    return rollout(drive, {})


# (the sensor a parameter belongs to, the override): each changes its own sensor's readings
# and no other's
CHANGES = [
    ("lidar", {"sensors": {"lidar": {"occlusion_rate": 0.3}}}),
    ("lidar", {"sensors": {"lidar": {"noise_std": 0.03}}}),
    ("lidar", {"sensors": {"lidar": {"leaf_return_prob": 0.15}}}),
    ("gnss", {"sensors": {"gnss": {"bias_std": 0.8}}}),
    ("gnss", {"sensors": {"gnss": {"dropout_prob": 0.3}}}),
    ("compass", {"sensors": {"compass": {"noise_std": 0.05}}}),
    ("imu", {"sensors": {"imu": {"gyro_noise_std": 0.02}}}),
    ("odometry", {"sensors": {"odometry": {"noise_std": 0.05}}}),
]


@pytest.mark.parametrize(("owner", "change"), CHANGES, ids=lambda v: str(v))
def test_a_sensor_parameter_changes_its_own_readings_alone(baseline, owner, change, drive):
    changed = rollout(drive, change)
    np.testing.assert_array_equal(changed["pose"], baseline["pose"])  # the oracle's path
    for key in SENSORS:
        if key == owner:
            assert not np.array_equal(changed[key], baseline[key]), f"{change} moved no {key}"
        else:
            np.testing.assert_array_equal(changed[key], baseline[key], err_msg=key)


def test_the_gnss_bias_is_a_stream_apart_from_the_fix(drive):
    # dropouts and noise draw from the fix's stream: the bias process stays as it was ...
    dropouts = rollout(drive, {"sensors": {"gnss": {"dropout_prob": 0.3}}}, steps=120)
    plain = rollout(drive, {}, steps=120)
    np.testing.assert_array_equal(dropouts["gnss_state"], plain["gnss_state"])
    assert dropouts["gnss_tau"] == plain["gnss_tau"]
    # ... and a larger bias moves the positions but not the fix states, which follow the
    # exposure and the fix's own stream
    biased = rollout(drive, {"sensors": {"gnss": {"bias_std": 0.8}}}, steps=120)
    fix = GnssField.FIX
    np.testing.assert_array_equal(biased["gnss"][:, fix], plain["gnss"][:, fix])
    assert not np.array_equal(biased["gnss"][:, GnssField.EAST], plain["gnss"][:, GnssField.EAST])


def test_the_leaves_on_the_window_are_a_stream_apart_from_the_scan_noise(baseline, drive):
    # noise and leaf returns leave the leaf process as it was
    noisier = rollout(drive, {"sensors": {"lidar": {"noise_std": 0.03, "leaf_return_prob": 0.15}}})
    assert noisier["candidates"] == baseline["candidates"]
    assert noisier["occlusions"] == baseline["occlusions"]
    # and no leaves leave every scan that no leaf covers as it was, beam for beam
    clear = rollout(drive, {"sensors": {"lidar": {"occlusion_rate": 0.0}}})
    assert clear["occlusions"] == [] and baseline["occlusions"]
    uncovered = ~baseline["occluded"]
    assert uncovered.sum() < len(uncovered)
    np.testing.assert_array_equal(clear["lidar"][uncovered], baseline["lidar"][uncovered])


def test_field_start_and_episode_errors_are_the_seeds_whatever_else_changes(baseline, drive):
    # another policy, another sensor suite's parameters, another robot: the same field and
    # start, and the same per-episode errors of every process that did not change
    others = [
        rollout(drive, {}, speed=0.9, steps=20),
        rollout(drive, {"sensors": {"lidar": {"occlusion_rate": 0.3}}}, steps=20),
        rollout(drive, {"robot": {"yaw_disturbance": 0.2, "traction_variation": 0.1}}, steps=20),
    ]
    for other in others:
        np.testing.assert_array_equal(other["centres"], baseline["centres"])
        np.testing.assert_array_equal(other["radii"], baseline["radii"])
        assert other["patches"] == baseline["patches"]
        assert other["lanes"] == baseline["lanes"]
        assert other["start"] == baseline["start"]
        assert other["motor_gains"] == baseline["motor_gains"]
        np.testing.assert_array_equal(other["imu_bias"], baseline["imu_bias"])
        assert other["compass_offset"] == baseline["compass_offset"]
        np.testing.assert_array_equal(other["odometry_scale"], baseline["odometry_scale"])
        assert other["gnss_tau"] == baseline["gnss_tau"]


def test_the_field_planting_terrain_and_the_missions_lanes_and_start_are_apart(drive):
    plain = rollout(drive, {}, steps=1)
    patched = rollout(drive, {"field": {"random_patches": 6}}, steps=1)
    # random terrain patches draw from their own stream: every stalk stays where it was
    np.testing.assert_array_equal(patched["centres"], plain["centres"])
    assert len(patched["patches"]) == len(plain["patches"]) + 6
    gappy = rollout(drive, {"field": {"emergence": 0.7}}, steps=1)
    assert gappy["patches"] == plain["patches"]  # and the planting moves no patch
    assert len(gappy["centres"]) < len(plain["centres"])
    # the start's errors draw apart from the random lanes: a straight start keeps the lanes
    straight = rollout(
        drive, {"mission": {"start_lateral_std": 0.0, "start_heading_std": 0.0}}, steps=1
    )
    assert straight["lanes"] == plain["lanes"]
    assert straight["start"] != plain["start"]


@pytest.fixture(scope="module")
def two_policies(drive) -> tuple[dict, dict]:
    # many candidate leaves (1 per second) so that the comparison has events to compare
    leafy = {"sensors": {"lidar": {"occlusion_rate": 1.0}}}
    return rollout(drive, leafy, speed=0.4), rollout(drive, leafy, speed=0.8)


def test_two_policies_meet_the_same_gnss_bias_process(two_policies, drive):
    slow, fast = two_policies
    assert not np.array_equal(slow["pose"], fast["pose"])
    assert slow["gnss_tau"] == fast["gnss_tau"]
    # the unit Gauss–Markov state, epoch by epoch, bit for bit wherever each drove
    np.testing.assert_array_equal(slow["gnss_state"], fast["gnss_state"])
    # and so the same bias at equal exposure: info's bias over bias_std · exposure is that
    # one state, whatever exposure each robot had
    assert not np.array_equal(slow["exposure"], fast["exposure"])
    bias_std = 0.5  # the default's
    for run in (slow, fast):
        # the steps that end on an epoch (5 Hz, every other 0.1 s step), in the canopy
        epoch = np.round(run["time"] * 10.0).astype(int) % 2 == 0
        exposed = epoch & (run["exposure"] > 0.05)
        assert exposed.sum() > 50
        scaled = run["gnss_bias"][exposed] / (bias_std * run["exposure"][exposed, None])
        np.testing.assert_allclose(scaled, run["gnss_state"][exposed], rtol=1e-12)


def test_two_policies_meet_the_same_leaves_where_their_clutter_is_equal(two_policies, drive):
    slow, fast = two_policies
    # the candidate onsets are the same times, whatever the policy did
    times = [onset for onset, _, _ in slow["candidates"]]
    assert times == [onset for onset, _, _ in fast["candidates"]]
    assert len(times) >= 15
    same_clutter = 0
    covered = {"slow": -math.inf, "fast": -math.inf}
    for (onset, c_slow, taken_slow), (_, c_fast, taken_fast) in zip(
        slow["candidates"], fast["candidates"], strict=True
    ):
        clear = onset >= covered["slow"] and onset >= covered["fast"]
        if c_slow == c_fast and clear:
            same_clutter += 1
            assert taken_slow == taken_fast, onset
        for name, taken, record in (("slow", taken_slow, slow), ("fast", taken_fast, fast)):
            if taken:
                duration = dict(record["occlusions"])[onset]
                covered[name] = onset + duration
    assert same_clutter >= 10
    # deep in the rows both see the canopy's clutter: the same leaves, onset and duration
    both_deep = [
        (onset, duration)
        for onset, duration in slow["occlusions"]
        if (onset, duration) in fast["occlusions"]
    ]
    assert len(both_deep) >= 3


def test_two_policies_meet_the_same_robot_disturbances(two_policies, drive):
    slow, fast = two_policies
    assert slow["motor_gains"] == fast["motor_gains"]
    # the traction drift and the rough-ground state run on the steps' and substeps' clocks
    np.testing.assert_array_equal(slow["variation"], fast["variation"])
    np.testing.assert_array_equal(slow["yaw_state"], fast["yaw_state"])


def test_two_policies_meet_the_same_sensor_noise(two_policies, drive):
    slow, fast = two_policies
    np.testing.assert_array_equal(slow["imu_bias"], fast["imu_bias"])
    assert slow["compass_offset"] == fast["compass_offset"]
    np.testing.assert_array_equal(slow["odometry_scale"], fast["odometry_scale"])

    # the compass's noise: the reading less the true heading and the offset, step for step
    def compass_noise(run: dict) -> np.ndarray:
        error = run["compass"][:, 0].astype(np.float64) - run["pose"][:, 2] + run["compass_offset"]
        return np.angle(np.exp(1j * error))

    np.testing.assert_allclose(compass_noise(slow), compass_noise(fast), atol=1e-6)


def test_every_stream_that_draws_is_registered_and_described(drive):
    owners = (Lidar, Gnss, Compass, Imu, Odometry, Robot, Field, Mission)
    drawn = {name for owner in owners for name in owner.STREAMS}
    assert drawn <= set(streams.STREAMS)
    assert set(streams.STREAMS) - drawn == {"scenario.randomize"}  # the env draws it whole
    assert all(description.strip() for description in streams.STREAMS.values())
    with pytest.raises(KeyError, match="not registered"):
        streams.split(np.random.default_rng(0), ["sensors.lidar.unknown"])


def test_a_stream_is_keyed_by_its_name_not_its_place(drive):
    rng_state = np.random.default_rng(3).bit_generator.state
    first = streams.split(np.random.default_rng(3), ["sensors.gnss.bias", "sensors.gnss.fix"])
    alone = streams.split(np.random.default_rng(3), ["sensors.gnss.fix"])
    assert first[1].random() == alone[0].random()  # adding a stream moves no other
    assert np.random.default_rng(3).bit_generator.state == rng_state
    assert streams.stream_key("robot.yaw") == streams.stream_key("robot.yaw")
    assert (
        first[0].random()
        != streams.split(np.random.default_rng(4), ["sensors.gnss.bias"])[0].random()
    )


def test_streams_import_nothing_of_the_simulation(drive):
    tree = ast.parse(Path(streams.__file__).read_text())
    imported = {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
    } | {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not {name for name in imported if name and name.startswith("cropnav_gym")}
