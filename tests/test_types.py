"""The type checker passes on the layers it covers ([tool.mypy] ``files`` in pyproject.toml:
the simulator, the sensors, the stack and the shared modules below them).

mypy keeps its cache in .mypy_cache at the repository root: the first run on a fresh clone takes
some 15 s of CPU, later runs a second or two.
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_mypy_is_clean_on_the_checked_layers():
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, f"mypy reports:\n{result.stdout}{result.stderr}"
    assert "Success: no issues found" in result.stdout
