"""Finds Minari and its local root: imports Minari (naming the extra to install without it),
locates and checks the folder it keeps its datasets in, points Minari at another folder and
lists the ids it reads there."""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cropnav_gym.errors import UsageError
from cropnav_gym.fileio import folder_problem

#: The namespace of every dataset this project writes.
NAMESPACE = "cropnav"
#: The command that installs Minari, from the repository root.
DATASETS_INSTALL = 'pip install -c constraints.txt -e ".[datasets]"'


def require_minari() -> Any:
    """The ``minari`` module; without it, a UsageError that names the extra to install."""
    try:
        import minari
    except ImportError:
        raise UsageError(
            f"datasets need minari, which is not installed: run {DATASETS_INSTALL} from the "
            "repository root (bash scripts/test.sh's .venv has it)"
        ) from None
    return minari


def datasets_root() -> Path:
    """Minari's local datasets folder: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    configured = os.environ.get("MINARI_DATASETS_PATH")
    if configured is not None and not configured.strip():
        raise UsageError("MINARI_DATASETS_PATH is set but empty: unset it or name a folder")
    return Path(configured) if configured else Path.home() / ".minari" / "datasets"


def _root_named(root: Path) -> str:
    where = "MINARI_DATASETS_PATH" if os.environ.get("MINARI_DATASETS_PATH") else "Minari's root"
    return f"{where} {str(root)!r}"


def check_root(root: Path, *, write: bool) -> None:
    """The Minari root is a folder (and, to ``write``, one this process can write in)."""
    if root.exists() and not root.is_dir():
        raise UsageError(f"{_root_named(root)} is not a folder")
    if write:
        problem = folder_problem(root)
        if problem is not None:
            raise UsageError(f"cannot write datasets to {_root_named(root)}: {problem}")
    elif any(parent.exists() and not parent.is_dir() for parent in root.parents):
        raise UsageError(f"{_root_named(root)}: a parent is not a folder")


@contextlib.contextmanager
def minari_root(root: Path) -> Iterator[None]:
    """``MINARI_DATASETS_PATH`` set to ``root`` inside the block (Minari reads it at each call)."""
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def listed_ids(root: Path, prefix: str | None) -> set[str]:
    """The ids of the datasets in ``root`` that Minari can read (its warnings about the others
    are left out: :func:`~cropnav_gym.datasets.checks.local_datasets` reports those itself)."""
    with minari_root(root), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Misconfigured dataset")
        return set(require_minari().list_local_datasets(prefix=prefix))
