"""A user's own policy as a driver: ``module:factory`` or ``path/to/file.py:factory``.

The factory is called with no arguments and returns an object with ``predict(observation)``,
which returns the action (or stable-baselines3's ``(action, state)`` pair), and optionally
``reset(info)``, called with the env's reset ``info`` at the start of every episode. A module is
imported from the working directory (put first on ``sys.path``) or from wherever Python finds it;
a file is loaded from its path. Every worker process loads the policy itself, so the spec is a
string that travels with the task (:data:`~cropnav_gym.experiments.drivers.POLICY_PREFIX`).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from cropnav_gym.experiments.drivers import PolicyDriver

#: What a policy spec looks like, for messages.
SPEC_FORM = "module:factory or path/to/file.py:factory"


def is_policy_spec(text: str) -> bool:
    """Whether ``text`` has the form of a policy spec: a module name or a ``.py`` file, a colon,
    an identifier."""
    target, colon, name = text.rpartition(":")
    if not colon or not target or not name.isidentifier():
        return False
    if _is_file(target):
        return True
    return all(part.isidentifier() for part in target.split("."))


def _is_file(target: str) -> bool:
    return target.endswith(".py") or "/" in target or os.sep in target


def absolute_spec(spec: str) -> str:
    """``spec`` with a file's path made absolute, so that a worker in another directory finds it."""
    target, _, name = spec.rpartition(":")
    return f"{Path(target).resolve()}:{name}" if _is_file(target) else spec


def policy_module(spec: str) -> ModuleType:
    """The module of a policy spec, imported (a file: loaded from its path).

    Raises:
        ValueError: the spec is malformed, or its module or file cannot be found.
    """
    if not is_policy_spec(spec):
        raise ValueError(f"policy: expected {SPEC_FORM}, got {spec!r}")
    target, _, _ = spec.rpartition(":")
    if _is_file(target):
        path = Path(target).resolve()
        if not path.is_file():
            raise ValueError(f"policy: no file {target}")
        # one module per file: the same name in every process, never a clash with another
        name = "cropnav_user_policy_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
        if name in sys.modules:
            return sys.modules[name]
        loader_spec = importlib.util.spec_from_file_location(name, path)
        if loader_spec is None or loader_spec.loader is None:
            raise ValueError(f"policy: {target} is not a Python file")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module
        loader_spec.loader.exec_module(module)
        return module
    cwd = os.getcwd()
    if cwd not in sys.path:  # the `cropnav` script's path starts at its own folder, not here
        sys.path.insert(0, cwd)
    try:
        return importlib.import_module(target)
    except ModuleNotFoundError as error:
        if error.name is not None and target.startswith(error.name):
            raise ValueError(
                f"policy: no module {target!r} in the working directory or on the Python path"
            ) from None
        raise


def load_policy(spec: str) -> Any:
    """The policy a spec names: its factory called, checked for ``predict``.

    Raises:
        ValueError: the factory is missing or not callable, or what it returns has no
            ``predict``.
    """
    module = policy_module(spec)
    target, _, name = spec.rpartition(":")
    factory = getattr(module, name, None)
    if not callable(factory):
        raise ValueError(f"policy: {target} has no callable {name!r}")
    policy = factory()
    if not callable(getattr(policy, "predict", None)):
        kind = type(policy).__name__
        article = "an" if kind[:1].lower() in "aeiou" else "a"
        raise ValueError(
            f"policy: {spec} returned {article} {kind!r}, which has no predict(observation)"
        )
    return policy


def source_digest(spec: str) -> str:
    """sha256 (hex) of the source file of the policy's module."""
    module = policy_module(spec)
    path = getattr(module, "__file__", None)
    if path is None:
        raise ValueError(f"policy: module {module.__name__} has no source file to digest")
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class UserPolicyDriver(PolicyDriver):
    """A user's policy (:func:`load_policy`) driving; recoveries are the env's count, as for
    a trained agent. Its ``predict`` takes the observation alone and may return the action or
    stable-baselines3's ``(action, state)``."""

    def __init__(self, spec: str) -> None:
        target, _, name = spec.rpartition(":")
        label = f"policy {Path(target).stem if _is_file(target) else target}:{name}"
        super().__init__(load_policy(spec), label)

    def predict(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action = self.policy.predict(observation)
        if isinstance(action, tuple):  # stable-baselines3's (action, state)
            action = action[0]
        return np.asarray(action)
