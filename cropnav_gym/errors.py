"""Errors a user can fix, shared by the library and the ``cropnav`` command.

They live below both, so that the library raises them without importing the CLI; the CLI's
one handler prints them (and :class:`cropnav_gym.config.ConfigError`) in one line with exit
code 2.
"""

from __future__ import annotations

import argparse
import codecs
import importlib
import reprlib
import stat
from pathlib import Path
from typing import Any

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60
_short.maxlist = _short.maxtuple = 6
_short.maxdict = 4


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to a line, for messages about values of any size."""
    return _short.repr(value)


class UsageError(Exception):
    """A mistake the user can fix: a bad argument, an unwritable path, a missing extra."""


class RunFileError(UsageError):
    """No usable file to resume a training run from (every checkpoint damaged or foreign)."""


class MissingExtraError(UsageError, ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


class UnreadableFileError(ValueError):
    """A file a user named cannot be read as text; the message says why, without the path
    (the caller puts the path and the config key in front)."""


#: Byte-order marks of the Unicode encodings other than UTF-8, longest first (UTF-32's little
#: endian mark begins with UTF-16's).
_OTHER_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)


def read_user_text(path: str | Path, max_bytes: int) -> str:
    """The text of a file a user named: UTF-8 (a byte-order mark allowed), at most
    ``max_bytes`` long, so that a huge or endless file is refused before it is read.

    Raises:
        UnreadableFileError: the file is missing, a directory or not a regular file, cannot
            be read, is larger than ``max_bytes``, is not UTF-8 (a UTF-16 or UTF-32 file is
            named as such) or holds NUL characters (a binary file).
    """
    path = Path(path)
    try:
        info = path.stat()
    except OSError as error:
        raise UnreadableFileError(f"cannot read it: {error.strerror or error}") from None
    except ValueError:  # os.stat's "embedded null byte"
        raise UnreadableFileError("cannot read it: its path holds a NUL character") from None
    if stat.S_ISDIR(info.st_mode):
        raise UnreadableFileError("cannot read it: it is a directory, not a file")
    if not stat.S_ISREG(info.st_mode):  # a pipe or a device: reading it may never end
        raise UnreadableFileError("cannot read it: not a regular file")
    if info.st_size > max_bytes:
        raise UnreadableFileError(
            f"the file is {info.st_size:,} bytes, more than the {max_bytes:,} read"
        )
    try:
        with path.open("rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as error:
        raise UnreadableFileError(f"cannot read it: {error.strerror or error}") from None
    if len(data) > max_bytes:  # grown since it was measured
        raise UnreadableFileError(f"the file is more than the {max_bytes:,} bytes read")
    for bom, name in _OTHER_BOMS:
        if data.startswith(bom):
            raise UnreadableFileError(
                f"not UTF-8 text: {name} (its byte-order mark says): save it as UTF-8"
            )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise UnreadableFileError(
            f"not UTF-8 text ({error.reason} at byte {error.start}, line {line}): save it as UTF-8"
        ) from None
    nul = text.find("\0")
    if nul >= 0:
        raise UnreadableFileError(
            f"holds a NUL character (character {nul}): a binary file, not text"
        )
    return text


#: The optional dependencies that only pictures need, by module, and the extra of each: the env
#: steps, and the stack drives, without any of them (tests/test_extras.py).
EXTRAS = {"matplotlib": "plot", "pygame": "render", "imageio_ffmpeg": "video"}


def require_extra(module: str, purpose: str) -> None:
    """Import ``module`` (a key of :data:`EXTRAS`), or say which extra ``purpose`` needs.

    Raises:
        MissingExtraError: ``module`` is not installed.
    """
    try:
        importlib.import_module(module)
    except ImportError:
        extra = EXTRAS[module]
        raise MissingExtraError(
            f"{module} is not installed (needed for {purpose}); the {extra!r} extra brings it: "
            f"pip install 'cropnav-gym[{extra}]' (in a checkout: "
            f'pip install -c constraints.txt -e ".[{extra}]"; bash scripts/main.sh and '
            "bash scripts/test.sh install it)"
        ) from None


def integer(text: str) -> int:
    """An integer command-line argument, or argparse's error naming what was given."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """A positive integer command-line argument."""
    value = integer(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def non_negative_int(text: str) -> int:
    """A non-negative integer command-line argument."""
    value = integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}")
    return value
