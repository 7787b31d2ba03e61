"""Whether an optional dependency is installed, asked before a command that needs it starts."""

from __future__ import annotations

import importlib.util


def installed(module: str) -> bool:
    """``module`` can be imported (it is found; it is not imported here)."""
    return importlib.util.find_spec(module) is not None
