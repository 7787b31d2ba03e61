"""``cropnav render``: one top-down ``rgb_array`` frame after a few steps, as a PNG (with the
stack's mode and reference path when it drives)."""

from __future__ import annotations

import argparse
import logging

from cropnav_gym.cli.arguments import (
    accepted_env_id,
    add_agent_argument,
    add_seed_argument,
    out_path,
)
from cropnav_gym.cli.driving import DRIVABLE_IDS, make_env, stack_driver
from cropnav_gym.cli.output import check_writable, output_base, run_name, writing
from cropnav_gym.errors import non_negative_int, require_extra
from cropnav_gym.experiments.drivers import DRIVERS
from cropnav_gym.fileio import write_atomic

logger = logging.getLogger(__name__)

HELP = "save one top-down rgb_array frame as a PNG"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav render`` options."""
    parser.add_argument(
        "--env-id",
        type=accepted_env_id("render", DRIVABLE_IDS),
        default="CropNav-v0",
        help=f"one of {', '.join(DRIVABLE_IDS)} (default: CropNav-v0)",
    )
    add_seed_argument(parser)
    parser.add_argument(
        "--out",
        type=out_path,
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
    add_agent_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Drive ``--steps`` steps, then write the frame."""
    base = output_base(args.out, f"render_{run_name(args)}")
    path = base.with_name(base.name + ".png")
    check_writable(path.parent)
    require_extra("matplotlib", "cropnav render's PNG")  # before the episode, not after it
    require_extra("pygame", "cropnav render")
    env = make_env(args.env_id, render_mode="rgb_array")
    try:
        observation, info = env.reset(seed=args.seed)
        driver = stack_driver(args)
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

    with writing(path):
        write_atomic(path, write)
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
