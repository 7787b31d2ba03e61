"""``cropnav train``: an agent (PPO, SAC or QR-DQN, as the recipe names) from a recipe in
``training/`` (:func:`cropnav_gym.rl.train.train`, or RLlib's PPO with ``--engine rllib``:
:func:`cropnav_gym.ray.train.train_rllib`). Its options, its checks before the first env step
and its summary of the run folder are here; the training is the library's."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cropnav_gym.cli.arguments import folder_path
from cropnav_gym.cli.extras import installed
from cropnav_gym.cli.output import aligned, check_writable
from cropnav_gym.errors import UsageError, positive_int

HELP = (
    "train an agent (PPO, SAC or QR-DQN) from a recipe (training/ppo.yaml, sac.yaml, "
    "qrdqn.yaml: hyperparameters keyed by env id); needs the rl extra"
)

#: The command that installs what ``cropnav train`` needs, from the repository root.
RL_INSTALL = 'pip install -c constraints.txt -e ".[rl]"'
#: ``cropnav train --engine``: stable-baselines3 (cropnav_gym.rl.train) or RLlib
#: (cropnav_gym.ray.train, the ray extra).
TRAIN_ENGINES = ("sb3", "rllib")


def recipe_env_ids(recipe: str = "ppo") -> list[str]:
    """The env ids ``recipe`` (a recipe file or its name in training/) has a recipe for: those
    ``cropnav train`` can train with it."""
    from cropnav_gym.config import load_yaml
    from cropnav_gym.rl.recipe import resolve_recipe

    return [str(env_id) for env_id in load_yaml(resolve_recipe(recipe))]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav train`` options."""
    parser.add_argument(
        "recipe",
        help="recipe file (YAML keyed by env id), or its name in training/: ppo, sac, qrdqn "
        "(the algorithm of the same name), ppo_critic_warmup",
    )
    parser.add_argument(
        "--env-id",
        required=True,
        help="the env id to train, a key of the recipe: training/ppo.yaml has "
        f"{', '.join(recipe_env_ids())}; sac.yaml {', '.join(recipe_env_ids('sac'))}; "
        f"qrdqn.yaml {', '.join(recipe_env_ids('qrdqn'))} (cropnav envs describes them)",
    )
    parser.add_argument(
        "--out",
        type=folder_path,
        default="runs",
        help="the run folder is OUT/<recipe>/<env id>_seed<seed>, e.g. runs/sac/"
        "CropNav-Assist-v0_seed1 (default: runs)",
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


def run(args: argparse.Namespace) -> int:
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
        return run_rllib(args)
    missing = [
        name for name in ("torch", "stable_baselines3", "sb3_contrib") if not installed(name)
    ]
    if missing:
        raise UsageError(
            f"training needs the rl extra ({', '.join(missing)} not installed in "
            f"{sys.prefix}): run {RL_INSTALL} from the repository root, or bash scripts/test.sh, "
            "which sets up .venv with the rl and dev extras"
        )
    from cropnav_gym.rl.train import train

    check_run_folder(args)
    run_dir = train(
        args.recipe,
        args.env_id,
        args.out,
        **_overrides(args),
        torch_threads=args.torch_threads,
        progress=False if args.quiet else None,  # -q: no bar
    )
    sys.stdout.write(train_summary(run_dir) + "\n")
    return 0


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """What the options change of the recipe's run, as either engine takes it."""
    return {
        "timesteps": args.timesteps,
        "seed": args.seed,
        "n_envs": args.n_envs,
        "resume": not args.no_resume,
    }


def check_run_folder(args: argparse.Namespace) -> None:
    """The run folder ``cropnav train`` will write, and every file and folder in it, can be
    written: checked before the first env step, not at the first checkpoint."""
    from cropnav_gym.rl.artifacts import RUN_FILES, RUN_FOLDERS
    from cropnav_gym.rl.train import load_recipe, resolve_recipe, run_folder

    path = resolve_recipe(args.recipe)
    # the recipe as train() reads it: a bad recipe or seed is refused before any folder exists
    config = load_recipe(
        path, args.env_id, n_timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs
    )
    check_writable(Path(args.out))
    run_dir = run_folder(args.out, path.stem, args.env_id, config.seed)
    check_writable(run_dir, *RUN_FILES, *(f"{name}/" for name in RUN_FOLDERS))


def run_rllib(args: argparse.Namespace) -> int:
    """``cropnav train --engine rllib``: train on RLlib, then print the run folder's state."""
    if not (installed("ray") and installed("torch")):
        raise UsageError(
            "--engine rllib needs the ray extra: pip install -c constraints-ray.txt -e "
            '".[rl,ray]" in a venv of its own, or bash scripts/test.sh, which makes .venv-ray'
        )
    if args.torch_threads != 1:
        raise UsageError("--torch-threads is for --engine sb3; RLlib sets its learner's own")
    from cropnav_gym.rl.recipe import load_recipe

    algo = load_recipe(args.recipe, args.env_id).algo
    if algo != "ppo":
        raise UsageError(
            f"--engine rllib trains PPO; the recipe's algo is {algo}: use --engine sb3"
        )
    from cropnav_gym.ray.train import train_rllib

    check_writable(Path(args.out))
    run_dir = train_rllib(
        args.recipe,
        args.env_id,
        args.out,
        **_overrides(args),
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


def train_summary(run_dir: Path) -> str:
    """The run folder, its timesteps, its last and best evaluations and its model, one a line."""
    from cropnav_gym.rl.artifacts import read_json, read_state

    state = read_state(run_dir)
    evaluations = read_json(run_dir / "evaluations.json")
    assert state is not None and evaluations is not None  # train() wrote them
    last, best = evaluations["evaluations"][-1], evaluations["best"]
    return aligned(
        [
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
    )
