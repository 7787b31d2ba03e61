"""Straight calls into chipmunk, through pymunk's cffi library, for the 100 Hz substep loop.

Each pymunk wrapper adds work this loop does not need (argument checks, a new ``Vec2d``, the
step's bookkeeping for callbacks that add or remove objects mid-step, which this project never
does), and the robot's substep loop makes five such calls per substep, 50 per env step: a
large share of the step's cost. :func:`handles` returns the raw chipmunk handles
when this pymunk release exposes them, and None otherwise, in which case the robot keeps to the
public API (the tests run both paths and require the same trajectory).
"""

from __future__ import annotations

from typing import Any

import pymunk

try:
    from pymunk._chipmunk import lib
except ImportError:  # pragma: no cover - a pymunk release that moved its cffi module
    lib = None

#: Set to False to force the public pymunk API (used by the tests).
ENABLED = True


def handles(space: pymunk.Space, *bodies: pymunk.Body) -> tuple[Any, ...] | None:
    """``(space, *bodies)`` as chipmunk pointers, or None when they cannot be used."""
    if not ENABLED or lib is None:
        return None
    try:
        return (space._space, *(body._body for body in bodies))
    except AttributeError:  # pragma: no cover
        return None
