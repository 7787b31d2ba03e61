"""The ``cropnav`` command.

Subcommands live in :data:`COMMANDS` (name -> :class:`Command`); ``cropnav -h`` lists them:

- ``serpentine``: the main job, one mission on ``CropNav-Serpentine-v0`` with its metrics
  table, a plot ``<out>.png`` and the metrics as ``<out>.json``. The driver is the CropNav
  stack (:class:`cropnav_gym.stack.agent.CropNavAgent`, observations only), its ablations
  ``no-recovery`` and ``gnss-only``, or the ground-truth pure-pursuit ``oracle``.
- ``envs``: the registered ids with their preset and step limit.
- ``render``: one top-down ``rgb_array`` frame after a few steps, as a PNG (with the stack's
  mode and reference path when it drives).

Progress goes to stderr through :mod:`logging` (and a tqdm bar on a terminal); the final table
goes to stdout. A mistake the user can fix (unknown env id, unwritable output path) is reported
in one line with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

import cropnav_gym
from cropnav_gym.fileio import write_atomic
from cropnav_gym.oracle import OraclePursuit

logger = logging.getLogger(__name__)

#: Who drives in ``render``, as the output says it.
DRIVER = "ground-truth oracle (OraclePursuit, reads the true pose)"


class Driver:
    """One way of choosing actions; ``label`` is what the table and the plot say."""

    label = ""

    def reset(self, info: dict[str, Any]) -> None:
        raise NotImplementedError

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        raise NotImplementedError

    recoveries = 0  # recovery manoeuvres started so far
    mode: str | None = None  # the navigation mode, for the rendering


class OracleDriver(Driver):
    label = DRIVER

    def __init__(self) -> None:
        self.oracle = OraclePursuit()

    def reset(self, info: dict[str, Any]) -> None:
        self.oracle.reset(info)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        return self.oracle.act(info)


class StackDriver(Driver):
    """The CropNav stack, seeing only the observations (``info`` gives it the mission)."""

    def __init__(self, ablation: str) -> None:
        from cropnav_gym.stack.agent import load_agent

        self.agent = load_agent(ablation=ablation)
        names = {"full": "", "no_recovery": ", without recovery", "gnss_only": ", GNSS only"}
        self.label = f"CropNav stack{names[ablation]} (observations only)"

    def reset(self, info: dict[str, Any]) -> None:
        self.agent.reset(info)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        action, _ = self.agent.predict(observation)
        return action

    @property
    def recoveries(self) -> int:  # type: ignore[override]
        return self.agent.supervisor.recoveries

    @property
    def mode(self) -> str | None:  # type: ignore[override]
        return None if self.agent.telemetry is None else self.agent.telemetry.mode


#: ``--driver`` choices.
DRIVERS: dict[str, Callable[[], Driver]] = {
    "cropnav": lambda: StackDriver("full"),
    "no-recovery": lambda: StackDriver("no_recovery"),
    "gnss-only": lambda: StackDriver("gnss_only"),
    "oracle": OracleDriver,
}

EXIT_USAGE = 2


class CliError(Exception):
    """A mistake the user can fix; ``main`` prints it in one line and returns exit code 2."""


@dataclass(frozen=True)
class Command:
    """One subcommand: its help line, its arguments and what it does."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class Rollout:
    """What one episode with the oracle produced."""

    info_at_reset: dict[str, Any]
    info: dict[str, Any]  # the last step's
    trajectory: np.ndarray  # (k, 2) true x, y [m]; a NaN row where an intervention moved it
    interventions: list[dict[str, Any]]  # where each happened: x, y [m], time [s], reason
    recoveries: list[dict[str, Any]]  # where each recovery started: x, y [m], time [s]
    driver: str  # the driver's label
    steps: int
    terminated: bool
    truncated: bool
    wall_time: float  # [s] of the episode loop alone


def _check_env_id(env_id: str) -> None:
    if env_id not in gym.registry:
        known = ", ".join(cropnav_gym.ENV_IDS)
        raise CliError(f"unknown env id {env_id!r}; registered CropNav ids: {known}")


def _make_env(env_id: str, **kwargs: Any) -> gym.Env:
    _check_env_id(env_id)
    from cropnav_gym.envs.cropnav_env import CropNavEnv

    env = gym.make(env_id, **kwargs)
    if not isinstance(env.unwrapped, CropNavEnv):
        env.close()
        raise CliError(f"env id {env_id!r} is not a CropNav environment")
    return env


def _output_base(out: str) -> Path:
    """``out`` without a ``.png``/``.json`` suffix, so that ``--out run.png`` means ``run``."""
    path = Path(out)
    return path.with_suffix("") if path.suffix.lower() in (".png", ".json") else path


def _check_writable(folder: Path) -> None:
    """Create ``folder`` and prove a file can be written there, before any long run."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except (FileExistsError, NotADirectoryError):
        raise CliError(f"cannot write to {str(folder)!r}: it or a parent is not a folder") from None
    except OSError as error:
        raise CliError(f"cannot write to {str(folder)!r}: {error.strerror or error}") from None


def _write_atomic(path: Path, write: Callable[[str], None]) -> None:
    """:func:`cropnav_gym.fileio.write_atomic`, with OS errors as one-line CLI errors."""
    try:
        write_atomic(path, write)
    except OSError as error:
        raise CliError(f"cannot write {str(path)!r}: {error.strerror or error}") from None


def _write_json(path: Path, data: dict[str, Any]) -> None:
    def write(temp_name: str) -> None:
        with open(temp_name, "w", encoding="utf-8") as handle:
            json.dump(data, handle, indent=2, allow_nan=False)
            handle.write("\n")

    _write_atomic(path, write)


def _rollout(env: gym.Env, seed: int, driver: Driver, max_steps: int | None = None) -> Rollout:
    """Drive one episode (at most ``max_steps`` steps), recording the truth."""
    observation, info = env.reset(seed=seed)
    info_at_reset = info
    driver.reset(info)
    trajectory = [info["pose"][:2].copy()]
    interventions: list[dict[str, Any]] = []
    recoveries: list[dict[str, Any]] = []
    steps = 0
    terminated = truncated = False
    bar = tqdm(
        total=round(float(info["path_length"]), 1),
        unit="m",
        desc="mission",
        disable=None,  # only on a terminal
        mininterval=0.5,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} m [{elapsed}]",
    )
    started = time.perf_counter()
    with bar, logging_redirect_tqdm():
        shown = 0.0
        while not (terminated or truncated) and (max_steps is None or steps < max_steps):
            before = trajectory[-1]
            started_recoveries = driver.recoveries
            action = driver.act(observation, info)
            if driver.recoveries > started_recoveries:
                recoveries.append(
                    {"x": float(before[0]), "y": float(before[1]), "time": float(info["time"])}
                )
                logger.info("recovery %d at t = %.1f s", driver.recoveries, info["time"])
            observation, _, terminated, truncated, info = env.step(action)
            steps += 1
            if info["intervention"] is not None:
                # Marked where the robot was when the person stepped in; the line breaks
                # there because "place" carries the robot back onto the mission path.
                interventions.append(
                    {
                        "x": float(before[0]),
                        "y": float(before[1]),
                        "time": float(info["time"]),
                        "reason": str(info["intervention"]),
                    }
                )
                trajectory.append(np.full(2, np.nan))
                logger.info(
                    "intervention %d (%s) at t = %.1f s",
                    info["interventions"],
                    info["intervention"],
                    info["time"],
                )
            trajectory.append(info["pose"][:2].copy())
            progress = float(info["progress"])
            if progress - shown >= 0.5 or terminated or truncated:
                bar.update(min(progress, bar.total) - shown)
                shown = min(progress, bar.total)
        if info["is_success"]:  # complete within the goal tolerance: show a full bar
            bar.update(bar.total - shown)
    wall_time = time.perf_counter() - started
    return Rollout(
        info_at_reset=info_at_reset,
        info=info,
        trajectory=np.asarray(trajectory, dtype=np.float64),
        interventions=interventions,
        recoveries=recoveries,
        driver=driver.label,
        steps=steps,
        terminated=bool(terminated),
        truncated=bool(truncated),
        wall_time=wall_time,
    )


def _metrics(env_id: str, seed: int, rollout: Rollout) -> dict[str, Any]:
    info = rollout.info
    distance = float(info["distance"])
    n_interventions = int(info["interventions"])
    per_intervention: float | str = (
        distance / n_interventions if n_interventions else "inf"  # JSON has no infinity
    )
    return {
        "env_id": env_id,
        "seed": seed,
        "driver": rollout.driver,
        "version": cropnav_gym.__version__,
        "distance_m": distance,
        "progress_m": float(info["progress"]),
        "path_length_m": float(info["path_length"]),
        "sim_time_s": float(info["time"]),
        "contacts": int(info["contacts"]),
        "interventions": n_interventions,
        "recoveries": len(rollout.recoveries),
        "m_per_intervention": per_intervention,
        "success": bool(info["is_success"]),
        "terminated": rollout.terminated,
        "truncated": rollout.truncated,
        "steps": rollout.steps,
        "wall_time_s": rollout.wall_time,
        "steps_per_s": rollout.steps / max(rollout.wall_time, 1e-9),
        "intervention_events": rollout.interventions,
        "recovery_events": rollout.recoveries,
    }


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
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument(
        "--env-id",
        default="CropNav-Serpentine-v0",
        help="registered env id (default: CropNav-Serpentine-v0)",
    )
    parser.add_argument(
        "--out",
        default="results/serpentine",
        help="writes OUT.png and OUT.json (default: results/serpentine)",
    )
    parser.add_argument(
        "--max-steps",
        type=_positive_int,
        default=None,
        help="stop after this many env steps (default: the env's own step limit)",
    )
    parser.add_argument(
        "--driver",
        choices=list(DRIVERS),
        default="cropnav",
        help="cropnav (the stack, default), its ablations no-recovery and gnss-only, or the "
        "ground-truth oracle",
    )


def _run_serpentine(args: argparse.Namespace) -> int:
    out = _output_base(args.out)
    png, json_path = out.with_name(out.name + ".png"), out.with_name(out.name + ".json")
    _check_writable(out.parent)
    env = _make_env(args.env_id)
    try:
        driver = DRIVERS[args.driver]()
        logger.info("%s seed %d, driven by the %s", args.env_id, args.seed, driver.label)
        rollout = _rollout(env, args.seed, driver, args.max_steps)
        metrics = _metrics(args.env_id, args.seed, rollout)
        logger.info("writing %s and %s", png, json_path)
        _save_plot(env, rollout, metrics, png)
        _write_json(json_path, metrics)
    finally:
        env.close()
    sys.stdout.write(_metrics_table(metrics) + "\n")
    sys.stdout.flush()
    return 0


def _save_plot(env: gym.Env, rollout: Rollout, metrics: dict[str, Any], path: Path) -> None:
    from cropnav_gym.plotting import plot_field, save_figure

    per = metrics["m_per_intervention"]
    title = (
        f"{metrics['env_id']} seed {metrics['seed']}: {metrics['driver']}\n"
        f"{metrics['distance_m']:.0f} m, {metrics['recoveries']} recoveries, "
        f"{metrics['interventions']} interventions, "
        f"{per if isinstance(per, str) else f'{per:.0f}'} m/intervention, "
        f"{metrics['contacts']} plant contacts, success: {'yes' if metrics['success'] else 'no'}"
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
        raise CliError(f"cannot write {str(path)!r}: {error.strerror or error}") from None


def _add_envs_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def _run_envs(args: argparse.Namespace) -> int:
    del args
    rows = [("id", "preset", "max_episode_steps")]
    rows += [
        (env_id, preset, str(steps)) for env_id, (preset, steps) in cropnav_gym.ENV_IDS.items()
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(3)]
    for env_id, preset, steps in rows:
        sys.stdout.write(f"{env_id:<{widths[0]}}  {preset:<{widths[1]}}  {steps:>{widths[2]}}\n")
    return 0


def _add_render_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env-id", default="CropNav-v0", help="registered env id (default: CropNav-v0)"
    )
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument(
        "--out", default="results/render.png", help="PNG to write (default: results/render.png)"
    )
    parser.add_argument(
        "--steps",
        type=_non_negative_int,
        default=50,
        help="steps before the frame (default: 50; stops early at the episode's end)",
    )
    parser.add_argument(
        "--driver",
        choices=list(DRIVERS),
        default="cropnav",
        help="who drives (default: cropnav, whose mode and reference path are drawn)",
    )


def _run_render(args: argparse.Namespace) -> int:
    path = Path(args.out)
    _check_writable(path.parent)
    env = _make_env(args.env_id, render_mode="rgb_array")
    try:
        observation, info = env.reset(seed=args.seed)
        driver = DRIVERS[args.driver]()
        driver.reset(info)
        for _ in range(args.steps):
            action = driver.act(observation, info)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        if isinstance(driver, StackDriver):
            env.unwrapped.set_render_overlay(**driver.agent.render_overlay())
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


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}")
    return value


COMMANDS: dict[str, Command] = {
    "serpentine": Command(
        "run one mission with the CropNav stack (or --driver): metrics table, OUT.png, OUT.json",
        _add_serpentine_arguments,
        _run_serpentine,
    ),
    "envs": Command("list the registered environment ids", _add_envs_arguments, _run_envs),
    "render": Command(
        "save one top-down rgb_array frame as a PNG", _add_render_arguments, _run_render
    ),
}


def build_parser() -> argparse.ArgumentParser:
    """The ``cropnav`` parser, one subparser per entry of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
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
    """Run ``cropnav`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(
        level=level, format="%(asctime)s %(levelname)s %(message)s", datefmt="%H:%M:%S"
    )
    logging.getLogger("cropnav_gym").setLevel(level)
    try:
        return COMMANDS[args.command].run(args)
    except CliError as error:
        sys.stderr.write(f"cropnav {args.command}: error: {error}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("cropnav: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
