"""Property-based tests over scenarios, with strategies built from the declared limits.

The strategies read the same :class:`cropnav_gym.config.Limits` that the validator checks and
the reference lists, so a new field with declared limits is drawn here without a change:

- in-range scenarios (every table, every declared key) build, reset and step, with every
  observation inside its space;
- in-range ``randomize`` ranges give valid draws at every reset;
- a value outside its key's limits, of the wrong type, or a range reversed, raises
  ``ConfigError`` led by that key's dotted path, for every declared key of every table.

In-range draws keep the field small (≤ 2 plots of ≤ 8 rows of ≤ 60 m) so that an example
takes well under a second; every other key is drawn from its full declared range.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cropnav_gym.config import LIMITS, ConfigError, Limits, Ref, from_dict, to_dict, type_hints
from cropnav_gym.envs.cropnav_env import CropNavEnv
from cropnav_gym.envs.scenario import PRESETS, RandomizeSpec, Scenario, sections
from cropnav_gym.envs.scenario_loader import load_scenario

#: Narrower draws for the keys that set how much an env builds, so that examples stay fast.
SMALL: dict[str, dict[str, tuple[float, float]]] = {
    "field": {"rows_per_plot": (2, 8), "row_length": (2.0, 60.0), "plant_spacing": (0.1, 2.0)},
    "randomize": {"rows": (2, 8), "row_length": (2.0, 60.0), "plant_spacing": (0.1, 2.0)},
}
#: Most entries drawn for a list of any length (plots, explicit lanes, patch kinds).
SMALL_ITEMS = 2
ACTIONS = np.array([[1.0, 1.0], [-0.5, 1.0], [0.3, -0.2]], np.float32)


def declared(cls: type) -> list[tuple[dataclasses.Field, Any, Limits]]:
    """(field, type, limits) of every field of ``cls`` that the validator checks."""
    hints = type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        limits = f.metadata.get(LIMITS)
        hint = hints[f.name]
        if limits is not None or typing.get_origin(hint) is typing.Literal:
            out.append((f, hint, limits or Limits()))
    return out


def bound(value: Any, values: dict[str, Any], pick: Any) -> float:
    bounds = value if isinstance(value, tuple) else (value,)
    return pick(b.scale * values[b.field] if isinstance(b, Ref) else b for b in bounds)


def scalar(hint: Any, limits: Limits, values: dict[str, Any], small: Any) -> st.SearchStrategy:
    """Values of one number or string inside ``limits`` (and inside ``small``, if given)."""
    if typing.get_origin(hint) is typing.Literal:
        return st.sampled_from(typing.get_args(hint))
    if limits.choices is not None:
        return st.sampled_from(limits.choices)
    low, high = bound(limits.low, values, max), bound(limits.high, values, min)
    low_open, high_open = limits.low_open, limits.high_open
    if small is not None:
        if small[0] > low:
            low, low_open = small[0], False
        if small[1] < high:
            high, high_open = small[1], False
    if hint is int:
        return st.integers(
            math.floor(low) + 1 if low_open else math.ceil(low),
            math.ceil(high) - 1 if high_open else math.floor(high),
        )
    return st.floats(
        None if math.isinf(low) else low,
        None if math.isinf(high) else high,
        exclude_min=low_open and not math.isinf(low),
        exclude_max=high_open and not math.isinf(high),
        allow_nan=False,
        allow_infinity=False,
    )


def in_range(hint: Any, limits: Limits, values: dict[str, Any], small: Any) -> st.SearchStrategy:
    """Values of a field inside its limits: a scalar, or a tuple of them."""
    if typing.get_origin(hint) is not tuple:
        return scalar(hint, limits, values, small)
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        least, most = limits.items or (0, None)
        most = SMALL_ITEMS if most is None else min(most, max(least, SMALL_ITEMS))
        items = scalar(args[0], limits, values, small)
        return st.lists(items, min_size=least, max_size=most).map(tuple)
    pair = st.tuples(*(scalar(a, limits, values, small) for a in args))
    return pair.map(lambda p: tuple(sorted(p))) if limits.ordered else pair


@st.composite
def table(draw: Any, cls: type, small: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every declared key of ``cls`` drawn in range, in order (a limit may name an earlier
    key)."""
    values = {f.name: f.default for f in dataclasses.fields(cls)}
    drawn = {}
    for f, hint, limits in declared(cls):
        value = draw(in_range(hint, limits, values, (small or {}).get(f.name)))
        values[f.name] = drawn[f.name] = value
    return drawn


@st.composite
def timing(draw: Any) -> dict[str, Any]:
    """control_period, physics_rate and the IMU rate: whole substeps per IMU sample and whole
    samples per step, as the scenario requires."""
    per_sample = draw(st.integers(1, 4))
    per_step = draw(st.integers(1, 5))
    substeps = per_sample * per_step
    physics_rate = float(draw(st.integers(max(20, substeps), min(2000, 100 * substeps))))
    return {
        "control_period": substeps / physics_rate,
        "physics_rate": physics_rate,
        "imu_rate": physics_rate / per_sample,
    }


def table_class(key: str) -> type:
    """The dataclass of the table of keys ``key`` (``"field"``, ``"sensors.gnss"``)."""
    return dict(sections())[key]


@st.composite
def scenarios(draw: Any) -> dict[str, Any]:
    """A scenario override with every declared key of every table drawn in range."""
    field = draw(table(table_class("field"), SMALL["field"]))
    if field["curve"] == "arc":
        # an arc must span the rows: |radius| > row_length / 2
        radius = max(abs(field["curve_radius"]), 0.51 * field["row_length"])
        field["curve_radius"] = math.copysign(radius, field["curve_radius"] or 1.0)
    patches = st.lists(table(table_class("field.terrain_patches[]")), max_size=SMALL_ITEMS)
    field["terrain_patches"] = draw(patches)
    field["rows_from"] = "keys"  # rows from the waypoints need a waypoint file
    gaps = draw(st.lists(table(table_class("field.row_gaps[]")), max_size=SMALL_ITEMS))
    rows = sum(field["rows_per_plot"])
    field["row_gaps"] = [{**gap, "row": gap["row"] % rows} for gap in gaps]
    lanes = sum(rows - 1 for rows in field["rows_per_plot"])
    lane = (0, lanes - 1)
    small_mission = {"lanes": lane, "start_lane": lane, "n_lanes": (0, lanes)}
    mission = draw(table(table_class("mission"), small_mission))
    clock = draw(timing())
    sensors = {
        name: draw(table(table_class(f"sensors.{name}")))
        for name in ("lidar", "gnss", "compass", "imu", "odometry")
    }
    sensors["imu"]["rate"] = clock["imu_rate"]
    if sensors["gnss"]["report"] == "latlon":
        mission["origin"] = [41.9, -93.6]  # latitude/longitude need the field's origin
    return {
        "field": field,
        "robot": draw(table(table_class("robot"))),
        "sensors": sensors,
        "mission": mission,
        "intervention": draw(table(table_class("intervention"))),
        "reward": draw(table(table_class("reward"))),
        "control_period": clock["control_period"],
        "physics_rate": clock["physics_rate"],
    }


def run(drive, env: gym.Env, seed: int) -> None:
    """Reset and step :data:`ACTIONS`; every reward is finite and every observation lies inside
    the observation space (the sensors saturate as real ones do)."""
    actions = iter(ACTIONS)
    episode = drive(env, lambda obs, info: next(actions), len(ACTIONS), seed=seed)
    assert all(math.isfinite(reward) for reward in episode.rewards)
    for obs in episode.observations:
        assert env.observation_space.contains(obs), outside(env, obs)


def outside(env: gym.Env, obs: dict[str, np.ndarray]) -> list[str]:
    """The keys of ``obs`` outside their spaces (for the failure message)."""
    return [
        key for key, space in env.observation_space.spaces.items() if not space.contains(obs[key])
    ]


@settings(max_examples=50)
@given(override=scenarios(), seed=st.integers(0, 2**31 - 1))
def test_in_range_scenarios_build_reset_and_step(
    drive, override: dict[str, Any], seed: int
) -> None:
    scenario = load_scenario("default", override)
    assert from_dict(Scenario, to_dict(scenario), "scenario") == scenario
    env = CropNavEnv(scenario=scenario)
    run(drive, env, seed)
    env.close()


@settings(max_examples=30)
@given(ranges=table(RandomizeSpec, SMALL["randomize"]), seed=st.integers(0, 2**31 - 1))
def test_in_range_randomisation_draws_valid_scenarios(
    drive, ranges: dict[str, Any], seed: int
) -> None:
    env = CropNavEnv(scenario={"base": "random_field", "randomize": ranges})
    for episode in range(2):
        run(drive, env, seed + episode)
    env.close()


#: Every declared key: (table key, field, type, limits).
KEYS = [(key, *entry) for key, cls in sections() for entry in declared(cls)]
#: A valid entry of each list table, to carry a bad value for one of its keys: (list, entry).
ENTRIES = {
    "field.terrain_patches[]": (
        "terrain_patches",
        {"kind": "mud", "x": 0.0, "y": 0.0, "radius": 1.0},
    ),
    "field.row_gaps[]": ("row_gaps", {"row": 0, "start": 1.0, "end": 2.0}),
}


def preset_values(key: str) -> tuple[str, dict[str, Any]]:
    """The preset a bad value is tried on, and the values of table ``key`` there."""
    preset = "random_field" if key == "randomize" else "default"
    values: Any = to_dict(PRESETS[preset]())
    if key in ENTRIES:
        return preset, ENTRIES[key][1]
    for part in filter(None, key.split(".")):
        values = values[part]
    return preset, values


def bad_scalar(hint: Any, limits: Limits, values: dict[str, Any]) -> st.SearchStrategy:
    """Values of one number or string outside ``limits``, or of the wrong type."""
    if typing.get_origin(hint) is typing.Literal or limits.choices is not None:
        allowed = typing.get_args(hint) if limits.choices is None else limits.choices
        return st.text(max_size=12).filter(lambda text: text not in allowed) | st.integers()
    options = [st.text(max_size=5), st.booleans(), st.none()]
    low, high = bound(limits.low, values, max), bound(limits.high, values, min)
    if hint is int:
        options.append(
            st.floats(allow_nan=False).filter(lambda x: x != int(x) if math.isfinite(x) else True)
        )
        if not math.isinf(low):
            options.append(st.integers(max_value=math.floor(low) - (0 if limits.low_open else 1)))
        if not math.isinf(high):
            options.append(st.integers(min_value=math.ceil(high) + (0 if limits.high_open else 1)))
    else:
        options.append(st.sampled_from([math.nan, math.inf, -math.inf]))
        if not math.isinf(low):
            options.append(
                st.floats(max_value=low, exclude_max=not limits.low_open, allow_nan=False)
            )
        if not math.isinf(high):
            options.append(
                st.floats(min_value=high, exclude_min=not limits.high_open, allow_nan=False)
            )
    return st.one_of(options)


@st.composite
def bad_value(draw: Any, hint: Any, limits: Limits, values: dict[str, Any]) -> Any:
    """A value outside the limits of a field: a scalar, or a tuple with one thing wrong."""
    if typing.get_origin(hint) is not tuple:
        return draw(bad_scalar(hint, limits, values))
    args = typing.get_args(hint)
    element_hint = args[0]
    good = scalar(element_hint, limits, values, None)
    if len(args) == 2 and args[1] is Ellipsis:
        least, most = limits.items or (0, None)
        ways = ["element", "not a list"]
        ways += ["too few"] if least > 0 else []
        ways += ["too many"] if most is not None else []
        way = draw(st.sampled_from(ways))
        if way == "too few":
            return draw(st.lists(good, max_size=least - 1))
        if way == "too many":
            return [draw(good)] * (most + 1)
        if way == "not a list":
            return draw(st.floats(allow_nan=False) | st.text(max_size=5))
        items = draw(st.lists(good, min_size=max(least, 1), max_size=max(least, 3)))
        index = draw(st.integers(0, len(items) - 1))
        items[index] = draw(bad_scalar(element_hint, limits, values))
        return items
    # a fixed-length pair
    way = draw(
        st.sampled_from(["low", "high", "length"] + (["reversed"] if limits.ordered else []))
    )
    if way == "length":
        return draw(st.lists(good, max_size=3).filter(lambda items: len(items) != 2))
    if way == "reversed":
        low, high = draw(st.tuples(good, good).filter(lambda p: p[0] != p[1]).map(sorted))
        return [high, low]
    pair = [draw(good), draw(good)]
    pair[0 if way == "low" else 1] = draw(bad_scalar(element_hint, limits, values))
    return pair


def nest(key: str, name: str, value: Any) -> dict[str, Any]:
    """The override that sets key ``name`` of table ``key`` to ``value``."""
    if key in ENTRIES:
        name_of_list, entry = ENTRIES[key]
        return {"field": {name_of_list: [{**entry, name: value}]}}
    override: dict[str, Any] = {name: value}
    for part in reversed(list(filter(None, key.split(".")))):
        override = {part: override}
    return override


@settings(max_examples=50)
@given(data=st.data())
def test_out_of_range_values_raise_config_error_naming_their_key(data: st.DataObject) -> None:
    key, f, hint, limits = data.draw(st.sampled_from(KEYS), label="key")
    preset, values = preset_values(key)
    value = data.draw(bad_value(hint, limits, values), label="value")
    override = {"base": preset, **nest(key, f.name, value)}
    dotted = ".".join(filter(None, ("scenario", key.replace("[]", "[0]"), f.name)))
    with pytest.raises(ConfigError) as error:
        load_scenario("default", override)
    message = str(error.value)
    assert message.startswith(dotted), message
    assert len(message) < 300, message
