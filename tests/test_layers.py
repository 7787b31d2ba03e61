"""The layers point one way: shared geometry and config below the simulator and the sensors,
the stack on geometry and config alone (it takes the LiDAR's beam geometry,
``cropnav_gym.geometry.LidarGeometry``, not the simulator's sensor spec), the learning tasks'
table below registration, the learning layer below the experiments and the command line, and
the MHE apart from the MPC (what their solvers share lives in ``cropnav_gym.stack.solvers``)."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cropnav_gym"

#: Layer -> the project modules (prefixes) its files may import.
ALLOWED = {
    "geometry.py": ("cropnav_gym.config",),
    # the layout of the readings, which the sensors produce and the stack reads
    "readings.py": (),
    # the random streams' registry and keying, below every layer that draws
    "streams.py": (),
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
    # the learning tasks' table, read by registration: entry points are strings, not imports
    "envs/tasks.py": (),
    "envs/registration.py": ("cropnav_gym.envs",),
    # the learning layer: everything below it, never the experiments or the command line
    "rl": (
        "cropnav_gym.config",
        "cropnav_gym.errors",
        "cropnav_gym.fileio",
        "cropnav_gym.geometry",
        "cropnav_gym.plotting",
        "cropnav_gym.readings",
        "cropnav_gym.seeds",
        "cropnav_gym.shipped",
        "cropnav_gym.sim",
        "cropnav_gym.streams",
        "cropnav_gym.sensors",
        "cropnav_gym.stack",
        "cropnav_gym.envs",
        "cropnav_gym.rl",
    ),
}
#: The layers above the learning layer and the experiments: the Ray backend (an optional
#: extra) may import everything but the command line, which sits on top of it.
_BELOW_CLI = (
    *ALLOWED["rl"],
    "cropnav_gym.datasets",
    "cropnav_gym.experiments",
    "cropnav_gym.loading",
    "cropnav_gym.oracle",
    "cropnav_gym.ray",
)
ALLOWED["ray"] = _BELOW_CLI
#: What the MPC's and the MHE's solvers share lives in the stack's solver home, which builds
#: on nothing else of the package: estimation and control meet there, not in each other.
ALLOWED["stack/solvers"] = ("cropnav_gym.stack.solvers",)

#: Layer -> the project modules (prefixes) its files must not import, though the layer around
#: them allows them.
FORBIDDEN = {"stack/estimation": ("cropnav_gym.stack.control",)}

#: Arrows against the order that remain, each named: (file, module). None now; one added here
#: must name its file and module, and the test below fails once it is gone.
KNOWN: set[tuple[str, str]] = set()


def imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module == "cropnav_gym":
            # ``from cropnav_gym import shipped`` imports the module cropnav_gym.shipped
            names.update(f"cropnav_gym.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    # ``import cropnav_gym`` (its version) is the package itself, which every layer sits in
    return {name for name in names if name.startswith("cropnav_gym.")}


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
    assert not found.startswith(ALLOWED["stack"])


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
        assert not module_name.startswith(ALLOWED["stack/solvers"])
