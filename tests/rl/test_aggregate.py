"""rliable's aggregates over training seeds on synthetic run folders: closed-form IQMs, a
probability of improvement of 1 where one algorithm dominates, profiles, learning curves, and
``cropnav aggregate``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from cropnav_gym.cli import main
from cropnav_gym.config import ConfigError
from cropnav_gym.experiments import references
from cropnav_gym.rl.aggregate import (
    Scores,
    aggregate,
    final_scores,
    iqm,
    learning_curves,
    read_runs,
    read_scores,
)

TASK = "CropNav-Assist-v0"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Each run's validation returns at 0, 100 and 200 env steps, by algorithm and seed. Every SAC
#: run ends above every PPO run.
CURVES = {
    "ppo": {0: [0.0, 1.0, 1.0], 1: [0.0, 1.0, 2.0], 2: [0.0, 2.0, 3.0], 3: [0.0, 4.0, 10.0]},
    "sac": {0: [0.0, 5.0, 11.0], 1: [1.0, 6.0, 12.0], 2: [0.0, 7.0, 13.0], 3: [2.0, 8.0, 30.0]},
}


def write_run(out: Path, algorithm: str, seed: int, returns: list[float]) -> Path:
    run = out / algorithm / f"{TASK}_seed{seed}"
    run.mkdir(parents=True)
    (run / "config.yml").write_text(yaml.safe_dump({TASK: {"algo": algorithm, "seed": seed}}))
    evaluations = [
        {"timesteps": 100 * i, "mean_reward": r, "std_reward": 0.0} for i, r in enumerate(returns)
    ]
    (run / "evaluations.json").write_text(json.dumps({"evaluations": evaluations}))
    return run


@pytest.fixture
def runs(tmp_path: Path) -> Path:
    out = tmp_path / "runs"
    for algorithm, seeds in CURVES.items():
        for seed, returns in seeds.items():
            write_run(out, algorithm, seed, returns)
    return out


def test_the_iqm_is_the_mean_of_the_middle_half() -> None:
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # 3, 4, 5, 6
    assert iqm(np.array([[1.0], [2.0], [3.0], [10.0]])) == pytest.approx(2.5)


def test_a_dominating_algorithm_improves_with_probability_one(runs: Path) -> None:
    tasks = final_scores(read_runs([runs]))
    assert list(tasks) == [TASK]
    scores = tasks[TASK]
    np.testing.assert_array_equal(scores.by_algorithm["ppo"][:, 0], [1.0, 2.0, 3.0, 10.0])
    summary = aggregate(scores, reps=500, progress=False)
    assert summary.runs == {"ppo": 4, "sac": 4}
    assert summary.iqm["ppo"].estimate == pytest.approx(2.5)
    assert summary.iqm["sac"].estimate == pytest.approx(12.5)
    assert summary.mean["ppo"].estimate == pytest.approx(4.0)
    for name, interval in summary.iqm.items():
        assert interval.low <= interval.estimate <= interval.high, name
    better, worse = summary.improvement[("sac", "ppo")], summary.improvement[("ppo", "sac")]
    assert (better.estimate, better.low, better.high) == (1.0, 1.0, 1.0)
    assert worse.estimate == 0.0
    # at the lowest score, every run but the PPO run that scored it lies above
    share, low, high = summary.profiles["ppo"]
    assert summary.thresholds[0] == 1.0 and share[0] == pytest.approx(0.75)
    assert summary.profiles["sac"][0][0] == 1.0 and summary.profiles["sac"][0][-1] == 0.0
    assert np.all(low <= share) and np.all(share <= high)


def test_the_same_runs_give_the_same_intervals(runs: Path) -> None:
    """Whatever numpy's global generator holds (rliable's stratified bootstrap draws from it),
    and without moving it."""
    scores = final_scores(read_runs([runs]))[TASK]
    summaries = []
    for seed in (1, 2):
        np.random.seed(seed)
        summaries.append(aggregate(scores, reps=300, progress=False))
        after = np.random.random()
        np.random.seed(seed)
        assert after == np.random.random()  # the global generator is where it was
    first, second = summaries
    assert first.iqm == second.iqm and first.improvement == second.improvement


def test_learning_curves_are_the_median_and_quartiles_over_seeds(runs: Path) -> None:
    curves = learning_curves(read_runs([runs]))[TASK]
    sac = curves["sac"]
    np.testing.assert_array_equal(sac.timesteps, [0, 100, 200])
    np.testing.assert_allclose(sac.median, [0.5, 6.5, 12.5])
    # numpy's linear percentiles of four values: the 25th of 0, 0, 1, 2 is 0, the 75th 1.25
    assert (sac.low[0], sac.high[0]) == (0.0, 1.25) and sac.seeds == 4
    assert curves["ppo"].high[-1] == pytest.approx(4.75)  # of 1, 2, 3, 10


def test_a_shorter_run_cuts_its_algorithms_curve(tmp_path: Path) -> None:
    write_run(tmp_path, "ppo", 0, [0.0, 1.0, 2.0])
    write_run(tmp_path, "ppo", 1, [0.0, 3.0])
    curve = learning_curves(read_runs([tmp_path]))[TASK]["ppo"]
    np.testing.assert_array_equal(curve.timesteps, [0, 100])
    np.testing.assert_allclose(curve.median, [0.0, 2.0])


def test_agents_folders_are_grouped_by_their_name_before_the_seed(tmp_path: Path) -> None:
    for seed in (0, 1):
        run = write_run(tmp_path / "runs", "ppo_critic_warmup", seed, [0.0, 1.0 + seed])
        run.rename(tmp_path / f"ppo_critic_warmup_assist_seed{seed}")
    committed = write_run(tmp_path / "runs", "ppo", 7, [2.0])
    committed.rename(tmp_path / "ppo_assist")
    runs = read_runs(
        [
            tmp_path / "ppo_critic_warmup_assist_seed0",
            tmp_path / "ppo_critic_warmup_assist_seed1",
            tmp_path / "ppo_assist",
        ]
    )
    assert sorted((r.algorithm, r.seed) for r in runs) == [
        ("ppo", 7),  # from its config.yml
        ("ppo_critic_warmup_assist", 0),
        ("ppo_critic_warmup_assist", 1),
    ]


def test_per_run_scores_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "scores.json"
    path.write_text(json.dumps({TASK: {"a": [[1, 2], [3, 4]], "b": [[5, 6], [7, 8]]}}))
    scores = read_scores(path)[TASK]
    assert scores.by_algorithm["a"].shape == (2, 2)
    summary = aggregate(scores, reps=200, progress=False)
    assert summary.iqm["a"].estimate == pytest.approx(2.5)
    assert summary.improvement[("b", "a")].estimate == 1.0
    path.write_text(json.dumps({TASK: {"a": [[1, 2], [3]]}}))
    with pytest.raises(ConfigError, match=r"scores.json: CropNav-Assist-v0.a"):
        read_scores(path)
    with pytest.raises(ConfigError, match=r"finite numbers"):
        Scores(TASK).add("a", [1.0, float("nan")])


def test_bad_run_folders_name_what_is_wrong(tmp_path: Path, runs: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match=r"empty: no training run"):
        read_runs([tmp_path / "empty"])
    again = write_run(tmp_path / "again", "ppo", 0, [1.0])
    with pytest.raises(ConfigError, match=r"both ppo on CropNav-Assist-v0 with seed 0"):
        read_runs([runs, again])
    broken = write_run(tmp_path / "broken", "ppo", 0, [1.0])
    (broken / "evaluations.json").write_text("{")
    with pytest.raises(ConfigError, match=r"not a readable training run"):
        read_runs([broken])


def test_the_command_writes_the_table_json_and_figures(
    runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "report"
    # a checkout that the command's own figures would make modified: the page's header says
    # the state before it wrote anything
    monkeypatch.setattr(
        references,
        "git_commit",
        lambda: {"commit": "0" * 40, "modified": out.exists() and any(out.iterdir())},
    )
    assert main(["-q", "aggregate", str(runs), "--out", str(out), "--reps", "200"]) == 0
    table = (out / "aggregate.md").read_text()
    assert "| commit | `000000000000` |" in table
    assert (
        f"## {TASK}" in table
        and "| ppo | 4 | 2.5 [" in table
        and "| sac | ppo | 1 [1, 1] |" in table
    )
    numbers = json.loads((out / "aggregate.json").read_text())[TASK]
    assert numbers["iqm"]["sac"]["estimate"] == pytest.approx(12.5)
    for name in (f"{TASK}_curves.png", f"{TASK}_profiles.png"):
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE
    assert str(out / "aggregate.md") in capsys.readouterr().out
    assert not list(out.glob("*.tmp"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give run folders (RUNS) or --scores FILE"),
        (["nowhere"], "nowhere: no training run"),
        (["--reps", "0"], "--reps"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture, args: list[str], message: str
) -> None:
    assert main(["aggregate", *args, "--out", str(tmp_path / "x")]) == 2
    error = capsys.readouterr().err
    assert error.startswith("cropnav aggregate: error:") and message in error
    assert error.count("\n") == 1
