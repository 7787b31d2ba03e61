"""The scenarios, the stack's configs and the recipes resolve from any directory and ship in
the wheel (their build from a wheel is .ci/wheel_smoke.py's check)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import gymnasium as gym
import pytest
from setuptools import find_packages

from cropnav_gym import shipped
from cropnav_gym.config import ConfigError, load_yaml
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.rl.train import load_recipe, resolve_recipe

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_the_wheel_lists_every_package_of_the_source_tree():
    listed = {name for name in PYPROJECT["packages"] if not name.startswith("cropnav_gym._data")}
    assert listed == set(find_packages(str(REPO), include=["cropnav_gym*"]))


def test_the_wheel_maps_each_shipped_folder_with_its_yaml_files():
    mapped = {
        package.removeprefix("cropnav_gym._data.").replace(".", "/"): folder
        for package, folder in PYPROJECT["package-dir"].items()
    }
    assert mapped == {folder: folder for folder in shipped.FOLDERS}
    for package in PYPROJECT["package-dir"]:
        assert package in PYPROJECT["packages"]
        name = PYPROJECT["package-dir"][package]
        assert tuple(PYPROJECT["package-data"][package]) == shipped.DATA[name]


def test_a_self_contained_copy_carries_the_package_data_as_the_wheel_does(tmp_path):
    copy = shipped.self_contained_copy(tmp_path)
    assert (copy / "__init__.py").is_file() and not list(copy.rglob("__pycache__"))
    for name, patterns in shipped.DATA.items():
        expected = {p.name for pattern in patterns for p in (REPO / name).glob(pattern)}
        files = {p.name for p in (copy / "_data" / name).iterdir() if p.is_file()}
        assert files == expected, name
    assert (copy / "_data" / "envs" / "midwest_corn_rows.geojson").is_file()


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """A working directory outside the repository, as a wheel user has."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_scenario_name_resolves_from_outside_the_repo(elsewhere):
    scenario = load_scenario("default", "gappy_stand")
    expected = load_yaml(REPO / "envs" / "gappy_stand.yaml")
    assert scenario.name == "gappy_stand"
    assert scenario.field.long_gap_rate == expected["field"]["long_gap_rate"]
    env = gym.make("CropNav-v0", scenario="gappy_stand")
    try:
        assert env.unwrapped.base_scenario.name == "gappy_stand"
    finally:
        env.close()


def test_a_repo_relative_path_is_an_alias_from_outside_the_repo(elsewhere):
    assert load_scenario("default", "envs/narrow_rows.yaml").name == "narrow_rows"
    assert load_yaml("agents/cropnav.yaml") == load_yaml(REPO / "agents" / "cropnav.yaml")


def test_a_file_in_the_working_directory_comes_first(elsewhere):
    (elsewhere / "envs").mkdir()
    (elsewhere / "envs" / "gappy_stand.yaml").write_text("field:\n  row_length: 21.0\n")
    assert load_scenario("default", "envs/gappy_stand.yaml").field.row_length == 21.0


def test_an_unknown_scenario_name_lists_the_presets_and_the_shipped_scenarios(elsewhere):
    with pytest.raises(ConfigError, match=r"gappy_stand.*nor a YAML file"):
        load_scenario("default", "meadow")


def test_the_recipe_resolves_by_name_from_outside_the_repo(elsewhere):
    assert resolve_recipe("ppo") == shipped.folder("training") / "ppo.yaml"
    assert load_recipe("ppo", "CropNav-RowFollow-v0").env_kwargs["observation"] == "grid"


def test_the_reference_results_ship_from_their_top_level_folder(elsewhere):
    assert shipped.DATA["references"] == ("*.json",)
    assert shipped.folder("references") == REPO / "references"
    assert (REPO / "references" / "README.md").is_file()  # how they are written


def test_an_unknown_shipped_folder_is_refused():
    with pytest.raises(ValueError, match="known: envs"):
        shipped.folder("runs")
