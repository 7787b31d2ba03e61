"""Derives a field's layout from its files — the rows a planting map gives, or the rows around a
recorded mission (``field.rows_from: waypoints``) — and checks that a field holds it.

Both the scenario's own check (:class:`~cropnav_gym.envs.scenario.Scenario`) and the loader
that sets the keys a map gives (:mod:`cropnav_gym.envs.scenario_loader`) read the layout here.
"""

from __future__ import annotations

from typing import Any

from cropnav_gym.config import ConfigError, FieldError, from_dict
from cropnav_gym.sim.field import FieldSpec
from cropnav_gym.sim.mission import MissionSpec
from cropnav_gym.sim.planting import PlantingMap, read_planting_map, rows_from_waypoints


def layout_plan(
    rows_from: str,
    planting_map: str | None,
    waypoints_file: str | None,
    row_spacing: float,
    margin: float,
    plant_spacing: float,
) -> tuple[PlantingMap, str] | None:
    """The layout the field's files give and where it comes from (for messages): the
    planting map's, or with ``rows_from: waypoints`` the rows around the recorded mission
    (``row_spacing`` apart, ``margin`` inside the waypoints); None when the field's keys lay
    the rows.

    Raises:
        FieldError: keyed by its dotted path: the file's problem, a layout that no field
            holds (:func:`_check_fits`, planted ``plant_spacing`` apart), or rows from
            waypoints with a planting map too or without a waypoint file.
    """
    if rows_from == "waypoints":
        if planting_map:
            raise FieldError(
                "field.rows_from",
                f"waypoints lays the rows where no planting map exists, but "
                f"field.planting_map is {planting_map}: use one of them",
            )
        if not waypoints_file:
            raise FieldError(
                "field.rows_from", "waypoints needs the recorded mission: mission.waypoints_file"
            )
        try:
            plan = rows_from_waypoints(waypoints_file, row_spacing, margin)
        except FieldError as err:
            raise FieldError(f"mission.{err.key}", err.reason) from None
        _check_fits(plan, "mission.waypoints_file", waypoints_file, plant_spacing)
        return plan, f"the rows around the waypoints {waypoints_file} (field.rows_from)"
    if not planting_map:
        return None
    try:
        plan = read_planting_map(planting_map)
    except FieldError as err:
        raise FieldError(f"field.{err.key}", err.reason) from None
    _check_fits(plan, "field.planting_map", planting_map, plant_spacing)
    return plan, f"the planting map {planting_map}"


def _check_fits(plan: PlantingMap, key: str, path: str, plant_spacing: float) -> None:
    """Check that a field holds the layout the file ``path`` gives, planted ``plant_spacing``
    apart: the limits of the keys it sets (rows of at most 2 km, say) and of the seeds planted.

    Raises:
        FieldError: keyed ``key`` (the file's), naming the file and the limit its layout
            breaks: the user never wrote the key the limit belongs to.
    """

    def fail(what: str) -> FieldError:
        return FieldError(key, f"{path}: no field holds its layout {what}")

    # the user's plant spacing, for the seeds' limit (and no jitter: its limit follows the
    # spacing, and the field's own is checked with it later)
    planting = {"plant_spacing": plant_spacing, "plant_jitter": 0.0}
    try:
        from_dict(FieldSpec, {**plan.field_keys(), **planting}, "field")
    except ConfigError as err:
        raise fail(f"(planted field.plant_spacing {plant_spacing:g} apart): {err}") from None
    try:
        MissionSpec(origin=plan.origin, row_bearing=plan.bearing)
    except FieldError as err:
        raise fail(f"in mission.{err.key}: {err.reason}") from None


def planted(plan: PlantingMap) -> dict[str, Any]:
    """The dotted keys a planting map (or the rows around the waypoints) sets, with their
    values."""
    keys = {f"field.{key}": value for key, value in plan.field_keys().items()}
    return {**keys, "mission.origin": plan.origin, "mission.row_bearing": plan.bearing}


def same_value(a: Any, b: Any) -> bool:
    """Whether a key's two values are equal, a tuple equal to a list of its items (YAML's)."""
    if isinstance(a, tuple | list) and isinstance(b, tuple | list):
        return list(a) == list(b)
    return bool(a == b)
