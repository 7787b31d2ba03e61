"""One episode of a driver on an env: what happened, and the metrics of Table I.

Metric definitions (the simulated person of :class:`cropnav_gym.envs.cropnav_env.CropNavEnv`
decides what an intervention is; docs/experiments.md explains them at length):

- ``distance_m``: true distance driven (the wheels' ground track, reversing included).
- ``recoveries``: recovery manoeuvres the driver started (its failure detector fired).
- ``interventions``: times the person stepped in, stuck (under 0.5 m of mission progress in
  30 s) or lost (over 2 m from the mission path); "place" mode puts the robot back on the path.
- ``m_per_intervention``: distance / interventions; "inf" without interventions.
- ``contacts``: plant contacts begun.
- ``lateral_rms_m``: RMS of the true offset from the lane centre over the steps spent between
  two rows (the row follower's accuracy).
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

import cropnav_gym
from cropnav_gym.envs.episode_info import INTERVENTION_NONE, INTERVENTION_REASONS
from cropnav_gym.experiments.drivers import Driver

logger = logging.getLogger(__name__)

#: Called after every step with (step index, env, driver); e.g. to grab video frames.
StepHook = Callable[[int, gym.Env, Driver], None]


@dataclass(frozen=True)
class Episode:
    """What one episode produced."""

    info_at_reset: dict[str, Any]
    info: dict[str, Any]  # the last step's
    trajectory: np.ndarray  # (k, 2) true x, y [m]; a NaN row where an intervention moved it
    interventions: list[dict[str, Any]]  # where each happened: x, y [m], time [s], reason
    recoveries: list[dict[str, Any]]  # where each recovery started: x, y [m], time [s]
    driver: str  # the driver's label
    steps: int
    terminated: bool
    truncated: bool
    lateral_rms: float  # [m] NaN when the robot never was between two rows
    in_row_steps: int
    wall_time: float  # [s] of the episode loop alone
    episode_return: float = 0.0  # the sum of the env's rewards
    # SHA-256 (hex) of the first ``digest_steps`` actions and true poses (None: not asked for)
    behaviour: str | None = None


def run_episode(
    env: gym.Env,
    seed: int,
    driver: Driver,
    max_steps: int | None = None,
    *,
    progress: bool | None = None,
    on_step: StepHook | None = None,
    digest_steps: int = 0,
) -> Episode:
    """Drive one episode (at most ``max_steps`` steps), recording the truth.

    Args:
        env: A CropNav env (any wrapper of :class:`CropNavEnv`).
        seed: The episode's seed.
        driver: Who drives; reset here with the env's reset ``info``.
        max_steps: Stop after this many steps (the env's own limit applies too).
        progress: A tqdm bar of mission metres: True, False, or None for "on a terminal".
        on_step: Called after every step.
        digest_steps: Digest the float64 bytes of the first this many actions and true poses
            into :attr:`Episode.behaviour` (0: none): what the run store keys a run by
            (:mod:`cropnav_gym.experiments.run_store`).
    """
    observation, info = env.reset(seed=seed)
    info_at_reset = info
    driver.reset(info)
    trajectory = [info["pose"][:2].copy()]
    interventions: list[dict[str, Any]] = []
    recoveries: list[dict[str, Any]] = []
    steps = in_row_steps = 0
    squared_offset = episode_return = 0.0
    terminated = truncated = False
    bar = tqdm(
        total=round(float(info["path_length"]), 1),
        unit="m",
        desc="mission",
        disable=None if progress is None else not progress,
        mininterval=0.5,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} m [{elapsed}]",
    )
    digest = hashlib.sha256() if digest_steps > 0 else None
    started = time.perf_counter()
    with bar, logging_redirect_tqdm():
        shown = 0.0
        while not (terminated or truncated) and (max_steps is None or steps < max_steps):
            before = trajectory[-1]
            started_recoveries = driver.recoveries
            action = driver.act(observation, info)
            if driver.recoveries > started_recoveries:
                recoveries.append(
                    {"x": float(before[0]), "y": float(before[1]), "time": float(info["time"])}
                )
                logger.debug("recovery %d at t = %.1f s", driver.recoveries, info["time"])
            observation, reward, terminated, truncated, info = env.step(action)
            steps += 1
            if digest is not None and steps <= digest_steps:
                digest.update(np.asarray(action, dtype=np.float64).tobytes())
                digest.update(np.asarray(info["pose"], dtype=np.float64).tobytes())
            episode_return += float(reward)
            if info["in_row"]:
                in_row_steps += 1
                squared_offset += float(info["lane_offset"]) ** 2
            code = int(info["intervention"])
            if code != INTERVENTION_NONE:
                # Marked where the robot was when the person stepped in; the line breaks
                # there because "place" carries the robot back onto the mission path.
                interventions.append(
                    {
                        "x": float(before[0]),
                        "y": float(before[1]),
                        "time": float(info["time"]),
                        "reason": INTERVENTION_REASONS[code],
                    }
                )
                trajectory.append(np.full(2, np.nan))
                logger.debug(
                    "intervention %d (%s) at t = %.1f s",
                    info["interventions"],
                    INTERVENTION_REASONS[code],
                    info["time"],
                )
            trajectory.append(info["pose"][:2].copy())
            if on_step is not None:
                on_step(steps, env, driver)
            progress_m = float(info["progress"])
            if progress_m - shown >= 0.5 or terminated or truncated:
                bar.update(min(progress_m, bar.total) - shown)
                shown = min(progress_m, bar.total)
        if info["is_success"]:  # complete within the goal tolerance: show a full bar
            bar.update(bar.total - shown)
    wall_time = time.perf_counter() - started
    return Episode(
        info_at_reset=info_at_reset,
        info=info,
        trajectory=np.asarray(trajectory, dtype=np.float64),
        interventions=interventions,
        recoveries=recoveries,
        driver=driver.label,
        steps=steps,
        terminated=bool(terminated),
        truncated=bool(truncated),
        lateral_rms=math.sqrt(squared_offset / in_row_steps) if in_row_steps else math.nan,
        in_row_steps=in_row_steps,
        wall_time=wall_time,
        episode_return=episode_return,
        behaviour=None if digest is None else digest.hexdigest(),
    )


def episode_metrics(env_id: str, seed: int, episode: Episode) -> dict[str, Any]:
    """The episode's metrics as a JSON-ready dict (no NaN or infinity: "inf" and None)."""
    info = episode.info
    distance = float(info["distance"])
    n_interventions = int(info["interventions"])
    per_intervention: float | str = distance / n_interventions if n_interventions else "inf"
    lateral = None if math.isnan(episode.lateral_rms) else episode.lateral_rms
    return {
        "env_id": env_id,
        "seed": seed,
        "driver": episode.driver,
        "version": cropnav_gym.__version__,
        "distance_m": distance,
        "progress_m": float(info["progress"]),
        "path_length_m": float(info["path_length"]),
        "sim_time_s": float(info["time"]),
        "contacts": int(info["contacts"]),
        "interventions": n_interventions,
        "recoveries": len(episode.recoveries),
        "m_per_intervention": per_intervention,
        "lateral_rms_m": lateral,
        "in_row_s": episode.in_row_steps * float(info["time"]) / max(episode.steps, 1),
        "success": bool(info["is_success"]),
        "terminated": episode.terminated,
        "truncated": episode.truncated,
        "steps": episode.steps,
        "return": episode.episode_return,
        "wall_time_s": episode.wall_time,
        "steps_per_s": episode.steps / max(episode.wall_time, 1e-9),
        "intervention_events": episode.interventions,
        "recovery_events": episode.recoveries,
        "behaviour": episode.behaviour,
    }
