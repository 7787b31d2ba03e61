"""Environment steps per second, beside Gymnasium's BipedalWalker-v3 measured in the same run.

    python benchmarks/env_speed.py [--steps 3000] [--rounds 5]

Each round runs every environment for ``--steps`` steps (rounds interleave the environments, so
that load from other processes on a shared machine hits all of them alike) and the medians over
rounds are printed, with the ratios the targets are stated in (DESIGN §6):

- CropNav-Serpentine-v0 ≥ 1.0 × BipedalWalker-v3 (1081 LiDAR beams against 10),
- CropNav-LongPath-v0 ≥ 0.9 × CropNav-Serpentine-v0 (cost independent of the field's size).

Two policies drive the CropNav envs: uniform random actions, as for BipedalWalker, and the
ground-truth pure-pursuit oracle, which keeps the robot in the rows where the LiDAR sees the
most stalks. Only ``env.step`` and ``env.reset`` are timed, not the policies; the first
reset of each run is reported apart (building a 1.2 km field is a one-off per episode).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.oracle import OraclePursuit

Policy = Callable[[dict], np.ndarray]


#: The serpentine field with three more identical plots beside it: four times the stalks, the
#: same neighbourhood around the robot. Its ratio to the plain serpentine isolates the cost of
#: the field's size from the cost of the stalks the LiDAR sees.
FOUR_PLOTS = {"field": {"rows_per_plot": [7, 7, 7, 7]}}


def run(
    env_id: str, steps: int, seed: int, policy: str, scenario: dict | None = None
) -> tuple[float, float]:
    """(steps per second, seconds of the first reset) of ``env_id`` over ``steps`` steps.

    The first reset is timed on its own; resets at the ends of episodes within the run count
    in the steps' time, as they would in training.
    """
    env = gym.make(env_id, scenario=scenario) if scenario else gym.make(env_id)
    env.action_space.seed(seed)
    oracle = OraclePursuit()
    elapsed = 0.0
    start = time.perf_counter()
    _, info = env.reset(seed=seed)
    first_reset = time.perf_counter() - start
    if policy == "oracle":
        oracle.reset(info)
    for _ in range(steps):
        action = oracle.act(info) if policy == "oracle" else env.action_space.sample()
        start = time.perf_counter()
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            _, info = env.reset()
            if policy == "oracle":
                oracle.reset(info)
        elapsed += time.perf_counter() - start
    env.close()
    return steps / elapsed, first_reset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per env per round")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    cases = [
        ("BipedalWalker-v3", "random"),
        ("CropNav-Serpentine-v0", "random"),
        ("CropNav-LongPath-v0", "random"),
        ("CropNav-Serpentine-v0", "oracle"),
        ("CropNav-LongPath-v0", "oracle"),
        ("CropNav-Serpentine-v0 x4 plots", "oracle"),
    ]
    results: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    resets: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    for round_index in range(args.rounds):
        for env_id, policy in cases:
            base_id, _, variant = env_id.partition(" ")
            scenario = FOUR_PLOTS if variant else None
            rate, reset = run(base_id, args.steps, args.seed + round_index, policy, scenario)
            results[(env_id, policy)].append(rate)
            resets[(env_id, policy)].append(reset)
    median = {case: statistics.median(values) for case, values in results.items()}

    print(
        f"env steps/s: median of {args.rounds} rounds x {args.steps} steps "
        "(episode-end resets included), and the median time of a reset"
    )
    for (env_id, policy), value in median.items():
        spread = f"{min(results[(env_id, policy)]):.0f}-{max(results[(env_id, policy)]):.0f}"
        reset_ms = 1e3 * statistics.median(resets[(env_id, policy)])
        print(
            f"  {env_id:<30} {policy:<7} {value:8.0f}   (range {spread:>11})"
            f"   reset {reset_ms:6.1f} ms"
        )
    walker = median[("BipedalWalker-v3", "random")]
    print("ratios (targets: Serpentine / BipedalWalker >= 1.0, LongPath / Serpentine >= 0.9)")
    for policy in ("random", "oracle"):
        serpentine = median[("CropNav-Serpentine-v0", policy)]
        long_path = median[("CropNav-LongPath-v0", policy)]
        print(f"  {policy:<7} Serpentine / BipedalWalker = {serpentine / walker:5.2f}")
        print(f"  {policy:<7} LongPath / Serpentine      = {long_path / serpentine:5.2f}")
    four = median[("CropNav-Serpentine-v0 x4 plots", "oracle")]
    serpentine = median[("CropNav-Serpentine-v0", "oracle")]
    print(
        f"  oracle  Serpentine x4 plots / Serpentine = {four / serpentine:5.2f} (field size alone)"
    )


if __name__ == "__main__":
    main()
