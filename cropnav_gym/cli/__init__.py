"""The ``cropnav`` command.

Each subcommand is a module of this package (its options and its run), registered in
:data:`COMMANDS` (name -> :class:`Command`); ``cropnav -h`` lists them:

- ``serpentine``: the main job, one mission on ``CropNav-Serpentine-v0`` with its metrics
  table, a plot ``<out>.png`` and the metrics as ``<out>.json`` (and a map ``<out>.geojson``
  on a field with a geodetic origin). The driver is the CropNav stack
  (:class:`cropnav_gym.stack.agent.CropNavAgent`, observations only), its ablations, or the
  ground-truth pure-pursuit ``oracle``.
- ``experiment``: a suite of protocols over seeds (paper, stress, learned, sensitivity,
  rules): its tables, figures and video.
- ``evaluate``: a driver on the standard missions, compared with the reference results
  (:mod:`cropnav_gym.experiments.evaluate`).
- ``envs``: every registered id with its purpose, spaces and step limit.
- ``render``: one top-down ``rgb_array`` frame after a few steps, as a PNG (with the stack's
  mode and reference path when it drives).
- ``train``: an agent (PPO, SAC or QR-DQN) from a recipe in ``training/`` (stable-baselines3,
  or RLlib's PPO with ``--engine rllib``).
- ``aggregate``: training runs of one task over algorithms and training seeds, with rliable:
  IQM with stratified-bootstrap intervals, probability of improvement, performance profiles,
  and the learning curves with a band over seeds (:mod:`cropnav_gym.rl.aggregate`).
- ``select``: a training run's checkpoints scored on the same validation episodes, the best
  copied to ``selected_model.zip`` (:mod:`cropnav_gym.rl.selection`).
- ``tune``: the stack's MPC gains tuned on training seeds.
- ``dataset``: ``collect`` drives episodes into a Minari dataset, ``list`` checks the local
  ones (:mod:`cropnav_gym.datasets`).
- ``zoo``: ``export`` writes trained agents in rl-baselines3-zoo's layout.

Progress goes to stderr through :mod:`logging` (and a tqdm bar on a terminal); the final table
goes to stdout. A mistake the user can fix is reported in one line with exit code 2, by one
mechanism: the argument types (:mod:`cropnav_gym.cli.arguments`) check what argparse reads
(their message becomes the parser's one-line error), and :func:`main` prints the project's
user errors (:class:`~cropnav_gym.errors.UsageError`, :class:`~cropnav_gym.config.ConfigError`)
raised later. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import NoReturn

import cropnav_gym
from cropnav_gym.cli import (
    aggregate,
    dataset,
    envs,
    experiment,
    render,
    select_checkpoint,
    serpentine,
    train,
    tune,
    zoo,
)
from cropnav_gym.config import ConfigError
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments import evaluate

EXIT_USAGE = 2


@dataclass(frozen=True)
class Command:
    """One subcommand: its help line, its arguments and what it does."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]

    @classmethod
    def of(cls, module: ModuleType) -> Command:
        """The command a module of this package defines: its ``HELP``, ``add_arguments`` and
        ``run``."""
        return cls(module.HELP, module.add_arguments, module.run)


COMMANDS: dict[str, Command] = {
    "serpentine": Command.of(serpentine),
    "experiment": Command.of(experiment),
    "evaluate": Command(evaluate.HELP, evaluate.add_evaluate_arguments, evaluate.run_evaluate),
    "envs": Command.of(envs),
    "render": Command.of(render),
    "train": Command.of(train),
    "aggregate": Command.of(aggregate),
    "select": Command.of(select_checkpoint),
    "tune": Command.of(tune),
    "dataset": Command.of(dataset),
    "zoo": Command.of(zoo),
}


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are :class:`UsageError`: :func:`main` prints them in
    one line and returns 2, as it does the errors found after parsing."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} -h)")


def build_parser() -> argparse.ArgumentParser:
    """The ``cropnav`` parser, one subparser per entry of :data:`COMMANDS`."""
    parser = _Parser(
        prog="cropnav", description="cropnav-gym: under-canopy corn-row navigation benchmark"
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {cropnav_gym.__version__}"
    )
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    verbosity.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, command in COMMANDS.items():
        sub = subparsers.add_parser(name, help=command.help, description=command.help)
        command.add_arguments(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``cropnav`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    A :class:`UsageError` or :class:`ConfigError`, from the arguments or from the run, is
    printed as ``cropnav COMMAND: error: ...`` in one line, with exit code 2.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as error:
        return _report(_command_name(argv), error)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(
        level=level, format="%(asctime)s %(levelname)s %(message)s", datefmt="%H:%M:%S"
    )
    logging.getLogger("cropnav_gym").setLevel(level)
    try:
        code = COMMANDS[args.command].run(args)
        sys.stdout.flush()  # inside the try: a reader that went away is reported below
        return code
    except (UsageError, ConfigError) as error:
        return _report(f"cropnav {args.command}", error)
    except KeyboardInterrupt:
        sys.stderr.write("cropnav: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader went away (``cropnav envs | head``): stop quietly, as Unix tools do; the
        # interpreter's flush of stdout at exit would raise again, so stdout goes to devnull
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, the shell's code for a command its reader closed


def _command_name(argv: Sequence[str] | None) -> str:
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((word for word in words if word in COMMANDS), None)
    return "cropnav" if command is None else f"cropnav {command}"


def _report(prog: str, error: Exception) -> int:
    """``error`` in one line on stderr; returns :data:`EXIT_USAGE`."""
    message = " ".join(str(error).split())
    sys.stderr.write(f"{prog}: error: {message}\n")
    return EXIT_USAGE
