"""``cropnav select``: a training run's policy chosen among its checkpoints on validation
episodes (:mod:`cropnav_gym.rl.selection`)."""

from __future__ import annotations

import argparse
import sys

from tqdm import tqdm

from cropnav_gym.cli.arguments import folder_path
from cropnav_gym.errors import UsageError, positive_int

HELP = (
    "a training run's checkpoints, each on the same validation episodes (train split): the "
    "best mean return is copied to selected_model.zip"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav select`` options."""
    parser.add_argument(
        "run", type=folder_path, help="a run folder of cropnav train, finished or not"
    )
    parser.add_argument(
        "--episodes",
        type=positive_int,
        default=20,
        help="validation episodes per checkpoint, the same seeds for each (default: 20)",
    )
    parser.add_argument(
        "--min-timesteps",
        type=int,
        default=0,
        metavar="STEPS",
        help="leave out the checkpoints before this many env steps (default: 0)",
    )
    parser.add_argument(
        "--every",
        type=positive_int,
        default=1,
        help="every N-th checkpoint, counted from the newest (default: 1, all)",
    )


def run(args: argparse.Namespace) -> int:
    """Score the checkpoints, print each one's mean return and the chosen one."""
    from cropnav_gym.rl.selection import SELECTED_MODEL, SELECTION_FILE, select

    bar = tqdm(desc="checkpoints", unit="checkpoint", disable=not sys.stderr.isatty())
    try:
        selection = select(
            args.run,
            args.episodes,
            min_timesteps=args.min_timesteps,
            every=args.every,
            on_checkpoint=lambda scored: bar.update(1),
        )
    except FileNotFoundError as error:  # a checkpoint removed while the selection ran
        raise UsageError(str(error)) from None
    finally:
        bar.close()
    sys.stdout.write("| checkpoint | env steps | mean validation return |\n|---|---|---|\n")
    chosen = selection.chosen
    for scored in selection.scored:
        mark = " **chosen**" if scored is chosen else ""
        sys.stdout.write(
            f"| {scored.checkpoint}{mark} | {scored.timesteps} | {scored.mean:.2f} |\n"
        )
    sys.stdout.write(f"\nwritten to {args.run}: {SELECTION_FILE}, {SELECTED_MODEL}\n")
    return 0
