"""Keeps a dataset whole or absent: each collection writes in a private, locked folder of the
Minari root and moves the complete dataset into place with one rename; the folders of
collections that died are removed."""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from cropnav_gym.datasets.root import listed_ids, minari_root
from cropnav_gym.errors import UsageError

logger = logging.getLogger(__name__)


#: The prefix of a collection's private folder in the Minari root: Minari lists only folders
#: whose names do not start with a dot, so a dataset being written there is never seen.
STAGING_PREFIX = ".cropnav-collect-"
#: The file a collection holds locked while it runs: a staging folder whose lock is free was
#: left by a collection that died (``kill -9``, a power cut) and is removed.
STAGING_LOCK = "lock"
#: [s] How long a new collection's folder may be without its lock file.
STAGING_SETUP_TIME = 60.0


def remove_leftovers(root: Path) -> list[Path]:
    """Remove the private folders of collections that died in ``root``; returns them.

    A collection holds a lock on a file in its folder while it runs; the lock is freed by the
    kernel when the process ends, however it ends. A folder whose lock can be taken, or
    without a lock file, is a dead collection's and is removed with a warning naming it.
    """
    removed = []
    for folder in sorted(root.glob(STAGING_PREFIX + "*")):
        if not folder.is_dir() or _held(folder / STAGING_LOCK):
            continue
        shutil.rmtree(folder, ignore_errors=True)
        if folder.exists():
            logger.warning("cannot remove %s, an interrupted collection's folder", folder)
            continue
        logger.warning("removed %s, the folder of an interrupted collection", folder)
        removed.append(folder)
    return removed


def _held(lock_path: Path) -> bool:
    """Whether a running collection holds the lock at ``lock_path``."""
    try:
        import fcntl
    except ImportError:  # Windows: a running collection's open files cannot be removed anyway
        return False
    try:
        handle = os.open(lock_path, os.O_RDWR)
    except OSError:  # no lock file: dead, unless it was made a moment ago and is being set up
        return time.time() - lock_path.parent.stat().st_mtime < STAGING_SETUP_TIME
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(handle)  # closing it frees a lock taken here
    return False


@contextlib.contextmanager
def staging_folder(root: Path) -> Iterator[Path]:
    """A private Minari root inside ``root`` for one collection, locked while it runs and
    removed after it, with ``MINARI_DATASETS_PATH`` pointing at it."""
    folder = Path(tempfile.mkdtemp(dir=root, prefix=STAGING_PREFIX))
    handle = os.open(folder / STAGING_LOCK, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        try:
            import fcntl
        except ImportError:
            pass
        else:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with minari_root(folder):
            yield folder
    finally:
        os.close(handle)
        shutil.rmtree(folder, ignore_errors=True)


def check_free(root: Path, dataset_id: str) -> None:
    """Nothing is at ``dataset_id``'s place in ``root``: neither a dataset nor a damaged one."""
    target = root / dataset_id
    if not (target.exists() or target.is_symlink()):
        return
    if dataset_id in listed_ids(root, None):
        raise UsageError(
            f"dataset {dataset_id} exists already (Minari keeps each version): give "
            "--dataset-id with the next version, or delete it with minari.delete_dataset"
        )
    raise UsageError(
        f"dataset {dataset_id} exists already but is damaged or incomplete ({target} is not a "
        "readable Minari dataset; cropnav dataset list names its problem): delete that "
        "folder, or give --dataset-id with the next version"
    )


def publish(staged: Path, root: Path, dataset_id: str) -> None:
    """Move the complete dataset ``staged`` to ``dataset_id``'s place in ``root``: one
    rename, so that the place holds the whole dataset or nothing."""
    from minari.namespace import create_namespace, list_local_namespaces

    target = root / dataset_id
    namespace = dataset_id.rsplit("/", 1)[0]
    with minari_root(root):
        if namespace not in list_local_namespaces():
            create_namespace(namespace)
        check_free(root, dataset_id)  # a collection of the same id may have ended meanwhile
    target.parent.mkdir(parents=True, exist_ok=True)
    os.rename(staged, target)  # refuses a non-empty target; check_free refused any other
    if os.name == "posix":  # the rename made durable, as fileio.write_atomic does
        handle = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)
