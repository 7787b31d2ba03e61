"""``cropnav experiment``: a suite of protocols over seeds, its tables, figures and video; every
argument, scenario and trained agent is checked before the first run."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from cropnav_gym.cli.arguments import add_agent_argument, out_path
from cropnav_gym.cli.extras import installed
from cropnav_gym.cli.output import check_writable
from cropnav_gym.config import ConfigError
from cropnav_gym.errors import UsageError, non_negative_int, positive_int
from cropnav_gym.experiments.drivers import STACK_DRIVERS
from cropnav_gym.experiments.runner import ENGINES

logger = logging.getLogger(__name__)

HELP = (
    "run a suite of protocols over seeds: paper (Table I, Figs. 3-6, a video), stress, "
    "learned, sensitivity or rules"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav experiment`` options."""
    from cropnav_gym.experiments.experiment import DEFAULT_SEEDS
    from cropnav_gym.experiments.protocols import SUITES

    parser.add_argument(
        "suite",
        choices=SUITES,
        help="paper: Table I's five protocols (the paper's four, and the stack with the rules "
        "beyond the paper); stress: the three serpentine protocols on every scenario in "
        "--scenarios; learned: the trained agents in --agents, each beside its baselines; "
        "sensitivity: the stack with each major realism parameter halved and doubled; rules: "
        "each rule beyond the paper alone, paired with the paper's stack",
    )
    parser.add_argument(
        "--seeds",
        type=positive_int,
        default=None,
        help="seeds per protocol (default: "
        + ", ".join(f"{suite} {count}" for suite, count in DEFAULT_SEEDS.items())
        + "; --quick: 1)",
    )
    parser.add_argument(
        "--split",
        choices=("train", "eval"),
        default=None,
        help="the seed split the seeds come from: eval [1000000, 2**31) (default) or train "
        "[0, 1000000)",
    )
    parser.add_argument(
        "--first-seed",
        type=non_negative_int,
        default=None,
        help="seeds start here (default: the split's first seed, 1000000 for eval)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes (default: one per CPU; 1 runs in this process); with "
        "--engine ray, the CPUs of the Ray started here",
    )
    parser.add_argument(
        "--engine",
        choices=tuple(ENGINES),
        default="local",
        help="local: this machine's process pool (default); ray: each run a Ray task, on a Ray "
        "started here or on the cluster at --ray-address (needs the ray extra)",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="join the running Ray cluster at ADDRESS (host:port, or auto) instead of starting "
        "one; with --engine ray, and without --workers",
    )
    parser.add_argument(
        "--ray-ship-package",
        action="store_true",
        help="upload this cropnav_gym (code, scenarios, configs) to Ray's workers "
        "(runtime_env py_modules): nodes need only the dependencies; with --engine ray",
    )
    parser.add_argument(
        "--out",
        type=out_path,
        default=None,
        help="results folder (default: results/SUITE, or results/quick)",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="cut every run at this many steps (default: whole missions)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="one seed, 300 steps per run, a short video: checks the pipeline in a minute",
    )
    parser.add_argument("--no-video", action="store_true", help="skip the episode video")
    parser.add_argument(
        "--only",
        nargs="+",
        default=(),
        metavar="PATTERN",
        help="run only the protocols whose names match (fnmatch, e.g. 'random/*'), with the "
        "baselines they are compared with",
    )
    parser.add_argument(
        "--scenarios", default="envs", help="the stress suite's YAML folder (default: envs)"
    )
    parser.add_argument(
        "--agents",
        default="agents",
        help="the learned suite's folder of trained agents (default: agents)",
    )
    add_agent_argument(parser, "every protocol the stack drives (" + ", ".join(STACK_DRIVERS) + ")")
    parser.add_argument(
        "--reference-out",
        default=None,
        metavar="DIR",
        help="also write each protocol's runs as a reference result of cropnav evaluate into "
        "DIR (paper and learned suites; the committed ones: references/)",
    )
    parser.add_argument(
        "--results-page",
        default=None,
        metavar="FILE",
        help="also write the summary and comparisons as a Markdown page headed by this command, "
        "the date, the commit and the machine (the committed ones: docs/results/SUITE.md)",
    )
    parser.add_argument(
        "--reuse-references",
        default=None,
        metavar="DIR",
        help="take the runs of the reference results in DIR (references/) for the protocols "
        "they match, run as this suite runs them, once one of them driven again behaves the "
        "same: only the others run (paper and learned suites; not with --agent)",
    )
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="run every protocol again: without it, the runs stored in OUT/runs/ by an earlier "
        "or interrupted run of the same protocols (same first 30 s of driving) are reused",
    )


def run(args: argparse.Namespace) -> int:
    """Check everything the suite needs, run it, print its table and what it wrote."""
    from cropnav_gym.experiments.experiment import (
        QUICK_BANNER,
        Settings,
        output_names,
        run_experiment,
        suite_seeds,
    )

    if args.agent is not None:  # a bad key or file is reported before any run starts
        from cropnav_gym.stack.agent_config import AgentConfig

        AgentConfig.from_yaml(args.agent)
    check_engine(args)
    if args.reuse_references is not None and args.agent is not None:
        raise UsageError(
            "--reuse-references takes the references' runs of the default stack: not with "
            "--agent, whose stack ran none of them"
        )
    count = 1 if args.quick and args.seeds is None else args.seeds
    try:
        seeds = suite_seeds(args.suite, count, args.split, args.first_seed)
    except ValueError as error:
        raise UsageError(str(error)) from None
    settings = Settings.quick(args.suite) if args.quick else Settings(suite=args.suite)
    settings = dataclasses.replace(settings, seeds=seeds)
    settings = dataclasses.replace(
        settings,
        workers=args.workers,
        engine=args.engine,
        ray_address=args.ray_address,
        ray_ship_package=args.ray_ship_package,
        video=not args.no_video,
        scenarios=args.scenarios,
        agents=args.agents,
        only=tuple(args.only),
        max_steps=args.max_steps or settings.max_steps,
        agent=args.agent,
        reference_out=args.reference_out,
        results_page=args.results_page,
        fresh=args.fresh,
        reuse_references=args.reuse_references,
    )
    out = Path(args.out or f"results/{'quick' if args.quick else args.suite}")
    check_protocol_envs(settings)
    check_protocol_agents(settings)
    check_writable(out, *output_names(settings))  # every file, before the first run
    if args.results_page is not None:
        page = Path(args.results_page)
        check_writable(page.parent, page.name)
    if args.quick:
        logger.warning("%s", QUICK_BANNER)
    try:
        results = run_experiment(settings, out)
    except FileNotFoundError as error:
        raise UsageError(str(error)) from None
    from cropnav_gym.experiments.report import markdown_table

    if args.quick:
        sys.stdout.write(f"{QUICK_BANNER}\n\n")
    sys.stdout.write(markdown_table(results.summaries))
    paired = "paired.md, " if results.comparisons or results.lanes else ""
    sys.stdout.write(
        f"\nwritten to {out}/: table.md, {paired}table.csv, summary.json, provenance.json, "
        "runs.json, runs/, "
    )
    sys.stdout.write("figures/" + (", video.mp4\n" if settings.video else "\n"))
    return 0


def check_engine(args: argparse.Namespace) -> None:
    """The engine's options agree and its extra is installed, before any run starts."""
    if args.ray_address is not None and args.engine != "ray":
        raise UsageError("--ray-address joins a Ray cluster: it needs --engine ray")
    if args.ray_ship_package and args.engine != "ray":
        raise UsageError("--ray-ship-package ships the package to Ray: it needs --engine ray")
    if args.ray_address is not None and args.workers is not None:
        raise UsageError(
            "--workers sizes a Ray started here; a cluster at --ray-address has "
            "its own CPUs: give one or the other"
        )
    if args.engine == "ray" and not installed("ray"):
        raise UsageError(
            "--engine ray needs the ray extra: pip install 'cropnav-gym[ray]' "
            "(with -c constraints-ray.txt, see the README)"
        )


def check_protocol_envs(settings: Any) -> None:
    """Make each of the suite's envs once, here, so that a bad scenario file is reported
    before the workers start, in one line naming the file."""
    from cropnav_gym.experiments.protocols import suite_protocols

    try:
        protocols = suite_protocols(settings.suite, settings.scenarios, settings.agents)
    except FileNotFoundError as error:
        raise UsageError(str(error)) from None
    made: set[str] = set()
    for protocol in protocols:
        key = f"{protocol.env_id} {sorted(protocol.env_kwargs.items())!r}"
        if key in made:
            continue
        made.add(key)
        scenario = protocol.env_kwargs.get("scenario")
        where = f"scenario {scenario}" if isinstance(scenario, str) else protocol.env_id
        try:
            gym.make(protocol.env_id, **protocol.env_kwargs).close()
        except ConfigError as error:
            # a scenario file's errors (unreadable, not YAML, a bad key) already name the file
            message = " ".join(str(error).split())
            named = isinstance(scenario, str) and message.startswith(str(Path(scenario)))
            raise ConfigError(message if named else f"{where}: {message}") from None


def check_protocol_agents(settings: Any) -> None:
    """Load each trained agent of the suite once, here, as its driver will: a damaged model or
    config, or a model of another task, is reported in one line naming the file before the
    workers start."""
    from cropnav_gym.experiments.drivers import PPO_PREFIX, RLLIB_PREFIX, check_rllib_run
    from cropnav_gym.experiments.experiment import select
    from cropnav_gym.experiments.protocols import suite_protocols
    from cropnav_gym.loading import load

    protocols = select(
        suite_protocols(settings.suite, settings.scenarios, settings.agents), settings.only
    )
    for driver in sorted({protocol.driver for protocol in protocols}):
        try:
            if driver.startswith(PPO_PREFIX):
                load(driver[len(PPO_PREFIX) :])[1].close()
            elif driver.startswith(RLLIB_PREFIX):
                check_rllib_run(Path(driver[len(RLLIB_PREFIX) :]))
        except FileNotFoundError as error:
            raise UsageError(str(error)) from None
