"""CropNavAgent in closed loop on the env: it drives missions from observations alone."""

import dataclasses
import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401
from cropnav_gym.config import ConfigError, load_yaml, to_dict
from cropnav_gym.geometry import LidarGeometry
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.model import Horizon
from cropnav_gym.stack.reference import hold_reference

ROOT = Path(__file__).resolve().parents[2]


def run(drive, agent: CropNavAgent, seed: int, env_id: str = "CropNav-v0") -> dict:
    """The agent's episode on ``seed`` (its history recorded): the last info, with the lateral
    RMS of the lane offset in the rows' middle stretch."""
    env = gym.make(env_id)
    agent.record_history = True
    episode = drive(env, agent, seed=seed)
    env.close()
    for action in episode.actions:
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    offsets = [
        info["lane_offset"]
        for info in episode.infos[1:]
        if info["in_row"] and 8.0 < info["pose"][0] < 32.0
    ]
    return {**episode.info, "lateral_rms": float(np.sqrt(np.mean(np.square(offsets))))}


def lanes_have_a_row_beside_everywhere(seed: int, env_id: str = "CropNav-v0") -> bool:
    """Whether no lane of the seed's mission has a stretch where both of its rows have a gap
    of over 1 m at once: there the LiDAR sees no row to follow (a hard case of its own)."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    field, lanes = env.unwrapped.field, env.unwrapped.mission.lanes
    env.close()
    first_rows = []  # global index of each lane's right row, plots in order
    row = 0
    for plot in field.plots:
        first_rows += range(row, row + plot.n_rows - 1)
        row += plot.n_rows
    for lane in lanes:
        gaps = []
        for r in (first_rows[lane], first_rows[lane] + 1):
            xs = np.sort(field.centres[field.row_ids == r, 0])
            wide = np.flatnonzero(np.diff(xs) > 1.0)
            gaps.append([(xs[i], xs[i + 1]) for i in wide])
        if any(a0 < b1 and b0 < a1 for a0, a1 in gaps[0] for b0, b1 in gaps[1]):
            return False
    return True


def leaves(data: dict) -> int:
    """How many values nested mappings hold (a config's settings)."""
    return sum(leaves(value) if isinstance(value, dict) else 1 for value in data.values())


#: The first seed from 1 whose mission has a row beside the robot everywhere (the rule).
FULL_RUN_SEED = next(seed for seed in range(1, 50) if lanes_have_a_row_beside_everywhere(seed))


@pytest.fixture(scope="module")
def full_run(drive) -> tuple[CropNavAgent, dict]:
    agent = CropNavAgent()
    return agent, run(drive, agent, seed=FULL_RUN_SEED)


def test_completes_a_mission_from_observations(full_run):
    agent, info = full_run
    assert info["is_success"]
    # (the plant slips and yaws off Eq. (1), the stack's model: a brush with a stalk happens)
    assert info["interventions"] == 0 and info["contacts"] <= 2
    assert agent.restarts == 0  # no fix or compass reading was taken for a relocation
    assert info["lateral_rms"] < 0.03  # row following keeps to the lane centre
    modes = {t.mode for t in agent.history}
    assert modes == {"in-row", "out-row"}
    # the MHE found the compass offset and the traction. In closed loop the offset estimate
    # wanders with the drive: over the second half of seeds 1-6, medians 0.6-3.2 deg (with either
    # MPC solver: the episodes part after ~120 steps, see benchmarks/stack_speed.py); the MHE's
    # own test holds 2 deg in the open headland on the oracle's drive (tests/stack/test_mhe.py)
    errors = [abs(np.degrees(t.heading_offset - info["compass_offset"])) for t in agent.history]
    assert np.median(errors[len(errors) // 2 :]) < 3.5
    last = agent.history[-1]
    assert last.mu == pytest.approx(info["mu"], abs=0.1)


def test_telemetry_reports_solvers_and_times(full_run):
    agent, _ = full_run
    history = agent.history
    assert {t.mpc_solver for t in history} <= {"condensed", "condensed-cold", "previous", "stop"}
    assert sum(t.mpc_solver == "condensed" for t in history) > 0.99 * len(history)
    # the primary's verdict: converged on the steps it was used, a reason on the others
    statuses = {t.mpc_status for t in history if t.mpc_solver == "condensed"}
    assert statuses == {"converged"}
    assert all(
        t.mpc_status not in ("", "converged") for t in history if t.mpc_solver != "condensed"
    )
    mhe_steps = [t for t in history if t.mhe_solver]
    assert len(mhe_steps) == pytest.approx(len(history) / 2, rel=0.05)  # 5 Hz of 10 Hz
    assert all(t.reference.shape == (21, 3) for t in history[:5])
    assert all(abs(w) <= 1.2 + 1e-9 for t in history for w in t.wheels)


def test_gnss_only_drifts_under_the_canopy_and_collides(full_run, drive):
    _, full = full_run
    agent = CropNavAgent(AgentConfig().ablation("gnss_only"))
    info = run(drive, agent, seed=FULL_RUN_SEED)
    assert {t.mode for t in agent.history} <= {"out-row", "recovery"}
    # the multipath bias pushes it off the lane centre and into the plants (paper Fig. 5)
    assert info["lateral_rms"] > 5 * full["lateral_rms"]
    assert info["contacts"] > 10


def test_sb3_evaluate_policy_accepts_the_agent():
    from stable_baselines3.common import evaluation, vec_env

    env = vec_env.DummyVecEnv([lambda: gym.make("CropNav-v0")])
    env.seed(2)
    mean_reward, _ = evaluation.evaluate_policy(CropNavAgent(), env, n_eval_episodes=1)
    # progress along the ≈ 95 m mission (+50 on completion, −0.5 per plant contact)
    assert mean_reward > 90.0


def test_config_file_and_ablations(tmp_path):
    # the shipped file is a sparse override that sets the defaults themselves
    path = ROOT / "agents" / "cropnav.yaml"
    config = AgentConfig.from_yaml(path)
    assert config == AgentConfig()
    assert 0 < leaves(load_yaml(path)) < leaves(to_dict(AgentConfig()))
    # a value changed in a copy changes the config; the keys it leaves out keep the defaults
    copy = tmp_path / "copy.yaml"
    copy.write_text(path.read_text().replace("mu_floor: 0.5", "mu_floor: 0.6"))
    assert AgentConfig.from_yaml(copy).mpc == dataclasses.replace(config.mpc, mu_floor=0.6)
    assert not config.ablation("no_recovery").supervisor.recovery
    assert not config.ablation("gnss_only").supervisor.row_following
    with pytest.raises(ValueError, match="ablation"):
        config.ablation("no_brakes")


def test_bad_config_keys_are_named(tmp_path):
    path = tmp_path / "agent.yaml"
    path.write_text("failure:\n  mu_failur: 0.3\n")
    with pytest.raises(ConfigError, match=r"agent\.failure\.mu_failur"):
        AgentConfig.from_yaml(path)


@pytest.mark.parametrize(
    ("text", "named", "where"),
    [
        ("control_mu_min: 0.5\n", "agent.control_mu_min", "mpc.mu_floor"),
        ("control_nu_min: 0.3\n", "agent.control_nu_min", "mpc.nu_floor"),
        ("mpc:\n  track_width: 0.27\n", "agent.mpc.track_width", "moved to track_width"),
        ("mpc:\n  wheel_speed_max: 1.2\n", "agent.mpc.wheel_speed_max", "wheel_speed_max"),
        ("reference:\n  horizon: 20\n", "agent.reference.horizon", "mpc.horizon"),
        ("reference:\n  dt: 0.1\n", "agent.reference.dt", "mpc.dt"),
        ("lidar:\n  noise_std: 0.01\n", "agent.lidar.noise_std", "scenario's sensors.lidar"),
    ],
)
def test_a_moved_key_is_named_with_its_new_place(tmp_path, text, named, where):
    # a stack YAML written before each parameter had one owner fails loudly, never silently
    path = tmp_path / "old.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(named)) as raised:
        AgentConfig.from_yaml(path)
    assert where in str(raised.value)


def test_the_stack_takes_a_lidar_geometry_not_a_sensor_spec():
    from cropnav_gym.sensors.lidar import LidarSpec

    spec = LidarSpec(n_beams=541, noise_std=0.05)
    with pytest.raises(ValueError, match="LidarGeometry"):
        AgentConfig(lidar=spec)
    config = AgentConfig(lidar=spec.geometry)
    assert config.lidar == LidarGeometry(n_beams=541)
    assert CropNavAgent(config).gate.lidar.angles.shape == (541,)


def test_one_owner_feeds_the_mpc_and_the_references():
    config = AgentConfig(
        track_width=0.3,
        wheel_speed_max=1.0,
        mpc=dataclasses.replace(AgentConfig().mpc, horizon=12, dt=0.2),
    )
    agent = CropNavAgent(config)
    assert agent.controller.skid.track_width == 0.3 and agent.skid.track_width == 0.3
    assert agent.controller.wheel_speed_max == 1.0
    assert agent.horizon == Horizon(12, 0.2) == agent.recovery.horizon
    reference = hold_reference((0.0, 0.0, 0.0), agent.horizon)
    assert reference.states.shape == (13, 3)


def test_render_overlay_shows_mode_and_reference(full_run):
    agent, _ = full_run
    overlay = agent.render_overlay()
    assert overlay["mode"] in {"in-row", "out-row", "recovery"}
    assert overlay["reference"].shape == (21, 2)
    assert CropNavAgent().render_overlay() == {"mode": None, "reference": None}


@pytest.mark.slow
def test_completes_the_serpentine_mission(drive):
    info = run(drive, CropNavAgent(AgentConfig()), seed=0, env_id="CropNav-Serpentine-v0")
    assert info["is_success"]
    assert info["distance"] == pytest.approx(580.0, abs=15.0)


def test_in_narrow_rows_the_failure_detector_starts_recoveries(make_env, drive):
    """The robot, 10 cm from the stalks on each side (envs/narrow_rows.yaml), runs into the
    rows; the failure detector on μ̂ sees it stopped and the supervisor reverses along the
    recorded path. Without the recovery (the ablation) none starts. Whether recovering saves
    interventions is Table I's and the stress suite's question, over seeds: on one seed it
    goes either way (seed 0, measured: 26 interventions with the recovery, 19 without)."""
    scenario = load_yaml(ROOT / "envs" / "narrow_rows.yaml")
    for ablation, recovers in (("full", True), ("no_recovery", False)):
        agent = CropNavAgent(AgentConfig().ablation(ablation))
        env = make_env("CropNav-Serpentine-v0", scenario=scenario)
        info = drive(env, agent, 3000, seed=0).info
        assert info["interventions"] > 0  # it does run into the rows
        assert (agent.supervisor.recoveries > 0) is recovers


def test_the_stack_never_imports_the_env_or_gymnasium():
    import subprocess
    import sys

    code = (
        "import sys, importlib\n"
        "for name in ['model', 'estimation.mhe', 'estimation.ekf', 'perception.rows',\n"
        "             'perception.inrow', 'failure', 'supervisor', 'reference',\n"
        "             'control.mpc', 'gates', 'agent']:\n"
        "    importlib.import_module('cropnav_gym.stack.' + name)\n"
        "bad = [m for m in sys.modules if m.startswith(('cropnav_gym.envs', 'gymnasium'))]\n"
        "print(bad)\n"
    )
    # importing cropnav_gym registers the ids (and so imports gymnasium): block that package
    # __init__ by importing the stack through its own path only
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, types; sys.modules['cropnav_gym'] = "
            "types.ModuleType('cropnav_gym'); import importlib.util, pathlib; "
            f"sys.modules['cropnav_gym'].__path__ = [{str(ROOT / 'cropnav_gym')!r}]\n" + code,
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert result.stdout.strip() == "[]", result.stdout


@pytest.mark.parametrize("told", [True, False])
@pytest.mark.parametrize(("dx", "turn"), [(0.0, math.pi / 2), (3.0, 0.0)])
def test_a_carried_robot_restarts_its_estimators(dx, turn, told):
    # canopy_height 0: the headland is open sky, so the new fixes are RTK
    env = gym.make("CropNav-v0", scenario={"field": {"canopy_height": 0.0}})
    obs, info = env.reset(seed=0)
    # told: the protocol's person restarts it (the default); else its own detector notices
    agent = CropNavAgent(AgentConfig(relocation_detector=not told))
    agent.reset(info)
    for _ in range(15):  # 1.5 s of the approach, in the headland
        obs, *_, info = env.step(agent.predict(obs)[0])
    x, y, theta = info["pose"]
    # the person carries it 3 m along the path (not off it: that would be "lost") or turns it
    env.unwrapped.world.place((x + dx, y, theta + turn))
    if told:
        agent.carried()
    restarted_after = None
    heading_errors = []
    for step in range(30):
        obs, *_, info = env.step(agent.predict(obs)[0])
        if agent.restarts and restarted_after is None:
            restarted_after = step
        etheta = agent.telemetry.pose[2]
        heading_errors.append(abs(math.remainder(etheta - info["pose"][2], 2 * math.pi)))
    assert agent.restarts == 1
    # told, it restarts at the next fix (5 Hz); the detector waits for a second far fix or
    # compass reading (0.2 s later): one bad reading is not a jump
    assert restarted_after <= (2 if told else 4)
    x, y, theta = info["pose"]
    ex, ey, etheta = agent.telemetry.pose
    assert math.hypot(ex - x, ey - y) < 0.3
    # the heading estimate wanders by a few hundredths of a radian as the MHE's window
    # refills after the carry: its level over the last second, not one reading of it
    assert np.mean(heading_errors[-10:]) < 0.1


def test_without_the_detector_or_a_person_the_stack_does_not_restart():
    env = gym.make("CropNav-v0", scenario={"field": {"canopy_height": 0.0}})
    obs, info = env.reset(seed=0)
    agent = CropNavAgent()
    agent.reset(info)
    for _ in range(15):
        obs, *_, info = env.step(agent.predict(obs)[0])
    x, y, theta = info["pose"]
    env.unwrapped.world.place((x, y, theta + math.pi / 2))
    for _ in range(10):
        obs, *_, info = env.step(agent.predict(obs)[0])
    assert agent.restarts == 0


def test_in_row_is_the_classifiers_verdict_unless_a_gate_is_configured():
    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=3)
    paper, gated = CropNavAgent(), CropNavAgent(AgentConfig().engineered())
    for agent in (paper, gated):
        agent.reset(info)
        agent.record_history = True
    for _ in range(400):
        action = paper.predict(obs)[0]
        gated.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    # the paper's stack is in-row exactly when its classifier says so (no recovery ran here)
    steps = [t for t in paper.history if t.mode != "recovery"]
    assert steps and all((t.mode == "in-row") == t.in_row for t in steps)
    # the gated one leaves the row whenever its lane filter has gone without a fit too long
    assert all(not (t.mode == "in-row" and abs(t.phi) >= 0.6) for t in gated.history)


def test_the_detector_takes_one_reversed_compass_reading_for_no_jump():
    env = gym.make("CropNav-v0", scenario={"field": {"canopy_height": 0.0}})
    obs, info = env.reset(seed=0)
    agent = CropNavAgent(AgentConfig(relocation_detector=True))
    agent.reset(info)
    reversed_once = False
    for _ in range(40):
        fresh = obs["gnss"][4] < 0.05 and obs["gnss"][3] > 0
        if fresh and not reversed_once and agent.telemetry is not None:
            obs["compass"][0] = math.remainder(float(obs["compass"][0]) + math.pi, 2 * math.pi)
            reversed_once = True
        obs, *_, info = env.step(agent.predict(obs)[0])
    assert reversed_once and agent.restarts == 0
    assert abs(math.remainder(agent.telemetry.pose[2] - info["pose"][2], 2 * math.pi)) < 0.1


def test_each_step_runs_the_pipeline_and_its_stages_build_the_telemetry(monkeypatch):
    """estimate → perceive → supervise → reference → control, each a frozen result."""
    from cropnav_gym.stack.reference import Reference
    from cropnav_gym.stack.supervisor import Mode
    from cropnav_gym.stack.telemetry import Control, Perception, StateEstimate, Supervision

    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=0)
    agent = CropNavAgent()
    agent.reset(info)
    stages: list[tuple[str, object]] = []
    # the estimate and the perception are the components' own, the rest the agent's private
    # stages: white-box, as the order of the stages is what this test is about
    pipeline = (
        ("_estimate", agent.localiser, "estimate"),
        ("_perceive", agent.perception, "perceive"),
        ("_supervise", agent, "_supervise"),
        ("_reference", agent, "_reference"),
        ("_control", agent, "_control"),
    )
    for name, owner, method in pipeline:
        real = getattr(owner, method)

        def recorded(*args, name=name, real=real):
            result = real(*args)
            stages.append((name, result))
            return result

        monkeypatch.setattr(owner, method, recorded)
    for _ in range(3):
        stages.clear()
        action = agent.act(obs, mode=Mode.IN_ROW)
        obs, *_ = env.step(action)
    names = [name for name, _ in stages]
    assert names == ["_estimate", "_perceive", "_supervise", "_reference", "_control"]
    results = dict(stages)
    types = (StateEstimate, Perception, Supervision, Reference, Control)
    for result, kind in zip(results.values(), types, strict=True):
        assert isinstance(result, kind) and dataclasses.is_dataclass(result)
        with pytest.raises(dataclasses.FrozenInstanceError):
            result.__setattr__(dataclasses.fields(result)[0].name, None)
    estimate, perception = results["_estimate"], results["_perceive"]
    supervision, control = results["_supervise"], results["_control"]
    telemetry = agent.telemetry
    # the request went through the supervisor, which now holds the mode
    assert supervision.mode is Mode.IN_ROW is agent.supervisor.mode
    assert telemetry.mode == "in-row" and telemetry.pose == estimate.pose
    assert (telemetry.mu, telemetry.nu) == (estimate.mu, estimate.nu)
    assert telemetry.inrow_count == perception.classifier.count
    assert telemetry.d_lane == perception.lane.d_lane
    assert telemetry.reference is results["_reference"].states
    assert telemetry.wheels == control.wheels and telemetry.mpc_solver == control.mpc_solver
    np.testing.assert_array_equal(action, control.action)


def test_the_telemetry_keeps_its_fields():
    from cropnav_gym.stack.telemetry import Telemetry

    assert [field.name for field in dataclasses.fields(Telemetry)] == [
        "mode", "pose", "mu", "nu", "heading_offset", "d_lane", "phi", "lane_valid", "in_row",
        "inrow_count", "failure", "mhe_solver", "mhe_time", "mpc_solver", "mpc_time",
        "reference", "wheels", "rejected", "mpc_status",
    ]  # fmt: skip


def test_a_step_is_sense_then_decide_and_each_half_runs_once():
    """act is sense (the stages the mode does not change) then decide: two agents, one stepped
    by act and one by the halves, take the same actions; what sense returns is what the step's
    telemetry then reports; the halves refuse to run out of turn."""
    from cropnav_gym.stack.agent import Sensing
    from cropnav_gym.stack.supervisor import Mode

    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=3)
    whole, halves = CropNavAgent(), CropNavAgent()
    whole.reset(info)
    halves.reset(info)
    with pytest.raises(RuntimeError, match="decide: no sensed step"):
        halves.decide()
    for step in range(30):
        mode = Mode.IN_ROW if step >= 10 else None
        expected = whole.act(obs, mode)
        sensing = halves.sense(obs)
        assert isinstance(sensing, Sensing)
        with pytest.raises(RuntimeError, match="sense: the last sensed step is not decided"):
            halves.sense(obs)
        with pytest.raises(ValueError, match="mode: expected a Mode or None"):
            halves.decide("in-row")  # refused before anything runs: the step still waits
        action = halves.decide(mode)
        np.testing.assert_array_equal(action, expected, err_msg=f"step {step}")
        telemetry = halves.telemetry
        assert telemetry.pose == sensing.estimate.pose and telemetry.failure == sensing.failure
        assert telemetry.in_row == sensing.perception.classifier.in_row
        assert (telemetry.mode, telemetry.wheels) == (whole.telemetry.mode, whole.telemetry.wheels)
        obs, *_ = env.step(action)
    assert halves.supervisor.mode is Mode.IN_ROW
    env.close()


def test_the_telemetry_is_built_once_per_step_when_read():
    env = gym.make("CropNav-v0")
    obs, info = env.reset(seed=3)
    agent = CropNavAgent()
    agent.reset(info)
    assert agent.telemetry is None
    before = agent.rejected
    obs["lidar"][:2] = math.nan
    action, _ = agent.predict(obs)
    first = agent.telemetry
    assert first is agent.telemetry  # built once, then kept
    assert first.rejected["lidar"] == 2 == agent.rejected["lidar"] - before["lidar"]
    assert first.wheels == pytest.approx(tuple(action * agent.config.wheel_speed_max), rel=1e-6)
    obs, *_ = env.step(action)
    agent.predict(obs)
    assert agent.telemetry is not first and agent.telemetry.rejected["lidar"] == 0
    agent.reset(info)
    assert agent.telemetry is None
    env.close()
