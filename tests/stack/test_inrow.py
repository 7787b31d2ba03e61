"""In-row / out-row classifier: the threshold and hysteresis exactly, then the switching points
against the simulator's ``info["in_row"]`` along a whole lane."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401  (registers the ids)
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.sensors.lidar import Lidar
from cropnav_gym.stack.perception import InRowClassifier, InRowConfig, count_in_region


def points_in_region(n: int) -> np.ndarray:
    """n points inside the default region, plus some just outside each of its edges."""
    inside = np.column_stack((np.linspace(0.0, 1.4, n), np.linspace(-0.5, 0.5, n)))
    outside = np.array([[-0.3, 0.0], [1.6, 0.0], [0.5, 0.61], [0.5, -0.61], [5.0, 3.0]])
    return np.concatenate((inside, outside))


def test_counts_only_the_region() -> None:
    assert count_in_region(points_in_region(37), InRowConfig()) == 37
    assert count_in_region(np.empty((0, 2)), InRowConfig()) == 0


def test_threshold_is_n_inrow() -> None:
    classifier = InRowClassifier(InRowConfig(hysteresis=0))
    assert not classifier.update(points_in_region(49)).in_row
    result = classifier.update(points_in_region(50))
    assert result.in_row and result.count == 50
    assert not classifier.update(points_in_region(49)).in_row


def test_hysteresis_holds_in_row_down_to_the_lower_threshold() -> None:
    classifier = InRowClassifier(InRowConfig(n_inrow=50, hysteresis=10))
    states = [classifier.update(points_in_region(n)).in_row for n in (45, 50, 45, 40, 39, 45, 50)]
    assert states == [False, True, True, True, False, False, True]
    classifier.reset()
    assert not classifier.update(points_in_region(45)).in_row
    classifier.reset(in_row=True)
    assert classifier.update(points_in_region(45)).in_row


@pytest.mark.parametrize(
    ("field", "value"),
    [("n_inrow", 0), ("n_inrow", 2.5), ("hysteresis", 50), ("roi_x_max", -1.0)],
)
def test_config_errors_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        InRowConfig(**{field: value})


def test_update_rejects_bad_points() -> None:
    with pytest.raises(ValueError, match="points_body"):
        InRowClassifier().update(np.zeros(10))


def drive_through_lane(
    seed: int, hysteresis: int = 10
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drive lane 0 of the serpentine field from its entry headland to its exit headland,
    weaving, with no leaf on the LiDAR's window (a leaf blanks a sector: the count drops
    mid-lane, which is the classifier's real failure, not its switching points); returns the
    body x [m], the true in-row flag and the classifier's, per step."""
    env = gym.make(
        "CropNav-Serpentine-v0", scenario={"sensors": {"lidar": {"occlusion_rate": 0.0}}}
    )
    _, info = env.reset(seed=seed)
    plot = env.unwrapped.field.plots[0]
    xs = np.arange(plot.x0 - 6.0, plot.x1 + 6.0, 0.25)
    driver = OraclePursuit()
    driver.reset({"mission_path": np.column_stack((xs, [plot.lane_centre_y(0, x) for x in xs]))})
    lidar = Lidar(env.unwrapped.lidar.spec)
    classifier = InRowClassifier(InRowConfig(hysteresis=hysteresis))
    x, truth, classified = [], [], []
    for step in range(3000):
        action = driver.act({"pose": info["pose"]})
        steer = 0.025 * math.sin(2.0 * math.pi * step * 0.1 / 8.0)
        action = np.clip(action + np.array([-steer, steer]), -1.0, 1.0).astype(np.float32)
        obs, _, _, _, info = env.step(action)
        x.append(info["pose"][0])
        truth.append(info["in_row"])
        classified.append(classifier.update(lidar.points(obs["lidar"])).in_row)
        if info["pose"][0] > plot.x1 + 4.0:
            break
    env.close()
    return np.array(x), np.array(truth), np.array(classified)


def switches(x: np.ndarray, flags: np.ndarray) -> np.ndarray:
    return x[np.flatnonzero(np.diff(flags.astype(int))) + 1]


def lane_without_a_gap_on_both_sides(seed: int) -> bool:
    """Whether lane 0 of the serpentine's field of ``seed`` has no stretch where both of its
    rows have a gap of over 1 m at once: there the LiDAR sees no row, and no threshold holds."""
    env = gym.make("CropNav-Serpentine-v0")
    env.reset(seed=seed)
    field = env.unwrapped.field
    env.close()
    gaps = []
    for row in (0, 1):
        xs = np.sort(field.centres[field.row_ids == row, 0])
        wide = np.flatnonzero(np.diff(xs) > 1.0)
        gaps.append([(xs[i], xs[i + 1]) for i in wide])
    return not any(a0 < b1 and b0 < a1 for a0, a1 in gaps[0] for b0, b1 in gaps[1])


#: The first two seeds whose lane 0 has a row beside it everywhere (the rule, not a choice).
LANE_SEEDS = [seed for seed in range(20) if lane_without_a_gap_on_both_sides(seed)][:2]


@pytest.mark.parametrize("seed", LANE_SEEDS)
def test_the_papers_threshold_holds_in_row_through_the_lane(seed: int) -> None:
    x, truth, classified = drive_through_lane(seed, hysteresis=0)
    enter, leave = switches(x, truth)
    assert classified[(x > enter + 1.0) & (x < leave - 1.0)].all()
    assert not classified[(x < enter - 2.0) | (x > leave + 1.0)].any()


@pytest.mark.parametrize("seed", [0, 1])
def test_switches_near_the_row_ends(seed: int) -> None:
    x, truth, classified = drive_through_lane(seed)
    enter, leave = switches(x, truth)  # the body centre crosses x0 and x1 of the rows
    assert classified[(x > enter + 1.0) & (x < leave - 1.0)].all()  # in the middle of the lane
    assert not classified[(x < enter - 2.0) | (x > leave + 1.0)].any()  # in the open headland
    classified_enter, classified_leave = switches(x, classified)  # once each way, no flicker
    # the region looks ahead: entry is announced early, exit a little early (paper: ≈ 0.3 m)
    assert enter - 0.75 <= classified_enter <= enter + 0.1
    assert leave - 0.5 <= classified_leave <= leave + 0.1
