"""CropNav-Assist-v0: a zero residual is the stack exactly; a residual is added, bounded, and
reaches the robot and the stack's estimator."""

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401
from cropnav_gym.envs.cropnav_env import CropNavEnv
from cropnav_gym.envs.tasks.features import FEATURE_NAMES
from cropnav_gym.envs.tasks.stack_task import MODE_NAMES
from cropnav_gym.experiments.drivers import make_driver

N_FEATURES = len(FEATURE_NAMES)


def baseline(drive, seed, steps):
    """The stack alone on the Assist env's base env: its actions and the true poses."""
    env = CropNavEnv(preset="random_field", intervention="terminate")
    run = drive(env, make_driver("cropnav"), steps, seed=seed)
    env.close()
    return run.actions, [info["pose"] for info in run.infos[1:]]


def test_zero_residual_reproduces_the_stack_exactly(make_env, drive):
    actions, poses = baseline(drive, seed=3, steps=400)
    assert len(actions) == 400
    run = drive(make_env("CropNav-Assist-v0"), np.zeros(2, np.float32), 400, seed=3)
    steps = zip(run.observations[:-1], run.infos[1:], actions, poses, strict=True)
    assert run.steps == 400
    for step, (obs, info, action, pose) in enumerate(steps):
        np.testing.assert_array_equal(obs[N_FEATURES:], action, err_msg=f"step {step}")
        np.testing.assert_array_equal(info["stack_action"], action)
        np.testing.assert_array_equal(info["applied_action"], action)
        np.testing.assert_array_equal(info["pose"], pose, err_msg=f"step {step}")


def test_the_residual_is_scaled_added_and_clipped(make_env, drive):
    env = make_env("CropNav-Assist-v0", residual_scale=0.5)
    rng = np.random.default_rng(0)
    run = drive(env, lambda obs, info: rng.uniform(-1.5, 1.5, 2).astype(np.float32), 50, seed=4)
    assert run.steps > 0
    for obs, residual, info in zip(run.observations[:-1], run.actions, run.infos[1:], strict=True):
        proposal = obs[N_FEATURES:]
        np.testing.assert_array_equal(info["stack_action"], proposal)
        expected = np.clip(proposal + 0.5 * np.clip(residual, -1, 1), -1, 1)
        np.testing.assert_allclose(info["applied_action"], expected, atol=1e-6)


def test_the_stack_integrates_the_command_the_robot_got():
    env = gym.make("CropNav-Assist-v0", preset="default", intervention="place")
    env.reset(seed=5)
    mu_hat, mu = [], []
    for step in range(200):
        # slow both wheels by 0.24 m/s: were the stack to believe its own proposal, its MHE
        # would explain the slower robot with a low traction μ̂
        obs, _, _, _, info = env.step(np.array([-1.0, -1.0], np.float32))
        assert info["applied_action"][0] < info["stack_action"][0]
        if step >= 100:
            mu_hat.append(obs[FEATURE_NAMES.index("mu")])
            mu.append(info["mu"])
    assert np.mean(mu_hat) == pytest.approx(np.mean(mu), abs=0.1)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.inf, 0.0]), "finite"),
        (np.zeros(3), "shape"),
        (0.5, "shape"),
    ],
)
def test_bad_residuals_are_refused(action, match):
    env = gym.make("CropNav-Assist-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action: .*{match}"):
        env.step(action)


@pytest.mark.parametrize("scale", [0.0, -0.1, 2.5, float("nan"), "0.2"])
def test_bad_residual_scale_is_named(scale):
    with pytest.raises(ValueError, match="residual_scale"):
        gym.make("CropNav-Assist-v0", residual_scale=scale)


def test_observation_holds_the_features_and_the_proposal():
    env = gym.make("CropNav-Assist-v0")
    obs, info = env.reset(seed=6)
    assert obs.shape == (N_FEATURES + 2,)
    assert MODE_NAMES[info["mode"]] == "out-row"  # the stack has already taken its first step
    proposal = obs[N_FEATURES:]
    assert np.all(proposal > 0.0)  # it drives forward towards the first waypoint
