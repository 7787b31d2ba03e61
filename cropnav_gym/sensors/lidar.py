"""2-D scanning LiDAR (Hokuyo UST-10LX) over a field of circular stalks.

The scan is computed analytically against circles rather than by ray casting in the physics
space: pymunk ray casts cost milliseconds per scan and grow with the whole field, while the
stalks near the robot are a few thousand circles whose ray intersections are closed-form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Lidar", "LidarSpec"]


@dataclass(frozen=True)
class LidarSpec:
    """Parameters of the scanning LiDAR; defaults are a Hokuyo UST-10LX."""

    n_beams: int = 1081  # [-] beams per scan
    fov: float = math.radians(270.0)  # [rad] total field of view, centred on the forward axis
    range_min: float = 0.06  # [m] shortest reading
    range_max: float = 10.0  # [m] longest reading; also what a beam with no return reads
    noise_std: float = 0.01  # [m] white range noise on real returns
    rate: float = 40.0  # [Hz] scan rate (the caller schedules scans)
    mount_x: float = 0.20  # [m] sensor position ahead of the body centre, on the body x axis
    leaf_return_prob: float = 0.06  # [-] per-beam probability of a leaf hit when clutter == 1
    leaf_range_max: float = 2.0  # [m] leaf hits are uniform in [range_min, min(true, this)]

    def __post_init__(self) -> None:
        if isinstance(self.n_beams, bool) or not isinstance(self.n_beams, int | np.integer):
            raise ValueError(f"LidarSpec.n_beams must be an integer >= 2, got {self.n_beams!r}")
        if self.n_beams < 2:
            raise ValueError(f"LidarSpec.n_beams must be >= 2, got {self.n_beams}")
        if not 0.0 < self.fov <= 2.0 * math.pi:
            raise ValueError(f"LidarSpec.fov must be in (0, 2*pi] rad, got {self.fov}")
        if not 0.0 <= self.range_min < self.range_max < math.inf:
            raise ValueError(
                "LidarSpec.range_min and range_max must satisfy 0 <= range_min < range_max "
                f"< inf m, got range_min={self.range_min}, range_max={self.range_max}"
            )
        if not 0.0 <= self.noise_std < math.inf:
            raise ValueError(f"LidarSpec.noise_std must be in [0, inf) m, got {self.noise_std}")
        if not 0.0 < self.rate < math.inf:
            raise ValueError(f"LidarSpec.rate must be in (0, inf) Hz, got {self.rate}")
        if not math.isfinite(self.mount_x):
            raise ValueError(f"LidarSpec.mount_x must be finite, got {self.mount_x}")
        if not 0.0 <= self.leaf_return_prob <= 1.0:
            raise ValueError(
                f"LidarSpec.leaf_return_prob must be in [0, 1], got {self.leaf_return_prob}"
            )
        if not self.range_min < self.leaf_range_max < math.inf:
            raise ValueError(
                f"LidarSpec.leaf_range_max must be in (range_min={self.range_min}, inf) m, "
                f"got {self.leaf_range_max}"
            )


class Lidar:
    """Planar scanning LiDAR that sees circular stalks.

    Attributes:
        spec: The sensor parameters.
        angles: ``(n_beams,)`` beam angles in the sensor frame [rad], from ``-fov/2`` to
            ``+fov/2``, counter-clockwise, float64.
    """

    # Widening of each stalk's angular interval before the exact ray-circle test: the interval
    # only selects candidate beams, so a generous margin costs nothing but a few dropped pairs,
    # while a too-tight one would lose grazing hits to rounding.
    _ANGLE_MARGIN = 1e-9  # [rad]

    def __init__(self, spec: LidarSpec = LidarSpec()) -> None:
        """Builds the beam geometry.

        Args:
            spec: The sensor parameters.
        """
        self.spec = spec
        self.angles = np.linspace(-spec.fov / 2.0, spec.fov / 2.0, spec.n_beams)
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)
        self._increment = spec.fov / (spec.n_beams - 1)
        self._rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Starts an episode.

        Args:
            rng: The generator all of this sensor's randomness is drawn from.
        """
        self._rng = rng

    def true_ranges(
        self, pose: tuple[float, float, float], centres: np.ndarray, radii: np.ndarray
    ) -> np.ndarray:
        """Exact distance along each beam to the first stalk surface.

        Each stalk's angular interval ``bearing ± asin(r / d)`` selects the few beams that can
        hit it; only those stalk-beam pairs are intersected, so the cost grows with the number
        of pairs (a few per stalk) rather than beams × stalks.

        Args:
            pose: ``(x, y, theta)`` of the body centre in the world [m, m, rad]; the sensor
                origin is ``mount_x`` ahead along ``theta``.
            centres: ``(n, 2)`` world positions of the stalk centres [m]; may be empty.
            radii: ``(n,)`` stalk radii [m].

        Returns:
            ``(n_beams,)`` float64 ranges [m]: distance from the sensor origin to the first
            circle along each beam, ``range_max`` where none is hit within ``range_max``.
            Circles that contain the sensor origin are ignored.
        """
        spec = self.spec
        ranges = np.full(spec.n_beams, spec.range_max)
        centres = np.asarray(centres, dtype=np.float64)
        radii = np.asarray(radii, dtype=np.float64)
        if radii.size == 0:
            return ranges

        x, y, theta = pose
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        rel_x = centres[:, 0] - (x + spec.mount_x * cos_t)
        rel_y = centres[:, 1] - (y + spec.mount_x * sin_t)
        cx = cos_t * rel_x + sin_t * rel_y
        cy = cos_t * rel_y - sin_t * rel_x
        dist_sq = cx * cx + cy * cy
        radius_sq = radii * radii
        # Cheap tests before any trigonometry; they also guarantee d > r for arcsin(r / d).
        reach = spec.range_max + radii
        keep = (dist_sq > radius_sq) & (dist_sq < reach * reach)
        cx, cy, radii = cx[keep], cy[keep], radii[keep]
        clearance = dist_sq[keep] - radius_sq[keep]
        dist = np.sqrt(dist_sq[keep])

        half_width = np.arcsin(radii / dist)
        # Interval start measured from the first beam, reduced to [0, 2π) so that a stalk
        # straddling the bearing ±π (behind the sensor) still maps to the beams it covers.
        start = np.mod(np.arctan2(cy, cx) - half_width + spec.fov / 2.0, 2.0 * math.pi)
        stop = start + 2.0 * half_width

        lo, hi = self._beam_span(start, stop)
        # An interval that runs past 2π wraps onto the first beams as well.
        wraps = np.flatnonzero(stop > 2.0 * math.pi - self._ANGLE_MARGIN)
        stalk = np.arange(radii.size)
        if wraps.size:
            wrap_lo, wrap_hi = self._beam_span(
                start[wraps] - 2.0 * math.pi, stop[wraps] - 2.0 * math.pi
            )
            lo = np.concatenate((lo, wrap_lo))
            hi = np.concatenate((hi, wrap_hi))
            stalk = np.concatenate((stalk, wraps))

        counts = hi - lo + 1
        seen = counts > 0
        counts, lo, stalk = counts[seen], lo[seen], stalk[seen]
        if counts.size == 0:
            return ranges

        # Expand to one entry per (stalk, beam) pair: pair j of a stalk whose pairs start at
        # offset o and whose first beam is lo gets beam lo + (j - o).
        offsets = np.cumsum(counts) - counts
        pair_stalk = np.repeat(stalk, counts)
        beam = np.arange(int(offsets[-1] + counts[-1])) + np.repeat(lo - offsets, counts)

        along = self._cos[beam] * cx[pair_stalk] + self._sin[beam] * cy[pair_stalk]
        pair_clearance = clearance[pair_stalk]
        discriminant = along * along - pair_clearance
        hit = discriminant >= 0.0
        # t = b·c - sqrt((b·c)² - (|c|² - r²)), written as a quotient to avoid the cancellation
        # of two nearly equal terms for stalks close to the sensor.
        distance = pair_clearance[hit] / (along[hit] + np.sqrt(discriminant[hit]))
        np.minimum.at(ranges, beam[hit], distance)
        return ranges

    def _beam_span(self, start: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the first and last beam inside each angular interval.

        Args:
            start: Interval starts, measured from the first beam [rad].
            stop: Interval ends, measured from the first beam [rad].

        Returns:
            ``(lo, hi)`` int64 beam indices clipped to the scan; ``hi < lo`` for an interval
            that covers no beam.
        """
        lo = np.ceil((start - self._ANGLE_MARGIN) / self._increment).astype(np.int64)
        hi = np.floor((stop + self._ANGLE_MARGIN) / self._increment).astype(np.int64)
        np.maximum(lo, 0, out=lo)
        np.minimum(hi, self.spec.n_beams - 1, out=hi)
        return lo, hi

    def measure(
        self,
        pose: tuple[float, float, float],
        centres: np.ndarray,
        radii: np.ndarray,
        clutter: float,
    ) -> np.ndarray:
        """One noisy scan with leaf clutter.

        Real returns get white noise; then, independently per beam with probability
        ``clutter * leaf_return_prob``, a leaf between the sensor and the first stalk replaces
        the reading with a value uniform in ``[range_min, min(true range, leaf_range_max)]``.
        Readings are clipped to ``[range_min, range_max]``; a beam with neither a stalk nor a
        leaf return reads exactly ``range_max``.

        Args:
            pose: ``(x, y, theta)`` of the body centre in the world [m, m, rad].
            centres: ``(n, 2)`` world positions of the stalk centres [m].
            radii: ``(n,)`` stalk radii [m].
            clutter: Leaf clutter level in ``[0, 1]`` (the canopy closure seen by the sensor).

        Returns:
            ``(n_beams,)`` float32 ranges [m].

        Raises:
            RuntimeError: If called before ``reset``.
            ValueError: If ``clutter`` is outside ``[0, 1]``.
        """
        if self._rng is None:
            raise RuntimeError("Lidar.measure called before Lidar.reset")
        if not 0.0 <= clutter <= 1.0:
            raise ValueError(f"Lidar.measure clutter must be in [0, 1], got {clutter}")
        spec = self.spec
        truth = self.true_ranges(pose, centres, radii)
        noise = self._rng.standard_normal(spec.n_beams)
        uniforms = self._rng.random((2, spec.n_beams))

        returned = truth < spec.range_max
        ranges = np.where(returned, truth + spec.noise_std * noise, spec.range_max)
        leaf = uniforms[0] < clutter * spec.leaf_return_prob
        leaf_top = np.minimum(truth[leaf], spec.leaf_range_max)
        ranges[leaf] = spec.range_min + uniforms[1, leaf] * (leaf_top - spec.range_min)
        np.clip(ranges, spec.range_min, spec.range_max, out=ranges)
        return ranges.astype(np.float32)

    def points(self, ranges: np.ndarray) -> np.ndarray:
        """Returns of a scan as points in the body frame.

        Args:
            ranges: ``(n_beams,)`` ranges [m], as from ``measure`` or ``true_ranges``.

        Returns:
            ``(k, 2)`` float64 points [m] in the body frame (x forward, y left), one per beam
            with a range below ``range_max``, in beam order.
        """
        ranges = np.asarray(ranges, dtype=np.float64)
        returned = ranges < self.spec.range_max
        r = ranges[returned]
        return np.column_stack(
            (self.spec.mount_x + r * self._cos[returned], r * self._sin[returned])
        )
