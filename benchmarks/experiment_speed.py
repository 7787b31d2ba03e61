"""The experiment runner's wall time per protocol on each engine: the local process pool and Ray.

    python benchmarks/experiment_speed.py [--suite paper] [--seeds 2] [--max-steps 300]
        [--workers 1 2] [--engines local ray] [--rounds 2]

Runs the same tasks (``--suite``'s protocols on the first ``--seeds`` evaluation seeds, each run
cut at ``--max-steps``) through :func:`cropnav_gym.experiments.runner.run_tasks` for each engine
and worker count, in interleaved rounds, so that load from other processes on a shared machine
hits all cases alike. A case's time is from the call to its last record, start-up included: a
fresh process pool, or ``ray.init`` with ``num_cpus=workers`` and its shutdown (the Ray start-up
is also printed on its own). Printed: each case's median and range over rounds, the wall time
per protocol (the case's time over the number of protocols), its control steps per second, the
ratios Ray / local at each worker count and x2 / x1 on each engine (the scaling curve here),
and whether every case's records equal the first's.

``--engines ray`` needs the ray extra (``.venv-ray``). On N machines of this kind a protocol
set would take at best this machine's time × (2 / (2 N)) plus Ray's start-up: a projection from
the scaling measured here, not a measurement.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, field

from cropnav_gym.experiments.protocols import SUITES, suite_protocols
from cropnav_gym.experiments.runner import Task, run_tasks
from cropnav_gym.seeds import EVAL


@dataclass
class Case:
    engine: str
    workers: int
    times: list[float] = field(default_factory=list)  # [s] wall per round
    records: list[dict] | None = None

    @property
    def label(self) -> str:
        return f"{self.engine} x{self.workers}"

    def run(self, tasks: list[Task]) -> None:
        began = time.perf_counter()
        records = run_tasks(tasks, workers=self.workers, progress=False, engine=self.engine)
        self.times.append(time.perf_counter() - began)
        self.records = records


def ray_start_up(workers: int) -> float:
    """Seconds from ``ray.init`` to a first trivial task's result, and its shutdown."""
    import ray

    from cropnav_gym.ray.envs import runtime_env

    began = time.perf_counter()
    ray.init(num_cpus=workers, runtime_env=runtime_env(), log_to_driver=False)
    ray.get(ray.remote(lambda: None).remote())
    ray.shutdown()
    return time.perf_counter() - began


#: What differs between two runs of the same episode: the wall clock.
TIMING = {"wall_time_s", "steps_per_s"}


def comparable(records: list[dict]) -> list[dict]:
    """The records without what differs between runs of the same episodes (wall times)."""
    return [{k: v for k, v in r.items() if k not in TIMING} for r in records]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", choices=SUITES, default="paper")
    parser.add_argument("--seeds", type=int, default=2, help="evaluation seeds per protocol")
    parser.add_argument("--max-steps", type=int, default=300, help="control steps per run")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--engines", nargs="+", choices=("local", "ray"), default=["local", "ray"])
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds")
    args = parser.parse_args()

    protocols = suite_protocols(args.suite)
    seeds = [EVAL.start + i for i in range(args.seeds)]
    tasks = [Task(p, s, args.max_steps) for p in protocols for s in seeds]
    cases = [Case(engine, n) for engine in args.engines for n in args.workers]
    start_ups = []
    for _ in range(args.rounds):
        for case in cases:
            case.run(tasks)
        if "ray" in args.engines:
            start_ups.append(ray_start_up(max(args.workers)))
    steps = sum(int(r["steps"]) for r in cases[0].records or [])
    print(
        f"{args.suite}: {len(protocols)} protocols x {len(seeds)} seeds, runs of up to "
        f"{args.max_steps} steps ({steps} control steps in all); {args.rounds} interleaved "
        "rounds, median (range) of the wall time from the call to the last record"
    )
    for case in cases:
        median = statistics.median(case.times)
        print(
            f"  {case.label:<10} {median:7.1f} s ({min(case.times):.1f}-{max(case.times):.1f})"
            f"   {median / len(protocols):6.1f} s per protocol   {steps / median:6.0f} steps/s"
        )
    if start_ups:
        print(f"  Ray start-up and shutdown alone: {statistics.median(start_ups):.1f} s (median)")

    def find(engine: str, workers: int) -> Case:
        return next(c for c in cases if c.engine == engine and c.workers == workers)

    def ratio(a: Case, b: Case) -> float:
        return statistics.median(x / y for x, y in zip(a.times, b.times, strict=True))

    print("ratios of wall time, median over rounds of the ratio within a round:")
    if {"local", "ray"} <= set(args.engines):
        for n in args.workers:
            print(f"  ray / local x{n:<3} {ratio(find('ray', n), find('local', n)):5.2f}")
    low = min(args.workers)
    for engine in args.engines:
        for n in args.workers:
            if n != low:
                value = ratio(find(engine, n), find(engine, low))
                print(f"  {engine} x{n} / x{low:<3} {value:5.2f}  (ideal {low / n:.2f})")
    same = all(comparable(c.records or []) == comparable(cases[0].records or []) for c in cases)
    print(f"every case's records equal the first's: {same}")


if __name__ == "__main__":
    main()
