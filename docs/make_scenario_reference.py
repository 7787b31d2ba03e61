"""Regenerate docs/scenarios.md from the scenario dataclasses (their fields, defaults, comments).

    python docs/make_scenario_reference.py

A test checks that every scenario key is documented, so run this after adding a field.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.sim.field import TERRAINS

FIELD_LINE = re.compile(r"^\s+(\w+):\s*[^=]+=\s*(.+?)\s*(?:#\s*(.*))?$")


def comments(cls: type) -> dict[str, str]:
    """Trailing comments of the dataclass's field lines, by field name."""
    found = {}
    for line in inspect.getsource(cls).splitlines():
        match = FIELD_LINE.match(line)
        if match and match.group(3):
            found[match.group(1)] = match.group(3)
    return found


def sections(cls: type, prefix: str = "") -> list[tuple[str, type]]:
    out = [(prefix, cls)]
    hints = {f.name: f for f in dataclasses.fields(cls)}
    instance = cls()
    for name in hints:
        value = getattr(instance, name)
        if dataclasses.is_dataclass(value):
            out += sections(type(value), f"{prefix}{name}.")
    if cls is Scenario:
        from cropnav_gym.envs.scenario import RandomizeSpec

        out += sections(RandomizeSpec, "randomize.")
    return out


def main() -> None:
    lines = [
        "# Scenario reference",
        "",
        "Every key a scenario accepts (as a YAML file, a dict or `scenario=` of `gym.make`), with",
        "its dataclass default, unit and meaning; the presets change a few of them (see",
        "`cropnav_gym/envs/scenario.py`). Generated from the dataclasses by",
        "`docs/make_scenario_reference.py`. Unknown keys and out-of-range values raise",
        "`cropnav_gym.config.ConfigError` naming the dotted key.",
        "",
        "A YAML file may start with `base: <preset>` (`default`, `serpentine`, `long_path`,",
        "`random_field`); its other keys override that preset. See `envs/*.yaml` for examples.",
        "",
        "Terrain kinds (`field.plot_terrain`, `field.headland_terrain`, patches): "
        + ", ".join(f"`{name}` (μ×{t.mu}, ν×{t.nu}, grip {t.grip})" for name, t in TERRAINS.items())
        + ". A patch is `{kind, x, y, radius}` in world metres.",
        "",
    ]
    for prefix, cls in sections(Scenario):
        notes = comments(cls)
        instance = cls()
        title = prefix.rstrip(".") or "top level"
        lines += [f"## `{title}` — {cls.__name__}", ""]
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        lines += [doc, "", "| key | default | meaning |", "|---|---|---|"]
        for f in dataclasses.fields(cls):
            value = getattr(instance, f.name)
            if dataclasses.is_dataclass(value):
                continue
            shown = "none" if value is None else repr(value).replace("|", "\\|")
            lines.append(f"| `{prefix}{f.name}` | `{shown}` | {notes.get(f.name, '')} |")
        lines.append("")
    Path(__file__).with_name("scenarios.md").write_text("\n".join(lines))


if __name__ == "__main__":
    main()
