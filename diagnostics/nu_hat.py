"""How the plant's departures from Eq. (1) bias the MHE's ν̂, between the rows.

The stack's model is the paper's Eq. (1): v = μ·(v_l + v_r)/2, ω = ν·(v_r − v_l)/L. The
simulated plant is not (docs/realism.md): a yaw-rate disturbance from rough ground, side slip,
an offset centre of rotation, unequal motor gains and a deadband. Between the rows the robot
drives nearly straight, ν is barely observable, and any steady turn the controller commands
to hold a lane against those effects, with no turn resulting, reads to the MHE as a low ν.
This script drives the stack on the serpentine with each group of effects switched off and
prints ν̂ against the plant's effective ν over the in-row steps after the first 10 s.

    python diagnostics/nu_hat.py --seeds 2 --steps 2000
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.stack.agent import CropNavAgent

#: Plant variants: the robot keys each sets (docs/scenarios.md, ``robot``).
CASES: dict[str, dict[str, float]] = {
    "the plant as it is": {},
    "equal motor gains": {"motor_gain_std": 0.0},
    "no yaw disturbance": {"yaw_disturbance": 0.0},
    "no side slip, centred rotation": {"side_slip_gain": 0.0, "icr_offset": 0.0},
    "none of these, no deadband": {
        "motor_gain_std": 0.0,
        "yaw_disturbance": 0.0,
        "side_slip_gain": 0.0,
        "icr_offset": 0.0,
        "motor_deadband": 0.0,
    },
}


def in_row_estimates(robot: dict[str, float], seeds: range, steps: int) -> np.ndarray:
    """(k, 2): ν̂ and the plant's ν on every in-row step after 10 s, over ``seeds``."""
    pairs = []
    for seed in seeds:
        env = gym.make("CropNav-Serpentine-v0", scenario={"robot": robot})
        obs, info = env.reset(seed=seed)
        agent = CropNavAgent()
        agent.reset(info)
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            if info["time"] > 10.0 and info["in_row"]:
                pairs.append((agent.telemetry.nu, float(info["nu"])))
            if terminated or truncated:
                break
        env.close()
    return np.asarray(pairs)


def main() -> None:
    """Print the table (Markdown) for the seeds and steps asked for."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=2, help="evaluation seeds from 1000000")
    parser.add_argument("--steps", type=int, default=2000, help="control steps per run")
    args = parser.parse_args()
    seeds = range(1_000_000, 1_000_000 + args.seeds)
    print("| plant | ν̂ median (10th–90th percentile) | plant's ν median | in-row steps |")
    print("|---|---|---|---|")
    for name, robot in CASES.items():
        pairs = in_row_estimates(robot, seeds, args.steps)
        low, mid, high = np.percentile(pairs[:, 0], [10, 50, 90])
        print(
            f"| {name} | {mid:.2f} ({low:.2f}–{high:.2f}) | {np.median(pairs[:, 1]):.2f} | "
            f"{len(pairs)} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
