"""Per-step cost of the CropNav stack, closed-loop rates, and the MPC over every task's references.

    python benchmarks/stack_speed.py [--steps 3000] [--decisions 300] [--seed 0]
                                     [--solvers condensed casadi]

For each solver family (``--solvers``: ``condensed`` sets ``mpc.solver`` and ``mhe.solver`` to
the stack's own compiled solvers, the default; ``casadi`` sets both to casadi's; the first is
measured, the others are its references in the same process, so the ratios compare like with
like on a shared machine), it prints:

- **The stack on its own mission** (``CropNav-Serpentine-v0``, ``--steps`` control steps): the
  median time per call of the MPC solve, the MHE solve (at 5 Hz, on the steps that have one),
  the row perception update and the whole ``agent.predict``; each stage of the pipeline
  (``STAGES``: the gates, the estimate with the GNSS epoch's MHE update, the perception, the
  supervisor, the reference, the control with its MPC solve), per call and per step; env.step;
  and the closed-loop rate of env step plus agent.
- **The MPC over the references every task produces**: the stack's missions (above), the
  supervisor task under random modes (``CropNav-Supervisor-v0``, ``--decisions`` random
  actions: the reference jumps that break solvers), and the assist task under random residuals
  (``CropNav-Assist-v0``, as many control steps): median, p99 and max of the solve time, the
  primary solver's success rate, and its failures by kind (the solver's return status).
- **The learning tasks' rates**: supervisor decisions per second and assist steps per second
  under random actions (what PPO sees early in training).

The speed issue's targets are printed beside each row. Speed is a benchmark's business, never
a test's.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import statistics
import time
from collections import Counter, defaultdict
from typing import Any

import gymnasium as gym
import numpy as np

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.control.mpc import SOLVERS, Mpc, MpcConfig
from cropnav_gym.stack.estimation import Mhe, MheConfig
from cropnav_gym.stack.perception.stage import LidarRowPerception

WARM_UP = "warm-up"  # the source of the solves left out: first calls, compiles

TARGETS = {
    "mpc": "<= 0.1 ms median, <= 0.3 ms p99, <= 2 ms max",
    "success": ">= 99.9 % first attempt",
    "mhe": "<= 0.05 ms",
    "rows": "<= 0.05 ms",
    "predict": "<= 0.15 ms (<= 1 BipedalWalker step)",
    "loop": ">= 2500 steps/s (>= 0.4 x BipedalWalker)",
    "supervisor": ">= 500 decisions/s",
    "assist": ">= 2000 steps/s",
}


@dataclasses.dataclass
class Solves:
    """Every MPC solve of one source: its wall time, the attempt used, the primary's status."""

    times: list[float] = dataclasses.field(default_factory=list)
    used: Counter = dataclasses.field(default_factory=Counter)
    primary_status: Counter = dataclasses.field(default_factory=Counter)

    def add(self, other: Solves) -> None:
        self.times += other.times
        self.used.update(other.used)
        self.primary_status.update(other.primary_status)


class MpcRecorder:
    """Records every :meth:`Mpc.solve` of the process under the current source's name, and
    every :meth:`Mhe.update`'s solver and primary status in :attr:`mhe_by_source`."""

    def __init__(self) -> None:
        self.source = "none"
        self.by_source: dict[str, Solves] = defaultdict(Solves)
        self.mhe_by_source: dict[str, Solves] = defaultdict(Solves)
        self._solve = Mpc.solve
        self._update = Mhe.update

    def __enter__(self) -> MpcRecorder:
        recorder, solve = self, self._solve

        def recorded(mpc: Mpc, *args: Any, **kwargs: Any) -> Any:
            primary = mpc.nlp.attempts[0]
            calls = mpc.nlp.stats[primary.name].calls
            began = time.perf_counter()
            solution = solve(mpc, *args, **kwargs)
            elapsed = time.perf_counter() - began
            solves = recorder.by_source[recorder.source]
            solves.times.append(elapsed)
            solves.used[solution.solver] += 1
            if mpc.nlp.stats[primary.name].calls > calls:  # the primary ran (finite input)
                solves.primary_status[str(primary.call.stats().get("return_status"))] += 1
            return solution

        update = self._update

        def recorded_mhe(mhe: Mhe, *args: Any, **kwargs: Any) -> Any:
            primary = mhe.nlp.attempts[0]
            calls = mhe.nlp.stats[primary.name].calls
            estimate = update(mhe, *args, **kwargs)
            solves = recorder.mhe_by_source[recorder.source]
            if estimate.solver != "none":  # a solve ran (the MHE is initialised)
                solves.times.append(estimate.solve_time)
                solves.used[estimate.solver] += 1
            if mhe.nlp.stats[primary.name].calls > calls:
                solves.primary_status[str(primary.call.stats().get("return_status"))] += 1
            return estimate

        Mpc.solve = recorded  # type: ignore[method-assign]
        Mhe.update = recorded_mhe  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        Mpc.solve = self._solve  # type: ignore[method-assign]
        Mhe.update = self._update  # type: ignore[method-assign]


def agent_config(solver: str) -> AgentConfig:
    """The stack with every solver of one family: "condensed" (the default: the MPC's and the
    MHE's own compiled solvers) or "casadi" (both on casadi, as in earlier releases)."""
    return AgentConfig(mpc=MpcConfig(solver=solver), mhe=MheConfig(solver=solver))


#: The pipeline's stages (CropNavAgent.act) and the parts of the GNSS epoch, timed per call.
STAGES = (
    "gate.read",
    "localiser.estimate",
    "localiser._fuse_fix",
    "localiser.mhe.update",
    "localiser.ekf.predict_imu",
    "perception.perceive",
    "_supervise",
    "_reference",
    "_control",
    "controller.solve",
)


def timed(function: Any, times: list[float]) -> Any:
    """``function``, appending the wall time of each call to ``times``."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        began = time.perf_counter()
        out = function(*args, **kwargs)
        times.append(time.perf_counter() - began)
        return out

    return wrapper


def ms(values: list[float]) -> float:
    return 1e3 * statistics.median(values)


def stack_mission(recorder: MpcRecorder, solver: str, steps: int, seed: int) -> dict[str, Any]:
    """The stack on its serpentine mission: per-stage medians and the closed-loop rate."""
    env = gym.make("CropNav-Serpentine-v0")
    obs, info = env.reset(seed=seed)
    agent = CropNavAgent(agent_config(solver))
    agent.reset(info)
    rows_time, agent_time, env_time, mhe_time = [], [], [], []
    perception = agent.perception
    assert isinstance(perception, LidarRowPerception)  # the stack's own, whose lane filter is timed
    update = perception.rows.update

    def timed_rows(*a: Any, **k: Any) -> Any:
        began = time.perf_counter()
        out = update(*a, **k)
        rows_time.append(time.perf_counter() - began)
        return out

    perception.rows.update = timed_rows  # type: ignore[method-assign]
    stages: dict[str, list[float]] = {name: [] for name in STAGES}
    for name in STAGES:  # each stage of the pipeline and the GNSS epoch's parts, timed
        *path, attribute = name.split(".")
        owner = functools.reduce(getattr, path, agent)
        setattr(owner, attribute, timed(getattr(owner, attribute), stages[name]))
    source, recorder.source = recorder.source, WARM_UP
    for _ in range(50):  # warm-up: compiled kernels (a first compile takes seconds), solves
        action, _ = agent.predict(obs)
        obs, *_ = env.step(action)
    rows_time.clear()
    for times in stages.values():
        times.clear()
    recorder.source = source
    began_loop = time.perf_counter()
    for _ in range(steps):
        began = time.perf_counter()
        action, _ = agent.predict(obs)
        agent_time.append(time.perf_counter() - began)
        telemetry = agent.telemetry
        if telemetry.mhe_solver:
            mhe_time.append(telemetry.mhe_time)
        began = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        env_time.append(time.perf_counter() - began)
        if terminated or truncated:
            obs, info = env.reset()
            agent.reset(info)
    loop = time.perf_counter() - began_loop
    return {
        "mhe": ms(mhe_time),
        "rows": ms(rows_time),
        "predict": ms(agent_time),
        "env": ms(env_time),
        "loop": steps / loop,
        "stages": {name: (ms(t) if t else 0.0, 1e3 * sum(t) / steps) for name, t in stages.items()},
    }


def random_task(recorder: MpcRecorder, env_id: str, solver: str, steps: int, seed: int) -> float:
    """``steps`` random actions on a learning task; its steps per second."""
    source, recorder.source = recorder.source, WARM_UP
    env = gym.make(env_id, agent=agent_config(solver))
    env.action_space.seed(seed)
    env.reset(seed=seed)
    env.step(env.action_space.sample())
    recorder.source = source
    began = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - began)
    env.close()
    return rate


def mpc_row(label: str, solves: Solves) -> str:
    times = 1e3 * np.asarray(solves.times)
    primary = sum(solves.primary_status.values())
    ok = solves.primary_status.get("converged", 0) + solves.primary_status.get("Solve_Succeeded", 0)
    failures = {k: v for k, v in solves.primary_status.items() if k not in ("converged",)}
    failures.pop("Solve_Succeeded", None)
    return (
        f"  {label:<22} {len(times):6d} solves  median {np.median(times):6.3f} ms  "
        f"p99 {np.quantile(times, 0.99):6.3f} ms  max {times.max():7.2f} ms  "
        f"primary converged {100.0 * ok / max(primary, 1):6.2f} %  "
        f"used {dict(solves.used)}  primary failures {failures or '{}'}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--decisions", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solvers", nargs="+", choices=SOLVERS, default=list(SOLVERS))
    args = parser.parse_args()

    results: dict[str, dict[str, Any]] = {}
    for solver in args.solvers:
        with MpcRecorder() as recorder:
            recorder.source = "stack missions"
            mission = stack_mission(recorder, solver, args.steps, args.seed)
            recorder.source = "supervisor, random"
            supervisor = random_task(
                recorder, "CropNav-Supervisor-v0", solver, args.decisions, args.seed
            )
            recorder.source = "assist, random"
            assist = random_task(recorder, "CropNav-Assist-v0", solver, args.decisions, args.seed)
        recorder.by_source.pop(WARM_UP, None)
        recorder.mhe_by_source.pop(WARM_UP, None)
        everything, mhe_everything = Solves(), Solves()
        for solves in recorder.by_source.values():
            everything.add(solves)
        for solves in recorder.mhe_by_source.values():
            mhe_everything.add(solves)
        results[solver] = {
            **mission,
            "supervisor": supervisor,
            "assist": assist,
            "solves": dict(recorder.by_source),
            "all": everything,
            "mhe_solves": dict(recorder.mhe_by_source),
            "mhe_all": mhe_everything,
        }

    first = args.solvers[0]
    for solver in args.solvers:
        r = results[solver]
        mine = " (measured)" if solver == first else f" (reference for {first})"
        print(f"\nsolvers = {solver} (mpc.solver, mhe.solver){mine}")
        print(f"CropNav stack on CropNav-Serpentine-v0, {args.steps} steps, medians per call")
        print(f"  MHE solve (5 Hz)          {r['mhe']:6.3f} ms   target {TARGETS['mhe']}")
        print(f"  row perception update     {r['rows']:6.3f} ms   target {TARGETS['rows']}")
        print(f"  whole agent.predict       {r['predict']:6.3f} ms   target {TARGETS['predict']}")
        print(f"  env.step                  {r['env']:6.3f} ms")
        print("  agent.predict by stage: median per call, mean per control step")
        for name, (median, per_step) in r["stages"].items():
            print(f"    {name:<20} {median:6.3f} ms   {per_step:6.3f} ms/step")
        print(f"  closed loop env + agent   {r['loop']:6.0f} steps/s   target {TARGETS['loop']}")
        print(
            f"  CropNav-Supervisor-v0, random actions {r['supervisor']:6.1f} decisions/s   "
            f"target {TARGETS['supervisor']}"
        )
        print(
            f"  CropNav-Assist-v0, random actions     {r['assist']:6.1f} steps/s   "
            f"target {TARGETS['assist']}"
        )
        print(f"MPC solves (target {TARGETS['mpc']}; primary success {TARGETS['success']})")
        for label, solves in r["solves"].items():
            print(mpc_row(label, solves))
        print(mpc_row("all of them", r["all"]))
        print("MHE solves (5 Hz; primary success, its failures by kind)")
        for label, solves in r["mhe_solves"].items():
            print(mpc_row(label, solves))
        print(mpc_row("all of them", r["mhe_all"]))
    if len(args.solvers) > 1:
        print(f"\nratios {first} / reference, same process")
        for solver in args.solvers[1:]:
            a, b = results[first], results[solver]
            mpc_ratio = statistics.median(b["all"].times) / statistics.median(a["all"].times)
            print(
                f"  vs {solver}: MPC median {mpc_ratio:5.1f}x faster, predict "
                f"{b['predict'] / a['predict']:4.2f}x, closed loop {a['loop'] / b['loop']:4.2f}x, "
                f"supervisor {a['supervisor'] / b['supervisor']:4.2f}x, "
                f"assist {a['assist'] / b['assist']:4.2f}x"
            )


if __name__ == "__main__":
    main()
