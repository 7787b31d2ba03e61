"""Loads a scenario from a preset name, a YAML file, the name of a shipped scenario or a dict.

A scenario is given as a preset name, a YAML file, the name of one of the repository's
``envs/*.yaml`` (``"gappy_stand"``, shipped with the package: :mod:`cropnav_gym.shipped`) or a
dict. A YAML file or dict overrides the environment's own preset key by key (a YAML file may name
another preset as its ``base``), e.g.::

    gym.make("CropNav-Serpentine-v0", scenario={"field": {"curve": "sine", "curve_amplitude": 1.0}})

A file that is not a YAML mapping, an unknown preset or base, and keys that a planting map sets
otherwise than the map raise :class:`cropnav_gym.config.ConfigError` when the env is made, led
by the file or the dotted key; the keys' own checks are the scenario's
(:mod:`cropnav_gym.envs.scenario`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from cropnav_gym import shipped
from cropnav_gym.config import (
    ConfigError,
    FieldError,
    check_range,
    deep_merge,
    from_dict,
    limits_of,
    load_yaml,
    short_repr,
    type_hints,
)
from cropnav_gym.envs.scenario import PRESETS, Scenario
from cropnav_gym.envs.scenario_layout import layout_plan, planted, same_value
from cropnav_gym.geo.frame import distance
from cropnav_gym.sim.field import FieldSpec
from cropnav_gym.sim.mission import MissionSpec


def load_scenario(
    preset: str = "default", override: str | Path | dict[str, Any] | Scenario | None = None
) -> Scenario:
    """The scenario of ``preset`` with ``override`` applied (see the module docstring).

    Raises:
        ConfigError: naming the file or the dotted key, for an unknown preset, a file that
            cannot be read as a YAML mapping, an unknown key or a bad value.
    """
    _check_preset("preset", preset)
    if override is None:
        return PRESETS[preset]()
    if isinstance(override, Scenario):
        return override
    if isinstance(override, str) and override in PRESETS:
        return PRESETS[override]()
    if isinstance(override, str | Path):
        if not str(override):
            raise ConfigError("scenario: the path is empty")
        path = Path(override)
        if not _exists(path) and isinstance(override, str):
            path = _shipped_scenario(override) or path
        if path.suffix not in (".yaml", ".yml") and not _exists(path):
            raise ConfigError(
                f"scenario: {short_repr(str(override))} is neither a preset "
                f"({', '.join(PRESETS)}), a scenario of envs/ "
                f"({', '.join(shipped.scenario_names())}) nor a YAML file"
            )
        data = load_yaml(path)
        if not data:
            raise ConfigError(
                f"{path}: holds no keys (an empty file?): write the keys that differ from its "
                f"base preset, or base: {preset} alone for the preset as it is"
            )
        _relative_to(path.parent, data)
        base = data.pop("base", preset)
        _check_preset(f"{path}: base", base)
        data.setdefault("name", path.stem)
        return _merge(PRESETS[base](), data, str(path))
    if isinstance(override, dict):
        data = dict(override)
        base = data.pop("base", preset)
        _check_preset("scenario.base", base)
        return _merge(PRESETS[base](), data, "scenario")
    raise ConfigError(
        f"scenario: expected a preset name, YAML path or dict, got {type(override).__name__}"
    )


def _exists(path: Path) -> bool:
    """Whether ``path`` exists; False for a path the system refuses (too long, say), which
    :func:`cropnav_gym.config.load_yaml` then names."""
    try:
        return path.exists()
    except OSError:
        return False


def _shipped_scenario(name: str) -> Path | None:
    try:
        return shipped.scenario_file(name)
    except (OSError, ValueError):  # a name no file can have
        return None


def _relative_to(folder: Path, data: dict[str, Any]) -> None:
    """Resolve a scenario file's relative ``mission.waypoints_file`` and
    ``field.planting_map`` against its folder."""
    for section, key in (("mission", "waypoints_file"), ("field", "planting_map")):
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str):
            name = table[key]
            if name and not Path(name).is_absolute():
                data[section] = {**table, key: str(folder / name)}


#: [m] How far a scenario's mission.origin may lie from the start of a planting map's first row.
_ORIGIN_TOLERANCE = 0.01


def _plant_from_map(merged: dict[str, Any], data: dict[str, Any]) -> None:
    """Set the keys a planting map gives
    (:func:`~cropnav_gym.envs.scenario_layout.planted`) in the merged scenario ``merged``;
    ``data``, the override, may repeat them only with the map's values.

    Raises:
        ConfigError: naming the map and its problem, or a key of ``data`` that the map sets
            otherwise.
    """
    field, mission = merged.get("field"), merged.get("mission")
    if not isinstance(field, dict) or not isinstance(mission, dict):
        return  # from_dict names what is wrong
    path, rows_from = field.get("planting_map"), field.get("rows_from", "keys")
    waypoints_file = mission.get("waypoints_file")
    if rows_from != "waypoints" and (not isinstance(path, str) or not path.strip()):
        return  # no map, or a key of the wrong type or empty: from_dict names it
    given_field = data.get("field") if isinstance(data.get("field"), dict) else {}
    if rows_from == "waypoints" and "row_spacing" not in given_field:
        raise ConfigError(
            "scenario.field.rows_from: waypoints needs field.row_spacing, given: the waypoints "
            "hold the lanes the robot drove, not how far apart the rows are"
        )
    row_spacing = _within(FieldSpec, "row_spacing", field.get("row_spacing"))
    margin = _within(MissionSpec, "waypoint_margin", mission.get("waypoint_margin"))
    plant_spacing = _within(FieldSpec, "plant_spacing", field.get("plant_spacing"))
    if row_spacing is None or margin is None or plant_spacing is None:
        return  # a value out of its limits: from_dict names it, before the map is read
    if waypoints_file is not None and not isinstance(waypoints_file, str):
        return
    try:
        found = layout_plan(
            str(rows_from),
            path if isinstance(path, str) else None,
            waypoints_file,
            row_spacing,
            margin,
            plant_spacing,
        )
    except FieldError as err:
        raise ConfigError(f"scenario.{err.key}: {err.reason}") from None
    if found is None:
        return
    plan, source = found
    for key, value in planted(plan).items():
        section, name = key.split(".")
        given = data.get(section, {}).get(name) if isinstance(data.get(section), dict) else None
        if key == "mission.origin" and _is_lat_lon(given):
            far = distance(*plan.origin, *given)
            if far > _ORIGIN_TOLERANCE:
                raise ConfigError(
                    f"scenario.{key}: {short_repr(given)} is {far:.3g} m from the start of "
                    f"the first row {list(plan.origin)} ({source}): leave it out"
                )
        elif given is not None and not same_value(given, value):
            raise ConfigError(
                f"scenario.{key}: {short_repr(given)} differs from {short_repr(value)}, given "
                f"by {source}: leave it out"
            )
        if isinstance(merged.get(section), dict):
            merged[section][name] = list(value) if isinstance(value, tuple) else value


def _is_lat_lon(value: Any) -> bool:
    """Whether ``value`` is a [lat, lon] pair of degrees."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        return False
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        return False
    return abs(value[0]) <= 90.0 and abs(value[1]) <= 180.0


def _within(cls: type, name: str, value: Any) -> float | None:
    """``value`` as a float when it lies within the limits field ``name`` of ``cls`` declares,
    else None."""
    limits = limits_of(cls, name)
    assert limits is not None and isinstance(limits.low, float) and isinstance(limits.high, float)
    try:
        check_range(
            name,
            value,
            limits.low,
            limits.high,
            low_open=limits.low_open,
            high_open=limits.high_open,
        )
    except FieldError:
        return None
    return float(value)


def _check_preset(key: str, name: Any) -> None:
    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(f"{key}: unknown preset {short_repr(name)}; known: {', '.join(PRESETS)}")


def _without_empty_sections(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    """``data`` less the sections of ``cls`` given as null: ``field:`` with every key under it
    commented out changes nothing, rather than putting the section's defaults in place of the
    preset's (a section that may be null itself, ``randomize``, keeps its null)."""
    hints = type_hints(cls)
    kept = {}
    for key, value in data.items():
        hint = hints.get(key) if isinstance(key, str) else None
        if value is None and dataclasses.is_dataclass(hint):
            continue
        if isinstance(value, dict) and dataclasses.is_dataclass(hint):
            value = _without_empty_sections(hint, value)  # type: ignore[arg-type]
        kept[key] = value
    return kept


def _merge(base: Scenario, data: dict[str, Any], where: str) -> Scenario:
    data = _without_empty_sections(Scenario, data)
    merged = deep_merge(base.to_dict(), data)
    try:
        _plant_from_map(merged, data)
        return from_dict(Scenario, merged, "scenario")
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}" if where != "scenario" else str(err)) from err
