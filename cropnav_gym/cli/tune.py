"""``cropnav tune``: the stack's MPC gains tuned on training seeds, written as a stack YAML with
the search's record beside it."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from cropnav_gym.cli.arguments import out_path
from cropnav_gym.cli.output import check_writable, writing
from cropnav_gym.errors import UsageError, positive_int

logger = logging.getLogger(__name__)

HELP = "tune the stack's MPC gains on training seeds (the assist agent's second baseline)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav tune`` options."""
    parser.add_argument(
        "--seeds",
        type=positive_int,
        default=4,
        help="tuning seeds per learned field (train split, from 750000; default: 4)",
    )
    parser.add_argument(
        "--factors",
        type=float,
        nargs="+",
        default=(0.5, 2.0),
        help="the factors each gain is scaled by, one gain at a time (default: 0.5 2)",
    )
    parser.add_argument(
        "--out",
        type=out_path,
        default="agents/cropnav_tuned.yaml",
        help="the tuned stack's YAML; the search goes beside it as .json (default: "
        "agents/cropnav_tuned.yaml, the learned suite's assist baseline)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes (default: one per CPU; 1 runs in this process)",
    )


def run(args: argparse.Namespace) -> int:
    """Search the gains, write the tuned stack, print what the search found."""
    from cropnav_gym.experiments.tuning import describe, search_path, tune, write_tuned

    out = Path(args.out)
    if search_path(out) == out:
        raise UsageError(f"--out: {out} is where the search's record goes; name a .yaml file")
    check_writable(out.parent, out.name, search_path(out).name)  # before the search
    try:
        result = tune(seeds=args.seeds, factors=args.factors, workers=args.workers)
    except ValueError as error:
        raise UsageError(str(error)) from error
    with writing(out):
        path = write_tuned(result, out)
    print(describe(result))
    logger.info("tuned stack: %s (the search: %s)", path, path.with_suffix(".json"))
    return 0
