"""Where a command's files go and whether they can be written, checked before any long run;
OS errors on writing as one-line CLI errors; the aligned tables the commands print.

Without ``--out``, output names carry the env id, the driver and the seed, so that runs with
different ones sit side by side; ``--out DIR/`` (a trailing slash, or an existing folder) puts
those names inside ``DIR``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cropnav_gym.errors import UsageError
from cropnav_gym.fileio import file_problem, folder_problem, write_json_atomic


def output_base(out: str | None, default_name: str) -> Path:
    """Where a command's files go, without their suffix.

    No ``out``: ``results/<default_name>``. A trailing slash or an existing folder: the folder
    holds ``<default_name>``. Otherwise ``out`` itself, less a ``.png``/``.json`` suffix, so
    that ``--out run.png`` means ``run``.
    """
    if out is None:
        return Path("results") / default_name
    separators = (os.sep, os.altsep) if os.altsep else (os.sep,)
    path = Path(out)
    if out.endswith(separators) or path.is_dir() or path.name in ("", ".", ".."):
        return path / default_name
    return path.with_suffix("") if path.suffix.lower() in (".png", ".json") else path


def run_name(args: argparse.Namespace) -> str:
    """``<env id>_<driver>_seed<seed>``: what a run's default file names carry."""
    return f"{args.env_id}_{args.driver}_seed{args.seed}"


def check_writable(folder: Path, *files: str | Path) -> None:
    """Create ``folder`` and prove a file can be written there, before any long run; each of
    ``files`` (relative to ``folder``: ``figures/``, ``video.mp4``) must be writable too, a
    name ending in a slash as a folder.

    Raises:
        UsageError: naming the folder or file that cannot be written, and why.
    """
    problem = folder_problem(folder)
    if problem is not None:
        raise UsageError(f"cannot write to {str(folder)!r}: {problem}")
    for name in files:
        path = folder / name
        is_folder = str(name).endswith("/")
        problem = folder_problem(path) if is_folder else file_problem(path)
        if problem is not None:
            raise UsageError(f"cannot write {str(path)!r}: {problem}")


@contextmanager
def writing(path: Path) -> Iterator[None]:
    """The block writes ``path``: an :class:`OSError` in it becomes the one-line
    :class:`UsageError` ``cannot write 'PATH': why``."""
    try:
        yield
    except OSError as error:
        raise UsageError(f"cannot write {str(path)!r}: {error.strerror or error}") from None


def write_json(path: Path, data: dict[str, Any]) -> None:
    """:func:`cropnav_gym.fileio.write_json_atomic`, with OS errors as one-line CLI errors."""
    with writing(path):
        write_json_atomic(path, data, indent=2)


def aligned(rows: Sequence[tuple[str, str]]) -> str:
    """``(name, value)`` rows as two columns, the values aligned, one row a line."""
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
