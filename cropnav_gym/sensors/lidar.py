"""2-D scanning LiDAR (Hokuyo UST-10LX) over a field of circular stalks.

The scan is computed analytically against circles rather than by ray casting in the physics
space: pymunk ray casts cost milliseconds per scan and grow with the whole field, while the
stalks near the robot are a few thousand circles whose ray intersections are closed-form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Lidar", "LidarSpec", "StalkSet"]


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


class StalkSet:
    """Stalk circles prepared for repeated scans from poses near a reference point.

    A scan first selects the stalks and beams that can meet, over every candidate, in float32
    on offsets from ``reference`` (float32 resolves ≈ 1 µm at 10 m, and vector passes run
    about twice as fast as in float64); it then intersects the few selected stalk–beam pairs
    exactly, in float64 world coordinates.
    """

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        radius: np.ndarray,
        reference: tuple[float, float] | None = None,
    ) -> None:
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.y = np.ascontiguousarray(y, dtype=np.float64)
        self.radius = np.ascontiguousarray(radius, dtype=np.float64)
        if not self.x.shape == self.y.shape == self.radius.shape or self.x.ndim != 1:
            raise ValueError("StalkSet: x, y and radius must be 1-D arrays of one length")
        if reference is None:
            reference = (float(self.x.mean()), float(self.y.mean())) if self.x.size else (0, 0)
        self.reference = (float(reference[0]), float(reference[1]))
        self.offset_x = (self.x - self.reference[0]).astype(np.float32)
        self.offset_y = (self.y - self.reference[1]).astype(np.float32)
        self.radius_sq = (self.radius * self.radius).astype(np.float32)
        self.radius_max = float(self.radius.max()) if self.radius.size else 0.0

    @classmethod
    def from_centres(
        cls, centres: np.ndarray, radii: np.ndarray, reference: tuple[float, float] | None = None
    ) -> StalkSet:
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        return cls(centres[:, 0], centres[:, 1], np.asarray(radii, np.float64), reference)

    def __len__(self) -> int:
        return int(self.x.size)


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
    _ANGLE_MARGIN = 1e-5  # [rad] float32 bearings are good to ≈ 1e-6 rad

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
        self._inverse_increment = np.float32(1.0 / self._increment)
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
        return self.scan(pose, StalkSet.from_centres(centres, radii, reference=pose[:2]))

    def scan(self, pose: tuple[float, float, float], stalks: StalkSet) -> np.ndarray:
        """:meth:`true_ranges` over a prepared :class:`StalkSet` (the env's hot path)."""
        spec = self.spec
        ranges = np.full(spec.n_beams, spec.range_max)
        if len(stalks) == 0:
            return ranges
        x, y, theta = pose
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        origin_x = x + spec.mount_x * cos_t
        origin_y = y + spec.mount_x * sin_t

        # Selection in float32: which stalks can a beam reach, and which beams do they span?
        rel_x = stalks.offset_x - np.float32(origin_x - stalks.reference[0])
        rel_y = stalks.offset_y - np.float32(origin_y - stalks.reference[1])
        dist_sq = rel_x * rel_x + rel_y * rel_y
        reach = spec.range_max + stalks.radius_max + 1e-3
        keep = np.flatnonzero((dist_sq > stalks.radius_sq) & (dist_sq < reach * reach))
        if keep.size == 0:
            return ranges
        rel_x, rel_y = rel_x[keep], rel_y[keep]
        c32, s32 = np.float32(cos_t), np.float32(sin_t)
        bearing = np.arctan2(c32 * rel_y - s32 * rel_x, c32 * rel_x + s32 * rel_y)
        ratio_sq = stalks.radius_sq[keep] / dist_sq[keep]
        ratio = np.sqrt(ratio_sq)
        if float(ratio.max()) > 0.5:
            half_width = np.arcsin(np.minimum(ratio, np.float32(1.0)))
        else:
            # q(1 + q²/4) bounds asin(q) from above for q <= 0.5: intervals only widen,
            # and the exact test below drops the extra pairs
            half_width = ratio * (1.0 + 0.25 * ratio_sq)
        stalk = keep
        if spec.fov + 2.0 * float(half_width.max()) < 2.0 * math.pi:
            # no interval can reach round the back of the sensor onto the first beams
            start = bearing - half_width + np.float32(spec.fov / 2.0)
            lo, hi = self._beam_span(start, start + 2.0 * half_width)
        else:
            # Interval start measured from the first beam, reduced to [0, 2π) so that a stalk
            # straddling the bearing ±π (behind the sensor) still maps to the beams it covers.
            start = np.mod(bearing - half_width + spec.fov / 2.0, 2.0 * math.pi)
            stop = start + 2.0 * half_width
            lo, hi = self._beam_span(start, stop)
            wraps = np.flatnonzero(stop > 2.0 * math.pi - self._ANGLE_MARGIN)
            if wraps.size:
                wrap_lo, wrap_hi = self._beam_span(
                    start[wraps] - 2.0 * math.pi, stop[wraps] - 2.0 * math.pi
                )
                lo = np.concatenate((lo, wrap_lo))
                hi = np.concatenate((hi, wrap_hi))
                stalk = np.concatenate((stalk, keep[wraps]))

        counts = hi - lo + 1
        seen = np.flatnonzero(counts > 0)
        if seen.size == 0:
            return ranges
        counts, lo, stalk = counts[seen], lo[seen], stalk[seen]

        # Exact geometry in float64, for the selected stalks only.
        ex = stalks.x[stalk] - origin_x
        ey = stalks.y[stalk] - origin_y
        cx = cos_t * ex + sin_t * ey
        cy = cos_t * ey - sin_t * ex
        clearance = ex * ex + ey * ey - stalks.radius[stalk] ** 2

        # Expand to one entry per (stalk, beam) pair: pair j of a stalk whose pairs start at
        # offset o and whose first beam is lo gets beam lo + (j - o).
        ends = np.cumsum(counts)
        pair_stalk = np.repeat(np.arange(counts.size), counts)
        beam = np.arange(int(ends[-1])) + np.repeat(lo - (ends - counts), counts)

        along = self._cos[beam] * cx[pair_stalk] + self._sin[beam] * cy[pair_stalk]
        pair_clearance = clearance[pair_stalk]
        discriminant = along * along - pair_clearance
        # t = b·c - sqrt((b·c)² - (|c|² - r²)), written as a quotient to avoid the cancellation
        # of two nearly equal terms for stalks close to the sensor; a pair whose beam misses
        # the circle (negative discriminant) or whose circle holds the sensor gets no range
        distance = pair_clearance / (along + np.sqrt(np.maximum(discriminant, 0.0)))
        distance[(discriminant < 0.0) | (pair_clearance <= 0.0)] = math.inf
        np.minimum.at(ranges, beam, distance)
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
        lo = np.ceil((start - self._ANGLE_MARGIN) * self._inverse_increment).astype(np.int64)
        hi = np.floor((stop + self._ANGLE_MARGIN) * self._inverse_increment).astype(np.int64)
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
        return self._noisy(self.true_ranges(pose, centres, radii), clutter)

    def _noisy(self, truth: np.ndarray, clutter: float) -> np.ndarray:
        if self._rng is None:
            raise RuntimeError("Lidar.measure called before Lidar.reset")
        if not 0.0 <= clutter <= 1.0:
            raise ValueError(f"Lidar.measure clutter must be in [0, 1], got {clutter}")
        spec = self.spec
        rng = self._rng
        # float32 draws: half the cost of float64 and the scan is float32 anyway
        noise = rng.standard_normal(spec.n_beams, dtype=np.float32)
        returned = truth < spec.range_max
        ranges = np.where(returned, truth + spec.noise_std * noise, spec.range_max)
        leaf = np.flatnonzero(
            rng.random(spec.n_beams, dtype=np.float32) < clutter * spec.leaf_return_prob
        )
        if leaf.size:
            leaf_top = np.minimum(truth[leaf], spec.leaf_range_max)
            share = rng.random(leaf.size, dtype=np.float32)
            ranges[leaf] = spec.range_min + share * (leaf_top - spec.range_min)
        np.clip(ranges, spec.range_min, spec.range_max, out=ranges)
        return ranges.astype(np.float32)

    def measure_set(
        self, pose: tuple[float, float, float], stalks: StalkSet, clutter: float
    ) -> np.ndarray:
        """:meth:`measure` over a prepared :class:`StalkSet` (the env's hot path)."""
        return self._noisy(self.scan(pose, stalks), clutter)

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
