"""The scenario reference, ``docs/scenarios.md``, generated from the scenario dataclasses.

    python -m cropnav_gym.envs.scenario_docs > docs/scenarios.md

Every key is listed with its default, unit, allowed values and meaning. The allowed values are
the :class:`cropnav_gym.config.Limits` that the validator checks; the unit and the meaning are
the field's comment: the comment at the end of its line, or else the comment lines right above
it (from the last one that starts with a ``[unit]``). A test checks that the committed file is
this module's output, so run it after changing a scenario field.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import math
import re
import sys
import textwrap
import tokenize
import types
import typing
from typing import Any

from cropnav_gym.config import LIMITS, Limits, number_text, type_hints
from cropnav_gym.envs.scenario import PRESETS, sections
from cropnav_gym.sim.field import MAX_SEEDS, TERRAINS

_UNIT = re.compile(r"^\[([^\]]*)\]\s*(.*)$")


def field_comments(cls: type) -> dict[str, str]:
    """The comment that documents each field of the dataclass ``cls``, by field name; a field
    it inherits has its base class's comment."""
    found: dict[str, str] = {}
    for base in reversed(cls.__mro__):
        if dataclasses.is_dataclass(base):
            found.update(_own_field_comments(base))
    return found


def _own_field_comments(cls: type) -> dict[str, str]:
    """The comments of the fields declared in the body of ``cls`` itself."""
    source = textwrap.dedent(inspect.getsource(cls))
    comments: dict[int, str] = {}
    code_lines: set[int] = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            comments[token.start[0]] = token.string.lstrip("#").strip()
        elif token.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT):
            code_lines.add(token.start[0])
    found = {}
    (node,) = ast.parse(source).body
    for statement in node.body:
        if not isinstance(statement, ast.AnnAssign) or not isinstance(statement.target, ast.Name):
            continue
        lines = range(statement.lineno, (statement.end_lineno or statement.lineno) + 1)
        trailing = [comments[n] for n in lines if n in comments]
        if trailing:
            found[statement.target.id] = " ".join(trailing)
            continue
        above = []
        n = statement.lineno - 1
        while n in comments and n not in code_lines:
            above.insert(0, comments[n])
            n -= 1
        units = [i for i, text in enumerate(above) if _UNIT.match(text)]
        found[statement.target.id] = " ".join(above[units[-1] :] if units else above)
    return found


def value_text(value: Any) -> str:
    """A default as one would write it in a YAML scenario."""
    if value is None:
        return "none"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    if isinstance(value, str):
        return value
    return number_text(value)


def allowed_text(hint: Any, limits: Limits | None) -> str:
    """The values a field accepts, in words, from its type and its declared limits."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is typing.Literal:
        return "one of " + ", ".join(f"`{a}`" for a in args)
    if origin is tuple and dataclasses.is_dataclass(args[0]):
        return f"a list of {args[0].__name__} (below)"
    if limits is None:
        if hint is str:
            return "any text"
        if origin in (typing.Union, types.UnionType):
            (option,) = (arg for arg in args if arg is not type(None))
            if option is str:
                return "a path or none"
            if typing.get_origin(option) is tuple:
                return f"a list of {len(typing.get_args(option))} numbers or none"
            return "a mapping (below) or none"
        return ""
    if limits.choices is not None:
        allowed = "one of " + ", ".join(f"`{c}`" for c in limits.choices)
    elif limits.low == -math.inf and limits.high == math.inf:
        allowed = "finite"
    else:
        allowed = f"in {limits.interval()}"
    if limits.source:
        allowed += f" (as `{limits.source}`)"
    parts = []
    if origin is tuple:
        parts.append(
            f"(low, high), low ≤ high, each {allowed}" if limits.ordered else f"each {allowed}"
        )
        if limits.items is not None:
            least, most = limits.items
            if most is None:
                parts.append("not empty" if least == 1 else f"{least} or more entries")
            else:
                parts.append(f"{least} to {most} entries")
    else:
        parts.append(allowed)
    if limits.note:
        parts.append(limits.note)
    return "; ".join(parts)


def table(key: str, cls: type) -> list[str]:
    """The reference's section for the table ``key`` of keys, the fields of ``cls``."""
    notes = field_comments(cls)
    hints = type_hints(cls)
    prefix = f"{key}." if key else ""
    title = key or "top level"
    doc = (cls.__doc__ or "").strip().splitlines()[0]
    lines = [f"## `{title}` — {cls.__name__}", "", doc, ""]
    rows = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            continue
        if f.default is not dataclasses.MISSING:
            default = f"`{value_text(f.default)}`"
        elif f.default_factory is not dataclasses.MISSING:
            default = f"`{value_text(f.default_factory())}`"
        else:
            default = "required"
        match = _UNIT.match(notes.get(f.name, ""))
        unit, meaning = match.groups() if match else ("", notes.get(f.name, ""))
        allowed = allowed_text(hint, f.metadata.get(LIMITS)).replace("|", "\\|")
        unit = f"{unit}" if unit else ""
        rows.append(f"| `{prefix}{f.name}` | {default} | {unit} | {allowed} | {meaning} |")
    if rows:
        lines += ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|", *rows]
    lines.append("")
    return lines


def reference() -> str:
    """The text of ``docs/scenarios.md``."""
    terrains = ", ".join(
        f"`{name}` (μ×{t.mu}, ν×{t.nu}, grip {t.grip})" for name, t in TERRAINS.items()
    )
    lines = [
        "# Scenario reference",
        "",
        "<!-- Generated by `python -m cropnav_gym.envs.scenario_docs > docs/scenarios.md`;",
        "     edit the scenario dataclasses, not this file. -->",
        "",
        "Every key a scenario accepts (as a YAML file, a dict or `scenario=` of `gym.make`), with",
        "its dataclass default, unit, allowed values and meaning; the presets change a few of them",
        "(see `cropnav_gym/envs/scenario.py`). The allowed values are the limits the scenario is",
        "checked against when the env is made: an unknown key or a value outside them raises",
        "`cropnav_gym.config.ConfigError` naming the dotted key, e.g.",
        "`scenario.sensors.gnss.rate: must be in (0.0, 1000.0], got -1.0`. Intervals are",
        "closed at `[` `]` and open at `(` `)`; a limit may be another key of the same table.",
        "",
        "A YAML file may start with `base: <preset>` ("
        + ", ".join(f"`{name}`" for name in PRESETS)
        + "); its other keys override that preset. See `envs/*.yaml` for examples.",
        "",
        "Limits across keys:",
        "",
        f"- A field plants at most {MAX_SEEDS:,} seeds: the rows of all its plots ×",
        "  (`row_length` / `plant_spacing` + 1). Every plant is a physics body, so this bounds",
        "  the time and memory a reset takes.",
        "- `mission.lanes` and `mission.start_lane` name lanes of the field (a plot of n rows",
        "  has n − 1 lanes); the `random` pattern ignores `start_lane`.",
        "- With `randomize`, each range lies within the limits of the key it draws, and the",
        "  scenarios at the low ends, at the high ends and at the largest field of the ranges",
        "  must be valid (e.g. `field.plant_jitter` ≤ half the lowest plant spacing).",
        "",
        f"Terrain kinds (`field.plot_terrain`, `field.headland_terrain`, patches): {terrains}.",
        "",
    ]
    for key, cls in sections():
        lines += table(key, cls)
    return "\n".join(lines)


def main() -> None:
    """Print the scenario reference (``python -m cropnav_gym.envs.scenario_docs``)."""
    sys.stdout.write(reference())


if __name__ == "__main__":
    main()
