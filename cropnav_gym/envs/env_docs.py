"""The env pages, ``docs/envs/*.md``, generated from the envs' docstrings and their ids' records.

    python -m cropnav_gym.envs.env_docs [docs/envs]

One page per env class (an entry point of :data:`~cropnav_gym.envs.registration.ENVS`), as
Gymnasium generates its env pages from ``env.unwrapped.__doc__``: a header from the records of
the ids the class serves (id, preset, step limit, purpose, commands, entry point) and the
observation and action spaces of ``gym.make(id)``, then the class docstring's sections
(``## Description``, ``## Action Space`` ...) as written, their Sphinx roles spelled as MyST
roles. The docstring is the one source of what the page says; a test checks that the committed
pages are this module's output, so run it after editing an env's docstring or record.
"""

from __future__ import annotations

import importlib
import inspect
import re
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cropnav_gym.envs.registration import ENVS, EnvRecord, register_envs
from cropnav_gym.fileio import write_text_atomic

#: Where the pages live, relative to the repository root.
PAGES_FOLDER = Path("docs") / "envs"

# A Sphinx cross-reference role as the docstrings write it, colon, role, colon, backtick: MyST
# spells it {py:role} and a backtick.
_ROLE = re.compile(r":(class|func|data|mod|meth|attr|exc|obj):`")


def classes() -> dict[str, tuple[EnvRecord, ...]]:
    """Every env class's entry point (``"module:Class"``) with its ids' records, in the order
    of :data:`~cropnav_gym.envs.registration.ENVS`."""
    found: dict[str, list[EnvRecord]] = {}
    for record in ENVS:
        found.setdefault(record.entry_point, []).append(record)
    return {entry: tuple(records) for entry, records in found.items()}


def env_class(entry_point: str) -> type:
    """The class an entry point names."""
    module, name = entry_point.split(":")
    return getattr(importlib.import_module(module), name)


def page_name(entry_point: str) -> str:
    """The page's file name: the class's module name (``cropnav_env.md``, ``supervisor.md``)."""
    return entry_point.split(":")[0].rsplit(".", 1)[-1] + ".md"


def number(value: float) -> str:
    """A bound as a reader writes it: six significant digits, no trailing zeros."""
    return f"{float(value):.6g}"


def runs(values: np.ndarray) -> str:
    """A 1-D array of bounds, each run of equal values once with its count (``0 × 90, -2 × 2``)."""
    parts: list[str] = []
    start = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            count = i - start
            text = number(values[start])
            parts.append(text if count == 1 else f"{text} × {count}")
            start = i
    return ", ".join(parts)


def bound_text(bound: np.ndarray) -> str:
    """A Box's ``low`` or ``high``: one number where every element has it, else the bounds of
    the last axis (where the leading axes repeat them, as the IMU's samples do) or of every
    element, in runs."""
    if np.all(bound == bound.flat[0]):
        return number(bound.flat[0])
    if bound.ndim > 1 and np.all(bound == bound.reshape(-1, bound.shape[-1])[0]):
        return "each row: " + runs(bound.reshape(-1, bound.shape[-1])[0])
    return runs(bound.ravel())


def space_row(key: str, space: gym.Space) -> str:
    """One row of a spaces table: key, space, shape, dtype, low and high."""
    if isinstance(space, spaces.Box):
        kind, low, high = "Box", bound_text(space.low), bound_text(space.high)
    elif isinstance(space, spaces.Discrete):
        kind = f"Discrete({int(space.n)})"
        low, high = str(int(space.start)), str(int(space.start + space.n - 1))
    else:
        raise TypeError(f"{key}: no table row for a {type(space).__name__} space")
    dtype = "" if space.dtype is None else str(np.dtype(space.dtype))
    return f"| `{key}` | `{kind}` | {space.shape} | {dtype} | {low} | {high} |"


def spaces_table(env: gym.Env) -> list[str]:
    """The made env's action and observation spaces, one row per space (per key of a Dict)."""
    rows = ["| space | kind | shape | dtype | low | high |", "|---|---|---|---|---|---|"]
    rows.append(space_row("action", env.action_space))
    observation = env.observation_space
    if isinstance(observation, spaces.Dict):
        rows += [space_row(f'observation["{k}"]', s) for k, s in observation.spaces.items()]
    else:
        rows.append(space_row("observation", observation))
    return rows


def docstring_parts(cls: type) -> tuple[str, str]:
    """The class docstring's summary (the text before its first level-2 Markdown heading, as
    one line) and its sections (from that heading on), roles in MyST's spelling.

    Raises:
        ValueError: the class's docstring has no level-2 heading, so no sections to publish.
    """
    doc = inspect.cleandoc(cls.__doc__ or "")
    match = re.search(r"^## ", doc, flags=re.MULTILINE)
    if match is None:
        raise ValueError(f"{cls.__qualname__}: its docstring has no '## ' sections to publish")
    summary = " ".join(doc[: match.start()].split())
    sections = _ROLE.sub(r"{py:\1}`", doc[match.start() :].rstrip())
    return summary, sections


def page(entry_point: str, records: tuple[EnvRecord, ...]) -> str:
    """The text of the page of the class ``entry_point``, which the ids of ``records`` make."""
    register_envs()
    cls = env_class(entry_point)
    summary, sections = docstring_parts(cls)
    lines = [
        f"# {cls.__name__}",
        "",
        "<!-- Generated by `python -m cropnav_gym.envs.env_docs` from the class docstring and",
        "     cropnav_gym/envs/registration.py's records; edit those, not this file. -->",
        "",
        # the docstring's roles resolve as in its module, as autodoc resolves them
        f"```{{py:currentmodule}} {entry_point.split(':')[0]}",
        "```",
        "",
        summary,
        "",
        f"Entry point: `{entry_point}`.",
        "",
        "| id | preset | step limit | purpose | commands |",
        "|---|---|---|---|---|",
    ]
    for record in records:
        preset = "none: the class's defaults" if record.preset is None else f"`{record.preset}`"
        purpose = record.purpose.replace("|", "\\|")
        commands = ", ".join(f"`cropnav {command}`" for command in record.commands)
        lines.append(
            f"| `{record.id}` | {preset} | {record.max_episode_steps:,} | {purpose} | {commands} |"
        )
    lines += ["", "## Spaces of the made env", ""]
    # ids whose made envs have the same spaces share one table
    tables: dict[tuple[str, ...], list[str]] = {}
    for record in records:
        env = gym.make(record.id)
        try:
            tables.setdefault(tuple(spaces_table(env)), []).append(record.id)
        finally:
            env.close()
    for table, ids in tables.items():
        named = ", ".join(f"`{env_id}`" for env_id in ids)
        every = "every id above" if len(ids) == len(records) > 1 else named
        lines += [f"`gym.make(id)` with its default arguments, for {every}:", "", *table, ""]
    lines += [sections, ""]
    return "\n".join(lines)


def pages() -> dict[str, str]:
    """Every env page's text by its file name."""
    return {page_name(entry): page(entry, records) for entry, records in classes().items()}


def stale(folder: Path) -> list[str]:
    """The pages under ``folder`` that differ from what :func:`pages` writes, or are missing,
    or are left over (a ``.md`` no class writes), by file name."""
    expected = pages()
    found = {path.name for path in folder.glob("*.md")}
    differ = [
        name
        for name, text in expected.items()
        if name not in found or (folder / name).read_text(encoding="utf-8") != text
    ]
    return sorted(differ + sorted(found - set(expected)))


def main(argv: list[str] | None = None) -> int:
    """Rewrite the env pages in the folder named (default ``docs/envs``), and remove any page
    no env class writes."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1:
        sys.stderr.write("usage: python -m cropnav_gym.envs.env_docs [FOLDER]\n")
        return 2
    folder = Path(args[0]) if args else PAGES_FOLDER
    expected = pages()
    for name, text in expected.items():
        write_text_atomic(folder / name, text)
    for path in folder.glob("*.md"):
        if path.name not in expected:
            path.unlink()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
