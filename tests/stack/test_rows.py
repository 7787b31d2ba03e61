"""Row perception: exact geometry on synthetic rows, then accuracy against simulator truth.

The simulator tests drive the first lane of CropNav-Serpentine-v0 with a ground-truth
pure-pursuit driver along the lane's true centre line, weaving on purpose (σ of the true offset
≈ 6.5 cm) so that a filter that ignored the scan could not pass, and compare the estimate with
``info["lane_offset"]`` and the true heading relative to the lane while ``info["in_row"]``.
RMS lateral / heading error measured here, seed 0 (seeds 0–4 in brackets):

- straight rows: 4.9 mm / 0.25° (4.5–5.2 mm / 0.20–0.28°)
- sine rows, 1 m amplitude, 60 m wavelength: 6.1 mm / 0.63° (5.1–6.1 mm / 0.57–0.63°)
- left row removed over 15 m, inside the stretch (right row only): 7.8 mm / 0.25°
  (7.7–11.1 mm / 0.24–0.28°); whole lane 6.3 mm / 0.41°
- gappy stand (envs/gappy_stand.yaml): 5.8 mm / 0.33° (5.3–6.9 mm / 0.23–0.44°); its
  one-sided updates alone 10.9 mm / 0.71°
- whole serpentine, six lanes with five headland re-acquisitions (slow test, seed 3):
  4.7 mm / 0.18°, largest error 20 mm
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.config import load_yaml
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.sensors.lidar import Lidar
from cropnav_gym.stack.perception import RowPerception, RowPerceptionConfig
from cropnav_gym.stack.perception.row_lines import fit_line, lane_from_line

SPACING = 0.76  # [m]
MU, NU = 0.97, 0.85  # nominal traction coefficients the stack assumes
WHEEL_MAX, TRACK = 1.2, 0.27  # [m/s], [m]
DT = 0.1  # [s] control period
CURVED = {"field": {"curve": "sine", "curve_amplitude": 1.0, "curve_wavelength": 60.0}}


# --- synthetic rows ---------------------------------------------------------------------------


def rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def synthetic_scan(
    d_lane: float,
    phi: float,
    sides: tuple[float, ...] = (1.0, -1.0),
    row_y: dict[float, float] | None = None,
) -> np.ndarray:
    """Body-frame points of perfect rows at y = ±s/2 of the lane frame, seen by a robot at
    offset d_lane (left positive) and heading phi relative to the lane."""
    xs = np.arange(-1.0, 5.0, 0.05)
    rows = []
    for side in sides:
        y = (row_y or {}).get(side, side * 0.5 * SPACING)
        rows.append(np.column_stack((xs, np.full_like(xs, y))))
    lane = np.concatenate(rows) - (0.0, d_lane)
    return rotate(lane, -phi)


def settle(perception: RowPerception, points: np.ndarray, n: int = 40):
    estimate = None
    for _ in range(n):
        estimate = perception.update(points, (0.0, 0.0), MU, NU, DT)
    return estimate


@pytest.mark.parametrize(
    ("d_lane", "phi"), [(0.0, 0.0), (0.07, math.radians(5.0)), (-0.12, math.radians(-7.0))]
)
def test_two_perfect_rows_give_the_exact_lane(d_lane: float, phi: float) -> None:
    estimate = settle(RowPerception(), synthetic_scan(d_lane, phi))
    assert estimate.valid_left and estimate.valid_right
    assert estimate.d_lane == pytest.approx(d_lane, abs=1e-3)
    assert estimate.phi == pytest.approx(phi, abs=math.radians(0.1))
    # the lines themselves are exact, whatever the filter did on the way
    for line, side in ((estimate.left, 1.0), (estimate.right, -1.0)):
        z, _ = lane_from_line(line, side, SPACING, estimate.rotation, (0.01, 0.01))
        assert z == pytest.approx([d_lane, phi], abs=1e-9)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_one_row_is_enough(side: float) -> None:
    d_lane, phi = -0.09, math.radians(4.0)
    estimate = settle(RowPerception(), synthetic_scan(d_lane, phi, sides=(side,)))
    assert (estimate.valid_left, estimate.valid_right) == (side > 0, side < 0)
    assert estimate.d_lane == pytest.approx(d_lane, abs=1e-3)
    assert estimate.phi == pytest.approx(phi, abs=math.radians(0.1))


def test_no_rows_predicts_with_the_kinodynamic_model() -> None:
    perception = RowPerception()
    settle(perception, synthetic_scan(0.05, math.radians(3.0)))
    state, cov = perception.state.copy(), perception.cov.copy()
    v, omega = 0.5, 0.2
    estimate = perception.update(np.empty((0, 2)), (v, omega), MU, NU, DT)
    assert not estimate.updated
    assert estimate.left is None and estimate.right is None
    # Eq. (1) in lane coordinates: d' = μ v sin φ, φ' = ν ω
    assert estimate.d_lane == pytest.approx(state[0] + MU * v * math.sin(state[1]) * DT)
    assert estimate.phi == pytest.approx(state[1] + NU * omega * DT)
    assert estimate.d_lane_std > math.sqrt(cov[0, 0])
    assert estimate.phi_std > math.sqrt(cov[1, 1])


def test_leaf_clutter_does_not_bias_the_lines() -> None:
    rng = np.random.default_rng(0)
    d_lane, phi = 0.06, math.radians(-3.0)
    perception = RowPerception()
    errors = []
    for step in range(150):
        rows = synthetic_scan(d_lane, phi) + rng.normal(0.0, 0.012, (240, 2))
        # short spurious returns between the rows, denser than the simulator's
        leaves = rng.uniform((0.0, -0.4), (2.0, 0.4), (60, 2))
        estimate = perception.update(np.concatenate((rows, leaves)), (0.0, 0.0), MU, NU, DT)
        if step >= 50:
            errors.append((estimate.d_lane - d_lane, estimate.phi - phi))
    errors = np.array(errors)
    assert np.abs(errors.mean(axis=0)) == pytest.approx([0.0, 0.0], abs=2e-3)  # measured 0.85 mm
    assert errors[:, 0].std() < 5e-3  # [m]; measured 2.2 mm
    assert errors[:, 1].std() < math.radians(0.3)


def test_inconsistent_lane_width_rejects_one_side() -> None:
    perception = RowPerception()
    settle(perception, synthetic_scan(0.0, 0.0))
    # the right row moved 0.12 m inwards: the pair is 0.64 m wide, the left row agrees
    estimate = perception.update(
        synthetic_scan(0.0, 0.0, row_y={-1.0: -0.26}), (0.0, 0.0), MU, NU, DT
    )
    assert estimate.valid_left
    assert not estimate.valid_right
    assert estimate.right.reason == "lane_width"


def test_a_jump_fails_the_continuity_check() -> None:
    perception = RowPerception()
    settle(perception, synthetic_scan(0.0, 0.0))
    estimate = perception.update(
        synthetic_scan(0.0, 0.0, sides=(1.0,), row_y={1.0: 0.2}), (0, 0), MU, NU, DT
    )
    assert not estimate.valid_left
    assert estimate.left.reason == "offset_jump"
    assert not estimate.updated


def test_short_or_sparse_lines_are_rejected() -> None:
    perception = RowPerception()
    settle(perception, synthetic_scan(0.0, 0.0))
    left = synthetic_scan(0.0, 0.0, sides=(1.0,))
    short = np.column_stack((np.linspace(1.0, 1.5, 30), np.full(30, 0.5 * SPACING)))
    sparse = left[(left[:, 0] >= 0.0) & (left[:, 0] <= 3.0)][::10]  # 7 points over 3 m
    for points, reason in ((short, "short"), (sparse, "few_points")):
        right = synthetic_scan(0.0, 0.0, sides=(-1.0,))
        estimate = perception.update(np.concatenate((points, right)), (0, 0), MU, NU, DT)
        assert estimate.valid_right and not estimate.valid_left
        assert estimate.left.reason == reason


def test_driving_the_other_way_flips_the_lane_frame() -> None:
    # heading ≈ π relative to the field's rows: the lane direction is the one nearer the
    # robot's heading, so φ is small and d_lane is measured to the robot's left
    perception = RowPerception()
    perception.reset(phi=math.pi - 0.05)
    assert perception.state == pytest.approx([0.0, -0.05])
    estimate = settle(perception, synthetic_scan(0.1, -0.05))
    assert estimate.d_lane == pytest.approx(0.1, abs=1e-3)


def test_the_state_stays_in_the_robots_lane() -> None:
    perception = RowPerception()
    perception.reset(d_lane=0.5)
    assert perception.state[0] == pytest.approx(0.5 - SPACING)


def test_reacquires_the_lane_after_a_blind_turn() -> None:
    perception = RowPerception()
    settle(perception, synthetic_scan(0.0, 0.0))
    # a headland: nothing seen for longer than reacquire_after while turning on the spot
    for _ in range(30):
        perception.update(np.empty((0, 2)), (0.0, 1.0), MU, NU, DT)
    assert not perception.tracking
    d_lane, phi = 0.1, math.radians(-12.0)  # far from the prediction (≈ 145°)
    estimate = settle(perception, synthetic_scan(d_lane, phi), n=5)
    assert estimate.tracking and estimate.updated
    assert estimate.d_lane == pytest.approx(d_lane, abs=1e-3)
    assert estimate.phi == pytest.approx(phi, abs=math.radians(0.1))


def test_fitted_lines_map_back_onto_the_scan() -> None:
    points = synthetic_scan(0.04, math.radians(6.0))
    estimate = settle(RowPerception(), points)
    for line in (estimate.left, estimate.right):
        ends = line.endpoints_body(estimate.rotation)
        nearest = np.min(np.linalg.norm(points[:, None, :] - ends[None, :, :], axis=2), axis=0)
        assert nearest.max() < 0.05


def _numpy_fit(x: np.ndarray, y: np.ndarray, outlier: float) -> tuple | None:
    """fit_line's maths in numpy: (a, b, n, x_min, x_max, residual std, (var a, cov, var b))."""

    def least_squares(x: np.ndarray, y: np.ndarray) -> tuple | None:
        n = x.size
        if n < 3:
            return None
        sum_x, sum_y = float(x.sum()), float(y.sum())
        sxx = float(np.dot(x, x)) - sum_x * sum_x / n
        if sxx <= 1e-9:
            return None
        slope = (float(np.dot(x, y)) - sum_x * sum_y / n) / sxx
        return (sum_y - slope * sum_x) / n, slope, sum_x / n, sxx

    fit = least_squares(x, y)
    if fit is None:
        return None
    keep = np.abs(y - (fit[0] + fit[1] * x)) <= outlier
    if not keep.all():
        x, y = x[keep], y[keep]
        fit = least_squares(x, y)
        if fit is None:
            return None
    a, b, x_mean, sxx = fit
    n = x.size
    residual = y - (a + b * x)
    variance = float(np.dot(residual, residual)) / (n - 2)
    cov = (variance * (1.0 / n + x_mean**2 / sxx), -variance * x_mean / sxx, variance / sxx)
    return a, b, n, float(x.min()), float(x.max()), math.sqrt(variance), cov


def _numpy_lines(
    perception: RowPerception, points: np.ndarray, rotation: float, expected_left: float
) -> tuple[int, list]:
    """The region, smoothed histogram, boxes and line fits of rows.py's description, in numpy."""
    cfg = perception.config
    half = cfg.roi_half_width * cfg.row_spacing
    c, s = math.cos(rotation), math.sin(rotation)
    x = c * points[:, 0] - s * points[:, 1]
    y = s * points[:, 0] + c * points[:, 1]
    keep = (x >= cfg.roi_x_min) & (x <= cfg.roi_x_max) & (np.abs(y) < half)
    x, y = x[keep], y[keep]
    n_bins = math.ceil(2.0 * half / cfg.histogram_bin)
    bins = np.minimum(((y + half) / cfg.histogram_bin).astype(int), n_bins - 1)
    counts = np.bincount(bins, minlength=n_bins)
    smooth = counts.copy()
    smooth[1:] += counts[:-1]
    smooth[:-1] += counts[1:]
    centres = (np.arange(n_bins) + 0.5) * cfg.histogram_bin - half
    lines = []
    for expected in (expected_left, expected_left - cfg.row_spacing):
        windowed = np.where(np.abs(centres - expected) <= cfg.peak_search, smooth, -1)
        peak = int(np.argmax(windowed))
        if windowed[peak] <= 0:
            lines.append(None)
            continue
        box = np.abs(y - centres[peak]) <= cfg.box_half_width
        lines.append(_numpy_fit(x[box], y[box], cfg.outlier_distance))
    return int(x.size), lines


def test_the_compiled_lines_are_the_numpy_description() -> None:
    """The kernel (perception/kernels.py) against the same steps in numpy, on random rows
    with leaves (the outlier refit), sparse boxes and empty sides: the same region, the same
    boxes, the same lines to rounding."""
    rng = np.random.default_rng(7)
    perception = RowPerception()
    kinds = {"line": 0, "none": 0}
    for _ in range(200):
        n = int(rng.integers(0, 400))
        x = rng.uniform(-1.0, 4.0, n)
        left_share = rng.choice([0.0, 0.5, 1.0])  # both rows, or only one
        side = np.where(rng.random(n) < left_share, 1.0, -1.0)
        y = side * 0.5 * SPACING + rng.uniform(-0.2, 0.2) + 0.01 * rng.standard_normal(n)
        leaves = rng.random(n) < 0.1
        y[leaves] += rng.uniform(-0.15, 0.15, leaves.sum())
        points = np.column_stack((x, y))
        rotation = rng.uniform(-0.3, 0.3)
        expected_left = 0.5 * SPACING + rng.uniform(-0.1, 0.1)
        search = perception.config.peak_search
        # white-box: the step that calls the compiled kernel, against its numpy description
        n_roi, left, right = perception._scan_lines(points, rotation, expected_left, search)
        reference_roi, reference = _numpy_lines(perception, points, rotation, expected_left)
        assert n_roi == reference_roi
        for line, expected in zip((left, right), reference, strict=True):
            assert (line is None) == (expected is None)
            if line is None:
                kinds["none"] += 1
                continue
            kinds["line"] += 1
            a, b, n_points, x_min, x_max, residual_std, cov = expected
            assert line.n_points == n_points
            assert (line.intercept, line.slope) == pytest.approx((a, b), abs=1e-12)
            assert (line.x_min, line.x_max) == (x_min, x_max)
            assert line.residual_std == pytest.approx(residual_std, rel=1e-9)
            assert line.cov == pytest.approx(cov, rel=1e-9, abs=1e-18)
    assert kinds["line"] > 150 and kinds["none"] > 10


def test_fit_line_needs_three_points_and_spread() -> None:
    assert fit_line(np.array([0.0, 1.0]), np.array([0.0, 0.0]), 0.1) is None
    assert fit_line(np.full(5, 1.0), np.arange(5.0), 0.1) is None
    line = fit_line(np.arange(5.0), 0.3 + 0.1 * np.arange(5.0), 0.1)
    assert (line.intercept, line.slope) == pytest.approx((0.3, 0.1))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("row_spacing", -1.0),
        ("box_half_width", 0.5),
        ("min_points", 2),
        ("roi_x_max", -1.0),
        ("max_heading_jump", 0.0),
        ("offset_meas_std_min", 0.0),
    ],
)
def test_config_errors_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        RowPerceptionConfig(**{field: value})


def test_update_rejects_bad_input() -> None:
    perception = RowPerception()
    with pytest.raises(ValueError, match="points_body"):
        perception.update(np.zeros((5, 3)), (0.0, 0.0), MU, NU, DT)
    with pytest.raises(ValueError, match="dt"):
        perception.update(np.zeros((5, 2)), (0.0, 0.0), MU, NU, -0.1)


# --- against the simulator ----------------------------------------------------------------------


@dataclass
class Sample:
    """One control step of a drive: the scan and the truth."""

    points: np.ndarray  # (k, 2) body frame [m]
    u: tuple[float, float]  # commanded (v [m/s], ω [rad/s])
    x: float  # [m] body centre, world
    in_row: bool
    lane_offset: float  # [m] true offset from the lane centre, positive to +y
    phi: float  # [rad] true heading minus the lane heading


def drive_lane(
    scenario=None,
    seed: int = 0,
    removed: tuple[int, float, float] | None = None,
    weave: float = 0.025,
) -> list[Sample]:
    """Drive lane 0 of the serpentine field along +x, pursuing its true centre line and weaving
    (a sine steering offset of ``weave`` wheel-speed fractions, period 8 s).

    Args:
        removed: ``(row, x_start, x_end)``: re-scan every step with a LiDAR that does not see
            that row's stalks between x_start and x_end (the robot drives in its lane and
            never touches them).
    """
    # leaves on the window (LidarSpec.occlusion_*) are a failure of their own, tested with the
    # sensor and by the experiment: these scans are of the stand alone
    overrides = load_yaml(scenario) if isinstance(scenario, str) else dict(scenario or {})
    overrides["sensors"] = {"lidar": {"occlusion_rate": 0.0}}
    env = gym.make("CropNav-Serpentine-v0", scenario=overrides)
    _, info = env.reset(seed=seed)
    field = env.unwrapped.field
    plot = field.plots[0]
    xs = np.arange(plot.x0 - 6.0, plot.x1 + 6.0, 0.25)
    centre = np.column_stack((xs, [plot.lane_centre_y(0, x) for x in xs]))
    driver = OraclePursuit()
    driver.reset({"mission_path": centre})
    lidar = Lidar(env.unwrapped.lidar.spec)
    lidar.reset(np.random.default_rng(seed))
    if removed is not None:
        row, start, stop = removed
        gone = (
            (field.row_ids == row) & (field.centres[:, 0] >= start) & (field.centres[:, 0] <= stop)
        )
        centres, radii = field.centres[~gone], field.radii[~gone]
    samples = []
    for step in range(3000):
        action = driver.act({"pose": info["pose"]})
        steer = weave * math.sin(2.0 * math.pi * step * DT / 8.0)
        action = np.clip(action + np.array([-steer, steer]), -1.0, 1.0).astype(np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        pose = info["pose"]
        if removed is None:
            ranges = obs["lidar"]
        else:
            near = np.hypot(*(centres - pose[:2]).T) < 11.0
            clutter = env.unwrapped.world.site.clutter
            ranges = lidar.measure(tuple(pose), centres[near], radii[near], clutter)
        left, right = action.astype(float) * WHEEL_MAX
        lane = field.lane_position(pose[0], pose[1])
        samples.append(
            Sample(
                points=lidar.points(ranges),
                u=(0.5 * (left + right), (right - left) / TRACK),
                x=float(pose[0]),
                in_row=bool(info["in_row"]),
                lane_offset=float(info["lane_offset"]),
                phi=float(pose[2] - lane.heading) if lane is not None else math.nan,
            )
        )
        assert info["interventions"] == 0 and not (terminated or truncated)
        if pose[0] > plot.x1 + 4.0:
            break
    env.close()
    return samples


def run_perception(samples: list[Sample]) -> tuple[np.ndarray, list]:
    """(errors (n, 2) of d_lane and φ while in a row, estimates of those steps)."""
    perception = RowPerception()
    errors, estimates = [], []
    for sample in samples:
        estimate = perception.update(sample.points, sample.u, MU, NU, DT)
        if sample.in_row:
            errors.append((estimate.d_lane - sample.lane_offset, estimate.phi - sample.phi))
            estimates.append((sample, estimate))
    return np.array(errors), estimates


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


@pytest.fixture(scope="module")
def straight() -> list[Sample]:
    return drive_lane()


def test_the_weaving_drive_varies_the_offset(straight: list[Sample]) -> None:
    offsets = np.array([s.lane_offset for s in straight if s.in_row])
    assert offsets.std() > 0.04
    assert np.ptp(offsets) > 0.15


def test_straight_rows_lateral_and_heading_rms(straight: list[Sample]) -> None:
    errors, estimates = run_perception(straight)
    assert len(errors) > 1400  # the whole 90 m lane
    assert rms(errors[:, 0]) < 0.015  # [m]; measured 4.9 mm
    assert rms(errors[:, 1]) < math.radians(1.0)  # measured 0.25°
    assert np.mean([e.valid_left and e.valid_right for _, e in estimates]) > 0.9


def test_curved_rows_lateral_and_heading_rms() -> None:
    errors, _ = run_perception(drive_lane(CURVED))
    assert rms(errors[:, 0]) < 0.02  # [m]; measured 6.1 mm
    assert rms(errors[:, 1]) < math.radians(1.5)  # measured 0.63°


def test_one_row_missing_over_a_stretch() -> None:
    # lane 0 lies between rows 0 (right, y = 0) and 1 (left, y = 0.76): remove the left row
    # over 15 m
    samples = drive_lane(removed=(1, 25.0, 40.0))
    errors, estimates = run_perception(samples)
    stretch = np.array([27.0 <= s.x <= 38.0 for s, _ in estimates])
    one_sided = [e for (s, e), inside in zip(estimates, stretch, strict=True) if inside]
    assert np.mean([not e.valid_left for e in one_sided]) > 0.95
    assert np.mean([e.valid_right for e in one_sided]) > 0.9
    assert rms(errors[stretch, 0]) < 0.02  # [m]; measured 7.8 mm
    assert rms(errors[stretch, 1]) < math.radians(1.0)  # measured 0.25°
    assert rms(errors[:, 0]) < 0.015


def test_gappy_stand_one_sided_updates() -> None:
    errors, estimates = run_perception(drive_lane("envs/gappy_stand.yaml"))
    one_sided = np.array([e.valid_left != e.valid_right for _, e in estimates])
    assert one_sided.sum() > 30  # the long gaps leave one row in view
    assert rms(errors[:, 0]) < 0.015  # measured 5.8 mm
    assert rms(errors[:, 1]) < math.radians(1.0)  # measured 0.33°
    assert rms(errors[one_sided, 0]) < 0.02  # measured 10.9 mm


@pytest.mark.slow
def test_whole_serpentine_reacquires_every_lane() -> None:
    """The mission oracle drives all six lanes; after each headland turn the filter has lost
    the lane and must re-acquire it. Heading is taken against the lane direction nearer the
    robot's (the lane frame's convention), which flips d_lane's sign on the way back. (Leaves
    on the window are off, as in drive_lane.)"""
    env = gym.make(
        "CropNav-Serpentine-v0", scenario={"sensors": {"lidar": {"occlusion_rate": 0.0}}}
    )
    _, info = env.reset(seed=3)
    field = env.unwrapped.field
    driver = OraclePursuit()
    driver.reset(info)
    lidar = Lidar(env.unwrapped.lidar.spec)
    perception = RowPerception()
    errors, lanes = [], set()
    for step in range(12_000):
        action = driver.act(info)
        steer = 0.02 * math.sin(2.0 * math.pi * step * DT / 8.0)
        action = np.clip(action + np.array([-steer, steer]), -1.0, 1.0).astype(np.float32)
        obs, _, terminated, _, info = env.step(action)
        left, right = action.astype(float) * WHEEL_MAX
        u = (0.5 * (left + right), (right - left) / TRACK)
        estimate = perception.update(lidar.points(obs["lidar"]), u, MU, NU, DT)
        x, y, theta = info["pose"]
        lane = field.lane_position(x, y)
        if info["in_row"] and lane.depth > 1.0:
            relative = (theta - lane.heading + math.pi) % (2.0 * math.pi) - math.pi
            backwards = abs(relative) > 0.5 * math.pi
            phi = relative - math.copysign(math.pi, relative) if backwards else relative
            d_lane = -info["lane_offset"] if backwards else info["lane_offset"]
            errors.append((estimate.d_lane - d_lane, estimate.phi - phi))
            lanes.add(info["lane"])
        if terminated:
            break
    assert info["is_success"] and info["interventions"] == 0
    assert lanes == set(range(6))
    errors = np.array(errors)
    assert rms(errors[:, 0]) < 0.015
    assert rms(errors[:, 1]) < math.radians(1.0)
    assert np.abs(errors[:, 0]).max() < 0.06  # no lane ever locked onto a wrong row
