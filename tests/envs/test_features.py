"""The stack features: closed-form values, and agreement with what the simulator knows."""

import math

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401
from cropnav_gym.envs.tasks.features import FEATURE_NAMES, MODES, FeatureScales, stack_features
from cropnav_gym.envs.tasks.stack_task import MODE_NAMES
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.supervisor import Mode

FEATURE = {name: i for i, name in enumerate(FEATURE_NAMES)}
IN_ROW, OUT_ROW = MODES.index(Mode.IN_ROW), MODES.index(Mode.OUT_ROW)


def observation(east=1.0, north=2.0, std=0.1, fix=2, compass=0.3, waypoint=(4.0, 6.0)):
    return {
        "gnss": np.array([east, north, std, fix, 0.0], np.float32),
        "compass": np.array([compass], np.float32),
        "mission": np.array([*waypoint, 50.0, 6.0], np.float32),
    }


def test_features_before_the_first_step_are_the_stacks_initial_belief():
    agent = CropNavAgent()
    features = stack_features(agent, observation())
    assert features.shape == (len(FEATURE_NAMES),) and features.dtype == np.float32
    value = dict(zip(FEATURE_NAMES, features.tolist(), strict=True))
    # waypoint (4, 6) from the GNSS position (1, 2): 5 m away, at atan2(4, 3) in the world,
    # seen from the compass heading 0.3 rad
    assert value["waypoint_distance"] == pytest.approx(math.tanh(5.0 / 20.0), abs=1e-6)
    bearing = math.atan2(4.0, 3.0) - 0.3
    assert value["waypoint_bearing_sin"] == pytest.approx(math.sin(bearing), abs=1e-6)
    assert value["waypoint_bearing_cos"] == pytest.approx(math.cos(bearing), abs=1e-6)
    assert value["gnss_std"] == pytest.approx(-1.0 / 3.0, abs=1e-6)  # 0.1 m: one decade below 1
    assert value["gnss_fix"] == pytest.approx(2.0 / 3.0)
    assert value["mu"] == pytest.approx(agent.config.mu_init)
    assert value["nu"] == pytest.approx(agent.config.nu_init)
    assert (value["mode_in_row"], value["mode_out_row"], value["mode_recovery"]) == (0, 1, 0)
    for name in ("inrow_count", "in_row", "lane_valid", "d_lane", "phi", "failure"):
        assert value[name] == 0.0, name
    assert value["time_in_mode"] == 0.0


def test_features_are_clipped_to_their_scale():
    scales = FeatureScales()
    far = stack_features(CropNavAgent(), observation(std=100.0, waypoint=(1e4, 2.0)), scales)
    assert far[FEATURE["waypoint_distance"]] == pytest.approx(1.0)
    assert far[FEATURE["gnss_std"]] == pytest.approx(2.0 / 3.0)  # the no-fix placeholder
    tiny = stack_features(CropNavAgent(), observation(std=1e-5))
    assert tiny[FEATURE["gnss_std"]] == -1.0


@pytest.fixture(scope="module")
def in_row_drive():
    """The Supervisor env on CropNav-v0's field, with a simple in-row rule as the policy (out of
    the row once the classifier has said so for two decisions in a row, 1 s: one flickering
    verdict mid-lane would turn the robot into the stalks, a drive these checks are not about);
    no crop wall beside the headland, so that the headland has open sky (RTK)."""
    env = gym.make(
        "CropNav-Supervisor-v0",
        preset="default",
        scenario={"field": {"canopy_height": 0.0}},
        intervention="place",
    )
    obs, info = env.reset(seed=1)
    mission = env.unwrapped.base.mission
    records, outside = [], 2
    for _ in range(200):  # 100 s: the approach, the first lane, the headland turn
        outside = 0 if obs[FEATURE["in_row"]] > 0.5 else outside + 1
        action = OUT_ROW if outside >= 2 else IN_ROW
        obs, _, _, _, info = env.step(action)
        telemetry = env.unwrapped.agent.telemetry
        records.append((obs, info, telemetry, env.unwrapped.agent.supervisor.time_in_mode))
    return mission, records


def test_waypoint_distance_and_bearing_match_the_true_pose(in_row_drive):
    mission, records = in_row_drive
    headland = []
    for obs, info, telemetry, _ in records:
        k = int(np.searchsorted(mission.waypoint_s, info["progress"] + 1e-6))
        waypoint = mission.waypoints[min(k, len(mission.waypoints) - 1)]
        feature = math.atanh(float(obs[FEATURE["waypoint_distance"]])) * 20.0
        ex, ey, _ = telemetry.pose
        assert feature == pytest.approx(math.hypot(waypoint[0] - ex, waypoint[1] - ey), abs=1e-3)
        x, y, theta = info["pose"]
        distance = math.hypot(waypoint[0] - x, waypoint[1] - y)
        if not info["in_row"] and obs[FEATURE["gnss_fix"]] == 1.0:
            # in the open, with RTK, the EKF is within centimetres (and one control step, at
            # most 12 cm, behind the true pose); under the canopy its GNSS bias can reach 1 m
            headland.append(abs(feature - distance))
        if distance > 10.0 and info["time"] > 3.0:  # the MHE has found the compass offset
            truth = math.atan2(waypoint[1] - y, waypoint[0] - x) - theta
            sin, cos = obs[FEATURE["waypoint_bearing_sin"]], obs[FEATURE["waypoint_bearing_cos"]]
            assert math.remainder(math.atan2(sin, cos) - truth, 2 * math.pi) == pytest.approx(
                0.0, abs=0.15
            )
    # (a guard against a vacuous max: the headland's RTK decisions were 17-30 over 100 s with
    # either MPC solver, as the fixes and the path vary)
    assert len(headland) > 10 and max(headland) < 0.25


def test_lane_and_traction_features_match_the_ground_truth(in_row_drive):
    mission, records = in_row_drive
    in_row = [(obs, info) for obs, info, *_ in records if info["in_row"]]
    assert len(in_row) > 60  # the first lane is 40 m long
    verdicts = [obs[FEATURE["in_row"]] for obs, _ in in_row]
    assert np.mean(verdicts) > 0.9
    first_lane = mission.lanes[0]  # one plot: the global lane index is the plot's
    mid_lane = [(o, i) for o, i in in_row if 3.0 < i["pose"][0] < 37.0 and i["lane"] == first_lane]
    d_lane = np.array([o[FEATURE["d_lane"]] * 0.4 for o, _ in mid_lane])
    offsets = np.array([i["lane_offset"] for _, i in mid_lane])
    assert len(mid_lane) > 40
    assert np.sqrt(np.mean((d_lane - offsets) ** 2)) < 0.05  # the LiDAR lane estimate
    assert all(o[FEATURE["inrow_count"]] >= 0.4 for o, _ in mid_lane)  # ≥ 40 points
    mu_hat = [obs[FEATURE["mu"]] for obs, *_ in records[100:]]
    mu = [info["mu"] for _, info, *_ in records[100:]]
    assert np.mean(mu_hat) == pytest.approx(np.mean(mu), abs=0.1)


def test_mode_and_time_in_mode_follow_the_stack(in_row_drive):
    _, records = in_row_drive
    previous = None
    for obs, info, telemetry, time_in_mode in records:
        one_hot = obs[[FEATURE["mode_in_row"], FEATURE["mode_out_row"], FEATURE["mode_recovery"]]]
        assert MODES[int(np.argmax(one_hot))].value == MODE_NAMES[info["mode"]] == telemetry.mode
        assert one_hot.sum() == 1.0
        assert obs[FEATURE["time_in_mode"]] == pytest.approx(min(time_in_mode / 15.0, 1.0))
        if previous is not None and previous[1] == info["mode"]:
            assert time_in_mode == pytest.approx(previous[0] + 0.5)
        previous = (time_in_mode, info["mode"])
    assert {"in-row", "out-row"} <= {MODE_NAMES[info["mode"]] for _, info, *_ in records}
