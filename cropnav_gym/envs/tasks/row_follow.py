"""CropNav-RowFollow-v0: end-to-end lane following from a down-sampled LiDAR scan."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cropnav_gym.config import ConfigError, check_range, deep_merge, short_repr
from cropnav_gym.envs.cropnav_env import CropNavEnv
from cropnav_gym.sim.mission import lane_table

#: The lane-following mission laid over either field: the robot starts 1 m before the rows
#: (0.5 m start distance + 0.5 m waypoint margin) with a random offset and heading error, and
#: the mission ends where the lane's rows end.
LANE_MISSION: dict[str, Any] = {
    "waypoint_margin": 0.5,  # [m]
    "start_distance": 0.5,  # [m]
    "start_lateral_std": 0.1,  # [m]
    "start_heading_std": 0.1,  # [rad]
}

#: Scenario overrides of the two field choices (``randomize`` True / False).
ROW_FOLLOW_SCENARIOS: dict[bool, dict[str, Any]] = {
    # CropNav-RandomField-v0's ranges (rows, spacing, plants, curvature, canopy, traction,
    # GNSS) with one lane per episode and rows of 20–60 m, so that an episode is ≤ 2 min
    True: {
        "base": "random_field",
        "randomize": {"mission_lanes": [1, 1], "row_length": [20.0, 60.0]},
        "mission": LANE_MISSION,
    },
    # the default preset's field (6 straight rows of 40 m, 0.76 m apart), a random lane
    False: {"base": "default", "mission": {**LANE_MISSION, "pattern": "random", "n_lanes": 1}},
}


#: The bird's-eye grid of ``observation="grid"``, in the sensor's frame (x ahead, y left):
#: (low, high, cell) [m] along x and across y. 18 × 48 cells: the lane and a row beyond each
#: of its rows, from 0.6 m behind the sensor to 3 m ahead, 5 cm across.
GRID_X = (-0.6, 3.0, 0.2)
GRID_Y = (-1.2, 1.2, 0.05)
#: Returns in a cell that read 1 (a 2 cm stalk at 1 m spans about 5 beams of 0.25°).
GRID_FULL = 4.0


class RowFollowEnv(gym.Env):
    """Follow one lane of corn end to end: a down-sampled LiDAR scan and the wheel speeds in,
    wheel commands out.

    ## Description

    The base env :class:`CropNavEnv` with a single-lane mission: the robot starts 1 m before
    the rows, near the lane's centre line (σ 0.1 m) and heading along it (σ 0.1 rad), and must
    drive the lane to its end without touching the plants. With ``randomize=True`` (default)
    every episode draws a new field from ``CropNav-RandomField-v0``'s ranges — 4–8 rows
    0.70–0.80 m apart, straight or sine-curved (amplitude up to 1.5 m), gaps, canopy closure,
    traction — with rows of 20–60 m; with ``randomize=False`` the field is the default preset's
    (six straight 40 m rows, 0.76 m apart) and only the lane and the start vary.

    ## Action Space

    The base env's ``Box(-1, 1, (2,), float32)``: left and right wheel-speed commands as
    fractions of the wheel-speed limit (1.2 m/s); values outside are clipped, NaN or inf raise
    ``ValueError``.

    ## Observation Space

    ``Box(low, high, (history · (n + 2),), float32)``: the last ``history`` frames, oldest
    first (at reset, copies of the first), each the scan's ``n`` features and the wheels:

    | index | content | scaling |
    |---|---|---|
    | 0 … n − 1 | the scan: ``n_beams`` sectors, or the 18 × 48 grid's cells | in [0, 1] |
    | n, n + 1 | measured wheel speeds (left, right) | / 1.2 m/s, clipped to ±2 |

    ``observation="sectors"`` (default): the scan min-pooled in ``n_beams`` sectors, right to
    left, each range / ``scan_range``, at most 1. Min-pooling keeps the nearest return of each
    sector (a thin stalk is never averaged away), and so also the leaves' short spurious
    returns under a closed canopy. A sector beside the robot holds a stalk or the gap between
    two (a 2 cm stalk every 17 cm), so its range jumps as the robot moves a few centimetres.

    ``observation="grid"``: a bird's-eye occupancy grid of the scan's returns in the sensor's
    frame, :data:`GRID_X` × :data:`GRID_Y` (0.6 m behind to 3 m ahead in 0.2 m cells, ±1.2 m
    across in 5 cm cells), each cell the returns in it / :data:`GRID_FULL`, at most 1; row
    by row from behind, each row from right to left (:meth:`grid`). A row of plants is a
    column of cells whichever stalks the beams happen to hit, so the grid moves smoothly with
    the robot, which is why an imitation of the stack learns lane keeping from the grid and not
    from sectors.

    Older frames give a policy some memory of the row through a leaf on the window or a gap.

    ## Rewards

    The base env's terms — ``progress`` (+1 per metre along the lane), ``contact`` (−0.5 per
    plant contact begun), ``intervention`` (−20), ``completion`` (+50 at the lane's end) — and
    ``centring`` = −``centring_weight`` · min((2·offset / row spacing)², 1) per step, with the
    true lateral offset from the lane centre (``info["lane_offset"]``): 0 on the centre line,
    −``centring_weight`` at a row or anywhere outside the mission's lane. With ``speed_cap``
    set, progress earns at most ``speed_cap`` m/s: driving faster gains nothing. Each term is in
    ``info["rewards"]``.

    ## Starting State

    1 m before the rows of a random lane, offset and heading errors as above (see
    :data:`LANE_MISSION`); the field is drawn from the seed.

    ## Reset options

    ``reset(seed=None, options=None)`` resets the base env with the same seed; ``options``
    goes to it, which reads none of it (see :class:`CropNavEnv`).

    ## Episode End

    Terminates when the lane is done (the robot reaches the end of its rows) or at the first
    intervention: stuck (under 0.5 m of progress in 30 s) or lost (over 2 m from the lane's
    line, or out of the field). Truncates at the registered ``max_episode_steps`` = 2500
    (250 s, twice the time a 61 m lane takes at 0.5 m/s).

    ## Arguments

    - ``randomize``: domain-randomised fields (True) or the default preset's field (False).
    - ``n_beams``: LiDAR sectors in the observation, an integer in [2, 1081] (default 90, 3°).
    - ``history``: frames in the observation, an integer in [1, 8] (default 1).
    - ``observation``: the scan's features, ``"sectors"`` (default) or ``"grid"``; ``n_beams``
      and ``scan_range`` shape the sectors only.
    - ``scan_range``: the range [m] that reads 1 in the scan's features, nearer returns in
      proportion, farther ones clipped to 1; in [0.1, the LiDAR's range] (default the LiDAR's
      10 m). A short range spends the features' resolution on the rows beside the robot.
    - ``centring_weight``: weight of the centring term per step, in [0, 10] (default 0.05).
    - ``speed_cap``: the speed [m/s] in (0, 10] above which progress earns no more reward, or
      None (default) for none.
    - ``scenario``: a dict merged over the chosen scenario (keys as in
      :mod:`cropnav_gym.envs.scenario`), e.g. ``{"randomize": {"row_length": [40, 90]}}``.
    - ``render_mode``: ``"rgb_array"`` or ``"human"``.

    ## Info

    The base env's info (ground truth, counters, per-term rewards, the mission; the same keys
    and types at reset and at every step), its ``rewards`` with ``centring`` added (0.0 at
    reset). The base env's own last observation, every sensor, is
    ``env.unwrapped.raw_observation``.

    ## Version History

    - v0: the first release (cropnav-gym 0.1.0), frozen: its episodes are recorded in
      ``tests/env_versions.json`` and a change that moves them makes a ``-v1``.
    """

    metadata = CropNavEnv.metadata

    def __init__(
        self,
        randomize: bool = True,
        n_beams: int = 90,
        history: int = 1,
        observation: str = "sectors",
        scan_range: float | None = None,
        centring_weight: float = 0.05,
        speed_cap: float | None = None,
        scenario: dict[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(randomize, bool):
            raise ValueError(f"randomize: must be True or False, got {randomize!r}")
        if scenario is not None and not isinstance(scenario, dict):
            raise ConfigError(f"scenario: expected a dict of overrides, got {short_repr(scenario)}")
        check_range("centring_weight", centring_weight, 0.0, 10.0)
        if speed_cap is not None:
            check_range("speed_cap", speed_cap, 0.0, 10.0, low_open=True)
        overrides = deep_merge(ROW_FOLLOW_SCENARIOS[randomize], scenario or {})
        self.base = CropNavEnv(
            scenario=overrides, intervention="terminate", render_mode=render_mode
        )
        lidar = self.base.lidar.spec
        if (
            isinstance(n_beams, bool)
            or not isinstance(n_beams, int | np.integer)
            or not 2 <= n_beams <= lidar.n_beams
        ):
            raise ValueError(
                f"n_beams: must be an integer in [2, {lidar.n_beams}], got {n_beams!r}"
            )
        if (
            isinstance(history, bool)
            or not isinstance(history, int | np.integer)
            or not 1 <= history <= 8
        ):
            raise ValueError(f"history: must be an integer in [1, 8], got {history!r}")
        if observation not in ("sectors", "grid"):
            raise ValueError(f"observation: must be 'sectors' or 'grid', got {observation!r}")
        self.randomize = randomize
        self.observation = observation
        self.n_beams = int(n_beams)
        self.history = int(history)
        self._frames: deque[np.ndarray] = deque(maxlen=self.history)
        self.centring_weight = float(centring_weight)
        self.speed_cap = None if speed_cap is None else float(speed_cap)
        self.render_mode = render_mode
        if scan_range is None:
            scan_range = lidar.range_max
        check_range("scan_range", scan_range, 0.1, lidar.range_max)
        self.scan_range = float(scan_range)
        self._wheel_max = self.base.base_scenario.robot.wheel_speed_max
        # sector boundaries over the full scan: sectors differ in size by at most one beam
        self._sectors = np.linspace(0, lidar.n_beams, self.n_beams + 1).round().astype(int)[:-1]
        angles = self.base.lidar.angles
        self._beam_cos, self._beam_sin = np.cos(angles), np.sin(angles)
        self._grid_shape = tuple(round((hi - lo) / cell) for lo, hi, cell in (GRID_X, GRID_Y))
        self._range_max = lidar.range_max
        n_scan = self.n_beams if observation == "sectors" else math.prod(self._grid_shape)
        low = np.tile(np.r_[np.zeros(n_scan), -2.0, -2.0], self.history).astype(np.float32)
        high = np.tile(np.r_[np.ones(n_scan), 2.0, 2.0], self.history).astype(np.float32)
        self.action_space = self.base.action_space
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.target_lane: tuple[int, int] = (-1, -1)  # (plot, lane) of the mission's lane
        #: The base env's last observation, every sensor: what the CropNav stack reads when it
        #: labels this task's steps (:mod:`cropnav_gym.rl.imitation`).
        self.raw_observation: dict[str, np.ndarray] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observation, info = self.base.reset(seed=seed, options=options)
        self.raw_observation = observation
        base = self.base
        self.target_lane = lane_table(base.field)[base.mission.lanes[0]]
        frame = self.features(observation)
        self._frames.extend([frame] * self.history)
        return self._stacked(), {**info, "rewards": {**info["rewards"], "centring": 0.0}}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ended = self.base.ended  # after the end a step pays nothing, centring included
        observation, _, terminated, truncated, info = self.base.step(action)
        self.raw_observation = observation
        rewards = {**info["rewards"], "centring": 0.0 if ended else self.centring(info)}
        if self.speed_cap is not None:
            step = self.speed_cap * self.base.base_scenario.control_period
            rewards["progress"] = min(rewards["progress"], step)
        reward = float(sum(rewards.values()))
        self._frames.append(self.features(observation))
        return (
            self._stacked(),
            reward,
            terminated,
            truncated,
            {**info, "rewards": rewards},
        )

    def centring(self, info: dict[str, Any]) -> float:
        """The centring term of the step that gave ``info`` (see Rewards)."""
        offset = info["lane_offset"]
        in_lane = (info["plot"], info["lane"]) == self.target_lane and math.isfinite(offset)
        spacing = self.base.scenario.field.row_spacing
        error = min((2.0 * offset / spacing) ** 2, 1.0) if in_lane else 1.0
        return -self.centring_weight * error

    def grid(self, ranges: np.ndarray) -> np.ndarray:
        """The bird's-eye grid of a scan: returns per cell / :data:`GRID_FULL`, at most 1, as
        an (18, 48) array, x ahead (rows) and y from right to left (columns)."""
        hit = ranges < self._range_max
        r = ranges[hit].astype(np.float64)
        (x0, _, dx), (y0, _, dy) = GRID_X, GRID_Y
        nx, ny = self._grid_shape
        ix = np.floor((r * self._beam_cos[hit] - x0) / dx).astype(np.int64)
        iy = np.floor((r * self._beam_sin[hit] - y0) / dy).astype(np.int64)
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        counts = np.bincount(ix[inside] * ny + iy[inside], minlength=nx * ny)
        return np.minimum(counts / GRID_FULL, 1.0).reshape(nx, ny)

    def render(self) -> np.ndarray | None:
        return self.base.render()

    def close(self) -> None:
        self.base.close()

    def _stacked(self) -> np.ndarray:
        return np.concatenate(self._frames) if self.history > 1 else self._frames[-1]

    def features(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """One frame of the agent's observation from a base observation (its ``lidar`` and
        ``odometry``): the pooled scan (or the grid) and the wheel speeds, as the env scales
        them; the observation stacks the last ``history`` frames."""
        if self.observation == "grid":
            scan = self.grid(observation["lidar"]).ravel()
        else:
            scan = np.minimum.reduceat(observation["lidar"], self._sectors) / self.scan_range
        wheels = observation["odometry"] / self._wheel_max
        features = np.concatenate([np.clip(scan, 0.0, 1.0), np.clip(wheels, -2.0, 2.0)])
        return features.astype(np.float32)
