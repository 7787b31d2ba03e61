"""The seams of the stack: what :class:`~cropnav_gym.stack.agent.CropNavAgent` asks of each part.

The agent takes its row perception, localisation, supervisor and controller through these small
protocols, as the env takes its sensors through one interface: pass any object that has the
methods below (``CropNavAgent(config, perception=MyPerception())``), or None for the stack's
own, built from the config. Each is structural (:class:`typing.Protocol`): nothing to subclass.

=================================  ===============================================================
protocol                           the stack's own
=================================  ===============================================================
:class:`PerceptionComponent`       :class:`~cropnav_gym.stack.perception.stage.LidarRowPerception`
:class:`LocalisationComponent`     :class:`~cropnav_gym.stack.localisation.Localiser`
:class:`SupervisorComponent`       :class:`~cropnav_gym.stack.supervisor.Supervisor`
:class:`ControllerComponent`       :class:`~cropnav_gym.stack.control.mpc.Mpc`
=================================  ===============================================================
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from cropnav_gym.stack.control.mpc import MpcSolution
from cropnav_gym.stack.gates import Readings
from cropnav_gym.stack.supervisor import Mode
from cropnav_gym.stack.telemetry import Perception, StateEstimate

__all__ = [
    "ControllerComponent",
    "LocalisationComponent",
    "PerceptionComponent",
    "SupervisorComponent",
]


class PerceptionComponent(Protocol):
    """The row perception: the lane estimate and the in-row verdict, once per control step."""

    def reset(self) -> None:
        """Forgets everything learnt (a new episode, or a restart after a carry)."""

    def perceive(
        self, readings: Readings, estimate: StateEstimate, command: tuple[float, float]
    ) -> Perception:
        """The step's lane estimate and in-row verdict, from the gated readings (the scan:
        ``readings.lidar``), the step's estimate and the ``(v, ω)`` commanded over the last
        step."""
        ...


class LocalisationComponent(Protocol):
    """The localisation: the pose and the traction parameters from the gated readings."""

    @property
    def started(self) -> bool:
        """Whether it has a pose (after :meth:`start`)."""
        ...

    @property
    def pose(self) -> tuple[float, float, float]:
        """The current pose ``(p_x [m], p_y [m], θ [rad])``."""
        ...

    @property
    def nu(self) -> float:
        """[-] ν̂, with which the gate predicts the yaw rate of an IMU batch it has to drop."""
        ...

    def reset(self) -> None:
        """Starts an episode, with no pose."""

    def start(self, fix: np.ndarray, compass: float) -> None:
        """Takes the first valid fix (indexed by ``GnssField``) and compass heading [rad] as
        the pose to start from."""

    def carried(self) -> None:
        """A person carried the robot: the pose is to be taken afresh from the readings."""

    def estimate(self, readings: Readings, command: tuple[float, float]) -> StateEstimate:
        """The step's estimate from the gated readings and the ``(v, ω)`` commanded over the
        last step; ``restarted`` when it started afresh (the agent then restarts the rest)."""
        ...


class SupervisorComponent(Protocol):
    """The supervisor's decision: the mode for each control step (it owns every transition)."""

    @property
    def mode(self) -> Mode:
        """The mode of the current control period."""
        ...

    @property
    def time_in_mode(self) -> float:
        """[s] Time since the mode was entered."""
        ...

    @property
    def recoveries(self) -> int:
        """[-] Recoveries started since :meth:`reset`."""
        ...

    def reset(self) -> None:
        """Starts an episode."""

    def restart(self) -> None:
        """Back to the mode of a start, keeping the episode's counts (after a carry)."""

    def update(
        self,
        failure: bool,
        in_row: bool,
        recovery_finished: bool,
        dt: float,
        requested: Mode | None = None,
    ) -> Mode:
        """The mode for the next control period, from the failure and in-row verdicts,
        whether the recovery path is driven back, the period [s] and the caller's request
        (None: the supervisor's own choice)."""
        ...


class ControllerComponent(Protocol):
    """The controller: wheel commands that track the reference from the estimated state."""

    def reset(self) -> None:
        """Forgets the previous plan (a new episode, or a restart)."""

    def solve(
        self,
        state: np.ndarray,
        ref_states: np.ndarray,
        ref_inputs: np.ndarray,
        mu_hat: float,
        nu_hat: float,
    ) -> MpcSolution:
        """The command to apply now: ``state`` ``(3,)`` the estimated pose, ``ref_states``
        ``(N + 1, 3)`` and ``ref_inputs`` ``(N, 2)`` the reference over the MPC's horizon, μ̂
        and ν̂ the traction estimates. Its ``wheels`` [m/s] pass the agent's final guard and
        become the action."""
        ...
