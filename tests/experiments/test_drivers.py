"""The drivers the experiments compare: the stack, its hand-built rules and its row follower."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from cropnav_gym.experiments.drivers import INROW_HOLD, check_driver, make_driver
from cropnav_gym.experiments.protocols import lane_protocols
from cropnav_gym.stack.supervisor import Mode, Supervisor, SupervisorConfig

DT = 0.1  # [s] the control period


def _modes(make_env: Any, drive: Any, driver_name: str, steps: int) -> list[str]:
    """The stack's mode on each step of a lane protocol's episode (seed 3)."""
    stack = lane_protocols([])[0]
    env = make_env(stack.env_id, **stack.env_kwargs)

    def mode(env: Any, driver: Any) -> str:
        return driver.agent.telemetry.mode

    return drive(env, make_driver(driver_name), steps, seed=3, record=mode).records


def test_the_row_follower_stays_in_row_from_the_start(make_env: Any, drive: Any) -> None:
    # from 1 m before the rows the full stack starts out-row (no rows seen yet) ...
    assert _modes(make_env, drive, "cropnav", 5)[0] == Mode.OUT_ROW.value
    # ... the row follower drives in-row mode on every step
    modes = _modes(make_env, drive, "row-follower", 60)
    assert len(modes) == 60 and set(modes) == {Mode.IN_ROW.value}
    assert make_driver("row-follower").recoveries == 0


def test_the_hold_rule_keeps_in_row_through_a_short_loss_only() -> None:
    driver = make_driver("cropnav-hold")
    assert driver.agent.config.supervisor.inrow_hold == INROW_HOLD == 1.5
    assert make_driver("cropnav").agent.config.supervisor.inrow_hold == 0.0  # the paper's
    held, plain = Supervisor(SupervisorConfig(inrow_hold=1.5)), Supervisor()
    for supervisor in (held, plain):
        assert supervisor.update(False, True, False, DT) is Mode.IN_ROW
    assert plain.update(False, False, False, DT) is Mode.OUT_ROW
    modes = [held.update(False, False, False, DT) for _ in range(20)]
    assert modes.count(Mode.IN_ROW) == 14  # verdict false for 0.1 ... 1.4 s: held
    assert modes[14:] == [Mode.OUT_ROW] * 6
    # the points come back within the hold: the hold starts afresh at the next loss
    again = Supervisor(SupervisorConfig(inrow_hold=1.5))
    again.update(False, True, False, DT)
    for _ in range(10):
        again.update(False, False, False, DT)
    again.update(False, True, False, DT)
    assert [again.update(False, False, False, DT) for _ in range(14)] == [Mode.IN_ROW] * 14
    # out-row to in-row is not delayed, and a failure still starts a recovery
    assert held.update(False, True, False, DT) is Mode.IN_ROW
    assert held.update(True, False, False, DT) is Mode.RECOVERY
    with pytest.raises(ValueError, match="inrow_hold"):
        SupervisorConfig(inrow_hold=-0.5)


def test_a_stack_driver_from_a_yaml_config(tmp_path: Path) -> None:
    path = tmp_path / "tuned.yaml"
    path.write_text("supervisor:\n  inrow_hold: 0.7\n")
    driver = make_driver(f"cropnav:{path}")
    assert driver.agent.config.supervisor.inrow_hold == 0.7
    assert "tuned.yaml" in driver.label
    with pytest.raises(ValueError, match="'cropnav:' needs the path of a stack config YAML"):
        check_driver("cropnav:")
    with pytest.raises(ValueError, match="unknown 'cropnav-tuned'"):
        check_driver("cropnav-tuned")
