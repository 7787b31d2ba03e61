"""CropNav-Supervisor-v1: the features are what the stack sensed from the newest observation, its
clocks run on simulated time, and the cropnav-hold rule written on them alone takes that
baseline's modes step for step."""

import itertools
import math
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401
from cropnav_gym.envs.tasks import LEARNING_TASKS, features
from cropnav_gym.envs.tasks.features import (
    FEATURE_NAMES,
    MODES,
    SENSED_FEATURE_NAMES,
    FeatureScales,
)
from cropnav_gym.envs.tasks.stack_task import MODE_NAMES
from cropnav_gym.envs.tasks.supervisor_rules import HoldRule
from cropnav_gym.experiments.drivers import INROW_HOLD, make_driver
from cropnav_gym.stack.supervisor import Mode

V1 = "CropNav-Supervisor-v1"
FEATURE = {name: i for i, name in enumerate(SENSED_FEATURE_NAMES)}
IN_ROW, OUT_ROW = MODES.index(Mode.IN_ROW), MODES.index(Mode.OUT_ROW)
#: Traction so low that μ̂ falls under μ_failure: recoveries one after another.
SLIPPERY = {"robot": {"mu_nominal": 0.12}}
#: The stack's features, which v0 takes from its last control step and v1 from the newest
#: observation (the GNSS and waypoint features mix both in v0, the mode is the last step's).
SENSED = FEATURE_NAMES[: FEATURE_NAMES.index("failure") + 1]


def test_v1_is_a_learning_task_beside_v0():
    spec = gym.spec(V1)
    assert spec.entry_point == "cropnav_gym.envs.tasks.supervisor_v1:SupervisorV1Env"
    assert spec.max_episode_steps == gym.spec("CropNav-Supervisor-v0").max_episode_steps
    task = LEARNING_TASKS[V1]
    assert task.decision_steps == LEARNING_TASKS["CropNav-Supervisor-v0"].decision_steps == 5
    env = gym.make(V1)
    try:
        assert env.observation_space.shape == (len(SENSED_FEATURE_NAMES),) == (21,)
        assert env.action_space == gym.make("CropNav-Supervisor-v0").action_space
    finally:
        env.close()
    assert SENSED_FEATURE_NAMES[: len(FEATURE_NAMES)] == FEATURE_NAMES  # v0's, then the new


def test_every_feature_is_in_the_features_table_and_v1_names_its_history():
    doc = features.__doc__
    for name in SENSED_FEATURE_NAMES:
        assert f"``{name}``" in doc, name
    from cropnav_gym.envs.tasks.supervisor_v1 import SupervisorV1Env

    assert "## Version History" in SupervisorV1Env.__doc__
    assert "- v0:" in SupervisorV1Env.__doc__ and "- v1:" in SupervisorV1Env.__doc__


@pytest.fixture(scope="module")
def held_drive():
    """v1 under the hold rule, one decision per 0.5 s, on CropNav-v0's field: the approach,
    the first lane and the headland turn (the in-row verdict said, then lost)."""
    env = gym.make(V1, preset="default", intervention="place")
    rule = HoldRule()
    obs, info = env.reset(seed=1)
    records = [(obs, info)]
    for _ in range(200):
        obs, _, terminated, _, info = env.step(rule.predict(obs)[0])
        records.append((obs, info))
        assert not terminated
    env.close()
    return records


def test_features_are_finite_and_in_their_box(held_drive):
    for obs, _ in held_drive:
        assert obs.dtype == np.float32 and obs.shape == (21,)
        assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= 1.0)
        one_hot = obs[[FEATURE["mode_in_row"], FEATURE["mode_out_row"], FEATURE["mode_recovery"]]]
        assert one_hot.sum() == 1.0
        assert obs[FEATURE["mu_min"]] <= obs[FEATURE["mu"]]


def test_time_since_in_row_runs_on_the_simulated_clock(held_drive):
    """Out of the rows the clock grows by the decision's 0.5 s (5 control steps of 0.1 s) per
    decision, whatever the mode requested; an in-row verdict sets it to 0. The supervisor's own
    clock of the hold stands still meanwhile: every mode here is requested."""
    scale = FeatureScales().time_since_in_row
    clock = [float(obs[FEATURE["time_since_in_row"]]) * scale for obs, _ in held_drive]
    assert clock[0] == 5.0  # before any in-row verdict: saturated
    grew = 0
    for before, after in itertools.pairwise(clock):
        if after >= 5.0:
            continue  # saturated
        # a multiple of the control period: the verdict may have said in-row within the decision
        assert after / 0.1 == pytest.approx(round(after / 0.1), abs=1e-4)
        if after == pytest.approx(before + 0.5, abs=1e-5):
            grew += 1
        else:
            assert after < 0.5 - 1e-5, (before, after)
    assert grew >= 3  # the headland: the row is gone for seconds
    assert clock.count(0.0) > 50  # the first lane: the verdict says in-row
    held = [
        (obs, info)
        for obs, info in held_drive
        if MODE_NAMES[info["mode"]] == "in-row" and obs[FEATURE["time_since_in_row"]] > 0
    ]
    assert held  # the mode held in-row while the row was out of sight


def test_the_same_actions_drive_the_same_episode_as_v0_sensed_one_step_later():
    """v1 changes what the agent sees, not the episode: v0 and v1 under the same actions give
    the same poses, rewards and modes; v0's stack features lag one control step behind v1's.
    v1's μ̂ minimum and trend are over the last 2 s: 20 control steps, this one included."""
    actions = [OUT_ROW] * 40 + [IN_ROW] * 80 + [OUT_ROW] * 40
    envs = [
        gym.make(env_id, preset="default", intervention="place", decision_period=1)
        for env_id in ("CropNav-Supervisor-v0", V1)
    ]
    sensed = [FEATURE[name] for name in SENSED]
    try:
        envs[0].reset(seed=1)
        new, _ = envs[1].reset(seed=1)
        lagging, mu = 0, [float(new[FEATURE["mu"]])]
        for step, action in enumerate(actions):
            old_next, reward0, *_, info0 = envs[0].step(action)
            new_next, reward1, *_, info1 = envs[1].step(action)
            np.testing.assert_array_equal(info0["pose"], info1["pose"], err_msg=f"step {step}")
            assert (reward0, info0["mode"]) == (reward1, info1["mode"])
            # v0's features after this step are what v1 saw before it
            np.testing.assert_array_equal(old_next[sensed], new[sensed], err_msg=f"step {step}")
            lagging += not np.array_equal(old_next[sensed], new_next[sensed])
            new = new_next
            mu.append(float(new[FEATURE["mu"]]))
            window = mu[-20:]
            assert new[FEATURE["mu_min"]] == pytest.approx(min(window), abs=1e-6)
            assert new[FEATURE["mu_trend"]] == pytest.approx(window[-1] - window[0], abs=1e-6)
        assert lagging > 20  # the lag is seen: the features change from step to step
        assert max(mu) - min(mu) > 0.05  # μ̂ moved: the window is not trivially flat
    finally:
        for env in envs:
            env.close()


# -- the cropnav-hold rule on the features ------------------------------------------------------


def hold_baseline(env_id, seed, steps, scenario):
    """The cropnav-hold driver on the base env (a person carries it back after an
    intervention): per step its mode, wheel speeds, true pose and in-row verdict."""
    env = gym.make(env_id, intervention="place", scenario=scenario)
    driver = make_driver("cropnav-hold")
    obs, info = env.reset(seed=seed)
    driver.reset(info)
    steps_taken = []
    try:
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(driver.act(obs, info))
            telemetry = driver.agent.telemetry
            steps_taken.append((telemetry.mode, telemetry.wheels, info["pose"], telemetry.in_row))
            if terminated or truncated:
                break
    finally:
        env.close()
    return steps_taken


@pytest.mark.parametrize(
    ("env_id", "preset", "scenario", "seed", "steps", "needs"),
    [
        ("CropNav-RandomField-v0", "random_field", None, 1_000_001, 1000, "hold"),
        ("CropNav-RandomField-v0", "random_field", None, 1_000_003, 1000, "recovery"),
        ("CropNav-v0", "default", SLIPPERY, 0, 400, "recoveries"),
    ],
    ids=["eval-1000001-holds", "eval-1000003-recovery", "slippery-recoveries"],
)
def test_the_hold_rule_on_the_features_drives_the_cropnav_hold_baseline_bit_for_bit(
    env_id, preset, scenario, seed, steps, needs
):
    baseline = hold_baseline(env_id, seed, steps, scenario)
    held = sum(mode == "in-row" and not in_row for mode, _, _, in_row in baseline)
    recovering = [mode == "recovery" for mode, *_ in baseline]
    # the stretch exercises the rule: the hold, a recovery, recoveries one after another
    if needs == "hold":
        assert held >= 10 and len(baseline) == steps
    else:
        starts = sum(now and not before for before, now in itertools.pairwise([False, *recovering]))
        assert starts >= (1 if needs == "recovery" else 3)
    env = gym.make(V1, preset=preset, scenario=scenario, intervention="place", decision_period=1)
    rule = HoldRule()
    try:
        obs, _ = env.reset(seed=seed)
        for step, (mode, wheels, pose, _) in enumerate(baseline):
            obs, *_, info = env.step(rule.predict(obs)[0])
            telemetry = env.unwrapped.agent.telemetry
            assert telemetry.mode == mode, f"step {step}"
            assert telemetry.wheels == wheels, f"step {step}"  # the same actions, exactly
            np.testing.assert_array_equal(info["pose"], pose, err_msg=f"step {step}")
    finally:
        env.close()


def test_the_hold_rule_is_the_drivers_and_reads_one_observation_or_a_batch():
    rule = HoldRule()
    assert rule.hold == INROW_HOLD
    out_row = np.zeros(len(SENSED_FEATURE_NAMES), np.float32)
    out_row[FEATURE["mode_out_row"]] = 1.0
    out_row[FEATURE["time_since_in_row"]] = 1.0
    in_row = out_row.copy()
    in_row[[FEATURE["mode_out_row"], FEATURE["mode_in_row"]]] = 0.0, 1.0
    in_row[FEATURE["time_since_in_row"]] = 1.4 / 5.0  # out of sight for 1.4 s: still held
    lost = in_row.copy()
    lost[FEATURE["time_since_in_row"]] = 1.5 / 5.0  # 1.5 s: the hold is over
    failing = in_row.copy()
    failing[FEATURE["failure"]] = 1.0
    batch = np.stack([out_row, in_row, lost, failing])
    actions, state = rule.predict(batch)
    assert state is None
    assert [MODES[a] for a in actions] == [Mode.OUT_ROW, Mode.IN_ROW, Mode.OUT_ROW, Mode.RECOVERY]
    assert int(rule.predict(in_row)[0]) == IN_ROW
    with pytest.raises(ValueError, match=r"features: expected shape \(21,\)"):
        rule.mode(np.zeros(17))
    assert math.isclose(HoldRule(hold=1.0).hold, 1.0)
    assert MODES[HoldRule(hold=1.0).predict(in_row)[0]] is Mode.OUT_ROW


def test_v1_agents_join_the_learned_suite_beside_v0_with_one_oracle(tmp_path):
    from cropnav_gym.experiments.protocols import learned_protocols

    committed = Path(__file__).resolve().parents[2] / "agents" / "ppo_supervisor"
    shutil.copytree(committed, tmp_path / "ppo_supervisor")
    # a folder the suite reads as a v1 agent (its config's id; the suite does not run it here)
    v1 = tmp_path / "ppo_v1"
    shutil.copytree(committed, v1)
    config = (v1 / "config.yml").read_text(encoding="utf-8")
    (v1 / "config.yml").write_text(config.replace("CropNav-Supervisor-v0:", f"{V1}:", 1))
    suite = {p.name: p for p in learned_protocols(tmp_path)}
    for field in ("serpentine", "random"):
        assert suite[f"{field}/ppo_v1"].env_id == V1
        assert suite[f"{field}/ppo_v1"].baselines == (f"{field}/cropnav", f"{field}/cropnav-hold")
        assert suite[f"{field}/ppo_supervisor"].env_id == "CropNav-Supervisor-v0"
    names = [p.name for p in learned_protocols(tmp_path)]
    assert len(names) == len(set(names))  # the oracle both versions share runs once per field
    assert {"serpentine/oracle-supervisor", "random/oracle-supervisor"} <= set(names)
