"""The Gymnasium contract on every registered id, determinism, vectorisation, and bad input."""

import copy
import itertools
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import cropnav_gym
from cropnav_gym.config import ConfigError
from cropnav_gym.envs.episode_info import INTERVENTION_LOST, INTERVENTION_STUCK
from cropnav_gym.envs.observation import COORD_RANGE, coordinate_range
from cropnav_gym.envs.registration import RL_ENV_IDS
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.experiments.drivers import OracleDriver
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.readings import GNSS_POSITION, GnssField
from cropnav_gym.sensors import FIX_NONE, FIX_RTK

ENV_IDS = list(cropnav_gym.ENV_IDS)
#: The benchmark's ids and the learning tasks around the stack: the checkers and the
#: determinism tests run on all.
CHECKED_IDS = [*ENV_IDS, *RL_ENV_IDS]


@pytest.mark.parametrize("env_id", CHECKED_IDS)
def test_gymnasium_env_checker(env_id):
    env = gym.make(env_id)
    gym_check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", CHECKED_IDS)
def test_sb3_env_checker(env_id):
    from stable_baselines3.common import env_checker as sb3_env_checker

    env = gym.make(env_id)
    sb3_env_checker.check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_with_a_step_limit(env_id):
    spec = gym.spec(env_id)
    assert spec.max_episode_steps == cropnav_gym.ENV_IDS[env_id][1]
    env = gym.make(env_id)
    assert isinstance(env, gym.wrappers.TimeLimit)


def assert_same(a, b):
    """Two random-action rollouts: the same observations, rewards, poses and contacts."""
    assert a.steps == b.steps
    np.testing.assert_array_equal(a.rewards, b.rewards)
    for x, y in zip(a.observations, b.observations, strict=True):
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            for key in x:
                np.testing.assert_array_equal(x[key], y[key])
        else:
            np.testing.assert_array_equal(x, y)
    for x, y in zip(a.infos, b.infos, strict=True):
        np.testing.assert_array_equal(x["pose"], y["pose"])
        assert x.get("contacts") == y.get("contacts")


@pytest.mark.parametrize("env_id", CHECKED_IDS)
def test_same_seed_same_rollout(env_id, make_env, drive):
    steps = 40 if env_id in RL_ENV_IDS else 200  # a learning task's step can be 5 of the base's
    a, b = (drive(make_env(env_id), "random", steps, seed=7) for _ in range(2))
    assert_same(a, b)


def test_other_seed_other_episode(make_env, drive):
    a, b = (drive(make_env(), "random", 5, seed=seed) for seed in (1, 2))
    assert not np.array_equal(a.observations[0]["lidar"], b.observations[0]["lidar"])


@pytest.mark.parametrize("env_id", list(RL_ENV_IDS))
def test_other_seed_other_start_for_the_learning_tasks(env_id, make_env, drive):
    a, b = (drive(make_env(env_id), "random", 1, seed=seed) for seed in (7, 8))
    assert not np.array_equal(a.infos[0]["pose"], b.infos[0]["pose"])


def test_reset_without_seed_continues_the_generator():
    env = gym.make("CropNav-v0")
    first, _ = env.reset(seed=3)
    second, _ = env.reset()
    assert not np.array_equal(first["lidar"], second["lidar"])
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first["lidar"], again["lidar"])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observations_stay_in_their_spaces(env_id, make_env, drive):
    env = make_env(env_id)
    assert_inside(drive, env, 100)
    for key, box in env.observation_space.items():
        assert box.dtype == np.float32, key


#: In-range extremes (the declared limits of docs/scenarios.md) that would put a reading
#: outside its space if the sensors did not saturate or the spaces were not sized to the config.
SATURATING = {
    "odometry noise 10 m/s": {"sensors": {"odometry": {"noise_std": 10.0}}},
    "odometry scale error 0.9": {"sensors": {"odometry": {"scale_error_std": 0.9}}},
    "GNSS RTK std 10 m, reported 10x": {
        "sensors": {"gnss": {"rtk_std": 10.0, "reported_std_optimism": 10.0}}
    },
    "GNSS single std 100 m": {
        "sensors": {"gnss": {"single_std": 100.0, "rtk_std": 10.0, "float_std": 10.0}}
    },
    "GNSS bias std 100 m": {
        "sensors": {"gnss": {"bias_std": 100.0}},
        "field": {"canopy_height": 10.0},  # the crop's wall hides the sky at the start
    },
    # the widest plots and gaps: 20 plots of 26 rows 2 m apart, 500 m between plots, 10.5 km
    # across; short sparse rows keep the field's seeds few
    "20 wide plots": {
        "field": {
            "rows_per_plot": [26] * 20,
            "row_spacing": 2.0,
            "plot_gap": 500.0,
            "row_length": 20.0,
            "plant_spacing": 2.0,
        },
        "mission": {"pattern": "serpentine", "start_lane": 498, "n_lanes": 2},  # the last plot
    },
    "accel range 5 m/s²": {"sensors": {"imu": {"accel_range": 5.0}}},
    "gyro range 0.1 rad/s": {"sensors": {"imu": {"gyro_range": 0.1}}},
    "compass noise pi rad": {"sensors": {"compass": {"noise_std": math.pi}}},
}


def assert_inside(drive, env, steps, seed=0):
    """Random actions for ``steps`` steps (a new episode after an end): every observation, the
    resets' included, lies inside the observation space."""
    run = drive(env, "random", steps, seed=seed, until_done=False)
    assert run.steps == steps
    space = env.observation_space
    for obs in [*run.observations, *(obs for obs, _ in run.resets)]:
        assert space.contains(obs), {k: space[k].contains(v) for k, v in obs.items()}


@pytest.mark.parametrize("scenario", SATURATING.values(), ids=SATURATING.keys())
def test_observations_stay_in_their_spaces_at_in_range_extremes(scenario, make_env, drive):
    assert_inside(drive, make_env(scenario=scenario), 60)


@pytest.mark.parametrize("seed", [0, 11, 12, 13])
def test_random_fields_observe_inside_their_spaces(seed, make_env, drive):
    assert_inside(drive, make_env("CropNav-RandomField-v0"), 60, seed)


def test_the_saturated_readings_are_the_ranges():
    env = gym.make("CropNav-v0", scenario=SATURATING["accel range 5 m/s²"])
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["imu"][:, 5], 5.0)  # gravity reads full scale at reset
    obs, *_ = env.step(np.zeros(2, np.float32))
    np.testing.assert_array_equal(obs["imu"][:, 5], 5.0)  # and in every sample
    env = gym.make("CropNav-v0", scenario=SATURATING["GNSS RTK std 10 m, reported 10x"])
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2, np.float32))
    # the most the receiver reports (its std is never below rtk_std)
    assert obs["gnss"][GnssField.STD] == 100.0
    assert obs["gnss"][GnssField.FIX] == FIX_RTK


def test_the_coordinate_bound_holds_the_field():
    assert coordinate_range(load_scenario("long_path")) == COORD_RANGE
    wide = load_scenario("default", SATURATING["20 wide plots"])
    bound = coordinate_range(wide)
    assert bound > COORD_RANGE
    env = gym.make("CropNav-v0", scenario=SATURATING["20 wide plots"])
    assert env.observation_space["mission"].high[0] == np.float32(bound)
    obs, info = env.reset(seed=0)
    # the waypoints 10.5 km out, beyond the fixed bound, are observed as they are, not clipped
    far = info["mission"][: info["mission_count"]]
    assert np.abs(far).max() > COORD_RANGE
    np.testing.assert_allclose(obs["mission"], far[:2].ravel(), rtol=1e-6)


def test_observation_contents():
    env = gym.make("CropNav-Serpentine-v0")
    obs, info = env.reset(seed=0)
    assert obs["lidar"].shape == (1081,)
    assert obs["imu"].shape == (10, 6)
    # the robot starts in the headland: an RTK fix, off the truth by the multipath bias that
    # the crop's wall beside it causes, and by centimetres of noise besides
    assert obs["gnss"][GnssField.FIX] == FIX_RTK
    assert np.hypot(*(obs["gnss"][GNSS_POSITION] - info["pose"][:2] - info["gnss_bias"])) < 0.1
    heading = obs["compass"][0] + info["compass_offset"]
    assert math.remainder(heading - info["pose"][2], 2 * math.pi) == pytest.approx(0, abs=0.1)
    np.testing.assert_allclose(obs["mission"], info["mission"][:2].ravel(), rtol=1e-6)
    assert info["mission_count"] == 12
    assert info["path_length"] == pytest.approx(580, abs=5)


def test_long_path_mission():
    env = gym.make("CropNav-LongPath-v0")
    _, info = env.reset(seed=0)
    assert info["mission_count"] == 28
    assert info["path_length"] == pytest.approx(1200, rel=0.05)
    assert len(env.unwrapped.field.plots) == 2


def test_random_field_varies_between_episodes():
    env = gym.make("CropNav-RandomField-v0")
    env.reset(seed=0)
    first = env.unwrapped.scenario.field
    env.reset(seed=1)
    assert env.unwrapped.scenario.field != first


def test_rewards_are_reported_per_term():
    env = gym.make("CropNav-v0")
    _, info = env.reset(seed=0)
    assert info["rewards"] == dict.fromkeys(
        ("progress", "contact", "intervention", "completion"), 0.0
    )
    _, reward, _, _, info = env.step(np.array([0.5, 0.5], np.float32))
    assert set(info["rewards"]) == {"progress", "contact", "intervention", "completion"}
    assert reward == pytest.approx(sum(info["rewards"].values()))
    assert info["rewards"]["progress"] > 0


@pytest.mark.parametrize("bad", [[math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0]])
def test_non_finite_actions_raise(bad):
    env = gym.make("CropNav-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, np.float32))


def test_wrong_action_shape_raises():
    env = gym.make("CropNav-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


#: The ids whose step takes an action, each with an action it accepts.
ACTING_IDS = {
    "CropNav-v0": np.zeros(2),
    "CropNav-Supervisor-v0": 1,
    "CropNav-Supervisor-v1": 1,
    "CropNav-RowFollow-v0": np.zeros(2),
    "CropNav-Assist-v0": np.zeros(2),
}
NOT_REAL = {
    "complex": lambda good: np.asarray(good) + 1j,
    "string": lambda good: np.asarray(good).astype(str),
    "bool": lambda good: np.asarray(good).astype(bool),
    "object": lambda good: np.asarray(good).astype(object),
}


@pytest.mark.parametrize("kind", NOT_REAL)
@pytest.mark.parametrize("env_id", ACTING_IDS)
def test_non_real_actions_are_refused_naming_the_dtype(env_id, kind):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    action = NOT_REAL[kind](ACTING_IDS[env_id])
    with pytest.raises(
        ValueError, match=f"action: must be real numbers .*got dtype {action.dtype}"
    ):
        env.step(action)


@pytest.mark.parametrize("env_id", ["CropNav-v0", "CropNav-RowFollow-v0", "CropNav-Assist-v0"])
def test_huge_finite_actions_are_clipped(env_id):
    huge, one = gym.make(env_id), gym.make(env_id)
    huge.reset(seed=2)
    one.reset(seed=2)
    for _ in range(5):
        *_, info_huge = huge.step(np.array([1e300, -1e300]))
        *_, info_one = one.step(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(info_huge["pose"], info_one["pose"])


def test_out_of_range_actions_are_clipped():
    a, b = gym.make("CropNav-v0"), gym.make("CropNav-v0")
    a.reset(seed=4)
    b.reset(seed=4)
    for _ in range(20):
        *_, info_a = a.step(np.array([5.0, 3.0], np.float32))
        *_, info_b = b.step(np.array([1.0, 1.0], np.float32))
    np.testing.assert_array_equal(info_a["pose"], info_b["pose"])


def test_step_before_reset_raises():
    env = gym.make("CropNav-v0").unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_unknown_scenario_key_names_it():
    with pytest.raises(ConfigError, match=r"scenario\.field\.row_spacin"):
        gym.make("CropNav-v0", scenario={"field": {"row_spacin": 0.7}})


def test_out_of_range_scenario_value_names_it():
    with pytest.raises(ConfigError, match="row_spacing"):
        gym.make("CropNav-v0", scenario={"field": {"row_spacing": 5.0}})


def test_bad_intervention_mode_is_refused():
    with pytest.raises(ValueError, match="intervention"):
        gym.make("CropNav-v0", intervention="teleport")


def test_pickle_env_and_spec():
    env = gym.make("CropNav-v0")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([0.4, 0.5], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.array([0.5, 0.3], np.float32))
    b = clone.step(np.array([0.5, 0.3], np.float32))
    np.testing.assert_allclose(a[4]["pose"], b[4]["pose"], atol=1e-6)
    spec = pickle.loads(pickle.dumps(gym.spec("CropNav-Serpentine-v0")))
    assert gym.make(spec).spec.id == "CropNav-Serpentine-v0"


def test_async_vector_env_matches_sync():
    kwargs = {"num_envs": 2}
    async_env = gym.make_vec("CropNav-v0", vectorization_mode="async", **kwargs)
    sync_env = gym.make_vec("CropNav-v0", vectorization_mode="sync", **kwargs)
    obs_a, _ = async_env.reset(seed=[0, 1])
    obs_s, _ = sync_env.reset(seed=[0, 1])
    actions = np.tile(np.array([[0.6, 0.5]], np.float32), (2, 1))
    for _ in range(10):
        obs_a, rew_a, *_ = async_env.step(actions)
        obs_s, rew_s, *_ = sync_env.step(actions)
    assert obs_a["lidar"].shape == (2, 1081)
    for key in obs_a:
        np.testing.assert_array_equal(obs_a[key], obs_s[key])
    np.testing.assert_array_equal(rew_a, rew_s)
    async_env.close()
    sync_env.close()


def test_oracle_completes_a_mission(make_env, drive):
    run = drive(make_env(), OracleDriver())
    info, total = run.info, run.total_reward
    assert info["is_success"]
    assert info["interventions"] == 0
    assert info["rewards"]["completion"] > 0
    assert info["distance"] == pytest.approx(info["path_length"], rel=0.05)
    assert total == pytest.approx(info["path_length"] + 50.0, abs=5.0)


def test_stuck_robot_is_placed_back_on_the_path():
    scenario = {"intervention": {"stuck_window": 3.0}}
    env = gym.make("CropNav-v0", scenario=scenario)
    env.reset(seed=0)
    info = {}
    for _ in range(50):  # 5 s without moving
        *_, info = env.step(np.zeros(2, np.float32))
        if info["intervention"]:
            break
    assert info["intervention"] == INTERVENTION_STUCK
    assert info["interventions"] == 1
    assert info["rewards"]["intervention"] < 0
    path = env.unwrapped.mission.path
    x, y, heading = path.point_at(info["progress"])
    np.testing.assert_allclose(info["pose"], [x, y, heading], atol=1e-9)


def test_terminate_mode_ends_the_episode():
    scenario = {"intervention": {"stuck_window": 2.0}}
    env = gym.make("CropNav-v0", scenario=scenario, intervention="terminate")
    env.reset(seed=0)
    for _ in range(100):
        *_, terminated, _, info = env.step(np.zeros(2, np.float32))
        if terminated:
            break
    assert terminated and info["intervention"] == INTERVENTION_STUCK


def test_lost_robot_is_an_intervention():
    env = gym.make("CropNav-v0", intervention="terminate")
    _, info = env.reset(seed=0)
    start = info["pose"][:2].copy()
    for _ in range(100):  # reverse away from the mission's start
        *_, terminated, _, info = env.step(np.array([-1.0, -1.0], np.float32))
        if terminated:
            break
    assert terminated and info["intervention"] == INTERVENTION_LOST
    # the corridor is 2 m wide on each side of the path
    assert np.hypot(*(info["pose"][:2] - start)) == pytest.approx(2.0, abs=0.15)


def test_contacts_are_counted_and_penalised():
    env = gym.make("CropNav-v0")
    _, info = env.reset(seed=0)
    oracle = OraclePursuit()
    oracle.reset(info)
    for _ in range(120):  # into the first lane
        *_, info = env.step(oracle.act(info))
    assert info["in_row"]
    contact_reward = 0.0
    for _ in range(40):  # turn hard into a row
        *_, info = env.step(np.array([0.8, 0.2], np.float32))
        contact_reward += info["rewards"]["contact"]
    assert info["contacts"] > 0
    assert contact_reward == pytest.approx(-0.5 * info["contacts"])


def test_gnss_degrades_under_the_canopy(make_env, drive):
    # canopy_height 0: no wall of crop beside the headland, so the headland is open sky
    env = make_env("CropNav-Serpentine-v0", scenario={"field": {"canopy_height": 0.0}})
    run = drive(env, OracleDriver(), 1000, seed=3)  # the approach and 55 m into the first lane
    assert run.steps == 1000
    open_sky, deep = [], []
    for obs, info in zip(run.observations[1:], run.infos[1:], strict=True):
        gnss = obs["gnss"]
        if gnss[GnssField.AGE] > 0.01 or gnss[GnssField.FIX] == FIX_NONE:
            continue  # not a fresh fix
        error = float(np.hypot(*(gnss[GNSS_POSITION] - info["pose"][:2])))
        x = info["pose"][0]
        if x < -0.5:
            open_sky.append((error, gnss[GnssField.FIX], gnss[GnssField.STD]))
        elif x > 20.0:
            deep.append((error, gnss[GnssField.FIX], gnss[GnssField.STD]))
    open_sky, deep = np.array(open_sky), np.array(deep)
    assert len(open_sky) >= 5 and len(deep) >= 100
    assert np.sqrt(np.mean(open_sky[:, 0] ** 2)) < 0.05  # RTK: 2 cm per axis
    assert np.all(open_sky[:, 1] == 3)
    deep_rms = np.sqrt(np.mean(deep[:, 0] ** 2))
    assert deep_rms > 0.3  # multipath bias and a degraded fix
    assert np.mean(deep[:, 1] == 3) < 0.1
    assert np.mean(deep[:, 2]) < deep_rms  # the reported std is optimistic


def test_lidar_observation_matches_the_analytic_scan_of_the_whole_field(make_env, drive):
    env = make_env("CropNav-Serpentine-v0")
    run = drive(env, OracleDriver(), 15, seed=5)  # still in the open headland: no leaf clutter
    obs, info = run.observations[-1], run.info
    unwrapped = env.unwrapped
    assert unwrapped.world.site.clutter == 0.0
    field = unwrapped.field
    truth = unwrapped.lidar.true_ranges(tuple(info["pose"]), field.centres, field.radii)
    hit = truth < 10.0
    assert hit.sum() > 50  # the row ends ahead
    noise = obs["lidar"][hit] - truth[hit]
    assert np.abs(noise).max() < 6 * 0.01
    assert np.std(noise) == pytest.approx(0.01, rel=0.2)
    np.testing.assert_array_equal(obs["lidar"][~hit], 10.0)


def test_each_sensor_reads_at_its_own_rate(make_env, drive):
    scenario = {"sensors": {"lidar": {"rate": 5.0}, "imu": {"rate": 50.0}, "gnss": {"rate": 1.0}}}
    env = make_env(scenario=scenario)
    assert env.observation_space["imu"].shape == (5, 6)
    run = drive(env, np.array([0.5, 0.5], np.float32), 20, seed=0)
    scans = [obs["lidar"] for obs in run.observations]
    fixes = [obs["gnss"] for obs in run.observations]
    assert all(obs["imu"].shape == (5, 6) for obs in run.observations)
    new_scan = [not np.array_equal(a, b) for a, b in itertools.pairwise(scans)]
    assert new_scan == [k % 2 == 1 for k in range(20)]  # 5 Hz: every other 0.1 s step
    ages = np.array([f[GnssField.AGE] for f in fixes])
    assert ages.max() == pytest.approx(0.9, abs=1e-6)  # 1 Hz GNSS: ages 0, 0.1, …, 0.9
    np.testing.assert_allclose(ages[:11], np.arange(11) % 10 * 0.1, atol=1e-6)


def test_an_observation_edited_in_place_leaves_the_env_alone():
    # a 5 Hz LiDAR holds its scan over a 0.1 s step: the held scan must not be the array given
    env = gym.make("CropNav-v0", scenario={"sensors": {"lidar": {"rate": 5.0}}})
    obs, _ = env.reset(seed=0)
    held = obs["lidar"].copy()
    for key in obs:
        obs[key][...] = -7.0
    again, *_ = env.step(np.zeros(2, np.float32))
    np.testing.assert_array_equal(again["lidar"], held)
    assert all((again[key] != -7.0).any() for key in again)


def test_sensor_schedules_hold_over_a_long_episode():
    # 40 minutes of simulated time (the long path's): the clock counts substeps, so the GNSS
    # still reads fresh every other step, as at the start (a summed clock drifted off its
    # epochs after ≈ 1400 s and every fix then read 0.2 s old)
    env = gym.make("CropNav-v0", scenario={"sensors": {"gnss": {"dropout_prob": 0.0}}})
    env.reset(seed=0)
    world = env.unwrapped.world
    for _ in range(24_000):
        world.step(0.0, 0.0, 0.1)
    assert world.time == 2400.0
    ages = []
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2, np.float32))
        ages.append(float(obs["gnss"][GnssField.AGE]))
    np.testing.assert_allclose(ages, [0.1, 0.0] * 5, atol=1e-6)


def test_imu_rate_must_fit_the_physics():
    with pytest.raises(ConfigError, match=r"sensors\.imu\.rate"):
        gym.make("CropNav-v0", scenario={"sensors": {"imu": {"rate": 30.0}}})


#: The simulated person steps in after 1 s whatever the driver does (10 m of progress needed
#: in it), and the episode terminates there: every id reaches its end within a few steps.
QUICK_END = {"intervention": {"stuck_window": 1.0, "stuck_progress": 10.0}}


def _idle_action(env):
    """An action every id takes: the learning tasks' first (the supervisor's in-row mode)."""
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return 0
    return np.zeros(space.shape, space.dtype)


@pytest.mark.parametrize("env_id", CHECKED_IDS)
def test_a_step_after_the_end_pays_nothing_more(env_id, caplog):
    # the choice: as Gymnasium's own envs, a step past terminated warns once and pays 0
    # (the row-follow task always terminates at an intervention, and takes no mode)
    mode = {} if env_id == "CropNav-RowFollow-v0" else {"intervention": "terminate"}
    env = gym.make(env_id, scenario=QUICK_END, **mode)
    env.reset(seed=3)
    action = _idle_action(env)
    for _ in range(60):
        _, reward, terminated, truncated, info = env.step(action)
        if terminated:
            break
    assert terminated and not truncated
    assert info["rewards"]["intervention"] < 0
    interventions = info["interventions"]
    with pytest.warns(UserWarning, match="after the episode has ended"):
        _, reward, terminated, truncated, info = env.step(action)
    for _ in range(3):
        assert reward == 0.0 and terminated and not truncated
        assert all(value == 0.0 for value in info["rewards"].values()), info["rewards"]
        assert info["interventions"] == interventions and info["intervention"] == 0
        _, reward, terminated, truncated, info = env.step(action)
    env.reset(seed=4)  # a reset starts afresh: the next end pays again
    for _ in range(60):
        _, reward, terminated, _, info = env.step(action)
        if terminated:
            break
    assert terminated and reward < 0
    env.close()


def test_the_completion_is_paid_once(make_env, drive):
    env = make_env(scenario={"field": {"row_length": 4.0}})
    run = drive(env, OracleDriver())
    info, total = run.info, run.total_reward
    assert info["is_success"] and info["rewards"]["completion"] == 50.0
    assert total == pytest.approx(info["path_length"] + 50.0, abs=2.0)
    oracle = OraclePursuit()
    oracle.reset(info)
    for _ in range(5):
        _, reward, terminated, _, info = env.step(oracle.act(info))
        assert terminated and info["is_success"]
        assert reward == 0.0 and info["rewards"]["completion"] == 0.0


def _copied(env, how):
    if how == "deepcopy":
        return copy.deepcopy(env)
    return pickle.loads(pickle.dumps(env))


def _drive_into_a_row(env, info):
    """The oracle into the first lane, a turn on the spot and a push into the row: the actions
    before the copy and the 15 after it, so that the copy meets the stalks (pymunk's own copy
    drops the cached contacts and joint impulses, and a copy taken here parted from the
    original in the last bit of the pose within 11 steps)."""
    oracle = OraclePursuit()
    oracle.reset(info)
    for _ in range(80):
        *_, info = env.step(oracle.act(info))
    turn, push = np.array([-0.3, 0.3], np.float32), np.array([0.5, 0.5], np.float32)
    return [turn] * 5 + [push] * 12, [push] * 15


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("env_id", CHECKED_IDS)
def test_a_copy_mid_episode_continues_bit_for_bit(env_id, how):
    env = gym.make(env_id)
    env.action_space.seed(5)
    _, info = env.reset(seed=5)
    if env_id in RL_ENV_IDS:  # the stack (or a residual on it) drives: any actions
        actions = [env.action_space.sample() for _ in range(27)]
        before, after = actions[:12], actions[12:]
    else:
        before, after = _drive_into_a_row(env, info)
    for action in before:
        env.step(action)
    clone = _copied(env, how)
    assert clone.unwrapped is not env.unwrapped
    for action in after:
        a = env.step(action)
        b = clone.step(action)
        if isinstance(a[0], dict):
            for key in a[0]:
                np.testing.assert_array_equal(a[0][key], b[0][key], err_msg=key)
        else:  # the learning tasks' feature vectors
            np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        assert a[4].keys() == b[4].keys()
        for key, value in a[4].items():
            if isinstance(value, dict):
                assert value == b[4][key], key
            else:
                np.testing.assert_array_equal(value, b[4][key], err_msg=key)
    # and the generators came too: the next episodes are the same
    for _ in range(2):
        first, second = env.reset(), clone.reset()
        np.testing.assert_array_equal(first[1]["pose"], second[1]["pose"])
    env.close()
    clone.close()
