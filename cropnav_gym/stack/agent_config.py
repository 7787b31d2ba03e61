"""The stack's config: :class:`AgentConfig`, its ablations, and the keys that moved.

:class:`AgentConfig` holds every parameter of the stack once (``agents/cropnav.yaml`` is a sparse
override of its defaults); :meth:`AgentConfig.ablation` gives the paper's ablations;
:data:`MOVED_KEYS` names the keys a stack YAML once had and where they went, so that an old
file gets a ConfigError saying so. ``cropnav_gym.load(path)`` builds the stack from a YAML.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cropnav_gym.config import ConfigError, check_range, from_dict, load_yaml
from cropnav_gym.geometry import LidarGeometry
from cropnav_gym.stack.control.mpc import MpcConfig
from cropnav_gym.stack.estimation.ekf import EkfConfig
from cropnav_gym.stack.estimation.mhe import MheConfig
from cropnav_gym.stack.failure import FailureConfig
from cropnav_gym.stack.gates import GateConfig
from cropnav_gym.stack.perception.inrow import InRowConfig
from cropnav_gym.stack.perception.rows import RowPerceptionConfig
from cropnav_gym.stack.reference import ReferenceConfig
from cropnav_gym.stack.supervisor import SupervisorConfig

__all__ = ["MOVED_KEYS", "AgentConfig"]


#: Keys a stack config once had, by dotted path -> where the value lives now, or why it is gone.
#: A YAML that sets one gets a ConfigError saying so, not the bare "unknown key".
MOVED_KEYS = {
    "control_mu_min": "moved to mpc.mu_floor (one μ̂ floor, the MPC's)",
    "control_nu_min": "moved to mpc.nu_floor (one ν̂ floor, the MPC's)",
    "mpc.track_width": "moved to track_width (the robot's facts are the stack's, given to the MPC)",
    "mpc.wheel_speed_max": "moved to wheel_speed_max (the robot's facts are the stack's)",
    "reference.horizon": "moved to mpc.horizon (the references are sampled on the MPC's horizon)",
    "reference.dt": "moved to mpc.dt (the references are sampled on the MPC's horizon)",
    **{
        f"lidar.{name}": "the simulator's LiDAR parameter, set in the scenario's sensors.lidar; "
        "the stack takes only the beam geometry (n_beams, fov, range_min, range_max, mount_x)"
        for name in (
            "noise_std",
            "rate",
            "leaf_return_prob",
            "leaf_range_max",
            "occlusion_rate",
            "occlusion_duration",
            "occlusion_width",
            "occlusion_bearing_std",
        )
    },
}


@dataclass(frozen=True)
class AgentConfig:
    """Every parameter of the stack (loadable from YAML, e.g. ``agents/cropnav.yaml``).

    Each parameter has one owner: the robot's facts (``track_width``, ``wheel_speed_max``) and
    the control period are here and are given to the MPC, the recovery buffer and the EKF;
    the MPC's config owns the horizon the references are sampled on and the μ̂, ν̂ floors.
    """

    control_period: float = 0.1  # [s] the env's step
    imu_period: float = 0.01  # [s] IMU sample period
    wheel_speed_max: float = 1.2  # [m/s] the env's action scale, and the MPC's v_max
    track_width: float = 0.27  # [m] L
    mu_init: float = 0.95  # [-] μ̂ before the MHE has spoken
    nu_init: float = 0.85  # [-] ν̂ before the MHE has spoken
    # The paper decides in-row from the classifier's point count alone (§II.C–D), the lane
    # filter predicting through missing row lines. The options below are not in the paper: each
    # is off by default, named, and its measured effect is in docs/stack.md.
    # In-row only while the lane filter has had a row-line fit within rows.reacquire_after.
    inrow_requires_lane: bool = False
    # In-row only while |φ̂| is below this (the two row lines seen too obliquely to trust);
    # None: no limit.
    lane_phi_max: float | None = None  # [rad]
    # A person who carries the robot restarts it (the protocol tells the stack through
    # :meth:`CropNavAgent.carried`). With ``relocation_detector`` the stack also notices a jump
    # by itself — fixes this far from the estimate, or a compass this far from the estimated
    # heading, at consecutive epochs (one bad reading is not a jump) — and restarts its
    # estimators, perception and supervisor, keeping the learnt μ̂, ν̂, Δθ̂.
    relocation_detector: bool = False
    relocation_distance: float = 2.5  # [m]
    relocation_epochs: int = 2  # [-] consecutive fixes (or compass readings) that must be that far
    relocation_heading: float = 0.8  # [rad] ≈ 45°
    # The validity gate on every reading (README "Bad data"): ranges and outlier thresholds.
    gates: GateConfig = dataclasses.field(default_factory=GateConfig)
    # The LiDAR's beams (the simulator's LidarSpec.geometry, or a real sensor's), not its noise.
    lidar: LidarGeometry = dataclasses.field(default_factory=LidarGeometry)
    mhe: MheConfig = dataclasses.field(default_factory=MheConfig)
    ekf: EkfConfig = dataclasses.field(default_factory=EkfConfig)
    rows: RowPerceptionConfig = dataclasses.field(default_factory=RowPerceptionConfig)
    inrow: InRowConfig = dataclasses.field(default_factory=InRowConfig)
    failure: FailureConfig = dataclasses.field(default_factory=FailureConfig)
    supervisor: SupervisorConfig = dataclasses.field(default_factory=SupervisorConfig)
    reference: ReferenceConfig = dataclasses.field(default_factory=ReferenceConfig)
    mpc: MpcConfig = dataclasses.field(default_factory=MpcConfig)

    def __post_init__(self) -> None:
        check_range("control_period", self.control_period, 0.01, 1.0)
        check_range("imu_period", self.imu_period, 0.001, self.control_period)
        check_range("wheel_speed_max", self.wheel_speed_max, 0.01, 10.0)
        check_range("track_width", self.track_width, 0.01, 5.0)
        check_range("mu_init", self.mu_init, 0.05, 1.0)
        check_range("nu_init", self.nu_init, 0.05, 1.0)
        if type(self.lidar) is not LidarGeometry:
            # a sensor spec would carry its noise into the stack's config (and its hash)
            raise ValueError(
                f"lidar: expected a LidarGeometry (a sensor spec's .geometry), got "
                f"{type(self.lidar).__name__}"
            )
        if self.lane_phi_max is not None:
            check_range("lane_phi_max", self.lane_phi_max, 0.0, math.pi / 2, low_open=True)
        check_range("relocation_distance", self.relocation_distance, 0.1, 1e3)
        check_range("relocation_heading", self.relocation_heading, 0.05, math.pi)
        if isinstance(self.relocation_epochs, bool) or not isinstance(self.relocation_epochs, int):
            raise ValueError(
                f"relocation_epochs: must be an integer, got {self.relocation_epochs!r}"
            )
        check_range("relocation_epochs", self.relocation_epochs, 1, 100)

    @classmethod
    def from_yaml(cls, path: str | Path) -> AgentConfig:
        """The config a YAML file overrides the defaults with (any subset of the keys)."""
        return cls.from_mapping(load_yaml(path))

    @classmethod
    def from_mapping(cls, data: dict[str, Any] | None) -> AgentConfig:
        """The config from nested plain data; a key of :data:`MOVED_KEYS` is a ConfigError
        that says where it went."""
        for key in _dotted_keys(data):
            if key in MOVED_KEYS:
                raise ConfigError(f"agent.{key}: {MOVED_KEYS[key]}")
        return from_dict(cls, data, "agent")

    def ablation(self, name: str) -> AgentConfig:
        """The paper's ablations: ``"no_recovery"`` or ``"gnss_only"`` (with recovery)."""
        if name == "engineered":
            return self.engineered()
        switches = {
            "full": {},
            "no_recovery": {"recovery": False},
            "gnss_only": {"row_following": False},
        }
        if name not in switches:
            known = ", ".join([*switches, "engineered"])
            raise ValueError(f"ablation: unknown {name!r}; known: {known}")
        return dataclasses.replace(
            self, supervisor=dataclasses.replace(self.supervisor, **switches[name])
        )

    def engineered(self) -> AgentConfig:
        """This config with every rule the project had added to §II before the stack followed
        the paper, at the values it had then: the lane-tracking and φ̂ gates on the in-row
        verdict, the relocation detector, the classifier's hysteresis, the failure detector's
        confirmation time and the grace after a recovery (Table I's "engineered" row)."""
        return dataclasses.replace(
            self,
            inrow_requires_lane=True,
            lane_phi_max=0.6,
            relocation_detector=True,
            inrow=dataclasses.replace(self.inrow, hysteresis=10),
            failure=dataclasses.replace(self.failure, confirm_time=0.4),
            supervisor=dataclasses.replace(self.supervisor, grace=2.5),
        )


def _dotted_keys(data: Any, prefix: str = "") -> list[str]:
    """Every key of nested mappings, by dotted path (``mpc.track_width``)."""
    if not isinstance(data, dict):
        return []
    keys = []
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        keys += [dotted, *_dotted_keys(value, f"{dotted}.")]
    return keys
