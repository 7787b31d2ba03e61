"""Regression guards: the stack and every committed agent, on fixed evaluation seeds, stay
within the bounds recorded in ``tests/regression_bounds.json`` — so that a README figure cannot
silently rot when the stack, the sensors or the world change.

When a change is meant to move these numbers, rerun the README's commands, then record new
bounds with ``python tests/test_regression.py --record`` and say why in the commit.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BOUNDS = ROOT / "tests" / "regression_bounds.json"
#: Two evaluation seeds per case (no training or tuning used them).
SEEDS = (1_000_000, 1_000_001)
#: Each case stops after this many control steps (120 s): a lane entry, most of a lane.
MAX_STEPS = 1200
#: Recorded bounds: interventions may rise by this many, lateral RMS by this factor and margin.
SLACK_INTERVENTIONS = 1
SLACK_RMS = (1.5, 0.005)  # [-], [m]


def cases() -> dict[str, object]:
    """Name -> protocol: the stack on the serpentine and on randomised fields, the stack as a
    row follower on lanes, and every committed agent on its own protocol."""
    from cropnav_gym.experiments.protocols import learned_protocols

    wanted = {}
    for protocol in learned_protocols(ROOT / "agents"):
        field = protocol.name.split("/")[0]
        stack = protocol.driver in ("cropnav", "row-follower")
        # the learned agents meet the guard on the random fields and lanes, not the serpentine
        learned = protocol.driver.startswith("ppo:") and field != "serpentine"
        if stack or learned:
            wanted[protocol.name] = protocol
    return wanted


def measure(name: str, protocol: object) -> list[dict[str, float]]:
    from cropnav_gym.envs.tasks import decision_steps
    from cropnav_gym.experiments.runner import Task, run_task

    steps = MAX_STEPS // decision_steps(protocol.env_id)  # a supervisor step is 5 of them
    runs = []
    for seed in SEEDS:
        record = run_task(Task(protocol, seed, steps))
        rms = record["lateral_rms_m"]
        runs.append(
            {
                "seed": seed,
                "interventions": record["interventions"],
                "lateral_rms_m": None if rms is None or math.isnan(rms) else rms,
            }
        )
    return runs


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(json.loads(BOUNDS.read_text())))
def test_stays_within_its_recorded_bounds(name):
    recorded = json.loads(BOUNDS.read_text())[name]
    protocol = cases()[name]
    for run, bound in zip(measure(name, protocol), recorded, strict=True):
        assert run["seed"] == bound["seed"]
        assert run["interventions"] <= bound["interventions"] + SLACK_INTERVENTIONS, run
        if bound["lateral_rms_m"] is not None:
            factor, margin = SLACK_RMS
            assert run["lateral_rms_m"] <= factor * bound["lateral_rms_m"] + margin, run


def test_every_case_has_recorded_bounds():
    assert set(json.loads(BOUNDS.read_text())) == set(cases())


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    import torch

    torch.set_num_threads(1)
    bounds = {name: measure(name, protocol) for name, protocol in sorted(cases().items())}
    BOUNDS.write_text(json.dumps(bounds, indent=1) + "\n")
    print(f"recorded {len(bounds)} cases in {BOUNDS.relative_to(ROOT)}")
