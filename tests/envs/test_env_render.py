"""The env's render modes, including Gymnasium's RecordVideo wrapper."""

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401

pytestmark = pytest.mark.usefixtures("headless")


def test_rgb_array_frame():
    env = gym.make("CropNav-Serpentine-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([0.5, 0.5], np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # a picture, not a blank
    env.close()


def test_agent_overlay_is_drawn():
    env = gym.make("CropNav-v0", render_mode="rgb_array")
    _, info = env.reset(seed=0)
    plain = env.render()
    reference = info["mission_path"][:2] + np.array([[0.0, 0.5], [0.0, 0.5]])
    env.unwrapped.set_render_overlay(mode="in-row", reference=reference)
    assert np.any(env.render() != plain)


def test_human_mode_runs_headless(make_env, drive):
    assert drive(make_env(render_mode="human"), np.array([0.5, 0.5], np.float32), 3).steps == 3


def test_render_without_mode_warns():
    env = gym.make("CropNav-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_bad_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("CropNav-v0", render_mode="ascii")


def test_record_video(tmp_path, drive):
    env = gym.make("CropNav-v0", render_mode="rgb_array")
    env = gym.wrappers.RecordVideo(
        env, str(tmp_path), episode_trigger=lambda _: True, video_length=20, disable_logger=True
    )
    drive(env, np.array([0.5, 0.5], np.float32), 25)
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
