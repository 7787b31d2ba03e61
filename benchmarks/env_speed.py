"""Environment steps per second, beside Gymnasium's BipedalWalker-v3 measured in the same run.

    python benchmarks/env_speed.py [--chunk 500] [--rounds 20]

Every environment is made and reset once, then all of them are stepped in turn, ``--chunk``
steps at a time, for ``--rounds`` rounds. Interleaving in short chunks means that load from
other processes on a shared machine hits all of them alike, and each ratio is taken within a
round before the median over rounds is printed. Resets at the ends of episodes count in the
steps' time, as they would in training; the first reset of each env is timed apart (building a
1.2 km field is a one-off per episode). Targets (DESIGN §6):

- CropNav-Serpentine-v0 ≥ 1.0 × BipedalWalker-v3 (1081 LiDAR beams against 10),
- CropNav-LongPath-v0 ≥ 0.9 × CropNav-Serpentine-v0 (cost independent of the field's size).

Two policies drive the CropNav envs: uniform random actions, as for BipedalWalker, and the
ground-truth pure-pursuit oracle, which drives the mission, mostly inside the rows where the
LiDAR sees the most stalks. A third CropNav case, the serpentine with three more plots beside
it (four times the stalks, the same neighbourhood), isolates the cost of the field's size from
the cost of the stalks in the LiDAR's range. Only ``env.step`` and ``env.reset`` are timed.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.oracle import OraclePursuit

FOUR_PLOTS = {"field": {"rows_per_plot": [7, 7, 7, 7]}}
REFERENCE = "BipedalWalker-v3"  # the speed reference every benchmark runs beside its cases


def round_ratio(a: list[float], b: list[float]) -> float:
    """The median over rounds of ``a / b`` taken within each round (load from other processes
    on a shared machine hits both sides of a round alike)."""
    return statistics.median(x / y for x, y in zip(a, b, strict=True))


def tails(seconds: list[float]) -> tuple[float, float, float]:
    """``(median, p99, max)`` of per-call wall times, in milliseconds."""
    ms = 1e3 * np.asarray(seconds)
    return float(np.median(ms)), float(np.quantile(ms, 0.99)), float(ms.max())


@dataclass
class Case:
    label: str
    env_id: str
    policy: str  # "random" or "oracle"
    scenario: dict | None = None
    env: Any = None
    info: dict = field(default_factory=dict)
    oracle: OraclePursuit = field(default_factory=OraclePursuit)
    first_reset: float = 0.0
    rates: list[float] = field(default_factory=list)

    def start(self, seed: int) -> None:
        kwargs = {"scenario": self.scenario} if self.scenario else {}
        self.env = gym.make(self.env_id, **kwargs)
        self.env.action_space.seed(seed)
        began = time.perf_counter()
        _, self.info = self.env.reset(seed=seed)
        self.first_reset = time.perf_counter() - began
        if self.policy == "oracle":
            self.oracle.reset(self.info)

    def run(self, steps: int) -> float:
        """Steps per second over the next ``steps`` steps."""
        env, oracle = self.env, self.oracle
        elapsed = 0.0
        info = self.info
        for _ in range(steps):
            action = oracle.act(info) if self.policy == "oracle" else env.action_space.sample()
            began = time.perf_counter()
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                _, info = env.reset()
                if self.policy == "oracle":
                    oracle.reset(info)
            elapsed += time.perf_counter() - began
        self.info = info
        rate = steps / elapsed
        self.rates.append(rate)
        return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--chunk", type=int, default=500, help="steps per env per round")
    parser.add_argument("--rounds", type=int, default=20, help="interleaved rounds")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    cases = [
        Case(REFERENCE, REFERENCE, "random"),
        Case("CropNav-Serpentine-v0", "CropNav-Serpentine-v0", "random"),
        Case("CropNav-LongPath-v0", "CropNav-LongPath-v0", "random"),
        Case("CropNav-Serpentine-v0", "CropNav-Serpentine-v0", "oracle"),
        Case("CropNav-LongPath-v0", "CropNav-LongPath-v0", "oracle"),
        Case("Serpentine, 4 plots", "CropNav-Serpentine-v0", "oracle", FOUR_PLOTS),
    ]
    for case in cases:
        case.start(args.seed)
        case.run(50)  # warm-up: first-step checks, compiled kernels
        case.rates.clear()
    for _ in range(args.rounds):
        for case in cases:
            case.run(args.chunk)
    walker, serp_random, long_random, serp_oracle, long_oracle, four_plots = cases

    def ratio(a: Case, b: Case) -> float:
        return round_ratio(a.rates, b.rates)

    print(
        f"env steps/s: {args.rounds} interleaved rounds of {args.chunk} steps per env; "
        "median and range over rounds; first reset apart"
    )
    for case in cases:
        rates = case.rates
        reset_ms = 1e3 * case.first_reset
        print(
            f"  {case.label:<24} {case.policy:<7} {statistics.median(rates):7.0f}"
            f"   ({min(rates):5.0f}-{max(rates):5.0f})   first reset {reset_ms:6.1f} ms"
        )
    print("ratios, median over rounds of the ratio within a round:")
    rows = [
        ("Serpentine / BipedalWalker (random)", ratio(serp_random, walker), "target >= 1.0"),
        ("Serpentine / BipedalWalker (oracle)", ratio(serp_oracle, walker), ""),
        ("LongPath / Serpentine (random)", ratio(long_random, serp_random), "target >= 0.9"),
        ("LongPath / Serpentine (oracle)", ratio(long_oracle, serp_oracle), ""),
        ("Serpentine 4 plots / Serpentine", ratio(four_plots, serp_oracle), "field size alone"),
    ]
    for name, value, note in rows:
        print(f"  {name:<38} {value:5.2f}  {note}")
    for case in cases:
        case.env.close()


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
