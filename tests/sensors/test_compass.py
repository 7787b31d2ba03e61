"""Compass model: constant per-episode offset, noise, wrapping; and wrap_angle itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cropnav_gym.sensors import Compass, CompassSpec, wrap_angle

SPEC = CompassSpec()


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (math.pi, -math.pi),
        (-math.pi, -math.pi),
        (3.0 * math.pi / 2.0, -math.pi / 2.0),
        (-3.0 * math.pi / 2.0, math.pi / 2.0),
        (10.0 * math.pi + 0.1, 0.1),
        (-1e-17, -1e-17),
    ],
)
def test_wrap_angle_scalar(angle: float, expected: float) -> None:
    wrapped = wrap_angle(angle)
    assert isinstance(wrapped, float)
    assert wrapped == pytest.approx(expected, abs=1e-12)
    assert -math.pi <= wrapped < math.pi


def test_wrap_angle_array_stays_in_half_open_interval() -> None:
    angles = np.concatenate(
        (np.linspace(-50.0, 50.0, 100_001), [math.pi, -math.pi, -1e-17, 1e-17, 2 * math.pi])
    )
    wrapped = wrap_angle(angles)
    assert isinstance(wrapped, np.ndarray)
    assert wrapped.shape == angles.shape
    assert np.all(wrapped >= -math.pi)
    assert np.all(wrapped < math.pi)
    # Same direction: the wrap only removes whole turns.
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)


def test_offset_is_drawn_within_bounds_per_episode() -> None:
    compass = Compass()
    rng = np.random.default_rng(0)
    offsets = []
    for _ in range(2000):
        compass.reset(rng)
        offsets.append(compass.offset)
    offsets = np.array(offsets)
    assert np.all(np.abs(offsets) <= SPEC.offset_max)
    assert offsets.mean() == pytest.approx(0.0, abs=3 * SPEC.offset_max / math.sqrt(3 * 2000))
    assert offsets.std() == pytest.approx(SPEC.offset_max / math.sqrt(3.0), rel=0.05)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_reading_is_heading_minus_offset_plus_noise(seed: int) -> None:
    compass = Compass()
    compass.reset(np.random.default_rng(seed))
    rng = np.random.default_rng(100 + seed)
    headings = rng.uniform(-math.pi, math.pi, 20_000)
    readings = np.array([compass.measure(float(h)) for h in headings])
    assert np.all(readings >= -math.pi)
    assert np.all(readings < math.pi)
    difference = wrap_angle(readings - headings)
    assert difference.mean() == pytest.approx(-compass.offset, abs=4 * SPEC.noise_std / 140.0)
    assert difference.std() == pytest.approx(SPEC.noise_std, rel=0.03)
    # The paper's measurement model: heading = reading + Δθ.
    residual = wrap_angle(headings - (readings + compass.offset))
    assert np.sqrt(np.mean(residual**2)) == pytest.approx(SPEC.noise_std, rel=0.03)


def test_reading_wraps_across_pi() -> None:
    compass = Compass(CompassSpec(offset_max=0.0, noise_std=0.0))
    compass.reset(np.random.default_rng(0))
    assert compass.offset == 0.0
    assert compass.measure(math.pi + 0.25) == pytest.approx(-math.pi + 0.25, abs=1e-12)
    assert compass.measure(math.pi) == -math.pi


def test_same_seed_gives_identical_readings() -> None:
    def readings(seed: int) -> list[float]:
        compass = Compass()
        compass.reset(np.random.default_rng(seed))
        return [compass.measure(0.1 * k) for k in range(100)]

    assert readings(5) == readings(5)
    assert readings(5) != readings(6)


def test_measure_requires_reset() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        Compass().measure(0.0)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("rate", {"rate": -1.0}),
        ("offset_max", {"offset_max": -0.1}),
        ("offset_max", {"offset_max": 4.0}),
        ("noise_std", {"noise_std": -0.01}),
    ],
)
def test_spec_validation_names_the_field(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=field):
        CompassSpec(**kwargs)
