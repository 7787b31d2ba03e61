"""The CropNav Gymnasium environment."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cropnav_gym.config import ConfigError
from cropnav_gym.envs.action import real_action
from cropnav_gym.envs.episode_info import (
    INTERVENTION_NONE,
    REWARD_TERMS,
    mission_info,
    robot_info,
)
from cropnav_gym.envs.observation import (
    MISSION_KEY,
    coordinate_range,
    mission_pairs,
    observe,
    read_order,
    sense,
    sensor_space,
)
from cropnav_gym.envs.person import Person
from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.sensors import (
    FIX_NONE,
    Compass,
    CompassSensor,
    Gnss,
    GnssSensor,
    Imu,
    ImuSensor,
    Lidar,
    LidarSensor,
    Odometry,
    OdometrySensor,
    Sensor,
    SensorSetup,
)
from cropnav_gym.sim.field import Field
from cropnav_gym.sim.mission import MAX_WAYPOINTS, Mission
from cropnav_gym.sim.world import World
from cropnav_gym.streams import EpisodeStreams, draw_root

_S = TypeVar("_S")


class CropNavEnv(gym.Env):
    """Under-canopy navigation of a skid-steer robot through a cornfield.

    ## Description

    A 2D pymunk cornfield — rows of 2 cm stalks, by default 0.17 m apart in rows 0.76 m apart,
    92 % of seeds emerged and long gaps of 1–3 m, optionally curved, with headlands at both
    ends, terrain patches that change traction, and a canopy that degrades GNSS and clutters
    the LiDAR — and a TerraSentia-like skid-steer robot. Stalks are static circles; the chassis
    is a dynamic body. The robot must drive a mission: a list of waypoints, one at each row
    entry and one at each row exit, joined by straight lines (the paper's Fig. 7). A simulated
    person intervenes when the robot is stuck or lost. One step is ``scenario.control_period``
    (0.1 s) of simulated time, in pymunk substeps at ``scenario.physics_rate`` (100 Hz).

    The plant is not the paper's Eq. (1), ``v = μ·(v_l + v_r)/2``, ``ω = ν·(v_r − v_l)/L``:
    a plant that is the stack's own model would flatter the stack
    (:mod:`cropnav_gym.sim.robot`). Eq. (1), with the terrain's μ, ν under a slow random drift,
    gives the velocity of a kinematic control body that drives the chassis through a pivot and
    a gear joint whose ``max_force`` is the terrain's traction limit. Around it, ν falls with
    speed and turn rate, μ with speed, the body slips sideways in turns (a centre of rotation
    off the body centre and an outward drift), rough ground kicks its yaw rate, and the two
    motors differ in gain and have a deadband. So on open ground the robot moves about as
    Eq. (1) says, not exactly; pushed into a row, the stalks slide it along or stop it while
    its wheels keep spinning. Every value, with its source, is in docs/realism.md.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: left and right wheel-speed commands as fractions of the
    wheel-speed limit (``scenario.robot.wheel_speed_max``, 1.2 m/s). Values outside [-1, 1]
    are clipped, however large; NaN or inf, another shape, or a dtype that is not an integer or
    float (complex, bool, string, object) raise ``ValueError``
    (:func:`~cropnav_gym.envs.action.real_action`). The wheels follow the command through each
    motor's deadband and gain and a first-order lag (``robot.motor_tau``, 0.1 s).

    ## Observation Space

    A ``Dict`` of float32 ``Box`` es, each the newest reading of a sensor at its own rate:

    | key | shape | content | rate |
    |---|---|---|---|
    | ``lidar`` | (1081,) | ranges [m] over 270°, right to left; no return reads 10 m | 40 Hz |
    | ``gnss`` | (5,) | east, north [m], reported std [m], fix (0 none … 3 RTK), age [s] | 5 Hz |
    | ``compass`` | (1,) | heading [rad] minus the episode's constant offset Δθ | 20 Hz |
    | ``imu`` | (k, 6) | the k samples since the last step: gyro, accel xyz [rad/s, m/s²] | 100 Hz |
    | ``odometry`` | (2,) | measured left, right wheel speeds [m/s] | every step |
    | ``mission`` | (4,) | the next two waypoints (x₁, y₁, x₂, y₂) [m] | every step |

    Their errors, with the sensors' defaults (``scenario.sensors``):

    - ``lidar``: ranges 0.06–10 m, σ 1 cm; under the canopy, leaf returns short of the stalks
      and leaves on the window that blank a sector of beams.
    - ``gnss``: RTK (σ 2 cm) in the open; under the canopy a slow Gauss–Markov multipath bias
      (τ drawn in 30–60 s, σ up to 0.5 m, growing with the canopy's cover), degraded fixes
      (float, single), dropouts and a reported std that is too small.
    - ``compass``: Δθ drawn uniformly in ±20° per episode, σ 1° per reading.
    - ``imu``: k = 10 at the 0.1 s step (``sensors.imu.rate`` × ``control_period``); white noise and
      per-episode biases on each axis.
    - ``odometry``: a per-episode scale error per wheel and white noise; the wheels spin on
      when the robot is stuck.

    The world frame is local ENU metres: x east, y north, the rows along +x.

    A reading saturates at its sensor's range, as a real sensor's does, and each space is that
    range, so an observation is always inside its space, whatever the scenario: LiDAR
    [0, range_max]; GNSS position ±R, reported std [0, 100 m], fix [0, 3], age [0, 1e5 s];
    compass [−π, π]; IMU ±gyro_range, ±accel_range; odometry ±2 × the wheel-speed limit;
    mission ±R. R is :func:`~cropnav_gym.envs.observation.coordinate_range`: 10 km, or twice
    the field's reach if more.

    Each key but ``mission`` is a sensor of ``scenario.sensors``
    (:class:`~cropnav_gym.sensors.base.Sensor`; :attr:`~CropNavEnv.sensors`), which the env builds,
    resets, reads and observes through one interface, so a new sensor is one module and one field
    (docs/sensors.md); its space is the range it declares; the ``gnss`` fields' indices are
    :class:`~cropnav_gym.readings.GnssField`. With ``sensors.gnss.report: latlon`` (a field with a
    geodetic origin) ``gnss`` is (9,): those five, then latitude and longitude [deg] as float32
    pairs (:class:`~cropnav_gym.readings.GnssGeoField`; ``readings.gnss_latlon`` adds them up).

    ## Rewards

    A sum of named terms, each reported in ``info["rewards"]`` (weights in ``scenario.reward``):
    ``progress`` (+1 per metre of new progress along the mission path), ``contact`` (−0.5 per
    plant contact begun), ``intervention`` (−20 each), ``completion`` (+50 once).

    ## Starting State

    The robot stands at rest, motors stopped, ``mission.start_distance`` (2 m) before the first
    waypoint, facing along the first lane, with a random lateral offset (σ 5 cm) and heading
    error (σ 0.05 rad). Everything else random is drawn from the seed too: with
    ``scenario.randomize`` (``CropNav-RandomField-v0``) the episode's field, robot and sensor
    parameters; every stalk, gap and random terrain patch; the lanes of a random mission; the
    robot's traction drift and rough-ground yaw disturbance (their start), its two motors' gain
    mismatch; the GNSS bias's correlation time and start, the compass offset Δθ, the IMU's
    biases and the encoders' scale errors. Every random process draws from a stream of its own,
    keyed by its name under one root drawn from the seed (:data:`cropnav_gym.streams.STREAMS`
    lists them): the same seed gives the same field, start and disturbances at the same
    simulated time whatever the policy does, and a change of one process's parameter changes
    that process alone (docs/experiments.md, "Random streams").

    ## Reset options

    ``reset(seed=None, options=None)``: ``seed`` fixes the episode (the first reset without a
    seed draws one from the OS, a later one goes on from the env's generator); ``options`` is
    accepted for Gymnasium's signature and read by nothing: the scenario, fixed when the env
    is made, decides the episode, so another field or mission is another ``gym.make``.

    ## Episode End

    Terminates when the mission is complete (within ``intervention.goal_tolerance``, 0.5 m, of
    the end of the path) or, with ``intervention="terminate"``, at the first intervention. The
    env itself never truncates: ``gym.make`` truncates at the id's registered
    ``max_episode_steps``. An intervention happens when the robot is stuck (under 0.5 m of
    mission progress in 30 s, long enough for a recovery manoeuvre to work first) or lost
    (over 2 m from the mission path, or outside the field); with ``intervention="place"`` (the
    default, for evaluation) the person counts it and puts the robot back on the path 1 m
    ahead of its best progress (``scenario.intervention`` holds these values).

    After the end (``terminated``), as Gymnasium's own envs do, ``step`` warns once, goes on
    simulating and pays nothing more: every reward term is 0, no intervention happens or
    counts, and ``terminated`` stays True until ``reset()``. Vector envs reset a sub-env after
    its end and never step past it.

    ## Copies

    ``copy.deepcopy`` and ``pickle`` carry the episode as its root seed and the actions since
    the reset, and the copy replays them: it continues bit for bit as the original would (the
    pymunk space's cached contacts and joint impulses, which pymunk's own copy drops, are
    rebuilt exactly by the replay). A copy costs as many steps as the episode has run. What was
    changed from outside the env's methods (its world's internals) is not carried.

    ## Arguments

    - ``preset``: the scenario preset the env starts from (``default``, ``serpentine``,
      ``long_path``, ``random_field``); each id is registered with its own (its record's
      ``preset`` in :data:`~cropnav_gym.envs.registration.ENVS`); an unknown name raises
      ``ConfigError``.
    - ``scenario``: what changes the preset (:mod:`cropnav_gym.envs.scenario_loader`): a dict,
      a YAML file or the name of a scenario of ``envs/`` (``"gappy_stand"``) overrides it key
      by key (``base: <preset>`` names another preset to start from); a preset name or a
      :class:`~cropnav_gym.envs.scenario.Scenario` replaces it. Unknown keys and bad values
      raise ``ConfigError`` naming the dotted key, when the env is made.
    - ``intervention``: ``"place"`` or ``"terminate"``, overriding ``scenario.intervention.mode``.
    - ``render_mode``: ``"rgb_array"`` or ``"human"`` (pygame, the ``render`` extra; works
      headless), also under ``gymnasium.wrappers.RecordVideo``. An agent can draw its mode and
      reference path in the frames with :meth:`~CropNavEnv.set_render_overlay`.

    ## Info

    One structure at reset and at every step — the same keys, each of a fixed type, shape and
    dtype — so that vector envs batch it and datasets record it (``minari.DataCollector(env,
    record_infos=True)``). Scalars are Python ``float``, ``int`` or ``bool`` (numpy's bool
    scalar would batch as an object array); arrays are float64.

    - ``pose`` (3,): true x, y [m] and heading [rad]; ``velocity`` (2,): true forward speed
      [m/s] and yaw rate [rad/s].
    - ``mu``, ``nu`` (float): the true effective coefficients of the last substep: the
      ground's (the terrain's, under the slow drift), lowered by speed and turn rate; Eq. (1)
      with them gives the drive's speed and, the rough-ground kick aside, its yaw rate
      (Description). ``plot``, ``lane`` (int): where the
      robot is, −1 beside every plot; ``lane_offset`` (float) [m] from the lane centre, positive
      to the left, NaN beside every plot; ``in_row`` (bool): between two rows.
    - ``gnss_bias`` (2,) [m]: the latest epoch's multipath bias; ``compass_offset`` (float)
      [rad]: the episode's Δθ.
    - ``time`` [s], ``distance`` [m] driven, ``progress`` [m] along the mission path,
      ``path_length`` [m] (float); ``contacts``, ``interventions`` (int, so far);
      ``touching`` (bool): touching a plant now; ``is_success`` (bool): the mission is done.
    - ``intervention`` (int): this step's intervention, 0 none, 1 stuck, 2 lost;
      ``INTERVENTION_REASONS[code]`` is its name
      (:data:`~cropnav_gym.envs.episode_info.INTERVENTION_REASONS`); 0 at reset.
    - ``rewards`` (dict of float): every term of
      :data:`~cropnav_gym.envs.episode_info.REWARD_TERMS`, each 0.0 at reset.
    - ``mission`` (64, 2): the episode's waypoints [m], padded by repeating the last one;
      ``mission_count`` (int): how many, ``info["mission"][:info["mission_count"]]``.
      ``mission_path`` (65, 2): the mission path [m] (the start point, then the waypoints),
      padded alike; ``mission_path_count`` (int): its points. A padded path draws and
      measures as the path itself.

    ``mission`` and ``mission_path`` are per-episode constants: every step of an episode
    repeats them. A mission has at most
    :data:`~cropnav_gym.sim.mission.MAX_WAYPOINTS` (64) waypoints, 32 lanes; a scenario whose
    mission has more raises ``ConfigError`` at reset.

    ## Version History

    - v0: the first release (cropnav-gym 0.1.0), frozen: its episodes are recorded in
      ``tests/env_versions.json`` and a change that moves them makes a ``-v1``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        preset: str = "default",
        scenario: str | Path | dict[str, Any] | Scenario | None = None,
        intervention: str | None = None,
        render_mode: str | None = None,
    ) -> None:
        base = load_scenario(preset, scenario)
        if intervention is not None:
            if intervention not in ("place", "terminate"):
                raise ValueError(
                    f"intervention: must be 'place' or 'terminate', got {intervention!r}"
                )
            rules = dataclasses.replace(base.intervention, mode=intervention)
            base = dataclasses.replace(base, intervention=rules)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}"
            )
        self._init_args = {"scenario": base, "render_mode": render_mode}
        self.base_scenario = base
        self.scenario = base
        self.render_mode = render_mode
        self._wheel_max = base.robot.wheel_speed_max
        self.coord_range = coord = coordinate_range(base)
        # fixed for every episode: domain randomisation draws no field with an origin of its own
        frame = base.mission.frame() if base.sensors.gnss.report == "latlon" else None
        self._setup = SensorSetup(
            control_period=base.control_period,
            physics_rate=base.physics_rate,
            coord_range=coord,
            wheel_speed_max=self._wheel_max,
            to_latlon=None if frame is None else frame.latlon_of,
        )
        #: Every sensor by its field name in the scenario's ``sensors``, in that order: the
        #: order of the observation's keys; each sensor's stream is keyed by its name.
        self.sensors: dict[str, Sensor] = {}
        for field in dataclasses.fields(base.sensors):
            if field.name == MISSION_KEY:
                raise ConfigError(f"scenario.sensors.{MISSION_KEY}: the observation's own key")
            self.sensors[field.name] = getattr(base.sensors, field.name).build(self._setup)
        self._read_order = read_order(self.sensors)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        observed = {name: sensor_space(sensor) for name, sensor in self.sensors.items()}
        observed[MISSION_KEY] = spaces.Box(-coord, coord, (4,), np.float32)
        self.observation_space = spaces.Dict(observed)
        self.field: Field | None = None
        self.world: World | None = None
        self.mission: Mission | None = None
        #: The episode's simulated person: the robot's progress and the interventions.
        self.person: Person | None = None
        #: The episode's random streams (:mod:`cropnav_gym.streams`), rooted at the reset.
        self.streams: EpisodeStreams | None = None
        self._renderer = None
        self._overlay: dict[str, Any] = {}
        #: The clipped wheel-speed commands [m/s] of every step since the reset: what a copy
        #: replays.
        self._actions: list[tuple[float, float]] = []
        self._ended = False  # the episode has terminated: steps pay nothing more
        self._warned_ended = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        # one draw of np_random roots the episode: reset(seed=s) fixes it, reset() goes on
        obs, info = self._begin(draw_root(self.np_random))
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _begin(self, root: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Starts the episode of ``root``: its field, mission, robot and sensors."""
        self.streams = streams = EpisodeStreams(root)
        self._actions = []
        self._ended = self._warned_ended = False
        scenario = self.base_scenario
        if scenario.randomize is not None:
            scenario = scenario.randomize.draw(scenario, streams.component("scenario.randomize"))
            self._rebuild_sensors(scenario)
        self.scenario = scenario
        self.field = Field(scenario.field, streams.component("field"))
        self.world = World(self.field, scenario.robot, scenario.physics_rate)
        self.mission = mission = Mission.build(
            scenario.mission, self.field, streams.component("mission")
        )
        waypoints, path_points = mission.waypoints, mission.path.points
        if len(waypoints) > MAX_WAYPOINTS:
            raise ConfigError(
                f"scenario.mission: {len(waypoints)} waypoints ({len(waypoints) // 2} lanes), "
                f"more than the {MAX_WAYPOINTS} an episode carries; drive fewer lanes "
                "(mission.n_lanes or mission.lanes)"
            )
        self._mission_info = mission_info(waypoints, path_points)
        self._mission_obs = mission_pairs(waypoints, self.coord_range)
        self.world.reset(self.mission.start, streams.component("robot"))
        for name, sensor in self.sensors.items():
            sensor.reset(streams.sensor(name))
        self.person = Person(scenario.intervention, mission.path, self.field)
        self._distance = 0.0
        self._overlay = {}
        sense(self.world, None, self._read_order)
        return self._observation(), self._info(dict.fromkeys(REWARD_TERMS, 0.0), INTERVENTION_NONE)

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        left, right = (float(v) for v in real_action(action, (2,)).tolist())
        left = min(max(left, -1.0), 1.0) * self._wheel_max
        right = min(max(right, -1.0), 1.0) * self._wheel_max
        if self._ended and not self._warned_ended:
            self._warned_ended = True
            gym.logger.warn(
                "step() called after the episode has ended (terminated = True): it pays nothing "
                "more; call reset() to start the next episode"
            )
        self._actions.append((left, right))
        result = self._advance(left, right)
        if self.render_mode == "human":
            self.render()
        return result

    def _advance(
        self, left: float, right: float
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """One step with wheel-speed commands ``left``, ``right`` [m/s], already clipped."""
        scenario = self.scenario
        truth = self.world.step(left, right, scenario.control_period)
        self._distance += truth.distance
        sense(self.world, truth, self._read_order)

        weights = scenario.reward
        rules = scenario.intervention
        x, y, _ = self.world.pose
        path = self.mission.path
        person = self.person
        gained, off_path = person.follow(x, y)
        rewards = {
            "progress": weights.progress * gained,
            "contact": weights.contact * truth.new_contacts,
            "intervention": 0.0,
            "completion": 0.0,
        }
        if self._ended:
            # after the end: no person, no reward; the episode stays ended until reset()
            obs = self._observation()
            info = self._info(dict.fromkeys(REWARD_TERMS, 0.0), INTERVENTION_NONE)
            return obs, 0.0, True, False, info
        terminated = False
        reason = person.reason(off_path, x, y, self.world.time)
        if reason != INTERVENTION_NONE:
            person.interventions += 1
            rewards["intervention"] = weights.intervention
            if rules.mode == "terminate":
                terminated = True
            else:
                person.place(self.world)
        if person.progress >= path.length - rules.goal_tolerance:
            rewards["completion"] = weights.completion
            terminated = True
        self._ended = terminated
        obs = self._observation()
        info = self._info(rewards, reason)
        return obs, float(sum(rewards.values())), terminated, False, info

    @property
    def ended(self) -> bool:
        """Whether the episode has terminated: a step now pays nothing (Episode End)."""
        return self._ended

    def __getstate__(self) -> dict[str, Any]:
        """The env as its construction, its generator and the episode's root and actions
        (Copies): pymunk's copy of a space drops its cached contacts and joint impulses."""
        return {
            "init": self._init_args,
            "spec": self.spec,
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "episode": None if self.streams is None else (self.streams.root, list(self._actions)),
            "overlay": self._overlay,
            "warned_ended": self._warned_ended,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Builds the env afresh and replays its episode: bit for bit the original's."""
        self.__init__(**state["init"])
        self.spec = state["spec"]
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        if state["episode"] is not None:
            root, actions = state["episode"]
            self._begin(root)
            for left, right in actions:
                self._advance(left, right)
            self._actions = actions
        self._overlay = state["overlay"]
        self._warned_ended = state["warned_ended"]

    def _rebuild_sensors(self, scenario: Scenario) -> None:
        """Build afresh each sensor whose spec the episode's draw changed (domain
        randomisation); its observation space, fixed at construction, must hold."""
        for name, sensor in self.sensors.items():
            spec = getattr(scenario.sensors, name)
            if spec == sensor.spec:
                continue
            rebuilt = spec.build(self._setup)
            box, space = sensor_space(rebuilt), self.observation_space[name]
            if not (np.array_equal(box.low, space.low) and np.array_equal(box.high, space.high)):
                raise ConfigError(
                    f"scenario.randomize: the drawn sensors.{name} changes the range of its "
                    "readings, which the observation space fixes when the env is made"
                )
            self.sensors[name] = rebuilt
        self._read_order = read_order(self.sensors)

    def _observation(self) -> dict[str, np.ndarray]:
        return observe(
            self.sensors, self._mission_obs, self.mission.waypoint_s, self.person.progress
        )

    def _info(self, rewards: dict[str, float], reason: int) -> dict[str, Any]:
        """The info of the Info section; ``rewards`` has every term, ``reason`` is a code."""
        world = self.world
        mission = self._mission_info
        return {
            **robot_info(world),
            "gnss_bias": self.gnss.bias.copy(),
            "compass_offset": self.compass.offset,
            "time": world.time,
            "distance": self._distance,
            "progress": self.person.progress,
            "path_length": self.mission.path.length,
            "contacts": world.contacts,
            "touching": world.touching > 0,
            "interventions": self.person.interventions,
            "intervention": reason,
            "is_success": self.person.progress
            >= self.mission.path.length - self.scenario.intervention.goal_tolerance,
            "rewards": rewards,
            # copies: an info shares no array with another, which a caller may keep and edit
            "mission": mission["mission"].copy(),
            "mission_count": mission["mission_count"],
            "mission_path": mission["mission_path"].copy(),
            "mission_path_count": mission["mission_path_count"],
        }

    def _sensor(self, name: str, kind: type[_S]) -> _S:
        """The sensor ``name``, which the caller needs to be a ``kind``."""
        sensor = self.sensors.get(name)
        if not isinstance(sensor, kind):
            raise TypeError(f"sensors.{name}: expected a {kind.__name__}, got {sensor!r}")
        return sensor

    @property
    def lidar(self) -> Lidar:
        """The LiDAR's model: its beam geometry, and its leaf occlusions as ground truth."""
        return self._sensor("lidar", LidarSensor).model

    @property
    def gnss(self) -> Gnss:
        """The GNSS receiver's model: its multipath bias as ground truth."""
        return self._sensor("gnss", GnssSensor).model

    @property
    def compass(self) -> Compass:
        """The compass's model: its offset Δθ as ground truth."""
        return self._sensor("compass", CompassSensor).model

    @property
    def imu(self) -> Imu:
        """The IMU's model: its biases as ground truth."""
        return self._sensor("imu", ImuSensor).model

    @property
    def odometry(self) -> Odometry:
        """The encoders' model: their scale errors as ground truth."""
        return self._sensor("odometry", OdometrySensor).model

    def set_render_overlay(
        self, mode: str | None = None, reference: np.ndarray | None = None
    ) -> None:
        """Let an agent show its navigation mode and reference path in the rendering."""
        self._overlay = {"mode": mode, "reference": reference}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to make()")
            return None
        if self.world is None:
            raise RuntimeError("call reset() before render()")
        from cropnav_gym.envs.rendering import Renderer, RenderFrame

        if self._renderer is None:
            self._renderer = Renderer(self.render_mode)
        x, y, theta = self.world.pose
        c, s = math.cos(theta), math.sin(theta)
        lidar = self._sensor("lidar", LidarSensor)
        mount = lidar.spec.mount_x
        origin = (x + mount * c, y + mount * s)
        body_points = lidar.model.points(lidar.observation())
        world_points = np.column_stack(
            [
                x + c * body_points[:, 0] - s * body_points[:, 1],
                y + s * body_points[:, 0] + c * body_points[:, 1],
            ]
        )
        reading = self._sensor("gnss", GnssSensor).reading
        px, py, _ = self.mission.path.point_at(self.person.progress)
        spec = self.scenario.robot
        frame = RenderFrame(
            pose=(x, y, theta),
            robot_size=(spec.length, spec.width),
            lidar_origin=origin,
            lidar_points=world_points,
            gnss=None if reading.fix == FIX_NONE else (reading.east, reading.north),
            gnss_std=reading.std,
            mission=self.mission.path.points,
            progress_point=(px, py),
            time=self.world.time,
            distance=self._distance,
            contacts=self.world.contacts,
            interventions=self.person.interventions,
            mode=self._overlay.get("mode"),
            reference=self._overlay.get("reference"),
        )
        return self._renderer.render(self.field, frame)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
