"""Errors a user can fix, shared by the library and the ``cropnav`` command.

They live below both, so that the library raises them without importing the CLI; the CLI's
one handler prints them (and :class:`cropnav_gym.config.ConfigError`) in one line with exit
code 2.
"""

from __future__ import annotations

import argparse
import importlib


class UsageError(Exception):
    """A mistake the user can fix: a bad argument, an unwritable path, a missing extra."""


class RunFileError(UsageError):
    """No usable file to resume a training run from (every checkpoint damaged or foreign)."""


class MissingExtraError(UsageError, ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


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
