"""SAC and QR-DQN from recipes, PPO's critic warm-up, SAC seeded with the imitation: each trains,
checkpoints (off-policy with its replay buffer), resumes after an interruption, passes over a
damaged newest checkpoint, and loads with cropnav_gym.load."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from stable_baselines3.common.callbacks import BaseCallback

import cropnav_gym
from cropnav_gym.config import ConfigError
from cropnav_gym.rl.recipe import (
    ALGOS,
    MAX_BUFFER_SIZE,
    QRDQNRecipe,
    Recipe,
    SACRecipe,
    load_recipe,
    recipe_hash,
)
from cropnav_gym.rl.train import read_state, train

#: Pendulum: a Box task of 200-step episodes that steps in microseconds.
SAC_ENV = "Pendulum-v1"
#: CartPole: a discrete task, as fast.
QRDQN_ENV = "CartPole-v1"

#: With one env and train_freq 1, a rollout is 1 env step: checkpoints at 64, 128, 192. One
#: env, in this process: two would start a process each per training.
SAC_SMOKE: dict[str, Any] = {
    "algo": "sac",
    "n_envs": 1,
    "n_timesteps": 256,
    "seed": 3,
    "buffer_size": 1_000,
    "learning_starts": 32,
    "batch_size": 32,
    "policy_kwargs": {"net_arch": [16, 16]},
    "eval_freq": 128,
    "n_eval_episodes": 1,
    "checkpoint_freq": 64,
}
QRDQN_SMOKE: dict[str, Any] = {
    "algo": "qrdqn",
    "n_envs": 1,
    "n_timesteps": 256,
    "seed": 3,
    "buffer_size": 1_000,
    "learning_starts": 32,
    "batch_size": 16,
    "target_update_interval": 64,
    "policy_kwargs": {"net_arch": [16, 16], "n_quantiles": 5},
    "eval_freq": 128,
    "n_eval_episodes": 1,
    "checkpoint_freq": 64,
}


class SimulatedCrashError(Exception):
    """Stands for a crash or a Ctrl-C in the middle of training."""


class StopAt(BaseCallback):
    def __init__(self, timesteps: int) -> None:
        super().__init__()
        self.timesteps = timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.timesteps:
            raise SimulatedCrashError
        return True


class StartedAt(BaseCallback):
    """Record ``num_timesteps`` and the replay buffer's transitions when ``learn`` starts."""

    started: int | None = None
    buffered: int | None = None

    def _on_training_start(self) -> None:
        self.started = self.model.num_timesteps
        buffer = getattr(self.model, "replay_buffer", None)
        if buffer is not None:
            self.buffered = buffer.size() * buffer.n_envs

    def _on_step(self) -> bool:
        return True


def write_recipe(folder: Path, env_id: str, entry: dict[str, Any], name: str = "smoke") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({env_id: entry}))
    return path


def loaded(path: Path) -> Any:
    model, env = cropnav_gym.load(path)
    env.close()
    return model


def parameters(module: Any) -> dict[str, np.ndarray]:
    return {name: p.detach().cpu().numpy().copy() for name, p in module.state_dict().items()}


@pytest.fixture(scope="module")
def crashed_sac(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A SAC run of the smoke recipe crashed at 150 steps, after its checkpoints at 64 and 128."""
    root = tmp_path_factory.mktemp("sac")
    recipe = write_recipe(root, SAC_ENV, SAC_SMOKE)
    with pytest.raises(SimulatedCrashError):
        train(recipe, SAC_ENV, root / "runs", callback=StopAt(150))
    return root


def copy_of(crashed: Path, tmp_path: Path) -> tuple[Path, Path]:
    shutil.copytree(crashed, tmp_path / "copy")
    return (
        tmp_path / "copy" / "smoke.yaml",
        tmp_path / "copy" / "runs" / "smoke" / f"{SAC_ENV}_seed3",
    )


def test_an_interrupted_sac_run_resumes_with_its_replay_buffer(
    crashed_sac: Path, tmp_path: Path
) -> None:
    recipe, run_dir = copy_of(crashed_sac, tmp_path)
    state = read_state(run_dir)
    assert state is not None and state.checkpoint == "checkpoints/sac_128_steps.zip"
    checkpoints = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    assert checkpoints == [
        "sac_128_steps.zip",
        "sac_128_steps_replay_buffer.pkl",
        "sac_64_steps.zip",
        "sac_64_steps_replay_buffer.pkl",
    ]
    started = StartedAt()
    train(recipe, SAC_ENV, run_dir.parents[1], callback=started)
    assert started.started == 128 and started.buffered == 128  # the buffer came back whole
    state = read_state(run_dir)
    assert state is not None and state.complete and state.num_timesteps == 256
    model = loaded(run_dir)
    assert type(model).__name__ == "SAC" and model.num_timesteps == 256
    # only the two newest checkpoints keep their buffer: a buffer is a checkpoint's bulk
    buffers = sorted(p.name for p in (run_dir / "checkpoints").glob("*.pkl"))
    assert buffers == ["sac_128_steps_replay_buffer.pkl", "sac_192_steps_replay_buffer.pkl"]
    assert (run_dir / "checkpoints" / "sac_64_steps.zip").is_file()
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [128, 256]
    config = load_recipe(run_dir / "config.yml", SAC_ENV)
    assert isinstance(config, SACRecipe) and state.recipe_hash == recipe_hash(SAC_ENV, config)
    action, _ = model.predict(model.observation_space.sample(), deterministic=True)
    assert model.action_space.contains(action)
    assert not [p for p in run_dir.rglob("*") if p.name.endswith(".tmp")]


@pytest.mark.parametrize("damaged", ["zip", "buffer", "no buffer"])
def test_a_damaged_newest_sac_checkpoint_is_passed_over(
    crashed_sac: Path, tmp_path: Path, damaged: str, caplog: pytest.LogCaptureFixture
) -> None:
    recipe, run_dir = copy_of(crashed_sac, tmp_path)
    zip_path = run_dir / "checkpoints" / "sac_128_steps.zip"
    buffer = run_dir / "checkpoints" / "sac_128_steps_replay_buffer.pkl"
    if damaged == "zip":
        zip_path.write_bytes(zip_path.read_bytes()[:100])
    elif damaged == "buffer":
        buffer.write_bytes(buffer.read_bytes()[: buffer.stat().st_size // 2])
    else:
        buffer.unlink()
    started = StartedAt()
    with caplog.at_level("WARNING", logger="cropnav_gym.rl.artifacts"):
        train(recipe, SAC_ENV, run_dir.parents[1], callback=started)
    assert started.started == 64 and started.buffered == 64
    warnings = " ".join(r.getMessage() for r in caplog.records if r.levelname == "WARNING")
    assert "sac_128_steps.zip is not usable" in warnings
    if damaged != "zip":
        assert "replay buffer sac_128_steps_replay_buffer.pkl" in warnings
    assert loaded(run_dir).num_timesteps == 256


def test_qrdqn_trains_resumes_and_loads(tmp_path: Path) -> None:
    recipe = write_recipe(tmp_path, QRDQN_ENV, QRDQN_SMOKE, name="qrdqn")
    out = tmp_path / "runs"
    with pytest.raises(SimulatedCrashError):
        train(recipe, QRDQN_ENV, out, callback=StopAt(100))
    run_dir = out / "qrdqn" / f"{QRDQN_ENV}_seed3"
    started = StartedAt()
    train(recipe, QRDQN_ENV, out, callback=started)
    assert started.started == 64 and started.buffered == 64
    model = loaded(run_dir)
    assert type(model).__name__ == "QRDQN" and model.num_timesteps == 256
    assert model.action_space.contains(model.predict(model.observation_space.sample())[0])
    assert sorted(p.name for p in (run_dir / "checkpoints").glob("*.zip")) == [
        "qrdqn_128_steps.zip",
        "qrdqn_192_steps.zip",
        "qrdqn_64_steps.zip",
    ]
    assert list((run_dir / "tb").glob("QRDQN_*"))


def test_a_model_of_another_algorithm_than_its_config_is_refused(
    crashed_sac: Path, tmp_path: Path
) -> None:
    _, run_dir = copy_of(crashed_sac, tmp_path)
    agent = run_dir / "agent"
    agent.mkdir()
    shutil.copy(run_dir / "checkpoints" / "sac_128_steps.zip", agent / "model.zip")
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    config[SAC_ENV]["algo"] = "ppo"
    for key in ("buffer_size", "learning_starts", "tau", "train_freq", "gradient_steps"):
        config[SAC_ENV].pop(key)
    (agent / "config.yml").write_text(yaml.safe_dump(config))
    with pytest.raises(ConfigError, match=r"not a trained PPO agent .*a SAC model"):
        cropnav_gym.load(agent)


@pytest.mark.parametrize(
    ("entry", "key"),
    [
        ({**SAC_SMOKE, "n_epochs": 3}, "Pendulum-v1.n_epochs"),
        ({**SAC_SMOKE, "buffer_size": MAX_BUFFER_SIZE + 1}, "Pendulum-v1.buffer_size"),
        ({**SAC_SMOKE, "ent_coef": "often"}, "Pendulum-v1.ent_coef"),
        ({**SAC_SMOKE, "ent_coef": -0.1}, "Pendulum-v1.ent_coef"),
        ({**SAC_SMOKE, "tau": 0.0}, "Pendulum-v1.tau"),
        ({**SAC_SMOKE, "batch_size": 2_000}, "Pendulum-v1.batch_size"),
        ({**SAC_SMOKE, "policy_kwargs": {"ortho_init": True}}, "policy_kwargs.ortho_init"),
        ({**SAC_SMOKE, "algo": "ddpg"}, "Pendulum-v1.algo"),
        ({**QRDQN_SMOKE, "imitation": {}}, "Pendulum-v1.imitation"),
        (
            {**QRDQN_SMOKE, "exploration_final_eps": 1.0, "exploration_initial_eps": 0.5},
            "Pendulum-v1.exploration_final_eps",
        ),
        ({**QRDQN_SMOKE, "policy_kwargs": {"n_quantiles": 0}}, "policy_kwargs.n_quantiles"),
        ({**QRDQN_SMOKE, "clip_range": 0.2}, "Pendulum-v1.clip_range"),
        ({"n_timesteps": 64, "bc_coef": 1.0}, "Pendulum-v1.bc_coef: pulls the policy"),
        ({"n_timesteps": 64, "bc_decay": 0.0}, "Pendulum-v1.bc_decay"),
    ],
)
def test_every_algorithms_keys_are_checked_by_name(
    tmp_path: Path, entry: dict[str, Any], key: str
) -> None:
    recipe = write_recipe(tmp_path, SAC_ENV, entry)
    with pytest.raises(ConfigError) as error:
        load_recipe(recipe, SAC_ENV)
    assert key in str(error.value) and str(recipe) in str(error.value)


def test_the_algorithm_is_the_entrys_or_the_files_stem(tmp_path: Path) -> None:
    entry = {k: v for k, v in SAC_SMOKE.items() if k != "algo"}
    assert isinstance(
        load_recipe(write_recipe(tmp_path, SAC_ENV, entry, "sac"), SAC_ENV), SACRecipe
    )
    with pytest.raises(ConfigError, match=r"unknown key\(s\) Pendulum-v1.buffer_size"):
        load_recipe(write_recipe(tmp_path, SAC_ENV, entry, "other"), SAC_ENV)  # PPO by default


def test_an_algorithm_is_refused_on_an_action_space_it_cannot_act_in(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"algo: SAC acts in Box action spaces"):
        train(write_recipe(tmp_path, QRDQN_ENV, SAC_SMOKE), QRDQN_ENV, tmp_path / "runs")
    with pytest.raises(ConfigError, match=r"algo: QR-DQN acts in Discrete action spaces"):
        train(write_recipe(tmp_path, SAC_ENV, QRDQN_SMOKE), SAC_ENV, tmp_path / "runs")


def test_a_replay_buffer_too_big_for_a_checkpoint_is_refused_when_the_env_is_made(
    tmp_path: Path,
) -> None:
    entry = {**SAC_SMOKE, "buffer_size": MAX_BUFFER_SIZE, "env_kwargs": {"observation": "grid"}}
    recipe = write_recipe(tmp_path, "CropNav-RowFollow-v0", entry)
    with pytest.raises(
        ConfigError, match=r"buffer_size: 200000 transitions of this env take \d+ MiB"
    ):
        train(recipe, "CropNav-RowFollow-v0", tmp_path / "runs")
    assert not (tmp_path / "runs" / "smoke").exists()


@pytest.mark.parametrize(
    ("name", "kind"), [("ppo", Recipe), ("sac", SACRecipe), ("qrdqn", QRDQNRecipe)]
)
def test_the_shipped_recipes_of_every_algorithm_are_valid(name: str, kind: type) -> None:
    from cropnav_gym.config import load_yaml
    from cropnav_gym.rl.recipe import resolve_recipe

    assert name in ALGOS
    for env_id in load_yaml(resolve_recipe(name)):
        recipe = load_recipe(name, env_id)
        assert isinstance(recipe, kind) and recipe.algo == name
        assert recipe.eval_freq <= recipe.n_timesteps


def test_ppo_critic_warmup_freezes_the_actor_for_its_updates_and_resumes(tmp_path: Path) -> None:
    """Updates 1 and 2 (the rollouts ending at 64 and 128 steps) move the value function only;
    update 3 moves the actor too, on a run resumed from the checkpoint at 128."""
    entry = {
        "n_timesteps": 192,
        "seed": 3,
        "n_steps": 64,
        "batch_size": 32,
        "n_epochs": 2,
        "policy_kwargs": {"net_arch": [16, 16]},
        "eval_freq": 10_000,
        "n_eval_episodes": 1,
        "checkpoint_freq": 64,
        "critic_warmup": 2,
    }
    recipe = write_recipe(tmp_path, SAC_ENV, entry, name="warm")
    out = tmp_path / "runs"
    with pytest.raises(SimulatedCrashError):
        train(recipe, SAC_ENV, out, callback=StopAt(150))
    run_dir = out / "warm" / f"{SAC_ENV}_seed3"
    train(recipe, SAC_ENV, out)
    from cropnav_gym.rl.train import _new_model, make_vec_env

    env = make_vec_env(SAC_ENV, 1, {})
    try:
        fresh = _new_model(tmp_path, load_recipe(recipe, SAC_ENV), env)
    finally:
        env.close()

    def split(model: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        weights = parameters(model.policy)
        actor = {k: v for k, v in weights.items() if "value" not in k}
        return actor, {k: v for k, v in weights.items() if "value" in k}

    start_actor, start_value = split(fresh)
    from stable_baselines3 import PPO

    checkpoints = run_dir / "checkpoints"
    steps = {n: split(PPO.load(checkpoints / f"ppo_{n}_steps.zip")) for n in (64, 128)}
    final_actor, _ = split(loaded(run_dir))
    assert "log_std" in start_actor and any("action_net" in k for k in start_actor)
    for n in (64, 128):
        actor, value = steps[n]
        for name in start_actor:
            np.testing.assert_array_equal(actor[name], start_actor[name], err_msg=f"{n}: {name}")
        assert any(not np.array_equal(value[k], start_value[k]) for k in start_value)
    assert any(not np.array_equal(final_actor[k], start_actor[k]) for k in start_actor)


def test_the_shipped_remedy_recipes_are_ppo_yamls_row_follower_with_their_option() -> None:
    from dataclasses import replace

    env_id = "CropNav-RowFollow-v0"
    plain = load_recipe("ppo", env_id)
    warm, pull = load_recipe("ppo_critic_warmup", env_id), load_recipe("ppo_bc", env_id)
    assert replace(warm, critic_warmup=0, n_timesteps=plain.n_timesteps) == plain
    assert replace(pull, bc_coef=0.0, bc_decay=1.0, n_timesteps=plain.n_timesteps) == plain
    assert pull.bc_weight(1) == 100.0 and pull.bc_weight(35) == pytest.approx(100 * 0.98**34)


def test_without_critic_warmup_the_ppo_recipe_keeps_its_hash() -> None:
    """The option is left out of the hash when unset: the committed agents stay resumable."""
    recipe = load_recipe("ppo", "CropNav-RowFollow-v0")
    warm = load_recipe("ppo_critic_warmup", "CropNav-RowFollow-v0")
    assert recipe.critic_warmup == 0 and warm.critic_warmup == 10
    assert recipe_hash("CropNav-RowFollow-v0", recipe) != recipe_hash("CropNav-RowFollow-v0", warm)
    from dataclasses import replace

    assert recipe_hash("CropNav-RowFollow-v0", replace(warm, critic_warmup=0)) == recipe_hash(
        "CropNav-RowFollow-v0", replace(recipe, n_timesteps=warm.n_timesteps)
    )


#: A row follower's SAC with a tiny imitation: 2 expert lanes and a DAgger round of 1, 40 steps
#: each (one env: test_the_demonstrations_fill_the_buffer_rows_in_order has two).
SAC_IMITATION: dict[str, Any] = {
    "algo": "sac",
    "n_envs": 1,
    "n_timesteps": 64,
    "seed": 5,
    "buffer_size": 1_000,
    "learning_starts": 0,
    "batch_size": 32,
    "policy_kwargs": {"net_arch": [16, 16]},
    "env_kwargs": {"max_episode_steps": 40},
    "eval_freq": 10_000,
    "n_eval_episodes": 1,
    "checkpoint_freq": 10_000,
    "imitation": {"episodes": 2, "rounds": [1.0], "round_episodes": 1, "epochs": 2},
}


def test_sac_starts_with_the_imitations_episodes_in_its_replay_buffer(tmp_path: Path) -> None:
    env_id = "CropNav-RowFollow-v0"
    recipe = write_recipe(tmp_path, env_id, SAC_IMITATION, "demo")
    out = tmp_path / "runs"
    with pytest.raises(SimulatedCrashError):
        train(recipe, env_id, out, callback=StopAt(20))
    run_dir = out / "demo" / f"{env_id}_seed5"
    report = json.loads((run_dir / "imitation.json").read_text())
    assert report["samples"] == 120
    assert report["replay_buffer"] == {"transitions": 120, "left_out": 0}
    # bc_init: the actor's mean action fitted to the labels, the critics to the returns
    assert all(p["policy_loss"] < p["policy_loss_before"] for p in report["phases"])
    assert report["value_loss"] < report["value_loss_before"]
    # the imitated start is checkpointed with its buffer, and a resume goes on from it
    state = read_state(run_dir)
    assert state is not None and state.checkpoint == "checkpoints/sac_0_steps.zip"
    started = StartedAt()
    train(recipe, env_id, out, callback=started)
    assert started.started == 0 and started.buffered == 120
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [0, 64]
    assert loaded(run_dir).num_timesteps == 64


def sac_model(n_envs: int) -> Any:
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(SAC_ENV, n_envs=n_envs, seed=0)
    return SAC("MlpPolicy", env, buffer_size=100, policy_kwargs={"net_arch": [8]}, seed=0)


def test_without_bc_init_the_imitation_only_collects_the_episodes() -> None:
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env

    from cropnav_gym.rl.imitation import Episode, Imitation, imitate

    env_id = "CropNav-RowFollow-v0"
    env = make_vec_env(env_id, n_envs=1, env_kwargs={"max_episode_steps": 15})
    model = SAC("MlpPolicy", env, buffer_size=100, policy_kwargs={"net_arch": [8]}, seed=0)
    before = parameters(model.policy)
    episodes: list[Episode] = []
    imitation = Imitation(episodes=1, rounds=(1.0,), round_episodes=1, epochs=1)
    report = imitate(
        model, env_id, {"max_episode_steps": 15}, imitation, 5, fit=False, episodes=episodes
    )
    env.close()
    after = parameters(model.policy)
    for name in before:
        np.testing.assert_array_equal(before[name], after[name], err_msg=name)
    assert report["value_loss"] == report["value_loss_before"]
    assert [len(e.rewards) for e in episodes] == [15, 15]
    assert all(e.observations.shape[0] == 16 and not e.terminated for e in episodes)


def test_the_demonstrations_fill_the_buffer_rows_in_order() -> None:
    """Two envs: transitions (0, 1) make row 0, (2, 3) row 1...; the fifth is left out; the
    last step of an episode cut by its time limit is a timeout, not a terminal."""
    from cropnav_gym.rl.imitation import Episode, prefill_replay_buffer

    model = sac_model(2)
    observations = np.arange(6 * 3, dtype=np.float32).reshape(6, 3)
    cut = Episode(observations[:4], np.zeros((3, 1), np.float32), np.array([1.0, 2.0, 3.0]), False)
    ended = Episode(observations[3:], np.ones((2, 1), np.float32), np.array([4.0, 5.0]), True)
    assert prefill_replay_buffer(model, [cut, ended]) == {"transitions": 4, "left_out": 1}
    buffer = model.replay_buffer
    assert buffer.pos == 2
    np.testing.assert_array_equal(buffer.rewards[:2], [[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(buffer.observations[1, 1], observations[3])
    np.testing.assert_array_equal(buffer.next_observations[1, 0], observations[3])
    np.testing.assert_array_equal(buffer.dones[:2], [[0, 0], [1, 0]])
    np.testing.assert_array_equal(buffer.timeouts[:2], [[0, 0], [1, 0]])
    model.env.close()


def test_cropnav_train_trains_the_recipes_algorithm_into_a_folder_naming_it_and_the_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from cropnav_gym.cli import main

    recipe = write_recipe(tmp_path, SAC_ENV, {**SAC_SMOKE, "n_timesteps": 64}, name="sac")
    out = tmp_path / "runs"
    assert (
        main(["-q", "train", str(recipe), "--env-id", SAC_ENV, "--seed", "4", "--out", str(out)])
        == 0
    )
    run_dir = out / "sac" / f"{SAC_ENV}_seed4"
    assert f"run folder       {run_dir}" in capsys.readouterr().out
    assert type(loaded(run_dir)).__name__ == "SAC"
    args = ["train", str(recipe), "--env-id", SAC_ENV, "--engine", "rllib", "--out", str(out)]
    assert main(args) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and ("the recipe's algo is sac" in error or "ray extra" in error)


def test_the_pull_towards_a_policy_moves_the_mean_action_to_it() -> None:
    import copy

    import torch
    from stable_baselines3 import PPO

    from cropnav_gym.rl.train import pull_towards

    model = PPO("MlpPolicy", SAC_ENV, policy_kwargs={"net_arch": [8]}, seed=0, device="cpu")
    teacher = copy.deepcopy(model.policy)
    with torch.no_grad():
        teacher.action_net.bias.add_(0.5)
    observations = np.stack([model.observation_space.sample() for _ in range(64)])
    unchanged = parameters(model.policy)
    before, after = pull_towards(model, teacher, observations, 0.0, 16, torch.Generator())
    assert before == pytest.approx(0.25) and after == before  # a zero weight moves nothing
    for name, value in parameters(model.policy).items():
        np.testing.assert_array_equal(value, unchanged[name], err_msg=name)
    before, after = pull_towards(model, teacher, observations, 0.05, 16, torch.Generator())
    assert after < before


def test_the_pull_towards_the_imitation_decays_as_specified_and_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """After update k the weight is bc_coef * bc_decay ** (k - 1); a resumed run pulls towards
    the same imitated policy, read back from its 0-step checkpoint."""
    from cropnav_gym.rl import train as train_module

    env_id = "CropNav-RowFollow-v0"
    entry = {
        "n_timesteps": 128,
        "seed": 5,
        "n_steps": 32,
        "batch_size": 16,
        "n_epochs": 1,
        "policy_kwargs": {"net_arch": [16]},
        "env_kwargs": {"max_episode_steps": 40},
        "eval_freq": 10_000,
        "n_eval_episodes": 1,
        "checkpoint_freq": 64,
        "imitation": {"episodes": 1, "rounds": [], "epochs": 2},
        "learning_rate": 1.0e-3,
        "bc_coef": 20.0,
        "bc_decay": 0.5,
    }
    recipe = write_recipe(tmp_path, env_id, entry, "pull")
    calls: list[tuple[int, float, float, float]] = []
    teachers: list[dict[str, np.ndarray]] = []
    real = train_module.pull_towards

    def recorded(model: Any, teacher: Any, observations: Any, step: float, *args: Any) -> Any:
        teachers.append(parameters(teacher))
        before, after = real(model, teacher, observations, step, *args)
        calls.append((model.num_timesteps, step / model.learning_rate, before, after))
        return before, after

    monkeypatch.setattr(train_module, "pull_towards", recorded)
    out = tmp_path / "runs"
    with pytest.raises(SimulatedCrashError):
        train(recipe, env_id, out, callback=StopAt(100))
    train(recipe, env_id, out)
    assert [(steps, pytest.approx(weight)) for steps, weight, _, _ in calls] == [
        (32, 20.0),
        (64, 10.0),
        (96, 5.0),  # the crashed run's
        (96, 5.0),  # the resumed run's, from the checkpoint at 64
        (128, 2.5),  # at the end
    ]
    assert all(after < before for _, _, before, after in calls)
    for teacher in teachers[1:]:
        for name, value in teacher.items():
            np.testing.assert_array_equal(value, teachers[0][name], err_msg=name)
    assert loaded(out / "pull" / f"{env_id}_seed5").num_timesteps == 128
