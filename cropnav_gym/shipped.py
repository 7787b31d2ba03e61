"""The repository's configuration files, found from a source checkout and from a wheel.

The scenarios (``envs/*.yaml``), the stack's configs (``agents/cropnav.yaml``,
``agents/rules/*.yaml``), the training recipes (``training/*.yaml``) and the reference results
of ``cropnav evaluate`` (``references/*.json``) have one home: the repository's top level,
where the docs name them. A wheel carries those folders as package data,
inside the package as ``cropnav_gym/_data/<folder>`` (pyproject.toml's ``package-dir``), so an
installed copy finds the same files without a checkout. The trained agents (``agents/*/``,
up to 18 MB each) are not package data: they come with the repository.

A repo-relative path such as ``envs/gappy_stand.yaml`` is therefore an alias that works from any
working directory: :func:`resolve` reads it relative to the working directory first, and only
when nothing is there, in the shipped copy.
"""

from __future__ import annotations

import shutil
from pathlib import Path, PurePosixPath

#: The top-level folders shipped in the wheel, with the files of each that it carries, as
#: pyproject.toml maps them; tests/test_shipped.py checks the two agree.
DATA = {
    "envs": ("*.yaml", "*.csv", "*.geojson"),  # the example field's map and mission too
    "agents": ("*.yaml",),
    "agents/rules": ("*.yaml",),
    "training": ("*.yaml",),
    "references": ("*.json",),  # cropnav evaluate's reference results
}
FOLDERS = tuple(DATA)

_PACKAGE = Path(__file__).resolve().parent
#: In a wheel: the shipped copies. In a source checkout (a pyproject.toml beside the package,
#: never site-packages, whose other folders are not ours): the repository's root.
_ROOTS = (_PACKAGE / "_data",) + (
    (_PACKAGE.parent,) if (_PACKAGE.parent / "pyproject.toml").is_file() else ()
)


def folder(name: str) -> Path:
    """The shipped folder ``name`` (one of :data:`FOLDERS`): the installed copy in a wheel, the
    repository's in a source checkout.

    Raises:
        ValueError: ``name`` is not a shipped folder.
    """
    if name not in FOLDERS:
        raise ValueError(f"shipped folder: unknown {name!r}; known: {', '.join(FOLDERS)}")
    for root in _ROOTS:
        if (root / name).is_dir():
            return root / name
    return _ROOTS[0] / name


def resolve(path: str | Path) -> Path:
    """``path`` if it exists relative to the working directory; else, for a file in a shipped
    folder (``envs/gappy_stand.yaml``), its shipped copy when there is one; else ``path``
    unchanged, for the caller to report as missing."""
    path = Path(path)
    if path.exists() or path.is_absolute() or not str(path):
        return path
    parent = PurePosixPath(path.parent.as_posix())
    if str(parent) in FOLDERS:
        shipped = folder(str(parent)) / path.name
        if shipped.is_file():
            return shipped
    return path


def scenario_file(name: str) -> Path | None:
    """The shipped scenario called ``name`` (``gappy_stand`` -> ``envs/gappy_stand.yaml``), or
    None when there is none."""
    if not name or Path(name).name != name:
        return None
    stem = name.removesuffix(".yaml").removesuffix(".yml")
    for suffix in (".yaml", ".yml"):
        candidate = folder("envs") / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def scenario_names() -> list[str]:
    """The names of the shipped scenarios (``envs/*.yaml``), sorted."""
    return sorted(path.stem for path in folder("envs").glob("*.y*ml"))


def self_contained_copy(destination: str | Path) -> Path:
    """A copy of this package at ``destination/cropnav_gym`` that carries its package data as
    a wheel does (``_data/<folder>``, the files of :data:`DATA`), without compiled caches:
    what can be shipped on its own, e.g. to Ray's workers. From a wheel that is the installed
    package as it is; from a source checkout the data come from the repository's folders.

    Raises:
        FileExistsError: ``destination/cropnav_gym`` exists.
    """
    copy = Path(destination) / _PACKAGE.name
    shutil.copytree(_PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name, patterns in DATA.items():
        target = copy / "_data" / name
        target.mkdir(parents=True, exist_ok=True)
        for pattern in patterns:
            for path in folder(name).glob(pattern):
                shutil.copy2(path, target / path.name)
    return copy
