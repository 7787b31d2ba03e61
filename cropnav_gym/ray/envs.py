"""CropNav's envs where Ray makes them: in worker processes that never ran ``import cropnav_gym``.

RLlib builds its envs in env-runner actors. An id registered by ``import cropnav_gym`` in the
driver is unknown there (``NameNotFound``, shown on the driver only as an ``IndexError`` in
``get_spaces``), so either the creator imports the package itself (:func:`env_creator`,
registered under :data:`ENV_NAME` by :func:`register_envs`) or every worker does at start-up
(:data:`WORKER_SETUP_HOOK`, the ``runtime_env`` that :func:`runtime_env` returns).

RLlib has no default encoder for a Dict observation (nor for the 2-D ``imu``), and the ranges
of CropNav-v0's keys span five orders of magnitude (LiDAR 0–10 m, GNSS east/north ±10 km);
:class:`ScaledFlatObservation` flattens the Dict and maps each element's declared range onto
[-1, 1], so one MLP encoder takes it and no running normaliser is needed.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

#: The name :func:`register_envs` gives :func:`env_creator` in Ray's registry.
ENV_NAME = "cropnav"
#: The ``runtime_env`` hook that registers every CropNav id in each worker at start-up.
WORKER_SETUP_HOOK = "cropnav_gym.ray.envs.setup_worker"


def setup_worker() -> None:
    """Register every CropNav id in this process (``worker_process_setup_hook``)."""
    import cropnav_gym  # noqa: F401  (registration is the import's side effect)


def runtime_env(ship_package: bool = False) -> dict[str, Any]:
    """The ``runtime_env`` for ``ray.init`` under which plain ids (``"CropNav-RowFollow-v0"``)
    work in every worker, RLlib's env runners included.

    ``ship_package`` also uploads this process's ``cropnav_gym`` package (its code and its
    package data: the scenarios, the stack's configs, the recipes) to the cluster as a
    ``py_modules`` entry, which every worker imports instead of an installed copy: nodes then
    need only the dependencies (the same pins), not the project. The package is zipped from
    where it is imported here, so uncommitted edits travel too. Ray uploads a local folder
    only at ``ray.init`` (the job's ``runtime_env``), not for one task or actor.
    """
    env: dict[str, Any] = {"worker_process_setup_hook": WORKER_SETUP_HOOK}
    if ship_package:
        env["py_modules"] = [str(_staged_package())]
    return env


def start_ray(num_cpus: int | None, address: str | None, ship_package: bool) -> bool:
    """Start Ray under :func:`runtime_env` (here with ``num_cpus``, or joining the cluster at
    ``address``) unless it is up in this process already; whether this call started it, for
    the caller to shut it down.

    Raises:
        ConfigError: ``ship_package`` on a Ray that is already up (a package is uploaded only
            at ``ray.init``).
    """
    import ray

    from cropnav_gym.config import ConfigError

    if ray.is_initialized():
        if ship_package:
            raise ConfigError(
                "ship_package: Ray is already up with its own runtime_env (a package is "
                "uploaded only at ray.init): start it with runtime_env=cropnav_gym.ray.envs."
                "runtime_env(ship_package=True) instead"
            )
        return False
    env = runtime_env(ship_package)
    if address is None:
        ray.init(num_cpus=num_cpus, runtime_env=env, log_to_driver=False)
    else:
        ray.init(address=address, runtime_env=env, log_to_driver=False)
    return True


def _staged_package() -> Path:
    """This package with its package data (:func:`~cropnav_gym.shipped.self_contained_copy`)
    in a temporary folder that lives as long as this process; Ray zips it at ``ray.init``."""
    global _STAGED
    if _STAGED is None:
        from cropnav_gym.shipped import self_contained_copy

        folder = tempfile.TemporaryDirectory(prefix="cropnav_gym_ship_")
        _STAGED = (folder, self_contained_copy(folder.name))
    return _STAGED[1]


_STAGED: tuple[tempfile.TemporaryDirectory[str], Path] | None = None


class ScaledFlatObservation(gym.ObservationWrapper):
    """A Dict (or any composite) observation as one float32 vector in about [-1, 1].

    Each element ``x`` of the flattened observation (Gymnasium's ``flatten``: the Dict's keys
    in order, each key's array row-major) becomes ``(x - centre) / half_range`` of its declared
    bounds. An element whose bounds are equal is only centred. A reading outside its declared
    range stays outside [-1, 1] by as much: nothing is clipped. GNSS east/north, declared over
    ±10 km, thus moves by 1e-4 per metre; a policy that needs positions within a field wants
    the RowFollow-style tasks or a normaliser on top.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        flat = gym.spaces.flatten_space(env.observation_space)
        if not isinstance(flat, gym.spaces.Box):
            raise TypeError(f"cannot flatten {env.observation_space} into a Box")
        low = flat.low.astype(np.float64)
        high = flat.high.astype(np.float64)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError("ScaledFlatObservation needs finite bounds on every element")
        self._centre = (low + high) / 2.0
        half = (high - low) / 2.0
        self._half = np.where(half > 0.0, half, 1.0)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, flat.shape, np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        flat = gym.spaces.flatten(self.env.observation_space, observation)
        return ((np.asarray(flat, np.float64) - self._centre) / self._half).astype(np.float32)


def make_env(env_id: str, scaled: bool = True, **env_kwargs: Any) -> gym.Env:
    """``gym.make(env_id, **env_kwargs)``, with :class:`ScaledFlatObservation` around a Dict
    observation when ``scaled`` (a Box observation is already one vector and stays as it is)."""
    setup_worker()
    env = gym.make(env_id, **env_kwargs)
    if scaled and isinstance(env.observation_space, gym.spaces.Dict):
        env = ScaledFlatObservation(env)
    return env


def env_creator(config: Mapping[str, Any]) -> gym.Env:
    """RLlib's env creator: ``config`` (``PPOConfig().environment(ENV_NAME, env_config=...)``)
    holds ``env_id``, optionally ``scaled`` (default True), and the env's own keywords.

    RLlib's ``EnvContext`` also carries the worker and vector indices as attributes, not keys,
    so the whole mapping minus ``env_id`` and ``scaled`` goes to ``gym.make``.
    """
    options = dict(config)
    if "env_id" not in options:
        raise KeyError(f"env_config needs 'env_id' (a CropNav id), got keys {sorted(options)}")
    env_id = options.pop("env_id")
    scaled = bool(options.pop("scaled", True))
    return make_env(env_id, scaled, **options)


def register_envs(name: str = ENV_NAME) -> str:
    """Register :func:`env_creator` with Ray Tune under ``name`` (returned, for
    ``PPOConfig().environment(name, env_config={"env_id": ...})``)."""
    from ray.tune.registry import register_env

    register_env(name, env_creator)
    return name
