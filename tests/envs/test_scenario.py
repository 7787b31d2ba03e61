"""Scenario loading: presets, YAML files, dict overrides and the errors they raise."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from cropnav_gym.config import ConfigError, from_dict, to_dict
from cropnav_gym.envs.scenario import PRESETS, Scenario, load_scenario

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "envs"
EXAMPLES = sorted(SCENARIO_DIR.glob("*.yaml"))


def test_there_are_example_scenarios():
    assert len(EXAMPLES) >= 3


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_scenarios_load_and_run(path):
    scenario = load_scenario("serpentine", path)
    assert scenario.name == path.stem
    env = gym.make("CropNav-v0", scenario=str(path))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.step(np.zeros(2, np.float32))


def test_yaml_overrides_reach_the_field(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("base: serpentine\nfield:\n  row_spacing: 0.6\n  emergence: 1.0\n")
    env = gym.make("CropNav-v0", scenario=path)
    env.reset(seed=0)
    field = env.unwrapped.field
    assert field.spec.row_spacing == 0.6
    assert field.plots[0].spacing == 0.6


def test_dict_override_merges_onto_the_ids_preset():
    env = gym.make("CropNav-Serpentine-v0", scenario={"field": {"canopy_closure": 0.3}})
    scenario = env.unwrapped.base_scenario
    assert scenario.field.canopy_closure == 0.3
    assert scenario.field.row_length == 90.0  # the rest is the serpentine preset


def test_preset_name_as_scenario():
    env = gym.make("CropNav-v0", scenario="long_path")
    assert env.unwrapped.base_scenario.field.rows_per_plot == (13, 3)


def test_missing_file_is_named():
    with pytest.raises(FileNotFoundError, match=r"nowhere\.yaml"):
        load_scenario("default", "nowhere.yaml")


def test_unknown_preset_is_named():
    with pytest.raises(ConfigError, match="meadow"):
        load_scenario("default", "meadow")
    with pytest.raises(ConfigError, match="swamp"):
        load_scenario("default", {"base": "swamp"})


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ({"field": {"emergence": 1.5}}, "emergence"),
        ({"robot": {"mass": -1.0}}, "mass"),
        ({"sensors": {"lidar": {"n_beams": 1}}}, "n_beams"),
        ({"sensors": {"gnss": {"rate": "fast"}}}, r"scenario\.sensors\.gnss\.rate"),
        ({"mission": {"pattern": "spiral"}}, r"scenario\.mission\.pattern"),
        ({"intervention": {"corridor": 0.0}}, "corridor"),
        ({"reward": {"progres": 1.0}}, r"scenario\.reward\.progres"),
        ({"control_period": 0.105}, "control_period"),
        ({"field": {"terrain_patches": [{"kind": "lava", "x": 0, "y": 0, "radius": 1}]}}, "lava"),
    ],
)
def test_bad_values_name_their_key(override, key):
    with pytest.raises(ConfigError, match=key):
        load_scenario("default", override)


def test_yaml_errors_name_the_file(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("field:\n  row_lenght: 80\n")
    with pytest.raises(ConfigError, match=r"typo\.yaml.*row_lenght"):
        load_scenario("default", path)


@pytest.mark.parametrize("name", list(PRESETS))
def test_presets_round_trip_through_plain_data(name):
    scenario = PRESETS[name]()
    assert from_dict(Scenario, to_dict(scenario), "scenario") == scenario


def test_randomisation_draws_valid_concrete_scenarios():
    scenario = PRESETS["random_field"]()
    rng = np.random.default_rng(0)
    drawn = [scenario.randomize.draw(scenario, rng) for _ in range(20)]
    spacings = {s.field.row_spacing for s in drawn}
    assert len(spacings) == 20
    for s in drawn:
        assert s.randomize is None
        low, high = scenario.randomize.row_spacing
        assert low <= s.field.row_spacing <= high
        assert 1 <= s.mission.n_lanes <= s.field.rows_per_plot[0] - 1
