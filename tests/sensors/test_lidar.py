"""LiDAR model: exact geometry against closed form and pymunk, noise and clutter statistics."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from cropnav_gym.sensors import Lidar, LidarSpec

SPEC = LidarSpec()


def sensor_origin(pose: tuple[float, float, float], spec: LidarSpec = SPEC) -> np.ndarray:
    x, y, theta = pose
    return np.array((x + spec.mount_x * math.cos(theta), y + spec.mount_x * math.sin(theta)))


def on_beam(
    lidar: Lidar, pose: tuple[float, float, float], beam: int, distance: float
) -> np.ndarray:
    """World position at `distance` from the sensor origin along `beam`."""
    heading = pose[2] + lidar.angles[beam]
    return sensor_origin(pose, lidar.spec) + distance * np.array(
        (math.cos(heading), math.sin(heading))
    )


def pymunk_scan(
    lidar: Lidar, pose: tuple[float, float, float], centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    space = pymunk.Space()
    for (cx, cy), radius in zip(centres, radii, strict=True):
        space.add(pymunk.Circle(space.static_body, float(radius), (float(cx), float(cy))))
    origin = sensor_origin(pose, lidar.spec)
    start = (float(origin[0]), float(origin[1]))
    range_max = lidar.spec.range_max
    ranges = np.full(lidar.spec.n_beams, range_max)
    for beam, angle in enumerate(lidar.angles):
        heading = pose[2] + angle
        end = (start[0] + range_max * math.cos(heading), start[1] + range_max * math.sin(heading))
        hit = space.segment_query_first(start, end, 0.0, pymunk.ShapeFilter())
        if hit is not None:
            ranges[beam] = math.hypot(hit.point.x - start[0], hit.point.y - start[1])
    return ranges


def test_angles_span_the_fov_counter_clockwise() -> None:
    lidar = Lidar()
    assert lidar.angles.shape == (1081,)
    assert lidar.angles.dtype == np.float64
    assert lidar.angles[0] == pytest.approx(-math.radians(135.0), abs=1e-15)
    assert lidar.angles[-1] == pytest.approx(math.radians(135.0), abs=1e-15)
    assert np.all(np.diff(lidar.angles) > 0.0)
    assert lidar.angles[540] == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (3.0, -2.0, 1.0), (-5.0, 7.0, -2.9)])
@pytest.mark.parametrize("beam", [0, 300, 540, 777, 1080])
def test_single_stalk_reads_distance_minus_radius(
    pose: tuple[float, float, float], beam: int
) -> None:
    lidar = Lidar()
    radius = 0.01
    distance = 3.0
    centres = on_beam(lidar, pose, beam, distance)[None, :]
    ranges = lidar.true_ranges(pose, centres, np.array([radius]))
    assert ranges[beam] == pytest.approx(distance - radius, abs=1e-9)
    # At 3 m the neighbouring beams pass 13 mm from the centre: they miss a 1 cm stalk.
    misses = np.delete(ranges, beam)
    assert np.all(misses == SPEC.range_max)


def test_no_stalks_reads_range_max_everywhere() -> None:
    ranges = Lidar().true_ranges((1.0, 2.0, 0.3), np.empty((0, 2)), np.empty(0))
    assert ranges.shape == (1081,)
    assert ranges.dtype == np.float64
    assert np.all(ranges == SPEC.range_max)


@pytest.mark.parametrize(
    "spec",
    [
        LidarSpec(),
        LidarSpec(n_beams=360, fov=2.0 * math.pi, mount_x=-0.1),
        LidarSpec(n_beams=50, fov=math.radians(90.0), range_max=5.0, mount_x=0.0),
    ],
    ids=["ust10lx", "full-circle", "narrow"],
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_pymunk_over_a_random_cluster(spec: LidarSpec, seed: int) -> None:
    rng = np.random.default_rng(seed)
    lidar = Lidar(spec)
    pose = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(-3, 3)))
    # Reaches past range_max, so stalks that straddle the range limit are exercised too.
    centres = rng.uniform(-12.0, 12.0, size=(300, 2))
    radii = rng.uniform(0.005, 0.05, size=300)
    origin = sensor_origin(pose, spec)
    outside = np.hypot(*(centres - origin).T) > radii + 0.05
    centres, radii = centres[outside], radii[outside]

    ranges = lidar.true_ranges(pose, centres, radii)
    expected = pymunk_scan(lidar, pose, centres, radii)
    assert np.sum(expected < spec.range_max) >= 3
    np.testing.assert_allclose(ranges, expected, rtol=0.0, atol=1e-9)


def test_dense_near_cluster_agrees_with_pymunk() -> None:
    """Stalks close to the sensor cover many beams each; some circles overlap."""
    rng = np.random.default_rng(7)
    lidar = Lidar()
    pose = (0.0, 0.0, 0.4)
    centres = sensor_origin(pose) + rng.uniform(-1.5, 1.5, size=(300, 2))
    radii = rng.uniform(0.01, 0.2, size=300)
    ranges = lidar.true_ranges(pose, centres, radii)
    expected = pymunk_scan(lidar, pose, centres, radii)
    np.testing.assert_allclose(ranges, expected, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("spec", [LidarSpec(), LidarSpec(n_beams=361, fov=2.0 * math.pi)])
@pytest.mark.parametrize(
    ("bearing_deg", "distance", "radius"),
    [
        (135.0, 1.0, 0.05),  # across the scan's left edge
        (-134.0, 2.0, 0.03),  # across the right edge
        (179.0, 0.5, 0.05),  # behind: nothing for the UST-10LX, across the wrap for 360°
        (130.0, 0.45, 0.3),  # within two radii of the sensor: the exact half-width
        (10.0, 0.12, 0.1),  # a stalk almost touching the sensor
    ],
)
def test_stalks_at_the_scans_edges_and_close_by_agree_with_pymunk(
    spec: LidarSpec, bearing_deg: float, distance: float, radius: float
) -> None:
    lidar = Lidar(spec)
    pose = (1.0, -2.0, 0.7)
    heading = pose[2] + math.radians(bearing_deg)
    centre = sensor_origin(pose, spec) + distance * np.array((math.cos(heading), math.sin(heading)))
    ranges = lidar.true_ranges(pose, centre[None, :], np.array([radius]))
    expected = pymunk_scan(lidar, pose, centre[None, :], np.array([radius]))
    np.testing.assert_allclose(ranges, expected, rtol=0.0, atol=1e-9)
    assert np.any(expected < spec.range_max) == (spec.fov > math.pi * 1.9 or bearing_deg != 179.0)


@pytest.mark.parametrize(
    ("bearing_deg", "seen"), [(180.0, False), (-140.0, False), (140.0, False), (130.0, True)]
)
def test_stalks_outside_the_fov_are_not_seen(bearing_deg: float, seen: bool) -> None:
    lidar = Lidar()
    pose = (2.0, 1.0, 0.5)
    heading = pose[2] + math.radians(bearing_deg)
    centre = sensor_origin(pose) + 1.0 * np.array((math.cos(heading), math.sin(heading)))
    ranges = lidar.true_ranges(pose, centre[None, :], np.array([0.01]))
    assert bool(np.any(ranges < SPEC.range_max)) == seen


def test_full_circle_lidar_sees_behind() -> None:
    lidar = Lidar(LidarSpec(n_beams=361, fov=2.0 * math.pi))
    pose = (0.0, 0.0, 0.0)
    centre = sensor_origin(pose, lidar.spec) + np.array((-2.0, 0.0))
    ranges = lidar.true_ranges(pose, centre[None, :], np.array([0.05]))
    # Beams at -π and +π point the same way: both ends of the scan see the stalk.
    assert ranges[0] == pytest.approx(1.95, abs=1e-9)
    assert ranges[-1] == pytest.approx(1.95, abs=1e-9)


def test_nearer_stalk_occludes_farther_one() -> None:
    lidar = Lidar()
    pose = (0.0, 0.0, 0.0)
    near = on_beam(lidar, pose, 600, 2.0)
    far = on_beam(lidar, pose, 600, 4.0)
    radii = np.array([0.05, 0.05])
    ranges = lidar.true_ranges(pose, np.vstack((far, near)), radii)
    assert ranges[600] == pytest.approx(1.95, abs=1e-9)
    alone = lidar.true_ranges(pose, far[None, :], radii[:1])
    assert alone[600] == pytest.approx(3.95, abs=1e-9)


def test_circle_containing_the_sensor_is_ignored() -> None:
    lidar = Lidar()
    pose = (0.0, 0.0, 0.0)
    centres = np.vstack(
        (sensor_origin(pose) + np.array((0.1, 0.0)), on_beam(lidar, pose, 540, 2.0))
    )
    ranges = lidar.true_ranges(pose, centres, np.array([0.5, 0.01]))
    assert ranges[540] == pytest.approx(1.99, abs=1e-9)


def test_stalk_beyond_range_max_reads_range_max() -> None:
    lidar = Lidar()
    pose = (0.0, 0.0, 0.0)
    centres = on_beam(lidar, pose, 540, SPEC.range_max + 0.005)[None, :]
    assert lidar.true_ranges(pose, centres, np.array([0.01]))[540] == pytest.approx(
        SPEC.range_max - 0.005, abs=1e-9
    )
    centres = on_beam(lidar, pose, 540, SPEC.range_max + 0.02)[None, :]
    assert np.all(lidar.true_ranges(pose, centres, np.array([0.01])) == SPEC.range_max)


def random_scene(seed: int, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-6.0, 6.0, size=(n, 2))
    centres = centres[np.hypot(*(centres - sensor_origin((0.0, 0.0, 0.0))).T) > 0.5]
    return centres, np.full(len(centres), 0.02)


def test_noise_std_matches_spec_without_clutter() -> None:
    lidar = Lidar()
    lidar.reset(np.random.default_rng(0))
    pose = (0.0, 0.0, 0.0)
    centres, radii = random_scene(1)
    truth = lidar.true_ranges(pose, centres, radii)
    returned = truth < SPEC.range_max
    assert returned.sum() > 200
    scans = np.array([lidar.measure(pose, centres, radii, clutter=0.0) for _ in range(100)])
    assert scans.dtype == np.float32
    assert scans.shape == (100, 1081)
    residuals = scans[:, returned].astype(np.float64) - truth[returned]
    assert residuals.mean() == pytest.approx(0.0, abs=3e-4)
    assert residuals.std() == pytest.approx(SPEC.noise_std, rel=0.02)
    # Beams with no return are exact, never noisy.
    assert np.all(scans[:, ~returned] == np.float32(SPEC.range_max))


@pytest.mark.parametrize("clutter", [0.0, 0.4, 1.0])
def test_leaf_return_fraction_and_bounds(clutter: float) -> None:
    spec = LidarSpec(noise_std=0.0, occlusion_rate=0.0)
    lidar = Lidar(spec)
    lidar.reset(np.random.default_rng(3))
    pose = (0.0, 0.0, 0.0)
    centres, radii = random_scene(2)
    truth = lidar.true_ranges(pose, centres, radii)
    truth32 = np.broadcast_to(truth.astype(np.float32), (300, spec.n_beams))
    scans = np.array([lidar.measure(pose, centres, radii, clutter) for _ in range(300)])

    leaf = scans != truth32
    assert leaf.mean() == pytest.approx(clutter * spec.leaf_return_prob, abs=1.5e-3)
    assert np.all(scans[leaf] <= truth32[leaf])
    assert np.all(scans[leaf] <= np.float32(spec.leaf_range_max))
    assert np.all(scans[leaf] >= np.float32(spec.range_min))
    if clutter > 0.0:
        # On beams with no stalk, a leaf is uniform in [range_min, leaf_range_max].
        open_leaves = scans[leaf & (truth32 == np.float32(spec.range_max))]
        assert open_leaves.size > 1000
        expected_mean = (spec.range_min + spec.leaf_range_max) / 2.0
        expected_std = (spec.leaf_range_max - spec.range_min) / math.sqrt(12.0)
        assert open_leaves.mean() == pytest.approx(expected_mean, abs=4 * expected_std / 30.0)


def test_leaves_on_the_window_blank_one_forward_sector_at_a_time() -> None:
    rate = 0.2  # [1/s] occlusions begun per second at clutter 1
    spec = LidarSpec(noise_std=0.0, leaf_return_prob=0.0, occlusion_rate=rate)
    lidar = Lidar(spec)
    lidar.reset(np.random.default_rng(5))
    # a ring of stalks 3 m around the sensor: every beam has a return
    bearings = np.linspace(-math.pi, math.pi, 4000, endpoint=False)
    centres = 3.0 * np.column_stack((np.cos(bearings), np.sin(bearings)))
    radii = np.full(len(centres), 0.01)
    pose = (-spec.mount_x, 0.0, 0.0)
    assert np.all(lidar.true_ranges(pose, centres, radii) < 3.0)
    scans = np.array([lidar.measure(pose, centres, radii, 1.0) for _ in range(40_000)])  # 1000 s
    blank = scans == np.float32(spec.range_max)
    occluded = blank.any(axis=1)
    # one contiguous sector per occluded scan
    for row in blank[occluded][::50]:
        index = np.flatnonzero(row)
        assert np.all(np.diff(index) == 1)
    # occlusions start at `rate` while none is on: occluded fraction r·D / (1 + r·D)
    mean_duration = sum(spec.occlusion_duration) / 2.0
    expected = rate * mean_duration / (1.0 + rate * mean_duration)
    assert occluded.mean() == pytest.approx(expected, rel=0.15)
    starts = np.flatnonzero(occluded[1:] & ~occluded[:-1]) + 1
    ends = np.flatnonzero(occluded[:-1] & ~occluded[1:]) + 1
    durations = (ends - starts[: len(ends)]) / spec.rate
    assert durations.min() >= spec.occlusion_duration[0] - 1.0 / spec.rate
    assert durations.max() <= spec.occlusion_duration[1] + 1.0 / spec.rate
    # the sectors gather about the forward axis (the robot drives into the leaves)
    centre = np.array([lidar.angles[np.flatnonzero(blank[i])].mean() for i in starts])
    assert abs(centre.mean()) < 0.15
    assert np.mean(np.abs(centre) < 0.7) > 0.55
    # no canopy, no leaves
    lidar.reset(np.random.default_rng(5))
    clear = np.array([lidar.measure(pose, centres, radii, 0.0) for _ in range(2000)])
    assert not np.any(clear == np.float32(spec.range_max))


def test_readings_are_clipped_to_the_range_limits() -> None:
    spec = LidarSpec(noise_std=0.5)
    lidar = Lidar(spec)
    lidar.reset(np.random.default_rng(4))
    pose = (0.0, 0.0, 0.0)
    centres = np.vstack(
        (on_beam(lidar, pose, 100, 0.1), on_beam(lidar, pose, 900, spec.range_max - 0.1))
    )
    scans = np.array([lidar.measure(pose, centres, np.full(2, 0.01), 1.0) for _ in range(200)])
    assert scans.min() >= np.float32(spec.range_min)
    assert scans.max() <= np.float32(spec.range_max)
    assert np.any(scans[:, 100] == np.float32(spec.range_min))


def test_same_seed_gives_identical_scans() -> None:
    pose = (0.5, -0.5, 0.7)
    centres, radii = random_scene(5)

    def scans(seed: int) -> np.ndarray:
        lidar = Lidar()
        lidar.reset(np.random.default_rng(seed))
        return np.array([lidar.measure(pose, centres, radii, 0.8) for _ in range(5)])

    np.testing.assert_array_equal(scans(11), scans(11))
    assert not np.array_equal(scans(11), scans(12))


def test_points_round_trip_to_stalk_surfaces() -> None:
    lidar = Lidar()
    pose = (4.0, -3.0, 2.2)
    centres, radii = random_scene(6)
    centres = centres + np.array(pose[:2])
    ranges = lidar.true_ranges(pose, centres, radii)
    points = lidar.points(ranges)
    assert points.shape == (int(np.sum(ranges < SPEC.range_max)), 2)
    assert points.dtype == np.float64

    cos_t, sin_t = math.cos(pose[2]), math.sin(pose[2])
    world = np.column_stack(
        (
            pose[0] + cos_t * points[:, 0] - sin_t * points[:, 1],
            pose[1] + sin_t * points[:, 0] + cos_t * points[:, 1],
        )
    )
    gaps = np.hypot(*(world[:, None, :] - centres[None, :, :]).transpose(2, 0, 1)) - radii
    np.testing.assert_allclose(gaps.min(axis=1), 0.0, atol=1e-9)


def test_points_of_a_single_beam_in_body_frame() -> None:
    lidar = Lidar()
    ranges = np.full(SPEC.n_beams, SPEC.range_max, dtype=np.float32)
    ranges[540] = 2.0
    np.testing.assert_allclose(lidar.points(ranges), [[SPEC.mount_x + 2.0, 0.0]], atol=1e-12)


def test_measure_requires_reset_and_valid_clutter() -> None:
    lidar = Lidar()
    empty = (np.empty((0, 2)), np.empty(0))
    with pytest.raises(RuntimeError, match="reset"):
        lidar.measure((0.0, 0.0, 0.0), *empty, clutter=0.0)
    lidar.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="clutter"):
        lidar.measure((0.0, 0.0, 0.0), *empty, clutter=1.5)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("n_beams", {"n_beams": 1}),
        ("n_beams", {"n_beams": 10.0}),
        ("fov", {"fov": 0.0}),
        ("fov", {"fov": 7.0}),
        ("range_min", {"range_min": -0.1}),
        ("range_max", {"range_max": 0.01}),
        ("noise_std", {"noise_std": -0.01}),
        ("rate", {"rate": 0.0}),
        ("mount_x", {"mount_x": math.nan}),
        ("leaf_return_prob", {"leaf_return_prob": 1.5}),
        ("leaf_range_max", {"leaf_range_max": 0.05}),
    ],
)
def test_spec_validation_names_the_field(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=field):
        LidarSpec(**kwargs)


def test_rough_bearing_stays_within_its_error_bound() -> None:
    # white-box: the compiled scan's private bearing approximation against its public bound
    from cropnav_gym.sensors.lidar import ROUGH_BEARING_ERROR, _rough_bearing

    angles = np.linspace(-math.pi, math.pi, 20001)
    for radius in (0.05, 1.0, 9.0):
        rough = np.array(
            [_rough_bearing(radius * math.sin(a), radius * math.cos(a)) for a in angles]
        )
        error = np.abs(np.angle(np.exp(1j * (rough - angles))))
        assert error.max() < ROUGH_BEARING_ERROR
        assert error.max() > 0.5 * ROUGH_BEARING_ERROR  # the bound is not loose by orders


def test_hidden_stalks_are_skipped_without_changing_the_scan() -> None:
    rng = np.random.default_rng(11)
    centres = rng.uniform(-6.0, 6.0, (2000, 2))
    radii = np.full(2000, 0.01)
    lidar = Lidar()
    order = np.argsort(np.hypot(*(centres - (0.2, 0.0)).T))
    nearest_first = lidar.true_ranges((0.0, 0.0, 0.0), centres[order], radii)
    farthest_first = lidar.true_ranges((0.0, 0.0, 0.0), centres[order[::-1]], radii)
    np.testing.assert_array_equal(nearest_first, farthest_first)
