"""The ``cropnav`` command.

Subcommands live in :data:`COMMANDS` (name -> :class:`Command`); ``cropnav -h`` lists them:

- ``serpentine``: the main job, one mission on ``CropNav-Serpentine-v0`` with its metrics
  table, a plot ``<out>.png`` and the metrics as ``<out>.json``. The driver is the CropNav
  stack (:class:`cropnav_gym.stack.agent.CropNavAgent`, observations only), its ablations
  ``no-recovery`` and ``gnss-only``, or the ground-truth pure-pursuit ``oracle``.
- ``envs``: every registered id with its purpose, spaces and step limit.
- ``train``: a PPO agent from a recipe in ``training/`` (:func:`cropnav_gym.rl.train.train`,
  or RLlib's with ``--engine rllib``: :func:`cropnav_gym.ray.train.train_rllib`); its options
  and its summary of the run folder are here, the training is the library's.
- ``render``: one top-down ``rgb_array`` frame after a few steps, as a PNG (with the stack's
  mode and reference path when it drives).
- ``dataset``: ``collect`` drives episodes into a Minari dataset, ``list`` checks the local
  ones (:mod:`cropnav_gym.datasets`).

Without ``--out``, output names carry the env id, the driver and the seed, so that runs with
different ones sit side by side; ``--out DIR/`` (a trailing slash, or an existing folder) puts
those names inside ``DIR``.

Progress goes to stderr through :mod:`logging` (and a tqdm bar on a terminal); the final table
goes to stdout. A mistake the user can fix is reported in one line with exit code 2, by one
mechanism: the argument types below check what argparse reads (their message becomes the
parser's one-line error), and :func:`main` prints the project's user errors
(:class:`~cropnav_gym.errors.UsageError`, :class:`~cropnav_gym.config.ConfigError`) raised
later. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np

import cropnav_gym
from cropnav_gym.config import ConfigError
from cropnav_gym.envs.registration import RL_ENV_IDS
from cropnav_gym.errors import (
    UsageError,
    integer,
    non_negative_int,
    positive_int,
    require_extra,
)
from cropnav_gym.experiments.drivers import DRIVERS, STACK_DRIVERS, make_driver
from cropnav_gym.experiments.episode import Episode, episode_metrics, run_episode
from cropnav_gym.experiments.evaluate import HELP as EVALUATE_HELP
from cropnav_gym.experiments.evaluate import add_evaluate_arguments, run_evaluate
from cropnav_gym.experiments.runner import ENGINES
from cropnav_gym.fileio import file_problem, folder_problem, write_atomic, write_json_atomic
from cropnav_gym.seeds import EVAL

logger = logging.getLogger(__name__)

EXIT_USAGE = 2

#: Every registered id -> what it is for, as ``cropnav envs`` lists it.
ENV_PURPOSES: dict[str, str] = {
    "CropNav-v0": "5 lanes of 40 m, a random 2-lane mission: the quick benchmark",
    "CropNav-Serpentine-v0": "the paper's serpentine run: 12 waypoints, 6 lanes of 90 m",
    "CropNav-LongPath-v0": "the paper's long run: 28 waypoints in two plots, about 1.2 km",
    "CropNav-RandomField-v0": "a domain-randomised field, robot and GNSS at every reset",
    # the learning tasks declare their own (cropnav_gym.envs.tasks)
    **{task.id: task.purpose for task in RL_ENV_IDS.values()},
}

#: The ids a driver of :data:`DRIVERS` can drive: the benchmark's CropNavEnv ids, whose
#: observations are the robot's sensors and whose action is the wheel command.
DRIVABLE_IDS: tuple[str, ...] = tuple(cropnav_gym.ENV_IDS)

#: The command that installs what ``cropnav train`` needs, from the repository root.
RL_INSTALL = 'pip install -c constraints.txt -e ".[rl]"'
#: ``cropnav train --engine``: stable-baselines3 (cropnav_gym.rl.train) or RLlib
#: (cropnav_gym.ray.train, the ray extra).
TRAIN_ENGINES = ("sb3", "rllib")


@dataclass(frozen=True)
class Command:
    """One subcommand: its help line, its arguments and what it does."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _accepted_env_id(command: str, accepted: Sequence[str]) -> Callable[[str], str]:
    """An argparse type: ``text`` if it is one of ``accepted``, else a message that says which
    ids ``command`` accepts and, for a registered id it cannot run, why."""

    def check(text: str) -> str:
        if text in accepted:
            return text
        listed = ", ".join(accepted)
        if text in RL_ENV_IDS:
            raise argparse.ArgumentTypeError(
                f"{text} is a learning task: its observations and actions are a learned "
                f"agent's, which the drivers ({', '.join(DRIVERS)}) cannot drive; {command} "
                f"accepts {listed}; train an agent on it with 'cropnav train ppo --env-id "
                f"{text}' and compare it with 'cropnav experiment learned'"
            )
        raise argparse.ArgumentTypeError(f"unknown env id {text!r}; {command} accepts {listed}")

    check.__name__ = "env id"  # argparse names the type in some of its messages
    return check


def _make_env(env_id: str, **kwargs: Any) -> gym.Env:
    from cropnav_gym.envs.cropnav_env import CropNavEnv

    env = gym.make(env_id, **kwargs)
    if not isinstance(env.unwrapped, CropNavEnv):  # DRIVABLE_IDS out of step with the registry
        env.close()
        raise TypeError(f"env id {env_id!r} does not make a CropNavEnv")
    return env


def _output_base(out: str | None, default_name: str) -> Path:
    """Where a command's files go, without their suffix.

    No ``out``: ``results/<default_name>``. A trailing slash or an existing folder: the folder
    holds ``<default_name>``. Otherwise ``out`` itself, less a ``.png``/``.json`` suffix, so
    that ``--out run.png`` means ``run``.
    """
    if out is None:
        return Path("results") / default_name
    separators = (os.sep, os.altsep) if os.altsep else (os.sep,)
    path = Path(out)
    if out.endswith(separators) or path.is_dir() or path.name in ("", ".", ".."):
        return path / default_name
    return path.with_suffix("") if path.suffix.lower() in (".png", ".json") else path


def _run_name(args: argparse.Namespace) -> str:
    """``<env id>_<driver>_seed<seed>``: what a run's default file names carry."""
    return f"{args.env_id}_{args.driver}_seed{args.seed}"


def _check_writable(folder: Path, *files: str | Path) -> None:
    """Create ``folder`` and prove a file can be written there, before any long run; each of
    ``files`` (relative to ``folder``: ``figures/``, ``video.mp4``) must be writable too, a
    name ending in a slash as a folder."""
    problem = folder_problem(folder)
    if problem is not None:
        raise UsageError(f"cannot write to {str(folder)!r}: {problem}")
    for name in files:
        path = folder / name
        is_folder = str(name).endswith("/")
        problem = folder_problem(path) if is_folder else file_problem(path)
        if problem is not None:
            raise UsageError(f"cannot write {str(path)!r}: {problem}")


def _write_atomic(path: Path, write: Callable[[str], None]) -> None:
    """:func:`cropnav_gym.fileio.write_atomic`, with OS errors as one-line CLI errors."""
    try:
        write_atomic(path, write)
    except OSError as error:
        raise UsageError(f"cannot write {str(path)!r}: {error.strerror or error}") from None


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """:func:`cropnav_gym.fileio.write_json_atomic`, with OS errors as one-line CLI errors."""
    try:
        write_json_atomic(path, data, indent=2)
    except OSError as error:
        raise UsageError(f"cannot write {str(path)!r}: {error.strerror or error}") from None


def _metrics_table(metrics: dict[str, Any]) -> str:
    per = metrics["m_per_intervention"]
    progress, length = metrics["progress_m"], metrics["path_length_m"]
    rows = [
        ("driver", metrics["driver"]),
        ("env / seed", f"{metrics['env_id']} / {metrics['seed']}"),
        ("distance driven", f"{metrics['distance_m']:.1f} m"),
        (
            "mission progress",
            f"{progress:.1f} / {length:.1f} m ({100.0 * progress / max(length, 1e-9):.1f} %)",
        ),
        ("time", f"{metrics['sim_time_s']:.1f} s simulated"),
        ("plant contacts", f"{metrics['contacts']}"),
        ("recoveries", f"{metrics['recoveries']}"),
        ("interventions", f"{metrics['interventions']}"),
        ("m per intervention", per if isinstance(per, str) else f"{per:.1f}"),
        ("success", "yes" if metrics["success"] else "no"),
        ("wall time", f"{metrics['wall_time_s']:.2f} s (episode loop)"),
        ("env steps/s", f"{metrics['steps_per_s']:.0f} ({metrics['steps']} steps)"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


def _add_serpentine_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seed",
        type=_seed,
        default=EVAL.start,
        help=f"episode seed (default: {EVAL.start}, the first of the evaluation split)",
    )
    parser.add_argument(
        "--env-id",
        type=_accepted_env_id("serpentine", DRIVABLE_IDS),
        default="CropNav-Serpentine-v0",
        help=f"one of {', '.join(DRIVABLE_IDS)} (default: CropNav-Serpentine-v0); the learning "
        "tasks' ids need a trained agent: see cropnav experiment learned",
    )
    parser.add_argument(
        "--out",
        type=_out_path,
        default=None,
        help="writes OUT.png and OUT.json; a folder (OUT/ or an existing one) holds them under "
        "the default name (default: results/<env id>_<driver>_seed<seed>)",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="stop after this many env steps (default: the env's own step limit)",
    )
    parser.add_argument(
        "--driver",
        choices=list(DRIVERS),
        default="cropnav",
        help="cropnav (the stack, default), its ablations no-recovery and gnss-only, "
        "cropnav-engineered (with the rules beyond the paper), cropnav-hold (in-row held "
        "through a short loss of row points), row-follower (in-row mode throughout), the "
        "ground-truth oracle, or a learning task's privileged oracle (oracle-supervisor, "
        "oracle-row-follow, oracle-assist: its decision from the simulator's truth)",
    )
    _add_agent_argument(parser)
    parser.add_argument(
        "--scenario",
        default=None,
        help="a scenario YAML file or a name of envs/ over the env's preset; with a "
        "geodetic origin (a waypoint file, a planting map, mission.origin) OUT.geojson holds "
        "the driven path, recoveries and interventions in lat/lon",
    )


def _add_agent_argument(parser: argparse.ArgumentParser, what: str = "the stack") -> None:
    parser.add_argument(
        "--agent",
        default=None,
        metavar="PATH",
        help=f"a stack config YAML for {what}: a sparse override of the defaults, e.g. a "
        "copy of agents/cropnav.yaml with a value changed (default: the defaults)",
    )


def _stack_driver(args: argparse.Namespace) -> Any:
    """The driver ``--driver`` names, with ``--agent``'s config if it is the stack."""
    if args.agent is not None and args.driver not in STACK_DRIVERS:
        raise UsageError(
            f"--agent configures the stack; --driver {args.driver} is not the stack (use one "
            f"of {', '.join(STACK_DRIVERS)})"
        )
    return make_driver(args.driver, args.agent)


def _run_serpentine(args: argparse.Namespace) -> int:
    out = _output_base(args.out, _run_name(args))
    png, json_path = out.with_name(out.name + ".png"), out.with_name(out.name + ".json")
    _check_writable(out.parent)
    require_extra("matplotlib", "cropnav serpentine's plot")  # before the episode, not after it
    env = _make_env(args.env_id, **({"scenario": args.scenario} if args.scenario else {}))
    try:
        driver = _stack_driver(args)
        logger.info("%s seed %d, driven by the %s", args.env_id, args.seed, driver.label)
        rollout = run_episode(env, args.seed, driver, args.max_steps)
        metrics = episode_metrics(args.env_id, args.seed, rollout)
        logger.info("writing %s and %s", png, json_path)
        _save_plot(env, rollout, metrics, png)
        _write_json(json_path, metrics)
        frame = env.unwrapped.scenario.mission.frame()
        if frame is not None:
            from cropnav_gym.geo import episode_geojson

            geojson = out.with_name(out.name + ".geojson")
            logger.info("writing %s", geojson)
            mission = rollout.info_at_reset["mission_path"]
            _write_json(
                geojson,
                episode_geojson(
                    frame,
                    rollout.trajectory,
                    rollout.recoveries,
                    rollout.interventions,
                    mission[: rollout.info_at_reset["mission_path_count"]],
                    properties=metrics,
                ),
            )
    finally:
        env.close()
    sys.stdout.write(_metrics_table(metrics) + "\n")
    sys.stdout.flush()
    return 0


def _save_plot(env: gym.Env, rollout: Episode, metrics: dict[str, Any], path: Path) -> None:
    from cropnav_gym.plotting import counted, plot_field, save_figure

    per = metrics["m_per_intervention"]
    title = (
        f"{metrics['env_id']} seed {metrics['seed']}: {metrics['driver']}\n"
        f"{metrics['distance_m']:.0f} m, "
        f"{counted(metrics['recoveries'], 'recovery', 'recoveries')}, "
        f"{counted(metrics['interventions'], 'intervention')}, "
        f"{per if isinstance(per, str) else f'{per:.0f}'} m/intervention, "
        f"{counted(metrics['contacts'], 'plant contact')}, "
        f"success: {'yes' if metrics['success'] else 'no'}"
    )
    points = np.array([[e["x"], e["y"]] for e in rollout.interventions]).reshape(-1, 2)
    recovered = np.array([[e["x"], e["y"]] for e in rollout.recoveries]).reshape(-1, 2)
    ax = plot_field(
        env.unwrapped.field,
        mission=rollout.info_at_reset["mission_path"],
        trajectory=rollout.trajectory,
        recoveries=recovered,
        interventions=points,
        title=title,
    )
    try:
        save_figure(ax.figure, path)
    except OSError as error:
        raise UsageError(f"cannot write {str(path)!r}: {error.strerror or error}") from None


def _add_envs_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def _describe_space(space: gym.Space) -> str:
    """A space in a few words: a Dict as its keys' spaces, a Box as its shape and dtype."""
    if isinstance(space, gym.spaces.Dict):
        return "Dict(" + ", ".join(f"{k}: {_describe_space(v)}" for k, v in space.items()) + ")"
    if isinstance(space, gym.spaces.Box):
        low, high = np.unique(space.low), np.unique(space.high)
        bounds = f"{low[0]:g}, {high[0]:g}, " if low.size == high.size == 1 else ""
        return f"Box({bounds}{space.shape}, {space.dtype})"
    return str(space)


def _run_envs(args: argparse.Namespace) -> int:
    del args
    trainable = _recipe_env_ids()  # the ids training/ppo.yaml has a recipe for
    for env_id in [*cropnav_gym.ENV_IDS, *RL_ENV_IDS]:
        env = gym.make(env_id)
        try:
            observation, action = env.observation_space, env.action_space
        finally:
            env.close()
        train = ["train (training/ppo.yaml)"] if env_id in trainable else []
        if env_id in DRIVABLE_IDS:
            commands = ", ".join(["serpentine", "render", *train, "experiment"])
        else:
            commands = ", ".join([*train, "its trained agents: experiment learned"])
        sys.stdout.write(
            f"{env_id}\n"
            f"  purpose      {ENV_PURPOSES[env_id]}\n"
            f"  step limit   {gym.spec(env_id).max_episode_steps}\n"
            f"  observation  {_describe_space(observation)}\n"
            f"  action       {_describe_space(action)}\n"
            f"  commands     {commands}\n"
        )
    return 0


def _add_render_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env-id",
        type=_accepted_env_id("render", DRIVABLE_IDS),
        default="CropNav-v0",
        help=f"one of {', '.join(DRIVABLE_IDS)} (default: CropNav-v0)",
    )
    parser.add_argument(
        "--seed",
        type=_seed,
        default=EVAL.start,
        help=f"episode seed (default: {EVAL.start}, the first of the evaluation split)",
    )
    parser.add_argument(
        "--out",
        type=_out_path,
        default=None,
        help="PNG to write; a folder (OUT/ or an existing one) holds it under the default name "
        "(default: results/render_<env id>_<driver>_seed<seed>.png)",
    )
    parser.add_argument(
        "--steps",
        type=non_negative_int,
        default=50,
        help="steps before the frame (default: 50; stops early at the episode's end)",
    )
    parser.add_argument(
        "--driver",
        choices=list(DRIVERS),
        default="cropnav",
        help="who drives (default: cropnav, whose mode and reference path are drawn)",
    )
    _add_agent_argument(parser)


def _run_render(args: argparse.Namespace) -> int:
    base = _output_base(args.out, f"render_{_run_name(args)}")
    path = base.with_name(base.name + ".png")
    _check_writable(path.parent)
    require_extra("matplotlib", "cropnav render's PNG")  # before the episode, not after it
    require_extra("pygame", "cropnav render")
    env = _make_env(args.env_id, render_mode="rgb_array")
    try:
        observation, info = env.reset(seed=args.seed)
        driver = _stack_driver(args)
        driver.reset(info)
        for _ in range(args.steps):
            action = driver.act(observation, info)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        env.unwrapped.set_render_overlay(**driver.render_overlay())
        frame = env.render()
    finally:
        env.close()

    def write(temp_name: str) -> None:
        from matplotlib.image import imsave

        imsave(temp_name, frame, format="png")

    _write_atomic(path, write)
    logger.info(
        "%s seed %d after %d steps (%s): %dx%d frame written to %s",
        args.env_id,
        args.seed,
        args.steps,
        driver.label,
        frame.shape[1],
        frame.shape[0],
        path,
    )
    return 0


def _add_experiment_arguments(parser: argparse.ArgumentParser) -> None:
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
        type=_out_path,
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
    _add_agent_argument(
        parser, "every protocol the stack drives (" + ", ".join(STACK_DRIVERS) + ")"
    )
    parser.add_argument(
        "--reference-out",
        default=None,
        metavar="DIR",
        help="also write each protocol's runs as a reference result of cropnav evaluate into "
        "DIR (paper and learned suites; the committed ones: references/)",
    )


def _run_experiment(args: argparse.Namespace) -> int:
    import dataclasses

    from cropnav_gym.experiments.experiment import (
        QUICK_BANNER,
        Settings,
        run_experiment,
        suite_seeds,
    )

    if args.agent is not None:  # a bad key or file is reported before any run starts
        from cropnav_gym.stack.agent_config import AgentConfig

        AgentConfig.from_yaml(args.agent)
    _check_engine(args)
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
    )
    out = Path(args.out or f"results/{'quick' if args.quick else args.suite}")
    _check_protocol_envs(settings)
    _check_protocol_agents(settings)
    from cropnav_gym.experiments.experiment import output_names

    _check_writable(out, *output_names(settings))  # every file, before the first run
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
        "runs.json, "
    )
    sys.stdout.write("figures/" + (", video.mp4\n" if settings.video else "\n"))
    return 0


def _check_engine(args: argparse.Namespace) -> None:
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
    if args.engine == "ray" and not _installed("ray"):
        raise UsageError(
            "--engine ray needs the ray extra: pip install 'cropnav-gym[ray]' "
            "(with -c constraints-ray.txt, see the README)"
        )


def _check_protocol_envs(settings: Any) -> None:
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


def _check_protocol_agents(settings: Any) -> None:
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


def _folder_path(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a folder path, got an empty one")
    return text


def _recipe_env_ids(recipe: str = "ppo") -> list[str]:
    """The env ids ``recipe`` (a recipe file or its name in training/) has a recipe for: those
    ``cropnav train`` can train with it."""
    from cropnav_gym.config import load_yaml
    from cropnav_gym.rl.recipe import resolve_recipe

    return [str(env_id) for env_id in load_yaml(resolve_recipe(recipe))]


def _add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav train`` options."""
    parser.add_argument(
        "recipe", help="recipe file (YAML keyed by env id), or its name in training/, e.g. ppo"
    )
    parser.add_argument(
        "--env-id",
        required=True,
        help="the env id to train, a key of the recipe: training/ppo.yaml has "
        f"{', '.join(_recipe_env_ids())} (cropnav envs describes them)",
    )
    parser.add_argument(
        "--out",
        type=_folder_path,
        default="runs",
        help="the run folder is OUT/<recipe>/<env id>_seed<seed> (default: runs)",
    )
    parser.add_argument(
        "--timesteps", type=positive_int, help="total env steps, instead of the recipe's"
    )
    parser.add_argument("--seed", type=int, help="seed, instead of the recipe's")
    parser.add_argument(
        "--n-envs", type=positive_int, help="parallel envs, instead of the recipe's"
    )
    parser.add_argument(
        "--torch-threads",
        type=positive_int,
        default=1,
        help="torch threads of the learner (default: 1; small MLPs, the envs want the cores)",
    )
    parser.add_argument(
        "--no-resume",
        action="store_true",
        help="delete the run folder's previous run and start over (default: resume from its "
        "checkpoint)",
    )
    parser.add_argument(
        "--engine",
        choices=TRAIN_ENGINES,
        default="sb3",
        help="sb3: stable-baselines3 with subprocess envs (default); rllib: RLlib's PPO, one "
        "Ray env runner per env, run folder OUT/<recipe>/<env id>_seed<seed>_rllib (needs the "
        "ray extra; no imitation phase)",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="with --engine rllib: join the Ray cluster at ADDRESS instead of starting one",
    )
    parser.add_argument(
        "--ray-ship-package",
        action="store_true",
        help="with --engine rllib: upload this cropnav_gym (code, scenarios, recipes) to Ray's "
        "workers (runtime_env py_modules), so nodes need only the dependencies",
    )
    parser.add_argument(
        "--lidar-encoder",
        choices=("mlp", "conv1d"),
        default="mlp",
        help="with --engine rllib: mlp, RLlib's default module over the scaled flat "
        "observation (default); conv1d, 1-D convolutions over the LiDAR key and the recipe's "
        "MLP over the rest (a Dict env with a lidar key, such as CropNav-v0)",
    )


def _run_train(args: argparse.Namespace) -> int:
    """``cropnav train``: train, then print the run folder and the last evaluation.

    Raises:
        UsageError: the rl extra missing, an unwritable ``--out``, or no usable checkpoint to
            resume from.
        ConfigError: a bad recipe or run folder (see :func:`cropnav_gym.rl.train.train`).
    """
    if args.ray_address is not None and args.engine != "rllib":
        raise UsageError("--ray-address joins a Ray cluster: it needs --engine rllib")
    if args.ray_ship_package and args.engine != "rllib":
        raise UsageError("--ray-ship-package ships the package to Ray: it needs --engine rllib")
    if args.lidar_encoder != "mlp" and args.engine != "rllib":
        raise UsageError("--lidar-encoder chooses RLlib's network: it needs --engine rllib")
    if args.engine == "rllib":
        return _run_train_rllib(args)
    missing = [name for name in ("torch", "stable_baselines3") if not _installed(name)]
    if missing:
        raise UsageError(
            f"training needs the rl extra ({', '.join(missing)} not installed in "
            f"{sys.prefix}): run {RL_INSTALL} from the repository root, or bash scripts/test.sh, "
            "which sets up .venv with the rl and dev extras"
        )
    from cropnav_gym.rl.train import train

    _check_run_folder(args)
    run_dir = train(
        args.recipe,
        args.env_id,
        args.out,
        timesteps=args.timesteps,
        seed=args.seed,
        resume=not args.no_resume,
        n_envs=args.n_envs,
        torch_threads=args.torch_threads,
        progress=False if args.quiet else None,  # -q: no bar
    )
    sys.stdout.write(_train_summary(run_dir) + "\n")
    return 0


def _make_out_folder(out: str) -> None:
    """Create the training runs' folder ``out``; a UsageError says why it cannot be used."""
    _check_writable(Path(out))


def _check_run_folder(args: argparse.Namespace) -> None:
    """The run folder ``cropnav train`` will write, and every file and folder in it, can be
    written: checked before the first env step, not at the first checkpoint."""
    from cropnav_gym.rl.artifacts import RUN_FILES, RUN_FOLDERS
    from cropnav_gym.rl.train import load_recipe, resolve_recipe, run_folder

    path = resolve_recipe(args.recipe)
    # the recipe as train() reads it: a bad recipe or seed is refused before any folder exists
    config = load_recipe(
        path, args.env_id, n_timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs
    )
    _make_out_folder(args.out)
    run_dir = run_folder(args.out, path.stem, args.env_id, config.seed)
    _check_writable(run_dir, *RUN_FILES, *(f"{name}/" for name in RUN_FOLDERS))


def _run_train_rllib(args: argparse.Namespace) -> int:
    """``cropnav train --engine rllib``: train on RLlib, then print the run folder's state."""
    if not (_installed("ray") and _installed("torch")):
        raise UsageError(
            "--engine rllib needs the ray extra: pip install -c constraints-ray.txt -e "
            '".[rl,ray]" in a venv of its own, or bash scripts/test.sh, which makes .venv-ray'
        )
    if args.torch_threads != 1:
        raise UsageError("--torch-threads is for --engine sb3; RLlib sets its learner's own")
    from cropnav_gym.ray.train import train_rllib

    _make_out_folder(args.out)
    run_dir = train_rllib(
        args.recipe,
        args.env_id,
        args.out,
        timesteps=args.timesteps,
        seed=args.seed,
        n_envs=args.n_envs,
        resume=not args.no_resume,
        address=args.ray_address,
        ship_package=args.ray_ship_package,
        lidar_encoder=args.lidar_encoder,
    )
    from cropnav_gym.experiments.drivers import RLLIB_RUN_FILE

    state = json.loads((run_dir / RLLIB_RUN_FILE).read_text())
    sys.stdout.write(
        f"run folder   {run_dir}\n"
        f"timesteps    {state['env_steps']} in {state['iterations']} iterations\n"
        f"checkpoint   {run_dir / 'checkpoint'} (drive it with rllib:{run_dir})\n"
    )
    return 0


def _train_summary(run_dir: Path) -> str:
    """The run folder, its timesteps, its last and best evaluations and its model, one a line."""
    from cropnav_gym.rl.artifacts import read_json, read_state

    state = read_state(run_dir)
    evaluations = read_json(run_dir / "evaluations.json")
    assert state is not None and evaluations is not None  # train() wrote them
    last, best = evaluations["evaluations"][-1], evaluations["best"]
    rows = [
        ("run folder", str(run_dir)),
        ("timesteps", f"{state.num_timesteps} (target {state.n_timesteps})"),
        (
            "last evaluation",
            f"{last['mean_reward']:.2f} ± {last['std_reward']:.2f} "
            f"over {len(last['episode_rewards'])} episodes",
        ),
        ("best evaluation", f"{best['mean_reward']:.2f} at {best['timesteps']} steps"),
        ("model", str(run_dir / "model.zip")),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


def _add_tune_arguments(parser: argparse.ArgumentParser) -> None:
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
        type=_out_path,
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


def _run_tune(args: argparse.Namespace) -> int:
    from cropnav_gym.experiments.tuning import describe, search_path, tune, write_tuned

    out = Path(args.out)
    if search_path(out) == out:
        raise UsageError(f"--out: {out} is where the search's record goes; name a .yaml file")
    _check_writable(out.parent, out.name, search_path(out).name)  # before the search
    try:
        result = tune(seeds=args.seeds, factors=args.factors, workers=args.workers)
    except ValueError as error:
        raise UsageError(str(error)) from error
    try:
        path = write_tuned(result, out)
    except OSError as error:
        raise UsageError(f"cannot write {str(out)!r}: {error.strerror or error}") from None
    print(describe(result))
    logger.info("tuned stack: %s (the search: %s)", path, path.with_suffix(".json"))
    return 0


def _add_dataset_arguments(parser: argparse.ArgumentParser) -> None:
    from cropnav_gym.datasets import add_dataset_arguments

    add_dataset_arguments(parser)


def _run_dataset(args: argparse.Namespace) -> int:
    # Minari (and the jax its DataCollector imports) loads only when a dataset command runs
    from cropnav_gym.datasets import run_dataset

    return run_dataset(args)


def _add_zoo_arguments(parser: argparse.ArgumentParser) -> None:
    actions = parser.add_subparsers(dest="zoo_action", metavar="ACTION", required=True)
    export = actions.add_parser(
        "export",
        help="write trained agents in rl-baselines3-zoo's layout, for rl_zoo3.enjoy",
        description="Write each trained agent's folder (agents/ppo_*, a cropnav train run) as "
        "OUT/ppo/<env id>_1/ with the model, config.yml and args.yml (the env kwargs it was "
        "trained with). Then: python -m rl_zoo3.enjoy --algo ppo --env <env id> --folder OUT "
        "--gym-packages cropnav_gym",
    )
    export.add_argument("agents", nargs="+", help="trained agents' folders")
    export.add_argument("--out", type=_out_path, default="zoo", help="the zoo folder (zoo)")
    export.add_argument(
        "--link",
        action="store_true",
        help="link each model (a relative symbolic link to its model.zip) instead of copying it",
    )


def _run_zoo(args: argparse.Namespace) -> int:
    from cropnav_gym.loading import trained_run
    from cropnav_gym.zoo import ALGO, check_agent, export_agent

    env_ids: dict[str, str] = {}
    for folder in args.agents:  # every folder checked before anything is written
        try:
            env_id = trained_run(folder).env_id
            check_agent(folder)  # a damaged model.zip is refused, never published
        except FileNotFoundError as error:
            raise UsageError(str(error)) from None
        if env_id in env_ids:
            raise UsageError(
                f"{folder} and {env_ids[env_id]} were both trained on {env_id}: a zoo folder "
                "holds one run per env id here; export them to different --out folders"
            )
        env_ids[env_id] = folder
    _check_writable(Path(args.out), f"{ALGO}/")
    for folder in args.agents:
        try:
            target = export_agent(folder, args.out, link=args.link, checked=True)
        except OSError as error:
            raise UsageError(f"cannot write to {args.out!r}: {error.strerror or error}") from None
        print(f"{folder} -> {target}")
    for env_id in env_ids:
        print(
            f"python -m rl_zoo3.enjoy --algo ppo --env {env_id} --folder {args.out} "
            "--gym-packages cropnav_gym"
        )
    return 0


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def _out_path(text: str) -> str:
    """An argparse type: a non-empty output path (its meaning is :func:`_output_base`'s)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a file or folder path, got an empty one")
    return text


def _seed(text: str) -> int:
    """An argparse type: a seed Gymnasium's ``reset`` takes, 0 to 2**32 - 1."""
    value = integer(text)
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**32 - 1], got {text}")
    return value


COMMANDS: dict[str, Command] = {
    "serpentine": Command(
        "run one mission with the CropNav stack (or --driver): metrics table, OUT.png, OUT.json",
        _add_serpentine_arguments,
        _run_serpentine,
    ),
    "experiment": Command(
        "run a suite of protocols over seeds: paper (Table I, Figs. 3-6, a video), stress, "
        "learned, sensitivity or rules",
        _add_experiment_arguments,
        _run_experiment,
    ),
    "evaluate": Command(EVALUATE_HELP, add_evaluate_arguments, run_evaluate),
    "envs": Command(
        "list every registered env id: its purpose, spaces, step limit and commands",
        _add_envs_arguments,
        _run_envs,
    ),
    "render": Command(
        "save one top-down rgb_array frame as a PNG", _add_render_arguments, _run_render
    ),
    "train": Command(
        "train a PPO agent from a recipe (training/, hyperparameters keyed by env id); needs "
        "the rl extra",
        _add_train_arguments,
        _run_train,
    ),
    "tune": Command(
        "tune the stack's MPC gains on training seeds (the assist agent's second baseline)",
        _add_tune_arguments,
        _run_tune,
    ),
    "dataset": Command(
        "collect expert episodes as a Minari dataset, or list and check the local ones; needs "
        "the datasets extra",
        _add_dataset_arguments,
        _run_dataset,
    ),
    "zoo": Command(
        "rl-baselines3-zoo: export trained agents for rl_zoo3.enjoy (its train reads the "
        "recipes with -conf cropnav_gym.zoo)",
        _add_zoo_arguments,
        _run_zoo,
    ),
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
        return COMMANDS[args.command].run(args)
    except (UsageError, ConfigError) as error:
        return _report(f"cropnav {args.command}", error)
    except KeyboardInterrupt:
        sys.stderr.write("cropnav: interrupted\n")
        return 130


def _command_name(argv: Sequence[str] | None) -> str:
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((word for word in words if word in COMMANDS), None)
    return "cropnav" if command is None else f"cropnav {command}"


def _report(prog: str, error: Exception) -> int:
    """``error`` in one line on stderr; returns :data:`EXIT_USAGE`."""
    message = " ".join(str(error).split())
    sys.stderr.write(f"{prog}: error: {message}\n")
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
