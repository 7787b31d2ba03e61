"""CropNavAgent: the whole stack of the paper's Fig. 2 as one policy over the env's observations.

Every control step runs the pipeline, one stage each, each returning a small frozen result
(:class:`StateEstimate`, :class:`Perception`, :class:`Supervision`, the reference generators'
``Reference``, :class:`Control`) that the step's :class:`Telemetry` is built from: *estimate*,
the MHE (at the GNSS rate) and the EKF (at the IMU rate) give the pose and μ, ν, Δθ;
*perceive*, the LiDAR gives the lane estimate and the in-row verdict; *supervise*, the failure
detector watches μ̂ and the supervisor picks the mode (or takes the caller's); *reference*, the
mode's path (perception, waypoint or recovery); *control*, the unified MPC, whose wheel
commands are the action.

It has the ``predict(observation, state=None, episode_start=None, deterministic=True)``
signature of stable-baselines3 policies, so ``evaluate_policy`` and the experiment runner treat
it like a trained agent. The mission comes from the observation's next two waypoints, so it
needs nothing but observations; :meth:`reset` with the env's reset ``info`` gives it the whole
mission at once.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from cropnav_gym.config import ConfigError, check_range, from_dict, load_yaml
from cropnav_gym.geometry import LidarGeometry
from cropnav_gym.readings import GNSS_LATLON_SIZE, GNSS_POSITION, GNSS_SIZE, GnssField
from cropnav_gym.stack.control.mpc import Mpc, MpcConfig
from cropnav_gym.stack.estimation.ekf import Ekf, EkfConfig
from cropnav_gym.stack.estimation.mhe import Mhe, MheConfig
from cropnav_gym.stack.failure import FailureConfig, FailureDetector
from cropnav_gym.stack.gates import RANGE_SLACK as _RANGE_SLACK
from cropnav_gym.stack.gates import SENSORS, GateConfig, ReadingGate
from cropnav_gym.stack.model import SkidSteer, wrap_angle
from cropnav_gym.stack.perception.inrow import InRowClassifier, InRowConfig, InRowResult
from cropnav_gym.stack.perception.rows import LaneEstimate, RowPerception, RowPerceptionConfig
from cropnav_gym.stack.reference import (
    RecoveryPath,
    Reference,
    ReferenceConfig,
    WaypointPath,
    hold_reference,
    perception_reference,
)
from cropnav_gym.stack.supervisor import Mode, Supervisor, SupervisorConfig

GNSS_FRESH = 0.05  # [s] a GNSS reading younger than this arrived during the last step
_WAYPOINT_MATCH = 1e-3  # [m] an observed waypoint this close to a known one is that one
_FIX_QUALITIES = (0.0, 1.0, 2.0, 3.0)  # none, single, float, RTK
_NO_WAYPOINTS = np.zeros((0, 2))  # no known mission: every waypoint in range is taken
_VALID, _OUT_OF_RANGE, _UNKNOWN = 0, 1, 2  # a mission waypoint's verdict


@numba.njit(cache=True, nogil=True)
def _all_between(values: np.ndarray, low: float, high: float) -> bool:
    """Whether every value lies in ``[low, high]`` (False for NaN)."""
    for value in values:  # noqa: SIM110 (a plain loop compiles to a tight one)
        if not (value >= low and value <= high):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _mission_verdicts(values: np.ndarray, limit: float, known: np.ndarray) -> np.ndarray:
    """The verdict on each of the observation's two waypoints ``values`` (x0, y0, x1, y1):
    out of range (not finite or beyond ``±limit``), not one of the ``known`` waypoints (when
    any are known), or valid. Compiled: it runs every step, and numpy spent ≈ 25 µs on it."""
    verdicts = np.zeros(2, dtype=np.int64)
    for i in range(2):
        x, y = values[2 * i], values[2 * i + 1]
        if not (abs(x) <= limit and abs(y) <= limit):
            verdicts[i] = _OUT_OF_RANGE
            continue
        if known.shape[0] == 0:
            continue
        verdicts[i] = _UNKNOWN
        for k in range(known.shape[0]):
            if math.hypot(known[k, 0] - x, known[k, 1] - y) < _WAYPOINT_MATCH:
                verdicts[i] = _VALID
                break
    return verdicts


#: Keys a stack config once had, by dotted path -> where the value lives now, or why it is gone.
#: A YAML that sets one gets a ConfigError saying so, not the bare "unknown key".
MOVED_KEYS = {
    "control_mu_min": "moved to mpc.mu_floor (one μ̂ floor, the MPC's)",
    "control_nu_min": "moved to mpc.nu_floor (one ν̂ floor, the MPC's)",
    "mpc.track_width": "moved to track_width (the robot's facts are the stack's, given to the MPC)",
    "mpc.wheel_speed_max": "moved to wheel_speed_max (the robot's facts are the stack's)",
    "reference.horizon": "moved to mpc.horizon (the references are sampled on the MPC's horizon)",
    "reference.dt": "moved to mpc.dt (the references are sampled on the MPC's horizon)",
    **{
        f"lidar.{name}": "the simulator's LiDAR parameter, set in the scenario's sensors.lidar; "
        "the stack takes only the beam geometry (n_beams, fov, range_min, range_max, mount_x)"
        for name in (
            "noise_std",
            "rate",
            "leaf_return_prob",
            "leaf_range_max",
            "occlusion_rate",
            "occlusion_duration",
            "occlusion_width",
            "occlusion_bearing_std",
        )
    },
}


@dataclass(frozen=True)
class AgentConfig:
    """Every parameter of the stack (loadable from YAML, e.g. ``agents/cropnav.yaml``).

    Each parameter has one owner: the robot's facts (``track_width``, ``wheel_speed_max``) and
    the control period are here and are given to the MPC, the recovery buffer and the EKF;
    the MPC's config owns the horizon the references are sampled on and the μ̂, ν̂ floors.
    """

    control_period: float = 0.1  # [s] the env's step
    imu_period: float = 0.01  # [s] IMU sample period
    wheel_speed_max: float = 1.2  # [m/s] the env's action scale, and the MPC's v_max
    track_width: float = 0.27  # [m] L
    mu_init: float = 0.95  # [-] μ̂ before the MHE has spoken
    nu_init: float = 0.85  # [-] ν̂ before the MHE has spoken
    # The paper decides in-row from the classifier's point count alone (§II.C–D), the lane
    # filter predicting through missing row lines. The options below are not in the paper: each
    # is off by default, named, and its measured effect is in docs/stack.md.
    # In-row only while the lane filter has had a row-line fit within rows.reacquire_after.
    inrow_requires_lane: bool = False
    # In-row only while |φ̂| is below this (the two row lines seen too obliquely to trust);
    # None: no limit.
    lane_phi_max: float | None = None  # [rad]
    # A person who carries the robot restarts it (the protocol tells the stack through
    # :meth:`CropNavAgent.carried`). With ``relocation_detector`` the stack also notices a jump
    # by itself — fixes this far from the estimate, or a compass this far from the estimated
    # heading, at consecutive epochs (one bad reading is not a jump) — and restarts its
    # estimators, perception and supervisor, keeping the learnt μ̂, ν̂, Δθ̂.
    relocation_detector: bool = False
    relocation_distance: float = 2.5  # [m]
    relocation_epochs: int = 2  # [-] consecutive fixes (or compass readings) that must be that far
    relocation_heading: float = 0.8  # [rad] ≈ 45°
    # The validity gate on every reading (README "Bad data"): ranges and outlier thresholds.
    gates: GateConfig = dataclasses.field(default_factory=GateConfig)
    # The LiDAR's beams (the simulator's LidarSpec.geometry, or a real sensor's), not its noise.
    lidar: LidarGeometry = dataclasses.field(default_factory=LidarGeometry)
    mhe: MheConfig = dataclasses.field(default_factory=MheConfig)
    ekf: EkfConfig = dataclasses.field(default_factory=EkfConfig)
    rows: RowPerceptionConfig = dataclasses.field(default_factory=RowPerceptionConfig)
    inrow: InRowConfig = dataclasses.field(default_factory=InRowConfig)
    failure: FailureConfig = dataclasses.field(default_factory=FailureConfig)
    supervisor: SupervisorConfig = dataclasses.field(default_factory=SupervisorConfig)
    reference: ReferenceConfig = dataclasses.field(default_factory=ReferenceConfig)
    mpc: MpcConfig = dataclasses.field(default_factory=MpcConfig)

    def __post_init__(self) -> None:
        check_range("control_period", self.control_period, 0.01, 1.0)
        check_range("imu_period", self.imu_period, 0.001, self.control_period)
        check_range("wheel_speed_max", self.wheel_speed_max, 0.01, 10.0)
        check_range("track_width", self.track_width, 0.01, 5.0)
        check_range("mu_init", self.mu_init, 0.05, 1.0)
        check_range("nu_init", self.nu_init, 0.05, 1.0)
        if type(self.lidar) is not LidarGeometry:
            # a sensor spec would carry its noise into the stack's config (and its hash)
            raise ValueError(
                f"lidar: expected a LidarGeometry (a sensor spec's .geometry), got "
                f"{type(self.lidar).__name__}"
            )
        if self.lane_phi_max is not None:
            check_range("lane_phi_max", self.lane_phi_max, 0.0, math.pi / 2, low_open=True)
        check_range("relocation_distance", self.relocation_distance, 0.1, 1e3)
        check_range("relocation_heading", self.relocation_heading, 0.05, math.pi)
        if isinstance(self.relocation_epochs, bool) or not isinstance(self.relocation_epochs, int):
            raise ValueError(
                f"relocation_epochs: must be an integer, got {self.relocation_epochs!r}"
            )
        check_range("relocation_epochs", self.relocation_epochs, 1, 100)

    @classmethod
    def from_yaml(cls, path: str | Path) -> AgentConfig:
        """The config a YAML file overrides the defaults with (any subset of the keys)."""
        return cls.from_mapping(load_yaml(path))

    @classmethod
    def from_mapping(cls, data: dict[str, Any] | None) -> AgentConfig:
        """The config from nested plain data; a key of :data:`MOVED_KEYS` is a ConfigError
        that says where it went."""
        for key in _dotted_keys(data):
            if key in MOVED_KEYS:
                raise ConfigError(f"agent.{key}: {MOVED_KEYS[key]}")
        return from_dict(cls, data, "agent")

    def ablation(self, name: str) -> AgentConfig:
        """The paper's ablations: ``"no_recovery"`` or ``"gnss_only"`` (with recovery)."""
        if name == "engineered":
            return self.engineered()
        switches = {
            "full": {},
            "no_recovery": {"recovery": False},
            "gnss_only": {"row_following": False},
        }
        if name not in switches:
            known = ", ".join([*switches, "engineered"])
            raise ValueError(f"ablation: unknown {name!r}; known: {known}")
        return dataclasses.replace(
            self, supervisor=dataclasses.replace(self.supervisor, **switches[name])
        )

    def engineered(self) -> AgentConfig:
        """This config with every rule the project had added to §II before the stack followed
        the paper, at the values it had then: the lane-tracking and φ̂ gates on the in-row
        verdict, the relocation detector, the classifier's hysteresis, the failure detector's
        confirmation time and the grace after a recovery (Table I's "engineered" row)."""
        return dataclasses.replace(
            self,
            inrow_requires_lane=True,
            lane_phi_max=0.6,
            relocation_detector=True,
            inrow=dataclasses.replace(self.inrow, hysteresis=10),
            failure=dataclasses.replace(self.failure, confirm_time=0.4),
            supervisor=dataclasses.replace(self.supervisor, grace=2.5),
        )


@dataclass(frozen=True)
class Telemetry:
    """What the stack thought and did in one step (for callers, logs and the renderer)."""

    mode: str
    pose: tuple[float, float, float]  # EKF estimate
    mu: float
    nu: float
    heading_offset: float  # Δθ̂ [rad]
    d_lane: float
    phi: float
    lane_valid: bool
    in_row: bool
    inrow_count: int
    failure: bool
    mhe_solver: str
    mhe_time: float  # [s] this step's MHE solve, 0 when none ran
    mpc_solver: str
    mpc_time: float  # [s]
    reference: np.ndarray  # (N + 1, 3) the reference the MPC tracked
    wheels: tuple[float, float]  # [m/s]
    # readings the validity gate dropped this step, per sensor (see stack/gates.py); "action"
    # counts a command the final guard replaced by a stop
    rejected: dict[str, int] = dataclasses.field(default_factory=dict)
    # the MPC's primary solver's verdict this step: "converged", or why not ("max_iter",
    # "line_search", "qp_max_iter", "not_finite"; casadi's return status with mpc.solver:
    # casadi); "not run" when the input was not finite
    mpc_status: str = ""


@dataclass(frozen=True)
class Readings:
    """One observation's readings after the validity gate: what may reach the estimators."""

    # (east, north, std, fix quality) of a valid fix, indexed by GnssField; None without one
    fix: np.ndarray | None
    fresh: bool  # the fix arrived during the last step
    compass: float | None  # [rad] a valid heading reading, None if dropped
    yaw_rates: np.ndarray  # (k,) gyro yaw rates, dropped samples predicted through
    lidar: np.ndarray  # (n_beams,) ranges, invalid beams as no return (range_max)
    waypoints: list[np.ndarray]  # the observation's valid waypoints


# The results of the pipeline's stages (:meth:`CropNavAgent.act`), from which the Telemetry is
# built. The reference stage returns the reference generators' own :class:`Reference`.


@dataclass(frozen=True)
class StateEstimate:
    """The estimation stage: the pose and traction parameters this step is planned from."""

    pose: tuple[float, float, float]  # EKF estimate (p_x [m], p_y [m], θ [rad])
    mu: float  # [-] μ̂, the MHE's latest (or mu_init before it has spoken)
    nu: float  # [-] ν̂
    heading_offset: float  # [rad] Δθ̂
    mhe_solver: str  # the solver of this step's MHE update; "" when none ran
    mhe_time: float  # [s] its solve time, 0 when none ran


@dataclass(frozen=True)
class Perception:
    """The perception stage: the lane filter's estimate and the in-row verdict."""

    lane: LaneEstimate  # d_lane, φ and whether a row line corrected the filter this step
    classifier: InRowResult  # the LiDAR classifier's own verdict and point count (§II.D)
    in_row: bool  # the verdict the supervisor takes: the classifier's, through any gate set


@dataclass(frozen=True)
class Supervision:
    """The supervision stage: the failure verdict and the mode for this step."""

    failure: bool  # the failure detector's verdict (μ̂ < μ_failure while commanded)
    previous_mode: Mode  # the mode of the previous step (a recovery starts on the change)
    mode: Mode  # the mode for this step: which reference the MPC tracks


@dataclass(frozen=True)
class Control:
    """The control stage: the MPC's command and the action it becomes."""

    wheels: tuple[float, float]  # [m/s] (v_l, v_r) after the final guard
    action: np.ndarray  # (2,) float32 wheel-speed fractions in [-1, 1]
    mpc_solver: str  # the attempt used ("condensed", "condensed-cold"), "previous" or "stop"
    mpc_time: float  # [s]
    mpc_status: str  # the primary solver's verdict (Telemetry.mpc_status)


class CropNavAgent:
    """The CropNav stack as a policy: ``action, _ = agent.predict(observation)``."""

    def __init__(self, config: AgentConfig | None = None) -> None:
        self.config = cfg = config or AgentConfig()
        self.lidar = cfg.lidar
        self.skid = SkidSteer(track_width=cfg.track_width)
        self.horizon = cfg.mpc.prediction
        self.mhe = Mhe(cfg.mhe)
        self.ekf = Ekf(cfg.ekf)
        self.rows = RowPerception(cfg.rows)
        self.inrow = InRowClassifier(cfg.inrow)
        self.failure = FailureDetector(cfg.failure)
        self.supervisor = Supervisor(cfg.supervisor)
        self.recovery = RecoveryPath(self.horizon, 1.0 / cfg.control_period, cfg.reference)
        self.mpc = Mpc(cfg.mpc, skid=self.skid, wheel_speed_max=cfg.wheel_speed_max)
        self.gate = ReadingGate(cfg.gates)
        self.telemetry: Telemetry | None = None
        self.history: list[Telemetry] = []
        self.record_history = False
        self.reset()

    def reset(self, info: dict[str, Any] | None = None) -> None:
        """Start an episode; ``info`` from ``env.reset`` gives the whole mission."""
        self.gate.reset()
        self.mhe.reset()
        self.rows.reset()
        self.inrow.reset()
        self.failure.reset()
        self.supervisor.reset()
        self.recovery.reset()
        self.mpc.reset()
        self.telemetry = None
        self.history = []
        self._started = False
        self._waypoints: list[np.ndarray] = []
        self._path: WaypointPath | None = None
        mission = None if info is None else info.get("mission")
        if info is not None and mission is not None:
            # the env pads the waypoints to a fixed size and counts them in mission_count
            count = info.get("mission_count", len(mission))
            for point in np.array(mission[:count], dtype=float):
                self._waypoints.append(point)
        self._command = (0.0, 0.0)  # last commanded (v, ω) of Eq. (1)
        self._commands_since_fix: list[tuple[float, float]] = []
        self._mu = self.config.mu_init
        self._nu = self.config.nu_init
        self._offset = 0.0
        self.restarts = 0  # restarts after the robot was carried (told or detected)
        self._carried = False  # told it was carried: restart at the next fresh fix
        self._far_fixes = 0  # consecutive fixes beyond relocation_distance
        self._known: np.ndarray | None = None  # (k, 2) the mission from info, fixed at the start
        self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The wheel-speed action for one observation (or a batch of one, as SB3 passes)."""
        batched = np.ndim(observation["lidar"]) == 2
        if batched:
            if len(observation["lidar"]) != 1:
                raise ValueError("CropNavAgent drives one robot: pass a batch of one")
            if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
                self.reset()
            observation = {key: value[0] for key, value in observation.items()}
        action = self.act(observation)
        return (action[None, :] if batched else action), state

    def act(self, obs: dict[str, np.ndarray], mode: Mode | None = None) -> np.ndarray:
        """The wheel-speed action in [-1, 1]² for one (unbatched) observation.

        The paper's pipeline (Fig. 2), one stage each, after the validity gate and the
        mission's waypoints: estimate → perceive → supervise → reference → control.

        Args:
            obs: One observation of the env.
            mode: The navigation mode for this step, chosen by the caller in place of the
                supervisor (a learned supervisor, the row follower); None lets the supervisor
                choose. The supervisor takes it as a request (:meth:`Supervisor.update`):
                RECOVERY starts a recovery from this step's pose and, requested again, lets it
                run until its path is driven back or ``supervisor.recovery_timeout`` passes,
                then the in-row verdict picks the mode until RECOVERY is chosen anew; IN_ROW or
                OUT_ROW abandons a running recovery. The supervisor's ablation switches do not
                restrict the caller.
        """
        before = dict(self.gate.rejected)
        readings = self._gated(obs)
        if not self._started:
            if readings.fix is None or readings.compass is None:
                # nowhere to start from: stand still until a valid fix and heading arrive
                self._command = (0.0, 0.0)
                self.telemetry = None
                return np.zeros(2, np.float32)
            self._start(readings.fix, readings.compass)
        self._learn_waypoints(readings.waypoints)
        command = self._command  # the (v, ω) of Eq. (1) commanded over the last step
        estimate = self._estimate(readings, command)
        perception = self._perceive(readings, estimate, command)
        supervision = self._supervise(estimate, perception, command, mode)
        reference = self._reference(estimate, perception, supervision)
        control = self._control(estimate, reference)
        self.telemetry = Telemetry(
            mode=supervision.mode.value,
            pose=estimate.pose,
            mu=estimate.mu,
            nu=estimate.nu,
            heading_offset=estimate.heading_offset,
            d_lane=float(perception.lane.d_lane),
            phi=float(perception.lane.phi),
            lane_valid=bool(perception.lane.updated),
            in_row=bool(perception.classifier.in_row),
            inrow_count=int(perception.classifier.count),
            failure=bool(supervision.failure),
            mhe_solver=estimate.mhe_solver,
            mhe_time=estimate.mhe_time,
            mpc_solver=control.mpc_solver,
            mpc_time=control.mpc_time,
            mpc_status=control.mpc_status,
            reference=reference.states,
            wheels=control.wheels,
            rejected={key: self.gate.rejected[key] - before[key] for key in SENSORS},
        )
        if self.record_history:
            self.history.append(self.telemetry)
        return control.action

    def _estimate(self, readings: Readings, command: tuple[float, float]) -> StateEstimate:
        """Estimate: on a fresh fix the MHE and the EKF's correction (GNSS rate), then the
        EKF's prediction through the step's IMU samples (IMU rate)."""
        cfg = self.config
        self._commands_since_fix.append(command)
        mhe_solver, mhe_time = self._fuse_fix(readings) if readings.fresh else ("", 0.0)
        self.ekf.predict_imu(command[0], readings.yaw_rates, self._mu, cfg.imu_period)
        if np.all(np.isfinite(self.ekf.state)) and np.all(np.isfinite(self.ekf.covariance)):
            self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())
        else:  # a guard behind the gate: the estimate never leaves the last finite one
            self.ekf.reset(*self._last_good)
        x, y, theta = (float(v) for v in self.ekf.state)
        return StateEstimate(
            pose=(x, y, theta),
            mu=self._mu,
            nu=self._nu,
            heading_offset=self._offset,
            mhe_solver=mhe_solver,
            mhe_time=mhe_time,
        )

    def _perceive(
        self, readings: Readings, estimate: StateEstimate, command: tuple[float, float]
    ) -> Perception:
        """Perceive: the lane filter and the in-row classifier on the scan (§II.C–D)."""
        cfg = self.config
        points = self.lidar.points(readings.lidar)
        lane = self.rows.update(points, command, estimate.mu, estimate.nu, cfg.control_period)
        classifier = self.inrow.update(points)
        in_row = classifier.in_row  # §II.D: the classifier alone, unless a gate is configured
        if cfg.inrow_requires_lane:
            in_row = in_row and lane.tracking
        if cfg.lane_phi_max is not None:
            in_row = in_row and abs(lane.phi) < cfg.lane_phi_max
        return Perception(lane=lane, classifier=classifier, in_row=in_row)

    def _supervise(
        self,
        estimate: StateEstimate,
        perception: Perception,
        command: tuple[float, float],
        requested: Mode | None,
    ) -> Supervision:
        """Supervise: the failure detector on μ̂ (§II.B), then the supervisor's mode (§II.D),
        or the caller's request, which the supervisor takes."""
        dt = self.config.control_period
        failure = self.failure.update(estimate.mu, command[0], dt)
        previous = self.supervisor.mode
        finished = self.recovery.active is False and previous is Mode.RECOVERY
        mode = self.supervisor.update(failure, perception.in_row, finished, dt, requested)
        return Supervision(failure=failure, previous_mode=previous, mode=mode)

    def _reference(
        self, estimate: StateEstimate, perception: Perception, supervision: Supervision
    ) -> Reference:
        """Reference: the mode's path over the horizon: the waypoints out of the rows, the lane
        centre in them, the recorded path driven back while recovering."""
        mode, pose = supervision.mode, estimate.pose
        if mode is Mode.RECOVERY and supervision.previous_mode is not Mode.RECOVERY:
            self.recovery.start(pose)
        if mode is not Mode.RECOVERY:
            self.recovery.record(pose)
        path = self._path
        if mode is Mode.OUT_ROW:
            if path is None:
                return hold_reference(pose, self.horizon)  # no mission yet: stay put
            return path.reference(pose)  # which follows the progress itself
        # in the rows and while recovering the mission's progress is still followed, so that
        # the waypoint path picks up where the robot is when it leaves them
        if path is not None:
            path.update_progress(pose)
        if mode is Mode.RECOVERY:
            return self.recovery.reference(pose)
        lane = perception.lane
        return perception_reference(
            pose, lane.d_lane, lane.phi, self.horizon, self.config.reference
        )

    def _control(self, estimate: StateEstimate, reference: Reference) -> Control:
        """Control: the unified MPC (Eq. (3)) tracks the reference; its wheel commands pass
        the final guard and become the action, and the command the next step integrates."""
        cfg = self.config
        solution = self.mpc.solve(
            np.array(estimate.pose),
            reference.states,
            reference.inputs,
            estimate.mu,  # the MPC floors μ̂ and ν̂ (mpc.mu_floor, mpc.nu_floor)
            estimate.nu,
        )
        left, right = solution.wheels
        limit = cfg.wheel_speed_max * _RANGE_SLACK
        if not self.gate.admit("action", (left, right), limit):
            left, right = 0.0, 0.0  # the final guard: a command that cannot be is a stop
        self._command = self.skid.command(left, right)
        action = np.clip(np.array([left, right]) / cfg.wheel_speed_max, -1.0, 1.0)
        return Control(
            wheels=(float(left), float(right)),
            action=action.astype(np.float32),
            mpc_solver=solution.solver,
            mpc_time=solution.solve_time,
            mpc_status=solution.status,
        )

    def set_applied_action(self, action: np.ndarray) -> None:
        """Tell the stack the robot was given ``action`` instead of what :meth:`act` returned
        (a residual policy's correction): from the next step on the MHE, EKF and lane filter
        integrate the command the robot actually received."""
        fractions = np.asarray(action, dtype=float).reshape(2)
        if not self.gate.admit("action", fractions, np.finfo(float).max):
            fractions = np.zeros(2)  # nothing to integrate but a stop
        fractions = np.clip(fractions, -1.0, 1.0)
        left, right = fractions * self.config.wheel_speed_max
        self._command = self.skid.command(float(left), float(right))

    def carried(self) -> None:
        """A person carried the robot (an intervention put it back on the path): like an
        operator who restarts it there, the stack restarts its estimators, perception and
        supervisor at the next GNSS fix, keeping μ̂, ν̂, Δθ̂ and the mission's progress."""
        self._carried = True

    def render_overlay(self) -> dict[str, Any]:
        """The mode and the reference path for the env's rendering.

        Use it as::

            env.unwrapped.set_render_overlay(**agent.render_overlay())
        """
        if self.telemetry is None:
            return {"mode": None, "reference": None}
        return {"mode": self.telemetry.mode, "reference": self.telemetry.reference[:, :2]}

    @property
    def rejected(self) -> dict[str, int]:
        """Readings the validity gate dropped this episode, per sensor (``"action"``: commands
        the final guard replaced by a stop)."""
        return dict(self.gate.rejected)

    def _gated(self, obs: dict[str, np.ndarray]) -> Readings:
        """The observation's readings through the validity gate's range checks (the outlier
        checks against the prediction come in :meth:`_fuse_fix`)."""
        gate, check = self.config.gates, self.gate
        gnss = np.asarray(obs["gnss"], dtype=np.float64).reshape(-1)
        fix = None
        # the local fields come first in both layouts; the stack navigates in local metres
        if gnss.shape == (GNSS_LATLON_SIZE,):
            gnss = gnss[:GNSS_SIZE]
        if (
            gnss.shape == (GNSS_SIZE,)
            and check.admit("gnss", gnss[GNSS_POSITION], gate.coordinate_max)
            and self._admit_gnss_status(gnss)
            and gnss[GnssField.FIX] > 0
        ):
            fix = gnss[: GnssField.AGE].copy()
        fresh = fix is not None and gnss[GnssField.AGE] < GNSS_FRESH
        heading = np.asarray(obs["compass"], dtype=np.float64).reshape(-1)[:1]
        valid = heading.size == 1 and check.admit("compass", heading, math.pi * _RANGE_SLACK)
        compass = float(heading[0]) if valid else None
        check.admit("odometry", obs["odometry"], gate.wheel_speed_range * _RANGE_SLACK)
        return Readings(
            fix=fix,
            fresh=fresh,
            compass=compass,
            yaw_rates=self._gated_yaw_rates(obs["imu"]),
            lidar=self._gated_lidar(obs["lidar"]),
            waypoints=self._gated_waypoints(obs["mission"]),
        )

    def _admit_gnss_status(self, gnss: np.ndarray) -> bool:
        """Whether the fix's reported std, quality and age are ones a receiver can report."""
        std, quality, age = (float(gnss[f]) for f in (GnssField.STD, GnssField.FIX, GnssField.AGE))
        valid = (
            0.0 <= std <= self.config.gates.gnss_std_max
            and quality in _FIX_QUALITIES
            and 0.0 <= age < math.inf
        )
        if not valid:
            self.gate.rejected["gnss"] += 1
        return valid

    def _gated_yaw_rates(self, imu: np.ndarray) -> np.ndarray:
        """The batch's yaw rates, a dropped sample replaced by the mean of the valid ones, or by
        the model's ν̂·ω when none is (the EKF predicts through it as without a gyro)."""
        samples = np.asarray(imu, dtype=np.float64)
        samples = samples.reshape(len(samples), -1) if samples.ndim else samples.reshape(1, 1)
        if samples.shape[1] != 6:
            self.gate.rejected["imu"] += len(samples)
            return np.full(len(samples), self._nu * self._command[1])
        good = self.gate.admit_imu(samples)
        rates = samples[:, 2]
        if good.all():
            return rates
        fill = float(np.mean(rates[good])) if good.any() else self._nu * self._command[1]
        return np.where(good, rates, fill)

    def _gated_lidar(self, ranges: np.ndarray) -> np.ndarray:
        """The scan with every invalid beam (non-finite, below range_min, beyond range_max) as
        no return."""
        spec = self.config.lidar
        ranges = np.asarray(ranges, dtype=np.float64).reshape(-1)
        low, high = spec.range_min / _RANGE_SLACK, spec.range_max * _RANGE_SLACK
        if _all_between(ranges, low, high):  # the usual scan: one compiled pass, no copies
            return ranges
        with np.errstate(invalid="ignore"):
            valid = (ranges >= low) & (ranges <= high)
        self.gate.rejected["lidar"] += int(len(valid) - np.count_nonzero(valid))
        return np.where(valid, ranges, spec.range_max)

    def _gated_waypoints(self, mission: np.ndarray) -> list[np.ndarray]:
        """The observation's valid waypoints: finite, in range and, when the reset ``info``
        gave the mission, one of its waypoints."""
        values = np.asarray(mission, dtype=np.float64).reshape(-1)
        if values.shape != (4,):
            self.gate.rejected["mission"] += 2
            return []
        known = self._known
        if not self._started and self._waypoints:
            known = np.array(self._waypoints)  # before the start: only what info gave
        verdicts = _mission_verdicts(
            values, self.config.gates.coordinate_max, _NO_WAYPOINTS if known is None else known
        )
        points = []
        for i, verdict in enumerate(verdicts):
            if verdict == _VALID:
                points.append(values[2 * i : 2 * i + 2].copy())
            else:  # out of range, or not a waypoint of the known mission
                self.gate.rejected["mission"] += 1
        return points

    def _fuse_fix(self, readings: Readings) -> tuple[str, float]:
        """The GNSS-rate estimation (MHE, then the EKF's correction) on a fresh fix, after the
        carry and relocation logic and the outlier gate; returns the MHE's solver and time."""
        cfg = self.config
        fix, compass = readings.fix, readings.compass
        if fix is None:  # `fresh` implies a fix; this tells the type checker so
            raise ValueError("_fuse_fix needs a reading with a fix")
        gnss_ok = True
        jumped = cfg.relocation_detector and self._relocated(fix, compass)
        if self._carried or jumped:
            if compass is None:
                return "", 0.0  # restart at the next fix that comes with a heading
            self._restart(fix, compass)
        elif self._far_fixes:
            return "", 0.0  # an outlier until the next fix confirms the jump: not fused
        else:
            gnss_ok, compass = self._outliers(fix, compass)
            if self.gate.locked_out("gnss") or self.gate.locked_out("compass"):
                # the readings have disagreed with the estimate for too long: the estimate is
                # what is wrong, as after a carry nobody told the stack about
                if compass is None:
                    return "", 0.0
                self._restart(fix, compass)
                gnss_ok = True
        if not gnss_ok and compass is None:
            return "", 0.0  # nothing left to fuse: the next epoch spans this one
        u_mean = np.mean(self._commands_since_fix, axis=0)
        span = cfg.control_period * len(self._commands_since_fix)
        estimate = self.mhe.update(
            (float(fix[GnssField.EAST]), float(fix[GnssField.NORTH])) if gnss_ok else None,
            float(fix[GnssField.STD]),
            compass,
            u_mean,
            span,
            gnss_fix=int(fix[GnssField.FIX]) if gnss_ok else 0,
        )
        self._commands_since_fix = []
        if estimate.success:
            self._mu, self._nu = float(estimate.mu), float(estimate.nu)
            self._offset = float(estimate.heading_offset)
            self.ekf.correct(np.asarray(estimate.state, dtype=float))
        return estimate.solver, estimate.solve_time

    def _outliers(self, fix: np.ndarray, compass: float | None) -> tuple[bool, float | None]:
        """The outlier gate on a fresh fix and the compass against the EKF's prediction:
        whether the fix is kept, and the compass reading if kept."""
        x, y, theta = self.ekf.state
        covariance = self.ekf.covariance
        variance = max(float(covariance[0, 0]), float(covariance[1, 1]))
        innovation = np.array([fix[GnssField.EAST] - x, fix[GnssField.NORTH] - y])
        gnss_ok = not self.gate.outlier(
            "gnss", self.gate.gnss_distance(innovation, float(fix[GnssField.STD]), variance)
        )
        if compass is not None:
            turned = wrap_angle(compass + self._offset - float(theta))
            heading = self.gate.compass_distance(turned, float(covariance[2, 2]))
            if self.gate.outlier("compass", heading):
                compass = None
        return gnss_ok, compass

    def _start(self, fix: np.ndarray, compass: float) -> None:
        heading = wrap_angle(compass + self._offset)
        self.ekf.reset(np.array([float(fix[GnssField.EAST]), float(fix[GnssField.NORTH]), heading]))
        self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())
        if self._waypoints and self._known is None:
            self._known = np.array(self._waypoints)  # the mission the reset info gave
        self._started = True

    def _relocated(self, fix: np.ndarray, compass: float | None) -> bool:
        """Whether fresh fixes or the compass have jumped away from the estimate at
        ``relocation_epochs`` consecutive epochs."""
        cfg = self.config
        x, y, theta = self.ekf.state
        moved = (
            math.hypot(float(fix[GnssField.EAST]) - x, float(fix[GnssField.NORTH]) - y)
            > cfg.relocation_distance
        )
        turned = compass is not None and (
            abs(wrap_angle(compass + self._offset - float(theta))) > cfg.relocation_heading
        )
        self._far_fixes = self._far_fixes + 1 if moved or turned else 0
        return self._far_fixes >= cfg.relocation_epochs

    def _restart(self, fix: np.ndarray, compass: float) -> None:
        """Start estimation, perception and supervision afresh where the fix and compass say
        the robot is, keeping μ̂, ν̂, Δθ̂, the mission and its progress."""
        pose = (
            float(fix[GnssField.EAST]),
            float(fix[GnssField.NORTH]),
            wrap_angle(compass + self._offset),
        )
        self.mhe.reset(pose, parameters=(self._mu, self._nu, self._offset))
        self.ekf.reset(np.array(pose))
        self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())
        self.rows.reset()
        self.inrow.reset()
        self.failure.reset()
        self.supervisor.restart()
        self.recovery.reset()
        self.mpc.reset()
        self.gate.clear("gnss")
        self.gate.clear("compass")
        self._far_fixes = 0
        self._carried = False
        self.restarts += 1

    def _learn_waypoints(self, waypoints: list[np.ndarray]) -> None:
        """Extend the waypoint path with the observation's next two (valid) waypoints when new."""
        changed = False
        # a mission the reset info gave is complete: the observation's waypoints are among
        # its own (and its first ones would otherwise be appended after its end)
        for point in [] if self._known is not None else waypoints:
            # new unless among the last few waypoints (the observation repeats the last one)
            if not any(np.hypot(*(point - w)) < _WAYPOINT_MATCH for w in self._waypoints[-3:]):
                self._waypoints.append(point)
                changed = True
        if changed or self._path is None:
            # the path starts where the robot started and runs through every waypoint seen
            if self._path is None:
                start, progress = self.ekf.state[:2].copy(), 0.0
            else:
                start, progress = self._path.path.points[0], self._path.progress
            points = np.vstack([start, *self._waypoints])
            if not np.any(np.hypot(*np.diff(points, axis=0).T) > 1e-9):
                return  # every waypoint seen is where the robot is: no path yet, it holds
            self._path = WaypointPath(points, self.horizon, self.config.reference)
            self._path.progress = progress


def _dotted_keys(data: Any, prefix: str = "") -> list[str]:
    """Every key of nested mappings, by dotted path (``mpc.track_width``)."""
    if not isinstance(data, dict):
        return []
    keys = []
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        keys += [dotted, *_dotted_keys(value, f"{dotted}.")]
    return keys


def load_agent(path: str | Path | None = None, ablation: str = "full") -> CropNavAgent:
    """A CropNavAgent from a YAML config (the defaults when None), with an ablation applied."""
    config = AgentConfig() if path is None else AgentConfig.from_yaml(path)
    return CropNavAgent(config.ablation(ablation))


__all__ = [
    "MOVED_KEYS",
    "AgentConfig",
    "Control",
    "CropNavAgent",
    "Perception",
    "StateEstimate",
    "Supervision",
    "Telemetry",
    "load_agent",
]
