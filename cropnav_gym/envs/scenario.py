"""Scenarios: everything an environment is built from, as one typed, validated config.

:class:`Scenario` holds the field, the robot and its sensors, the mission, the simulated person,
the reward weights and the domain randomisation (:class:`RandomizeSpec`); :data:`PRESETS` names
the environments' own. :func:`cropnav_gym.envs.scenario_loader.load_scenario` makes one from a
preset, a YAML file or a dict.

Every key declares its allowed values where its dataclass defines it (``bounded``, ``one_of``
and ``drawn`` of :mod:`cropnav_gym.config`); the reference ``docs/scenarios.md`` is generated
from the same declarations (:mod:`cropnav_gym.envs.scenario_docs`). Unknown keys, out-of-range
values, a randomised range reaching outside the key it draws, a mission beyond the field and a
field too large to build all raise :class:`cropnav_gym.config.ConfigError` when the env is made,
led by the file or the dotted key (``scenario.field.row_spacing: must be in [0.4, 2.0], got
5.0``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from cropnav_gym.config import (
    FieldError,
    bounded,
    check_limits,
    drawn,
    short_repr,
    to_dict,
    type_hints,
)
from cropnav_gym.envs.scenario_layout import layout_plan, planted, same_value
from cropnav_gym.sensors import CompassSpec, GnssSpec, ImuSpec, LidarSpec, OdometrySpec
from cropnav_gym.sim.field import Field, FieldSpec, RowGap, TerrainPatch
from cropnav_gym.sim.mission import MAX_WAYPOINTS, MissionSpec, file_waypoints
from cropnav_gym.sim.robot import RobotSpec


@dataclass(frozen=True)
class SensorsSpec:
    """The robot's sensor suite (DESIGN §2)."""

    lidar: LidarSpec = dataclasses.field(default_factory=LidarSpec)
    gnss: GnssSpec = dataclasses.field(default_factory=GnssSpec)
    compass: CompassSpec = dataclasses.field(default_factory=CompassSpec)
    imu: ImuSpec = dataclasses.field(default_factory=ImuSpec)
    odometry: OdometrySpec = dataclasses.field(default_factory=OdometrySpec)


@dataclass(frozen=True)
class InterventionSpec:
    """The simulated person: when they step in, and what they do."""

    mode: Literal["place", "terminate"] = "place"  # place: count it and carry the robot on
    # [s] long enough for a recovery manoeuvre to work first
    stuck_window: float = bounded(30.0, 1.0, 3600.0)
    stuck_progress: float = bounded(
        0.5, 0.0, 100.0
    )  # [m] mission progress needed within the window
    # [m] farther than this from the mission path = lost (≈ 2.5 lanes)
    corridor: float = bounded(2.0, 0.2, 100.0)
    # [m] the robot is put back this far ahead of its best progress
    place_ahead: float = bounded(1.0, 0.0, 20.0)
    # [m] mission complete within this arc length of the end
    goal_tolerance: float = bounded(0.5, 0.01, 20.0)

    def __post_init__(self) -> None:
        check_limits(self)


@dataclass(frozen=True)
class RewardSpec:
    """Weights of the reward terms (each term is reported in ``info["rewards"]``).

    Each weight is at most 10⁶ in size: a finite weight is not enough, a sum of terms
    of 10³⁰⁸ overflows, and PPO cannot learn from a reward of infinity.
    """

    progress: float = bounded(1.0, -1e6, 1e6)  # per metre of new progress along the mission path
    contact: float = bounded(-0.5, -1e6, 1e6)  # per plant contact begun
    intervention: float = bounded(-20.0, -1e6, 1e6)  # per intervention
    completion: float = bounded(50.0, -1e6, 1e6)  # once, when the mission is complete

    def __post_init__(self) -> None:
        check_limits(self)


def _drawn(default: tuple[Any, ...], cls: type, name: str, **overrides: Any) -> Any:
    """A range of ``RandomizeSpec`` that draws field ``name`` of the section ``cls``."""
    return drawn(default, cls, name, f"{_SECTIONS[cls]}.{name}", **overrides)


_SECTIONS: dict[type, str] = {
    FieldSpec: "field",
    RobotSpec: "robot",
    GnssSpec: "sensors.gnss",
    MissionSpec: "mission",
}


@dataclass(frozen=True)
class RandomizeSpec:
    """Domain randomisation: ranges drawn uniformly at every reset (CropNav-RandomField-v0).

    Each range lies within the limits of the parameter it draws, so every draw is a valid
    scenario; the scenario checks the combinations at the ends of the ranges too.
    """

    rows: tuple[int, int] = _drawn((4, 8), FieldSpec, "rows_per_plot")  # [-] rows in the plot
    row_length: tuple[float, float] = _drawn((30.0, 90.0), FieldSpec, "row_length")  # [m]
    row_spacing: tuple[float, float] = _drawn((0.70, 0.80), FieldSpec, "row_spacing")  # [m]
    plant_spacing: tuple[float, float] = _drawn((0.13, 0.22), FieldSpec, "plant_spacing")  # [m]
    emergence: tuple[float, float] = _drawn((0.80, 0.97), FieldSpec, "emergence")  # [-]
    long_gap_rate: tuple[float, float] = _drawn((0.0, 0.03), FieldSpec, "long_gap_rate")  # [1/m]
    canopy_closure: tuple[float, float] = _drawn((0.4, 0.95), FieldSpec, "canopy_closure")  # [-]
    # [m] sine rows, random sign
    curve_amplitude: tuple[float, float] = _drawn((0.0, 1.5), FieldSpec, "curve_amplitude")
    # [m]
    curve_wavelength: tuple[float, float] = _drawn((50.0, 150.0), FieldSpec, "curve_wavelength")
    # drawn uniformly
    headland_terrains: tuple[str, ...] = _drawn(
        ("soil", "grass", "wet_grass", "gravel"), FieldSpec, "headland_terrain"
    )
    random_patches: tuple[int, int] = _drawn((0, 4), FieldSpec, "random_patches")  # [-]
    gnss_bias_std: tuple[float, float] = _drawn((0.2, 0.7), GnssSpec, "bias_std")  # [m]
    mu_nominal: tuple[float, float] = _drawn((0.85, 1.0), RobotSpec, "mu_nominal")  # [-]
    nu_nominal: tuple[float, float] = _drawn((0.65, 0.95), RobotSpec, "nu_nominal")  # [-]
    # [-] lanes in the random mission
    mission_lanes: tuple[int, int] = _drawn((1, 3), MissionSpec, "n_lanes", low=1)

    def __post_init__(self) -> None:
        check_limits(self)

    def draw(self, scenario: Scenario, rng: np.random.Generator) -> Scenario:
        """A concrete scenario with every randomised parameter drawn from ``rng``."""

        def uniform(bounds: tuple[float, float]) -> float:
            return float(rng.uniform(bounds[0], bounds[1]))

        def integer(bounds: tuple[int, int]) -> int:
            return int(rng.integers(bounds[0], bounds[1] + 1))

        amplitude = uniform(self.curve_amplitude) * (1.0 if rng.random() < 0.5 else -1.0)
        values = {
            "rows": integer(self.rows),
            "row_length": uniform(self.row_length),
            "row_spacing": uniform(self.row_spacing),
            "plant_spacing": uniform(self.plant_spacing),
            "emergence": uniform(self.emergence),
            "long_gap_rate": uniform(self.long_gap_rate),
            "canopy_closure": uniform(self.canopy_closure),
            "curve_amplitude": amplitude,
            "curve_wavelength": uniform(self.curve_wavelength),
            "headland_terrains": self.headland_terrains[
                int(rng.integers(len(self.headland_terrains)))
            ],
            "random_patches": integer(self.random_patches),
            "mu_nominal": uniform(self.mu_nominal),
            "nu_nominal": uniform(self.nu_nominal),
            "gnss_bias_std": uniform(self.gnss_bias_std),
            "mission_lanes": integer(self.mission_lanes),
        }
        return self.apply(scenario, values)

    @staticmethod
    def apply(scenario: Scenario, values: dict[str, Any]) -> Scenario:
        """``scenario`` with one value for each range of a ``RandomizeSpec`` (by its key).

        Raises:
            FieldError: a value that the section it sets rejects, keyed by that section.
        """
        amplitude = values["curve_amplitude"]
        fld = _replace(
            "field",
            scenario.field,
            rows_per_plot=(values["rows"],),
            row_length=values["row_length"],
            row_spacing=values["row_spacing"],
            plant_spacing=values["plant_spacing"],
            emergence=values["emergence"],
            long_gap_rate=values["long_gap_rate"],
            canopy_closure=values["canopy_closure"],
            curve="sine" if amplitude else "straight",
            curve_amplitude=amplitude,
            curve_wavelength=values["curve_wavelength"],
            headland_terrain=values["headland_terrains"],
            random_patches=values["random_patches"],
        )
        robot = _replace(
            "robot",
            scenario.robot,
            mu_nominal=values["mu_nominal"],
            nu_nominal=values["nu_nominal"],
        )
        gnss = _replace("sensors.gnss", scenario.sensors.gnss, bias_std=values["gnss_bias_std"])
        sensors = dataclasses.replace(scenario.sensors, gnss=gnss)
        lanes = min(values["mission_lanes"], fld.rows_per_plot[0] - 1)
        mission = _replace("mission", scenario.mission, pattern="random", n_lanes=lanes, lanes=())
        return dataclasses.replace(
            scenario, field=fld, robot=robot, sensors=sensors, mission=mission, randomize=None
        )

    def check(self, scenario: Scenario) -> None:
        """Check that ``scenario`` is valid wherever the ranges draw it.

        Each parameter's range is checked on its own by the limits it declares; what remains
        are the relations between parameters (plant_jitter against the plant spacing, the
        field's size). Each relation is monotonic in the parameters it involves, so the
        scenarios at the low ends, at the high ends and the largest field bound them all.

        Raises:
            FieldError: keyed ``randomize``, naming the corner and the key that fails there.
        """
        low = {f.name: getattr(self, f.name)[0] for f in dataclasses.fields(self)}
        high = {f.name: getattr(self, f.name)[-1] for f in dataclasses.fields(self)}
        largest = {**high, "plant_spacing": self.plant_spacing[0]}
        corners = (
            ("the low ends of its ranges", low),
            ("the high ends of its ranges", high),
            ("its largest field (most rows, longest rows, densest planting)", largest),
        )
        for corner, values in corners:
            try:
                self.apply(scenario, values)
            except FieldError as err:
                raise FieldError("randomize", f"at {corner}: {err}") from None


def _replace(section: str, spec: Any, **changes: Any) -> Any:
    try:
        return dataclasses.replace(spec, **changes)
    except FieldError as err:
        key = f"{section}.{err.key}" if err.key else section
        raise FieldError(key, err.reason) from None


@dataclass(frozen=True)
class Scenario:
    """A complete environment definition."""

    name: str = "custom"  # label used in logs, tables and plots
    field: FieldSpec = dataclasses.field(default_factory=FieldSpec)
    robot: RobotSpec = dataclasses.field(default_factory=RobotSpec)
    sensors: SensorsSpec = dataclasses.field(default_factory=SensorsSpec)
    mission: MissionSpec = dataclasses.field(default_factory=MissionSpec)
    intervention: InterventionSpec = dataclasses.field(default_factory=InterventionSpec)
    reward: RewardSpec = dataclasses.field(default_factory=RewardSpec)
    randomize: RandomizeSpec | None = None  # drawn anew at every reset when set
    # [s] one env step
    control_period: float = bounded(
        0.1, 0.01, 1.0, note="a whole number of physics substeps and of IMU samples"
    )
    # [Hz] pymunk substeps (also the IMU sample rate)
    physics_rate: float = bounded(100.0, 20.0, 2000.0, note="a multiple of sensors.imu.rate")

    def __post_init__(self) -> None:
        check_limits(self)
        substeps = self.control_period * self.physics_rate
        if abs(substeps - round(substeps)) > 1e-6:
            raise FieldError("control_period", "must be a whole number of physics substeps")
        # the IMU samples the physics: a whole number of substeps per sample, of samples per step
        per_sample = self.physics_rate / self.sensors.imu.rate
        per_step = self.control_period * self.sensors.imu.rate
        if abs(per_sample - round(per_sample)) > 1e-6 or abs(per_step - round(per_step)) > 1e-6:
            raise FieldError(
                "sensors.imu.rate",
                "must divide physics_rate and give a whole number of samples per control_period",
            )
        for key, value in (
            ("field.planting_map", self.field.planting_map),
            ("mission.waypoints_file", self.mission.waypoints_file),
        ):
            if isinstance(value, str) and not value.strip():
                raise FieldError(key, "the path is empty: name a file, or leave the key out")
        if self.field.planting_map or self.field.rows_from == "waypoints":
            self._check_planting_map()
        if self.sensors.gnss.report == "latlon" and self.mission.frame() is None:
            raise FieldError(
                "sensors.gnss.report",
                "latlon needs the field's geodetic origin: a planting map, a waypoint file or "
                "mission.origin",
            )
        if self.mission.waypoints_file:
            if self.randomize is not None:
                raise FieldError(
                    "mission.waypoints_file", "a recorded mission needs a fixed field: no randomize"
                )
            # the field's geometry is the same for every seed: check the file against it now
            try:
                file_waypoints(self.mission, Field(self.field, np.random.default_rng(0)))
            except FieldError as err:
                raise FieldError(f"mission.{err.key}", err.reason) from None
        elif self.randomize is None:
            lanes = sum(rows - 1 for rows in self.field.rows_per_plot)
            try:
                self.mission.check_lanes(lanes)
            except FieldError as err:
                source = self.field.planting_map
                if source and err.key == "n_lanes" and not self.mission.n_lanes:
                    # every lane of the map's field, by default: the map's rows are too many
                    raise FieldError(
                        "field.planting_map",
                        f"{source}: its {lanes} lanes (between its rows) are too many to drive "
                        f"all: {err.reason} (set mission.n_lanes, at most {MAX_WAYPOINTS // 2})",
                    ) from None
                given = f" ({lanes} lanes between the rows of {source})" if source else ""
                raise FieldError(f"mission.{err.key}", f"{err.reason}{given}") from None
        else:
            self.randomize.check(self)

    def _check_planting_map(self) -> None:
        """The field and the mission's frame must be the ones the planting map (or the
        waypoints, ``field.rows_from: waypoints``) gives
        (:func:`~cropnav_gym.envs.scenario_loader.load_scenario` sets them)."""
        if self.randomize is not None:
            key = "field.planting_map" if self.field.planting_map else "field.rows_from"
            raise FieldError(key, "a field from files needs a fixed field: no randomize")
        found = layout_plan(
            self.field.rows_from,
            self.field.planting_map,
            self.mission.waypoints_file,
            self.field.row_spacing,
            self.mission.waypoint_margin,
            self.field.plant_spacing,
        )
        assert found is not None  # a planting map or rows from the waypoints
        plan, source = found
        expected = planted(plan)
        actual = {
            "field.rows_per_plot": self.field.rows_per_plot,
            "field.row_spacing": self.field.row_spacing,
            "field.row_length": self.field.row_length,
            "field.curve": self.field.curve,
            "field.curve_radius": self.field.curve_radius,
            "field.plot_gap": self.field.plot_gap,
            "field.row_gaps": [dataclasses.asdict(gap) for gap in self.field.row_gaps],
            "mission.origin": self.mission.origin,
            "mission.row_bearing": self.mission.row_bearing,
        }
        for key, value in expected.items():
            if not same_value(actual[key], value):
                raise FieldError(
                    key,
                    f"{short_repr(actual[key])} differs from {short_repr(value)}, given by "
                    f"{source}: leave it out",
                )

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)


def sections() -> list[tuple[str, type]]:
    """Every table of keys a scenario holds, as (its dotted key, its dataclass): the top level
    (key ``""``), the nested specs in the order of their fields, ``field.terrain_patches[]``
    (each patch of the list) and ``randomize``."""

    def walk(cls: type, key: str) -> list[tuple[str, type]]:
        found = [(key, cls)]
        for name, hint in type_hints(cls).items():
            if dataclasses.is_dataclass(hint):
                found += walk(hint, f"{key}.{name}" if key else name)
        return found

    tables = walk(Scenario, "")
    tables.insert(2, ("field.terrain_patches[]", TerrainPatch))
    tables.insert(3, ("field.row_gaps[]", RowGap))
    return [*tables, ("randomize", RandomizeSpec)]


def _default() -> Scenario:
    return Scenario(
        name="default",
        field=FieldSpec(rows_per_plot=(6,), row_length=40.0),
        mission=MissionSpec(pattern="random", n_lanes=2),
    )


def _serpentine() -> Scenario:
    # the paper's run: 12 waypoints, six lanes of ≈ 90 m, ≈ 580 m in all
    return Scenario(name="serpentine", field=FieldSpec(rows_per_plot=(7,), row_length=90.0))


def _long_path() -> Scenario:
    # the paper's long run: 28 waypoints, 12 lanes in one plot, an open transit, 2 lanes in a
    # second plot, ≈ 1.2 km
    return Scenario(
        name="long_path",
        field=FieldSpec(rows_per_plot=(13, 3), row_length=80.0, plot_gap=12.0),
    )


def _random_field() -> Scenario:
    return dataclasses.replace(_default(), name="random_field", randomize=RandomizeSpec())


#: Preset registry: name -> factory of a fresh Scenario.
PRESETS: dict[str, Callable[[], Scenario]] = {
    "default": _default,
    "serpentine": _serpentine,
    "long_path": _long_path,
    "random_field": _random_field,
}
