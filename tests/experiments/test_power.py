import json
import math

import numpy as np
import pytest

from cropnav_gym.experiments import power
from cropnav_gym.experiments.report import bootstrap_interval


def test_detectable_difference_is_the_normal_approximation():
    # 90 % interval, 80 % power: (1.6449 + 0.8416) sd / sqrt(n)
    assert power.detectable_difference(2.0, 100) == pytest.approx(2.4865 * 2.0 / 10.0, rel=1e-4)
    with pytest.raises(ValueError, match="seeds"):
        power.detectable_difference(1.0, 1)


def test_the_bootstrap_interval_detects_the_detectable_difference_at_its_power():
    # Differences drawn with mean equal to the MDD: the paired bootstrap interval (the one the
    # reports use) excludes zero in about 80 % of experiments; at a third of it, far less often.
    rng = np.random.default_rng(7)
    seeds, sd, trials = 40, 1.5, 300
    mdd = power.detectable_difference(sd, seeds)

    def detected(delta: float) -> float:
        hits = 0
        for trial in range(trials):
            d = rng.normal(delta, sd, seeds)
            low, _ = bootstrap_interval((d,), lambda x: x.mean(axis=1), seed=trial, resamples=500)
            hits += low > 0.0
        return hits / trials

    assert detected(mdd) == pytest.approx(0.8, abs=0.08)
    assert detected(mdd / 3.0) < 0.35


def test_count_half_width():
    assert power.count_half_width(100) == pytest.approx(0.1645, rel=1e-3)
    assert math.isinf(power.count_half_width(0))


def _run(protocol, seed, interventions, distance=1000.0, contacts=10, rms=0.02):
    return {
        "protocol": protocol,
        "seed": seed,
        "interventions": interventions,
        "distance_m": distance,
        "contacts": contacts,
        "lateral_rms_m": rms,
    }


def test_power_rows_pair_by_seed_and_count_events():
    runs = [_run("a", s, s % 3) for s in range(10)] + [_run("b", s, 1) for s in range(2, 12)]
    rows = power.power_rows(runs, [("a", "b")], standard=100)
    per_km = next(r for r in rows if r.metric == "interventions / km")
    assert per_km.pairs == 8  # seeds 2..9
    assert per_km.agent_events == sum(s % 3 for s in range(2, 10))
    assert per_km.baseline_events == 8
    expected = np.array([s % 3 - 1 for s in range(2, 10)], dtype=float)
    assert per_km.sd == pytest.approx(expected.std(ddof=1))
    assert per_km.detectable_standard < per_km.detectable_now


def test_main_writes_the_table(tmp_path, capsys):
    folder = tmp_path / "paper"
    folder.mkdir()
    runs = [_run("x", s, s % 2) for s in range(5)] + [_run("y", s, 2) for s in range(5)]
    (folder / "runs.json").write_text(json.dumps({"runs": runs}))
    (folder / "summary.json").write_text(
        json.dumps({"comparisons": [{"agent": "x", "baseline": "y"}]})
    )
    out = tmp_path / "power.md"
    assert power.main([str(folder), "--out", str(out), "--seeds", "100"]) == 0
    text = out.read_text()
    assert "| x | y | interventions / km | 5 |" in text
    assert power.main([str(tmp_path / "missing")]) == 2
    assert "runs.json" in capsys.readouterr().err
