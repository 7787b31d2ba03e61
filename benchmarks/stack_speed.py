"""The speed issue's targets for the CropNav stack, beside BipedalWalker-v3 in the same run.

    python benchmarks/stack_speed.py [--rounds 10] [--steps 300] [--decisions 60]
                                     [--walker-steps 500] [--seed 0]
                                     [--solvers condensed casadi]

Every case is built and warmed up once (compiled kernels, first solves), then all of them run
in turn, a chunk each, for ``--rounds`` rounds, as in ``env_speed.py``: load from other
processes on a shared machine hits all of them alike, each ratio is taken within a round and
the median over rounds is printed. The cases:

- ``BipedalWalker-v3`` under random actions, ``--walker-steps`` a round: the reference.
- ``CropNav-Serpentine-v0`` under random actions, ``--steps`` a round: the env's own step
  (timed per call) without the stack steering, to compare with its step in the closed loop.
- The closed loop on the stack's own mission (``CropNav-Serpentine-v0`` driven by
  ``agent.predict``, ``--steps`` a round): every ``predict`` and ``env.step`` timed (median,
  p99, max), and the loop's rate.
- The same mission with each stage of the pipeline timed (``STAGES``: the gate, the estimate
  with the GNSS epoch's MHE update, the perception, the supervisor, the reference, the control
  with its MPC solve), the row perception's update and the MHE solve: per call and per step.
  A separate agent, so that the timers do not weigh on the closed loop's figures.
- ``CropNav-Supervisor-v0`` under random modes (``--decisions`` a round, each five control
  steps of the whole stack: the reference jumps that break solvers) and ``CropNav-Assist-v0``
  under random residuals (``--steps`` a round): their rates.

Every MPC solve of the stage-timed mission and of both tasks after their warm-up is recorded
(the stack's own solve time, the attempt used, the primary's status): median, p99 and max, and
the share solved by the first attempt (``--rounds 20 --decisions 330`` gives the issue's 33 000
solves of the supervisor task). After the rounds, the Python calls of 200 ``predict`` calls
are counted. Each ``--solvers`` family (``condensed``: the stack's own compiled solvers, the
default; ``casadi``: casadi's) gets its own cases in the same rounds; the first is measured,
the others are its references.

Printed: every row of the speed issue's target table (``TARGETS``) with the figure now, its
target, its ratio to BipedalWalker-v3 beside the target ratio, and whether each is met (the
absolute targets assume an idle 2-core machine, the ratios hold on a loaded one). PPO's rate is
``train_speed.py``'s. Speed is a benchmark's business, never a test's.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import statistics
import sys
import time
from collections import Counter
from typing import Any

import gymnasium as gym
from env_speed import REFERENCE, round_ratio, tails
from env_speed import Case as EnvCase

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.control.mpc import SOLVERS, Mpc, MpcConfig
from cropnav_gym.stack.estimation import Mhe, MheConfig
from cropnav_gym.stack.perception.stage import LidarRowPerception

WARM_UP = 50  # [control steps] before a case's rounds: compiled kernels, first solves

#: The speed issue's targets: an absolute figure (on the idle 2-core machine) and the ratio to
#: BipedalWalker-v3 it stands for (the issue's own ratios; the assist task's from the walker's
#: rate the others imply, 6 250 steps/s).
TARGETS = {
    "predict": ("<= 0.15 ms", "<= 1.0 walker step"),
    "loop": (">= 2500 steps/s", ">= 0.40 x walker"),
    "supervisor": (">= 500 decisions/s", ">= 0.08 x walker"),
    "assist": (">= 2000 steps/s", ">= 0.32 x walker"),
    "mpc": ("median <= 0.1 ms, p99 <= 0.3 ms, max <= 2 ms", ""),
    "first": (">= 99.9 % first attempt", ""),
}

#: The pipeline's stages (CropNavAgent.act) and the parts of the GNSS epoch, timed per call.
STAGES = (
    "gate.read",
    "localiser.estimate",
    "localiser._fuse_fix",
    "localiser.mhe.update",
    "localiser.ekf.predict_imu",
    "perception.perceive",
    "perception.rows.update",
    "_supervise",
    "_reference",
    "_control",
    "controller.solve",
)


@dataclasses.dataclass
class Solves:
    """Every solve of one source: the stack's solve time, the attempt used, the primary's
    status."""

    times: list[float] = dataclasses.field(default_factory=list)
    used: Counter = dataclasses.field(default_factory=Counter)
    primary_status: Counter = dataclasses.field(default_factory=Counter)

    def add(self, other: Solves) -> None:
        self.times += other.times
        self.used.update(other.used)
        self.primary_status.update(other.primary_status)


def record_mpc(mpc: Mpc, solves: Solves) -> None:
    """Record every later :meth:`Mpc.solve` of this controller into ``solves``, from what the
    solution reports (one Python call more per solve)."""
    solve = mpc.solve

    def recorded(*args: Any, **kwargs: Any) -> Any:
        solution = solve(*args, **kwargs)
        solves.times.append(solution.solve_time)
        solves.used[solution.solver] += 1
        if solution.status != "not run":  # the primary ran (finite input)
            solves.primary_status[solution.status] += 1
        return solution

    mpc.solve = recorded  # type: ignore[method-assign]


def record_mhe(mhe: Mhe, solves: Solves) -> None:
    """Record every later :meth:`Mhe.update` of this estimator that solved into ``solves``."""
    update = mhe.update
    primary = mhe.nlp.attempts[0]

    def recorded(*args: Any, **kwargs: Any) -> Any:
        calls = mhe.nlp.stats[primary.name].calls
        estimate = update(*args, **kwargs)
        if estimate.solver != "none":  # a solve ran (the MHE is initialised)
            solves.times.append(estimate.solve_time)
            solves.used[estimate.solver] += 1
        if mhe.nlp.stats[primary.name].calls > calls:
            solves.primary_status[str(primary.call.stats().get("return_status"))] += 1
        return estimate

    mhe.update = recorded  # type: ignore[method-assign]


def agent_config(solver: str) -> AgentConfig:
    """The stack with every solver of one family: "condensed" (the default: the MPC's and the
    MHE's own compiled solvers) or "casadi" (both on casadi)."""
    return AgentConfig(mpc=MpcConfig(solver=solver), mhe=MheConfig(solver=solver))


def timed(function: Any, times: list[float]) -> Any:
    """``function``, appending the wall time of each call to ``times``."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        began = time.perf_counter()
        out = function(*args, **kwargs)
        times.append(time.perf_counter() - began)
        return out

    return wrapper


@dataclasses.dataclass
class Mission:
    """The stack driving ``CropNav-Serpentine-v0``: a chunk of control steps per round, each
    ``agent.predict`` and ``env.step`` timed, and the loop's steps per second per round."""

    solver: str
    seed: int
    random: bool = False  # random actions in place of the stack's (predict still runs, untimed)
    predict: list[float] = dataclasses.field(default_factory=list)  # [s] per call
    env_step: list[float] = dataclasses.field(default_factory=list)  # [s] per call
    rates: list[float] = dataclasses.field(default_factory=list)  # [steps/s] per round
    predict_medians: list[float] = dataclasses.field(default_factory=list)  # [s] per round

    def start(self) -> None:
        self.env = gym.make("CropNav-Serpentine-v0")
        self.env.action_space.seed(self.seed)
        self.obs, info = self.env.reset(seed=self.seed)
        self.agent = CropNavAgent(agent_config(self.solver))
        self.agent.reset(info)
        self.run(WARM_UP)
        for values in (self.predict, self.env_step, self.rates, self.predict_medians):
            values.clear()

    def run(self, steps: int) -> None:
        env, agent, obs = self.env, self.agent, self.obs
        clock = time.perf_counter
        predict, env_step = [], []
        began_loop = clock()
        for _ in range(steps):
            began = clock()
            action, _ = agent.predict(obs)
            if self.random:
                action = env.action_space.sample()
            stepped = clock()
            obs, _, terminated, truncated, info = env.step(action)
            predict.append(stepped - began)
            env_step.append(clock() - stepped)
            if terminated or truncated:
                obs, info = env.reset()
                agent.reset(info)
        self.rates.append(steps / (clock() - began_loop))
        self.obs = obs
        self.predict += predict
        self.env_step += env_step
        self.predict_medians.append(statistics.median(predict))


@dataclasses.dataclass
class StagedMission(Mission):
    """:class:`Mission` with each of ``STAGES`` timed per call, every MPC and MHE solve
    recorded (source "stack missions") and the MHE's solve times."""

    stages: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    steps: int = 0
    mpc: Solves = dataclasses.field(default_factory=Solves)
    mhe: Solves = dataclasses.field(default_factory=Solves)

    def start(self) -> None:
        super().start()
        self.steps = 0
        agent = self.agent
        for name in STAGES:
            *path, attribute = name.split(".")
            owner = functools.reduce(getattr, path, agent)
            if hasattr(owner, attribute):  # a stage this stack has
                self.stages[name] = []
                setattr(owner, attribute, timed(getattr(owner, attribute), self.stages[name]))
        record_mpc(agent.controller, self.mpc)
        record_mhe(agent.localiser.mhe, self.mhe)
        assert isinstance(agent.perception, LidarRowPerception)  # the stack's own

    def run(self, steps: int) -> None:
        super().run(steps)
        self.steps += steps


@dataclasses.dataclass
class Task:
    """A learning task under random actions: steps (decisions) per second per round, and every
    MPC and MHE solve of its stack after the warm-up."""

    env_id: str
    solver: str
    seed: int
    rates: list[float] = dataclasses.field(default_factory=list)
    mpc: Solves = dataclasses.field(default_factory=Solves)
    mhe: Solves = dataclasses.field(default_factory=Solves)

    def start(self) -> None:
        self.env = gym.make(self.env_id, agent=agent_config(self.solver))
        self.env.action_space.seed(self.seed)
        self.env.reset(seed=self.seed)
        for _ in range(3):
            self.env.step(self.env.action_space.sample())
        agent = self.env.unwrapped.agent
        record_mpc(agent.controller, self.mpc)
        record_mhe(agent.localiser.mhe, self.mhe)

    def run(self, steps: int) -> None:
        env = self.env
        began = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        self.rates.append(steps / (time.perf_counter() - began))


def count_calls(mission: Mission, steps: int) -> tuple[float, float, Counter, int]:
    """Python function calls and C calls per ``agent.predict`` over ``steps`` steps of the
    mission (counted, not timed), the Python calls by function, and ``steps``."""
    calls: Counter = Counter()
    c_calls = 0

    def profile(frame: Any, event: str, arg: Any) -> None:
        nonlocal c_calls
        if event == "call":
            calls[frame.f_code.co_qualname] += 1
        elif event == "c_call":
            c_calls += 1

    env, agent, obs = mission.env, mission.agent, mission.obs
    for _ in range(steps):
        sys.setprofile(profile)
        action, _ = agent.predict(obs)
        sys.setprofile(None)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
            agent.reset(info)
    mission.obs = obs
    return sum(calls.values()) / steps, c_calls / steps, calls, steps


def solves_row(label: str, solves: Solves, primary: str) -> str:
    median, p99, top = tails(solves.times)
    first = 100.0 * solves.used.get(primary, 0) / max(len(solves.times), 1)
    converged = solves.primary_status.get("converged", 0)
    converged += solves.primary_status.get("Solve_Succeeded", 0)
    failures = {
        k: v for k, v in solves.primary_status.items() if k not in ("converged", "Solve_Succeeded")
    }
    return (
        f"  {label:<20} {len(solves.times):6d} solves  median {median:6.3f} ms  "
        f"p99 {p99:6.3f} ms  max {top:6.2f} ms  first attempt {first:6.2f} %  "
        f"primary converged {100.0 * converged / max(sum(solves.primary_status.values()), 1):6.2f}"
        f" %  used {dict(solves.used)}  primary failures {failures or '{}'}"
    )


def rates_text(rates: list[float], unit: str) -> str:
    """The rounds' median rate and their range."""
    return f"{statistics.median(rates):.0f} {unit} ({min(rates):.0f}-{max(rates):.0f})"


def mpc_met(solves: Solves) -> bool:
    median, p99, top = tails(solves.times)
    return median <= 0.1 and p99 <= 0.3 and top <= 2.0


def target_row(what: str, now: str, key: str, walker: str, met: bool, walker_met: bool) -> str:
    absolute, relative = TARGETS[key]
    verdict = ("met" if met else "not met") + (
        f"; {'met' if walker_met else 'not met'} beside the walker" if relative else ""
    )
    return f"| {what} | {now} | {absolute} | {walker} | {relative} | {verdict} |"


def report(solver: str, cases: dict[str, Any], walker: EnvCase, calls: tuple) -> None:
    """Print the target table and the details for one solver family."""
    mission, staged = cases["mission"], cases["staged"]
    random_env, supervisor, assist = cases["random"], cases["supervisor"], cases["assist"]
    walker_ms = [1e3 / rate for rate in walker.rates]
    predict_walker = round_ratio([1e3 * m for m in mission.predict_medians], walker_ms)
    predict = tails(mission.predict)
    loop = statistics.median(mission.rates)
    loop_walker = round_ratio(mission.rates, walker.rates)
    decisions = statistics.median(supervisor.rates)
    supervisor_walker = round_ratio(supervisor.rates, walker.rates)
    steps = statistics.median(assist.rates)
    assist_walker = round_ratio(assist.rates, walker.rates)
    primary = staged.agent.controller.nlp.attempts[0].name
    everything = Solves()
    for solves in (staged.mpc, supervisor.mpc, assist.mpc):
        everything.add(solves)
    first = 100.0 * supervisor.mpc.used.get(primary, 0) / max(len(supervisor.mpc.times), 1)

    print(f"\n## solvers = {solver} (mpc.solver, mhe.solver)")
    print("| what | now | target | / BipedalWalker-v3 (same rounds) | target | met |")
    print("|---|---|---|---|---|---|")
    print(
        target_row(
            "`agent.predict`, serpentine mission",
            f"median {predict[0]:.3f} ms, p99 {predict[1]:.3f}, max {predict[2]:.2f}",
            "predict",
            f"{predict_walker:.2f} walker steps",
            predict[0] <= 0.15,
            predict_walker <= 1.0,
        )
    )
    print(
        target_row(
            "closed loop env + stack, serpentine",
            rates_text(mission.rates, "steps/s"),
            "loop",
            f"{loop_walker:.3f} x",
            loop >= 2500,
            loop_walker >= 0.4,
        )
    )
    print(
        target_row(
            "`CropNav-Supervisor-v0`, random actions",
            rates_text(supervisor.rates, "decisions/s"),
            "supervisor",
            f"{supervisor_walker:.3f} x",
            decisions >= 500,
            supervisor_walker >= 0.08,
        )
    )
    print(
        target_row(
            "`CropNav-Assist-v0`, random actions",
            rates_text(assist.rates, "steps/s"),
            "assist",
            f"{assist_walker:.3f} x",
            steps >= 2000,
            assist_walker >= 0.32,
        )
    )
    median, p99, top = tails(everything.times)
    print(
        target_row(
            f"MPC solve, {len(everything.times)} solves (mission, supervisor, assist)",
            f"median {median:.3f} ms, p99 {p99:.3f}, max {top:.2f}",
            "mpc",
            "",
            mpc_met(everything),
            True,
        )
    )
    print(
        target_row(
            f"MPC first attempt, supervisor under random modes ({len(supervisor.mpc.times)})",
            f"{first:.2f} %",
            "first",
            "",
            first >= 99.9,
            True,
        )
    )
    print(f"\nBipedalWalker-v3, random actions: {statistics.median(walker.rates):.0f} steps/s")
    closed = statistics.median(mission.env_step)
    opened = statistics.median(random_env.env_step)
    print(
        f"env.step of CropNav-Serpentine-v0, median per call: closed loop {1e3 * closed:.3f} ms, "
        f"random actions {1e3 * opened:.3f} ms ({closed / opened:.2f} x)"
    )
    python_calls, c_calls, by_function, counted = calls
    print(f"Python calls per predict {python_calls:.1f} (C calls {c_calls:.1f}); the most:")
    for name, count in by_function.most_common(12):
        print(f"    {count / counted:6.2f}  {name}")
    print(f"stages of the mission, {staged.steps} steps: median per call, mean per control step")
    for name, times in staged.stages.items():
        median = 1e3 * statistics.median(times) if times else 0.0
        print(f"    {name:<26} {median:6.3f} ms   {1e3 * sum(times) / staged.steps:6.3f} ms/step")
    print(f"MPC solves (target {TARGETS['mpc'][0]}; {TARGETS['first'][0]})")
    for label, solves in (
        ("stack mission", staged.mpc),
        ("supervisor, random", supervisor.mpc),
        ("assist, random", assist.mpc),
        ("all of them", everything),
    ):
        print(solves_row(label, solves, primary))
    mhe_primary = staged.agent.localiser.mhe.nlp.attempts[0].name
    print("MHE solves (5 Hz)")
    for label, solves in (
        ("stack mission", staged.mhe),
        ("supervisor, random", supervisor.mhe),
        ("assist, random", assist.mhe),
    ):
        print(solves_row(label, solves, mhe_primary))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=10, help="interleaved rounds")
    parser.add_argument("--steps", type=int, default=300, help="control steps per round")
    parser.add_argument("--decisions", type=int, default=60, help="supervisor decisions a round")
    parser.add_argument("--walker-steps", type=int, default=500, help="walker steps per round")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solvers", nargs="+", choices=SOLVERS, default=list(SOLVERS))
    args = parser.parse_args()

    walker = EnvCase(REFERENCE, REFERENCE, "random")
    walker.start(args.seed)
    walker.run(WARM_UP)
    walker.rates.clear()
    families: dict[str, dict[str, Any]] = {}
    for solver in args.solvers:
        families[solver] = {
            "random": Mission(solver, args.seed, random=True),
            "mission": Mission(solver, args.seed),
            "staged": StagedMission(solver, args.seed),
            "supervisor": Task("CropNav-Supervisor-v0", solver, args.seed),
            "assist": Task("CropNav-Assist-v0", solver, args.seed),
        }
        for case in families[solver].values():
            case.start()
    chunks = {
        "random": args.steps,
        "mission": args.steps,
        "staged": args.steps,
        "supervisor": args.decisions,
        "assist": args.steps,
    }
    for _ in range(args.rounds):
        walker.run(args.walker_steps)
        for cases in families.values():
            for name, case in cases.items():
                case.run(chunks[name])
    print(
        f"{args.rounds} interleaved rounds: {args.walker_steps} random steps of {REFERENCE}, "
        f"{args.steps} of CropNav-Serpentine-v0, {args.steps} control steps of the closed loop "
        f"(twice: plain and stage-timed) and of CropNav-Assist-v0, {args.decisions} "
        "CropNav-Supervisor-v0 "
        "decisions; rates are the rounds' medians (range), ratios the medians of within-round "
        "ratios; the absolute targets assume the idle machine"
    )
    for solver, cases in families.items():
        report(solver, cases, walker, count_calls(cases["mission"], 200))
    first = args.solvers[0]
    for solver in args.solvers[1:]:
        a, b = families[first], families[solver]
        mpc_a = statistics.median(a["staged"].mpc.times + a["supervisor"].mpc.times)
        mpc_b = statistics.median(b["staged"].mpc.times + b["supervisor"].mpc.times)
        print(
            f"\n{first} / {solver}, same rounds: MPC median {mpc_b / mpc_a:5.1f}x faster, predict "
            f"{round_ratio(b['mission'].predict_medians, a['mission'].predict_medians):4.2f}x, "
            f"closed loop {round_ratio(a['mission'].rates, b['mission'].rates):4.2f}x, supervisor "
            f"{round_ratio(a['supervisor'].rates, b['supervisor'].rates):4.2f}x, assist "
            f"{round_ratio(a['assist'].rates, b['assist'].rates):4.2f}x"
        )


if __name__ == "__main__":
    main()
