"""The stack's seams: each component the agent takes can be swapped, and the agent uses it.

Every test drives CropNav-v0 (seed 0) a few dozen steps with one component replaced by a trivial
one and checks what only that component could have caused, against the default stack on the
same steps (which behaves otherwise).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.readings import GnssField
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.components import (
    ControllerComponent,
    LocalisationComponent,
    PerceptionComponent,
    SupervisorComponent,
)
from cropnav_gym.stack.control.mpc import Mpc, MpcSolution
from cropnav_gym.stack.gates import Readings
from cropnav_gym.stack.localisation import Localiser
from cropnav_gym.stack.perception.inrow import InRowResult
from cropnav_gym.stack.perception.rows import LaneEstimate
from cropnav_gym.stack.perception.stage import LidarRowPerception
from cropnav_gym.stack.supervisor import Mode, Supervisor
from cropnav_gym.stack.telemetry import Perception, StateEstimate

#: [steps] the default stack enters the row at step 73 of seed 0 (out-row before)
ROW_ENTRY = 73


def run(drive, agent: CropNavAgent, steps: int) -> tuple[list[str | None], list[np.ndarray]]:
    """The agent on CropNav-v0, seed 0: each step's mode (None before it moved) and action."""
    env = gym.make("CropNav-v0")
    episode = drive(
        env,
        agent,
        steps,
        seed=0,
        record=lambda env, agent: None if agent.telemetry is None else agent.telemetry.mode,
    )
    env.close()
    assert episode.steps == steps and not episode.done
    return episode.records, episode.actions


class NoRows:
    """A row perception that never sees a row: the lane centred, the classifier's count 0."""

    def __init__(self) -> None:
        self.calls = 0
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def perceive(
        self, readings: Readings, estimate: StateEstimate, command: tuple[float, float]
    ) -> Perception:
        self.calls += 1
        lane = LaneEstimate(
            d_lane=0.0, phi=0.0, d_lane_std=1.0, phi_std=1.0, left=None, right=None, n_roi=0,
            rotation=0.0, updated=False, tracking=False,
        )  # fmt: skip
        return Perception(lane=lane, classifier=InRowResult(in_row=False, count=0), in_row=False)


class FixedCommand:
    """A controller that always commands the same wheel speeds."""

    wheels = (0.3, 0.6)  # [m/s]

    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def solve(
        self,
        state: np.ndarray,
        ref_states: np.ndarray,
        ref_inputs: np.ndarray,
        mu_hat: float,
        nu_hat: float,
    ) -> MpcSolution:
        return MpcSolution(0.45, 1.1, self.wheels, np.zeros_like(ref_states), "fixed", 0.0, "fixed")


class AlwaysInRow:
    """A supervisor whose decision is in-row, whatever the verdicts."""

    def __init__(self) -> None:
        self.in_row_verdicts: list[bool] = []
        self.mode = Mode.OUT_ROW
        self.time_in_mode = 0.0
        self.recoveries = 0

    def reset(self) -> None:
        self.mode = Mode.OUT_ROW

    def restart(self) -> None:
        self.mode = Mode.OUT_ROW

    def update(
        self,
        failure: bool,
        in_row: bool,
        recovery_finished: bool,
        dt: float,
        requested: Mode | None = None,
    ) -> Mode:
        self.in_row_verdicts.append(in_row)
        self.mode = Mode.IN_ROW
        return self.mode


class FixOnly:
    """A localisation without estimators: the pose is the last fix and compass, μ̂ and ν̂ are
    fixed; ``restart_at`` reports a restart at that call of :meth:`estimate`."""

    def __init__(self, mu: float, restart_at: int = -1) -> None:
        self.mu, self.nu = mu, 0.9
        self.restart_at = restart_at
        self.calls = 0
        self.started = False
        self.pose = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.started = False
        self.calls = 0

    def start(self, fix: np.ndarray, compass: float) -> None:
        self.started = True
        self.pose = (float(fix[GnssField.EAST]), float(fix[GnssField.NORTH]), compass)

    def carried(self) -> None:
        pass

    def estimate(self, readings: Readings, command: tuple[float, float]) -> StateEstimate:
        self.calls += 1
        if readings.fix is not None and readings.compass is not None:
            self.start(readings.fix, readings.compass)
        restarted = self.calls == self.restart_at
        return StateEstimate(self.pose, self.mu, self.nu, 0.0, "", 0.0, restarted=restarted)


def test_none_builds_the_stacks_own_components():
    agent = CropNavAgent()
    assert isinstance(agent.perception, LidarRowPerception)
    assert isinstance(agent.localiser, Localiser)
    assert isinstance(agent.supervisor, Supervisor)
    assert isinstance(agent.controller, Mpc)
    # the localiser judges the fixes with the agent's own gate, which counts every drop
    assert agent.localiser.gate is agent.gate


def test_the_defaults_and_the_trivial_components_have_the_protocols_methods():
    pairs = (
        (PerceptionComponent, (LidarRowPerception(AgentConfig()), NoRows())),
        (LocalisationComponent, (FixOnly(mu=0.9),)),
        (SupervisorComponent, (Supervisor(), AlwaysInRow())),
        (ControllerComponent, (FixedCommand(),)),
    )
    for protocol, components in pairs:
        members = {name for name in vars(protocol) if not name.startswith("_")}
        assert members  # the protocol names what the agent calls
        for component in components:
            missing = [name for name in members if not hasattr(component, name)]
            assert not missing, (type(component).__name__, missing)


def test_a_perception_that_never_sees_a_row_keeps_the_supervisor_out_of_it(drive):
    steps = ROW_ENTRY + 20
    default_modes, _ = run(drive, CropNavAgent(), steps)
    assert "in-row" in default_modes  # the stack's own perception finds the row
    perception = NoRows()
    agent = CropNavAgent(perception=perception)
    modes, _ = run(drive, agent, steps)
    assert agent.perception is perception
    assert "in-row" not in modes and set(modes) <= {"out-row", None}
    assert perception.calls == sum(mode is not None for mode in modes) > ROW_ENTRY
    assert perception.resets == 2  # the agent's construction and reset(info); no restart
    assert agent.telemetry.inrow_count == 0 and agent.telemetry.lane_valid is False


def test_a_fixed_controller_is_what_predict_returns(drive):
    controller = FixedCommand()
    agent = CropNavAgent(AgentConfig(wheel_speed_max=1.2), controller=controller)
    modes, actions = run(drive, agent, 30)
    expected = (np.array(FixedCommand.wheels) / 1.2).astype(np.float32)
    moved = [action for mode, action in zip(modes, actions, strict=True) if mode is not None]
    assert len(moved) > 20
    for action in moved:
        np.testing.assert_array_equal(action, expected)
    assert agent.telemetry.mpc_solver == "fixed" and agent.telemetry.wheels == FixedCommand.wheels
    assert agent.command == agent.skid.command(*FixedCommand.wheels)
    assert controller.resets == 2  # the agent's construction and reset(info)


def test_a_supervisor_that_decides_in_row_sets_the_mode_from_the_first_step(drive):
    default_modes, _ = run(drive, CropNavAgent(), 20)
    assert "in-row" not in default_modes  # the stack's own waits for the row
    supervisor = AlwaysInRow()
    agent = CropNavAgent(supervisor=supervisor)
    modes, _ = run(drive, agent, 20)
    assert all(mode == "in-row" for mode in modes if mode is not None)
    # it is given the perception's verdict (out of the row at the start)
    assert supervisor.in_row_verdicts and not any(supervisor.in_row_verdicts)
    assert agent.supervisor.mode is Mode.IN_ROW


def test_a_localisation_with_a_low_mu_makes_the_failure_detector_start_a_recovery(drive):
    default_modes, _ = run(drive, CropNavAgent(), 20)
    assert "recovery" not in default_modes
    localiser = FixOnly(mu=0.1)  # below the failure threshold μ_failure (0.2)
    agent = CropNavAgent(localiser=localiser)
    modes, _ = run(drive, agent, 20)
    assert "recovery" in modes
    assert agent.telemetry.mu == pytest.approx(0.1) and agent.telemetry.pose == localiser.pose
    assert agent.telemetry.mhe_solver == ""  # no MHE behind it
    assert agent.restarts == 0


def test_a_restart_the_localisation_reports_restarts_the_rest_of_the_stack(drive):
    perception = NoRows()
    controller = FixedCommand()
    agent = CropNavAgent(
        localiser=FixOnly(mu=0.9, restart_at=5), perception=perception, controller=controller
    )
    run(drive, agent, 10)
    assert agent.restarts == 1
    # the agent's construction and reset(info), then the restart
    assert perception.resets == 3 and controller.resets == 3
