"""CropNav-Supervisor-v0: the stack runs inside and obeys the chosen mode; chosen as the
hand-built supervisor would, it drives exactly the baseline's trajectory."""

import math

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401
from cropnav_gym.envs.episode_info import INTERVENTION_REASONS
from cropnav_gym.envs.tasks.features import FEATURE_NAMES, MODES
from cropnav_gym.envs.tasks.stack_task import MODE_NAMES
from cropnav_gym.experiments.drivers import make_driver
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.supervisor import Mode, SupervisorConfig

IN_ROW, OUT_ROW, RECOVERY = (MODES.index(m) for m in (Mode.IN_ROW, Mode.OUT_ROW, Mode.RECOVERY))
FEATURE = {name: i for i, name in enumerate(FEATURE_NAMES)}
#: Traction so low that μ̂ falls under μ_failure: the supervisor keeps starting recoveries.
SLIPPERY = {"robot": {"mu_nominal": 0.12}}


def baseline(make_env, drive, seed, steps, scenario=None):
    """The stack with its own supervisor on the base env (carried back after an intervention,
    as the experiment's person does): its modes and true poses."""
    stack = make_driver("cropnav")
    run = drive(
        make_env(scenario=scenario),
        stack,
        steps,
        seed=seed,
        record=lambda env, stack: MODES.index(Mode(stack.agent.telemetry.mode)),
    )
    assert run.steps == steps and not run.done
    return run.records, [info["pose"] for info in run.infos[1:]], stack.recoveries


def make(scenario=None, **kwargs):
    return gym.make(
        "CropNav-Supervisor-v0",
        preset="default",
        scenario=scenario,
        intervention="place",
        **kwargs,
    )


@pytest.mark.parametrize(
    ("scenario", "seed", "needs"),
    [(None, 1, {IN_ROW, OUT_ROW}), (SLIPPERY, 0, {OUT_ROW, RECOVERY})],
    ids=["lane-entry", "recoveries"],
)
def test_hand_built_choices_reproduce_the_baseline_trajectory(
    scenario, seed, needs, make_env, drive
):
    modes, poses, recoveries = baseline(make_env, drive, seed, 400, scenario)
    assert needs <= set(modes)  # the stretch exercises the switches under test
    if RECOVERY in needs:
        assert recoveries >= 2
    env = make(scenario, decision_period=1)
    env.reset(seed=seed)
    for step, (mode, pose) in enumerate(zip(modes, poses, strict=True)):
        *_, info = env.step(mode)
        np.testing.assert_array_equal(info["pose"], pose, err_msg=f"step {step}")
        assert info["mode"] == mode
    assert info["recoveries"] == recoveries


def test_a_held_recovery_runs_once_then_the_in_row_verdict_decides():
    env = make(decision_period=1)
    env.reset(seed=0)
    for _ in range(30):  # 3 s towards the first lane
        env.step(OUT_ROW)
    *_, info = env.step(RECOVERY)
    assert MODE_NAMES[info["mode"]] == "recovery" and info["recoveries"] == 1
    x_start = info["pose"][0]
    steps = 1
    while MODE_NAMES[info["mode"]] == "recovery":
        *_, info = env.step(RECOVERY)
        steps += 1
        assert steps < 100  # the path was driven back, long before the 15 s timeout
    assert info["pose"][0] < x_start - 0.2  # it reversed along the way it came
    for _ in range(20):  # held on: no second recovery
        *_, info = env.step(RECOVERY)
        assert MODE_NAMES[info["mode"]] in ("in-row", "out-row") and info["recoveries"] == 1
    env.step(OUT_ROW)
    *_, info = env.step(RECOVERY)
    assert MODE_NAMES[info["mode"]] == "recovery" and info["recoveries"] == 2
    *_, info = env.step(IN_ROW)  # abandons the recovery
    assert MODE_NAMES[info["mode"]] == "in-row"


def test_a_held_recovery_times_out_as_the_supervisor_would():
    timeout = 1.0  # [s] shorter than any reverse drive (at least 0.4 m at 0.3 m/s)
    config = AgentConfig(supervisor=SupervisorConfig(recovery_timeout=timeout))
    env = make(decision_period=1, agent=config)
    env.reset(seed=0)
    for _ in range(30):
        env.step(OUT_ROW)
    modes = [MODE_NAMES[env.step(RECOVERY)[4]["mode"]] for _ in range(15)]
    steps = round(timeout / 0.1)
    assert modes[:steps] == ["recovery"] * steps
    assert "recovery" not in modes[steps:]


def test_a_decision_holds_for_its_control_steps_and_sums_their_rewards():
    env = make(decision_period=5)
    obs, info = env.reset(seed=3)
    assert env.unwrapped.decision_period == 5
    time, progress = info["time"], info["progress"]
    for _ in range(20):
        obs, reward, _, _, info = env.step(OUT_ROW)
        assert info["time"] == pytest.approx(time + 0.5)
        assert info["rewards"]["progress"] == pytest.approx(info["progress"] - progress)
        assert reward == pytest.approx(sum(info["rewards"].values()))
        time, progress = info["time"], info["progress"]
    assert progress > 4.0  # 10 s of driving along the waypoint path
    mode = obs[[FEATURE["mode_in_row"], FEATURE["mode_out_row"], FEATURE["mode_recovery"]]]
    np.testing.assert_array_equal(mode, [0.0, 1.0, 0.0])


def test_an_intervention_ends_the_episode_by_default():
    scenario = {**SLIPPERY, "intervention": {"stuck_window": 3.0}}
    env = gym.make("CropNav-Supervisor-v0", preset="default", scenario=scenario)
    env.reset(seed=0)
    for _ in range(40):
        *_, terminated, _, info = env.step(OUT_ROW)  # at 0.12 × the speed: stuck
        if terminated:
            break
    assert terminated and INTERVENTION_REASONS[info["intervention"]] == "stuck"
    assert info["rewards"]["intervention"] == pytest.approx(-20.0)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (3, "expected a mode index"),
        (-1, "expected a mode index"),
        (1.5, "expected a mode index"),
        ([0, 1], "expected a mode index"),
        (math.nan, "must be finite"),
        ("recovery", "got dtype <U8"),
        (True, "got dtype bool"),
        (1 + 0j, "got dtype complex128"),
    ],
)
def test_bad_actions_are_refused(bad, match):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action: .*{match}"):
        env.step(bad)


def test_numpy_integer_actions_are_accepted():
    env = make()
    env.reset(seed=0)
    for action in (np.int64(1), np.array(1), np.array([1]), 1.0):
        *_, info = env.step(action)
        assert MODE_NAMES[info["mode"]] == "out-row"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"decision_period": 0}, "decision_period"),
        ({"decision_period": 2.5}, "decision_period"),
        ({"decision_period": True}, "decision_period"),
        ({"agent": 42}, "agent"),
        ({"agent": AgentConfig(control_period=0.05)}, "agent.control_period"),
        ({"agent": AgentConfig(wheel_speed_max=1.0)}, "agent.wheel_speed_max"),
        ({"intervention": "teleport"}, "intervention"),
        ({"scenario": {"field": {"row_spacin": 0.7}}}, "row_spacin"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("CropNav-Supervisor-v0", **kwargs)


def test_the_agent_config_loads_from_yaml(tmp_path):
    path = tmp_path / "agent.yaml"
    path.write_text("failure:\n  mu_failure: 0.3\n")
    env = gym.make("CropNav-Supervisor-v0", agent=path)
    assert env.unwrapped.agent.config.failure.mu_failure == 0.3


def test_the_stack_is_built_once_and_reset_per_episode():
    env = make(decision_period=1)
    agent = env.unwrapped.agent
    env.reset(seed=0)
    for _ in range(40):
        env.step(RECOVERY)
    assert agent.supervisor.recoveries == 1
    obs, info = env.reset(seed=0)
    assert env.unwrapped.agent is agent
    assert agent.supervisor.recoveries == 0 and MODE_NAMES[info["mode"]] == "out-row"
    assert obs[FEATURE["mode_out_row"]] == 1.0 and obs[FEATURE["time_in_mode"]] == 0.0


def test_the_mode_hook_refuses_what_is_not_a_mode():
    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=0)
    agent = CropNavAgent()
    agent.reset(info)
    with pytest.raises(ValueError, match="mode"):
        agent.act(obs, mode="in-row")
