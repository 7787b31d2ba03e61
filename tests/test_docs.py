"""The docs match the code: every scenario key is documented, every id is in the README."""

import dataclasses
from pathlib import Path

import cropnav_gym
from cropnav_gym.envs.scenario import RandomizeSpec, Scenario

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
