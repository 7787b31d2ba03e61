"""Several trained agents per task in the learned suite: one folder per task, algorithm and
training seed, each a protocol beside the task's baselines and oracle, titled with its
algorithm, and each loading and acting through the experiment runner's driver."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from cropnav_gym.experiments.drivers import ppo_driver
from cropnav_gym.experiments.protocols import learned_protocols
from cropnav_gym.rl.train import train

ROOT = Path(__file__).resolve().parents[2]
TASK = "CropNav-Assist-v0"

#: 32 SAC steps on the assist task, evaluated on one 10-step episode: an agent, not a good one.
TINY_SAC = {
    "algo": "sac",
    "n_timesteps": 32,
    "seed": 0,
    "buffer_size": 100,
    "learning_starts": 16,
    "batch_size": 8,
    "policy_kwargs": {"net_arch": [8]},
    "env_kwargs": {"max_episode_steps": 10},
    "eval_freq": 10_000,
    "n_eval_episodes": 1,
    "checkpoint_freq": 10_000,
}


@pytest.fixture(scope="module")
def agents(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An agents folder with the committed PPO assist agent and two SAC agents (seeds 0, 1)."""
    root = tmp_path_factory.mktemp("agents")
    recipe = root / "sac.yaml"
    recipe.write_text(yaml.safe_dump({TASK: TINY_SAC}))
    folder = root / "agents"
    folder.mkdir()
    shutil.copytree(ROOT / "agents" / "ppo_assist", folder / "ppo_assist")
    for seed in (0, 1):
        run = train(recipe, TASK, root / "runs", seed=seed)
        shutil.copytree(run, folder / f"sac_assist_seed{seed}")
    return folder


def test_every_agent_of_a_task_is_a_protocol_beside_its_baselines_and_oracle(
    agents: Path,
) -> None:
    protocols = {p.name: p for p in learned_protocols(agents)}
    for field in ("serpentine", "random"):
        names = [name for name in protocols if name.startswith(f"{field}/")]
        assert names.count(f"{field}/cropnav") == 1 and names.count(f"{field}/oracle-assist") == 1
        agent_names = [
            f"{field}/{a}" for a in ("ppo_assist", "sac_assist_seed0", "sac_assist_seed1")
        ]
        assert set(agent_names) <= set(names)
        for name in agent_names:
            assert protocols[name].env_id == TASK
            assert protocols[name].baselines == protocols[agent_names[0]].baselines
            assert f"{field}/cropnav" in protocols[name].baselines
        assert protocols[f"{field}/ppo_assist"].title == f"{field}: ppo_assist (PPO)"
        assert protocols[f"{field}/sac_assist_seed1"].title == f"{field}: sac_assist_seed1 (SAC)"


def test_each_agents_driver_loads_its_algorithm_and_acts(agents: Path) -> None:
    import gymnasium as gym

    env = gym.make(TASK, max_episode_steps=10)
    try:
        observation, _ = env.reset(seed=3)
        for name, algorithm in (("ppo_assist", "PPO"), ("sac_assist_seed0", "SAC")):
            driver = ppo_driver(str(agents / name))
            assert type(driver.policy).__name__ == algorithm
            action = driver.predict(observation)
            assert env.action_space.contains(np.asarray(action, dtype=np.float32))
    finally:
        env.close()


def test_the_zoo_export_puts_each_agent_under_its_algorithm(
    agents: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from cropnav_gym.cli import main

    out = tmp_path / "zoo"
    folders = [str(agents / "ppo_assist"), str(agents / "sac_assist_seed0")]
    assert main(["zoo", "export", *folders, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "rl_zoo3.enjoy --algo sac --env CropNav-Assist-v0" in printed
    for algo in ("ppo", "sac"):
        run = out / algo / f"{TASK}_1"
        arguments = yaml.safe_load((run / TASK / "args.yml").read_text())
        assert arguments["algo"] == algo and (run / f"{TASK}.zip").is_file()
    # two seeds of one algorithm and env id: run ids 1 and 2, in the order given
    seeds = [str(agents / "sac_assist_seed1"), str(agents / "sac_assist_seed0")]
    assert main(["zoo", "export", *seeds, "--out", str(tmp_path / "seeds")]) == 0
    assert "--exp-id 2" in capsys.readouterr().out
    for run_id, seed in ((1, 1), (2, 0)):
        run = tmp_path / "seeds" / "sac" / f"{TASK}_{run_id}"
        assert yaml.safe_load((run / TASK / "args.yml").read_text())["seed"] == seed
    twice = [str(agents / "sac_assist_seed0"), str(agents / "sac_assist_seed0")]
    assert main(["zoo", "export", *twice, "--out", str(tmp_path / "again")]) == 2
    assert "given twice" in capsys.readouterr().err
