"""The docs match the code: every scenario key is documented, every id is in the README's table,
the README shows the canonical loop, the experiment's help describes every suite (the code
blocks: tests/test_doc_blocks.py; the site and its links: tests/test_sphinx.py)."""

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


def readme_id_table() -> str:
    text = (ROOT / "README.md").read_text()
    start, end = text.index("<!-- ids:start -->"), text.index("<!-- ids:end -->")
    return text[start:end]


@pytest.mark.parametrize("page", ["README.md", "docs/environments.md"])
def test_the_id_tables_are_the_records(page):
    from cropnav_gym.envs.id_docs import with_id_table

    text = (ROOT / page).read_text()
    assert with_id_table(text) == text, (
        f"{page}'s id table is not envs/registration.py's records: run "
        f"python -m cropnav_gym.envs.id_docs {page}"
    )


def test_readme_lists_every_registered_id():
    import gymnasium as gym

    table = readme_id_table()
    registered = sorted(env_id for env_id in gym.registry if env_id.startswith("CropNav-"))
    assert set(cropnav_gym.ENV_IDS) <= set(registered)
    rows = re.findall(r"^\| `(CropNav-[\w-]+)` \|", table, flags=re.MULTILINE)
    assert sorted(rows) == registered, "the README's id table is not the registry's ids"
    for env_id in registered:
        limit = gym.spec(env_id).max_episode_steps
        row = next(line for line in table.splitlines() if line.startswith(f"| `{env_id}` |"))
        assert f"{limit:,}" in row, f"{env_id}: its step limit {limit}"


def test_readme_shows_the_canonical_gymnasium_loop():
    readme = (ROOT / "README.md").read_text()
    for step in ("gym.make(", "reset(seed=", "while not (terminated or truncated):", "close()"):
        assert step in readme, step
    assert "gym.make_vec(" in readme


def test_readme_stays_short():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.encode()) <= 16 * 1024
    for history in ("this round", "last round", "previous run", "earlier releases"):
        assert history not in readme.lower(), f"history in the README: {history!r}: CHANGELOG.md"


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
    # the help after the option's line, up to the next option; argparse wraps at hyphens too
    described = text.split("--driver DRIVER")[-1].split("\n", 1)[1].split("--results-page")[0]
    described = re.sub(r"-\s+", "-", " ".join(described.split()))
    assert [name for name in DRIVERS if name not in described] == [], described
