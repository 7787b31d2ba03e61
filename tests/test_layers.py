"""The layers point one way: shared geometry and config below the simulator and the sensors,
and the stack on geometry and config alone — but for one known arrow still to remove (the stack
reads the simulator's LiDAR spec for its beam geometry; issue 15)."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cropnav_gym"

#: Layer -> the project modules (prefixes) its files may import.
ALLOWED = {
    "geometry.py": ("cropnav_gym.config",),
    # the layout of the readings, which the sensors produce and the stack reads
    "readings.py": (),
    "sim": ("cropnav_gym.config", "cropnav_gym.geometry", "cropnav_gym.geo", "cropnav_gym.sim"),
    "sensors": (
        "cropnav_gym.config",
        "cropnav_gym.geometry",
        "cropnav_gym.readings",
        "cropnav_gym.sensors",
    ),
    "stack": (
        "cropnav_gym.config",
        "cropnav_gym.geometry",
        "cropnav_gym.readings",
        "cropnav_gym.stack",
    ),
}
#: Arrows against the order that remain, each named: (file, module).
KNOWN = {("stack/agent.py", "cropnav_gym.sensors.lidar")}


def imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return {name for name in names if name.startswith("cropnav_gym")}


def test_each_layer_imports_only_what_lies_below_it():
    wrong = []
    for layer, allowed in ALLOWED.items():
        files = (
            [PACKAGE / layer] if layer.endswith(".py") else sorted((PACKAGE / layer).rglob("*.py"))
        )
        for path in files:
            relative = path.relative_to(PACKAGE).as_posix()
            for module in imports(path):
                if module.startswith(allowed) or (relative, module) in KNOWN:
                    continue
                wrong.append(f"{relative} imports {module}")
    assert not wrong, "back-arrows: " + "; ".join(wrong)


def test_the_known_arrows_still_exist():
    # an arrow removed must leave KNOWN too, so that it cannot come back unnoticed
    for relative, module in KNOWN:
        assert module in imports(PACKAGE / relative), (relative, module)
