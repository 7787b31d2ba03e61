"""``cropnav zoo export``: trained agents in rl-baselines3-zoo's layout, for ``rl_zoo3.enjoy``
(:mod:`cropnav_gym.zoo`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cropnav_gym.cli.arguments import out_path
from cropnav_gym.cli.output import check_writable
from cropnav_gym.errors import UsageError

HELP = (
    "rl-baselines3-zoo: export trained agents for rl_zoo3.enjoy (its train reads the "
    "recipes with -conf cropnav_gym.zoo)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav zoo`` actions and their options."""
    actions = parser.add_subparsers(dest="zoo_action", metavar="ACTION", required=True)
    export = actions.add_parser(
        "export",
        help="write trained agents in rl-baselines3-zoo's layout, for rl_zoo3.enjoy",
        description="Write each trained agent's folder (agents/*/, a cropnav train run) as "
        "OUT/<algo>/<env id>_<N>/ (algo: ppo, sac or qrdqn, its recipe's; N: 1, 2, ... for the "
        "agents of one algorithm and env id, in the order given) with the model, "
        "config.yml and args.yml (the env kwargs it was trained with). Then: python -m "
        "rl_zoo3.enjoy --algo <algo> --env <env id> --folder OUT --gym-packages cropnav_gym",
    )
    export.add_argument("agents", nargs="+", help="trained agents' folders")
    export.add_argument("--out", type=out_path, default="zoo", help="the zoo folder (zoo)")
    export.add_argument(
        "--link",
        action="store_true",
        help="link each model (a relative symbolic link to its model.zip) instead of copying it",
    )


def run(args: argparse.Namespace) -> int:
    """Check every agent's folder, then export each and print how to enjoy it."""
    from cropnav_gym.loading import trained_run
    from cropnav_gym.zoo import check_agent, export_agent

    run_ids: dict[str, int] = {}  # folder -> its run id: 1, 2, ... per algorithm and env id
    counts: dict[tuple[str, str], int] = {}
    for folder in args.agents:  # every folder checked before anything is written
        try:
            run = trained_run(folder)
            check_agent(folder)  # a damaged model.zip is refused, never published
        except FileNotFoundError as error:
            raise UsageError(str(error)) from None
        if any(Path(folder).resolve() == Path(other).resolve() for other in run_ids):
            raise UsageError(f"{folder} is given twice: a zoo folder holds each run once")
        key = (run.algo, run.env_id)
        counts[key] = counts.get(key, 0) + 1
        run_ids[folder] = counts[key]
    check_writable(Path(args.out), *sorted({f"{algo}/" for algo, _ in counts}))
    for folder, run_id in run_ids.items():
        try:
            target = export_agent(folder, args.out, run_id, link=args.link, checked=True)
        except OSError as error:
            raise UsageError(f"cannot write to {args.out!r}: {error.strerror or error}") from None
        print(f"{folder} -> {target}")
    for (algo, env_id), count in counts.items():
        exp, which = (f" --exp-id {count}", f"  # --exp-id 1 to {count}") if count > 1 else ("", "")
        print(
            f"python -m rl_zoo3.enjoy --algo {algo} --env {env_id} --folder {args.out}{exp} "
            f"--gym-packages cropnav_gym{which}"
        )
    return 0
