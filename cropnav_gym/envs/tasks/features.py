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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cropnav_gym.readings import GnssField
from cropnav_gym.sensors.gnss import FIX_RTK
from cropnav_gym.stack.agent import CropNavAgent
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


@dataclass(frozen=True)
class FeatureScales:
    """The scales that bring each raw quantity to about [-1, 1] (see the module table)."""

    inrow_count: float = 100.0  # [points] twice the paper's N_inrow
    d_lane: float = 0.4  # [m] about half the row spacing
    phi: float = 0.5  # [rad]
    gnss_std_decades: float = 3.0  # [decades] of log10(std / 1 m) per unit
    waypoint_distance: float = 20.0  # [m] tanh scale
    time_in_mode: float = 15.0  # [s] the supervisor's default recovery timeout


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
    gnss = observation["gnss"]
    telemetry = agent.telemetry
    if telemetry is None:
        config = agent.config
        x, y = float(gnss[GnssField.EAST]), float(gnss[GnssField.NORTH])
        theta = float(observation["compass"][0])
        count, in_row, lane_valid, d_lane, phi, failure = 0, False, False, 0.0, 0.0, False
        mu, nu, mode = config.mu_init, config.nu_init, Mode.OUT_ROW
    else:
        x, y, theta = telemetry.pose
        count, in_row, lane_valid = telemetry.inrow_count, telemetry.in_row, telemetry.lane_valid
        d_lane, phi, failure = telemetry.d_lane, telemetry.phi, telemetry.failure
        mu, nu, mode = telemetry.mu, telemetry.nu, Mode(telemetry.mode)
    waypoint = observation["mission"]
    dx, dy = float(waypoint[0]) - x, float(waypoint[1]) - y
    bearing = math.atan2(dy, dx) - theta
    std = max(float(gnss[GnssField.STD]), 1e-6)
    features = np.array(
        [
            count / scales.inrow_count,
            float(in_row),
            float(lane_valid),
            d_lane / scales.d_lane,
            phi / scales.phi,
            mu,
            nu,
            float(failure),
            math.log10(std) / scales.gnss_std_decades,
            float(gnss[GnssField.FIX]) / FIX_RTK,
            math.tanh(math.hypot(dx, dy) / scales.waypoint_distance),
            math.sin(bearing),
            math.cos(bearing),
            *(float(mode is m) for m in MODES),
            agent.supervisor.time_in_mode / scales.time_in_mode,
        ]
    )
    return np.clip(features, -1.0, 1.0).astype(np.float32)
