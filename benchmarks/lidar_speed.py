"""Speed of the analytic LiDAR scan against pymunk ray casts over a corn-like field.

Prints the median time per 1081-beam scan of ``Lidar.true_ranges`` over the stalks near the
robot, the median time of the same scan as 1081 pymunk ``segment_query_first`` calls over the
whole field, their ratio, and the largest disagreement between the two.

Usage::

    python benchmarks/lidar_speed.py [--repeats 100] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pymunk

from cropnav_gym.sensors import Lidar, LidarSpec, StalkSet


def corn_field(
    rng: np.random.Generator,
    n_rows: int,
    row_length: float,
    row_spacing: float,
    plant_spacing: float,
    jitter: float,
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Straight rows along +x, row k at y = k · row_spacing, plants jittered along the row.

    Returns:
        ``(centres, radii)``: ``(n, 2)`` stalk positions [m] and ``(n,)`` radii [m].
    """
    along = np.arange(0.0, row_length, plant_spacing)
    x, y = np.meshgrid(along, np.arange(n_rows) * row_spacing)
    centres = np.column_stack((x.ravel(), y.ravel()))
    centres[:, 0] += rng.normal(0.0, jitter, len(centres))
    return centres, np.full(len(centres), radius)


def pymunk_space(centres: np.ndarray, radii: np.ndarray) -> pymunk.Space:
    space = pymunk.Space()
    shapes = [
        pymunk.Circle(space.static_body, float(r), (float(cx), float(cy)))
        for (cx, cy), r in zip(centres, radii, strict=True)
    ]
    space.add(*shapes)
    return space


def pymunk_scan(space: pymunk.Space, lidar: Lidar, pose: tuple[float, float, float]) -> np.ndarray:
    spec = lidar.spec
    x, y, theta = pose
    start = (x + spec.mount_x * math.cos(theta), y + spec.mount_x * math.sin(theta))
    ranges = np.full(spec.n_beams, spec.range_max)
    query_filter = pymunk.ShapeFilter()
    for beam, angle in enumerate(lidar.angles):
        heading = theta + angle
        end = (
            start[0] + spec.range_max * math.cos(heading),
            start[1] + spec.range_max * math.sin(heading),
        )
        hit = space.segment_query_first(start, end, 0.0, query_filter)
        if hit is not None:
            ranges[beam] = hit.alpha * spec.range_max
    return ranges


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=100, help="timed scans per method (>= 50)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rows", type=int, default=14)
    parser.add_argument("--row-length", type=float, default=90.0, help="[m]")
    parser.add_argument("--cull-radius", type=float, default=10.5, help="[m] candidate stalks")
    args = parser.parse_args()
    if args.repeats < 50:
        parser.error("--repeats must be >= 50")

    row_spacing = 0.76
    rng = np.random.default_rng(args.seed)
    centres, radii = corn_field(rng, args.rows, args.row_length, row_spacing, 0.17, 0.02, 0.01)
    lidar = Lidar(LidarSpec())
    space = pymunk_space(centres, radii)

    # Poses in the middle lane, spread along it, slightly off-centre and yawed.
    lane_y = (args.rows // 2 - 0.5) * row_spacing
    poses = [
        (
            float(rng.uniform(0.15, 0.85) * args.row_length),
            float(lane_y + rng.uniform(-0.1, 0.1)),
            float(rng.uniform(-0.1, 0.1)),
        )
        for _ in range(args.repeats)
    ]
    candidates = []
    for x, y, _ in poses:
        near = np.hypot(centres[:, 0] - x, centres[:, 1] - y) < args.cull_radius
        # the env's world caches its neighbourhood as a StalkSet, nearest first, as here
        order = np.argsort(np.hypot(centres[near, 0] - x, centres[near, 1] - y))
        near_xy, near_r = centres[near][order], radii[near][order]
        candidates.append(StalkSet(near_xy[:, 0], near_xy[:, 1], near_r))

    for pose, stalks in zip(poses[:5], candidates[:5], strict=True):
        lidar.scan(pose, stalks)
    numpy_times = []
    numpy_scans = []
    for pose, stalks in zip(poses, candidates, strict=True):
        start = time.perf_counter()
        scan = lidar.scan(pose, stalks)
        numpy_times.append(time.perf_counter() - start)
        numpy_scans.append(scan)

    lidar.reset(np.random.default_rng(args.seed))
    measure_times = []
    for pose, stalks in zip(poses, candidates, strict=True):
        start = time.perf_counter()
        lidar.measure_set(pose, stalks, clutter=0.8)
        measure_times.append(time.perf_counter() - start)

    pymunk_times = []
    disagreement = 0.0
    for pose, scan in zip(poses, numpy_scans, strict=True):
        start = time.perf_counter()
        reference = pymunk_scan(space, lidar, pose)
        pymunk_times.append(time.perf_counter() - start)
        disagreement = max(disagreement, float(np.max(np.abs(reference - scan))))

    numpy_ms = 1e3 * float(np.median(numpy_times))
    measure_ms = 1e3 * float(np.median(measure_times))
    pymunk_ms = 1e3 * float(np.median(pymunk_times))
    n_candidates = np.median([len(c) for c in candidates])
    print(f"field: {len(radii)} stalks ({args.rows} rows x {args.row_length:g} m)")
    print(f"candidates within {args.cull_radius:g} m: median {n_candidates:.0f} stalks")
    print(f"scans: {lidar.spec.n_beams} beams, {args.repeats} repeats, medians")
    print(f"  Lidar.true_ranges (near stalks): {numpy_ms:8.3f} ms")
    print(f"  Lidar.measure     (near stalks): {measure_ms:8.3f} ms")
    print(f"  pymunk segment_query_first x{lidar.spec.n_beams} (whole field): {pymunk_ms:8.3f} ms")
    print(f"  speed-up pymunk / true_ranges: {pymunk_ms / numpy_ms:8.1f}x")
    print(f"  max |true_ranges - pymunk|: {disagreement:.2e} m")


if __name__ == "__main__":
    main()
