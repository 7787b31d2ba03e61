"""The learning tasks' privileged oracles: each reads only the truth it names, takes its task's
decision exactly as the task's env applies it, and drives sensibly; the learned suite runs each
beside its task's baselines, paired with the paper's stack, and ``cropnav evaluate`` never runs
one in an agent's place."""

from __future__ import annotations

import inspect
import math
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from cropnav_gym.envs.tasks import LEARNING_TASKS
from cropnav_gym.envs.tasks.assist import AssistEnv
from cropnav_gym.envs.tasks.features import MODES
from cropnav_gym.envs.tasks.row_follow import ROW_FOLLOW_SCENARIOS
from cropnav_gym.experiments.drivers import STACK_DRIVERS, make_driver
from cropnav_gym.experiments.evaluate import driver_protocols
from cropnav_gym.experiments.oracles import (
    ASSIST_RESIDUAL_SCALE,
    PRIVILEGED,
    AssistOracle,
    RowFollowOracle,
    SupervisorOracle,
    TrueLane,
)
from cropnav_gym.experiments.protocols import TASK_ORACLES, lane_protocols, learned_protocols
from cropnav_gym.stack.supervisor import Mode

SEED = 1_000_003  # an evaluation seed


class Watched(dict):
    """An info that records which of its keys a driver reads."""

    read: set[str]

    def __getitem__(self, key: str) -> Any:
        self.read.add(key)
        return super().__getitem__(key)

    def get(self, key: str, default: Any = None) -> Any:
        self.read.add(key)
        return super().get(key, default)


def _watched(info: dict[str, Any], read: set[str]) -> Watched:
    watched = Watched(info)
    watched.read = read
    return watched


def _steps(run: Any) -> list[dict[str, Any]]:
    """Each step of a rollout (``drive``'s): the info the driver saw, its action and the info
    after the step."""
    return [
        {"before": before, "action": action, "after": after}
        for before, action, after in zip(run.infos, run.actions, run.infos[1:], strict=False)
    ]


@pytest.fixture(scope="module")
def random_field() -> Iterator[gym.Env]:
    env = gym.make("CropNav-RandomField-v0", intervention="place")
    yield env
    env.close()


# -- the true lane ------------------------------------------------------------------------------


def _lane_info(x: float, y: float, theta: float, offset: float, lane: int = 2) -> dict[str, Any]:
    return {"pose": np.array([x, y, theta]), "lane_offset": offset, "plot": 0, "lane": lane}


@pytest.mark.parametrize("beta", [0.0, 0.15, -0.19])
@pytest.mark.parametrize("reverse", [False, True])
def test_the_true_lane_is_the_offset_and_heading_from_two_true_samples(
    beta: float, reverse: bool
) -> None:
    # a straight lane of direction beta (the +x sense) through the origin; the robot drives
    # along it (or against it) at 0.3 rad to it, from 0.1 m left of the centre line
    lane = TrueLane()
    course = beta + (math.pi if reverse else 0.0) + 0.3
    left = np.array([-math.sin(beta), math.cos(beta)])  # the offset's positive side
    start = 0.1 * left
    for k in range(4):
        point = start + 0.05 * k * np.array([math.cos(course), math.sin(course)])
        offset = float(point @ left)
        d_lane, phi = lane.update(_lane_info(*point, course, offset))
    assert lane.direction == pytest.approx(beta, abs=1e-9)
    # the stack's convention: the lane's direction the nearer the heading, d_lane left of it
    assert phi == pytest.approx(0.3, abs=1e-9)
    assert d_lane == pytest.approx(-offset if reverse else offset, abs=1e-12)


def test_the_true_lane_starts_afresh_in_another_lane_and_is_none_beside_the_plots() -> None:
    lane = TrueLane()
    assert lane.update(_lane_info(0.0, 0.0, 0.0, math.nan)) is None
    lane.update(_lane_info(0.0, 0.30, 0.0, 0.30, lane=2))
    # crossing a row: the offset jumps by a row spacing, which is no heading
    assert lane.update(_lane_info(0.05, 0.40, 0.0, -0.36, lane=3)) == (-0.36, 0.0)
    assert lane.direction == 0.0


# -- the supervisor oracle ----------------------------------------------------------------------


class Recording:
    """A driver fed watched infos (:class:`Watched`); records each step's request and the
    stack's mode."""

    def __init__(self, driver: Any) -> None:
        self.driver = driver
        self.read: set[str] = set()
        self.requests: list[Mode | None] = []
        self.modes: list[str] = []

    def reset(self, info: dict[str, Any]) -> None:
        self.driver.reset(_watched(info, self.read))

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        action = self.driver.act(observation, _watched(info, self.read))
        self.requests.append(getattr(self.driver, "requested", None))
        telemetry = self.driver.agent.telemetry if hasattr(self.driver, "agent") else None
        self.modes.append("" if telemetry is None else telemetry.mode)
        return action


@pytest.fixture(scope="module")
def supervised(random_field: gym.Env, drive: Any) -> tuple[Recording, list[dict[str, Any]]]:
    """200 steps (20 s) of the supervisor oracle on a random field: it enters the rows."""
    recording = Recording(make_driver("oracle-supervisor"))
    return recording, _steps(drive(random_field, recording, 200, seed=SEED))


def test_the_supervisor_oracle_requests_the_true_in_row_state_and_reads_only_its_truth(
    supervised: tuple[Recording, list[dict[str, Any]]],
) -> None:
    recording, steps = supervised
    driver = recording.driver
    assert isinstance(driver, SupervisorOracle) and driver.label.startswith(PRIVILEGED)
    assert len(steps) == 200
    assert recording.read == set(SupervisorOracle.reads)
    period, requests = driver.decision_steps, recording.requests
    for k, step in enumerate(steps):
        if k % period:
            assert requests[k] is requests[k - k % period], k  # held through the decision
            continue
        truth = step["before"]
        assert requests[k] is (Mode.IN_ROW if truth["in_row"] else Mode.OUT_ROW), k
    assert requests[0] is Mode.OUT_ROW and Mode.IN_ROW in requests  # it drove into the rows
    assert recording.modes == [mode.value for mode in requests]  # the stack took each request


def test_the_supervisor_oracle_takes_the_supervisor_tasks_decision(
    supervised: tuple[Recording, list[dict[str, Any]]], make_env, drive
) -> None:
    # its requests, replayed as the task's actions, drive the task's env along the same path
    recording, steps = supervised
    period = recording.driver.decision_steps
    actions = iter(MODES.index(mode) for mode in recording.requests[::period])
    task = make_env("CropNav-Supervisor-v0", intervention="place")
    replay = drive(task, lambda observation, info: next(actions), 20, seed=SEED)
    assert replay.steps == 20
    for k, info in enumerate(replay.infos[1:]):
        expected = steps[(k + 1) * period - 1]["after"]
        np.testing.assert_allclose(info["pose"], expected["pose"], atol=1e-9)


def test_the_supervisor_oracle_decides_at_the_tasks_period(random_field: gym.Env) -> None:
    driver = make_driver("oracle-supervisor")
    observation, info = random_field.reset(seed=SEED)
    driver.reset(info)
    requests = []
    for k in range(12):  # the truth it reads flips every step
        truth = {**info, "in_row": k % 2 == 1}
        action = driver.act(observation, truth)
        requests.append(driver.requested)
        observation, *_, info = random_field.step(action)
    assert driver.decision_steps == LEARNING_TASKS["CropNav-Supervisor-v0"].decision_steps == 5
    # decided on the truth at steps 0 (out), 5 (in) and 10 (out), held in between
    assert requests == [Mode.OUT_ROW] * 5 + [Mode.IN_ROW] * 5 + [Mode.OUT_ROW] * 2


def test_the_supervisor_oracle_recovers_when_the_truth_says_stuck(random_field: gym.Env) -> None:
    driver = make_driver("oracle-supervisor")
    observation, info = random_field.reset(seed=SEED)
    driver.reset(info)
    frozen = info["distance"]  # the truth it reads says the chassis has not moved
    requests = []
    for _ in range(30):
        action = driver.act(observation, {**info, "distance": frozen})
        requests.append(driver.requested)
        observation, *_, info = random_field.step(action)
    window = 20  # TRACTION_WINDOW in control steps: judged once the window is full
    assert Mode.RECOVERY not in requests[:window]
    assert requests[window:] == [Mode.RECOVERY] * 10
    assert driver.agent.supervisor.mode is Mode.RECOVERY
    assert driver.recoveries == 1  # requested on while it runs: one recovery
    # a person who carries it restarts it: the recovery asked for ends there
    driver.act(observation, {**info, "intervention": 1})
    assert driver.requested is not Mode.RECOVERY
    # the terrain's true μ below μ_failure starts one at the first decision
    observation, info = random_field.reset(seed=SEED)
    driver.reset(info)
    driver.act(observation, {**info, "mu": 0.1})
    assert driver.requested is Mode.RECOVERY


# -- the row follower oracle --------------------------------------------------------------------


@pytest.mark.parametrize("seed", [3, 1_000_001])
def test_the_row_follow_oracle_keeps_the_true_offset_small_on_a_straight_lane(
    seed: int, make_env: Any, drive: Any
) -> None:
    # the default field's straight lanes; it starts 1 m before the rows, σ 0.1 m off the centre
    env = make_env(
        scenario=ROW_FOLLOW_SCENARIOS[False], intervention="terminate", max_episode_steps=400
    )
    recording = Recording(make_driver("oracle-row-follow"))
    steps = _steps(drive(env, recording, 400, seed=seed))
    assert isinstance(recording.driver, RowFollowOracle)
    assert recording.read == set(RowFollowOracle.reads)
    inside = [step["after"] for step in steps if step["after"]["in_row"]]
    assert len(inside) > 200  # 20 s of the lane
    # settled 4 m into the rows: the MPC on the truth holds the centre line to a centimetre or
    # so (RMS) and within 4 cm (a tenth of the half lane), against the ground's yaw
    # disturbance and the side slip alone; a wrong sign or lane would reach a row (±0.38 m)
    settled = np.array([info["lane_offset"] for info in inside if info["progress"] > 5.0])
    assert len(settled) > 100
    assert np.sqrt(np.mean(settled**2)) < 0.015 and np.max(np.abs(settled)) < 0.04
    assert steps[-1]["after"]["contacts"] == 0 and steps[-1]["after"]["interventions"] == 0


# -- the assist oracle --------------------------------------------------------------------------


def test_the_assist_oracle_corrects_within_the_tasks_bounds_as_the_task_applies_them(
    random_field: gym.Env, make_env: Any, drive: Any
) -> None:
    scale = inspect.signature(AssistEnv).parameters["residual_scale"].default
    assert scale == ASSIST_RESIDUAL_SCALE  # the task's own bound
    driver = make_driver("oracle-assist")
    assert isinstance(driver, AssistOracle) and driver.label.startswith(PRIVILEGED)
    residuals = []

    class Residuals(Recording):
        def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
            action = super().act(observation, info)
            residuals.append(driver.residual.copy())
            return action

    recording = Residuals(driver)
    steps = _steps(drive(random_field, recording, 150, seed=SEED))
    assert recording.read == set(AssistOracle.reads)
    residuals_array = np.array(residuals)
    assert np.all(np.abs(residuals_array) <= 1.0)
    assert np.any(np.abs(residuals_array) > 0.01)  # it corrects the stack
    # replayed as the task's actions, its residuals drive the task's env along the same path
    task = make_env("CropNav-Assist-v0", intervention="place")
    replayed = iter(residuals)
    replay = drive(task, lambda observation, info: next(replayed), len(residuals), seed=SEED)
    for info, step in zip(replay.infos[1:], steps, strict=True):
        np.testing.assert_array_equal(info["applied_action"], step["action"])
        np.testing.assert_allclose(info["pose"], step["after"]["pose"], atol=1e-9)


# -- in the learned suite -----------------------------------------------------------------------


def test_each_tasks_oracle_is_in_the_learned_suite_paired_with_the_papers_stack() -> None:
    suite = {p.name: p for p in learned_protocols("agents")}
    tasks = {task.id for task in LEARNING_TASKS.values()}
    assert set(TASK_ORACLES) == tasks  # every task has its oracle
    for field in ("serpentine", "random"):
        for task in ("CropNav-Supervisor-v0", "CropNav-Assist-v0"):
            oracle = suite[f"{field}/{TASK_ORACLES[task].key}"]
            assert oracle.baselines == (f"{field}/cropnav",)
            assert oracle.env_id == suite[f"{field}/cropnav"].env_id
            assert oracle.title.startswith(f"{field}: privileged oracle")
    lanes = suite["lanes/oracle-row-follow"]
    assert lanes.baselines == ("lanes/row-follower",) and lanes.lane
    assert lanes.env_kwargs == lane_protocols([])[0].env_kwargs
    for name in ("oracle-supervisor", "oracle-assist"):
        assert name in STACK_DRIVERS  # the stack with one decision from the truth: --agent applies


def test_evaluate_runs_an_agents_own_protocols_and_never_an_oracle() -> None:
    suite = learned_protocols("agents")
    oracles = [p for p in suite if p.driver.startswith("oracle-")]
    assert oracles
    # a policy for a task runs the templates whose env is the task's: never an oracle's
    assert not any(p.env_id in LEARNING_TASKS for p in oracles)
    agents = {
        "ppo_supervisor": "CropNav-Supervisor-v0",
        "ppo_assist": "CropNav-Assist-v0",
        "ppo_row_follow": "CropNav-RowFollow-v0",
    }
    for agent, task in agents.items():
        own = driver_protocols(f"ppo:agents/{agent}", task, [])
        assert own and all(p.driver == f"ppo:agents/{agent}" for p in own), agent
