"""Runs the ``cropnav dataset`` command: declares its ``collect`` and ``list`` subcommands'
arguments and runs them."""

from __future__ import annotations

import argparse
from typing import Any

from cropnav_gym.datasets.checks import local_datasets
from cropnav_gym.datasets.collection import RAW_OBSERVATION_IDS, collect, plan
from cropnav_gym.datasets.root import NAMESPACE, require_minari
from cropnav_gym.envs.registration import ENV_IDS
from cropnav_gym.errors import UsageError, non_negative_int, positive_int
from cropnav_gym.experiments.drivers import PPO_PREFIX
from cropnav_gym.seeds import SPLITS


def add_dataset_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav dataset`` subcommands: ``collect`` and ``list``."""
    actions = parser.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    collect_parser = actions.add_parser(
        "collect", help="drive episodes and write them as a Minari dataset"
    )
    collect_parser.add_argument(
        "--driver",
        default="cropnav",
        help="who drives: a driver of cropnav serpentine --driver, or ppo:<agent folder> "
        "(default: cropnav)",
    )
    collect_parser.add_argument(
        "--env-id",
        help=f"the env id: one of {', '.join(ENV_IDS)} or "
        f"{', '.join(RAW_OBSERVATION_IDS)} for the stack's drivers; a trained agent's own id "
        "(the default) for ppo:<folder>",
    )
    collect_parser.add_argument(
        "--episodes",
        type=positive_int,
        required=True,
        help="episodes to drive, one per seed from --seed on",
    )
    collect_parser.add_argument(
        "--seed", type=non_negative_int, help="first episode seed (default: the split's first)"
    )
    collect_parser.add_argument(
        "--split",
        choices=list(SPLITS),
        default="eval",
        help="the seed split (cropnav_gym.seeds): eval (default) for evaluation data, train "
        "for data a learner trains on",
    )
    collect_parser.add_argument(
        "--dataset-id", help="the Minari id (default: cropnav/<env>/<driver>-v0)"
    )
    collect_parser.add_argument(
        "--env-kwargs",
        type=_mapping,
        default={},
        help="gym.make keyword arguments as a YAML mapping, recorded in the env spec, e.g. "
        "'{observation: grid, history: 2}' (a stack driver's only; a trained agent runs on "
        "its own)",
    )
    collect_parser.add_argument(
        "--max-steps",
        type=positive_int,
        help="cap each episode at this many steps (recorded in the env spec)",
    )
    list_parser = actions.add_parser("list", help="list and check the local Minari datasets")
    list_parser.add_argument(
        "--all", action="store_true", help=f"every local dataset, not only {NAMESPACE}/ ones"
    )


def _mapping(text: str) -> dict[str, Any]:
    """An argparse type: a YAML mapping (``{observation: grid, history: 2}``)."""
    import yaml

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise argparse.ArgumentTypeError(f"not YAML: {err}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a YAML mapping, got {text!r}")
    return value


def run_dataset(args: argparse.Namespace) -> int:
    """``cropnav dataset collect`` or ``cropnav dataset list``; returns the exit code."""
    require_minari()
    if args.dataset_command == "collect":
        if args.env_id is None and not args.driver.startswith(PPO_PREFIX):
            raise UsageError(f"--env-id is required with --driver {args.driver}")
        collection = plan(
            args.driver,
            args.env_id,
            args.episodes,
            seed=args.seed,
            split=args.split,
            dataset_id=args.dataset_id,
            max_episode_steps=args.max_steps,
            env_kwargs=args.env_kwargs,
        )
        dataset = collect(collection, progress=False if getattr(args, "quiet", False) else None)
        print(
            f"{collection.dataset_id}: {dataset.total_episodes} episodes, "
            f"{dataset.total_steps} steps of {collection.env_id}, seeds "
            f"{collection.seeds[0]}–{collection.seeds[-1]}"
        )
        return 0
    checks = local_datasets(None if args.all else NAMESPACE)
    if not checks:
        print("no local datasets" + ("" if args.all else f" under {NAMESPACE}/"))
        return 0
    for check in checks:
        status = "ok" if not check.problems else "BAD: " + "; ".join(check.problems)
        print(
            f"{check.dataset_id:<40} {check.env_id or '?':<24} {check.episodes:>5} episodes "
            f"{check.steps:>8} steps  {status}"
        )
    return 0 if all(not check.problems for check in checks) else 1
