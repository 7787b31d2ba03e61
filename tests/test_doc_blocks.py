"""Every code block of the README and docs/ runs on its own, as a reader copies it.

Each ```python block runs in a fresh interpreter whose working directory is a temporary folder
holding links to the repository's envs/, agents/ and training/ (a block may assume the
repository root, as the README does), so whatever a block writes lands there. A block whose
fence reads ```python ray needs the ray extra: it runs where Ray is installed (the Ray venv of
scripts/test.sh, whose RAY_TESTS list this file) and is skipped elsewhere. The blocks carry
their own small budgets (a few hundred steps, a 200-step PPO batch), so they run as written.

Every ``cropnav`` command of a ```bash block is parsed by the CLI's own parser (not run): a
flag, a suite or an env id the CLI does not take fails here.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The documents whose blocks a reader copies (docs/scenarios.md is generated and has none).
DOCUMENTS = (
    ROOT / "README.md",
    *sorted((ROOT / "docs").glob("*.md")),
    *sorted((ROOT / "docs" / "results").glob("*.md")),
)
#: The repository folders a block may name relative to the repository root.
LINKED = ("envs", "agents", "training")
#: Fence info strings, by what the test does with the block. A block must be one of these, so
#: that a ```py block, say, cannot slip past.
RUN = {"python": None, "python ray": "ray"}  # info -> the extra it needs (None: the main venv's)
#: and the site's MyST directives (docs/index.md, api.md, changelog.md)
NOT_RUN = {"", "bash", "yaml", "text", "{toctree}", "{eval-rst}", "{include} ../CHANGELOG.md"}
#: [s] the most one block may take (the experiment's and the RLlib block take the longest, Ray
#: minutes to start its workers on a loaded machine).
TIMEOUT = 480

FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<info>.*)$")

pytestmark = pytest.mark.usefixtures("headless")  # the blocks' interpreters inherit it


@dataclass(frozen=True)
class Block:
    """One fenced code block of a document."""

    document: Path
    line: int  # of the opening fence, counted from 1
    info: str  # the fence's info string, e.g. "python" or "python ray"
    code: str  # dedented as the fence is

    @property
    def name(self) -> str:
        return f"{self.document.relative_to(ROOT)}:{self.line}"


def blocks(document: Path) -> list[Block]:
    """Every fenced block of ``document``, in order (a fence may be indented, as in a list)."""
    found: list[Block] = []
    lines = document.read_text(encoding="utf-8").splitlines()
    opened: tuple[int, str, str] | None = None  # line, indent, info
    body: list[str] = []
    for number, text in enumerate(lines, start=1):
        match = FENCE.match(text)
        if opened is None:
            if match:
                opened, body = (number, match["indent"], " ".join(match["info"].split())), []
        elif match and not match["info"].strip():
            line, _, info = opened
            code = textwrap.dedent("\n".join(body)) + "\n"
            found.append(Block(document, line, info, code))
            opened = None
        else:
            body.append(text)
    assert opened is None, f"{document.name}:{opened[0]}: a fence that is never closed"
    return found


ALL_BLOCKS = [block for document in DOCUMENTS for block in blocks(document)]
PYTHON_BLOCKS = [block for block in ALL_BLOCKS if block.info in RUN]


def test_every_fence_is_one_the_test_knows() -> None:
    unknown = [f"{b.name} ```{b.info}" for b in ALL_BLOCKS if b.info not in {*RUN, *NOT_RUN}]
    assert not unknown, f"label these blocks python, python ray, bash, yaml or text: {unknown}"
    readme = [b for b in PYTHON_BLOCKS if b.document.name == "README.md"]
    assert len(readme) >= 5  # the loop, make_vec, the stack, loading and evaluating an agent
    assert any(b.info == "python ray" and b.document.name == "ray.md" for b in PYTHON_BLOCKS)


MAIN_BLOCKS = [block for block in PYTHON_BLOCKS if RUN[block.info] is None]
EXTRA_BLOCKS = [block for block in PYTHON_BLOCKS if RUN[block.info] is not None]


@pytest.mark.parametrize("block", MAIN_BLOCKS, ids=lambda block: block.name)
def test_the_block_runs_on_its_own(block: Block, tmp_path: Path) -> None:
    run_block(block, tmp_path)


# The Ray venv runs this test alone (scripts/test.sh's RAY_TESTS), not the main venv's blocks
# again.
@pytest.mark.parametrize("block", EXTRA_BLOCKS, ids=lambda block: block.name)
def test_the_block_of_an_extra_runs_on_its_own(block: Block, tmp_path: Path) -> None:
    extra = RUN[block.info]
    if importlib.util.find_spec(extra) is None:
        pytest.skip(f"needs the {extra} extra: runs in the Ray venv (scripts/test.sh)")
    run_block(block, tmp_path)


def run_block(block: Block, tmp_path: Path) -> None:
    """Run ``block`` in a fresh interpreter from ``tmp_path``, the repo's folders linked in."""
    for name in LINKED:
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    script = tmp_path / "block.py"
    script.write_text(block.code, encoding="utf-8")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    try:
        done = subprocess.run(
            [sys.executable, str(script)],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{block.name}: still running after {TIMEOUT} s")
    assert done.returncode == 0, f"{block.name} failed:\n{done.stderr[-3000:]}"


def cropnav_commands() -> list[tuple[str, list[str]]]:
    """Every ``cropnav`` command line of the documents' bash blocks: (where, its arguments)."""
    commands = []
    for block in ALL_BLOCKS:
        if block.info != "bash":
            continue
        for offset, line in enumerate(block.code.splitlines(), start=1):
            words = shlex.split(line, comments=True)
            if words and Path(words[0]).name == "cropnav":
                commands.append((f"{block.name}+{offset}", words[1:]))
    return commands


COMMANDS = cropnav_commands()


def test_the_docs_show_cropnav_commands() -> None:
    assert len(COMMANDS) >= 10


@pytest.mark.parametrize(("where", "arguments"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_every_cropnav_command_in_the_docs_parses(where: str, arguments: list[str]) -> None:
    from cropnav_gym.cli import build_parser
    from cropnav_gym.errors import UsageError

    try:
        build_parser().parse_args(arguments)
    except UsageError as error:
        pytest.fail(f"{where}: cropnav {shlex.join(arguments)}: {error}")
