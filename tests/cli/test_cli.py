"""The ``cropnav`` command, run in-process through ``cropnav_gym.cli.main``."""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym
from cropnav_gym import cli
from cropnav_gym.cli import COMMANDS, main
from cropnav_gym.cli import train as train_command
from cropnav_gym.cli.driving import DRIVABLE_IDS
from cropnav_gym.cli.output import output_base
from cropnav_gym.envs.registration import ENV_RECORDS, RL_ENV_IDS
from cropnav_gym.experiments import references
from cropnav_gym.seeds import EVAL

ALL_IDS = (*cropnav_gym.ENV_IDS, *RL_ENV_IDS)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def read_png(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    return imread(path)


def run_mission(tmp_path: Path, env_id: str, *extra: str) -> tuple[dict, Path]:
    out = tmp_path / "results" / "run"
    assert main(["serpentine", "--env-id", env_id, "--seed", "0", "--out", str(out), *extra]) == 0
    return json.loads(out.with_suffix(".json").read_text()), out


def check_oracle_metrics(metrics: dict, env_id: str) -> None:
    assert metrics["env_id"] == env_id
    assert "oracle" in metrics["driver"]
    assert metrics["success"] is True
    assert metrics["interventions"] == 0
    assert metrics["m_per_intervention"] == "inf"
    assert metrics["intervention_events"] == []
    assert metrics["distance_m"] > 0.0
    # The oracle drives the mission path, so it covers about its length, and no more than a
    # little extra for the turns.
    assert metrics["progress_m"] == pytest.approx(metrics["path_length_m"], abs=1.0)
    assert metrics["path_length_m"] - 1.0 < metrics["distance_m"] < 1.2 * metrics["path_length_m"]
    assert metrics["sim_time_s"] > 0.0
    assert metrics["steps"] > 0
    assert metrics["steps_per_s"] > 0.0
    assert metrics["terminated"] is True and metrics["truncated"] is False


def test_mission_writes_plot_json_and_table(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    metrics, out = run_mission(tmp_path, "CropNav-v0", "--driver", "oracle")
    check_oracle_metrics(metrics, "CropNav-v0")
    assert metrics["seed"] == 0
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert read_png(png).shape[0] > 100
    # Atomic writes leave no temporary files behind, and no owner-only files.
    assert sorted(p.name for p in out.parent.iterdir()) == ["run.json", "run.png"]
    umask = os.umask(0o022)
    os.umask(umask)
    assert out.with_suffix(".json").stat().st_mode & 0o777 == 0o666 & ~umask

    table = capsys.readouterr().out
    assert "ground-truth oracle" in table
    assert "m per intervention  inf" in table
    assert f"{metrics['distance_m']:.1f} m" in table


def test_mission_is_deterministic_for_a_seed(tmp_path: Path) -> None:
    first, _ = run_mission(tmp_path / "a", "CropNav-v0", "--max-steps", "300")
    second, _ = run_mission(tmp_path / "b", "CropNav-v0", "--max-steps", "300")
    for key in ("distance_m", "progress_m", "sim_time_s", "contacts", "steps"):
        assert first[key] == second[key], key


def test_max_steps_truncates_the_run(tmp_path: Path) -> None:
    metrics, _ = run_mission(tmp_path, "CropNav-v0", "--max-steps", "20")
    assert metrics["steps"] == 20
    assert metrics["success"] is False
    assert metrics["sim_time_s"] == pytest.approx(2.0)


def test_out_with_a_png_suffix_names_both_files(tmp_path: Path) -> None:
    out = tmp_path / "run.png"
    assert (
        main(["serpentine", "--env-id", "CropNav-v0", "--max-steps", "5", "--out", str(out)]) == 0
    )
    assert (tmp_path / "run.png").is_file()
    assert (tmp_path / "run.json").is_file()


def test_the_default_driver_is_the_cropnav_stack(tmp_path: Path) -> None:
    metrics, out = run_mission(tmp_path, "CropNav-v0")
    assert metrics["driver"].startswith("CropNav stack")
    assert metrics["success"] is True
    assert metrics["interventions"] == len(metrics["intervention_events"])
    assert metrics["recoveries"] == len(metrics["recovery_events"])
    assert out.with_suffix(".png").is_file()


class StalledDriver:
    """Stands still, so that the simulated person steps in when the stuck window runs out."""

    def __init__(self, config: object = None) -> None:
        del config

    def reset(self, info: dict) -> None:
        del info

    def act(self, info: dict) -> np.ndarray:
        del info
        return np.zeros(2, np.float32)


def test_interventions_are_counted_and_marked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("cropnav_gym.experiments.drivers.OraclePursuit", StalledDriver)
    metrics, out = run_mission(tmp_path, "CropNav-v0", "--max-steps", "350", "--driver", "oracle")
    assert metrics["interventions"] == 1
    (event,) = metrics["intervention_events"]
    assert event["reason"] == "stuck"
    assert event["time"] == pytest.approx(30.0, abs=0.2)  # the default stuck window
    assert metrics["m_per_intervention"] == pytest.approx(metrics["distance_m"])
    assert metrics["success"] is False
    assert out.with_suffix(".png").is_file()


@pytest.mark.slow
def test_serpentine_mission_with_the_oracle(tmp_path: Path) -> None:
    metrics, out = run_mission(tmp_path, "CropNav-Serpentine-v0", "--driver", "oracle")
    check_oracle_metrics(metrics, "CropNav-Serpentine-v0")
    assert metrics["path_length_m"] > 500.0  # the paper's run is ≈ 580 m
    assert out.with_suffix(".png").is_file()


def test_envs_lists_every_registered_id(capsys: pytest.CaptureFixture) -> None:
    assert main(["envs"]) == 0
    blocks: dict[str, dict[str, str]] = {}
    for line in capsys.readouterr().out.splitlines():
        if not line.startswith(" "):
            fields = blocks[line] = {}
        else:
            name, value = re.split(r"\s{2,}", line.strip(), maxsplit=1)
            fields[name] = value
    registered = sorted(i for i in gym.registry if i.startswith("CropNav"))
    assert len(registered) == len(ENV_RECORDS) and sorted(blocks) == registered
    for env_id, fields in blocks.items():
        env = gym.make(env_id)
        assert fields["step limit"] == str(gym.spec(env_id).max_episode_steps)
        assert fields["purpose"] == ENV_RECORDS[env_id].purpose
        assert fields["commands"] == ", ".join(ENV_RECORDS[env_id].commands)
        for name, space in (("observation", env.observation_space), ("action", env.action_space)):
            if isinstance(space, gym.spaces.Dict):
                assert all(f"{key}: " in fields[name] for key in space)
            else:
                assert str(space.shape if space.shape else space.n) in fields[name]
        env.close()


def test_a_reader_that_goes_away_ends_the_command_quietly() -> None:
    # cropnav envs | true: the reader closes the pipe before the command writes (it imports and
    # makes the envs first), whatever buffering the command's stdout has
    command = [sys.executable, "-m", "cropnav_gym.cli", "envs"]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as process:
        assert process.stdout is not None and process.stderr is not None
        process.stdout.close()
        err = process.stderr.read().decode()
        code = process.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert code == 141


def test_render_writes_one_frame(tmp_path: Path) -> None:
    out = tmp_path / "frames" / "frame.png"
    code = main(
        ["render", "--env-id", "CropNav-v0", "--seed", "1", "--out", str(out), "--steps", "3"]
    )
    assert code == 0
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    frame = read_png(out)
    assert frame.ndim == 3 and frame.shape[0] > 100 and frame.shape[1] > 100
    assert [p.name for p in out.parent.iterdir()] == ["frame.png"]


@pytest.mark.parametrize("command", ["serpentine", "render"])
def test_unknown_env_id_exits_2_naming_it(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    code = main([command, "--env-id", "NoSuchCrop-v9", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "NoSuchCrop-v9" in err
    assert "CropNav-v0" in err  # says what exists
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("command", ["serpentine", "render"])
def test_unwritable_out_path_exits_2(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    # A file where a folder should be: fails even for root, unlike a read-only folder.
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    code = main([command, "--env-id", "CropNav-v0", "--out", str(blocker / "sub" / "out.png")])
    assert code == 2
    err = capsys.readouterr().err
    assert "blocker" in err
    assert len(err.strip().splitlines()) == 1


def test_an_unwritable_results_page_exits_2_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    out = tmp_path / "out"
    page = blocker / "paper.md"
    args = ["experiment", "paper", "--quick", "--no-video", "--out", str(out)]
    assert main([*args, "--results-page", str(page)]) == 2
    assert "blocker" in one_line_error(capsys, "experiment")
    assert not list(out.rglob("*.json"))  # refused before the first run


def one_line_error(capsys: pytest.CaptureFixture, command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"cropnav {command}: error: ")
    return lines[0]


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["serpentine", "--max-steps", "0"], "--max-steps"),
        (["serpentine", "--seed", "-1"], "--seed"),
        (["serpentine", "--seed", str(2**32)], "--seed"),
        (["serpentine", "--seed", "one"], "--seed"),
        (["render", "--seed", "-5"], "--seed"),
        (["serpentine", "--out", ""], "--out"),
        (["render", "--out", " "], "--out"),
        (["experiment", "paper", "--out", ""], "--out"),
        (["train", "ppo", "--env-id", "CropNav-v0", "--out", ""], "--out"),
        (["serpentine", "--driver", "autopilot"], "--driver"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(
    args: list[str],
    named: str,
    capsys: pytest.CaptureFixture,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert named in one_line_error(capsys, args[0])
    assert not any(tmp_path.iterdir())


def test_reusing_references_is_refused_with_another_stack(
    capsys: pytest.CaptureFixture, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The references ran the default stack: a suite of another config adopts none of them."""
    config = Path(__file__).parents[2] / "agents" / "cropnav.yaml"
    monkeypatch.chdir(tmp_path)
    args = ["experiment", "paper", "--reuse-references", "refs", "--agent", str(config)]
    assert main(args) == 2
    line = one_line_error(capsys, "experiment")
    assert "--reuse-references" in line and "--agent" in line
    assert not any(tmp_path.iterdir())


def test_a_learning_task_id_is_refused_saying_which_ids_and_why(
    capsys: pytest.CaptureFixture,
) -> None:
    for command in ("serpentine", "render"):
        assert main([command, "--env-id", "CropNav-RowFollow-v0"]) == 2
        line = one_line_error(capsys, command)
        assert "learning task" in line and "cropnav train" in line
        assert all(env_id in line for env_id in DRIVABLE_IDS)


def test_the_help_of_each_command_says_which_ids_it_accepts(
    capsys: pytest.CaptureFixture,
) -> None:
    from cropnav_gym.config import load_yaml

    recipes = list(load_yaml(Path(__file__).resolve().parents[2] / "training" / "ppo.yaml"))
    expected = {"serpentine": DRIVABLE_IDS, "render": DRIVABLE_IDS, "train": recipes}
    for command, ids in expected.items():
        with pytest.raises(SystemExit):
            main([command, "--help"])
        # argparse wraps lines at hyphens too
        help_text = re.sub(r"-\s+", "-", " ".join(capsys.readouterr().out.split()))
        assert all(env_id in help_text for env_id in ids), command
        if command == "train":  # it offers no id that has no recipe
            assert not [i for i in ALL_IDS if i not in recipes and i in help_text]
    assert main(["envs"]) == 0
    offered, env_id = [], None  # the ids whose entry offers train
    for line in capsys.readouterr().out.splitlines():
        if not line.startswith(" "):
            env_id = line
        elif line.split()[0] == "commands" and "train" in line.split(None, 1)[1].split(", "):
            offered.append(env_id)
    assert sorted(offered) == sorted(recipes)


@pytest.mark.parametrize(
    ("out", "base"),
    [
        (None, "results/NAME"),
        ("run", "run"),
        ("run.png", "run"),
        ("run.JSON", "run"),
        ("DIR/", "DIR/NAME"),
        ("DIR/sub/", "DIR/sub/NAME"),
        (".", "NAME"),
        ("..", "../NAME"),
        ("/", "/NAME"),
    ],
)
def test_out_names_a_file_or_a_folder(out: str | None, base: str) -> None:
    assert output_base(out, "NAME") == Path(base)


def test_an_existing_folder_as_out_holds_the_files(tmp_path: Path) -> None:
    assert output_base(str(tmp_path), "NAME") == tmp_path / "NAME"


def test_default_names_carry_the_env_driver_and_seed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for seed, driver in (("0", "oracle"), ("1", "oracle"), ("0", "gnss-only")):
        args = ["serpentine", "--env-id", "CropNav-v0", "--max-steps", "3", "--seed", seed]
        assert main([*args, "--driver", driver]) == 0
    assert main(["render", "--steps", "1", "--seed", "2", "--driver", "oracle"]) == 0
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [
        "CropNav-v0_gnss-only_seed0.json",
        "CropNav-v0_gnss-only_seed0.png",
        "CropNav-v0_oracle_seed0.json",
        "CropNav-v0_oracle_seed0.png",
        "CropNav-v0_oracle_seed1.json",
        "CropNav-v0_oracle_seed1.png",
        "render_CropNav-v0_oracle_seed2.png",
    ]


@pytest.mark.parametrize("out", ["DIR/", "."])
def test_out_as_a_folder_writes_inside_it(
    out: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    args = ["serpentine", "--env-id", "CropNav-v0", "--max-steps", "3", "--driver", "oracle"]
    assert main([*args, "--out", out]) == 0
    folder = tmp_path / out
    seed = EVAL.start  # the default seed: the first of the evaluation split
    assert (folder / f"CropNav-v0_oracle_seed{seed}.png").is_file()
    assert (folder / f"CropNav-v0_oracle_seed{seed}.json").is_file()
    assert not (tmp_path / "DIR.png").exists()
    assert main(["render", "--steps", "1", "--out", out]) == 0
    assert (folder / f"render_CropNav-v0_cropnav_seed{seed}.png").is_file()


def test_several_drivers_drive_the_same_mission_and_write_the_results_page(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """One file set per driver (an --out file base gets the driver's name), one table each on
    stdout, and the page: its header (the checkout as it was before the command wrote into
    it), one row per driver in order, each plot beside it."""
    page = tmp_path / "docs" / "serpentine.md"
    monkeypatch.setattr(
        references,
        "git_commit",
        lambda: {
            "commit": "0" * 40,
            "modified": page.parent.exists() and any(page.parent.iterdir()),
        },
    )
    args = ["serpentine", "--env-id", "CropNav-v0", "--max-steps", "3", "--seed", "7"]
    drivers = ["oracle", "gnss-only", "oracle"]  # a repeated driver runs once
    assert (
        main(
            [
                *args,
                "--driver",
                *drivers,
                "--out",
                str(tmp_path / "run"),
                "--results-page",
                str(page),
            ]
        )
        == 0
    )
    for driver in ("oracle", "gnss-only"):
        metrics = json.loads((tmp_path / f"run_{driver}.json").read_text())
        assert metrics["seed"] == 7 and metrics["steps"] == 3
        assert (page.parent / f"serpentine_{driver}.png").read_bytes().startswith(b"\x89PNG")
    assert capsys.readouterr().out.count("env / seed") == 2
    text = page.read_text()
    assert text.startswith("# The main job: one serpentine run\n")
    assert "| seeds | 7 (train split" in text
    assert "| commit | `000000000000` |" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and " m | " in line]
    assert [row.split("(`")[-1].split("`)")[0] for row in rows] == ["oracle", "gnss-only"]
    assert "](serpentine_oracle.png)" in text and "](serpentine_gnss-only.png)" in text


def test_main_sh_keeps_its_documented_output() -> None:
    """scripts/main.sh passes --out, so the main job still writes results/serpentine.*."""
    script = (Path(__file__).parents[2] / "scripts" / "main.sh").read_text()
    assert '--out "$REPO_ROOT/results/serpentine"' in script
    assert output_base("/repo/results/serpentine", "NAME") == Path("/repo/results/serpentine")


@pytest.mark.parametrize(
    ("content", "named"),
    [
        ("a: [1,\n", "not valid YAML"),
        (b"\xff\xfe\x00 row_spacing: 2", "not UTF-8 text"),
        ("field:\n  row_spacing: -3.0\n", "scenario.field.row_spacing"),
    ],
)
def test_a_broken_stress_scenario_is_one_line_naming_the_file(
    content: str | bytes, named: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    folder = tmp_path / "scenarios"
    folder.mkdir()
    path = folder / "broken.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    out = tmp_path / "out"
    args = ["experiment", "stress", "--quick", "--scenarios", str(folder), "--out", str(out)]
    assert main([*args, "--workers", "1", "--no-video"]) == 2
    line = one_line_error(capsys, "experiment")
    assert named in line
    assert line.count(str(path)) == 1  # the file, named once
    assert not list(out.glob("*"))


def test_train_without_the_rl_extra_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setattr(train_command, "installed", lambda module: module != "torch")
    assert main(["train", "ppo", "--env-id", "CropNav-v0"]) == 2
    line = one_line_error(capsys, "train")
    assert "torch" in line and 'pip install -c constraints.txt -e ".[rl]"' in line
    assert "bash scripts/test.sh" in line
    # What the message promises of the scripts is what they do.
    root = Path(__file__).parents[2]
    assert '_venv.sh" "rl,dev,docs"' in (root / "scripts" / "test.sh").read_text()
    venv_script = (root / "scripts" / "_venv.sh").read_text()
    assert (
        'pip install -qq --disable-pip-version-check \\\n        -c "$CONSTRAINTS" -e'
        in venv_script
    )
    assert "CONSTRAINTS=${3:-constraints.txt}" in venv_script  # the main venv's pins by default


def test_bugs_keep_their_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(args: object) -> int:
        raise RuntimeError("a bug, not a user error")

    monkeypatch.setitem(COMMANDS, "envs", cli.Command("broken", lambda parser: None, broken))
    with pytest.raises(RuntimeError, match="a bug"):
        main(["envs"])


@pytest.mark.parametrize(
    ("flags", "level"), [([], logging.INFO), (["-v"], logging.DEBUG), (["-q"], logging.WARNING)]
)
def test_verbosity_sets_the_package_log_level(
    flags: list[str], level: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    package_logger = logging.getLogger("cropnav_gym")
    monkeypatch.setattr(package_logger, "level", package_logger.level)  # restored afterwards
    seen = []

    def record(args: object) -> int:
        seen.append(package_logger.level)
        return 0

    monkeypatch.setitem(COMMANDS, "envs", cli.Command("records", lambda parser: None, record))
    assert main([*flags, "envs"]) == 0
    assert seen == [level]


def test_quiet_and_verbose_together_are_one_line_exit_2(capsys: pytest.CaptureFixture) -> None:
    assert main(["-q", "-v", "envs"]) == 2
    line = one_line_error(capsys, "envs")
    assert "-v/--verbose" in line and "-q/--quiet" in line


def test_every_command_has_help(capsys: pytest.CaptureFixture) -> None:
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exit_info:
            main([name, "--help"])
        assert exit_info.value.code == 0
        assert name in capsys.readouterr().out


def documented_commands(docstring: str) -> list[str]:
    """The commands a docstring's list names: its ``- ``name``:`` items, in order."""
    return re.findall(r"^- ``([a-z-]+)``:", docstring, flags=re.MULTILINE)


def test_the_package_docstring_lists_every_command_in_order() -> None:
    # a command registered without its line in the list (or a line left for one removed)
    # fails here
    assert cli.__doc__ is not None
    assert documented_commands(cli.__doc__) == list(COMMANDS)


def test_an_undocumented_command_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    assert cli.__doc__ is not None
    monkeypatch.setitem(COMMANDS, "newcommand", COMMANDS["envs"])
    assert "newcommand" not in documented_commands(cli.__doc__)
    assert documented_commands(cli.__doc__) != list(COMMANDS)


def test_python_m_runs_the_command(tmp_path: Path) -> None:
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "cropnav_gym.cli", "serpentine", "--seed", "-1"],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert result.returncode == 2
    assert result.stderr.startswith("cropnav serpentine: error: argument --seed")
    assert len(result.stderr.strip().splitlines()) == 1


def test_quick_tables_say_they_are_a_pipeline_check(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from cropnav_gym.experiments.experiment import QUICK_BANNER

    common = ["-q", "experiment", "paper", "--max-steps", "10", "--workers", "1", "--no-video"]
    assert main([*common, "--quick", "--out", str(tmp_path / "quick")]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(QUICK_BANNER)
    assert QUICK_BANNER in (tmp_path / "quick" / "table.md").read_text()
    summary = json.loads((tmp_path / "quick" / "summary.json").read_text())
    assert summary["settings"]["pipeline_check"] is True
    assert main([*common, "--seeds", "1", "--out", str(tmp_path / "full")]) == 0
    assert QUICK_BANNER not in capsys.readouterr().out
    assert QUICK_BANNER not in (tmp_path / "full" / "table.md").read_text()
