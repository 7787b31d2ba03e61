"""Compact features of the CropNav stack's state for learned supervisors and assistants.

The stack's belief after its last control step (its :class:`~cropnav_gym.stack.telemetry.Telemetry`)
and the newest observation's GNSS and mission, each mapped to about [-1, 1] and clipped there:

| index | name | raw quantity | scaling |
|---|---|---|---|
| 0 | ``inrow_count`` | scan points in the in-row region | count / 100 (N_inrow = 50 → 0.5) |
| 1 | ``in_row`` | the in-row classifier's verdict | 0 or 1 |
| 2 | ``lane_valid`` | a row line corrected the lane filter | 0 or 1 |
| 3 | ``d_lane`` | lateral offset from the lane centre [m] | d_lane / 0.4 m |
| 4 | ``phi`` | heading relative to the lane [rad] | φ / 0.5 rad |
| 5 | ``mu`` | μ̂ [-] | as is (in [0, 1]) |
| 6 | ``nu`` | ν̂ [-] | as is (in [0, 1]) |
| 7 | ``failure`` | the failure detector's verdict (μ̂ < μ_failure) | 0 or 1 |
| 8 | ``gnss_std`` | the receiver's reported std [m] | log10(std / 1 m) / 3: 1 mm → −1, 1 m → 0 |
| 9 | ``gnss_fix`` | fix quality (0 none … 3 RTK) | fix / 3 |
| 10 | ``waypoint_distance`` | EKF position to the next waypoint [m] | tanh(distance / 20 m) |
| 11 | ``waypoint_bearing_sin`` | bearing of the next waypoint from the EKF heading | sin |
| 12 | ``waypoint_bearing_cos`` | (the pair has no jump at ±π) | cos |
| 13–15 | ``mode_in_row``, ``mode_out_row``, ``mode_recovery`` | the stack's mode | one-hot |
| 16 | ``time_in_mode`` | time since the mode began [s] | t / 15 s (the recovery timeout) |

Before the stack's first step of an episode the features describe its initial belief: no scan
points, no lane, the configured μ̂ and ν̂ priors, out-row mode, and the pose its EKF starts from
(the GNSS position and the compass heading).

:func:`stack_features` (``CropNav-Supervisor-v0``) reads the stack's belief after its last
control step, one control step older than the newest observation. :func:`sensed_features`
(``CropNav-Supervisor-v1``) reads what the stack sensed from the newest observation
(:meth:`CropNavAgent.sense <cropnav_gym.stack.agent.CropNavAgent.sense>`), before the step's
mode is chosen, with the mode and time in it still those of the last step; it adds what the
supervisor's rules read over time, kept by :class:`SensedHistory` on the task's own clock (the
control steps the simulator ran):

| index | name | raw quantity | scaling |
|---|---|---|---|
| 0–16 | as above | sensed now; the mode and time in it: the last step's | as above |
| 17 | ``time_since_in_row`` | time since the in-row verdict last said in-row [s] | t / 5 s |
| 18 | ``mu_min`` | μ̂'s minimum over the last 2 s (20 control steps) | as is |
| 19 | ``mu_trend`` | μ̂ now minus μ̂ at the oldest of those 20 steps | as is |
| 20 | ``recovery_running`` | a recovery is under way and goes on this step | 0 or 1 |

``time_since_in_row`` follows the verdict the supervisor takes (the classifier's, through any
gate configured): 0 while it says in-row, 1 (5 s or more) also before it has said so this
episode.
``recovery_running`` is 1 while the mode is recovery, its path not yet driven back and
``supervisor.recovery_timeout`` not reached at this step: the supervisor's own test of whether
a recovery it is asked to hold goes on.

The in-row hold of the ``cropnav-hold`` baseline reads ``time_since_in_row`` (hold in-row while
it is under 1.5 s) and the failure detector's recovery reads ``failure`` and
``recovery_running``: :mod:`cropnav_gym.envs.tasks.supervisor_rules` writes that baseline on
these features alone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from cropnav_gym.readings import GnssField
from cropnav_gym.sensors.gnss import FIX_RTK
from cropnav_gym.stack.agent import CropNavAgent, Sensing
from cropnav_gym.stack.supervisor import Mode

#: The navigation modes in the order of a mode index (the Supervisor env's actions).
MODES: tuple[Mode, ...] = (Mode.IN_ROW, Mode.OUT_ROW, Mode.RECOVERY)

FEATURE_NAMES: tuple[str, ...] = (
    "inrow_count",
    "in_row",
    "lane_valid",
    "d_lane",
    "phi",
    "mu",
    "nu",
    "failure",
    "gnss_std",
    "gnss_fix",
    "waypoint_distance",
    "waypoint_bearing_sin",
    "waypoint_bearing_cos",
    "mode_in_row",
    "mode_out_row",
    "mode_recovery",
    "time_in_mode",
)

#: The features of ``CropNav-Supervisor-v1`` (:func:`sensed_features`): v0's, then what the
#: supervisor's rules read over time.
SENSED_FEATURE_NAMES: tuple[str, ...] = (
    *FEATURE_NAMES,
    "time_since_in_row",
    "mu_min",
    "mu_trend",
    "recovery_running",
)


@dataclass(frozen=True)
class FeatureScales:
    """The scales that bring each raw quantity to about [-1, 1] (see the module table)."""

    inrow_count: float = 100.0  # [points] twice the paper's N_inrow
    d_lane: float = 0.4  # [m] about half the row spacing
    phi: float = 0.5  # [rad]
    gnss_std_decades: float = 3.0  # [decades] of log10(std / 1 m) per unit
    waypoint_distance: float = 20.0  # [m] tanh scale
    time_in_mode: float = 15.0  # [s] the supervisor's default recovery timeout
    time_since_in_row: float = 5.0  # [s] a few times the cropnav-hold rule's 1.5 s
    mu_window: float = 2.0  # [s] μ̂'s minimum and trend are over this long


@dataclass(frozen=True)
class _Belief:
    """The stack's belief that the features describe."""

    pose: tuple[float, float, float]  # (x [m], y [m], θ [rad])
    inrow_count: int
    in_row: bool  # the classifier's verdict
    lane_valid: bool
    d_lane: float  # [m]
    phi: float  # [rad]
    mu: float
    nu: float
    failure: bool
    mode: Mode


def _initial_belief(agent: CropNavAgent, observation: dict[str, np.ndarray], mode: Mode) -> _Belief:
    """Before the stack has a pose: no scan points, no lane, the μ̂ and ν̂ priors, and the
    pose its EKF starts from (the GNSS position and the compass heading)."""
    gnss, config = observation["gnss"], agent.config
    pose = (
        float(gnss[GnssField.EAST]),
        float(gnss[GnssField.NORTH]),
        float(observation["compass"][0]),
    )
    return _Belief(pose, 0, False, False, 0.0, 0.0, config.mu_init, config.nu_init, False, mode)


def _last_step_belief(agent: CropNavAgent, observation: dict[str, np.ndarray]) -> _Belief:
    """The belief of the stack's telemetry (its last control step)."""
    telemetry = agent.telemetry
    if telemetry is None:
        return _initial_belief(agent, observation, Mode.OUT_ROW)
    return _Belief(
        pose=telemetry.pose,
        inrow_count=telemetry.inrow_count,
        in_row=telemetry.in_row,
        lane_valid=telemetry.lane_valid,
        d_lane=telemetry.d_lane,
        phi=telemetry.phi,
        mu=telemetry.mu,
        nu=telemetry.nu,
        failure=telemetry.failure,
        mode=Mode(telemetry.mode),
    )


def _sensed_belief(
    agent: CropNavAgent, observation: dict[str, np.ndarray], sensing: Sensing | None
) -> _Belief:
    """The belief of what the stack sensed this step, in the mode still in force."""
    mode = agent.supervisor.mode
    if sensing is None:
        return _initial_belief(agent, observation, mode)
    estimate, perception = sensing.estimate, sensing.perception
    return _Belief(
        pose=estimate.pose,
        inrow_count=int(perception.classifier.count),
        in_row=bool(perception.classifier.in_row),
        lane_valid=bool(perception.lane.updated),
        d_lane=float(perception.lane.d_lane),
        phi=float(perception.lane.phi),
        mu=estimate.mu,
        nu=estimate.nu,
        failure=sensing.failure,
        mode=mode,
    )


def stack_features(
    agent: CropNavAgent,
    observation: dict[str, np.ndarray],
    scales: FeatureScales | None = None,
) -> np.ndarray:
    """The ``(len(FEATURE_NAMES),)`` float32 features of the stack and the newest observation.

    Args:
        agent: The stack; its telemetry is from its last step (None before the first).
        observation: The env's newest observation (its ``gnss`` and ``mission`` are read).
        scales: The scaling; the defaults when None.
    """
    scales = scales or FeatureScales()
    belief = _last_step_belief(agent, observation)
    return _clipped(_raw_features(belief, agent, observation, scales))


class SensedHistory:
    """What the supervisor's rules read over time, on the task's own clock: the time since the
    in-row verdict last said in-row, and μ̂ over the last ``scales.mu_window``.

    :meth:`update` is called once per control step the simulator ran, with what the stack
    sensed then; the supervisor's own clocks stand still while a caller requests the mode, this
    one does not.

    Args:
        control_period: [s] the simulated time of one control step.
        mu_init: μ̂ while the stack waits for its first fix (its ``mu_init``).
        scales: The scaling (its ``mu_window``); the defaults when None.
    """

    def __init__(
        self, control_period: float, mu_init: float, scales: FeatureScales | None = None
    ) -> None:
        self.control_period = control_period
        self.mu_init = mu_init
        self.scales = scales or FeatureScales()
        steps = max(1, round(self.scales.mu_window / control_period))
        self._mu: deque[float] = deque(maxlen=steps)
        self.reset()

    def reset(self) -> None:
        """A new episode: the verdict has not said in-row yet, no μ̂ seen."""
        self.since_in_row = math.inf  # [s]
        self._mu.clear()

    def update(self, sensing: Sensing | None) -> None:
        """One control step: what the stack sensed (None: it waits for a fix, no verdict)."""
        if sensing is not None and sensing.perception.in_row:
            self.since_in_row = 0.0
        else:
            self.since_in_row += self.control_period
        self._mu.append(self.mu_init if sensing is None else sensing.estimate.mu)

    @property
    def mu_min(self) -> float:
        """μ̂'s minimum over the window (NaN before the first :meth:`update`)."""
        return min(self._mu) if self._mu else math.nan

    @property
    def mu_trend(self) -> float:
        """μ̂ now minus μ̂ at the window's oldest step (NaN before the first update)."""
        return self._mu[-1] - self._mu[0] if self._mu else math.nan


def sensed_features(
    agent: CropNavAgent,
    observation: dict[str, np.ndarray],
    sensing: Sensing | None,
    history: SensedHistory,
) -> np.ndarray:
    """The ``(len(SENSED_FEATURE_NAMES),)`` float32 features of what the stack sensed from the
    newest observation, before this step's mode is chosen (see the module's second table).

    Args:
        agent: The stack, between :meth:`~CropNavAgent.sense` and :meth:`~CropNavAgent.decide`.
        observation: The observation it sensed.
        sensing: What :meth:`~CropNavAgent.sense` returned for it.
        history: Updated with ``sensing`` already; its scales are used.
    """
    scales = history.scales
    belief = _sensed_belief(agent, observation, sensing)
    supervisor, dt = agent.supervisor, agent.config.control_period
    # the supervisor's own test (Supervisor.update): the time in the mode after this step
    timed_out = supervisor.time_in_mode + dt >= supervisor.config.recovery_timeout - 1e-9
    running = belief.mode is Mode.RECOVERY and agent.recovery.active and not timed_out
    raw = [
        *_raw_features(belief, agent, observation, scales),
        history.since_in_row / scales.time_since_in_row,
        history.mu_min,
        history.mu_trend,
        float(running),
    ]
    return _clipped(raw)


def _raw_features(
    belief: _Belief,
    agent: CropNavAgent,
    observation: dict[str, np.ndarray],
    scales: FeatureScales,
) -> list[float]:
    """The scaled features of :data:`FEATURE_NAMES`, before clipping."""
    x, y, theta = belief.pose
    gnss, waypoint = observation["gnss"], observation["mission"]
    dx, dy = float(waypoint[0]) - x, float(waypoint[1]) - y
    bearing = math.atan2(dy, dx) - theta
    std = max(float(gnss[GnssField.STD]), 1e-6)
    return [
        belief.inrow_count / scales.inrow_count,
        float(belief.in_row),
        float(belief.lane_valid),
        belief.d_lane / scales.d_lane,
        belief.phi / scales.phi,
        belief.mu,
        belief.nu,
        float(belief.failure),
        math.log10(std) / scales.gnss_std_decades,
        float(gnss[GnssField.FIX]) / FIX_RTK,
        math.tanh(math.hypot(dx, dy) / scales.waypoint_distance),
        math.sin(bearing),
        math.cos(bearing),
        *(float(belief.mode is m) for m in MODES),
        agent.supervisor.time_in_mode / scales.time_in_mode,
    ]


def _clipped(raw: list[float]) -> np.ndarray:
    return np.clip(np.array(raw), -1.0, 1.0).astype(np.float32)
