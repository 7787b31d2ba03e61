"""cropnav-gym: a Gymnasium benchmark for under-canopy row-crop navigation.

Importing the package registers the environment ids with Gymnasium: the benchmark's
(``CropNav-v0``, ``CropNav-Serpentine-v0``, ``CropNav-LongPath-v0``, ``CropNav-RandomField-v0``)
and the learning tasks around the CropNav stack (``CropNav-Supervisor-v0`` and ``-v1``,
``CropNav-RowFollow-v0``, ``CropNav-Assist-v0``).

:func:`load` turns an agent's files (a trained agent's folder, the stack's YAML config) into the
agent and the env it runs on (:mod:`cropnav_gym.loading`).
"""

from cropnav_gym.envs.registration import ENV_IDS, register_envs
from cropnav_gym.loading import load
from cropnav_gym.version import __version__

register_envs()

__all__ = ["ENV_IDS", "__version__", "load", "register_envs"]
