"""PPO training from recipes: artifacts, resume after an interruption, seeding, validation, CLI."""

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
from cropnav_gym.cli import main
from cropnav_gym.config import ConfigError
from cropnav_gym.errors import RunFileError
from cropnav_gym.rl import train as train_module
from cropnav_gym.rl.recipe import Plateau
from cropnav_gym.rl.train import (
    ACTIVATIONS,
    Recipe,
    load_recipe,
    read_state,
    recipe_hash,
    segment_seed,
    train,
)

ENV_ID = "CropNav-v0"


def trained_model(path: Path) -> Any:
    """The model at ``path`` (a run folder or a zip in it), as cropnav_gym.load gives it."""
    model, env = cropnav_gym.load(path)
    env.close()
    return model


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: One rollout is n_steps * n_envs = 128 env steps; episodes are cut at 100 steps.
SMOKE: dict[str, Any] = {
    "policy": "MultiInputPolicy",
    "n_envs": 1,
    "n_timesteps": 256,
    "seed": 5,
    "learning_rate": 1.0e-3,
    "n_steps": 128,
    "batch_size": 64,
    "n_epochs": 2,
    "policy_kwargs": {"net_arch": [32, 32]},
    "env_kwargs": {"intervention": "terminate", "max_episode_steps": 100},
    "eval_freq": 128,
    "n_eval_episodes": 2,
    "checkpoint_freq": 128,
}


class SimulatedCrashError(Exception):
    """Stands for a crash or a Ctrl-C in the middle of a rollout."""


class StopAt(BaseCallback):
    """Raise :class:`SimulatedCrashError` once ``num_timesteps`` reaches ``timesteps``."""

    def __init__(self, timesteps: int) -> None:
        super().__init__()
        self.timesteps = timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.timesteps:
            raise SimulatedCrashError
        return True


class StartedAt(BaseCallback):
    """Record ``num_timesteps`` when ``learn`` starts."""

    started: int | None = None

    def _on_training_start(self) -> None:
        self.started = self.model.num_timesteps

    def _on_step(self) -> bool:
        return True


def write_recipe(folder: Path, name: str = "smoke", **changes: Any) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({ENV_ID: {**SMOKE, **changes}}))
    return path


def parameters(model: Any) -> dict[str, np.ndarray]:
    return {name: p.detach().cpu().numpy() for name, p in model.policy.state_dict().items()}


def no_temporary_files(run_dir: Path) -> bool:
    return not [p for p in run_dir.rglob("*") if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete two-rollout run of the smoke recipe, seed 5."""
    root = tmp_path_factory.mktemp("finished")
    return train(write_recipe(root), ENV_ID, root / "runs")


def test_a_run_writes_model_config_evaluations_curve_checkpoints(finished_run: Path) -> None:
    assert finished_run.name == f"{ENV_ID}_seed5" and finished_run.parent.name == "smoke"
    state = read_state(finished_run)
    assert state is not None and state.complete
    assert state.num_timesteps == 256 and state.checkpoint == "model.zip"
    assert [p.name for p in sorted((finished_run / "checkpoints").iterdir())] == [
        "ppo_128_steps.zip"
    ]
    # config.yml is itself a recipe file: it loads back to the recipe that was trained.
    config = load_recipe(finished_run / "config.yml", ENV_ID)
    assert config == load_recipe(finished_run.parent.parent.parent / "smoke.yaml", ENV_ID)
    assert state.recipe_hash == recipe_hash(ENV_ID, config)
    evaluations = json.loads((finished_run / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evaluations["evaluations"]] == [128, 256]
    for evaluation in evaluations["evaluations"]:
        rewards = evaluation["episode_rewards"]
        assert len(rewards) == 2 and evaluation["episode_lengths"] == [100, 100]
        assert evaluation["mean_reward"] == pytest.approx(np.mean(rewards))
        assert evaluation["std_reward"] == pytest.approx(np.std(rewards))
    best = max(evaluations["evaluations"], key=lambda e: e["mean_reward"])
    assert evaluations["best"]["timesteps"] == best["timesteps"]
    episodes = json.loads((finished_run / "episodes.json").read_text())
    assert episodes["lengths"] == [100, 100] and episodes["timesteps"] == [100, 200]
    assert (finished_run / "training_curve.png").read_bytes()[:8] == PNG_SIGNATURE
    assert list((finished_run / "tb" / "PPO_1").glob("events.out.tfevents.*"))
    assert no_temporary_files(finished_run)
    model = trained_model(finished_run)
    assert model.num_timesteps == 256
    assert (finished_run / "best_model.zip").is_file()
    observation = model.observation_space.sample()
    action, _ = model.predict(observation, deterministic=True)
    assert model.action_space.contains(action)


def test_an_interrupted_run_resumes_from_its_last_checkpoint(tmp_path: Path) -> None:
    recipe = write_recipe(
        tmp_path,
        n_envs=2,
        n_steps=64,
        n_timesteps=640,
        eval_freq=128,
        checkpoint_freq=256,
        n_eval_episodes=1,
    )
    out = tmp_path / "runs"
    # A rollout is 128 steps here. The crash at 450 comes after the checkpoint at 256 and the
    # evaluation at 384, which the resumed run must drop and redo.
    with pytest.raises(SimulatedCrashError):
        train(recipe, ENV_ID, out, callback=StopAt(450))
    run_dir = out / "smoke" / f"{ENV_ID}_seed5"
    state = read_state(run_dir)
    assert state is not None and not state.complete
    assert state.num_timesteps == 256 and state.checkpoint == "checkpoints/ppo_256_steps.zip"
    assert not (run_dir / "model.zip").exists()
    crashed = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in crashed] == [128, 256, 384]
    started = StartedAt()
    train(recipe, ENV_ID, out, callback=started)
    assert started.started == 256  # continued, not restarted
    state = read_state(run_dir)
    assert state is not None and state.complete and state.num_timesteps == 640
    assert trained_model(run_dir / "model.zip").num_timesteps == 640
    checkpoints = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    assert checkpoints == ["ppo_256_steps.zip", "ppo_512_steps.zip"]
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [128, 256, 384, 512, 640]
    assert evaluations[:2] == crashed[:2]
    assert evaluations[2] != crashed[2]  # redone with the resumed model
    # both envs end an episode together every 200 steps (100 steps each): at 200 and 400 before
    # the crash, of which the resumed run keeps those before its checkpoint, and at 456 after
    # it (the envs reset at 256)
    episodes = json.loads((run_dir / "episodes.json").read_text())["timesteps"]
    assert episodes == [200, 200, 456, 456]
    assert len(list((run_dir / "tb").iterdir())) == 1  # one TensorBoard curve, continued
    assert no_temporary_files(run_dir)


def test_a_crash_while_finishing_resumes_from_the_last_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    recipe = write_recipe(tmp_path)
    out = tmp_path / "runs"

    def crash(*args: Any) -> None:
        raise SimulatedCrashError

    monkeypatch.setattr(train_module, "plot_training_curve", crash)
    with pytest.raises(SimulatedCrashError):
        train(recipe, ENV_ID, out)
    monkeypatch.undo()
    run_dir = out / "smoke" / f"{ENV_ID}_seed5"
    state = read_state(run_dir)
    assert state is not None and state.num_timesteps == 128 and not state.complete
    assert json.loads((run_dir / "episodes.json").read_text())["timesteps"] == [100, 200]
    train(recipe, ENV_ID, out)
    # The episode that ended at 200 came after the checkpoint: it is dropped, and the resumed
    # envs, reset at 128, end their first episode 100 steps later.
    assert json.loads((run_dir / "episodes.json").read_text())["timesteps"] == [100, 228]
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [128, 256]
    assert (run_dir / "training_curve.png").is_file()


def test_same_seed_same_parameters_through_the_cli(finished_run: Path, tmp_path: Path) -> None:
    recipe = finished_run.parent.parent.parent / "smoke.yaml"
    out = tmp_path / "runs"
    assert main(["-q", "train", str(recipe), "--env-id", ENV_ID, "--out", str(out)]) == 0
    again = out / "smoke" / f"{ENV_ID}_seed5"
    first, second = parameters(trained_model(finished_run)), parameters(trained_model(again))
    assert first.keys() == second.keys()
    for name in first:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)

    def evaluations(run: Path) -> list:
        return json.loads((run / "evaluations.json").read_text())["evaluations"]

    assert evaluations(again) == evaluations(finished_run)
    other = train(recipe, ENV_ID, out, seed=6, timesteps=128)
    assert other.name == f"{ENV_ID}_seed6"
    changed = parameters(trained_model(other))
    assert any(not np.array_equal(first[name], changed[name]) for name in first)


def test_a_finished_run_is_left_alone_and_can_be_extended(
    finished_run: Path, tmp_path: Path
) -> None:
    recipe = finished_run.parent.parent.parent / "smoke.yaml"
    out = tmp_path / "runs"
    shutil.copytree(finished_run.parent.parent, out)
    run_dir = out / "smoke" / finished_run.name
    model_zip = run_dir / "model.zip"
    before = model_zip.stat().st_mtime_ns
    assert train(recipe, ENV_ID, out) == run_dir
    assert model_zip.stat().st_mtime_ns == before
    started = StartedAt()
    train(recipe, ENV_ID, out, timesteps=384, callback=started)
    assert started.started == 256
    assert trained_model(run_dir).num_timesteps == 384
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [128, 256, 384]


def test_a_changed_recipe_is_refused_unless_not_resuming(
    finished_run: Path, tmp_path: Path
) -> None:
    out = finished_run.parent.parent
    changed = write_recipe(tmp_path, learning_rate=5.0e-4, n_epochs=3)
    with pytest.raises(ConfigError, match=r"differs in: learning_rate, n_epochs.*--no-resume"):
        train(changed, ENV_ID, out)
    other_out = tmp_path / "runs"
    first = train(write_recipe(tmp_path / "a"), ENV_ID, other_out)
    assert (first / "checkpoints" / "ppo_128_steps.zip").is_file()
    fresh = train(changed, ENV_ID, other_out, timesteps=128, resume=False)
    assert fresh == first
    assert load_recipe(fresh / "config.yml", ENV_ID).learning_rate == 5.0e-4
    assert trained_model(fresh).num_timesteps == 128
    assert not (fresh / "checkpoints").exists()  # the old run's checkpoints are gone


def test_a_resumed_stretch_gets_its_own_reproducible_seed() -> None:
    assert segment_seed(5, 0) == 5  # a fresh run: the recipe's seed
    assert segment_seed(5, 128) == segment_seed(5, 128)
    assert len({5, segment_seed(5, 128), segment_seed(5, 256), segment_seed(6, 128)}) == 4


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"learning_rat": 1e-3}, "CropNav-v0.learning_rat"),
        ({"n_steps": "many"}, "CropNav-v0.n_steps"),
        ({"n_steps": 1.5}, "CropNav-v0.n_steps"),
        ({"gamma": 1.5}, "CropNav-v0.gamma"),
        ({"learning_rate": "3e-4"}, "CropNav-v0.learning_rate"),  # YAML 1.1 reads it as text
        ({"batch_size": 512}, "CropNav-v0.batch_size: must be at most a rollout"),
        ({"policy": "CnnPolicy"}, "CropNav-v0.policy"),
        ({"policy_kwargs": {"net_arch": [64, 0]}}, "CropNav-v0.policy_kwargs.net_arch"),
        ({"policy_kwargs": {"activation_fn": "gelu"}}, "policy_kwargs.activation_fn"),
        ({"policy_kwargs": {"net_arch": {"pi": [8]}, "width": 3}}, "policy_kwargs.width"),
        ({"env_kwargs": []}, "CropNav-v0.env_kwargs"),
        ({"imitation": {"action_noise": 2.0}}, "CropNav-v0.imitation.action_noise"),
        ({"imitation": {"dagger": 3}}, "CropNav-v0.imitation.dagger"),
    ],
)
def test_recipe_errors_name_the_key(tmp_path: Path, change: dict, key: str) -> None:
    recipe = write_recipe(tmp_path, **change)
    with pytest.raises(ConfigError) as error:
        load_recipe(recipe, ENV_ID)
    assert key in str(error.value) and str(recipe) in str(error.value)


def test_recipe_lookup_and_env_errors(tmp_path: Path) -> None:
    recipe = write_recipe(tmp_path)
    with pytest.raises(ConfigError, match=r"no recipe for env id 'CropNav-Nope-v0'.*CropNav-v0"):
        load_recipe(recipe, "CropNav-Nope-v0")
    with pytest.raises(ConfigError, match=r"recipe 'nope' not found.*training/nope.yaml"):
        load_recipe("nope", ENV_ID)
    bad_kwargs = write_recipe(tmp_path / "b", env_kwargs={"intervention": "shout"})
    with pytest.raises(ConfigError, match=r"CropNav-v0.env_kwargs: intervention"):
        train(bad_kwargs, ENV_ID, tmp_path / "runs")
    mlp = write_recipe(tmp_path / "c", policy="MlpPolicy")
    with pytest.raises(ConfigError, match=r"policy: .*MultiInputPolicy"):
        train(mlp, ENV_ID, tmp_path / "runs")
    with pytest.raises(ConfigError, match=r"torch_threads: must be an integer >= 1, got 0"):
        train(recipe, ENV_ID, tmp_path / "runs", torch_threads=0)


@pytest.mark.parametrize(
    "env_id",
    [
        "CropNav-Supervisor-v0",
        "CropNav-Supervisor-v1",
        "CropNav-RowFollow-v0",
        "CropNav-Assist-v0",
        "CropNav-v0",
    ],
)
def test_the_shipped_recipes_are_valid_and_named_by_stem(env_id: str) -> None:
    recipe = load_recipe("ppo", env_id)
    assert isinstance(recipe, Recipe)
    assert recipe.policy_kwargs.activation_fn in ACTIVATIONS
    assert recipe.eval_freq <= recipe.n_timesteps and recipe.checkpoint_freq <= recipe.n_timesteps


def test_cli_reports_user_errors_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["train", "nope", "--env-id", ENV_ID, "--out", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("cropnav train: error: recipe 'nope' not found")
    assert error.count("\n") == 1
    recipe = write_recipe(tmp_path)
    args = ["train", str(recipe), "--env-id", ENV_ID, "--seed", "-1", "--out", str(tmp_path)]
    assert main(args) == 2
    assert "CropNav-v0.seed: must be in [0" in capsys.readouterr().err


def test_training_refuses_a_seed_that_reaches_the_evaluation_split(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    recipe = write_recipe(tmp_path)
    assert load_recipe(recipe, ENV_ID, seed=749_999).seed == 749_999  # validation at 999 999
    with pytest.raises(ConfigError, match=r"CropNav-v0\.seed: 750000 puts the validation"):
        load_recipe(recipe, ENV_ID, seed=750_000)
    with pytest.raises(ConfigError, match=r"training envs \(seeds 999999–1000000\)"):
        load_recipe(recipe, ENV_ID, seed=999_999, n_envs=2)
    imitating = {"imitation": {"episodes": 3, "rounds": [1.0], "round_episodes": 2}}
    path = write_recipe(tmp_path, "imitating", **imitating)
    load_recipe(path, ENV_ID, seed=499_995)  # imitation seeds 999 995–999 999
    with pytest.raises(ConfigError, match=r"imitation episodes .*eval split"):
        load_recipe(path, ENV_ID, seed=499_996)
    args = ["train", str(recipe), "--env-id", ENV_ID, "--seed", "1000000", "--out", str(tmp_path)]
    assert main(args) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "eval split [1000000, 2147483648)" in error
    assert not (tmp_path / "smoke").exists()  # refused before any run folder


def test_an_imitation_recipe_imitates_once_then_trains_from_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The imitation's policy is evaluated and checkpointed at 0 steps; a crash after it
    resumes from that checkpoint without imitating again."""
    recipe = tmp_path / "imitate.yaml"
    entry = {
        **SMOKE,
        "policy": "MlpPolicy",
        "n_timesteps": 256,
        "env_kwargs": {"max_episode_steps": 40},
        "eval_freq": 10_000,
        "n_eval_episodes": 1,
        "checkpoint_freq": 10_000,
        "imitation": {"episodes": 2, "rounds": [1.0], "round_episodes": 1, "epochs": 2},
    }
    recipe.write_text(yaml.safe_dump({"CropNav-RowFollow-v0": entry}))
    out = tmp_path / "runs"
    with pytest.raises(SimulatedCrashError):
        train(recipe, "CropNav-RowFollow-v0", out, callback=StopAt(200))
    run_dir = out / "imitate" / "CropNav-RowFollow-v0_seed5"
    state = read_state(run_dir)
    assert state is not None and state.checkpoint == "checkpoints/ppo_0_steps.zip"
    report = json.loads((run_dir / "imitation.json").read_text())
    assert [p["phase"] for p in report["phases"]] == ["expert", "dagger 1"]
    assert report["samples"] == 3 * 40

    def imitate_again(*args: Any) -> None:
        raise AssertionError("a resumed run imitated again")

    monkeypatch.setattr(train_module, "imitate", imitate_again)
    started = StartedAt()
    train(recipe, "CropNav-RowFollow-v0", out, callback=started)
    assert started.started == 0
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [0, 256]
    assert json.loads((run_dir / "imitation.json").read_text()) == report


@pytest.fixture(scope="module")
def crashed_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run of the smoke recipe to 384 steps, crashed after its checkpoints at 128 and 256
    (``state.json`` names the one at 256)."""
    root = tmp_path_factory.mktemp("crashed")
    recipe = write_recipe(root, n_timesteps=384)
    with pytest.raises(SimulatedCrashError):
        train(recipe, ENV_ID, root / "runs", callback=StopAt(300))
    return root


def copy_of(crashed_run: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the crashed run: (its recipe, its run folder)."""
    shutil.copytree(crashed_run, tmp_path / "copy")
    root = tmp_path / "copy"
    run_dir = root / "runs" / "smoke" / f"{ENV_ID}_seed5"
    state = read_state(run_dir)
    assert state is not None and state.checkpoint == "checkpoints/ppo_256_steps.zip"
    return root / "smoke.yaml", run_dir


def foreign_model_zip(path: Path, algorithm: str) -> None:
    """A zip of another algorithm on the same env, or of PPO on another env, with the smoke
    recipe's settings and 256 steps done: everything but that one fact agrees."""
    import gymnasium as gym
    from stable_baselines3 import A2C, PPO

    settings = {"n_steps": 128, "gamma": SMOKE.get("gamma", 0.99), "device": "cpu"}
    if algorithm == "a2c":
        env = gym.make(ENV_ID, **SMOKE["env_kwargs"])
        model: Any = A2C("MultiInputPolicy", env, **settings)
    else:
        env = gym.make("CartPole-v1")
        model = PPO("MlpPolicy", env, batch_size=64, n_epochs=2, **settings)
    model.num_timesteps = 256
    model.save(path)
    env.close()


def damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "garbage":
        path.write_bytes(np.random.default_rng(0).bytes(len(data)))
    elif how == "missing":
        path.unlink()
    else:
        foreign_model_zip(path, how)


@pytest.mark.parametrize("how", ["truncated", "empty", "garbage", "missing", "a2c", "other-env"])
def test_a_damaged_checkpoint_is_passed_over_for_the_intact_one_before_it(
    crashed_run: Path, tmp_path: Path, how: str, caplog: pytest.LogCaptureFixture
) -> None:
    recipe, run_dir = copy_of(crashed_run, tmp_path)
    damage(run_dir / "checkpoints" / "ppo_256_steps.zip", how)
    started = StartedAt()
    with caplog.at_level("WARNING", logger="cropnav_gym.rl.artifacts"):
        train(recipe, ENV_ID, run_dir.parents[1], callback=started)
    assert started.started == 128  # the intact checkpoint before the damaged one
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("ppo_256_steps.zip is not usable" in message for message in warnings), warnings
    state = read_state(run_dir)
    assert state is not None and state.complete and state.num_timesteps == 384
    assert trained_model(run_dir).num_timesteps == 384
    episodes = json.loads((run_dir / "episodes.json").read_text())["timesteps"]
    assert episodes == sorted(episodes) and episodes[0] == 100  # kept up to the checkpoint
    assert no_temporary_files(run_dir)


def test_no_usable_checkpoint_is_one_line_and_exit_2(
    crashed_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    recipe, run_dir = copy_of(crashed_run, tmp_path)
    damage(run_dir / "checkpoints" / "ppo_256_steps.zip", "truncated")
    damage(run_dir / "checkpoints" / "ppo_128_steps.zip", "empty")
    with pytest.raises(RunFileError, match=r"no usable checkpoint.*ppo_256.*ppo_128.*no-resume"):
        train(recipe, ENV_ID, run_dir.parents[1])
    capsys.readouterr()
    args = ["-q", "train", str(recipe), "--env-id", ENV_ID, "--out", str(run_dir.parents[1])]
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "WARNING" not in line]
    assert len(lines) == 1 and lines[0].startswith("cropnav train: error: ")
    assert "no usable checkpoint" in lines[0] and "Traceback" not in err
    # Starting over still works.
    assert main([*args, "--no-resume"]) == 0


@pytest.mark.parametrize(
    "content",
    [
        '{"timesteps": [100, 200], "rewards": [1.0], "lengths": [100, 100]}',  # unequal lists
        '{"timesteps": [100, "x"], "rewards": [1.0, 2.0], "lengths": [100, 100]}',
        '{"timesteps": [100, 200], "rew',  # truncated
        "",
    ],
)
def test_an_inconsistent_episodes_file_is_left_out_with_a_warning(
    crashed_run: Path, tmp_path: Path, content: str, caplog: pytest.LogCaptureFixture
) -> None:
    recipe, run_dir = copy_of(crashed_run, tmp_path)
    (run_dir / "episodes.json").write_text(content)
    started = StartedAt()
    with caplog.at_level("WARNING", logger="cropnav_gym.rl.artifacts"):
        train(recipe, ENV_ID, run_dir.parents[1], callback=started)
    assert started.started == 256
    assert any("episodes.json" in r.getMessage() for r in caplog.records)
    episodes = json.loads((run_dir / "episodes.json").read_text())
    assert len(episodes["timesteps"]) == len(episodes["rewards"]) == len(episodes["lengths"])
    assert all(t > 256 for t in episodes["timesteps"])  # only what the resumed run recorded
    assert read_state(run_dir).complete  # type: ignore[union-attr]


def test_a_damaged_evaluations_file_is_left_out_and_rewritten(
    crashed_run: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    recipe, run_dir = copy_of(crashed_run, tmp_path)
    (run_dir / "evaluations.json").write_bytes(b"\xff\xfe garbage")
    damage(run_dir / "best_model.zip", "truncated")
    with caplog.at_level("WARNING", logger="cropnav_gym.rl.artifacts"):
        train(recipe, ENV_ID, run_dir.parents[1])
    assert any("evaluations.json" in r.getMessage() for r in caplog.records)
    evaluations = json.loads((run_dir / "evaluations.json").read_text())
    steps = [e["timesteps"] for e in evaluations["evaluations"]]
    assert steps == sorted(steps) and steps[-1] == 384
    assert trained_model(run_dir / "best_model.zip").num_timesteps in steps  # written afresh


@pytest.mark.parametrize("content", [b"", b"{not json", b"\x00\x01\x02", b"[1, 2]"])
def test_a_damaged_state_file_is_rebuilt_from_the_newest_checkpoint(
    crashed_run: Path, tmp_path: Path, content: bytes, caplog: pytest.LogCaptureFixture
) -> None:
    recipe, run_dir = copy_of(crashed_run, tmp_path)
    (run_dir / "state.json").write_bytes(content)
    started = StartedAt()
    with caplog.at_level("WARNING", logger="cropnav_gym.rl.artifacts"):
        train(recipe, ENV_ID, run_dir.parents[1], callback=started)
    assert started.started == 256
    assert any("state.json" in r.getMessage() for r in caplog.records)
    state = read_state(run_dir)
    assert state is not None and state.complete and state.num_timesteps == 384


def test_another_recipe_is_refused_even_with_a_damaged_config_file(
    finished_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "runs"
    shutil.copytree(finished_run.parent.parent, out)
    (out / "smoke" / finished_run.name / "config.yml").write_bytes(b"\xff\xfe: [")
    changed = write_recipe(tmp_path, learning_rate=5.0e-4)
    with pytest.raises(ConfigError, match=r"holds a run of another recipe.*--no-resume"):
        train(changed, ENV_ID, out)


# The plateau rule: when a validation curve has flattened, and a run that stops there.
def curve(means: list[float], every: int = 100) -> list[dict[str, Any]]:
    """Evaluation records as evaluations.json holds them, one every ``every`` steps."""
    return [{"timesteps": every * (i + 1), "mean_reward": m} for i, m in enumerate(means)]


def test_a_rising_curve_has_not_flattened() -> None:
    rule = Plateau(min_timesteps=100, window=3)
    assert not rule.reached(curve([float(i) for i in range(12)]))


def test_a_curve_whose_last_window_gains_little_of_its_range_has_flattened() -> None:
    rule = Plateau(min_timesteps=100, window=2, tolerance=0.05)
    rising_then_flat = [0.0, 40.0, 80.0, 100.0, 100.0, 101.0, 100.5, 101.5]
    # the last two (mean 101.0) gain 0.5 over the two before (100.5): under 5 % of the range
    assert rule.reached(curve(rising_then_flat))
    # a gain of 6 over a range of 106 (5.7 %) is not flat
    assert not rule.reached(curve([0.0, 100.0, 100.0, 100.0, 106.0, 106.0]))
    # either side of the tolerance: 5.3 > 5 % of 105.3, and 5.2 <= 5 % of 105.2
    assert not Plateau(100, window=1, tolerance=0.05).reached(curve([0.0, 100.0, 105.3]))
    assert Plateau(100, window=1, tolerance=0.05).reached(curve([0.0, 100.0, 105.2]))


def test_a_falling_or_constant_curve_has_flattened() -> None:
    rule = Plateau(min_timesteps=100, window=2)
    assert rule.reached(curve([5.0, 9.0, 8.0, 3.0]))
    assert rule.reached(curve([7.0, 7.0, 7.0, 7.0]))  # no range at all


def test_the_rule_waits_for_its_budget_and_two_full_windows() -> None:
    flat = [7.0] * 6
    assert not Plateau(min_timesteps=601, window=2).reached(curve(flat))  # last at 600
    assert Plateau(min_timesteps=600, window=2).reached(curve(flat))
    assert not Plateau(min_timesteps=100, window=4).reached(curve(flat))  # 6 < 2 * 4
    assert not Plateau(min_timesteps=100, window=3).reached([])


def test_a_bad_plateau_section_names_its_key(tmp_path: Path) -> None:
    for section, key in (
        ({"min_timesteps": 0}, "min_timesteps"),
        ({"min_timesteps": 100, "window": 0}, "window"),
        ({"min_timesteps": 100, "tolerance": 1.5}, "tolerance"),
        ({"min_timesteps": 100, "patience": 3}, "patience"),
        ({"window": 3}, "min_timesteps"),
    ):
        recipe = write_recipe(tmp_path, plateau=section)
        with pytest.raises(ConfigError, match=key):
            load_recipe(recipe, ENV_ID)


def test_the_plateau_rule_does_not_change_the_run_it_stops(tmp_path: Path) -> None:
    """A run can be given a stopping rule, or have it changed, and still resume."""
    plain = load_recipe(write_recipe(tmp_path / "a"), ENV_ID)
    ruled = load_recipe(write_recipe(tmp_path / "b", plateau={"min_timesteps": 256}), ENV_ID)
    assert ruled.plateau == Plateau(min_timesteps=256)
    assert recipe_hash(ENV_ID, plain) == recipe_hash(ENV_ID, ruled)


def test_a_run_stops_at_the_evaluation_that_finds_its_curve_flat(tmp_path: Path) -> None:
    # tolerance 1 holds for any curve (no window gains more than the whole range): the run
    # stops at its first evaluation past min_timesteps with two windows of one evaluation
    plateau = {"min_timesteps": 256, "window": 1, "tolerance": 1.0}
    recipe = write_recipe(tmp_path, n_timesteps=12_800, plateau=plateau)
    run_dir = train(recipe, ENV_ID, tmp_path / "runs")
    evaluations = json.loads((run_dir / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [128, 256]
    state = read_state(run_dir)
    assert state is not None and state.complete and state.plateaued
    assert state.num_timesteps == 256 and state.n_timesteps == 12_800
    assert trained_model(run_dir / "model.zip").num_timesteps == 256
    assert (run_dir / "training_curve.png").is_file()
    started = StartedAt()
    assert train(recipe, ENV_ID, tmp_path / "runs", callback=started) == run_dir
    assert started.started is None  # a flattened run is finished: nothing trains again


def test_a_run_that_reaches_its_cap_first_is_not_marked_flat(tmp_path: Path) -> None:
    plateau = {"min_timesteps": 256, "window": 1, "tolerance": 1.0}
    run_dir = train(write_recipe(tmp_path, plateau=plateau), ENV_ID, tmp_path / "runs")
    state = read_state(run_dir)
    assert state is not None and state.complete and not state.plateaued
    assert state.num_timesteps == 256
