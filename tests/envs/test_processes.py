"""Every random process of the world and the sensors at its documented rate and duration in
simulated seconds, measured through the env, whatever its step (``control_period``)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401  (registers the ids)

#: Leaves settle on the LiDAR's window more often than the default 0.1 /s, for statistics.
LEAF_RATE = 0.5  # [1/s] at clutter 1
LEAF_DURATION = (0.5, 3.0)  # [s] the default, uniform


def standing_in_a_row(control_period: float, seed: int = 3, **scenario) -> gym.Env:
    """An env whose robot stands still deep inside lane 0 under a closed canopy (clutter 1)."""
    env = gym.make(
        "CropNav-v0",
        scenario={
            "control_period": control_period,
            "field": {"canopy_closure": 1.0},
            "sensors": {"lidar": {"occlusion_rate": LEAF_RATE}},
            **scenario,
        },
        max_episode_steps=None,
    )
    env.reset(seed=seed)
    base = env.unwrapped
    plot = base.field.plots[0]
    x = 0.5 * (plot.x0 + plot.x1)
    base.world.place((x, plot.lane_centre_y(0, x), 0.0))
    return env


def stand(env: gym.Env, seconds: float) -> list[dict]:
    period = env.unwrapped.scenario.control_period
    infos = []
    for _ in range(round(seconds / period)):
        infos.append(env.step(np.zeros(2, np.float32))[4])
    return infos


@pytest.mark.parametrize("control_period", [0.05, 0.1, 0.2])
def test_leaves_on_the_lidar_window_at_their_rate_and_duration(control_period):
    env = standing_in_a_row(control_period)
    base = env.unwrapped
    assert base.world.site.clutter == pytest.approx(1.0)
    occluded = []
    for _ in range(round(1200.0 / control_period)):  # 20 simulated minutes
        env.step(np.zeros(2, np.float32))
        occluded.append(base.lidar.occluded)
    onsets = np.array(base.lidar.occlusions)
    durations = onsets[:, 1]
    # a renewal process: leaves settle at LEAF_RATE while the window is clear
    clear_time = 1200.0 - durations[onsets[:, 0] + durations < 1200.0].sum()
    assert len(onsets) / clear_time == pytest.approx(LEAF_RATE, rel=0.15)
    assert durations.min() >= LEAF_DURATION[0] and durations.max() <= LEAF_DURATION[1]
    assert durations.mean() == pytest.approx(np.mean(LEAF_DURATION), rel=0.1)
    # what the observations show: the occluded share of time, r·D / (1 + r·D)
    load = LEAF_RATE * np.mean(LEAF_DURATION)
    assert np.mean(occluded) == pytest.approx(load / (1.0 + load), rel=0.1)


def test_an_occluded_scan_blanks_a_sector_of_the_observation():
    env = standing_in_a_row(0.1)
    base = env.unwrapped
    for _ in range(600):
        obs, *_ = env.step(np.zeros(2, np.float32))
        if base.lidar.occluded:
            break
    assert base.lidar.occluded
    blank = obs["lidar"] == base.lidar.spec.range_max
    sector = base.lidar.occluded_beams
    assert blank[sector].all() and sector.stop - sector.start > 100


@pytest.mark.parametrize("control_period", [0.1, 0.5])
def test_every_gnss_epoch_runs_at_the_receivers_rate(control_period, monkeypatch):
    env = standing_in_a_row(control_period)
    gnss = env.unwrapped.gnss
    epochs = []
    measure = gnss.measure

    def counted(time, *args):
        epochs.append(time)
        return measure(time, *args)

    monkeypatch.setattr(gnss, "measure", counted)
    stand(env, 60.0)
    # 5 Hz whatever the step: the bias and fix states advance epoch by epoch
    assert len(epochs) == round(60.0 * gnss.spec.rate)
    assert np.allclose(np.diff(epochs), 1.0 / gnss.spec.rate)


@pytest.mark.parametrize("control_period", [0.1, 0.5])
def test_gnss_bias_is_gauss_markov_in_simulated_seconds(control_period):
    tau = 20.0
    env = standing_in_a_row(
        control_period,
        sensors={
            "lidar": {"occlusion_rate": 0.0},
            "gnss": {"bias_tau_min": tau, "bias_tau_max": tau},
        },
    )
    bias = np.array([info["gnss_bias"][0] for info in stand(env, 2000.0)])
    lag = round(5.0 / control_period)  # 5 s
    correlation = np.corrcoef(bias[:-lag], bias[lag:])[0, 1]
    assert correlation == pytest.approx(math.exp(-5.0 / tau), abs=0.08)


@pytest.mark.parametrize("control_period", [0.1, 0.5])
def test_traction_drifts_at_its_correlation_time(control_period):
    tau, variation = 8.0, 0.05
    lag = round(4.0 / control_period)
    spreads, correlations = [], []
    for seed in range(3):  # three 25-minute stands: a correlation needs many τ
        # μ nominal 0.8: μ = 0.8·(1 + 0.05·z) never reaches the clip at 1 (the default 0.97
        # does at z > 0.62, a quarter of the time, which flattens the peaks and raises the
        # measured correlation above the process's own)
        # and no person who carries it, every 30 s, a metre along the path into the grass
        # of the headland, whose μ is another: it stands in the row for the whole stand
        robot = {"traction_variation": variation, "traction_tau": tau, "mu_nominal": 0.8}
        env = standing_in_a_row(
            control_period, seed, robot=robot, intervention={"stuck_window": 3600.0}
        )
        mu = np.array([info["mu"] for info in stand(env, 1500.0)])
        relative = mu / np.mean(mu) - 1.0
        spreads.append(np.std(relative))
        correlations.append(np.corrcoef(relative[:-lag], relative[lag:])[0, 1])
    assert np.mean(spreads) == pytest.approx(variation, rel=0.2)
    assert np.mean(correlations) == pytest.approx(math.exp(-4.0 / tau), abs=0.07)
