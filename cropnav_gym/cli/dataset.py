"""``cropnav dataset``: its options and its run are :mod:`cropnav_gym.datasets`'s (``collect``
drives episodes into a Minari dataset, ``list`` checks the local ones)."""

from __future__ import annotations

import argparse

HELP = (
    "collect expert episodes as a Minari dataset, or list and check the local ones; needs "
    "the datasets extra"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav dataset`` actions and their options."""
    from cropnav_gym.datasets.command import add_dataset_arguments

    add_dataset_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Collect or list."""
    # Minari (and the jax its DataCollector imports) loads only when a dataset command runs
    from cropnav_gym.datasets.command import run_dataset

    return run_dataset(args)
