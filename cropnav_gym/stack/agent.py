"""CropNavAgent: the whole stack of the paper's Fig. 2 as one policy over the env's observations.

Every control step runs the pipeline, one stage each, each returning a small frozen result
(:mod:`cropnav_gym.stack.telemetry`) that the step's :class:`Telemetry` is built from when it is
read: *estimate*, the localisation (:class:`~cropnav_gym.stack.localisation.Localiser`: the MHE
at the GNSS rate, the EKF at the IMU rate) gives the pose and μ, ν, Δθ; *perceive*, the LiDAR
gives the lane estimate and the in-row verdict, and the failure detector watches μ̂;
*supervise*, the supervisor picks the mode (or takes the caller's); *reference*, the mode's path
(perception, waypoint or recovery); *control*, the unified MPC, whose wheel commands are the
action. Before them the validity gate
(:meth:`ReadingGate.read <cropnav_gym.stack.gates.ReadingGate.read>`) checks every reading.

A step is two calls: :meth:`~CropNavAgent.sense` runs what does not depend on the mode (the
gate, estimate, perceive and the failure detector) and :meth:`~CropNavAgent.decide` the rest
(supervise, reference, control), so that a caller choosing the mode reads what this step sensed
before it chooses; :meth:`~CropNavAgent.act` is the two in a row.

The row perception, the localisation, the supervisor and the controller are seams
(:mod:`cropnav_gym.stack.components`): the constructor takes any object with their methods in
place of the stack's own.

It has the ``predict(observation, state=None, episode_start=None, deterministic=True)``
signature of stable-baselines3 policies, so ``evaluate_policy`` and the experiment runner treat
it like a trained agent. The mission comes from the observation's next two waypoints, so it
needs nothing but observations; :meth:`reset` with the env's reset ``info`` gives it the whole
mission at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.components import (
    ControllerComponent,
    LocalisationComponent,
    PerceptionComponent,
    SupervisorComponent,
)
from cropnav_gym.stack.control.mpc import Mpc
from cropnav_gym.stack.failure import FailureDetector
from cropnav_gym.stack.gates import RANGE_SLACK as _RANGE_SLACK
from cropnav_gym.stack.gates import SENSORS, WAYPOINT_MATCH, ReadingGate
from cropnav_gym.stack.localisation import Localiser
from cropnav_gym.stack.model import SkidSteer
from cropnav_gym.stack.perception.stage import LidarRowPerception
from cropnav_gym.stack.reference import (
    RecoveryPath,
    Reference,
    WaypointPath,
    hold_reference,
    perception_reference,
)
from cropnav_gym.stack.supervisor import Mode, Supervisor
from cropnav_gym.stack.telemetry import Control, Perception, StateEstimate, Supervision, Telemetry

__all__ = ["CropNavAgent", "Sensing"]


@dataclass(frozen=True)
class Sensing:
    """What a step found before its decision (:meth:`CropNavAgent.sense`): nothing in it
    depends on the mode the step then takes."""

    estimate: StateEstimate  # estimate: the pose and μ̂, ν̂, Δθ̂ this step is planned from
    perception: Perception  # perceive: the lane estimate and the in-row verdict
    failure: bool  # the failure detector's verdict on μ̂ this step (§II.B)


class CropNavAgent:
    """The CropNav stack as a policy: ``action, _ = agent.predict(observation)``.

    Args:
        config: Every parameter of the stack; None: the defaults.
        perception: The row perception; None: :class:`LidarRowPerception` on the config.
        localiser: The localisation; None: :class:`Localiser` on the config and the gate.
        supervisor: The supervisor's decision; None: :class:`Supervisor` on ``config.supervisor``.
        controller: The controller; None: the :class:`Mpc` on ``config.mpc`` and the robot's
            facts.

    Attributes:
        perception, localiser, supervisor, controller: The four components, given or built.
        gate: The validity gate every reading passes (the localisation's outlier tests too).
        failure: The failure detector on μ̂ (§II.B).
        recovery: The recorded path a recovery drives back.
        history: Every step's telemetry since :meth:`reset`, while ``record_history`` is set.
        restarts: The restarts after the robot was carried (told or detected) this episode.
    """

    # the last step's stage results and the gate's counts before and after it, which the
    # telemetry is built from when read; the telemetry once built
    _step: tuple[StateEstimate, Perception, Supervision, Reference, Control] | None
    _rejected_span: tuple[dict[str, int], dict[str, int]]
    _telemetry: Telemetry | None

    def __init__(
        self,
        config: AgentConfig | None = None,
        *,
        perception: PerceptionComponent | None = None,
        localiser: LocalisationComponent | None = None,
        supervisor: SupervisorComponent | None = None,
        controller: ControllerComponent | None = None,
    ) -> None:
        self.config = cfg = config or AgentConfig()
        self.skid = SkidSteer(track_width=cfg.track_width)
        self.horizon = cfg.mpc.prediction
        self.gate = ReadingGate(cfg.gates, cfg.lidar)
        self.localiser = Localiser(cfg, self.gate) if localiser is None else localiser
        self.perception = LidarRowPerception(cfg) if perception is None else perception
        self.failure = FailureDetector(cfg.failure)
        self.supervisor = Supervisor(cfg.supervisor) if supervisor is None else supervisor
        self.recovery = RecoveryPath(self.horizon, 1.0 / cfg.control_period, cfg.reference)
        self.controller = (
            Mpc(cfg.mpc, skid=self.skid, wheel_speed_max=cfg.wheel_speed_max)
            if controller is None
            else controller
        )
        self.history: list[Telemetry] = []
        self.record_history = False
        self.reset()

    def reset(self, info: dict[str, Any] | None = None) -> None:
        """Start an episode; ``info`` from ``env.reset`` gives the whole mission."""
        self._waypoints: list[np.ndarray] = []
        self._path: WaypointPath | None = None
        mission = None if info is None else info.get("mission")
        if info is not None and mission is not None:
            # the env pads the waypoints to a fixed size and counts them in mission_count
            count = info.get("mission_count", len(mission))
            for point in np.array(mission[:count], dtype=float):
                self._waypoints.append(point)
        # (k, 2) the mission from info: the gate takes only its waypoints, and no more are learnt
        self._known: np.ndarray | None = np.array(self._waypoints) if self._waypoints else None
        self.gate.reset(self._known)
        self.localiser.reset()
        self.perception.reset()
        self.failure.reset()
        self.supervisor.reset()
        self.recovery.reset()
        self.controller.reset()
        self._forget_step()
        self._undecided = False  # a step was sensed and waits for decide()
        self._sensing: Sensing | None = None  # its result (None: it waits for a fix)
        self._rejected_before: dict[str, int] = {}  # the gate's counts before it
        self.history = []
        self._command = (0.0, 0.0)  # last commanded (v, ω) of Eq. (1)
        self.restarts = 0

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
        mission's waypoints: estimate → perceive → supervise → reference → control; that is
        :meth:`sense` then :meth:`decide`.

        Args:
            obs: One observation of the env.
            mode: The navigation mode for this step, chosen by the caller in place of the
                supervisor (a learned supervisor, the row follower); None lets the supervisor
                choose. The supervisor takes it as a request (:meth:`Supervisor.update`):
                RECOVERY starts a recovery from this step's pose and, requested again, lets it
                run until its path is driven back or ``supervisor.recovery_timeout`` passes,
                then the in-row verdict picks the mode until RECOVERY is requested anew; IN_ROW or
                OUT_ROW abandons a running recovery. The supervisor's ablation switches do not
                restrict the caller.
        """
        self.sense(obs)
        return self.decide(mode)

    def sense(self, obs: dict[str, np.ndarray]) -> Sensing | None:
        """The first half of a step, every stage the mode does not change: the validity gate,
        the mission's waypoints, estimate, perceive, and the failure detector on μ̂ (§II.B).

        A caller that chooses the mode reads the result before :meth:`decide` finishes the
        step (the Supervisor task's features come from it).

        Args:
            obs: One (unbatched) observation of the env.

        Returns:
            What the stages found this step; None while the stack waits for its first valid
            fix and heading (:meth:`decide` then stands still).

        Raises:
            RuntimeError: The step sensed last has not been decided.
        """
        if self._undecided:
            raise RuntimeError("sense: the last sensed step is not decided yet (call decide())")
        localiser = self.localiser
        self._rejected_before = dict(self.gate.rejected)
        readings = self.gate.read(obs, localiser.nu * self._command[1])
        self._undecided, self._sensing = True, None
        if not localiser.started:
            if readings.fix is None or readings.compass is None:
                return None  # nowhere to start from: decide stands still
            localiser.start(readings.fix, readings.compass)
        self._learn_waypoints(readings.waypoints)
        command = self._command  # the (v, ω) of Eq. (1) commanded over the last step
        estimate = localiser.estimate(readings, command)
        if estimate.restarted:
            self._restart()
        perception = self.perception.perceive(readings, estimate, command)
        failure = self.failure.update(estimate.mu, command[0], self.config.control_period)
        self._sensing = Sensing(estimate=estimate, perception=perception, failure=failure)
        return self._sensing

    def decide(self, mode: Mode | None = None) -> np.ndarray:
        """The second half of the step :meth:`sense` began: supervise → reference → control.

        Args:
            mode: The caller's navigation mode for this step, or None (see :meth:`act`).

        Returns:
            The wheel-speed action in [-1, 1]²; a stop while the stack waits for a fix.

        Raises:
            RuntimeError: No sensed step waits to be decided.
            ValueError: ``mode`` is neither a Mode nor None (the step still waits).
        """
        if not self._undecided:
            raise RuntimeError("decide: no sensed step to decide (call sense(observation) first)")
        if mode is not None and not isinstance(mode, Mode):
            raise ValueError(f"mode: expected a Mode or None, got {mode!r}")
        sensing, self._sensing, self._undecided = self._sensing, None, False
        if sensing is None:
            self._command = (0.0, 0.0)
            self._forget_step()
            return np.zeros(2, np.float32)
        estimate, perception = sensing.estimate, sensing.perception
        supervision = self._supervise(sensing, mode)
        reference = self._reference(estimate, perception, supervision)
        control = self._control(estimate, reference)
        # the step's Telemetry is built from these when it is read (most steps nobody reads it)
        self._step = (estimate, perception, supervision, reference, control)
        self._rejected_span = (self._rejected_before, dict(self.gate.rejected))
        self._telemetry = None
        if self.record_history:
            self._telemetry = self._step_telemetry(*self._step)
            self.history.append(self._telemetry)
        return control.action

    def _forget_step(self) -> None:
        """No step to tell of (before the first, or while it waits for a fix): no telemetry."""
        self._step = None
        self._rejected_span = ({}, {})
        self._telemetry = None

    @property
    def telemetry(self) -> Telemetry | None:
        """What the stack thought and did in the last step; None before it moved."""
        if self._telemetry is None and self._step is not None:
            self._telemetry = self._step_telemetry(*self._step)
        return self._telemetry

    def _step_telemetry(
        self,
        estimate: StateEstimate,
        perception: Perception,
        supervision: Supervision,
        reference: Reference,
        control: Control,
    ) -> Telemetry:
        """The step's :class:`Telemetry` from its stages' results."""
        before, after = self._rejected_span
        return Telemetry(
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
            rejected={key: after[key] - before[key] for key in SENSORS},
        )

    def _restart(self) -> None:
        """The localisation started afresh (a carry, a detected jump, a lockout): perception,
        supervision, the recovery path and the controller start afresh too, keeping the
        mission and its progress."""
        self.perception.reset()
        self.failure.reset()
        self.supervisor.restart()
        self.recovery.reset()
        self.controller.reset()
        self.restarts += 1

    def _supervise(self, sensing: Sensing, requested: Mode | None) -> Supervision:
        """Supervise: the supervisor's mode (§II.D) from the failure verdict and the in-row
        verdict, or the caller's request, which the supervisor takes."""
        previous = self.supervisor.mode
        finished = self.recovery.active is False and previous is Mode.RECOVERY
        mode = self.supervisor.update(
            sensing.failure,
            sensing.perception.in_row,
            finished,
            self.config.control_period,
            requested,
        )
        return Supervision(failure=sensing.failure, previous_mode=previous, mode=mode)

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
        solution = self.controller.solve(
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
        top = cfg.wheel_speed_max
        # the fractions clipped to [-1, 1] as np.clip does, then rounded to float32
        fractions = (min(max(left / top, -1.0), 1.0), min(max(right / top, -1.0), 1.0))
        return Control(
            wheels=(float(left), float(right)),
            action=np.array(fractions, dtype=np.float32),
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
        self.localiser.carried()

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

    @property
    def command(self) -> tuple[float, float]:
        """The ``(v [m/s], ω [rad/s])`` of Eq. (1) last commanded, which the next step
        integrates."""
        return self._command

    @property
    def waypoints(self) -> np.ndarray:
        """``(k, 2)`` the mission's waypoints known so far (the reset ``info``'s, or those the
        observations have shown)."""
        return np.array(self._waypoints, dtype=float).reshape(-1, 2)

    def _learn_waypoints(self, waypoints: list[np.ndarray]) -> None:
        """Extend the waypoint path with the observation's next two (valid) waypoints when new."""
        changed = False
        # a mission the reset info gave is complete: the observation's waypoints are among
        # its own (and its first ones would otherwise be appended after its end)
        for point in [] if self._known is not None else waypoints:
            # new unless among the last few waypoints (the observation repeats the last one)
            if not any(np.hypot(*(point - w)) < WAYPOINT_MATCH for w in self._waypoints[-3:]):
                self._waypoints.append(point)
                changed = True
        if changed or self._path is None:
            # the path starts where the robot started and runs through every waypoint seen
            if self._path is None:
                start, progress = np.array(self.localiser.pose[:2]), 0.0
            else:
                start, progress = self._path.path.points[0], self._path.progress
            points = np.vstack([start, *self._waypoints])
            if not np.any(np.hypot(*np.diff(points, axis=0).T) > 1e-9):
                return  # every waypoint seen is where the robot is: no path yet, it holds
            self._path = WaypointPath(points, self.horizon, self.config.reference)
            self._path.progress = progress
