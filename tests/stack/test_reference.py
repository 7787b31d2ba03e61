"""Reference generation: the path geometry, the waypoint and perception references and the
recovery path."""

import math

import numpy as np
import pytest

from cropnav_gym.stack.model import Horizon
from cropnav_gym.stack.reference import (
    Polyline,
    RecoveryPath,
    ReferenceConfig,
    WaypointPath,
    perception_reference,
)


def test_polyline_projection_and_sampling():
    line = Polyline(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 1.0]]))
    assert line.length == pytest.approx(11.0)
    assert line.project(4.0, 0.3) == pytest.approx(4.0)
    assert line.project(9.8, 0.9, 10.2, 12.0) == pytest.approx(10.9)
    np.testing.assert_allclose(line.sample(np.array([10.5]))[0], [10.0, 0.5, math.pi / 2])


def test_the_compiled_path_geometry_is_its_numpy_description():
    """Polyline.project and sample, the heading unwrap and the feed-forward (compiled in
    reference.py) against the same maths in numpy, on random paths and windows."""
    # white-box: the private compiled kernels against the maths they compile
    from cropnav_gym.stack.reference import _feed_forward, _unwrap_from

    rng = np.random.default_rng(3)
    for _ in range(100):
        line = Polyline(np.cumsum(rng.normal(0.0, 3.0, (int(rng.integers(2, 30)), 2)), axis=0))
        a, lengths, starts = line.points[:-1], line.lengths, line.starts
        d = np.column_stack([np.cos(line.headings), np.sin(line.headings)])
        for _ in range(10):
            x, y = rng.normal(0.0, 10.0, 2)
            s_low = rng.uniform(-5.0, line.length)
            s_high = s_low + rng.uniform(0.0, 5.0)
            t = np.einsum("ij,ij->i", np.array([x, y]) - a, d)
            lo = np.clip(s_low - starts[:-1], 0.0, lengths)
            t = np.clip(t, lo, np.maximum(lo, np.clip(s_high - starts[:-1], 0.0, lengths)))
            gap = a + t[:, None] * d - (x, y)
            distance = np.einsum("ij,ij->i", gap, gap)
            distance[(starts[1:] < s_low) | (starts[:-1] > s_high)] = np.inf
            k = int(np.argmin(distance))
            assert line.project(x, y, s_low, s_high) == pytest.approx(starts[k] + t[k], abs=1e-12)
        s = rng.uniform(-3.0, line.length + 3.0, 21)
        clamped = np.clip(s, 0.0, line.length)
        k = np.clip(np.searchsorted(starts, clamped, side="right") - 1, 0, len(lengths) - 1)
        heading = line.headings[k]
        along = clamped - starts[k]
        expected = np.column_stack(
            [a[k, 0] + along * np.cos(heading), a[k, 1] + along * np.sin(heading), heading]
        )
        np.testing.assert_allclose(line.sample(s), expected, atol=1e-12)
        headings, theta0 = rng.uniform(-10.0, 10.0, 21), rng.uniform(-20.0, 20.0)
        unwrapped = np.unwrap(headings)
        np.testing.assert_allclose(
            _unwrap_from(theta0, headings),
            unwrapped + 2.0 * math.pi * np.round((theta0 - unwrapped[0]) / (2.0 * math.pi)),
            atol=1e-12,
        )
        states = rng.normal(0.0, 1.0, (21, 3))
        step = np.diff(states, axis=0)
        speed = np.hypot(step[:, 0], step[:, 1]) / 0.1
        omega = np.clip(step[:, 2] / 0.1, -1.0, 1.0)
        for reverse in (False, True):
            np.testing.assert_allclose(
                _feed_forward(states, 0.1, 1.0, reverse),
                np.column_stack([-speed if reverse else speed, omega]),
                atol=1e-12,
            )


def test_waypoint_reference_runs_ahead_at_cruise_and_slows_for_turns():
    cfg = ReferenceConfig(speed=0.6, turn_speed=0.25)
    path = WaypointPath(
        np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 0.76], [0.0, 0.76]]), Horizon(10, 0.1), cfg
    )
    for x in (2.0, 4.0):
        path.update_progress((x, 0.1, 0.0))
    ref = path.reference((5.0, 0.1, 0.0))
    np.testing.assert_allclose(ref.states[:, 0], 5.0 + 0.06 * np.arange(11))
    np.testing.assert_allclose(ref.states[:, 1], 0.0)
    np.testing.assert_allclose(ref.inputs, [[0.6, 0.0]] * 10)
    for x in range(8, 20, 2):
        path.update_progress((float(x), 0.0, 0.0))
    near_turn = path.reference((19.9, 0.0, 0.0))
    assert near_turn.inputs[0, 0] == pytest.approx(0.25)
    # past the corner the reference turns to the short headland leg (+y)
    assert near_turn.states[-1, 2] == pytest.approx(math.pi / 2)
    assert path.progress == pytest.approx(19.9)


def test_waypoint_progress_does_not_jump_to_the_next_lane():
    path = WaypointPath(
        np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 0.76], [0.0, 0.76]]), Horizon(20, 0.1)
    )
    for x in range(0, 11, 2):
        path.update_progress((float(x), 0.0, 0.0))
    # drifting towards the return leg mid-lane keeps the outbound leg's progress
    assert path.update_progress((10.5, 0.5, 0.0)) == pytest.approx(10.5)


def test_perception_reference_is_the_lane_centre():
    cfg = ReferenceConfig(speed=0.5)
    # robot 0.1 m left of the centre of a lane along +x, turned 0.2 rad to the left
    ref = perception_reference((3.0, 0.48, 0.2), 0.1, 0.2, Horizon(5, 0.1), cfg)
    np.testing.assert_allclose(ref.states[:, 1], 0.38, atol=1e-12)
    np.testing.assert_allclose(ref.states[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diff(ref.states[:, 0]), 0.05)


def test_recovery_reverses_along_the_recorded_path_facing_forward():
    cfg = ReferenceConfig(recovery_speed=0.3, recovery_distance=1.0)
    recovery = RecoveryPath(Horizon(5, 0.1), 10.0, cfg)
    for k in range(40):  # drove 2 m along +x, then stood stuck for a while
        recovery.record((0.05 * k, 0.0, 0.0))
    for _ in range(20):
        recovery.record((1.95, 0.0, 0.0))
    recovery.start((1.95, 0.0, 0.0))
    ref = recovery.reference((1.95, 0.0, 0.0))
    assert not ref.finished
    np.testing.assert_allclose(ref.states[:, 0], 1.95 - 0.03 * np.arange(6))
    np.testing.assert_allclose(ref.states[:, 2], 0.0)  # still facing +x
    np.testing.assert_allclose(ref.inputs[:, 0], -0.3)
    done = recovery.reference((0.95, 0.0, 0.0))  # 1 m back: the end of the recovery path
    assert done.finished and not recovery.active


def test_recovery_without_a_past_backs_straight_up():
    horizon = Horizon(20, 0.1)
    recovery = RecoveryPath(horizon, 10.0, ReferenceConfig(recovery_min_distance=0.4))
    recovery.start((2.0, 1.0, math.pi / 2))
    ref = recovery.reference((2.0, 1.0, math.pi / 2))
    assert ref.states[-1, 1] < 1.0 and ref.states[-1, 0] == pytest.approx(2.0)
    with pytest.raises(RuntimeError, match="start"):
        RecoveryPath(horizon, 10.0).reference((0.0, 0.0, 0.0))


def test_the_reference_config_names_a_bad_value():
    with pytest.raises(ValueError, match="speed"):
        ReferenceConfig(speed=-1.0)
