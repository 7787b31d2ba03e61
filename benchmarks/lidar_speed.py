"""Speed of the analytic LiDAR scan against pymunk ray casts over a generated cornfield.

Prints the median time per 1081-beam scan of ``Lidar.scan`` over the stalks near the robot,
prepared as the env prepares them (the world's neighbourhood, nearest first), the same with
the stalks in arbitrary order, the median time of the same scan as 1081 pymunk
``segment_query_first`` calls over the whole field, their ratio, and the largest disagreement.

Usage::

    python benchmarks/lidar_speed.py [--repeats 100] [--seed 0] [--rows 14]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pymunk

from cropnav_gym.sensors import Lidar, StalkSet
from cropnav_gym.sim.field import Field, FieldSpec
from cropnav_gym.sim.robot import RobotSpec
from cropnav_gym.sim.world import World


def pymunk_scan(space: pymunk.Space, lidar: Lidar, pose: tuple[float, float, float]) -> np.ndarray:
    spec = lidar.spec
    x, y, theta = pose
    start = (x + spec.mount_x * math.cos(theta), y + spec.mount_x * math.sin(theta))
    ranges = np.full(spec.n_beams, spec.range_max)
    query_filter = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ 1)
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


def median_ms(times: list[float]) -> float:
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=100, help="timed scans per method (>= 50)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rows", type=int, default=14)
    parser.add_argument("--row-length", type=float, default=90.0, help="[m]")
    args = parser.parse_args()
    if args.repeats < 50:
        parser.error("--repeats must be >= 50")

    rng = np.random.default_rng(args.seed)
    field = Field(FieldSpec(rows_per_plot=(args.rows,), row_length=args.row_length), rng)
    world = World(field, RobotSpec())
    # the chassis must not block the rays in the pymunk reference
    world.robot.shape.filter = pymunk.ShapeFilter(categories=1)
    lidar = Lidar()

    # poses in the middle lane, spread along it, slightly off-centre and yawed
    lane_y = field.plots[0].lane_centre_y(args.rows // 2 - 1, 0.0)
    poses = [
        (
            float(rng.uniform(0.15, 0.85) * args.row_length),
            float(lane_y + rng.uniform(-0.1, 0.1)),
            float(rng.uniform(-0.1, 0.1)),
        )
        for _ in range(args.repeats)
    ]
    nearest_first, shuffled = [], []
    for pose in poses:
        world.place(pose)
        near = world.stalks_near(lidar.spec.range_max + 0.5, refresh=2.0)
        nearest_first.append(near)
        order = rng.permutation(len(near))
        shuffled.append(StalkSet(near.x[order], near.y[order], near.radius[order]))

    results = {}
    for name, sets in (("nearest first", nearest_first), ("shuffled", shuffled)):
        for pose, stalks in zip(poses[:5], sets[:5], strict=True):
            lidar.scan(pose, stalks)
        times, scans = [], []
        for pose, stalks in zip(poses, sets, strict=True):
            start = time.perf_counter()
            scans.append(lidar.scan(pose, stalks))
            times.append(time.perf_counter() - start)
        results[name] = (median_ms(times), scans)

    lidar.reset(np.random.default_rng(args.seed))
    measure_times = []
    for pose, stalks in zip(poses, nearest_first, strict=True):
        start = time.perf_counter()
        lidar.measure_set(pose, stalks, clutter=0.8)
        measure_times.append(time.perf_counter() - start)

    pymunk_times = []
    disagreement = 0.0
    for pose, scan in zip(poses, results["nearest first"][1], strict=True):
        world.place(pose)
        start = time.perf_counter()
        reference = pymunk_scan(world.space, lidar, pose)
        pymunk_times.append(time.perf_counter() - start)
        disagreement = max(disagreement, float(np.max(np.abs(reference - scan))))

    sorted_ms, shuffled_ms = results["nearest first"][0], results["shuffled"][0]
    pymunk_ms = median_ms(pymunk_times)
    print(f"field: {field.n_stalks} stalks ({args.rows} rows x {args.row_length:g} m)")
    print(f"candidates (world neighbourhood): median {np.median([len(s) for s in shuffled]):.0f}")
    print(f"scans: {lidar.spec.n_beams} beams, {args.repeats} repeats, medians")
    print(f"  Lidar.scan, nearest first (as the env):   {sorted_ms:8.3f} ms")
    print(f"  Lidar.scan, stalks in random order:       {shuffled_ms:8.3f} ms")
    print(f"  Lidar.measure_set (scan + noise, leaves): {median_ms(measure_times):8.3f} ms")
    print(f"  pymunk segment_query_first x{lidar.spec.n_beams}, whole field: {pymunk_ms:8.3f} ms")
    print(f"  speed-up pymunk / scan: {pymunk_ms / sorted_ms:8.1f}x")
    print(f"  max |scan - pymunk|: {disagreement:.2e} m")


if __name__ == "__main__":
    main()
