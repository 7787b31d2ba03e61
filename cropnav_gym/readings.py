"""The layout of sensor readings shared by the sensors, the env and the stack.

An observation is the wire format between the robot's drivers (here the simulated sensors) and
whoever reads them (the stack, the learned agents' features), so its layout is defined once,
below all of them. Nothing here imports the project, so that the stack, which must run on a
real robot without the simulator, may read it as well as the sensors that produce it.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["GNSS_POSITION", "GNSS_SIZE", "GnssField"]


class GnssField(IntEnum):
    """Where each field of a ``gnss`` observation lies: ``obs["gnss"][GnssField.FIX]``.

    The member names, lower-cased, are the fields' names (``east``, ``north``, ``std``,
    ``fix``, ``age``), in the observation's order.
    """

    EAST = 0  # [m] reported position, world x
    NORTH = 1  # [m] reported position, world y
    STD = 2  # [m] reported per-axis standard deviation
    FIX = 3  # [-] fix quality: 0 none, 1 single, 2 float, 3 RTK
    AGE = 4  # [s] since the newest solution


#: The length of a ``gnss`` observation.
GNSS_SIZE = len(GnssField)
#: The reported position (east, north) [m]: ``obs["gnss"][GNSS_POSITION]``.
GNSS_POSITION = slice(GnssField.EAST, GnssField.NORTH + 1)
