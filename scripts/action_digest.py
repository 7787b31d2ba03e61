"""Digest the actions and true poses of every regression case, to show a refactor is bit for bit.

Runs each case of ``tests/test_regression.py`` (the stack on the serpentine, on randomised fields
and on lanes, and every committed agent on its own protocol) on the regression seeds and prints one
SHA-256 per case over the float64 bytes of every action the driver took and every true pose the
env reached. Two checkouts that print the same lines drive the same episodes bit for bit::

    python scripts/action_digest.py > before.txt      # on the base commit
    python scripts/action_digest.py > after.txt       # on the change
    diff before.txt after.txt

``--steps`` cuts each run (default: the regression cases' own cut).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import gymnasium as gym

ROOT = Path(__file__).resolve().parents[1]


def case_digest(protocol: object, seeds: tuple[int, ...], steps: int) -> str:
    """SHA-256 over the actions and true poses of ``protocol`` on ``seeds``, one after another."""
    from cropnav_gym.experiments.drivers import make_driver
    from cropnav_gym.experiments.run_store import digest_driving

    digest = hashlib.sha256()
    env = gym.make(protocol.env_id, **protocol.env_kwargs)
    driver = make_driver(protocol.driver)
    try:
        for seed in seeds:
            digest_driving(env, driver, seed, steps, digest)
    finally:
        env.close()
    return digest.hexdigest()


def main(argv: list[str] | None = None) -> int:
    """Print one line per regression case: its name and its digest."""
    sys.path.insert(0, str(ROOT / "tests"))
    import test_regression as regression

    from cropnav_gym.envs.tasks import decision_steps

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=regression.MAX_STEPS, help="control steps")
    parser.add_argument("--only", default="", help="only the cases whose name contains this")
    args = parser.parse_args(argv)
    for name, protocol in sorted(regression.cases().items()):
        if args.only not in name:
            continue
        steps = max(1, args.steps // decision_steps(protocol.env_id))
        print(f"{name} {case_digest(protocol, regression.SEEDS, steps)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
