"""The tuned-gains baseline: the search's logic (on made-up returns), its seeds and its files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cropnav_gym.config import ConfigError
from cropnav_gym.experiments import tuning
from cropnav_gym.experiments.protocols import LEARNED_FIELDS
from cropnav_gym.experiments.tuning import GAINS, Candidate, tune, tuning_seeds, write_tuned
from cropnav_gym.seeds import EVAL, TRAIN, TUNING_SEED_OFFSET
from cropnav_gym.stack.agent_config import AgentConfig


def candidate(**factors: float) -> Candidate:
    return Candidate(tuple((g.name, float(factors.get(g.name, 1.0))) for g in GAINS))


def test_each_gain_scales_only_its_own_weights() -> None:
    base = AgentConfig()
    q, qn, r = base.mpc.q, base.mpc.q_terminal, base.mpc.r
    position = candidate(position=2.0).config(base).mpc
    assert position.q == (2 * q[0], 2 * q[1], q[2]) and position.q_terminal[:2] == (
        2 * qn[0],
        2 * qn[1],
    )
    assert position.r == r
    heading = candidate(heading=0.5).config(base).mpc
    assert heading.q == (q[0], q[1], 0.5 * q[2]) and heading.q_terminal[2] == 0.5 * qn[2]
    yaw = candidate(yaw_rate=2.0).config(base).mpc
    assert yaw.r == (r[0], 2 * r[1]) and yaw.q == q
    assert candidate().config(base) == base
    assert candidate().label == "the paper's gains"
    assert candidate(heading=0.5, yaw_rate=2.0).label == "heading×0.5, yaw_rate×2"


def test_tuning_seeds_are_training_seeds_no_run_else_uses() -> None:
    seeds = tuning_seeds(5)
    assert seeds == tuple(range(TUNING_SEED_OFFSET, TUNING_SEED_OFFSET + 5))
    assert all(seed in TRAIN and seed not in EVAL for seed in seeds)
    with pytest.raises(ValueError, match="seeds"):
        tuning_seeds(0)


@pytest.mark.parametrize("factors", [(), (1.0,), (0.0,), (float("nan"),), (-2.0,)])
def test_bad_factors_are_refused(factors: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="factors"):
        tune(seeds=1, factors=factors)


def fake_scores(monkeypatch: pytest.MonkeyPatch, gain_of: dict[str, dict[float, float]]) -> list:
    """Replace the episodes: a candidate's return per run is the sum of its gains' effects."""
    scored: list[Candidate] = []

    def score(candidates, base, seeds, folder, workers, progress):
        out = {}
        for c in candidates:
            scored.append(c)
            value = 100.0 + sum(gain_of.get(n, {}).get(f, 0.0) for n, f in c.factors)
            out[c] = [value] * (len(seeds) * len(LEARNED_FIELDS))
        return out

    monkeypatch.setattr(tuning, "_score", score)  # white-box: the search apart from episodes
    return scored


def test_the_search_combines_the_gains_that_helped(monkeypatch: pytest.MonkeyPatch) -> None:
    scored = fake_scores(
        monkeypatch, {"position": {2.0: 10.0, 0.5: -5.0}, "heading": {0.5: 4.0, 2.0: 1.0}}
    )
    result = tune(seeds=2)
    # round one: the base and each gain at each factor alone; round two: the two that helped
    assert len(scored) == 1 + 2 * len(GAINS) + 1
    assert scored[-1] == candidate(position=2.0, heading=0.5)
    assert result.best == candidate(position=2.0, heading=0.5)
    assert result.scores[result.best] == pytest.approx(114.0)


def test_a_search_where_nothing_helps_keeps_the_papers_gains(monkeypatch):
    scored = fake_scores(monkeypatch, {"position": {2.0: -1.0}, "yaw_rate": {0.5: 0.0}})
    result = tune(seeds=1)
    assert len(scored) == 1 + 2 * len(GAINS)  # no combination round
    assert result.best == candidate()  # a tie with the base keeps the base


def test_the_tuned_yaml_loads_as_the_winning_config(monkeypatch, tmp_path: Path) -> None:
    fake_scores(monkeypatch, {"yaw_rate": {0.5: 3.0}})
    result = tune(seeds=1)
    path = write_tuned(result, tmp_path / "tuned.yaml")
    loaded = AgentConfig.from_yaml(path)
    assert loaded == candidate(yaw_rate=0.5).config(AgentConfig())
    # a sparse override: only the tuned weight, so that it loads whatever the other defaults
    assert yaml.safe_load(path.read_text()) == {"mpc": {"r": [AgentConfig().mpc.r[0], 0.05]}}
    record = (tmp_path / "tuned.json").read_text()
    assert '"yaw_rate": 0.5' in record and "mean_return" in record
    assert "yaw_rate×0.5" in path.read_text().splitlines()[3]


def test_a_tuned_yaml_with_a_bad_weight_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("mpc:\n  r: [0.0, 0.1]\n")
    with pytest.raises((ConfigError, ValueError), match="r"):
        AgentConfig.from_yaml(path)


def test_cli_tune_reports_a_bad_factor_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from cropnav_gym.cli import main

    assert main(["tune", "--factors", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cropnav tune: error: factors" in err[0]
