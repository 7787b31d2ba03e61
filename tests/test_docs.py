"""The docs match the code: every scenario key is documented, every id is in the README, the
experiment's help describes every suite (the code blocks: tests/test_doc_blocks.py)."""

import dataclasses
import re
from pathlib import Path

import pytest

import cropnav_gym
from cropnav_gym.cli import main
from cropnav_gym.envs.scenario import RandomizeSpec, Scenario
from cropnav_gym.experiments.experiment import DEFAULT_SEEDS
from cropnav_gym.experiments.protocols import PAPER_PROTOCOLS, SUITES

ROOT = Path(__file__).resolve().parents[1]


def keys(cls: type, prefix: str = "") -> list[str]:
    out = []
    instance = cls()
    for f in dataclasses.fields(cls):
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            out += keys(type(value), f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


def test_every_scenario_key_is_documented():
    text = (ROOT / "docs" / "scenarios.md").read_text()
    all_keys = keys(Scenario) + keys(RandomizeSpec, "randomize.")
    missing = [key for key in all_keys if f"`{key}`" not in text]
    assert not missing, f"run cropnav_gym.envs.scenario_docs; missing: {missing}"


def test_readme_lists_every_registered_id():
    text = (ROOT / "README.md").read_text()
    assert all(env_id in text for env_id in cropnav_gym.ENV_IDS)


def test_readme_test_command_is_what_ci_runs():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in readme
    assert "bash scripts/test.sh" in ci


def test_experiment_help_describes_every_suite_and_its_seed_default(capsys):
    with pytest.raises(SystemExit):
        main(["experiment", "-h"])
    text = " ".join(capsys.readouterr().out.split())
    counts = {4: "four", 5: "five", 6: "six"}
    assert f"Table I's {counts[len(PAPER_PROTOCOLS)]} protocols" in text
    for suite in SUITES:
        assert re.search(rf"\b{suite}: ", text), f"experiment -h does not describe {suite}"
        assert f"{suite} {DEFAULT_SEEDS[suite]}" in text, f"{suite}'s seed default"


def test_serpentine_help_describes_every_driver(capsys):
    from cropnav_gym.experiments.drivers import DRIVERS

    with pytest.raises(SystemExit):
        main(["serpentine", "-h"])
    text = capsys.readouterr().out
    # the help after the choices' line, up to the next option; argparse wraps at hyphens too
    described = text.split("--driver {")[-1].split("\n", 1)[1].split("--agent")[0]
    described = re.sub(r"-\s+", "-", " ".join(described.split()))
    assert [name for name in DRIVERS if name not in described] == [], described
