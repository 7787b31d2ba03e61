"""``cropnav aggregate``: a task's training runs over algorithms and training seeds, with rliable
(:mod:`cropnav_gym.rl.aggregate`): a markdown table, a JSON of the same numbers, and figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cropnav_gym.cli.arguments import folder_path
from cropnav_gym.cli.extras import installed
from cropnav_gym.cli.output import check_writable
from cropnav_gym.errors import UsageError, positive_int

HELP = (
    "training runs over algorithms and seeds (rliable): IQM with stratified-bootstrap "
    "intervals, probability of improvement, performance profiles, learning curves with a band"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav aggregate`` options."""
    parser.add_argument(
        "runs",
        nargs="*",
        help="run folders of cropnav train, or folders holding them (runs/, runs/sac/); a "
        "run's algorithm is its recipe's folder name (ppo, sac, ppo_critic_warmup)",
    )
    parser.add_argument(
        "--scores",
        default=None,
        metavar="FILE",
        help="per-run scores instead of the runs' final validation returns: JSON "
        "{env id: {algorithm: [run scores]}}, a run's scores a number or one per evaluation "
        "seed (the learning curves still come from RUNS)",
    )
    parser.add_argument(
        "--out", type=folder_path, default="aggregate", help="output folder (default: aggregate)"
    )
    parser.add_argument(
        "--reps",
        type=positive_int,
        default=10_000,
        help="bootstrap replications of each interval (default: 10000)",
    )


def run(args: argparse.Namespace) -> int:
    """Read the runs (and scores), aggregate each task, write the report; print its files.

    Raises:
        UsageError: no runs nor scores, or rliable missing.
        ConfigError: a folder without a run, a damaged run or scores file.
    """
    if not args.runs and args.scores is None:
        raise UsageError("give run folders (RUNS) or --scores FILE, or both")
    if not installed("rliable"):
        raise UsageError(
            f"aggregate needs rliable, in the rl extra (not installed in {sys.prefix}): "
            'pip install -c constraints.txt -e ".[rl]"'
        )
    from cropnav_gym.rl.aggregate import final_scores, read_runs, read_scores, write_report

    runs = read_runs(args.runs) if args.runs else []
    if args.scores is not None:
        tasks = read_scores(args.scores)
        source = f"per-run scores from {Path(args.scores).name}"
    else:
        tasks = final_scores(runs)
        source = "each run's final validation return (evaluations.json)"
    check_writable(Path(args.out), "aggregate.md", "aggregate.json")
    from cropnav_gym.experiments.references import run_provenance
    from cropnav_gym.experiments.results_page import provenance_page

    count = ("runs", f"{len(runs)} ({len(tasks)} tasks)") if runs else ("tasks", str(len(tasks)))

    # read before the figures are written: a page inside the checkout would see its own
    # figures as local changes
    provenance = run_provenance()

    def header(title: str, body: str) -> str:  # the page headed by this command's provenance
        return provenance_page(title, provenance, body, count)

    written = write_report(
        tasks,
        args.out,
        runs,
        source=source,
        reps=args.reps,
        progress=False if args.quiet else None,
        header=header,
    )
    for path in written:
        sys.stdout.write(f"{path}\n")
    return 0
