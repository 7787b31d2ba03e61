"""Every dependency of the ``dev`` and ``rl`` extras is installed, at a version the extra allows,
and imports: the suite runs in a venv with both (scripts/test.sh), so a broken install fails
here instead of turning the tests that need a package into skips.

The extras are read from pyproject.toml, the extras they name (``cropnav-gym[plot]``,
``minari[create,hdf5]``) followed through the installed packages' own metadata.
``CROPNAV_TEST_EXTRAS`` names other extras to check (scripts/test.sh sets it to ``ray`` in the
Ray venv, where the Ray tests would otherwise skip on a broken Ray).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import os
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
EXTRAS = tuple(os.environ.get("CROPNAV_TEST_EXTRAS", "dev,rl").split(","))
#: What each extra must bring through the extras it names: dev's cropnav-gym[datasets] and its
#: minari[create,hdf5], rl's cropnav-gym[plot], ray's ray[rllib].
FOLLOWED = {"dev": {"minari", "jax", "h5py"}, "rl": {"matplotlib"}, "ray": {"pandas"}}
#: Modules whose import changes the process for the tests after it: found, not imported here
#: (rl_zoo3 patches Gymnasium's TimeLimit; tests/rl/test_zoo.py runs it in subprocesses).
NOT_IMPORTED = {"rl_zoo3"}


def project_requirements(extras: tuple[str, ...]) -> list[Requirement]:
    """The requirements of the project's ``extras``, its own extras that they name expanded."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    optional = project["optional-dependencies"]
    found: list[Requirement] = []
    todo, seen = list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for spec in optional[extra]:
            requirement = Requirement(spec)
            if requirement.name == project["name"]:
                todo.extend(requirement.extras)
            else:
                found.append(requirement)
    return found


def with_their_extras(requirements: list[Requirement]) -> list[Requirement]:
    """``requirements`` and, for each that names extras, what the installed distribution
    requires under them (``minari[create]`` brings jax)."""
    found = list(requirements)
    for requirement in requirements:
        try:
            specs = importlib.metadata.requires(requirement.name) or []
        except importlib.metadata.PackageNotFoundError:
            continue  # the test names it as not installed
        for extra in requirement.extras:
            for spec in specs:
                nested = Requirement(spec)
                if nested.marker is not None and nested.marker.evaluate({"extra": extra}):
                    nested.marker = None
                    found.append(nested)
    return found


def import_name(distribution: str) -> str:
    """The module a distribution installs, from the installed packages' metadata: the one of
    its name (``rl-zoo3``: ``rl_zoo3``, ``box2d``: ``Box2D``), else its one public module
    (``pyyaml``: ``yaml``)."""
    name = canonicalize_name(distribution).replace("-", "_")
    modules = sorted(
        module
        for module, distributions in importlib.metadata.packages_distributions().items()
        if any(canonicalize_name(d) == canonicalize_name(distribution) for d in distributions)
    )
    for module in modules:
        if module.lower() == name:
            return module
    public = [module for module in modules if not module.startswith("_")]
    return public[0] if len(public) == 1 else name


def test_every_dependency_of_the_extras_is_installed_and_imports() -> None:
    requirements = with_their_extras(project_requirements(EXTRAS))
    names = {requirement.name for requirement in requirements}
    for extra in EXTRAS:  # the extras they name are followed
        assert FOLLOWED.get(extra, set()) <= names, extra
    broken = []
    for requirement in requirements:
        try:
            version = importlib.metadata.version(requirement.name)
        except importlib.metadata.PackageNotFoundError:
            broken.append(f"{requirement}: not installed")
            continue
        if not requirement.specifier.contains(version, prereleases=True):
            broken.append(f"{requirement}: {version} is installed")
        module = import_name(requirement.name)
        try:
            if module in NOT_IMPORTED:
                if importlib.util.find_spec(module) is None:
                    broken.append(f"{requirement}: no module {module}")
            else:
                importlib.import_module(module)
        except Exception as error:  # a broken install fails in any way
            broken.append(f"{requirement}: import {module}: {type(error).__name__}: {error}")
    extras = ",".join(EXTRAS)
    assert not broken, f"reinstall with pip install -e '.[{extras}]':\n" + "\n".join(broken)
