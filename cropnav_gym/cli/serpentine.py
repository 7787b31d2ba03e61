"""``cropnav serpentine``: one mission, its metrics table, its plot and its metrics as JSON
(and, on a field with a geodetic origin, its map as GeoJSON)."""

from __future__ import annotations

import argparse
import logging
import sys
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
        default="cropnav",
        help="cropnav (the stack, default), its ablations no-recovery and gnss-only, "
        "cropnav-engineered (with the rules beyond the paper), cropnav-hold (in-row held "
        "through a short loss of row points), row-follower (in-row mode throughout), the "
        "ground-truth oracle, or a learning task's privileged oracle (oracle-supervisor, "
        "oracle-row-follow, oracle-assist: its decision from the simulator's truth)",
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
    """Drive the mission, write its files, print its metrics table."""
    out = output_base(args.out, run_name(args))
    png, json_path = out.with_name(out.name + ".png"), out.with_name(out.name + ".json")
    check_writable(out.parent)
    require_extra("matplotlib", "cropnav serpentine's plot")  # before the episode, not after it
    env = make_env(args.env_id, **({"scenario": args.scenario} if args.scenario else {}))
    try:
        driver = stack_driver(args)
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
    sys.stdout.write(metrics_table(metrics) + "\n")
    sys.stdout.flush()
    return 0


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
