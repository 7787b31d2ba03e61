"""The layers point one way: shared geometry and config below the simulator and the sensors,
the stack on geometry and config alone (it takes the LiDAR's beam geometry,
``cropnav_gym.geometry.LidarGeometry``, not the simulator's sensor spec), the envs (the
learning tasks' included) on the stack, the id records below the learning tasks' table, training
below the experiments, the command line (the ``cropnav_gym.cli`` package) on top of everything;
the MHE apart from the MPC (what their solvers share lives in
``cropnav_gym.stack.solvers``); and no import cycle among the package's modules."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "cropnav_gym"
#: The package face, ``cropnav_gym/__init__.py``: it imports the loader, which reaches training,
#: so a layer below the loader that imports it closes a cycle. Allowed only where named.
FACE = "cropnav_gym"

#: Layer -> the project modules (prefixes) its files may import.
ALLOWED = {
    "geometry.py": ("cropnav_gym.config",),
    # the layout of the readings, which the sensors produce and the stack reads
    "readings.py": (),
    # the random streams' registry and keying, below every layer that draws
    "streams.py": (),
    # the geodesy (field frame, map and waypoint readers), below the simulator: the errors a
    # user can fix and its own modules only
    "geo": ("cropnav_gym.errors", "cropnav_gym.geo."),
    "sim": (
        "cropnav_gym.config",
        "cropnav_gym.geometry",
        "cropnav_gym.geo",
        "cropnav_gym.sim",
        "cropnav_gym.streams",
    ),
    "sensors": (
        "cropnav_gym.config",
        "cropnav_gym.geometry",
        "cropnav_gym.readings",
        "cropnav_gym.sensors",
        "cropnav_gym.streams",
    ),
    "stack": (
        "cropnav_gym.config",
        "cropnav_gym.geometry",
        "cropnav_gym.readings",
        "cropnav_gym.stack",
    ),
    # the one table of ids, which the package face reads: it imports no env, only names them
    "envs/registration.py": (),
    # the learning tasks' table, on the records: importing it loads no env
    "envs/tasks/__init__.py": ("cropnav_gym.envs.registration",),
    # the package's version, read from its metadata below every layer that records it
    "version.py": (),
}
#: The env layer: the base env, its scenarios and rendering, and the learning tasks' envs,
#: which wrap the stack; never the trainer, the experiments or the command line.
ALLOWED["envs"] = (
    "cropnav_gym.config",
    "cropnav_gym.errors",
    "cropnav_gym.fileio",
    "cropnav_gym.geo",
    "cropnav_gym.geometry",
    "cropnav_gym.readings",
    "cropnav_gym.seeds",
    "cropnav_gym.shipped",
    "cropnav_gym.sim",
    "cropnav_gym.streams",
    "cropnav_gym.sensors",
    "cropnav_gym.stack",
    "cropnav_gym.envs",
)
#: The learning layer (training): everything below it, never the experiments or the command line.
ALLOWED["rl"] = (
    *ALLOWED["envs"],
    "cropnav_gym.plotting",
    "cropnav_gym.rl",
    "cropnav_gym.version",
)
#: The layers above the learning layer and the experiments: the Ray backend (an optional
#: extra) may import everything but the command line, which sits on top of it.
_BELOW_CLI = (
    *ALLOWED["rl"],
    "cropnav_gym.datasets",
    "cropnav_gym.experiments",
    "cropnav_gym.loading",
    "cropnav_gym.oracle",
    "cropnav_gym.ray",
    "cropnav_gym.version",
    FACE,
)
ALLOWED["ray"] = _BELOW_CLI
#: The datasets sit beside the Ray backend, on the learning layer and the experiments: never
#: the command line above them, which dispatches to their command.
ALLOWED["datasets"] = tuple(module for module in _BELOW_CLI if module != "cropnav_gym.ray")

#: What the MPC's and the MHE's solvers share lives in the stack's solver home, which builds
#: on nothing else of the package: estimation and control meet there, not in each other.
ALLOWED["stack/solvers"] = ("cropnav_gym.stack.solvers",)

#: Layer -> the project modules (prefixes) its files must not import, though the layer around
#: them allows them.
FORBIDDEN = {"stack/estimation": ("cropnav_gym.stack.control",)}

#: Arrows against the order that remain, each named: (file, module). None now; one added here
#: must name its file and module, and the test below fails once it is gone.
KNOWN: set[tuple[str, str]] = set()


def _named(node: ast.AST) -> set[str]:
    """The dotted names one statement imports: ``import a.b`` names ``a.b``, ``from a import b``
    names ``a.b`` (a module, or a name defined in the module ``a``)."""
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        return {f"{node.module}.{alias.name}" for alias in node.names}
    return set()


def _module_name(path: Path, package: Path) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules_of(package: Path) -> set[str]:
    """The dotted names of every module of ``package``, its ``__init__`` files' packages too."""
    return {_module_name(path, package) for path in package.rglob("*.py")}


def _resolved(names: set[str], modules: set[str]) -> set[str]:
    """The modules of ``modules`` that ``names`` import: a name defined in a module is that
    module's (``cropnav_gym.load`` is the package face's); names outside the package are left
    out."""
    found = set()
    for name in names:
        while name not in modules and "." in name:
            name = name.rsplit(".", 1)[0]
        if name in modules:
            found.add(name)
    return found


MODULES = modules_of(PACKAGE)


def all_imports(path: Path) -> set[str]:
    """Every dotted name ``path`` imports, at module level or in a function."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names |= _named(node)
    return names


def module_level_imports(path: Path) -> set[str]:
    """The dotted names that importing ``path`` imports: its statements at module level (in
    ``if``/``try`` blocks too), less those under ``if TYPE_CHECKING:``, which do not run. A
    function's imports run when it is called, after every module has loaded."""
    names: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            names.update(_named(node))
            if isinstance(node, ast.If):
                if "TYPE_CHECKING" not in ast.unparse(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                for block in (node.body, node.orelse, node.finalbody):
                    visit(block)
                for handler in node.handlers:
                    visit(handler.body)

    visit(ast.parse(path.read_text()).body)
    return names


def imports(path: Path) -> set[str]:
    """Every module of the package that ``path`` imports, at module level or in a function."""
    return _resolved(all_imports(path), MODULES)


def import_graph(package: Path, read) -> dict[str, set[str]]:
    """Module -> the modules of ``package`` it imports, as ``read`` (a file -> the dotted names
    it imports) finds them."""
    modules = modules_of(package)
    return {
        _module_name(path, package): _resolved(read(path), modules)
        for path in sorted(package.rglob("*.py"))
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's strongly connected components of more than one module (or one that imports
    itself), each sorted: every import cycle lies within one (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        on_stack.add(module)
        for imported in sorted(graph[module]):
            if imported not in index:
                visit(imported)
                low[module] = min(low[module], low[imported])
            elif imported in on_stack:
                low[module] = min(low[module], index[imported])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == module:
                    break
            if len(component) > 1 or module in graph[module]:
                found.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return found


def _permitted(module: str, allowed: tuple[str, ...]) -> bool:
    if module == FACE:
        return FACE in allowed
    return module.startswith(tuple(name for name in allowed if name != FACE))


def test_each_layer_imports_only_what_lies_below_it():
    wrong = []
    for layer, allowed in ALLOWED.items():
        files = (
            [PACKAGE / layer] if layer.endswith(".py") else sorted((PACKAGE / layer).rglob("*.py"))
        )
        for path in files:
            relative = path.relative_to(PACKAGE).as_posix()
            for module in imports(path):
                if _permitted(module, allowed) or (relative, module) in KNOWN:
                    continue
                wrong.append(f"{relative} imports {module}")
    assert not wrong, "back-arrows: " + "; ".join(wrong)


def crossed_arrows(package: Path) -> list[str]:
    """The imports under ``package`` that :data:`FORBIDDEN` rules out."""
    wrong = []
    for layer, forbidden in FORBIDDEN.items():
        for path in sorted((package / layer).rglob("*.py")):
            relative = path.relative_to(package).as_posix()
            wrong += [f"{relative} imports {m}" for m in imports(path) if m.startswith(forbidden)]
    return wrong


def test_no_layer_imports_what_it_is_kept_apart_from():
    wrong = crossed_arrows(PACKAGE)
    assert not wrong, "crossed arrows: " + "; ".join(wrong)


def test_the_known_arrows_still_exist():
    # an arrow removed must leave KNOWN too, so that it cannot come back unnoticed
    for relative, module in KNOWN:
        assert module in imports(PACKAGE / relative), (relative, module)


def test_a_back_arrow_is_caught(tmp_path):
    # the check above sees an arrow like the one the stack once had (the simulator's LiDAR)
    module = tmp_path / "agent.py"
    module.write_text("from cropnav_gym.sensors.lidar import LidarSpec\n")
    (found,) = imports(module)
    assert found == "cropnav_gym.sensors.lidar"
    assert not _permitted(found, ALLOWED["stack"])
    # and one into the command line, written the way a module would write it
    module.write_text("from cropnav_gym import cli\nfrom cropnav_gym.cli.output import aligned\n")
    assert {name for name in imports(module) if _is_cli(name)} == {
        "cropnav_gym.cli",
        "cropnav_gym.cli.output",
    }


#: The command line, the top layer: nothing outside its package imports it.
CLI = "cropnav_gym.cli"


def _is_cli(module: str) -> bool:
    return module == CLI or module.startswith(CLI + ".")


def test_nothing_below_the_command_line_imports_it():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative.startswith("cli/"):
            continue
        wrong.extend(f"{relative} imports {module}" for module in imports(path) if _is_cli(module))
    assert not wrong, "back-arrows: " + "; ".join(wrong)


def test_the_commands_do_not_import_the_dispatch():
    # cropnav_gym/cli/__init__.py imports every command's module: a command importing the
    # package face would close a cycle; the commands share the package's other modules
    files = sorted((PACKAGE / "cli").glob("*.py"))
    assert len(files) > 2
    wrong = [
        path.name
        for path in files
        if path.name not in ("__init__.py", "__main__.py") and CLI in imports(path)
    ]
    assert not wrong, f"these import {CLI} itself: {wrong}"


def test_below_the_loader_nothing_imports_the_package_face(tmp_path):
    # the face imports the loader, which reaches training: training naming the version through
    # the face closed the cycle cropnav_gym -> loading -> rl.train -> rl.artifacts -> cropnav_gym
    module = tmp_path / "artifacts.py"
    module.write_text("import cropnav_gym\nfrom cropnav_gym import load, shipped\n")
    assert imports(module) == {FACE, "cropnav_gym.shipped"}
    assert not _permitted(FACE, ALLOWED["rl"]) and _permitted(FACE, ALLOWED["ray"])


def test_no_import_cycle_among_the_modules():
    # importing any module runs its module-level imports to the end: a cycle among them leaves
    # a module half-initialised for the next (a function's import runs later, when called)
    found = cycles(import_graph(PACKAGE, module_level_imports))
    assert not found, f"import cycles at module level: {found}"


def _layer(module: str) -> str:
    """A module's layer: the package face, or the package's top-level module or folder."""
    return ".".join(module.split(".")[:2])


def test_no_import_cycle_across_layers_even_through_a_function():
    # a function's import may break a cycle inside one layer (the experiments' drivers and
    # their oracles); across layers it would hide an arrow pointing back down the stack
    found = [
        component
        for component in cycles(import_graph(PACKAGE, all_imports))
        if len({_layer(module) for module in component}) > 1
    ]
    assert not found, f"import cycles across layers: {found}"


@pytest.mark.parametrize("read", [module_level_imports, all_imports])
def test_a_cycle_is_caught(tmp_path, read):
    package = tmp_path / "cropnav_gym"
    (package / "rl").mkdir(parents=True)
    (package / "__init__.py").write_text("from cropnav_gym.loading import load\n")
    (package / "loading.py").write_text("from cropnav_gym.rl.train import train\n")
    (package / "rl" / "__init__.py").write_text("")
    (package / "rl" / "train.py").write_text("from cropnav_gym.rl.artifacts import save\n")
    (package / "rl" / "artifacts.py").write_text(
        "from typing import TYPE_CHECKING\nimport cropnav_gym\n"
        "if TYPE_CHECKING:\n    from cropnav_gym.rl import train\n"
    )
    expected = ["cropnav_gym", "cropnav_gym.loading", "cropnav_gym.rl.artifacts"]
    assert cycles(import_graph(package, read)) == [[*expected, "cropnav_gym.rl.train"]]
    # the same through a function's import: only the graph of every import sees it
    (package / "loading.py").write_text("def load():\n    from cropnav_gym.rl.train import x\n")
    assert bool(cycles(import_graph(package, read))) == (read is all_imports)


def test_the_version_is_the_installed_distributions():
    import importlib.metadata
    import tomllib

    import cropnav_gym
    from cropnav_gym import version

    project = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["project"]
    assert project["name"] == version.DISTRIBUTION
    assert cropnav_gym.__version__ == importlib.metadata.version(project["name"])
    assert cropnav_gym.__version__ == project["version"]  # installed from this source tree


def test_a_source_tree_not_installed_says_its_version_is_unknown(monkeypatch):
    import importlib
    import importlib.metadata

    from cropnav_gym import version

    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    try:
        assert importlib.reload(version).__version__ == version.UNKNOWN == "0+unknown"
    finally:
        monkeypatch.undo()
        importlib.reload(version)
    assert version.__version__ != version.UNKNOWN


def test_an_arrow_between_estimation_and_control_is_caught(tmp_path):
    # the MHE's solver once took its QP and Newton step from the MPC's module
    estimation = tmp_path / "stack" / "estimation"
    estimation.mkdir(parents=True)
    module = estimation / "mhe_newton.py"
    module.write_text("from cropnav_gym.stack.control.mpc_sqp import MpcSqpCall\n")
    assert crossed_arrows(tmp_path) == [
        "stack/estimation/mhe_newton.py imports cropnav_gym.stack.control.mpc_sqp"
    ]
    module.write_text("from cropnav_gym.stack.solvers.qp import box_qp\n")
    assert crossed_arrows(tmp_path) == []
    # and the shared home may not lean on either
    for module_name in ("cropnav_gym.stack.control.mpc_sqp", "cropnav_gym.stack.estimation.mhe"):
        assert not _permitted(module_name, ALLOWED["stack/solvers"])
