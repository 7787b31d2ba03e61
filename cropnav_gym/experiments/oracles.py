"""Privileged oracles of the learning tasks: each task's decision taken from the simulator's
truth instead of the observations.

A learned agent of a task replaces one decision of the CropNav stack; its oracle takes the same
decision from the env's ``info`` (the true pose, lane, in-row state, traction and progress),
which no navigation system has. What the oracle reaches on a task bounds what a better policy
for that decision could gain there, so the learned suite runs each oracle beside the task's
baselines and pairs it with the paper's stack: the difference is the task's headroom.

- :class:`SupervisorOracle` (``CropNav-Supervisor-v0``, the mode): the stack, its mode requested
  from the truth at the task's decision period, by the paper's rule (§II.D) with the truth in
  place of the failure detector's μ̂ and of the LiDAR in-row classifier.
- :class:`RowFollowOracle` (``CropNav-RowFollow-v0``, the wheels in a lane): the stack's MPC
  tracking the true lane centre line from the true pose, with the terrain's true μ, ν.
- :class:`AssistOracle` (``CropNav-Assist-v0``, a residual on the stack's command): the
  residual that moves the stack's command to the command of the stack's own mode taken from
  the truth (the MPC on the true pose, lane and traction), within the task's bounds.

Each reads what its docstring names and nothing else of the truth. They drive the base envs,
as the baselines do, so a seed gives oracle and baselines the same episode.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from cropnav_gym.envs.tasks import LEARNING_TASKS
from cropnav_gym.experiments.drivers import Driver, StackDriver
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.supervisor import Mode

#: The learning task whose decision period the supervisor oracle decides at.
SUPERVISOR_TASK = "CropNav-Supervisor-v0"

#: What every oracle's label starts with: tables and plots show it as privileged.
PRIVILEGED = "privileged oracle (reads the simulator's truth)"

#: [s] The window over which the supervisor oracle measures the true traction: the MHE's window
#: (10 intervals at the 5 Hz GNSS rate), over which the stack's μ̂ is estimated.
TRACTION_WINDOW = 2.0
#: [m] Travel between the two true samples that give the lane's direction (:class:`TrueLane`):
#: half a control step at cruise speed is 3 cm.
LANE_BASELINE = 0.02
#: The residual's bound of ``CropNav-Assist-v0`` by default (``AssistEnv(residual_scale=...)``),
#: as a fraction of the wheel-speed limit.
ASSIST_RESIDUAL_SCALE = 0.2


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class TrueLane:
    """The robot's offset and heading relative to its lane, from the truth: ``(d_lane, φ)`` in
    the stack's convention (:mod:`cropnav_gym.stack.perception.rows`: the lane's direction the
    nearer the robot's heading, d_lane positive left of its centre line).

    Reads ``info["pose"]``, ``info["lane_offset"]``, ``info["plot"]`` and ``info["lane"]``.
    The rows of every plot run along +x (:class:`cropnav_gym.sim.field.Plot`) and the true
    offset is positive towards +y; the lane's direction β (the +x sense) at the robot comes
    from two true samples ``ds`` apart: the offset changes by ``Δe = ds · sin(γ − β)`` along a
    displacement of direction γ, so ``β = γ − asin(Δe / ds)``, the solution with cos β > 0.
    Exact on straight lanes; on the fields' sine rows (curvature ≤ 0.03 /m) it lags by half
    the baseline. Before the robot has moved, β is 0 (the rows' axis).
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.direction = 0.0  # [rad] β, the lane's direction in the +x sense
        self._anchor: tuple[float, float, float, tuple[int, int]] | None = None

    def update(self, info: dict[str, Any]) -> tuple[float, float] | None:
        """``(d_lane [m], φ [rad])`` at this step, None beside every plot."""
        offset = float(info["lane_offset"])
        if not math.isfinite(offset):
            self._anchor = None
            return None
        x, y, theta = (float(v) for v in info["pose"])
        key = (int(info["plot"]), int(info["lane"]))
        anchor = self._anchor
        if anchor is None or anchor[3] != key:
            self._anchor = (x, y, offset, key)  # a new lane: its offset is not continuous
        else:
            dx, dy, de = x - anchor[0], y - anchor[1], offset - anchor[2]
            ds = math.hypot(dx, dy)
            if ds >= LANE_BASELINE:
                course = math.atan2(dy, dx)
                turn = math.asin(min(max(de / ds, -1.0), 1.0))
                candidates = (course - turn, course - math.pi + turn)
                self.direction = _wrap(max(candidates, key=math.cos))
                self._anchor = (x, y, offset, key)
        phi = _wrap(theta - self.direction)
        if abs(phi) <= 0.5 * math.pi:
            return offset, phi
        return -offset, _wrap(phi - math.pi)  # driving along −x: both change sign


class TrueMpc:
    """The stack's MPC and reference generators on the truth: the true pose, the true lane
    (:class:`TrueLane`), the terrain's true μ, ν (``info["mu"]``, ``info["nu"]``) and the
    mission's progress (``info["progress"]``); the mission path from the reset ``info``."""

    #: The keys of ``info`` it reads.
    reads = (
        "intervention",
        "pose",
        "lane_offset",
        "plot",
        "lane",
        "mu",
        "nu",
        "progress",
        "mission_path",
        "mission_path_count",
    )

    def __init__(self, config: AgentConfig) -> None:
        from cropnav_gym.stack.control.mpc import Mpc
        from cropnav_gym.stack.model import SkidSteer

        self.config = config
        self.horizon = config.mpc.prediction
        self.mpc = Mpc(
            config.mpc,
            skid=SkidSteer(track_width=config.track_width),
            wheel_speed_max=config.wheel_speed_max,
        )
        self.lane = TrueLane()
        self.path: Any = None  # the mission's WaypointPath

    def reset(self, info: dict[str, Any]) -> None:
        from cropnav_gym.stack.reference import WaypointPath

        self.mpc.reset()
        self.lane.reset()
        points = np.asarray(info["mission_path"][: info["mission_path_count"]], dtype=float)
        self.path = WaypointPath(points, self.horizon, self.config.reference)

    def action(self, info: dict[str, Any], mode: Mode) -> np.ndarray:
        """The wheel action in [-1, 1]² for ``mode``: the true lane's centre line in-row (the
        mission path where the robot is beside every plot), the mission path otherwise."""
        from cropnav_gym.stack.reference import perception_reference

        if self.path is None:
            raise RuntimeError("call reset(info) with the info of env.reset() first")
        if info["intervention"]:
            # the person carried the robot: its last sample and solution are of another place
            self.lane.reset()
            self.mpc.reset()
        pose = tuple(float(v) for v in info["pose"])
        lane = self.lane.update(info)
        path = self.path
        path.progress = max(path.progress, float(info["progress"]))
        if mode is Mode.IN_ROW and lane is not None:
            path.update_progress(pose)
            reference = perception_reference(
                pose, lane[0], lane[1], self.horizon, self.config.reference
            )
        else:
            reference = path.reference(pose)
        solution = self.mpc.solve(
            np.array(pose), reference.states, reference.inputs, info["mu"], info["nu"]
        )
        action = np.array(solution.wheels, dtype=float) / self.config.wheel_speed_max
        return np.clip(action, -1.0, 1.0).astype(np.float32)


class SupervisorOracle(StackDriver):
    """The CropNav stack, its mode chosen from the truth: the supervisor task's oracle.

    Every ``decision_steps`` control steps (the task's, 0.5 s) it requests a mode, as a
    learned supervisor does (:meth:`~cropnav_gym.stack.agent.CropNavAgent.act`), by the
    paper's rule (§II.D) with the truth in place of the estimates:

    1. a recovery it started runs until the supervisor ends it (its path driven back, or the
       timeout), or a person carries the robot (an intervention restarts the stack);
    2. a failure starts one: the terrain's true μ (``info["mu"]``) below ``μ_failure``, or the
       true traction over the last :data:`TRACTION_WINDOW` — the chassis' true travel
       (``info["distance"]``) over the travel the stack commanded — below ``μ_failure`` while
       it commanded at least ``min_command`` on average (the failure detector's threshold and
       condition on μ̂, the same ratio);
    3. in-row when the robot is truly between two rows of a plot, inside their length
       (``info["in_row"]``), the truth the LiDAR in-row classifier estimates;
    4. out-row otherwise.

    The rule has no term for the lane offset: the paper's has none, and in the rows the
    perception path is what brings an off-centre robot back to the centre, where the waypoint
    path would track the stack's canopy-biased GNSS estimate. The stack does everything else
    from the observations, as in the task.
    """

    #: The keys of ``info`` it reads: the stack's (the mission, whether the person stepped in)
    #: and the truth of its rule.
    reads = ("mission", "mission_count", "intervention", "distance", "mu", "in_row")

    def __init__(self, config: str | None = None) -> None:
        super().__init__("full", config)
        truth = ", its mode from the true in-row state and traction"
        self.label = f"{PRIVILEGED}: {self.label.replace(' (observations only)', truth)}"
        self.decision_steps = LEARNING_TASKS[SUPERVISOR_TASK].decision_steps
        agent_config = self.agent.config
        window = round(TRACTION_WINDOW / agent_config.control_period)
        self._travel: deque[tuple[float, float]] = deque(maxlen=window)  # (commanded, true) [m]
        self.requested: Mode | None = None  # the mode requested for the current decision

    def reset(self, info: dict[str, Any]) -> None:
        super().reset(info)
        self._travel.clear()
        self._steps = 0
        self._distance = float(info["distance"])
        self._command = 0.0  # [m/s] |v| the last action commanded
        self.requested = None

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        distance = float(info["distance"])
        if info.get("intervention"):
            self.agent.carried()
            self._travel.clear()  # the person carried it: that travel is not the robot's
            if self.requested is Mode.RECOVERY:
                # the person restarted it there: the recovery it asked for ends with the carry
                self.requested = None
                self.requested = self.decide(info)
        elif self._steps:
            period = self.agent.config.control_period
            self._travel.append((self._command * period, distance - self._distance))
        self._distance = distance
        if self._steps % self.decision_steps == 0:
            self.requested = self.decide(info)
        self._steps += 1
        action = self.agent.act(observation, mode=self.requested)
        left, right = (float(a) * self.agent.config.wheel_speed_max for a in action)
        self._command = abs(0.5 * (left + right))
        return action

    def decide(self, info: dict[str, Any]) -> Mode:
        """The mode for the next decision, from the truth (the rule of the class docstring)."""
        running = self.agent.supervisor.mode is Mode.RECOVERY
        if running and self.requested is Mode.RECOVERY:
            return Mode.RECOVERY
        if self.failing(info):
            return Mode.RECOVERY
        if info["in_row"]:
            return Mode.IN_ROW
        return Mode.OUT_ROW

    def failing(self, info: dict[str, Any]) -> bool:
        """Whether the true traction says the robot is stuck (rule 2)."""
        failure = self.agent.config.failure
        if float(info["mu"]) < failure.mu_failure:
            return True
        if len(self._travel) < (self._travel.maxlen or 0):
            return False
        commanded = sum(c for c, _ in self._travel)
        travelled = sum(t for _, t in self._travel)
        span = len(self._travel) * self.agent.config.control_period
        if commanded < failure.min_command * span:
            return False  # at a standstill traction is not observable, as for μ̂
        return travelled < failure.mu_failure * commanded


class RowFollowOracle(Driver):
    """The row follower task's oracle: the stack's MPC tracking the true lane's centre line
    from the true pose with the true μ, ν (:class:`TrueMpc` in in-row mode throughout), the
    decision the learned row follower takes from its scan. Beside every plot, where no lane is
    true (the lanes' episodes stay in theirs), it follows the mission path.
    """

    reads = TrueMpc.reads  # the keys of ``info`` it reads

    def __init__(self, config: str | None = None) -> None:
        agent_config = AgentConfig() if config is None else AgentConfig.from_yaml(config)
        self.controller = TrueMpc(agent_config)
        self.label = (
            PRIVILEGED + ": the stack's MPC on the true lane offset, heading relative to the "
            "lane and traction"
        )

    def reset(self, info: dict[str, Any]) -> None:
        self.controller.reset(info)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        return self.controller.action(info, Mode.IN_ROW)


class AssistOracle(StackDriver):
    """The assist task's oracle: the CropNav stack drives from its observations, its own
    supervisor choosing the mode, and a residual corrects each command as in
    ``CropNav-Assist-v0`` — ``clip(stack + residual_scale · residual, -1, 1)``, the stack told
    the command applied — with the residual that moves the command to what the stack's mode
    commands on the truth (:class:`TrueMpc`: the true pose, lane and traction), clipped to
    [-1, 1]. While the stack recovers the residual is zero: the recovery is the supervisor's
    decision, not the assist task's.
    """

    #: The keys of ``info`` it reads: the stack's, and the truth of its controller.
    reads = ("mission", "mission_count", *TrueMpc.reads)

    def __init__(
        self, config: str | None = None, residual_scale: float = ASSIST_RESIDUAL_SCALE
    ) -> None:
        super().__init__("full", config)
        truth = ", a residual to its mode's command on the true pose and lane"
        self.label = f"{PRIVILEGED}: {self.label.replace(' (observations only)', truth)}"
        self.residual_scale = float(residual_scale)
        self.controller = TrueMpc(self.agent.config)
        self.residual = np.zeros(2, np.float32)  # the last step's, in [-1, 1]²

    def reset(self, info: dict[str, Any]) -> None:
        super().reset(info)
        self.controller.reset(info)
        self.residual = np.zeros(2, np.float32)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        if info.get("intervention"):
            self.agent.carried()
        proposal = self.agent.act(observation)
        mode = self.agent.supervisor.mode
        target = self.controller.action(info, mode)  # every step: the true lane's samples
        if mode is Mode.RECOVERY or self.agent.telemetry is None:
            self.residual = np.zeros(2, np.float32)  # recovering, or not started yet
        else:
            wanted = (target - proposal) / np.float32(self.residual_scale)
            self.residual = np.clip(wanted, -1.0, 1.0).astype(np.float32)
        # the assist env's correction, step for step (cropnav_gym.envs.tasks.assist)
        correction = np.float32(self.residual_scale) * self.residual
        applied = np.clip(proposal + correction, -1.0, 1.0).astype(np.float32)
        if not np.array_equal(applied, proposal):
            self.agent.set_applied_action(applied)
        return applied
