"""rl-baselines3-zoo: its train reads the recipes (-conf cropnav_gym.zoo), its enjoy runs the
committed agents exported by ``cropnav zoo export``."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cropnav_gym.cli import main
from cropnav_gym.config import load_yaml
from cropnav_gym.loading import trained_run
from cropnav_gym.rl.recipe import PPO_KEYS
from cropnav_gym.zoo import ZOO_FLAGS, export_agent, zoo_hyperparams

# The zoo runs in subprocesses: importing rl_zoo3 patches Gymnasium's TimeLimit for the whole
# process (its gym_patches add "TimeLimit.truncated" to every truncated step's info), which
# would leak into every test collected after this one. The dev extra installs it
# (tests/test_dependencies.py).
ROOT = Path(__file__).resolve().parents[2]


def zoo(command: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", f"rl_zoo3.{command}", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_every_recipe_becomes_zoo_hyperparameters():
    import torch

    recipes = load_yaml(ROOT / "training" / "ppo.yaml")
    hyperparams = zoo_hyperparams()
    assert set(hyperparams) == set(recipes)
    for env_id, entry in hyperparams.items():
        assert not set(entry) & set(ZOO_FLAGS)  # the zoo would pass them on to PPO(...)
        assert set(entry) <= {
            "n_timesteps",
            "policy",
            "n_envs",
            "policy_kwargs",
            "env_kwargs",
        } | set(PPO_KEYS)
        assert issubclass(entry["policy_kwargs"]["activation_fn"], torch.nn.Module)
        assert entry["n_timesteps"] == recipes[env_id]["n_timesteps"]
        assert entry.get("env_kwargs", {}) == (recipes[env_id].get("env_kwargs") or {})


def test_the_zoo_trains_a_recipe(tmp_path):
    result = zoo(
        "train",
        *("--algo", "ppo", "--env", "CropNav-RowFollow-v0", "-conf", "cropnav_gym.zoo"),
        *("--gym-packages", "cropnav_gym", "--seed", "3", "-n", "64", "--eval-freq", "-1"),
        *("-params", "n_steps:32", "batch_size:32", "n_envs:1", "--log-folder", str(tmp_path)),
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    run = tmp_path / "ppo" / "CropNav-RowFollow-v0_1"
    assert (run / "CropNav-RowFollow-v0.zip").is_file()
    stats = run / "CropNav-RowFollow-v0"
    config = dict(yaml.load((stats / "config.yml").read_text(), yaml.UnsafeLoader))
    recipe = load_yaml(ROOT / "training" / "ppo.yaml")["CropNav-RowFollow-v0"]
    assert config["env_kwargs"] == recipe["env_kwargs"]  # what the zoo's enjoy builds the env with
    assert config["policy_kwargs"]["net_arch"] == recipe["policy_kwargs"]["net_arch"]
    assert dict(yaml.load((stats / "args.yml").read_text(), yaml.UnsafeLoader))["seed"] == 3


def test_the_zoo_enjoys_a_committed_agent(tmp_path):
    out = tmp_path / "zoo"
    assert main(["zoo", "export", str(ROOT / "agents" / "ppo_row_follow"), "--out", str(out)]) == 0
    run = out / "ppo" / "CropNav-RowFollow-v0_1"
    source = trained_run(ROOT / "agents" / "ppo_row_follow")
    assert (run / "CropNav-RowFollow-v0.zip").read_bytes() == source.model.read_bytes()
    for name in ("args.yml", "config.yml"):  # the zoo's enjoy reads the env kwargs from both
        saved = yaml.safe_load((run / "CropNav-RowFollow-v0" / name).read_text())
        assert saved["env_kwargs"] == source.env_kwargs  # the observation it was trained on
    result = zoo(
        "enjoy",
        *("--algo", "ppo", "--env", "CropNav-RowFollow-v0", "--folder", str(ROOT / "agents")),
        *("--gym-packages", "cropnav_gym", "--no-render", "-n", "2500", "--seed", "1000000"),
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Episode Length" in result.stdout  # it drove a lane to its end


COMMITTED = sorted(p.parent.name for p in (ROOT / "agents").glob("*/model.zip"))


@pytest.mark.parametrize("agent", COMMITTED)
def test_the_committed_agents_have_a_current_zoo_view(tmp_path, agent):
    """agents/<algo>/ is the zoo's layout of the committed agents (cropnav zoo export --link):
    rl_zoo3.enjoy --folder agents finds each with the env kwargs it was trained with."""
    run = trained_run(ROOT / "agents" / agent)
    views = [
        view
        for view in (ROOT / "agents" / run.algo).glob(f"{run.env_id}_*")
        if (view / f"{run.env_id}.zip").resolve() == run.model.resolve()
    ]
    assert len(views) == 1, f"rerun cropnav zoo export --link --out agents: {agent}"
    (view,) = views
    assert (view / f"{run.env_id}.zip").is_symlink()
    fresh = export_agent(ROOT / "agents" / agent, tmp_path)
    for name in ("args.yml", "config.yml"):
        committed = (view / run.env_id / name).read_text()
        assert committed == (fresh / run.env_id / name).read_text(), (
            f"rerun cropnav zoo export: {name}"
        )


def test_export_refuses_what_it_cannot_write(tmp_path, capsys):
    agents = ROOT / "agents"
    twice = [str(agents / "ppo_row_follow"), str(agents / "ppo_row_follow")]
    assert main(["zoo", "export", *twice, "--out", str(tmp_path)]) == 2
    assert "ppo_row_follow is given twice" in capsys.readouterr().err
    assert not (tmp_path / "ppo").exists()  # nothing written before the check
    assert main(["zoo", "export", str(tmp_path / "nothing"), "--out", str(tmp_path)]) == 2
    assert "no trained agent" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match="no trained agent"):
        export_agent(tmp_path / "nothing", tmp_path)
