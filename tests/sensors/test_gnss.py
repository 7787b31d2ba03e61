"""GNSS model: open-sky RTK, multipath bias statistics, fix quality, dropouts, reported std."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cropnav_gym.sensors import FIX_FLOAT, FIX_NONE, FIX_RTK, FIX_SINGLE, Gnss, GnssSpec

SPEC = GnssSpec()
TRUE_XY = (12.0, -34.0)


def run(
    gnss: Gnss, n: int, dt: float, exposure: float, start: float = 0.0
) -> tuple[list, np.ndarray]:
    """Runs n epochs; returns the readings and the ground-truth bias after each epoch."""
    readings = []
    biases = np.empty((n, 2))
    for k in range(n):
        readings.append(gnss.measure(start + (k + 1) * dt, TRUE_XY, exposure))
        biases[k] = gnss.bias
    return readings, biases


def errors(readings: list) -> np.ndarray:
    return np.array([(r.east - TRUE_XY[0], r.north - TRUE_XY[1]) for r in readings])


def autocorrelation(series: np.ndarray, lag: int) -> float:
    centred = series - series.mean(axis=0)
    return float(np.sum(centred[lag:] * centred[:-lag]) / np.sum(centred * centred))


@pytest.fixture(scope="module")
def deep_canopy() -> tuple[Gnss, list, np.ndarray]:
    """A long 5 Hz run deep under a closed canopy, with a known correlation time."""
    gnss = Gnss(GnssSpec(bias_tau_min=30.0, bias_tau_max=30.0))
    gnss.reset(np.random.default_rng(2024))
    readings, biases = run(gnss, 150_000, 0.2, 1.0)
    return gnss, readings, biases


def test_open_sky_is_rtk_with_rtk_noise() -> None:
    gnss = Gnss()
    gnss.reset(np.random.default_rng(0))
    readings, biases = run(gnss, 5000, 0.2, 0.0)
    assert all(r is not None and r.fix == FIX_RTK for r in readings)
    error = errors(readings)
    assert error.mean(axis=0) == pytest.approx([0.0, 0.0], abs=3 * SPEC.rtk_std / 70.0)
    assert error.std(axis=0) == pytest.approx([SPEC.rtk_std] * 2, rel=0.04)
    assert np.all(biases == 0.0)
    assert all(r.std == SPEC.rtk_std for r in readings)


def test_deep_canopy_rms_error_is_bias_plus_noise(deep_canopy) -> None:
    _, readings, biases = deep_canopy
    solutions = [r for r in readings if r is not None]
    noise_var = np.mean(
        [
            {FIX_RTK: SPEC.rtk_std, FIX_FLOAT: SPEC.float_std, FIX_SINGLE: SPEC.single_std}[r.fix]
            ** 2
            for r in solutions
        ]
    )
    rms = np.sqrt(np.mean(errors(solutions) ** 2, axis=0))
    expected = math.sqrt(SPEC.bias_std**2 + noise_var)
    assert rms == pytest.approx([expected] * 2, rel=0.06)
    # The bias alone has the stationary std of the spec.
    assert biases.std(axis=0) == pytest.approx([SPEC.bias_std] * 2, rel=0.08)


def test_bias_autocorrelation_at_lag_tau_is_one_over_e(deep_canopy) -> None:
    gnss, _, biases = deep_canopy
    lag = round(gnss.tau / 0.2)
    for axis in range(2):
        assert autocorrelation(biases[:, axis], lag) == pytest.approx(math.exp(-1.0), abs=0.06)
    assert autocorrelation(biases[:, 0], 5 * lag) == pytest.approx(math.exp(-5.0), abs=0.06)


def test_bias_is_exact_over_any_epoch_spacing() -> None:
    """Epochs exactly τ apart give lag-1 autocorrelation e^-1 with independent innovations."""
    gnss = Gnss()
    gnss.reset(np.random.default_rng(5))
    assert SPEC.bias_tau_min <= gnss.tau <= SPEC.bias_tau_max
    _, biases = run(gnss, 40_000, gnss.tau, 1.0)
    for axis in range(2):
        assert autocorrelation(biases[:, axis], 1) == pytest.approx(math.exp(-1.0), abs=0.015)
    assert biases.std(axis=0) == pytest.approx([SPEC.bias_std] * 2, rel=0.03)


def test_tau_is_drawn_per_episode_in_range() -> None:
    gnss = Gnss()
    rng = np.random.default_rng(9)
    taus = []
    for _ in range(500):
        gnss.reset(rng)
        taus.append(gnss.tau)
    assert min(taus) >= SPEC.bias_tau_min
    assert max(taus) <= SPEC.bias_tau_max
    assert np.mean(taus) == pytest.approx((SPEC.bias_tau_min + SPEC.bias_tau_max) / 2, rel=0.03)


def test_deep_canopy_fix_is_mostly_worse_than_rtk(deep_canopy) -> None:
    _, readings, _ = deep_canopy
    fixes = np.array([r.fix for r in readings if r is not None])
    assert np.mean(fixes == FIX_RTK) < 0.01
    assert np.mean(fixes == FIX_SINGLE) > 0.9
    assert set(np.unique(fixes)) <= {FIX_SINGLE, FIX_FLOAT, FIX_RTK}


@pytest.mark.parametrize("exposure", [0.0, 0.5, 1.0])
def test_dropout_fraction_scales_with_exposure(exposure: float) -> None:
    gnss = Gnss()
    gnss.reset(np.random.default_rng(11))
    readings, _ = run(gnss, 40_000, 0.2, exposure)
    fraction = np.mean([r is None for r in readings])
    assert fraction == pytest.approx(SPEC.dropout_prob * exposure, abs=0.004)


def test_fix_degrades_with_exposure() -> None:
    rtk_fraction = []
    for exposure in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0):
        gnss = Gnss()
        gnss.reset(np.random.default_rng(13))
        readings, _ = run(gnss, 3000, 0.2, exposure)
        fixes = np.array([r.fix for r in readings if r is not None])
        rtk_fraction.append(np.mean(fixes == FIX_RTK) + 0.5 * np.mean(fixes == FIX_FLOAT))
    assert rtk_fraction[0] == 1.0
    assert np.all(np.diff(rtk_fraction) <= 0.0)
    assert rtk_fraction[-1] < 0.1


def test_fix_loss_is_immediate_and_recovery_one_level_per_epoch() -> None:
    gnss = Gnss()
    gnss.reset(np.random.default_rng(17))
    time = 0.0
    first_in_canopy = []
    for _ in range(300):
        for _ in range(5):
            time += 0.2
            gnss.measure(time, TRUE_XY, 0.0)
        assert gnss.fix == FIX_RTK
        time += 0.2
        gnss.measure(time, TRUE_XY, 1.0)
        first_in_canopy.append(gnss.fix)
        for _ in range(20):
            time += 0.2
            gnss.measure(time, TRUE_XY, 1.0)
        while gnss.fix != FIX_SINGLE:
            time += 0.2
            gnss.measure(time, TRUE_XY, 1.0)
        recovery = []
        for _ in range(3):
            time += 0.2
            reading = gnss.measure(time, TRUE_XY, 0.0)
            recovery.append(reading.fix)
        assert recovery == [FIX_FLOAT, FIX_RTK, FIX_RTK]
    first_in_canopy = np.array(first_in_canopy)
    assert np.all(first_in_canopy != FIX_RTK)
    assert np.mean((first_in_canopy == FIX_SINGLE) | (first_in_canopy == FIX_NONE)) > 0.95


def test_after_a_dropout_the_fix_climbs_back_from_single() -> None:
    gnss = Gnss(GnssSpec(dropout_prob=1.0))
    gnss.reset(np.random.default_rng(19))
    assert gnss.measure(0.2, TRUE_XY, 1.0) is None
    assert gnss.fix == FIX_NONE
    fixes = [gnss.measure(0.2 * k, TRUE_XY, 0.0).fix for k in range(2, 6)]
    assert fixes == [FIX_SINGLE, FIX_FLOAT, FIX_RTK, FIX_RTK]


def test_reported_std_is_optimistic_under_canopy(deep_canopy) -> None:
    _, readings, _ = deep_canopy
    solutions = [r for r in readings if r is not None]
    reported = np.array([r.std for r in solutions])
    rms = np.sqrt(np.mean(errors(solutions) ** 2))
    assert np.all(reported >= SPEC.rtk_std)
    assert np.sqrt(np.mean(reported**2)) < 0.5 * rms
    single = next(r for r in solutions if r.fix == FIX_SINGLE)
    assert single.std == pytest.approx(
        SPEC.reported_std_optimism * math.hypot(SPEC.bias_std, SPEC.single_std), rel=1e-12
    )


def test_bias_scales_with_exposure() -> None:
    gnss = Gnss()
    gnss.reset(np.random.default_rng(23))
    gnss.measure(1.0, TRUE_XY, 1.0)
    full = gnss.bias.copy()
    gnss.measure(1.0, TRUE_XY, 0.3)
    # Zero elapsed time leaves the process where it was; only the exposure scale changes.
    np.testing.assert_allclose(gnss.bias, 0.3 * full, rtol=1e-12)


def test_reading_carries_the_epoch_time() -> None:
    gnss = Gnss()
    gnss.reset(np.random.default_rng(0), time=100.0)
    reading = gnss.measure(100.2, TRUE_XY, 0.0)
    assert reading.time == 100.2
    assert isinstance(reading.east, float)
    assert isinstance(reading.fix, int)


def test_same_seed_gives_identical_readings() -> None:
    def readings(seed: int) -> list:
        gnss = Gnss()
        gnss.reset(np.random.default_rng(seed))
        exposures = np.linspace(0.0, 1.0, 500)
        return [gnss.measure(0.2 * (k + 1), TRUE_XY, float(e)) for k, e in enumerate(exposures)]

    assert readings(3) == readings(3)
    assert readings(3) != readings(4)


def test_measure_rejects_bad_calls() -> None:
    gnss = Gnss()
    with pytest.raises(RuntimeError, match="reset"):
        gnss.measure(0.2, TRUE_XY, 0.0)
    gnss.reset(np.random.default_rng(0), time=5.0)
    with pytest.raises(ValueError, match="backwards"):
        gnss.measure(4.0, TRUE_XY, 0.0)
    with pytest.raises(ValueError, match="exposure"):
        gnss.measure(5.2, TRUE_XY, 1.2)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("rate", {"rate": 0.0}),
        ("rtk_std", {"rtk_std": -0.01}),
        ("float_std", {"float_std": -1.0}),
        ("single_std", {"single_std": math.inf}),
        ("bias_std", {"bias_std": -0.5}),
        ("bias_tau_min", {"bias_tau_min": 0.0}),
        ("bias_tau_max", {"bias_tau_max": 10.0}),
        ("dropout_prob", {"dropout_prob": 1.1}),
        ("reported_std_optimism", {"reported_std_optimism": 0.0}),
    ],
)
def test_spec_validation_names_the_field(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=field):
        GnssSpec(**kwargs)
