"""Atomic file writes: a reader sees the old file or the new one, never half of one."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def write_atomic(path: str | os.PathLike[str], write: Callable[[str], object]) -> Path:
    """Run ``write(temp_name)`` on a temporary file beside ``path``, then move it into place.

    Parent folders are created. The temporary file is removed if ``write`` fails, and the
    result gets the permissions of an ordinary new file (mkstemp's 0600 is not what a user
    expects of a plot or a table).

    The new contents reach the disk before the rename, and the rename before this returns:
    without the first ``fsync`` a power cut can leave the renamed file empty or cut short,
    the very damage a training run's resume would otherwise meet in its checkpoints.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(handle)
    try:
        write(temp_name)
        os.chmod(temp_name, 0o666 & ~_umask())
        _fsync(temp_name)
        os.replace(temp_name, path)
    except BaseException:
        Path(temp_name).unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)
    return path


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """``text`` written to ``path``, atomically."""
    return write_atomic(path, lambda name: Path(name).write_text(text))


def write_json_atomic(path: str | os.PathLike[str], data: Any, indent: int = 1) -> Path:
    """``data`` as strict JSON (NaN or infinity raise ValueError), atomically."""
    return write_text_atomic(path, json.dumps(data, indent=indent, allow_nan=False) + "\n")


def _fsync(name: str) -> None:
    with open(name, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable; folders cannot be opened for this on Windows."""
    if os.name != "posix":
        return
    handle = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def folder_problem(folder: str | os.PathLike[str]) -> str | None:
    """Why files cannot be written in ``folder``, which is created if missing; None if they can.

    Checked before a long run, so that its results are not lost at the end: the folder (or a
    parent) is a file, the folder it would be made in or the folder itself is not writable
    (``os.access``), it cannot be created, or a probe file cannot be made in it (a read-only
    file system, a full disk).
    """
    folder = Path(folder)
    try:
        existing = next(p for p in (folder, *folder.parents) if p.exists() or p.is_symlink())
        if not existing.is_dir():
            return "it or a parent is not a folder"
        if not os.access(existing, os.W_OK | os.X_OK):
            return f"{str(existing)!r} is read-only" if existing != folder else "it is read-only"
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        return "it or a parent is not a folder"
    except OSError as error:
        return f"it cannot be created: {error.strerror or error}"
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        return f"a file cannot be written there: {error.strerror or error}"
    return None


def file_problem(path: str | os.PathLike[str]) -> str | None:
    """Why :func:`write_atomic` cannot write ``path`` (see :func:`folder_problem`); None if it
    can. The probe is a temporary file named as ``write_atomic`` names its own, so that a name
    too long for the file system is found too."""
    path = Path(path)
    try:
        if path.is_dir():
            return "it is a folder"
        if path.exists() and not path.is_file():
            return "it is not a regular file"
    except OSError as error:
        return error.strerror or str(error)
    problem = folder_problem(path.parent)
    if problem is not None:
        return f"its folder {str(path.parent)!r}: {problem}"
    try:
        handle, temp_name = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"
        )
    except OSError as error:
        return f"it cannot be written: {error.strerror or error}"
    os.close(handle)
    os.unlink(temp_name)
    return None
