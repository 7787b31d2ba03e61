"""The picture extras (plot: matplotlib, render: pygame, video: imageio-ffmpeg) stay optional:
with all three blocked, the package and its commands import, an env steps under the stack, and
whatever draws raises :class:`cropnav_gym.errors.MissingExtraError` naming its extra (which the
CLI prints in one line, exit code 2).

Each check runs in a fresh interpreter whose ``sys.modules`` maps the three modules to None
(``import`` then fails as if they were not installed), so this process's imports do not count.
"""

import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from cropnav_gym.errors import EXTRAS

ROOT = Path(__file__).resolve().parents[1]

BLOCK = """
import sys
for name in ("matplotlib", "pygame", "imageio_ffmpeg"):
    sys.modules[name] = None
"""


def run_blocked(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    script = tmp_path / "blocked.py"
    script.write_text(BLOCK + textwrap.dedent(code))
    return subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_extras_are_the_ones_pyproject_declares():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    required = " ".join(project["dependencies"])
    optional = project["optional-dependencies"]
    for module, extra in EXTRAS.items():
        distribution = module.replace("_", "-")
        assert distribution not in required, f"{distribution} is a core dependency again"
        assert any(spec.startswith(distribution) for spec in optional[extra])


@pytest.mark.slow
def test_env_steps_under_the_stack_without_the_picture_extras(tmp_path):
    result = run_blocked(
        """
        import importlib
        import gymnasium as gym
        import cropnav_gym
        for module in ("cli", "plotting", "envs.rendering", "experiments.experiment",
                       "experiments.figures", "experiments.video", "rl.train", "loading"):
            importlib.import_module("cropnav_gym." + module)
        from cropnav_gym.experiments.drivers import DRIVERS
        from cropnav_gym.experiments.episode import run_episode
        env = gym.make("CropNav-Serpentine-v0")
        episode = run_episode(env, 1000000, DRIVERS["cropnav"](), 20, progress=False)
        assert episode.steps == 20, episode.steps
        for name in ("matplotlib", "pygame", "imageio_ffmpeg"):
            assert sys.modules[name] is None, name  # nothing got around the block
        print("stepped")
        """,
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "stepped" in result.stdout


@pytest.mark.slow
def test_what_draws_names_its_extra(tmp_path):
    result = run_blocked(
        """
        import gymnasium as gym
        import numpy as np
        import cropnav_gym.cli
        from cropnav_gym.errors import MissingExtraError
        from cropnav_gym.experiments.video import write_mp4
        from cropnav_gym.plotting import plot_field

        def extra_of(call):
            try:
                call()
            except MissingExtraError as error:
                assert isinstance(error, ImportError)
                return str(error)
            raise AssertionError("no MissingExtraError")

        env = gym.make("CropNav-v0", render_mode="rgb_array")
        env.reset(seed=0)
        field = env.unwrapped.field
        print("render:", extra_of(env.render))
        print("plot:", extra_of(lambda: plot_field(field)))
        frames = [np.zeros((16, 16, 3), np.uint8)]
        print("video:", extra_of(lambda: write_mp4("v.mp4", frames, 10.0)))
        status = cropnav_gym.cli.main(["serpentine", "--out", "results/run"])
        print("cli:", status)
        """,
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    lines = dict(line.split(": ", 1) for line in result.stdout.splitlines() if ": " in line)
    assert "'render' extra" in lines["render"]
    assert "'plot' extra" in lines["plot"]
    assert "'video' extra" in lines["video"]
    assert lines["cli"] == "2"
    assert "'plot' extra" in result.stderr  # the CLI's one line, before any episode ran
    assert not (tmp_path / "results" / "run.json").exists()
