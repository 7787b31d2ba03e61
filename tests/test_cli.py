"""The ``cropnav`` command, run in-process through ``cropnav_gym.cli.main``."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import cropnav_gym
from cropnav_gym.cli import COMMANDS, main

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
    lines = capsys.readouterr().out.splitlines()
    listed = {line.split()[0]: line.split()[1:] for line in lines[1:]}
    assert set(listed) == set(cropnav_gym.ENV_IDS)
    for env_id, (preset, max_steps) in cropnav_gym.ENV_IDS.items():
        assert listed[env_id] == [preset, str(max_steps)]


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


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["serpentine", "--max-steps", "0"])
    assert exit_info.value.code == 2
    assert "--max-steps" in capsys.readouterr().err


def test_every_command_has_help(capsys: pytest.CaptureFixture) -> None:
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exit_info:
            main([name, "--help"])
        assert exit_info.value.code == 0
        assert name in capsys.readouterr().out
