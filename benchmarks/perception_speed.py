"""Time per call of the row perception and the in-row classifier on real scans.

    python benchmarks/perception_speed.py [--steps 3000] [--repeats 5] [--seed 0]

Records ``--steps`` control steps of CropNav-Serpentine-v0 driven by the ground-truth oracle
(the first lane, its headland turn and the start of the second lane with the defaults: in-row
scans, open-headland scans and the re-acquisition after the turn), then replays the scans in
order through ``RowPerception.update`` and ``InRowClassifier.update``, ``--repeats`` times,
timing every call. Prints the median and 90th percentile per call, the re-acquisition updates
(after a blind spell, with the heading sweep) apart, and the cost of ``Lidar.points`` (ranges
to body-frame points) that a caller pays once for both. Target (DESIGN §6): perception ≤ 0.3 ms
per update for 1081 beams.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.sensors.lidar import Lidar
from cropnav_gym.stack.perception import InRowClassifier, RowPerception

MU, NU = 0.97, 0.85  # nominal traction coefficients
TRACK = 0.27  # [m]
TARGET_MS = 0.3


def record(steps: int, seed: int) -> tuple[Lidar, list[np.ndarray], list[tuple[float, float]]]:
    """Scans (ranges) and commanded (v, ω) of an oracle drive."""
    env = gym.make("CropNav-Serpentine-v0")
    _, info = env.reset(seed=seed)
    oracle = OraclePursuit()
    oracle.reset(info)
    wheel_max = env.unwrapped.scenario.robot.wheel_speed_max
    scans, inputs = [], []
    for _ in range(steps):
        action = oracle.act(info)
        obs, _, terminated, _, info = env.step(action)
        left, right = action.astype(float) * wheel_max
        scans.append(obs["lidar"].copy())
        inputs.append((0.5 * (left + right), (right - left) / TRACK))
        if terminated:
            break
    lidar = Lidar(env.unwrapped.lidar.spec)
    env.close()
    return lidar, scans, inputs


def summary(label: str, seconds: list[float]) -> str:
    ms = 1e3 * np.asarray(seconds)
    return (
        f"  {label:<34} median {np.median(ms):6.3f} ms   p90 {np.percentile(ms, 90):6.3f} ms"
        f"   ({ms.size} calls)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000, help="control steps recorded")
    parser.add_argument("--repeats", type=int, default=5, help="replays of the recording")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    lidar, scans, inputs = record(args.steps, args.seed)
    clock = time.perf_counter
    points_time, points = [], []
    for ranges in scans:
        began = clock()
        points.append(lidar.points(ranges))
        points_time.append(clock() - began)

    perception, classifier = RowPerception(), InRowClassifier()
    tracking_time, reacquire_time, classify_time = [], [], []
    dt = 0.1
    for _ in range(args.repeats):
        perception.reset()
        classifier.reset()
        for scan, u in zip(points, inputs, strict=True):
            blind = not perception.tracking
            began = clock()
            perception.update(scan, u, MU, NU, dt)
            elapsed = clock() - began
            (reacquire_time if blind else tracking_time).append(elapsed)
            began = clock()
            classifier.update(scan)
            classify_time.append(clock() - began)

    update_time = tracking_time + reacquire_time
    print(
        f"perception on {len(scans)} real scans of CropNav-Serpentine-v0 (seed {args.seed}), "
        f"{args.repeats} replays; {lidar.spec.n_beams} beams, "
        f"median {np.median([p.shape[0] for p in points]):.0f} returns per scan"
    )
    print(summary("RowPerception.update, all", update_time))
    print(summary("  while tracking", tracking_time))
    if reacquire_time:
        print(summary("  re-acquiring (heading sweep)", reacquire_time))
    print(summary("InRowClassifier.update", classify_time))
    print(summary("Lidar.points (once per scan)", points_time))
    median_ms = 1e3 * float(np.median(update_time))
    verdict = "meets" if median_ms <= TARGET_MS else "misses"
    print(f"RowPerception.update median {median_ms:.3f} ms {verdict} the {TARGET_MS} ms target")


if __name__ == "__main__":
    main()
