"""The GNSS receiver reporting latitude/longitude as well as local metres (``report: latlon``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401 (registers the ids)
from cropnav_gym.config import ConfigError
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.readings import (
    GNSS_LATLON_SIZE,
    GNSS_POSITION,
    GNSS_SIZE,
    GnssGeoField,
    gnss_latlon,
)

ORIGIN = [41.985, -93.692]  # central Iowa
BEARING = 0.0  # rows run north: the field frame is turned 90° from east-north


def _env(report: str) -> gym.Env:
    scenario = {
        "sensors": {"gnss": {"report": report}},
        "mission": {"origin": ORIGIN, "row_bearing": BEARING},
    }
    return gym.make("CropNav-Serpentine-v0", scenario=scenario)


def test_a_latlon_reading_converts_back_to_its_local_position_within_a_millimetre(drive):
    frame = LocalFrame(*ORIGIN, BEARING)
    plain, geo = _env("local"), _env("latlon")
    assert plain.observation_space["gnss"].shape == (GNSS_SIZE,)
    assert geo.observation_space["gnss"].shape == (GNSS_LATLON_SIZE,)
    assert [int(f) for f in GnssGeoField] == list(range(GNSS_SIZE, GNSS_LATLON_SIZE))
    # before any solution east and north read 0: the origin
    sensor = geo.unwrapped.sensors["gnss"]
    sensor.reset(np.random.default_rng(0))
    assert gnss_latlon(sensor.observation()) == pytest.approx(tuple(ORIGIN), abs=1e-9)
    action = np.array([0.6, 0.5], np.float32)
    runs = [drive(env, action, 40, seed=5) for env in (plain, geo)]
    assert all(run.steps == 40 for run in runs)
    worst, moved = 0.0, []
    for obs_plain, obs_geo in zip(runs[0].observations, runs[1].observations, strict=True):
        gnss = obs_geo["gnss"]
        assert geo.observation_space["gnss"].contains(gnss)
        # the local fields are the default observation's, bit for bit: the same draws
        np.testing.assert_array_equal(gnss[:GNSS_SIZE], obs_plain["gnss"])
        lat, lon = gnss_latlon(gnss)
        local = frame.to_local(lat, lon)[0]
        worst = max(worst, float(np.max(np.abs(local - gnss[GNSS_POSITION]))))
        moved.append(local)
        # float32 alone would hold the latitude to about a metre, not a millimetre
        assert float(gnss[GnssGeoField.LAT_REST]) != 0.0 or float(gnss[GnssGeoField.LON_REST])
    assert worst < 1e-3
    assert np.linalg.norm(moved[-1] - moved[0]) > 1.0  # the robot moved, and its fixes with it
    plain.close()
    geo.close()


def test_latlon_needs_a_geodetic_origin():
    with pytest.raises(ConfigError, match=r"sensors\.gnss\.report: latlon needs .*origin"):
        gym.make("CropNav-Serpentine-v0", scenario={"sensors": {"gnss": {"report": "latlon"}}})
    with pytest.raises(
        ConfigError, match=r"sensors\.gnss\.report: must be one of \[.local., .latlon.\]"
    ):
        gym.make("CropNav-Serpentine-v0", scenario={"sensors": {"gnss": {"report": "wgs84"}}})


def test_the_stack_drives_the_same_episode_on_either_reading():
    from cropnav_gym.experiments.drivers import make_driver
    from cropnav_gym.experiments.episode import run_episode

    runs = {}
    for report in ("local", "latlon"):
        env = _env(report)
        episode = run_episode(env, 1_000_000, make_driver("cropnav"), 150, progress=False)
        env.close()
        runs[report] = episode
    assert runs["local"].info["distance"] > 5.0  # it drove
    np.testing.assert_array_equal(runs["local"].trajectory, runs["latlon"].trajectory)
