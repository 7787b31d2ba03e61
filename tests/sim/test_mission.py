"""Missions: waypoint patterns, the path's arc length and the windowed projection."""

import math

import numpy as np
import pytest

from cropnav_gym.sim.field import Field, FieldSpec
from cropnav_gym.sim.mission import Mission, MissionPath, MissionSpec

FIELD = Field(FieldSpec(), np.random.default_rng(0))


def build(**spec) -> Mission:
    return Mission.build(MissionSpec(**spec), FIELD, np.random.default_rng(0))


def test_serpentine_visits_every_lane_alternating_direction():
    mission = build()
    assert mission.lanes == (0, 1, 2, 3, 4, 5)
    wps = mission.waypoints
    assert len(wps) == 12
    # entries and exits 3 m outside the 90 m rows, on the lane centres
    np.testing.assert_allclose(wps[:4, 0], [-3.0, 93.0, 93.0, -3.0])
    np.testing.assert_allclose(wps[:4, 1], [0.38, 0.38, 1.14, 1.14])
    assert mission.path.length == pytest.approx(2.0 + 6 * 96.0 + 5 * 0.76)


def test_skip_pattern_and_explicit_lanes():
    assert build(pattern="skip", skip=1).lanes == (0, 2, 4)
    assert build(lanes=(5, 2)).lanes == (5, 2)
    with pytest.raises(ValueError, match=r"mission\.lanes"):
        build(lanes=(9,))


def test_random_pattern_picks_adjacent_lanes():
    lanes = {
        Mission.build(
            MissionSpec(pattern="random", n_lanes=2), FIELD, np.random.default_rng(seed)
        ).lanes
        for seed in range(30)
    }
    assert all(b == a + 1 for a, b in lanes)
    assert len(lanes) > 2


@pytest.mark.parametrize("start_distance", [0.0, 2.0])
def test_waypoint_arc_lengths(start_distance):
    mission = build(start_distance=start_distance)
    for point, s in zip(mission.waypoints, mission.waypoint_s, strict=True):
        x, y, _ = mission.path.point_at(s)
        assert math.hypot(x - point[0], y - point[1]) < 1e-9


def test_start_pose_faces_the_first_lane():
    mission = build(start_lateral_std=0.0, start_heading_std=0.0)
    assert mission.start == pytest.approx((-5.0, 0.38, 0.0))


def test_projection_stays_within_its_window():
    path = MissionPath(np.array([[0.0, 0.0], [96.0, 0.0], [96.0, 0.76], [0.0, 0.76]]))
    # at x = 50 between the outbound and return legs, the window decides which leg counts
    s, d = path.project(50.0, 0.3, 40.0, 60.0)
    assert (s, d) == pytest.approx((50.0, 0.3))
    s, d = path.project(50.0, 0.3, 130.0, 160.0)
    assert (s, d) == pytest.approx((96.76 + 46.0, 0.46))
    x, y, heading = path.point_at(96.5)
    assert (x, y, heading) == pytest.approx((96.0, 0.5, math.pi / 2))


def test_path_needs_two_points():
    with pytest.raises(ValueError, match="points"):
        MissionPath(np.zeros((1, 2)))
