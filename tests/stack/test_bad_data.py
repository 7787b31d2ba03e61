"""The stack under bad sensor data: every reading passes the validity gate before an estimator.

Example-based tests replay the four findings of the robustness review; property-based tests
(hypothesis, bounded and derandomised for CI) corrupt real env observations at random steps,
sensors and indices, and check that the action stays finite and in range, that ``predict``
completes (its slowest call is measured and logged, never asserted), and that the estimate is
finite and the robot makes progress again once the data are good.
"""

from __future__ import annotations

import functools
import logging
import math
import time

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import cropnav_gym  # noqa: F401
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.control.mpc import MpcSolution
from cropnav_gym.stack.gates import SENSORS, GateConfig, ReadingGate

logger = logging.getLogger(__name__)

CI = settings(
    max_examples=20,
    deadline=None,
    derandomize=True,
    # no shrinking: a failing case is reported as drawn (shrinking closed-loop runs takes
    # many minutes)
    phases=(Phase.explicit, Phase.reuse, Phase.generate),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
BAD_VALUES = [math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0, -1.0, 1e6]
KEYS = ["lidar", "gnss", "compass", "imu", "odometry", "mission"]
SLOWEST: dict[str, float] = {}  # [s] the slowest predict seen per test (reported, not asserted)


@pytest.fixture(scope="module", autouse=True)
def _report_the_slowest_predict():
    # measured, never asserted (no timed asserts): `pytest -o log_cli=true` shows it
    yield
    for name, seconds in sorted(SLOWEST.items()):
        logger.warning("slowest predict, %s: %.3f s", name, seconds)


def _timed_predict(agent: CropNavAgent, obs: dict, name: str) -> np.ndarray:
    began = time.perf_counter()
    action, _ = agent.predict(obs)
    elapsed = time.perf_counter() - began
    if elapsed > SLOWEST.get(name, 0.0):
        SLOWEST[name] = elapsed
        logger.info("slowest predict in %s: %.3f s", name, elapsed)
    return action


def _assert_action(action: np.ndarray) -> None:
    assert action.shape == (2,)
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)


def _assert_estimate_finite(agent: CropNavAgent) -> None:
    localiser = agent.localiser
    assert np.all(np.isfinite(localiser.pose)) and np.all(np.isfinite(localiser.ekf.covariance))
    assert all(math.isfinite(v) for v in (localiser.mu, localiser.nu, localiser.heading_offset))


def _drive(
    steps: int, corrupt=None, seed: int = 0, name: str = "drive", shadow: bool = False
) -> tuple[CropNavAgent, dict, list]:
    """Drives CropNav-v0 for ``steps`` steps, ``corrupt(step, obs)`` editing observations.

    Each step of the trace is (true pose, EKF state, progress, GNSS bias, shadow EKF state):
    with ``shadow``, a second stack sees the same steps' observations uncorrupted and is told
    the action the robot was given, so that its estimate is what the driving stack's would have
    been on the same path without the corruption (None without it).
    """
    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=seed)
    agent = CropNavAgent()
    agent.reset(info)
    twin = None
    if shadow:
        twin = CropNavAgent()
        twin.reset(info)
    trace = []
    for step in range(steps):
        clean = {key: value.copy() for key, value in obs.items()} if twin else None
        if corrupt is not None:
            corrupt(step, obs)
        if info.get("intervention"):
            agent.carried()
            if twin is not None:
                twin.carried()
        action = _timed_predict(agent, obs, name)
        _assert_action(action)
        if twin is not None:
            twin.predict(clean)
            twin.set_applied_action(action)
        obs, _, terminated, truncated, info = env.step(action)
        twin_state = None if twin is None else np.array(twin.localiser.pose)
        trace.append(
            (
                info["pose"].copy(),
                np.array(agent.localiser.pose),
                info["progress"],
                info["gnss_bias"],
                twin_state,
            )
        )
        if terminated or truncated:
            break
    env.close()
    return agent, info, trace


@functools.cache
def _clean() -> tuple[CropNavAgent, dict, list]:
    return _drive(600, name="clean")


def _clean_trace() -> list:
    return _clean()[2]


@pytest.fixture(scope="module")
def clean_run() -> tuple[float, list]:
    """The clean run's progress [m] after 400 steps, and its first 400 steps."""
    trace = _clean_trace()
    return trace[399][2], trace[:400]


def test_clean_data_pass_the_gate_untouched():
    agent, info, _ = _clean()
    assert agent.rejected == dict.fromkeys(SENSORS, 0)
    assert info["interventions"] == 0


def test_one_nan_imu_sample_leaves_the_estimate_finite(clean_run):
    # the review's finding: obs["imu"][3, 2] = NaN at step 150 made the EKF pose NaN for good
    def corrupt(step, obs):
        if step == 150:
            obs["imu"][3, 2] = math.nan

    agent, info, trace = _drive(400, corrupt, name="nan imu")
    assert agent.rejected["imu"] == 1
    _assert_estimate_finite(agent)
    # as far from the truth as the clean run's estimate (the canopy's GNSS bias), no farther
    assert _position_errors(trace[150:]) == pytest.approx(
        _position_errors(clean_run[1][150:]), abs=0.1
    )
    assert info["progress"] == pytest.approx(clean_run[0], abs=1.0)


def _position_errors(trace: list) -> np.ndarray:
    return np.array([math.hypot(*(truth[:2] - estimate[:2])) for truth, estimate, *_ in trace])


def _first_fresh_fix_after(step: int):
    state = {"done": False}

    def corrupt(k, obs):
        fresh = obs["gnss"][4] < 0.05 and obs["gnss"][3] > 0
        if k >= step and fresh and not state["done"]:
            obs["compass"][0] = math.remainder(float(obs["compass"][0]) + math.pi, 2 * math.pi)
            state["done"] = True

    return corrupt


def test_a_reversed_compass_reading_on_a_fix_does_not_reach_the_mhe(clean_run):
    agent, info, trace = _drive(400, _first_fresh_fix_after(150), name="compass")
    assert agent.rejected["compass"] == 1
    assert agent.restarts == 0 and info["interventions"] == 0
    # each run's heading estimate against its own truth: the dropped reading makes the two
    # runs' paths differ by a few decimetres, so the clean estimate is no reference for the
    # corrupted run's truth
    for (truth, estimate, *_), (clean_truth, clean, *_) in zip(
        trace[150:], clean_run[1][150:], strict=True
    ):
        error = abs(math.remainder(truth[2] - estimate[2], 2 * math.pi))
        clean_error = abs(math.remainder(clean_truth[2] - clean[2], 2 * math.pi))
        assert error < clean_error + 0.05
    assert info["progress"] == pytest.approx(clean_run[0], abs=1.0)


def test_ten_seconds_of_all_zero_observations_are_dropped_and_the_stack_recovers():
    def corrupt(step, obs):
        if 150 <= step < 250:
            for value in obs.values():
                value[...] = 0.0

    # Without the scan and the gyro the paper's stack leaves the row at once and steers on
    # dead reckoning towards its GNSS estimate of the lane, a quarter metre off under the
    # canopy; the plant's gain mismatch and rough-ground yaw, with no turn to observe in the
    # row, have pulled the MHE's ν̂ far below the plant's ν, so the robot turns far more than
    # the stack predicts and wedges in the crop. The env's stuck rule carries it after its
    # window (30 s), once; from there the stack must drive the mission again.
    agent, info, trace = _drive(700, corrupt, name="all zero")
    # the zero scan, mission and IMU are not readings: no stalks at the sensor, no waypoint at
    # the origin, no free fall
    assert agent.rejected["lidar"] > 0 and agent.rejected["mission"] > 0
    assert agent.rejected["imu"] > 0
    assert not any(np.hypot(*w) < 1.0 for w in agent.waypoints)
    _assert_estimate_finite(agent)
    assert info["interventions"] <= 1
    truth, estimate, progress, *_ = trace[-1]
    assert math.hypot(*(truth[:2] - estimate[:2])) < 1.0
    assert progress > trace[-100][2] + 2.0  # driving along the mission again


def test_predict_without_reset_when_the_waypoints_are_at_the_robot():
    env = gym.make("CropNav-v0")
    obs, _ = env.reset(seed=0)
    obs["mission"][:] = np.tile(obs["gnss"][:2], 2)
    agent = CropNavAgent()  # no reset(info): the mission comes from the observations
    action = _timed_predict(agent, obs, "no reset")
    _assert_action(action)
    assert np.all(np.abs(action) < 0.05)  # no mission yet: it holds
    obs, *_ = env.step(action)
    for _ in range(20):  # the real mission appears in the observations: it drives
        obs, *_ = env.step(_timed_predict(agent, obs, "no reset"))
    assert agent.telemetry.wheels[0] > 0.1 and agent.telemetry.wheels[1] > 0.1


def test_a_non_finite_command_becomes_a_counted_stop(monkeypatch):
    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=0)
    agent = CropNavAgent()
    agent.reset(info)
    agent.predict(obs)
    agent.set_applied_action(np.array([math.nan, 0.5]))
    assert agent.command == (0.0, 0.0)
    broken = MpcSolution(math.nan, 0.0, (math.nan, math.inf), np.zeros((21, 3)), "sqp", 0.0)
    monkeypatch.setattr(agent.controller, "solve", lambda *args: broken)
    action, _ = agent.predict(obs)
    assert np.array_equal(action, [0.0, 0.0])
    assert agent.command == (0.0, 0.0)
    assert agent.rejected["action"] == 2 and agent.telemetry.rejected["action"] == 1


def test_outliers_against_the_prediction_are_readmitted_after_a_lockout():
    gate = ReadingGate(GateConfig(outlier_lockout=3))
    assert [gate.outlier("gnss", 2.0) for _ in range(4)] == [True, True, True, False]
    assert gate.locked_out("gnss") and gate.rejected["gnss"] == 3
    gate.clear("gnss")
    assert not gate.outlier("gnss", 0.5) and not gate.locked_out("gnss")


corruptions = st.lists(
    st.tuples(
        st.sampled_from(KEYS),
        st.sampled_from(BAD_VALUES),
        st.booleans(),  # every value of the reading, or one index
        st.integers(0, 10_000),  # the index (modulo the reading's size)
    ),
    min_size=1,
    max_size=3,
)


@CI
@given(
    start=st.integers(20, 150),
    length=st.integers(1, 40),
    spec=corruptions,
)
def test_any_corruption_burst_of_real_observations(start, length, spec):
    def corrupt(step, obs):
        if start <= step < start + length:
            for key, value, whole, index in spec:
                flat = obs[key].reshape(-1)
                if whole:
                    flat[:] = value
                else:
                    flat[index % flat.size] = value

    # 30 s of good data after the burst: a plausible wrong value (a compass stuck at 0 rad) is
    # inside every gate and can steer the robot into the plants, where the person's help
    # (the env's intervention) is part of getting on again
    steps = start + length + 300
    agent, info, trace = _drive(steps, corrupt, name="burst", shadow=True)
    _assert_estimate_finite(agent)
    if info["is_success"]:
        return
    # the estimate is back within what the same stack's is on the same path without the burst
    # (a twin fed the clean observations and the applied actions), give or take. A separate
    # clean run is no reference: under the canopy the estimate's error follows the path and the
    # bias, 0.6-1.1 m at most over seed 0's first 600 steps for two MPC solvers whose commands
    # agree to 1e-5.
    truth, estimate, *_, twin = trace[-1]
    error = math.hypot(*(truth[:2] - estimate[:2]))
    assert error < math.hypot(*(truth[:2] - twin[:2])) + 0.5
    assert trace[-1][2] > trace[start + length - 1][2] + 2.0  # and it drives on


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=32)


@functools.cache
def _first_observation() -> tuple[dict, dict]:
    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=0)
    env.close()
    return obs, info


@CI
@given(data=st.data(), with_mission=st.booleans())
def test_arbitrary_observations_never_give_a_bad_action(data, with_mission):
    # the env's first observation, then any of its readings replaced by arbitrary values
    obs, info = _first_observation()
    agent = CropNavAgent()
    agent.reset(info if with_mission else None)
    _assert_action(_timed_predict(agent, {k: v.copy() for k, v in obs.items()}, "arbitrary"))
    for _ in range(5):
        corrupted = {}
        for key, value in obs.items():
            if data.draw(st.booleans()):
                values = data.draw(st.lists(finite_or_not, min_size=1, max_size=4))
                garbage = np.resize(np.array(values, np.float32), value.shape)
                corrupted[key] = garbage
            else:
                corrupted[key] = value.copy()
        _assert_action(_timed_predict(agent, corrupted, "arbitrary"))
        _assert_estimate_finite(agent)
