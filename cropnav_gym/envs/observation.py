"""Lays out the CropNav observation and assembles it: the sensors' read order and spaces, the
key of the next waypoints, the bound of world coordinates, the readings taken and gathered."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.sensors import SenseContext, Sensor
from cropnav_gym.sim.world import StepTruth, World

#: [m] The least bound of world coordinates in the observation space; a field that reaches
#: farther widens it (:func:`coordinate_range`).
COORD_RANGE = 1.0e4


#: The order in which the sensors read within a step: the IMU first (its samples are the
#: step's physics substeps), then the others. Each sensor draws from streams of its own
#: (:mod:`cropnav_gym.streams`), so the order moves no reading. A sensor not named here reads
#: after these, in the order of the scenario's ``sensors``.
READ_ORDER: tuple[str, ...] = ("imu", "gnss", "lidar", "compass", "odometry")
#: The observation's key that is not a sensor's: the next two waypoints.
MISSION_KEY = "mission"


def coordinate_range(scenario: Scenario) -> float:
    """The bound [m] of world coordinates (GNSS position, waypoints) in the observation space.

    :data:`COORD_RANGE`, or twice the farthest that the scenario's field, its headlands and its
    mission's start can lie from the origin (the first row's start), if that is more: a margin
    for a GNSS error or a robot that drives off the field before it counts as lost. A
    randomised field is one plot within :class:`~cropnav_gym.sim.field.FieldSpec`'s limits,
    always inside :data:`COORD_RANGE`. Readings beyond the bound saturate there.
    """
    field = scenario.field
    rows = field.rows_per_plot
    width = sum(n - 1 for n in rows) * field.row_spacing + (len(rows) - 1) * field.plot_gap
    # an arc's sagitta is at most half the row length (its radius exceeds half of it)
    bend = 0.5 * field.row_length if field.curve == "arc" else abs(field.curve_amplitude)
    mission = scenario.mission
    margin = field.headland + mission.waypoint_margin + mission.start_distance
    return max(COORD_RANGE, 2.0 * (field.row_length + width + bend + margin))


def sensor_space(sensor: Sensor) -> spaces.Box:
    """The observation space of ``sensor``: the float32 range its readings saturate at."""
    reading_range = sensor.reading_range()
    return spaces.Box(reading_range.low, reading_range.high, dtype=np.float32)


def read_order(sensors: dict[str, Sensor]) -> list[Sensor]:
    """``sensors`` in the order they read within a step (:data:`READ_ORDER`)."""
    named = [sensors[name] for name in READ_ORDER if name in sensors]
    return named + [sensor for name, sensor in sensors.items() if name not in READ_ORDER]


def sense(world: World, truth: StepTruth | None, sensors: list[Sensor]) -> None:
    """Every sensor's newest readings at the world's simulated time, after the step whose
    physics ``truth`` is given (None at the reset); ``sensors`` in their read order."""
    robot = world.robot
    site = world.site
    context = SenseContext(
        time=world.time,
        pose=world.pose,
        exposure=site.exposure,
        clutter=site.clutter,
        wheel_speeds=(robot.wheel_left, robot.wheel_right),
        yaw_rates=None if truth is None else truth.yaw_rates,
        accels=None if truth is None else truth.accels,
        stalks_near=world.stalks_near,
    )
    for sensor in sensors:
        sensor.measure(context)


def mission_pairs(waypoints: np.ndarray, coord_range: float) -> np.ndarray:
    """The observation's (next, following) waypoint pair for each waypoint index, float32."""
    # clipped to the space's bound, which holds the whole field but for a limit raised past it
    bounded = np.clip(waypoints, -coord_range, coord_range)
    following = np.minimum(np.arange(1, len(bounded) + 1), len(bounded) - 1)
    return np.hstack([bounded, bounded[following]]).astype(np.float32)


def observe(
    sensors: dict[str, Sensor], pairs: np.ndarray, waypoint_s: np.ndarray, progress: float
) -> dict[str, np.ndarray]:
    """The observation: each sensor's, and the waypoint pair ahead of ``progress`` [m] (the
    mission's waypoints lie at arc lengths ``waypoint_s``)."""
    k = int(np.searchsorted(waypoint_s, progress + 1e-6))
    # copies (each sensor's observation() is one): a sensor not due this step holds its
    # last reading, and a caller that edits an observation in place must not edit the
    # env's reading nor the next observation
    observation = {name: sensor.observation() for name, sensor in sensors.items()}
    observation[MISSION_KEY] = pairs[min(k, len(pairs) - 1)].copy()
    return observation
