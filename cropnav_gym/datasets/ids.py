"""Names datasets ``cropnav/<env>/<driver>-vN`` from the env id and the driver, and checks that
an id is Minari's."""

from __future__ import annotations

import re
from pathlib import Path

from cropnav_gym.datasets.root import NAMESPACE, require_minari
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments.drivers import PPO_PREFIX, STACK_PREFIX


def env_name(env_id: str) -> str:
    """The ``<env>`` part of a dataset id: ``CropNav-RowFollow-v0`` -> ``rowfollow``."""
    name = re.sub(r"-v\d+$", "", env_id).removeprefix("CropNav").strip("-")
    return name.lower() or "default"


def driver_name(driver: str) -> str:
    """The ``<driver>`` part of a dataset id: the driver's name, a path driver's file stem."""
    for prefix in (PPO_PREFIX, STACK_PREFIX):
        if driver.startswith(prefix):
            stem = Path(driver[len(prefix) :].rstrip("/")).stem
            driver = stem if prefix == PPO_PREFIX else f"cropnav-{stem}"
    return re.sub(r"[^a-z0-9_-]+", "-", driver.lower()).strip("-")


def default_dataset_id(env_id: str, driver: str, version: int = 0) -> str:
    """``cropnav/<env>/<driver>-v<version>``."""
    return f"{NAMESPACE}/{env_name(env_id)}/{driver_name(driver)}-v{version}"


def check_dataset_id(dataset_id: str) -> None:
    """Check that ``dataset_id`` is a Minari id with a namespace and a version.

    Raises:
        UsageError: naming the id.
    """
    require_minari()
    from minari.dataset.minari_dataset import DATASET_ID_RE

    match = DATASET_ID_RE.fullmatch(dataset_id)
    if match is None or match.group("version") is None or not match.group("namespace"):
        raise UsageError(
            f"--dataset-id: {dataset_id!r} is not a Minari id with a namespace and a version "
            f"(namespace/env/name-vN, e.g. {default_dataset_id('CropNav-v0', 'cropnav')})"
        )
