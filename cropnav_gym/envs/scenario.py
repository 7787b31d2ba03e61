"""Scenarios: everything an environment is built from, as one typed, validated config.

A scenario is given as a preset name, a YAML file or a dict. A YAML file or dict overrides the
environment's own preset key by key (a YAML file may name another preset as its ``base``), e.g.::

    gym.make("CropNav-Serpentine-v0", scenario={"field": {"curve": "sine", "curve_amplitude": 1.0}})

Unknown keys and out-of-range values raise :class:`cropnav_gym.config.ConfigError` naming the
dotted key (``scenario.field.row_spacing: must be in [0.4, 2.0], got 5.0``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from cropnav_gym.config import (
    ConfigError,
    check_range,
    deep_merge,
    from_dict,
    load_yaml,
    to_dict,
)
from cropnav_gym.sensors import CompassSpec, GnssSpec, ImuSpec, LidarSpec, OdometrySpec
from cropnav_gym.sim.field import TERRAINS, FieldSpec
from cropnav_gym.sim.mission import MissionSpec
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
    stuck_window: float = 30.0  # [s] long enough for a recovery manoeuvre to work first
    stuck_progress: float = 0.5  # [m] mission progress needed within the window
    corridor: float = 2.0  # [m] farther than this from the mission path = lost (≈ 2.5 lanes)
    place_ahead: float = 1.0  # [m] the robot is put back this far ahead of its best progress
    goal_tolerance: float = 0.5  # [m] mission complete within this arc length of the end

    def __post_init__(self) -> None:
        check_range("stuck_window", self.stuck_window, 1.0, 3600.0)
        check_range("stuck_progress", self.stuck_progress, 0.0, 100.0)
        check_range("corridor", self.corridor, 0.2, 100.0)
        check_range("place_ahead", self.place_ahead, 0.0, 20.0)
        check_range("goal_tolerance", self.goal_tolerance, 0.01, 20.0)


@dataclass(frozen=True)
class RewardSpec:
    """Weights of the reward terms (each term is reported in ``info["rewards"]``)."""

    progress: float = 1.0  # per metre of new progress along the mission path
    contact: float = -0.5  # per plant contact begun
    intervention: float = -20.0  # per intervention
    completion: float = 50.0  # once, when the mission is complete


@dataclass(frozen=True)
class RandomizeSpec:
    """Domain randomisation: ranges drawn uniformly at every reset (CropNav-RandomField-v0)."""

    rows: tuple[int, int] = (4, 8)  # [-] rows in the plot
    row_length: tuple[float, float] = (30.0, 90.0)  # [m]
    row_spacing: tuple[float, float] = (0.70, 0.80)  # [m]
    plant_spacing: tuple[float, float] = (0.13, 0.22)  # [m]
    emergence: tuple[float, float] = (0.80, 0.97)  # [-]
    long_gap_rate: tuple[float, float] = (0.0, 0.03)  # [1/m]
    canopy_closure: tuple[float, float] = (0.4, 0.95)  # [-]
    curve_amplitude: tuple[float, float] = (0.0, 1.5)  # [m] sine rows, random sign
    curve_wavelength: tuple[float, float] = (50.0, 150.0)  # [m]
    headland_terrains: tuple[str, ...] = ("soil", "grass", "wet_grass", "gravel")
    random_patches: tuple[int, int] = (0, 4)  # [-]
    gnss_bias_std: tuple[float, float] = (0.2, 0.7)  # [m]
    mu_nominal: tuple[float, float] = (0.85, 1.0)  # [-]
    nu_nominal: tuple[float, float] = (0.65, 0.95)  # [-]
    mission_lanes: tuple[int, int] = (1, 3)  # [-] lanes in the random mission

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "headland_terrains":
                bad = [t for t in value if t not in TERRAINS]
                if not value or bad:
                    raise ValueError(f"headland_terrains: unknown or empty {bad or value}")
            elif value[0] > value[1]:
                raise ValueError(f"{f.name}: low {value[0]} > high {value[1]}")
        if self.rows[0] < 2:
            raise ValueError("rows: need at least 2 rows")
        if self.mission_lanes[0] < 1:
            raise ValueError("mission_lanes: need at least 1 lane")

    def draw(self, scenario: Scenario, rng: np.random.Generator) -> Scenario:
        """A concrete scenario with every randomised parameter drawn from ``rng``."""

        def uniform(bounds: tuple[float, float]) -> float:
            return float(rng.uniform(bounds[0], bounds[1]))

        def integer(bounds: tuple[int, int]) -> int:
            return int(rng.integers(bounds[0], bounds[1] + 1))

        amplitude = uniform(self.curve_amplitude) * (1.0 if rng.random() < 0.5 else -1.0)
        fld = dataclasses.replace(
            scenario.field,
            rows_per_plot=(integer(self.rows),),
            row_length=uniform(self.row_length),
            row_spacing=uniform(self.row_spacing),
            plant_spacing=uniform(self.plant_spacing),
            emergence=uniform(self.emergence),
            long_gap_rate=uniform(self.long_gap_rate),
            canopy_closure=uniform(self.canopy_closure),
            curve="sine" if amplitude else "straight",
            curve_amplitude=amplitude,
            curve_wavelength=uniform(self.curve_wavelength),
            headland_terrain=self.headland_terrains[int(rng.integers(len(self.headland_terrains)))],
            random_patches=integer(self.random_patches),
        )
        robot = dataclasses.replace(
            scenario.robot, mu_nominal=uniform(self.mu_nominal), nu_nominal=uniform(self.nu_nominal)
        )
        gnss = dataclasses.replace(scenario.sensors.gnss, bias_std=uniform(self.gnss_bias_std))
        sensors = dataclasses.replace(scenario.sensors, gnss=gnss)
        lanes = min(integer(self.mission_lanes), fld.rows_per_plot[0] - 1)
        mission = dataclasses.replace(scenario.mission, pattern="random", n_lanes=lanes, lanes=())
        return dataclasses.replace(
            scenario, field=fld, robot=robot, sensors=sensors, mission=mission, randomize=None
        )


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
    control_period: float = 0.1  # [s] one env step
    physics_rate: float = 100.0  # [Hz] pymunk substeps (also the IMU sample rate)

    def __post_init__(self) -> None:
        check_range("control_period", self.control_period, 0.01, 1.0)
        check_range("physics_rate", self.physics_rate, 20.0, 2000.0)
        substeps = self.control_period * self.physics_rate
        if abs(substeps - round(substeps)) > 1e-6:
            raise ValueError("control_period: must be a whole number of physics substeps")
        # the IMU samples the physics: a whole number of substeps per sample, of samples per step
        per_sample = self.physics_rate / self.sensors.imu.rate
        per_step = self.control_period * self.sensors.imu.rate
        if abs(per_sample - round(per_sample)) > 1e-6 or abs(per_step - round(per_step)) > 1e-6:
            raise ValueError(
                "sensors.imu.rate: must divide physics_rate and give a whole number of samples "
                "per control_period"
            )

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)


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


def load_scenario(
    preset: str = "default", override: str | Path | dict[str, Any] | Scenario | None = None
) -> Scenario:
    """The scenario of ``preset`` with ``override`` applied (see the module docstring)."""
    if preset not in PRESETS:
        raise ConfigError(f"preset: unknown {preset!r}; known: {', '.join(PRESETS)}")
    if override is None:
        return PRESETS[preset]()
    if isinstance(override, Scenario):
        return override
    if isinstance(override, str) and override in PRESETS:
        return PRESETS[override]()
    if isinstance(override, str | Path):
        path = Path(override)
        if path.suffix not in (".yaml", ".yml") and not path.exists():
            raise ConfigError(
                f"scenario: {str(override)!r} is neither a preset ({', '.join(PRESETS)}) "
                "nor a YAML file"
            )
        data = load_yaml(path)
        base = data.pop("base", preset)
        if base not in PRESETS:
            raise ConfigError(f"{path}: base: unknown preset {base!r}")
        data.setdefault("name", path.stem)
        return _merge(PRESETS[base](), data, str(path))
    if isinstance(override, dict):
        data = dict(override)
        base = data.pop("base", preset)
        if base not in PRESETS:
            raise ConfigError(f"scenario.base: unknown preset {base!r}")
        return _merge(PRESETS[base](), data, "scenario")
    raise ConfigError(f"scenario: expected a preset name, YAML path or dict, got {override!r}")


def _merge(base: Scenario, data: dict[str, Any], where: str) -> Scenario:
    merged = deep_merge(base.to_dict(), data)
    try:
        return from_dict(Scenario, merged, "scenario")
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}" if where != "scenario" else str(err)) from err
