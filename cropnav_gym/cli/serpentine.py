"""``cropnav serpentine``: one mission, its metrics table, its plot and its metrics as JSON
(and, on a field with a geodetic origin, its map as GeoJSON); with several ``--driver``, the
same mission once per driver, and with ``--results-page``, their table and plots as the main
job's results page (``docs/results/serpentine.md``)."""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from pathlib import Path
from typing import Any

from cropnav_gym.cli.arguments import (
    accepted_env_id,
    add_agent_argument,
    add_seed_argument,
    out_path,
)
from cropnav_gym.cli.driving import DRIVABLE_IDS, make_env, stack_driver
from cropnav_gym.cli.output import (
    aligned,
    check_writable,
    output_base,
    run_name,
    write_json,
    writing,
)
from cropnav_gym.errors import positive_int, require_extra
from cropnav_gym.experiments.drivers import DRIVERS
from cropnav_gym.experiments.episode import episode_metrics, run_episode
from cropnav_gym.experiments.references import run_provenance

logger = logging.getLogger(__name__)

HELP = "run one mission with the CropNav stack (or --driver): metrics table, OUT.png, OUT.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav serpentine`` options."""
    add_seed_argument(parser)
    parser.add_argument(
        "--env-id",
        type=accepted_env_id("serpentine", DRIVABLE_IDS),
        default="CropNav-Serpentine-v0",
        help=f"one of {', '.join(DRIVABLE_IDS)} (default: CropNav-Serpentine-v0); the learning "
        "tasks' ids need a trained agent: see cropnav experiment learned",
    )
    parser.add_argument(
        "--out",
        type=out_path,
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
        nargs="+",
        default=["cropnav"],
        metavar="DRIVER",
        help="one or more of: cropnav (the stack, default), its ablations no-recovery and "
        "gnss-only, "
        "cropnav-engineered (with the rules beyond the paper), cropnav-hold (in-row held "
        "through a short loss of row points), row-follower (in-row mode throughout), the "
        "ground-truth oracle, or a learning task's privileged oracle (oracle-supervisor, "
        "oracle-row-follow, oracle-assist: its decision from the simulator's truth); several "
        "drive the same mission in turn, each file named with its driver",
    )
    parser.add_argument(
        "--results-page",
        default=None,
        metavar="FILE",
        help="also write the drivers' metrics table and plots as a Markdown page headed by this "
        "command, the date, the commit and the machine, the plots beside it as "
        "FILE-stem_DRIVER.png (the committed one: docs/results/serpentine.md)",
    )
    add_agent_argument(parser)
    parser.add_argument(
        "--scenario",
        default=None,
        help="a scenario YAML file or a name of envs/ over the env's preset; with a "
        "geodetic origin (a waypoint file, a planting map, mission.origin) OUT.geojson holds "
        "the driven path, recoveries and interventions in lat/lon",
    )


def run(args: argparse.Namespace) -> int:
    """Drive the mission once per driver, write its files, print its metrics table; write the
    results page."""
    runs = [_with_driver(args, driver) for driver in dict.fromkeys(args.driver)]
    bases = [output_base(args.out, run_name(r)) for r in runs]
    if len(set(bases)) < len(bases):  # one --out file base for several drivers
        bases = [
            base.with_name(f"{base.name}_{r.driver}") for base, r in zip(bases, runs, strict=True)
        ]
    for folder in dict.fromkeys(base.parent for base in bases):
        check_writable(folder)
    page = Path(args.results_page) if args.results_page is not None else None
    if page is not None:
        check_writable(page.parent, page.name)
    require_extra("matplotlib", "cropnav serpentine's plot")  # before the episode, not after it
    # every driver built before any run starts: one that does not take --agent is refused
    drivers = [stack_driver(r) for r in runs]
    # the checkout's state before this command writes into it (the page's plots)
    provenance = run_provenance() if page is not None else {}
    results = []
    for r, driver, base in zip(runs, drivers, bases, strict=True):
        metrics = _drive(r, driver, base)
        results.append((r.driver, metrics, base.with_name(base.name + ".png")))
        sys.stdout.write(("\n" if len(results) > 1 else "") + metrics_table(metrics) + "\n")
        sys.stdout.flush()
    if page is not None:
        _write_results_page(page, args, results, provenance)
    return 0


def _with_driver(args: argparse.Namespace, driver: str) -> argparse.Namespace:
    """``args`` for one driver's run: ``driver`` one name."""
    return argparse.Namespace(**{**vars(args), "driver": driver})


def _drive(args: argparse.Namespace, driver: Any, out: Path) -> dict[str, Any]:
    """One mission of ``driver`` (``args.driver``'s): its plot, JSON (and GeoJSON) under
    ``out``; its metrics."""
    png, json_path = out.with_name(out.name + ".png"), out.with_name(out.name + ".json")
    env = make_env(args.env_id, **({"scenario": args.scenario} if args.scenario else {}))
    try:
        logger.info("%s seed %d, driven by the %s", args.env_id, args.seed, driver.label)
        rollout = run_episode(env, args.seed, driver, args.max_steps)
        metrics = episode_metrics(args.env_id, args.seed, rollout)
        from cropnav_gym.experiments.figures import run_figure, run_geojson

        reset = rollout.info_at_reset
        mission = reset["mission_path"][: reset["mission_path_count"]]
        record = {**metrics, "trajectory": rollout.trajectory}
        logger.info("writing %s and %s", png, json_path)
        with writing(png):
            run_figure(env.unwrapped.field, mission, record, png)
        write_json(json_path, metrics)
        frame = env.unwrapped.scenario.mission.frame()
        if frame is not None:
            geojson = out.with_name(out.name + ".geojson")
            logger.info("writing %s", geojson)
            with writing(geojson):  # the driven path's feature carries every metric
                run_geojson(frame, mission, record, geojson, keys=tuple(metrics))
    finally:
        env.close()
    return metrics


def _write_results_page(
    page: Path,
    args: argparse.Namespace,
    results: list[tuple[str, dict[str, Any], Path]],
    provenance: dict[str, Any],
) -> None:
    """The drivers' table and plots as a results page (:mod:`~cropnav_gym.experiments.
    results_page`) headed by ``provenance`` (the run's, read before it wrote anything), each
    plot copied beside it as ``<page stem>_<driver>.png``."""
    from cropnav_gym.experiments.experiment import stack_provenance
    from cropnav_gym.experiments.results_page import results_page
    from cropnav_gym.fileio import write_text_atomic
    from cropnav_gym.seeds import split_of

    rows = [
        "| driver (`--driver`) | distance | plant contacts | recoveries | interventions "
        "| m / intervention |",
        "|---|---|---|---|---|---|",
    ]
    figures = []
    for driver, metrics, png in results:
        per = metrics["m_per_intervention"]
        rows.append(
            f"| {metrics['driver']} (`{driver}`) | {metrics['distance_m']:.1f} m "
            f"| {_thousands(metrics['contacts'])} | {metrics['recoveries']} "
            f"| {metrics['interventions']} | {per if isinstance(per, str) else _thousands(per)} |"
        )
        name = f"{page.stem}_{driver}.png"
        shutil.copyfile(png, page.parent / name)
        figures.append(f"![{args.env_id} seed {args.seed}, {metrics['driver']}]({name})")
    body = (
        f"`{args.env_id}`, seed {args.seed}. One seed is one field: the paper's Table I over "
        "many of them is [paper.md](paper.md).\n\n"
        + "\n".join(rows)
        + "\n\n"
        + "\n\n".join(figures)
    )
    text = results_page(
        "serpentine",
        (int(args.seed),),
        str(split_of(int(args.seed))),
        body,
        provenance,
        stack_provenance(args.agent)["agent"]["sha256"],
    )
    write_text_atomic(page, text)
    logger.info("wrote %s", page)


def _thousands(value: float) -> str:
    """``value`` rounded, its thousands set apart by a thin space (1 236)."""
    return f"{value:,.0f}".replace(",", "\u2009")


def metrics_table(metrics: dict[str, Any]) -> str:
    """The run's metrics as the aligned table the command prints."""
    per = metrics["m_per_intervention"]
    progress, length = metrics["progress_m"], metrics["path_length_m"]
    return aligned(
        [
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
    )
