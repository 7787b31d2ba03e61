"""PPO training throughput (env steps per second), beside BipedalWalker-v3 trained alike.

    python benchmarks/train_speed.py [--rounds 3] [--n-steps 256] [--n-envs 1 2] [--env-ids ID ...]
        [--engines sb3 rllib]

Measures what ``cropnav train`` does: stable-baselines3 PPO learning on the vectorised envs of
:func:`cropnav_gym.rl.train.make_vec_env` (DummyVecEnv for one env, SubprocVecEnv for more,
under a VecMonitor), on CropNav-v0 and on each learned-agent env id that is registered
(CropNav-Supervisor-v0, CropNav-RowFollow-v0, CropNav-Assist-v0) and their VARIANTS (the
row follower with the bird's-eye grid it was trained on), or on the ``--env-ids``
given, for each ``--n-envs``. The reference is BipedalWalker-v3 (continuous actions too) with
the same PPO settings and the same n_envs, in the same process.

Every case is built and trained for one warm-up iteration, then all of them are trained in
turn, one iteration (a rollout of ``n_steps`` per env and its update) each, for ``--rounds``
rounds. Interleaving means that load from other processes on a shared machine hits all cases
alike; each ratio is taken within a round before the median over rounds is printed. A case's
rate is its rollout's env steps over the wall time of the whole iteration, update included.
``BipedalWalker-v3`` under random actions (``--walker-steps`` a round, no learning) measures
the machine's speed in the same rounds, and the speed issue's target row is printed beside
it: PPO on ``CropNav-Supervisor-v0`` with 2 envs on 2 cores at ≥ 450 env steps/s (≥ 0.072 ×
the walker's random steps). Each learned agent trains within an hour on 2 CPU cores. torch
runs one thread, as in ``cropnav train`` (``--torch-threads`` to compare).

``--engines sb3 rllib`` (in the Ray venv, ``.venv-ray``) adds RLlib's PPO on the same ids with
the same settings (``n_envs`` remote env runners of one env each, ``rollout_fragment_length``
``n_steps``, minibatch 64, 10 epochs, a 64-64 tanh MLP as stable-baselines3's default; a Dict
observation scaled flat by :mod:`cropnav_gym.ray.envs`), on a Ray started here with a logical
CPU per env runner of every case (≈ 0.6 GB of memory each); its rate is the env steps sampled
over the wall time of ``algo.train()``.
The RLlib rows and their ratio to stable-baselines3 on the same id and ``n_envs`` are printed
beside the others, and ``x2 / x1`` is the scaling curve from one env runner to two.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import torch
from env_speed import REFERENCE, round_ratio
from env_speed import Case as EnvCase
from stable_baselines3 import PPO

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.rl.train import make_vec_env

CROPNAV_IDS = ("CropNav-v0", "CropNav-Supervisor-v0", "CropNav-RowFollow-v0", "CropNav-Assist-v0")
#: Measured beside their env id: env_kwargs that change the cost of a step or of the network,
#: as the committed row follower's (a 1 732-wide bird's-eye input instead of 92 sectors).
VARIANTS = {"CropNav-RowFollow-v0": {"grid": {"observation": "grid", "history": 2}}}
#: The speed issue's target: PPO on the supervisor task with 2 envs on 2 cores, in env steps/s,
#: and the ratio to BipedalWalker-v3's random steps it stands for (the walker's 6 250 steps/s
#: that the issue's other ratios imply).
TARGET_ID, TARGET_ENVS, TARGET_RATE, TARGET_RATIO = "CropNav-Supervisor-v0", 2, 450.0, 0.072


@dataclass
class Case:
    env_id: str
    n_envs: int
    variant: str = ""  # a key of VARIANTS[env_id], or "" for the env as registered
    model: Any = None
    rates: list[float] = field(default_factory=list)

    @property
    def name(self) -> str:
        return f"{self.env_id}[{self.variant}]" if self.variant else self.env_id

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return VARIANTS[self.env_id][self.variant] if self.variant else {}

    @property
    def label(self) -> str:
        return f"{self.name} x{self.n_envs}"

    def start(self, ppo_kwargs: dict[str, Any], seed: int) -> None:
        env = make_vec_env(self.env_id, self.n_envs, self.env_kwargs)
        dict_obs = isinstance(env.observation_space, gym.spaces.Dict)
        policy = "MultiInputPolicy" if dict_obs else "MlpPolicy"
        self.model = PPO(policy, env, seed=seed, device="cpu", verbose=0, **ppo_kwargs)
        self.run()  # warm-up: first resets, compiled kernels, torch's first passes
        self.rates.clear()

    def run(self) -> float:
        """Env steps per second over one PPO iteration: rollout and update."""
        model = self.model
        before = model.num_timesteps
        began = time.perf_counter()
        model.learn(model.n_steps * model.n_envs, reset_num_timesteps=False)
        rate = (model.num_timesteps - before) / (time.perf_counter() - began)
        self.rates.append(rate)
        return rate

    def close(self) -> None:
        self.model.get_env().close()


@dataclass
class RLlibCase(Case):
    """The same id and settings on RLlib's PPO: ``n_envs`` remote env runners."""

    @property
    def label(self) -> str:
        return f"{self.name} x{self.n_envs} (RLlib)"

    def start(self, ppo_kwargs: dict[str, Any], seed: int) -> None:
        from ray.rllib.algorithms.ppo import PPOConfig

        from cropnav_gym.ray.envs import register_envs

        n_steps = ppo_kwargs["n_steps"]
        config = (
            PPOConfig()
            .environment(register_envs(), env_config={"env_id": self.env_id, **self.env_kwargs})
            .env_runners(
                num_env_runners=self.n_envs,
                num_envs_per_env_runner=1,
                rollout_fragment_length=n_steps,
            )
            .training(
                train_batch_size=n_steps * self.n_envs,
                minibatch_size=ppo_kwargs["batch_size"],
                num_epochs=ppo_kwargs["n_epochs"],
            )
            .rl_module(model_config={"fcnet_hiddens": [64, 64], "fcnet_activation": "tanh"})
            .debugging(seed=seed)
        )
        self.model = config.build_algo()
        self.run()
        self.rates.clear()

    def run(self) -> float:
        began = time.perf_counter()
        result = self.model.train()
        sampled = result["env_runners"]["num_env_steps_sampled"]
        rate = sampled / (time.perf_counter() - began)
        self.rates.append(rate)
        return rate

    def close(self) -> None:
        self.model.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    parser.add_argument("--n-steps", type=int, default=256, help="rollout length per env")
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 2], help="env counts")
    parser.add_argument(
        "--env-ids", nargs="+", default=list(CROPNAV_IDS), help="CropNav ids to measure"
    )
    parser.add_argument(
        "--engines", nargs="+", choices=("sb3", "rllib"), default=["sb3"], help="trainers"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--walker-steps", type=int, default=500, help="random walker steps per round"
    )
    parser.add_argument(
        "--torch-threads", type=int, default=1, help="torch threads (cropnav train's default: 1)"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.torch_threads)

    ppo_kwargs = {"n_steps": args.n_steps, "batch_size": 64, "n_epochs": 10}
    env_ids = [env_id for env_id in args.env_ids if env_id in gym.registry]
    missing = [env_id for env_id in args.env_ids if env_id not in gym.registry]
    names = [(env_id, "") for env_id in env_ids] + [
        (env_id, variant) for env_id in env_ids for variant in VARIANTS.get(env_id, {})
    ]
    cases = [Case(env_id, n, v) for n in args.n_envs for env_id, v in [(REFERENCE, ""), *names]]
    rllib = [RLlibCase(c.env_id, c.n_envs, c.variant) for c in cases if c.env_id != REFERENCE]
    if "rllib" in args.engines:
        import ray

        from cropnav_gym.ray.envs import runtime_env

        # every case keeps its env runners between rounds and only one samples at a time:
        # a logical CPU for each, or the later algorithms would wait for free CPUs forever
        ray.init(
            num_cpus=sum(case.n_envs for case in rllib),
            runtime_env=runtime_env(),
            log_to_driver=False,
            include_dashboard=False,
        )
        cases += rllib
    walker = EnvCase(REFERENCE, REFERENCE, "random")  # env steps alone: the machine's speed
    walker.start(args.seed)
    walker.run(50)
    walker.rates.clear()
    for case in cases:
        case.start(ppo_kwargs, args.seed)
    for _ in range(args.rounds):
        walker.run(args.walker_steps)
        for case in cases:
            case.run()

    def find(name: str, n_envs: int, kind: type = Case) -> Case:
        return next(c for c in cases if c.name == name and c.n_envs == n_envs and type(c) is kind)

    def ratio(a: Case, b: Case) -> float:
        return round_ratio(a.rates, b.rates)

    print(
        f"PPO env steps/s: {args.rounds} interleaved rounds of one iteration per case "
        f"(n_steps {args.n_steps} per env, batch 64, 10 epochs, default networks; "
        f"torch threads {torch.get_num_threads()}); median and range over rounds"
    )
    for case in cases:
        rates = case.rates
        print(
            f"  {case.label:<32} {statistics.median(rates):7.0f}"
            f"   ({min(rates):5.0f}-{max(rates):5.0f})"
        )
    if missing:
        print(f"  not registered, not measured: {', '.join(missing)}")
    print(f"ratios, median over rounds of the ratio within a round (reference {REFERENCE}):")
    measured = [Case(env_id, 1, variant).name for env_id, variant in names]
    rows = [
        (f"{name} / {REFERENCE} x{n}", ratio(find(name, n), find(REFERENCE, n)))
        for n in args.n_envs
        for name in measured
    ]
    low = min(args.n_envs)
    rows += [
        (f"{name} x{n} / x{low}", ratio(find(name, n), find(name, low)))
        for n in args.n_envs
        if n != low
        for name in (REFERENCE, *measured)
    ]
    if "rllib" in args.engines:
        rows += [
            (f"{name} x{n}: RLlib / SB3", ratio(find(name, n, RLlibCase), find(name, n)))
            for n in args.n_envs
            for name in measured
        ]
        rows += [
            (
                f"{name} (RLlib) x{n} / x{low}",
                ratio(find(name, n, RLlibCase), find(name, low, RLlibCase)),
            )
            for n in args.n_envs
            if n != low
            for name in measured
        ]
    for name, value in rows:
        print(f"  {name:<50} {value:5.2f}")
    walker_rate = statistics.median(walker.rates)
    print(f"{REFERENCE}, random actions (no learning), same rounds: {walker_rate:.0f} steps/s")
    if TARGET_ID in env_ids and TARGET_ENVS in args.n_envs:
        case = find(TARGET_ID, TARGET_ENVS)
        rate, to_walker = statistics.median(case.rates), round_ratio(case.rates, walker.rates)
        to_ppo = ratio(case, find(REFERENCE, TARGET_ENVS))
        print("| what | now | target | / walker's random steps | target | met |")
        print("|---|---|---|---|---|---|")
        print(
            f"| PPO on {TARGET_ID}, {TARGET_ENVS} envs | {rate:.0f} env steps/s "
            f"({min(case.rates):.0f}-{max(case.rates):.0f}; {to_ppo:.2f} x {REFERENCE}'s PPO) | "
            f">= {TARGET_RATE:.0f} env steps/s | {to_walker:.3f} x | >= {TARGET_RATIO} x | "
            f"{'met' if rate >= TARGET_RATE else 'not met'}; "
            f"{'met' if to_walker >= TARGET_RATIO else 'not met'} beside the walker |"
        )
    for case in cases:
        case.close()


if __name__ == "__main__":
    main()
