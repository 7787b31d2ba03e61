"""What the stack's pipeline produces: one small frozen record per stage, and the step's telemetry.

:meth:`CropNavAgent.act <cropnav_gym.stack.agent.CropNavAgent.act>` runs five stages, each
returning one of these: :class:`StateEstimate` (estimate), :class:`Perception` (perceive),
:class:`Supervision` (supervise), the reference generators' own
:class:`~cropnav_gym.stack.reference.Reference` (reference) and :class:`Control` (control). The
step's :class:`Telemetry` is built from them; it is what callers, logs and the renderer read.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from cropnav_gym.stack.perception.inrow import InRowResult
from cropnav_gym.stack.perception.rows import LaneEstimate
from cropnav_gym.stack.supervisor import Mode

__all__ = ["Control", "Perception", "StateEstimate", "Supervision", "Telemetry"]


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
class StateEstimate:
    """The estimation stage: the pose and traction parameters this step is planned from."""

    pose: tuple[float, float, float]  # EKF estimate (p_x [m], p_y [m], θ [rad])
    mu: float  # [-] μ̂, the MHE's latest (or mu_init before it has spoken)
    nu: float  # [-] ν̂
    heading_offset: float  # [rad] Δθ̂
    mhe_solver: str  # the solver of this step's MHE update; "" when none ran
    mhe_time: float  # [s] its solve time, 0 when none ran
    # the localisation started afresh from this step's readings (a carry, a detected jump, an
    # outlier lockout): the agent restarts perception, supervision, recovery and control
    restarted: bool = False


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
