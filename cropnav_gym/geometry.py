"""Shared geometry below the simulator, the sensors and the stack: angles, stalk sets and the
LiDAR's beam geometry.

Nothing here knows of Gymnasium, pymunk or the stack, so that every layer above may use it
(the stack, which must run on a real robot, included).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import overload

import numba
import numpy as np

from cropnav_gym.config import Ref, bounded, check_limits

__all__ = [
    "MAX_BEAMS",
    "MAX_RANGE",
    "LidarGeometry",
    "StalkSet",
    "wrap_angle",
    "wrap_angle_compiled",
]

#: Most beams a scan may have (the UST-10LX has 1081).
MAX_BEAMS = 10_000
#: [m] Longest range a scan may read (the UST-10LX reads 10 m, long-range 2-D LiDARs 80–100 m).
MAX_RANGE = 100.0

_TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: np.ndarray) -> np.ndarray: ...
def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Wraps an angle to ``[-pi, pi)``.

    Args:
        angle: Angle(s) [rad]; a Python or numpy float, or an array.

    Returns:
        The wrapped angle(s) [rad], a float for a scalar input, else a float64 array.
    """
    if isinstance(angle, float | int):
        wrapped = (angle + math.pi) % _TWO_PI - math.pi
        # The modulo of a tiny negative number rounds up to exactly 2π, which lands on +π.
        return float(wrapped - _TWO_PI if wrapped >= math.pi else wrapped)
    wrapped_array = np.mod(np.asarray(angle, dtype=np.float64) + math.pi, _TWO_PI) - math.pi
    return np.where(wrapped_array >= math.pi, wrapped_array - _TWO_PI, wrapped_array)


class StalkSet:
    """Stalk circles as contiguous float64 arrays, the layout the scan kernel reads.

    Given nearest first, the scan skips most far stalks as hidden behind nearer ones.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, radius: np.ndarray) -> None:
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.y = np.ascontiguousarray(y, dtype=np.float64)
        self.radius = np.ascontiguousarray(radius, dtype=np.float64)
        if not self.x.shape == self.y.shape == self.radius.shape or self.x.ndim != 1:
            raise ValueError("StalkSet: x, y and radius must be 1-D arrays of one length")

    @classmethod
    def from_centres(cls, centres: np.ndarray, radii: np.ndarray) -> StalkSet:
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        return cls(centres[:, 0], centres[:, 1], np.asarray(radii, np.float64))

    def __len__(self) -> int:
        return int(self.x.size)


@numba.njit(cache=True, nogil=True)
def wrap_angle_compiled(angle: float) -> float:
    """:func:`wrap_angle` of a float inside numba-compiled code: the same arithmetic."""
    wrapped = (angle + math.pi) % _TWO_PI - math.pi
    return wrapped - _TWO_PI if wrapped >= math.pi else wrapped


@numba.njit(cache=True, nogil=True)
def _points(
    ranges: np.ndarray, cos: np.ndarray, sin: np.ndarray, mount_x: float, range_max: float
) -> np.ndarray:
    """The ``(k, 2)`` body-frame points of the beams with a range below ``range_max``."""
    k = 0
    for r in ranges:
        k += r < range_max
    points = np.empty((k, 2))
    k = 0
    for i in range(ranges.shape[0]):
        if ranges[i] < range_max:
            points[k, 0] = mount_x + ranges[i] * cos[i]
            points[k, 1] = ranges[i] * sin[i]
            k += 1
    return points


@dataclass(frozen=True)
class LidarGeometry:
    """Where a planar scanning LiDAR's beams point and what they can read; defaults are a
    Hokuyo UST-10LX.

    What the stack needs to turn a scan into points, and all it may know of the sensor: the
    simulator's :class:`~cropnav_gym.sensors.lidar.LidarSpec` adds the noise, leaf and rate
    parameters to these fields (it is a ``LidarGeometry``), and a real robot gives its own.
    """

    n_beams: int = bounded(1081, 2, MAX_BEAMS)  # [-] beams per scan
    # [rad] total field of view, centred on the forward axis
    fov: float = bounded(math.radians(270.0), 0.01, 2.0 * math.pi)
    range_min: float = bounded(0.06, 0.0, MAX_RANGE, high_open=True)  # [m] shortest reading
    # [m] longest reading; also what a beam with no return reads
    range_max: float = bounded(10.0, (Ref("range_min"), 0.1), MAX_RANGE, low_open=True)
    # [m] sensor position ahead of the body centre, on the body x axis
    mount_x: float = bounded(0.20, -5.0, 5.0)

    def __post_init__(self) -> None:
        check_limits(self)

    @property
    def geometry(self) -> LidarGeometry:
        """The beam geometry alone (a subclass's other parameters dropped)."""
        if type(self) is LidarGeometry:
            return self
        return LidarGeometry(
            n_beams=self.n_beams,
            fov=self.fov,
            range_min=self.range_min,
            range_max=self.range_max,
            mount_x=self.mount_x,
        )

    @functools.cached_property
    def angles(self) -> np.ndarray:
        """``(n_beams,)`` beam angles in the sensor frame [rad], from ``-fov/2`` to ``+fov/2``,
        counter-clockwise, float64."""
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, self.n_beams)

    @functools.cached_property
    def _directions(self) -> tuple[np.ndarray, np.ndarray]:
        return np.cos(self.angles), np.sin(self.angles)

    def points(self, ranges: np.ndarray) -> np.ndarray:
        """Returns of a scan as points in the body frame.

        Args:
            ranges: ``(n_beams,)`` ranges [m].

        Returns:
            ``(k, 2)`` float64 points [m] in the body frame (x forward, y left), one per beam
            with a range below ``range_max``, in beam order.
        """
        ranges = np.ascontiguousarray(ranges, dtype=np.float64)
        cos, sin = self._directions
        if ranges.shape != cos.shape:
            raise ValueError(f"ranges: expected shape {cos.shape}, got {ranges.shape}")
        return _points(ranges, cos, sin, self.mount_x, self.range_max)
