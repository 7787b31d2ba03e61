"""The sensor interface: a sensor plugs into the env through its spec alone, the reading
clock keeps whole periods, and the GNSS observation's named fields are the receiver's."""

import ast
import dataclasses
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401 (registers the ids)
from cropnav_gym.config import ConfigError
from cropnav_gym.envs.cropnav_env import CropNavEnv
from cropnav_gym.envs.observation import READ_ORDER
from cropnav_gym.envs.scenario import RandomizeSpec, SensorsSpec
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.readings import GNSS_POSITION, GNSS_SIZE, GnssField
from cropnav_gym.sensors import (
    FIX_RTK,
    GNSS_AGE_MAX,
    Gnss,
    GnssReading,
    LidarSpec,
    ReadingClock,
    ReadingRange,
    SenseContext,
    SensorSetup,
)

SENSORS = Path(__file__).resolve().parents[2] / "cropnav_gym" / "sensors"


@dataclasses.dataclass(frozen=True)
class OdometerSpec:
    """A toy sensor: the distance [m] from the start, at 2 Hz, saturating at ``range_max``."""

    rate: float = 2.0  # [Hz]
    range_max: float = 50.0  # [m]

    def build(self, setup: SensorSetup) -> "Odometer":
        return Odometer(self, setup)


class Odometer:
    """Implements the :class:`~cropnav_gym.sensors.base.Sensor` protocol and records its calls."""

    def __init__(self, spec: OdometerSpec, setup: SensorSetup) -> None:
        self.spec = spec
        self.rate = spec.rate
        self.setup = setup
        self._clock = ReadingClock(spec.rate)
        self.rng = None
        self.times: list[float] = []  # when it read
        self.draws: list[float] = []  # one uniform of its own stream per reading
        self._start = (0.0, 0.0)
        self._reading = np.zeros(1, np.float32)

    def reading_range(self) -> ReadingRange:
        return ReadingRange.uniform(0.0, self.spec.range_max, (1,))

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng  # its own stream: what it draws moves no other sensor's readings
        self._clock.reset()
        self.times = []
        self.draws = []
        self._start = None

    def measure(self, context: SenseContext) -> None:
        if self._start is None:
            self._start = context.pose[:2]
        time = self._clock.newest(context.time)
        if time is not None:
            self.times.append(time)
            self.draws.append(float(self.rng.random()))
            x, y, _ = context.pose
            distance = math.hypot(x - self._start[0], y - self._start[1])
            self._reading = np.array([min(distance, self.spec.range_max)], np.float32)

    def observation(self) -> np.ndarray:
        return self._reading.copy()


@dataclasses.dataclass(frozen=True)
class SensorsWithOdometer(SensorsSpec):
    """The default suite plus the toy: the one config field a new sensor needs."""

    odometer: OdometerSpec = dataclasses.field(default_factory=OdometerSpec)


def test_a_new_sensor_plugs_in_through_its_spec(drive):
    scenario = load_scenario("default")
    plugged = CropNavEnv(scenario=dataclasses.replace(scenario, sensors=SensorsWithOdometer()))
    plain = CropNavEnv(scenario=scenario)
    space = plugged.observation_space["odometer"]
    assert space == gym.spaces.Box(0.0, 50.0, (1,), np.float32)
    odometer = plugged.sensors["odometer"]
    assert odometer.setup.coord_range == plugged.coord_range
    action = np.array([0.8, 0.8], np.float32)
    run, reference = (drive(env, action, 12, seed=4) for env in (plugged, plain))
    assert run.steps == reference.steps == 12
    # the sensor's own generator, keyed by its name under the episode's root
    assert odometer.rng is not plugged.np_random
    own = plugged.streams.sensor("odometer")
    # the observation's keys in the suite's order, the new sensor's before the mission
    keys = ["lidar", "gnss", "compass", "imu", "odometry", "odometer", "mission"]
    assert list(run.observations[0]) == keys
    for obs, expected in zip(run.observations[1:], reference.observations[1:], strict=True):
        assert obs in plugged.observation_space
        for key, value in expected.items():  # it draws, from a stream of its own
            np.testing.assert_array_equal(obs[key], value)
    obs = run.observations[-1]
    np.testing.assert_allclose(odometer.times, np.arange(3) * 0.5)  # 2 Hz over 1.2 s
    np.testing.assert_array_equal(odometer.draws, own.random(3))
    x, y, _ = plugged.world.pose
    start = plugged.mission.start
    moved = math.hypot(x - start[0], y - start[1])
    assert 0.5 < obs["odometer"][0] < moved  # the newest reading, 0.2 s old, is held


def test_the_default_sensors_are_the_scenarios_fields_in_order():
    env = gym.make("CropNav-v0").unwrapped
    names = [field.name for field in dataclasses.fields(SensorsSpec)]
    assert list(env.sensors) == names
    assert set(READ_ORDER) <= set(names)  # a sensor it does not name reads after these
    for name, sensor in env.sensors.items():
        assert sensor.spec == getattr(env.scenario.sensors, name)
        assert sensor.rate == sensor.spec.rate


def test_a_randomised_sensor_is_rebuilt_from_the_drawn_spec():
    env = gym.make("CropNav-RandomField-v0").unwrapped
    drawn = set()
    for seed in range(3):
        env.reset(seed=seed)
        assert env.gnss.spec == env.scenario.sensors.gnss
        drawn.add(env.gnss.spec.bias_std)
    assert len(drawn) == 3


def test_a_drawn_sensor_must_keep_its_observation_space(monkeypatch):
    # the shipped ranges draw no sensor parameter that moves a reading's range: a randomiser
    # that draws another beam count stands in for one that would
    draw = RandomizeSpec.draw

    def narrowing(self, scenario, rng):
        drawn = draw(self, scenario, rng)
        narrow = dataclasses.replace(drawn.sensors, lidar=LidarSpec(n_beams=11))
        return dataclasses.replace(drawn, sensors=narrow)

    env = CropNavEnv(scenario={"base": "random_field"})
    monkeypatch.setattr(RandomizeSpec, "draw", narrowing)
    with pytest.raises(ConfigError, match=r"drawn sensors\.lidar changes the range"):
        env.reset(seed=0)


def test_the_gnss_fields_are_the_receivers_reading():
    # the observation's names are the receiver's, but for the time, observed as an age
    assert [field.name.lower() for field in GnssField] == [*GnssReading._fields[:-1], "age"]
    assert GnssReading._fields[-1] == "time"
    assert GNSS_SIZE == 5 and list(range(5))[GNSS_POSITION] == [GnssField.EAST, GnssField.NORTH]
    env = gym.make("CropNav-Serpentine-v0").unwrapped
    space = env.observation_space["gnss"]
    assert space.shape == (GNSS_SIZE,)
    assert space.low[GnssField.EAST] == space.low[GnssField.NORTH] == -np.float32(env.coord_range)
    assert space.high[GnssField.STD] == Gnss.STD_MAX
    assert space.high[GnssField.FIX] == FIX_RTK
    assert space.high[GnssField.AGE] == np.float32(GNSS_AGE_MAX)
    env.reset(seed=2)
    for _ in range(7):  # 0.7 s: a 5 Hz fix is 0.1 s old
        obs, *_ = env.step(np.array([0.5, 0.5], np.float32))
    reading = env.sensors["gnss"].reading
    gnss = obs["gnss"]
    for field in GnssField:
        if field is not GnssField.AGE:
            assert gnss[field] == np.float32(getattr(reading, field.name.lower())), field
    assert gnss[GnssField.AGE] == pytest.approx(env.world.time - reading.time)
    assert gnss[GnssField.AGE] == pytest.approx(0.1)


def test_the_clock_reads_at_whole_periods():
    clock = ReadingClock(5.0)
    assert clock.newest(0.0) == 0.0
    assert clock.newest(0.1) is None
    assert clock.newest(0.45) == pytest.approx(0.4)  # the newest only: 0.2 is skipped
    assert clock.since_last(1.0) == pytest.approx([0.6, 0.8, 1.0])  # every one since
    assert clock.since_last(1.1) == []
    clock.reset()
    assert clock.since_last(0.25) == pytest.approx([0.0, 0.2])


def test_a_reading_range_is_float32_and_of_one_shape():
    with pytest.raises(ValueError, match="float32"):
        ReadingRange(np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="low"):
        ReadingRange(np.zeros(2, np.float32), np.ones(3, np.float32))


def test_the_sensors_know_nothing_of_gymnasium_nor_the_env():
    wrong = []
    for path in sorted(SENSORS.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            wrong += [
                f"{path.name}: {name}"
                for name in names
                if name.split(".")[0] == "gymnasium" or name.startswith("cropnav_gym.envs")
            ]
    assert not wrong
