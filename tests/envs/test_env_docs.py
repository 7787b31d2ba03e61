"""The env pages under docs/envs/ are what cropnav_gym.envs.env_docs writes from the envs'
docstrings and their ids' records, and the generator publishes every section it is given."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cropnav_gym.envs import env_docs
from cropnav_gym.envs.registration import ENVS

ROOT = Path(__file__).resolve().parents[2]
FOLDER = ROOT / env_docs.PAGES_FOLDER


@pytest.fixture(scope="module")
def pages() -> dict[str, str]:
    return env_docs.pages()


def test_the_committed_pages_are_the_generators(pages: dict[str, str]) -> None:
    assert sorted(p.name for p in FOLDER.glob("*.md")) == sorted(pages), (
        "run: python -m cropnav_gym.envs.env_docs"
    )
    for name, text in pages.items():
        assert (FOLDER / name).read_text(encoding="utf-8") == text, (
            f"docs/envs/{name} is stale: run python -m cropnav_gym.envs.env_docs"
        )


def test_every_id_is_on_one_page_with_its_record(pages: dict[str, str]) -> None:
    for record in ENVS:
        holding = [name for name, text in pages.items() if f"| `{record.id}` |" in text]
        assert holding == [env_docs.page_name(record.entry_point)], record.id
        row = next(
            line for line in pages[holding[0]].splitlines() if line.startswith(f"| `{record.id}`")
        )
        assert f"{record.max_episode_steps:,}" in row and record.purpose in row


def test_every_docstring_section_is_on_its_page(pages: dict[str, str]) -> None:
    for entry, _ in env_docs.classes().items():
        doc = env_docs.env_class(entry).__doc__ or ""
        headings = re.findall(r"^\s*(## .+)$", doc, flags=re.MULTILINE)
        assert {"## Description", "## Action Space", "## Observation Space"} <= set(headings)
        text = pages[env_docs.page_name(entry)]
        assert [h for h in headings if f"\n{h}\n" not in text] == [], entry


def test_the_spaces_are_the_made_envs() -> None:
    import gymnasium as gym

    env = gym.make("CropNav-Supervisor-v0")
    try:
        rows = env_docs.spaces_table(env)
    finally:
        env.close()
    assert "| `action` | `Discrete(3)` | () | int64 | 0 | 2 |" in rows
    assert "| `observation` | `Box` | (17,) | float32 | -1 | 1 |" in rows


def test_bounds_read_as_runs() -> None:
    import numpy as np

    assert env_docs.bound_text(np.array([0.0] * 90 + [-2.0, -2.0])) == "0 × 90, -2 × 2"
    assert env_docs.bound_text(np.full((10, 6), 3.5)) == "3.5"
    assert env_docs.bound_text(np.tile([1.0, 1.0, 2.0], (4, 1))) == "each row: 1 × 2, 2"


def test_a_stale_page_is_found(tmp_path: Path, pages: dict[str, str]) -> None:
    for name, text in pages.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    assert env_docs.stale(tmp_path) == []
    name = env_docs.page_name(ENVS[0].entry_point)
    (tmp_path / name).write_text(pages[name].replace("## Rewards", "## Reward"), encoding="utf-8")
    (tmp_path / "gone.md").write_text("# an env that is no more\n", encoding="utf-8")
    assert env_docs.stale(tmp_path) == sorted([name, "gone.md"])
    assert env_docs.main([str(tmp_path)]) == 0
    assert env_docs.stale(tmp_path) == []


def test_a_class_without_sections_is_refused() -> None:
    class Bare:
        """An env with no sections."""

    with pytest.raises(ValueError, match="Bare: its docstring has no '## ' sections"):
        env_docs.docstring_parts(Bare)
