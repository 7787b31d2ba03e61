"""Episodes, the parallel runner and the whole experiment, on short runs."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml

from cropnav_gym.cli import main
from cropnav_gym.experiments import PAPER_PROTOCOLS, Settings, run_experiment
from cropnav_gym.experiments.drivers import make_driver
from cropnav_gym.experiments.episode import episode_metrics, run_episode
from cropnav_gym.experiments.experiment import suite_seeds
from cropnav_gym.experiments.runner import Task, run_tasks

GNSS_ONLY, CROPNAV = (
    next(p for p in PAPER_PROTOCOLS if p.name == n) for n in ("gnss_only", "cropnav")
)


def test_episode_metrics_match_the_envs_own_counters(make_env: Any, drive: Any) -> None:
    env = make_env("CropNav-Serpentine-v0")
    steps_seen = []
    episode = run_episode(
        env,
        3,
        make_driver("oracle"),
        150,
        progress=False,
        on_step=lambda step, env, driver: steps_seen.append(step),
    )
    assert steps_seen == list(range(1, 151))
    # replay with the same seed: the oracle is deterministic, so the same steps come back
    replay = drive(env, make_driver("oracle"), 150, seed=3)
    info, total = replay.info, replay.total_reward
    offsets = [step["lane_offset"] for step in replay.infos[1:] if step["in_row"]]
    metrics = episode_metrics("CropNav-Serpentine-v0", 3, episode)
    assert metrics["return"] == pytest.approx(total) and total > 5.0  # ≈ 1 per metre
    assert metrics["steps"] == episode.steps == 150
    assert metrics["distance_m"] == pytest.approx(float(info["distance"]))
    assert len(offsets) == episode.in_row_steps > 0
    assert metrics["lateral_rms_m"] == pytest.approx(math.sqrt(np.mean(np.square(offsets))))
    assert metrics["m_per_intervention"] == "inf"
    assert episode.trajectory.shape == (151, 2)


def test_runner_results_do_not_depend_on_the_workers() -> None:
    tasks = [Task(GNSS_ONLY, 1, 40), Task(CROPNAV, 1, 40), Task(GNSS_ONLY, 2, 40)]
    serial = run_tasks(tasks, workers=1, progress=False)
    parallel = run_tasks(tasks, workers=2, progress=False)
    assert [(r["protocol"], r["seed"]) for r in parallel] == [
        ("gnss_only", 1),
        ("cropnav", 1),
        ("gnss_only", 2),
    ]
    for a, b in zip(serial, parallel, strict=True):
        for key in ("distance_m", "contacts", "trajectory", "interventions", "recoveries"):
            assert a[key] == b[key]
    assert serial[0]["trajectory"] != serial[2]["trajectory"]  # seeds differ


def test_runner_rejects_zero_workers() -> None:
    with pytest.raises(ValueError, match="workers"):
        run_tasks([Task(CROPNAV, 0, 5)], workers=0)


def test_experiment_writes_every_output_and_repeats(tmp_path: Path) -> None:
    settings = dataclasses.replace(
        Settings.quick(), max_steps=60, workers=1, video_every=4, video_max_steps=40
    )
    first = run_experiment(settings, tmp_path / "a")
    again = run_experiment(dataclasses.replace(settings, video=False), tmp_path / "b")
    out = first.folder
    for name in ("table.md", "table.csv", "summary.json", "runs.json", "video.mp4"):
        assert (out / name).stat().st_size > 0, name
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures == sorted([f"{p.name}.png" for p in PAPER_PROTOCOLS] + ["comparison.png"])
    assert (out / "video.mp4").read_bytes()[4:8] == b"ftyp"  # an MP4 container
    runs = json.loads((out / "runs.json").read_text())["runs"]
    assert len(runs) == len(PAPER_PROTOCOLS)
    assert {r["seed"] for r in runs} == {1_000_000}  # the quick run's seed: evaluation split
    assert json.loads((out / "summary.json").read_text())["seed_split"]["name"] == "eval"
    # every protocol of the paper's suite is paired by seed with the full stack
    paired = (out / "paired.md").read_text()
    for protocol in PAPER_PROTOCOLS:
        if protocol.name != "cropnav":
            assert (
                f"| {protocol.title} | CropNav w/ recovery | **interventions / km** (primary) |"
                in paired
            )
    assert all(r["steps"] == 60 for r in runs)
    # same seeds, same table
    assert (out / "table.md").read_text() == (tmp_path / "b" / "table.md").read_text()
    assert first.summaries == again.summaries


def test_cli_experiment_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "-q",
            "experiment",
            "paper",
            "--quick",
            "--max-steps",
            "30",
            "--workers",
            "1",
            "--no-video",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "| CropNav w/ recovery | 1 |" in printed
    assert (tmp_path / "table.md").exists() and not (tmp_path / "video.mp4").exists()


def test_cli_stress_needs_its_scenarios(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "experiment",
            "stress",
            "--quick",
            "--scenarios",
            str(tmp_path / "none"),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    assert code == 2
    assert "no scenario files" in capsys.readouterr().err


def untrained_agent(folder: Path, env_id: str, **env_kwargs: Any) -> None:
    """An agent folder as `cropnav train` writes it, with an untrained policy (any will do)."""
    from stable_baselines3 import PPO

    folder.mkdir(parents=True)
    env = gym.make(env_id, **env_kwargs)
    PPO("MlpPolicy", env, n_steps=64, seed=0).save(folder / "model.zip")
    env.close()
    recipe = {env_id: {"n_timesteps": 64, "env_kwargs": env_kwargs}}
    (folder / "config.yml").write_text(yaml.safe_dump(recipe))


def test_learned_suite_runs_a_trained_agent_beside_the_stack(tmp_path: Path) -> None:
    from cropnav_gym.experiments.protocols import learned_protocols

    untrained_agent(tmp_path / "agents" / "ppo_supervisor", "CropNav-Supervisor-v0")
    protocols = learned_protocols(tmp_path / "agents")
    assert [p.name for p in protocols] == [
        "serpentine/cropnav",
        "serpentine/cropnav-hold",
        "serpentine/ppo_supervisor",
        "serpentine/oracle-supervisor",
        "random/cropnav",
        "random/cropnav-hold",
        "random/ppo_supervisor",
        "random/oracle-supervisor",
    ]
    oracle = protocols[3]  # the task's headroom: paired with the paper's stack
    assert oracle.env_id == "CropNav-Serpentine-v0" and oracle.baselines == ("serpentine/cropnav",)
    learned = protocols[2]
    assert learned.env_kwargs == {
        "preset": "serpentine",
        "intervention": "place",
        "max_episode_steps": 4800,  # 24 000 control steps of 0.1 s, five per decision
    }
    runs = run_tasks([Task(protocols[0], 4, 50), Task(learned, 4, 10)], workers=1, progress=False)
    stack, trained = runs
    assert trained["steps"] == 10 and trained["sim_time_s"] == pytest.approx(5.0)
    assert trained["driver"] == "PPO agent ppo_supervisor"
    # paired: the same seed gives the agent's env the stack's field and start
    assert trained["trajectory"][0] == stack["trajectory"][0]
    with pytest.raises(FileNotFoundError, match="no trained agent"):
        learned_protocols(tmp_path / "empty")


def test_learned_suite_runs_a_row_follower_beside_the_stack_on_the_same_lanes(
    tmp_path: Path,
) -> None:
    from cropnav_gym.experiments.protocols import learned_protocols

    # trained with a history of 2 frames and a training-only stuck window
    untrained_agent(
        tmp_path / "agents" / "ppo_row_follow",
        "CropNav-RowFollow-v0",
        history=2,
        scenario={"intervention": {"stuck_window": 5.0}},
    )
    protocols = learned_protocols(tmp_path / "agents")
    assert [p.name for p in protocols] == [
        "serpentine/cropnav",
        "random/cropnav",
        "lanes/row-follower",
        "lanes/ppo_row_follow",
        "lanes/oracle-row-follow",
    ]
    stack_lane, learned_lane, oracle_lane = protocols[2:]
    assert oracle_lane.env_kwargs == stack_lane.env_kwargs and oracle_lane.lane
    assert oracle_lane.baselines == ("lanes/row-follower",)
    assert stack_lane.env_kwargs["intervention"] == "terminate"
    assert stack_lane.env_kwargs["max_episode_steps"] == 2500  # the RowFollow env's limit
    assert learned_lane.env_kwargs == {"history": 2}  # its observation, not its training rules
    runs = run_tasks(
        [Task(stack_lane, 3, 20), Task(learned_lane, 3, 20)], workers=1, progress=False
    )
    stack, trained = runs
    assert trained["driver"] == "PPO agent ppo_row_follow"
    assert stack["driver"].startswith("CropNav stack as a row follower")
    assert stack["steps"] == trained["steps"] == 20
    # paired: the same seed gives both the same randomised field, lane and start
    assert trained["trajectory"][0] == stack["trajectory"][0]
    assert trained["path_length_m"] == pytest.approx(stack["path_length_m"])


def test_learned_suite_writes_paired_comparisons_on_evaluation_seeds(tmp_path: Path) -> None:
    agents = tmp_path / "agents"
    untrained_agent(agents / "ppo_supervisor", "CropNav-Supervisor-v0")
    untrained_agent(agents / "ppo_row_follow", "CropNav-RowFollow-v0")
    settings = Settings(
        suite="learned",
        seeds=suite_seeds("learned", 2),
        workers=1,
        max_steps=15,
        video=False,
        agents=str(agents),
    )
    assert settings.seeds == (1_000_000, 1_000_001)
    results = run_experiment(settings, tmp_path / "out")
    pairs = [(c.agent, c.baseline) for c in results.comparisons]
    assert pairs == [
        ("serpentine/ppo_supervisor", "serpentine/cropnav"),
        ("serpentine/ppo_supervisor", "serpentine/cropnav-hold"),
        ("serpentine/oracle-supervisor", "serpentine/cropnav"),
        ("random/ppo_supervisor", "random/cropnav"),
        ("random/ppo_supervisor", "random/cropnav-hold"),
        ("random/oracle-supervisor", "random/cropnav"),
        ("lanes/ppo_row_follow", "lanes/row-follower"),
        ("lanes/oracle-row-follow", "lanes/row-follower"),
    ]
    assert all(c.seeds == settings.seeds for c in results.comparisons)
    assert [(c.agent, c.lanes) for c in results.lanes] == [
        ("lanes/ppo_row_follow", 2),
        ("lanes/oracle-row-follow", 2),
    ]
    out = results.folder
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed_split"] == {"name": "eval", "start": 1_000_000, "stop": 2**31}
    assert len(summary["comparisons"]) == 8 and len(summary["lanes"]) == 2
    first = summary["comparisons"][0]
    assert [d["metric"] for d in first["differences"]] == [
        "interventions_per_km",
        "lateral_rms_cm",
        "contacts_per_100m",
    ]
    assert set(first["verdicts"]) == {"interventions_per_km", "lateral_rms_cm", "contacts_per_100m"}
    table = (out / "table.md").read_text()
    assert table.startswith("# learned suite: 2 seeds per protocol, 1000000–1000001 from the eval")
    assert "## Paired with the baselines" in table and "## Lanes" in table
    paired = (out / "paired.md").read_text()
    assert "| random: ppo_supervisor (PPO) | random: CropNav stack, in-row held 1.5 s |" in paired
    assert "| median lateral RMS, both completed [cm] | pooled lateral RMS [cm] |" in paired


def test_suite_seeds_come_from_the_evaluation_split_unless_told(tmp_path: Path) -> None:
    assert suite_seeds("learned") == tuple(range(1_000_000, 1_000_100))
    assert suite_seeds("paper") == tuple(range(1_000_000, 1_000_100))
    assert suite_seeds("paper", 3, "train") == (0, 1, 2)
    assert suite_seeds("paper", 2, first=5) == (5, 6)  # the split the seeds are in
    with pytest.raises(ValueError, match="not all in the eval split"):
        suite_seeds("learned", 5, "eval", first=0)
    with pytest.raises(ValueError, match="not all in one split"):
        suite_seeds("paper", 5, first=999_998)
    with pytest.raises(ValueError, match="seeds 999998–1000002 are not all in one split"):
        run_experiment(Settings(seeds=tuple(range(999_998, 1_000_003))), tmp_path)


def test_cli_experiment_refuses_seeds_outside_the_split(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["experiment", "paper", "--split", "eval", "--first-seed", "0", "--out", str(tmp_path)]
    assert main(args) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "not all in the eval split [1000000, 2147483648)" in error


def test_the_stress_suite_drives_the_example_field_and_puts_its_runs_on_a_map(
    tmp_path: Path,
) -> None:
    from cropnav_gym.envs.scenario_loader import load_scenario

    repo = Path(__file__).resolve().parents[2]
    scenarios = tmp_path / "envs"
    scenarios.mkdir()
    for name in ("midwest_corn.yaml", "midwest_corn_rows.geojson", "midwest_corn_mission.csv"):
        (scenarios / name).write_bytes((repo / "envs" / name).read_bytes())
    # a generated field beside it: no geodetic origin, so no map
    (scenarios / "plain.yaml").write_text("base: serpentine\n")
    settings = Settings(
        suite="stress",
        seeds=(1_000_000, 1_000_001),
        workers=1,
        max_steps=40,
        video=False,
        scenarios=str(scenarios),
        only=("*/cropnav",),
    )
    results = run_experiment(settings, tmp_path / "out")
    assert {r["protocol"] for r in results.runs} == {"midwest_corn/cropnav", "plain/cropnav"}
    figures = results.folder / "figures"
    assert not (figures / "plain__cropnav.geojson").exists()
    assert (figures / "plain__cropnav.png").exists()
    collection = json.loads((figures / "midwest_corn__cropnav.geojson").read_text())
    driven = [f for f in collection["features"] if f["properties"]["kind"] == "driven_path"]
    assert [f["properties"]["seed"] for f in driven] == [1_000_000, 1_000_001]
    assert [f["properties"]["kind"] for f in collection["features"]].count("mission") == 1
    # each run's path, back in the field frame, is the path runs.json holds (to a few mm)
    frame = load_scenario("serpentine", str(scenarios / "midwest_corn.yaml")).mission.frame()
    assert frame is not None
    for feature, run in zip(driven, results.runs[:2], strict=True):
        assert run["protocol"] == "midwest_corn/cropnav"
        (stretch,) = feature["geometry"]["coordinates"]
        lon, lat = np.array(stretch).T
        assert np.all(np.abs(lat - 42.0) < 1.0) and np.all(np.abs(lon + 93.6) < 1.0)  # Iowa
        np.testing.assert_allclose(frame.to_local(lat, lon), np.array(run["trajectory"]), atol=5e-3)
        assert feature["properties"]["distance_m"] == run["distance_m"]
