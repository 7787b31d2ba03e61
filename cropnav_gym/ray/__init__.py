"""Ray as a backend (the ``ray`` extra): CropNav's envs in RLlib's env runners and the
experiment runner's tasks as Ray tasks.

- :mod:`cropnav_gym.ray.envs`: :func:`~cropnav_gym.ray.envs.env_creator` and
  :func:`~cropnav_gym.ray.envs.register_envs` (every id in every Ray worker, which a bare
  ``import cropnav_gym`` on the driver does not reach), and
  :class:`~cropnav_gym.ray.envs.ScaledFlatObservation` for the Dict envs.
- :mod:`cropnav_gym.ray.experiments`: ``cropnav experiment ... --engine ray``.

Nothing here is imported by ``import cropnav_gym``: ray is an optional dependency.
"""
