"""Per-step cost of the CropNav stack, and closed-loop env + stack steps per second.

    python benchmarks/stack_speed.py [--steps 3000] [--seed 0]

Drives ``CropNav-Serpentine-v0`` with :class:`cropnav_gym.stack.agent.CropNavAgent` and prints
the median time per control step of the MPC solve, the MHE solve (at 5 Hz, on the steps that
have one), the row perception and in-row classifier, and the whole ``agent.predict`` call, with
the issue's targets, and the closed-loop rate of env step plus agent.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import Counter

import gymnasium as gym

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.stack.agent import CropNavAgent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = gym.make("CropNav-Serpentine-v0")
    obs, info = env.reset(seed=args.seed)
    agent = CropNavAgent()
    agent.reset(info)
    rows_time, agent_time, env_time = [], [], []
    mpc_time, mhe_time = [], []
    mpc_solvers, mhe_solvers = Counter(), Counter()
    update = agent.rows.update

    def timed_rows(*a, **k):
        began = time.perf_counter()
        out = update(*a, **k)
        rows_time.append(time.perf_counter() - began)
        return out

    agent.rows.update = timed_rows
    for _ in range(50):  # warm-up: compiled kernels, first solves
        action, _ = agent.predict(obs)
        obs, *_ = env.step(action)
    rows_time.clear()
    began_loop = time.perf_counter()
    for _ in range(args.steps):
        began = time.perf_counter()
        action, _ = agent.predict(obs)
        agent_time.append(time.perf_counter() - began)
        telemetry = agent.telemetry
        mpc_time.append(telemetry.mpc_time)
        mpc_solvers[telemetry.mpc_solver] += 1
        if telemetry.mhe_solver:
            mhe_time.append(telemetry.mhe_time)
            mhe_solvers[telemetry.mhe_solver] += 1
        began = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        env_time.append(time.perf_counter() - began)
        if terminated or truncated:
            obs, info = env.reset()
            agent.reset(info)
    loop = time.perf_counter() - began_loop

    def ms(values: list[float]) -> str:
        return f"{1e3 * statistics.median(values):6.3f} ms"

    print(f"CropNav stack on CropNav-Serpentine-v0, {args.steps} steps, medians per call")
    print(f"  MPC solve                 {ms(mpc_time)}   target <= 0.5 ms")
    print(f"  MHE solve (5 Hz)          {ms(mhe_time)}   target <= 0.3 ms")
    print(f"  row perception update     {ms(rows_time)}")
    print(f"  whole agent.predict       {ms(agent_time)}   target <= 1.5 ms")
    print(f"  env.step                  {ms(env_time)}")
    print(f"  closed loop env + agent   {args.steps / loop:6.0f} steps/s   target >= 500")
    print(f"  MPC solvers used: {dict(mpc_solvers)}, MHE solvers used: {dict(mhe_solvers)}")


if __name__ == "__main__":
    main()
