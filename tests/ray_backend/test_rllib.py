"""RLlib on CropNav ids: ``cropnav train --engine rllib`` (checkpoints, resume, evaluations,
the runner's ``rllib:<run>`` driver), the recipe's mapping onto ``PPOConfig`` and the LiDAR
conv encoder (the ray extra; skipped without it). Tiny runs: they check the wiring, not
learning. PPO on a plain id in a remote env runner and on a Dict env through the creator is
docs/ray.md's block, which tests/test_doc_blocks.py runs in the Ray venv."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("ray.rllib")

pytestmark = pytest.mark.slow


TINY_RECIPE = """\
CropNav-RowFollow-v0:
  n_timesteps: 200
  n_envs: 1
  n_steps: 100
  batch_size: 50
  n_epochs: 1
  checkpoint_freq: 100
  eval_freq: 200
  n_eval_episodes: 2
  env_kwargs:
    max_episode_steps: 40
  policy_kwargs:
    net_arch: [16]
"""


def test_train_rllib_checkpoints_resumes_and_drives_in_the_runner(tmp_path, capsys) -> None:
    from cropnav_gym.cli import main
    from cropnav_gym.experiments.protocols import Protocol
    from cropnav_gym.experiments.runner import Task, run_tasks
    from cropnav_gym.ray.train import RLlibPolicy, evaluate_module

    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY_RECIPE)
    argv = ["-q", "train", str(recipe), "--env-id", "CropNav-RowFollow-v0", "--engine", "rllib"]
    argv += ["--out", str(tmp_path / "runs")]
    assert main(argv) == 0
    run = tmp_path / "runs" / "tiny" / "CropNav-RowFollow-v0_seed0_rllib"
    state = json.loads((run / "rllib.json").read_text())
    assert (state["env_steps"], state["iterations"]) == (200, 2)
    assert (run / "checkpoint").is_dir() and not (run / "checkpoint.tmp").exists()
    assert any((run / "tensorboard").iterdir())
    assert (run / "training_curve.png").is_file() and (run / "best_module").is_dir()
    evaluations = json.loads((run / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evaluations["evaluations"]] == [0, 200]
    assert evaluations["eval_seed"] == 250_000 and evaluations["engine"] == "rllib"
    assert all(len(e["episode_rewards"]) == 2 for e in evaluations["evaluations"])
    capsys.readouterr()
    # a longer target goes on from the checkpoint: one more iteration, not three
    assert main([*argv, "--timesteps", "300"]) == 0
    assert f"rllib:{run}" in capsys.readouterr().out
    state = json.loads((run / "rllib.json").read_text())
    assert (state["env_steps"], state["iterations"]) == (300, 3)
    # the resume keeps the evaluations before it and adds the final one, which the final
    # checkpoint's policy repeats on the same seeds, episode for episode
    evaluations = json.loads((run / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [0, 200, 300]
    policy = RLlibPolicy(run)
    rewards, lengths = evaluate_module(
        policy.module, "CropNav-RowFollow-v0", {"max_episode_steps": 40}, seed=250_000, episodes=2
    )
    assert rewards == pytest.approx(evaluations[-1]["episode_rewards"], abs=1e-9)
    assert lengths == evaluations[-1]["episode_lengths"]
    # the experiment runner evaluates it, like a ppo:<path> agent
    protocol = Protocol("rllib", "RLlib PPO", "CropNav-RowFollow-v0", f"rllib:{run}")
    (record,) = run_tasks([Task(protocol, 1_000_000, 30)], workers=1, progress=False)
    assert record["steps"] == 30 and record["driver"].startswith("RLlib PPO agent")
    # and the learned suite finds it in its agents folder, beside the stack on the same lanes
    agents = tmp_path / "agents"
    agents.mkdir()
    run.rename(agents / "rllib_row_follow")
    out = tmp_path / "learned"
    argv = ["-q", "experiment", "learned", "--agents", str(agents), "--only", "lanes/*"]
    argv += ["--seeds", "1", "--max-steps", "30", "--no-video", "--workers", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    assert "lanes: rllib_row_follow (RLlib PPO)" in table and "row follower" in table


def test_recipe_keys_without_an_rllib_counterpart_are_refused() -> None:
    from cropnav_gym.config import ConfigError
    from cropnav_gym.ray.train import ppo_config
    from cropnav_gym.rl.recipe import load_recipe

    # the committed RowFollow recipe starts its Gaussian at log std -2 and imitates the stack
    recipe = load_recipe("ppo", "CropNav-RowFollow-v0")
    with pytest.raises(ConfigError, match=r"imitation|log_std_init"):
        ppo_config(recipe, "CropNav-RowFollow-v0")
    config = ppo_config(load_recipe("ppo", "CropNav-Supervisor-v0"), "CropNav-Supervisor-v0")
    assert (config.lr, config.minibatch_size, config.num_epochs) == (3.0e-4, 128, 10)
    assert (config.train_batch_size, config.num_env_runners) == (2048, 2)
    assert (config.lambda_, config.clip_param, config.entropy_coeff) == (0.95, 0.2, 0.01)
    assert config.model_config["fcnet_hiddens"] == [64, 64]


CONV_RECIPE = """\
CropNav-v0:
  n_timesteps: 100
  n_envs: 1
  n_steps: 100
  batch_size: 50
  n_epochs: 1
  eval_freq: 100
  n_eval_episodes: 1
  env_kwargs:
    max_episode_steps: 30
  policy_kwargs:
    net_arch: [16]
"""


def test_the_lidar_conv_encoder_trains_on_a_dict_env_and_drives_from_its_checkpoint(tmp_path):
    import gymnasium as gym
    import numpy as np
    import torch

    from cropnav_gym.ray.modules import LidarConvModule, lidar_slice
    from cropnav_gym.ray.train import RLlibPolicy, train_rllib

    env = gym.make("CropNav-v0")
    start, stop = lidar_slice(env.observation_space)
    assert stop - start == 1081
    # the slice is where flatten puts the scan
    observation, _ = env.reset(seed=3)
    flat = gym.spaces.flatten(env.observation_space, observation)
    np.testing.assert_array_equal(flat[start:stop], observation["lidar"])
    recipe = tmp_path / "conv.yaml"
    recipe.write_text(CONV_RECIPE)
    run = train_rllib(recipe, "CropNav-v0", tmp_path / "runs", lidar_encoder="conv1d")
    assert json.loads((run / "rllib.json").read_text())["lidar_encoder"] == "conv1d"
    policy = RLlibPolicy(run)
    assert isinstance(policy.module, LidarConvModule)
    action, _ = policy.predict(observation)
    assert env.action_space.contains(action.astype(env.action_space.dtype))
    # its first layer is a convolution along the scan: far fewer weights than a dense layer
    conv = policy.module.pi.scan[0]
    assert isinstance(conv, torch.nn.Conv1d) and conv.weight.numel() < 1081
    # a resume with the default MLP is another network: refused, not restored into
    from cropnav_gym.config import ConfigError

    with pytest.raises(ConfigError, match="another recipe"):
        train_rllib(recipe, "CropNav-v0", tmp_path / "runs", timesteps=200)
    env.close()


def test_the_lidar_conv_encoder_is_refused_for_an_env_without_a_lidar_key() -> None:
    from cropnav_gym.config import ConfigError
    from cropnav_gym.ray.train import ppo_config
    from cropnav_gym.rl.recipe import load_recipe

    recipe = load_recipe("ppo", "CropNav-Supervisor-v0")
    with pytest.raises(ConfigError, match="lidar"):
        ppo_config(recipe, "CropNav-Supervisor-v0", lidar_encoder="conv1d")
