"""Scenario loading: presets, YAML files, dict overrides and the errors they raise."""

import dataclasses
import typing
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from cropnav_gym.config import LIMITS, ConfigError, from_dict, to_dict, type_hints
from cropnav_gym.envs.scenario import PRESETS, RandomizeSpec, Scenario, sections
from cropnav_gym.envs.scenario_docs import reference
from cropnav_gym.envs.scenario_loader import load_scenario
from cropnav_gym.sensors import GnssSpec
from cropnav_gym.sensors.lidar import MAX_BEAMS
from cropnav_gym.sim.field import MAX_PLOTS, MAX_SEEDS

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


# --- limits: declared once, checked at make, listed in the reference -------------------------


def test_reference_is_generated_from_the_declarations():
    text = (SCENARIO_DIR.parent / "docs" / "scenarios.md").read_text(encoding="utf-8")
    assert text == reference(), "run: python -m cropnav_gym.envs.scenario_docs > docs/scenarios.md"


def test_reference_lists_each_keys_allowed_values():
    text = reference()
    assert "| `field.row_spacing` | `0.76` | m | in [0.4, 2.0] |" in text
    assert "| `sensors.gnss.rate` | `5.0` | Hz | in [0.01, 1000.0] |" in text
    assert "| `robot.track_width` | `0.27` | m | in [0.05, width] |" in text
    assert "(as `field.row_spacing`)" in text


@pytest.mark.parametrize(("key", "cls"), sections(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_number_and_choice_declares_its_limits(key, cls):
    # a new field gets its limits where it is declared, or this fails (and the docs lack them)
    hints = type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        scalar = typing.get_args(hint)[0] if typing.get_origin(hint) is tuple else hint
        needs = scalar in (int, float) or (scalar is str and f.name != "name")
        limits = f.metadata.get(LIMITS)
        assert not needs or limits is not None, f"{key}.{f.name} declares no limits"
        for name in limits.references() if limits else []:
            before = [g.name for g in dataclasses.fields(cls)]
            assert before.index(name) < before.index(f.name), f"{key}.{f.name} refers ahead"


def test_each_randomised_range_draws_the_key_it_is_checked_against():
    scenario = PRESETS["random_field"]()
    rng = np.random.default_rng(0)
    for f in dataclasses.fields(RandomizeSpec):
        source = f.metadata[LIMITS].source
        low = getattr(scenario.randomize, f.name)[0]
        degenerate = dataclasses.replace(scenario.randomize, **{f.name: (low, low)})
        drawn = degenerate.draw(scenario, rng)
        value = drawn
        for part in source.split("."):
            value = getattr(value, part)
        # rows set a one-plot field, the curve amplitude gets a random sign
        signed = isinstance(low, float) and value == -low
        assert value in (low, (low,)) or signed, f"randomize.{f.name} does not set {source}"


@pytest.mark.parametrize(
    ("ranges", "message"),
    [
        ({"row_spacing": [0.39, 0.8]}, r"^scenario\.randomize\.row_spacing: low end: must be in "),
        ({"rows": [1, 8]}, r"^scenario\.randomize\.rows: low end"),
        ({"mu_nominal": [0.85, 1.2]}, r"^scenario\.randomize\.mu_nominal: high end"),
        ({"row_length": [float("nan"), 90.0]}, r"^scenario\.randomize\.row_length: .*finite"),
        ({"gnss_bias_std": [0.2, float("inf")]}, r"^scenario\.randomize\.gnss_bias_std: "),
        ({"emergence": [0.9, 0.8]}, r"^scenario\.randomize\.emergence: .*low <= high"),
        ({"mission_lanes": [0, 3]}, r"^scenario\.randomize\.mission_lanes: low end"),
        ({"headland_terrains": []}, r"^scenario\.randomize\.headland_terrains: must not be empty"),
        ({"headland_terrains": ["lava"]}, r"^scenario\.randomize\.headland_terrains\[0\]"),
        ({"plant_spacing": [0.03, 0.2]}, r"^scenario\.randomize: at the low ends.*plant_jitter"),
        ({"rows": [4, 200], "row_length": [30, 2000]}, r"^scenario\.randomize: .*seeds"),
    ],
)
def test_randomised_ranges_are_checked_against_what_they_draw(ranges, message):
    with pytest.raises(ConfigError, match=message) as error:
        gym.make("CropNav-RandomField-v0", scenario={"randomize": ranges})
    assert "{" not in str(error.value)  # the key, not the whole randomize dict


def test_a_randomised_range_inside_the_limits_draws_valid_scenarios_at_every_seed():
    # the range of the seed-25 failure, brought inside the limits
    env = gym.make("CropNav-RandomField-v0", scenario={"randomize": {"row_spacing": [0.4, 0.8]}})
    for seed in range(30):
        env.reset(seed=seed)
    env.close()


@pytest.mark.parametrize("weight", [float("nan"), float("inf"), -float("inf"), 1e300])
@pytest.mark.parametrize("term", ["progress", "contact", "intervention", "completion"])
def test_reward_weights_are_finite_and_bounded(term, weight):
    with pytest.raises(ConfigError, match=rf"^scenario\.reward\.{term}: "):
        load_scenario("default", {"reward": {term: weight}})


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"mission": {"lanes": [0, 99]}}, r"^scenario\.mission\.lanes: \[99\] beyond .* 5 lanes"),
        ({"mission": {"lanes": [5]}}, r"^scenario\.mission\.lanes: "),
        (
            {"base": "serpentine", "mission": {"start_lane": 6}},
            r"^scenario\.mission\.start_lane: 6 beyond",
        ),
        ({"field": {"random_patch_kinds": []}}, r"^scenario\.field\.random_patch_kinds: must not"),
    ],
)
def test_what_would_fail_at_reset_fails_at_make(override, message):
    with pytest.raises(ConfigError, match=message):
        gym.make("CropNav-v0", scenario=override)


def test_explicit_lanes_and_start_lanes_inside_the_field_are_accepted():
    env = gym.make("CropNav-v0", scenario={"base": "long_path", "mission": {"lanes": [13, 0]}})
    env.reset(seed=0)
    assert env.unwrapped.mission.lanes == (13, 0)
    serpentine = load_scenario("serpentine", {"mission": {"start_lane": 5}})
    assert serpentine.mission.start_lane == 5


@pytest.mark.parametrize(
    ("override", "message"),
    [
        # 13 M stalks: every value in range on its own
        (
            {
                "field": {
                    "rows_per_plot": [200],
                    "row_length": 2000.0,
                    "plant_spacing": 0.03,
                    "plant_jitter": 0.0,
                }
            },
            r"^scenario\.field: would plant 13,333,400 seeds",
        ),
        ({"field": {"rows_per_plot": [7] * 40}}, r"^scenario\.field\.rows_per_plot: needs 1 to 20"),
        ({"sensors": {"lidar": {"n_beams": 50_000_000}}}, r"^scenario\.sensors\.lidar\.n_beams: "),
        ({"sensors": {"lidar": {"range_max": 1e6}}}, r"^scenario\.sensors\.lidar\.range_max: "),
    ],
)
def test_sizes_beyond_their_limits_fail_before_anything_is_built(override, message, monkeypatch):
    def no_build(*args, **kwargs):
        raise AssertionError("the field was built")

    monkeypatch.setattr("cropnav_gym.envs.cropnav_env.Field", no_build)
    with pytest.raises(ConfigError, match=message):
        gym.make("CropNav-v0", scenario=override)


def test_presets_and_examples_fit_the_size_limits_with_room_to_spare():
    scenarios = [factory() for factory in PRESETS.values()]
    scenarios += [load_scenario("default", path) for path in EXAMPLES]
    for scenario in scenarios:
        assert scenario.field.seeds * 10 <= MAX_SEEDS
        assert len(scenario.field.rows_per_plot) * 5 <= MAX_PLOTS
        assert scenario.sensors.lidar.n_beams * 5 <= MAX_BEAMS
        if scenario.randomize is not None:
            ranges = scenario.randomize
            largest = ranges.rows[1] * (ranges.row_length[1] / ranges.plant_spacing[0] + 1)
            assert largest * 10 <= MAX_SEEDS


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"sensors": {"gnss": {"rate": -1}}}, "scenario.sensors.gnss.rate: must be in [0.01, "),
        ({"sensors": {"compass": {"noise_std": 1e308}}}, "scenario.sensors.compass.noise_std: "),
        ({"sensors": {"imu": {"gyro_range": 0.0}}}, "scenario.sensors.imu.gyro_range: "),
        ({"sensors": {"odometry": {"scale_error_std": 1.0}}}, "scenario.sensors.odometry."),
        ({"sensors": {"lidar": {"fov": 7.0}}}, "scenario.sensors.lidar.fov: "),
        ({"sensors": {"lidar": {"occlusion_width": [2.0, 1.0]}}}, "scenario.sensors.lidar.occ"),
        ({"sensors": {"imu": {"rate": 30.0}}}, "scenario.sensors.imu.rate: must divide"),
        ({"robot": {"track_width": 0.4}}, "scenario.robot.track_width: must be in [0.05, width"),
        ({"field": {"rows_per_plot": [7, 1]}}, "scenario.field.rows_per_plot[1]: must be in"),
        ({"field": {"curve": "arc", "curve_radius": 10.0}}, "scenario.field.curve_radius: "),
        ({"mission": {"skip": -1}}, "scenario.mission.skip: must be in [0, "),
        ({"intervention": {"stuck_window": 0.5}}, "scenario.intervention.stuck_window: "),
        ({"physics_rate": 10.0}, "scenario.physics_rate: must be in [20.0, 2000.0], got 10.0"),
        (
            {"field": {"terrain_patches": [{"kind": "mud", "x": 0, "y": 0, "radius": -1}]}},
            "scenario.field.terrain_patches[0].radius: must be in (0.0, 1000.0], got -1",
        ),
        (
            {"field": {"terrain_patches": [{"kind": "mud", "x": 0}]}},
            "scenario.field.terrain_patches[0]: missing key(s) y, radius",
        ),
    ],
)
def test_errors_lead_with_the_dotted_key(override, message):
    with pytest.raises(ConfigError) as error:
        load_scenario("default", override)
    assert str(error.value).startswith(message)


def test_a_plain_error_of_a_nested_config_gets_its_path():
    @dataclasses.dataclass(frozen=True)
    class Part:
        size: float = 1.0

        def __post_init__(self):
            if self.size < 0:
                raise ValueError(f"Part.size must be >= 0, got {self.size}")

    @dataclasses.dataclass(frozen=True)
    class Whole:
        part: Part = dataclasses.field(default_factory=Part)

    with pytest.raises(ConfigError, match=r"^whole\.part\.size must be >= 0, got -1"):
        from_dict(Whole, {"part": {"size": -1.0}}, "whole")


def test_sensor_specs_built_directly_still_name_the_field():
    with pytest.raises(ValueError, match=r"^rate: must be in \[0\.01, 1000\.0\], got -1"):
        GnssSpec(rate=-1.0)


# --- files and odd data ------------------------------------------------------------------


def test_missing_file_is_a_config_error_too():
    with pytest.raises(ConfigError, match=r"nowhere\.yaml"):
        load_scenario("default", "nowhere.yaml")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("field:\n  row_spacing: [0.7\n", r"bad\.yaml: not valid YAML"),
        ("field: {row_spacing: 0.7}\n  robot: 1\n", r"bad\.yaml: not valid YAML"),
        (b"field:\n  curve: \xff\xfe\n", r"bad\.yaml: not UTF-8"),
        ("- 1\n- 2\n", r"bad\.yaml: the top level must be a mapping"),
        ("field:\n  1: 2\n", r"bad\.yaml: scenario\.field: keys must be strings, got 1"),
        ("base: [serpentine]\n", r"bad\.yaml: base: unknown preset \['serpentine'\]"),
        ("base: {a: 1}\n", r"bad\.yaml: base: unknown preset"),
    ],
)
def test_bad_files_raise_config_error_naming_the_file(tmp_path, content, message):
    path = tmp_path / "bad.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(ConfigError, match=message):
        gym.make("CropNav-v0", scenario=str(path))


def test_a_directory_or_an_empty_path_is_a_config_error(tmp_path):
    folder = tmp_path / "scenarios.yaml"
    folder.mkdir()
    with pytest.raises(ConfigError, match="is a directory"):
        load_scenario("default", folder)
    with pytest.raises(ConfigError, match="is a directory"):
        load_scenario("default", tmp_path)
    with pytest.raises(ConfigError, match="empty"):
        load_scenario("default", "")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({1: 2}, r"^scenario: keys must be strings, got 1"),
        ({"robot": {("a",): 2}}, r"^scenario\.robot: keys must be strings"),
        ({"base": ["serpentine"]}, r"^scenario\.base: unknown preset \['serpentine'\]"),
        ({"base": {"a": 1}}, r"^scenario\.base: unknown preset"),
        ({"randomize": 3}, r"^scenario\.randomize: expected a mapping, got 3"),
    ],
)
def test_odd_dicts_raise_config_error(override, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario("default", override)


def test_an_unhashable_preset_is_a_config_error():
    with pytest.raises(ConfigError, match="preset"):
        load_scenario(["default"])  # type: ignore[arg-type]


def test_the_row_follow_task_checks_its_scenario_overrides_the_same_way():
    from cropnav_gym.envs.tasks.row_follow import RowFollowEnv

    with pytest.raises(ConfigError, match="scenario: expected a dict"):
        RowFollowEnv(scenario=["field"])  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^scenario\.randomize\.row_spacing: low end"):
        RowFollowEnv(scenario={"randomize": {"row_spacing": [0.39, 0.8]}})
