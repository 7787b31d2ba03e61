"""The random streams of an episode: one independent generator per random process.

Every random process of an episode — the field's planting, each sensor's noise, the GNSS
multipath bias, the leaves on the LiDAR's window, the robot's traction drift — draws from a
generator of its own, derived from the episode's root seed and the process's name, so that a
change in how often one process draws (another policy that drives elsewhere, another value of one
process's parameter) leaves every other process's draws as they were: common random numbers.
Each process in time draws a fixed number of values per sample or per simulated interval, never
according to what another part of the simulation did, so that the same seed gives the same
disturbances at the same simulated time whoever drives.

The streams are keyed in two levels. The env draws one root from its ``np_random`` at every
reset and derives one generator per *component* (:data:`COMPONENTS`: the scenario's draw, the
field, the mission, the robot, each sensor by its key in the scenario's ``sensors``); a
component with several processes draws one root from its generator and derives one per
*process* (:data:`STREAMS`, by full name) with :func:`split`. A generator is
``numpy.random.SeedSequence(root, spawn_key=(stream_key(name),))``: keyed by a stable hash of
the name, not by a position in a list, so adding a stream moves no other.

Nothing here imports the simulation: the registry is names and descriptions.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np

#: [-] Roots are drawn in ``[0, ROOT_RANGE)``.
ROOT_RANGE = 2**63

#: The env's components, each one generator of the episode's root: name -> what it drives.
#: ``sensors.<key>`` stands for every sensor of the scenario's ``sensors``, by its key.
COMPONENTS: dict[str, str] = {
    "scenario.randomize": "the domain-randomisation draw of a randomised scenario "
    "(CropNav-RandomField-v0): the field, robot and sensor parameters of the episode",
    "field": "the field's processes (field.*)",
    "mission": "the mission's processes (mission.*)",
    "robot": "the robot's processes (robot.*)",
    "sensors.<key>": "the processes of the sensor under that key (sensors.<key>.*)",
}

#: Every process's stream by its full name: name -> what it drives, and its clock (how many
#: values it draws when).
STREAMS: dict[str, str] = {
    "scenario.randomize": "the randomised scenario's parameters, once per episode",
    "field.planting": "every stalk: seed positions' jitter, emergence, long gaps, lateral "
    "jitter and radii, row by row, once per episode",
    "field.terrain": "the random terrain patches (plot, end, position, kind, radius), once "
    "per episode",
    "mission.lanes": "the lanes of a random mission (pattern random), once per episode",
    "mission.start": "the start pose's lateral offset and heading error, once per episode",
    "robot.traction": "the slow drift of μ and ν: its start, then two normals per step",
    "robot.motors": "the per-episode gain mismatch of the two motors, once per episode",
    "robot.yaw": "the rough-ground yaw-rate disturbance: its start, then one normal per "
    "physics substep",
    "sensors.lidar.noise": "the LiDAR's range noise: one normal per beam per scan",
    "sensors.lidar.leaves": "the LiDAR's leaf returns: one uniform per beam per scan",
    "sensors.lidar.occlusion": "the leaves on the LiDAR's window: candidate onsets at the "
    "largest rate, each with its acceptance uniform, duration, width and bearing drawn "
    "whether or not it is taken",
    "sensors.gnss.bias": "the GNSS multipath bias: its correlation time and start, then two "
    "normals per epoch (the Gauss–Markov state)",
    "sensors.gnss.fix": "the GNSS fix: per epoch, the position noise (two normals), the "
    "exposure jitter of the fix logic (one normal) and the dropout (one uniform)",
    "sensors.compass.offset": "the compass's offset Δθ, once per episode",
    "sensors.compass.noise": "the compass's noise: one normal per reading",
    "sensors.imu.bias": "the IMU's six biases, once per episode",
    "sensors.imu.noise": "the IMU's noise: six normals per sample",
    "sensors.odometry.scale": "the encoders' two scale errors, once per episode",
    "sensors.odometry.noise": "the encoders' noise: two normals per reading",
}


def stream_key(name: str) -> int:
    """The stable 64-bit key of a stream's name (the first 8 bytes of its SHA-256): the same
    on every platform and Python, unlike ``hash``."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


def stream(root: int, name: str) -> np.random.Generator:
    """The generator of the stream ``name`` under ``root``."""
    sequence = np.random.SeedSequence(root, spawn_key=(stream_key(name),))
    return np.random.Generator(np.random.PCG64(sequence))


def draw_root(rng: np.random.Generator) -> int:
    """One root drawn from ``rng``: the one draw a component's streams take of it."""
    return int(rng.integers(ROOT_RANGE))


def split(rng: np.random.Generator, names: Iterable[str]) -> tuple[np.random.Generator, ...]:
    """One generator per process ``names`` (full names of :data:`STREAMS`), from one root
    drawn from ``rng`` (the component's generator).

    Raises:
        KeyError: If a name is not in :data:`STREAMS` (a process must be registered, with
            what it drives, before it draws).
    """
    names = tuple(names)
    unknown = [name for name in names if name not in STREAMS]
    if unknown:
        raise KeyError(f"random stream {unknown[0]!r} is not registered in STREAMS")
    root = draw_root(rng)
    return tuple(stream(root, name) for name in names)


class EpisodeStreams:
    """The component generators of one episode, from its root (:data:`COMPONENTS`).

    Attributes:
        root: The episode's root, drawn from the env's ``np_random`` at the reset.
    """

    def __init__(self, root: int) -> None:
        self.root = int(root)

    @classmethod
    def drawn_from(cls, rng: np.random.Generator) -> EpisodeStreams:
        """The streams rooted in one draw of ``rng`` (the env's ``np_random``)."""
        return cls(draw_root(rng))

    def component(self, name: str) -> np.random.Generator:
        """The generator of component ``name`` (a :data:`COMPONENTS` name, or
        ``sensors.<key>`` for the sensor under ``key``).

        Raises:
            KeyError: If the name is neither.
        """
        if name not in COMPONENTS and not (name.startswith("sensors.") and len(name) > 8):
            raise KeyError(f"random stream component {name!r} is not in COMPONENTS")
        return stream(self.root, name)

    def sensor(self, key: str) -> np.random.Generator:
        """The generator of the sensor under ``key`` in the scenario's ``sensors``."""
        return self.component(f"sensors.{key}")
