"""Speed of the state estimators: the MHE of Eq. (2) and the planar EKF.

    python benchmarks/estimation_speed.py [--seconds 300] [--seed 0] [--rounds 3]

The ground-truth oracle drives ``CropNav-Serpentine-v0`` for ``--seconds`` of simulated time
(the first lane, its headland turn and into the next lane: open sky, canopy, dropouts) and every
MHE input (GNSS epoch, compass, mean command) and every step's IMU samples are recorded. The
recording is then replayed ``--rounds`` times into fresh estimators, timing only their calls:

- MHE ``update`` per GNSS epoch — the whole call (bookkeeping, warm start, primary SQP/qrqp,
  any fallback) and the solver part alone — median and 90th percentile; the share of epochs
  that needed the IPOPT fallback or fell back to the prediction. The same with the
  ``"multiple"`` (multiple-shooting) transcription for comparison;
- EKF ``predict`` per IMU sample, ``predict_imu`` per env step (10 samples) and ``correct`` per
  MHE output.

Target (DESIGN §6): MHE ≤ 0.3 ms median per update.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.stack.estimation import Ekf, Mhe, MheConfig
from cropnav_gym.stack.model import SkidSteer

WHEEL_MAX = 1.2  # [m/s] the env's action scale
IMU_DT = 0.01  # [s]


@dataclass
class Recording:
    epochs: list[tuple]  # MHE update arguments per GNSS epoch
    steps: list[tuple[float, np.ndarray]]  # (commanded v, gyro z samples) per env step


def record(seconds: float, seed: int) -> Recording:
    env = gym.make("CropNav-Serpentine-v0")
    obs, info = env.reset(seed=seed)
    oracle = OraclePursuit()
    oracle.reset(info)
    skid = SkidSteer(track_width=0.27)
    epochs, steps, commands, last_epoch = [], [], [], 0.0
    while info["time"] < seconds:
        action = oracle.act(info)
        obs, _, _, _, info = env.step(action)
        v, omega = skid.command(*(WHEEL_MAX * float(a) for a in action))
        commands.append((v, omega))
        steps.append((v, obs["imu"][:, 2].astype(float)))
        gnss, now = obs["gnss"], info["time"]
        fresh = gnss[4] < 0.05 and gnss[3] > 0
        if fresh or (gnss[3] == 0 and now - last_epoch > 0.15):
            epochs.append(
                (
                    gnss[:2].astype(float) if fresh else None,
                    float(gnss[2]),
                    float(obs["compass"][0]),
                    np.mean(commands, axis=0),
                    now - last_epoch,
                    int(gnss[3]),
                )
            )
            commands, last_epoch = [], now
    env.close()
    return Recording(epochs, steps)


def replay_mhe(recording: Recording, config: MheConfig) -> tuple[list[float], list[float], dict]:
    mhe = Mhe(config)
    update_times, solve_times, solvers = [], [], {}
    for z_gnss, std, compass, u_mean, dt, fix in recording.epochs:
        start = time.perf_counter()
        estimate = mhe.update(z_gnss, std, compass, u_mean, dt, gnss_fix=fix)
        update_times.append(time.perf_counter() - start)
        solve_times.append(estimate.solve_time)
        solvers[estimate.solver] = solvers.get(estimate.solver, 0) + 1
    return update_times, solve_times, solvers


def replay_ekf(recording: Recording) -> tuple[list[float], list[float], list[float]]:
    """Times ``predict`` per sample and ``predict_imu`` per step on two filters, and
    ``correct`` at every other step (the GNSS rate)."""
    per_sample, per_step = Ekf(), Ekf()
    per_sample.reset((0.0, 0.0, 0.0))
    per_step.reset((0.0, 0.0, 0.0))
    sample_times, step_times, correct_times = [], [], []
    for k, (v, gyro) in enumerate(recording.steps):
        for rate in gyro.tolist():
            start = time.perf_counter()
            per_sample.predict(v, rate, 0.95, IMU_DT)
            sample_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        per_step.predict_imu(v, gyro, 0.95, IMU_DT)
        step_times.append(time.perf_counter() - start)
        if k % 2 == 1:
            z = per_step.state + np.array([0.01, -0.01, 0.001])
            start = time.perf_counter()
            per_step.correct(z)
            correct_times.append(time.perf_counter() - start)
    return sample_times, step_times, correct_times


def us(times: list[float], q: float = 0.5) -> float:
    return 1e6 * float(np.quantile(times, q))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="[s] simulated drive")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=3, help="replays; medians over rounds")
    args = parser.parse_args()
    if args.seconds < 10.0 or args.rounds < 1:
        parser.error("--seconds must be >= 10 and --rounds >= 1")

    recording = record(args.seconds, args.seed)
    n = len(recording.epochs)
    print(f"drive: {args.seconds:g} s of CropNav-Serpentine-v0 (seed {args.seed}), {n} GNSS epochs")
    for label, config in (
        ("single shooting (default)", MheConfig()),
        ("multiple shooting (casadi)", MheConfig(transcription="multiple", solver="casadi")),
    ):
        update_med, update_p90, solve_med = [], [], []
        for _ in range(args.rounds):
            update_times, solve_times, solvers = replay_mhe(recording, config)
            update_med.append(us(update_times))
            update_p90.append(us(update_times, 0.9))
            solve_med.append(us(solve_times))
        fallback = solvers.get("ipopt", 0) / n
        predicted = solvers.get("prediction", 0) / n
        print(f"MHE, {label}, N = {config.horizon}:")
        print(
            f"  update: median {statistics.median(update_med):7.1f} us, "
            f"p90 {statistics.median(update_p90):7.1f} us (solver alone: median "
            f"{statistics.median(solve_med):7.1f} us); target <= 300 us"
        )
        print(
            f"  fallback to IPOPT: {100 * fallback:.2f} % of epochs, "
            f"prediction only: {100 * predicted:.2f} % ({solvers})"
        )

    sample_med, step_med, correct_med = [], [], []
    for _ in range(args.rounds):
        sample_times, step_times, correct_times = replay_ekf(recording)
        sample_med.append(us(sample_times))
        step_med.append(us(step_times))
        correct_med.append(us(correct_times))
    samples = len(recording.steps[0][1])
    print("EKF:")
    print(f"  predict, one IMU sample:        median {statistics.median(sample_med):7.1f} us")
    print(
        f"  predict_imu, {samples:2d} samples (step): median {statistics.median(step_med):7.1f} us"
    )
    print(f"  correct, one MHE output:        median {statistics.median(correct_med):7.1f} us")


if __name__ == "__main__":
    main()
