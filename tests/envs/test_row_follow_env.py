"""CropNav-RowFollow-v0: one lane from a pooled scan; the centring term against the true lane
offset; the episode ends at the lane's end or the first intervention."""

import math

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401
from cropnav_gym.envs.episode_info import INTERVENTION_REASONS
from cropnav_gym.experiments.drivers import OracleDriver


@pytest.fixture(scope="module")
def oracle_run(drive):
    """The ground-truth pure-pursuit driver through one lane of a randomised field."""
    env = gym.make("CropNav-RowFollow-v0")
    run = drive(env, OracleDriver(), seed=2)
    return env.unwrapped, run.infos[0], list(zip(run.rewards, run.infos[1:], strict=True))


def test_the_robot_starts_before_the_rows_of_the_mission_lane(oracle_run):
    env, start, _ = oracle_run
    plot = env.base.field.plots[env.target_lane[0]]
    assert (start["plot"], start["lane"]) == env.target_lane
    assert not start["in_row"]
    assert start["pose"][0] == pytest.approx(plot.x0 - 1.0, abs=0.05)
    assert start["mission_count"] == 2  # one lane: its entry and its exit
    assert 20.0 <= plot.x1 - plot.x0 <= 60.0


def test_the_episode_ends_at_the_end_of_the_lane(oracle_run):
    env, _, steps = oracle_run
    _, info = steps[-1]
    assert info["is_success"] and info["interventions"] == 0
    assert info["rewards"]["completion"] == pytest.approx(50.0)
    plot = env.base.field.plots[env.target_lane[0]]
    assert info["pose"][0] == pytest.approx(plot.x1, abs=0.6)


def test_centring_is_the_squared_offset_from_the_lane_centre(oracle_run):
    env, _, steps = oracle_run
    spacing = env.base.scenario.field.row_spacing
    in_lane = 0
    for reward, info in steps:
        assert reward == pytest.approx(sum(info["rewards"].values()))
        centring = info["rewards"]["centring"]
        if (info["plot"], info["lane"]) == env.target_lane:
            in_lane += 1
            error = min((info["lane_offset"] / (spacing / 2.0)) ** 2, 1.0)
            assert centring == pytest.approx(-0.05 * error, abs=1e-12)
        else:
            assert centring == -0.05
    assert in_lane == len(steps)  # the oracle keeps to the lane
    # on the centre line (σ 0.1 m start offset, pure pursuit) the penalty is small
    assert np.mean([info["rewards"]["centring"] for _, info in steps]) > -0.01


def test_centring_is_worst_outside_the_mission_lane():
    env = gym.make("CropNav-RowFollow-v0", centring_weight=0.2).unwrapped
    env.reset(seed=0)
    plot, lane = env.target_lane
    half = env.base.scenario.field.row_spacing / 2.0
    assert env.centring({"plot": plot, "lane": lane, "lane_offset": 0.0}) == 0.0
    assert env.centring({"plot": plot, "lane": lane, "lane_offset": half / 2}) == pytest.approx(
        -0.05
    )
    assert env.centring({"plot": plot, "lane": lane + 1, "lane_offset": 0.0}) == -0.2
    assert env.centring({"plot": -1, "lane": -1, "lane_offset": math.nan}) == -0.2


def test_the_observation_is_the_min_pooled_scan_and_the_wheel_speeds():
    env = gym.make("CropNav-RowFollow-v0", n_beams=90).unwrapped
    scan = np.full(1081, 10.0, np.float32)
    scan[600] = 2.5
    scan[595] = 3.0  # the same sector: the nearer return counts
    features = env.features({"lidar": scan, "odometry": np.array([0.6, -3.0], np.float32)})
    assert features.shape == (92,) and features.dtype == np.float32
    sector = int(600 // (1081 / 90))  # sectors of 12 or 13 beams
    expected = np.ones(90)
    expected[sector] = 0.25
    np.testing.assert_allclose(features[:90], expected, atol=1e-7)
    np.testing.assert_allclose(features[90:], [0.5, -2.0])  # / 1.2 m/s, clipped to ±2


def test_a_short_scan_range_rescales_near_returns_and_clips_far_ones():
    env = gym.make("CropNav-RowFollow-v0", n_beams=1081, scan_range=2.0).unwrapped
    scan = np.array([0.38, 1.0, 2.0, 2.5, 10.0] * 216 + [0.5], np.float32)
    features = env.features({"lidar": scan, "odometry": np.zeros(2, np.float32)})
    # one beam per sector: each range over 2 m, clipped to 1
    np.testing.assert_allclose(features[:1081], np.minimum(scan / 2.0, 1.0), rtol=1e-6)
    default = gym.make("CropNav-RowFollow-v0", n_beams=1081).unwrapped
    plain = default.features({"lidar": scan, "odometry": np.zeros(2, np.float32)})
    np.testing.assert_allclose(plain[:1081], scan / 10.0, rtol=1e-6)  # the LiDAR's 10 m


def test_the_grid_counts_returns_per_cell_in_the_sensor_frame():
    env = gym.make("CropNav-RowFollow-v0", observation="grid").unwrapped
    angles = env.base.lidar.angles
    ranges = np.full(angles.shape, 10.0, np.float32)  # no return
    # the two beams nearest 80° at 0.42 m: x = 0.073 (row (0.073 + 0.6) / 0.2 → 3),
    # y = 0.414 (column (0.414 + 1.2) / 0.05 → 32)
    ranges[np.argsort(np.abs(angles - np.radians(80.0)))[:2]] = 0.42
    # one beam at 0.01 rad, 2.05 m: x = 2.05 (row 13), y = 0.0205 (column 24)
    ranges[np.argmin(np.abs(angles - 0.01))] = 2.05
    ranges[np.argmin(np.abs(angles + 0.3))] = 4.0  # beyond the grid
    grid = env.grid(ranges)
    expected = np.zeros((18, 48))
    expected[3, 32] = 0.5  # two returns of GRID_FULL = 4
    expected[13, 24] = 0.25
    np.testing.assert_allclose(grid, expected)
    features = env.features({"lidar": ranges, "odometry": np.array([0.6, 0.0], np.float32)})
    assert features.shape == (18 * 48 + 2,) == env.observation_space.shape
    np.testing.assert_allclose(features[:-2], expected.ravel(), atol=1e-7)


def test_the_grid_shows_both_rows_of_the_lane():
    env = gym.make("CropNav-RowFollow-v0", observation="grid", randomize=False)
    env.reset(seed=0)
    for _ in range(25):  # 2.5 s at 0.48 m/s: into the rows
        observation, *_ = env.step(np.array([0.4, 0.4], np.float32))
    columns = observation[:-2].reshape(18, 48)[3:].sum(axis=0)  # ahead of the sensor
    y = -1.2 + 0.05 * (np.arange(48) + 0.5)  # cell centres
    spacing = env.unwrapped.base.scenario.field.row_spacing
    # the heaviest column on each side within a row spacing: the lane's rows
    right = y[y < 0][np.argmax(np.where(y[y < 0] > -spacing, columns[y < 0], 0))]
    left = y[y > 0][np.argmax(np.where(y[y > 0] < spacing, columns[y > 0], 0))]
    assert left - right == pytest.approx(spacing, abs=0.1)


def test_the_speed_cap_limits_the_progress_reward_only():
    capped = gym.make("CropNav-RowFollow-v0", speed_cap=0.3)
    free = gym.make("CropNav-RowFollow-v0")
    capped.reset(seed=2)
    free.reset(seed=2)
    full = np.array([0.8, 0.8], np.float32)  # 0.96 m/s
    info_free = {"progress": 0.0}
    for _ in range(15):
        before = info_free["progress"]
        *_, info_capped = capped.step(full)
        *_, info_free = free.step(full)
    # the same drive; only the progress term is cut, to 0.3 m/s over the 0.1 s step
    np.testing.assert_array_equal(info_capped["pose"], info_free["pose"])
    # uncapped, the term is the progress gained: near 0.96 m/s, less slip and the start's
    # heading error, well over the cap's 0.03
    gained = info_free["progress"] - before
    assert info_free["rewards"]["progress"] == pytest.approx(gained) and gained > 0.06
    assert info_capped["rewards"]["progress"] == pytest.approx(0.03)
    assert info_capped["rewards"]["centring"] == info_free["rewards"]["centring"]


def test_an_intervention_ends_the_episode():
    env = gym.make("CropNav-RowFollow-v0")
    env.reset(seed=1)
    for _ in range(200):
        *_, terminated, _, info = env.step(np.array([-1.0, -1.0], np.float32))
        if terminated:
            break
    assert terminated and INTERVENTION_REASONS[info["intervention"]] == "lost"
    assert info["rewards"]["intervention"] == pytest.approx(-20.0)


def test_the_fixed_field_is_the_default_preset():
    env = gym.make("CropNav-RowFollow-v0", randomize=False).unwrapped
    fields = set()
    for seed in range(3):
        _, info = env.reset(seed=seed)
        field = env.base.scenario.field
        assert (field.rows_per_plot, field.row_length, field.curve) == ((6,), 40.0, "straight")
        fields.add(field)
        assert info["mission_count"] == 2
    assert len(fields) == 1
    randomised = gym.make("CropNav-RowFollow-v0").unwrapped
    randomised.reset(seed=0)
    first = randomised.base.scenario.field
    randomised.reset(seed=1)
    assert randomised.base.scenario.field != first


def test_scenario_overrides_merge_over_the_lane_task():
    env = gym.make("CropNav-RowFollow-v0", scenario={"randomize": {"row_length": [30.0, 30.0]}})
    env.reset(seed=0)
    base = env.unwrapped.base
    assert base.scenario.field.row_length == 30.0
    assert base.scenario.mission.start_distance == 0.5  # the lane task's own settings stay


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_beams": 1}, "n_beams"),
        ({"n_beams": 2000}, "n_beams"),
        ({"n_beams": 9.5}, "n_beams"),
        ({"history": 0}, "history"),
        ({"history": 9}, "history"),
        ({"history": 2.0}, "history"),
        ({"scan_range": 0.0}, "scan_range"),
        ({"scan_range": 11.0}, "scan_range"),
        ({"scan_range": math.nan}, "scan_range"),
        ({"speed_cap": 0.0}, "speed_cap"),
        ({"observation": "image"}, "observation"),
        ({"randomize": "yes"}, "randomize"),
        ({"centring_weight": -1.0}, "centring_weight"),
        ({"scenario": "serpentine"}, "scenario"),
        ({"scenario": {"mission": {"start_distanc": 1.0}}}, "start_distanc"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("CropNav-RowFollow-v0", **kwargs)


def test_history_stacks_the_last_frames_oldest_first():
    single = gym.make("CropNav-RowFollow-v0")
    stacked = gym.make("CropNav-RowFollow-v0", history=3)
    frame = single.observation_space.shape[0]
    assert stacked.observation_space.shape == (3 * frame,)
    first, _ = single.reset(seed=4)
    observation, _ = stacked.reset(seed=4)
    np.testing.assert_array_equal(observation, np.tile(first, 3))  # the first frame, thrice
    frames = [first]
    for action in ([0.3, 0.3], [0.2, 0.4]):
        frames.append(single.step(np.array(action, np.float32))[0])
        observation = stacked.step(np.array(action, np.float32))[0]
        assert stacked.observation_space.contains(observation)
    # the same seed drives both alike: the stack is the single env's last three frames
    np.testing.assert_array_equal(observation, np.concatenate(frames[-3:]))


def test_the_grid_variant_passes_both_env_checkers():
    """The committed row follower's observation (grid, 2 frames), checked as the defaults are
    in tests/envs/test_env.py."""
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("CropNav-RowFollow-v0", observation="grid", history=2)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=True)
    env.close()
